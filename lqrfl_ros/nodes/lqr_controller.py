"""
lqr_controller: the torque of a registry controller for every new joint state.

The controller is ``controller``, any name of ``core/control/registry.py`` (its options are
parameters, ``ros/controller_parameters.py``); ``''`` is the LQR design of ``model`` and
``supervisor``, ``tau = -K (x - x_ref)``. Subscribes ``joint_states``,
``desired_joint_states`` (or, when the law uses the reference acceleration,
``desired_trajectory_point``: feedforward, the exact model, computed torque) and (for a
supervised controller) ``lqr_weights``; publishes ``joint_torque_cmd`` (one command per
state, in ``joint_names``' order) and ``lqr_gain`` (2x4, on every redesign: new weights, a
re-linearization). Weights are checked when they arrive and redesign ``K`` on the weights
tick (realtime) or at once (lockstep); the ``q_diag`` / ``r`` parameters are the weights in
force until then, and the only ones without a supervisor (plain LQR). A new gain must
stabilize the design model sampled at ``control_rate``.

Safety: a refused message changes nothing; stale states, the ramp back in and a lost
supervisor are decided by ``core/control/safety.py`` (realtime mode; in lockstep the loop
waits for every node by design).
"""

import math
import time

from lqrfl_ros.core.control.registry import make_controller
from lqrfl_ros.core.control.riccati import LqrDesignError
from lqrfl_ros.core.control.safety import ControllerSafety, SafetyLimits
from lqrfl_ros.core.reference.stamped import references_for
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.arm_parameters import arm_parameter_specs, arm_params_from, joint_names_spec
from lqrfl_ros.ros.cdr import (gain_cdr, read_serialized_joint_state,
                               read_serialized_reference_point, read_serialized_weights,
                               torque_command_cdr)
from lqrfl_ros.ros.controller_parameters import (controller_options, controller_parameter_specs,
                                                 hosted_controller)
from lqrfl_ros.ros.diagnostics import ERROR, Health, LEVELS, OK, WARN
from lqrfl_ros.ros.lifecycle import destroy_state_machine, guard_change_state
from lqrfl_ros.ros.messages import check_joint_names, InvalidMessage
from lqrfl_ros.ros.modes import check_mode
from lqrfl_ros.ros.parameters import (apply_checked, current_values, declare, ParameterSpec,
                                      refused_at_start)
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
from lqrfl_ros.ros.schedule import check_phase, HEALTH_PHASES, PhasedTimer, WEIGHTS_PHASE
from lqrfl_ros.ros.spin import node_main
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

WATCHDOG_PERIOD = 0.01
SHUTDOWN_ACK_TIMEOUT = 0.5
ZERO_ACCELERATION = np.zeros(2)

SPECS = [
    ParameterSpec('mode', 'realtime', "'realtime' or 'lockstep' (answer a state only once the "
                  'reference with its stamp has arrived)', read_only=True),
    *controller_parameter_specs(),
    ParameterSpec('state_timeout', 0.1, 'zero torque after this long without a valid state '
                  '(s, steady clock)', lo=1e-3, hi=60.0),
    ParameterSpec('weights_timeout', 1.0, 'report the supervisor lost after this long without '
                  'weights (s, steady clock); the last valid weights stay in force',
                  lo=1e-3, hi=3600.0),
    ParameterSpec('resume_ramp', 0.2, 'torque ramp-in time after a stale state (s)',
                  lo=0.0, hi=60.0),
    ParameterSpec('weights_rate', 100.0, 'realtime: rate (Hz) of the gain updates from the '
                  'latest weights received; newer weights replace those not yet applied',
                  lo=0.1, hi=10000.0, read_only=True),
    ParameterSpec('weights_phase', WEIGHTS_PHASE, 'realtime: offset (s) of the gain updates from '
                  'whole multiples of their period on the system clock (see doc/timing.md)',
                  lo=0.0, hi=10.0, read_only=True),
    ParameterSpec('control_rate', 1000.0, 'rate (Hz) of the joint states answered, the '
                  'sampling rate a new gain must stabilize the design model at (zero-order '
                  'hold)', lo=1.0, hi=10000.0, read_only=True),
    ParameterSpec('autostart', True, 'configure and activate at start-up (false: start '
                  'unconfigured and wait for the lifecycle services)', read_only=True),
    ParameterSpec('lockstep_weights_period', 0.0, 'lockstep only: at multiples of this period '
                  "(s) wait for the supervisor's weights before answering; 0 = do not wait",
                  lo=0.0, hi=1e3, read_only=True),
    joint_names_spec(),
] + arm_parameter_specs()


class LqrControllerNode(LifecycleNode):
    """
    The controller, a managed (lifecycle) node; its safety decisions are a ControllerSafety's.

    ``configure`` checks the parameters and builds the controller, designing K (invalid
    ones fail it with the reason); ``activate`` starts answering states; ``deactivate``
    sends one zero-torque command and stops answering; ``cleanup`` and ``shutdown`` release
    the subscriptions, timers and the torque publisher. With ``autostart`` the node
    configures and activates itself at start-up, and a configure that fails there is a
    start-up error.
    """

    def __init__(self, **kwargs):
        super().__init__('lqr_controller', **kwargs)
        self.health = Health(self, HEALTH_PHASES['lqr_controller'])
        guard_change_state(self, lambda text: self.health.log(WARN, 'lifecycle', text))
        self._controller, self._safety, self._configured = None, None, False
        self._active = self._starting = False
        self._entities = []
        self._torque_pub = None
        self._gain_pub = self.create_publisher(Float64MultiArray, topics.LQR_GAIN, LATCHED_QOS)
        declare(self, SPECS, self._apply, apply_at_start=False)
        self.commands_sent = 0
        self._configure_error = None
        if not self.get_parameter('autostart').value:
            self._show_state('unconfigured')
        else:
            # A refusal here is the process's one start-up error line, not a log line.
            self._starting = True
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise refused_at_start(self, self._configure_error)
            self._starting = False
            self.trigger_activate()

    def _apply(self, values):
        """Check ``values``; once configured, also put them in force (a new design)."""
        check_mode(values['mode'])
        check_phase(values['weights_phase'], 1.0 / values['weights_rate'])
        entry = hosted_controller(values)
        controller = make_controller(entry.name, arm_params_from(values),
                                     **controller_options(entry, values))[0]
        joint_names = check_joint_names(values['joint_names'])
        limits = SafetyLimits(values['state_timeout'], values['weights_timeout'],
                              values['resume_ramp'])
        if not self._configured:
            return
        self._config, self._controller = dict(values), controller
        self._entry, self._joint_names = entry, joint_names
        self.health.values['controller'] = entry.name
        self._safety.limits = limits
        self._show_weights()
        self._publish_gain()

    def _configure(self):
        """Design from the parameters in force and create what the node runs with."""
        self._configured = True
        self._safety = ControllerSafety(lockstep=self.get_parameter('mode').value == 'lockstep')
        try:
            apply_checked(SPECS, self._apply, current_values(self, SPECS))
        except (TypeError, ValueError):
            self._configured = False
            raise
        self._weights_period_ns = int(round(self._config['lockstep_weights_period'] * 1e9))
        self._lockstep = self._config['mode'] == 'lockstep'
        self._state, self._references = None, references_for(self._lockstep)
        self._weights_received = 0
        self._pending_weights = None
        self._zero_torque = torque_command_cdr([0.0, 0.0], self._joint_names)
        self._torque_pub = self.create_lifecycle_publisher(
            Float64MultiArray, topics.JOINT_TORQUE_CMD, STREAM_QOS)
        # The time mode picks the callbacks, once: lockstep answers a state when its
        # reference (and on the supervisor's ticks its weights) has come; realtime answers
        # every state with the latest reference (core/reference/stamped.py) and applies
        # weights on a phased tick.
        timers = []
        if self._lockstep:
            self._on_weights, self._answer = self._weights_lockstep, self._answer_lockstep
        else:
            self._on_weights, self._answer = self._weights_pending, self._answer_realtime
            timers = [PhasedTimer(self, 1.0 / self._config['weights_rate'], self._weights_tick,
                                  self._config['weights_phase']),
                      # Steady clock: the safety timeouts hold whatever the node clock does.
                      self.create_timer(WATCHDOG_PERIOD, self._watchdog,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))]
        # Messages in and out serialized: see ros/cdr.py for what building them costs.
        subscriptions = [
            self.create_subscription(JointState, topics.JOINT_STATES, self._on_state,
                                     STREAM_QOS, raw=True),
            self.create_subscription(JointState, topics.DESIRED_JOINT_STATES,
                                     self._on_reference, STREAM_QOS, raw=True),
            self.create_subscription(JointTrajectory, topics.DESIRED_TRAJECTORY_POINT,
                                     self._on_reference_point, STREAM_QOS, raw=True)]
        if self._entry.supervised:
            subscriptions.append(self.create_subscription(
                Float64MultiArray, topics.LQR_WEIGHTS, self._on_weights, LATCHED_QOS, raw=True))
        self._entities = subscriptions + timers
        self._sync_health()

    def _release(self):
        """Destroy what ``configure`` created; the parameters stay."""
        for entity in self._entities:
            if isinstance(entity, PhasedTimer):
                entity.destroy()
            elif isinstance(entity, Timer):
                self.destroy_timer(entity)
            else:
                self.destroy_subscription(entity)
        if self._torque_pub is not None:
            self.destroy_lifecycle_publisher(self._torque_pub)
        self._entities, self._torque_pub = [], None
        self._configured = self._active = False

    def _show_state(self, label):
        self.health.values['lifecycle_state'] = label
        if label != 'active' and not self._starting:
            self.health.report(WARN if label == 'unconfigured' else OK,
                               f'{label}: not answering joint states')

    def on_configure(self, state):
        """Check the parameters and design K; a refusal fails the transition."""
        try:
            self._configure()
        except (TypeError, ValueError) as exc:
            self._configure_error = exc
            if not self._starting:
                self.health.log(ERROR, 'configure', f'configure failed: {exc}')
            return TransitionCallbackReturn.FAILURE
        self._show_state('inactive')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state):
        """Answer joint states from now on, with a fresh safety state and controller state."""
        self._safety = ControllerSafety(self._safety.limits, self._safety.lockstep)
        self._controller.reset()
        self._state, self._references = None, references_for(self._lockstep)
        result = super().on_activate(state)
        self._active = True
        self._show_state('active')
        self._sync_health()
        return result

    def on_deactivate(self, state):
        """Send one zero-torque command and stop answering."""
        self._active = False
        self._torque_pub.publish(self._zero_torque)
        self._show_state('inactive')
        return super().on_deactivate(state)

    def on_cleanup(self, state):
        """Release everything ``configure`` created."""
        self._release()
        self._show_state('unconfigured')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state=None):
        """
        Command zero torque, wait (briefly) until it is delivered, and release everything.

        Called without a state when the process ends: that runs the lifecycle's own
        shutdown transition, which calls this again with its state.
        """
        if state is None:
            if self._state_machine.current_state[1] != 'finalized':
                self.trigger_shutdown()
            return TransitionCallbackReturn.SUCCESS
        if self._active:
            self._torque_pub.publish(self._zero_torque)
            self._torque_pub.wait_for_all_acked(Duration(seconds=SHUTDOWN_ACK_TIMEOUT))
        self._release()
        self._show_state('finalized')
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self):
        """Destroy the node with its lifecycle state machine (see ``ros.lifecycle``)."""
        super().destroy_node()
        destroy_state_machine(self)

    def _sync_health(self):
        """Mirror the safety state's report and counters into the diagnostics."""
        self.health.report(LEVELS[self._safety.level], self._safety.message)
        self.health.counters.update(self._safety.counters)

    def _publish_gain(self):
        self._published_gain = self._controller.gain
        # The topic's layout is the 2x4 feedback on the state; an LQI's gain on its
        # integrators (its last two columns) is not on it.
        self._gain_pub.publish(gain_cdr(self._published_gain[:, :4]))

    @property
    def gain(self):
        """Return the gain in force (2x4; 2x6 for an LQI)."""
        return self._controller.gain.copy()

    def _read_weights(self, data):
        """Return the weights of serialized bytes, or None (counted) if they are invalid."""
        try:
            return read_serialized_weights(data)
        except InvalidMessage as exc:
            self.health.refuse('weights', str(exc))
            return None

    def _weights_lockstep(self, data):
        weights = self._read_weights(data)
        if weights is not None and self._use_weights(weights):
            self._answer_lockstep()

    def _weights_pending(self, data):
        # Checked at once, so every bad message is counted whatever the rate; the gain
        # update waits for this node's weights tick, which the schedule keeps off the
        # plant's ticks (see ros/schedule.py).
        weights = self._read_weights(data)
        if weights is None:
            return
        if self._pending_weights is not None:
            self.health.count('weights_superseded')
        self._pending_weights = weights

    def _weights_tick(self):
        if self._pending_weights is not None:
            weights, self._pending_weights = self._pending_weights, None
            self._use_weights(weights)

    def _use_weights(self, weights):
        """Redesign the gain for ``(q_diag, r)``; return False if they are refused."""
        try:
            self._controller.set_weights(*weights)
        except LqrDesignError as exc:
            self.health.refuse('weights', str(exc))
            return False
        self._weights_received += 1
        self._safety.weights_received(time.monotonic_ns())
        self._sync_health()
        self._show_weights()
        self._publish_gain()
        return True

    def _show_weights(self):
        """Put the weights in force (if it has any) into the diagnostics, to six digits."""
        if not self._controller.tunable:
            return
        self.health.values['q_diag'] = [float(f'{v:.6g}') for v in self._controller.q_diag]
        self.health.values['r'] = float(f'{self._controller.r:.6g}')

    def _uses_acceleration(self):
        # One source at a time, so a lockstep answer never depends on which came first.
        return self._controller.uses_acceleration

    def _on_reference(self, data):
        self._read_reference(data, read_serialized_joint_state, with_acceleration=False)

    def _on_reference_point(self, data):
        self._read_reference(data, read_serialized_reference_point, with_acceleration=True)

    def _read_reference(self, data, read, with_acceleration):
        """Take a reference from its bytes if it is the source in use; refuse a bad one."""
        if self._uses_acceleration() != with_acceleration:
            return
        try:
            stamp, reference = read(data, self._joint_names)
        except InvalidMessage as exc:
            self.health.refuse('reference', str(exc))
            return
        self._references.put(stamp, reference)
        if self._lockstep:
            self._answer_lockstep()

    def _on_state(self, data):
        if not self._active:
            return
        try:
            stamp, (q, dq) = read_serialized_joint_state(data, self._joint_names)
        except InvalidMessage as exc:
            self.health.refuse('joint_state', str(exc))
            return
        now = time.monotonic_ns()
        refusal = self._safety.state_refusal(stamp, now)
        if refusal is not None:
            self.health.refuse('joint_state', refusal)
            return
        if self._safety.state_received(stamp, now):
            self._sync_health()
        self._state = (stamp, np.concatenate([q, dq]))
        self._answer()

    def _answer_realtime(self):
        stamp, x = self._state
        reference = self._references.due(stamp)
        if reference is not None:
            self._command(stamp, x, reference)

    def _answer_lockstep(self):
        # Inactive or cleaned up: a reference or weights delivered after the transition
        # (queued before it) get no answer either.
        if not self._active or self._state is None:
            return
        stamp, x = self._state
        reference = self._references.due(stamp)
        if reference is None:
            return
        period = self._weights_period_ns
        if period and stamp % period == 0 and self._weights_received < stamp // period + 1:
            return
        if self._torque_pub.get_subscription_count() == 0:
            # Nobody would get the answer; the plant re-sends the state until someone does.
            return
        self._references.answered(stamp)
        self._command(stamp, x, reference)

    def _command(self, stamp, x, reference):
        q_ref, dq_ref = reference[:2]
        # (q, dq) from desired_joint_states, (q, dq, ddq) from desired_trajectory_point.
        ddq_ref = reference[2] if len(reference) > 2 else ZERO_ACCELERATION
        problem = None
        try:
            # stamp / 1e9 is the float nearest the instant, as the offline loop's k / rate
            # is: the exact model re-linearizes at the same steps.
            tau = self._controller.torque(stamp / 1e9, x, q_ref, dq_ref, ddq_ref)
        except LqrDesignError as exc:
            # Re-linearization failed: the previous gain stays; hold zero torque this step.
            problem, tau = f'gain redesign failed: {exc}', np.zeros(2)
        if not all(map(math.isfinite, tau.tolist())):
            problem, tau = f'non-finite torque {tau.tolist()}: sending zero', np.zeros(2)
        tau = tau * self._safety.ramp(time.monotonic_ns())
        self._torque_pub.publish(torque_command_cdr(tau.tolist(), self._joint_names))
        self.commands_sent += 1
        if self._controller.gain is not self._published_gain:
            self._publish_gain()  # the exact model was re-linearized
        if problem is not None:
            self.health.count('zero_torque_errors')
        self._safety.command_sent(problem)
        self._sync_health()

    def _watchdog(self):
        if not self._active:
            return
        # Only a supervised (so tunable) controller gets weights, and can lose them.
        weights = (f'q_diag={self._controller.q_diag.tolist()}, r={self._controller.r}'
                   if self._entry.supervised else '')
        if self._safety.check(time.monotonic_ns(), weights):
            self._torque_pub.publish(self._zero_torque)
        self._sync_health()


def main(argv=None):
    """Run lqr_controller (``ros2 run lqrfl_ros lqr_controller``)."""
    return node_main(LqrControllerNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
