"""Builds off the caller's thread (core/background.py): supersession, failure, the end."""

from concurrent.futures import Future
import math
import os
import subprocess
import sys
import time

from lqrfl_ros.core.background import BackgroundBuild, preload, worker_pool


class HeldPool:
    """A pool whose builds run only when the test says so: ``finish`` runs the k-th."""

    def __init__(self):
        self.builds = []

    def submit(self, function, *args):
        future = Future()
        if function is preload:
            # What start() sends to spawn the worker: not a build.
            future.set_result(function(*args))
            return future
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
    builds = BackgroundBuild(worker_pool)
    builds.submit(math.factorial, 20, tag=20)
    built = builds.wait()
    assert (built.tag, built.value) == (20, math.factorial(20))
    processes = list(builds._pool._processes.values())
    assert len(processes) == 1
    builds.close()
    assert builds._pool is None and not any(process.is_alive() for process in processes)


KILLED_PARENT = """
import math, sys, time
from lqrfl_ros.core.background import BackgroundBuild, preload, worker_pool
if __name__ == '__main__':
    builds = BackgroundBuild(worker_pool)
    builds.start()
    builds.submit(math.factorial, 5)
    builds.wait()
    print(*builds._pool._processes, flush=True)
    time.sleep(60)
"""


def test_the_worker_dies_with_its_process_even_by_kill_9(tmp_path):
    script = tmp_path / 'parent.py'
    script.write_text(KILLED_PARENT)
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        worker = int(parent.stdout.readline())
        assert os.path.exists(f'/proc/{worker}')
    finally:
        parent.kill()
        parent.wait(timeout=30)
    deadline = time.monotonic() + 30.0
    while alive(worker) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(worker)


def alive(pid):
    """Return whether process ``pid`` runs (a zombie awaiting its reaper does not)."""
    try:
        with open(f'/proc/{pid}/stat') as stat:
            return stat.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False
