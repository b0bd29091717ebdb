"""
Hostile and careless use of the nodes and the command line.

Parameters out of any sane range, clocks switched at run time, weights stable only on
paper, floods of bad input, a plant pushed to diverge.

The nodes are built on an executor without spinning where that is enough, and run as
processes where the behaviour is the process's (its log).
"""

import math
import os
import signal
import subprocess
import sys
import time

from lqrfl_ros.core.arm.linear_models import paper_model
from lqrfl_ros.core.control.lqr import LqrController
from lqrfl_ros.core.control.riccati import (check_sampled_stability, LqrDesignError,
                                            sampled_spectral_radius, zero_order_hold)
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.nodes.lqr_controller import LqrControllerNode
from lqrfl_ros.nodes.plant_sim import MAX_SPEED, MAX_TORQUE, PlantSimNode
from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.diagnostics import ERROR, OK
from lqrfl_ros.ros.log_limit import line_key, LogLimiter, with_held
from lqrfl_ros.ros.messages import joint_state, torque_command, weights_message
from lqrfl_ros.ros.modes import check_sim_time
from lqrfl_ros.ros.parameters import StartupError
from lqrfl_ros.ros.qos import LATCHED_QOS
from lqrfl_ros.ros.spin import ORPHAN_STOP_TIMEOUT, orphaned, PARENT_PID_ENV
from lqrfl_ros.suite.bootstrap import SuiteConfig
from lqrfl_ros.suite.params_files import ParamsFileError, suite_parameters
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from ros_harness import stamp
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ------------------------------------------------------------------ the clock of a mode


def test_sim_time_must_be_what_the_mode_needs():
    assert check_sim_time('lockstep', True) is True
    assert check_sim_time('realtime', False) is False
    assert check_sim_time('lockstep', False, clock_source=True) is False
    with pytest.raises(ValueError, match='set use_sim_time:=true'):
        check_sim_time('lockstep', False)
    with pytest.raises(ValueError, match='wall clock'):
        check_sim_time('realtime', True)
    with pytest.raises(ValueError, match='this node is the clock'):
        check_sim_time('lockstep', True, clock_source=True)


@pytest.mark.ros
@pytest.mark.parametrize('name', sorted(NODES))
def test_no_node_lets_use_sim_time_change_at_run_time(ros, name):
    # Realtime: a switch to sim time would silently stop the node's timers.
    node = ros.add(NODES[name].node_class())
    result = node.set_parameters([Parameter('use_sim_time', value=True)])[0]
    assert not result.successful and 'use_sim_time' in result.reason
    assert node.get_parameter('use_sim_time').value is False


@pytest.mark.ros
@pytest.mark.parametrize('name, overrides, match', [
    ('lqr_controller', [Parameter('mode', value='lockstep')], 'set use_sim_time:=true'),
    ('fuzzy_supervisor', [Parameter('use_sim_time', value=True)], 'wall clock'),
    ('plant_sim', [Parameter('mode', value='lockstep'), Parameter('use_sim_time', value=True)],
     'this node is the clock'),
])
def test_a_clock_the_mode_cannot_run_on_is_a_startup_error(ros, name, overrides, match):
    with pytest.raises(StartupError, match=match):
        NODES[name].node_class(parameter_overrides=overrides)


# ------------------------------------------------------------------------ plant ranges


@pytest.mark.ros
@pytest.mark.parametrize('name, value', [
    ('tau_max', [1e308, 1e308]), ('tau_max', [MAX_TORQUE * 2.0, 1.0]),
    ('tau_max', [math.nan, 1.0]), ('noise_std', [1e10, 0.0, 0.0, 0.0]),
    ('noise_std', [0.0, 0.0, 0.0, -1.0]), ('disturbance_torque', [1e6, 0.0]),
    ('arm.m1', 1e9), ('arm.iz2', 1e-12), ('arm.l1', math.inf), ('command_timeout', math.nan),
])
def test_plant_refuses_values_no_arm_of_this_kind_has(ros, name, value):
    plant = ros.add(PlantSimNode())
    before = plant.get_parameter(name).value
    result = plant.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful, (name, value)
    assert plant.get_parameter(name).value == before


@pytest.mark.ros
def test_plant_holds_its_last_state_when_the_motion_diverges_and_recovers(ros):
    # A light arm under the largest torque: within 14 steps the joints spin up past any
    # real speed. The plant must stay finite, say ERROR, and recover.
    light = [Parameter('arm.m1', value=0.1), Parameter('arm.m2', value=0.1),
             Parameter('arm.iz1', value=1e-3), Parameter('arm.iz2', value=1e-3),
             Parameter('tau_max', value=[MAX_TORQUE, MAX_TORQUE])]
    plant = ros.add(PlantSimNode(parameter_overrides=light))
    plant._on_command(serialize_message(torque_command([MAX_TORQUE, -MAX_TORQUE])))
    for _ in range(2000):
        plant._advance()
        assert np.all(np.isfinite(plant.state))
        assert np.max(np.abs(plant.state[2:])) <= MAX_SPEED
    # Each time it spins past the cut-off it is stopped where it was: one episode each.
    assert plant.health.counters['nonfinite_state_events'] > 1
    while plant.health.level != ERROR:
        plant._advance()
    assert 'diverged' in plant.health.message and 'stopped' in plant.health.message
    held = plant.state
    assert_allclose(held[2:], 0.0, rtol=0.0, atol=0.0)
    # Sane inputs again: zero torque, the paper's arm. The arm integrates again from rest.
    plant._on_command(serialize_message(torque_command([0.0, 0.0])))
    assert all(r.successful for r in plant.set_parameters([
        Parameter('arm.m1', value=0.53), Parameter('arm.m2', value=0.33),
        Parameter('arm.iz1', value=0.013), Parameter('arm.iz2', value=0.016)]))
    for _ in range(1000):
        plant._advance()
        assert plant.health.level == OK
    assert_allclose(plant.state, held, rtol=0.0, atol=0.0)  # at rest under zero torque


def test_after_a_divergence_zero_torque_brings_the_plant_back(ros):
    """
    The light arm of the test above diverges; then zero torque, nothing else changed.

    Held at its speed, the state was over the cut-off again after a step or two of zero
    torque, and the plant stayed in ERROR with a frozen state until ``~/reset``.
    """
    light = [Parameter('arm.m1', value=0.1), Parameter('arm.m2', value=0.1),
             Parameter('arm.iz1', value=1e-3), Parameter('arm.iz2', value=1e-3),
             Parameter('tau_max', value=[MAX_TORQUE, MAX_TORQUE])]
    plant = ros.add(PlantSimNode(parameter_overrides=light))
    plant._on_command(serialize_message(torque_command([MAX_TORQUE, -MAX_TORQUE])))
    while plant.health.level != ERROR:
        plant._advance()
    plant._on_command(serialize_message(torque_command([0.0, 0.0])))
    for _ in range(100):
        plant._advance()
        assert plant.health.level == OK, plant.health.message
    assert plant.health.counters['nonfinite_state_events'] == 1
    assert np.all(np.isfinite(plant.state)) and np.all(plant.state[2:] == 0.0)


# --------------------------------------------------------- weights stable only on paper


def test_sampled_stability_of_the_zero_order_hold():
    # The double integrator ddx = u: with u = -k (x, dx) held for dt, the loop is stable
    # exactly when the sampled poles are inside the unit circle; a huge gain is not.
    a, b = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    dt = 1e-3
    ad, bd = zero_order_hold(a, b, dt)
    assert_allclose(ad, [[1.0, dt], [0.0, 1.0]], rtol=0.0, atol=1e-15)
    assert_allclose(bd, [[dt * dt / 2.0], [dt]], rtol=0.0, atol=1e-15)
    good = np.array([[1.0, 2.0]])
    assert sampled_spectral_radius(ad, bd, good) < 1.0
    assert check_sampled_stability(ad, bd, good, dt) is good
    with pytest.raises(LqrDesignError, match='spectral radius'):
        check_sampled_stability(ad, bd, np.array([[1e9, 1e6]]), dt)
    with pytest.raises(LqrDesignError):
        check_sampled_stability(ad, bd, np.array([[math.inf, 0.0]]), dt)


def test_weights_whose_gain_is_unstable_as_sampled_are_refused_and_the_gain_kept():
    controller = LqrController(sample_period=1e-3)
    before = controller.gain.copy()
    with pytest.raises(LqrDesignError, match='1000 Hz'):
        controller.set_weights([1e12, 1e12, 1e12, 1e12], 1e-12)
    assert_allclose(controller.gain, before, rtol=0.0, atol=0.0)
    assert_allclose(controller.q_diag, [1.0, 1.0, 0.0, 0.0], rtol=0.0, atol=0.0)
    # The continuous design alone accepts them: this is the loop as it runs.
    unchecked = LqrController()
    unchecked.set_weights([1e12, 1e12, 1e12, 1e12], 1e-12)
    assert np.abs(unchecked.gain).max() > 1e15
    # And the warm start still works from the kept solution.
    controller.set_weights([2.0, 2.0, 0.1, 0.1], 0.5)
    assert_allclose(controller.gain, LqrController(q_diag=[2.0, 2.0, 0.1, 0.1], r=0.5).gain,
                    rtol=0.0, atol=1e-8)
    a, b = paper_model()
    ad, bd = zero_order_hold(a, b, 1e-3)
    assert sampled_spectral_radius(ad, bd, controller.gain) < 1.0


@pytest.mark.ros
def test_controller_refuses_paper_only_weights_and_shows_small_weights(ros):
    node = ros.add(LqrControllerNode())
    before = node.gain
    node._on_weights(serialize_message(weights_message([1e12] * 4, 1e-12)))
    node._weights_tick()
    assert_allclose(node.gain, before, rtol=0.0, atol=0.0)
    assert node.health.counters['refused_weights'] == 1
    node._on_weights(serialize_message(weights_message([1.0, 1.0, 1e-9, 0.0], 1e-6)))
    node._weights_tick()
    assert node.health.values['r'] == 1e-06 and node.health.values['q_diag'][2] == 1e-09
    # Bad weights superseded before their tick are still counted as refused.
    node._on_weights(serialize_message(weights_message([1.0, 1.0, 0.0, 0.0], -1.0)))
    node._on_weights(serialize_message(weights_message([1.0, 1.0, 0.0, 0.0], 2.0)))
    assert node.health.counters['refused_weights'] == 2


@pytest.mark.ros
def test_plain_lqr_takes_no_weights_from_the_topic(ros):
    node = ros.add(LqrControllerNode(parameter_overrides=[
        Parameter('supervisor', value=False)]))
    weights = ros.publisher(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
    assert node.count_subscribers(topics.LQR_WEIGHTS) == 0
    weights.publish(weights_message([5.0, 5.0, 1.0, 1.0], 0.5))
    ros.spin_for(0.5)
    assert_allclose(node.gain, LqrController().gain, rtol=0.0, atol=0.0)


# --------------------------------------------------------------------- the command line


def test_params_file_with_unknown_node_or_parameter_is_refused_by_name(tmp_path):
    config = SuiteConfig(scenario=get_scenario('table4'))
    for text, names in (('lqr_controler:\n  ros__parameters:\n    r: 2.0\n', 'lqr_controler'),
                        ('lqr_controller:\n  ros__parameters:\n    rr: 2.0\n', 'rr'),
                        ('/**:\n  ros__parameters:\n    arm: {m7: 1.0}\n', 'arm.m7')):
        path = tmp_path / 'user.yaml'
        path.write_text(text)
        config.params_file = str(path)
        with pytest.raises(ParamsFileError, match=names):
            suite_parameters(config)


# ---------------------------------------------------------------------- log rate limits


def test_log_lines_are_limited_per_reason():
    now = [0.0]
    limiter = LogLimiter(period=5.0, clock=lambda: now[0])
    assert limiter.admit('refused state', 'value 1.7e+308 too big') == 0
    assert limiter.admit('refused state', 'value 2e+300 too big') is None  # same reason
    assert limiter.admit('refused state', 'stamp went backward (5 < 7 ns)') == 0  # new one
    assert limiter.admit('report 2', 'value 1 too big') == 0  # another kind
    for _ in range(10):
        assert limiter.admit('refused state', 'value nan too big') is None
    now[0] = 5.0
    assert limiter.admit('refused state', 'value -inf too big') == 11
    assert limiter.admit('refused state', 'value 3 too big') is None
    assert line_key('k', 'x -1.5e-3, nan, inf, .5 and 42') == ('k', 'x #, #, #, # and #')
    assert with_held('text', 0, 5.0) == 'text'
    assert with_held('text', 3, 5.0).endswith('(3 more like it in the last 5 s were not '
                                              'logged)')


@pytest.mark.ros
@pytest.mark.slow
def test_a_flood_of_absurd_states_logs_a_few_lines(ros, tmp_path):
    # States of 1.7e308 are finite, so they reach the controller's law; the torque is not.
    log_path = tmp_path / 'controller.log'
    with open(log_path, 'w') as log:
        process = subprocess.Popen([sys.executable, '-m', NODES['lqr_controller'].module],
                                   cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    try:
        states = ros.publisher(JointState, topics.JOINT_STATES)
        references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
        torques = ros.inbox(Float64MultiArray, topics.JOINT_TORQUE_CMD)
        assert ros.wait_matched(states, references, torques.subscription, timeout=60.0)
        deadline = time.monotonic() + 60.0
        while not torques and time.monotonic() < deadline:
            references.publish(joint_state(stamp(0.0), [0.1, 0.2], [0.0, 0.0]))
            states.publish(joint_state(stamp(0.5), [0.0, 0.0], [0.0, 0.0]))
            ros.spin_for(0.1)
        assert torques, log_path.read_text()
        sent, start = 0, time.monotonic()
        while sent < 300:
            states.publish(joint_state(stamp(1.0 + sent * 1e-3), [1.7e308, 0.0], [0.0, 0.0]))
            sent += 1
            ros.spin_for(0.005)
        ros.spin_for(1.0)
        assert process.poll() is None
        assert len(torques) >= 100
        assert all(map(math.isfinite, (v for msg in torques for v in msg.data)))
    finally:
        process.send_signal(2)
        process.wait(timeout=30)
    lines = [line for line in log_path.read_text().splitlines() if line.strip()]
    # Without limits: two lines per state (ERROR, then OK). With them: a few per reason
    # and 5 s, however long the flood lasted.
    elapsed = time.monotonic() - start
    assert len(lines) <= 6 + 4 * math.ceil(elapsed / 5.0), lines


def test_params_file_cannot_contradict_the_controller_chosen(tmp_path):
    path = tmp_path / 'user.yaml'
    path.write_text('lqr_controller:\n  ros__parameters:\n    model: exact\n')
    config = SuiteConfig(scenario=get_scenario('table4'), controller='lqrfl_paper',
                         params_file=str(path))
    with pytest.raises(ParamsFileError, match="contradicts the controller 'lqrfl_paper'"):
        suite_parameters(config)
    config.controller = 'lqrfl_exact'  # the same choice, said twice: accepted
    assert suite_parameters(config)['lqr_controller']['model'] == 'exact'


@pytest.mark.ros
def test_exact_model_publishes_each_relinearized_gain(ros):
    node = ros.add(LqrControllerNode(parameter_overrides=[Parameter('model', value='exact')]))
    gains = ros.inbox(Float64MultiArray, topics.LQR_GAIN)  # keeps a burst, unlike depth 1
    assert ros.wait_matched(gains.subscription)
    ros.spin_for(0.2)
    before = len(gains)
    for k in range(3):
        t = 0.02 * (k + 1)
        node._state = (int(t * 1e9), np.zeros(4))
        node._command(int(t * 1e9), np.zeros(4), (np.radians([30.0 * (k + 1), 20.0]),
                                                  np.zeros(2)))
    assert ros.spin_until(lambda: len(gains) >= before + 3)
    assert_allclose(np.reshape(gains.latest.data, (2, 4)), node.gain, rtol=0.0, atol=0.0)


# SIGTERMs arriving inside the stop handler, at each of its first calls: the worst case of
# the burst a kill -9 of a multi-threaded parent delivers (one parent-death SIGTERM per
# thread of the parent). A handler that took a lock would wait on itself here for ever.
NESTED_STOPS = """
import os, signal, sys
from lqrfl_ros.ros.spin import install_stop_handlers
stop = install_stop_handlers()
handler = signal.getsignal(signal.SIGTERM)
sent, depth = 0, 0


def resend(frame, event, arg):
    global sent
    if sent < 20 and event in ('call', 'c_call'):
        sent += 1
        os.kill(os.getpid(), signal.SIGTERM)


def outer(signum, frame):
    global depth
    depth += 1
    if depth == 1:
        sys.setprofile(resend)
    try:
        handler(signum, frame)
    finally:
        depth -= 1
        if depth == 0:
            sys.setprofile(None)


signal.signal(signal.SIGTERM, outer)
os.kill(os.getpid(), signal.SIGTERM)
print(stop.is_set(), sent, flush=True)
"""


def test_stop_signals_nested_in_the_stop_handler_never_hang_it():
    child = subprocess.Popen([sys.executable, '-c', NESTED_STOPS], stdout=subprocess.PIPE,
                             text=True)
    try:
        out, _ = child.communicate(timeout=60)
        stopped, sent = out.split()
        assert child.returncode == 0 and stopped == 'True'
        assert int(sent) > 1  # the nesting happened
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()


# An orphan whose wind-down hangs (here on a lock it holds itself): the parent-death
# SIGTERM arms an alarm whose default action ends it.
HANGING_ORPHAN = """
import threading
from lqrfl_ros.ros.spin import install_stop_handlers
install_stop_handlers()
print('ready', flush=True)
lock = threading.Lock()
lock.acquire()
lock.acquire()
"""


def test_an_orphan_whose_wind_down_hangs_is_ended_by_its_alarm():
    # Not this process's parent: the child counts as orphaned.
    env = {**os.environ, PARENT_PID_ENV: str(2 ** 22 + 1)}
    child = subprocess.Popen([sys.executable, '-c', HANGING_ORPHAN], env=env,
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'ready'
        child.send_signal(signal.SIGTERM)
        assert child.wait(timeout=ORPHAN_STOP_TIMEOUT + 60) == -signal.SIGALRM
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        child.stdout.close()


def test_orphaned_reads_the_parent_the_bootstrap_named(monkeypatch):
    monkeypatch.delenv(PARENT_PID_ENV, raising=False)
    assert not orphaned()
    monkeypatch.setenv(PARENT_PID_ENV, str(os.getppid()))
    assert not orphaned()
    monkeypatch.setenv(PARENT_PID_ENV, str(2 ** 22 + 1))
    assert orphaned()
