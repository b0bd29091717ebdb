"""
Pareto fronts of two minimized objectives: the non-dominated set, hypervolume, verdicts.

A point ``a`` dominates ``b`` when it is no worse in every objective and better in one
(``a <= b`` everywhere, ``a < b`` somewhere; every objective is minimized). The front of a
set is its non-dominated points. The hypervolume of a set against a reference point ``r``
is the area of the union of the boxes ``[a_1, r_1] x [a_2, r_2]`` of its points: the part
of objective space the set dominates, up to ``r``.

:func:`verdict` places a point against a front: the front dominates it, it lies on the
front (it dominates no front point and none dominates it), or it dominates part of the
front; with the area the front covers that the point does not, and the area the point
covers that the front does not.
"""

import numpy as np

DOMINATED = 'dominated'
ON_FRONT = 'on_front'
DOMINATES_PART = 'dominates_part'
#: The reference point's margin beyond the worst value, as a share of each spread.
REFERENCE_MARGIN = 0.1


class ParetoError(ValueError):
    """Points a front cannot be made of; the message says what to fix."""


def _points(points, what='points'):
    array = np.asarray(points, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2:
        raise ParetoError(f'{what} must be an array of shape (n, 2) (two objectives per '
                          f'point), got shape {array.shape}')
    if not np.isfinite(array).all():
        raise ParetoError(f'{what} must be finite: leave failed designs out first')
    return array


def _point(point, what='point'):
    return _points(np.reshape(np.asarray(point, dtype=float), (1, -1)), what)[0]


def dominates(a, b):
    """Return whether point ``a`` dominates point ``b`` (both minimized, two objectives)."""
    a, b = _point(a, 'a'), _point(b, 'b')
    return bool(np.all(a <= b) and np.any(a < b))


def nondominated(points):
    """Return the indices of the points no other point dominates, in their given order."""
    array = _points(points)
    keep = []
    for k, point in enumerate(array):
        beaten = np.all(array <= point, axis=1) & np.any(array < point, axis=1)
        if not beaten.any():
            keep.append(k)
    return np.array(keep, dtype=int)


def hypervolume(points, reference):
    """
    Return the exact area the ``points`` dominate up to the ``reference`` point.

    Points not below the reference in both objectives add nothing. A sweep in the first
    objective: each point that lowers the best second objective so far adds the strip
    between the two levels, from its first objective to the reference.
    """
    array = _points(points) if len(points) else np.empty((0, 2))
    ref = _point(reference, 'reference')
    inside = array[np.all(array < ref, axis=1)]
    area, level = 0.0, ref[1]
    for x, y in inside[np.lexsort((inside[:, 1], inside[:, 0]))]:
        if y < level:
            area += (ref[0] - x) * (level - y)
            level = y
    return float(area)


def reference_point(*sets, margin=REFERENCE_MARGIN):
    """
    Return the reference point of some point sets: worst value plus ``margin`` x spread.

    Per objective, the largest value over every set plus ``margin`` times its range over
    them (times its magnitude when the range is zero, 1 when that is zero too), so every
    point lies strictly inside and adds area.
    """
    array = np.vstack([_points(points) for points in sets if len(points)])
    low, high = array.min(axis=0), array.max(axis=0)
    spread = np.where(high > low, high - low, np.where(high != 0.0, np.abs(high), 1.0))
    return high + margin * spread


def beyond(front, point):
    """
    Return the objectives (0, 1) in which ``point`` is better than every ``front`` point.

    A point beyond an end of the front lies where the front has no design at all: its
    verdict compares it with no design as good in that objective.
    """
    front, point = _points(front, 'front'), _point(point)
    return [k for k in range(2) if len(front) and point[k] < front[:, k].min()]


def verdict(front, point, reference):
    """
    Return ``(verdict, hv_front_only, hv_point_only)`` of ``point`` against ``front``.

    :param front: the front's points (a non-dominated set, shape (n, 2)).
    :param reference: the reference point of both hypervolumes.
    :returns: :data:`DOMINATED` when a front point dominates ``point``,
        :data:`DOMINATES_PART` when ``point`` dominates a front point, else
        :data:`ON_FRONT`; the area the front dominates and the point does not, and the
        area the point dominates and the front does not.
    """
    front, point = _points(front, 'front'), _point(point)
    if len(nondominated(front)) != len(front):
        raise ParetoError('front: some of its points dominate others; pass the '
                          'non-dominated set (nondominated)')
    if any(dominates(item, point) for item in front):
        label = DOMINATED
    elif any(dominates(point, item) for item in front):
        label = DOMINATES_PART
    else:
        label = ON_FRONT
    both = hypervolume(np.vstack([front, point]), reference)
    # Both differences are of sums of the same boxes; clip the rounding below zero.
    front_only = max(0.0, both - hypervolume(point[None, :], reference))
    point_only = max(0.0, both - hypervolume(front, reference))
    return label, front_only, point_only
