"""Worker processes: one OpenBLAS thread, pools that start loaded and die with the command."""

import ast
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from lqrfl_ros.analysis.workers import PRELOAD
import pytest
import yaml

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


def session_processes(session):
    """Return ``{pid: (ppid, command line)}`` of the live processes of ``session``."""
    found = {}
    for entry in Path('/proc').iterdir():
        try:
            stat = (entry / 'stat').read_text()
            command = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
        except (OSError, ValueError):
            continue
        # pid (comm) state ppid pgrp session ...: comm may hold spaces and parentheses.
        fields = stat.rpartition(')')[2].split()
        if fields[0] != 'Z' and int(fields[3]) == session:
            found[int(entry.name)] = (int(fields[1]), command)
    return found


def pool_workers(processes):
    """Return the pids of ``processes`` that a multiprocessing forkserver forked."""
    servers = {pid for pid, (_, command) in processes.items()
               if 'multiprocessing.forkserver' in command}
    return [pid for pid, (ppid, _) in processes.items() if ppid in servers]


def tune_file(tmp_path):
    """Write a tuning file of two studies that run for minutes; return its path."""
    data = yaml.safe_load((REPO / 'config/tuning/default.yaml').read_text())
    data.update(campaign=str(REPO / 'config/robustness/default.yaml'), trials=1000, seeds=[0],
                controllers=['lqr_paper', 'lqrfl_paper'])
    path = tmp_path / 'tune.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


# Each command with a pool, at a size that keeps its workers busy for minutes.
POOL_COMMANDS = {
    'tune': lambda tmp: ['tune', '--config', str(tune_file(tmp)), '--workers', '2', '--quiet'],
    'robustness': lambda tmp: ['robustness', '--samples', '20000', '--workers', '2',
                               '--quiet'],
    'experiment': lambda tmp: ['experiment', '--jobs', '2'],
    'score': lambda tmp: ['score', '--workers', '2', '--no-realtime', '--quiet'],
    'bench': lambda tmp: ['bench', '--skip-ros', '--skfuzzy-calls', '1', '--offline-repeats',
                          '1', '--reference-seconds', '0.01', '--batch-seconds', '600'],
}
# Generous bounds for a loaded machine: the pool to start, then every process to be gone.
POOL_START_TIMEOUT = 300.0
GONE_TIMEOUT = 60.0


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(POOL_COMMANDS))
def test_kill_9_of_a_command_leaves_none_of_its_processes(tmp_path, name):
    arguments = POOL_COMMANDS[name](tmp_path)
    if name != 'bench':
        arguments += ['--out', str(tmp_path / 'out')]
    command = subprocess.Popen([sys.executable, '-m', 'lqrfl_ros.cli.main'] + arguments,
                               cwd=tmp_path, start_new_session=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + POOL_START_TIMEOUT
        while not pool_workers(session_processes(command.pid)):
            assert command.poll() is None, f'lqrfl {name} ended before its pool started'
            assert time.monotonic() < deadline, f'no pool worker in {POOL_START_TIMEOUT} s'
            time.sleep(0.2)
        os.kill(command.pid, signal.SIGKILL)
        command.wait()
        killed = time.monotonic()
        left = session_processes(command.pid)
        while left and time.monotonic() < killed + GONE_TIMEOUT:
            time.sleep(0.1)
            left = session_processes(command.pid)
        assert not left, f'left {GONE_TIMEOUT} s after kill -9: {left}'
        print(f'lqrfl {name}: every process gone {time.monotonic() - killed:.2f} s after kill -9')
    finally:
        try:
            os.killpg(command.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
