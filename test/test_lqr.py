"""LQR design: Riccati residual, stability, a closed-form case, refusal of bad problems."""

from lqrfl_ros.core.dynamics import ArmParams
from lqrfl_ros.core.linear_models import exact_model, paper_model
from lqrfl_ros.core.lqr import (
    closed_loop_poles, lqr_gain, LqrDesignError, riccati_residual, weight_matrices)
from lqrfl_ros.core.lqr_control import LqrController
import numpy as np
from numpy.testing import assert_allclose
import pytest


@pytest.mark.parametrize('q_diag, r', [((1, 1, 0, 0), 1.0), ((1.1, 1.05, 0.2, 0.3), 0.85),
                                       ((10, 1, 0.5, 0.01), 0.1)])
@pytest.mark.parametrize('model', ['paper', 'exact'])
def test_riccati_residual_and_stability(q_diag, r, model):
    a, b = paper_model() if model == 'paper' else exact_model(ArmParams(), [0.3, 0.9])
    q, r_m = weight_matrices(q_diag, r)
    k, p = lqr_gain(a, b, q, r_m)
    assert_allclose(riccati_residual(a, b, q, r_m, p), np.zeros((4, 4)), atol=1e-10)
    assert_allclose(k, np.linalg.solve(r_m, b.T @ p), atol=1e-12)
    assert closed_loop_poles(a, b, k).real.max() < 0.0


def test_scalar_double_integrator_closed_form():
    # x'' = b u, J = int(q x^2 + r u^2): K = [sqrt(q/r), sqrt(2 sqrt(q/r) / b)].
    b_gain, q, r = 9.42, 1.0, 1.0
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [b_gain]])
    k, _ = lqr_gain(a, b, np.diag([q, 0.0]), np.array([[r]]))
    assert_allclose(k, [[np.sqrt(q / r), np.sqrt(2.0 * np.sqrt(q / r) / b_gain)]], atol=1e-12)


@pytest.mark.parametrize('q, r, message', [
    (np.diag([1, 1, 0, -1.0]), np.eye(2), 'Q must be positive semidefinite'),
    (np.diag([1, 1, 0, 0.0]) + np.triu(np.ones((4, 4)), 1), np.eye(2), 'Q must be symmetric'),
    (np.diag([1, 1, 0, 0.0]), np.zeros((2, 2)), 'R must be positive definite'),
    (np.diag([1, 1, 0, 0.0]), -np.eye(2), 'R must be positive definite'),
    (np.diag([1, 1, np.nan, 0.0]), np.eye(2), 'Q must be finite'),
    (np.eye(3), np.eye(2), r'Q must have shape \(4, 4\)'),
    (np.zeros((4, 4)), np.eye(2), 'does not stabilize'),
])
def test_invalid_weights_raise(q, r, message):
    a, b = paper_model()
    with pytest.raises(LqrDesignError, match=message):
        lqr_gain(a, b, q, r)


def test_unstabilizable_pair_raises():
    a = np.diag([1.0, -1.0])
    b = np.array([[0.0], [1.0]])
    with pytest.raises(LqrDesignError, match='not stabilizable'):
        lqr_gain(a, b, np.eye(2), np.eye(1))


def test_controller_keeps_previous_gain_on_bad_weights():
    controller = LqrController()
    before = controller.gain.copy()
    with pytest.raises(LqrDesignError):
        controller.set_weights([1, 1, 0, 0], -1.0)
    assert_allclose(controller.gain, before, atol=0.0)
    assert_allclose(controller.q_diag, [1, 1, 0, 0], atol=0.0)


def test_controller_torque_is_minus_k_times_error():
    controller = LqrController()
    x, q_ref = np.array([0.1, -0.2, 0.3, 0.0]), np.array([0.5, 0.4])
    tau = controller.torque(0.0, x, q_ref, np.zeros(2), np.zeros(2))
    assert_allclose(tau, -controller.gain @ (x - np.concatenate([q_ref, [0, 0]])), atol=1e-15)
