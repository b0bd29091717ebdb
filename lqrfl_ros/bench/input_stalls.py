"""
What the largest accepted inputs cost the thread of a 1 kHz loop, built there or elsewhere.

``python -m lqrfl_ros.bench.input_stalls --json PATH`` times the largest rule base the
bounds accept and a JointTrajectory of the most points: the check the node's callback
still does, the build the worker does, and how late a 1 kHz loop in this thread gets
while the build runs in this thread, in another thread, and in a worker process
(``core/background.py``). Each lateness figure is the median over ``repeats`` builds of
the largest lateness of any loop step during one build, beside the same loop idle.
"""

import argparse
import json
import platform
import statistics
import tempfile
import threading
import time

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.background import BackgroundBuild, worker_pool
from lqrfl_ros.core.config_paths import config_path, read_yaml_file
from lqrfl_ros.core.fuzzy.rule_base import load_rule_base, MAX_OVERLAP, MAX_SETS
from lqrfl_ros.core.fuzzy.tables import inference_tables
from lqrfl_ros.core.reference.feasibility import MotionLimits
from lqrfl_ros.core.reference.joint_trajectory import JointLimits
from lqrfl_ros.nodes.ik_trajectory import received_joint_trajectory
from lqrfl_ros.ros.cdr import MAX_POINTS
import numpy as np
import yaml

LOOP_PERIOD = 1e-3


def deepest_sets(lo, hi):
    """Return :data:`MAX_SETS` trapezoids on ``[lo, hi]``, :data:`MAX_OVERLAP` at a point."""
    grid = np.linspace(lo, hi, MAX_SETS + MAX_OVERLAP).tolist()
    return {f'S{k}': {'shape': 'trap', 'points': grid[k:k + 4]} for k in range(MAX_SETS)}


def largest_rule_base():
    """
    Return the largest rule base the bounds accept, as a mapping (the paper's ranges).

    Every variable has the most sets, as many overlapping at one point as may, and every
    cell of the input plane has a rule (seeded consequents).
    """
    data = read_yaml_file(config_path('fuzzy.yaml'))
    for variable in (*data['inputs'].values(), *data['outputs'].values()):
        variable['sets'] = deepest_sets(*variable['range'])
    names = list(deepest_sets(0.0, 1.0))
    rng = np.random.default_rng(26)
    data['rules'] = {e: {de: ' '.join(rng.choice(names, 4)) + ' / ' + rng.choice(names)
                         for de in names} for e in names}
    return data


def largest_joint_trajectory(seconds=100.0):
    """Return serialized bytes of a followable quintic JointTrajectory of the most points."""
    from builtin_interfaces.msg import Duration
    from rclpy.serialization import serialize_message
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    points = []
    for k in range(MAX_POINTS):
        t = seconds * (k + 1) / MAX_POINTS
        rates = [0.0, 0.0] if k == MAX_POINTS - 1 else [0.05, -0.03]
        sec, nanosec = divmod(int(t * 1e9), 1_000_000_000)
        points.append(JointTrajectoryPoint(
            positions=[0.5 * np.sin(t / 10.0), 0.3 * np.cos(t / 10.0)], velocities=rates,
            accelerations=rates, time_from_start=Duration(sec=sec, nanosec=nanosec)))
    return serialize_message(JointTrajectory(joint_names=['joint1', 'joint2'], points=points))


def median_ms(call, repeats):
    """Return the median wall time (ms) of ``call()`` over ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def loop_lateness_ms(start, done, steps=200):
    """
    Return the largest lateness (ms) of a 1 kHz loop in this thread from ``start()`` on.

    The loop runs until ``done()`` holds or ``steps`` periods pass; each step sleeps to its
    deadline and its lateness is how long after the deadline it woke.
    """
    origin = time.perf_counter()
    start()
    late = 0.0
    for k in range(1, steps + 1):
        deadline = origin + k * LOOP_PERIOD
        while time.perf_counter() < deadline:
            time.sleep(LOOP_PERIOD / 10)
        late = max(late, time.perf_counter() - deadline)
        if done():
            break
    return late * 1e3


def lateness(build, repeats):
    """
    Return how late the loop gets with the build in each place, and what the process costs.

    The first of the three maps idle, inline, thread and process to the median lateness
    (ms); the second is the median time (ms) the caller spends handing the build to the
    process, the third the time (ms) it spent starting the process (once per node).
    """
    builds = BackgroundBuild(worker_pool)
    start = time.perf_counter()
    builds.start()
    started = time.perf_counter() - start
    builds.submit(build)
    builds.wait()  # the worker's imports done: builds alone are timed
    threads, submits = [], []

    def in_thread():
        threads.append(threading.Thread(target=build))
        threads[-1].start()

    def in_process():
        start = time.perf_counter()
        builds.submit(build)
        submits.append(time.perf_counter() - start)

    ways = {'idle': (lambda: None, lambda: True),
            'inline': (build, lambda: True),
            'thread': (in_thread, lambda: not threads[-1].is_alive()),
            'process': (in_process, lambda: builds.take() is not None)}
    figures = {name: [] for name in ways}
    for _ in range(repeats):
        for name, (start, done) in ways.items():
            figures[name].append(loop_lateness_ms(start, done))
    builds.close()
    return ({name: statistics.median(values) for name, values in figures.items()},
            statistics.median(submits) * 1e3, started * 1e3)


class _RuleBaseBuild:
    """The worker's part of a rule-base change: the tables of a checked rule base."""

    def __init__(self, path):
        self.rule_base = load_rule_base(path)

    def __call__(self):
        return inference_tables(self.rule_base)


class _TrajectoryBuild:
    """The worker's part of a received JointTrajectory: read, build and check it."""

    def __init__(self):
        self.data = largest_joint_trajectory()
        self.start = (np.zeros(2), np.zeros(2), np.zeros(2))
        self.context = {'start_ns': 0, 'now_ns': 0, 'params': ArmParams(),
                        'limits': JointLimits(np.radians([-180.0] * 2),
                                              np.radians([180.0] * 2)),
                        'joint_names': ('joint1', 'joint2'), 'elbow': 'up',
                        'motion': MotionLimits(20.0, [10.0, 10.0])}

    def __call__(self):
        return received_joint_trajectory(self.data, self.start, self.context)


def measure(repeats=15):
    """Return the figures (see the module docstring) as a JSON-ready dict."""
    with tempfile.TemporaryDirectory() as directory:
        path = f'{directory}/largest.yaml'
        with open(path, 'w') as stream:
            yaml.safe_dump(largest_rule_base(), stream)
        rule_base = _RuleBaseBuild(path)
        late, submit, started = lateness(rule_base, repeats)
        figures = {'rule_base': {
            'file_bytes': len(open(path, 'rb').read()),
            'check_ms': median_ms(lambda: load_rule_base(path), repeats),
            'build_ms': median_ms(rule_base, repeats), 'submit_ms': submit,
            'pool_start_ms': started, 'loop_lateness_ms': late}}
    trajectory = _TrajectoryBuild()
    late, submit, started = lateness(trajectory, repeats)
    figures['joint_trajectory'] = {
        'points': MAX_POINTS, 'message_bytes': len(trajectory.data),
        'build_ms': median_ms(trajectory, repeats), 'submit_ms': submit,
        'pool_start_ms': started, 'loop_lateness_ms': late}
    figures['machine'] = {'python': platform.python_version(), 'machine': platform.machine(),
                          'when_utc': time.strftime('%Y-%m-%d %H:%M', time.gmtime())}
    return figures


def main(argv=None):
    """Measure and print the figures; ``--json PATH`` writes them too."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--json', metavar='PATH', help='write the figures as JSON')
    parser.add_argument('--repeats', type=int, default=15, help='builds per figure')
    args = parser.parse_args(argv)
    figures = measure(args.repeats)
    text = json.dumps(figures, indent=2)
    print(text)
    if args.json:
        with open(args.json, 'w') as stream:
            stream.write(text + '\n')
    return 0


if __name__ == '__main__':
    # The builds go to the worker pickled by module name: this module's, not __main__'s.
    from lqrfl_ros.bench.input_stalls import main as module_main
    raise SystemExit(module_main())
