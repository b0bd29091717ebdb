"""LQR design: Riccati residual, stability, a closed-form case, refusal of bad problems."""

import control
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.linear_models import exact_model, paper_model
from lqrfl_ros.core.control.lqr import LqrController
from lqrfl_ros.core.control.newton_kleinman import (FAILED, is_hurwitz, lyapunov_operator,
                                                    newton_kleinman, solve_in_place,
                                                    surely_hurwitz, symmetric_unknowns)
from lqrfl_ros.core.control.riccati import (closed_loop_poles, lqr_gain, LqrDesignError,
                                            riccati_residual, WarmRiccati, weight_matrices)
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


def weight_sequence(count=200):
    """Return a slow sweep of the paper's weights, like the supervisor's output at 1 kHz."""
    s = np.linspace(0.0, 1.0, count)
    q_diags = np.column_stack([1.0 + 0.2 * s, 1.0 + 0.1 * s ** 2, 0.1 + 0.3 * s, 0.2 * s])
    return q_diags, 0.9 + 0.2 * np.sin(3.0 * s)


@pytest.mark.parametrize('model', ['paper', 'exact'])
def test_warm_riccati_tracks_control_lqr(model):
    a, b = paper_model() if model == 'paper' else exact_model(ArmParams(), [0.3, 0.9])
    q_diags, rs = weight_sequence()
    solver = WarmRiccati(a, b, q_diags[0], rs[0])
    for q_diag, r in zip(q_diags, rs):
        k, p = solver.solve(q_diag, r)
        q, r_m = weight_matrices(q_diag, r)
        k_ref, _, _ = control.lqr(a, b, q, r_m)
        # Stopping at a relative step of 1e-4 leaves an error of order 1e-8.
        assert_allclose(k, k_ref, rtol=0, atol=1e-7 * np.abs(k_ref).max())
        assert_allclose(riccati_residual(a, b, q, r_m, p), np.zeros((4, 4)), atol=1e-6)
        assert solver.iterations <= 2


def test_warm_riccati_after_a_jump_and_a_refused_design():
    a, b = paper_model()
    solver = WarmRiccati(a, b, [1.0, 1.0, 0.0, 0.0], 1.0)
    # A jump by six decades takes many Newton steps; the result is still the full design.
    k, _ = solver.solve([1e6, 1e6, 1e3, 1e3], 1e-3)
    k_ref = lqr_gain(a, b, *weight_matrices([1e6, 1e6, 1e3, 1e3], 1e-3))[0]
    assert_allclose(k, k_ref, rtol=0, atol=1e-8 * np.abs(k_ref).max())
    # Q = 0 leaves the unstable mode unweighted: the fallback refuses it with its reason.
    before = solver.gain.copy()
    with pytest.raises(LqrDesignError, match='does not stabilize'):
        solver.solve([0.0, 0.0, 0.0, 0.0], 1.0)
    assert_allclose(solver.gain, before, atol=0)


@pytest.mark.filterwarnings('ignore:overflow encountered:RuntimeWarning')
@pytest.mark.filterwarnings('ignore:invalid value encountered:RuntimeWarning')
def test_warm_riccati_never_returns_a_non_finite_gain():
    a, b = paper_model()
    solver = WarmRiccati(a, b, [1.0, 1.0, 0.0, 0.0], 1.0)
    for q_diag, r in [([1e300, 1e300, 1e300, 1e300], 1e-300), ([1.0, 1.0, 0.0, 0.0], 1e-300)]:
        try:
            k, p = solver.solve(q_diag, r)
        except LqrDesignError:
            continue
        assert np.all(np.isfinite(k)) and np.all(np.isfinite(p))


def test_warm_riccati_retarget_follows_the_new_model():
    params = ArmParams()
    a0, b0 = exact_model(params, [0.0, 0.0])
    solver = WarmRiccati(a0, b0, [1.0, 1.0, 0.1, 0.1], 1.0)
    for q2 in np.linspace(0.0, 2.5, 11):
        a, b = exact_model(params, [0.0, q2], [1.0, -0.5], [0.5, 0.2])
        solver.retarget(a, b)
        k, _ = solver.solve([1.0, 1.0, 0.1, 0.1], 1.0)
        q, r_m = weight_matrices([1.0, 1.0, 0.1, 0.1], 1.0)
        assert_allclose(k, lqr_gain(a, b, q, r_m)[0], rtol=0, atol=1e-6)


@pytest.mark.parametrize('n', [4, 6])
def test_lyapunov_operator_is_the_kronecker_form_on_symmetric_unknowns(n):
    rng = np.random.default_rng(3)
    ac, p = rng.normal(size=(n, n)), rng.normal(size=(n, n))
    p = p + p.T
    upper, position = symmetric_unknowns(n)
    assert len(upper) == n * (n + 1) // 2
    assert_allclose(p.reshape(-1).take(upper)[position], p, atol=0)
    operator = np.empty((len(upper), len(upper)))
    lyapunov_operator(ac, upper, position, operator)
    # vec(A^T P + P A) = (A^T kron I + I kron A^T) vec(P), row-major vec.
    kron = np.kron(ac.T, np.eye(n)) + np.kron(np.eye(n), ac.T)
    expected = (kron @ p.reshape(-1)).take(upper)
    assert_allclose(operator @ p.reshape(-1).take(upper), expected, rtol=0, atol=1e-12)


def test_solve_in_place_against_numpy_and_on_singular_systems():
    rng = np.random.default_rng(5)
    for size in (1, 3, 10, 21):
        matrix, x = rng.normal(size=(size, size)), rng.normal(size=size)
        expected = np.linalg.solve(matrix, x)
        assert solve_in_place(matrix.copy(), x)
        assert_allclose(x, expected, rtol=1e-10, atol=1e-12)
    singular = np.array([[1.0, 2.0], [2.0, 4.0]])
    assert not solve_in_place(singular, np.array([1.0, 1.0]))
    assert not solve_in_place(np.array([[np.inf, 0.0], [0.0, 1.0]]), np.array([1.0, 1.0]))


def test_surely_hurwitz_vouches_only_where_the_eigenvalues_agree():
    rng = np.random.default_rng(6)
    matrices = rng.normal(size=(2000, 4, 4)) + rng.uniform(-2.0, 1.0, (2000, 1, 1)) * np.eye(4)
    # Closed loops of the paper model, and a marginal one (a pole pair on the axis).
    a, b = paper_model()
    closed = [a - b @ lqr_gain(a, b, *weight_matrices([q, 1.0, 0.1, 0.1], 1.0))[0]
              for q in (0.5, 1.0, 2.0)]
    # The exact model has entries of order 100: its closed loops must be vouched for too.
    a, b = exact_model(ArmParams(), [0.3, 0.9], [0.5, -0.2], [0.1, 0.1])
    gain = lqr_gain(a, b, *weight_matrices([1.0, 1.0, 0.1, 0.1], 1.0))[0]
    closed = np.stack(closed + [a - b @ gain])
    marginal = np.array([[0.0, 1.0, 0, 0], [-4.0, 0.0, 0, 0], [0, 0, -1.0, 0], [0, 0, 0, -2.0]])
    # Nearly marginal: a pole pair 1e-12 left of the axis is left to the eigenvalues.
    near = marginal - 1e-12 * np.eye(4)
    matrices = np.concatenate([matrices, near[None], closed, marginal[None]])
    sure = np.array([surely_hurwitz(m) for m in matrices])
    stable = np.linalg.eigvals(matrices).real.max(axis=1) < 0.0
    assert np.all(stable[sure])
    assert sure[-5:-1].all() and not sure[-1]
    assert not sure[-6]
    # Most stable random matrices are vouched for; the rest go to the eigenvalues.
    assert sure.sum() > 0.9 * stable.sum()
    # is_hurwitz answers every one as the eigenvalues do; other sizes than 4 too.
    assert [is_hurwitz(m) for m in matrices] == stable.tolist()
    six = rng.normal(size=(200, 6, 6)) - 1.5 * np.eye(6)
    assert not any(surely_hurwitz(m) for m in six)
    six_stable = np.linalg.eigvals(six).real.max(axis=1) < 0.0
    assert 20 < six_stable.sum() < 180
    assert [is_hurwitz(m) for m in six] == six_stable.tolist()


def test_newton_kleinman_reports_failed_rows_and_keeps_its_inputs():
    a, b = paper_model()
    gain, p = lqr_gain(a, b, *weight_matrices([1.0, 1.0, 0.0, 0.0], 1.0))
    rows = [np.repeat(value[None], 3, axis=0) for value in (a, b, gain, p)]
    before = [value.copy() for value in rows]
    # In 4 allowed steps row 0 converges (it takes 4), row 1 jumps six decades (it takes
    # more) and row 2, Q = 0, cannot: its unstable mode is unweighted.
    q_diag = np.array([[2.0, 1.0, 0.1, 0.1], [1e6, 1e6, 1e3, 1e3], [0.0, 0.0, 0.0, 0.0]])
    r = np.array([1.0, 1e-3, 1.0])
    verify = np.zeros(3, dtype=bool)
    out_gain, out_p, iterations = newton_kleinman(*rows, q_diag, r, verify, 1e-4, 4)
    assert iterations.tolist() == [4, FAILED, FAILED]
    for value, saved in zip(rows, before):
        np.testing.assert_array_equal(value, saved)
    np.testing.assert_array_equal(out_gain[1:], gain[None].repeat(2, axis=0))
    k_ref = lqr_gain(a, b, *weight_matrices(q_diag[0], 1.0))[0]
    assert_allclose(out_gain[0], k_ref, rtol=0, atol=1e-7 * np.abs(k_ref).max())


def test_newton_kleinman_refuses_a_converged_gain_that_does_not_stabilize_a_new_model():
    # Warm-started from the gain of another model, the iteration may converge (or not)
    # to a solution; with verify, a gain that leaves A - B K unstable is never accepted.
    a, b = paper_model()
    gain, p = lqr_gain(a, b, *weight_matrices([1.0, 1.0, 0.0, 0.0], 1.0))
    flipped = -gain
    out_gain, _, iterations = newton_kleinman(a[None], b[None], flipped[None], p[None],
                                              np.array([[1.0, 1.0, 0.0, 0.0]]),
                                              np.array([1.0]), np.array([True]), 1e-4, 30)
    if iterations[0] != FAILED:
        assert closed_loop_poles(a, b, out_gain[0]).real.max() < 0.0
    else:
        np.testing.assert_array_equal(out_gain[0], flipped)
