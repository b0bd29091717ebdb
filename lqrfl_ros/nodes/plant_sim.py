"""
plant_sim: the nonlinear arm integrated at the physics rate, publishing its joint states.

The arm is the model of doc/arm_model.md (Eq. 9, with gravity, friction and armature when
its parameters say so), stepped by the ``builtin`` RK4 or by MuJoCo (``engine``).

Subscribes ``joint_torque_cmd`` (Float64MultiArray, two torques, N m, in ``joint_names``'
order) and holds the latest valid command (zero-order hold; zero after ``command_timeout``
without one). Publishes ``joint_states`` (JointState of ``joint_names``; effort = the
command after the torque limit, without the scenario's disturbance pulse) at
``publish_rate``.

In ``lockstep`` mode the plant is the clock: it publishes ``/clock`` and advances one
publish period only when the controller has answered the previous state.

The service ``~/reset`` (std_srvs/Trigger) puts the arm back to ``initial_state``, at rest
under zero torque until the next command; the simulated time goes on.
"""

import math
import time

from lqrfl_ros.core.arm.drive import DriveParams, make_drive, MAX_DELAY_STEPS
from lqrfl_ros.core.arm.dynamics import clip_torque, torque_limit
from lqrfl_ros.core.arm.engines import check_engine, make_engine_stepper, read_model_file
from lqrfl_ros.core.sim.scenarios import Disturbance
from lqrfl_ros.core.sim.simulation import Rates
from lqrfl_ros.core.validation import as_array
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.arm_parameters import arm_parameter_specs, arm_params_from, joint_names_spec
from lqrfl_ros.ros.cdr import joint_state_cdr, read_serialized_torque_command
from lqrfl_ros.ros.diagnostics import ERROR, Health, OK, WARN
from lqrfl_ros.ros.loop_timing import LoopTiming
from lqrfl_ros.ros.messages import check_joint_names, InvalidMessage
from lqrfl_ros.ros.modes import check_mode, ns_to_stamp, period_ns
from lqrfl_ros.ros.parameters import declare, ParameterSpec
from lqrfl_ros.ros.qos import STREAM_QOS
from lqrfl_ros.ros.schedule import check_phase, HEALTH_PHASES, PhasedTimer, PLANT_PHASE
from lqrfl_ros.ros.spin import node_main
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

# Lockstep start-up: re-send the current state until someone answers it.
LOCKSTEP_RESEND_PERIOD = 0.2
# Lockstep: a state unanswered for this long (s) is reported (WARN) until it is answered.
LOCKSTEP_WAIT_WARN = 1.0
# The largest torque limit and disturbance a joint of an arm this size can have (N m).
MAX_TORQUE = 100.0
# A joint faster than this (rad/s) has diverged: no arm of this kind turns so fast.
MAX_SPEED = 1000.0

SPECS = [
    ParameterSpec('mode', 'realtime', "'realtime' (wall-clock timer) or 'lockstep' (the plant "
                  'publishes /clock and steps when the controller answers)', read_only=True),
    ParameterSpec('physics_rate', 1000.0, 'RK4 integration rate (Hz); an integer multiple of '
                  'publish_rate', lo=1.0, hi=100000.0, read_only=True),
    ParameterSpec('engine', 'builtin', "physics engine: 'builtin' (RK4 on the model's closed "
                  "forms) or 'mujoco' (mj_step with MuJoCo's RK4; doc/arm_model.md)",
                  read_only=True),
    ParameterSpec('model_file', '', "engine 'mujoco': an MJCF of the arm (hinge joints joint1, "
                  "joint2 and a motor on each); '' builds it from the arm parameters",
                  read_only=True),
    ParameterSpec('publish_rate', 1000.0, 'joint state rate (Hz) = control rate',
                  lo=1.0, hi=10000.0, read_only=True),
    ParameterSpec('tick_phase', PLANT_PHASE, 'realtime: offset (s) of the state ticks from whole '
                  'multiples of the publish period on the system clock (see doc/timing.md)',
                  lo=0.0, hi=1.0, read_only=True),
    ParameterSpec('timing_window', 2000, 'realtime: how many of the latest states the loop '
                  'timing on /diagnostics covers (served share, latency percentiles)',
                  lo=10, hi=10_000_000, read_only=True),
    ParameterSpec('timing_warm_up', 0.0, 'realtime: the loop timing leaves out the states sent '
                  'in this long (s) after the first torque command', lo=0.0, hi=3600.0,
                  read_only=True),
    ParameterSpec('clock_rate', 100.0, 'lockstep: /clock rate (Hz of simulated time); a divisor '
                  "of publish_rate. Joint states carry every step's stamp", lo=0.01,
                  hi=10000.0, read_only=True),
    ParameterSpec('lockstep_wait_subscribers', 1, 'lockstep: publish the first state only once '
                  'this many subscribers of joint_states are matched', lo=0, hi=1000,
                  read_only=True),
    ParameterSpec('initial_state', [0.0, 0.0, 0.0, 0.0],
                  'initial [q1, q2, dq1, dq2] (rad, rad/s)', lo=-100.0, hi=100.0,
                  read_only=True),
    ParameterSpec('tau_max', [10.0, 10.0], 'torque limit per joint (N m), always applied',
                  lo=1e-3, hi=MAX_TORQUE),
    ParameterSpec('command_timeout', 0.1, 'apply zero torque after this long without a valid '
                  'command (s, steady clock; realtime mode)', lo=1e-3, hi=60.0),
    ParameterSpec('disturbance_torque', [0.0, 0.0], 'disturbance torque pulse (N m) added to '
                  'the command', lo=-MAX_TORQUE, hi=MAX_TORQUE),
    ParameterSpec('disturbance_start', 0.0, 'start of the disturbance pulse (s of sim time)',
                  lo=0.0, hi=1e9),
    ParameterSpec('disturbance_duration', 0.0, 'length of the disturbance pulse (s); 0 = off',
                  lo=0.0, hi=1e9),
    ParameterSpec('noise_std', [0.0, 0.0, 0.0, 0.0], 'std of Gaussian noise on the published '
                  '[q1, q2, dq1, dq2] (rad, rad/s)', lo=0.0, hi=1.0),
    ParameterSpec('noise_seed', 0, 'seed of the measurement noise and the torque noise',
                  lo=0, hi=2 ** 31 - 1, read_only=True),
    ParameterSpec('torque_lag', 0.0, 'time constant (s) of the first-order torque response '
                  'after the limit; 0: ideal actuator', lo=0.0, hi=10.0),
    ParameterSpec('torque_noise', 0.0, 'std of Gaussian noise on each applied torque (N m), '
                  'drawn every physics step', lo=0.0, hi=MAX_TORQUE),
    ParameterSpec('delay_steps', 0, 'measurement delay of angles and rates (physics steps)',
                  lo=0, hi=MAX_DELAY_STEPS),
    ParameterSpec('encoder_counts', 0, 'encoder counts per revolution the angles are '
                  'quantized to; 0: none', lo=0, hi=2 ** 31 - 1),
    joint_names_spec(),
] + arm_parameter_specs()
# The drive's parameters, in DriveParams' terms (core/arm/drive.py).
DRIVE_KEYS = ('torque_lag', 'torque_noise', 'delay_steps', 'encoder_counts')


class PlantSimNode(Node):
    """The simulated arm."""

    def __init__(self, **kwargs):
        super().__init__('plant_sim', **kwargs)
        self.health = Health(self, HEALTH_PHASES['plant_sim'])
        self._x = None
        self._step = self._engine = None
        self._drive_params = self._drive = None
        # The torque of a step that went non-finite (ERROR), and how long the command had
        # been silent when it timed out (WARN); None when not so.
        self._diverged = None
        self._command_lost = None
        # Lockstep: since when (steady ns) the plant waits, for its first subscribers or the
        # answer to its state, and what it waits for once that lasts LOCKSTEP_WAIT_WARN or
        # more (WARN), else None.
        self._waiting_since = time.monotonic_ns()
        self._waiting = None
        declare(self, SPECS, self._apply, clock_source=True)
        self._rng = np.random.default_rng(self._config['noise_seed'])
        self._measured = None
        self._tau = np.zeros(2)
        self._steps = 0
        # Steady-clock times are int ns of time.monotonic_ns, the clock rclpy's STEADY_TIME
        # reads, without the microseconds a Clock.now() costs at 1 kHz.
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_command = None
        self.timing = LoopTiming(self._config['timing_window'],
                                 int(round(self._config['timing_warm_up'] * 1e9)))
        self.health.add_source(self._health_values)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._state_pub = self.create_publisher(JointState, topics.JOINT_STATES, STREAM_QOS)
        # Serialized in, serialized out: see ros/cdr.py for what building the messages costs.
        self.create_subscription(Float64MultiArray, topics.JOINT_TORQUE_CMD, self._on_command,
                                 STREAM_QOS, raw=True)
        if self._config['mode'] == 'lockstep':
            self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, STREAM_QOS)
            self._answered = False
            self.create_timer(LOCKSTEP_RESEND_PERIOD, self._resend, clock=self._steady)
            self._resend()
        else:
            PhasedTimer(self, 1.0 / self._config['publish_rate'], self._tick,
                        self._config['tick_phase'])
        self.health.report(OK, f'simulating in {self._config["mode"]} mode')

    def _apply(self, values):
        config = dict(values)
        check_mode(config['mode'])
        params = arm_params_from(values)
        rates = Rates(physics=config['physics_rate'], control=config['publish_rate'],
                      supervisor=config['publish_rate'])
        config['tau_max'] = torque_limit(as_array(config['tau_max'], (2,), 'tau_max'))
        disturbance = Disturbance(
            torque=tuple(as_array(config['disturbance_torque'], (2,), 'disturbance_torque')),
            start=config['disturbance_start'], duration=config['disturbance_duration'])
        config['noise_std'] = as_array(config['noise_std'], (4,), 'noise_std')
        if np.any(config['noise_std'] < 0.0):
            raise ValueError('noise_std must be >= 0')
        # Asked on every state: a numpy reduction there costs a tenth of the tick.
        config['noisy'] = bool(config['noise_std'].any())
        x0 = as_array(config['initial_state'], (4,), 'initial_state')
        config['joint_names'] = check_joint_names(config['joint_names'])
        check_phase(config['tick_phase'], 1.0 / rates.control)
        # /clock is published in lockstep only, so only there must its rate divide the states'.
        clock_every = (Rates.ratio(rates.control, config['clock_rate'], 'publish', 'clock')
                       if config['mode'] == 'lockstep' else None)
        model_text = read_model_file(config['model_file']) if config['model_file'] else None
        engine = (check_engine(config['engine']), params, rates.physics, model_text)
        # A MuJoCo model compiles in milliseconds: only a change of the arm rebuilds it.
        step = self._step if engine == self._engine else make_engine_stepper(
            engine[0], params, 1.0 / rates.physics, model_text)
        drive = DriveParams(**{key: config[key] for key in DRIVE_KEYS})
        # Everything above validates; from here on the new configuration is committed.
        self._params, self._rates, self._config = params, rates, config
        self._disturbance = disturbance
        self._substeps = Rates.ratio(rates.physics, rates.control, 'physics', 'publish')
        self._step, self._engine = step, engine
        self._clock_every = clock_every
        if self._x is None:
            self._x = x0.copy()
        if drive != self._drive_params:
            self._drive_params = drive
            self._new_drive()

    @property
    def sim_time(self):
        """Return the simulated time (s): publish periods integrated so far."""
        return self.sim_time_ns * 1e-9

    @property
    def sim_time_ns(self):
        """Return the simulated time in integer nanoseconds (the lockstep time base)."""
        return self._steps * period_ns(self._rates.control)

    def _new_drive(self):
        """Start the drive afresh from the current state: zero torque, no history."""
        self._drive = make_drive(self._drive_params, 1.0 / self._rates.physics, self._x,
                                 self._config['noise_seed'])
        self._measured = None

    def _on_reset(self, request, response):
        self._x = as_array(self._config['initial_state'], (4,), 'initial_state').copy()
        self._new_drive()
        self._tau = np.zeros(2)
        self._measured = None
        self._diverged = None
        self._report()
        self.health.count('resets')
        response.success = True
        response.message = f'arm reset to initial_state {self._x.tolist()}'
        self.health.log(OK, 'reset', response.message)
        return response

    def _on_command(self, data):
        try:
            tau = read_serialized_torque_command(data)
        except InvalidMessage as exc:
            self.health.refuse('torque_command', str(exc))
            return
        # read_serialized_torque_command checked tau, _apply the limit.
        self._tau = clip_torque(tau, self._config['tau_max'])
        self._last_command = time.monotonic_ns()
        self.timing.command_received(self._last_command)
        if self._config['mode'] == 'lockstep' and not self._answered:
            self._answered = True
            self._advance()
            self._publish()
            self._waiting_since = self._last_command
            if self._waiting is not None:
                self._waiting = None
                self._report()

    def _advance(self):
        external = self._disturbance(self.sim_time)
        applied = (self._tau + external).tolist()
        state = self._x.tolist()
        if self._drive is None:
            for _ in range(self._substeps):
                state = self._step(state, applied)
        else:
            # The disturbance is a torque from outside: it does not go through the drive.
            for _ in range(self._substeps):
                state = self._step(state, (self._drive.applied(self._tau) + external).tolist())
                self._drive.record(state)
        self._steps += 1
        if all(map(math.isfinite, state)) and max(abs(state[2]), abs(state[3])) <= MAX_SPEED:
            self._x = np.array(state)
            if self._diverged:
                self._diverged = None
                self._report()
            return
        # The state never goes non-finite: the step is dropped and the arm stopped where it
        # was (its last position, at rest), so the next step starts from rest. Kept at its
        # speed, a state near the cut-off could stay over it even under zero torque, and the
        # plant would never come back; from rest, sane inputs (torque, parameters) give a
        # step within bounds again, and the same inputs stop it again each time.
        self._x[2:] = 0.0
        if self._drive is not None:
            # The drive's history holds the dropped step: it starts again from the held state.
            self._new_drive()
        if not self._diverged:
            self.health.count('nonfinite_state_events')
            self._diverged = applied
            self._report()

    def _report(self):
        """Report the worst of: a dropped step, a command timeout, a long wait, running."""
        if self._diverged:
            self.health.report(ERROR, f'integration diverged (non-finite, or a joint over '
                                      f'{MAX_SPEED:g} rad/s) under torque {self._diverged}: '
                                      'the arm is stopped at its last position')
        elif self._command_lost is not None:
            self.health.report(WARN, f'no torque command for {self._command_lost:.3f} s: '
                                     'applying zero')
        elif self._waiting is not None:
            self.health.report(WARN, f'waiting: {self._waiting} (is lqr_controller active?); '
                                     'simulated time stands still')
        else:
            self.health.report(OK, f'simulating in {self._config["mode"]} mode')

    def _tick(self):
        if self._last_command is not None:
            age = (time.monotonic_ns() - self._last_command) * 1e-9
            if age > self._config['command_timeout'] and np.any(self._tau != 0.0):
                self._tau = np.zeros(2)
                self._command_lost = age
                self._report()
            elif age <= self._config['command_timeout'] and self._command_lost is not None:
                self._command_lost = None
                self._report()
        self._advance()
        self._publish()

    def _resend(self):
        # The first state waits for every listener, so that none of them misses the start.
        subscribers, needed = (self._state_pub.get_subscription_count(),
                               self._config['lockstep_wait_subscribers'])
        ready = self._steps > 0 or subscribers >= needed
        if self._answered:
            return
        waited = (time.monotonic_ns() - self._waiting_since) * 1e-9
        if waited >= LOCKSTEP_WAIT_WARN:
            self._waiting = (f'no torque command for the state at sim time {self.sim_time:.3f} '
                             f's for {waited:.1f} s' if ready else
                             f'the first state waits for {needed} subscribers of joint_states, '
                             f'{subscribers} matched after {waited:.1f} s')
            self._report()
        if ready:
            self._publish(with_clock=True)

    def _measure(self):
        # One noise draw per step, in step order (a re-send repeats the step's measurement),
        # so a seeded run draws the same sequence as the offline simulation.
        if self._measured is None or self._measured[0] != self._steps:
            std = self._config['noise_std']
            read = self._x if self._drive is None else self._drive.measured(self._x)
            x = read + std * self._rng.standard_normal(4) if self._config['noisy'] else read
            self._measured = (self._steps, x)
        return self._measured[1]

    def _publish(self, with_clock=False):
        measured = self._measure().tolist()
        if self._config['mode'] == 'lockstep':
            stamp = self.sim_time_ns
            # Every node's sim clock follows /clock; the controller keys on state stamps, so
            # a slower /clock saves three callbacks a step without changing the loop.
            if with_clock or self._steps % self._clock_every == 0:
                self._clock_pub.publish(ClockMsg(clock=ns_to_stamp(stamp)))
            self._answered = False
        else:
            stamp = self.get_clock().now().nanoseconds
        self._state_pub.publish(joint_state_cdr(stamp, measured[:2], measured[2:],
                                                self._tau.tolist(), self._config['joint_names']))
        self.timing.state_sent(time.monotonic_ns())

    def _health_values(self):
        stats = self.timing.stats()
        return {'sim_time': f'{self.sim_time:.3f}',
                **{f'loop_{key}': 'n/a' if value is None else
                   str(value) if isinstance(value, int) else f'{value:.4f}'
                   for key, value in stats.items()}}

    @property
    def state(self):
        """Return the true (noise-free) state [q1, q2, dq1, dq2]."""
        return self._x.copy()


def main(argv=None):
    """Run plant_sim (``ros2 run lqrfl_ros plant_sim``)."""
    return node_main(PlantSimNode, argv)


if __name__ == '__main__':
    raise SystemExit(main())
