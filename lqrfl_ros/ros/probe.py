"""
A listening node that turns the suite's topics back into a :class:`SimResult`.

It subscribes exactly what a user would echo (states, reference, weights, diagnostics), so
the metrics of a ROS run are computed from the messages, not from inside the nodes. Loop
timing comes from the plant's own diagnostics, measured where the answer is needed.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from lqrfl_ros.core.simulation import SimResult
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.messages import InvalidMessage, read_joint_state, read_weights
from lqrfl_ros.ros.modes import stamp_ns
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


class Probe(Node):
    """
    Record the loop until the plant's clock has covered ``duration`` seconds.

    With ``record=False`` it only listens to ``/diagnostics`` (the plant reports its
    simulated time there once a second): what a benchmark needs without adding a
    subscriber to every 1 kHz stream.
    """

    def __init__(self, duration=None, initial_weights=None, record=True, **kwargs):
        super().__init__('lqrfl_probe', **kwargs)
        self.duration, self.record = duration, record
        self._states, self._references = [], []
        # Weights in force before any arrive on the topic (the controller's parameters).
        self._weights = initial_weights or (np.full(4, np.nan), np.nan)
        self._weights_log = []
        self.diagnostics = {}
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics,
                                 STREAM_QOS)
        if not record:
            return
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, STREAM_QOS)
        self.create_subscription(JointState, topics.DESIRED_JOINT_STATES, self._on_reference,
                                 STREAM_QOS)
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
        self._last_wall = time.monotonic()
        if not self._states:
            self._first_wall = self._last_wall
        effort = np.array(msg.effort if len(msg.effort) == 2 else (np.nan, np.nan))
        self._states.append((stamp, q, dq, effort))
        self._weights_log.append(self._weights)

    def _on_reference(self, msg):
        try:
            q, dq = read_joint_state(msg)
        except InvalidMessage:
            return
        self._references.append((stamp_ns(msg.header.stamp), q, dq))

    def _on_diagnostics(self, msg):
        for status in msg.status:
            self.diagnostics[status.name] = {pair.key: pair.value for pair in status.values}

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
        if not self.record:
            return float(self.diagnostics.get('/plant_sim', {}).get('sim_time', 0.0))
        if len(self._states) < 2:
            return 0.0
        return (self._states[-1][0] - self._states[0][0]) * 1e-9

    def loop_wall_seconds(self):
        """Return the wall time from the first to the last recorded state (s)."""
        return self._last_wall - self._first_wall if self._states else 0.0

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

    def plant_loop_timing(self):
        """Return the plant's last reported loop timing (served %, latency p50 / p99 ms)."""
        values = self.diagnostics.get('/plant_sim', {})
        return {key: (None if values.get(f'loop_{key}', 'n/a') == 'n/a'
                      else float(values[f'loop_{key}']))
                for key in ('served_pct', 'latency_p50_ms', 'latency_p99_ms')}
