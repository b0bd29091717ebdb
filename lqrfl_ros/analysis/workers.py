"""
Worker processes for the offline jobs: experiments, campaigns, their plots, the bench.

The pool forks its workers from a fresh server process (``forkserver``), never from the
caller: a process that runs the ROS middleware has its threads, and a fork of it can
inherit a lock some thread held and hang.
"""

from concurrent.futures import ProcessPoolExecutor
import multiprocessing


def process_pool(workers):
    """Return a ProcessPoolExecutor of ``workers`` processes forked from a fresh server."""
    return ProcessPoolExecutor(max_workers=workers,
                               mp_context=multiprocessing.get_context('forkserver'))
