"""Worker processes and BLAS threads: one OpenBLAS thread, pools that start loaded."""

import ast
import os
from pathlib import Path
import subprocess
import sys

from lqrfl_ros.analysis.workers import PRELOAD
import pytest

REPO = Path(__file__).resolve().parents[1]
THREAD_VARIABLES = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS')
# The thread count of each OpenBLAS loaded (numpy's, and scipy's where it ships its own).
OPENBLAS_THREADS = ("[i['num_threads'] for i in __import__('threadpoolctl').threadpool_info() "
                    "if i['internal_api'] == 'openblas']")


def fresh_output(program, **environ):
    """Return the printed values of ``program`` run by a fresh interpreter with ``environ``."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    env.update(environ)
    result = subprocess.run([sys.executable, '-c', program], cwd=REPO, env=env,
                            capture_output=True, text=True, timeout=120, check=True)
    return [ast.literal_eval(line) for line in result.stdout.splitlines()]


def blas_after_import(**environ):
    """Return ``OPENBLAS_NUM_THREADS`` and the OpenBLAS thread counts after the import."""
    return fresh_output('import os, lqrfl_ros, numpy\n'
                        "print(repr(os.environ.get('OPENBLAS_NUM_THREADS')))\n"
                        f'print({OPENBLAS_THREADS})\n', **environ)


def test_importing_the_package_makes_openblas_single_threaded():
    assert blas_after_import() == ['1', [1]]


@pytest.mark.parametrize('name', THREAD_VARIABLES)
def test_a_thread_count_the_user_chose_is_kept(name):
    variable, threads = blas_after_import(**{name: '2'})
    assert threads == [2]
    assert variable == ('2' if name == 'OPENBLAS_NUM_THREADS' else None)


def test_pool_workers_start_with_the_simulation_stack_and_one_blas_thread():
    # In a fresh process: the forkserver is one per process, started by its first pool (or
    # by dask's), and a test process may have started it before. ``eval`` is a builtin, so
    # the jobs bring no module of their own into the worker.
    modules, threads = fresh_output(
        'from lqrfl_ros.analysis.workers import process_pool\n'
        'with process_pool(1) as pool:\n'
        "    print(pool.submit(eval, \"sorted(__import__('sys').modules)\").result())\n"
        f'    print(pool.submit(eval, {OPENBLAS_THREADS!r}).result())\n')
    assert set(PRELOAD) <= set(modules)
    assert 'numpy' in modules and 'scipy.linalg' in modules
    assert 'rclpy' not in modules
    assert threads and set(threads) == {1}
