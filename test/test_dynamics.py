"""Physics of the arm model: inertia properties, passivity, energy under RK4."""

from lqrfl_ros.core.arm.arm_config import ArmConfigError, load_arm_params
from lqrfl_ros.core.arm.dynamics import (ArmParams, BUILT_FIELDS, coriolis_matrix,
                                         forward_dynamics, inverse_dynamics, kinetic_energy,
                                         LINK_FIELDS, mass_matrix, mass_matrix_dq2, rk4_step,
                                         saturate)
from lqrfl_ros.core.validation import NonFiniteError, ShapeError
import numpy as np
from numpy.testing import assert_allclose
import pytest

PARAMS = ArmParams()
RNG = np.random.default_rng(7)
STATES = [np.concatenate([RNG.uniform(-np.pi, np.pi, 2), RNG.uniform(-3, 3, 2)])
          for _ in range(50)]


def test_table2_defaults():
    values = PARAMS.as_dict()
    assert {key: values[key] for key in LINK_FIELDS} == {
        'm1': 0.53, 'm2': 0.33, 'l1': 0.26, 'l2': 0.38, 'r1': 0.13, 'r2': 0.19, 'iz1': 0.013,
        'iz2': 0.016}
    # The arm as it is built defaults to the paper's: no gravity, friction or armature.
    assert PARAMS.is_paper_arm()
    assert {key: values[key] for key in BUILT_FIELDS} == dict.fromkeys(BUILT_FIELDS, 0.0)


@pytest.mark.parametrize('x', STATES)
def test_mass_matrix_symmetric_positive_definite(x):
    m = mass_matrix(PARAMS, x[:2])
    assert_allclose(m, m.T, atol=0.0)
    assert np.linalg.eigvalsh(m).min() > 0.0


def test_mass_matrix_closed_form_at_zero():
    # Eq. 9 at q2 = 0 with Table 2 values, evaluated by hand.
    m11 = 0.53 * 0.13 ** 2 + 0.33 * (0.26 ** 2 + 0.19 ** 2 + 2 * 0.26 * 0.19) + 0.029
    m12 = 0.33 * (0.19 ** 2 + 0.26 * 0.19) + 0.016
    m22 = 0.33 * 0.19 ** 2 + 0.016
    assert_allclose(mass_matrix(PARAMS, [0.4, 0.0]), [[m11, m12], [m12, m22]], atol=1e-15)


@pytest.mark.parametrize('x', STATES)
def test_mdot_minus_2v_is_skew_symmetric(x):
    q, dq = x[:2], x[2:]
    m_dot = mass_matrix_dq2(PARAMS, q) * dq[1]
    n = m_dot - 2.0 * coriolis_matrix(PARAMS, q, dq)
    assert_allclose(n + n.T, np.zeros((2, 2)), atol=1e-14)


def test_mass_matrix_derivative_against_finite_difference():
    q, eps = np.array([0.3, 1.1]), 1e-6
    numeric = (mass_matrix(PARAMS, q + [0, eps]) - mass_matrix(PARAMS, q - [0, eps])) / (2 * eps)
    assert_allclose(mass_matrix_dq2(PARAMS, q), numeric, atol=1e-10)


@pytest.mark.parametrize('x', STATES[:10])
def test_inverse_dynamics_inverts_forward_dynamics(x):
    tau = np.array([0.3, -0.2])
    ddq = forward_dynamics(PARAMS, x[:2], x[2:], tau)
    assert_allclose(inverse_dynamics(PARAMS, x[:2], x[2:], ddq), tau, atol=1e-13)


def test_rk4_conserves_energy_with_zero_torque():
    # RK4 energy drift is O(dt^4): over 10 s at 1 ms from a fast state it stays < 1e-9 J
    # relative to 0.2 J (checked bound, not a fit).
    x = np.array([0.1, 0.5, 2.0, -3.0])
    e0 = kinetic_energy(PARAMS, x)
    energies = []
    for _ in range(10000):
        x = rk4_step(PARAMS, x, [0.0, 0.0], 1e-3)
        energies.append(kinetic_energy(PARAMS, x))
    assert_allclose(energies, e0, rtol=0.0, atol=1e-9)


def test_paper_coriolis_sign_would_break_energy():
    # The paper's printed V21 = -h dq1 is not passive: prove our test would catch it.
    q, dq = np.array([0.0, 0.8]), np.array([1.5, -0.5])
    wrong = coriolis_matrix(PARAMS, q, dq) * np.array([[1, 1], [-1, 1]])
    n = mass_matrix_dq2(PARAMS, q) * dq[1] - 2.0 * wrong
    assert np.abs(n + n.T).max() > 1e-3


def test_saturate_clips_and_rejects_bad_limits():
    assert_allclose(saturate([5.0, -1e9], 2.0), [2.0, -2.0], atol=0.0)
    assert_allclose(saturate([5.0, -1.0], [10.0, 0.5]), [5.0, -0.5], atol=0.0)
    assert_allclose(saturate([5.0, -1.0], None), [5.0, -1.0], atol=0.0)
    with pytest.raises(ValueError, match='tau_max must be > 0'):
        saturate([1.0, 1.0], 0.0)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ShapeError, match=r'q must have shape \(2,\)'):
        mass_matrix(PARAMS, [1.0, 2.0, 3.0])
    with pytest.raises(NonFiniteError, match='tau must be finite'):
        rk4_step(PARAMS, np.zeros(4), [np.nan, 0.0], 1e-3)
    with pytest.raises(ValueError, match='ArmParams.m1 must be > 0'):
        ArmParams(m1=-1.0)
    with pytest.raises(ValueError, match='unknown arm parameter'):
        ArmParams.from_dict({'mass': 1.0})
    with pytest.raises(ValueError, match='dt must be > 0'):
        rk4_step(PARAMS, np.zeros(4), [0.0, 0.0], 0.0)


def test_arm_params_load_from_the_params_file(tmp_path):
    assert load_arm_params() == ArmParams()  # config/params.yaml holds Table 2
    custom = tmp_path / 'arm.yaml'
    custom.write_text('/**:\n  ros__parameters:\n    arm: {m2: 0.5, l2: 0.4}\n')
    assert load_arm_params(custom) == ArmParams(m2=0.5, l2=0.4)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    arm: {m2: -0.5}\n')
    with pytest.raises(ArmConfigError, match='ArmParams.m2 must be > 0'):
        load_arm_params(bad)
    with pytest.raises(ArmConfigError, match='cannot read'):
        load_arm_params(tmp_path / 'missing.yaml')
