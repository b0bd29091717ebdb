"""
Joint trajectories as ros2_controllers' joint_trajectory_controller takes them on its topic.

A trajectory is a list of points, each with joint positions and optionally velocities and
accelerations, reached ``time_from_start`` seconds after the trajectory's start time. The
interpolation follows from what the points carry, as the controller's spline interpolator
does:

- positions only: linear (continuous position; the velocity steps at every point);
- positions and velocities: cubic (continuous velocity);
- positions, velocities and accelerations: quintic (continuous acceleration).

The first segment runs from the reference in force at the start time (its position, and
its velocity and acceleration as far as the degree uses them) to the first point; after the
last point the reference holds it. A new trajectory replaces the reference from its own
start time on (:class:`ReferenceTimeline`); a trajectory without points holds the
reference where it is at its start time.

Everything is checked before anything is used, and a trajectory is refused whole
(:class:`TrajectoryRefused`) with what to fix: non-finite numbers, unknown, missing or
duplicate joints, per-point sizes that disagree with the joints or with each other, times
that do not increase, a last point that does not come to rest, or positions outside the
joint limits anywhere along the interpolated path.
"""

from dataclasses import dataclass
import functools
import math

from lqrfl_ros.core.arm.kinematics import inverse_kinematics, WorkspaceError
from lqrfl_ros.core.reference.generators import JointStep, Trajectory
from lqrfl_ros.core.validation import as_array
import numpy as np

# Samples per segment at which the interpolated path is checked against the joint limits: a
# cubic or quintic segment can overshoot its end points.
LIMIT_CHECK_SAMPLES = 50

# Interpolation names by the number of derivatives the points carry (0: positions only).
INTERPOLATIONS = ('linear', 'cubic', 'quintic')


class TrajectoryRefused(ValueError):
    """A trajectory that is refused whole; the message says why and what to fix."""


@dataclass(frozen=True)
class JointLimits:
    """Position limits per joint (rad): ``lower[i] <= q[i] <= upper[i]``."""

    lower: tuple
    upper: tuple

    def __post_init__(self):
        lower = as_array(self.lower, (2,), 'lower joint limits')
        upper = as_array(self.upper, (2,), 'upper joint limits')
        if np.any(lower >= upper):
            raise ValueError(f'every lower joint limit must be below its upper one, got lower '
                             f'{np.degrees(lower).tolist()} deg, upper '
                             f'{np.degrees(upper).tolist()} deg')
        object.__setattr__(self, 'lower', tuple(lower.tolist()))
        object.__setattr__(self, 'upper', tuple(upper.tolist()))

    def violation(self, q):
        """Return a description of the first joint of ``q`` (rad) outside the limits, or None."""
        for joint, (value, lo, hi) in enumerate(zip(q, self.lower, self.upper)):
            if not lo <= value <= hi:
                return (f'joint{joint + 1} at {math.degrees(value):.6g} deg is outside its '
                        f'limits [{math.degrees(lo):.6g}, {math.degrees(hi):.6g}] deg')
        return None


def segment_coefficients(span, start, end):
    """
    Return the polynomial coefficients of segments, lowest power first.

    ``start`` and ``end`` are sequences of boundary values of the same length: ``(p,)`` for
    a linear segment, ``(p, v)`` for a cubic one, ``(p, v, a)`` for a quintic one. For one
    segment ``span`` is a number and each value an array of shape (2,), and the result has
    shape (n, 2); for N segments at once ``span`` has shape (N,), each value (N, 2), and
    the result (N, n, 2). ``x(tau) = sum c[i] tau**i`` for ``0 <= tau <= span`` meets the
    values at ``tau = 0`` and ``tau = span``.
    """
    if len(start) != len(end) or len(start) not in (1, 2, 3):
        raise ValueError(f'boundary conditions must be (p,), (p, v) or (p, v, a) at both ends, '
                         f'got {len(start)} and {len(end)} values')
    span = np.asarray(span, dtype=float)
    if not np.all(span > 0.0):
        raise ValueError(f'a segment must last > 0 s, got {span.min()}')
    # A column per segment, so t broadcasts against the (..., 2) values.
    t = span[..., None]
    p0, p1 = np.asarray(start[0], dtype=float), np.asarray(end[0], dtype=float)
    d = p1 - p0
    if len(start) == 1:
        terms = [p0, d / t]
    elif len(start) == 2:
        v0, v1 = np.asarray(start[1], dtype=float), np.asarray(end[1], dtype=float)
        terms = [p0, v0, (3.0 * d - (2.0 * v0 + v1) * t) / t ** 2,
                 (-2.0 * d + (v0 + v1) * t) / t ** 3]
    else:
        v0, v1 = np.asarray(start[1], dtype=float), np.asarray(end[1], dtype=float)
        a0, a1 = np.asarray(start[2], dtype=float), np.asarray(end[2], dtype=float)
        terms = [
            p0, v0, a0 / 2.0,
            (20.0 * d - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t ** 2) / (2.0 * t ** 3),
            (-30.0 * d + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t ** 2)
            / (2.0 * t ** 4),
            (12.0 * d - 6.0 * (v1 + v0) * t + (a1 - a0) * t ** 2) / (2.0 * t ** 5)]
    shape = np.broadcast_shapes(*(np.shape(term) for term in terms))
    return np.stack([np.broadcast_to(term, shape) for term in terms], axis=-2)


def evaluate_segment(coefficients, tau):
    """
    Return ``(x, dx, ddx)`` of a segment at ``tau`` (s from its start).

    ``tau`` may be a scalar (each result of shape (2,)) or a 1-D array (shapes (n, 2)).
    """
    tau = np.asarray(tau, dtype=float)
    powers = np.arange(len(coefficients))
    scalar = tau.ndim == 0
    tau = np.atleast_1d(tau)[:, None]
    x = (tau ** powers) @ coefficients
    dx = (powers[1:] * tau ** (powers[1:] - 1)) @ coefficients[1:]
    if len(coefficients) > 2:
        dd = powers[2:] * (powers[2:] - 1)
        ddx = (dd * tau ** (powers[2:] - 2)) @ coefficients[2:]
    else:
        ddx = np.zeros_like(x)
    return (x[0], dx[0], ddx[0]) if scalar else (x, dx, ddx)


class PointTrajectory(Trajectory):
    """
    Splines through trajectory points, from a start state at ``t = 0``.

    :param start_state: ``(q, dq, ddq)`` of the reference at the start (rad, rad/s, rad/s^2).
    :param times: the points' ``time_from_start`` (s), strictly increasing, the first > 0.
    :param positions: (n, 2) positions (rad); ``velocities`` and ``accelerations`` (n, 2)
        or None, which sets the interpolation (linear, cubic, quintic).

    After the last point the reference holds it (its velocity and acceleration are zero).
    """

    def __init__(self, start_state, times, positions, velocities=None, accelerations=None):
        self.times = np.concatenate([[0.0], np.asarray(times, dtype=float)])
        self.duration = float(self.times[-1])
        derivatives = [positions] + [values for values in (velocities, accelerations)
                                     if values is not None]
        self.interpolation = INTERPOLATIONS[len(derivatives) - 1]
        # knots[j][k]: derivative j at knot k, the start state first: (n + 1, 2) each.
        knots = [np.vstack([np.asarray(start_state[j], dtype=float).reshape(1, 2),
                            np.asarray(values, dtype=float)])
                 for j, values in enumerate(derivatives)]
        self.end = knots[0][-1].copy()
        # (n, degree + 1, 2): every segment at once.
        self.coefficients = segment_coefficients(np.diff(self.times),
                                                 [knot[:-1] for knot in knots],
                                                 [knot[1:] for knot in knots])

    def __getstate__(self):
        """Return the state to pickle, without the samples: rebuilt where they are needed."""
        state = dict(self.__dict__)
        state.pop('dense_samples', None)
        return state

    def segment_index(self, t):
        """Return the index of the segment in force at ``t`` (a point starts its segment)."""
        return int(np.clip(np.searchsorted(self.times, t, side='right') - 1, 0,
                           len(self.coefficients) - 1))

    def _evaluate(self, t):
        if t >= self.duration:
            return self.end.copy(), np.zeros(2), np.zeros(2)
        k = self.segment_index(t)
        return evaluate_segment(self.coefficients[k], t - self.times[k])

    @functools.cached_property
    def dense_samples(self):
        """
        Return ``(times, segments, q, dq, ddq)`` at the checked samples, all segments at once.

        :data:`LIMIT_CHECK_SAMPLES` + 1 per segment, from its start to its end, without the
        start of the first (the reference in force, not this trajectory's); ``segments``
        holds the segment of each sample. Computed once, on first use.
        """
        spans = np.diff(self.times)
        tau = spans[:, None] * np.linspace(0.0, 1.0, LIMIT_CHECK_SAMPLES + 1)[None, :]
        # The polynomial and its two derivatives by Horner's rule, every segment at once.
        powers = np.arange(self.coefficients.shape[1])
        values = [_horner(self.coefficients[:, n:] * _falling(powers[n:], n)[:, None], tau)
                  for n in range(3)]
        times = (self.times[:-1, None] + tau).ravel()[1:]
        segments = np.repeat(np.arange(len(spans)), tau.shape[1])[1:]
        return (times, segments, *(value.reshape(-1, 2)[1:] for value in values))

    def motion_samples(self, count=None):
        """Return ``(times, q, dq, ddq)`` at :attr:`dense_samples`, whatever ``count``."""
        times, _, q, dq, ddq = self.dense_samples
        return times, q, dq, ddq

    def limit_violation(self, limits):
        """Return where the interpolated path leaves ``limits`` (JointLimits), or None."""
        times, segments, q, _, _ = self.dense_samples
        outside = ((q < np.asarray(limits.lower)) | (q > np.asarray(limits.upper))).any(axis=1)
        if not outside.any():
            return None
        k = int(np.argmax(outside))
        segment = int(segments[k])
        where = 'the current reference' if segment == 0 else f'point {segment - 1}'
        return (f'{limits.violation(q[k].tolist())} at t={times[k]:.6g} s, between {where} '
                f'and point {segment}')


def _falling(powers, n):
    """Return ``p (p - 1) ... (p - n + 1)`` for each of ``powers``: what d^n/dt^n puts on t^p."""
    factor = np.ones(len(powers))
    for k in range(n):
        factor *= powers - k
    return factor


def _horner(coefficients, tau):
    """
    Return ``sum_i c[:, i] tau^i`` for segments' coefficients (N, m, 2) at ``tau`` (N, S).

    The result has shape (N, S, 2); an empty ``m`` (a derivative beyond the degree) is 0.
    The sums run joint first, (2, N, S): numpy is several times faster on a long last axis
    than on one of length 2.
    """
    by_joint = np.moveaxis(coefficients, 2, 0)
    result = np.zeros((2,) + tau.shape)
    for i in range(coefficients.shape[1] - 1, -1, -1):
        result *= tau
        result += by_joint[:, :, i, None]
    return np.moveaxis(result, 0, 2)


def hold(q):
    """Return a trajectory that holds the joint positions ``q`` (rad) with zero rates."""
    return JointStep(q, 0.0, q)


def _finite(values, what):
    """Return ``values`` as a 1-D float array, or refuse it if not numeric or not finite."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TrajectoryRefused(f'{what} must be numbers, got {values!r}') from exc
    if array.ndim != 1:
        raise TrajectoryRefused(f'{what} must be a flat list, got shape {array.shape}')
    if not np.isfinite(array).all():
        raise TrajectoryRefused(f'{what} must be finite, got {array.tolist()}')
    return array


def joint_order(names, joints):
    """
    Return the index of each of ``joints`` in ``names``, or refuse the names.

    Every joint is required, each once, and no other name is accepted.
    """
    names = list(names)
    index = {}
    duplicates = set()
    for k, name in enumerate(names):
        if name in index:
            duplicates.add(name)
        index.setdefault(name, k)
    unknown = [name for name in index if name not in joints]
    missing = [name for name in joints if name not in index]
    if duplicates or unknown or missing:
        raise TrajectoryRefused(f'joint names must be each of {list(joints)} once, got {names}'
                                f' (duplicate {sorted(duplicates)}, unknown {unknown}, missing '
                                f'{missing})')
    return [index[name] for name in joints]


@dataclass(frozen=True)
class TrajectoryPoint:
    """One point as received: per-joint sequences in the message's joint order, time (s)."""

    positions: tuple
    velocities: tuple = ()
    accelerations: tuple = ()
    time_from_start: float = 0.0


def check_times(times, what='time_from_start'):
    """Return ``times`` (s) as an array, or refuse them unless finite, > 0, increasing."""
    times = _finite(times, what)
    if len(times) and times[0] <= 0.0:
        raise TrajectoryRefused(f'point 0 {what} must be > 0 s (after the start, which the '
                                f'current reference holds), got {times[0]:.9g} s')
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0)) + 1
        raise TrajectoryRefused(f'{what} must increase from point to point: point {k} at '
                                f'{times[k]:.9g} s does not come after point {k - 1} at '
                                f'{times[k - 1]:.9g} s')
    return times


def build_joint_trajectory(names, points, start_state, limits, joints=('joint1', 'joint2')):
    """
    Return the trajectory of a JointTrajectory message's content, or refuse it.

    Each field is checked for all points at once (numpy over the points, not Python per
    point), and a refusal names the first point at fault.

    :param names: the message's ``joint_names`` (any order; each of ``joints`` once).
    :param points: a sequence of :class:`TrajectoryPoint`.
    :param start_state: ``(q, dq, ddq)`` of the reference in force at the start time.
    :param limits: JointLimits the whole interpolated path must stay within.
    :returns: a :class:`PointTrajectory`, or for no points :func:`hold` of the start position.
    :raises TrajectoryRefused: naming the problem (see the module docstring).
    """
    if len(points) == 0:
        return hold(np.asarray(start_state[0], dtype=float))
    order = joint_order(names, joints)
    positions = _point_field(points, 'positions', len(names))[:, order]
    fields = {}
    for field in ('velocities', 'accelerations'):
        carried = [len(getattr(point, field)) > 0 for point in points]
        if not all(carried) and any(carried):
            k = carried.index(not carried[0])
            raise TrajectoryRefused(f'point {k} {"has" if carried[k] else "lacks"} {field} '
                                    f'while point 0 {"has" if carried[0] else "lacks"} them: '
                                    f'every point must carry the same fields')
        fields[field] = (_point_field(points, field, len(names))[:, order] if carried[0]
                         else None)
    if fields['accelerations'] is not None and fields['velocities'] is None:
        raise TrajectoryRefused('points with accelerations must carry velocities too '
                                '(quintic interpolation needs both)')
    for field, values in fields.items():
        if values is not None and np.any(values[-1] != 0.0):
            raise TrajectoryRefused(f'the last point must come to rest: its {field} are '
                                    f'{values[-1].tolist()}, and the reference holds that '
                                    f'point afterwards')
    times = check_times([point.time_from_start for point in points])
    return _checked(PointTrajectory(start_state, times, positions, fields['velocities'],
                                    fields['accelerations']), limits)


def _point_field(points, field, count):
    """
    Return ``field`` of every point as an (n, ``count``) float array, or refuse it.

    Refused, naming the first point at fault, if a point has other than ``count`` values,
    values that are not numbers, or values that are not finite.
    """
    rows = [getattr(point, field) for point in points]
    sizes = np.fromiter(map(len, rows), dtype=int, count=len(rows))
    if np.any(sizes != count):
        k = int(np.argmax(sizes != count))
        raise TrajectoryRefused(f'point {k} has {sizes[k]} {field} for {count} joint names')
    try:
        values = np.array(rows, dtype=float).reshape(len(rows), count)
    except (TypeError, ValueError):
        # One point at a time, only to name the one that is not numbers.
        for k, row in enumerate(rows):
            _finite(row, f'point {k} {field}')
        raise
    finite = np.isfinite(values).all(axis=1)
    if not finite.all():
        k = int(np.argmin(finite))
        raise TrajectoryRefused(f'point {k} {field} must be finite, got {values[k].tolist()}')
    return values


def _checked(trajectory, limits):
    problem = trajectory.limit_violation(limits)
    if problem is not None:
        raise TrajectoryRefused(f'the trajectory leaves the joint limits: {problem}')
    return trajectory


def build_cartesian_trajectory(params, xy_points, times, start_state, limits, elbow='up'):
    """
    Return the trajectory through Cartesian points (m) by IK on ``elbow``, or refuse it.

    Each point goes through inverse kinematics; ``q1`` is unwound to continue from the
    start (so a path round the shoulder does not swing back at +-180 deg). The points are
    then positions-only trajectory points: linear interpolation in joint space, so between
    two points the hand moves on an arc, not a straight line (give dense points for that).

    :param xy_points: (n, 2) positions in the arm plane (m).
    :param times: each point's time from the start (s).
    :raises TrajectoryRefused: for an unreachable point, or as :func:`build_joint_trajectory`.
    """
    if len(xy_points) == 0:
        return hold(np.asarray(start_state[0], dtype=float))
    q1_before = float(start_state[0][0])
    positions = []
    for k, xy in enumerate(xy_points):
        xy = _finite(xy, f'point {k}')
        try:
            q = inverse_kinematics(params, xy, elbow)
        except WorkspaceError as exc:
            raise TrajectoryRefused(f'point {k} is unreachable: {exc}') from exc
        q[0] += 2.0 * math.pi * round((q1_before - q[0]) / (2.0 * math.pi))
        q1_before = q[0]
        positions.append(q)
    points = [TrajectoryPoint(tuple(q.tolist()), time_from_start=t)
              for q, t in zip(positions, times)]
    return build_joint_trajectory(('joint1', 'joint2'), points, start_state, limits)


def start_time_ns(stamp_ns, now_ns):
    """Return when a trajectory stamped ``stamp_ns`` starts: the stamp, or now for zero."""
    return now_ns if stamp_ns == 0 else stamp_ns


def path_times(header_stamp_ns, pose_stamps_ns, now_ns):
    """
    Return ``(start_ns, times)`` of a nav_msgs/Path: its start and each pose's time from it.

    A zero Path stamp means relative times: the path starts now and each pose stamp, read
    as a duration, is that pose's time from the start (as ``time_from_start``). A nonzero
    Path stamp means absolute times: the path starts at that stamp and each pose stamp is
    the time on the node clock at which the pose is reached.
    """
    if header_stamp_ns == 0:
        return now_ns, [stamp * 1e-9 for stamp in pose_stamps_ns]
    return header_stamp_ns, [(stamp - header_stamp_ns) * 1e-9 for stamp in pose_stamps_ns]


def check_not_over(start_ns, trajectory, now_ns):
    """Refuse a trajectory that would already be over at ``now_ns``."""
    end_ns = start_ns + int(round(trajectory.duration * 1e9))
    if end_ns < now_ns and trajectory.duration > 0.0:
        raise TrajectoryRefused(f'the trajectory ends in the past: start {start_ns * 1e-9:.9g}'
                                f' s + {trajectory.duration:.9g} s is before now '
                                f'({now_ns * 1e-9:.9g} s); stamp it 0 to start now')


class ReferenceTimeline:
    """
    The reference as a function of absolute time (integer ns): trajectories from their starts.

    Each trajectory is sampled at ``(t - start) * 1e-9`` seconds. The first one also covers
    the times before its start (it holds its start there). :meth:`replace` puts a
    trajectory in force from its start time on and drops whatever was scheduled later.
    """

    def __init__(self, trajectory, start_ns):
        self._entries = [(int(start_ns), trajectory)]

    def _entry(self, t_ns):
        chosen = self._entries[0]
        for entry in self._entries[1:]:
            if entry[0] > t_ns:
                break
            chosen = entry
        return chosen

    def sample(self, t_ns):
        """Return ``(q, dq, ddq)`` of the reference at ``t_ns``."""
        start, trajectory = self._entry(t_ns)
        return trajectory.sample((t_ns - start) * 1e-9)

    def trajectory_at(self, t_ns):
        """Return ``(start_ns, trajectory)`` in force at ``t_ns``."""
        return self._entry(t_ns)

    def last(self):
        """Return ``(start_ns, trajectory)`` of the last trajectory scheduled."""
        return self._entries[-1]

    def replace(self, trajectory, start_ns):
        """Put ``trajectory`` in force from ``start_ns`` on, replacing what came after."""
        start_ns = int(start_ns)
        self._entries = [entry for entry in self._entries if entry[0] < start_ns]
        self._entries.append((start_ns, trajectory))

    def forget_before(self, t_ns):
        """Drop the trajectories that no time from ``t_ns`` on can reach."""
        start = self._entry(t_ns)[0]
        self._entries = [entry for entry in self._entries if entry[0] >= start]

    def __len__(self):
        """Return how many trajectories are scheduled."""
        return len(self._entries)
