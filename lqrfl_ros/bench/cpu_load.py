"""
Processor time of the suite's realtime loop at 1 kHz, and several suites at once.

Each suite runs as ``lqrfl run --mode realtime --scenario circle --no-viz --duration S``
would, in a child process of its own (``python -m lqrfl_ros.bench.ros_loop``): one process,
every node on one executor, the probe recording every state and reference, the tracking
metrics rebuilt from them at the end. Its processor time is the child's (user + system,
``wait4``). A process's start-up (imports, discovery, building the nodes) costs the same
however long it runs, so the suite's cost per second of loop is the difference between
two runs of different lengths, divided by the difference of the lengths.
"""

import json
import os
import subprocess
import sys
import tempfile
import time

# The plant seconds each suite of a fleet runs before the seconds its figures cover: the
# suites start at once, and each one's start-up (a few CPU-seconds) loads the others' loops.
FLEET_SETTLE_S = 10.0
# The loops timed: one suite as above, and the bare rclpy pair (bench/bare_loop.py) in one
# process.
SUITE, BARE_PAIR = 'lqrfl_ros.bench.ros_loop', 'lqrfl_ros.bench.bare_loop'


class RunLengthError(ValueError):
    """Two run lengths that do not make a difference to measure."""


def check_run_lengths(seconds):
    """Return the two run lengths ``seconds`` as floats, shorter first, or raise."""
    from lqrfl_ros.bench.ros_loop import check_run_seconds
    lengths = sorted(float(value) for value in seconds)
    if len(lengths) != 2 or not lengths[1] > lengths[0]:
        raise RunLengthError(f'the processor time per second of loop needs two different run '
                             f'lengths, got {list(seconds)}')
    check_run_seconds(lengths[0])
    return tuple(lengths)


def _start(module, *arguments):
    """Start ``python -m module arguments`` with its output in a file; return both."""
    output = tempfile.TemporaryFile(mode='w+')
    child = subprocess.Popen([sys.executable, '-m', module, *arguments], stdout=output)
    return child, output


def _finish(child, output, start):
    """
    Wait for ``child``; return its printed JSON with its CPU and wall seconds.

    The CPU seconds are the child's and those of its own children it waited for.
    """
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.monotonic() - start
    child.returncode = os.waitstatus_to_exitcode(status)
    output.seek(0)
    text = output.read()
    output.close()
    if child.returncode != 0:
        raise RuntimeError(f'{" ".join(child.args)} failed (exit {child.returncode})')
    return {**json.loads(text.strip().splitlines()[-1]),
            'cpu_s': usage.ru_utime + usage.ru_stime, 'process_wall_s': wall}


def _timed(module, *arguments):
    start = time.monotonic()
    return _finish(*_start(module, *arguments), start)


def cpu_cores(loop, seconds=(10.0, 30.0)):
    """
    Return the processor time per second of loop (cores) of ``loop``: SUITE or BARE_PAIR.

    ``seconds``: the two run lengths (s of loop). ``runs`` holds each run's loop timing
    (served share, latency, the states timed), CPU and wall seconds; ``cpu_ms_per_state``
    is the same difference per state timed.
    """
    lengths = check_run_lengths(seconds)
    runs = [_timed(loop, '--seconds', str(length)) for length in lengths]
    extra_cpu = runs[1]['cpu_s'] - runs[0]['cpu_s']
    extra_states = runs[1]['states'] - runs[0]['states']
    return {'cpu_cores': extra_cpu / (lengths[1] - lengths[0]),
            # A loop that falls behind skips ticks, and then costs less per second than it
            # would at 1 kHz; per state it does not.
            'cpu_ms_per_state': 1e3 * extra_cpu / extra_states if extra_states > 0 else None,
            'seconds': list(lengths), 'cpu_s': [run['cpu_s'] for run in runs], 'runs': runs}


def fleet(size, seconds, settle=FLEET_SETTLE_S):
    """
    Run ``size`` recording suites at once, each in its namespace and process; return each.

    Each returns its plant's loop timing over its last ``seconds`` of loop, after
    ``settle`` seconds in which the others start up too, and its CPU seconds (start-up
    included).
    """
    start = time.monotonic()
    children = [_start(SUITE, '--seconds', str(seconds), '--settle',
                       str(settle), '--namespace', f'/fleet_{index}')
                for index in range(size)]
    return [{**_finish(child, output, start), 'namespace': f'/fleet_{index}'}
            for index, (child, output) in enumerate(children)]
