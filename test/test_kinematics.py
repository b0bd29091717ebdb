"""Tests for the arm kinematics: FK/IK round trips, Jacobians, workspace and singularities."""

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.kinematics import (forward_kinematics, in_workspace, inverse_kinematics,
                                           jacobian, jacobian_dot, joint_acceleration,
                                           joint_velocity, SingularityError, WorkspaceError)
from lqrfl_ros.core.validation import NonFiniteError
import numpy as np
import pytest

PARAMS = ArmParams()
INNER, OUTER = abs(PARAMS.l1 - PARAMS.l2), PARAMS.l1 + PARAMS.l2
RNG = np.random.default_rng(0)
CONFIGS = RNG.uniform(-np.pi, np.pi, size=(20, 2))


def workspace_grid():
    """Return polar-grid points covering the annulus, boundaries included."""
    radii = np.linspace(INNER, OUTER, 15)
    angles = np.linspace(-np.pi, np.pi, 24, endpoint=False)
    return [r * np.array([np.sin(a), np.cos(a)]) for r in radii for a in angles]


def test_forward_kinematics_matches_paper_eq_3_4():
    q = np.radians([75.0, 45.0])
    expected = [PARAMS.l1 * np.sin(q[0]) + PARAMS.l2 * np.sin(q.sum()),
                PARAMS.l1 * np.cos(q[0]) + PARAMS.l2 * np.cos(q.sum())]
    np.testing.assert_allclose(forward_kinematics(PARAMS, q), expected, atol=1e-15)
    np.testing.assert_allclose(forward_kinematics(PARAMS, [0.0, 0.0]), [0.0, OUTER])


@pytest.mark.parametrize('elbow', ['up', 'down'])
def test_fk_of_ik_is_identity_over_the_workspace(elbow):
    for p in workspace_grid():
        q = inverse_kinematics(PARAMS, p, elbow)
        np.testing.assert_allclose(forward_kinematics(PARAMS, q), p, rtol=0.0, atol=1e-12)
        assert (q[1] >= 0.0) if elbow == 'up' else (q[1] <= 0.0)
        assert -np.pi <= q[0] < np.pi


def test_ik_recovers_the_paper_step_target_as_elbow_up():
    q = np.radians([75.0, 45.0])
    p = forward_kinematics(PARAMS, q)
    np.testing.assert_allclose(inverse_kinematics(PARAMS, p, 'up'), q, atol=1e-12)
    down = inverse_kinematics(PARAMS, p, 'down')
    np.testing.assert_allclose(down[1], -q[1], atol=1e-12)


@pytest.mark.parametrize('p', [[0.0, OUTER + 1e-6], [0.5, 0.5], [0.0, 0.0],
                               [INNER - 1e-6, 0.0]])
def test_unreachable_target_raises_workspace_error(p):
    assert not in_workspace(PARAMS, p)
    with pytest.raises(WorkspaceError, match=r'distance .* annulus \[0\.12, 0\.64\] m'):
        inverse_kinematics(PARAMS, p)


def test_workspace_boundaries_are_inside():
    assert in_workspace(PARAMS, [0.0, OUTER])
    assert in_workspace(PARAMS, [INNER, 0.0])
    assert in_workspace(PARAMS, forward_kinematics(PARAMS, [0.3, 0.0]))


@pytest.mark.parametrize('bad', [[np.nan, 0.3], [0.3, np.inf]])
def test_non_finite_inputs_raise(bad):
    with pytest.raises(NonFiniteError):
        inverse_kinematics(PARAMS, bad)
    with pytest.raises(NonFiniteError):
        forward_kinematics(PARAMS, bad)


def test_unknown_elbow_raises():
    with pytest.raises(ValueError, match="'up'.*'down'"):
        inverse_kinematics(PARAMS, [0.3, 0.3], elbow='left')


def central_difference(f, x, h):
    """Return the Jacobian of ``f`` at ``x`` by central differences, columns per input."""
    return np.column_stack([(f(x + h * e) - f(x - h * e)) / (2.0 * h) for e in np.eye(len(x))])


@pytest.mark.parametrize('q', CONFIGS)
def test_jacobian_matches_finite_differences(q):
    numeric = central_difference(lambda x: forward_kinematics(PARAMS, x), q, 1e-6)
    np.testing.assert_allclose(jacobian(PARAMS, q), numeric, atol=1e-7)


@pytest.mark.parametrize('q', CONFIGS)
def test_jacobian_dot_matches_finite_differences(q):
    dq = RNG.uniform(-2.0, 2.0, size=2)
    h = 1e-6
    numeric = (jacobian(PARAMS, q + h * dq) - jacobian(PARAMS, q - h * dq)) / (2.0 * h)
    np.testing.assert_allclose(jacobian_dot(PARAMS, q, dq), numeric, atol=1e-7)


def test_jacobian_determinant_is_minus_l1_l2_sin_q2():
    for q in CONFIGS:
        assert np.isclose(np.linalg.det(jacobian(PARAMS, q)),
                          -PARAMS.l1 * PARAMS.l2 * np.sin(q[1]), atol=1e-15)


@pytest.mark.parametrize('q', [q for q in CONFIGS if abs(np.sin(q[1])) > 0.1])
def test_rate_maps_invert_the_forward_maps(q):
    dq = RNG.uniform(-2.0, 2.0, size=2)
    ddq = RNG.uniform(-5.0, 5.0, size=2)
    dp = jacobian(PARAMS, q) @ dq
    ddp = jacobian(PARAMS, q) @ ddq + jacobian_dot(PARAMS, q, dq) @ dq
    np.testing.assert_allclose(joint_velocity(PARAMS, q, dp), dq, atol=1e-12)
    np.testing.assert_allclose(joint_acceleration(PARAMS, q, dq, ddp), ddq, atol=1e-11)


@pytest.mark.parametrize('q', [[0.4, 0.0], [-1.0, np.pi], [2.0, -np.pi], [0.0, 1e-4]])
def test_singular_configuration_raises(q):
    with pytest.raises(SingularityError, match='singular'):
        joint_velocity(PARAMS, q, [0.1, 0.0])
    with pytest.raises(SingularityError, match='singular'):
        joint_acceleration(PARAMS, q, [0.0, 0.0], [0.1, 0.0])


def test_errors_are_value_errors():
    assert issubclass(WorkspaceError, ValueError)
    assert issubclass(SingularityError, ValueError)
