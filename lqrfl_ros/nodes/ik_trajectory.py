"""
ik_trajectory: the reference, converted to joint space through inverse kinematics.

Publishes the reference at ``publish_rate`` (realtime) or, in lockstep, once per plant step
with the stamp of that step's joint state, twice: ``desired_joint_states`` (JointState:
position and velocity) and ``desired_trajectory_point`` (a JointTrajectory of one point:
positions, velocities and accelerations, ``time_from_start`` zero), both with the same
stamp, naming the joints ``joint_names``. ``trajectory_goal`` (PointStamped, latched) is
where the reference in force ends (x and y NaN while a periodic trajectory, which has no
end, is in force).

Three inputs replace the reference while it runs (doc/trajectories.md):

- ``target_point`` (PointStamped in the arm plane, metres): the reference moves there along
  a joint-space quintic of ``retarget_duration``;
- ``~/joint_trajectory`` (trajectory_msgs/JointTrajectory), with the semantics of
  joint_trajectory_controller's topic: a zero stamp starts now, points at
  ``time_from_start``, interpolation from what the points carry;
- ``~/cartesian_path`` (nav_msgs/Path, x-y in the arm plane): each pose through IK.

An invalid input is refused whole with the reason (counted on ``/diagnostics``) and the
reference stays as it was; so is one the arm cannot follow, faster than
``max_joint_speed`` or needing more torque than ``tau_max`` of the arm model
(core/reference/feasibility.py), configured or received.

A trajectory or path of up to 1000 points takes longer to read, build and check than a
control period, so the callback only checks its size and stamp and samples the reference
at its start; the rest runs in a worker process (``core/background.py``) while the
references go on. The result is taken within a few milliseconds of its end, and in
lockstep before the next reference is answered, so which one first follows it does not
depend on the build's speed. A newer trajectory, path, target or parameter change
supersedes one still building (counted ``superseded_<kind>``).
"""

from geometry_msgs.msg import PointStamped
from lqrfl_ros.core.arm.kinematics import (check_elbow, forward_kinematics,
                                           inverse_kinematics, SingularityError,
                                           WorkspaceError)
from lqrfl_ros.core.background import BackgroundBuild, worker_pool
from lqrfl_ros.core.reference.feasibility import check_followable, MotionLimits
from lqrfl_ros.core.reference.generators import (JointQuintic, MAX_ANGLE_DEG,
                                                 trajectory_from_config, TRAJECTORY_KEYS,
                                                 trajectory_keys, trajectory_types)
from lqrfl_ros.core.reference.joint_trajectory import (
    build_cartesian_trajectory, build_joint_trajectory, check_not_over, JointLimits,
    path_times, ReferenceTimeline, start_time_ns, TrajectoryPoint)
from lqrfl_ros.nodes.plant_sim import MAX_SPEED, MAX_TORQUE
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.arm_parameters import arm_parameter_specs, arm_params_from, joint_names_spec
from lqrfl_ros.ros.cdr import (check_size, header_stamp_ns, joint_state_cdr,
                               parse_joint_trajectory, parse_path, reference_point_cdr)
from lqrfl_ros.ros.diagnostics import Health, OK
from lqrfl_ros.ros.messages import check_joint_names, InvalidMessage
from lqrfl_ros.ros.modes import check_mode, ns_to_stamp
from lqrfl_ros.ros.parameters import declare, ParameterSpec
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
from lqrfl_ros.ros.schedule import check_phase, HEALTH_PHASES, PhasedTimer, REFERENCE_PHASE
from lqrfl_ros.ros.spin import node_main
from nav_msgs.msg import Path
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

# How often (s, steady clock) a node with a build pending looks whether it has ended.
BUILD_POLL_PERIOD = 0.005

# One ROS parameter per trajectory_from_config key; the 'trajectory' parameter picks the type
# and only that type's keys are passed on.
TRAJECTORY_SPECS = [ParameterSpec(key.name, key.default, key.description, key.lo, key.hi)
                    for key in TRAJECTORY_KEYS]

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
    ParameterSpec('joint_min_deg', [-180.0, -180.0], 'lower joint limits [q1, q2] (deg) of '
                  'what target_point, ~/joint_trajectory and ~/cartesian_path ask for; '
                  'refused whole beyond them', lo=-MAX_ANGLE_DEG, hi=MAX_ANGLE_DEG),
    ParameterSpec('joint_max_deg', [180.0, 180.0], 'upper joint limits [q1, q2] (deg), as '
                  'joint_min_deg', lo=-MAX_ANGLE_DEG, hi=MAX_ANGLE_DEG),
    ParameterSpec('max_joint_speed', 20.0, 'the fastest a reference may turn a joint (rad/s); '
                  'faster ones are refused whole', lo=1e-3, hi=MAX_SPEED),
    ParameterSpec('tau_max', [10.0, 10.0], 'the torque per joint (N m) a reference may need '
                  "of the arm model (the plant's torque limit); references needing more are "
                  'refused whole', lo=1e-3, hi=MAX_TORQUE),
] + TRAJECTORY_SPECS + [joint_names_spec()] + arm_parameter_specs()


def trajectory_spec(values, kind=None):
    """Return the trajectory_from_config mapping of ``kind`` (default: the one selected)."""
    kind = values['trajectory'] if kind is None else kind
    required, optional = trajectory_keys(kind)
    spec = {'type': kind}
    spec.update({key: values[key] for key in (*required, *optional)})
    return spec


def check_unused_trajectories(values, params):
    """
    Check the parameters of every trajectory type not selected as the selected one's are.

    Each is built, so NaN, inf, empty or misshapen arrays are refused (with the type in
    the reason) whichever type is in force. Where a path lies is left to the time it is
    selected: whether it is reachable depends on the arm, which may change before then.
    """
    for kind in trajectory_types():
        if kind == values['trajectory']:
            continue
        try:
            trajectory_from_config(trajectory_spec(values, kind), params)
        except (WorkspaceError, SingularityError):
            pass
        except (TypeError, ValueError) as exc:
            raise ValueError(f'trajectory {kind!r} (not in use): {exc}') from exc


def received_joint_trajectory(data, start_state, context):
    """
    Return the checked trajectory of a serialized JointTrajectory, or raise to refuse it.

    Runs in the worker process. ``start_state`` is the reference in force at the start;
    ``context`` what the node had at receipt: ``start_ns``, ``now_ns``, the arm ``params``,
    the joint ``limits``, ``joint_names``, the IK ``elbow`` and the ``motion`` limits.
    """
    _, names, points = parse_joint_trajectory(data)
    points = [TrajectoryPoint(positions, velocities, accelerations, time_ns * 1e-9)
              for positions, velocities, accelerations, _, time_ns in points]
    return _followable(build_joint_trajectory(names, points, start_state, context['limits'],
                                              context['joint_names']), context)


def received_cartesian_path(data, start_state, context):
    """Return the checked trajectory of a serialized nav_msgs/Path, as for a trajectory."""
    stamp, poses = parse_path(data)
    _, times = path_times(stamp, [pose[0] for pose in poses], context['now_ns'])
    return _followable(build_cartesian_trajectory(
        context['params'], [(x, y) for _, x, y in poses], times, start_state,
        context['limits'], context['elbow']), context)


def _followable(trajectory, context):
    check_not_over(context['start_ns'], trajectory, context['now_ns'])
    check_followable(trajectory, context['params'], context['motion'])
    return trajectory


RECEIVED = {'joint_trajectory': (JointTrajectory, received_joint_trajectory),
            'cartesian_path': (Path, received_cartesian_path)}


class IkTrajectoryNode(Node):
    """The reference generator."""

    def __init__(self, **kwargs):
        super().__init__('ik_trajectory', **kwargs)
        self.health = Health(self, HEALTH_PHASES['ik_trajectory'])
        self._timeline = None
        self._builds = BackgroundBuild(worker_pool)
        self._poll = None
        # Before declare: the configured trajectory's goal goes out when it is applied.
        self._goal_pub = self.create_publisher(PointStamped, topics.TRAJECTORY_GOAL,
                                               LATCHED_QOS)
        declare(self, SPECS, self._apply)
        # Before the loop runs: spawning the worker takes tens of ms (core/background.py).
        self._builds.start('lqrfl_ros.nodes.ik_trajectory')
        self._pub = self.create_publisher(JointState, topics.DESIRED_JOINT_STATES, STREAM_QOS)
        self._point_pub = self.create_publisher(JointTrajectory, topics.DESIRED_TRAJECTORY_POINT,
                                                STREAM_QOS)
        self.create_subscription(PointStamped, topics.TARGET_POINT, self._on_target, STREAM_QOS)
        # Serialized: a big trajectory or path is refused by its size before it is decoded
        # (ros/cdr.py), and only the fields used are read.
        self.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY,
                                 self._on_joint_trajectory, STREAM_QOS, raw=True)
        self.create_subscription(Path, topics.CARTESIAN_PATH, self._on_cartesian_path,
                                 STREAM_QOS, raw=True)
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
        limits = JointLimits(np.radians(values['joint_min_deg']),
                             np.radians(values['joint_max_deg']))
        params = arm_params_from(values)
        joint_names = check_joint_names(values['joint_names'])
        motion = MotionLimits(values['max_joint_speed'], values['tau_max'])
        trajectory = trajectory_from_config(trajectory_spec(values), params)
        check_followable(trajectory, params, motion)
        check_unused_trajectories(values, params)
        self._config, self._params, self._limits = dict(values), params, limits
        self._joint_names = joint_names
        self._motion = motion
        # The configured trajectory starts at the first sample (the start of the run).
        self._configured, self._timeline = trajectory, None
        self._supersede()
        self._publish_goal(trajectory)

    def destroy_node(self):
        """Destroy the node and end the worker process of the received trajectories."""
        self._builds.close()
        super().destroy_node()

    def _timeline_at(self, now_ns):
        if self._timeline is None:
            origin = now_ns if self._config['mode'] == 'realtime' else 0
            self._timeline = ReferenceTimeline(self._configured, origin)
        return self._timeline

    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    def _publish_goal(self, trajectory):
        """Publish where ``trajectory`` ends: NaN for a periodic one, which has no end."""
        goal = (forward_kinematics(self._params, trajectory.sample(trajectory.duration)[0])
                if np.isfinite(trajectory.duration) else np.full(2, np.nan))
        msg = PointStamped()
        msg.header.stamp = ns_to_stamp(self._now_ns())
        msg.point.x, msg.point.y = goal.tolist()
        self._goal_pub.publish(msg)

    def _on_target(self, msg):
        target = np.array([msg.point.x, msg.point.y], dtype=float)
        now_ns = self._now_ns()
        self._supersede()
        try:
            if not np.all(np.isfinite(target)):
                raise ValueError(f'target is not finite: {target.tolist()}')
            q_goal = inverse_kinematics(self._params, target, self._config['elbow'])
            problem = self._limits.violation(q_goal.tolist())
            if problem is not None:
                raise ValueError(f'target {target.tolist()} m needs {problem}')
            q_now = self._timeline_at(now_ns).sample(now_ns)[0]
            move = JointQuintic(q_now, q_goal, self._config['retarget_duration'])
            check_followable(move, self._params, self._motion)
        except (TypeError, ValueError) as exc:
            self.health.refuse('target_point', str(exc))
            return
        self.health.log(OK, 'retarget', f'retargeting to {target.tolist()} m, q = '
                                        f'{np.degrees(q_goal).round(2).tolist()} deg')
        self._replace(move, now_ns, now_ns)

    def _on_joint_trajectory(self, data):
        self._receive('joint_trajectory', data)

    def _on_cartesian_path(self, data):
        self._receive('cartesian_path', data)

    def _receive(self, kind, data):
        """Check a trajectory's size and stamp and build the rest in the worker, or refuse."""
        msg_type, build = RECEIVED[kind]
        stamp = header_stamp_ns(data)
        try:
            check_size(data, msg_type)
            if stamp is None:
                raise InvalidMessage(f'not a serialized {msg_type.__name__} ({len(data)} '
                                     'bytes): no header stamp')
        except InvalidMessage as exc:
            self.health.refuse(kind, str(exc))
            return
        now_ns = self._now_ns()
        start_ns = start_time_ns(stamp, now_ns)
        context = {'start_ns': start_ns, 'now_ns': now_ns, 'params': self._params,
                   'limits': self._limits, 'joint_names': self._joint_names,
                   'elbow': self._config['elbow'], 'motion': self._motion}
        self._supersede()
        self._builds.submit(build, data, self._timeline_at(now_ns).sample(start_ns), context,
                            tag=(kind, start_ns))
        if self._poll is None:
            # Steady clock: in lockstep the node clock stands still while the loop waits.
            self._poll = self.create_timer(BUILD_POLL_PERIOD, self._take_built,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _supersede(self):
        """Drop a build still pending: what replaces the reference now comes after it."""
        tag = self._builds.cancel()
        if tag is not None:
            self.health.count(f'superseded_{tag[0]}')

    def _take_built(self, wait=False):
        """Put a received trajectory whose build has ended in force, or refuse it."""
        built = self._builds.wait() if wait else self._builds.take()
        if built is None and self._builds.pending:
            return
        if self._poll is not None:
            self.destroy_timer(self._poll)
            self._poll = None
        if built is None:
            return
        kind, start_ns = built.tag
        if built.error is not None:
            self.health.refuse(kind, str(built.error))
            return
        trajectory = built.value
        self.health.log(OK, kind, f'{kind}: {getattr(trajectory, "interpolation", "hold")} '
                                  f'trajectory of {trajectory.duration:.6g} s from '
                                  f'{start_ns * 1e-9:.9g} s')
        self._replace(trajectory, start_ns, self._now_ns())

    def _replace(self, trajectory, start_ns, now_ns):
        self._timeline.replace(trajectory, start_ns)
        self._timeline.forget_before(now_ns)
        self._publish_goal(trajectory)

    def _publish(self, stamp_ns):
        q_ref, dq_ref, ddq_ref = self._timeline_at(stamp_ns).sample(stamp_ns)
        q_ref, dq_ref = q_ref.tolist(), dq_ref.tolist()
        # The controller reads the point when its law uses the acceleration: first out.
        self._point_pub.publish(reference_point_cdr(stamp_ns, q_ref, dq_ref, ddq_ref.tolist(),
                                                    self._joint_names))
        self._pub.publish(joint_state_cdr(stamp_ns, q_ref, dq_ref, (), self._joint_names))

    def _tick(self):
        self._take_built()
        self._publish(self._now_ns())

    def _on_state(self, data):
        # A re-sent state (lockstep start-up) is answered again: the first reference may have
        # gone out before the controller had matched this publisher.
        stamp = header_stamp_ns(data)
        if stamp is not None:
            self._take_built(wait=True)
            self._publish(stamp)


def main(argv=None):
    """Run ik_trajectory (``ros2 run lqrfl_ros ik_trajectory``)."""
    return node_main(IkTrajectoryNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
