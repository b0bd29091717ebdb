"""Tests for the reference generators and the trajectory factory."""

import inspect

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.kinematics import (forward_kinematics, jacobian, jacobian_dot,
                                           SingularityError, WorkspaceError)
from lqrfl_ros.core.reference.generators import (_FACTORY, CartesianCircle,
                                                 CartesianFigureEight, CartesianLine,
                                                 CartesianPath, CartesianWaypoints,
                                                 JointQuintic, JointStep, JointWaypoints,
                                                 quintic_blend, trajectory_from_config,
                                                 TRAJECTORY_KEYS, trajectory_keys,
                                                 trajectory_types)
from lqrfl_ros.core.validation import NonFiniteError
import numpy as np
from numpy.testing import assert_array_equal
import pytest

PARAMS = ArmParams()


def smooth_trajectories():
    """Return one of each smooth trajectory type, named for the test ids."""
    return {
        'quintic': JointQuintic([0.1, -0.2], np.radians([75.0, 45.0]), 2.0, t_start=0.5),
        'joint_waypoints': JointWaypoints([[0.0, 0.5], [1.0, 1.2], [-0.5, 0.8]], [1.0, 1.5]),
        'line': CartesianLine([0.2, 0.4], [-0.3, 0.35], 2.0, PARAMS, 'down'),
        'circle': CartesianCircle([0.1, 0.35], 0.12, 3.0, PARAMS, 'up', phase=0.3),
        'shoulder_circle': CartesianCircle([0.0, 0.0], 0.4, 4.0, PARAMS, 'down'),
        'figure_eight': CartesianFigureEight([0.0, 0.4], 0.3, 0.15, 4.0, PARAMS, 'up'),
        'cartesian_waypoints': CartesianWaypoints([[0.3, 0.3], [-0.3, 0.3], [-0.2, 0.5]],
                                                  [1.0, 2.0], PARAMS, 'up'),
    }


SMOOTH = smooth_trajectories()
CARTESIAN = {name: traj for name, traj in SMOOTH.items() if isinstance(traj, CartesianPath)}


def interior_times(trajectory, count=37):
    """Return times inside the motion, away from t = 0 where periodic paths start abruptly."""
    end = trajectory.duration if np.isfinite(trajectory.duration) else 2.5 * trajectory.period
    return np.linspace(0.01, end - 0.01, count)


@pytest.mark.parametrize('name', sorted(SMOOTH))
def test_rates_match_finite_differences(name):
    trajectory, h = SMOOTH[name], 1e-5
    for t in interior_times(trajectory):
        q, dq, ddq = trajectory.sample(t)
        q_plus, dq_plus, _ = trajectory.sample(t + h)
        q_minus, dq_minus, _ = trajectory.sample(t - h)
        np.testing.assert_allclose(dq, (q_plus - q_minus) / (2.0 * h), atol=1e-6)
        np.testing.assert_allclose(ddq, (dq_plus - dq_minus) / (2.0 * h), atol=1e-5)


@pytest.mark.parametrize('name', sorted(SMOOTH))
def test_samples_are_float_arrays_of_shape_2(name):
    for value in SMOOTH[name].sample(0.7):
        assert isinstance(value, np.ndarray)
        assert value.shape == (2,)
        assert value.dtype == float


@pytest.mark.parametrize('name', sorted(CARTESIAN))
def test_cartesian_references_follow_the_path(name):
    trajectory = CARTESIAN[name]
    for t in interior_times(trajectory):
        q, dq, ddq = trajectory.sample(t)
        p, dp, ddp = trajectory.cartesian_sample(t)
        np.testing.assert_allclose(forward_kinematics(PARAMS, q), p, atol=1e-10)
        np.testing.assert_allclose(jacobian(PARAMS, q) @ dq, dp, atol=1e-10)
        np.testing.assert_allclose(
            jacobian(PARAMS, q) @ ddq + jacobian_dot(PARAMS, q, dq) @ dq, ddp, atol=1e-10)


@pytest.mark.parametrize('name', sorted(CARTESIAN))
def test_cartesian_references_keep_their_elbow(name):
    trajectory = CARTESIAN[name]
    q2 = np.array([trajectory.sample(t)[0][1] for t in interior_times(trajectory)])
    assert np.all(q2 > 0.0) if trajectory.elbow == 'up' else np.all(q2 < 0.0)


def test_circle_around_the_shoulder_winds_q1_continuously():
    trajectory = SMOOTH['shoulder_circle']
    times = np.linspace(0.0, 3.0 * trajectory.period, 3001)
    q1 = np.array([trajectory.sample(t)[0][0] for t in times])
    assert np.max(np.abs(np.diff(q1))) < 0.01
    # Counterclockwise in x-y is decreasing q1: angles turn from +y towards +x.
    np.testing.assert_allclose(q1[-1] - q1[0], -3.0 * 2.0 * np.pi, atol=1e-9)


def test_quintic_boundary_conditions_are_exact():
    q_start, q_goal = np.array([0.1, -0.2]), np.radians([75.0, 45.0])
    trajectory = JointQuintic(q_start, q_goal, 2.0, t_start=0.5)
    assert trajectory.duration == 2.5
    for t, q_expected in [(0.5, q_start), (2.5, q_goal)]:
        q, dq, ddq = trajectory.sample(t)
        np.testing.assert_array_equal(q, q_expected)
        np.testing.assert_array_equal(dq, np.zeros(2))
        np.testing.assert_array_equal(ddq, np.zeros(2))
    np.testing.assert_allclose(trajectory.sample(1.5)[0], (q_start + q_goal) / 2.0)


def test_quintic_blend_peak_velocity():
    _, velocity, _ = quintic_blend(np.zeros(2), np.ones(2), 2.0, 1.0)
    np.testing.assert_allclose(velocity, [15.0 / 16.0, 15.0 / 16.0])


@pytest.mark.parametrize('name', sorted(SMOOTH))
def test_time_is_clipped_to_hold_start_and_end(name):
    trajectory = SMOOTH[name]
    q_before, dq_before, ddq_before = trajectory.sample(-3.0)
    np.testing.assert_allclose(q_before, trajectory.sample(0.0)[0], atol=1e-15)
    np.testing.assert_array_equal(dq_before, np.zeros(2))
    np.testing.assert_array_equal(ddq_before, np.zeros(2))
    if np.isfinite(trajectory.duration):
        q_after, dq_after, ddq_after = trajectory.sample(trajectory.duration + 5.0)
        np.testing.assert_allclose(q_after, trajectory.sample(trajectory.duration)[0],
                                   atol=1e-15)
        np.testing.assert_array_equal(dq_after, np.zeros(2))
        np.testing.assert_array_equal(ddq_after, np.zeros(2))


def test_joint_waypoints_pass_through_each_waypoint_at_rest():
    waypoints = np.array([[0.0, 0.5], [1.0, 1.2], [-0.5, 0.8]])
    trajectory = JointWaypoints(waypoints, [1.0, 1.5])
    assert trajectory.duration == 2.5
    for t, q_expected in zip([0.0, 1.0, 2.5], waypoints):
        q, dq, ddq = trajectory.sample(t)
        np.testing.assert_array_equal(q, q_expected)
        np.testing.assert_array_equal(dq, np.zeros(2))


def test_step_holds_start_then_target():
    trajectory = JointStep(np.radians([75.0, 45.0]), t_step=1.0, q_start=[0.1, 0.2])
    np.testing.assert_array_equal(trajectory.sample(0.5)[0], [0.1, 0.2])
    np.testing.assert_array_equal(trajectory.sample(-1.0)[0], [0.1, 0.2])
    for t in [1.0, 7.0]:
        q, dq, ddq = trajectory.sample(t)
        np.testing.assert_array_equal(q, np.radians([75.0, 45.0]))
        np.testing.assert_array_equal(dq, np.zeros(2))
        np.testing.assert_array_equal(ddq, np.zeros(2))


def test_step_defaults_to_the_paper_scenario_from_rest():
    trajectory = trajectory_from_config({'type': 'step', 'q_target_deg': [75, 45]}, PARAMS)
    np.testing.assert_array_equal(trajectory.sample(-0.1)[0], np.zeros(2))
    np.testing.assert_allclose(trajectory.sample(0.0)[0], np.radians([75.0, 45.0]))


def test_circle_partly_outside_the_workspace_is_refused():
    with pytest.raises(WorkspaceError, match=r'CartesianCircle .* annulus \[0\.12, 0\.64\]'):
        CartesianCircle([0.0, 0.55], 0.15, 4.0, PARAMS)


def test_path_through_the_inner_hole_is_refused():
    with pytest.raises(WorkspaceError, match='CartesianLine'):
        CartesianLine([0.3, 0.0], [-0.3, 0.0], 2.0, PARAMS)


def test_path_reaching_a_singularity_is_refused():
    with pytest.raises(SingularityError, match=r'CartesianLine is not trackable at t=1\.99'):
        CartesianLine([0.0, 0.3], [0.0, PARAMS.l1 + PARAMS.l2], 2.0, PARAMS)


def test_cartesian_path_needs_exactly_one_of_duration_and_period():
    with pytest.raises(ValueError, match='exactly one of duration'):
        CartesianPath(lambda t: (np.array([0.0, 0.4]), np.zeros(2), np.zeros(2)), PARAMS)


@pytest.mark.parametrize('build, match', [
    (lambda: JointQuintic([0, 0], [1, 1], 0.0), 'duration must be > 0'),
    (lambda: JointQuintic([0, 0], [np.nan, 1], 1.0), 'q_goal must be finite'),
    (lambda: JointStep([0, 0], t_step=-1.0), 't_step must be >= 0'),
    (lambda: JointWaypoints([[0, 0]], []), 'at least 2 points'),
    (lambda: JointWaypoints([[0, 0], [1, 1]], [1.0, 2.0]), r'shape \(1,\)'),
    (lambda: JointWaypoints([[0, 0], [1, 1]], [-1.0]), 'must all be > 0'),
    (lambda: CartesianCircle([0, 0.4], 0.1, 2.0, PARAMS, elbow='left'), 'elbow must be'),
])
def test_bad_constructor_arguments_raise(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_nan_time_raises():
    with pytest.raises(NonFiniteError):
        SMOOTH['quintic'].sample(np.nan)


@pytest.mark.parametrize('spec, expected', [
    ({'type': 'quintic', 'q_start_deg': [0, 0], 'q_goal_deg': [75, 45], 'duration': 2.0},
     JointQuintic([0, 0], np.radians([75, 45]), 2.0)),
    ({'type': 'joint_waypoints', 'waypoints_deg': [0, 0, 90, 45, 30, 60],
      'segment_durations': [1, 2]},
     JointWaypoints(np.radians([[0, 0], [90, 45], [30, 60]]), [1, 2])),
    ({'type': 'line', 'p_start': [0.2, 0.4], 'p_goal': [-0.3, 0.35], 'duration': 2.0,
      'elbow': 'down'}, SMOOTH['line']),
    ({'type': 'circle', 'center': [0.1, 0.35], 'radius': 0.12, 'period': 3.0,
      'phase_deg': np.degrees(0.3)}, SMOOTH['circle']),
    ({'type': 'figure_eight', 'center': [0.0, 0.4], 'width': 0.3, 'height': 0.15,
      'period': 4.0}, SMOOTH['figure_eight']),
    ({'type': 'cartesian_waypoints', 'points': [[0.3, 0.3], [-0.3, 0.3], [-0.2, 0.5]],
      'segment_durations': [1.0, 2.0]}, SMOOTH['cartesian_waypoints']),
])
def test_factory_builds_the_same_trajectory_as_the_constructor(spec, expected):
    trajectory = trajectory_from_config(spec, PARAMS)
    assert type(trajectory) is type(expected)
    assert trajectory.duration == expected.duration
    for t in [0.0, 0.4, 1.3, 2.9]:
        for got, want in zip(trajectory.sample(t), expected.sample(t)):
            np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize('spec, match', [
    ({'type': 'spiral'}, r"one of \['cartesian_waypoints', 'circle', .*got 'spiral'"),
    ({'q_target_deg': [1, 2]}, 'trajectory type must be one of'),
    ({'type': 'step'}, r"missing keys \['q_target_deg'\].*optional \['t_step', 'q_start_deg'\]"),
    ({'type': 'step', 'q_target': [1, 2]}, r"unknown keys \['q_target'\]"),
    ({'type': 'circle', 'center': [0, 0.4], 'radius': 0.1},
     r"missing keys \['period'\].*required \['center', 'radius', 'period'\]"),
    ({'type': 'joint_waypoints', 'waypoints_deg': [0, 0, 90], 'segment_durations': [1]},
     'even number of values'),
])
def test_factory_errors_name_the_valid_keys(spec, match):
    with pytest.raises(ValueError, match=match):
        trajectory_from_config(spec, PARAMS)


def test_factory_rejects_non_mapping_and_non_numeric_degrees():
    with pytest.raises(TypeError, match='mapping'):
        trajectory_from_config([('type', 'step')], PARAMS)
    with pytest.raises(TypeError, match='q_target_deg must be numeric'):
        trajectory_from_config({'type': 'step', 'q_target_deg': ['a', 'b']}, PARAMS)


def test_factory_refuses_an_unreachable_circle():
    with pytest.raises(WorkspaceError):
        trajectory_from_config({'type': 'circle', 'center': [0.0, 0.6], 'radius': 0.1,
                                'period': 2.0}, PARAMS)


def test_every_key_is_declared_once_with_its_constructors_default():
    """The keys the nodes declare are those the types take, and agree on optional defaults."""
    defaults = {key.name: key.default for key in TRAJECTORY_KEYS}
    assert len(defaults) == len(TRAJECTORY_KEYS)
    used = set()
    for kind in trajectory_types():
        required, optional = trajectory_keys(kind)
        used.update(required, optional)
        signature = inspect.signature(_FACTORY[kind][0]).parameters
        for name in optional:
            own = signature[name.removesuffix('_deg')].default
            given = np.radians(defaults[name]) if name.endswith('_deg') else defaults[name]
            if name == 'elbow':
                assert given == own
            else:
                # A start of None is zeros (JointStep's q_start).
                assert_array_equal(given, np.zeros(2) if own is None else own)
    assert used == set(defaults)
