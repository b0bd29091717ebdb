"""
Planar kinematics of the 2-DOF arm (paper Eq. 3-4), angles measured from the y axis.

``x = l1 sin q1 + l2 sin(q1 + q2)``, ``y = l1 cos q1 + l2 cos(q1 + q2)``, so a positive
angle turns from +y towards +x (clockwise with x drawn to the right and y up).

The Jacobian determinant is ``det J = -l1 l2 sin q2``: the arm is singular when fully
stretched (``q2 = 0``) or folded (``q2 = pi``), which are the two circles bounding the
reachable annulus ``|l1 - l2| <= r <= l1 + l2``.

Elbow branches are named by the sign of ``q2``: ``'up'`` has ``q2 >= 0`` (the paper's
Table 4 target, ``q2 = 45 deg``, is elbow up) and ``'down'`` has ``q2 <= 0``.

The reference node evaluates these at its publish rate, so the scalar trigonometry is done
on Python floats with ``math`` (numpy's per-call cost dominates at this size).
"""

import math

from lqrfl_ros.core.validation import as_array
import numpy as np

ELBOWS = ('up', 'down')

# Distances within this of the annulus (m) count as reachable, so that FK of a stretched or
# folded arm, off by rounding, still inverts.
WORKSPACE_TOL = 1e-12

# The Jacobian counts as singular when |det J| / (l1 l2) = |sin q2| is below this; there a
# unit Cartesian rate already asks for over 1000 times the joint rate of a well-bent arm.
SINGULARITY_TOL = 1e-3


class WorkspaceError(ValueError):
    """A Cartesian target lies outside the reachable annulus."""


class SingularityError(ValueError):
    """A configuration is too close to a kinematic singularity to map rates."""


def forward_kinematics(params, q):
    """Return the end-effector position ``[x, y]`` (m) for joint angles ``q`` (rad)."""
    q1, q2 = as_array(q, (2,), 'q').tolist()
    q12 = q1 + q2
    return np.array([params.l1 * math.sin(q1) + params.l2 * math.sin(q12),
                     params.l1 * math.cos(q1) + params.l2 * math.cos(q12)])


def jacobian(params, q):
    """Return the 2x2 Jacobian ``J(q) = dp/dq`` of :func:`forward_kinematics`."""
    q1, q2 = as_array(q, (2,), 'q').tolist()
    q12 = q1 + q2
    c1, s1 = params.l1 * math.cos(q1), params.l1 * math.sin(q1)
    c12, s12 = params.l2 * math.cos(q12), params.l2 * math.sin(q12)
    return np.array([[c1 + c12, c12], [-s1 - s12, -s12]])


def jacobian_dot(params, q, dq):
    """Return ``dJ/dt`` along the joint motion ``dq`` (rad/s)."""
    q1, q2 = as_array(q, (2,), 'q').tolist()
    dq1, dq2 = as_array(dq, (2,), 'dq').tolist()
    q12, dq12 = q1 + q2, dq1 + dq2
    c1, s1 = params.l1 * math.cos(q1) * dq1, params.l1 * math.sin(q1) * dq1
    c12, s12 = params.l2 * math.cos(q12) * dq12, params.l2 * math.sin(q12) * dq12
    return np.array([[-s1 - s12, -s12], [-c1 - c12, -c12]])


def _annulus(params):
    """Return the inner and outer radii (m) of the reachable annulus."""
    return abs(params.l1 - params.l2), params.l1 + params.l2


def in_workspace(params, p):
    """Return whether ``p`` lies in the annulus ``|l1 - l2| <= r <= l1 + l2`` (within tol)."""
    r = math.hypot(*as_array(p, (2,), 'p').tolist())
    inner, outer = _annulus(params)
    return bool(inner - WORKSPACE_TOL <= r <= outer + WORKSPACE_TOL)


def check_elbow(elbow):
    """Return ``elbow`` if it is ``'up'`` or ``'down'``, else raise ValueError."""
    if elbow not in ELBOWS:
        raise ValueError(f"elbow must be 'up' (q2 >= 0) or 'down' (q2 <= 0), got {elbow!r}")
    return elbow


def inverse_kinematics(params, p, elbow='up'):
    """
    Return the joint angles ``q`` (rad) that put the end effector at ``p`` (m).

    ``q2`` is in ``[0, pi]`` for ``elbow='up'`` and in ``[-pi, 0]`` for ``'down'``; ``q1``
    is in ``[-pi, pi)``.

    :raises WorkspaceError: if ``p`` is outside the reachable annulus.
    """
    check_elbow(elbow)
    p = as_array(p, (2,), 'p')
    if not in_workspace(params, p):
        inner, outer = _annulus(params)
        raise WorkspaceError(f'target p={p.tolist()} m is at distance {np.hypot(*p):.6g} m '
                             f'from the shoulder, outside the reachable annulus '
                             f'[{inner:.6g}, {outer:.6g}] m; move it into the annulus')
    x, y = p.tolist()
    cos_q2 = (x * x + y * y - params.l1 ** 2 - params.l2 ** 2) / (2.0 * params.l1 * params.l2)
    q2 = math.acos(min(max(cos_q2, -1.0), 1.0))
    if elbow == 'down':
        q2 = -q2
    q1 = math.atan2(x, y) - math.atan2(params.l2 * math.sin(q2),
                                       params.l1 + params.l2 * math.cos(q2))
    return np.array([(q1 + math.pi) % (2.0 * math.pi) - math.pi, q2])


def _regular_jacobian(params, q):
    """Return ``J(q)``, or raise SingularityError if ``|sin q2|`` is below the tolerance."""
    q = as_array(q, (2,), 'q')
    sin_q2 = abs(math.sin(q[1]))
    if sin_q2 < SINGULARITY_TOL:
        raise SingularityError(f'q={q.tolist()} rad is singular (|sin q2| = '
                               f'{sin_q2:.3g} < {SINGULARITY_TOL}): the arm is '
                               f'stretched or folded; keep q2 away from 0 and pi')
    return jacobian(params, q)


def _solve_jacobian(params, q, v):
    """Return ``J(q)^-1 v`` by the 2x2 inverse, or raise SingularityError near a singularity."""
    (a, b), (c, d) = _regular_jacobian(params, q).tolist()
    v1, v2 = v.tolist()
    # det J = -l1 l2 sin(q2), nonzero once _regular_jacobian has accepted q.
    det = a * d - b * c
    return np.array([(d * v1 - b * v2) / det, (a * v2 - c * v1) / det])


def joint_velocity(params, q, dp):
    """
    Return the joint rates ``dq = J^-1 dp`` that move the end effector at ``dp`` (m/s).

    :raises SingularityError: if ``q`` is within :data:`SINGULARITY_TOL` of a singularity.
    """
    return _solve_jacobian(params, q, as_array(dp, (2,), 'dp'))


def joint_acceleration(params, q, dq, ddp):
    """
    Return ``ddq = J^-1 (ddp - dJ/dt dq)``, the joint accelerations giving ``ddp`` (m/s^2).

    :raises SingularityError: if ``q`` is within :data:`SINGULARITY_TOL` of a singularity.
    """
    ddp = as_array(ddp, (2,), 'ddp')
    dq = as_array(dq, (2,), 'dq')
    return _solve_jacobian(params, q, ddp - jacobian_dot(params, q, dq) @ dq)
