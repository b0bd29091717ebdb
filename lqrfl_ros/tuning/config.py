"""
What ``lqrfl tune`` tunes, on what, for which cost: the tuning file, checked.

A tuning file (``config/tuning/default.yaml``) names a robustness campaign (the arm
distribution, rates, torque limit), the controllers (registry names, or entries as a
campaign lists them: ``{controller: NAME, label: L, option: value}``, whose options are
fixed in every trial), seeds and trial budget, the sampler,
the training and held-out sets (scenarios and disjoint ranges of sample indices), the
cost weights, the search bounds and, for a multi-objective study of the fixed-weight
controllers, its two objectives. :func:`tuning_from_dict` checks every key and value
and names the one to fix.
"""

from dataclasses import dataclass, replace
import math
from pathlib import Path
import re

from lqrfl_ros.analysis.robustness.campaign import load_campaign
from lqrfl_ros.analysis.robustness.metrics import METRICS
from lqrfl_ros.core.config_paths import config_path, load_config
from lqrfl_ros.core.control.registry import get_controller
from lqrfl_ros.core.validation import as_count, as_positive_int
from lqrfl_ros.tuning.space import bound_groups, controller_of, family, tuned_options

DEFAULT_CONFIG = 'tuning/default.yaml'
SAMPLERS = ('cmaes', 'tpe', 'nsga2')
# The samplers that optimize several objectives at once (Optuna's CMA-ES takes one).
MULTI_OBJECTIVE_SAMPLERS = ('tpe', 'nsga2')
# Below 2 NSGA-II has no pair of parents to cross.
NSGA2_MIN_POPULATION = 2
# Below 4 CMA-ES keeps one parent and its covariance update divides by zero.
CMAES_MIN_POPULATION = 4
COST_METRICS = tuple(key for key, _, _ in METRICS)
_KEYS = {'description', 'campaign', 'controllers', 'seeds', 'trials', 'batch', 'sampler',
         'max_duration', 'training', 'held_out', 'cost', 'bounds', 'objectives'}
_OPTIONAL_KEYS = {'description', 'objectives'}
# The front is drawn, and its hypervolume computed, in a plane.
OBJECTIVE_COUNT = 2
# A label names a study and the directory of its best files.
LABEL = re.compile(r'[A-Za-z0-9_.+-]+')
_SET_KEYS = {'scenarios', 'first_sample', 'samples'}
_BOUND_GROUPS = bound_groups()


class TuningError(ValueError):
    """A tuning file, option or storage that cannot be used; the message says why."""


@dataclass(frozen=True)
class SampleSet:
    """Scenarios of a campaign and the arms ``first_sample .. first_sample + samples - 1``."""

    scenarios: tuple
    first_sample: int
    samples: int

    @property
    def indices(self):
        """Return the sample indices."""
        return tuple(range(self.first_sample, self.first_sample + self.samples))


@dataclass(frozen=True)
class Tuning:
    """A checked tuning setup."""

    campaign: object
    # ControllerSpec s (``analysis.experiment``), distinct labels
    controllers: tuple
    seeds: tuple
    trials: int
    batch: int
    sampler: str
    training: SampleSet
    held_out: SampleSet
    cost: dict
    bounds: dict
    description: str = ''
    source: str = None
    # The metrics a multi-objective study of each fixed-weight controller minimizes; None:
    # every study minimizes the cost.
    objectives: tuple = None

    def select(self, controllers=None, seeds=None, trials=None, scenarios=None, samples=None,
               batch=None, rules=False, objectives=None, sampler=None):
        """
        Return a copy with other controllers, seeds, budget, training scenarios or arms.

        ``controllers`` are labels of the file's controllers or registry names.
        ``rules`` says whether the rule bases are tuned; it decides the sampler whose
        population ``batch`` is checked against (:func:`sampler_name`). ``objectives``
        and ``sampler`` replace the file's.
        """
        tuning = self
        if sampler is not None:
            tuning = replace(tuning, sampler=_sampler(sampler))
        if objectives is not None:
            tuning = replace(tuning, objectives=_objectives(objectives))
        if controllers is not None:
            by_label = {spec.label: spec for spec in tuning.controllers}
            tuning = replace(tuning, controllers=_controllers(
                [by_label.get(name, name) for name in controllers]))
        if seeds is not None:
            tuning = replace(tuning, seeds=_seeds(seeds))
        if trials is not None:
            tuning = replace(tuning, trials=as_positive_int(trials, 'trials', TuningError))
        if batch is not None:
            tuning = replace(tuning, batch=as_positive_int(batch, 'batch', TuningError))
        if scenarios is not None or samples is not None:
            training = tuning.training
            tuning = replace(tuning, training=SampleSet(
                training.scenarios if scenarios is None else _scenarios(tuning.campaign,
                                                                        scenarios),
                training.first_sample,
                training.samples if samples is None else as_positive_int(
                    samples, 'samples', TuningError)))
        _check_disjoint(tuning.training, tuning.held_out)
        _check_batch(sampler_name(tuning, rules), tuning.batch)
        _check_objectives(tuning)
        return tuning

    def spec(self, label):
        """Return the tuned controller (ControllerSpec) labelled ``label``."""
        for spec in self.controllers:
            if spec.label == label:
                return spec
        raise TuningError(f'no tuned controller {label!r}; this tuning has '
                          f'{[spec.label for spec in self.controllers]}')


def sampler_name(tuning, rules):
    """Return the sampler used: TPE for the categorical rule consequents, else the file's."""
    return 'tpe' if rules else tuning.sampler


def _sampler(name):
    if name not in SAMPLERS:
        raise TuningError(f'sampler must be one of {list(SAMPLERS)}, got {name!r}')
    return name


def _objectives(names):
    if not isinstance(names, (list, tuple)):
        raise TuningError(f'objectives is a list of {OBJECTIVE_COUNT} metric names, got '
                          f'{names!r}')
    unknown = [name for name in names if name not in COST_METRICS]
    if unknown:
        raise TuningError(f'unknown objective {unknown[0]!r}: the objectives are metrics '
                          f'every rollout reports, {list(COST_METRICS)}')
    if len(set(names)) != len(names):
        raise TuningError(f'objectives must be distinct, got {list(names)}')
    if len(names) != OBJECTIVE_COUNT:
        raise TuningError(f'objectives: give {OBJECTIVE_COUNT} metrics (the front is a '
                          f'curve in their plane), got {len(names)}: {list(names)}; one '
                          'objective is a cost: set it with cost and leave objectives out')
    return tuple(names)


def fixed_weight(name):
    """Return whether registry controller ``name`` has fixed weights (no supervisor)."""
    return not get_controller(name).supervised


def _check_objectives(tuning):
    if tuning.objectives is None:
        return
    if not any(fixed_weight(spec.name) for spec in tuning.controllers):
        raise TuningError(f'objectives make the studies of the fixed-weight controllers '
                          f'multi-objective, and '
                          f'{", ".join(spec.label for spec in tuning.controllers)} have '
                          'none: add lqr_paper, lqr_exact, pd or computed_torque')
    if tuning.sampler not in MULTI_OBJECTIVE_SAMPLERS:
        raise TuningError(f'the {tuning.sampler} sampler optimizes one objective and '
                          f'objectives {list(tuning.objectives)} are two: choose sampler '
                          f'{" or ".join(MULTI_OBJECTIVE_SAMPLERS)}')


def _seeds(values):
    if not isinstance(values, (list, tuple)) or not values:
        raise TuningError(f'seeds must be a non-empty list of integers >= 0, got {values!r}')
    for seed in values:
        as_count(seed, 'a seed', TuningError)
    if len(set(values)) != len(values):
        raise TuningError(f'seeds must be distinct, got {list(values)}')
    return tuple(values)


def _spec(entry):
    try:
        return controller_of(entry)
    except ValueError as exc:
        raise TuningError(str(exc)) from exc


def _controllers(entries):
    """Return the ControllerSpec s of ``entries``; refuse options the tuning sets."""
    if not isinstance(entries, (list, tuple)) or not entries:
        raise TuningError(f'controllers must be a non-empty list of registry names or '
                          f'{{controller: NAME, label: L, option: value}} entries, got '
                          f'{entries!r}')
    specs = tuple(_spec(entry) for entry in entries)
    for spec in specs:
        entry = get_controller(spec.name)
        if entry.weights_of is not None:
            raise TuningError(f'{spec.name} has no weights of its own to tune (they are the '
                              f'average of those of {entry.weights_of}); tune '
                              f'lqr_{entry.model} instead')
        tuned = sorted(set(spec.options) & set(tuned_options(spec.name)))
        if tuned:
            raise TuningError(f'controller {spec.label}: {tuned} are what its tuning sets '
                              f'(the {family(spec.name)} search space), not fixed options: '
                              'leave them out of its entry')
        if not LABEL.fullmatch(spec.label):
            raise TuningError(f'controller label {spec.label!r} names a study and a '
                              'directory: use letters, digits and _ . + - only')
    labels = [spec.label for spec in specs]
    if len(set(labels)) != len(labels):
        raise TuningError(f'controllers must have distinct labels, got {labels}; give '
                          'repeated controllers a label')
    return specs


def _scenarios(campaign, names):
    try:
        return campaign.select(scenarios=list(names)).scenarios
    except (KeyError, ValueError) as exc:
        raise TuningError(str(exc)) from exc


def _sample_set(campaign, data, key):
    if not isinstance(data, dict) or set(data) != _SET_KEYS:
        raise TuningError(f'{key} is a mapping with keys {sorted(_SET_KEYS)}, got {data!r}')
    first = as_count(data['first_sample'], f'{key}.first_sample', TuningError)
    names = data['scenarios']
    if not isinstance(names, list) or not names:
        raise TuningError(f'{key}.scenarios must be a non-empty list, got {names!r}')
    return SampleSet(_scenarios(campaign, names), first,
                     as_positive_int(data['samples'], f'{key}.samples', TuningError))


def _check_disjoint(training, held_out):
    if set(training.indices) & set(held_out.indices):
        raise TuningError(f'the training arms {training.first_sample}..'
                          f'{training.indices[-1]} overlap the held-out arms '
                          f'{held_out.first_sample}..{held_out.indices[-1]}: choose '
                          'disjoint first_sample and samples')


def _check_batch(sampler, batch):
    if sampler == 'cmaes' and batch < CMAES_MIN_POPULATION:
        raise TuningError(f'the CMA-ES sampler needs a population of at least '
                          f'{CMAES_MIN_POPULATION}: batch {batch} is too small')
    if sampler == 'nsga2' and batch < NSGA2_MIN_POPULATION:
        raise TuningError(f'the NSGA-II sampler needs a population of at least '
                          f'{NSGA2_MIN_POPULATION}: batch {batch} is too small')


def _bound(value, key, positive):
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise TuningError(f'bounds.{key} is [low, high], got {value!r}') from exc
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise TuningError(f'bounds.{key} needs finite values, got [{lo:g}, {hi:g}]')
    if not lo < hi or (positive and not lo > 0.0):
        raise TuningError(f'bounds.{key} needs low < high{" and low > 0" if positive else ""},'
                          f' got [{lo:g}, {hi:g}]')
    return lo, hi


def _bounds(data):
    if not isinstance(data, dict) or set(data) != set(_BOUND_GROUPS):
        raise TuningError(f'bounds is a mapping with keys {sorted(_BOUND_GROUPS)}, got '
                          f'{sorted(data) if isinstance(data, dict) else data!r}')
    bounds = {}
    for group, names in _BOUND_GROUPS.items():
        if names is None:
            lo, hi = _bound(data[group], group, positive=True)
            if not lo > 1.0:
                raise TuningError(f'bounds.{group} is a ratio hi / lo > 1, got low {lo:g}')
            bounds[group] = (lo, hi)
            continue
        given = data[group]
        if not isinstance(given, dict) or set(given) != set(names):
            raise TuningError(f'bounds.{group} has keys {list(names)}, got {given!r}')
        bounds[group] = {name: _bound(given[name], f'{group}.{name}', group != 'inputs')
                         for name in names}
    inputs = bounds['inputs']
    for var in ('e', 'de'):
        if not inputs[f'{var}_lo'][1] < inputs[f'{var}_hi'][0]:
            raise TuningError(f'bounds.inputs: every {var}_lo must lie below every {var}_hi, '
                              f'got {inputs[f"{var}_lo"]} and {inputs[f"{var}_hi"]}')
    return bounds


def _cost(data):
    if not isinstance(data, dict) or not data:
        raise TuningError(f'cost is a non-empty mapping metric -> weight, got {data!r}')
    unknown = sorted(set(data) - set(COST_METRICS))
    if unknown:
        raise TuningError(f'cost: unknown metrics {unknown}; known: {list(COST_METRICS)}')
    cost = {}
    for key, weight in data.items():
        if (isinstance(weight, bool) or not isinstance(weight, (int, float))
                or not 0 <= weight < math.inf):
            raise TuningError(f'cost.{key} is a finite weight >= 0, got {weight!r}')
        cost[key] = float(weight)
    if not any(cost.values()):
        raise TuningError('cost: give at least one metric a positive weight')
    return cost


def _campaign_path(name, base_dir):
    for path in (Path(base_dir) / name, config_path(name)):
        if path.is_file():
            return path
    raise TuningError(f'campaign file {name!r} not found beside the tuning file or in '
                      f'{config_path("")}')


def tuning_from_dict(data, base_dir='.', source=None):
    """Return a :class:`Tuning` from a mapping such as a parsed tuning file."""
    if not isinstance(data, dict):
        raise TuningError(f'a tuning file is a mapping, got {type(data).__name__}')
    unknown, missing = sorted(set(data) - _KEYS), sorted(_KEYS - _OPTIONAL_KEYS - set(data))
    if unknown or missing:
        raise TuningError(f'unknown keys {unknown}, missing keys {missing}; the keys are '
                          f'{sorted(_KEYS)}')
    campaign = load_campaign(_campaign_path(data['campaign'], base_dir))
    limit = data['max_duration']
    if limit is not None:
        campaign = campaign.select(max_duration=limit)
    sampler = _sampler(data['sampler'])
    training = _sample_set(campaign, data['training'], 'training')
    held_out = _sample_set(campaign, data['held_out'], 'held_out')
    _check_disjoint(training, held_out)
    _check_batch(sampler, as_positive_int(data['batch'], 'batch', TuningError))
    objectives = data.get('objectives')
    tuning = Tuning(campaign=campaign, controllers=_controllers(data['controllers']),
                    seeds=_seeds(data['seeds']),
                    trials=as_positive_int(data['trials'], 'trials', TuningError),
                    batch=as_positive_int(data['batch'], 'batch', TuningError),
                    sampler=sampler, training=training, held_out=held_out,
                    cost=_cost(data['cost']), bounds=_bounds(data['bounds']),
                    description=str(data.get('description', '')), source=source,
                    objectives=None if objectives is None else _objectives(objectives))
    _check_objectives(tuning)
    return tuning


def load_tuning(path=None):
    """Return the :class:`Tuning` of a YAML file (default ``config/tuning/default.yaml``)."""
    return load_config(path if path is not None else config_path(DEFAULT_CONFIG),
                       tuning_from_dict, TuningError)
