"""Linear models: the paper's Eq. 22-23 and the exact Jacobian of Eq. 9."""

from lqrfl_ros.core.arm.dynamics import ArmParams, inverse_dynamics, mass_matrix, state_derivative
from lqrfl_ros.core.arm.linear_models import check_model_name, exact_model, paper_model
import numpy as np
from numpy.testing import assert_allclose
import pytest

PARAMS = ArmParams()


def test_paper_model_is_eq_22_23():
    a, b = paper_model()
    assert_allclose(a, [[0, 0, 1, 0], [0, 0, 0, 1], [0, 0.56, 0, 0], [0, -0.69, 0, 0]],
                    atol=0.0)
    assert_allclose(b, [[0, 0], [0, 0], [9.42, 0], [0, 34.94]], atol=0.0)


def test_paper_model_returns_copies():
    a, _ = paper_model()
    a[0, 0] = 99.0
    assert paper_model()[0][0, 0] == 0.0


def _finite_difference(x0, tau0, eps=1e-6):
    a = np.column_stack([(state_derivative(PARAMS, x0 + d, tau0)
                          - state_derivative(PARAMS, x0 - d, tau0)) / (2 * eps)
                         for d in np.eye(4) * eps])
    b = np.column_stack([(state_derivative(PARAMS, x0, tau0 + d)
                          - state_derivative(PARAMS, x0, tau0 - d)) / (2 * eps)
                         for d in np.eye(2) * eps])
    return a, b


@pytest.mark.parametrize('q, dq, ddq', [
    ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]),
    ([0.3, 0.7], [0.5, -1.2], [0.4, 2.0]),
    ([-1.0, 2.5], [2.0, 1.0], [-3.0, 0.5]),
    ([2.0, -0.4], [-1.5, 3.0], [0.0, 0.0]),
])
def test_exact_model_matches_finite_differences(q, dq, ddq):
    tau0 = inverse_dynamics(PARAMS, q, dq, ddq)
    a, b = exact_model(PARAMS, q, dq, ddq)
    a_fd, b_fd = _finite_difference(np.concatenate([q, dq]), tau0)
    assert_allclose(a, a_fd, atol=1e-8)
    assert_allclose(b, b_fd, atol=1e-8)


def test_exact_model_at_rest_is_double_integrator():
    q = [0.2, 1.3]
    a, b = exact_model(PARAMS, q)
    expected_a = np.zeros((4, 4))
    expected_a[:2, 2:] = np.eye(2)
    assert_allclose(a, expected_a, atol=1e-15)
    assert_allclose(b[2:], np.linalg.inv(mass_matrix(PARAMS, q)), atol=1e-12)
    # doc/paper_reading.md: the paper's diagonal B is close to 1/M11 and 1/M22 at q = 0 (it quotes
    # them to three figures, hence the tolerance).
    m = mass_matrix(PARAMS, [0.0, 0.0])
    assert_allclose([1 / m[0, 0], 1 / m[1, 1]], [9.54, 35.8], atol=0.05)


def test_unknown_model_name():
    with pytest.raises(ValueError, match="model must be one of \\('paper', 'exact'\\)"):
        check_model_name('linear')
