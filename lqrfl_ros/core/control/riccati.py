"""
Continuous-time LQR design: ``K = R^-1 B^T P`` with ``P`` from the Riccati equation.

- :func:`lqr_gain`: the full design, python-control's ``lqr`` behind the checks that turn
  a bad problem into a clear error instead of a silent NaN gain.
- :class:`WarmRiccati`: the fast redesign for new weights, Newton-Kleinman warm-started
  from the previous solution, with the full design as its fallback.
- :func:`check_sampled_stability`: whether a gain also stabilizes the model sampled with
  a zero-order hold, the loop as it runs at its control rate.
"""

import functools
import math

import control
from lqrfl_ros.core.validation import as_array, as_scalar
import numpy as np
from scipy.linalg import expm
from scipy.linalg.lapack import dgesv

# Relative tolerances for the symmetry / definiteness and stabilizability checks.
_SYMMETRY_RTOL = 1e-9
_RANK_RTOL = 1e-9
_EYE2 = np.eye(2)


class LqrDesignError(ValueError):
    """The LQR problem is ill-posed: bad weights, or (A, B) not stabilizable."""


def check_weights(q_diag, r):
    """
    Return ``(q_diag, r)`` as a new float array of 4 values and a float, the paper's weights.

    :raises LqrDesignError: unless every ``q_i >= 0`` and ``r > 0``, all finite.
    """
    try:
        q_diag = as_array(q_diag, (4,), 'q_diag').copy()
        r = as_scalar(r, 'r')
    except (TypeError, ValueError) as exc:
        raise LqrDesignError(str(exc)) from exc
    if min(q_diag.tolist()) < 0.0:
        raise LqrDesignError(f'Q must be positive semidefinite: q_diag {q_diag.tolist()} has a '
                             'negative entry')
    if r <= 0.0:
        raise LqrDesignError(f'R must be positive definite: r = {r} must be > 0')
    return q_diag, r


def weight_matrices(q_diag, r):
    """
    Return ``(Q, R) = (diag(q_diag), r I2)``, checked by :func:`check_weights`.

    ``R = r I`` is the project's reading of the paper's R (doc/paper_reading.md).
    """
    q_diag, r = check_weights(q_diag, r)
    return np.diag(q_diag), r * _EYE2


def is_stabilizable(a, b):
    """PBH test: ``rank [A - lambda I, B] = n`` for every eigenvalue with Re >= 0."""
    n = a.shape[0]
    for eigenvalue in np.linalg.eigvals(a):
        if eigenvalue.real < 0.0:
            continue
        pencil = np.hstack([a - eigenvalue * np.eye(n), b])
        singular_values = np.linalg.svd(pencil, compute_uv=False)
        if singular_values[-1] <= _RANK_RTOL * max(singular_values[0], 1.0):
            return False
    return True


def check_lqr_problem(a, b, q, r):
    """
    Return ``(A, B, Q, R)`` as float arrays after checking the LQR problem is well posed.

    :raises LqrDesignError: with the reason, for shapes, non-finite entries, ``Q`` not
        symmetric positive semidefinite, ``R`` not symmetric positive definite, or
        ``(A, B)`` not stabilizable.
    """
    try:
        a = np.asarray(a, dtype=float)
        n = a.shape[0] if a.ndim == 2 else -1
        a = as_array(a, (n, n), 'A')
        m = np.asarray(b, dtype=float).shape[-1]
        b = as_array(b, (n, m), 'B')
        q = as_array(q, (n, n), 'Q')
        r = as_array(r, (m, m), 'R')
    except (TypeError, ValueError) as exc:
        raise LqrDesignError(str(exc)) from exc
    for name, matrix in (('Q', q), ('R', r)):
        if not np.allclose(matrix, matrix.T, rtol=_SYMMETRY_RTOL, atol=0.0):
            raise LqrDesignError(f'{name} must be symmetric, got {matrix.tolist()}')
    q_eig = np.linalg.eigvalsh(q)
    if q_eig.min() < -_SYMMETRY_RTOL * max(abs(q_eig).max(), 1.0):
        raise LqrDesignError(f'Q must be positive semidefinite; eigenvalues {q_eig.tolist()}')
    r_eig = np.linalg.eigvalsh(r)
    if r_eig.min() <= 0.0:
        raise LqrDesignError(f'R must be positive definite; eigenvalues {r_eig.tolist()}')
    if not is_stabilizable(a, b):
        raise LqrDesignError('(A, B) is not stabilizable: no gain can stabilize this model')
    return a, b, q, r


def lqr_gain(a, b, q, r):
    """
    Return ``(K, P)`` of the infinite-horizon LQR for ``dx = A x + B u``, ``u = -K x``.

    :raises LqrDesignError: if the problem is ill posed or the Riccati solve fails (for
        example when a mode is neither weighted in ``Q`` nor observable through it).
    """
    a, b, q, r = check_lqr_problem(a, b, q, r)
    try:
        k, p, _ = control.lqr(a, b, q, r)
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        raise LqrDesignError(f'Riccati equation has no stabilizing solution: {exc}') from exc
    k, p = np.asarray(k, dtype=float), np.asarray(p, dtype=float)
    if not (np.all(np.isfinite(k)) and np.all(np.isfinite(p))):
        raise LqrDesignError('Riccati solve returned a non-finite gain')
    # A mode that Q does not see can get a zero gain: the Riccati solver then returns a
    # non-stabilizing solution without complaint.
    unstable = [pole for pole in closed_loop_poles(a, b, k) if pole.real >= 0.0]
    if unstable:
        raise LqrDesignError(f'gain does not stabilize the model (closed-loop poles '
                             f'{np.round(unstable, 4).tolist()});'
                             ' weight every unstable or marginal mode in Q')
    return k, p


def zero_order_hold(a, b, dt):
    """Return ``(Ad, Bd)``: ``dx = A x + B u`` sampled every ``dt`` s with ``u`` held."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    sampled = expm(block * dt)
    return sampled[:n, :n], sampled[:n, n:]


def sampled_spectral_radius(ad, bd, k):
    """Return the largest ``|z|`` of the sampled closed loop ``Ad - Bd K``."""
    with np.errstate(over='ignore', invalid='ignore'):
        closed = np.asarray(ad) - np.asarray(bd) @ np.asarray(k)
    if not np.all(np.isfinite(closed)):
        return math.inf
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


def check_sampled_stability(ad, bd, k, dt):
    """
    Return ``k`` if ``u = -K x`` held every ``dt`` s stabilizes ``(Ad, Bd)``.

    A gain that stabilizes the continuous model can still destabilize the loop as it
    runs, sampled with a zero-order hold: a very large gain overshoots within one period.

    :raises LqrDesignError: with the spectral radius, for ``max |z| >= 1``.
    """
    radius = sampled_spectral_radius(ad, bd, k)
    if not radius < 1.0:
        raise LqrDesignError(f'the gain (largest entry {np.max(np.abs(k)):.3g}) does not '
                             f'stabilize the loop sampled at {1.0 / dt:g} Hz with a '
                             f'zero-order hold: spectral radius {radius:.6g} >= 1')
    return k


def riccati_residual(a, b, q, r, p):
    """Return ``A^T P + P A - P B R^-1 B^T P + Q``, zero for the Riccati solution."""
    return a.T @ p + p @ a - p @ b @ np.linalg.solve(r, b.T @ p) + q


def closed_loop_poles(a, b, k):
    """Return the eigenvalues of ``A - B K``."""
    return np.linalg.eigvals(np.asarray(a) - np.asarray(b) @ np.asarray(k))


@functools.lru_cache(maxsize=None)
def lyapunov_operator_basis(n):
    """
    Return ``E`` (n^4 x n^2) with ``(E vec(A)).reshape(n^2, n^2) vec(P) = vec(A^T P + P A)``.

    Row-major ``vec``; entry ``((i, j), (k, l))`` of the operator is
    ``A[k, i] delta_jl + delta_ik A[l, j]``. Precomputing ``E`` turns building the operator
    for a new ``A`` into one small matrix product.
    """
    basis = np.zeros((n, n, n, n, n, n))
    for i in range(n):
        for j in range(n):
            for k in range(n):
                basis[i, j, k, j, k, i] += 1.0
                basis[i, j, i, k, k, j] += 1.0
    basis = basis.reshape(n ** 4, n ** 2)
    basis.flags.writeable = False  # shared by every caller through the cache
    return basis


class WarmRiccati:
    """
    Continuous Riccati solutions for a fixed ``(A, B)`` and changing weights, warm-started.

    The weights have the paper's structure, ``Q = diag(q_diag)`` and ``R = r I``.
    Newton-Kleinman: from a stabilizing gain ``K_i``, solve the Lyapunov equation
    ``(A - B K_i)^T P + P (A - B K_i) + Q + r K_i^T K_i = 0`` and set
    ``K_{i+1} = B^T P / r``. Started from the previous solution, whose gain stabilizes the
    same ``(A, B)``, it converges quadratically, so a small weight change costs one or two
    4x4 Lyapunov solves (done as one 16x16 linear solve) instead of a full Schur-based CARE.
    A step below ``step_tol`` (relative) leaves an error of order ``step_tol^2``.
    """

    def __init__(self, a, b, q_diag, r, step_tol=1e-4, max_iter=30):
        self.step_tol, self.max_iter = step_tol, max_iter
        self._set_model(a, b)
        self.gain, self.p = lqr_gain(self.a, self.b, *weight_matrices(q_diag, r))
        self.iterations = 0
        self._verify = False

    def _set_model(self, a, b):
        self.a, self.b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        n = self.a.shape[0]
        basis = lyapunov_operator_basis(n)
        # The Lyapunov operator of A - B K is affine in K, because vec(B K) = (B kron I) vec(K):
        # building it for a new gain is one matrix-vector product. Both parts are kept
        # transposed, so the operator comes out in Fortran order, which LAPACK takes as is
        # instead of copying it.
        operator_a = (basis @ self.a.reshape(-1)).reshape(n * n, n * n)
        operator_bk = (basis @ np.kron(self.b, np.eye(n))).reshape(n * n, n * n, -1)
        self._operator_a_t = operator_a.T.reshape(-1)
        self._operator_bk_t = operator_bk.transpose(1, 0, 2).reshape(n ** 4, -1)
        self._bt = self.b.T.copy()
        # vec(diag(q)) = E_q q: the right-hand side is -(E_q q + r vec(K^T K)).
        self._q_embed = np.zeros((n * n, n))
        self._q_embed[np.arange(n) * (n + 1), np.arange(n)] = -1.0

    def retarget(self, a, b):
        """
        Switch to a new ``(A, B)`` (a re-linearization), warm-starting from the old solution.

        The old gain need not stabilize the new model, so the next solve checks the
        closed loop and falls back to a full design if the warm start went astray.
        """
        self._set_model(a, b)
        self._verify = True

    def _newton_kleinman(self, q_diag, r):
        """Iterate from the current solution; on convergence store it and return True."""
        n = self.a.shape[0]
        bt_over_r = self._bt * (1.0 / r)
        gain, p_flat = self.gain, self.p.reshape(-1)
        q_rhs = self._q_embed.dot(q_diag)
        for iteration in range(1, self.max_iter + 1):
            # ndarray.dot, not @: for arrays this small matmul's dispatch costs twice as much.
            operator = (self._operator_a_t - self._operator_bk_t.dot(gain.ravel())).reshape(
                n * n, n * n).T
            rhs = q_rhs - gain.T.dot(gain).reshape(-1) * r
            # LAPACK directly: np.linalg.solve's checks cost more than this 16x16 solve.
            _, _, p_next, info = dgesv(operator, rhs, overwrite_a=1, overwrite_b=1)
            values = p_next.tolist()
            # A sum is non-finite if any term is NaN or Inf; the max below would skip a NaN.
            if info != 0 or not math.isfinite(sum(values)):
                return False
            # Max-norms over Python floats: cheaper than two numpy reductions at this size.
            step = max(map(abs, (p_next - p_flat).tolist()))
            p_flat, gain = p_next, bt_over_r.dot(p_next.reshape(n, n))
            if step <= self.step_tol * max(map(abs, values)):
                return self._accept(gain, p_next.reshape(n, n), iteration)
        return False

    def _accept(self, gain, p, iterations):
        """Store a converged iterate unless its gain overflowed or fails the stability check."""
        if not math.isfinite(sum(gain.reshape(-1).tolist())):
            return False
        if self._verify and closed_loop_poles(self.a, self.b, gain).real.max() >= 0.0:
            return False
        self.gain, self.p, self.iterations, self._verify = gain, p, iterations, False
        return True

    def solve(self, q_diag, r):
        """
        Return ``(K, P)`` for ``Q = diag(q_diag)``, ``R = r I``; the state moves there.

        The weights must have passed :func:`check_weights`. Falls back to
        :func:`lqr_gain` (with its full checks and error messages) if the iteration does
        not converge, e.g. for weights that leave a mode unobserved.
        """
        # Extreme weights can make the iteration diverge to Inf/NaN; that is detected and
        # ends in the full design below, so numpy's overflow warnings are noise here.
        with np.errstate(over='ignore', invalid='ignore'):
            if self._newton_kleinman(q_diag, r):
                return self.gain, self.p
        self.gain, self.p = lqr_gain(self.a, self.b, *weight_matrices(q_diag, r))
        self._verify = False
        self.iterations = self.max_iter
        return self.gain, self.p
