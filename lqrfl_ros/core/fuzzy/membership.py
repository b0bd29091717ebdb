"""
Triangular and trapezoidal membership functions as piecewise-linear breakpoint lists.

A triangle ``tri(a, b, c)`` is the trapezoid ``trap(a, b, b, c)``; both are stored as the
breakpoints ``(a, 0), (b, 1), (c, 1), (d, 0)`` of a piecewise-linear function. A vertical
edge (``a == b`` or ``c == d``) is a step whose top belongs to the set, as in
scikit-fuzzy's ``trimf`` / ``trapmf``. Bad breakpoints raise :class:`MembershipError`
(a ValueError) rather than failing an ``assert``.
"""

from dataclasses import dataclass

from lqrfl_ros.core.validation import as_array
import numpy as np

POINT_COUNTS = {'tri': 3, 'trap': 4}


class MembershipError(ValueError):
    """Membership-function breakpoints are malformed (wrong count, unordered, NaN)."""


@dataclass(frozen=True)
class MembershipFunction:
    """
    A triangular or trapezoidal membership function.

    :param shape: ``'tri'`` (points ``a <= b <= c``) or ``'trap'`` (``a <= b <= c <= d``).
    :param points: the breakpoints, nondecreasing, with ``a < d`` (nonzero support).
    """

    shape: str
    points: tuple

    def __post_init__(self):
        if self.shape not in POINT_COUNTS:
            raise MembershipError(f'unknown membership shape {self.shape!r}; use one of '
                                  f'{sorted(POINT_COUNTS)}')
        count = POINT_COUNTS[self.shape]
        try:
            points = as_array(self.points, (count,), f'{self.shape} points')
        except (TypeError, ValueError) as exc:
            raise MembershipError(f'{exc} (a {self.shape} needs {count} finite numbers)') \
                from exc
        if np.any(np.diff(points) < 0.0):
            raise MembershipError(f'{self.shape} points must be nondecreasing, got '
                                  f'{points.tolist()}')
        if points[0] == points[-1]:
            raise MembershipError(f'{self.shape} points must span a nonzero width, got '
                                  f'{points.tolist()}')
        object.__setattr__(self, 'points', tuple(points.tolist()))

    @property
    def corners(self):
        """Return the trapezoid corners ``(a, b, c, d)``; a triangle has ``b == c``."""
        if self.shape == 'tri':
            a, b, c = self.points
            return a, b, b, c
        return self.points

    @property
    def breakpoints(self):
        """Return the piecewise-linear breakpoints ``((x, mu), ...)``."""
        a, b, c, d = self.corners
        return (a, 0.0), (b, 1.0), (c, 1.0), (d, 0.0)

    def __call__(self, x):
        """Return the membership of ``x`` (scalar or array) as a float ndarray."""
        return trapezoid(np.asarray(x, dtype=float), *self.corners)


def trapezoid(x, a, b, c, d):
    """
    Evaluate ``trap(a, b, c, d)`` at ``x``, broadcasting over all arguments.

    The edges are the ramps ``(x - a) / (b - a)`` and ``(d - x) / (d - c)``; a vertical
    edge contributes 0 outside the set and 1 on its top.
    """
    with np.errstate(divide='ignore', invalid='ignore'):
        rise = np.where(x >= b, 1.0, (x - a) / (b - a))
        fall = np.where(x <= c, 1.0, (d - x) / (d - c))
    return np.clip(np.minimum(rise, fall), 0.0, 1.0)
