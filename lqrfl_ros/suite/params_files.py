"""
The suite's parameters: ROS 2 params files read, layered and written for the nodes.

A params file has the ``node_name: ros__parameters:`` layout; ``/**`` holds what every
node shares (the arm). The layers, later winning: the package defaults
(``config/params.yaml``), the scenario, the user's params file, then the time mode.
"""

import os
from pathlib import Path

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.config_paths import config_path, read_yaml_file, YamlFileError
from lqrfl_ros.core.control.registry import get_controller
from lqrfl_ros.nodes.registry import NODES
import numpy as np
import yaml

WILDCARD = '/**'


class ParamsFileError(ValueError):
    """A params file that is not in the ``node_name: ros__parameters:`` layout."""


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
        data = read_yaml_file(path) or {}
    except YamlFileError as exc:
        raise ParamsFileError(str(exc)) from exc
    if not isinstance(data, dict):
        raise ParamsFileError(f'{path}: expected node names at the top level')
    params = {}
    for node, section in data.items():
        if not isinstance(section, dict) or not isinstance(section.get('ros__parameters'), dict):
            raise ParamsFileError(f'{path}: section {node!r} needs a ros__parameters mapping')
        params[node.lstrip('/') if node != WILDCARD else WILDCARD] = _flatten(
            section['ros__parameters'])
    return params


def check_known_names(params, path):
    """
    Raise ParamsFileError unless every node and parameter of ``params`` exists.

    ``params`` is :func:`read_params_file` of ``path``; a node section must name a node of
    the suite, each of its keys a parameter that node declares, and each ``/**`` key one
    that some node declares. A misspelt name would otherwise be ignored without a word.
    """
    declared = {name: {spec.name for spec in entry.specs} for name, entry in NODES.items()}
    unknown_nodes = sorted(set(params) - set(declared) - {WILDCARD})
    if unknown_nodes:
        raise ParamsFileError(f'{path}: unknown node name(s) {unknown_nodes}; the nodes are '
                              f'{sorted(declared)}')
    unknown = []
    for node, values in params.items():
        known = set().union(*declared.values()) if node == WILDCARD else declared[node]
        unknown += [f'{node}: {key}' for key in sorted(set(values) - known)]
    if unknown:
        raise ParamsFileError(f'{path}: unknown parameter(s) {unknown}; doc/parameters.md '
                              'lists every parameter of every node')


def params_file_text(parameters, namespace=''):
    """
    Return ``{node: {param: value}}`` as the text of a ROS 2 params file.

    With a ``namespace`` the sections are the nodes' full names (``/ns/plant_sim``): a
    section of a bare node name applies to that node in the root namespace only.
    """
    prefix = f'{namespace}/' if namespace else ''
    data = {prefix + node if node != WILDCARD else node: {'ros__parameters': _nest(values)}
            for node, values in parameters.items()}
    return yaml.safe_dump(data, sort_keys=True)


def write_params_file(parameters, path):
    """Write ``{node: {param: value}}`` as a ROS 2 params file; return the path."""
    Path(path).write_text(params_file_text(parameters))
    return path


class MemoryParamsFile:
    """
    A params file that lives only as long as the processes that hold it open.

    It is an anonymous in-memory file (``memfd_create``): nothing is left on disk
    whatever ends the run, ``kill -9`` included. ``path`` (``/proc/self/fd/N``) opens it
    in this process and in every child started with ``pass_fds=(fd,)``.
    """

    def __init__(self, parameters, namespace=''):
        """Write ``parameters`` (for the nodes in ``namespace``) into a new in-memory file."""
        self.fd = os.memfd_create('lqrfl_params', 0)
        os.write(self.fd, params_file_text(parameters, namespace).encode())
        self.path = f'/proc/self/fd/{self.fd}'

    def close(self):
        """Release the file (it is gone once no process holds it)."""
        os.close(self.fd)


def _coerce(default, value):
    """Give ``value`` the type of the declared ``default`` (YAML writes 2 for 2.0)."""
    if isinstance(default, bool) or isinstance(default, str):
        return value
    if isinstance(default, float):
        return float(value)
    if isinstance(default, list) and all(isinstance(v, str) for v in default):
        return list(value)
    if isinstance(default, list):
        return [float(v) for v in np.ravel(np.asarray(value, dtype=float))]
    return value


def _scenario_parameters(config, record):
    """Return per-node parameters that put the scenario and rates into effect."""
    scenario, rates = config.scenario, config.rates
    reference = scenario.reference(scenario.arm_params(ArmParams()))
    trajectory = dict(scenario.trajectory)
    ik = {'trajectory': trajectory.pop('type'), **trajectory}
    plant = {'physics_rate': rates.physics, 'publish_rate': rates.control,
             'initial_state': scenario.initial_state_for(reference).tolist(),
             'noise_std': list(scenario.noise_std), **vars(scenario.drive),
             # Every other node subscribes the states, and so does a recording probe.
             'lockstep_wait_subscribers': len(config.node_names()) - 1 + int(record)}
    if scenario.disturbance is not None:
        plant.update({'disturbance_torque': list(scenario.disturbance.torque),
                      'disturbance_start': scenario.disturbance.start,
                      'disturbance_duration': scenario.disturbance.duration})
    entry = get_controller(config.controller)
    controller = {'controller': entry.name, 'control_rate': rates.control,
                  'autostart': not config.inactive}
    if config.mode == 'lockstep' and entry.supervised:
        controller['lockstep_weights_period'] = 1.0 / rates.supervisor
    # The scenario's arm (a vertical one, say) is every node's arm.
    shared = {f'arm.{key}': value for key, value in scenario.arm}
    return {WILDCARD: shared, 'plant_sim': plant, 'ik_trajectory': ik,
            'lqr_controller': controller, 'fuzzy_supervisor': {'rate': rates.supervisor}}


def _check_controller_choice(user, config):
    """
    Refuse a user file that sets what the controller's name already decides.

    A controller of the time-average weights of another (``lqr_flmean``) runs on the
    weights of the file, which must give them.
    """
    entry = get_controller(config.controller)
    values = user.get('lqr_controller', {})
    chosen = {'controller': entry.name, 'model': entry.model, 'supervisor': entry.supervised}
    clash = {key: value for key, value in values.items()
             if key in chosen and value != chosen[key]}
    if clash:
        raise ParamsFileError(f'{config.params_file}: lqr_controller {clash} contradicts the '
                              f'controller {config.controller!r} (model {entry.model!r}, '
                              f'supervisor {entry.supervised}); choose the controller '
                              'by its name instead')
    missing = [key for key in ('q_diag', 'r') if entry.weights_of and key not in values]
    if missing:
        raise ParamsFileError(f'{config.params_file or "no params file"}: controller '
                              f'{config.controller!r} runs on the time-average weights of '
                              f'{entry.weights_of}: give lqr_controller {missing} in a params '
                              'file (core/sim/mean_weights.py finds them for a scenario)')


def suite_parameters(config, record=False):
    """
    Return ``{node_name: {param: value}}`` for every node of ``config`` (a SuiteConfig).

    Layers, later winning: the package defaults (``config/params.yaml``), the scenario, the
    user's params file, then the time mode. Wildcard (``/**``) sections are resolved here so
    every node gets explicit values.
    """
    layers = [read_params_file(config_path('params.yaml')), _scenario_parameters(config, record)]
    user = read_params_file(config.params_file) if config.params_file else {}
    check_known_names(user, config.params_file)
    _check_controller_choice(user, config)
    layers.append(user)
    result = {}
    for name in config.node_names():
        merged = {}
        for layer in layers:
            merged.update(layer.get(WILDCARD, {}))
            merged.update(layer.get(name, {}))
        specs = {spec.name: spec for spec in NODES[name].specs}
        merged = {key: _coerce(specs[key].default, value) if key in specs else value
                  for key, value in merged.items()}
        merged['mode'] = config.mode
        merged['use_sim_time'] = config.mode == 'lockstep' and name != 'plant_sim'
        if name == 'plant_sim' and config.engine is not None:
            merged['engine'] = config.engine  # the command line's choice, over any file
        if name == 'plant_sim':
            # The scenario's payload is on the real arm only, not on the controller's model.
            merged['arm.m2'] = merged['arm.m2'] * config.scenario.payload_factor
        result[name] = merged
    return result
