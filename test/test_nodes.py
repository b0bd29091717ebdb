"""
The four nodes, each alone on an executor, driven by the probe node of ``ros_harness``.

Every wait polls with a generous timeout (``ros_harness.TIMEOUT``) and no assertion is on
timing, so the tests hold on a loaded machine.
"""

import math
import os
import signal
import subprocess
import sys

from geometry_msgs.msg import PointStamped
from lqrfl_ros.core.arm.dynamics import ArmParams, mass_matrix
from lqrfl_ros.core.arm.kinematics import forward_kinematics, inverse_kinematics
from lqrfl_ros.core.control.baselines import JointPD
from lqrfl_ros.core.control.lqr import LqrController
from lqrfl_ros.core.fuzzy.inference import paper_tuner
from lqrfl_ros.core.reference.generators import JointQuintic
from lqrfl_ros.core.reference.stamped import hold_reference, MAX_HOLD
from lqrfl_ros.nodes import fuzzy_supervisor, ik_trajectory, lqr_controller, plant_sim
from lqrfl_ros.nodes.fuzzy_supervisor import FuzzySupervisorNode
from lqrfl_ros.nodes.ik_trajectory import IkTrajectoryNode
from lqrfl_ros.nodes.lqr_controller import LqrControllerNode
from lqrfl_ros.nodes.plant_sim import PlantSimNode
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.messages import JOINT_NAMES, joint_state, torque_command, weights_message
from lqrfl_ros.ros.modes import stamp_ns
from lqrfl_ros.ros.parameters import StartupError
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from ros_harness import stamp, TIMEOUT
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

NODES = [
    (PlantSimNode, plant_sim.SPECS),
    (IkTrajectoryNode, ik_trajectory.SPECS),
    (LqrControllerNode, lqr_controller.SPECS),
    (FuzzySupervisorNode, fuzzy_supervisor.SPECS),
]


def overrides(**values):
    """Return ``parameter_overrides`` from keyword arguments (``arm_m1`` -> ``arm.m1``)."""
    return [Parameter('arm.' + name[4:] if name.startswith('arm_') else name, value=value)
            for name, value in values.items()]


def state_msg(t, q, dq, names=JOINT_NAMES):
    """Return a JointState stamped ``t`` seconds with ``names`` in the given order."""
    msg = joint_state(stamp(t), q, dq)
    msg.name = list(names)
    return msg


def torque_msg(values):
    """Return a raw torque command (no validation, so bad ones can be sent)."""
    msg = Float64MultiArray()
    msg.data = [float(v) for v in values]
    return msg


def data(msg):
    """Return a Float64MultiArray's data as an ndarray."""
    return np.array(msg.data, dtype=float)


# --------------------------------------------------------------------------- plant_sim


@pytest.mark.ros
def test_plant_publishes_joint_states(ros):
    ros.add(PlantSimNode(parameter_overrides=overrides(publish_rate=100.0)))
    states = ros.inbox(JointState, topics.JOINT_STATES)
    assert ros.spin_until(lambda: len(states) >= 5)
    for msg in states:
        assert list(msg.name) == ['joint1', 'joint2']
        assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 2
        assert stamp_ns(msg.header.stamp) > 0
    stamps = [stamp_ns(msg.header.stamp) for msg in states]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), stamps


@pytest.mark.ros
def test_plant_accelerates_along_the_torque(ros):
    plant = ros.add(PlantSimNode(parameter_overrides=overrides(publish_rate=100.0,
                                                               command_timeout=30.0)))
    states = ros.inbox(JointState, topics.JOINT_STATES)
    commands = ros.publisher(Float64MultiArray, topics.JOINT_TORQUE_CMD)
    tau = np.array([0.5, 0.0])
    # From rest ddq = M(0)^-1 tau: joint 1 forward, joint 2 backward (the coupling).
    direction = np.sign(np.linalg.solve(mass_matrix(ArmParams(), [0.0, 0.0]), tau))
    assert direction.tolist() == [1.0, -1.0]
    assert ros.publish_until(commands, torque_msg(tau),
                             lambda: abs(plant.state[2]) > 0.05, period=0.2)
    x = plant.state
    assert np.sign(x[2:]).tolist() == direction.tolist()
    assert np.sign(x[:2]).tolist() == direction.tolist()
    assert ros.spin_until(lambda: states and states.latest.velocity[0] > 0.05)
    assert_allclose(states.latest.effort, tau, atol=0.0)


@pytest.mark.ros
def test_plant_clips_torque_to_tau_max(ros):
    ros.add(PlantSimNode(parameter_overrides=overrides(publish_rate=100.0, tau_max=[3.0, 2.0],
                                                       command_timeout=30.0)))
    states = ros.inbox(JointState, topics.JOINT_STATES)
    commands = ros.publisher(Float64MultiArray, topics.JOINT_TORQUE_CMD)

    def clipped():
        return bool(states) and list(states.latest.effort) == [3.0, -2.0]
    assert ros.publish_until(commands, torque_msg([1e6, -1e6]), clipped, period=0.2)


@pytest.mark.ros
def test_plant_loop_timing_covers_the_last_timing_window_states(ros):
    plant = ros.add(PlantSimNode(parameter_overrides=overrides(publish_rate=100.0,
                                                               timing_window=10)))
    commands = ros.publisher(Float64MultiArray, topics.JOINT_TORQUE_CMD)
    answering = [True]

    def answer(_):
        if answering[0]:
            commands.publish(torque_msg([0.0, 0.0]))
    ros.probe.create_subscription(JointState, topics.JOINT_STATES, answer, STREAM_QOS)
    assert ros.spin_until(lambda: plant.timing.stats()['served_pct'] == 100.0)
    answering[0] = False
    # Ten unanswered states are the whole window; 2000 would take 20 s at this rate.
    assert ros.spin_until(lambda: plant.timing.stats()['served_pct'] == 0.0, timeout=10.0)


@pytest.mark.ros
def test_plant_refuses_bad_torque_commands(ros):
    plant = ros.add(PlantSimNode(parameter_overrides=overrides(publish_rate=100.0)))
    states = ros.inbox(JointState, topics.JOINT_STATES)
    commands = ros.publisher(Float64MultiArray, topics.JOINT_TORQUE_CMD)
    assert ros.wait_matched(commands)
    bad = [torque_msg(values) for values in
           ([math.nan, 0.0], [0.0, math.inf], [-math.inf, 1.0], [1.0], [1.0, 2.0, 3.0], [])]
    # The plant reads the bytes: a cut-off message and one in another encapsulation.
    bad += [serialize_message(torque_msg([1.0, 2.0]))[:30], b'\x00\x07\x00\x00' + b'\x01' * 40]
    for msg in bad:
        commands.publish(msg)
    refused = plant.health.counters
    assert ros.spin_until(lambda: refused.get('refused_torque_command', 0) == len(bad))
    count = len(states)
    assert ros.spin_until(lambda: len(states) >= count + 3)
    assert np.all(np.isfinite(plant.state))
    assert_allclose(plant.state, np.zeros(4), atol=0.0)
    for msg in states:
        assert np.all(np.isfinite(np.concatenate([msg.position, msg.velocity, msg.effort])))
        assert list(msg.effort) == [0.0, 0.0]


@pytest.mark.ros
def test_plant_lockstep_steps_once_per_torque(ros):
    rate = 100.0
    period = int(round(1e9 / rate))
    plant = ros.add(PlantSimNode(parameter_overrides=overrides(
        mode='lockstep', publish_rate=rate)))
    states = ros.inbox(JointState, topics.JOINT_STATES)
    clocks = ros.inbox(ClockMsg, topics.CLOCK)
    commands = ros.publisher(Float64MultiArray, topics.JOINT_TORQUE_CMD)
    # Unanswered, the plant re-sends its first state (t = 0) and does not advance.
    assert ros.wait_matched(commands, states.subscription, clocks.subscription)
    assert ros.spin_until(lambda: len(states) >= 1 and len(clocks) >= 1)
    assert plant.sim_time_ns == 0
    assert stamp_ns(states.latest.header.stamp) == 0
    for k in range(1, 4):
        commands.publish(torque_msg([0.1, 0.0]))
        assert ros.spin_until(lambda: plant.sim_time_ns >= k * period)
        assert plant.sim_time_ns == k * period
        assert plant.sim_time == pytest.approx(k / rate, abs=1e-12)
    # A burst of three commands: exactly three more steps.
    for _ in range(3):
        commands.publish(torque_msg([0.1, 0.0]))
    assert ros.spin_until(lambda: plant.sim_time_ns >= 6 * period)
    # A refused command does not advance the plant; nothing advances it on its own.
    commands.publish(torque_msg([math.nan, 0.0]))
    assert ros.spin_until(lambda: plant.health.counters.get('refused_torque_command') == 1)
    ros.spin_for(0.5)
    assert plant.sim_time_ns == 6 * period
    assert ros.spin_until(lambda: stamp_ns(states.latest.header.stamp) == 6 * period)
    state_stamps = sorted({stamp_ns(msg.header.stamp) for msg in states})
    clock_stamps = sorted({stamp_ns(msg.clock) for msg in clocks})
    assert state_stamps == clock_stamps == [k * period for k in range(7)]
    assert plant.state[2] > 0.0


# ------------------------------------------------------------------------ lqr_controller

X = np.array([0.1, -0.2, 0.3, 0.05])
Q_REF = np.array([0.5, 0.4])
DQ_REF = np.array([0.0, 0.1])


def expected_torque(x, gain=None):
    """
    Return ``-K (x - x_ref)`` for the reference ``Q_REF, DQ_REF``.

    The rig stamps the reference at 0 s and the states from 1 s on, so the controller's
    first-order hold has reached its limit: ``q_ref = Q_REF + MAX_HOLD DQ_REF``.
    """
    gain = LqrController().gain if gain is None else gain
    x_ref = np.concatenate([Q_REF + MAX_HOLD * DQ_REF, DQ_REF])
    return -gain @ (np.asarray(x) - x_ref)


class ControllerRig:
    """A controller node with a state and a reference publisher and a torque inbox."""

    def __init__(self, ros, **params):
        values = {'state_timeout': 60.0, 'resume_ramp': 0.0}
        values.update(params)
        self.ros = ros
        self.names = tuple(values.get('joint_names', JOINT_NAMES))
        self.node = ros.add(LqrControllerNode(parameter_overrides=overrides(**values)))
        self.states = ros.publisher(JointState, topics.JOINT_STATES)
        self.references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
        self.torques = ros.inbox(Float64MultiArray, topics.JOINT_TORQUE_CMD)
        self.t = 1.0
        assert ros.wait_matched(self.states, self.references, self.torques.subscription)
        self.references.publish(state_msg(0.0, Q_REF, DQ_REF, self.names))
        # The state may overtake the reference: send it until a command comes back.
        assert ros.publish_until(self.states, lambda: self.state(X),
                                 lambda: len(self.torques) > 0, period=0.1)
        # States sent before the first answer came back may be answered still. Once the
        # controller has taken the last one and its answers are acknowledged, they are in
        # the probe's queue, and a short spin takes them: no answer is left on its way.
        last = stamp_ns(stamp(self.t))
        assert ros.spin_until(lambda: self.node._state is not None
                              and self.node._state[0] == last)
        assert self.node._torque_pub.wait_for_all_acked(Duration(seconds=TIMEOUT))
        ros.spin_for(0.1)

    def state(self, x, names=None, t=None):
        """Return the next state message (stamps increase unless ``t`` is given)."""
        self.t += 0.01
        x = np.asarray(x, dtype=float)
        return state_msg(self.t if t is None else t, x[:2], x[2:], names or self.names)

    def answer(self, msg):
        """Send ``msg`` and return the torque that answers it."""
        count = len(self.torques)
        self.states.publish(msg)
        assert self.ros.spin_until(lambda: len(self.torques) > count)
        assert len(self.torques) == count + 1
        return data(self.torques.latest)


@pytest.mark.ros
def test_controller_torque_is_minus_k_times_error(ros):
    rig = ControllerRig(ros)
    assert_allclose(data(rig.torques[0]), expected_torque(X), atol=1e-9)
    x = np.array([0.7, 0.1, -0.2, 0.4])
    assert_allclose(rig.answer(rig.state(x)), expected_torque(x), atol=1e-9)
    assert_allclose(rig.node.gain, LqrController().gain, atol=1e-12)
    layout = rig.torques.latest.layout.dim
    assert [(d.label, d.size) for d in layout] == [('joint1,joint2', 2)]


def test_reference_hold_extrapolates_with_the_velocity_within_a_limit():
    q_ref, dq_ref = np.array([0.5, 0.4]), np.array([1.0, -2.0])
    for elapsed, used in ((0.02, 0.02), (-0.5, 0.0), (5.0, MAX_HOLD)):
        q, dq = hold_reference(1_000_000_000, (q_ref, dq_ref), 1_000_000_000 + elapsed * 1e9)
        assert_allclose(q, q_ref + used * dq_ref, atol=1e-12)
        assert_allclose(dq, dq_ref, atol=0.0)


@pytest.mark.ros
def test_controller_publishes_latched_gain(ros):
    node = ros.add(LqrControllerNode())
    # Subscribed after the node published: transient local delivers the gain anyway.
    gains = ros.inbox(Float64MultiArray, topics.LQR_GAIN, LATCHED_QOS)
    assert ros.spin_until(lambda: len(gains) >= 1)
    msg = gains.latest
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [
        ('joint', 2, 8), ('state:q1,q2,dq1,dq2', 4, 4)]
    assert_allclose(np.reshape(msg.data, (2, 4)), LqrController().gain, atol=1e-12)
    assert_allclose(node.gain, LqrController().gain, atol=1e-12)


@pytest.mark.ros
def test_controller_weights_redesign_the_gain(ros):
    node = ros.add(LqrControllerNode())
    weights = ros.publisher(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
    gains = ros.inbox(Float64MultiArray, topics.LQR_GAIN, LATCHED_QOS)
    q_diag, r = [40.0, 30.0, 2.0, 1.0], 0.2
    expected = LqrController(q_diag=q_diag, r=r).gain
    assert not np.allclose(expected, node.gain)
    weights.publish(weights_message(q_diag, r))
    assert ros.spin_until(lambda: np.allclose(node.gain, expected, rtol=0.0, atol=1e-9))
    assert ros.spin_until(lambda: gains and np.allclose(
        np.reshape(gains.latest.data, (2, 4)), expected, rtol=0.0, atol=1e-9))

    bad = [[1.0, 1.0, 0.0, 0.0],              # four values
           [1.0, 1.0, 0.0, 0.0, 1.0, 1.0],    # six values
           [1.0, -1.0, 0.0, 0.0, 1.0],        # negative q
           [math.nan, 1.0, 0.0, 0.0, 1.0],    # NaN
           [1.0, 1.0, 0.0, 0.0, math.inf],    # Inf
           [1.0, 1.0, 0.0, 0.0, 0.0],         # r = 0
           [1.0, 1.0, 0.0, 0.0, -1.0]]        # r < 0
    for n, values in enumerate(bad, start=1):
        # One at a time: the latched reader keeps only the newest message.
        weights.publish(torque_msg(values))
        assert ros.spin_until(lambda: node.health.counters.get('refused_weights') == n), values
        assert_allclose(node.gain, expected, atol=0.0)


@pytest.mark.ros
def test_controller_applies_the_latest_weights_on_its_weights_tick(ros):
    # Never spun: the weights callback and the weights tick are called by hand, in order.
    node = ros.add(LqrControllerNode())
    initial = node.gain
    first, latest = ([40.0, 30.0, 2.0, 1.0], 0.2), ([5.0, 8.0, 0.5, 0.1], 2.0)
    node._on_weights(serialize_message(weights_message(*first)))
    node._on_weights(serialize_message(weights_message(*latest)))
    # Received, not applied yet: in realtime mode the gain update waits for the tick.
    assert_allclose(node.gain, initial, atol=0.0)
    assert node.health.counters['weights_superseded'] == 1
    node._weights_tick()
    expected = LqrController(q_diag=latest[0], r=latest[1]).gain
    assert_allclose(node.gain, expected, rtol=0.0, atol=1e-9)
    node._weights_tick()  # nothing pending
    assert_allclose(node.gain, expected, rtol=0.0, atol=1e-9)


@pytest.mark.ros
def test_controller_refuses_bad_joint_states(ros):
    rig = ControllerRig(ros)
    t_last = rig.t
    bad = [
        rig.state([math.nan, 0.0, 0.0, 0.0]),
        rig.state([0.0, 0.0, math.inf, 0.0]),
        state_msg(rig.t + 0.001, [0.1], [0.0, 0.0]),                     # short position
        state_msg(rig.t + 0.002, [0.1, 0.2], [0.0, 0.0, 0.0]),           # long velocity
        state_msg(rig.t + 0.003, [0.1, 0.2], [0.0, 0.0], ['joint1', 'joint3']),
        state_msg(rig.t + 0.004, [0.1], [0.0], ['joint1']),              # joint2 missing
        state_msg(rig.t + 0.005, [0.1, 0.2], [0.0, 0.0], ['joint1', 'joint1']),
        state_msg(rig.t + 0.006, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0],
                  ['joint1', 'joint2', 'joint2']),
        state_msg(rig.t + 0.0065, [0.1, 0.2, 0.3], [0.0, math.nan, 0.0],
                  ['joint1', 'joint2', 'gripper']),                  # a named one not finite
        state_msg(t_last - 0.5, X[:2], X[2:]),                           # stamp backward
        # The controller reads the bytes: a cut-off message, one in another encapsulation.
        serialize_message(state_msg(rig.t + 0.007, X[:2], X[2:]))[:40],
        b'\x00\x07\x00\x00' + b'\x01' * 40,
    ]
    count = len(rig.torques)
    counters = rig.node.health.counters
    # One at a time: more than the queue depth (10) sent at once could drop one.
    for number, msg in enumerate(bad, start=1):
        rig.states.publish(msg)
        assert ros.spin_until(lambda: counters.get('refused_joint_state') == number), counters
    # The next good state is answered, and it is the only answer since the bad ones.
    x = np.array([0.2, 0.3, 0.0, 0.0])
    marker = state_msg(rig.t + 1.0, x[:2], x[2:])
    rig.states.publish(marker)
    assert ros.spin_until(lambda: len(rig.torques) > count)
    ros.spin_for(0.2)
    assert len(rig.torques) == count + 1
    assert_allclose(data(rig.torques.latest), expected_torque(x), atol=1e-9)
    assert counters.get('refused_joint_state') == len(bad)


@pytest.mark.ros
def test_controller_reorders_joint_names(ros):
    rig = ControllerRig(ros)
    x = np.array([0.3, -0.4, 0.2, -0.1])
    swapped = state_msg(rig.t + 0.01, x[1::-1], x[:1:-1], ['joint2', 'joint1'])
    rig.t += 0.01
    assert_allclose(rig.answer(swapped), expected_torque(x), atol=1e-9)
    # A reference in the other order too.
    rig.references.publish(state_msg(0.0, Q_REF[::-1], DQ_REF[::-1], ['joint2', 'joint1']))
    ros.spin_for(0.2)
    assert_allclose(rig.answer(rig.state(x)), expected_torque(x), atol=1e-9)
    assert 'refused_joint_state' not in rig.node.health.counters
    assert 'refused_reference' not in rig.node.health.counters


@pytest.mark.ros
def test_controller_hosts_a_baseline_that_takes_no_weights(ros):
    rig = ControllerRig(ros, controller='pd', zeta=0.7)
    pd = JointPD.from_bandwidth(ArmParams(), zeta=0.7)
    x = np.array([0.7, 0.1, -0.2, 0.4])
    assert_allclose(rig.answer(rig.state(x)), expected_torque(x, pd.gain), atol=1e-9)
    assert_allclose(rig.node.gain, pd.gain, atol=0.0)
    assert rig.node.get_subscriptions_info_by_topic(topics.LQR_WEIGHTS) == []
    assert rig.node.health.values['controller'] == 'pd'


@pytest.mark.ros
def test_controller_takes_its_joint_names_from_a_state_of_more_joints(ros):
    # As joint_state_broadcaster sends them: every joint of the robot in its own order,
    # here a gripper whose velocity is not known.
    rig = ControllerRig(ros, joint_names=['shoulder', 'elbow'])
    x = np.array([0.3, -0.4, 0.2, -0.1])
    rig.t += 0.01
    msg = state_msg(rig.t, [0.02, x[1], x[0]], [math.nan, x[3], x[2]],
                    ['gripper', 'elbow', 'shoulder'])
    assert_allclose(rig.answer(msg), expected_torque(x), atol=1e-9)
    # The command is in joint_names' order, and says so in its layout.
    layout = rig.torques.latest.layout.dim
    assert [(d.label, d.size) for d in layout] == [('shoulder,elbow', 2)]
    counters = rig.node.health.counters
    assert 'refused_joint_state' not in counters
    # A state that lacks a named joint is refused.
    rig.states.publish(rig.state(x, names=['joint1', 'joint2']))
    assert ros.spin_until(lambda: counters.get('refused_joint_state') == 1), counters


@pytest.mark.ros
def test_controller_refuses_bad_parameter_changes(ros):
    node = ros.add(LqrControllerNode())
    gain = node.gain
    for name, value in [('r', -1.0), ('r', 0.0), ('q_diag', [1.0, 1.0]),
                        ('q_diag', [1.0, -1.0, 0.0, 0.0]), ('model', 'foo')]:
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, (name, value)
        assert result.reason, (name, value)
        assert_allclose(node.gain, gain, atol=0.0)
    assert node.get_parameter('r').value == 1.0
    assert node.get_parameter('model').value == 'paper'
    result = node.set_parameters([Parameter('r', value=0.5)])[0]
    assert result.successful, result.reason
    assert_allclose(node.gain, LqrController(r=0.5).gain, atol=1e-9)
    assert not np.allclose(node.gain, gain)


@pytest.mark.ros
def test_controller_zero_torque_on_stale_state(ros):
    rig = ControllerRig(ros, resume_ramp=0.2)
    full = expected_torque(X)
    assert_allclose(data(rig.torques[0]), full, atol=1e-9)
    # No more states: after state_timeout the watchdog commands zero torque.
    assert rig.node.set_parameters([Parameter('state_timeout', value=0.05)])[0].successful
    count = len(rig.torques)
    assert ros.spin_until(lambda: len(rig.torques) > count)
    assert list(rig.torques.latest.data) == [0.0, 0.0]
    assert rig.node.health.counters.get('stale_state_events') == 1
    # States return: the torque ramps back in, never above the full value.
    assert rig.node.set_parameters([Parameter('state_timeout', value=60.0)])[0].successful
    tau = rig.answer(rig.state(X))
    assert np.all(np.abs(tau) <= np.abs(full) + 1e-12)
    assert ros.publish_until(rig.states, lambda: rig.state(X), lambda: np.allclose(
        data(rig.torques.latest), full, rtol=0.0, atol=1e-9), period=0.05)
    assert rig.node.health.counters.get('stale_state_events') == 1


@pytest.mark.ros
def test_controller_on_shutdown_commands_zero_torque(ros):
    rig = ControllerRig(ros)
    assert np.any(data(rig.torques.latest) != 0.0)
    count = len(rig.torques)
    rig.node.on_shutdown()
    # Answers to states the rig sent before may still be on their way: the zero torque
    # comes after them, and nothing comes after it.
    assert ros.spin_until(lambda: [0.0, 0.0] in [list(m.data) for m in rig.torques[count:]])
    ros.spin_for(0.2)
    assert list(rig.torques.latest.data) == [0.0, 0.0]


# ------------------------------------------------------------------------- ik_trajectory

STEP_TARGET = np.radians([75.0, 45.0])


def position(msg):
    """Return a reference's joint positions."""
    return np.array(msg.position, dtype=float)


@pytest.mark.ros
def test_ik_publishes_the_step_reference(ros):
    ros.add(IkTrajectoryNode(parameter_overrides=overrides(publish_rate=50.0)))
    refs = ros.inbox(JointState, topics.DESIRED_JOINT_STATES)
    assert ros.spin_until(lambda: len(refs) >= 3)
    for msg in refs:
        assert list(msg.name) == ['joint1', 'joint2']
        assert_allclose(position(msg), STEP_TARGET, atol=1e-12)
        assert_allclose(msg.velocity, [0.0, 0.0], atol=1e-12)
        assert stamp_ns(msg.header.stamp) > 0


@pytest.mark.ros
def test_ik_retargets_to_a_reachable_point(ros):
    node = ros.add(IkTrajectoryNode(parameter_overrides=overrides(publish_rate=50.0,
                                                                  retarget_duration=0.3)))
    refs = ros.inbox(JointState, topics.DESIRED_JOINT_STATES)
    targets = ros.publisher(PointStamped, topics.TARGET_POINT)
    assert ros.wait_matched(targets)
    assert ros.spin_until(lambda: len(refs) >= 1)
    goal = inverse_kinematics(ArmParams(), [0.3, 0.3], 'up')
    assert not np.allclose(goal, STEP_TARGET, atol=1e-3)
    target = PointStamped()
    target.point.x, target.point.y = 0.3, 0.3
    targets.publish(target)

    def arrived():
        # Past retarget_duration the move holds the goal at rest.
        return (np.allclose(position(refs.latest), goal, rtol=0.0, atol=1e-9)
                and np.allclose(refs.latest.velocity, 0.0, rtol=0.0, atol=1e-9))
    assert ros.spin_until(arrived)
    moving = [msg for msg in refs if not np.allclose(position(msg), STEP_TARGET, atol=1e-9)
              and not np.allclose(position(msg), goal, atol=1e-9)]
    if moving:  # Samples on the way (if any came at this rate) lie between the two.
        lo, hi = np.minimum(STEP_TARGET, goal), np.maximum(STEP_TARGET, goal)
        for msg in moving:
            assert np.all(position(msg) >= lo - 1e-9) and np.all(position(msg) <= hi + 1e-9)
    # It got there from the old reference (no jump straight to the goal is required).
    assert_allclose(position(refs[0]), STEP_TARGET, atol=1e-12)
    assert 'refused_target_point' not in node.health.counters


@pytest.mark.ros
def test_ik_refuses_unreachable_and_nan_targets(ros):
    node = ros.add(IkTrajectoryNode(parameter_overrides=overrides(publish_rate=50.0,
                                                                  retarget_duration=0.3)))
    refs = ros.inbox(JointState, topics.DESIRED_JOINT_STATES)
    targets = ros.publisher(PointStamped, topics.TARGET_POINT)
    assert ros.wait_matched(targets)
    for x, y in [(5.0, 0.0), (math.nan, 0.3), (0.3, math.inf), (0.0, 0.0)]:
        target = PointStamped()
        target.point.x, target.point.y = x, y
        targets.publish(target)
    assert ros.spin_until(lambda: node.health.counters.get('refused_target_point') == 4)
    count = len(refs)
    assert ros.spin_until(lambda: len(refs) >= count + 5)
    for msg in refs:
        assert_allclose(position(msg), STEP_TARGET, atol=1e-12)


@pytest.mark.ros
def test_ik_circle_and_refused_change(ros):
    node = ros.add(IkTrajectoryNode(parameter_overrides=overrides(publish_rate=50.0,
                                                                  trajectory='circle')))
    refs = ros.inbox(JointState, topics.DESIRED_JOINT_STATES)
    params = ArmParams()

    def radii(messages):
        return [np.linalg.norm(forward_kinematics(params, position(msg)) - [0.3, 0.3])
                for msg in messages]
    assert ros.spin_until(lambda: len(refs) >= 5)
    assert_allclose(radii(refs), 0.1, atol=1e-9)
    # A circle that leaves the workspace is refused; the old one stays.
    result = node.set_parameters([Parameter('radius', value=1.0)])[0]
    assert not result.successful
    assert 'annulus' in result.reason
    assert node.get_parameter('radius').value == 0.1
    count = len(refs)
    assert ros.spin_until(lambda: len(refs) >= count + 5)
    assert_allclose(radii(refs[count:]), 0.1, atol=1e-9)
    result = node.set_parameters([Parameter('trajectory', value='spiral')])[0]
    assert not result.successful
    assert node.get_parameter('trajectory').value == 'circle'


# ---------------------------------------------------------------------- fuzzy_supervisor


@pytest.mark.ros
def test_supervisor_publishes_tuned_weights(ros):
    node = ros.add(FuzzySupervisorNode())
    states = ros.publisher(JointState, topics.JOINT_STATES)
    references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
    weights = ros.inbox(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
    q, dq = np.array([0.1, 0.2]), np.array([0.3, 0.1])
    q_ref, dq_ref = np.array([0.5, 0.3]), np.array([-0.2, 0.0])
    assert ros.wait_matched(states, references)
    references.publish(state_msg(1.0, q_ref, dq_ref))
    states.publish(state_msg(1.0, q, dq))
    assert ros.spin_until(lambda: len(weights) >= 1)
    q_diag, r = paper_tuner().weights_for_joints(q_ref - q, dq_ref - dq)
    expected = list(q_diag) + [r]
    for msg in weights:
        assert len(msg.data) == 5
        assert_allclose(msg.data, expected, rtol=0.0, atol=1e-12)
    assert [(d.label, d.size) for d in weights.latest.layout.dim] == [('q1,q2,q3,q4,r', 5)]
    assert node.updates_published >= 1

    # Transient local: a subscriber created after the last publication still gets it.
    ros.executor.remove_node(node)
    late = ros.inbox(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
    assert ros.spin_until(lambda: len(late) >= 1)
    assert_allclose(late.latest.data, expected, rtol=0.0, atol=1e-12)


@pytest.mark.ros
def test_supervisor_bad_rule_base_is_a_startup_error(ros, tmp_path):
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(StartupError, match=str(missing)):
        FuzzySupervisorNode(parameter_overrides=overrides(rule_base=str(missing)))
    broken = tmp_path / 'broken.yaml'
    broken.write_text('inputs: [unclosed\n')
    with pytest.raises(StartupError, match=str(broken)):
        FuzzySupervisorNode(parameter_overrides=overrides(rule_base=str(broken)))


# ---------------------------------------------------------------------------- start-up


@pytest.mark.ros
@pytest.mark.parametrize('node_class, params', [
    (PlantSimNode, {'arm_m1': -1.0}),
    (PlantSimNode, {'publish_rate': 300.0}),
    (PlantSimNode, {'tau_max': [1.0]}),
    (PlantSimNode, {'mode': 'fast'}),
    (PlantSimNode, {'physics_rate': 'fast'}),
    (PlantSimNode, {'tick_phase': 0.001}),  # not less than the 1 ms publish period
    (PlantSimNode, {'timing_window': 5}),
    (PlantSimNode, {'timing_warm_up': -1.0}),
    (IkTrajectoryNode, {'arm_m1': -1.0}),
    (IkTrajectoryNode, {'elbow': 'sideways'}),
    (IkTrajectoryNode, {'trajectory': 'circle', 'radius': 1.0}),
    (IkTrajectoryNode, {'tick_phase': 0.02}),
    (LqrControllerNode, {'mode': 'fast'}),
    (LqrControllerNode, {'arm_l2': -0.1}),
    (LqrControllerNode, {'q_diag': [1.0, 1.0]}),
    (LqrControllerNode, {'r': 0.0}),
    (LqrControllerNode, {'weights_rate': 100.0, 'weights_phase': 0.01}),
    (LqrControllerNode, {'controller': 'pd', 'model': 'exact'}),
    (LqrControllerNode, {'controller': 'no_such_controller'}),
    (LqrControllerNode, {'joint_names': ['joint1', 'joint1']}),
    (FuzzySupervisorNode, {'mode': 'fast'}),
    (FuzzySupervisorNode, {'rate': -1.0}),
    (FuzzySupervisorNode, {'rate': 200.0, 'tick_phase': 0.0054}),
])
def test_invalid_startup_parameter_is_a_startup_error(ros, node_class, params):
    with pytest.raises(StartupError) as error:
        node_class(parameter_overrides=overrides(**params))
    # One line naming the node, not a traceback from deep inside.
    message = str(error.value)
    assert message.split(':')[0] in {'plant_sim', 'ik_trajectory', 'lqr_controller',
                                     'fuzzy_supervisor'}, message
    assert '\n' not in message


@pytest.mark.ros
def test_a_node_refused_at_start_up_is_destroyed_at_once(ros):
    assert ros.spin_until(lambda: 'lqrfl_test_probe' in ros.probe.get_node_names())
    with pytest.raises(StartupError):
        PlantSimNode(parameter_overrides=overrides(publish_rate=300.0))
    # Gone from the graph now, not whenever the garbage collector reaches it.
    assert ros.spin_until(lambda: 'plant_sim' not in ros.probe.get_node_names())


def run_module(module, *ros_args, timeout=60.0):
    """Run ``python -m module --ros-args ...``; return the CompletedProcess."""
    return subprocess.run([sys.executable, '-m', module, '--ros-args', *ros_args],
                          cwd=REPO, capture_output=True, text=True, timeout=timeout)


@pytest.mark.ros
@pytest.mark.parametrize('module, ros_args', [
    ('lqrfl_ros.nodes.plant_sim', ['-p', 'arm.m1:=-1.0']),
    ('lqrfl_ros.nodes.plant_sim', ['-p', 'publish_rate:=300.0']),
    ('lqrfl_ros.nodes.plant_sim', ['-p', 'arm.b1:=-0.1']),
    ('lqrfl_ros.nodes.plant_sim', ['-p', 'arm.fc1:=5.0', '-p', 'arm.fc_speed:=0.0001']),
    ('lqrfl_ros.nodes.plant_sim', ['-p', 'engine:=bullet']),
    ('lqrfl_ros.nodes.plant_sim', ['-p', 'engine:=mujoco', '-p', 'model_file:=/dev/zero']),
    ('lqrfl_ros.nodes.plant_sim', ['-p', 'engine:=mujoco', '-p',
                                   'model_file:=config/params.yaml']),
    ('lqrfl_ros.nodes.lqr_controller', ['-p', 'mode:=fast']),
    ('lqrfl_ros.nodes.ik_trajectory', ['-p', 'elbow:=sideways']),
    ('lqrfl_ros.nodes.fuzzy_supervisor', ['-p', 'rule_base:=/nonexistent/rules.yaml']),
])
def test_node_main_exits_1_with_one_error_line(module, ros_args):
    result = run_module(module, *ros_args)
    assert result.returncode == 1, result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith('error:')]
    assert len(errors) == 1, result.stderr
    assert 'Traceback' not in result.stderr, result.stderr


# A process whose rclpy.init receives ``signal`` from the process itself, a stop that
# arrives while the middleware starts, then runs ``entry``: a node, or the whole suite.
STOPPED_IN_INIT = """
import os, signal, sys
import rclpy
start = rclpy.init
def init(*args, **kwargs):
    os.kill(os.getpid(), signal.{signal})
    return start(*args, **kwargs)
rclpy.init = init
{entry}
"""
NODE_ENTRY = """
from lqrfl_ros.nodes.plant_sim import PlantSimNode
from lqrfl_ros.ros.spin import node_main
sys.exit(node_main(PlantSimNode, ['plant_sim', '--ros-args']))
"""
# Realtime and without --duration: only the stop can end it.
SUITE_ENTRY = """
from lqrfl_ros.cli.main import main
sys.exit(main(['run', '--mode', 'realtime', '--no-viz']))
"""


@pytest.mark.ros
@pytest.mark.parametrize('entry, name', [(NODE_ENTRY, 'SIGINT'), (NODE_ENTRY, 'SIGTERM'),
                                         (SUITE_ENTRY, 'SIGINT')],
                         ids=['node-SIGINT', 'node-SIGTERM', 'lqrfl_run-SIGINT'])
def test_a_stop_during_start_up_exits_0_without_a_traceback(entry, name):
    program = STOPPED_IN_INIT.format(signal=name, entry=entry)
    result = subprocess.run([sys.executable, '-c', program], cwd=REPO, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr, result.stderr


@pytest.mark.ros
def test_controller_process_sigterm_sends_zero_torque(ros):
    gains = ros.inbox(Float64MultiArray, topics.LQR_GAIN, LATCHED_QOS)
    torques = ros.inbox(Float64MultiArray, topics.JOINT_TORQUE_CMD)
    states = ros.publisher(JointState, topics.JOINT_STATES)
    references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
    # A long state_timeout: the only zero torque can come from the shutdown.
    process = subprocess.Popen([sys.executable, '-m', 'lqrfl_ros.nodes.lqr_controller',
                                '--ros-args', '-p', 'state_timeout:=60.0'],
                               cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True)
    try:
        # Running: its latched gain arrived and it answers a state (so its torque writer
        # has matched the probe's reader, not only the other way round).
        assert ros.spin_until(lambda: len(gains) >= 1, 2 * TIMEOUT)
        assert ros.wait_matched(states, references, torques.subscription)
        references.publish(state_msg(0.0, Q_REF, DQ_REF))
        assert ros.publish_until(states, state_msg(1.0, X[:2], X[2:]),
                                 lambda: len(torques) > 0, 2 * TIMEOUT, period=0.2)
        assert_allclose(data(torques.latest), expected_torque(X), atol=1e-9)
        count = len(torques)
        process.send_signal(signal.SIGTERM)
        assert ros.spin_until(lambda: process.poll() is not None, 2 * TIMEOUT)
        _, stderr = process.communicate(timeout=TIMEOUT)
        assert process.returncode == 0, stderr
        assert ros.spin_until(lambda: len(torques) > count), stderr
        assert list(torques.latest.data) == [0.0, 0.0]
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()


# ------------------------------------------------------------------------- descriptions


@pytest.mark.ros
@pytest.mark.parametrize('node_class, specs', NODES)
def test_every_parameter_has_a_description(ros, node_class, specs):
    node = ros.add(node_class())
    for spec in specs:
        description = node.describe_parameter(spec.name).description
        assert description.strip(), spec.name
        assert description == spec.description


@pytest.mark.ros
def test_plant_reset_service_puts_the_arm_back_to_its_initial_state(ros):
    from std_srvs.srv import Trigger
    start = [0.1, -0.2, 0.0, 0.0]
    plant = ros.add(PlantSimNode(parameter_overrides=overrides(initial_state=start)))
    plant._on_command(serialize_message(torque_command([1.0, -1.0])))
    for _ in range(200):
        plant._advance()
    assert np.abs(plant.state - start).max() > 1e-3
    client = ros.probe.create_client(Trigger, '/plant_sim/reset')
    assert ros.spin_until(client.service_is_ready)
    future = client.call_async(Trigger.Request())
    assert ros.spin_until(future.done)
    assert future.result().success and 'initial_state' in future.result().message
    assert_allclose(plant.state, start, rtol=0.0, atol=0.0)
    plant._advance()  # zero torque until the next command: at rest, it stays
    assert_allclose(plant.state, start, rtol=0.0, atol=0.0)
    assert plant.health.counters['resets'] == 1


# ------------------------------------------- ik_trajectory: trajectories from the topics


def trajectory_msg(names, points, stamp_seconds=0.0):
    """Return a JointTrajectory of ``points`` = [(positions, velocities, accelerations, t)]."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory(joint_names=list(names))
    msg.header.stamp = stamp(stamp_seconds)
    for positions, velocities, accelerations, t in points:
        nanoseconds = int(round(t * 1e9))
        msg.points.append(JointTrajectoryPoint(
            positions=list(positions), velocities=list(velocities),
            accelerations=list(accelerations),
            time_from_start=Duration(sec=nanoseconds // 10 ** 9, nanosec=nanoseconds % 10 ** 9)))
    return msg


def path_msg(xy_times, stamp_seconds=0.0):
    """Return a nav_msgs/Path through ``xy_times`` = [(x, y, pose stamp in s)]."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    msg = Path()
    msg.header.stamp = stamp(stamp_seconds)
    for x, y, t in xy_times:
        pose = PoseStamped()
        pose.header.stamp = stamp(t)
        pose.pose.position.x, pose.pose.position.y = x, y
        msg.poses.append(pose)
    return msg


# Two points with velocities and accelerations (quintic), the last at rest.
QUINTIC_MSG_POINTS = [([1.0, 0.5], [0.4, -0.3], [2.0, -1.0], 0.5),
                      ([1.2, 0.4], [0.0, 0.0], [0.0, 0.0], 1.0)]


class LockstepIk:
    """
    ik_trajectory in lockstep on sim time 0 (no /clock): references answer probe states.

    A zero-stamped trajectory therefore starts at 0 s; every reference asked for at a
    stamp can be compared with the core's trajectory there, exactly.
    """

    def __init__(self, ros, **params):
        from trajectory_msgs.msg import JointTrajectory
        values = {'mode': 'lockstep', 'use_sim_time': True}
        values.update(params)
        self.ros = ros
        self.node = ros.add(IkTrajectoryNode(parameter_overrides=overrides(**values)))
        self.states = ros.publisher(JointState, topics.JOINT_STATES)
        self.points = ros.inbox(JointTrajectory, topics.DESIRED_TRAJECTORY_POINT)
        self.refs = ros.inbox(JointState, topics.DESIRED_JOINT_STATES)
        self.goals = ros.inbox(PointStamped, topics.TRAJECTORY_GOAL, LATCHED_QOS)
        self.trajectories = ros.publisher(JointTrajectory, '/ik_trajectory/joint_trajectory')
        from nav_msgs.msg import Path
        self.paths = ros.publisher(Path, '/ik_trajectory/cartesian_path')
        assert ros.wait_matched(self.states, self.points.subscription, self.refs.subscription,
                                self.trajectories, self.paths, self.goals.subscription)

    def reference_at(self, t):
        """Ask for the reference at ``t`` s; return ``(q, dq, ddq)`` from both topics."""
        target = stamp_ns(stamp(t))
        seen = {id(box): len(box) for box in (self.points, self.refs)}

        def answered(box):
            return [msg for msg in box[seen[id(box)]:] if stamp_ns(msg.header.stamp) == target]
        assert self.ros.publish_until(
            self.states, state_msg(t, [0.0, 0.0], [0.0, 0.0]),
            lambda: answered(self.points) and answered(self.refs), period=0.2)
        point = answered(self.points)[-1]
        state = answered(self.refs)[-1]
        assert list(point.joint_names) == list(JOINT_NAMES) and len(point.points) == 1
        sample = point.points[0]
        q, dq = np.array(sample.positions), np.array(sample.velocities)
        # Both topics carry the same reference.
        assert_allclose(position(state), q, atol=0.0)
        assert_allclose(state.velocity, dq, atol=0.0)
        return q, dq, np.array(sample.accelerations)

    def wait_goal(self, q):
        """Wait until trajectory_goal is the end effector at joint angles ``q``."""
        goal = forward_kinematics(ArmParams(), q)
        assert self.ros.spin_until(lambda: self.goals and np.allclose(
            [self.goals.latest.point.x, self.goals.latest.point.y], goal, atol=1e-12))


@pytest.mark.ros
def test_ik_follows_a_joint_trajectory_from_the_reference_in_force(ros):
    from lqrfl_ros.core.reference.joint_trajectory import (build_joint_trajectory,
                                                           JointLimits, TrajectoryPoint)
    ik = LockstepIk(ros, q_target_deg=[10.0, 20.0])
    start = ik.reference_at(0.0)
    assert_allclose(start[0], np.radians([10.0, 20.0]), atol=1e-12)
    # Joints in the other order: matched by name.
    swapped = [(p[::-1], v[::-1], a[::-1], t) for p, v, a, t in QUINTIC_MSG_POINTS]
    ik.trajectories.publish(trajectory_msg(('joint2', 'joint1'), swapped))
    ik.wait_goal(QUINTIC_MSG_POINTS[-1][0])
    expected = build_joint_trajectory(
        JOINT_NAMES, [TrajectoryPoint(*point) for point in QUINTIC_MSG_POINTS], start,
        JointLimits(np.radians([-180.0] * 2), np.radians([180.0] * 2)))
    assert expected.interpolation == 'quintic'
    for t in (0.25, 0.5, 0.75, 1.0, 2.0):
        got = ik.reference_at(t)
        for k in range(3):
            assert_allclose(got[k], expected.sample(t)[k], atol=1e-12)
    assert_allclose(ik.reference_at(0.5)[2], [2.0, -1.0], atol=1e-12)
    assert 'refused_joint_trajectory' not in ik.node.health.counters


@pytest.mark.ros
def test_ik_empty_trajectory_holds_the_reference(ros):
    quintic = JointQuintic([0.0, 0.0], np.radians([40.0, 40.0]), 2.0)
    ik = LockstepIk(ros, trajectory='quintic', q_start_deg=[0.0, 0.0],
                    q_goal_deg=[40.0, 40.0], duration=2.0)
    ik.wait_goal(quintic.q_goal)
    # No points, stamped 1 s: from then on the reference holds where it is at 1 s.
    ik.trajectories.publish(trajectory_msg(JOINT_NAMES, [], stamp_seconds=1.0))
    held = quintic.sample(1.0)[0]
    ik.wait_goal(held)
    assert_allclose(ik.reference_at(0.5)[0], quintic.sample(0.5)[0], atol=1e-12)
    for t in (1.0, 1.5, 3.0):
        q, dq, ddq = ik.reference_at(t)
        assert_allclose(q, held, atol=1e-12)
        assert not dq.any() and not ddq.any()


@pytest.mark.ros
def test_ik_refuses_bad_trajectories_whole_and_keeps_the_reference(ros):
    ik = LockstepIk(ros, q_target_deg=[10.0, 20.0])
    before = ik.reference_at(0.3)
    good = [([0.1, 0.2], [], [], 1.0)]
    bad_trajectories = [
        trajectory_msg(('joint1', 'joint3'), good),
        trajectory_msg(('joint1',), [([0.1], [], [], 1.0)]),
        trajectory_msg(JOINT_NAMES, [([0.1, math.nan], [], [], 1.0)]),
        trajectory_msg(JOINT_NAMES, [([0.1, 0.2, 0.3], [], [], 1.0)]),
        trajectory_msg(JOINT_NAMES, [([0.1, 0.2], [], [], 1.0), ([0.2, 0.2], [], [], 0.5)]),
        trajectory_msg(JOINT_NAMES, [([0.1, 4.0], [], [], 1.0)]),  # beyond 180 deg
    ]
    bad_paths = [path_msg([(0.2, 0.4, 1.0), (0.9, 0.9, 2.0)]),  # unreachable
                 path_msg([(0.2, 0.4, 2.0), (0.3, 0.3, 1.0)])]
    counters = ik.node.health.counters
    for number, msg in enumerate(bad_trajectories, start=1):
        ik.trajectories.publish(msg)
        assert ros.spin_until(lambda: counters.get('refused_joint_trajectory') == number)
    for number, msg in enumerate(bad_paths, start=1):
        ik.paths.publish(msg)
        assert ros.spin_until(lambda: counters.get('refused_cartesian_path') == number)
    after = ik.reference_at(0.31)
    assert_allclose(after[0], before[0], atol=0.0)
    # A limit of 10 deg on joint 2 refuses what was accepted before.
    result = ik.node.set_parameters([Parameter('joint_max_deg', value=[180.0, 10.0])])[0]
    assert result.successful
    ik.trajectories.publish(trajectory_msg(JOINT_NAMES, [([0.1, 0.2], [], [], 1.0)]))
    assert ros.spin_until(lambda: counters.get('refused_joint_trajectory') == 7)
    refused = ik.node.set_parameters([Parameter('joint_max_deg', value=[-200.0, 10.0])])[0]
    assert not refused.successful and 'below its upper' in refused.reason


@pytest.mark.ros
def test_ik_follows_a_cartesian_path_through_ik(ros):
    ik = LockstepIk(ros, elbow='down', q_target_deg=[10.0, -20.0])
    ik.reference_at(0.0)
    xy = [(0.2, 0.4, 0.5), (0.35, 0.25, 1.0)]
    ik.paths.publish(path_msg(xy))  # zero stamp: pose stamps are times from now (0 s)
    last = inverse_kinematics(ArmParams(), xy[-1][:2], 'down')
    ik.wait_goal(last)
    for x, y, t in xy:
        q = ik.reference_at(t)[0]
        assert_allclose(forward_kinematics(ArmParams(), q), [x, y], atol=1e-12)
        assert q[1] < 0.0
    # Absolute stamps: a path stamped 3 s reaches its pose at 4 s.
    ik.paths.publish(path_msg([(0.3, 0.3, 4.0)], stamp_seconds=3.0))
    ik.wait_goal(inverse_kinematics(ArmParams(), [0.3, 0.3], 'down'))
    assert_allclose(ik.reference_at(3.0)[0], last, atol=1e-12)
    assert_allclose(forward_kinematics(ArmParams(), ik.reference_at(4.0)[0]), [0.3, 0.3],
                    atol=1e-12)


@pytest.mark.ros
def test_feedforward_torque_includes_m_ddq_of_the_trajectory(ros):
    from lqrfl_ros.core.arm.dynamics import inverse_dynamics
    ik = LockstepIk(ros, q_target_deg=[10.0, 20.0])
    controller = ros.add(LqrControllerNode(parameter_overrides=overrides(
        mode='lockstep', use_sim_time=True, feedforward=True)))
    torques = ros.inbox(Float64MultiArray, topics.JOINT_TORQUE_CMD)
    assert ros.spin_until(lambda: ik.states.get_subscription_count() >= 2)
    assert ros.wait_matched(torques.subscription)
    ik.trajectories.publish(trajectory_msg(JOINT_NAMES, QUINTIC_MSG_POINTS))
    ik.wait_goal(QUINTIC_MSG_POINTS[-1][0])
    params, gain = ArmParams(), LqrController().gain
    for t, x in ((0.5, [0.9, 0.6, 0.1, -0.2]), (0.6, [1.0, 0.5, 0.3, 0.0])):
        count = len(torques)
        ik.states.publish(state_msg(t, x[:2], x[2:]))
        assert ros.spin_until(lambda: len(torques) > count)
        q_ref, dq_ref, ddq_ref = ik.reference_at(t)
        assert np.linalg.norm(ddq_ref) > 0.5
        feedback = gain @ (np.concatenate([q_ref, dq_ref]) - x)
        feedforward = inverse_dynamics(params, q_ref, dq_ref, ddq_ref)
        assert_allclose(data(torques.latest), feedback + feedforward, atol=1e-9)
        # The acceleration's share: M(q_ref) ddq_ref, far from zero.
        inertial = mass_matrix(params, q_ref) @ ddq_ref
        assert np.linalg.norm(inertial) > 0.01
        assert_allclose(feedforward - inverse_dynamics(params, q_ref, dq_ref, np.zeros(2)),
                        inertial, atol=1e-12)
    assert not any(key.startswith('refused') for key in controller.health.counters)


# ------------------------------------------------------------------------ arm_visualizer


def markers_by_ns(array):
    """Return ``{(ns, id): Marker}`` of a MarkerArray."""
    return {(marker.ns, marker.id): marker for marker in array.markers}


def xy(marker):
    """Return a marker's points as an (n, 2) array (z must be 0: the arm plane)."""
    points = np.array([[p.x, p.y, p.z] for p in marker.points]).reshape(-1, 3)
    assert not points[:, 2].any()
    return points[:, :2]


@pytest.mark.ros
def test_visualizer_draws_the_arm_its_reference_trail_and_targets(ros):
    from lqrfl_ros.core.arm.drawing import link_points
    from lqrfl_ros.nodes.arm_visualizer import ArmVisualizerNode
    from visualization_msgs.msg import Marker, MarkerArray
    node = ros.add(ArmVisualizerNode(parameter_overrides=overrides(rate=20.0, trail_duration=0.5,
                                                                   frame_id='world')))
    drawings = ros.inbox(MarkerArray, topics.ARM_MARKERS)
    states = ros.publisher(JointState, topics.JOINT_STATES)
    references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
    targets = ros.publisher(PointStamped, topics.TARGET_POINT)
    goals = ros.publisher(PointStamped, topics.TRAJECTORY_GOAL, LATCHED_QOS)
    assert ros.wait_matched(states, references, targets, goals, drawings.subscription)
    # Before any state only the workspace is drawn.
    assert ros.spin_until(lambda: drawings)
    assert set(markers_by_ns(drawings[0])) == {('workspace', 0)}
    assert_allclose(np.linalg.norm(xy(drawings[0].markers[0]), axis=1),
                    ArmParams().l1 + ArmParams().l2, atol=1e-12)
    q_ref = np.array([0.4, 0.9])
    target, goal = PointStamped(), PointStamped()
    target.point.x, target.point.y = 0.3, 0.2
    goal.point.x, goal.point.y = 0.25, 0.3
    targets.publish(target)
    goals.publish(goal)
    step = [0]

    def send():
        # The arm turns 0.01 rad per state, one state per 0.1 s of stamps.
        step[0] += 1
        references.publish(state_msg(0.1 * step[0], q_ref, [0.0, 0.0]))
        return state_msg(0.1 * step[0], [0.01 * step[0], 0.5], [0.0, 0.0])

    def complete():
        drawn = markers_by_ns(drawings.latest) if drawings else {}
        return (len(drawn) == 8 and len(drawn[('trail', 0)].points) >= 4 and step[0] >= 10)
    assert ros.publish_until(states, send, complete, period=0.05)
    latest = drawings.latest
    drawn = markers_by_ns(latest)
    assert {marker.header.frame_id for marker in latest.markers} == {'world'}
    # The arm is at the state drawn with it: links through shoulder, elbow and hand.
    arm = xy(drawn[('arm', 0)])
    assert drawn[('arm', 0)].type == Marker.LINE_STRIP
    assert_allclose(arm[0], [0.0, 0.0], atol=0.0)
    q1 = math.atan2(arm[1][0], arm[1][1])
    assert_allclose(arm, link_points(ArmParams(), [q1, 0.5]), atol=1e-12)
    assert_allclose(xy(drawn[('arm', 1)]), arm, atol=0.0)
    # The ghost is the reference, translucent.
    assert_allclose(xy(drawn[('reference', 0)]), link_points(ArmParams(), q_ref), atol=1e-12)
    assert drawn[('reference', 0)].color.a < drawn[('arm', 0)].color.a
    assert_allclose(xy(drawn[('target', 0)]), [[0.3, 0.2]], atol=0.0)
    assert_allclose(xy(drawn[('goal', 0)]), [[0.25, 0.3]], atol=0.0)
    # The trail covers 0.5 s of stamps (0.1 s apart): at most 6 hand positions, the last
    # being the hand drawn.
    trail = xy(drawn[('trail', 0)])
    assert 4 <= len(trail) <= 6
    assert_allclose(trail[-1], arm[2], atol=1e-12)
    assert_allclose(np.linalg.norm(trail, axis=1), np.linalg.norm(arm[2]), atol=1e-12)
    assert node.health.counters.get('refused_joint_state') is None


@pytest.mark.ros
def test_ik_goal_is_nan_while_a_periodic_trajectory_runs(ros):
    ik = LockstepIk(ros, trajectory='circle')
    assert ros.spin_until(lambda: ik.goals)
    assert np.isnan([ik.goals.latest.point.x, ik.goals.latest.point.y]).all()
    target = PointStamped()
    target.point.x, target.point.y = 0.3, 0.3
    targets = ros.publisher(PointStamped, topics.TARGET_POINT)
    assert ros.publish_until(targets, target, lambda: np.allclose(
        [ik.goals.latest.point.x, ik.goals.latest.point.y], [0.3, 0.3], atol=1e-12))


@pytest.mark.ros
def test_ik_refuses_joint_angles_beyond_two_turns(ros):
    # A step to 1e308 deg would drive the arm to divergence; 720 deg is the most a
    # configured joint angle can be.
    node = ros.add(IkTrajectoryNode())
    for name, value in (('q_target_deg', [-1e308, 0.0]), ('q_goal_deg', [721.0, 0.0]),
                        ('waypoints_deg', [0.0, 0.0, 0.0, -800.0])):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and 'must be a finite number in' in result.reason
    assert node.set_parameters([Parameter('q_target_deg', value=[720.0, -720.0])])[0].successful
