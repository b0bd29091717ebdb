"""
The baseline ROS loop: two minimal nodes, a timer publishing JointState and an answerer.

It is what rclpy itself costs on this machine, measured the way the suite's loop is (at
the sender, with :class:`~lqrfl_ros.ros.loop_timing.LoopTiming`). ``python -m
lqrfl_ros.bench.bare_loop`` runs the answering node alone, for the two-process baseline;
with ``--seconds S`` it runs the pair in one process at 1 kHz for ``S`` seconds and prints
its stats as JSON (``bench/cpu_load.py`` times it as a child process).
"""

import argparse
import json
import sys
import time

from lqrfl_ros.ros.loop_timing import LoopTiming
from lqrfl_ros.ros.messages import joint_state, torque_command
from lqrfl_ros.ros.qos import STREAM_QOS
from lqrfl_ros.ros.spin import install_stop_handlers, make_executor, spin_until
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

STATE_TOPIC, ANSWER_TOPIC = 'bench_state', 'bench_answer'


class Sender(Node):
    """Publish a JointState at ``rate`` and time the answers."""

    def __init__(self, rate):
        super().__init__('bench_sender')
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timing = LoopTiming(window=1_000_000)
        self.sent = 0
        self._pub = self.create_publisher(JointState, STATE_TOPIC, STREAM_QOS)
        self.create_subscription(Float64MultiArray, ANSWER_TOPIC, self._on_answer, STREAM_QOS)
        self.create_timer(1.0 / rate, self._tick)

    def _tick(self):
        self._pub.publish(joint_state(self.get_clock().now().to_msg(), (0.1, 0.2), (0.0, 0.0)))
        self.timing.state_sent(self._steady.now().nanoseconds)
        self.sent += 1

    def _on_answer(self, msg):
        self.timing.command_received(self._steady.now().nanoseconds)

    def answered_once(self):
        """Return True once a first answer came back (the loop is connected)."""
        return self.timing.stats()['latency_p50_ms'] is not None


class Answerer(Node):
    """Answer every JointState with a two-element Float64MultiArray."""

    def __init__(self):
        super().__init__('bench_answerer')
        self._pub = self.create_publisher(Float64MultiArray, ANSWER_TOPIC, STREAM_QOS)
        self.create_subscription(JointState, STATE_TOPIC, self._on_state, STREAM_QOS)

    def _on_state(self, msg):
        self._pub.publish(torque_command(msg.position))


def measure(rate, seconds, separate_process=False, connect_timeout=30.0):
    """Return LoopTiming stats of the bare loop at ``rate`` for ``seconds`` once connected."""
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    stop = install_stop_handlers()
    child = None
    nodes = []
    try:
        nodes.append(Sender(rate))
        if separate_process:
            import subprocess
            child = subprocess.Popen([sys.executable, '-m', __name__])
        else:
            nodes.append(Answerer())
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + connect_timeout
        spin_until(executor, stop, lambda: nodes[0].answered_once() or
                   time.monotonic() > deadline)
        nodes[0].timing = LoopTiming(window=1_000_000)
        end = time.monotonic() + seconds
        spin_until(executor, stop, lambda: time.monotonic() > end)
        return nodes[0].timing.stats()
    finally:
        if child is not None:
            child.terminate()
            child.wait(timeout=10)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


def main(argv=None):
    """Run the answering node until SIGINT or SIGTERM, or the pair for ``--seconds``."""
    parser = argparse.ArgumentParser(prog='python -m lqrfl_ros.bench.bare_loop',
                                     description=main.__doc__)
    parser.add_argument('--seconds', type=float, default=None,
                        help='run the pair in this process at 1 kHz this long once connected; '
                             'print its stats as JSON')
    args = parser.parse_args(argv)
    if args.seconds is not None:
        print(json.dumps(measure(1000.0, args.seconds)))
        return 0
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = install_stop_handlers()
    node = Answerer()
    executor = make_executor()
    executor.add_node(node)
    try:
        spin_until(executor, stop)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
