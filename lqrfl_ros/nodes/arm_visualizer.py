"""
arm_visualizer: the arm drawn as visualization_msgs/MarkerArray for RViz and Foxglove.

Publishes ``arm_markers`` at ``rate`` in ``frame_id`` (the arm plane is its x-y plane):
the two links and three joints from forward kinematics of the latest ``joint_states``
(the joints of ``joint_names``), the
reference as a translucent ghost from ``desired_joint_states``, the hand's trail over the
last ``trail_duration`` seconds of state stamps, the latest ``target_point`` and the end of
the reference in force (``trajectory_goal`` from ik_trajectory), and the outer edge of the
workspace. Headers are stamped from the node clock (sim time in lockstep).

The drawing runs on a steady-clock timer in both time modes: it is no part of the lockstep
handshake, and on the wall clock its cost stays ``rate`` drawings a second whatever the
speed of the simulated time. The states are taken serialized and only the latest is kept;
it is decoded at the drawing. The subscriptions are best effort, so the plant's reliable
writers never wait for this node.
"""

from collections import deque

from geometry_msgs.msg import PointStamped
from lqrfl_ros.core.arm.drawing import link_points, reach
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.arm_parameters import arm_parameter_specs, arm_params_from, joint_names_spec
from lqrfl_ros.ros.cdr import read_serialized_joint_state
from lqrfl_ros.ros.diagnostics import Health, OK, WARN
from lqrfl_ros.ros.markers import marker_array_cdr, MarkerStyle
from lqrfl_ros.ros.messages import check_joint_names, InvalidMessage
from lqrfl_ros.ros.parameters import declare, ParameterSpec
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
from lqrfl_ros.ros.spin import node_main
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

# Only the latest state matters to a drawing.
LATEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.BEST_EFFORT)
# /diagnostics in the 9th millisecond of the 10 ms cycle, which ros/schedule.py leaves free.
HEALTH_PHASE = 0.0094
CIRCLE_SEGMENTS = 96

SPECS = [
    ParameterSpec('rate', 30.0, 'drawings per second (Hz, steady clock in both time modes)',
                  lo=0.1, hi=200.0, read_only=True),
    ParameterSpec('frame_id', 'base_link', 'frame of the markers; the arm plane is its x-y '
                  'plane, the shoulder at its origin'),
    ParameterSpec('trail_duration', 3.0, "length of the hand's trail (s of joint-state "
                  'stamps); 0 = no trail', lo=0.0, hi=600.0),
    ParameterSpec('link_width', 0.015, 'width of the drawn links (m); joints, trail and '
                  'targets are drawn in proportion', lo=1e-4, hi=1.0),
    joint_names_spec(),
] + arm_parameter_specs()


def _styles(width):
    """Return the marker styles by name, every size in proportion to the link width."""
    line, sphere = Marker.LINE_STRIP, Marker.SPHERE_LIST
    blue, ghost = (0.15, 0.35, 0.8, 1.0), (0.15, 0.35, 0.8, 0.3)
    return {
        'links': MarkerStyle('arm', 0, line, (width, 0.0, 0.0), blue),
        'joints': MarkerStyle('arm', 1, sphere, (2.0 * width,) * 3, (0.2, 0.2, 0.2, 1.0)),
        'ghost_links': MarkerStyle('reference', 0, line, (width, 0.0, 0.0), ghost),
        'ghost_joints': MarkerStyle('reference', 1, sphere, (2.0 * width,) * 3,
                                    (0.2, 0.2, 0.2, 0.3)),
        'trail': MarkerStyle('trail', 0, line, (0.3 * width, 0.0, 0.0), (1.0, 0.55, 0.0, 0.9)),
        'target': MarkerStyle('target', 0, sphere, (2.0 * width,) * 3, (0.9, 0.1, 0.1, 0.9)),
        'goal': MarkerStyle('goal', 0, sphere, (1.6 * width,) * 3, (0.1, 0.7, 0.2, 0.9)),
        'workspace': MarkerStyle('workspace', 0, line, (0.2 * width, 0.0, 0.0),
                                 (0.5, 0.5, 0.5, 0.4)),
    }


def _flat(points_xy):
    """Return ``x, y, 0`` for each row of an (n, 2) array, as one flat list of floats."""
    points_xy = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    return np.column_stack([points_xy, np.zeros(len(points_xy))]).ravel().tolist()


class ArmVisualizerNode(Node):
    """The arm drawn as markers."""

    def __init__(self, **kwargs):
        super().__init__('arm_visualizer', **kwargs)
        self.health = Health(self, HEALTH_PHASE)
        declare(self, SPECS, self._apply)
        self._state = self._reference = None
        self._target = self._goal = None
        self._trail = deque()
        self.drawings = 0
        self._pub = self.create_publisher(MarkerArray, topics.ARM_MARKERS, STREAM_QOS)
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, LATEST_QOS,
                                 raw=True)
        self.create_subscription(JointState, topics.DESIRED_JOINT_STATES, self._on_reference,
                                 LATEST_QOS, raw=True)
        self.create_subscription(PointStamped, topics.TARGET_POINT, self._on_target, STREAM_QOS)
        self.create_subscription(PointStamped, topics.TRAJECTORY_GOAL, self._on_goal,
                                 LATCHED_QOS)
        self.create_timer(1.0 / self._config['rate'], self.draw,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.health.add_source(lambda: {'drawings': self.drawings})
        self.health.report(WARN, 'waiting for joint states')

    def _apply(self, values):
        params = arm_params_from(values)
        if not values['frame_id']:
            raise ValueError("frame_id must name a frame, got ''")
        joint_names = check_joint_names(values['joint_names'])
        self._config, self._params, self._joint_names = dict(values), params, joint_names
        self._styles = _styles(values['link_width'])
        angles = np.linspace(0.0, 2.0 * np.pi, CIRCLE_SEGMENTS + 1)
        self._workspace = _flat(reach(params) * np.column_stack([np.sin(angles),
                                                                 np.cos(angles)]))

    def _on_state(self, data):
        self._state = data

    def _on_reference(self, data):
        self._reference = data

    def _on_target(self, msg):
        self._target = (msg.point.x, msg.point.y)

    def _on_goal(self, msg):
        self._goal = (msg.point.x, msg.point.y)

    def _read(self, data, kind):
        """Return ``(stamp_ns, q)`` of serialized joint states, or None (counted) if invalid."""
        if data is None:
            return None
        try:
            stamp, (q, _) = read_serialized_joint_state(data, self._joint_names)
        except InvalidMessage as exc:
            self.health.refuse(kind, str(exc))
            return None
        return stamp, q

    def _update_trail(self, stamp, hand):
        if self._trail and stamp < self._trail[-1][0]:
            self._trail.clear()  # the simulation started over
        if not self._trail or stamp > self._trail[-1][0]:
            self._trail.append((stamp, hand))
        oldest = stamp - int(self._config['trail_duration'] * 1e9)
        while self._trail and self._trail[0][0] < oldest:
            self._trail.popleft()

    def markers(self):
        """Return ``[(MarkerStyle, flat points)]`` of what there is to draw now."""
        styles = self._styles
        markers = [(styles['workspace'], self._workspace)]
        state = self._read(self._state, 'joint_state')
        if state is not None:
            stamp, q = state
            arm = link_points(self._params, q)
            self._update_trail(stamp, arm[2])
            markers += [(styles['links'], _flat(arm)), (styles['joints'], _flat(arm))]
            if len(self._trail) >= 2:
                markers.append((styles['trail'], _flat([hand for _, hand in self._trail])))
        reference = self._read(self._reference, 'reference')
        if reference is not None:
            ghost = _flat(link_points(self._params, reference[1]))
            markers += [(styles['ghost_links'], ghost), (styles['ghost_joints'], ghost)]
        for name, point in (('target', self._target), ('goal', self._goal)):
            if point is not None and np.all(np.isfinite(point)):
                markers.append((styles[name], _flat(point)))
        return markers

    def draw(self):
        """Publish the markers of the latest messages, stamped now."""
        markers = self.markers()
        self._pub.publish(marker_array_cdr(self.get_clock().now().nanoseconds,
                                           self._config['frame_id'], markers))
        self.drawings += 1
        if self._state is not None:
            self.health.report(OK, f'drawing the arm in {self._config["frame_id"]!r}')


def main(argv=None):
    """Run arm_visualizer (``ros2 run lqrfl_ros arm_visualizer``)."""
    return node_main(ArmVisualizerNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
