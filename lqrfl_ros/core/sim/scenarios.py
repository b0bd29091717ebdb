"""
Named scenarios: a reference trajectory, a duration and the plant's perturbations.

The same scenario drives an offline run (``simulate``) and a run of the node suite, so
results of the two can be compared; ``config/scenarios.yaml`` holds the shipped ones.
"""

from dataclasses import dataclass

from lqrfl_ros.core.arm.drive import DriveParams
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.config_paths import config_path, read_yaml_file, YamlFileError
from lqrfl_ros.core.reference.generators import trajectory_from_config
from lqrfl_ros.core.validation import as_array, as_positive
import numpy as np

_KEYS = {'description', 'duration', 'trajectory', 'initial_state', 'disturbance', 'noise_std',
         'payload_factor', 'arm', 'drive'}


class ScenarioError(ValueError):
    """A scenario definition that cannot be used; the message names it and the problem."""


@dataclass(frozen=True)
class Disturbance:
    """A torque pulse ``torque`` (N m) from ``start`` for ``duration`` seconds."""

    torque: tuple = (0.0, 0.0)
    start: float = 0.0
    duration: float = 0.0

    def __call__(self, t):
        """Return the disturbance torque at time ``t``."""
        if pulse_on(self.start, self.duration, t):
            return np.asarray(self.torque, dtype=float)
        return np.zeros(2)


def pulse_on(start, duration, t):
    """Return whether a pulse from ``start`` lasting ``duration`` is on at ``t`` (or arrays)."""
    return (start <= t) & (t < start + duration)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    description: str
    duration: float
    trajectory: dict
    initial_state: tuple = None
    disturbance: Disturbance = None
    noise_std: tuple = (0.0, 0.0, 0.0, 0.0)
    payload_factor: float = 1.0
    arm: tuple = ()
    drive: DriveParams = DriveParams()

    def arm_params(self, base):
        """Return the arm the scenario runs on: ``base`` with the scenario's ``arm`` terms."""
        return ArmParams(**{**base.as_dict(), **dict(self.arm)}) if self.arm else base

    def reference(self, params):
        """Return the reference trajectory for an arm with ``params``."""
        return trajectory_from_config(dict(self.trajectory), params)

    def initial_state_for(self, reference):
        """Return ``x0``: the scenario's, or the reference's start at rest."""
        if self.initial_state is not None:
            return np.array(self.initial_state)
        # Every trajectory holds its start before t = 0.
        return np.concatenate([reference.sample(-1.0)[0], np.zeros(2)])

    def plant_params(self, model_params):
        """
        Return the simulated arm: the model's, with the scenario's payload on link 2.

        ``model_params`` is the arm the controller knows, the scenario's ``arm`` terms
        included (:meth:`arm_params`).
        """
        return model_params.with_payload(self.payload_factor)


def _mapping(value, key):
    if not isinstance(value, dict):
        raise TypeError(f'{key} must be a mapping, got {type(value).__name__}')
    return value


def scenario_from_dict(name, spec):
    """Return a :class:`Scenario` from a mapping, or raise :class:`ScenarioError`."""
    try:
        if not isinstance(spec, dict):
            raise TypeError(f'must be a mapping, got {type(spec).__name__}')
        unknown = sorted(set(spec) - _KEYS)
        if unknown:
            raise ValueError(f'unknown keys {unknown}; allowed {sorted(_KEYS)}')
        if 'trajectory' not in spec or 'duration' not in spec:
            raise ValueError('needs a trajectory and a duration')
        disturbance = spec.get('disturbance')
        scenario = Scenario(
            name=name, description=str(spec.get('description', name)),
            duration=as_positive(spec['duration'], 'duration'),
            trajectory=dict(spec['trajectory']),
            initial_state=(None if spec.get('initial_state') is None else tuple(
                as_array(spec['initial_state'], (4,), 'initial_state'))),
            disturbance=None if disturbance is None else Disturbance(
                torque=tuple(as_array(disturbance.get('torque', (0, 0)), (2,), 'torque')),
                start=float(disturbance.get('start', 0.0)),
                duration=float(disturbance.get('duration', 0.0))),
            noise_std=tuple(as_array(spec.get('noise_std', (0, 0, 0, 0)), (4,), 'noise_std')),
            payload_factor=as_positive(spec.get('payload_factor', 1.0), 'payload_factor'),
            arm=tuple(_mapping(spec.get('arm', {}), 'arm').items()),
            drive=DriveParams.from_dict(_mapping(spec.get('drive', {}), 'drive')))
        scenario.arm_params(ArmParams())
        scenario.reference(ArmParams())
    except (TypeError, ValueError, AttributeError) as exc:
        raise ScenarioError(f'scenario {name!r}: {exc}') from exc
    return scenario


def load_scenarios(path=None):
    """Return ``{name: Scenario}`` from a YAML file (default: ``config/scenarios.yaml``)."""
    path = path or config_path('scenarios.yaml')
    try:
        data = read_yaml_file(path)
    except YamlFileError as exc:
        raise ScenarioError(str(exc)) from exc
    if not isinstance(data, dict):
        raise ScenarioError(f'{path}: expected a mapping of scenario names')
    return {name: scenario_from_dict(name, spec) for name, spec in data.items()}


def get_scenario(name, path=None):
    """Return one scenario by name; an unknown name raises with the list of known ones."""
    scenarios = load_scenarios(path)
    if name not in scenarios:
        raise ScenarioError(f'unknown scenario {name!r}; known: {sorted(scenarios)}')
    return scenarios[name]
