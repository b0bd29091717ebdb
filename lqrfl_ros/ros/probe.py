"""
A listening node that turns the suite's topics back into a :class:`SimResult`.

It subscribes exactly what a user would echo (states, reference, torques, weights), so the
metrics of a ROS run are computed from the messages, not from inside the nodes. It also
measures, on a steady clock, how soon each state is answered by a torque command.
"""

from lqrfl_ros.core.simulation import SimResult
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.messages import InvalidMessage, read_joint_state, read_weights
from lqrfl_ros.ros.modes import stamp_ns
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


class Probe(Node):
    """Record the loop until the plant's clock has covered ``duration`` seconds."""

    def __init__(self, duration=None, initial_weights=None, measure_latency=True, **kwargs):
        super().__init__('lqrfl_probe', **kwargs)
        self.duration = duration
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._states, self._references = [], []
        # Weights in force before any arrive on the topic (the controller's parameters).
        self._weights = initial_weights or (np.full(4, np.nan), np.nan)
        self._weights_log = []
        self._pending = None
        self.latencies_ns, self.states_answered = [], 0
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, STREAM_QOS)
        self.create_subscription(JointState, topics.DESIRED_JOINT_STATES, self._on_reference,
                                 STREAM_QOS)
        if measure_latency:
            self.create_subscription(Float64MultiArray, topics.JOINT_TORQUE_CMD,
                                     self._on_torque, STREAM_QOS)
        self.create_subscription(Float64MultiArray, topics.LQR_WEIGHTS, self._on_weights,
                                 LATCHED_QOS)

    def _on_state(self, msg):
        try:
            q, dq = read_joint_state(msg)
        except InvalidMessage:
            return
        stamp = stamp_ns(msg.header.stamp)
        if self._states and stamp <= self._states[-1][0]:
            return  # a lockstep re-send of a state already recorded
        self._pending = self._steady.now().nanoseconds
        effort = np.array(msg.effort if len(msg.effort) == 2 else (np.nan, np.nan))
        self._states.append((stamp, q, dq, effort))
        self._weights_log.append(self._weights)

    def _on_reference(self, msg):
        try:
            q, dq = read_joint_state(msg)
        except InvalidMessage:
            return
        self._references.append((stamp_ns(msg.header.stamp), q, dq))

    def _on_torque(self, msg):
        if self._pending is not None:
            self.latencies_ns.append(self._steady.now().nanoseconds - self._pending)
            self.states_answered += 1
            self._pending = None

    def _on_weights(self, msg):
        try:
            self._weights = read_weights(msg)
        except InvalidMessage:
            return

    @property
    def states_seen(self):
        """Return how many valid joint states arrived."""
        return len(self._states)

    def elapsed(self):
        """Return the plant time covered so far (s)."""
        if len(self._states) < 2:
            return 0.0
        return (self._states[-1][0] - self._states[0][0]) * 1e-9

    def done(self):
        """Return True once ``duration`` seconds of plant time have been recorded."""
        return self.duration is not None and self.elapsed() >= self.duration - 1e-9

    def result(self):
        """
        Return the recorded run as a SimResult (t from the first state).

        ``tau[k]`` is the torque applied after state ``k``: the plant reports it as the
        effort of state ``k + 1``.
        """
        if len(self._states) < 2 or not self._references:
            raise RuntimeError('too few messages were recorded to build a result')
        stamps = np.array([s[0] for s in self._states])
        x = np.array([np.concatenate([s[1], s[2]]) for s in self._states])
        effort = np.array([s[3] for s in self._states])
        tau = np.vstack([effort[1:], effort[-1:]])
        ref_stamps = np.array([r[0] for r in self._references])
        order = np.argsort(ref_stamps, kind='stable')
        index = np.searchsorted(ref_stamps[order], stamps, side='right') - 1
        refs = [self._references[order[max(i, 0)]] for i in index]
        x_ref = np.array([np.concatenate([r[1], r[2]]) for r in refs])
        q_diag = np.array([w[0] for w in self._weights_log])
        r = np.array([w[1] for w in self._weights_log])
        return SimResult((stamps - stamps[0]) * 1e-9, x, x_ref, tau, q_diag, r)

    def latency_stats(self):
        """Return served share (%) and state-to-torque latency p50 / p99 (ms)."""
        latencies = np.array(self.latencies_ns) * 1e-6
        served = 100.0 * self.states_answered / max(len(self._states), 1)
        if latencies.size == 0:
            return {'served_pct': served, 'latency_p50_ms': None, 'latency_p99_ms': None}
        return {'served_pct': served,
                'latency_p50_ms': float(np.percentile(latencies, 50)),
                'latency_p99_ms': float(np.percentile(latencies, 99))}
