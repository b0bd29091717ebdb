"""
Importing this module makes this process, and every process it forks, die with its parent.

The pools' forkserver imports it first (:data:`lqrfl_ros.analysis.workers.PRELOAD`), and
nothing else does. The server then gets ``SIGKILL`` when the command that started it ends,
even by ``kill -9``, and each worker when its server ends. Without it the workers, which
hold the server's liveness pipe open, keep the server and so each other running,
re-parented to PID 1. A server started after its command ended exits by itself (its
liveness pipe is at EOF before any worker exists); a worker forked after its server ended
exits at once (:func:`lqrfl_ros.core.parent_death.die_with_parent`).

The kernel sends the signal when the *thread* that started the process ends: the commands
start their pools, and so the server, from their main thread.
"""

import os
import signal

from lqrfl_ros.core.parent_death import die_with_parent

_fork = {'parent': None}


def _before_fork():
    _fork['parent'] = os.getpid()


def _in_child():
    die_with_parent(_fork['parent'], signal.SIGKILL)


die_with_parent(os.getppid(), signal.SIGKILL)
os.register_at_fork(before=_before_fork, after_in_child=_in_child)
