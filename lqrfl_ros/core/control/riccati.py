"""
Continuous-time LQR design: ``K = R^-1 B^T P`` with ``P`` from the Riccati equation.

- :func:`lqr_gain`: the full design, SciPy's Schur-based CARE solver (the one
  python-control's ``lqr`` calls) behind the checks that turn a bad problem into a clear
  error instead of a silent NaN gain. python-control itself is the independent reference
  the tests and the bench hold both designs to; a node does not import it (its import
  alone takes seconds).
- :class:`WarmRiccati`: the fast redesign for new weights, of one loop or of N, by the
  Newton-Kleinman iteration (``core/control/newton_kleinman.py``) warm-started from the
  previous solution, with the full design as its fallback.
- :func:`check_sampled_stability`: whether a gain also stabilizes the model sampled with
  a zero-order hold, the loop as it runs at its control rate.
"""

import math

from lqrfl_ros.core.control.newton_kleinman import FAILED, newton_kleinman
from lqrfl_ros.core.validation import as_array, as_scalar
import numpy as np
from scipy.linalg import expm, solve_continuous_are

# Relative tolerances for the symmetry / definiteness and stabilizability checks.
_SYMMETRY_RTOL = 1e-9
_RANK_RTOL = 1e-9
_EYE2 = np.eye(2)


class LqrDesignError(ValueError):
    """The LQR problem is ill-posed: bad weights, or (A, B) not stabilizable."""


def check_weights(q_diag, r, size=4):
    """
    Return ``(q_diag, r)`` as a new float array of ``size`` values and a float.

    ``size`` is the design state's: 4, the paper's weights, or 6 with a joint integrator
    each (``core/control/lqi.py``).

    :raises LqrDesignError: unless every ``q_i >= 0`` and ``r > 0``, all finite.
    """
    try:
        q_diag = as_array(q_diag, (size,), 'q_diag').copy()
        r = as_scalar(r, 'r')
    except (TypeError, ValueError) as exc:
        raise LqrDesignError(str(exc)) from exc
    if min(q_diag.tolist()) < 0.0:
        raise LqrDesignError(f'Q must be positive semidefinite: q_diag {q_diag.tolist()} has a '
                             'negative entry')
    if r <= 0.0:
        raise LqrDesignError(f'R must be positive definite: r = {r} must be > 0')
    return q_diag, r


def weight_matrices(q_diag, r, size=4):
    """
    Return ``(Q, R) = (diag(q_diag), r I2)``, checked by :func:`check_weights` for ``size``.

    ``R = r I`` is the project's reading of the paper's R (doc/paper_reading.md).
    """
    q_diag, r = check_weights(q_diag, r, size)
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
        p = solve_continuous_are(a, b, q, r)
        k = np.linalg.solve(r, b.T @ p)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise LqrDesignError(f'Riccati equation has no stabilizing solution: {exc}') from exc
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


class WarmRiccati:
    """
    Continuous Riccati solutions for fixed models and changing weights, warm-started.

    One loop, or a stack of N (:meth:`stack`), each row with its own model ``(A, B)`` and
    weights of the paper's structure, ``Q = diag(q_diag)`` and ``R = r I``. A new solution
    comes from the Newton-Kleinman iteration (``core/control/newton_kleinman.py``, one
    compiled definition for any number of rows) started from the row's previous solution,
    whose gain stabilizes the same model: it converges quadratically, so a small weight
    change costs one or two Lyapunov solves instead of a full Schur-based CARE. A step
    below ``step_tol`` (relative) leaves an error of order ``step_tol^2``. A row that does
    not converge falls back to :func:`lqr_gain`, with its checks and error messages.

    ``a``, ``b``, ``gain`` and ``p`` are one loop's arrays, or the stack's with a leading N;
    one loop's are replaced by a change, never written, so ``gain`` stays the same object
    until the gain changes. ``iterations``: of the last solve (``max_iter``: the full
    design), an int or one per row.
    """

    def __init__(self, a, b, q_diag, r, step_tol=1e-4, max_iter=30):
        self.step_tol, self.max_iter = float(step_tol), int(max_iter)
        self.batched = False
        self.a, self.b = (np.array(value, dtype=float) for value in (a, b))
        self.gain, self.p = lqr_gain(self.a, self.b,
                                     *weight_matrices(q_diag, r, len(self.a)))
        self.iterations = 0
        self._verify = False

    @classmethod
    def stack(cls, solvers):
        """Return one solver for the rows of the one-loop ``solvers``, their state stacked."""
        settings = {(solver.step_tol, solver.max_iter) for solver in solvers}
        if len(settings) != 1:
            raise ValueError(f'every solver of a stack needs the same step_tol and max_iter, '
                             f'got {sorted(settings)}')
        stacked = cls.__new__(cls)
        (stacked.step_tol, stacked.max_iter), = settings
        stacked.batched = True
        for name in ('a', 'b', 'gain', 'p', 'iterations', '_verify'):
            setattr(stacked, name, np.array([getattr(solver, name) for solver in solvers]))
        return stacked

    def retarget(self, a, b, rows=None):
        """
        Switch to a new ``(A, B)`` (a re-linearization), warm-starting from the old solution.

        A stack: ``rows`` (an index array of M) get ``a`` (M, n, n), ``b`` (M, n, m). The old
        gain need not stabilize the new model, so the next solve checks the closed loop
        and falls back to a full design if the warm start went astray.
        """
        if self.batched:
            self.a[rows], self.b[rows] = a, b
            self._verify[rows] = True
        else:
            self.a, self.b = (np.array(value, dtype=float) for value in (a, b))
            self._verify = True

    def solve(self, q_diag, r, rows=None, check=None):
        """
        Move to the solutions for ``Q = diag(q_diag)``, ``R = r I``.

        The weights must have passed :func:`check_weights`. One loop: returns ``(K, P)``;
        raises :class:`LqrDesignError` from the full design, or what ``check(K)`` raises,
        and then keeps the previous solution. A stack: ``rows`` is an index array of M,
        ``q_diag`` (M, n) and ``r`` (M,); returns ``{row: LqrDesignError}`` for the rows
        whose full design was refused, which keep their previous solution.
        """
        if self.batched:
            return self._solve_rows(q_diag, r, np.asarray(rows))
        gain, p, iterations = newton_kleinman(
            self.a[None], self.b[None], self.gain[None], self.p[None],
            np.asarray(q_diag, dtype=float)[None], np.array([r], dtype=float),
            np.array([self._verify]), self.step_tol, self.max_iter)
        if iterations[0] == FAILED:
            gain, p = self._full_design(self.a, self.b, q_diag, r)
            iterations = self.max_iter
        else:
            gain, p, iterations = gain[0], p[0], int(iterations[0])
        if check is not None:
            check(gain)
        self.gain, self.p, self.iterations, self._verify = gain, p, iterations, False
        return gain, p

    def _solve_rows(self, q_diag, r, rows):
        """:meth:`solve` for the ``rows`` of a stack."""
        a, b = self.a[rows], self.b[rows]
        gain, p, iterations = newton_kleinman(a, b, self.gain[rows], self.p[rows], q_diag, r,
                                              self._verify[rows], self.step_tol, self.max_iter)
        errors = {}
        for i in np.flatnonzero(iterations == FAILED):
            try:
                gain[i], p[i] = self._full_design(a[i], b[i], q_diag[i], r[i])
            except LqrDesignError as exc:
                errors[int(rows[i])] = exc
            iterations[i] = self.max_iter
        if errors:
            ok = ~np.isin(rows, list(errors))
            rows, gain, p, iterations = rows[ok], gain[ok], p[ok], iterations[ok]
        self.gain[rows], self.p[rows], self.iterations[rows] = gain, p, iterations
        self._verify[rows] = False
        return errors

    @staticmethod
    def _full_design(a, b, q_diag, r):
        """Return :func:`lqr_gain` for the weights, the fallback of a row that did not converge."""
        return lqr_gain(a, b, *weight_matrices(q_diag, r, len(a)))
