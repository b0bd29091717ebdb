"""Builds off the caller's thread (core/background.py): supersession, failure, the end."""

from concurrent.futures import Future
import math

from lqrfl_ros.analysis.workers import process_pool
from lqrfl_ros.core.background import BackgroundBuild


class HeldPool:
    """A pool whose builds run only when the test says so: ``finish`` runs the k-th."""

    def __init__(self):
        self.builds = []

    def submit(self, function, *args):
        future = Future()
        self.builds.append((future, function, args))
        return future

    def finish(self, k, error=None):
        """Run build ``k`` (or fail it with ``error``) as the worker would."""
        future, function, args = self.builds[k]
        try:
            if error is not None:
                raise error
            future.set_result(function(*args))
        except Exception as exc:  # noqa: B902 - a worker hands any failure back
            future.set_exception(exc)

    def shutdown(self, wait=True, cancel_futures=False):
        for future, _, _ in self.builds:
            future.cancel()


def test_a_build_is_taken_once_it_has_ended_and_a_newer_one_supersedes_it():
    pool = HeldPool()
    builds = BackgroundBuild(lambda: pool)
    assert not builds.pending and builds.take() is None and builds.wait() is None
    builds.submit(math.sqrt, 4.0, tag='first')
    builds.submit(math.sqrt, 9.0, tag='second')
    assert pool.builds[0][0].cancelled() and builds.pending
    assert builds.take() is None  # not ended yet
    pool.finish(1)
    built = builds.take()
    assert (built.tag, built.value, built.error) == ('second', 3.0, None)
    assert not builds.pending and builds.take() is None


def test_a_failed_build_is_taken_with_its_error():
    pool = HeldPool()
    builds = BackgroundBuild(lambda: pool)
    builds.submit(math.sqrt, -1.0, tag='bad')
    pool.finish(0)
    built = builds.take()
    assert built.value is None and isinstance(built.error, ValueError)


def test_builds_run_in_a_worker_process_that_ends_with_close():
    builds = BackgroundBuild(lambda: process_pool(1))
    builds.submit(math.factorial, 20, tag=20)
    built = builds.wait()
    assert (built.tag, built.value) == (20, math.factorial(20))
    processes = list(builds._pool._processes.values())
    assert len(processes) == 1
    builds.close()
    assert builds._pool is None and not any(process.is_alive() for process in processes)
