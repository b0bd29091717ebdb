"""
A listening node that turns the suite's topics back into a :class:`SimResult`.

It subscribes exactly what a user would echo (states, reference, weights, diagnostics), so
the metrics of a ROS run are computed from the messages, not from inside the nodes. Loop
timing comes from the plant's own diagnostics, measured where the answer is needed.

A recording probe keeps every state and reference of its run until the run is whole (the
end-of-run metrics and plots need them all); one that only listens keeps the last status of
its plant and nothing else, so its memory stays flat however long it runs.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from lqrfl_ros.core.sim.simulation import SimResult
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.cdr import header_stamp_ns, parse_joint_state, read_serialized_weights
from lqrfl_ros.ros.messages import InvalidMessage, joint_indices, JOINT_NAMES, joint_vectors
from lqrfl_ros.ros.modes import stamp_ns
from lqrfl_ros.ros.qos import LATCHED_QOS, LISTENER_QOS, STREAM_QOS
from lqrfl_ros.suite.errors import SuiteError
import numpy as np
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


class Probe(Node):
    """
    Record the loop until the plant's clock has covered ``duration`` seconds.

    With ``record=False`` it only listens to ``/diagnostics`` (the plant reports its
    simulated time there once a second) and ``/clock`` (lockstep, 100 Hz): what a
    benchmark needs without adding a subscriber to every 1 kHz stream. ``joint_names`` are
    the arm's joints in the JointStates (the suite's ``joint_names``).
    """

    def __init__(self, duration=None, initial_weights=None, record=True,
                 joint_names=JOINT_NAMES, **kwargs):
        super().__init__('lqrfl_probe', **kwargs)
        self.joint_names = tuple(joint_names)
        # The plant of this probe's namespace: /diagnostics is shared by every suite.
        self._plant = f'{self.get_namespace().rstrip("/")}/plant_sim'
        self.duration, self.record = duration, record
        self._states, self._references = [], []
        # Weights in force before any arrive on the topic (the controller's parameters).
        self._weights = initial_weights or (np.full(4, np.nan), np.nan)
        self._weights_log = []
        # The key/values of the last status of this namespace's plant: /diagnostics carries
        # every node's, and any publisher's, so no other name is kept.
        self._plant_status = {}
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics,
                                 STREAM_QOS)
        self._clock_ns = 0
        # Plant time covered so far (s), kept current by the callbacks; ``covered`` is
        # completed by the one that covers ``duration``, so the run's spin ends right there.
        self._elapsed = 0.0
        self.covered = Future()
        self._first_wall = self._last_wall = None
        if not record:
            self.create_subscription(ClockMsg, topics.CLOCK, self._on_clock, STREAM_QOS)
            return
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, LISTENER_QOS,
                                 raw=True)
        self.create_subscription(JointState, topics.DESIRED_JOINT_STATES, self._on_reference,
                                 LISTENER_QOS, raw=True)
        self.create_subscription(Float64MultiArray, topics.LQR_WEIGHTS, self._on_weights,
                                 LATCHED_QOS, raw=True)

    # States and references are kept serialized and decoded in result(): building a
    # JointState per message would make the probe the slowest node of a lockstep run.
    def _on_state(self, data):
        if self.done():
            return  # the run is whole; the suite may run on a little before it stops
        stamp = header_stamp_ns(data)
        if stamp is None or (self._states and stamp <= self._states[-1][0]):
            return  # a lockstep re-send of a state already recorded
        self._mark_wall()
        self._states.append((stamp, data))
        self._weights_log.append(self._weights)
        self._cover((stamp - self._states[0][0]) * 1e-9)

    def _mark_wall(self):
        self._last_wall = time.monotonic()
        if self._first_wall is None:
            self._first_wall = self._last_wall

    def _on_clock(self, msg):
        self._clock_ns = stamp_ns(msg.clock)
        self._mark_wall()
        self._cover(self._clock_ns * 1e-9)

    def _on_reference(self, data):
        if self.done():
            return
        stamp = header_stamp_ns(data)
        if stamp is not None:
            self._references.append((stamp, data))

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == self._plant:
                self._plant_status = {pair.key: pair.value for pair in status.values}
        if not self.record:
            # The plant reports its simulated time once a second.
            reported = self._plant_status.get('sim_time')
            if reported is not None:
                self._cover(float(reported))

    def _on_weights(self, data):
        try:
            self._weights = read_serialized_weights(data)
        except InvalidMessage:
            return

    def _cover(self, elapsed):
        """Take ``elapsed`` s of plant time as covered if later; complete ``covered`` once done."""
        self._elapsed = max(self._elapsed, elapsed)
        if self.done() and not self.covered.done():
            self.covered.set_result(True)

    def elapsed(self):
        """Return the plant time covered so far (s)."""
        return self._elapsed

    def loop_wall_seconds(self):
        """Return the wall time from the first to the last state (or /clock tick) seen (s)."""
        return 0.0 if self._first_wall is None else self._last_wall - self._first_wall

    def done(self):
        """Return True once ``duration`` seconds of plant time have been recorded."""
        return self.duration is not None and self.elapsed() >= self.duration - 1e-9

    def result(self):
        """
        Return the recorded run as a SimResult (t from the first state).

        ``tau[k]`` is the torque applied after state ``k``: the plant reports it as the
        effort of state ``k + 1``.
        """
        states = [(stamp, decoded, weights) for (stamp, data), weights
                  in zip(self._states, self._weights_log)
                  if (decoded := _decode(data, self.joint_names)) is not None]
        references = [(stamp, decoded) for stamp, data in self._references
                      if (decoded := _decode(data, self.joint_names)) is not None]
        if len(states) < 2 or not references:
            raise SuiteError('too few messages were recorded to build a result: did every node '
                             'start? (see the log above)')
        stamps = np.array([stamp for stamp, _, _ in states])
        x = np.array([decoded[0] for _, decoded, _ in states])
        effort = np.array([decoded[1] for _, decoded, _ in states])
        tau = np.vstack([effort[1:], effort[-1:]])
        ref_stamps = np.array([stamp for stamp, _ in references])
        order = np.argsort(ref_stamps, kind='stable')
        index = np.searchsorted(ref_stamps[order], stamps, side='right') - 1
        x_ref = np.array([references[order[max(i, 0)]][1][0] for i in index])
        q_diag = np.array([weights[0] for _, _, weights in states])
        r = np.array([weights[1] for _, _, weights in states])
        return SimResult((stamps - stamps[0]) * 1e-9, x, x_ref, tau, q_diag, r)

    def plant_loop_timing(self):
        """Return the plant's last reported loop timing (served %, latency p50 / p99 ms)."""
        values = self._plant_status
        timing = {key: (None if values.get(f'loop_{key}', 'n/a') == 'n/a'
                        else float(values[f'loop_{key}']))
                  for key in ('served_pct', 'latency_p50_ms', 'latency_p99_ms')}
        timing['states'] = int(values.get('loop_states', 0))
        return timing


def _decode(data, joint_names):
    """
    Return ``([q, dq], effort)`` of ``joint_names`` of a serialized JointState, or None.

    The probe only listens: an invalid message is left out, not refused.
    """
    try:
        _, names, position, velocity, effort = parse_joint_state(data)
        x = np.concatenate(joint_vectors(names, position, velocity, joint_names))
    except InvalidMessage:
        return None
    return x, np.array([effort[i] for i in joint_indices(names, joint_names)]
                       if len(effort) == len(names) else (np.nan, np.nan))
