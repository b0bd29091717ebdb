"""
The bootstrap: start the four nodes from one configuration, in one process or several.

One process (default): the nodes are composed on one executor, as ros2/examples'
``composed.py`` does. ``processes=True``: each node runs as its own OS process with the
same generated params file, which is also how the suite is spread over machines.
Either way a :class:`~lqrfl_ros.ros.probe.Probe` in this process listens to the topics.
"""

from dataclasses import dataclass
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from lqrfl_ros.config_paths import config_path
from lqrfl_ros.core.dynamics import ArmParams
from lqrfl_ros.core.simulation import Rates
from lqrfl_ros.nodes.fuzzy_supervisor import FuzzySupervisor
from lqrfl_ros.nodes.ik_trajectory import IkTrajectory
from lqrfl_ros.nodes.lqr_controller import LqrControllerNode
from lqrfl_ros.nodes.plant_sim import PlantSim
from lqrfl_ros.ros.probe import Probe, SuiteError
from lqrfl_ros.ros.realtime import check_priority, cpu_wakeup_latency, realtime_priority
from lqrfl_ros.ros.spin import (install_stop_handlers, make_executor, shutdown_nodes, spin_until,
                                startup_heap_frozen)
from lqrfl_ros.ros.transport import prefer_udp
import numpy as np
import rclpy
from rclpy.signals import SignalHandlerOptions
import yaml

NODES = {'plant_sim': PlantSim, 'ik_trajectory': IkTrajectory,
         'lqr_controller': LqrControllerNode, 'fuzzy_supervisor': FuzzySupervisor}
CONTROLLERS = ('lqr', 'lqrfl')
WILDCARD = '/**'
# The nodes between a state going out and its torque coming back.
CRITICAL_NODES = ('plant_sim', 'lqr_controller')
PROCESS_STOP_TIMEOUT = 10.0


class ParamsFileError(ValueError):
    """A params file that is not in the ``node_name: ros__parameters:`` layout."""


@dataclass
class SuiteConfig:
    """What ``lqrfl run`` starts."""

    scenario: object
    controller: str = 'lqrfl'
    mode: str = 'lockstep'
    rates: Rates = Rates()
    model: str = 'paper'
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

    def node_names(self):
        """Return the nodes this configuration runs (no supervisor for plain LQR)."""
        if self.controller not in CONTROLLERS:
            raise ValueError(f'controller must be one of {CONTROLLERS}, got '
                             f'{self.controller!r}')
        return [name for name in NODES if name != 'fuzzy_supervisor' or
                self.controller == 'lqrfl']


def _flatten(mapping, prefix=''):
    flat = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f'{prefix}{key}.'))
        else:
            flat[f'{prefix}{key}'] = value
    return flat


def _nest(flat):
    nested = {}
    for key, value in flat.items():
        *path, leaf = key.split('.')
        node = nested
        for part in path:
            node = node.setdefault(part, {})
        node[leaf] = value
    return nested


def read_params_file(path):
    """Return ``{node_name: {param: value}}`` (dotted names) from a ROS 2 params file."""
    try:
        with open(path) as stream:
            data = yaml.safe_load(stream) or {}
    except yaml.YAMLError as exc:
        raise ParamsFileError(f'{path}: not valid YAML: {exc}') from exc
    if not isinstance(data, dict):
        raise ParamsFileError(f'{path}: expected node names at the top level')
    params = {}
    for node, section in data.items():
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict):
            raise ParamsFileError(f'{path}: section {node!r} needs a ros__parameters mapping')
        params[node.lstrip('/') if node != WILDCARD else WILDCARD] = _flatten(
            section['ros__parameters'])
    return params


def _coerce(default, value):
    """Give ``value`` the type of the declared ``default`` (YAML writes 2 for 2.0)."""
    if isinstance(default, bool) or isinstance(default, str):
        return value
    if isinstance(default, float):
        return float(value)
    if isinstance(default, list):
        return [float(v) for v in np.ravel(np.asarray(value, dtype=float))]
    return value


def _scenario_parameters(config, record):
    """Return per-node parameters that put the scenario and rates into effect."""
    scenario, rates = config.scenario, config.rates
    reference = scenario.reference(ArmParams())
    trajectory = dict(scenario.trajectory)
    ik = {'trajectory': trajectory.pop('type'), **trajectory}
    plant = {'physics_rate': rates.physics, 'publish_rate': rates.control,
             'initial_state': scenario.initial_state_for(reference).tolist(),
             'noise_std': list(scenario.noise_std),
             # Every other node subscribes the states, and so does a recording probe.
             'lockstep_wait_subscribers': len(config.node_names()) - 1 + int(record)}
    if scenario.disturbance is not None:
        plant.update({'disturbance_torque': list(scenario.disturbance.torque),
                      'disturbance_start': scenario.disturbance.start,
                      'disturbance_duration': scenario.disturbance.duration})
    controller = {'model': config.model}
    if config.mode == 'lockstep' and config.controller == 'lqrfl':
        controller['lockstep_weights_period'] = 1.0 / rates.supervisor
    return {'plant_sim': plant, 'ik_trajectory': ik, 'lqr_controller': controller,
            'fuzzy_supervisor': {'rate': rates.supervisor}}


def suite_parameters(config, record=False):
    """
    Return ``{node_name: {param: value}}`` for every node of ``config``.

    Layers, later winning: the package defaults (``config/params.yaml``), the scenario, the
    user's params file, then the time mode. Wildcard (``/**``) sections are resolved here so
    every node gets explicit values.
    """
    layers = [read_params_file(config_path('params.yaml')), _scenario_parameters(config, record)]
    if config.params_file:
        layers.append(read_params_file(config.params_file))
    result = {}
    for name in config.node_names():
        merged = {}
        for layer in layers:
            merged.update(layer.get(WILDCARD, {}))
            merged.update(layer.get(name, {}))
        specs = {spec.name: spec for spec in sys.modules[NODES[name].__module__].SPECS}
        merged = {key: _coerce(specs[key].default, value) if key in specs else value
                  for key, value in merged.items()}
        merged['mode'] = config.mode
        merged['use_sim_time'] = config.mode == 'lockstep' and name != 'plant_sim'
        if name == 'plant_sim':
            # The scenario's payload is on the real arm only, not on the controller's model.
            merged['arm.m2'] = merged['arm.m2'] * config.scenario.payload_factor
        result[name] = merged
    return result


def write_params_file(parameters, path):
    """Write ``{node: {param: value}}`` as a ROS 2 params file; return the path."""
    data = {node: {'ros__parameters': _nest(values)} for node, values in parameters.items()}
    Path(path).write_text(yaml.safe_dump(data, sort_keys=True))
    return path


def localhost_only():
    """Keep discovery on this machine, over UDP (see ``transport``), unless the user chose."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    prefer_udp()


def _initial_weights(parameters):
    controller = parameters['lqr_controller']
    return np.array(controller['q_diag']), float(controller['r'])


def run_suite(config, duration=None, recorder_path=None, on_spin=None, record=True):
    """
    Run the suite until ``duration`` seconds of plant time (or Ctrl-C); return the Probe.

    :param recorder_path: write every topic into this MCAP file.
    :param on_spin: called with the probe after each executor step (live views).
    :param record: keep every state and reference for ``probe.result()``; False listens to
        ``/diagnostics`` only (benchmarks).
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
        return _run_suite(config, duration, recorder_path, on_spin, record)


def _node_command(name, config, ros_args):
    options = []
    if name in CRITICAL_NODES:
        if config.rt_priority:
            options += ['--rt-priority', str(config.rt_priority)]
        if config.pin_cpus:
            cpus = sorted(os.sched_getaffinity(0))
            options += ['--cpus', str(cpus[CRITICAL_NODES.index(name)])]
    return [sys.executable, '-m', NODES[name].__module__, *options, *ros_args]


def _run_suite(config, duration, recorder_path, on_spin, record):
    parameters = suite_parameters(config, record)
    workdir = tempfile.TemporaryDirectory(prefix='lqrfl_run_')
    params_path = write_params_file(parameters, Path(workdir.name) / 'params.yaml')
    ros_args = ['--ros-args', '--params-file', str(params_path)]
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    stop = install_stop_handlers()
    nodes, children = [], []
    try:
        probe = Probe(duration, _initial_weights(parameters), record=record)
        nodes.append(probe)
        if recorder_path:
            from lqrfl_ros.ros.recorder import McapRecorder
            nodes.append(McapRecorder(recorder_path))
        if not config.processes:
            nodes.extend(NODES[name](cli_args=ros_args) for name in parameters)
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        # The node processes start only after the collection: a run does not wait for the
        # probe, so a long collection here must not overlap it.
        with startup_heap_frozen():
            if config.processes:
                children = [subprocess.Popen(_node_command(name, config, ros_args))
                            for name in parameters]
            spin_until(executor, stop, until=lambda: probe.done() or (
                children and _exited(children)) or (on_spin is not None and on_spin(probe)))
        # A node that ended before it was asked to is a failed run, whatever it printed.
        failed = [f'{child.args[2]} (exit {child.poll()})' for child in children
                  if child.poll() is not None]
    finally:
        _stop_children(children)
        shutdown_nodes(nodes)
        rclpy.try_shutdown()
        workdir.cleanup()
    if failed:
        raise SuiteError(f'node process(es) failed: {failed} (see the log above)')
    return probe


def _exited(children):
    return any(child.poll() is not None for child in children)


def _stop_children(children):
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGINT)
    deadline = time.monotonic() + PROCESS_STOP_TIMEOUT
    for child in children:
        try:
            child.wait(timeout=max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            print(f'lqrfl: {child.args[2]} did not stop within {PROCESS_STOP_TIMEOUT} s of '
                  'SIGINT; killed it', file=sys.stderr)
            child.kill()
            child.wait()
