"""Baseline controllers, the controller registry and the stability helpers."""

from dataclasses import replace

from lqrfl_ros.core.arm.dynamics import ArmParams, mass_matrix
from lqrfl_ros.core.control.baselines import (ComputedTorque, DEFAULT_WN, gain_matrix, JointPD,
                                              second_order_gains)
from lqrfl_ros.core.control.lqr import LqrController
from lqrfl_ros.core.control.registry import (CONTROLLER_NAMES, get_controller, make_controller,
                                             UnknownControllerError)
from lqrfl_ros.core.control.stability import (damping_ratios, gain_stability, is_stable,
                                              least_damping_ratio, updates_stability)
from lqrfl_ros.core.fuzzy.inference import FuzzyTuner
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates, simulate, simulate_scenario
from lqrfl_ros.core.validation import ShapeError
import numpy as np
import pytest
from scipy.linalg import expm

PARAMS = ArmParams()


def test_second_order_gains_closed_form():
    kp, kd = second_order_gains(4.0, 0.5)
    assert (kp, kd) == (16.0, 4.0)
    with pytest.raises(ValueError, match='zeta'):
        second_order_gains(4.0, 0.0)


@pytest.mark.parametrize('value, expected', [
    (2.0, [[2.0, 0.0], [0.0, 2.0]]),
    ([1.0, 3.0], [[1.0, 0.0], [0.0, 3.0]]),
    ([[1.0, 2.0], [3.0, 4.0]], [[1.0, 2.0], [3.0, 4.0]]),
])
def test_gain_matrix_shapes(value, expected):
    np.testing.assert_array_equal(gain_matrix(value, 'kp'), expected)


def test_gain_matrix_refuses_a_wrong_shape():
    with pytest.raises(ShapeError, match='kp'):
        gain_matrix([1.0, 2.0, 3.0], 'kp')


def test_pd_torque_is_kp_e_plus_kd_de():
    rng = np.random.default_rng(1)
    kp, kd = rng.uniform(1, 5, (2, 2)), rng.uniform(0.1, 1, (2, 2))
    pd = JointPD(kp, kd)
    for _ in range(5):
        x, q_ref, dq_ref = rng.normal(size=4), rng.normal(size=2), rng.normal(size=2)
        expected = kp @ (q_ref - x[:2]) + kd @ (dq_ref - x[2:])
        np.testing.assert_allclose(pd.torque(0.0, x, q_ref, dq_ref, np.ones(2)), expected)
        np.testing.assert_allclose(-pd.gain @ (x - np.concatenate([q_ref, dq_ref])),
                                   expected)


def test_pd_bandwidth_rule_uses_the_diagonal_inertia_at_zero():
    pd = JointPD.from_bandwidth(PARAMS, wn=5.0, zeta=0.8)
    inertia = np.diag(mass_matrix(PARAMS, np.zeros(2)))
    np.testing.assert_allclose(np.diag(pd.kp), 25.0 * inertia)
    np.testing.assert_allclose(np.diag(pd.kd), 8.0 * inertia)
    assert pd.kp[0, 1] == pd.kd[1, 0] == 0.0


def test_pd_small_step_follows_the_linearized_loop():
    """A 1e-4 rad step: Eq. 9 under PD matches the ZOH-exact linear loop at rest to 1e-3."""
    pd = JointPD.from_bandwidth(PARAMS)
    rates, target = Rates(physics=1000.0, control=1000.0, supervisor=100.0), 1e-4
    result = simulate(PARAMS, JointStep([target, -target]), pd, 1.0, rates=rates,
                      x0=np.zeros(4))
    # x = [q, dq]; at rest dx = A x + B tau exactly to first order (no gravity, V ~ dq^2).
    a, b, dt = pd.a, pd.b, 1.0 / rates.control
    block = expm(np.block([[a, b], [np.zeros((2, 6))]]) * dt)
    a_d, b_d = block[:4, :4], block[:4, 4:]
    x, x_ref, expected = np.zeros(4), np.array([target, -target, 0.0, 0.0]), []
    for _ in result.t:
        expected.append(x)
        x = a_d @ x + b_d @ (-pd.gain @ (x - x_ref))
    np.testing.assert_allclose(result.x, expected, rtol=0.0, atol=1e-3 * target)


@pytest.mark.parametrize('zeta', [1.0, 0.5])
def test_computed_torque_gives_the_designed_error_response(zeta):
    """Table 4 step, no torque limit: e(t) is the closed-form second-order response."""
    wn = DEFAULT_WN
    kp, kd = second_order_gains(wn, zeta)
    controller = ComputedTorque(PARAMS, kp, kd)
    rates = Rates(physics=2000.0, control=2000.0, supervisor=100.0)
    e0 = np.radians([75.0, 45.0])
    result = simulate(PARAMS, JointStep(e0), controller, 1.5, rates=rates, x0=np.zeros(4))
    t = result.t
    if zeta == 1.0:
        shape = (1.0 + wn * t) * np.exp(-wn * t)
    else:
        wd = wn * np.sqrt(1.0 - zeta ** 2)
        shape = np.exp(-zeta * wn * t) * (np.cos(wd * t)
                                          + zeta / np.sqrt(1.0 - zeta ** 2) * np.sin(wd * t))
    error = result.q_ref - result.q
    # The zero-order hold delays the loop by about dt / 2: an error of order wn dt / 2.
    np.testing.assert_allclose(error, np.outer(shape, e0), rtol=0.0, atol=0.005 * e0.max())


def test_computed_torque_tracks_the_circle():
    """Exact model, 1 kHz, tau_max 10 N m: after the 1 s start transient |e| < 0.01 deg."""
    controller, tuner = make_controller('computed_torque', PARAMS)
    scenario = get_scenario('circle')
    result = simulate_scenario(replace(scenario, duration=3.0), controller, tau_max=10.0)
    error = np.degrees(np.abs(result.q_ref - result.q))[result.t > 1.0]
    assert tuner is None
    assert error.max() < 0.01


def test_computed_torque_double_integrator_model():
    controller = ComputedTorque(PARAMS, 4.0, 3.0)
    closed = controller.a - controller.b @ controller.gain
    np.testing.assert_allclose(closed[2:], [[-4, 0, -3, 0], [0, -4, 0, -3]])


@pytest.mark.parametrize('name', CONTROLLER_NAMES)
def test_every_registered_controller_builds_and_computes_a_torque(name):
    entry = get_controller(name)
    # The average-weight LQRs take their weights from a run (see test_experiment.py).
    weights = {'q_diag': [1.1, 1.0, 0.2, 0.3], 'r': 0.9} if entry.weights_of else {}
    controller, tuner = make_controller(name, PARAMS, **weights)
    assert (tuner is not None) == entry.supervised == name.startswith('lqrfl')
    if tuner is not None:
        assert isinstance(tuner, FuzzyTuner)
    if entry.model is not None:
        assert isinstance(controller, LqrController)
        assert controller.model == entry.model
        assert controller.r == weights.get('r', controller.r)
    tau = controller.torque(0.0, np.zeros(4), np.array([0.1, 0.2]), np.zeros(2), np.zeros(2))
    assert tau.shape == (2,) and np.all(np.isfinite(tau)) and np.any(tau != 0.0)


def test_registry_options():
    controller, _ = make_controller('lqr_exact', PARAMS, feedforward=True,
                                    relinearize_period=0.05)
    assert controller.feedforward and controller.relinearize_period == 0.05
    pd, _ = make_controller('pd', PARAMS, kp=[2.0, 1.0], kd=0.5)
    np.testing.assert_array_equal(pd.kp, np.diag([2.0, 1.0]))
    ct, _ = make_controller('computed_torque', PARAMS, wn=2.0)
    np.testing.assert_allclose(np.diag(ct.kp), [4.0, 4.0])


@pytest.mark.parametrize('name, options, match', [
    ('lqr', {}, 'unknown controller'),
    ('lqr_paper', {'relinearize_period': 0.1}, 'does not take'),
    ('pd', {'kp': 1.0}, 'both kp and kd'),
    ('computed_torque', {'kp': 1.0, 'kd': 1.0, 'wn': 3.0}, 'not both'),
])
def test_registry_refusals(name, options, match):
    with pytest.raises(UnknownControllerError, match=match):
        make_controller(name, PARAMS, **options)


def _second_order(wn, zeta):
    return np.array([[0.0, 1.0], [-wn ** 2, -2.0 * zeta * wn]])


@pytest.mark.parametrize('zeta', [0.1, 0.5, 0.707, 0.99])
def test_damping_ratio_of_a_second_order_system(zeta):
    poles = np.linalg.eigvals(_second_order(3.0, zeta))
    np.testing.assert_allclose(damping_ratios(poles), [zeta, zeta])
    assert least_damping_ratio(poles) == pytest.approx(zeta)


def test_damping_ratio_special_cases():
    # Real stable poles: 1; undamped: 0; at the origin: 0 by convention; unstable: < 0.
    np.testing.assert_allclose(damping_ratios([-2.0, -0.5, 3j, 0.0, 1.0, 1 + 1j]),
                               [1.0, 1.0, 0.0, 0.0, -1.0, -np.sqrt(0.5)])
    assert is_stable([-1.0, -1 + 2j]) and not is_stable([-1.0, 0.0])


def test_gain_stability_and_update_summary():
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0]])
    good, bad = np.array([[4.0, 2.0]]), np.array([[-1.0, 0.0]])
    check = gain_stability(a, b, good)
    assert check['stable'] and check['min_damping_ratio'] == pytest.approx(0.5)
    summary = updates_stability([(0.0, good, a, b), (0.5, bad, a, b), (1.0, bad, a, b)])
    assert summary == {'updates': 3, 'min_damping_ratio': pytest.approx(-1.0),
                       'unstable_updates': 2, 'first_unstable_t': 0.5}
    assert updates_stability([])['updates'] == 0
