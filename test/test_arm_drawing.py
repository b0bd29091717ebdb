"""The arm as drawn: link points (ROS-free) and the MarkerArray bytes written for them."""

from lqrfl_ros.core.arm.drawing import link_points, reach
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.kinematics import forward_kinematics
from lqrfl_ros.ros.markers import marker_array_cdr, MarkerStyle
import numpy as np
from numpy.testing import assert_allclose
import pytest
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker, MarkerArray

PARAMS = ArmParams()


def test_link_points_end_at_the_forward_kinematics():
    rng = np.random.default_rng(3)
    q = rng.uniform(-np.pi, np.pi, size=(20, 2))
    points = link_points(PARAMS, q)
    assert points.shape == (20, 3, 2)
    for qk, (shoulder, elbow, hand) in zip(q, points):
        assert_allclose(shoulder, [0.0, 0.0], atol=0.0)
        assert_allclose(np.linalg.norm(elbow), PARAMS.l1, atol=1e-12)
        assert_allclose(np.linalg.norm(hand - elbow), PARAMS.l2, atol=1e-12)
        assert_allclose(hand, forward_kinematics(PARAMS, qk), atol=1e-15)
        assert_allclose(link_points(PARAMS, qk), [shoulder, elbow, hand], atol=0.0)
    # Angles from the y axis: at zero the arm points up.
    assert_allclose(link_points(PARAMS, [0.0, 0.0])[2], [0.0, reach(PARAMS)], atol=0.0)
    with pytest.raises(ValueError, match='shape'):
        link_points(PARAMS, [0.0, 0.0, 0.0])


# Colours exact in float32, so that the decoded message equals the one built.
STYLES = [MarkerStyle('arm', 0, Marker.LINE_STRIP, (0.015, 0.0, 0.0), (0.125, 0.25, 0.375, 1.0)),
          MarkerStyle('a_longer_namespace', 7, Marker.SPHERE_LIST, (0.03, 0.03, 0.03),
                      (1.0, 0.5, 0.25, 0.5))]


def rclpy_marker_array(stamp_ns, frame_id, markers):
    """Return the same MarkerArray built from rclpy objects."""
    from geometry_msgs.msg import Point
    from lqrfl_ros.ros.modes import ns_to_stamp
    array = MarkerArray()
    for style, points in markers:
        marker = Marker(ns=style.ns, id=style.id, type=style.type, action=Marker.ADD)
        marker.header.stamp, marker.header.frame_id = ns_to_stamp(stamp_ns), frame_id
        marker.pose.orientation.w = 1.0
        marker.scale.x, marker.scale.y, marker.scale.z = style.scale
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = style.color
        marker.points = [Point(x=points[i], y=points[i + 1], z=points[i + 2])
                         for i in range(0, len(points), 3)]
        array.markers.append(marker)
    return array


@pytest.mark.parametrize('counts', [(), (0,), (3,), (3, 0, 1), (90, 3, 0, 3, 1)])
def test_marker_bytes_are_the_standard_message(counts):
    rng = np.random.default_rng(len(counts))
    markers = [(STYLES[k % 2], rng.normal(size=3 * count).tolist())
               for k, count in enumerate(counts)]
    for frame in ('base_link', 'w'):
        data = marker_array_cdr(1_234_567_890_123, frame, markers)
        expected = rclpy_marker_array(1_234_567_890_123, frame, markers)
        # rclpy's own bytes leave their padding unset, so they cannot be compared byte for
        # byte: the decoded message must be the one built field by field.
        assert deserialize_message(data, MarkerArray) == expected
