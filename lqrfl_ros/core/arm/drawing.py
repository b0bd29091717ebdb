"""
The arm as drawn: shoulder, elbow and hand positions from the joint angles.

The planar forward kinematics of ``kinematics`` (angles from the y axis, positive towards
+x), with the elbow too and for many configurations at once, so the live visualizer and the
animation of a run draw the same arm.
"""

import numpy as np


def link_points(params, q):
    """
    Return the shoulder, elbow and hand positions (m) for joint angles ``q`` (rad).

    :param q: shape (2,) for one configuration or (n, 2) for n of them.
    :returns: shape (3, 2) (rows: shoulder at the origin, elbow, hand; columns: x, y) or
        (n, 3, 2).
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (2,) or q.ndim > 2:
        raise ValueError(f'q must have shape (2,) or (n, 2), got {q.shape}')
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    elbow = params.l1 * np.stack([np.sin(q1), np.cos(q1)], axis=-1)
    hand = elbow + params.l2 * np.stack([np.sin(q12), np.cos(q12)], axis=-1)
    return np.stack([np.zeros_like(elbow), elbow, hand], axis=-2)


def reach(params):
    """Return the outer radius of the workspace, ``l1 + l2`` (m): what a view must show."""
    return params.l1 + params.l2
