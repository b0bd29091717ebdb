"""
Linear state-space models ``dx = A x + B u`` of the arm for LQR design.

Two readings of the paper (doc/paper_reading.md):

* ``paper``: Eq. 22-23 exactly, the numeric model the paper designs with. It is not the
  linearization of Eq. 9 (its ``A32``, ``A42`` look like pendulum terms, its ``B`` is
  diagonal), but it is what the paper's gains come from.
* ``exact``: the Jacobian linearization of the arm's model (Eq. 9, with the armature,
  gravity and viscous friction of an arm as it is built, ``dynamics.py``) about an
  operating point ``(q, dq, ddq)``; for the paper's arm at rest it is
  ``A = [[0, I], [0, 0]]`` and ``B = [[0], [M(q)^-1]]``. Coulomb friction is left out: its
  smooth law's slope at rest is a damping the design would count on, but it is a dead
  band the controller has to overcome, not help from the arm.
"""

import math

from lqrfl_ros.core.arm.dynamics import inertia_constants, passive_constants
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


def _gravity_slopes(constants, q1, q2, sin=math.sin):
    """
    Return ``(u1, u2)``: ``dg/dq = [[u1, u2], [u2, u2]]`` for the gravity of ``constants``.

    ``constants`` laid out as ``dynamics.passive_constants`` (its first two entries, the
    gravity torques' amplitudes ``g1``, ``g2``).
    """
    u2 = -constants[1] * sin(q1 + q2)
    return -constants[0] * sin(q1) + u2, u2


def gravity_jacobian(constants, q):
    """Return ``dg/dq`` (2x2) at ``q`` for gravity ``constants`` (``dynamics`` layout)."""
    q = as_array(q, (2,), 'q').tolist()
    u1, u2 = _gravity_slopes(constants, q[0], q[1])
    return np.array([[u1, u2], [u2, u2]])


def _exact_terms(constants, q2, dq1, dq2, ddq1, ddq2, cos=math.cos, sin=math.sin, q1=0.0,
                 passive=None):
    """
    Return the entries of the exact model that depend on the operating point.

    ``(a20, a30, a21, a31, a22, a23, a32, a33, i11, i12, i22)``: the position columns and
    the velocity block of ``A`` (0-based indices), and ``M^-1`` (symmetric), for floats with
    ``math.cos`` or arrays (one value per arm) with ``np.cos``, as
    ``dynamics._accelerations``. ``passive`` (``dynamics.passive_constants``) adds gravity
    at ``q1`` and the viscous friction; None is the arm without them.
    """
    alpha, beta, delta, epsilon = constants
    h, dh = beta * sin(q2), beta * cos(q2)
    m11, m12 = alpha + 2.0 * dh, delta + dh
    det = m11 * epsilon - m12 * m12
    i11, i12, i22 = epsilon / det, -m12 / det, m11 / det
    # dM/dq2 ddq + dh s(dq), with dM/dq2 = -h [[2, 1], [1, 0]].
    v1 = dh * (-2.0 * dq1 * dq2 - dq2 * dq2) - h * (2.0 * ddq1 + ddq2)
    v2 = dh * (dq1 * dq1) - h * ddq1
    # ds/ddq = [[w11, w12], [w21, w22]], the viscous friction B_v on its diagonal.
    w11, w12, w21, w22 = -2.0 * h * dq2, -2.0 * h * (dq1 + dq2), 2.0 * h * dq1, 0.0
    # dg/dq1 = [u1, u2] and dg/dq2 = [u2, u2].
    u1 = u2 = 0.0
    g1, b1, b2 = (passive[0], passive[2], passive[3]) if passive is not None else (None,) * 3
    if g1 is not None:
        u1, u2 = _gravity_slopes(passive, q1, q2, sin)
        v1, v2 = v1 + u2, v2 + u2
    if b1 is not None:
        w11, w22 = w11 + b1, b2
    return (-(i11 * u1 + i12 * u2), -(i12 * u1 + i22 * u2),
            -(i11 * v1 + i12 * v2), -(i12 * v1 + i22 * v2),
            -(i11 * w11 + i12 * w21), -(i11 * w12 + i12 * w22),
            -(i12 * w11 + i22 * w21), -(i12 * w12 + i22 * w22),
            i11, i12, i22)


def _assemble(terms, lead=()):
    """Return ``(A, B)``, shapes ``lead + (4, 4)`` and ``lead + (4, 2)``, from the terms."""
    a20, a30, a21, a31, a22, a23, a32, a33, i11, i12, i22 = terms
    a = np.zeros(lead + (4, 4))
    a[..., 0, 2] = a[..., 1, 3] = 1.0
    a[..., 2, 0], a[..., 3, 0] = a20, a30
    a[..., 2, 1], a[..., 3, 1] = a21, a31
    a[..., 2, 2], a[..., 2, 3], a[..., 3, 2], a[..., 3, 3] = a22, a23, a32, a33
    b = np.zeros(lead + (4, 2))
    b[..., 2, 0], b[..., 2, 1], b[..., 3, 0], b[..., 3, 1] = i11, i12, i12, i22
    return a, b


def exact_model(params, q, dq=(0.0, 0.0), ddq=(0.0, 0.0)):
    """
    Return ``(A, B)``, the Jacobian of the arm's model about the operating point.

    The operating torque is the one that produces ``ddq`` at ``(q, dq)``,
    ``tau0 = M(q) ddq + V(q, dq) dq + g(q) + B_v dq``, so with
    ``f = M^-1 (tau - V dq - g - B_v dq)`` (``B_v = diag(b1, b2)``, the viscous friction):

    * ``df/dq = -M^-1 (dM/dq ddq + d(V dq)/dq + dg/dq)``; only gravity depends on ``q1``;
    * ``df/ddq = -M^-1 (d(V dq)/ddq + B_v)``;
    * ``df/dtau = M^-1``.
    """
    q = as_array(q, (2,), 'q').tolist()
    dq = as_array(dq, (2,), 'dq').tolist()
    ddq = as_array(ddq, (2,), 'ddq').tolist()
    return _assemble(_exact_terms(inertia_constants(params), q[1], dq[0], dq[1], ddq[0],
                                  ddq[1], q1=q[0], passive=passive_constants(params)))


def batch_exact_model(constants, q2, dq1, dq2, ddq1, ddq2, q1=0.0, passive=None):
    """
    Return ``(A, B)`` of :func:`exact_model` for N arms, shapes (N, 4, 4) and (N, 4, 2).

    ``constants`` from ``dynamics.batch_inertia_constants`` and ``passive`` from
    ``dynamics.batch_passive_constants`` (None: no gravity or friction); the operating
    point as arrays of N values (or values that broadcast to N).
    """
    terms = np.broadcast_arrays(*_exact_terms(constants, q2, dq1, dq2, ddq1, ddq2, np.cos,
                                              np.sin, q1, passive))
    return _assemble(terms, terms[0].shape)


def check_model_name(name):
    """Return ``name`` if it is a known model, else raise :class:`UnknownModelError`."""
    if name not in MODELS:
        raise UnknownModelError(f'model must be one of {MODELS}, got {name!r}')
    return name
