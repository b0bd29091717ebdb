"""
Node inputs a careless or hostile user sends.

Bytes that are not a message, messages too big to handle, the log lines they would make,
trajectory parameters not in use, and references no arm can follow
(doc/failure_behaviour.md).
"""

import math
import os
import struct
import subprocess
import sys

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PointStamped
from lqrfl_ros.bench.input_stalls import largest_rule_base
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.background import BackgroundBuild
from lqrfl_ros.core.fuzzy.inference import FuzzyTuner, paper_tuner
from lqrfl_ros.core.fuzzy.rule_base import load_rule_base
from lqrfl_ros.core.reference.feasibility import check_followable, MotionLimits
from lqrfl_ros.core.sim.scenarios import load_scenarios
from lqrfl_ros.nodes.fuzzy_supervisor import FuzzySupervisorNode
from lqrfl_ros.nodes.ik_trajectory import IkTrajectoryNode
from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.log_limit import LogLimiter, MAX_LINE_CHARS
from lqrfl_ros.ros.parameters import StartupError
from lqrfl_ros.ros.qos import LATCHED_QOS
from nav_msgs.msg import Path
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from test_background import HeldPool
from test_fuzzy import write_yaml
from test_nodes import state_msg
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def with_bad_sequence_size(msg, offset):
    """Return ``msg`` serialized, with the uint32 at ``offset`` (a sequence size) made huge."""
    data = bytearray(serialize_message(msg))
    data[offset:offset + 4] = struct.pack('<I', 10 ** 8)
    return bytes(data)


def trajectory(names, count, seconds=1.0):
    """Return a positions-only JointTrajectory of ``count`` points to (0.1, 0.2) rad."""
    def duration(k):
        # A Duration's nanosec is under a second (a larger one is refused as no time).
        sec, nanosec = divmod(int(seconds * (k + 1) / count * 1e9), 1_000_000_000)
        return Duration(sec=sec, nanosec=nanosec)
    return JointTrajectory(joint_names=names, points=[JointTrajectoryPoint(
        positions=[0.1, 0.2] + [0.0] * (len(names) - 2), time_from_start=duration(k))
        for k in range(count)])


def test_a_flood_of_new_reasons_is_limited_per_kind():
    """Reasons that are all new (random names in them) still give a few lines per kind."""
    now = [0.0]
    limiter = LogLimiter(period=5.0, clock=lambda: now[0], per_kind=3)
    lines = [limiter.line('refused joint_state', f'joint names {name!r}') for name in
             ('a', 'b', 'c', 'd', 'e', 'f')]
    assert [line is not None for line in lines] == [True] * 3 + [False] * 3
    assert limiter.line('refused reference', 'joint names x') is not None  # another kind
    now[0] = 5.0
    line = limiter.line('refused joint_state', 'joint names g')
    assert line.endswith('(3 more like it in the last 5 s were not logged)')
    # Keys older than a period are forgotten: the limiter holds one period's worth.
    now[0] = 100.0
    assert limiter.line('refused joint_state', 'joint names h') is not None
    assert len(limiter._last) == 1


def test_a_line_quoting_a_whole_message_is_cut():
    limiter = LogLimiter()
    line = limiter.line('refused joint_state', f"joint names {['j'] * 200_000}")
    assert len(line) <= MAX_LINE_CHARS + 50
    assert line.endswith(f'(cut, {12 + 5 * 200_000} characters in all)')


@pytest.mark.ros
@pytest.mark.slow
def test_garbled_and_huge_trajectories_are_refused_in_few_short_lines(ros, tmp_path):
    """
    ik_trajectory under a flood of garbled and oversized trajectories and paths.

    Bytes whose sequence sizes run past the end were printed once each by the message
    type support (``sequence size exceeds remaining buffer``); a trajectory of 100 000
    points or 40 000 joint names was decoded whole, and quoted whole in the log.
    Now each is refused by its size or as not a whole message, in a few short lines, and
    a sane trajectory afterwards is followed.
    """
    log_path = tmp_path / 'ik.log'
    with open(log_path, 'w') as log:
        process = subprocess.Popen([sys.executable, '-m', NODES['ik_trajectory'].module],
                                   cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    try:
        trajectories = ros.publisher(JointTrajectory, '/ik_trajectory/joint_trajectory')
        paths = ros.publisher(Path, '/ik_trajectory/cartesian_path')
        references = ros.inbox(JointState, '/desired_joint_states')
        assert ros.wait_matched(trajectories, paths, references.subscription, timeout=60.0)
        # joint_names is the first sequence after the header (stamp, frame_id '') at 20.
        garbled = with_bad_sequence_size(trajectory(['joint1', 'joint2'], 1), 20)
        garbled_path = with_bad_sequence_size(Path(), 20)
        huge = serialize_message(trajectory(['joint1', 'joint2'], 100_000, seconds=100.0))
        many_names = serialize_message(trajectory([f'joint{k}' for k in range(40_000)], 1))
        for k in range(200):
            trajectories.publish(garbled)
            paths.publish(garbled_path)
            if k % 20 == 0:
                trajectories.publish(huge)
                trajectories.publish(many_names)
            ros.spin_for(0.005)
        ros.spin_for(1.0)
        assert process.poll() is None
        # Then a sane one (joints in another order): followed to its end.
        sane = trajectory(['joint2', 'joint1'], 10, seconds=2.0)
        step_target = np.array(references.latest.position)
        assert ros.publish_until(trajectories, sane, lambda: not np.allclose(
            references.latest.position, step_target, atol=1e-9), timeout=60.0)
        assert ros.spin_until(lambda: np.allclose(references.latest.position, [0.2, 0.1],
                                                  atol=1e-9), timeout=60.0)
    finally:
        process.send_signal(2)
        process.wait(timeout=30)
    lines = [line for line in log_path.read_text().splitlines() if line.strip()]
    assert not any('sequence size exceeds' in line for line in lines), lines[:5]
    assert all(len(line) <= MAX_LINE_CHARS + 200 for line in lines), max(map(len, lines))
    refusals = [line for line in lines if 'refused' in line]
    assert any('bytes, at most' in line for line in refusals), refusals
    # Four kinds of refusal at most three lines each per 5 s (the flood lasts a few s).
    assert len(refusals) <= 2 * 3 * 4, refusals


@pytest.mark.ros
@pytest.mark.parametrize('name, value', [
    ('center', [math.nan, 0.3]), ('center', [0.3, math.inf]), ('points', []),
    ('segment_durations', [math.inf]), ('waypoints_deg', []), ('p_goal', [0.4]),
])
def test_parameters_of_trajectories_not_in_use_are_checked_too(ros, name, value):
    """The step is in force; the circle's, the waypoints' and the line's values still count."""
    # rclpy cannot tell the type of an empty list: say it.
    parameter = Parameter(name, Parameter.Type.DOUBLE_ARRAY, value)
    node = ros.add(IkTrajectoryNode())
    assert node.get_parameter('trajectory').value == 'step'
    result = node.set_parameters([parameter])[0]
    assert not result.successful and 'not in use' in result.reason, result.reason
    # At start-up too (an empty override reaches the node as a byte array: refused as such).
    with pytest.raises(StartupError, match='not in use' if value else 'BYTE_ARRAY'):
        IkTrajectoryNode(parameter_overrides=[parameter])


@pytest.mark.ros
def test_where_an_unused_path_lies_is_left_to_when_it_is_chosen(ros):
    node = ros.add(IkTrajectoryNode())
    assert node.set_parameters([Parameter('p_goal', value=[5.0, 5.0])])[0].successful
    result = node.set_parameters([Parameter('trajectory', value='line')])[0]
    assert not result.successful and 'not trackable' in result.reason, result.reason


@pytest.mark.ros
@pytest.mark.parametrize('changes, needs', [
    ({'trajectory': 'circle', 'period': 0.001}, 'needs speed'),
    ({'trajectory': 'quintic', 'duration': 0.01}, 'needs'),
    ({'trajectory': 'circle', 'period': 4.0, 'tau_max': [0.01, 0.01]}, 'needs torque'),
    ({'trajectory': 'circle', 'period': 4.0, 'max_joint_speed': 0.1}, 'needs speed'),
])
def test_a_reference_the_arm_cannot_follow_is_refused(ros, changes, needs):
    """A circle of 1 ms (within its range) wound the arm up to hundreds of rad/s."""
    node = ros.add(IkTrajectoryNode())
    result = node.set_parameters_atomically([Parameter(k, value=v) for k, v in changes.items()])
    assert not result.successful and 'cannot follow' in result.reason, result.reason
    assert needs in result.reason
    assert node.get_parameter('trajectory').value == 'step'


@pytest.mark.ros
def test_a_joint_trajectory_or_retarget_the_arm_cannot_follow_is_refused(ros):
    node = ros.add(IkTrajectoryNode(parameter_overrides=[Parameter('retarget_duration',
                                                                   value=0.01)]))
    node._on_joint_trajectory(serialize_message(trajectory(['joint1', 'joint2'], 1,
                                                           seconds=0.001)))
    # Refused once its build in the worker process has ended.
    assert ros.spin_until(lambda: node.health.counters.get('refused_joint_trajectory') == 1)
    target = PointStamped()
    target.point.x, target.point.y = 0.3, 0.3
    node._on_target(target)
    assert node.health.counters['refused_target_point'] == 1
    # The shipped scenarios' references are all followable by the paper's arm.
    for scenario in load_scenarios().values():
        check_followable(scenario.reference(ArmParams()), ArmParams(),
                         MotionLimits(node.get_parameter('max_joint_speed').value,
                                      node.get_parameter('tau_max').value))


@pytest.mark.ros
def test_the_supervisor_refuses_a_rule_base_that_is_no_file_and_keeps_its_own(ros, tmp_path):
    """``rule_base: /dev/zero`` hung the suite and filled the memory."""
    node = ros.add(FuzzySupervisorNode())
    tuner = node._tuner
    fifo = tmp_path / 'fifo'
    os.mkfifo(fifo)
    for path in ('/dev/zero', str(fifo), str(tmp_path)):
        result = node.set_parameters([Parameter('rule_base', value=path)])[0]
        assert not result.successful and 'not a regular file' in result.reason, result.reason
    assert node._tuner is tuner and node.get_parameter('rule_base').value == ''


def supervise(ros, publishers, e, de, until):
    """Publish a state and a reference of tracking error ``(e, de)`` until ``until()``."""
    states, references = publishers
    q, dq = np.array([0.1, 0.2]), np.array([0.3, -0.1])

    def send():
        t = ros.probe.get_clock().now().nanoseconds * 1e-9
        references.publish(state_msg(t, q + e, dq + de))
        return state_msg(t, q, dq)
    return ros.publish_until(states, send, until, period=0.01)


@pytest.mark.ros
def test_a_new_rule_base_builds_while_the_supervisor_goes_on_with_the_old_one(ros, tmp_path):
    """
    The callback answers before the build; weights go on meanwhile; then the new tuner.

    The builds are held until the test runs them, so what the node does while one is
    pending is seen whatever the machine's speed: it keeps evaluating the rule base in
    force, a newer change supersedes a pending one, a failed build keeps the old tuner,
    and a finished one is in force from the next tick on.
    """
    path = str(write_yaml(tmp_path, largest_rule_base()))
    node = ros.add(FuzzySupervisorNode())
    pool = HeldPool()
    node._builds = BackgroundBuild(lambda: pool)
    publishers = (ros.publisher(JointState, topics.JOINT_STATES),
                  ros.publisher(JointState, topics.DESIRED_JOINT_STATES))
    weights = ros.inbox(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
    assert ros.wait_matched(*publishers)
    e, de = np.array([0.3, -0.1]), np.array([-0.2, 0.4])
    paper = np.append(*paper_tuner().weights_for_joints(e, de))
    largest = FuzzyTuner(load_rule_base(path))
    new = np.append(*largest.weights_for_joints(e, de))
    assert not np.allclose(paper, new, rtol=0.0, atol=1e-3)
    old_tuner = node._tuner

    for k, (value, error) in enumerate(((path, RuntimeError('worker died')), ('', None))):
        assert node.set_parameters([Parameter('rule_base', value=path)])[0].successful
        assert node.set_parameters([Parameter('rule_base', value=value)])[0].successful
        # The first of the two is superseded before it ran.
        assert pool.builds[2 * k][0].cancelled() and not pool.builds[2 * k + 1][0].done()
        published = node.updates_published
        assert supervise(ros, publishers, e, de, lambda: node.updates_published >= published + 5)
        assert_allclose(weights.latest.data, paper, rtol=0.0, atol=1e-12)
        pool.finish(2 * k + 1, error)
        assert ros.spin_until(lambda: not node._builds.pending)
        # A failed build leaves the tuner in force; a finished one (the paper's) replaces it.
        assert (node._tuner is old_tuner) == (error is not None)
    assert node.health.counters['rule_base_build_failed'] == 1

    assert node.set_parameters([Parameter('rule_base', value=path)])[0].successful
    assert node.get_parameter('rule_base').value == path
    assert node.health.values['rule_base'] == 'config/fuzzy.yaml'
    pool.finish(-1)
    assert supervise(ros, publishers, e, de, lambda: np.allclose(
        weights.latest.data, new, rtol=0.0, atol=1e-12))
    assert node.health.values['rule_base'] == path


@pytest.mark.ros
def test_in_lockstep_the_evaluation_after_a_rule_base_change_uses_it(ros, tmp_path):
    """The supervisor waits for the build (in its worker process) at its next evaluation."""
    path = str(write_yaml(tmp_path, largest_rule_base()))
    node = ros.add(FuzzySupervisorNode(parameter_overrides=[
        Parameter('mode', value='lockstep'), Parameter('use_sim_time', value=True)]))
    states = ros.publisher(JointState, topics.JOINT_STATES)
    references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
    weights = ros.inbox(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
    assert ros.wait_matched(states, references)
    q, dq = np.array([0.1, 0.2]), np.array([0.3, -0.1])
    e, de = np.array([0.3, -0.1]), np.array([-0.2, 0.4])
    expected = [np.append(*tuner.weights_for_joints(e, de))
                for tuner in (paper_tuner(), FuzzyTuner(load_rule_base(path)))]
    for k, step in enumerate((0.01, 0.02)):
        if k == 1:
            assert node.set_parameters([Parameter('rule_base', value=path)])[0].successful
            assert node._builds.pending

        def send(step=step):
            references.publish(state_msg(step, q + e, dq + de))
            return state_msg(step, q, dq)
        assert ros.publish_until(states, send, lambda: len(weights) == k + 1, timeout=60.0)
        assert_allclose(weights.latest.data, expected[k], rtol=0.0, atol=1e-12)
    pid = node._builds._pool._processes
    assert len(pid) == 1
    ros.executor.remove_node(node)
    node.destroy_node()
    ros.nodes.remove(node)
    # Nothing is left behind: the worker process has ended with the node.
    assert node._builds._pool is None and not any(
        process.is_alive() for process in pid.values())


@pytest.mark.ros
def test_the_largest_trajectory_builds_while_the_references_go_on(ros):
    """
    A JointTrajectory of 1000 points: the callback returns before its build, references go on.

    The build is held until the test runs it, so what the node does meanwhile is seen
    whatever the machine's speed: it keeps publishing the reference in force; a newer
    trajectory supersedes one still building; the one built is then followed.
    """
    node = ros.add(IkTrajectoryNode())
    pool = HeldPool()
    node._builds = BackgroundBuild(lambda: pool)
    references = ros.inbox(JointState, topics.DESIRED_JOINT_STATES)
    assert ros.spin_until(lambda: len(references) >= 1)
    step = np.radians([75.0, 45.0])
    largest = serialize_message(trajectory(['joint1', 'joint2'], 1000, seconds=100.0))
    node._on_joint_trajectory(largest)
    node._on_joint_trajectory(largest)
    assert pool.builds[0][0].cancelled() and not pool.builds[1][0].done()
    assert node.health.counters['superseded_joint_trajectory'] == 1
    seen = len(references)
    assert ros.spin_until(lambda: len(references) >= seen + 5)
    assert all(np.allclose(msg.position, step, atol=1e-12) for msg in references[seen:])
    pool.finish(1)
    assert ros.spin_until(lambda: np.allclose(references.latest.position, [0.1, 0.2],
                                              atol=1e-12))
    assert not any(key.startswith('refused') for key in node.health.counters)


@pytest.mark.ros
def test_in_lockstep_the_reference_after_a_trajectory_follows_it(ros):
    """The next state's reference waits for the build (in the worker process): exact."""
    from lqrfl_ros.core.reference.joint_trajectory import (build_joint_trajectory,
                                                           JointLimits, TrajectoryPoint)
    from test_nodes import LockstepIk
    ik = LockstepIk(ros, q_target_deg=[10.0, 20.0])
    start = ik.reference_at(0.0)
    ik.node._on_joint_trajectory(serialize_message(trajectory(['joint1', 'joint2'], 1000,
                                                              seconds=100.0)))
    times = [int(100.0 * (k + 1) / 1000 * 1e9) * 1e-9 for k in range(1000)]
    expected = build_joint_trajectory(
        ('joint1', 'joint2'), [TrajectoryPoint((0.1, 0.2), time_from_start=t) for t in times],
        start, JointLimits(np.radians([-180.0] * 2), np.radians([180.0] * 2)))
    for t in (0.05, 0.1, 0.5):
        got = ik.reference_at(t)
        for k in range(3):
            assert_allclose(got[k], expected.sample(t)[k], rtol=0.0, atol=1e-12)
