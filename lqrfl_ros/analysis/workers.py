"""
Worker processes for the offline jobs: experiments, campaigns, their plots, the bench.

The pool forks its workers from a fresh server process (``forkserver``), never from the
caller: a process that runs the ROS middleware has its threads, and a fork of it can
inherit a lock some thread held and hang. The server imports the simulation stack once
(:data:`PRELOAD`), so each worker starts with numpy, scipy and the core loaded instead of
importing them again. The first of them makes the server die with the command and each
worker with the server (:mod:`lqrfl_ros.analysis.pool_lifetime`): a command killed by any
signal, ``kill -9`` included, leaves no worker behind.
"""

from concurrent.futures import ProcessPoolExecutor
import multiprocessing

# What every pool job needs; a job's own extras (matplotlib, Optuna) load in its workers.
PRELOAD = ('lqrfl_ros.analysis.pool_lifetime', 'lqrfl_ros.core.control.registry',
           'lqrfl_ros.core.sim.batch', 'lqrfl_ros.core.sim.simulation')


def process_pool(workers):
    """Return a ProcessPoolExecutor of ``workers`` processes forked from a fresh server."""
    context = multiprocessing.get_context('forkserver')
    # Read when this process starts its server, at its first pool.
    context.set_forkserver_preload(list(PRELOAD))
    return ProcessPoolExecutor(max_workers=workers, mp_context=context)
