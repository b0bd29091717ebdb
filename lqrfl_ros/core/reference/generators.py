"""
Reference generators: joint-space and Cartesian trajectories sampled as joint references.

Every trajectory has ``sample(t) -> (q_ref, dq_ref, ddq_ref)`` (rad, rad/s, rad/s^2, each of
shape (2,)) and a ``duration`` (s): the time from ``t = 0`` after which the reference stays
constant (``inf`` for periodic paths). Before ``t = 0`` a trajectory holds its start, after
``duration`` its end, both with zero rates.

Cartesian trajectories map ``p(t), dp(t), ddp(t)`` to joints through inverse kinematics with
a fixed elbow branch. They are checked densely at construction, so a path that leaves the
workspace or nears a singularity is refused before it runs, never mid-run.
"""

from dataclasses import dataclass
import math

from lqrfl_ros.core.arm.kinematics import (check_elbow, ELBOWS, inverse_kinematics,
                                           joint_acceleration, joint_velocity,
                                           SingularityError, WorkspaceError)
from lqrfl_ros.core.validation import as_array, as_positive, as_scalar
import numpy as np

# Samples per path (per period for periodic ones) checked at construction; also the grid that
# keeps q1 continuous when a path winds round the shoulder.
CHECK_SAMPLES = 1000


def quintic_blend(start, goal, span, t):
    """
    Return ``(x, dx, ddx)`` moving from ``start`` to ``goal`` over ``span`` seconds.

    Uses the time scaling ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` with ``tau = t / span``
    clipped to ``[0, 1]``, so velocity and acceleration are zero at both ends.
    """
    tau = min(max(t / span, 0.0), 1.0)
    s = tau ** 3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = 30.0 * tau ** 2 * (1.0 - tau) ** 2 / span
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / span ** 2
    delta = goal - start
    # Weighting both ends, rather than start + s delta, lands on start and goal exactly.
    return (1.0 - s) * start + s * goal, ds * delta, dds * delta


def _as_points(value, name):
    """Return ``value`` as an (n, 2) float array with n >= 2, or raise."""
    try:
        count = len(value)
    except TypeError as exc:
        raise TypeError(f'{name} must be a sequence of [a, b] pairs, got {value!r}') from exc
    points = as_array(value, (count, 2), name)
    if count < 2:
        raise ValueError(f'{name} needs at least 2 points, got {count}')
    return points


def _as_boundaries(segment_durations, count, name):
    """Return the segment start times ``[0, T1, T1 + T2, ...]`` for ``count`` segments."""
    durations = as_array(segment_durations, (count,), name)
    if np.any(durations <= 0.0):
        raise ValueError(f'{name} must all be > 0, got {durations.tolist()}')
    return np.concatenate([[0.0], np.cumsum(durations)])


def _chain(points, boundaries, t):
    """Return ``(x, dx, ddx)`` of a quintic blend through ``points`` at ``boundaries``."""
    k = int(np.clip(np.searchsorted(boundaries, t, side='right') - 1, 0, len(points) - 2))
    return quintic_blend(points[k], points[k + 1], boundaries[k + 1] - boundaries[k],
                         t - boundaries[k])


def _hold_ends(evaluate, t, duration):
    """Return ``evaluate(t)`` inside ``[0, duration]``, else the nearest end with zero rates."""
    t = as_scalar(t, 't')
    if 0.0 <= t <= duration:
        return evaluate(t)
    return evaluate(0.0 if t < 0.0 else duration)[0], np.zeros(2), np.zeros(2)


class Trajectory:
    """
    Base class: clips time to ``[0, duration]`` and holds the ends with zero rates.

    Subclasses set ``duration`` and implement ``_evaluate(t)`` for ``0 <= t <= duration``.
    """

    def sample(self, t):
        """Return ``(q_ref, dq_ref, ddq_ref)`` at time ``t`` (s)."""
        return _hold_ends(self._evaluate, t, self.duration)

    def _evaluate(self, t):
        raise NotImplementedError(f'{type(self).__name__} must implement _evaluate(t)')

    def motion_samples(self, count):
        """
        Return ``(times, q, dq, ddq)`` at ``count`` times over the span (arrays, (n, 2)).

        The span is ``duration``, or one period for a periodic trajectory; a trajectory
        of no duration is sampled once, at 0.
        """
        period = getattr(self, 'period', None)
        span = period if period is not None else self.duration
        times = np.linspace(0.0, span, count) if np.isfinite(span) and span > 0.0 \
            else np.zeros(1)
        q, dq, ddq = (np.array(values) for values in zip(*map(self.sample, times)))
        return times, q, dq, ddq


class JointStep(Trajectory):
    """A step in the joint reference from ``q_start`` (default zeros) to ``q_target`` (rad)."""

    def __init__(self, q_target, t_step=0.0, q_start=None):
        self.q_target = as_array(q_target, (2,), 'q_target')
        self.q_start = np.zeros(2) if q_start is None else as_array(q_start, (2,), 'q_start')
        self.t_step = as_scalar(t_step, 't_step')
        if self.t_step < 0.0:
            raise ValueError(f't_step must be >= 0, got {self.t_step}')
        self.duration = self.t_step

    def sample(self, t):
        """Return ``q_start`` before ``t_step`` and ``q_target`` from then on; rates zero."""
        q_ref = self.q_start if as_scalar(t, 't') < self.t_step else self.q_target
        return q_ref.copy(), np.zeros(2), np.zeros(2)


class JointQuintic(Trajectory):
    """
    Point-to-point joint motion with zero velocity and acceleration at both ends.

    Holds ``q_start`` until ``t_start``, moves over ``duration`` seconds, then holds
    ``q_goal``; the ``duration`` attribute is therefore ``t_start + duration``.
    """

    def __init__(self, q_start, q_goal, duration, t_start=0.0):
        self.q_start = as_array(q_start, (2,), 'q_start')
        self.q_goal = as_array(q_goal, (2,), 'q_goal')
        self.span = as_positive(duration, 'duration')
        self.t_start = as_scalar(t_start, 't_start')
        if self.t_start < 0.0:
            raise ValueError(f't_start must be >= 0, got {self.t_start}')
        self.duration = self.t_start + self.span

    def _evaluate(self, t):
        return quintic_blend(self.q_start, self.q_goal, self.span, t - self.t_start)


class JointWaypoints(Trajectory):
    """Quintic segments through joint ``waypoints`` (n x 2, rad), stopping at each one."""

    def __init__(self, waypoints, segment_durations):
        self.waypoints = _as_points(waypoints, 'waypoints')
        self.boundaries = _as_boundaries(segment_durations, len(self.waypoints) - 1,
                                         'segment_durations')
        self.duration = float(self.boundaries[-1])

    def _evaluate(self, t):
        return _chain(self.waypoints, self.boundaries, t)


class CartesianPath(Trajectory):
    """
    A Cartesian path ``path(t) -> (p, dp, ddp)`` (m, m/s, m/s^2) tracked in joint space.

    Give ``duration`` for a finite path or ``period`` for a periodic one (then ``duration``
    is ``inf``). The path is checked at :data:`CHECK_SAMPLES` times over ``[0, duration]``
    or one period.

    :raises WorkspaceError: if a checked point is outside the workspace.
    :raises SingularityError: if a checked point is too near a singularity.
    """

    def __init__(self, path, params, elbow='up', duration=None, period=None):
        if (duration is None) == (period is None):
            raise ValueError('give exactly one of duration (finite path) or period '
                             f'(periodic path), got duration={duration}, period={period}')
        self.path = path
        self.params = params
        self.elbow = check_elbow(elbow)
        self.period = None if period is None else as_positive(period, 'period')
        self.duration = np.inf if duration is None else as_positive(duration, 'duration')
        self._grid = np.linspace(0.0, self.period or self.duration, CHECK_SAMPLES)
        self._q1_grid = np.unwrap([self._check(t)[0] for t in self._grid])
        # Whole turns of q1 per period, so a path circling the shoulder winds on continuously.
        self._turns = (0 if self.period is None
                       else round((self._q1_grid[-1] - self._q1_grid[0]) / (2.0 * np.pi)))

    def _check(self, t):
        """Return IK at ``path(t)``, re-raising range errors with the time and the point."""
        p = as_array(self.path(t)[0], (2,), 'p')
        try:
            q = inverse_kinematics(self.params, p, self.elbow)
            joint_velocity(self.params, q, np.zeros(2))
        except (WorkspaceError, SingularityError) as exc:
            raise type(exc)(f'{type(self).__name__} is not trackable at t={t:.6g} s, '
                            f'p={p.tolist()} m: {exc}') from exc
        return q

    def cartesian_sample(self, t):
        """Return ``(p, dp, ddp)`` at ``t``, clipped in time like :meth:`sample`."""
        return _hold_ends(lambda time: tuple(np.asarray(x, dtype=float) for x in self.path(time)),
                          t, self.duration)

    def _q1_near(self, t):
        """Return the continuous q1 at ``t`` interpolated from the construction grid."""
        if self.period is None:
            return np.interp(t, self._grid, self._q1_grid)
        cycles = np.floor(t / self.period)
        return (np.interp(t - cycles * self.period, self._grid, self._q1_grid)
                + 2.0 * np.pi * self._turns * cycles)

    def _evaluate(self, t):
        p, dp, ddp = self.path(t)
        q = inverse_kinematics(self.params, p, self.elbow)
        # IK wraps q1 into [-pi, pi); take the branch that continues the path's q1.
        q[0] += 2.0 * np.pi * np.round((self._q1_near(t) - q[0]) / (2.0 * np.pi))
        dq = joint_velocity(self.params, q, dp)
        return q, dq, joint_acceleration(self.params, q, dq, ddp)


class CartesianLine(CartesianPath):
    """Straight line from ``p_start`` to ``p_goal`` (m) with quintic time scaling."""

    def __init__(self, p_start, p_goal, duration, params, elbow='up'):
        self.p_start = as_array(p_start, (2,), 'p_start')
        self.p_goal = as_array(p_goal, (2,), 'p_goal')
        span = as_positive(duration, 'duration')
        super().__init__(lambda t: quintic_blend(self.p_start, self.p_goal, span, t),
                         params, elbow, duration=span)


class CartesianWaypoints(CartesianPath):
    """Straight lines through ``points`` (n x 2, m), stopping at each one."""

    def __init__(self, points, segment_durations, params, elbow='up'):
        self.points = _as_points(points, 'points')
        self.boundaries = _as_boundaries(segment_durations, len(self.points) - 1,
                                         'segment_durations')
        super().__init__(lambda t: _chain(self.points, self.boundaries, t), params, elbow,
                         duration=self.boundaries[-1])


class CartesianCircle(CartesianPath):
    """
    Circle ``p = center + radius [cos(w t + phase), sin(w t + phase)]``, ``w = 2 pi / period``.

    It runs counterclockwise in the x-y plane; ``phase`` (rad) sets the start point.
    """

    def __init__(self, center, radius, period, params, elbow='up', phase=0.0):
        self.center = as_array(center, (2,), 'center')
        self.radius = as_positive(radius, 'radius')
        self.phase = as_scalar(phase, 'phase')
        super().__init__(self._point, params, elbow, period=period)

    def _point(self, t):
        w = 2.0 * math.pi / self.period
        angle = w * t + self.phase
        cos, sin = math.cos(angle), math.sin(angle)
        unit, tangent = np.array([cos, sin]), np.array([-sin, cos])
        return (self.center + self.radius * unit, self.radius * w * tangent,
                -self.radius * w ** 2 * unit)


class CartesianFigureEight(CartesianPath):
    """
    Lemniscate of Gerono ``x = cx + (width / 2) sin(w t)``, ``y = cy + (height / 2) sin(2 w t)``.

    ``width`` and ``height`` (m) are its full extents; it starts at ``center`` and crosses
    there every half period ``period / 2``.
    """

    def __init__(self, center, width, height, period, params, elbow='up'):
        self.center = as_array(center, (2,), 'center')
        self.half_extent = np.array([as_positive(width, 'width'),
                                     as_positive(height, 'height')]) / 2.0
        super().__init__(self._point, params, elbow, period=period)

    def _point(self, t):
        rates = 2.0 * np.pi / self.period * np.array([1.0, 2.0])
        angles = rates * t
        return (self.center + self.half_extent * np.sin(angles),
                self.half_extent * rates * np.cos(angles),
                -self.half_extent * rates ** 2 * np.sin(angles))


def _pairs(value, key):
    """Accept flat ``[a1, b1, a2, b2, ...]`` as well as pairs: ROS parameters cannot nest."""
    if not isinstance(value, (list, tuple)) or not all(np.ndim(v) == 0 for v in value):
        return value
    if len(value) % 2:
        raise ValueError(f'{key} given flat must hold an even number of values, got {value}')
    return [value[i:i + 2] for i in range(0, len(value), 2)]


def _radians(value, key):
    """Return degrees ``value`` in radians; range and shape checks are the constructor's."""
    try:
        return np.radians(np.asarray(value, dtype=float))
    except (TypeError, ValueError) as exc:
        raise TypeError(f'{key} must be numeric (degrees), got {value!r}') from exc


# Joint angles a key can give (deg): two turns either way. A reference further out would
# only wind the arm up (and 1e308 deg drives it to divergence).
MAX_ANGLE_DEG = 720.0


@dataclass(frozen=True)
class TrajectoryKey:
    """
    One key of :func:`trajectory_from_config`, as a node declares it (a ROS parameter).

    ``default`` is the value a node starts with (the types that require the key have no
    default of their own); ``description`` says what it is, for which types; ``lo`` and
    ``hi`` bound a number or every element of a list (None: unbounded).
    """

    name: str
    default: object
    description: str
    lo: float = None
    hi: float = None


def _angles(name, default, description):
    return TrajectoryKey(name, default, description, -MAX_ANGLE_DEG, MAX_ANGLE_DEG)


# Every key any type takes, each once, in the order the nodes declare them.
TRAJECTORY_KEYS = (
    _angles('q_target_deg', [75.0, 45.0], 'step: target joint angles (deg)'),
    TrajectoryKey('t_step', 0.0, 'step: time of the step (s)', 0.0, 1e6),
    _angles('q_start_deg', [0.0, 0.0], 'step / quintic: start joint angles (deg)'),
    _angles('q_goal_deg', [75.0, 45.0], 'quintic: goal joint angles (deg)'),
    TrajectoryKey('duration', 2.0, 'quintic / line: motion time (s)', 1e-3, 1e6),
    TrajectoryKey('t_start', 0.0, 'quintic: start time (s)', 0.0, 1e6),
    _angles('waypoints_deg', [0.0, 0.0, 75.0, 45.0], 'joint_waypoints: flat '
            '[q1, q2, q1, q2, ...] (deg)'),
    TrajectoryKey('segment_durations', [2.0], 'waypoints: time of each segment (s)'),
    TrajectoryKey('p_start', [0.2, 0.4], 'line: start point [x, y] (m)'),
    TrajectoryKey('p_goal', [0.4, 0.2], 'line: goal point [x, y] (m)'),
    TrajectoryKey('center', [0.3, 0.3], 'circle / figure_eight: centre [x, y] (m)'),
    TrajectoryKey('radius', 0.1, 'circle: radius (m)', 1e-6, 10.0),
    TrajectoryKey('period', 4.0, 'circle / figure_eight: period (s)', 1e-3, 1e6),
    TrajectoryKey('phase_deg', 0.0, 'circle: start phase (deg)', -360.0, 360.0),
    TrajectoryKey('width', 0.2, 'figure_eight: full width (m)', 1e-6, 10.0),
    TrajectoryKey('height', 0.1, 'figure_eight: full height (m)', 1e-6, 10.0),
    TrajectoryKey('points', [0.2, 0.4, 0.4, 0.2], 'cartesian_waypoints: flat [x, y, ...] (m)'),
    TrajectoryKey('elbow', 'up', f'IK branch, one of {ELBOWS} (q2 >= 0 is up)'),
)

# type -> (constructor, required keys, optional keys, takes ArmParams): a new type is one
# entry here (and its new keys above). A key ending in _deg is given in degrees and passed
# in radians without the suffix.
_FACTORY = {
    'step': (JointStep, ('q_target_deg',), ('t_step', 'q_start_deg'), False),
    'quintic': (JointQuintic, ('q_start_deg', 'q_goal_deg', 'duration'), ('t_start',), False),
    'joint_waypoints': (JointWaypoints, ('waypoints_deg', 'segment_durations'), (), False),
    'line': (CartesianLine, ('p_start', 'p_goal', 'duration'), ('elbow',), True),
    'circle': (CartesianCircle, ('center', 'radius', 'period'), ('elbow', 'phase_deg'), True),
    'figure_eight': (CartesianFigureEight, ('center', 'width', 'height', 'period'),
                     ('elbow',), True),
    'cartesian_waypoints': (CartesianWaypoints, ('points', 'segment_durations'),
                            ('elbow',), True),
}

_POINT_KEYS = ('waypoints_deg', 'points')


def trajectory_from_config(spec, params):
    """
    Build a trajectory from a mapping such as a YAML section or ROS parameters.

    ``spec['type']`` picks the trajectory; the other keys are its constructor arguments.
    Joint angles are in degrees with a ``_deg`` suffix (``q_target_deg: [75, 45]``);
    Cartesian quantities are in metres and seconds; ``elbow`` defaults to ``'up'``.
    Waypoint lists may be nested pairs or flat ``[a1, b1, a2, b2, ...]``.

    :raises ValueError: for an unknown type or missing or unknown keys, listing valid keys.
    """
    if not isinstance(spec, dict):
        raise TypeError(f'trajectory spec must be a mapping, got {type(spec).__name__}')
    kind = spec.get('type')
    if kind not in _FACTORY:
        raise ValueError(f'trajectory type must be one of {sorted(_FACTORY)}, got {kind!r}')
    builder, required, optional, takes_params = _FACTORY[kind]
    given = set(spec) - {'type'}
    missing = sorted(set(required) - given)
    unknown = sorted(given - set(required) - set(optional))
    if missing or unknown:
        raise ValueError(f'{kind!r} trajectory: missing keys {missing}, unknown keys '
                         f'{unknown}; required {list(required)}, optional {list(optional)}')
    kwargs = {}
    for key in given:
        value = _pairs(spec[key], key) if key in _POINT_KEYS else spec[key]
        if key.endswith('_deg'):
            kwargs[key[:-len('_deg')]] = _radians(value, key)
        else:
            kwargs[key] = value
    if takes_params:
        kwargs['params'] = params
    return builder(**kwargs)


def trajectory_types():
    """Return the trajectory type names :func:`trajectory_from_config` accepts."""
    return tuple(_FACTORY)


def trajectory_keys(kind):
    """Return ``(required, optional)`` config keys of trajectory type ``kind``."""
    if kind not in _FACTORY:
        raise ValueError(f'trajectory type must be one of {sorted(_FACTORY)}, got {kind!r}')
    return _FACTORY[kind][1], _FACTORY[kind][2]
