"""
lqr_controller: ``tau = -K (x - x_ref)`` for every new joint state.

Subscribes ``joint_states``, ``desired_joint_states`` and ``lqr_weights``; publishes
``joint_torque_cmd`` (one command per state) and ``lqr_gain`` (2x4, on every redesign).
Weights arriving on ``lqr_weights`` redesign ``K``; the ``q_diag`` / ``r`` parameters are
the weights in force until then (plain LQR when no supervisor runs).

Safety: a refused message changes nothing; without a valid state for ``state_timeout`` (steady
clock) the controller commands zero torque, and when states return it ramps the torque back
in over ``resume_ramp`` so the arm gets no torque step.
"""

import math
import time

from lqrfl_ros.core.arm.linear_models import check_model_name, MODELS
from lqrfl_ros.core.control.lqr import LqrController, NOMINAL_Q_DIAG, NOMINAL_R
from lqrfl_ros.core.control.riccati import LqrDesignError
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.arm_parameters import arm_parameter_specs, arm_params_from
from lqrfl_ros.ros.cdr import (gain_cdr, read_serialized_joint_state, read_serialized_weights,
                               torque_command_cdr)
from lqrfl_ros.ros.diagnostics import ERROR, Health, OK, WARN
from lqrfl_ros.ros.messages import InvalidMessage
from lqrfl_ros.ros.modes import check_mode
from lqrfl_ros.ros.parameters import declare, ParameterSpec
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
from lqrfl_ros.ros.schedule import check_phase, HEALTH_PHASES, PhasedTimer, WEIGHTS_PHASE
from lqrfl_ros.ros.spin import node_main
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

WATCHDOG_PERIOD = 0.01
ZERO_TORQUE = torque_command_cdr([0.0, 0.0])
SHUTDOWN_ACK_TIMEOUT = 0.5
MAX_HOLD = 0.1

SPECS = [
    ParameterSpec('mode', 'realtime', "'realtime' or 'lockstep' (answer a state only once the "
                  'reference with its stamp has arrived)', read_only=True),
    ParameterSpec('model', 'paper', f'linear model for the design, one of {MODELS}'),
    ParameterSpec('q_diag', list(NOMINAL_Q_DIAG), 'diagonal of Q = diag(q1..q4), each >= 0',
                  lo=0.0, hi=1e6),
    ParameterSpec('r', NOMINAL_R, 'R = r I (> 0)', lo=1e-9, hi=1e6),
    ParameterSpec('feedforward', False, 'add M(q_ref) ddq_ref + V dq_ref (ddq_ref = 0: the '
                  'reference message carries no acceleration)'),
    ParameterSpec('relinearize_period', 0.01, "re-linearization period of the 'exact' model (s)",
                  lo=1e-4, hi=1e3),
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
    ParameterSpec('lockstep_weights_period', 0.0, 'lockstep only: at multiples of this period '
                  "(s) wait for the supervisor's weights before answering; 0 = do not wait",
                  lo=0.0, hi=1e3, read_only=True),
] + arm_parameter_specs()


def hold_reference(stamp, reference, now):
    """
    Return the reference extrapolated to ``now`` with its velocity (first-order hold).

    The reference node may publish slower than the state; holding it with its velocity
    keeps a moving reference from lagging by up to one reference period. The hold is
    limited to ``MAX_HOLD`` so a stalled reference node does not send the arm away.
    """
    q_ref, dq_ref = reference
    elapsed = min(max((now - stamp) * 1e-9, 0.0), MAX_HOLD)
    return q_ref + dq_ref * elapsed, dq_ref


class LqrControllerNode(Node):
    """The LQR controller node."""

    def __init__(self, **kwargs):
        super().__init__('lqr_controller', **kwargs)
        self.health = Health(self, HEALTH_PHASES['lqr_controller'])
        self._controller = None
        self._gain_pub = self.create_publisher(Float64MultiArray, topics.LQR_GAIN, LATCHED_QOS)
        declare(self, SPECS, self._apply)
        self._lockstep = self._config['mode'] == 'lockstep'
        self._torque_pub = self.create_publisher(Float64MultiArray, topics.JOINT_TORQUE_CMD,
                                                 STREAM_QOS)
        # Messages in and out serialized: see ros/cdr.py for what building them costs.
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, STREAM_QOS,
                                 raw=True)
        self.create_subscription(JointState, topics.DESIRED_JOINT_STATES, self._on_reference,
                                 STREAM_QOS, raw=True)
        self.create_subscription(Float64MultiArray, topics.LQR_WEIGHTS, self._on_weights,
                                 LATCHED_QOS, raw=True)
        # Steady-clock times are int ns of time.monotonic_ns, the clock rclpy's STEADY_TIME
        # reads, without the microseconds a Clock.now() costs at 1 kHz.
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_state_time = None
        self._last_stamp = None
        self._stale = False
        self._resumed_at = None
        self._state = None
        self._reference = None
        self._references = {}
        self._weights_received = 0
        self._last_weights_time = None
        self._supervisor_lost = False
        self._answered_stamp = None
        self.commands_sent = 0
        self.create_timer(WATCHDOG_PERIOD, self._watchdog, clock=self._steady)
        self._pending_weights = None
        if not self._lockstep:
            PhasedTimer(self, 1.0 / self._config['weights_rate'], self._weights_tick,
                        self._config['weights_phase'])
        self.health.report(WARN, 'waiting for joint states and a reference')

    def _apply(self, values):
        check_mode(values['mode'])
        check_phase(values['weights_phase'], 1.0 / values['weights_rate'])
        controller = LqrController(
            model=check_model_name(values['model']), params=arm_params_from(values),
            q_diag=values['q_diag'], r=values['r'], feedforward=values['feedforward'],
            relinearize_period=values['relinearize_period'])
        self._config, self._controller = dict(values), controller
        self._weights_period_ns = int(round(values['lockstep_weights_period'] * 1e9))
        self._publish_gain()

    def _publish_gain(self):
        self._gain_pub.publish(gain_cdr(self._controller.gain))

    @property
    def gain(self):
        """Return the gain in force (2x4)."""
        return self._controller.gain.copy()

    def _on_weights(self, data):
        if self._lockstep:
            if self._use_weights(data):
                self._answer_lockstep()
            return
        # Realtime: the gain update waits for this node's weights tick, which the schedule
        # keeps off the plant's ticks (see ros/schedule.py).
        if self._pending_weights is not None:
            self.health.count('weights_superseded')
        self._pending_weights = data

    def _weights_tick(self):
        if self._pending_weights is not None:
            data, self._pending_weights = self._pending_weights, None
            self._use_weights(data)

    def _use_weights(self, data):
        """Redesign the gain for serialized weights; return False if they are refused."""
        try:
            q_diag, r = read_serialized_weights(data)
            self._controller.set_weights(q_diag, r)
        except (InvalidMessage, LqrDesignError) as exc:
            self.health.refuse('weights', str(exc))
            return False
        self._weights_received += 1
        self._last_weights_time = time.monotonic_ns()
        if self._supervisor_lost:
            self._supervisor_lost = False
            if self._stale:
                self.health.report(WARN, 'supervisor weights resumed; still no valid joint '
                                         'state: zero torque')
            else:
                self.health.report(OK, 'supervisor weights resumed')
        self.health.values['q_diag'] = np.round(q_diag, 4).tolist()
        self.health.values['r'] = round(r, 4)
        self._publish_gain()
        return True

    def _on_reference(self, data):
        try:
            stamp, reference = read_serialized_joint_state(data)
        except InvalidMessage as exc:
            self.health.refuse('reference', str(exc))
            return
        if self._lockstep:
            self._references[stamp] = reference
            self._answer_lockstep()
        else:
            self._reference = (stamp, reference)

    def _on_state(self, data):
        try:
            stamp, (q, dq) = read_serialized_joint_state(data)
        except InvalidMessage as exc:
            self.health.refuse('joint_state', str(exc))
            return
        if self._last_stamp is not None and stamp < self._last_stamp:
            self.health.refuse('joint_state', f'stamp went backward ({stamp} < '
                                              f'{self._last_stamp} ns)')
            return
        self._last_stamp = stamp
        self._state = (stamp, np.concatenate([q, dq]))
        self._last_state_time = time.monotonic_ns()
        if self._stale:
            self._stale = False
            self._resumed_at = self._last_state_time
            if self._supervisor_lost:
                self.health.report(WARN, 'joint states resumed: ramping torque in; supervisor '
                                         'still lost, keeping the last weights')
            else:
                self.health.report(OK, 'joint states resumed: ramping torque in')
        if self._lockstep:
            self._answer_lockstep()
        elif self._reference is not None:
            self._command(stamp, self._state[1], hold_reference(*self._reference, stamp))

    def _answer_lockstep(self):
        if self._state is None or self._state[0] == self._answered_stamp:
            return
        stamp, x = self._state
        reference = self._references.get(stamp)
        if reference is None:
            return
        period = self._weights_period_ns
        if period and stamp % period == 0 and self._weights_received < stamp // period + 1:
            return
        if self._torque_pub.get_subscription_count() == 0:
            # Nobody would get the answer; the plant re-sends the state until someone does.
            return
        self._answered_stamp = stamp
        self._references = {t: r for t, r in self._references.items() if t > stamp}
        self._command(stamp, x, reference)

    def _command(self, stamp, x, reference):
        q_ref, dq_ref = reference
        problem = None
        try:
            tau = self._controller.torque(stamp * 1e-9, x, q_ref, dq_ref, np.zeros(2))
        except LqrDesignError as exc:
            # Re-linearization failed: the previous gain stays; hold zero torque this step.
            problem, tau = f'gain redesign failed: {exc}', np.zeros(2)
        if not all(map(math.isfinite, tau.tolist())):
            problem, tau = f'non-finite torque {tau.tolist()}: sending zero', np.zeros(2)
        tau = tau * self._ramp()
        self._torque_pub.publish(torque_command_cdr(tau.tolist()))
        self.commands_sent += 1
        if problem is not None:
            self.health.count('zero_torque_errors')
            self.health.report(ERROR, problem)
        elif self.health.level != OK and not (self._stale or self._supervisor_lost):
            self.health.report(OK, 'controlling')

    def _ramp(self):
        if self._resumed_at is None:
            return 1.0
        elapsed = (time.monotonic_ns() - self._resumed_at) * 1e-9
        ramp = self._config['resume_ramp']
        if elapsed >= ramp:
            self._resumed_at = None
            if not self._supervisor_lost:
                self.health.report(OK, 'controlling')
            return 1.0
        return elapsed / ramp

    def _watchdog(self):
        if self._lockstep:
            return  # in lockstep the loop waits for every node by design
        now = time.monotonic_ns()
        if self._last_weights_time is not None and not self._supervisor_lost:
            silent = (now - self._last_weights_time) * 1e-9
            if silent > self._config['weights_timeout']:
                self._supervisor_lost = True
                self.health.count('supervisor_lost_events')
                self.health.report(WARN, f'no weights for {silent:.3f} s: supervisor lost, '
                                         f'keeping q_diag={self._controller.q_diag.tolist()}, '
                                         f'r={self._controller.r}')
        if self._last_state_time is None or self._stale:
            return
        age = (now - self._last_state_time) * 1e-9
        if age > self._config['state_timeout']:
            self._stale = True
            # Order stamps afresh: one state stamped in the future must not lock the real
            # states out for good (they would all be refused as going backward).
            self._last_stamp = None
            self._torque_pub.publish(ZERO_TORQUE)
            self.health.count('stale_state_events')
            self.health.report(WARN, f'no valid joint state for {age:.3f} s: zero torque')

    def on_shutdown(self):
        """Command zero torque on the way out, and wait (briefly) until it is delivered."""
        self._torque_pub.publish(ZERO_TORQUE)
        self._torque_pub.wait_for_all_acked(Duration(seconds=SHUTDOWN_ACK_TIMEOUT))


def main(argv=None):
    """Run lqr_controller (``ros2 run lqrfl_ros lqr_controller``)."""
    return node_main(LqrControllerNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
