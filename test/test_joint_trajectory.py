"""Tests of the joint_trajectory_controller-style trajectories (ROS-free)."""

import math

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.kinematics import forward_kinematics
from lqrfl_ros.core.reference.generators import JointQuintic
from lqrfl_ros.core.reference.joint_trajectory import (
    build_cartesian_trajectory, build_joint_trajectory, check_not_over, evaluate_segment,
    JointLimits, LIMIT_CHECK_SAMPLES, path_times, PointTrajectory, ReferenceTimeline,
    segment_coefficients, start_time_ns, TrajectoryPoint, TrajectoryRefused)
import numpy as np
from numpy.testing import assert_allclose
import pytest

PARAMS = ArmParams()
WIDE = JointLimits((-math.pi, -math.pi), (math.pi, math.pi))
NAMES = ('joint1', 'joint2')
REST = (np.array([0.1, 0.2]), np.zeros(2), np.zeros(2))
MOVING = (np.array([0.1, 0.2]), np.array([0.3, -0.4]), np.array([1.5, -2.0]))


def boundary(degree, rng):
    """Return random ``(p,)``, ``(p, v)`` or ``(p, v, a)`` for 1, 2 or 3 conditions."""
    return tuple(rng.normal(size=2) for _ in range(degree))


@pytest.mark.parametrize('conditions', [1, 2, 3])
def test_segment_meets_its_boundary_conditions(conditions):
    rng = np.random.default_rng(conditions)
    for span in (0.01, 0.7, 3.0):
        start, end = boundary(conditions, rng), boundary(conditions, rng)
        coefficients = segment_coefficients(span, start, end)
        assert coefficients.shape == ({1: 2, 2: 4, 3: 6}[conditions], 2)
        at_start = evaluate_segment(coefficients, 0.0)
        at_end = evaluate_segment(coefficients, span)
        for k in range(conditions):
            assert_allclose(at_start[k], start[k], atol=0.0)
            assert_allclose(at_end[k], end[k], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('conditions', [1, 2, 3])
def test_segment_rates_are_the_derivatives(conditions):
    rng = np.random.default_rng(10 + conditions)
    coefficients = segment_coefficients(1.3, boundary(conditions, rng), boundary(conditions, rng))
    h = 1e-6
    for tau in np.linspace(0.05, 1.25, 9):
        x, dx, ddx = evaluate_segment(coefficients, tau)
        x_plus, dx_plus, _ = evaluate_segment(coefficients, tau + h)
        x_minus, dx_minus, _ = evaluate_segment(coefficients, tau - h)
        assert_allclose(dx, (x_plus - x_minus) / (2 * h), atol=1e-6)
        assert_allclose(ddx, (dx_plus - dx_minus) / (2 * h), atol=1e-5)
    # A vector of times gives the same values as one at a time.
    taus = np.array([0.1, 0.6])
    assert_allclose(evaluate_segment(coefficients, taus)[0][1],
                    evaluate_segment(coefficients, 0.6)[0], atol=1e-15)


def test_segment_refuses_bad_boundary_conditions():
    with pytest.raises(ValueError, match='at both ends'):
        segment_coefficients(1.0, (np.zeros(2),), (np.zeros(2), np.zeros(2)))
    with pytest.raises(ValueError, match='> 0 s'):
        segment_coefficients(0.0, (np.zeros(2),), (np.ones(2),))


@pytest.mark.parametrize('conditions', [1, 2, 3])
def test_segments_at_once_are_each_segment_alone(conditions):
    """The coefficients of N segments at once are those of each one by itself, exactly."""
    rng = np.random.default_rng(20 + conditions)
    spans = rng.uniform(0.01, 3.0, 40)
    start = tuple(rng.normal(size=(40, 2)) for _ in range(conditions))
    end = tuple(rng.normal(size=(40, 2)) for _ in range(conditions))
    together = segment_coefficients(spans, start, end)
    assert together.shape == (40, 2 * conditions, 2)
    for k, span in enumerate(spans):
        alone = segment_coefficients(span, [value[k] for value in start],
                                     [value[k] for value in end])
        np.testing.assert_array_equal(together[k], alone)


def many_points(count, degree, rng):
    """Return ``count`` points with ``degree`` fields (1: positions), at rest at the end."""
    times = np.cumsum(rng.uniform(0.01, 0.2, count))
    fields = [rng.normal(scale=0.5, size=(count, 2)) for _ in range(degree)]
    for values in fields[1:]:
        values[-1] = 0.0
    fields += [None] * (3 - degree)
    return points(*(values if values is None else values.tolist()
                    for values in (fields[0], times, fields[1], fields[2])))


@pytest.mark.parametrize('degree', [1, 2, 3])
def test_the_largest_trajectory_is_the_segments_one_by_one(degree):
    """
    1000 points built at once equal, at every checked sample, each segment by itself.

    The reference is the per-segment closed form: its coefficients from its own boundary
    values, evaluated at the sample's time from the segment's start.
    """
    rng = np.random.default_rng(degree)
    given = many_points(1000, degree, rng)
    trajectory = build_joint_trajectory(NAMES, given, MOVING, JointLimits((-9, -9), (9, 9)))
    times, segments, q, dq, ddq = trajectory.dense_samples
    fields = [(point.positions, point.velocities, point.accelerations) for point in given]
    knots = [MOVING[:degree]] + [tuple(np.array(value) for value in values[:degree])
                                 for values in fields]
    starts = np.concatenate([[0.0], [point.time_from_start for point in given]])
    for k in range(0, 1000, 37):
        alone = segment_coefficients(starts[k + 1] - starts[k], knots[k], knots[k + 1])
        chosen = segments == k
        # The samples' times from the segment start, as the trajectory forms them.
        tau = (starts[k + 1] - starts[k]) * np.linspace(0.0, 1.0, LIMIT_CHECK_SAMPLES + 1)
        tau = tau[1:] if k == 0 else tau
        expected = evaluate_segment(alone, tau)
        # Horner's rule against powers: both round each of their dozen operations, so they
        # differ by some 1e-15 of the sum of the terms' magnitudes, the polynomial of |c|.
        scales = evaluate_segment(np.abs(alone), tau)
        for got, want, scale in zip((q, dq, ddq), expected, scales):
            assert np.all(np.abs(got[chosen] - want) <= 1e-14 * scale)
    assert_allclose(trajectory.sample(trajectory.duration + 1.0)[0], given[-1].positions,
                    atol=0.0)


def test_a_point_at_fault_among_many_is_named():
    rng = np.random.default_rng(5)
    given = many_points(1000, 2, rng)
    bad = list(given)
    bad[613] = TrajectoryPoint((0.1, math.inf), (0.0, 0.0), (), bad[613].time_from_start)
    with pytest.raises(TrajectoryRefused, match=r'point 613 positions must be finite'):
        build_joint_trajectory(NAMES, bad, REST, WIDE)
    bad[613] = TrajectoryPoint((0.1, 0.2), (0.0,), (), bad[613].time_from_start)
    with pytest.raises(TrajectoryRefused, match=r'point 613 has 1 velocities for 2 joint'):
        build_joint_trajectory(NAMES, bad, REST, WIDE)
    bad[613] = TrajectoryPoint((0.1, 'x'), (0.0, 0.0), (), bad[613].time_from_start)
    with pytest.raises(TrajectoryRefused, match=r'point 613 positions must be numbers'):
        build_joint_trajectory(NAMES, bad, REST, WIDE)


def points(positions, times, velocities=None, accelerations=None):
    """Return TrajectoryPoints from per-point lists."""
    count = len(positions)
    velocities = velocities or [()] * count
    accelerations = accelerations or [()] * count
    return [TrajectoryPoint(tuple(p), tuple(v), tuple(a), t)
            for p, v, a, t in zip(positions, velocities, accelerations, times)]


QUINTIC_POINTS = points([[0.5, 0.6], [0.9, 0.3], [1.0, 0.2]], [0.5, 1.2, 2.0],
                        [[0.4, -0.2], [0.3, -0.1], [0.0, 0.0]],
                        [[0.0, 0.1], [-0.5, 0.2], [0.0, 0.0]])


@pytest.mark.parametrize('fields', ['positions', 'velocities', 'accelerations'])
def test_interpolation_follows_what_the_points_carry(fields):
    keep = {'positions': 0, 'velocities': 1, 'accelerations': 2}[fields]
    given = [TrajectoryPoint(p.positions, p.velocities if keep >= 1 else (),
                             p.accelerations if keep >= 2 else (), p.time_from_start)
             for p in QUINTIC_POINTS]
    trajectory = build_joint_trajectory(NAMES, given, MOVING, WIDE)
    assert trajectory.interpolation == ('linear', 'cubic', 'quintic')[keep]
    assert trajectory.duration == 2.0
    # The start is the reference in force, to the degree the interpolation uses.
    start = trajectory.sample(0.0)
    for k in range(keep + 1):
        assert_allclose(start[k], MOVING[k], atol=1e-15)
    # Every point is met exactly where it starts its segment, and continuously from before.
    for point in given:
        exact = trajectory.sample(point.time_from_start)
        before = trajectory.sample(point.time_from_start - 1e-9)
        carried = (point.positions, point.velocities, point.accelerations)[:keep + 1]
        for k, values in enumerate(carried):
            if point is not given[-1]:
                assert_allclose(exact[k], values, atol=1e-15)
            assert_allclose(before[k], values, atol=1e-6)
    # After the last point it is held at rest.
    q, dq, ddq = trajectory.sample(5.0)
    assert_allclose(q, given[-1].positions, atol=0.0)
    assert not dq.any() and not ddq.any()


def test_linear_segments_have_constant_velocity_and_no_acceleration():
    trajectory = build_joint_trajectory(NAMES, points([[0.5, 0.6], [0.9, 0.2]], [1.0, 3.0]),
                                        REST, WIDE)
    for t, slope in ((0.3, [0.4, 0.4]), (1.5, [0.2, -0.2]), (2.9, [0.2, -0.2])):
        _, dq, ddq = trajectory.sample(t)
        assert_allclose(dq, slope, atol=1e-12)
        assert not ddq.any()


def test_joints_are_matched_by_name():
    given = points([[0.6, 0.5], [0.2, 0.9]], [1.0, 2.0])
    swapped = build_joint_trajectory(('joint2', 'joint1'), given, REST, WIDE)
    assert_allclose(swapped.sample(1.0)[0], [0.5, 0.6], atol=0.0)
    assert_allclose(swapped.sample(9.0)[0], [0.9, 0.2], atol=0.0)


def test_no_points_hold_the_start_position():
    trajectory = build_joint_trajectory(NAMES, [], MOVING, WIDE)
    for t in (0.0, 1.0, 100.0):
        q, dq, ddq = trajectory.sample(t)
        assert_allclose(q, MOVING[0], atol=0.0)
        assert not dq.any() and not ddq.any()


@pytest.mark.parametrize('names, given, reason', [
    (('joint1',), points([[0.1]], [1.0]), 'missing'),
    (('joint1', 'joint2', 'joint3'), points([[0.1, 0.2, 0.3]], [1.0]), 'unknown'),
    (('joint1', 'joint1'), points([[0.1, 0.2]], [1.0]), 'duplicate'),
    (NAMES, points([[0.1, 0.2, 0.3]], [1.0]), '3 positions for 2 joint names'),
    (NAMES, points([[0.1, math.nan]], [1.0]), 'finite'),
    (NAMES, points([[0.1, 0.2]], [math.inf]), 'finite'),
    (NAMES, points([[0.1, 0.2], [0.2, 0.3]], [1.0], [[0.0, 0.0]])
     + points([[0.2, 0.3]], [2.0]), 'lacks velocities'),
    (NAMES, points([[0.1, 0.2]], [1.0]) + points([[0.2, 0.3]], [2.0], [[0.0, 0.0]]),
     'has velocities'),
    (NAMES, points([[0.1, 0.2]], [1.0], [[0.0]]), '1 velocities for 2'),
    (NAMES, points([[0.1, 0.2]], [1.0], None, [[0.0, 0.0]]), 'must carry velocities'),
    (NAMES, points([[0.1, 0.2]], [1.0], [[0.1, 0.0]]), 'come to rest'),
    (NAMES, points([[0.1, 0.2]], [1.0], [[0.0, 0.0]], [[0.0, 1.0]]), 'come to rest'),
    (NAMES, points([[0.1, 0.2]], [0.0]), 'must be > 0'),
    (NAMES, points([[0.1, 0.2], [0.3, 0.4]], [1.0, 1.0]), 'must increase'),
    (NAMES, points([[0.1, 0.2], [0.3, 0.4]], [2.0, 1.0]), 'must increase'),
    (NAMES, points([[0.1, 3.5]], [1.0]), 'joint2 at'),
])
def test_bad_trajectories_are_refused_with_the_reason(names, given, reason):
    with pytest.raises(TrajectoryRefused, match=reason):
        build_joint_trajectory(names, given, REST, WIDE)


def test_an_overshoot_between_points_is_outside_the_limits():
    limits = JointLimits((-1.0, -1.0), (1.0, 1.0))
    # Both points are inside, but arriving at 0.95 at 2 rad/s the cubic overshoots 1 rad.
    given = points([[0.95, 0.0], [0.95, 0.0]], [0.5, 1.0], [[2.0, 0.0], [0.0, 0.0]])
    with pytest.raises(TrajectoryRefused, match='between point 0 and point 1'):
        build_joint_trajectory(NAMES, given, REST, limits)
    # Positions only: linear segments stay between their points.
    build_joint_trajectory(NAMES, points([[0.95, 0.0], [0.95, 0.0]], [0.5, 1.0]), REST, limits)


def test_joint_limits_must_be_ordered():
    with pytest.raises(ValueError, match='below its upper'):
        JointLimits((0.0, 1.0), (1.0, 1.0))


def test_timeline_replaces_from_the_start_time():
    first = JointQuintic([0.0, 0.0], [1.0, 1.0], 4.0)
    timeline = ReferenceTimeline(first, 1_000_000_000)
    # Before its start the first trajectory holds its start.
    assert_allclose(timeline.sample(0)[0], [0.0, 0.0], atol=0.0)
    start_ns = 3_000_000_000
    start = timeline.sample(start_ns)
    second = build_joint_trajectory(NAMES, points([[0.2, 0.1]], [1.0], [[0.0, 0.0]]), start,
                                    WIDE)
    timeline.replace(second, start_ns)
    # Before the new start nothing changed; from it on the new trajectory is in force,
    # continuing from the old one's position and velocity.
    assert_allclose(timeline.sample(start_ns - 1)[0], first.sample(2.0 - 1e-9)[0], atol=1e-9)
    for k in range(2):
        assert_allclose(timeline.sample(start_ns)[k], start[k], atol=1e-12)
    assert_allclose(timeline.sample(start_ns + 1_000_000_000)[0], [0.2, 0.1], atol=0.0)
    # A trajectory starting earlier replaces the later one too.
    timeline.replace(JointQuintic([0.5, 0.5], [0.6, 0.6], 1.0), 2_000_000_000)
    assert len(timeline) == 2
    assert_allclose(timeline.sample(start_ns + 5_000_000_000)[0], [0.6, 0.6], atol=0.0)
    timeline.forget_before(2_500_000_000)
    assert len(timeline) == 1
    assert_allclose(timeline.sample(2_500_000_000)[0], JointQuintic(
        [0.5, 0.5], [0.6, 0.6], 1.0).sample(0.5)[0], atol=0.0)


def test_cartesian_points_go_through_ik_on_the_elbow():
    xy = [[0.2, 0.4], [0.35, 0.25], [-0.1, 0.45]]
    for elbow, sign in (('up', 1.0), ('down', -1.0)):
        trajectory = build_cartesian_trajectory(PARAMS, xy, [1.0, 2.0, 3.0], REST, WIDE, elbow)
        assert trajectory.interpolation == 'linear'
        for t, p in zip((1.0, 2.0, 9.0), xy):
            q = trajectory.sample(t)[0]
            assert_allclose(forward_kinematics(PARAMS, q), p, atol=1e-12)
            assert np.sign(q[1]) == sign


def test_cartesian_path_round_the_shoulder_unwinds_q1():
    angles = np.radians([170.0, 200.0, 230.0])
    xy = 0.4 * np.column_stack([np.sin(angles), np.cos(angles)])
    start = (np.array([2.5, 1.0]), np.zeros(2), np.zeros(2))
    limits = JointLimits((-2 * math.pi, -math.pi), (2 * math.pi, math.pi))
    trajectory = build_cartesian_trajectory(PARAMS, xy, [1.0, 2.0, 3.0], start, limits)
    q1 = [trajectory.sample(t)[0][0] for t in (1.0, 2.0, 3.0)]
    # At a fixed reach the shoulder turns with the hand: +30 deg a point, never -330.
    assert_allclose(np.diff(q1), np.diff(angles), atol=1e-12)


def test_cartesian_path_with_an_unreachable_point_is_refused_whole():
    with pytest.raises(TrajectoryRefused, match='point 1 is unreachable'):
        build_cartesian_trajectory(PARAMS, [[0.2, 0.4], [0.9, 0.9]], [1.0, 2.0], REST, WIDE)
    with pytest.raises(TrajectoryRefused, match='point 0 must be finite'):
        build_cartesian_trajectory(PARAMS, [[math.nan, 0.4]], [1.0], REST, WIDE)
    with pytest.raises(TrajectoryRefused, match='must increase'):
        build_cartesian_trajectory(PARAMS, [[0.2, 0.4], [0.3, 0.3]], [2.0, 1.0], REST, WIDE)


def test_start_and_path_times():
    assert start_time_ns(0, 5) == 5
    assert start_time_ns(7, 5) == 7
    # Zero Path stamp: pose stamps are times from now.
    assert path_times(0, [1_000_000_000, 2_500_000_000], 40) == (40, [1.0, 2.5])
    # Nonzero: absolute; the times are counted from the Path stamp.
    start, times = path_times(10_000_000_000, [11_000_000_000, 12_500_000_000], 40)
    assert start == 10_000_000_000
    assert_allclose(times, [1.0, 2.5], atol=1e-12)


def test_a_trajectory_over_before_now_is_refused():
    trajectory = PointTrajectory(REST, [1.0], [[0.3, 0.3]])
    check_not_over(5_000_000_000, trajectory, 6_000_000_000)
    with pytest.raises(TrajectoryRefused, match='ends in the past'):
        check_not_over(5_000_000_000, trajectory, 6_000_000_001)
