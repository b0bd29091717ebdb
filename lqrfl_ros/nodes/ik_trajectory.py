"""
ik_trajectory: the reference, converted to joint space through inverse kinematics.

Publishes ``desired_joint_states`` (JointState: position and velocity) at ``publish_rate``
(realtime) or, in lockstep, once per plant step with the stamp of that step's joint state.
Subscribes ``target_point`` (PointStamped in the arm plane, metres) to retarget live: the reference
then moves there along a joint-space quintic of ``retarget_duration``. An unreachable or
invalid target is refused with the reason and the current reference is kept.
"""

from geometry_msgs.msg import PointStamped
from lqrfl_ros.core.arm.kinematics import check_elbow, ELBOWS, inverse_kinematics
from lqrfl_ros.core.reference.trajectories import (JointQuintic, trajectory_from_config,
                                                   trajectory_keys, trajectory_types)
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.arm_parameters import arm_parameter_specs, arm_params_from
from lqrfl_ros.ros.cdr import header_stamp_ns, joint_state_cdr
from lqrfl_ros.ros.diagnostics import Health, OK
from lqrfl_ros.ros.modes import check_mode
from lqrfl_ros.ros.parameters import declare, ParameterSpec
from lqrfl_ros.ros.qos import STREAM_QOS
from lqrfl_ros.ros.schedule import check_phase, HEALTH_PHASES, PhasedTimer, REFERENCE_PHASE
from lqrfl_ros.ros.spin import node_main
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

# One ROS parameter per trajectory_from_config key; the 'trajectory' parameter picks the type
# and only that type's keys are passed on.
TRAJECTORY_SPECS = [
    ParameterSpec('q_target_deg', [75.0, 45.0], 'step: target joint angles (deg)'),
    ParameterSpec('t_step', 0.0, 'step: time of the step (s)', lo=0.0, hi=1e6),
    ParameterSpec('q_start_deg', [0.0, 0.0], 'step / quintic: start joint angles (deg)'),
    ParameterSpec('q_goal_deg', [75.0, 45.0], 'quintic: goal joint angles (deg)'),
    ParameterSpec('duration', 2.0, 'quintic / line: motion time (s)', lo=1e-3, hi=1e6),
    ParameterSpec('t_start', 0.0, 'quintic: start time (s)', lo=0.0, hi=1e6),
    ParameterSpec('waypoints_deg', [0.0, 0.0, 75.0, 45.0], 'joint_waypoints: flat '
                  '[q1, q2, q1, q2, ...] (deg)'),
    ParameterSpec('segment_durations', [2.0], 'waypoints: time of each segment (s)'),
    ParameterSpec('p_start', [0.2, 0.4], 'line: start point [x, y] (m)'),
    ParameterSpec('p_goal', [0.4, 0.2], 'line: goal point [x, y] (m)'),
    ParameterSpec('center', [0.3, 0.3], 'circle / figure_eight: centre [x, y] (m)'),
    ParameterSpec('radius', 0.1, 'circle: radius (m)', lo=1e-6, hi=10.0),
    ParameterSpec('period', 4.0, 'circle / figure_eight: period (s)', lo=1e-3, hi=1e6),
    ParameterSpec('phase_deg', 0.0, 'circle: start phase (deg)', lo=-360.0, hi=360.0),
    ParameterSpec('width', 0.2, 'figure_eight: full width (m)', lo=1e-6, hi=10.0),
    ParameterSpec('height', 0.1, 'figure_eight: full height (m)', lo=1e-6, hi=10.0),
    ParameterSpec('points', [0.2, 0.4, 0.4, 0.2], 'cartesian_waypoints: flat [x, y, ...] (m)'),
    ParameterSpec('elbow', 'up', f'IK branch, one of {ELBOWS} (q2 >= 0 is up)'),
]

SPECS = [
    ParameterSpec('mode', 'realtime', "'realtime' (timer) or 'lockstep' (one reference per "
                  'joint state, stamped with its simulated time)', read_only=True),
    ParameterSpec('publish_rate', 100.0, 'reference rate in realtime mode (Hz); the controller '
                  'holds it with its velocity in between',
                  lo=1.0, hi=10000.0, read_only=True),
    ParameterSpec('tick_phase', REFERENCE_PHASE, 'realtime: offset (s) of the reference ticks '
                  'from whole multiples of the period on the system clock (see doc/timing.md)',
                  lo=0.0, hi=1.0, read_only=True),
    ParameterSpec('trajectory', 'step', f'trajectory type, one of {list(trajectory_types())}'),
    ParameterSpec('retarget_duration', 2.0, 'time to move to a new target_point (s)',
                  lo=1e-3, hi=1e3),
] + TRAJECTORY_SPECS + arm_parameter_specs()


def trajectory_spec(values):
    """Return the trajectory_from_config mapping selected by the parameter values."""
    kind = values['trajectory']
    required, optional = trajectory_keys(kind)
    spec = {'type': kind}
    spec.update({key: values[key] for key in (*required, *optional)})
    return spec


class IkTrajectory(Node):
    """The reference generator."""

    def __init__(self, **kwargs):
        super().__init__('ik_trajectory', **kwargs)
        self.health = Health(self, HEALTH_PHASES['ik_trajectory'])
        self._trajectory = None
        self._origin = None
        declare(self, SPECS, self._apply)
        self._pub = self.create_publisher(JointState, topics.DESIRED_JOINT_STATES, STREAM_QOS)
        self.create_subscription(PointStamped, topics.TARGET_POINT, self._on_target, STREAM_QOS)
        if self._config['mode'] == 'lockstep':
            # Only the stamp is needed: take the state serialized and read the stamp alone.
            self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, STREAM_QOS,
                                     raw=True)
        else:
            PhasedTimer(self, 1.0 / self._config['publish_rate'], self._tick,
                        self._config['tick_phase'])
        self.health.report(OK, f'publishing a {self._config["trajectory"]} reference')

    def _apply(self, values):
        check_mode(values['mode'])
        check_elbow(values['elbow'])
        check_phase(values['tick_phase'], 1.0 / values['publish_rate'])
        params = arm_params_from(values)
        trajectory = trajectory_from_config(trajectory_spec(values), params)
        self._config, self._params = dict(values), params
        self._set_trajectory(trajectory)

    def _set_trajectory(self, trajectory):
        # A new trajectory starts at the current time (the first sample for the first one).
        self._trajectory = trajectory
        self._origin = None

    def _time(self, now_ns):
        if self._origin is None:
            self._origin = now_ns if self._config['mode'] == 'realtime' else 0
        return (now_ns - self._origin) * 1e-9

    def _on_target(self, msg):
        target = np.array([msg.point.x, msg.point.y], dtype=float)
        try:
            if not np.all(np.isfinite(target)):
                raise ValueError(f'target is not finite: {target.tolist()}')
            q_goal = inverse_kinematics(self._params, target, self._config['elbow'])
            now_ns = self.get_clock().now().nanoseconds
            q_now = self._trajectory.sample(self._time(now_ns))[0]
            move = JointQuintic(q_now, q_goal, self._config['retarget_duration'])
        except (TypeError, ValueError) as exc:
            self.health.refuse('target_point', str(exc))
            return
        self.health.log(OK, 'retarget', f'retargeting to {target.tolist()} m, q = '
                                        f'{np.degrees(q_goal).round(2).tolist()} deg')
        self._set_trajectory(move)
        if self._config['mode'] == 'lockstep':
            self._origin = now_ns

    def _publish(self, stamp_ns, t):
        q_ref, dq_ref, _ = self._trajectory.sample(t)
        self._pub.publish(joint_state_cdr(stamp_ns, q_ref.tolist(), dq_ref.tolist()))

    def _tick(self):
        now_ns = self.get_clock().now().nanoseconds
        self._publish(now_ns, self._time(now_ns))

    def _on_state(self, data):
        # A re-sent state (lockstep start-up) is answered again: the first reference may have
        # gone out before the controller had matched this publisher.
        stamp = header_stamp_ns(data)
        if stamp is not None:
            self._publish(stamp, self._time(stamp))


def main(argv=None):
    """Run ik_trajectory (``ros2 run lqrfl_ros ik_trajectory``)."""
    return node_main(IkTrajectory, argv)


if __name__ == '__main__':
    raise SystemExit(main())
