"""
Continuous-time LQR design: ``K = R^-1 B^T P`` with ``P`` from the Riccati equation.

- :func:`lqr_gain`: the full design, SciPy's Schur-based CARE solver (the one
  python-control's ``lqr`` calls) behind the checks that turn a bad problem into a clear
  error instead of a silent NaN gain. python-control itself is the independent reference
  the tests and the bench hold both designs to; a node does not import it (its import
  alone takes seconds).
- :class:`WarmRiccati`: the fast redesign for new weights, Newton-Kleinman warm-started
  from the previous solution, with the full design as its fallback.
- :func:`check_sampled_stability`: whether a gain also stabilizes the model sampled with
  a zero-order hold, the loop as it runs at its control rate.
"""

import functools
import math

from lqrfl_ros.core.validation import as_array, as_scalar
import numpy as np
from scipy.linalg import expm, solve_continuous_are
from scipy.linalg.lapack import dgesv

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


@functools.lru_cache(maxsize=None)
def symmetric_unknowns(n):
    """
    Return ``(upper, full)``, the indices that hold a symmetric n x n matrix's unknowns.

    ``upper`` lists the flat indices of the upper triangle; ``full`` gives, for each of the
    n^2 entries, the position of that entry (or its mirror) in ``upper``. A symmetric ``P``
    has ``n (n + 1) / 2`` unknowns ``P.take(upper)``; ``x.take(full)`` rebuilds ``vec(P)``
    from them.
    """
    rows, cols = np.triu_indices(n)
    upper = rows * n + cols
    position = np.empty((n, n), dtype=int)
    position[rows, cols] = position[cols, rows] = np.arange(len(upper))
    for array in (upper, position):
        array.flags.writeable = False
    return upper, position.reshape(-1)


@functools.lru_cache(maxsize=None)
def symmetric_lyapunov_basis(n):
    """
    Return ``E_s`` (m^2 x n^2, ``m = n (n + 1) / 2``): the Lyapunov operator on symmetric P.

    ``(E_s vec(A)).reshape(m, m)`` maps the unknowns of a symmetric ``P`` (see
    :func:`symmetric_unknowns`) to the upper-triangle entries of ``A^T P + P A``, which is
    symmetric too: its row ``(i, j)`` of :func:`lyapunov_operator_basis` with the columns of
    ``P[k, l]`` and ``P[l, k]`` added up. The symmetric Lyapunov equation has the solution
    of the full one with ``m`` unknowns instead of ``n^2`` (10 instead of 16 for the arm).
    """
    upper, full = symmetric_unknowns(n)
    m = len(upper)
    # Rows: the upper-triangle equations; columns: every entry of P; last axis: vec(A).
    operator = lyapunov_operator_basis(n).reshape(n * n, n * n, n * n)[upper]
    reduced = np.zeros((m, m, n * n))
    np.add.at(reduced, (slice(None), full), operator)
    basis = reduced.reshape(m * m, n * n)
    basis.flags.writeable = False
    return basis


def lyapunov_operator_parts(a, b):
    """
    Return ``(L_A, L_BK)``: the symmetric Lyapunov operator of ``A - B K`` is their affine form.

    The operator (see :func:`symmetric_lyapunov_basis`) is ``L_A - L_BK vec(K)``.
    The operator of ``A - B K`` is affine in ``K``, because ``vec(B K) = (B kron I) vec(K)``:
    building it for a new gain is one matrix-vector product. Both parts are kept
    transposed (``L_A`` flattened, ``L_BK`` with one column per gain entry), so the operator
    comes out in Fortran order, which LAPACK takes as is instead of copying it. ``a``,
    ``b`` are one model, (n, n) and (n, m), or a stack of them, (N, n, n) and (N, n, m);
    the parts then have a leading N.
    """
    n, m = b.shape[-2:]
    lead = a.shape[:-2]
    basis = symmetric_lyapunov_basis(n)
    size = len(symmetric_unknowns(n)[0])
    operator_a = np.matmul(basis, a.reshape(lead + (n * n, 1))).reshape(lead + (size, size))
    kron = (b[..., :, None, :, None] * np.eye(n)[:, None, :]).reshape(lead + (n * n, n * m))
    operator_bk = np.matmul(basis, kron).reshape(lead + (size, size, n * m))
    return (operator_a.swapaxes(-1, -2).reshape(lead + (size * size,)),
            operator_bk.swapaxes(-3, -2).reshape(lead + (size * size, n * m)))


def _q_embedding(n):
    """Return ``E_q`` (m x n) with ``-E_q q`` the upper triangle of ``diag(q)``."""
    upper = symmetric_unknowns(n)[0]
    embed = np.zeros((len(upper), n))
    embed[np.searchsorted(upper, np.arange(n) * (n + 1)), np.arange(n)] = -1.0
    return embed


class WarmRiccati:
    """
    Continuous Riccati solutions for a fixed ``(A, B)`` and changing weights, warm-started.

    The weights have the paper's structure, ``Q = diag(q_diag)`` and ``R = r I``.
    Newton-Kleinman: from a stabilizing gain ``K_i``, solve the Lyapunov equation
    ``(A - B K_i)^T P + P (A - B K_i) + Q + r K_i^T K_i = 0`` and set
    ``K_{i+1} = B^T P / r``. Started from the previous solution, whose gain stabilizes the
    same ``(A, B)``, it converges quadratically, so a small weight change costs one or two
    4x4 Lyapunov solves (each one 10x10 linear solve for the 10 unknowns of the symmetric
    ``P``) instead of a full Schur-based CARE.
    A step below ``step_tol`` (relative) leaves an error of order ``step_tol^2``.
    """

    def __init__(self, a, b, q_diag, r, step_tol=1e-4, max_iter=30):
        self.step_tol, self.max_iter = step_tol, max_iter
        self._set_model(a, b)
        self.gain, self.p = lqr_gain(self.a, self.b, *weight_matrices(q_diag, r, len(self.a)))
        self.iterations = 0
        self._verify = False

    def _set_model(self, a, b):
        self.a, self.b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        self._operator_a_t, self._operator_bk_t = lyapunov_operator_parts(self.a, self.b)
        self._bt = self.b.T.copy()
        # The right-hand side is -(diag(q) + r K^T K), its upper triangle.
        self._q_embed = _q_embedding(self.a.shape[0])
        self._upper, self._full = symmetric_unknowns(self.a.shape[0])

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
        n, size = self.a.shape[0], len(self._upper)
        bt_over_r = self._bt * (1.0 / r)
        gain, p_sym = self.gain, self.p.take(self._upper)
        q_rhs = self._q_embed.dot(q_diag)
        for iteration in range(1, self.max_iter + 1):
            # ndarray.dot, not @: for arrays this small matmul's dispatch costs twice as much.
            operator = (self._operator_a_t - self._operator_bk_t.dot(gain.ravel())).reshape(
                size, size).T
            rhs = q_rhs - gain.T.dot(gain).take(self._upper) * r
            # LAPACK directly: np.linalg.solve's checks cost more than this 10x10 solve.
            _, _, p_next, info = dgesv(operator, rhs, overwrite_a=1, overwrite_b=1)
            values = p_next.tolist()
            # A sum is non-finite if any term is NaN or Inf; the max below would skip a NaN.
            if info != 0 or not math.isfinite(sum(values)):
                return False
            # Max-norms over Python floats: cheaper than two numpy reductions at this size.
            # Over the unknowns they are the max-norms over every entry of the symmetric P.
            step = max(map(abs, (p_next - p_sym).tolist()))
            p_full = p_next.take(self._full).reshape(n, n)
            p_sym, gain = p_next, bt_over_r.dot(p_full)
            if step <= self.step_tol * max(map(abs, values)):
                return self._accept(gain, p_full, iteration)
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
        self.gain, self.p = lqr_gain(self.a, self.b, *weight_matrices(q_diag, r, len(self.a)))
        self._verify = False
        self.iterations = self.max_iter
        return self.gain, self.p


class BatchWarmRiccati:
    """
    :class:`WarmRiccati` for N systems at once, each with its own model and weights.

    Built from N :class:`WarmRiccati` (their models, solutions and settings), it runs the
    same Newton-Kleinman iteration on the rows asked for: the same symmetric Lyapunov
    operator (while every row has the model it started with and they all share it, from
    the same affine parts as WarmRiccati, :func:`lyapunov_operator_parts`; once models
    differ, :func:`symmetric_lyapunov_basis` applied to each row's ``A - B K`` in one matrix
    product, as per-row affine parts would cost more to rebuild at every re-linearization
    than they save), the same right-hand side, one batched LAPACK solve per iteration for
    the rows still iterating, the same stopping rule and acceptance checks row by row,
    and for a row that does not converge the same fallback to :func:`lqr_gain`.
    """

    def __init__(self, solvers):
        """Stack the state of the :class:`WarmRiccati` ``solvers``, one per row."""
        settings = {(solver.step_tol, solver.max_iter) for solver in solvers}
        if len(settings) != 1:
            raise ValueError(f'every solver of a batch needs the same step_tol and max_iter, '
                             f'got {sorted(settings)}')
        (self.step_tol, self.max_iter), = settings
        self.a = np.stack([solver.a for solver in solvers])
        self.b = np.stack([solver.b for solver in solvers])
        self.gain = np.stack([solver.gain for solver in solvers])
        self.p = np.stack([solver.p for solver in solvers])
        self.iterations = np.array([solver.iterations for solver in solvers])
        self._verify = np.array([solver._verify for solver in solvers])
        n = self.a.shape[-1]
        self._q_embed = _q_embedding(n)
        self._upper, self._full = symmetric_unknowns(n)
        self._basis_t = np.ascontiguousarray(symmetric_lyapunov_basis(n).T)
        # Rows that all share one model (the paper model) are computed from one copy.
        self._shared = all(np.array_equal(self.a[0], a) and np.array_equal(self.b[0], b)
                           for a, b in zip(self.a, self.b))
        if self._shared:
            operator_a_t, operator_bk_t = lyapunov_operator_parts(self.a[0], self.b[0])
            self._shared_parts = operator_a_t, np.ascontiguousarray(operator_bk_t.T)

    def retarget(self, a, b, rows):
        """Give ``rows`` the new models ``a`` (M, n, n), ``b`` (M, n, m); see WarmRiccati."""
        self.a[rows], self.b[rows] = a, b
        self._verify[rows] = True
        self._shared = False

    def solve(self, q_diag, r, rows):
        """
        Move ``rows`` to the solutions for ``Q = diag(q_diag[i])``, ``R = r[i] I``.

        ``rows`` is an index array of M rows, ``q_diag`` (M, n) and ``r`` (M,), checked as
        :meth:`WarmRiccati.solve` requires. Returns ``{row: LqrDesignError}`` for the rows
        whose full design was refused; those keep their previous solution.
        """
        rows = np.asarray(rows)
        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            failed = self._newton_kleinman(q_diag, r, rows)
        errors = {}
        for row, q_row, r_row in zip(rows[failed], q_diag[failed], r[failed]):
            try:
                gain, p = lqr_gain(self.a[row], self.b[row],
                                   *weight_matrices(q_row, r_row, self.a.shape[-1]))
            except LqrDesignError as exc:
                errors[int(row)] = exc
                continue
            self.gain[row], self.p[row] = gain, p
            self._verify[row], self.iterations[row] = False, self.max_iter
        return errors

    def _newton_kleinman(self, q_diag, r, rows):
        """Iterate every row from its solution; store the converged; return the failed mask."""
        n = self.a.shape[-1]
        count = len(rows)
        failed = np.zeros(count, dtype=bool)
        # Positions (into rows) still iterating, with their current iterate.
        todo = np.arange(count)
        bt_over_r = self.b[rows].swapaxes(-1, -2) * (1.0 / r)[:, None, None]
        q_rhs = q_diag.dot(self._q_embed.T)
        gain, p_sym = self.gain[rows], self.p[rows].reshape(count, -1)[:, self._upper]
        r = r[:, None]
        # The upper triangle of K^T K, entry (i, j) = sum_k K[k, i] K[k, j], per row.
        left, right = np.divmod(self._upper, n)
        for iteration in range(1, self.max_iter + 1):
            every = len(todo) == count
            live = rows if every else rows[todo]
            operator = self._operator(live, gain)
            rhs = sum(gain[:, k, left] * gain[:, k, right] for k in range(gain.shape[1]))
            rhs = (q_rhs - rhs * r) if every else (q_rhs[todo] - rhs * r[todo])
            p_next, solved = _solve_each(operator, rhs)
            finite = solved & np.isfinite(p_next.sum(axis=1))
            step = np.abs(p_next - p_sym).max(axis=1)
            p_full = p_next[:, self._full].reshape(-1, n, n)
            p_sym, gain = p_next, np.matmul(bt_over_r if every else bt_over_r[todo], p_full)
            done = finite & (step <= self.step_tol * np.abs(p_next).max(axis=1))
            accepted = done & self._acceptable(gain, live)
            if accepted.all():
                # The common case: every row converged; no row to select.
                self.gain[live], self.p[live] = gain, p_full
                self.iterations[live], self._verify[live] = iteration, False
                todo = todo[:0]
                break
            keep = live[accepted]
            self.gain[keep], self.p[keep] = gain[accepted], p_full[accepted]
            self.iterations[keep], self._verify[keep] = iteration, False
            failed[todo[~finite | (done & ~accepted)]] = True
            going = finite & ~done
            todo, gain, p_sym = todo[going], gain[going], p_sym[going]
            if not len(todo):
                break
        failed[todo] = True
        return failed

    def _operator(self, rows, gain):
        """Return the symmetric Lyapunov operators of ``A - B K`` for ``rows``, (M, m, m)."""
        size = len(self._upper)
        if self._shared:
            # Built transposed, as WarmRiccati builds it: the transpose is the operator.
            operator_a_t, operator_bk = self._shared_parts
            return (operator_a_t - gain.reshape(len(gain), -1).dot(operator_bk)).reshape(
                len(gain), size, size).swapaxes(-1, -2)
        closed = (self.a[rows] - np.matmul(self.b[rows], gain)).reshape(len(gain), -1)
        return closed.dot(self._basis_t).reshape(len(gain), size, size)

    def _acceptable(self, gain, rows):
        """
        Return, per row, whether the gain is finite and (after a retarget) stabilizing.

        The stability check is WarmRiccati's (the eigenvalues of ``A - B K``), done only
        for the rows :func:`surely_hurwitz` cannot vouch for.
        """
        ok = np.isfinite(gain.reshape(len(rows), -1).sum(axis=1))
        verify = ok & self._verify[rows]
        if verify.any():
            closed = self.a[rows[verify]] - np.matmul(self.b[rows[verify]], gain[verify])
            stable = surely_hurwitz(closed)
            unsure = ~stable
            if unsure.any():
                stable[unsure] = np.linalg.eigvals(closed[unsure]).real.max(axis=1) < 0.0
            ok[verify] = stable
        return ok


# Relative margin of surely_hurwitz: far above the rounding of the eigenvalue computation
# it stands in for, so that where it vouches, the eigenvalues agree.
HURWITZ_MARGIN = 1e-9


def surely_hurwitz(matrices):
    """
    Return, per 4x4 matrix of the stack ``matrices``, whether it is surely Hurwitz.

    True where the Routh-Hurwitz conditions of the characteristic polynomial
    ``s^4 + a1 s^3 + a2 s^2 + a3 s + a4`` (coefficients by Faddeev-LeVerrier) hold with a
    relative margin of :data:`HURWITZ_MARGIN`: ``a1 > 0``, ``D2 = a1 a2 - a3 > 0``,
    ``D3 = a3 D2 - a1^2 a4 > 0``, ``a4 > 0``. Then every eigenvalue lies in the open left
    half plane by more than rounding moves it. False means not sure (near the boundary or
    unstable): ask ``np.linalg.eigvals``. Other sizes than 4 are never vouched for.
    """
    if matrices.shape[-2:] != (4, 4):
        return np.zeros(matrices.shape[:-2], dtype=bool)
    eye = np.eye(4)
    trace = functools.partial(np.trace, axis1=-2, axis2=-1)
    a1 = -trace(matrices)
    power = matrices + a1[:, None, None] * eye
    a2 = -trace(np.matmul(matrices, power)) / 2.0
    power = np.matmul(matrices, power) + a2[:, None, None] * eye
    a3 = -trace(np.matmul(matrices, power)) / 3.0
    power = np.matmul(matrices, power) + a3[:, None, None] * eye
    a4 = -trace(np.matmul(matrices, power)) / 4.0
    scale = np.abs(matrices).max(axis=(-2, -1))
    d2 = a1 * a2 - a3
    d3 = a3 * d2 - a1 * a1 * a4
    margin = HURWITZ_MARGIN
    with np.errstate(invalid='ignore', over='ignore'):
        return ((a1 > margin * 4.0 * scale) & (a4 > margin * 24.0 * scale ** 4)
                & (d2 > margin * (np.abs(a1 * a2) + np.abs(a3)))
                & (d3 > margin * (np.abs(a3 * d2) + a1 * a1 * np.abs(a4))))


def _solve_each(operator, rhs):
    """
    Solve ``operator[i] x = rhs[i]`` for every i; return ``(x, solved)``.

    One batched LAPACK call; if a matrix of the batch is singular, that call refuses the
    whole batch, and each is then solved alone so the others still get their answer.
    """
    try:
        return np.linalg.solve(operator, rhs[..., None])[..., 0], np.ones(len(rhs), dtype=bool)
    except np.linalg.LinAlgError:
        answers = np.full(rhs.shape, np.nan)
        solved = np.zeros(len(rhs), dtype=bool)
        for i, (matrix, vector) in enumerate(zip(operator, rhs)):
            _, _, x, info = dgesv(matrix, vector)
            if info == 0:
                answers[i], solved[i] = x, True
        return answers, solved
