"""
Controllers for the arm as it is built: compensation, LQI, PD + g(q), computed torque.

Gravity compensation, friction feedforward, LQI, PD with gravity compensation and
computed torque on the whole model.

Closed forms are checked to rounding (1e-12); the LQI design against python-control's
``lqr`` with ``integral_action``; the closed loops on the ``vertical`` and ``real_motors``
arms of ``config/scenarios.yaml``.
"""

from dataclasses import replace
from types import SimpleNamespace

import control
from lqrfl_ros.analysis.experiment import controller_spec
from lqrfl_ros.analysis.experiment_report import fuzzy_pairs
from lqrfl_ros.core.arm.dynamics import (ArmParams, coriolis_matrix, friction_torques,
                                         gravity_torques, mass_matrix)
from lqrfl_ros.core.arm.linear_models import exact_model, paper_model
from lqrfl_ros.core.control.baselines import ComputedTorque
from lqrfl_ros.core.control.lqi import integral_model, LqiController
from lqrfl_ros.core.control.registry import (get_controller, lqr_name, make_batch_controller,
                                             make_controller)
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.batch import simulate_batch
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates, simulate, simulate_scenario
from lqrfl_ros.tuning.comparison import adaptation_pairs, TUNED
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

PAPER_ARM = ArmParams()
VERTICAL = get_scenario('vertical').arm_params(PAPER_ARM)
REAL = get_scenario('real_motors').arm_params(PAPER_ARM)
# The rigid links alone: what computed torque knew of the arm before the built terms.
RIGID = replace(REAL, gravity=0.0, b1=0.0, b2=0.0, fc1=0.0, fc2=0.0, ir1=0.0, ir2=0.0)
C = np.hstack([np.eye(2), np.zeros((2, 2))])
# Weights that make the integrators settle within seconds on the paper's arm.
FAST = {'q_diag': [100.0, 100.0, 1.0, 1.0], 'r': 1.0}
FAST_QI = [400.0, 400.0]
ROUNDING = 1e-12


def _state(q, dq):
    return np.concatenate([q, dq])


def test_the_names_of_the_lqi_designs():
    assert [lqr_name(s, m, integral=True) for s in (False, True) for m in ('paper', 'exact')] \
        == ['lqi_paper', 'lqi_exact', 'lqrfl_lqi_paper', 'lqrfl_lqi_exact']
    for name in ('lqi_paper', 'lqrfl_lqi_exact'):
        entry = get_controller(name)
        assert entry.controller is LqiController and {'qi', 'torque_limit'} <= set(entry.options)
    assert get_controller('lqrfl_lqi_paper').supervised
    assert get_controller('lqi_exact').tuning.dimensions == ('q1', 'q2', 'q3', 'q4', 'r')


@pytest.mark.parametrize('name', ['lqr_paper', 'lqrfl_exact', 'lqi_exact', 'lqr_flmean'])
def test_gravity_compensation_and_friction_feedforward_add_the_models_terms(name):
    """At zero error the LQR's torque is the compensation alone: g(q) and f(dq_ref)."""
    weights = {'q_diag': [1.0, 1.0, 0.1, 0.1], 'r': 1.0}
    q, dq_ref = np.array([0.4, -0.7]), np.array([0.3, -0.02])
    x = _state(q, dq_ref)
    for options, expected in (
            ({'gravity_compensation': True}, gravity_torques(REAL, q)),
            ({'friction_feedforward': True}, friction_torques(REAL, dq_ref)),
            ({'gravity_compensation': True, 'friction_feedforward': True},
             gravity_torques(REAL, q) + friction_torques(REAL, dq_ref))):
        controller, _ = make_controller(name, REAL, **options, **weights)
        tau = controller.torque(0.0, x, q, dq_ref, np.zeros(2))
        assert_allclose(tau, expected, rtol=ROUNDING, atol=ROUNDING)
    # Off (the defaults), the arm's gravity and friction do not enter the torque.
    plain, _ = make_controller(name, REAL, **weights)
    assert_array_equal(plain.torque(0.0, x, q, dq_ref, np.zeros(2)), [0.0, 0.0])


def test_with_gravity_compensated_the_exact_model_is_linearized_without_gravity():
    compensated, _ = make_controller('lqr_exact', VERTICAL, gravity_compensation=True)
    plain, _ = make_controller('lqr_exact', VERTICAL)
    q = np.radians([30.0, 20.0])
    for controller in (compensated, plain):
        controller.set_operating_point(q, np.zeros(2), np.zeros(2))
    assert_allclose(compensated.a, exact_model(replace(VERTICAL, gravity=0.0), q)[0],
                    rtol=0.0, atol=ROUNDING)
    assert_allclose(plain.a, exact_model(VERTICAL, q)[0], rtol=0.0, atol=ROUNDING)
    # The uncompensated model holds dg/dq: at this q its position columns are not zero.
    assert np.abs(plain.a[2:, :2]).min() > 1.0
    # On the arm it was designed for, the compensation's slope cancels the arm's: the loop
    # the gain closes is the design model (with an LQI's integrators appended).
    arm = exact_model(VERTICAL, q)
    assert_allclose(compensated.loop_model(*arm, q)[0], compensated.a, rtol=0.0,
                    atol=ROUNDING)
    lqi, _ = make_controller('lqi_exact', VERTICAL, gravity_compensation=True)
    lqi.set_operating_point(q, np.zeros(2), np.zeros(2))
    assert_allclose(lqi.loop_model(*arm, q)[0], lqi.a, rtol=0.0, atol=ROUNDING)
    assert_array_equal(plain.loop_model(*arm, q)[0], arm[0])
    pd_gravity, _ = make_controller('pd_gravity', VERTICAL)
    assert_allclose(pd_gravity.loop_model(*exact_model(VERTICAL, [0.0, 0.0]), [0.0, 0.0])[0],
                    pd_gravity.a, rtol=0.0, atol=ROUNDING)


def test_pd_gravity_is_the_pd_plus_the_design_models_gravity():
    pd, _ = make_controller('pd', VERTICAL)
    pd_gravity, _ = make_controller('pd_gravity', VERTICAL)
    x, q_ref = np.array([0.4, -0.7, 0.1, 0.2]), np.array([0.5, -0.6])
    args = (0.0, x, q_ref, np.zeros(2), np.zeros(2))
    assert_allclose(pd_gravity.torque(*args), pd.torque(*args) + gravity_torques(VERTICAL, x[:2]),
                    rtol=ROUNDING, atol=ROUNDING)
    assert_array_equal(pd_gravity.gain, pd.gain)
    assert_allclose(pd_gravity.a, exact_model(replace(VERTICAL, gravity=0.0), [0.0, 0.0])[0],
                    rtol=0.0, atol=ROUNDING)


def test_computed_torque_is_the_whole_model_at_the_commanded_acceleration():
    """``M v + V dq + g + f`` from the model's separate terms, with the armature in M."""
    controller = ComputedTorque(REAL, kp=[30.0, 20.0], kd=[8.0, 6.0])
    x = np.array([0.4, -0.7, 0.9, -0.3])
    q_ref, dq_ref, ddq_ref = np.array([0.45, -0.6]), np.array([1.0, -0.2]), np.array([2.0, 1.0])
    v = ddq_ref + [8.0, 6.0] * (dq_ref - x[2:]) + [30.0, 20.0] * (q_ref - x[:2])
    expected = (mass_matrix(REAL, x[:2]) @ v + coriolis_matrix(REAL, x[:2], x[2:]) @ x[2:]
                + gravity_torques(REAL, x[:2]) + friction_torques(REAL, x[2:]))
    assert_allclose(controller.torque(0.0, x, q_ref, dq_ref, ddq_ref), expected, rtol=ROUNDING,
                    atol=ROUNDING)


def test_computed_torque_on_the_whole_model_tracks_the_real_motors_arm():
    """
    Model = plant, no drive: the error is the zero-order hold's alone, first order in dt.

    Four times the rate leaves a quarter of the error (within 10 %); the rigid-body law of
    the same gains, blind to gravity, friction and armature, is degrees off.
    """
    reference = get_scenario('quintic').reference(REAL)
    x0 = _state(reference.sample(0.0)[0], np.zeros(2))
    errors = {}
    for rate in (1000.0, 4000.0):
        rates = Rates(physics=rate, control=rate, supervisor=100.0)
        for label, model in (('whole', REAL), ('rigid', RIGID)):
            result = simulate(REAL, reference, ComputedTorque(model), 3.0, rates=rates, x0=x0,
                              tau_max=10.0)
            errors[label, rate] = np.degrees(np.abs(result.q_ref - result.q)).max()
    assert errors['whole', 1000.0] < 0.02
    assert 3.6 < errors['whole', 1000.0] / errors['whole', 4000.0] < 4.4
    assert errors['rigid', 1000.0] > 10.0


def test_gravity_compensation_holds_the_vertical_arm():
    """On the ``vertical`` step, model = plant: g(q) cancelled, the LQR settles on target."""
    scenario = get_scenario('vertical')
    final = {}
    for name in ('lqr_exact', 'lqi_exact'):
        for compensated in (False, True):
            controller, _ = make_controller(name, VERTICAL, gravity_compensation=compensated)
            result = simulate_scenario(scenario, controller, tau_max=10.0)
            final[name, compensated] = np.degrees(np.abs(result.q_ref[-1] - result.q[-1]))
    # The paper's weights: without compensation the LQR sags by degrees.
    assert final['lqr_exact', False].max() > 5.0
    assert final['lqr_exact', True].max() < 1e-6
    # The LQI's integrators take the gravity load on, compensated or not.
    assert max(final['lqi_exact', True].max(), final['lqi_exact', False].max()) < 1e-5


@pytest.mark.parametrize('model', ['paper', 'exact'])
def test_the_lqi_design_is_python_controls_lqr_with_integral_action(model):
    """
    ``w = integral of (q_ref - q)``: ``integral_action = -C`` in python-control's terms.

    The full design (the constructor) to 1e-9 relative; the supervisor's warm-started
    redesign (Newton-Kleinman stopped at a relative step of 1e-4, error of its square) to
    1e-7.
    """
    params = replace(REAL, gravity=0.0) if model == 'exact' else PAPER_ARM
    a, b = paper_model() if model == 'paper' else exact_model(params, [0.0, 0.0])
    system = control.ss(a, b, C, np.zeros((2, 2)))
    qi = [3.0, 5.0]
    for q_diag, r in (([1.0, 1.0, 0.0, 0.0], 1.0), ([20.0, 5.0, 0.5, 0.1], 0.3)):
        controller = LqiController(model, REAL, q_diag, r, qi=qi, gravity_compensation=True)
        expected = control.lqr(system, np.diag(q_diag + qi), r * np.eye(2),
                               integral_action=-C)[0]
        assert_allclose(controller.gain, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
        assert_allclose(controller.integral_gain, expected[:, 4:], rtol=1e-9, atol=1e-12)
        assert_array_equal(controller.a, integral_model(a, b)[0])
    controller.set_weights([2.0, 3.0, 0.2, 0.05], 0.5)
    expected = control.lqr(system, np.diag([2.0, 3.0, 0.2, 0.05] + qi), 0.5 * np.eye(2),
                           integral_action=-C)[0]
    assert_allclose(controller.gain, expected, rtol=1e-7, atol=1e-7 * np.abs(expected).max())


def test_the_integrator_advances_by_the_time_between_calls_unless_it_winds_up():
    x, q_ref, zero = np.array([0.1, 0.2, 0.0, 0.0]), np.array([0.3, 0.1]), np.zeros(2)
    controller = LqiController('paper', PAPER_ARM, qi=[2.0, 3.0])
    k_x, k_w = controller.gain[:, :4], controller.integral_gain
    feedback = k_x @ (_state(q_ref, zero) - x)
    # The first call has no previous time: nothing integrated.
    assert_allclose(controller.torque(0.5, x, q_ref, zero, zero), feedback, rtol=ROUNDING)
    assert_allclose(controller.torque(0.52, x, q_ref, zero, zero),
                    feedback - k_w @ (0.02 * (q_ref - x[:2])), rtol=ROUNDING)
    # A clock that goes back integrates nothing.
    assert_allclose(controller.torque(0.1, x, q_ref, zero, zero),
                    feedback - k_w @ (0.02 * (q_ref - x[:2])), rtol=ROUNDING)
    controller.reset()
    assert_allclose(controller.torque(0.2, x, q_ref, zero, zero), feedback, rtol=ROUNDING)
    # At the limit, a step that would raise the command further does not integrate.
    saturated = LqiController('paper', PAPER_ARM, qi=[2.0, 3.0], torque_limit=1e-3)
    assert np.abs(feedback).min() > 1e-3
    for t in (0.0, 0.01, 0.02):
        assert_allclose(saturated.torque(t, x, q_ref, zero, zero), feedback, rtol=ROUNDING)
    # A step that brings the saturated command back integrates: the rate error saturates
    # the command while the position error integrates against it.
    q_back, dq_back = x[:2] - 0.01, np.array([5.0, 5.0])
    command = k_x @ (_state(q_back, dq_back) - x)
    change = k_w @ (0.01 * (q_back - x[:2]))
    assert np.all(np.abs(command) > 1e-3) and np.all(command * change > 0.0)
    assert_allclose(saturated.torque(0.03, x, q_back, dq_back, zero), command - change,
                    rtol=ROUNDING)


def test_lqi_removes_the_steady_error_of_a_constant_load_that_lqr_keeps():
    """Paper arm, 1 N m scale load: LQR settles at ``e = -K_p^-1 d``, LQI at zero."""
    load = np.array([0.5, -0.2])
    reference = JointStep([0.35, 0.17])
    lqr, _ = make_controller('lqr_exact', PAPER_ARM, **FAST)
    lqi, _ = make_controller('lqi_exact', PAPER_ARM, **FAST, qi=FAST_QI)
    errors = {}
    for label, controller in (('lqr', lqr), ('lqi', lqi)):
        result = simulate(PAPER_ARM, reference, controller, 8.0, tau_max=10.0,
                          disturbance=lambda t: load)
        errors[label] = result.q_ref[-1] - result.q[-1]
    assert_allclose(errors['lqr'], -np.linalg.solve(lqr.gain[:, :2], load), rtol=1e-9)
    assert np.abs(errors['lqr']).min() > 0.01
    assert np.abs(errors['lqi']).max() < 1e-6


def test_conditional_integration_keeps_a_saturated_step_from_winding_up():
    """
    The 75 / 45 deg step on a 2 N m arm: the command saturates for about half a second.

    Anti-windup off (a torque_limit no command reaches) lets the integrators wind up; the
    overshoot of joint 1 is then several times that with the limit the plant has.
    """
    reference = JointStep(np.radians([75.0, 45.0]))
    overshoot = {}
    for torque_limit in (2.0, 1e6):
        controller, _ = make_controller('lqi_paper', PAPER_ARM, **FAST, qi=FAST_QI,
                                        torque_limit=torque_limit)
        result = simulate(PAPER_ARM, reference, controller, 6.0, tau_max=2.0, x0=np.zeros(4))
        assert np.sum(np.abs(result.tau[:, 0]) >= 2.0) > 300
        overshoot[torque_limit] = np.degrees(np.max(result.q - result.q_ref, axis=0))
        assert np.abs(result.q_ref[-1] - result.q[-1]).max() < 1e-4
    assert overshoot[2.0][0] < 0.25 * overshoot[1e6][0]


def test_a_controller_reused_for_a_second_run_starts_it_afresh():
    """
    The integrators and the re-linearization clock start again.

    The exact model's Riccati solution is warm-started from the last run's, which moves
    the gain by rounding only.
    """
    reference = JointStep([0.3, 0.2])
    for name, atol in (('lqi_paper', 0.0), ('lqi_exact', 1e-9)):
        controller, _ = make_controller(name, PAPER_ARM)
        first = simulate(PAPER_ARM, reference, controller, 0.3, x0=np.zeros(4))
        second = simulate(PAPER_ARM, reference, controller, 0.3, x0=np.zeros(4))
        assert_allclose(second.tau, first.tau, rtol=0.0, atol=atol)


def _real_arms(count, seed):
    """Return ``count`` real_motors arms with every link parameter within 20 %."""
    rng = np.random.default_rng(seed)
    return [replace(REAL, **{key: getattr(REAL, key) * rng.uniform(0.8, 1.2)
                             for key in ('m1', 'm2', 'l1', 'l2', 'r1', 'r2', 'iz1', 'iz2')})
            for _ in range(count)]


@pytest.mark.parametrize('name, options', [
    ('lqr_exact', {}),
    ('lqr_exact', {'gravity_compensation': True, 'friction_feedforward': True}),
    ('lqi_exact', {'gravity_compensation': True, 'friction_feedforward': True}),
    ('lqrfl_lqi_paper', {'gravity_compensation': True}),
    ('lqrfl_lqi_exact', {'gravity_compensation': True, 'feedforward': True}),
    ('pd_gravity', {}),
    ('computed_torque', {}),
])
def test_the_batched_loop_equals_the_scalar_loop_on_real_arms(name, options):
    """Each loop designed on its own arm (= its plant); 1e-9 rad as test_batch.py."""
    arms = _real_arms(3, seed=3)
    reference = get_scenario('quintic').reference(REAL)
    x0 = _state(reference.sample(0.0)[0], np.zeros(2))
    rates = Rates(physics=1000.0, control=500.0, supervisor=100.0)
    stack, tuner = make_batch_controller(name, arms, options)
    batch = simulate_batch(arms, reference, stack, 0.6, rates=rates, tuner=tuner, x0=x0,
                           tau_max=10.0, trace=range(len(arms)))
    assert batch.errors == [None] * len(arms)
    for i, arm in enumerate(arms):
        controller, scalar_tuner = make_controller(name, arm, **options)
        scalar = simulate(arm, reference, controller, 0.6, rates=rates, tuner=scalar_tuner,
                          x0=x0, tau_max=10.0)
        assert_allclose(batch.traces[i].x, scalar.x, rtol=0.0, atol=1e-9)
        assert_allclose(batch.traces[i].tau, scalar.tau, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('options, key', [({'qi': [-1.0, 1.0]}, 'qi'), ({'qi': [1.0, 0.0]}, 'qi'),
                                          ({'torque_limit': 0.0}, 'torque_limit'),
                                          ({'torque_limit': -2.0}, 'torque_limit')])
def test_bad_lqi_options_are_refused_naming_the_key(options, key):
    with pytest.raises(ValueError, match=key):
        make_controller('lqrfl_lqi_paper', PAPER_ARM, **options)


def test_a_fuzzy_tuned_lqi_is_compared_with_the_plain_lqi_not_with_an_lqr():
    specs = [controller_spec(name) for name in ('lqr_paper', 'lqrfl_paper', 'lqi_paper',
                                                'lqrfl_lqi_paper', 'lqr_flmean')]
    assert fuzzy_pairs(specs) == (('lqrfl_paper', 'lqr_paper'), ('lqrfl_paper', 'lqr_flmean'),
                                  ('lqrfl_lqi_paper', 'lqi_paper'))
    tuning = SimpleNamespace(controllers=tuple(controller_spec(name) for name in (
        'lqrfl_lqi_paper', 'lqi_paper', 'lqrfl_paper')))
    # lqr_flmean holds lqrfl_paper's average weights: no twin of the fuzzy LQI.
    assert adaptation_pairs(tuning) == [
        ('lqrfl_lqi_paper' + TUNED, 'lqi_paper' + TUNED), ('lqrfl_paper', 'lqr_flmean')]
