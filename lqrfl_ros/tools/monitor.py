"""
A live terminal view of the running suite, for a user without the ros2 tools.

:class:`MonitorNode` subscribes every topic of the suite and keeps the latest values and the
message rates; :func:`render` turns a :class:`Snapshot` of them into text (a pure function);
:func:`run_monitor` redraws it until Ctrl-C (``lqrfl monitor``).
"""

import collections
import dataclasses
import math
import signal
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.messages import (InvalidMessage, joint_indices, JOINT_NAMES, read_joint_state,
                                    read_torque_command, read_weights, WEIGHT_LABELS)
from lqrfl_ros.ros.modes import stamp_ns
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
from lqrfl_ros.ros.spin import install_stop_handlers, make_executor, spin_until, StopFlag
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

# Sliding window of the message rates (s, steady clock).
RATE_WINDOW = 2.0
# How long ``run_monitor(once=True)`` collects before printing (s).
ONCE_COLLECT = 2.0

LEVEL_NAMES = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
CLEAR_SCREEN = '\x1b[H\x1b[2J'
MISSING = '--'
VALUES_WIDTH = 96
# Stamps from here on are wall-clock (UNIX) times (realtime mode), shown as the time of day.
UNIX_STAMP_THRESHOLD = 1e8


class RateMeter:
    """Messages per second over a sliding window, from steady-clock arrival times."""

    def __init__(self, window=RATE_WINDOW, now=None):
        if not window > 0.0:
            raise ValueError(f'window must be > 0 s, got {window}')
        self.window = window
        self.start = time.monotonic() if now is None else now
        self.count = 0
        self._times = collections.deque()

    def tick(self, now=None):
        """Count one message arriving at ``now`` (``time.monotonic()`` by default)."""
        now = time.monotonic() if now is None else now
        self._times.append(now)
        self.count += 1
        self._prune(now)

    def _prune(self, now):
        horizon = now - self.window
        while self._times and self._times[0] < horizon:
            self._times.popleft()

    def rate(self, now=None):
        """Return the messages per second over the last window (or since the start)."""
        now = time.monotonic() if now is None else now
        self._prune(now)
        span = min(self.window, now - self.start)
        if span <= 0.0:
            return 0.0
        return len(self._times) / span


@dataclasses.dataclass
class NodeStatus:
    """The latest DiagnosticStatus of one node."""

    level: int
    message: str
    values: dict = dataclasses.field(default_factory=dict)
    age: float = 0.0


@dataclasses.dataclass
class Snapshot:
    """
    What the monitor knows at one instant; None = nothing (valid) received yet.

    Angles in rad, velocities in rad/s, torques in N m, times in s. ``rates``, ``counts``
    and ``refused`` are keyed by topic name; ``diagnostics`` by node name.
    """

    position: list = None
    velocity: list = None
    applied_torque: list = None
    state_stamp: float = None
    reference_position: list = None
    reference_velocity: list = None
    torque: list = None
    q_diag: list = None
    r: float = None
    gain: list = None
    target: list = None
    target_frame: str = ''
    clock: float = None
    rates: dict = dataclasses.field(default_factory=dict)
    counts: dict = dataclasses.field(default_factory=dict)
    refused: dict = dataclasses.field(default_factory=dict)
    diagnostics: dict = dataclasses.field(default_factory=dict)
    elapsed: float = 0.0


class MonitorNode(Node):
    """Subscribe the suite's topics and keep what :func:`render` shows (``lqrfl_monitor``)."""

    def __init__(self, window=RATE_WINDOW, **kwargs):
        super().__init__('lqrfl_monitor', **kwargs)
        self._start = time.monotonic()
        self._latest = Snapshot()
        self._diagnostics = {}
        self._meters = {}
        self._refused = {}
        subscriptions = [
            (JointState, topics.JOINT_STATES, self._on_state, STREAM_QOS),
            (JointState, topics.DESIRED_JOINT_STATES, self._on_reference, STREAM_QOS),
            (Float64MultiArray, topics.JOINT_TORQUE_CMD, self._on_torque, STREAM_QOS),
            (Float64MultiArray, topics.LQR_WEIGHTS, self._on_weights, LATCHED_QOS),
            (Float64MultiArray, topics.LQR_GAIN, self._on_gain, LATCHED_QOS),
            (PointStamped, topics.TARGET_POINT, self._on_target, STREAM_QOS),
            (Clock, topics.CLOCK, self._on_clock, STREAM_QOS),
            (DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, STREAM_QOS),
        ]
        for msg_type, topic, handler, qos in subscriptions:
            name = self.resolve_topic_name(topic)
            meter = RateMeter(window, now=self._start)
            self._meters[name] = meter
            self._refused[name] = 0
            self.create_subscription(msg_type, name, self._counted(name, meter, handler), qos)

    def _counted(self, name, meter, handler):
        def callback(msg):
            meter.tick()
            try:
                handler(msg)
            except InvalidMessage:
                self._refused[name] += 1
        return callback

    def _on_state(self, msg):
        q, dq = read_joint_state(msg)
        effort = None
        if len(msg.effort) == len(msg.name):
            effort = [float(msg.effort[i]) for i in joint_indices(msg.name)]
        latest = self._latest
        latest.position, latest.velocity = q.tolist(), dq.tolist()
        latest.applied_torque = effort
        latest.state_stamp = stamp_ns(msg.header.stamp) * 1e-9

    def _on_reference(self, msg):
        q, dq = read_joint_state(msg)
        self._latest.reference_position, self._latest.reference_velocity = q.tolist(), dq.tolist()

    def _on_torque(self, msg):
        self._latest.torque = read_torque_command(msg).tolist()

    def _on_weights(self, msg):
        q_diag, r = read_weights(msg)
        self._latest.q_diag, self._latest.r = q_diag.tolist(), r

    def _on_gain(self, msg):
        if len(msg.data) != 8:
            raise InvalidMessage(f'gain has {len(msg.data)} values, expected 8')
        self._latest.gain = np.reshape(np.array(msg.data, dtype=float), (2, 4)).tolist()

    def _on_target(self, msg):
        self._latest.target = [msg.point.x, msg.point.y, msg.point.z]
        self._latest.target_frame = msg.header.frame_id

    def _on_clock(self, msg):
        self._latest.clock = stamp_ns(msg.clock) * 1e-9

    def _on_diagnostics(self, msg):
        now = time.monotonic()
        for status in msg.status:
            level = status.level
            level = level[0] if isinstance(level, (bytes, bytearray)) else int(level)
            self._diagnostics[status.name] = (
                level, status.message, {kv.key: kv.value for kv in status.values}, now)

    def snapshot(self):
        """Return a :class:`Snapshot` of the latest values and the current rates (a copy)."""
        now = time.monotonic()
        snapshot = dataclasses.replace(self._latest)
        snapshot.rates = {name: meter.rate(now) for name, meter in self._meters.items()}
        snapshot.counts = {name: meter.count for name, meter in self._meters.items()}
        snapshot.refused = dict(self._refused)
        snapshot.diagnostics = {
            name: NodeStatus(level, message, dict(values), now - received)
            for name, (level, message, values, received) in self._diagnostics.items()}
        snapshot.elapsed = now - self._start
        return snapshot


def _fmt(value, spec='.3f', width=12):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return f'{MISSING:>{width}}'
    return f'{value:>{width}{spec}}'


def _row(label, values, spec='.3f', scale=1.0):
    values = [None, None] if values is None else [v * scale for v in values]
    return f'{label:<20}' + ''.join(_fmt(v, spec) for v in values)


def _format_stamp(seconds):
    """Return a stamp as seconds of sim time, or as the local time of day if it is UNIX time."""
    if seconds >= UNIX_STAMP_THRESHOLD:
        whole, millis = divmod(int(round(seconds * 1000.0)), 1000)
        return time.strftime('%H:%M:%S', time.localtime(whole)) + f'.{millis:03d}'
    return f'{seconds:.3f} s'


def _difference(a, b):
    if a is None or b is None:
        return None
    return [x - y for x, y in zip(a, b)]


def render(snapshot):
    """Return the text view of a :class:`Snapshot` (angles in deg, torques in N m)."""
    s = snapshot
    deg = 180.0 / math.pi
    clock = '' if s.clock is None else f'   /clock {s.clock:.3f} s'
    stamp = '' if s.state_stamp is None else f'   state stamp {_format_stamp(s.state_stamp)}'
    lines = [f'lqrfl monitor   up {s.elapsed:.1f} s{clock}{stamp}', '',
             f'{"":<20}' + ''.join(f'{name:>12}' for name in JOINT_NAMES),
             _row('q [deg]', s.position, scale=deg),
             _row('reference [deg]', s.reference_position, scale=deg),
             _row('error ref-q [deg]', _difference(s.reference_position, s.position),
                  scale=deg),
             _row('dq [deg/s]', s.velocity, scale=deg),
             _row('ref dq [deg/s]', s.reference_velocity, scale=deg),
             _row('dq error [deg/s]', _difference(s.reference_velocity, s.velocity),
                  scale=deg),
             _row('torque cmd [N m]', s.torque, spec='.4f'),
             _row('torque plant [N m]', s.applied_torque, spec='.4f'), '']
    if s.target is None:
        lines.append(f'{"target [m]":<20}{MISSING:>12}')
    else:
        frame = f'  (frame {s.target_frame})' if s.target_frame else ''
        lines.append(f'{"target [m]":<20}' + ''.join(
            f'  {axis} {value:.4f}' for axis, value in zip('xyz', s.target)) + frame)
    if s.q_diag is None or s.r is None:
        lines.append(f'{"weights":<20}{MISSING:>12}')
    else:
        lines.append(f'{"weights":<20}' + ''.join(
            f'  {label} {value:.6g}' for label, value in zip(WEIGHT_LABELS, s.q_diag + [s.r])))
    if s.gain is None:
        lines.append(f'{"gain K":<20}{MISSING:>12}')
    else:
        lines.append(f'{"gain K":<20}' + ''.join(
            f'{label:>12}' for label in ('q1', 'q2', 'dq1', 'dq2')))
        for name, row in zip(JOINT_NAMES, s.gain):
            lines.append(f'{"  " + name:<20}' + ''.join(_fmt(v, '.5g') for v in row))
    lines += ['', 'rates [msg/s] over the last '
              f'{RATE_WINDOW:g} s (total received, refused)']
    for name in sorted(s.rates):
        refused = s.refused.get(name, 0)
        note = f', {refused} refused' if refused else ''
        lines.append(f'  {name:<24}{s.rates[name]:>10.1f}   ({s.counts.get(name, 0)}{note})')
    lines += ['', 'diagnostics']
    if not s.diagnostics:
        lines.append(f'  {MISSING}')
    for name in sorted(s.diagnostics):
        status = s.diagnostics[name]
        level = LEVEL_NAMES.get(status.level, str(status.level))
        lines.append(f'  {name:<24}{level:<6} {status.message}   ({status.age:.1f} s ago)')
        if status.values:
            values = ', '.join(f'{k}={v}' for k, v in sorted(status.values.items()))
            if len(values) > VALUES_WIDTH:
                values = values[:VALUES_WIDTH - 3] + '...'
            lines.append(f'    {values}')
    return '\n'.join(lines)


def _stop_event():
    """Return a StopFlag set by SIGINT / SIGTERM and a function restoring the old handlers."""
    if threading.current_thread() is not threading.main_thread():
        return StopFlag(), lambda: None
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def restore():
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return install_stop_handlers(), restore


def run_monitor(period=0.5, once=False, out=None, collect=ONCE_COLLECT, argv=None):
    """
    Show the suite live in the terminal until Ctrl-C; return the exit status (0).

    ``period``: redraw period (s). ``once``: collect for ``collect`` seconds, print one view
    and return. ``out``: the stream (default stdout); a tty is cleared before each view,
    anything else gets plain blocks. Uses the current ROS context if one is up (tests),
    otherwise initializes (and shuts down) its own with ``argv``.
    """
    if not (isinstance(period, (int, float)) and period > 0.0 and math.isfinite(period)):
        raise ValueError(f'period must be a finite number > 0 s, got {period!r}')
    if not (isinstance(collect, (int, float)) and collect >= 0.0 and math.isfinite(collect)):
        raise ValueError(f'collect must be a finite number >= 0 s, got {collect!r}')
    out = sys.stdout if out is None else out
    own_context = not rclpy.ok()
    if own_context:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop, restore_signals = _stop_event()
    node = None
    try:
        node = MonitorNode()
        executor = make_executor()
        executor.add_node(node)
        if once:
            deadline = time.monotonic() + collect
            spin_until(executor, stop, lambda: time.monotonic() >= deadline)
            out.write(render(node.snapshot()) + '\n')
            out.flush()
            return 0
        tty = getattr(out, 'isatty', lambda: False)()
        while not stop.is_set() and rclpy.ok():
            deadline = time.monotonic() + period
            spin_until(executor, stop, lambda: time.monotonic() >= deadline)
            if stop.is_set():
                break
            text = render(node.snapshot())
            out.write(CLEAR_SCREEN + text + '\n' if tty else text + '\n\n')
            out.flush()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        restore_signals()
        if own_context:
            rclpy.try_shutdown()
    return 0
