"""
Score files: the arm, the references, the criterion, the categories and their levels.

:func:`load_score` reads and validates one (``config/score/default.yaml``) into a
:class:`ScoreConfig`. Each category's levels are a grid in the category's unit
(:data:`levels.UNITS`): ``levels`` values evenly spaced over ``range``, or for the model
inaccuracy over each parameter's own range of factors.
"""

from dataclasses import dataclass, replace
import math
from pathlib import Path

from lqrfl_ros.analysis.experiment import controller_spec, ControllerSpec
from lqrfl_ros.analysis.robustness.distributions import number
from lqrfl_ros.analysis.score.errors import ScoreError
from lqrfl_ros.analysis.score.levels import (CATEGORIES, check_plants, MODEL_PARAMETERS,
                                             rollouts)
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.config_paths import config_path, load_config
from lqrfl_ros.core.control.registry import CONTROLLER_NAMES, get_controller
from lqrfl_ros.core.sim.scenarios import load_scenarios
from lqrfl_ros.core.sim.simulation import Rates
from lqrfl_ros.core.validation import as_count, as_positive_int
import numpy as np

DEFAULT_CONFIG = 'score/default.yaml'
_KEYS = {'description', 'scenario', 'scenarios_file', 'references', 'controllers', 'seed',
         'rates', 'tau_max', 'success', 'categories', 'realtime'}
_CATEGORY_KEYS = {'levels', 'range', 'repetitions', 'parameters', 'duration', 'start'}
_SUCCESS_KEYS = ('final_error_deg', 'max_saturation_pct', 'divergence_deg')


@dataclass(frozen=True)
class Criterion:
    """What one rollout needs to succeed."""

    final_error_deg: float = 2.0
    max_saturation_pct: float = 10.0
    divergence_deg: float = 180.0

    def describe(self):
        """Return the criterion as a sentence."""
        return (f'A rollout succeeds if its tracking error at the end of the run is within '
                f'{self.final_error_deg:g} deg on both joints, its torque is at the limit at '
                f'most {self.max_saturation_pct:g} % of the control steps, and it does not '
                f'diverge (its state stays finite, no gain redesign is refused, and its '
                f'tracking error never exceeds {self.divergence_deg:g} deg)')


@dataclass(frozen=True)
class Level:
    """One level of a category: its position in the grid and its value (unit: UNITS)."""

    category: str
    parameter: str
    index: int
    value: float


@dataclass(frozen=True)
class Category:
    """A category's levels, repetitions and, for the torque pulses, their timing."""

    name: str
    levels: tuple
    repetitions: int = 1
    pulse_duration: float = 0.1
    pulse_start: tuple = (1.0, 3.0)


@dataclass(frozen=True)
class Realtime:
    """The labels of the controllers run through the node suite in realtime, the reference."""

    controllers: tuple = ()
    reference: str = 'step'


@dataclass(frozen=True)
class ScoreConfig:
    """A validated score file."""

    scenario: object
    references: tuple
    controllers: tuple
    categories: tuple
    criterion: Criterion = Criterion()
    realtime: Realtime = Realtime()
    seed: int = 0
    rates: Rates = Rates()
    tau_max: float = 10.0
    model_params: ArmParams = ArmParams()
    description: str = ''
    source: str = None

    def select(self, controllers=None, seed=None):
        """
        Return a copy with other controllers (the file's labels or registry names) or seed.

        Of the file's realtime controllers, those no longer selected are dropped.
        """
        config = self
        if controllers is not None:
            specs = tuple(_selected(self.controllers, name) for name in controllers)
            labels = [spec.label for spec in specs]
            if len(set(labels)) != len(labels):
                raise ScoreError(f'--controllers: name each controller once, got {labels}')
            config = replace(config, controllers=specs, realtime=replace(
                config.realtime, controllers=tuple(
                    label for label in config.realtime.controllers if label in labels)))
        if seed is not None:
            config = replace(config, seed=as_count(seed, 'seed', ScoreError))
        return config

    def reference(self, name):
        """Return the scenario of reference ``name``: the arm's, with that reference."""
        for scenario in self.references:
            if scenario.name == name:
                return scenario
        raise ScoreError(f'unknown reference {name!r}; this file has '
                         f'{[scenario.name for scenario in self.references]}')


def _mapping(value, key):
    if not isinstance(value, dict):
        raise ScoreError(f'{key} must be a mapping, got {value!r}')
    return value


def _controllers(entries, key):
    """Return the ControllerSpecs of registry names or ``{controller: name, ...}`` mappings."""
    if not isinstance(entries, (list, tuple)) or not entries:
        raise ScoreError(f'{key} must be a non-empty list of registry names or mappings, '
                         f'got {entries!r}')
    specs = tuple(controller_spec(entry) for entry in entries)
    labels = [spec.label for spec in specs]
    if len(set(labels)) != len(labels):
        raise ScoreError(f'{key}: the controller labels must be distinct, got {labels}')
    return specs


def _selected(specs, name):
    """Return the file's controller labelled ``name``, or the registry's of that name."""
    for spec in specs:
        if spec.label == name:
            return spec
    if name in CONTROLLER_NAMES:
        return ControllerSpec(name, name)
    raise ScoreError(f'--controllers: unknown controller {name!r}; this file has '
                     f'{[spec.label for spec in specs]}, the registry {list(CONTROLLER_NAMES)}')


def _grid(spec, key, count, low=0.0):
    """Return ``count`` values evenly spaced over the ``[lo, hi]`` of ``spec``."""
    if not isinstance(spec, list) or len(spec) != 2:
        raise ScoreError(f'{key} must be a range [lo, hi], got {spec!r}')
    lo, hi = (number(value, key) for value in spec)
    if not low <= lo < hi:
        raise ScoreError(f'{key} must be a range [lo, hi] with {low:g} <= lo < hi, got {spec}')
    return tuple(float(value) for value in np.linspace(lo, hi, count))


def _category(name, spec, rates):
    key = f'categories.{name}'
    spec = _mapping(spec, key)
    unknown = sorted(set(spec) - _CATEGORY_KEYS)
    if unknown:
        raise ScoreError(f'{key}: unknown keys {unknown}; allowed {sorted(_CATEGORY_KEYS)}')
    count = as_positive_int(spec.get('levels', 21), f'{key}.levels', ScoreError)
    repetitions = as_positive_int(spec.get('repetitions', 1), f'{key}.repetitions', ScoreError)
    if name == 'model_inaccuracy':
        if 'range' in spec:
            raise ScoreError(f'{key}: give each parameter its range of factors under '
                             f'parameters, not one range')
        parameters = _mapping(spec.get('parameters'), f'{key}.parameters')
        unknown = [p for p in parameters if p not in MODEL_PARAMETERS]
        if unknown or not parameters:
            raise ScoreError(f'{key}.parameters: give some of {list(MODEL_PARAMETERS)}, got '
                             f'{sorted(parameters)}')
        levels = tuple(Level(name, parameter, i, value)
                       for parameter in MODEL_PARAMETERS if parameter in parameters
                       for i, value in enumerate(_grid(parameters[parameter],
                                                       f'{key}.parameters.{parameter}',
                                                       count)))
    else:
        if 'parameters' in spec:
            raise ScoreError(f'{key}: only model_inaccuracy takes parameters')
        levels = tuple(Level(name, None, i, value) for i, value in enumerate(
            _grid(spec.get('range'), f'{key}.range', count)))
    if name == 'time_delay':
        for level in levels:
            steps = level.value * 1e-3 * rates.physics
            if not math.isclose(steps, round(steps), abs_tol=1e-9):
                raise ScoreError(f'{key}: the delay {level.value:g} ms is not a whole number '
                                 f'of physics steps ({1e3 / rates.physics:g} ms): choose a '
                                 'range and levels on that grid')
    if name != 'perturbation' and ({'duration', 'start'} & set(spec)):
        raise ScoreError(f'{key}: only perturbation takes duration and start')
    duration = number(spec.get('duration', Category.pulse_duration), f'{key}.duration')
    if not duration > 0.0:
        raise ScoreError(f'{key}.duration must be > 0 s, got {duration:g}')
    start = _grid(spec.get('start', list(Category.pulse_start)), f'{key}.start', 2)
    return Category(name, levels, repetitions, duration, start)


def _reference(base, name, spec):
    key = f'references.{name}'
    spec = _mapping(spec, key)
    if set(spec) != {'trajectory', 'duration'}:
        raise ScoreError(f'{key} must have a trajectory and a duration (s), got {sorted(spec)}')
    duration = number(spec['duration'], f'{key}.duration')
    if not duration > 0.0:
        raise ScoreError(f'{key}.duration must be > 0 s, got {duration:g}')
    scenario = replace(base, name=str(name), trajectory=dict(_mapping(
        spec['trajectory'], f'{key}.trajectory')), duration=duration,
        description=f'{base.name} arm, {name} reference')
    try:
        scenario.reference(scenario.arm_params(ArmParams()))
    except (TypeError, ValueError) as exc:
        raise ScoreError(f'{key}.trajectory: {exc}') from exc
    return scenario


def _check_runs(config):
    """Refuse pulses and delays that do not fit in every reference's run."""
    for category in config.categories:
        for scenario in config.references:
            if category.name == 'perturbation' and (
                    category.pulse_start[1] + category.pulse_duration >= scenario.duration):
                raise ScoreError(f'categories.perturbation: a pulse starting up to '
                                 f'{category.pulse_start[1]:g} s for '
                                 f'{category.pulse_duration:g} s must end before the '
                                 f'{scenario.name} reference ends ({scenario.duration:g} s)')
            if category.name == 'time_delay' and (
                    category.levels[-1].value * 1e-3 >= scenario.duration):
                raise ScoreError(f'categories.time_delay: the longest delay must be shorter '
                                 f'than the {scenario.name} reference ({scenario.duration:g} s)')


def _realtime(spec, references, controllers):
    spec = _mapping(spec if spec is not None else {}, 'realtime')
    unknown = sorted(set(spec) - {'controllers', 'reference'})
    if unknown:
        raise ScoreError(f'realtime: unknown keys {unknown}; allowed [controllers, reference]')
    labels = spec.get('controllers', [])
    if not isinstance(labels, list) or len(set(map(str, labels))) != len(labels):
        raise ScoreError(f'realtime.controllers must be a list of distinct labels, got '
                         f'{labels!r}')
    by_label = {entry.label: entry for entry in controllers}
    for label in labels:
        entry = by_label.get(label)
        if entry is None:
            raise ScoreError(f'realtime.controllers: {label!r} is not one of the controllers '
                             f'scored ({list(by_label)})')
        if entry.options or get_controller(entry.name).weights_of is not None:
            raise ScoreError(f'realtime.controllers: {label} has options or takes the mean '
                             'weights of another run, which the node suite takes only from '
                             'a params file: leave it out')
    reference = str(spec.get('reference', Realtime.reference))
    if reference not in [scenario.name for scenario in references]:
        raise ScoreError(f'realtime.reference: unknown reference {reference!r}; this file has '
                         f'{[scenario.name for scenario in references]}')
    return Realtime(tuple(labels), reference)


def score_from_dict(data, base_dir='.', source=None):
    """Return a :class:`ScoreConfig` from a mapping such as a parsed score file."""
    data = _mapping(data, 'a score file')
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ScoreError(f'unknown score keys {unknown}; allowed {sorted(_KEYS)}')
    scenarios_file = data.get('scenarios_file')
    scenarios = load_scenarios(None if scenarios_file is None else
                               Path(base_dir) / scenarios_file)
    name = data.get('scenario', 'real_motors')
    if name not in scenarios:
        raise ScoreError(f'scenario: unknown scenario {name!r}; known: {sorted(scenarios)}')
    references = _mapping(data.get('references'), 'references')
    if not references:
        raise ScoreError('references must name at least one reference')
    references = tuple(_reference(scenarios[name], key, spec)
                       for key, spec in references.items())
    controllers = data.get('controllers')
    rates = Rates(**_mapping(data.get('rates') or {}, 'rates'))
    categories = _mapping(data.get('categories'), 'categories')
    unknown = sorted(set(categories) - set(CATEGORIES))
    if unknown or not categories:
        raise ScoreError(f'categories: give some of {list(CATEGORIES)}, got '
                         f'{sorted(categories)}')
    success = _mapping(data.get('success') or {}, 'success')
    unknown = sorted(set(success) - set(_SUCCESS_KEYS))
    if unknown:
        raise ScoreError(f'success: unknown keys {unknown}; allowed {list(_SUCCESS_KEYS)}')
    criterion = Criterion(**{key: number(value, f'success.{key}')
                             for key, value in success.items()})
    for key in _SUCCESS_KEYS:
        if not getattr(criterion, key) > 0.0:
            raise ScoreError(f'success.{key} must be > 0, got {getattr(criterion, key):g}')
    tau_max = number(data.get('tau_max', ScoreConfig.tau_max), 'tau_max')
    if not tau_max > 0.0:
        raise ScoreError(f'tau_max must be > 0 N m, got {tau_max:g}')
    controllers = _controllers(list(CONTROLLER_NAMES) if controllers is None else controllers,
                               'controllers')
    config = ScoreConfig(
        scenario=scenarios[name], references=references, controllers=controllers,
        categories=tuple(_category(category, categories[category], rates)
                         for category in CATEGORIES if category in categories),
        criterion=criterion, realtime=_realtime(data.get('realtime'), references, controllers),
        seed=as_count(data.get('seed', 0), 'seed', ScoreError), rates=rates,
        tau_max=tau_max, description=str(data.get('description', '')), source=source)
    _check_runs(config)
    check_plants(config, rollouts(config))
    return config


def load_score(path=None):
    """Return the :class:`ScoreConfig` of a YAML file (default ``config/score/default``)."""
    return load_config(path if path is not None else config_path(DEFAULT_CONFIG),
                       score_from_dict, ScoreError)
