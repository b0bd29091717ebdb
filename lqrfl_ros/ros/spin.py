"""
Executors, clean shutdown and the ``main`` of every node.

The EventsExecutor answered a 1 kHz loop with a p50 of 0.10 ms here against 0.36 ms for the
SingleThreadedExecutor, but its ``spin()`` ran no callback and ignored SIGINT in these
wheels; so the nodes drive it with ``spin_once`` and handle SIGINT / SIGTERM themselves,
which also lets the controller publish a zero torque before the context goes down.
"""

import signal
import sys
import threading

from lqrfl_ros.ros.parameters import StartupError
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

SPIN_TIMEOUT = 0.05


def make_executor(kind='events'):
    """Return an EventsExecutor (default) or a SingleThreadedExecutor."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if kind == 'single':
        return SingleThreadedExecutor()
    raise ValueError(f"executor must be 'events' or 'single', got {kind!r}")


def install_stop_handlers():
    """Return an Event set by SIGINT or SIGTERM (the process then winds down cleanly)."""
    stop = threading.Event()

    def handler(signum, frame):
        stop.set()
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop


def spin_until(executor, stop, until=None):
    """Spin ``executor`` until ``stop`` is set, ``until()`` is true or ROS shuts down."""
    try:
        while not stop.is_set() and (until is None or not until()):
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
    except ExternalShutdownException:
        pass


def shutdown_nodes(nodes):
    """Give each node its last word (``on_shutdown``), then destroy it."""
    for node in nodes:
        hook = getattr(node, 'on_shutdown', None)
        if hook is not None:
            hook()
    for node in nodes:
        node.destroy_node()


def node_main(node_class, argv=None):
    """Run one node until SIGINT/SIGTERM; a bad start-up config exits 1 with one line."""
    try:
        rclpy.init(args=argv if argv is not None else sys.argv,
                   signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:
        # rcl refused the command line, e.g. a params file that is not valid YAML (RCLError).
        print(f'error: {exc}', file=sys.stderr)
        return 1
    stop = install_stop_handlers()
    nodes = []
    try:
        nodes.append(node_class())
        executor = make_executor()
        executor.add_node(nodes[0])
        spin_until(executor, stop)
    except StartupError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        shutdown_nodes(nodes)
        rclpy.try_shutdown()
    return 0
