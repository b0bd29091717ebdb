"""
The Newton-Kleinman iteration of :class:`~lqrfl_ros.core.control.riccati.WarmRiccati`, compiled.

For N rows at once, each with its model ``(A, B)``, its current solution ``(K, P)`` and its
weights ``Q = diag(q)``, ``R = r I``: from the stabilizing gain ``K_i``, solve the Lyapunov
equation ``(A - B K_i)^T P + P (A - B K_i) + Q + r K_i^T K_i = 0`` for the
``n (n + 1) / 2`` unknowns of the symmetric ``P`` and set ``K_{i+1} = B^T P / r``, until a
step is below ``step_tol`` relative to ``P``. One loop is the case N = 1: the same code
serves the one-loop simulation, the controller node and the batched loop, compiled by
numba, so a redesign costs microseconds for one loop as for N.

Numba caches the compiled code (:mod:`lqrfl_ros.core.compiled`): the first import on a
machine compiles for several seconds, later ones load it.
"""

import numba
import numpy as np

# What a row's ``iterations`` holds when it did not converge (its caller falls back).
FAILED = 0


@numba.njit(cache=True)
def symmetric_unknowns(n):
    """
    Return ``(upper, position)``: the unknowns of a symmetric n x n matrix.

    ``upper[u]`` is the flat index ``i n + j`` (``i <= j``) of unknown ``u``, in row-major
    order of the upper triangle; ``position[i, j]`` is the unknown that holds entry
    ``(i, j)``, the same for ``(j, i)``.
    """
    size = n * (n + 1) // 2
    upper = np.empty(size, dtype=np.int64)
    position = np.empty((n, n), dtype=np.int64)
    u = 0
    for i in range(n):
        for j in range(i, n):
            upper[u] = i * n + j
            position[i, j] = position[j, i] = u
            u += 1
    return upper, position


@numba.njit(cache=True)
def lyapunov_operator(closed, upper, position, out):
    """
    Write into ``out`` the operator ``P -> A^T P + P A`` on symmetric ``P``, ``A = closed``.

    Row ``u`` is the upper-triangle entry ``(i, j)`` of ``A^T P + P A``,
    ``sum_k A[k, i] P[k, j] + P[i, k] A[k, j]``; column ``v`` is unknown ``v`` of ``P``
    (see :func:`symmetric_unknowns`), so ``out`` is ``m x m``, ``m = n (n + 1) / 2``.
    """
    n = closed.shape[0]
    out[:, :] = 0.0
    for u in range(upper.shape[0]):
        i, j = upper[u] // n, upper[u] % n
        for k in range(n):
            out[u, position[k, j]] += closed[k, i]
            out[u, position[i, k]] += closed[k, j]


@numba.njit(cache=True)
def solve_in_place(matrix, x):
    """
    Solve ``matrix y = x`` by Gaussian elimination with partial pivoting; ``y`` into ``x``.

    Both arguments are overwritten. Returns False, leaving them undefined, if a pivot is
    zero or not finite (a singular or overflowing system).
    """
    size = x.shape[0]
    for col in range(size):
        pivot, largest = col, abs(matrix[col, col])
        for row in range(col + 1, size):
            if abs(matrix[row, col]) > largest:
                pivot, largest = row, abs(matrix[row, col])
        if not (largest > 0.0 and largest < np.inf):
            return False
        if pivot != col:
            for k in range(col, size):
                matrix[col, k], matrix[pivot, k] = matrix[pivot, k], matrix[col, k]
            x[col], x[pivot] = x[pivot], x[col]
        for row in range(col + 1, size):
            factor = matrix[row, col] / matrix[col, col]
            if factor != 0.0:
                for k in range(col + 1, size):
                    matrix[row, k] -= factor * matrix[col, k]
                x[row] -= factor * x[col]
    for row in range(size - 1, -1, -1):
        total = x[row]
        for k in range(row + 1, size):
            total -= matrix[row, k] * x[k]
        x[row] = total / matrix[row, row]
    return True


@numba.njit(cache=True)
def _closed_loop(a, b, gain, out):
    """Write ``A - B K`` into ``out``."""
    n, m = b.shape
    for i in range(n):
        for j in range(n):
            total = a[i, j]
            for k in range(m):
                total -= b[i, k] * gain[k, j]
            out[i, j] = total


# Relative margin of surely_hurwitz: far above the rounding of the eigenvalue computation
# it stands in for, so that where it vouches, the eigenvalues agree.
HURWITZ_MARGIN = 1e-9


@numba.njit(cache=True)
def surely_hurwitz(matrix):
    """
    Return whether the 4x4 ``matrix`` is surely Hurwitz, without its eigenvalues.

    True where the Routh-Hurwitz conditions of the characteristic polynomial
    ``s^4 + a1 s^3 + a2 s^2 + a3 s + a4`` (coefficients by Faddeev-LeVerrier) hold with a
    relative margin of :data:`HURWITZ_MARGIN`: ``a1 > 0``, ``D2 = a1 a2 - a3 > 0``,
    ``D3 = a3 D2 - a1^2 a4 > 0``, ``a4 > 0``. Then every eigenvalue lies in the open left
    half plane by more than rounding moves it. False means not sure (near the boundary,
    unstable, or another size than 4): :func:`is_hurwitz` asks the eigenvalues.
    """
    if matrix.shape[0] != 4:
        return False
    coefficients = np.zeros(5)
    power = np.eye(4)
    for k in range(1, 5):
        power = matrix @ power
        coefficients[k] = -np.trace(power) / k
        for i in range(4):
            power[i, i] += coefficients[k]
    a1, a2, a3, a4 = coefficients[1], coefficients[2], coefficients[3], coefficients[4]
    scale = np.abs(matrix).max()
    d2 = a1 * a2 - a3
    d3 = a3 * d2 - a1 * a1 * a4
    margin = HURWITZ_MARGIN
    return bool(a1 > margin * 4.0 * scale and a4 > margin * 24.0 * scale ** 4
                and d2 > margin * (abs(a1 * a2) + abs(a3))
                and d3 > margin * (abs(a3 * d2) + a1 * a1 * abs(a4)))


@numba.njit(cache=True)
def is_hurwitz(matrix):
    """Return whether every eigenvalue of ``matrix`` has a negative real part."""
    if surely_hurwitz(matrix):
        return True
    eigenvalues = np.linalg.eigvals(matrix.astype(np.complex128))
    return eigenvalues.real.max() < 0.0


# Compiled when this module is imported (or loaded from numba's cache beside it), so that no
# node compiles in the middle of its loop: any float64 arrays, any memory layout.
_SIGNATURE = '(f8[:, :, :], f8[:, :, :], f8[:, :, :], f8[:, :, :], f8[:, :], f8[:], b1[:], f8, i8)'


@numba.njit(_SIGNATURE, cache=True)
def newton_kleinman(a, b, gain, p, q_diag, r, verify, step_tol, max_iter):
    """
    Return ``(gain, p, iterations)`` after the iteration on every row; the inputs stay.

    ``a`` (N, n, n), ``b`` (N, n, m), ``gain`` (N, m, n), ``p`` (N, n, n), ``q_diag``
    (N, n), ``r`` (N,), ``verify`` (N,) bool: the rows whose model changed since their
    gain was computed, whose converged gain must also make ``A - B K`` Hurwitz.
    ``iterations[i]`` is the iteration row ``i`` converged at, or :data:`FAILED` (then its
    ``gain`` and ``p`` are the inputs'): it did not converge in ``max_iter``, a solve was
    singular or overflowed, or the gain failed those checks.
    """
    count, n, m = b.shape
    upper, position = symmetric_unknowns(n)
    size = upper.shape[0]
    gain_out, p_out = gain.copy(), p.copy()
    iterations = np.zeros(count, dtype=np.int64)
    closed = np.empty((n, n))
    operator = np.empty((size, size))
    p_sym = np.empty(size)
    p_next = np.empty(size)
    p_full = np.empty((n, n))
    k_next = np.empty((m, n))
    for row in range(count):
        k_now = gain[row].copy()
        for u in range(size):
            p_sym[u] = p[row, upper[u] // n, upper[u] % n]
        for iteration in range(1, max_iter + 1):
            _closed_loop(a[row], b[row], k_now, closed)
            lyapunov_operator(closed, upper, position, operator)
            # The right-hand side: the upper triangle of -(diag(q) + r K^T K).
            for u in range(size):
                i, j = upper[u] // n, upper[u] % n
                total = 0.0
                for k in range(m):
                    total += k_now[k, i] * k_now[k, j]
                p_next[u] = -r[row] * total - (q_diag[row, i] if i == j else 0.0)
            if not solve_in_place(operator, p_next):
                break
            step, scale, finite = 0.0, 0.0, True
            for u in range(size):
                if not np.isfinite(p_next[u]):
                    finite = False
                step = max(step, abs(p_next[u] - p_sym[u]))
                scale = max(scale, abs(p_next[u]))
                p_sym[u] = p_next[u]
            if not finite:
                break
            for i in range(n):
                for j in range(n):
                    p_full[i, j] = p_sym[position[i, j]]
            finite = True
            for k in range(m):
                for j in range(n):
                    total = 0.0
                    for i in range(n):
                        total += b[row, i, k] * p_full[i, j]
                    k_next[k, j] = total / r[row]
                    if not np.isfinite(k_next[k, j]):
                        finite = False
            k_now[:, :] = k_next
            if step <= step_tol * scale:
                if finite and verify[row]:
                    _closed_loop(a[row], b[row], k_now, closed)
                    finite = is_hurwitz(closed)
                if finite:
                    gain_out[row] = k_now
                    p_out[row] = p_full
                    iterations[row] = iteration
                break
    return gain_out, p_out, iterations
