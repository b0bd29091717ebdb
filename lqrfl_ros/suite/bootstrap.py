"""
The bootstrap: start the suite's nodes from one configuration, in one process or several.

One process (default): the nodes are composed on one executor, as ros2/examples'
``composed.py`` does. ``processes=True``: each node runs as its own OS process with the
same generated params file, which is also how the suite is spread over machines.
Either way a :class:`~lqrfl_ros.suite.probe.Probe` in this process listens to the topics.
"""

from dataclasses import dataclass
import os
import sys

from lqrfl_ros.core.control.registry import get_controller
from lqrfl_ros.core.sim.simulation import Rates
from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.ros.realtime import check_priority, cpu_wakeup_latency, realtime_priority
from lqrfl_ros.ros.spin import (install_stop_handlers, make_executor, shutdown_nodes, spin_until,
                                startup_heap_frozen)
from lqrfl_ros.ros.transport import prefer_udp
from lqrfl_ros.suite.errors import SuiteError
from lqrfl_ros.suite.namespaces import check_namespace, namespace_arguments, PlantConflict
from lqrfl_ros.suite.params_files import MemoryParamsFile, suite_parameters
from lqrfl_ros.suite.probe import Probe
from lqrfl_ros.suite.processes import NodeProcesses
import numpy as np
import rclpy
from rclpy.signals import SignalHandlerOptions


@dataclass
class SuiteConfig:
    """What ``lqrfl run`` starts."""

    scenario: object
    # A registry name (core/control/registry.py): the controller node runs it, and the fuzzy
    # supervisor node runs if it is a supervised one.
    controller: str = 'lqrfl_paper'
    mode: str = 'lockstep'
    rates: Rates = Rates()
    params_file: str = None
    processes: bool = False
    # SCHED_FIFO priority of the state-to-torque path (0: normal scheduling); with
    # processes=True it applies to the plant and controller processes only.
    rt_priority: int = 0
    # processes=True only: pin the plant and the controller to one CPU each (the first two
    # this process may use).
    pin_cpus: bool = False
    # CPU wake-up latency request (us) held while the suite runs, None for none. It is
    # machine-wide, so the bootstrap's request covers the node processes too.
    cpu_latency_us: int = None
    # Start the controller unconfigured: it waits for its lifecycle services (configure,
    # activate), and until then answers no state.
    inactive: bool = False
    # Run arm_visualizer (the arm as markers on arm_markers).
    visualizer: bool = True
    # The namespace of every node and topic of the suite ('' for the root namespace), so
    # that several suites share a DDS domain.
    namespace: str = ''
    # ROS remapping rules for every node of the suite and the listeners, ``from:=to`` or
    # ``node:from:=to`` for one node (a robot's topics, doc/usage.md#a-ros2_control-robot).
    remaps: tuple = ()
    # The plant's physics engine (core/arm/engines.py), None for the params file's choice.
    engine: str = None

    def __post_init__(self):
        self.namespace = check_namespace(self.namespace)

    def node_names(self):
        """Return the nodes this configuration runs (no supervisor for a fixed-weight LQR)."""
        supervised = get_controller(self.controller).supervised
        left_out = set() if supervised else {'fuzzy_supervisor'}
        if not self.visualizer:
            left_out.add('arm_visualizer')
        return [name for name in NODES if name not in left_out]


def localhost_only():
    """Keep discovery on this machine, over UDP (see ``transport``), unless the user chose."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    prefer_udp()


def _initial_weights(parameters):
    controller = parameters['lqr_controller']
    return np.array(controller['q_diag']), float(controller['r'])


def run_suite(config, duration=None, recorder=None, on_spin=None, record=True,
              check_conflicts=False, listeners=()):
    """
    Run the suite until ``duration`` seconds of plant time (or Ctrl-C); return the Probe.

    :param recorder: ``make(ros_args)``, a node that records the topics and is closed when
        the run is whole, even while the look for another plant goes on (``lqrfl run
        --record`` passes an MCAP recorder), or None.
    :param listeners: more ``make(ros_args)`` of nodes that listen to the suite in this
        process, as long as it runs (a live view: the Foxglove bridge); one may raise
        SuiteError if it cannot start.
    :param on_spin: called with the probe every few milliseconds (live views); the run
        ends when it returns True.
    :param record: keep every state and reference for ``probe.result()``; False listens to
        ``/diagnostics`` only (benchmarks). A run without a ``duration`` has no result to
        build and records nothing: it may last for hours, and its memory stays flat.
    :param check_conflicts: stop with a SuiteError if another plant_sim runs in the
        namespace (:class:`PlantConflict`): the suite's nodes start only after the first
        :data:`~lqrfl_ros.suite.namespaces.CONFLICT_LOOK` seconds of looking, and the run
        lasts at least :data:`~lqrfl_ros.suite.namespaces.CONFLICT_WINDOW` seconds, the
        time discovery takes.
    """
    localhost_only()
    check_priority(config.rt_priority)
    if config.pin_cpus and not (config.processes and len(os.sched_getaffinity(0)) >= 2):
        raise ValueError('pinning the plant and the controller to CPUs of their own needs '
                         'processes=True (--processes) and at least two CPUs')
    # In one process the whole suite is on the critical path.
    with realtime_priority(0 if config.processes else config.rt_priority) as priority_problem, \
            cpu_wakeup_latency(config.cpu_latency_us) as latency_problem:
        for problem in (priority_problem, latency_problem):
            if problem:
                print(f'warning: {problem}', file=sys.stderr)
        return _run_suite(config, duration, recorder, on_spin, record, check_conflicts,
                          listeners)


def _add_nodes(config, parameters, ros_args, make_recorder, listeners, nodes, executor):
    """Add the recorder, the listeners and the nodes of one process; return the recorder."""
    recorder = None if make_recorder is None else make_recorder(ros_args)
    if recorder is not None:
        nodes.append(recorder)
    nodes.extend(make(ros_args) for make in listeners)
    if not config.processes:
        nodes.extend(NODES[name].node_class(cli_args=ros_args) for name in parameters)
    for node in nodes[1:]:
        executor.add_node(node)
    return recorder


def _run_suite(config, duration, make_recorder, on_spin, record, check_conflicts, listeners):
    # First, so that a stop while the middleware starts winds the run down like any other.
    stop = install_stop_handlers()
    record = record and duration is not None
    parameters = suite_parameters(config, record)
    params_file = MemoryParamsFile(parameters, config.namespace)
    ros_args = ['--ros-args', '--params-file', params_file.path,
                *namespace_arguments(config.namespace),
                *(argument for rule in config.remaps for argument in ('-r', rule))]
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    nodes, processes, reasons = [], NodeProcesses(), []
    try:
        probe = Probe(duration, _initial_weights(parameters), record=record, cli_args=ros_args,
                      joint_names=tuple(parameters['plant_sim']['joint_names']))
        nodes.append(probe)
        executor = make_executor()
        executor.add_node(probe)
        conflict = PlantConflict(probe, config.namespace) if check_conflicts else None

        def conflict_found():
            if conflict is not None and conflict.watching():
                reason = conflict.found()
                if reason is not None:
                    reasons.append(reason)
            return bool(reasons)
        recorder = None

        def finished():
            if conflict_found():
                return True
            done = probe.done() or processes.exited() or (
                on_spin is not None and on_spin(probe))
            if done and conflict is not None and conflict.watching() and not processes.exited():
                # The run is whole, but discovery has not had its time: the recording
                # ends here, and the look for another plant goes on.
                if recorder is not None:
                    recorder.close()
                return False
            return done
        if conflict is not None:
            # Nothing that moves an arm (a state, a reference, a torque, a target from a
            # Foxglove client) goes out before the look for another suite.
            spin_until(executor, stop, until=lambda: conflict_found() or conflict.looked())
        if not (reasons or stop.is_set()):
            recorder = _add_nodes(config, parameters, ros_args, make_recorder, listeners,
                                  nodes, executor)
            # The node processes start only after the collection: a run does not wait for
            # the probe, so a long collection here must not overlap it.
            with startup_heap_frozen():
                if config.processes:
                    processes.start(parameters, config, ros_args, pass_fds=(params_file.fd,))
                if conflict is not None:
                    conflict.started()
                spin_until(executor, stop, until=finished, soon=probe.covered)
        # A node that ended before it was asked to is a failed run, whatever it printed.
        failed = [f'{name} (exit {code})' for name, code in processes.exited()]
    finally:
        processes.stop()
        shutdown_nodes(nodes)
        rclpy.try_shutdown()
        params_file.close()
    if reasons:
        raise SuiteError(reasons[0])
    if failed:
        raise SuiteError(f'node process(es) failed: {failed} (see the log above)')
    return probe
