"""
Reliability: bad input, faults and load on a running realtime suite.

The suite runs either in this process (the nodes on the harness executor) or one OS process
per node, started from the bootstrap's params file as ``lqrfl run --processes`` does. A
realtime loop on a loaded machine runs slower than real time, so convergence is judged on
the plant's state with generous timeouts, and no assertion is on timing. Every subprocess
is killed by a fixture finalizer if a test leaves it running.
"""

from collections import deque
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.kinematics import forward_kinematics
from lqrfl_ros.core.config_paths import config_path
from lqrfl_ros.core.control.lqr import LqrController
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates
from lqrfl_ros.nodes.lqr_controller import LqrControllerNode
from lqrfl_ros.nodes.plant_sim import MAX_TORQUE
from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.ros import topics, transport
from lqrfl_ros.ros.messages import JOINT_NAMES, joint_state, weights_message
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
from lqrfl_ros.suite.bootstrap import SuiteConfig
from lqrfl_ros.suite.params_files import suite_parameters, write_params_file
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.clock import Clock
from rclpy.parameter import Parameter
from ros_harness import stamp, TIMEOUT
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

REPO = Path(__file__).resolve().parents[1]
NODE_NAMES = tuple(NODES)
# Lower rates than the defaults keep four node processes and the test moderate on 2 cores.
RATES = Rates(physics=1000.0, control=200.0, supervisor=20.0)
TARGET = np.radians([75.0, 45.0])
TAU_MAX = 10.0  # the plant's default torque limit (N m)
START_TIMEOUT = 60.0
LOOP_TIMEOUT = 90.0
STOP_TIMEOUT = 30.0
OK, WARN = DiagnosticStatus.OK, DiagnosticStatus.WARN
# The controller's warm-started redesign agrees with a fresh design to about 1e-8.
GAIN_TOL = {'rtol': 1e-6, 'atol': 1e-7}
# Marks the test's own bad messages on the topics the watcher records.
FUZZ = 'fuzz'


def realtime_parameters(rates=RATES, **changes):
    """Return the realtime suite's parameters (table4 step) with per-node ``changes``."""
    parameters = suite_parameters(SuiteConfig(scenario=get_scenario('table4'),
                                              mode='realtime', rates=rates))
    for name, values in changes.items():
        parameters[name].update(values)
    return parameters


def fqn(name):
    """Return the fully qualified name of a suite node (its diagnostics status name)."""
    return f'/{name}'


def target_point(q_deg):
    """Return the PointStamped whose elbow-up inverse kinematics is ``q_deg``."""
    msg = PointStamped()
    msg.point.x, msg.point.y = forward_kinematics(ArmParams(), np.radians(q_deg)).tolist()
    return msg


class Loop:
    """
    What a user watching the topics sees: plant states, torque commands, diagnostics.

    Nothing grows without bound (a soak runs for minutes): states are kept in a deque and
    counted, and every value is checked as it arrives; ``bad`` lists each non-finite value
    and each applied torque beyond ``tau_limit``. Messages the test itself sends are marked
    (``FUZZ``) and ignored.
    """

    def __init__(self, ros, states_topic=topics.JOINT_STATES, keep=2000, tau_limit=TAU_MAX):
        self.tau_limit = tau_limit
        self.q, self.dq = deque(maxlen=keep), deque(maxlen=keep)
        self.effort = deque(maxlen=keep)
        self.n_states = 0
        self.torques = deque(maxlen=keep)
        self.n_torques = 0
        self.reference = None
        self.max_tracking_error = 0.0
        self.bad = []
        self.diagnostics = {}
        node = ros.probe
        node.create_subscription(JointState, states_topic, self._on_state, STREAM_QOS)
        node.create_subscription(JointState, topics.DESIRED_JOINT_STATES, self._on_reference,
                                 STREAM_QOS)
        self.torque_subscription = node.create_subscription(
            Float64MultiArray, topics.JOINT_TORQUE_CMD, self._on_torque, STREAM_QOS)
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics,
                                 STREAM_QOS)

    def _check(self, what, values, limit=None):
        if not all(map(math.isfinite, values)) or (
                limit is not None and any(abs(v) > limit + 1e-12 for v in values)):
            self.bad.append((what, list(values)))

    def _on_state(self, msg):
        if msg.header.frame_id == FUZZ:
            return
        self._check('position', msg.position)
        self._check('velocity', msg.velocity)
        self._check('applied torque', msg.effort, self.tau_limit)
        q = np.array(msg.position)
        self.q.append(q)
        self.dq.append(np.array(msg.velocity))
        self.effort.append(list(msg.effort))
        self.n_states += 1
        if self.reference is not None:
            self.max_tracking_error = max(self.max_tracking_error,
                                          float(np.max(np.abs(q - self.reference))))

    def _on_reference(self, msg):
        if msg.header.frame_id != FUZZ:
            self.reference = np.array(msg.position)

    def _on_torque(self, msg):
        if msg.layout.dim and msg.layout.dim[0].label == FUZZ:
            return
        self._check('torque command', msg.data)
        self.torques.append(list(msg.data))
        self.n_torques += 1

    def _on_diagnostics(self, msg):
        for status in msg.status:
            self.diagnostics[status.name] = status

    def status(self, name):
        """Return the latest DiagnosticStatus of node ``name``, or None."""
        return self.diagnostics.get(fqn(name))

    def values(self, name):
        """Return the latest diagnostics key/values of node ``name``."""
        status = self.status(name)
        return {} if status is None else {kv.key: kv.value for kv in status.values}

    def reports(self, name, level, words=''):
        """Return True if node ``name`` last reported ``level`` with ``words`` in the text."""
        status = self.status(name)
        return status is not None and status.level == level and words in status.message

    def forget(self, name):
        """Drop what node ``name`` reported (before it restarts)."""
        self.diagnostics.pop(fqn(name), None)

    def error_deg(self, target):
        """Return the latest state's largest joint error to ``target`` (deg)."""
        return float(np.degrees(np.max(np.abs(self.q[-1] - target))))

    def since(self, index):
        """Return the positions of the states after state number ``index`` still kept."""
        return list(self.q)[max(index - self.n_states, -len(self.q)):] if (
            self.n_states > index) else []

    def max_error_deg(self, target, since):
        """Return the largest joint error to ``target`` (deg) of the states after ``since``."""
        recent = self.since(since)
        return float(np.degrees(np.max(np.abs(np.array(recent) - target)))) if recent else 0.0

    def near(self, target, tol_deg, since=0, count=40):
        """Return True if the last ``count`` states since state ``since`` are within tol."""
        if self.n_states - since < count:
            return False
        recent = np.array(list(self.q)[-count:])
        return bool(np.all(np.degrees(np.abs(recent - target)) < tol_deg))

    def summary(self):
        """Return a one-line account for assertion messages."""
        last = np.degrees(self.q[-1]).round(2).tolist() if self.q else None
        levels = {name: (int.from_bytes(s.level, 'little'), s.message)
                  for name, s in self.diagnostics.items()}
        return (f'{self.n_states} states, last q = {last} deg, {self.n_torques} torques, '
                f'bad = {self.bad[:3]}, diagnostics = {levels}')


class NodeProcesses:
    """The suite's nodes, one OS process each, all started from one params file."""

    def __init__(self, directory, parameters):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.params_file = write_params_file(parameters, self.directory / 'params.yaml')
        self.running = {}
        self.started = []

    def start(self, name, *ros_args):
        """Start node ``name`` (``python -m lqrfl_ros.nodes.<name>``); return the Popen."""
        log_path = self.directory / f'{name}.{len(self.started)}.log'
        with open(log_path, 'w') as log:
            process = subprocess.Popen(
                [sys.executable, '-m', NODES[name].module, '--ros-args',
                 '--params-file', str(self.params_file), *ros_args],
                cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
        process.log_path = log_path
        self.running[name] = process
        self.started.append(process)
        return process

    def start_all(self, names=NODE_NAMES):
        """Start every node of ``names``."""
        for name in names:
            self.start(name)

    def kill(self, name):
        """SIGKILL node ``name`` and reap it."""
        process = self.running.pop(name)
        process.kill()
        process.wait(timeout=STOP_TIMEOUT)

    def signal(self, name, signum):
        """Send ``signum`` to node ``name``; return the Popen (not waited for)."""
        process = self.running.pop(name)
        process.send_signal(signum)
        return process

    def log(self, name):
        """Return the output of the latest process of node ``name``."""
        for process in reversed(self.started):
            if process.args[2] == NODES[name].module:
                return process.log_path.read_text()
        return ''

    def close(self):
        """Kill and reap every process still running."""
        for process in self.started:
            if process.poll() is None:
                process.kill()
            process.wait()


@pytest.fixture
def node_processes(tmp_path):
    """Yield ``start(parameters)`` -> NodeProcesses; every process is killed at the end."""
    suites = []

    def start(parameters):
        suites.append(NodeProcesses(tmp_path / f'suite{len(suites)}', parameters))
        return suites[-1]
    try:
        yield start
    finally:
        for suite in suites:
            suite.close()


def in_process_suite(ros, directory, parameters):
    """Add the suite's nodes to the harness executor, as the one-process bootstrap does."""
    path = write_params_file(parameters, Path(directory) / 'params.yaml')
    args = ['--ros-args', '--params-file', str(path)]
    return {name: ros.add(NODES[name].node_class(cli_args=args)) for name in parameters}


def marked(values):
    """Return a raw Float64MultiArray of ``values`` marked as the test's own."""
    msg = Float64MultiArray(data=[float(v) for v in values])
    msg.layout.dim.append(MultiArrayDimension(label=FUZZ, size=len(msg.data),
                                              stride=len(msg.data)))
    return msg


def subscribers(publisher, count):
    """Return a predicate: ``publisher`` has at least ``count`` matched subscriptions."""
    return lambda: publisher.get_subscription_count() >= count


# ----------------------------------------------------------------------- supervisor lost


@pytest.mark.ros
def test_supervisor_lost_warns_keeps_the_last_weights_and_recovers(ros):
    node = ros.add(LqrControllerNode(parameter_overrides=[
        Parameter('weights_timeout', value=0.2)]))
    loop = Loop(ros)
    weights = ros.publisher(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
    assert ros.wait_matched(weights)
    sequence = [([1.0 + k, 2.0, 0.1 * k, 0.2], 1.0 - 0.1 * k) for k in range(5)]
    for q_diag, r in sequence:
        weights.publish(weights_message(q_diag, r))
        ros.spin_for(0.05)
    last = LqrController(q_diag=sequence[-1][0], r=sequence[-1][1]).gain
    assert ros.spin_until(lambda: np.allclose(node.gain, last, **GAIN_TOL))
    # A stall of this loaded machine may already have counted a loss: count from here.
    before = node.health.counters.get('supervisor_lost_events', 0)

    # The supervisor falls silent: WARN on /diagnostics, one event, the last gain kept.
    def lost():
        return (loop.reports('lqr_controller', WARN, 'supervisor lost')
                and loop.values('lqr_controller').get('supervisor_lost_events')
                == str(before + 1))
    assert ros.spin_until(lost), loop.summary()
    status = loop.status('lqr_controller')
    assert status.name == node.get_fully_qualified_name() == '/lqr_controller'
    assert loop.values('lqr_controller')['q_diag'] == str(sequence[-1][0])
    ros.spin_for(0.5)
    assert node.health.counters['supervisor_lost_events'] == before + 1
    assert_allclose(node.gain, last, **GAIN_TOL)

    # It is back: OK again and its new weights are in force; the count stays.
    q_diag, r = [20.0, 10.0, 1.0, 0.5], 0.3
    assert ros.publish_until(weights, weights_message(q_diag, r),
                             lambda: loop.reports('lqr_controller', OK), period=0.1)
    assert_allclose(node.gain, LqrController(q_diag=q_diag, r=r).gain, **GAIN_TOL)
    assert loop.values('lqr_controller')['supervisor_lost_events'] == str(before + 1)


@pytest.mark.ros
def test_controller_stays_warn_until_states_and_weights_are_both_back(ros):
    node = ros.add(LqrControllerNode(parameter_overrides=[
        Parameter('weights_timeout', value=0.2), Parameter('state_timeout', value=0.2),
        Parameter('resume_ramp', value=0.0)]))
    loop = Loop(ros)
    weights = ros.publisher(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
    states = ros.publisher(JointState, topics.JOINT_STATES)
    references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
    assert ros.wait_matched(weights, states, references)
    clock = Clock()
    old, new = ([2.0, 2.0, 0.1, 0.1], 0.5), ([3.0, 3.0, 0.1, 0.1], 0.5)

    def feed(until, weights_of=None, send_states=True):
        # Both streams at once, else the silent one times out while the other starts.
        deadline = time.monotonic() + TIMEOUT
        while not until() and time.monotonic() < deadline:
            if weights_of is not None:
                weights.publish(weights_message(*weights_of))
            if send_states:
                states.publish(joint_state(clock.now().to_msg(), [0.1, 0.2], [0.0, 0.0]))
            ros.spin_for(0.05)
        return until()
    references.publish(joint_state(stamp(0.0), TARGET, [0.0, 0.0]))
    assert feed(lambda: loop.reports('lqr_controller', OK), old), loop.summary()
    # Both fall silent: the controller is stale and has lost the supervisor.
    assert ros.spin_until(lambda: {'stale_state_events', 'supervisor_lost_events'}
                          <= set(loop.values('lqr_controller')))
    assert loop.reports('lqr_controller', WARN), loop.summary()
    # Weights come back first: still WARN while no valid state arrives.
    new_gain = LqrController(q_diag=new[0], r=new[1]).gain
    assert feed(lambda: np.allclose(node.gain, new_gain, **GAIN_TOL), new,
                send_states=False)
    loop.forget('lqr_controller')
    assert feed(lambda: loop.status('lqr_controller') is not None, new, send_states=False)
    assert loop.reports('lqr_controller', WARN), loop.summary()
    # States come back too: OK.
    assert feed(lambda: loop.reports('lqr_controller', OK), new), loop.summary()

    # The other order: both silent, then states come back first: still WARN (the
    # supervisor is lost) after the torque ramp; weights too: OK.
    stale = int(loop.values('lqr_controller')['stale_state_events'])
    assert ros.spin_until(lambda: int(loop.values('lqr_controller')['stale_state_events'])
                          > stale and loop.reports('lqr_controller', WARN)), loop.summary()
    assert node.health.counters['supervisor_lost_events'] >= 2
    count = loop.n_torques
    assert feed(lambda: loop.n_torques > count + 20)
    loop.forget('lqr_controller')
    assert feed(lambda: loop.status('lqr_controller') is not None)
    assert loop.reports('lqr_controller', WARN, 'supervisor'), loop.summary()
    assert feed(lambda: loop.reports('lqr_controller', OK), new), loop.summary()


@pytest.mark.ros
def test_a_state_stamped_in_the_future_locks_states_out_only_until_state_timeout(ros):
    node = ros.add(LqrControllerNode(parameter_overrides=[
        Parameter('state_timeout', value=0.2), Parameter('resume_ramp', value=0.0)]))
    loop = Loop(ros)
    states = ros.publisher(JointState, topics.JOINT_STATES)
    references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
    assert ros.wait_matched(states, references, loop.torque_subscription)
    clock = Clock()

    def state():
        return joint_state(clock.now().to_msg(), [0.1, 0.2], [0.0, 0.0])
    references.publish(joint_state(stamp(0.0), TARGET, [0.0, 0.0]))
    assert ros.publish_until(states, state, lambda: loop.n_torques > 0)
    future = joint_state(stamp(clock.now().nanoseconds * 1e-9 + 3600.0), [0.1, 0.2],
                         [0.0, 0.0])
    count = loop.n_torques
    states.publish(future)
    assert ros.spin_until(lambda: loop.n_torques > count)

    # The real states go "backward" now: refused, then zero torque after state_timeout,
    # then stamps are ordered afresh and the real states are answered again.
    def recovered():
        new = list(loop.torques)[count - loop.n_torques:]
        zeros = [i for i, tau in enumerate(new) if tau == [0.0, 0.0]]
        return bool(zeros) and any(tau != [0.0, 0.0] for tau in new[zeros[0]:])
    assert ros.publish_until(states, state, recovered, period=0.02), list(loop.torques)
    assert node.health.counters['refused_joint_state'] >= 1
    assert node.health.counters['stale_state_events'] >= 1


@pytest.mark.ros
@pytest.mark.parametrize('text', ['plant_sim:\n  ros__parameters:\n    tau_max: [1.0,\n',
                                  '- plant_sim\n- ros__parameters\n'],
                         ids=['unclosed-list', 'not-a-mapping'])
def test_a_params_file_that_is_not_valid_yaml_exits_1_with_one_line(tmp_path, text):
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    result = subprocess.run([sys.executable, '-m', 'lqrfl_ros.nodes.plant_sim', '--ros-args',
                             '--params-file', str(path)], cwd=REPO, capture_output=True,
                            text=True, timeout=60.0)
    assert result.returncode == 1, result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith('error:')]
    assert len(errors) == 1 and 'params file' in errors[0], result.stderr
    assert 'Traceback' not in result.stderr, result.stderr


@pytest.mark.ros
def test_plant_holds_the_last_valid_torque_then_zero_after_command_timeout(ros):
    plant = ros.add(NODES['plant_sim'].node_class(parameter_overrides=[
        Parameter('publish_rate', value=100.0), Parameter('physics_rate', value=1000.0),
        Parameter('command_timeout', value=60.0)]))
    loop = Loop(ros)
    commands = ros.publisher(Float64MultiArray, topics.JOINT_TORQUE_CMD)
    assert ros.wait_matched(commands)
    commands.publish(marked([0.5, -50.0]))
    assert ros.spin_until(lambda: loop.effort and loop.effort[-1] == [0.5, -TAU_MAX])
    for values in ([math.nan, 0.0], [1.0], [0.0, math.inf, 0.0]):
        commands.publish(marked(values))
    assert ros.spin_until(lambda: plant.health.counters.get('refused_torque_command') == 3)
    since = loop.n_states
    assert ros.spin_until(lambda: loop.n_states > since + 5)
    assert loop.effort[-1] == [0.5, -TAU_MAX]
    # Without a valid command for command_timeout: zero torque.
    assert plant.set_parameters([Parameter('command_timeout', value=0.05)])[0].successful
    assert ros.spin_until(lambda: loop.effort[-1] == [0.0, 0.0])
    assert not loop.bad


# ----------------------------------------------------------------------- diagnostics


@pytest.mark.ros
def test_every_node_publishes_diagnostics_with_refusal_counters(ros, tmp_path):
    nodes = in_process_suite(ros, tmp_path, realtime_parameters())
    loop = Loop(ros)
    assert ros.spin_until(lambda: all(loop.status(name) for name in NODE_NAMES),
                          START_TIMEOUT), loop.summary()
    for name in NODE_NAMES:
        status = loop.status(name)
        assert status.name == nodes[name].get_fully_qualified_name() == fqn(name)
        assert status.level in (DiagnosticStatus.OK, DiagnosticStatus.WARN,
                                DiagnosticStatus.ERROR)
        assert status.message and status.hardware_id == 'lqrfl_ros'

    states = ros.publisher(JointState, topics.JOINT_STATES)
    references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
    torques = ros.publisher(Float64MultiArray, topics.JOINT_TORQUE_CMD)
    weights = ros.publisher(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
    targets = ros.publisher(PointStamped, topics.TARGET_POINT)
    # Each subscriber of the suite plus the watcher's own subscription where it has one.
    for publisher, count in [(states, 3), (references, 3), (torques, 2), (weights, 1),
                             (targets, 1)]:
        assert ros.spin_until(subscribers(publisher, count)), publisher.topic_name

    bad_state = joint_state(stamp(0.0), [0.1, 0.2], [0.0, 0.0])
    bad_state.name, bad_state.header.frame_id = ['joint1', 'joint3'], FUZZ
    bad_reference = joint_state(stamp(0.0), [math.nan, 0.2], [0.0, 0.0])
    bad_reference.header.frame_id = FUZZ
    bad_torque = marked([1.0, 2.0, 3.0])
    bad_target = PointStamped()
    bad_target.point.x = math.inf
    states.publish(bad_state)
    references.publish(bad_reference)
    torques.publish(bad_torque)
    targets.publish(bad_target)
    # The controller checks weights on its weights tick, and weights the supervisor sends
    # before that tick supersede the bad ones unchecked: send them until they are checked.
    controller = nodes['lqr_controller'].health.counters
    assert ros.publish_until(weights, Float64MultiArray(data=[1.0, 1.0, 0.0, 0.0, -1.0]),
                             lambda: controller.get('refused_weights', 0) >= 1)
    expected = {'plant_sim': ['refused_torque_command'],
                'ik_trajectory': ['refused_target_point'],
                'lqr_controller': ['refused_joint_state', 'refused_reference',
                                   'refused_weights'],
                'fuzzy_supervisor': ['refused_joint_state', 'refused_reference']}

    def counted():
        return all(loop.values(name).get(key) == '1'
                   for name, keys in expected.items() for key in keys)
    assert ros.spin_until(counted), {name: loop.values(name) for name in NODE_NAMES}
    assert not loop.bad


# ----------------------------------------------------------------------- start order


ORDERS = {
    'controller_first': ('lqr_controller', 'fuzzy_supervisor', 'ik_trajectory', 'plant_sim'),
    'plant_first': ('plant_sim', 'ik_trajectory', 'fuzzy_supervisor', 'lqr_controller'),
}


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('order, signum', [
    pytest.param('controller_first', signal.SIGINT, id='controller_first-SIGINT'),
    pytest.param('plant_first', signal.SIGTERM, id='plant_first-SIGTERM')])
def test_any_start_order_converges_and_every_node_stops_cleanly(ros, node_processes, order,
                                                                signum):
    loop = Loop(ros)
    suite = node_processes(realtime_parameters())
    for name in ORDERS[order]:
        suite.start(name)
        # The next node starts only once this one runs (its diagnostics arrived).
        assert ros.spin_until(lambda: loop.status(name) is not None, START_TIMEOUT), \
            suite.log(name)
    assert ros.spin_until(lambda: loop.near(TARGET, 2.0), LOOP_TIMEOUT), loop.summary()
    assert not loop.bad, loop.bad[:5]

    # The controller goes first, while the plant runs: its last command is the zero it
    # sends on the way out, so the plant holds zero torque at once.
    for name in ('lqr_controller', 'fuzzy_supervisor', 'ik_trajectory', 'plant_sim'):
        process = suite.signal(name, signum)
        assert ros.spin_until(lambda: process.poll() is not None, STOP_TIMEOUT), name
        assert process.returncode == 0, suite.log(name)
        if name == 'lqr_controller':
            assert any(tau != [0.0, 0.0] for tau in loop.torques)
            assert ros.spin_until(lambda: loop.torques[-1] == [0.0, 0.0]), loop.torques[-1]
            since = loop.n_states
            assert ros.spin_until(lambda: loop.n_states > since + 5)
            assert loop.effort[-1] == [0.0, 0.0]
    assert not loop.bad, loop.bad[:5]


# ----------------------------------------------------------------------- restart


@pytest.mark.ros
@pytest.mark.slow
def test_killed_nodes_restart_and_the_loop_recovers(ros, node_processes):
    loop = Loop(ros)
    suite = node_processes(realtime_parameters(lqr_controller={'weights_timeout': 0.5}))
    suite.start_all()
    gains = ros.inbox(Float64MultiArray, topics.LQR_GAIN, LATCHED_QOS)
    assert ros.spin_until(lambda: loop.near(TARGET, 2.0), START_TIMEOUT + LOOP_TIMEOUT), \
        loop.summary()

    # Controller killed: after command_timeout the plant applies zero torque; it stays finite.
    suite.kill('lqr_controller')
    loop.forget('lqr_controller')
    assert ros.spin_until(lambda: loop.reports('plant_sim', WARN, 'no torque command')
                          and loop.effort[-1] == [0.0, 0.0]), loop.summary()
    # Restarted: it controls again and takes the loop to a new target.
    suite.start('lqr_controller')
    assert ros.spin_until(lambda: loop.reports('lqr_controller', OK), START_TIMEOUT), \
        suite.log('lqr_controller')
    goal_deg = [40.0, 70.0]
    goal = np.radians(goal_deg)
    targets = ros.publisher(PointStamped, topics.TARGET_POINT)
    assert ros.wait_matched(targets)
    # Sent again only if it was lost (a re-send restarts the move from where it has got to).
    assert ros.publish_until(targets, target_point(goal_deg), lambda: loop.reference is not None
                             and not np.allclose(loop.reference, TARGET, atol=1e-3), period=3.0)
    assert ros.spin_until(lambda: loop.near(goal, 2.0), LOOP_TIMEOUT), loop.summary()

    # Plant killed: the controller goes stale (zero torque); a fresh plant starts at rest
    # at q = 0 (sim time 0) and the controller takes it back to the goal.
    old_sim_time = float(loop.values('plant_sim')['sim_time'])
    suite.kill('plant_sim')
    assert ros.spin_until(lambda: loop.reports('lqr_controller', WARN, 'no valid joint state')
                          and loop.torques[-1] == [0.0, 0.0]), loop.summary()
    assert int(loop.values('lqr_controller')['stale_state_events']) >= 1
    loop.forget('plant_sim')
    since = loop.n_states
    suite.start('plant_sim')
    assert ros.spin_until(lambda: loop.status('plant_sim') is not None and float(
        loop.values('plant_sim')['sim_time']) < old_sim_time, START_TIMEOUT), \
        suite.log('plant_sim')
    assert ros.spin_until(lambda: loop.near(goal, 2.0, since=since), LOOP_TIMEOUT), \
        loop.summary()
    assert ros.spin_until(lambda: loop.reports('lqr_controller', OK)), loop.summary()

    # Supervisor killed: WARN, the last gain stays in force; restarted: OK again.
    suite.kill('fuzzy_supervisor')
    assert ros.spin_until(lambda: loop.reports('lqr_controller', WARN, 'supervisor lost')), \
        loop.summary()
    assert int(loop.values('lqr_controller')['supervisor_lost_events']) >= 1
    kept, count = list(gains.latest.data), len(gains)
    ros.spin_for(1.0)
    assert len(gains) == count and list(gains.latest.data) == kept
    assert loop.near(goal, 2.0)
    loop.forget('fuzzy_supervisor')
    suite.start('fuzzy_supervisor')
    assert ros.spin_until(lambda: loop.reports('lqr_controller', OK), START_TIMEOUT), \
        suite.log('fuzzy_supervisor')
    assert len(gains) > count
    assert not loop.bad, loop.bad[:5]


def shm_segments(pid='self'):
    """Return the Fast DDS shared-memory segments that process ``pid`` has mapped."""
    with open(f'/proc/{pid}/maps') as maps:
        return {line.split()[-1] for line in maps if '/dev/shm/fastrtps_' in line}


@pytest.mark.parametrize('environ, changed, expected', [
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, True,
     {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
      'FASTRTPS_DEFAULT_PROFILES_FILE': str(config_path(transport.PROFILE))}),
    ({}, True, {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, True,
     {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'FASTDDS_BUILTIN_TRANSPORTS': 'SHM'}, False,
     None),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
      'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'}, False, None),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '192.0.2.7'}, False,
     None)], ids=['localhost', 'unset', 'subnet', 'user-transports', 'user-profile',
                  'static-peers'])
def test_the_transport_is_udp_unless_the_user_chose_one(environ, changed, expected):
    given = dict(environ)
    assert transport.prefer_udp(environ) is changed
    assert environ == (given if expected is None else expected)
    # Again, as a node started by the bootstrap does, and after a LOCALHOST set anew.
    assert transport.prefer_udp(environ) is False and environ == (expected or given)
    if changed and given.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST':
        environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        assert transport.prefer_udp(environ) and environ == expected


@pytest.mark.ros
def test_a_node_process_and_the_test_process_map_no_shared_memory(ros, node_processes):
    # A killed peer can leave nothing behind in a shared segment for either to trip over.
    loop = Loop(ros)
    plant = node_processes(realtime_parameters()).start('plant_sim')
    assert ros.spin_until(lambda: loop.n_states > 10, START_TIMEOUT), loop.summary()
    assert shm_segments(plant.pid) == set()
    assert shm_segments() == set()


# ----------------------------------------------------------------------- lqrfl run, SIGINT


def child_pids(pid):
    """Return the PIDs whose parent is ``pid`` (from /proc)."""
    children = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as stat:
                fields = stat.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            children.append(int(entry))
    return children


def alive(pid):
    """Return True while process ``pid`` exists (a zombie counts: nobody reaped it)."""
    return os.path.exists(f'/proc/{pid}')


def start_lqrfl_run_processes(directory, **environ):
    """Start ``lqrfl run --processes`` in realtime; return the process and its log's path."""
    log_path = directory / 'lqrfl_run.log'
    with open(log_path, 'w') as log:
        process = subprocess.Popen(
            [sys.executable, '-m', 'lqrfl_ros.cli.main', 'run', '--processes', '--mode',
             'realtime', '--control-rate', str(RATES.control), '--supervisor-rate',
             str(RATES.supervisor)],
            cwd=REPO, stdout=log, stderr=subprocess.STDOUT, env={**os.environ, **environ})
    return process, log_path


def kill_all(process, children):
    """SIGKILL ``process`` and its ``children`` (pids) that are still there; reap it."""
    for pid in children + [process.pid]:
        if alive(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    process.wait()


@pytest.mark.ros
@pytest.mark.slow
def test_lqrfl_run_processes_sigint_stops_every_child(ros, tmp_path):
    loop = Loop(ros)
    process, log_path = start_lqrfl_run_processes(tmp_path)
    children = []
    try:
        def running():
            return (all(loop.status(name) for name in NODE_NAMES) and loop.n_states > 0
                    and loop.n_torques > 0)
        assert ros.spin_until(running, START_TIMEOUT), log_path.read_text()
        children = child_pids(process.pid)
        assert len(children) == len(NODE_NAMES), children
        process.send_signal(signal.SIGINT)
        assert ros.spin_until(lambda: process.poll() is not None, STOP_TIMEOUT)
        assert process.returncode == 0, log_path.read_text()
        assert ros.spin_until(lambda: not any(map(alive, children)), STOP_TIMEOUT), children
        assert 'Traceback' not in log_path.read_text(), log_path.read_text()
    finally:
        kill_all(process, children)


@pytest.mark.slow
def test_lqrfl_run_processes_killed_leaves_no_orphan_and_no_file(tmp_path):
    # kill -9 of the bootstrap: no handler of its runs, yet its children must die with it
    # and nothing it wrote may be left (its params file lives in memory).
    scratch = tmp_path / 'tmp'
    scratch.mkdir()
    process, log_path = start_lqrfl_run_processes(tmp_path, TMPDIR=str(scratch))
    children = []
    try:
        deadline = time.monotonic() + START_TIMEOUT
        while len(children) < len(NODE_NAMES) and time.monotonic() < deadline:
            time.sleep(0.2)
            children = child_pids(process.pid)
        assert len(children) == len(NODE_NAMES), (children, log_path.read_text())
        # Let every node get past its start-up, where the parent-death request is made.
        time.sleep(3.0)
        process.kill()
        process.wait()
        deadline = time.monotonic() + STOP_TIMEOUT
        while any(map(alive, children)) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(map(alive, children)), (children, log_path.read_text())
        assert list(scratch.iterdir()) == []
    finally:
        kill_all(process, children)


# ----------------------------------------------------------------------- message loss


class DropRelay:
    """Forward ``source`` to ``destination``, dropping a seeded random ``share``."""

    def __init__(self, node, source, destination, share, seed=0):
        self.share, self._rng = share, random.Random(seed)
        self.received = self.forwarded = 0
        self._pub = node.create_publisher(JointState, destination, STREAM_QOS)
        node.create_subscription(JointState, source, self._on_state, STREAM_QOS)

    def _on_state(self, msg):
        self.received += 1
        if self._rng.random() >= self.share:
            self.forwarded += 1
            self._pub.publish(msg)

    @property
    def dropped_share(self):
        """Return the share of received states not forwarded."""
        return 1.0 - self.forwarded / max(self.received, 1)


@pytest.mark.ros
@pytest.mark.slow
def test_thirty_percent_state_loss_still_converges(ros, node_processes):
    raw = 'joint_states_raw'
    loop = Loop(ros, states_topic=raw)
    relay = DropRelay(ros.probe, raw, topics.JOINT_STATES, share=0.3, seed=7)
    suite = node_processes(realtime_parameters())
    suite.start('plant_sim', '-r', f'{topics.JOINT_STATES}:={raw}')
    suite.start_all(['ik_trajectory', 'lqr_controller', 'fuzzy_supervisor'])
    assert ros.spin_until(lambda: loop.near(TARGET, 1.0, count=100),
                          START_TIMEOUT + LOOP_TIMEOUT), loop.summary()
    ros.spin_for(2.0)
    final = loop.error_deg(TARGET)
    assert final < 1.0, loop.summary()
    assert loop.near(TARGET, 1.0, count=100), loop.summary()
    assert not loop.bad, loop.bad[:5]
    assert relay.received > 500 and 0.2 < relay.dropped_share < 0.4
    print(f'message loss: dropped {relay.dropped_share:.3f} of {relay.received} states, '
          f'final error {final:.4f} deg, controller stale events '
          f'{loop.values("lqr_controller").get("stale_state_events", "0")}')


# ----------------------------------------------------------------------- fuzz


BAD_FLOATS = (math.nan, math.inf, -math.inf, 1e300, -1e300, 1e308)
BAD_NAMES = (['joint1', 'joint3'], ['joint1'], ['joint1', 'joint1'], [],
             ['joint1', 'joint2', 'joint3'], ['JOINT1', 'joint2'], ['', ''])


def bad_vector(rng, length):
    """Return a vector of the wrong length, or of ``length`` with a NaN / Inf / huge entry."""
    if rng.random() < 0.3:
        size = rng.choice([n for n in (0, 1, 3, 5, 6, 64) if n != length])
        return [rng.uniform(-1.0, 1.0) for _ in range(size)]
    values = [rng.uniform(-1.0, 1.0) for _ in range(length)]
    values[rng.randrange(length)] = rng.choice(BAD_FLOATS)
    return values


def bad_joint_state(rng, now):
    """Return a JointState with bad values, lengths or names (stamped 0 or now)."""
    msg = JointState()
    msg.header.stamp = rng.choice([stamp(0.0), now])
    msg.header.frame_id = FUZZ
    msg.name = list(JOINT_NAMES)
    msg.position, msg.velocity = [0.1, 0.2], [0.0, 0.0]
    if rng.random() < 0.3:
        msg.name = list(rng.choice(BAD_NAMES))
    elif rng.random() < 0.5:
        msg.position = bad_vector(rng, 2)
    else:
        msg.velocity = bad_vector(rng, 2)
    return msg


def bad_array(rng, length, mark):
    """Return a Float64MultiArray of bad values (marked so the watcher skips it)."""
    values = bad_vector(rng, length)
    return marked(values) if mark else Float64MultiArray(data=values)


def bad_weights(rng):
    """Return weights refused or unusable: bad values, q < 0 or r <= 0."""
    if rng.random() < 0.3:
        values = [1.0, 1.0, 0.1, 0.1, rng.choice([0.0, -1.0, -1e300])]
        values[rng.randrange(4)] *= -1.0 if rng.random() < 0.5 else 1.0
        return Float64MultiArray(data=values)
    return bad_array(rng, 5, mark=False)


BAD_POINTS = ((math.nan, 0.3), (0.3, math.inf), (-math.inf, math.nan), (1e300, 0.0),
              (5.0, 5.0), (0.0, 0.0), (0.01, 0.02), (0.0, -1e308))


def bad_target(rng):
    """Return a non-finite or unreachable target point."""
    msg = PointStamped()
    msg.point.x, msg.point.y = rng.choice(BAD_POINTS)
    return msg


@pytest.mark.ros
@pytest.mark.slow
# Huge weights overflow inside the refused Riccati solve: expected, and refused.
@pytest.mark.filterwarnings('ignore:overflow encountered:RuntimeWarning')
@pytest.mark.filterwarnings('ignore:invalid value encountered:RuntimeWarning')
def test_random_bad_messages_never_make_nan_and_the_loop_converges(ros, tmp_path):
    nodes = in_process_suite(ros, tmp_path, realtime_parameters())
    loop = Loop(ros)
    publishers = {
        'joint_state': ros.publisher(JointState, topics.JOINT_STATES),
        'reference': ros.publisher(JointState, topics.DESIRED_JOINT_STATES),
        'torque_command': ros.publisher(Float64MultiArray, topics.JOINT_TORQUE_CMD),
        'weights': ros.publisher(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS),
        'target_point': ros.publisher(PointStamped, topics.TARGET_POINT),
    }
    for kind, count in [('joint_state', 3), ('reference', 3), ('torque_command', 2),
                        ('weights', 1), ('target_point', 1)]:
        assert ros.spin_until(subscribers(publishers[kind], count)), kind
    # Midway through the step response, so the bad messages hit a moving loop.
    assert ros.spin_until(lambda: loop.n_states > 0 and loop.error_deg(TARGET) < 60.0,
                          LOOP_TIMEOUT), loop.summary()
    rng = random.Random(4)
    make = {
        'joint_state': lambda now: bad_joint_state(rng, now),
        'reference': lambda now: bad_joint_state(rng, now),
        'torque_command': lambda now: bad_array(rng, 2, mark=True),
        'weights': lambda now: bad_weights(rng),
        'target_point': lambda now: bad_target(rng),
    }
    clock = Clock()
    sent = dict.fromkeys(make, 0)
    for _ in range(400):
        kind = rng.choice(list(make))
        publishers[kind].publish(make[kind](clock.now().to_msg()))
        sent[kind] += 1
        ros.spin_for(0.005)
    since = loop.n_states
    assert ros.spin_until(lambda: loop.near(TARGET, 2.0, since=since), LOOP_TIMEOUT), \
        loop.summary()
    assert not loop.bad, loop.bad[:5]
    assert loop.n_torques > 100 and loop.n_states > 100
    # Each input counted its refusals (some of the huge-but-finite values are usable).
    counters = {name: node.health.counters for name, node in nodes.items()}
    for name, key in [('plant_sim', 'refused_torque_command'),
                      ('ik_trajectory', 'refused_target_point'),
                      ('lqr_controller', 'refused_joint_state'),
                      ('lqr_controller', 'refused_reference'),
                      ('lqr_controller', 'refused_weights'),
                      ('fuzzy_supervisor', 'refused_joint_state'),
                      ('fuzzy_supervisor', 'refused_reference')]:
        assert counters[name].get(key, 0) > 0, (name, key, counters, sent)
    assert counters['ik_trajectory']['refused_target_point'] <= sent['target_point']
    health = nodes['lqr_controller'].health
    print(f'fuzz: sent {sent}, counters {counters}, controller level '
          f'{int.from_bytes(health.level, "little")} {health.message!r}, '
          f'final error {loop.error_deg(TARGET):.4f} deg')


def hostile_values(rng, spec):
    """Return a few values no sane user sets for ``spec``: out of range, NaN, wrong kind."""
    default = spec.default
    numbers = [1e308, -1e308, 1e-308, -1.0, 0.0, math.nan, math.inf, -math.inf]
    if isinstance(default, bool):
        pool = ['yes', 1, 0.5, [True]]
    elif isinstance(default, str):
        pool = ['', 'nonsense', '../../etc/passwd', 3.0, ['realtime']]
    elif isinstance(default, int):
        pool = [2 ** 62, -(2 ** 62), -1, 0, 1.5, 'ten']
    elif isinstance(default, float):
        pool = numbers + ['1.0', [1.0], True]
    else:
        length = len(default)
        pool = [[rng.choice(numbers)] * length, [1.0] * (length + 3), [],
                [1.0] * max(length - 1, 0), ['a'] * length, 2.0]
    return rng.sample(pool, k=min(3, len(pool)))


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.filterwarnings('ignore:overflow encountered:RuntimeWarning')
@pytest.mark.filterwarnings('ignore:invalid value encountered:RuntimeWarning')
def test_hostile_parameters_and_messages_kill_nothing_and_the_loop_reconverges(ros, tmp_path):
    # Every writable parameter of every node (use_sim_time too) gets hostile values while
    # the loop runs and bad messages arrive on every input; then the defaults come back.
    nodes = in_process_suite(ros, tmp_path, realtime_parameters())
    loop = Loop(ros, tau_limit=MAX_TORQUE)
    assert ros.spin_until(lambda: loop.n_states > 0 and loop.error_deg(TARGET) < 60.0,
                          LOOP_TIMEOUT), loop.summary()
    rng = random.Random(15)
    writable = [(name, spec) for name, node in nodes.items()
                for spec in NODES[name].specs if not spec.read_only]
    original = {(name, spec.name): nodes[name].get_parameter(spec.name).value
                for name, spec in writable}
    states = ros.publisher(JointState, topics.JOINT_STATES)
    weights = ros.publisher(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
    clock = Clock()
    attempts = accepted = 0
    for name, spec in writable + [(name, None) for name in nodes]:
        values = hostile_values(rng, spec) if spec is not None else [True, 'x']
        for value in values:
            attempts += 1
            parameter = Parameter(spec.name if spec is not None else 'use_sim_time',
                                  value=value)
            try:
                result = nodes[name].set_parameters([parameter])[0]
                accepted += result.successful
            except Exception as exc:  # rclpy refuses a value of the wrong type by raising
                assert type(exc).__name__ in ('InvalidParameterTypeException',
                                              'InvalidParameterValueException',
                                              'TypeError', 'ValueError'), exc
            states.publish(bad_joint_state(rng, clock.now().to_msg()))
            weights.publish(bad_weights(rng))
            ros.spin_for(0.01)
    ros.spin_for(1.0)
    for (name, parameter), value in original.items():
        result = nodes[name].set_parameters([Parameter(parameter, value=value)])[0]
        assert result.successful, (name, parameter, result.reason)
    # Retarget, so a hostile trajectory parameter taken meanwhile does not count.
    nodes['ik_trajectory'].set_parameters([Parameter('trajectory', value='quintic')])
    nodes['ik_trajectory'].set_parameters([Parameter('trajectory', value='step')])
    since = loop.n_states
    assert ros.spin_until(lambda: loop.near(TARGET, 2.0, since=since), LOOP_TIMEOUT), \
        loop.summary()
    assert not loop.bad, loop.bad[:5]
    for name, node in nodes.items():
        assert node.get_parameter('use_sim_time').value is False, name
    print(f'parameter fuzz: {attempts} hostile values on {len(writable)} parameters, '
          f'{accepted} accepted (in range), final error {loop.error_deg(TARGET):.4f} deg')


# ----------------------------------------------------------------------- soak


SOAK_SECONDS = float(os.environ.get('LQRFL_SOAK_SECONDS', '20'))
SOAK_TARGETS_DEG = ([40.0, 70.0], [90.0, 30.0], [60.0, 60.0], [75.0, 45.0])
SOAK_WINDOW = 2.0
SOAK_HOLD = 4.0
RSS_GROWTH_LIMIT_MB = 30.0


def rss_mb():
    """Return this process's resident set size (MB) from /proc/self/status."""
    with open('/proc/self/status') as status:
        for line in status:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError('no VmRSS in /proc/self/status')


@pytest.mark.ros
@pytest.mark.slow
def test_soak_at_default_rates_moving_target(ros, tmp_path):
    nodes = in_process_suite(ros, tmp_path, realtime_parameters(rates=Rates()))
    plant = nodes['plant_sim']
    loop = Loop(ros)
    targets = ros.publisher(PointStamped, topics.TARGET_POINT)
    assert ros.wait_matched(targets)
    # Warm-up: the loop runs and has converged once (caches, DDS buffers filled).
    assert ros.spin_until(lambda: loop.near(TARGET, 2.0, count=200),
                          START_TIMEOUT + LOOP_TIMEOUT), loop.summary()
    rss_start = rss_mb()
    loop.max_tracking_error = 0.0
    start = time.monotonic()
    windows = []
    goal = TARGET
    next_target = 0
    while time.monotonic() - start < SOAK_SECONDS:
        if time.monotonic() - start >= next_target * SOAK_HOLD:
            goal_deg = SOAK_TARGETS_DEG[next_target % len(SOAK_TARGETS_DEG)]
            targets.publish(target_point(goal_deg))
            goal = np.radians(goal_deg)
            next_target += 1
        before = (plant.sim_time, loop.n_states)
        ros.spin_for(SOAK_WINDOW)
        windows.append((plant.sim_time - before[0], loop.n_states - before[1]))
    # The last target is reached however slowly the plant ran.
    assert ros.spin_until(lambda: loop.near(goal, 2.0, count=200), LOOP_TIMEOUT), \
        loop.summary()
    rss_end = rss_mb()
    assert all(sim > 0.0 and states > 0 for sim, states in windows), windows
    assert not loop.bad, loop.bad[:5]
    assert math.degrees(loop.max_tracking_error) < 60.0
    assert rss_end - rss_start < RSS_GROWTH_LIMIT_MB, (rss_start, rss_end)
    counters = nodes['lqr_controller'].health.counters
    print(f'soak: {SOAK_SECONDS:.0f} s wall, {len(windows)} windows, plant sim time per '
          f'{SOAK_WINDOW:.0f} s window {min(w[0] for w in windows):.3f}..'
          f'{max(w[0] for w in windows):.3f} s, RSS {rss_start:.1f} -> {rss_end:.1f} MB, '
          f'max tracking error {math.degrees(loop.max_tracking_error):.2f} deg, final error '
          f'{loop.error_deg(goal):.4f} deg, controller counters {counters}')
