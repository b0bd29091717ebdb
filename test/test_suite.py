"""
The four nodes together: lockstep through the ROS graph equals the offline loop.

The bootstrap (``run_suite``) composes the nodes on one executor, or starts one process
per node; either way the run is rebuilt from the topics by a probe node and compared with
``simulate_scenario`` at the same rates.
"""

import gc
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import threading
import tracemalloc

from lqrfl_ros.analysis.reproduction import table4_metrics
from lqrfl_ros.cli.main import main
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.control.registry import CONTROLLER_NAMES, get_controller, make_controller
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates, simulate_scenario
from lqrfl_ros.suite.bootstrap import localhost_only, run_suite, SuiteConfig
from lqrfl_ros.suite.params_files import ParamsFileError, suite_parameters
from lqrfl_ros.tools.recorder import recording
import numpy as np
from numpy.testing import assert_allclose
import pytest
import yaml

RATES = Rates(physics=1000.0, control=1000.0, supervisor=100.0)
REPO = Path(__file__).resolve().parents[1]


# The weights an lqr_flmean run is given (core/sim/mean_weights.py would find them).
MEAN_WEIGHTS = {'q_diag': [2.0, 1.5, 0.125, 0.0625], 'r': 0.5}


def _offline(scenario, controller, **options):
    control, tuner = make_controller(controller, ArmParams(), **options)
    # The plant node's default torque limit is 10 N m; the offline run uses the same.
    return simulate_scenario(scenario, control, tuner, rates=RATES, tau_max=10.0)


def _compare(ros, offline, measured_equal=True):
    n = len(ros.t)
    assert n > 100
    assert_allclose(ros.t, offline.t[:n], atol=1e-12, rtol=0)
    # tau[k] is reported by the plant with state k + 1, so the last one is not known yet.
    assert_allclose(ros.tau[:-1], offline.tau[:n - 1], atol=1e-12, rtol=0)
    if measured_equal:
        assert_allclose(ros.x, offline.x[:n], atol=1e-12, rtol=0)


@pytest.mark.ros
@pytest.mark.slow
def test_table4_lockstep_through_the_graph_equals_offline():
    scenario = get_scenario('table4')
    config = SuiteConfig(scenario=scenario, controller='lqrfl_paper', mode='lockstep', rates=RATES)
    ros = run_suite(config, duration=scenario.duration).result()
    offline = _offline(scenario, 'lqrfl_paper')
    _compare(ros, offline)
    assert_allclose(np.degrees(ros.q[-1]), [75.0, 45.0], atol=0.5)
    ours = table4_metrics({'LQR-FL': ros})['LQR-FL']
    reference = table4_metrics({'LQR-FL': offline})['LQR-FL']
    for joint in ('joint1', 'joint2'):
        for key in ('td', 'tr', 'ts', 'final_deg'):
            assert_allclose(ours[joint][key], reference[joint][key], atol=1e-9)


@pytest.mark.ros
@pytest.mark.parametrize('scenario_name, controller', [('circle', 'lqr_paper'),
                                                       ('disturbance', 'lqrfl_paper')])
def test_other_scenarios_lockstep_equal_offline(scenario_name, controller):
    scenario = get_scenario(scenario_name)
    config = SuiteConfig(scenario=scenario, controller=controller, mode='lockstep',
                         rates=RATES)
    _compare(run_suite(config, duration=2.0).result(), _offline(scenario, controller))


def _params_file(tmp_path, sections):
    path = Path(tmp_path) / 'params.yaml'
    path.write_text(yaml.safe_dump({node: {'ros__parameters': values}
                                    for node, values in sections.items()}))
    return str(path)


@pytest.mark.ros
@pytest.mark.parametrize('controller', CONTROLLER_NAMES)
def test_every_registry_controller_through_the_nodes_equals_offline(controller, tmp_path):
    # The circle's reference accelerates, so the laws that use ddq_ref get it from the
    # trajectory point topic; an lqr_flmean is given its weights in a params file.
    scenario, entry = get_scenario('circle'), get_controller(controller)
    options = MEAN_WEIGHTS if entry.weights_of else {}
    config = SuiteConfig(scenario=scenario, controller=controller, mode='lockstep', rates=RATES,
                         visualizer=False, params_file=_params_file(
                             tmp_path, {'lqr_controller': options}) if options else None)
    assert ('fuzzy_supervisor' in config.node_names()) == entry.supervised
    _compare(run_suite(config, duration=1.0).result(), _offline(scenario, controller, **options))


def test_lqr_flmean_needs_its_weights_in_a_params_file(tmp_path):
    config = SuiteConfig(scenario=get_scenario('table4'), controller='lqr_flmean')
    with pytest.raises(ParamsFileError, match=r"weights of lqrfl_paper.*\['q_diag', 'r'\]"):
        suite_parameters(config)
    config.params_file = _params_file(tmp_path, {'lqr_controller': {'r': 0.5}})
    with pytest.raises(ParamsFileError, match=r"\['q_diag'\]"):
        suite_parameters(config)
    config.params_file = _params_file(tmp_path, {'lqr_controller': {'model': 'exact',
                                                                    **MEAN_WEIGHTS}})
    with pytest.raises(ParamsFileError, match='contradicts'):
        suite_parameters(config)
    config.params_file = _params_file(tmp_path, {'lqr_controller': MEAN_WEIGHTS})
    values = suite_parameters(config)['lqr_controller']
    assert (values['controller'], values['q_diag'], values['r']) == (
        'lqr_flmean', MEAN_WEIGHTS['q_diag'], MEAN_WEIGHTS['r'])


class BroadcasterStandIn:
    """
    A ros2_control robot's joint_state_broadcaster, in an rclpy context of its own.

    It republishes the plant's states on ``/joint_states`` as a robot's broadcaster does:
    every joint, a gripper among them (its velocity unknown), in an order of its own. It
    takes the plant's states only once ``listeners`` subscribe its own, so that the
    lockstep plant, which waits for its one subscriber (this), starts when all are there.
    """

    def __init__(self, source, listeners):
        from lqrfl_ros.ros.cdr import joint_state_cdr, parse_joint_state
        from lqrfl_ros.ros.qos import STREAM_QOS
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        def forward(data):
            stamp, names, position, velocity, effort = parse_joint_state(data)
            self.forwarded += 1
            self.pub.publish(joint_state_cdr(
                stamp, [0.04, position[1], position[0]], [float('nan'), velocity[1], velocity[0]],
                [0.0, effort[1], effort[0]], ('gripper_joint', names[1], names[0])))

        def start():
            if self.pub.get_subscription_count() >= listeners and not self.started:
                self.started = True
                self.node.create_subscription(JointState, source, forward, STREAM_QOS, raw=True)

        localhost_only()  # the transport the suite's nodes use
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node('joint_state_broadcaster', context=self.context)
        self.pub = self.node.create_publisher(JointState, '/joint_states', STREAM_QOS)
        self.started, self.forwarded = False, 0
        self.node.create_timer(0.05, start)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        """Stop spinning and destroy the node and its context."""
        self._stop.set()
        self._thread.join(timeout=30.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.mark.ros
def test_suite_drives_a_remapped_robot_that_publishes_more_joints(tmp_path):
    # ros2_control's topics: the robot's joint_state_broadcaster on /joint_states (here a
    # stand-in fed by the plant, with a gripper joint), an effort forward_command_controller
    # named effort_controller on /effort_controller/commands; the arm's joints have names of
    # their own. The run is the offline loop's, bit for bit.
    scenario = get_scenario('circle')
    joints = ['shoulder_joint', 'elbow_joint']
    config = SuiteConfig(
        scenario=scenario, controller='lqrfl_paper', mode='lockstep', rates=RATES,
        visualizer=False, remaps=('plant_sim:joint_states:=robot/joint_states',
                                  'joint_torque_cmd:=effort_controller/commands'),
        params_file=_params_file(tmp_path, {'/**': {'joint_names': joints},
                                            'plant_sim': {'lockstep_wait_subscribers': 1}}))
    # Every node but the plant listens to /joint_states, and so does the probe.
    broadcaster = BroadcasterStandIn('/robot/joint_states', len(config.node_names()))
    try:
        ros = run_suite(config, duration=1.0).result()
    finally:
        broadcaster.close()
    assert broadcaster.forwarded > 1000
    _compare(ros, _offline(scenario, 'lqrfl_paper'))


COMPENSATED = {'gravity_compensation': True, 'friction_feedforward': True}


@pytest.mark.ros
@pytest.mark.parametrize('scenario_name, controller, options', [
    ('vertical', 'lqr_exact', {}), ('real_motors', 'lqrfl_paper', {}),
    ('vertical', 'lqrfl_lqi_exact', COMPENSATED), ('real_motors', 'lqi_paper', COMPENSATED),
    ('vertical', 'pd_gravity', {}), ('real_motors', 'computed_torque', {})])
def test_an_arm_as_built_lockstep_equals_offline(scenario_name, controller, options, tmp_path):
    # Gravity, friction and armature in every node's arm; the torque lag, the delay and the
    # encoder in the plant's drive: the suite and the offline loop run the same numbers,
    # the controllers' compensation of the arm's terms and their integrators too.
    scenario = get_scenario(scenario_name)
    config = SuiteConfig(scenario=scenario, controller=controller, mode='lockstep',
                         rates=RATES, params_file=_params_file(
                             tmp_path, {'lqr_controller': options}) if options else None)
    control, tuner = make_controller(controller, scenario.arm_params(ArmParams()), **options)
    offline = simulate_scenario(scenario, control, tuner, rates=RATES, tau_max=10.0)
    # The probe reads the delayed, quantized measurement; the offline log the true state.
    _compare(run_suite(config, duration=2.0).result(), offline,
             measured_equal=scenario.drive.is_ideal())


@pytest.mark.ros
@pytest.mark.parametrize('scenario_name, controller', [
    ('vertical', 'lqr_exact'), ('real_motors', 'computed_torque')])
def test_an_arm_as_built_on_mujoco_lockstep_equals_offline_on_mujoco(scenario_name, controller):
    # The plant node steps MuJoCo with the project's friction, lag, delay and encoder around
    # it, as the offline loop on the same engine does: the same numbers.
    pytest.importorskip('mujoco')
    scenario = get_scenario(scenario_name)
    config = SuiteConfig(scenario=scenario, controller=controller, mode='lockstep',
                         rates=RATES, engine='mujoco')
    control, tuner = make_controller(controller, scenario.arm_params(ArmParams()))
    offline = simulate_scenario(scenario, control, tuner, rates=RATES, tau_max=10.0,
                                engine='mujoco')
    _compare(run_suite(config, duration=2.0).result(), offline,
             measured_equal=scenario.drive.is_ideal())


@pytest.mark.ros
def test_measurement_noise_draws_the_offline_sequence():
    # The probe sees the noisy measurement, the offline log the true state: the torques,
    # computed from the same noisy measurements, must agree exactly.
    scenario = get_scenario('noise')
    config = SuiteConfig(scenario=scenario, controller='lqrfl_paper', mode='lockstep', rates=RATES)
    ros = run_suite(config, duration=1.0).result()
    _compare(ros, _offline(scenario, 'lqrfl_paper'), measured_equal=False)


@pytest.mark.ros
@pytest.mark.slow
def test_one_process_per_node_gives_the_same_result():
    scenario = get_scenario('table4')
    config = SuiteConfig(scenario=scenario, controller='lqrfl_paper', mode='lockstep', rates=RATES,
                         processes=True)
    _compare(run_suite(config, duration=2.0).result(), _offline(scenario, 'lqrfl_paper'))


def test_parameters_layer_scenario_user_file_and_mode(tmp_path):
    user = tmp_path / 'mine.yaml'
    user.write_text('/**:\n  ros__parameters:\n    arm: {m1: 0.6}\n'
                    'lqr_controller:\n  ros__parameters:\n    r: 2\n    mode: realtime\n')
    config = SuiteConfig(scenario=get_scenario('payload'), controller='lqr_paper', mode='lockstep',
                         params_file=str(user))
    params = suite_parameters(config)
    assert set(params) == {'plant_sim', 'ik_trajectory', 'lqr_controller', 'arm_visualizer'}
    controller = params['lqr_controller']
    assert controller['r'] == 2.0 and isinstance(controller['r'], float)
    assert params['lqr_controller']['mode'] == 'lockstep'  # the time mode always wins
    assert params['plant_sim']['arm.m1'] == 0.6 == params['lqr_controller']['arm.m1']
    # The payload is on the simulated arm only.
    assert_allclose(params['plant_sim']['arm.m2'], 1.5 * 0.33, atol=1e-15)
    assert params['lqr_controller']['arm.m2'] == 0.33
    assert params['ik_trajectory']['use_sim_time'] and not params['plant_sim']['use_sim_time']


def test_bad_params_file_is_one_clear_error(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('lqr_controller:\n  r: 2\n')
    assert main(['run', '--duration', '1', '--params-file', str(bad)]) == 2
    assert 'needs a ros__parameters mapping' in capsys.readouterr().err


@pytest.mark.ros
@pytest.mark.parametrize('controller, label', [('lqr_paper', 'LQR'), ('computed_torque', 'CT')])
def test_run_command_writes_the_reproduce_json_layout(tmp_path, controller, label):
    out = tmp_path / 'run.json'
    assert main(['run', '--controller', controller, '--duration', '1', '--control-rate', '200',
                 '--supervisor-rate', '20', '--json', str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data) == {label} and set(data[label]) == {'joint1', 'joint2'}
    assert set(data[label]['joint1']) == {'td', 'tr', 'tp', 'ts', 'overshoot_pct',
                                          'final_deg'}


@pytest.mark.slow
def test_colcon_build_lays_out_the_executables(tmp_path):
    colcon = Path(sys.executable).with_name('colcon')
    if not colcon.exists():
        pytest.fail('colcon is missing from the venv: make venv installs requirements-dev.txt')
    source = tmp_path / 'src' / 'lqrfl_ros'
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'out', '*.egg-info', '__pycache__'))
    result = subprocess.run([str(colcon), 'build', '--base-paths', 'src'], cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    lib = tmp_path / 'install' / 'lqrfl_ros' / 'lib' / 'lqrfl_ros'
    for exe in ('plant_sim', 'ik_trajectory', 'lqr_controller', 'fuzzy_supervisor', 'lqrfl'):
        assert os.access(lib / exe, os.X_OK), exe
    share = tmp_path / 'install' / 'lqrfl_ros' / 'share'
    assert (share / 'lqrfl_ros' / 'config' / 'params.yaml').is_file()
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'lqrfl_ros').is_file()
    # Installed, the package finds its config through the ament index, not the source tree.
    site = next((tmp_path / 'install' / 'lqrfl_ros' / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ, PYTHONPATH=str(site),
               AMENT_PREFIX_PATH=str(tmp_path / 'install' / 'lqrfl_ros'))
    found = subprocess.run([sys.executable, '-c', 'from lqrfl_ros.core.config_paths import '
                            'config_dir; print(config_dir())'], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=60)
    assert found.stdout.strip() == str(share / 'lqrfl_ros' / 'config'), found.stderr


@pytest.mark.ros
def test_recorded_suite_messages_decode_with_mcap_ros2(tmp_path):
    # The nodes write their 1 kHz messages as CDR bytes themselves: an independent decoder
    # must read them as the standard messages, with the values the probe rebuilt.
    from mcap_ros2.reader import read_ros2_messages
    scenario = get_scenario('table4')
    config = SuiteConfig(scenario=scenario, controller='lqrfl_paper', mode='lockstep', rates=RATES)
    path = tmp_path / 'run.mcap'
    ros = run_suite(config, duration=0.2, recorder=recording(path)).result()
    by_topic = {}
    for message in read_ros2_messages(str(path)):
        by_topic.setdefault(message.channel.topic, []).append(message.ros_msg)
    states = by_topic['/joint_states']
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in states]
    first = {}
    for stamp, msg in zip(stamps, states):
        first.setdefault(stamp, msg)  # a lockstep start-up state may be sent twice
    assert all(list(msg.name) == ['joint1', 'joint2'] for msg in states)
    recorded = np.array([list(first[t].position) + list(first[t].velocity)
                         for t in sorted(first)])[:len(ros.x)]
    assert_allclose(recorded, ros.x[:len(recorded)], atol=0.0)
    assert len(recorded) > 100
    references = by_topic['/desired_joint_states']
    assert all(len(m.position) == 2 and len(m.effort) == 0 for m in references)
    torques = by_topic['/joint_torque_cmd']
    assert len(torques) >= len(recorded) - 1
    assert all(m.layout.dim[0].label == 'joint1,joint2' and len(m.data) == 2 for m in torques)
    weights = by_topic['/lqr_weights']
    assert weights and all(m.layout.dim[0].label == 'q1,q2,q3,q4,r' for m in weights)
    assert_allclose([m.data for m in weights][-1][:4], ros.q_diag[-1], atol=0.0)
    gains = by_topic['/lqr_gain']
    assert gains and all(len(m.data) == 8 and len(m.layout.dim) == 2 for m in gains)
    # One per redesign: the first gain, then one per weights message (the paper model is
    # never re-linearized), not one per control step.
    assert len(gains) <= len(weights) + 1 < len(torques) / 5


@pytest.mark.ros
def test_probe_keeps_a_burst_it_was_too_busy_to_take(ros):
    # A lockstep run does not wait for the probe: states that arrive while its process is
    # busy must wait in its reader, not be dropped (ten would be kept with the stream QoS).
    from lqrfl_ros.ros import topics
    from lqrfl_ros.ros.cdr import joint_state_cdr
    from lqrfl_ros.suite.probe import Probe
    from sensor_msgs.msg import JointState
    probe = Probe()
    states = ros.publisher(JointState, topics.JOINT_STATES)
    references = ros.publisher(JointState, topics.DESIRED_JOINT_STATES)
    assert ros.wait_matched(states, references)
    count = 500
    for k in range(count):
        states.publish(joint_state_cdr(k * 1_000_000, [0.001 * k, 0.0], [0.0, 0.0], [0.0, 0.0]))
    references.publish(joint_state_cdr(0, [0.5, 0.5], [0.0, 0.0]))
    ros.spin_for(0.5)  # the probe is not spinning yet
    ros.add(probe)
    last = (count - 1) * 1e-3
    assert ros.spin_until(lambda: probe.elapsed() >= last - 1e-9), probe.elapsed()
    ros.spin_for(0.2)  # the reference, published after the states
    assert_allclose(probe.result().q[:, 0], 0.001 * np.arange(count), atol=1e-15)


# Plant seconds at which a run without an end is measured, and the growth allowed between
# them in memory blocks of Python objects (sys.getallocatedblocks, which costs nothing, where
# tracemalloc would slow the loop tenfold): the old probe kept three objects per state,
# 18 000 over these 6 s at 1 kHz. The first seconds fill the visualizer's bounded trail.
FLAT_MEMORY_MARKS = (3.0, 9.0)
FLAT_MEMORY_GROWTH = 3000


@pytest.mark.ros
@pytest.mark.slow
def test_a_run_without_an_end_holds_flat_memory():
    # What `lqrfl run` without --duration starts: the probe has no result to build, so it
    # must keep nothing per state. Measured in plant time, so the load does not matter.
    config = SuiteConfig(scenario=get_scenario('table4'), mode='lockstep', rates=RATES)
    blocks = {}

    def measure(probe):
        for mark in FLAT_MEMORY_MARKS:
            if mark not in blocks and probe.elapsed() >= mark:
                gc.collect()
                blocks[mark] = sys.getallocatedblocks()
        return len(blocks) == len(FLAT_MEMORY_MARKS)

    run_suite(config, on_spin=measure)
    growth = blocks[FLAT_MEMORY_MARKS[1]] - blocks[FLAT_MEMORY_MARKS[0]]
    print(f'memory blocks gained over {FLAT_MEMORY_MARKS[1] - FLAT_MEMORY_MARKS[0]:g} s of '
          f'plant time at 1 kHz: {growth}')
    assert growth < FLAT_MEMORY_GROWTH, growth


@pytest.mark.ros
def test_the_probe_keeps_only_its_plants_status_whatever_names_arrive(ros):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from lqrfl_ros.suite.probe import Probe
    probe = Probe(record=False)
    ros.add(probe)

    def status(name, sim_time):
        return DiagnosticStatus(name=name, values=[KeyValue(key='sim_time', value=sim_time),
                                                   KeyValue(key='loop_states', value='7')])

    count = 20_000
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for k in range(count):
            # A flood of unique names, as any publisher on /diagnostics may send.
            probe._on_diagnostics(DiagnosticArray(status=[status(f'/flood_{k}', '1e9')]))
        gc.collect()
        growth = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    # The old probe kept every name: some 300 bytes each, 6 MB here.
    assert growth < 100e3, growth
    probe._on_diagnostics(DiagnosticArray(status=[status('/plant_sim', '3.5')]))
    assert probe.elapsed() == 3.5 and probe.plant_loop_timing()['states'] == 7
