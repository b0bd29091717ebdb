"""
Several suites on one DDS domain: namespaces keep them apart, and a clash is refused.

The suites run as ``lqrfl run`` processes (this process holds no DDS participant); each
namespaced run, recorded, must hold exactly the states of the offline loop.
"""

from dataclasses import replace
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.control.registry import make_controller
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates, simulate_scenario
from lqrfl_ros.suite.namespaces import (check_namespace, ConflictWatch, LONGEST_NAME,
                                        namespace_arguments)
from lqrfl_ros.suite.params_files import params_file_text
from mcap_ros2.reader import read_ros2_messages
import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
RATES = Rates(physics=1000.0, control=200.0, supervisor=20.0)
DURATION = 2.0
RUN_TIMEOUT = 180.0


def lqrfl(*args, log):
    """Start ``lqrfl`` with ``args``; its output goes to ``log``."""
    return subprocess.Popen([sys.executable, '-m', 'lqrfl_ros.cli.main', *args], cwd=REPO,
                            stdout=log, stderr=subprocess.STDOUT)


def rate_args():
    return ['--control-rate', str(RATES.control), '--supervisor-rate', str(RATES.supervisor),
            '--physics-rate', str(RATES.physics)]


def offline_states(scenario_name, controller):
    """Return the states [q, dq] of the offline loop of ``DURATION`` s."""
    scenario = replace(get_scenario(scenario_name), duration=DURATION)
    control, tuner = make_controller(controller, ArmParams())
    return simulate_scenario(scenario, control, tuner, rates=RATES, tau_max=10.0).x


def recorded_states(path, topic):
    """Return the states [q, dq] on ``topic`` of an MCAP file, one per stamp, in order."""
    first = {}
    for message in read_ros2_messages(str(path)):
        if message.channel.topic == topic:
            msg = message.ros_msg
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            first.setdefault(stamp, list(msg.position) + list(msg.velocity))
    return np.array([first[t] for t in sorted(first)])


def test_namespaces_are_checked_and_put_into_the_arguments():
    assert check_namespace('') == '' and check_namespace('/') == ''
    assert check_namespace('arm_a') == '/arm_a' == check_namespace('/arm_a/')
    assert check_namespace('/cell1/arm_b') == '/cell1/arm_b'
    # '__' (rcl's remapping rules), a trailing newline (a '$' would let it through).
    for bad in ('1arm', 'arm-a', 'a//b', 'arm a', 'a__b', '__', 'arm\n', '/arm_a\n'):
        with pytest.raises(ValueError, match='is not a ROS namespace'):
            check_namespace(bad)
    # As long as ROS takes the suite's longest name under it, and not one character more.
    room = 255 - 8 - len(LONGEST_NAME) - 2  # rcl's limit, the two '/'
    assert check_namespace('a' * room) == '/' + 'a' * room
    for length in (room + 1, 300):
        with pytest.raises(ValueError, match=f'a namespace of {length} characters is too long: '
                                             f'the names of the suite under it would be up to '
                                             f'{length + 2 + len(LONGEST_NAME)} characters'):
            check_namespace('a' * length)
    assert namespace_arguments('') == []
    assert namespace_arguments('/arm_a') == ['-r', '__ns:=/arm_a', '-r', '/clock:=clock']
    text = params_file_text({'plant_sim': {'tau_max': [1.0, 1.0]}, '/**': {'arm.m1': 1.0}},
                            '/arm_a')
    assert set(yaml.safe_load(text)) == {'/arm_a/plant_sim', '/**'}


def test_the_suite_that_came_later_stops():
    first, second = ConflictWatch((100, 'a:1'), grace=1.0), ConflictWatch((200, 'b:2'), grace=1.0)
    assert not first.must_stop(1, now=0.0) and not second.must_stop(1, now=0.0)
    # Both plants in the graph before either announcement: the grace holds.
    assert not first.must_stop(2, now=0.1) and not second.must_stop(2, now=0.1)
    first.announced((200, 'b:2'))
    second.announced((100, 'a:1'))
    second.announced((200, 'b:2'))  # its own announcement, heard back
    assert not first.must_stop(2, now=0.5)
    assert second.must_stop(2, now=0.5)
    # A plant started by hand announces nothing: after the grace the suite stops.
    lonely = ConflictWatch((300, 'c:3'), grace=1.0)
    assert not lonely.must_stop(2, now=0.0) and not lonely.must_stop(2, now=0.9)
    assert lonely.must_stop(2, now=1.1)
    # Alone again before the grace ends: nothing to stop for.
    alone = ConflictWatch((300, 'c:3'), grace=1.0)
    assert not alone.must_stop(2, now=0.0) and not alone.must_stop(1, now=0.5)
    assert not alone.must_stop(2, now=1.2)
    # Before its own plant has started, one plant in the graph is another suite's.
    early = ConflictWatch((300, 'c:3'), grace=1.0)
    assert not early.must_stop(0, now=0.0, mine=0)
    assert not early.must_stop(1, now=0.1, mine=0) and early.must_stop(1, now=1.2, mine=0)


@pytest.mark.slow
def test_two_namespaced_lockstep_suites_run_side_by_side_without_crosstalk(tmp_path):
    # Same scenario, other controllers: a state of one suite reaching the other would show.
    runs = {'arm_a': ('table4', 'lqr_paper'), 'arm_b': ('table4', 'lqrfl_paper')}
    processes = {}
    try:
        for namespace, (scenario, controller) in runs.items():
            log = open(tmp_path / f'{namespace}.log', 'w')
            processes[namespace] = lqrfl(
                'run', '--namespace', namespace, '--scenario', scenario, '--controller',
                controller, '--duration', str(DURATION), '--record',
                str(tmp_path / f'{namespace}.mcap'), *rate_args(), log=log)
        for namespace, process in processes.items():
            assert process.wait(timeout=RUN_TIMEOUT) == 0, (
                tmp_path / f'{namespace}.log').read_text()
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.kill()
                process.wait()
    for namespace, (scenario, controller) in runs.items():
        path = tmp_path / f'{namespace}.mcap'
        assert recorded_states(path, '/joint_states').size == 0  # nothing left the namespace
        states = recorded_states(path, f'/{namespace}/joint_states')
        assert len(states) > 100
        expected = offline_states(scenario, controller)
        np.testing.assert_allclose(states, expected[:len(states)], rtol=0.0, atol=1e-12,
                                   err_msg=namespace)


def monitor_row(view, label):
    """Return the two values of the row ``label`` of a ``lqrfl monitor`` view, or None."""
    for line in view.splitlines():
        if line.startswith(label):
            try:
                return [float(value) for value in line[len(label):].split()]
            except ValueError:
                return None  # a value is missing yet
    return None


def wait_at_rest(process, timeout):
    """
    Return once ``lqrfl monitor`` shows the suite's arm on its target and at rest.

    The time that takes depends on the machine's load (the nodes' start-up, a realtime
    loop that falls behind), so it is observed rather than assumed.
    """
    deadline = time.monotonic() + timeout
    while True:
        assert time.monotonic() < deadline and process.poll() is None, 'the arm never settled'
        view = subprocess.run([sys.executable, '-m', 'lqrfl_ros.cli.main', 'monitor', '--once'],
                              cwd=REPO, capture_output=True, text=True, timeout=timeout).stdout
        error = monitor_row(view, 'error ref-q [deg]')
        rate = monitor_row(view, 'dq [deg/s]')
        if error and rate and max(map(abs, error)) < 0.05 and max(map(abs, rate)) < 0.05:
            return


def recorded_motion(path, since_ns):
    """Return the torque commands and joint angles (deg) logged from ``since_ns`` (UNIX ns)."""
    torques, angles = [], []
    for message in read_ros2_messages(str(path)):
        if message.log_time_ns < since_ns:
            continue
        if message.channel.topic == '/joint_torque_cmd':
            torques.append(list(message.ros_msg.data))
        elif message.channel.topic == '/joint_states':
            angles.append(np.degrees(message.ros_msg.position))
    return np.array(torques), np.array(angles)


@pytest.mark.slow
def test_a_second_suite_in_the_same_namespace_stops_with_one_line(tmp_path):
    first_log = open(tmp_path / 'first.log', 'w')
    first = lqrfl('run', '--mode', 'realtime', '--no-viz', '--record',
                  str(tmp_path / 'first.mcap'), *rate_args(), log=first_log)
    try:
        deadline = time.monotonic() + RUN_TIMEOUT
        while 'running' not in (tmp_path / 'first.log').read_text():
            assert time.monotonic() < deadline and first.poll() is None
            time.sleep(0.2)
        wait_at_rest(first, RUN_TIMEOUT)
        at_rest = time.time_ns()
        second = subprocess.run([sys.executable, '-m', 'lqrfl_ros.cli.main', 'run',
                                 '--duration', '30', *rate_args()], cwd=REPO,
                                capture_output=True, text=True, timeout=RUN_TIMEOUT,
                                env={**os.environ})
        assert second.returncode == 2, second.stderr
        errors = [line for line in second.stderr.splitlines() if 'error:' in line]
        assert len(errors) == 1, second.stderr
        assert 'another plant_sim runs in namespace' in errors[0]
        assert '--namespace' in errors[0] and 'ROS_DOMAIN_ID' in errors[0]
        assert first.poll() is None  # the suite that was there first runs on
    finally:
        first.send_signal(signal.SIGINT)
        try:
            first.wait(timeout=30)
        except subprocess.TimeoutExpired:
            first.kill()
            first.wait()
    # The second suite stopped before it sent anything: the first arm stayed at rest (no
    # state of another arm, no torque of another controller reached it).
    torques, angles = recorded_motion(tmp_path / 'first.mcap', at_rest)
    assert len(torques) > 100 and len(angles) > 100
    # The arm may still be settling, smoothly: no step between two torques (the disturbance
    # was 1.45 N m) or two states (it moved 2.4 deg).
    assert np.abs(np.diff(torques, axis=0)).max() < 0.01  # N m
    assert np.abs(np.diff(angles, axis=0)).max() < 0.01  # deg
