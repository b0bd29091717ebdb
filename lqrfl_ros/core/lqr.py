"""
Continuous-time LQR design: ``K = R^-1 B^T P`` with ``P`` from the Riccati equation.

The gain comes from python-control's ``lqr``; this module adds the checks that turn a bad
design into a clear error instead of a silent NaN gain.
"""

import control
from lqrfl_ros.core.validation import as_array, as_scalar
import numpy as np

# Relative tolerances for the symmetry / definiteness and stabilizability checks.
_SYMMETRY_RTOL = 1e-9
_RANK_RTOL = 1e-9


class LqrDesignError(ValueError):
    """The LQR problem is ill-posed: bad weights, or (A, B) not stabilizable."""


def weight_matrices(q_diag, r):
    """Return ``(Q, R) = (diag(q_diag), r I2)``, the paper's weight structure (NOTES.md)."""
    q_diag = as_array(q_diag, (4,), 'q_diag')
    r = as_scalar(r, 'r')
    return np.diag(q_diag), r * np.eye(2)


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


def riccati_residual(a, b, q, r, p):
    """Return ``A^T P + P A - P B R^-1 B^T P + Q``, zero for the Riccati solution."""
    return a.T @ p + p @ a - p @ b @ np.linalg.solve(r, b.T @ p) + q


def closed_loop_poles(a, b, k):
    """Return the eigenvalues of ``A - B K``."""
    return np.linalg.eigvals(np.asarray(a) - np.asarray(b) @ np.asarray(k))
