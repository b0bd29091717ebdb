"""
Executors, clean shutdown and the ``main`` of every node.

The nodes spin an EventsExecutor, the faster of rclpy's executors at 1 kHz
(doc/performance.md). Its ``spin()`` runs no callback and ignores SIGINT in these wheels,
so the nodes drive it with ``spin_until_future_complete`` on a future that a periodic look at
the stop flag completes, and handle SIGINT / SIGTERM themselves, which also lets the
controller publish a zero torque before the context goes down. The callbacks then run one
after another inside the executor's C++ loop; driven one callback at a time
(``spin_once``), the way back into Python and the stop condition after each cost as much
as a small callback.
"""

import argparse
from contextlib import contextmanager
import gc
import os
from pathlib import Path
import signal
import sys

from lqrfl_ros.core.parent_death import die_with_parent
from lqrfl_ros.ros.parameters import StartupError
from lqrfl_ros.ros.realtime import (check_cpu_latency, check_priority, cpu_wakeup_latency,
                                    LatencyError, parse_cpus, PriorityError, set_cpu_affinity,
                                    set_realtime_priority)
from lqrfl_ros.ros.transport import prefer_udp
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import remove_ros_args

# Seconds between two looks at the stop flag, and at the condition of ``spin_until`` when
# it has one.
SPIN_TIMEOUT = 0.05
UNTIL_PERIOD = 0.005
# Set by a parent process (the bootstrap) that a node must not outlive: its pid.
PARENT_PID_ENV = 'LQRFL_PARENT_PID'
# Seconds an orphaned node may take to wind down before SIGALRM ends it.
ORPHAN_STOP_TIMEOUT = 5


def make_executor(kind='events'):
    """Return an EventsExecutor (default) or a SingleThreadedExecutor."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if kind == 'single':
        return SingleThreadedExecutor()
    raise ValueError(f"executor must be 'events' or 'single', got {kind!r}")


def orphaned():
    """Return whether the parent named by ``PARENT_PID_ENV`` is gone (this is an orphan)."""
    parent = os.environ.get(PARENT_PID_ENV, '')
    return parent.isdigit() and os.getppid() != int(parent)


class StopFlag:
    """
    A stop request that a signal handler may set any number of times, even nested.

    ``threading.Event.set`` takes a lock that is not reentrant. A signal arriving while
    the handler holds it runs the handler again on the same thread, which then waits on
    its own lock for ever. Such bursts happen: a parent killed with ``kill -9`` can send the
    parent-death SIGTERM once for each of its threads that dies after the one that
    started the child. Setting an attribute takes no lock.
    """

    def __init__(self):
        self._requested = False

    def request(self):
        """Request the stop."""
        self._requested = True

    def is_set(self):
        """Return whether a stop was requested."""
        return self._requested


def install_stop_handlers():
    """
    Return a :class:`StopFlag` set by SIGINT or SIGTERM (the process then winds down).

    A process whose parent is gone (the parent-death SIGTERM of :func:`die_with_parent`)
    also gets an alarm: if its wind-down has not ended within :data:`ORPHAN_STOP_TIMEOUT`
    seconds, the kernel's default SIGALRM action ends it, since an orphan has nobody left
    to stop it.
    """
    stop = StopFlag()

    def handler(signum, frame):
        stop.request()
        if signum == signal.SIGTERM and orphaned():
            signal.signal(signal.SIGALRM, signal.SIG_DFL)
            signal.alarm(ORPHAN_STOP_TIMEOUT)
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop


def spin_until(executor, stop, until=None, soon=None):
    """
    Spin ``executor`` until ``stop`` is set, ``until()`` is true or ROS shuts down.

    A steady-clock timer on the executor's first node asks every :data:`UNTIL_PERIOD`
    seconds (:data:`SPIN_TIMEOUT` without ``until``), so the spin ends that much after the
    condition came true at most; and at once when the Future ``soon`` completes, so a
    callback that makes ``until()`` true ends the spin right after it. The executor's C++
    loop returns only when its queue runs empty or the future it spins for completes: a
    lockstep loop keeps the queue full, so only a callback inside it can end the spin.
    """
    done = Future()

    def look(_=None):
        if not done.done() and (stop.is_set() or (until is not None and until())):
            done.set_result(True)
    look()
    if done.done():
        return
    if soon is not None:
        soon.add_done_callback(look)
    node = executor.get_nodes()[0]
    timer = node.create_timer(SPIN_TIMEOUT if until is None else UNTIL_PERIOD, look,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        while not done.done():
            executor.spin_until_future_complete(done, timeout_sec=SPIN_TIMEOUT)
    except ExternalShutdownException:
        pass
    finally:
        node.destroy_timer(timer)


@contextmanager
def startup_heap_frozen():
    """
    Keep the cyclic garbage collector off everything allocated before the block.

    A process that has imported rclpy, numpy and scipy and built its nodes holds some
    hundred thousand objects the collector tracks. A full collection walks all of them and
    takes tens of milliseconds (doc/performance.md), a control blackout of that many periods
    when it falls in a 1 kHz loop. Frozen, they are skipped, and a collection walks only
    what the loop itself allocated.
    The start-up garbage is collected first, so none of it is frozen.
    """
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def shutdown_nodes(nodes):
    """Give each node its last word (``on_shutdown``), then destroy it."""
    for node in nodes:
        hook = getattr(node, 'on_shutdown', None)
        if hook is not None:
            hook()
    for node in nodes:
        node.destroy_node()


def node_arguments(argv):
    """
    Parse a node's own options (those outside ``--ros-args ... --``) from ``argv``.

    ``--rt-priority N`` runs the process under SCHED_FIFO priority N, ``--cpus 0,1``
    pins it to those CPUs and ``--cpu-latency-us N`` holds a CPU wake-up latency request
    of N microseconds while it runs (see ``realtime``).
    """
    parser = argparse.ArgumentParser(prog=Path(argv[0]).name if argv else None,
                                     description='A lqrfl_ros node; ROS arguments go after '
                                                 '--ros-args.')
    parser.add_argument('--rt-priority', type=int, default=0, metavar='N',
                        help='SCHED_FIFO priority 1..99 for this process (default: normal '
                             'scheduling)')
    parser.add_argument('--cpus', type=parse_cpus, default=set(), metavar='LIST',
                        help='pin this process to these CPU ids, e.g. 1 or 0,2 (default: any)')
    parser.add_argument('--cpu-latency-us', type=int, default=None, metavar='N',
                        help='keep idle CPUs able to wake within N us while the node runs '
                             '(0: they poll instead of halting; needs write access to '
                             '/dev/cpu_dma_latency; default: no request)')
    args = parser.parse_args(remove_ros_args(argv)[1:])
    try:
        check_priority(args.rt_priority)
        if args.cpu_latency_us is not None:
            check_cpu_latency(args.cpu_latency_us)
    except (PriorityError, LatencyError) as exc:
        parser.error(str(exc))
    return args


def node_main(node_class, argv=None):
    """
    Run one node until SIGINT/SIGTERM; a bad start-up config exits 1 with one line.

    The stop handlers come first: a stop that arrives while the node starts (rclpy.init,
    building the node) lets the start-up finish, then winds it down and exits 0, as a stop
    while it spins does.
    """
    argv = argv if argv is not None else sys.argv
    stop = install_stop_handlers()
    if os.environ.get(PARENT_PID_ENV, '').isdigit():
        # SIGTERM winds a node down as Ctrl-C does.
        die_with_parent(int(os.environ[PARENT_PID_ENV]), signal.SIGTERM)
    try:
        options = node_arguments(argv)
    except RuntimeError as exc:
        # rcl refused the ROS arguments, e.g. a params file that is not valid YAML.
        print(f'error: {exc}', file=sys.stderr)
        return 1
    prefer_udp()
    # Before rclpy.init, so that the middleware's threads inherit policy and affinity.
    for problem in (set_realtime_priority(options.rt_priority),
                    set_cpu_affinity(options.cpus)):
        if problem:
            print(f'warning: {problem}', file=sys.stderr)
    with cpu_wakeup_latency(options.cpu_latency_us) as problem:
        if problem:
            print(f'warning: {problem}', file=sys.stderr)
        return _spin_node(node_class, argv, stop)


def _spin_node(node_class, argv, stop):
    """Build ``node_class`` and spin it until ``stop`` is set; return the exit status."""
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    nodes = []
    try:
        nodes.append(node_class())
        executor = make_executor()
        executor.add_node(nodes[0])
        with startup_heap_frozen():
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
