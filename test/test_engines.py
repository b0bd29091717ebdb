"""The two physics engines, the project's RK4 and MuJoCo's, on the same arm."""

import math

from lqrfl_ros.core.arm.dynamics import ArmParams, make_stepper
from lqrfl_ros.core.arm.engines import (check_engine, EngineError, load_mujoco_model,
                                        make_engine_batch_stepper, make_engine_stepper)
from lqrfl_ros.core.arm.model_files import mjcf, ModelFileError
import numpy as np
import pytest

pytest.importorskip('mujoco')

DT = 1e-3
PAPER = ArmParams()
BUILT = ArmParams(gravity=9.81, b1=0.05, b2=0.03, ir1=2e-5, ir2=1e-5, gear1=50.0,
                  gear2=30.0)
COULOMB = ArmParams(gravity=9.81, b1=0.05, b2=0.03, fc1=0.2, fc2=0.12, fc_speed=0.05,
                    ir1=2e-5, ir2=1e-5, gear1=50.0, gear2=30.0)


def _torque_profile(seed, seconds=10.0, hold=0.1, limit=0.5):
    """Return a random torque per step: a new uniform pair every ``hold`` seconds."""
    rng = np.random.default_rng(seed)
    levels = rng.uniform(-limit, limit, (int(round(seconds / hold)), 2))
    return np.repeat(levels, int(round(hold / DT)), axis=0)


def _run(step, torques, x0=(0.3, -0.5, 0.0, 0.0)):
    x, angles = list(x0), []
    for tau in torques.tolist():
        x = step(x, tau)
        angles.append(x[:2])
    return np.array(angles)


@pytest.mark.parametrize('params', [PAPER, BUILT], ids=['paper arm', 'gravity damping armature'])
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_mujoco_and_the_builtin_engine_agree_over_10_s_of_random_torques(params, seed):
    torques = _torque_profile(seed)
    ours = _run(make_engine_stepper('builtin', params, DT), torques)
    theirs = _run(make_engine_stepper('mujoco', params, DT), torques)
    # The same RK4 on the same equations: what is left is rounding, grown by the arm's
    # sensitivity to its state. Torques up to 0.5 N m spin the free arm to ~100 rad in 10 s
    # (gaps of 1e-12 rad at most); at 1.5 N m some profiles spin it so fast that the
    # double pendulum's chaos grows the rounding past 1e-9 rad (6e-8 rad at 99 rad).
    assert np.max(np.abs(ours - theirs)) <= 1e-9


def _held_coulomb_step(params):
    """Return the builtin step with the Coulomb law held over the step, as MuJoCo has it."""
    smooth = ArmParams(**{**params.as_dict(), 'fc1': 0.0, 'fc2': 0.0})
    step = make_stepper(smooth, DT)

    def held(x, tau):
        f = [fc * math.tanh(v / params.fc_speed) for fc, v in
             ((params.fc1, x[2]), (params.fc2, x[3]))]
        return step(x, [tau[0] - f[0], tau[1] - f[1]])
    return held


def test_with_coulomb_friction_mujoco_is_the_builtin_model_with_the_friction_held_per_step():
    torques = _torque_profile(3)
    held = _run(_held_coulomb_step(COULOMB), torques)
    theirs = _run(make_engine_stepper('mujoco', COULOMB, DT), torques)
    assert np.max(np.abs(held - theirs)) <= 1e-9


def test_holding_the_coulomb_law_over_a_step_is_a_first_order_error():
    # The one difference between the engines: MuJoCo holds the friction torque over a step,
    # the builtin engine evaluates it at every RK4 stage. That is a zero-order hold, whose
    # error halves with the step: on a 1 s swing of the vertical arm against its friction
    # the gap shrinks by a factor near 2 per halving, and at 1 kHz it is below 1e-3 rad
    # (0.06 deg; 2.8e-4 rad measured).
    def gap(dt):
        steps, x_stage, x_held = int(round(1.0 / dt)), [0.3, -0.5, 0.0, 0.0], None
        stage, smooth = make_stepper(COULOMB, dt), make_stepper(
            ArmParams(**{**COULOMB.as_dict(), 'fc1': 0.0, 'fc2': 0.0}), dt)
        x_held, worst = list(x_stage), 0.0
        for _ in range(steps):
            x_stage = stage(x_stage, [0.0, 0.0])
            f = [COULOMB.fc1 * math.tanh(x_held[2] / COULOMB.fc_speed),
                 COULOMB.fc2 * math.tanh(x_held[3] / COULOMB.fc_speed)]
            x_held = smooth(x_held, [-f[0], -f[1]])
            worst = max(worst, abs(x_stage[0] - x_held[0]), abs(x_stage[1] - x_held[1]))
        return worst
    coarse, fine = gap(DT), gap(DT / 2)
    assert coarse < 1e-3
    assert 1.6 < coarse / fine < 2.4


@pytest.mark.parametrize('x, tau', [([math.nan, 0.0, 0.0, 0.0], [0.0, 0.0]),
                                    ([0.1, 0.2, 0.0, math.nan], [0.0, 0.0]),
                                    ([0.1, 0.2, 0.0, 0.0], [math.nan, 0.0])])
def test_a_non_finite_state_or_torque_gives_nan_on_both_engines(x, tau):
    # MuJoCo by itself would reset the arm to its zero pose, or zero the torque, and step on.
    for engine in ('builtin', 'mujoco'):
        assert np.isnan(make_engine_stepper(engine, BUILT, DT)(x, tau)).any(), engine


def test_the_batched_mujoco_step_is_each_arms_own():
    arms = [PAPER, BUILT, COULOMB]
    x = np.array([[0.3, -0.5, 0.1, 0.0], [1.0, 0.2, -0.3, 0.4], [-0.2, 0.9, 0.0, 0.05]])
    tau = np.array([[0.2, -0.1], [0.0, 0.3], [-0.4, 0.1]])
    batch = make_engine_batch_stepper('mujoco', arms, DT)(list(x.T), list(tau.T))
    for k, arm in enumerate(arms):
        assert [value[k] for value in batch] == make_engine_stepper('mujoco', arm, DT)(
            x[k].tolist(), tau[k].tolist())
    assert make_engine_batch_stepper('builtin', arms, DT)(list(x.T), list(tau.T))[0][0] == \
        make_stepper(PAPER, DT)(x[0].tolist(), tau[0].tolist())[0]


def test_a_model_file_of_ones_own_is_stepped_with_its_own_masses():
    heavier = mjcf(ArmParams(m2=0.5), DT)
    theirs = _run(make_engine_stepper('mujoco', PAPER, DT, heavier), _torque_profile(4, 1.0))
    ours = _run(make_stepper(ArmParams(m2=0.5), DT), _torque_profile(4, 1.0))
    assert np.max(np.abs(ours - theirs)) <= 1e-9


@pytest.mark.parametrize('text, message', [
    ('<mujoco><worldbody>', 'does not load in MuJoCo'),
    ('not xml at all', 'does not load in MuJoCo'),
    ('<mujoco><worldbody><body><joint name="joint1" type="hinge"/><geom size="0.1"/>'
     '</body></worldbody></mujoco>', 'exactly two hinge joints'),
    (mjcf(PAPER).replace('"joint2"', '"elbow"'), "hinge joint 'joint2'"),
    (mjcf(PAPER).replace('<motor name="motor2" joint="joint2" gear="1"/>', ''),
     "a motor on 'joint2'"),
])
def test_a_model_file_that_is_not_the_arm_is_refused_with_the_fix(text, message):
    with pytest.raises(ModelFileError, match=message):
        load_mujoco_model(text)


def test_engine_names_and_a_model_file_without_mujoco_are_refused():
    assert check_engine('mujoco') == 'mujoco'
    with pytest.raises(EngineError, match='engine must be one of'):
        check_engine('bullet')
    with pytest.raises(EngineError, match='a model file needs engine mujoco'):
        make_engine_stepper('builtin', PAPER, DT, mjcf(PAPER))


def test_lqrfl_model_writes_the_arm_of_a_params_file(tmp_path, capsys):
    from lqrfl_ros.cli.main import main
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    arm:\n      gravity: 9.81\n      b1: 0.05\n'
                      '      ir2: 1.0e-5\n      gear2: 30.0\n')
    out_mjcf, out_urdf = tmp_path / 'm' / 'arm.xml', tmp_path / 'arm.urdf'
    assert main(['model', '--params-file', str(params), '--mjcf', str(out_mjcf), '--urdf',
                 str(out_urdf), '--physics-rate', '2000']) == 0
    arm = ArmParams(gravity=9.81, b1=0.05, ir2=1e-5, gear2=30.0)
    assert out_mjcf.read_text() == mjcf(arm, 0.0005)
    model, _ = load_mujoco_model(out_mjcf.read_text())
    assert model.opt.timestep == 0.0005
    assert list(model.opt.gravity) == [0.0, -9.81, 0.0]
    assert list(model.dof_damping) == [0.05, 0.0]
    assert list(model.dof_armature) == [0.0, 1e-5 * 900.0]
    assert '<joint name="joint2" type="continuous">' in out_urdf.read_text()
    assert main(['model']) == 2
    assert 'nothing to write' in capsys.readouterr().err
    params.write_text('/**:\n  ros__parameters:\n    arm:\n      b1: -1.0\n')
    assert main(['model', '--params-file', str(params), '--urdf', str(out_urdf)]) == 2
    assert 'ArmParams.b1 must be >= 0' in capsys.readouterr().err


@pytest.mark.ros
def test_the_suite_on_mujoco_follows_the_offline_loop_on_a_vertical_arm(tmp_path):
    from lqrfl_ros.core.control.registry import make_controller
    from lqrfl_ros.core.sim.scenarios import get_scenario
    from lqrfl_ros.core.sim.simulation import Rates, simulate_scenario
    from lqrfl_ros.suite.bootstrap import run_suite, SuiteConfig
    rates = Rates(physics=1000.0, control=1000.0, supervisor=100.0)
    user = tmp_path / 'vertical.yaml'
    user.write_text('/**:\n  ros__parameters:\n    arm: {gravity: 9.81, b1: 0.05, b2: 0.03, '
                    'ir1: 2.0e-5, ir2: 1.0e-5, gear1: 50.0, gear2: 30.0}\n'
                    'plant_sim:\n  ros__parameters:\n    engine: mujoco\n')
    scenario = get_scenario('table4')
    config = SuiteConfig(scenario=scenario, controller='lqr_exact', mode='lockstep',
                         rates=rates, params_file=str(user))
    ros = run_suite(config, duration=1.0).result()
    control, tuner = make_controller('lqr_exact', BUILT)
    offline = simulate_scenario(scenario, control, tuner, model_params=BUILT, rates=rates,
                                tau_max=10.0)
    n = len(ros.t)
    assert n > 100
    # Two engines under one controller: the states differ by rounding (1e-9 rad at most),
    # and the torques computed from them by the gain times that.
    assert np.max(np.abs(ros.x - offline.x[:n])) <= 1e-9
    assert np.max(np.abs(ros.tau[:-1] - offline.tau[:n - 1])) <= 1e-7
    # The arm is not the paper's horizontal one: there it moves otherwise.
    control, tuner = make_controller('lqr_exact', PAPER)
    flat = simulate_scenario(scenario, control, tuner, rates=rates, tau_max=10.0)
    assert np.max(np.abs(flat.x[:n] - offline.x[:n])) > 1e-2


def test_the_command_lines_engine_wins_over_a_params_file(tmp_path):
    from lqrfl_ros.core.sim.scenarios import get_scenario
    from lqrfl_ros.suite.bootstrap import SuiteConfig
    from lqrfl_ros.suite.params_files import suite_parameters
    user = tmp_path / 'mine.yaml'
    user.write_text('plant_sim:\n  ros__parameters:\n    engine: builtin\n')
    scenario = get_scenario('vertical')
    chosen = suite_parameters(SuiteConfig(scenario=scenario, params_file=str(user),
                                          engine='mujoco'))
    assert chosen['plant_sim']['engine'] == 'mujoco'
    assert suite_parameters(SuiteConfig(scenario=scenario, params_file=str(user)))[
        'plant_sim']['engine'] == 'builtin'
    # The scenario's arm is every node's arm.
    assert chosen['plant_sim']['arm.gravity'] == chosen['lqr_controller']['arm.gravity'] == 9.81
