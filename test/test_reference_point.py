"""The reference with its acceleration as a one-point JointTrajectory, read and written as CDR."""

import math

from builtin_interfaces.msg import Duration
from lqrfl_ros.ros.cdr import (parse_joint_trajectory, read_serialized_reference_point,
                               reference_point_cdr)
from lqrfl_ros.ros.messages import InvalidMessage
from numpy.testing import assert_array_equal
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint


def test_written_bytes_are_the_standard_message():
    data = reference_point_cdr(12_000_000_345, [0.1, -0.2], [0.3, 0.4], [-5.0, 6.5])
    msg = deserialize_message(data, JointTrajectory)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345)
    assert list(msg.joint_names) == ['joint1', 'joint2']
    assert len(msg.points) == 1
    point = msg.points[0]
    assert list(point.positions) == [0.1, -0.2]
    assert list(point.velocities) == [0.3, 0.4]
    assert list(point.accelerations) == [-5.0, 6.5]
    assert list(point.effort) == []
    assert (point.time_from_start.sec, point.time_from_start.nanosec) == (0, 0)
    stamp, (q, dq, ddq) = read_serialized_reference_point(data)
    assert stamp == 12_000_000_345
    assert_array_equal(ddq, [-5.0, 6.5])


def one_point(names, positions, velocities, accelerations, count=1):
    """Return a serialized JointTrajectory of ``count`` copies of one point."""
    msg = JointTrajectory(joint_names=list(names))
    msg.header.stamp.sec = 3
    for _ in range(count):
        msg.points.append(JointTrajectoryPoint(
            positions=positions, velocities=velocities, accelerations=accelerations,
            effort=[1.0], time_from_start=Duration(sec=1, nanosec=5)))
    return serialize_message(msg)


def test_rclpy_bytes_are_read_with_joints_matched_by_name():
    data = one_point(['joint2', 'joint1'], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])
    stamp, (q, dq, ddq) = read_serialized_reference_point(data)
    assert stamp == 3_000_000_000
    assert_array_equal(q, [2.0, 1.0])
    assert_array_equal(dq, [4.0, 3.0])
    assert_array_equal(ddq, [6.0, 5.0])
    _, names, points = parse_joint_trajectory(data)
    assert names == ['joint2', 'joint1']
    assert points[0][3] == (1.0,) and points[0][4] == 1_000_000_005


@pytest.mark.parametrize('data, reason', [
    (one_point(['joint1', 'joint2'], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], count=2), 'one point'),
    (one_point(['joint1', 'joint2'], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], count=0), 'one point'),
    (one_point(['joint1', 'joint2'], [0.0, 0.0], [0.0, 0.0], [0.0]), 'acceleration has 1'),
    (one_point(['joint1', 'joint2'], [0.0, 0.0], [0.0, 0.0], [math.nan, 0.0]), 'not finite'),
    (one_point(['joint1', 'joint3'], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), 'joint names'),
    (reference_point_cdr(0, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])[:60], 'not a serialized'),
], ids=['two points', 'no point', 'short acceleration', 'nan', 'wrong joint', 'truncated'])
def test_bad_reference_points_are_refused(data, reason):
    with pytest.raises(InvalidMessage, match=reason):
        read_serialized_reference_point(data)
