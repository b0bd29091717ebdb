"""
Linear state-space models ``dx = A x + B u`` of the arm for LQR design.

Two readings of the paper (doc/paper_reading.md):

* ``paper``: Eq. 22-23 exactly, the numeric model the paper designs with. It is not the
  linearization of Eq. 9 (its ``A32``, ``A42`` look like pendulum terms, its ``B`` is
  diagonal), but it is what the paper's gains come from.
* ``exact``: the Jacobian linearization of Eq. 9 about an operating point ``(q, dq, ddq)``;
  at rest it is ``A = [[0, I], [0, 0]]`` and ``B = [[0], [M(q)^-1]]``.
"""

from lqrfl_ros.core.arm.dynamics import mass_matrix, mass_matrix_dq2
from lqrfl_ros.core.validation import as_array
import numpy as np

MODELS = ('paper', 'exact')

# Eq. 22-24 of the paper.
PAPER_A = np.array([[0.0, 0.0, 1.0, 0.0],
                    [0.0, 0.0, 0.0, 1.0],
                    [0.0, 0.56, 0.0, 0.0],
                    [0.0, -0.69, 0.0, 0.0]])
PAPER_B = np.array([[0.0, 0.0],
                    [0.0, 0.0],
                    [9.42, 0.0],
                    [0.0, 34.94]])
PAPER_C = np.array([[1.0, 0.0, 0.0, 0.0],
                    [0.0, 1.0, 0.0, 0.0]])


class UnknownModelError(ValueError):
    """A model name other than those in :data:`MODELS`."""


def paper_model():
    """Return copies of the paper's ``(A, B)`` (Eq. 22-23)."""
    return PAPER_A.copy(), PAPER_B.copy()


def exact_model(params, q, dq=(0.0, 0.0), ddq=(0.0, 0.0)):
    """
    Return ``(A, B)``, the Jacobian of Eq. 9 about the operating point ``(q, dq, ddq)``.

    The operating torque is the one that produces ``ddq`` there,
    ``tau0 = M(q) ddq + V(q, dq) dq``, so with ``f = M^-1 (tau - V dq)``:

    * ``df/dq2 = -M^-1 (dM/dq2 ddq + d(V dq)/dq2)``, and ``df/dq1 = 0``;
    * ``df/ddq = -M^-1 d(V dq)/ddq``;
    * ``df/dtau = M^-1``.
    """
    q = as_array(q, (2,), 'q')
    dq = as_array(dq, (2,), 'dq')
    ddq = as_array(ddq, (2,), 'ddq')
    m_inv = np.linalg.inv(mass_matrix(params, q))
    # V dq = h s(dq) with h = m2 l1 r2 sin(q2), s = [-2 dq1 dq2 - dq2^2, dq1^2].
    k = params.m2 * params.l1 * params.r2
    h, dh = k * np.sin(q[1]), k * np.cos(q[1])
    s = np.array([-2.0 * dq[0] * dq[1] - dq[1] ** 2, dq[0] ** 2])
    ds_ddq = np.array([[-2.0 * dq[1], -2.0 * (dq[0] + dq[1])],
                       [2.0 * dq[0], 0.0]])
    a = np.zeros((4, 4))
    a[0:2, 2:4] = np.eye(2)
    a[2:4, 1] = -m_inv @ (mass_matrix_dq2(params, q) @ ddq + dh * s)
    a[2:4, 2:4] = -m_inv @ (h * ds_ddq)
    b = np.zeros((4, 2))
    b[2:4, :] = m_inv
    return a, b


def check_model_name(name):
    """Return ``name`` if it is a known model, else raise :class:`UnknownModelError`."""
    if name not in MODELS:
        raise UnknownModelError(f'model must be one of {MODELS}, got {name!r}')
    return name
