"""
Builds that run in a worker process, the newest request superseding older ones.

A node's executor thread runs its part of the control loop; a few inputs take longer to
turn into what the loop uses than a control period (a rule base's inference tables).
The node checks such an input where it arrives, :meth:`BackgroundBuild.submit` hands
the expensive part to a worker, and the node takes the result at a point of its choosing:
:meth:`~BackgroundBuild.take` on its next tick (realtime) or :meth:`~BackgroundBuild.wait`
before its next lockstep step, so the step that first uses it does not depend on how fast
the build ran. What the node had stays in force until it takes a result.

One build is pending at a time: a request submitted while another is pending supersedes
it (cancelled if it has not started, its result dropped if it has). The worker is a
process, not a thread: a build of pure Python holds the GIL, and in a thread it would
still delay the executor thread by up to the interpreter's switch interval (5 ms) each
time that wants to run (doc/failure_behaviour.md has the figures). The function and its
arguments are pickled to the worker and the value back.

:func:`worker_pool` is the pool: one process, spawned (a fresh interpreter: forking a
process that runs DDS threads can inherit a lock one of them held), which imports what a
build needs on its first build. Spawning it takes the caller some tens of milliseconds in
a process the size of a node's (copying its page tables, twice with the resource
tracker), so a node :meth:`~BackgroundBuild.start` s it while it is built, before its
loop runs, and has it import what its builds need then; the worker's imports do not hold
the caller up. It ends with the process that
started it, even by ``kill -9`` (:func:`~lqrfl_ros.core.parent_death.die_with_parent`: the
kernel signals it when the *thread* that started it ends, so every call is made from the
node's executor thread, the main thread of its process).
"""

from concurrent.futures import BrokenExecutor, ProcessPoolExecutor
from dataclasses import dataclass
import importlib
import multiprocessing
import os
import signal

from lqrfl_ros.core.parent_death import die_with_parent


def worker_pool():
    """Return a pool of one spawned worker process that dies with this one."""
    return ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn'),
                               initializer=die_with_parent,
                               initargs=(os.getpid(), signal.SIGKILL))


def preload(modules):
    """Import ``modules`` (names) in the worker; the first task of every pool."""
    for name in modules:
        importlib.import_module(name)


@dataclass(frozen=True)
class Built:
    """The end of one build: ``value`` (None if it failed), ``error`` or None, ``tag``."""

    tag: object
    value: object = None
    error: BaseException = None


class BackgroundBuild:
    """The newest build submitted, running in a pool; see the module docstring."""

    def __init__(self, pool):
        """
        Create the builder; nothing starts before :meth:`start` or the first build.

        :param pool: a callable returning an executor (``submit``, ``shutdown``), such as
            :func:`worker_pool`; called at the first build.
        """
        self._make_pool, self._pool = pool, None
        self._future, self._tag = None, None

    def start(self, *modules):
        """
        Start the pool now, with its worker, so that the first build does not.

        :param modules: names of the modules the builds need, imported by the worker now
            rather than at its first build (rclpy's take it most of a second).
        """
        if self._pool is None:
            self._pool = self._make_pool()
            # The worker is spawned with its first task.
            self._pool.submit(preload, modules)

    def submit(self, function, *args, tag=None):
        """
        Run ``function(*args)`` in the pool; its outcome is taken as a :class:`Built`.

        :param tag: what the result is of (a file name, say), returned with it.
        """
        self.cancel()
        self.start()
        self._future, self._tag = self._pool.submit(function, *args), tag

    def cancel(self):
        """Drop the pending build, if any (never taken); return its tag, else None."""
        if self._future is None:
            return None
        self._future.cancel()
        self._future = None
        return self._tag

    @property
    def pending(self):
        """Return whether a build was submitted and its outcome not taken yet."""
        return self._future is not None

    def take(self):
        """Return the :class:`Built` of the pending build if it has ended, else None."""
        if self._future is None or not self._future.done():
            return None
        return self._finish()

    def wait(self):
        """Wait for the pending build to end and return its :class:`Built` (None if none)."""
        if self._future is None:
            return None
        return self._finish()

    def _finish(self):
        future, self._future = self._future, None
        try:
            return Built(self._tag, value=future.result())
        except BrokenExecutor as exc:
            # The worker died (killed, out of memory): the next build gets a new pool.
            self._pool.shutdown(wait=False)
            self._pool = None
            return Built(self._tag, error=exc)
        except Exception as exc:  # noqa: B902 - any failure of a build is reported, not raised
            return Built(self._tag, error=exc)

    def close(self):
        """Drop the pending build and end the pool (waiting for a build that runs)."""
        self.cancel()
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
