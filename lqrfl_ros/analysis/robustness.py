"""
Monte Carlo robustness campaigns: every controller on N arms that differ from the model.

A campaign file (YAML, ``config/robustness/default.yaml``) names the scenarios and the
controllers (as an experiment file does), the uncertain parameters with their
distributions, and what counts as a success. The controllers are designed on the model
arm and the references planned on it; each sample is a real arm drawn around it, with
its own payload, measurement noise and torque pulse.

Sample ``i`` of seed ``s`` is drawn by generators seeded with ``(s, i, parameter)`` alone,
so it is the same arm whatever the number of samples, the chunking or the workers, and
every controller and scenario sees the same N arms (common random numbers). The samples
run in chunks of fixed size through the batched loop (``core/sim/batch.py``), on this
machine's cores or on a Dask cluster; a chunk's numbers depend only on its inputs, so the
campaign's numbers do not depend on where it ran. :func:`replay` runs one sample through
the scalar ``simulate`` beside the batched loop.
"""

from concurrent.futures import as_completed
from dataclasses import dataclass, field, replace
import functools
import math
from pathlib import Path
import re

from lqrfl_ros.analysis.experiment import controller_spec, ControllerSpec
from lqrfl_ros.analysis.workers import process_pool
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.config_paths import config_path, load_config
from lqrfl_ros.core.control.registry import (CONTROLLER_NAMES, make_batch_controller,
                                             make_controller)
from lqrfl_ros.core.reference.trajectories import JointStep
from lqrfl_ros.core.sim.batch import simulate_batch
from lqrfl_ros.core.sim.mean_weights import with_mean_weights
from lqrfl_ros.core.sim.metrics import step_metrics_per_joint, tracking_metrics
from lqrfl_ros.core.sim.scenarios import Disturbance, load_scenarios
from lqrfl_ros.core.sim.simulation import Rates, simulate
import numpy as np

DEFAULT_CONFIG = 'robustness/default.yaml'
ARM_FIELDS = tuple(ArmParams().as_dict())
NOISE_FIELDS = ('noise_q_deg', 'noise_dq_deg')
PULSE_FIELDS = ('disturbance_torque', 'disturbance_start', 'disturbance_duration')
#: Every parameter a campaign may make uncertain, in the order they are drawn.
PARAMETERS = ARM_FIELDS + ('payload',) + NOISE_FIELDS + PULSE_FIELDS
UNITS = {'m1': 'kg', 'm2': 'kg', 'l1': 'm', 'l2': 'm', 'r1': 'm', 'r2': 'm',
         'iz1': 'kg m^2', 'iz2': 'kg m^2', 'payload': 'kg at the tip of link 2',
         'noise_q_deg': 'deg, std of both angle measurements',
         'noise_dq_deg': 'deg/s, std of both rate measurements',
         'disturbance_torque': 'N m, on both joints', 'disturbance_start': 's',
         'disturbance_duration': 's'}
# The values a parameter may take: > 0 for the arm, >= 0 for the rest but the pulse torque.
_POSITIVE = set(ARM_FIELDS)
_SIGNED = {'disturbance_torque'}
# Normal draws are truncated at this many standard deviations.
TRUNCATE_STD = 5.0
_KEYS = {'description', 'samples', 'seed', 'chunk_size', 'scenarios', 'scenarios_file',
         'controllers', 'rates', 'tau_max', 'max_duration', 'arm', 'overlay_samples',
         'uncertain', 'success'}
_SUCCESS_KEYS = {'final_error_deg', 'max_saturation_pct', 'divergence_deg',
                 'min_success_pct'}
_PERCENT = re.compile(r'^\s*\+/-\s*([-+0-9.eE]+)\s*%\s*$')
# Overlay traces are kept at this rate (Hz).
TRACE_RATE = 100.0


class RobustnessError(ValueError):
    """A campaign file or selection that cannot be run; the message says what to fix."""


@dataclass(frozen=True)
class Distribution:
    """
    How one parameter is drawn around its nominal value.

    ``kind`` is ``percent`` (``values = (x,)``: uniform in nominal * (1 +- x / 100)),
    ``normal`` (``(mean, std)``, mean None for the nominal; truncated at
    :data:`TRUNCATE_STD`), ``uniform`` (``(lo, hi)``), ``choice`` (one of ``values``, each
    equally likely) or ``fixed`` (``(value,)``).
    """

    kind: str
    values: tuple

    def draw(self, rng, nominal):
        """Return one value drawn with ``rng`` around ``nominal``."""
        if self.kind == 'percent':
            return nominal * (1.0 + self.values[0] / 100.0 * rng.uniform(-1.0, 1.0))
        if self.kind == 'normal':
            mean, std = self.values
            z = min(max(rng.standard_normal(), -TRUNCATE_STD), TRUNCATE_STD)
            return (nominal if mean is None else mean) + std * z
        if self.kind == 'uniform':
            return rng.uniform(*self.values)
        if self.kind == 'choice':
            return self.values[int(rng.integers(len(self.values)))]
        return self.values[0]

    def bounds(self, nominal):
        """Return the smallest and largest values a draw can take."""
        if self.kind == 'percent':
            spread = abs(nominal) * self.values[0] / 100.0
            return nominal - spread, nominal + spread
        if self.kind == 'normal':
            mean, std = self.values
            centre = nominal if mean is None else mean
            return centre - TRUNCATE_STD * std, centre + TRUNCATE_STD * std
        return min(self.values), max(self.values)

    def describe(self):
        """Return the distribution as the report shows it."""
        if self.kind == 'percent':
            return f'+/- {self.values[0]:g} % (uniform)'
        if self.kind == 'normal':
            mean, std = self.values
            return f'normal, mean {"nominal" if mean is None else f"{mean:g}"}, std {std:g}'
        if self.kind == 'uniform':
            return f'uniform [{self.values[0]:g}, {self.values[1]:g}]'
        if self.kind == 'choice':
            return 'one of [' + ', '.join(f'{value:g}' for value in self.values) + ']'
        return f'fixed {self.values[0]:g}'


def _number(value, key):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        raise RobustnessError(f'{key}: must be a finite number, got {value!r}')
    return float(value)


def parse_distribution(spec, key):
    """
    Return the :class:`Distribution` of a campaign file entry.

    ``"+/- 10 %"``; ``{std: S}`` or ``{mean: M, std: S}`` (normal); ``{uniform: [lo, hi]}``;
    a list of values; or one number (fixed).
    """
    if isinstance(spec, str):
        match = _PERCENT.match(spec)
        if not match:
            raise RobustnessError(f'{key}: {spec!r} is not a distribution; write "+/- 10 %", '
                                  '{std: S}, {mean: M, std: S}, {uniform: [lo, hi]}, a list '
                                  'of values or a number')
        percent = _number(float(match.group(1)), key)
        if percent < 0.0:
            raise RobustnessError(f'{key}: +/- {percent:g} %: the spread must be >= 0')
        return Distribution('percent', (percent,))
    if isinstance(spec, list):
        if not spec:
            raise RobustnessError(f'{key}: a list of values needs at least one value')
        return Distribution('choice', tuple(_number(value, key) for value in spec))
    if isinstance(spec, dict):
        if set(spec) == {'uniform'}:
            bounds = spec['uniform']
            if not isinstance(bounds, list) or len(bounds) != 2:
                raise RobustnessError(f'{key}: uniform needs [lo, hi], got {bounds!r}')
            lo, hi = (_number(value, key) for value in bounds)
            if lo > hi:
                raise RobustnessError(f'{key}: uniform [{lo:g}, {hi:g}] needs lo <= hi')
            return Distribution('uniform', (lo, hi))
        if 'std' in spec and set(spec) <= {'mean', 'std'}:
            std = _number(spec['std'], f'{key}.std')
            if std < 0.0:
                raise RobustnessError(f'{key}: std must be >= 0, got {std:g}')
            mean = None if spec.get('mean') is None else _number(spec['mean'], f'{key}.mean')
            return Distribution('normal', (mean, std))
        raise RobustnessError(f'{key}: a mapping must be {{std: S}}, {{mean: M, std: S}} or '
                              f'{{uniform: [lo, hi]}}, got keys {sorted(spec)}')
    return Distribution('fixed', (_number(spec, key),))


def check_distribution(name, distribution, nominal, where='uncertain'):
    """Raise RobustnessError if ``distribution`` can give ``name`` a value it cannot take."""
    lo, _ = distribution.bounds(nominal)
    if name in _POSITIVE and lo <= 0.0:
        how = ('the spread reaches' if distribution.kind in ('percent', 'normal')
               else 'the values reach')
        raise RobustnessError(f'{where}.{name}: {distribution.describe()} makes {name} '
                              f'non-positive ({how} {lo:g} from the nominal {nominal:g}); '
                              f'{name} must stay > 0')
    if name not in _POSITIVE and name not in _SIGNED and lo < 0.0:
        raise RobustnessError(f'{where}.{name}: {distribution.describe()} makes {name} '
                              f'negative (down to {lo:g}); it must stay >= 0')


@dataclass(frozen=True)
class Success:
    """What a sample needs to count as a success, and the campaign to pass."""

    final_error_deg: float = 1.0
    max_saturation_pct: float = 10.0
    divergence_deg: float = 180.0
    min_success_pct: float = 95.0

    def describe(self):
        """Return the criteria as a sentence."""
        return (f'a sample succeeds if its final tracking error is within '
                f'{self.final_error_deg:g} deg on both joints, its torque is at the limit '
                f'at most {self.max_saturation_pct:g} % of the time and it is stable; it is '
                f'unstable if its state becomes non-finite, a gain redesign is refused, or '
                f'its tracking error ever exceeds {self.divergence_deg:g} deg. A controller '
                f'passes a scenario with no unstable sample and at least '
                f'{self.min_success_pct:g} % successes.')


@dataclass(frozen=True)
class Campaign:
    """A validated campaign: what to sample, what to run, what counts."""

    scenarios: tuple
    controllers: tuple
    uncertain: tuple
    success: Success = Success()
    samples: int = 500
    seed: int = 0
    chunk_size: int = 500
    rates: Rates = Rates()
    tau_max: float = 10.0
    model_params: ArmParams = ArmParams()
    overlay_samples: int = 40
    max_duration: float = None
    description: str = ''
    source: str = None
    all_scenarios: dict = field(default=None, compare=False, repr=False)

    def select(self, scenarios=None, controllers=None, samples=None, seed=None,
               max_duration=None):
        """
        Return a copy with other scenarios, controllers, sample count, seed or duration cap.

        The duration cap, once set, applies to every scenario selected later too.
        """
        campaign = self
        if max_duration is not None:
            limit = float(max_duration)
            if not limit > 0.0:
                raise RobustnessError(f'max_duration must be > 0 s, got {limit:g}')
            campaign = replace(campaign, max_duration=limit)
        names = [s.name for s in campaign.scenarios] if scenarios is None else scenarios
        campaign = replace(campaign, scenarios=tuple(
            _capped(_scenario(campaign.all_scenarios, name), campaign.max_duration)
            for name in names))
        if controllers is not None:
            campaign = replace(campaign, controllers=tuple(
                _controller(campaign.controllers, name) for name in controllers))
        if samples is not None:
            campaign = replace(campaign, samples=_positive_int(samples, 'samples'))
        if seed is not None:
            campaign = replace(campaign, seed=_seed(seed))
        campaign.check_scenarios()
        return campaign

    def check_scenarios(self):
        """Check every distribution against each scenario's nominal values."""
        for scenario in self.scenarios:
            nominal = nominal_values(self, scenario)
            for name, distribution in self.uncertain:
                # Only the noise and the pulse have nominal values of the scenario's own.
                own = name in NOISE_FIELDS or name in PULSE_FIELDS
                check_distribution(name, distribution, nominal[name], where=(
                    f'uncertain (scenario {scenario.name})' if own else 'uncertain'))

    @property
    def uncertain_names(self):
        """Return the names of the uncertain parameters."""
        return tuple(name for name, _ in self.uncertain)


def _capped(scenario, limit):
    """Return ``scenario`` shortened to ``limit`` seconds if it is longer (None: as it is)."""
    if limit is None:
        return scenario
    return replace(scenario, duration=min(scenario.duration, limit))


def _scenario(available, name):
    if name not in available:
        raise RobustnessError(f'unknown scenario {name!r}; known: {sorted(available)}')
    return available[name]


def _controller(specs, name):
    """Return the campaign's controller labelled ``name``, or the registry's of that name."""
    for spec in specs:
        if spec.label == name:
            return spec
    if name in CONTROLLER_NAMES:
        return ControllerSpec(name, name)
    raise RobustnessError(f'unknown controller {name!r}; this campaign has '
                          f'{[spec.label for spec in specs]}, the registry '
                          f'{list(CONTROLLER_NAMES)}')


def _positive_int(value, key):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise RobustnessError(f'{key} must be a positive integer, got {value!r}')
    return value


def _count(value, key):
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise RobustnessError(f'{key} must be a non-negative integer, got {value!r}')
    return value


def _seed(value):
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise RobustnessError(f'seed must be a non-negative integer, got {value!r}')
    return value


def campaign_from_dict(data, base_dir='.', source=None):
    """Return a :class:`Campaign` from a mapping such as a parsed campaign file."""
    if not isinstance(data, dict):
        raise RobustnessError(f'a campaign must be a mapping, got {type(data).__name__}')
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise RobustnessError(f'unknown campaign keys {unknown}; allowed {sorted(_KEYS)}')
    scenarios_file = data.get('scenarios_file')
    available = _scenarios(None if scenarios_file is None else Path(base_dir) / scenarios_file)
    names = data.get('scenarios', list(available))
    if not isinstance(names, list) or not names:
        raise RobustnessError(f'scenarios must be a non-empty list, got {names!r}')
    controllers = data.get('controllers')
    if not isinstance(controllers, list) or not controllers:
        raise RobustnessError(f'controllers must be a non-empty list, got {controllers!r}')
    specs = tuple(controller_spec(entry) for entry in controllers)
    labels = [spec.label for spec in specs]
    if len(set(labels)) != len(labels):
        raise RobustnessError(f'controller labels must be distinct, got {labels}')
    model = ArmParams.from_dict(data.get('arm') or {})
    uncertain = data.get('uncertain') or {}
    if not isinstance(uncertain, dict):
        raise RobustnessError(f'uncertain must be a mapping of parameter names, got '
                              f'{type(uncertain).__name__}')
    unknown = sorted(set(uncertain) - set(PARAMETERS))
    if unknown:
        raise RobustnessError(f'unknown uncertain parameter(s) {unknown}; known: '
                              f'{list(PARAMETERS)}')
    distributions = tuple((name, parse_distribution(uncertain[name], f'uncertain.{name}'))
                          for name in PARAMETERS if name in uncertain)
    success = data.get('success') or {}
    if not isinstance(success, dict) or set(success) - _SUCCESS_KEYS:
        raise RobustnessError(f'success must be a mapping with some of '
                              f'{sorted(_SUCCESS_KEYS)}, got {success!r}')
    criteria = Success(**{key: _number(value, f'success.{key}')
                          for key, value in success.items()})
    tau_max = data.get('tau_max', Campaign.tau_max)
    if tau_max is not None and not _number(tau_max, 'tau_max') > 0.0:
        raise RobustnessError(f'tau_max must be > 0 N m or null, got {tau_max}')
    campaign = Campaign(
        scenarios=tuple(_scenario(available, name) for name in names), controllers=specs,
        uncertain=distributions, success=criteria,
        samples=_positive_int(data.get('samples', Campaign.samples), 'samples'),
        seed=_seed(data.get('seed', 0)),
        chunk_size=_positive_int(data.get('chunk_size', Campaign.chunk_size), 'chunk_size'),
        rates=Rates(**(data.get('rates') or {})),
        tau_max=None if tau_max is None else float(tau_max), model_params=model,
        overlay_samples=_count(data.get('overlay_samples', Campaign.overlay_samples),
                               'overlay_samples'),
        description=str(data.get('description', '')), source=source,
        all_scenarios=available)
    return campaign.select(max_duration=data.get('max_duration'))


def _scenarios(path):
    """Return the scenarios of ``path`` (default: the package's), read once per file version."""
    path = Path(path) if path is not None else config_path('scenarios.yaml')
    return _read_scenarios(str(path), path.stat().st_mtime_ns if path.exists() else None)


@functools.lru_cache(maxsize=8)
def _read_scenarios(path, version):
    # Checking the Cartesian references takes most of the time: cached per file version.
    return load_scenarios(path)


def load_campaign(path=None):
    """Return the :class:`Campaign` of a YAML file (default ``config/robustness/default``)."""
    return load_config(path if path is not None else config_path(DEFAULT_CONFIG),
                       campaign_from_dict, RobustnessError)


def nominal_values(campaign, scenario):
    """Return every parameter's nominal value: the model arm's, the scenario's."""
    values = dict(campaign.model_params.as_dict(), payload=0.0)
    values['noise_q_deg'] = math.degrees(scenario.noise_std[0])
    values['noise_dq_deg'] = math.degrees(scenario.noise_std[2])
    pulse = scenario.disturbance or Disturbance()
    values.update(disturbance_torque=float(pulse.torque[0]), disturbance_start=pulse.start,
                  disturbance_duration=pulse.duration)
    return values


@dataclass(frozen=True)
class SampleInputs:
    """What one sample changes in a run: the arm, the noise, the pulse, the noise seed."""

    index: int
    values: dict
    plant: ArmParams
    noise_std: tuple
    disturbance: Disturbance
    seed: int


def noise_seed(seed, index):
    """Return the measurement-noise seed of sample ``index`` (-1: the nominal run)."""
    if index < 0:
        return seed
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def sample_inputs(campaign, scenario, index):
    """
    Return the :class:`SampleInputs` of sample ``index`` of ``scenario`` (-1: nominal).

    Each uncertain parameter is drawn by its own generator, seeded ``(seed, index,
    position in PARAMETERS)``. The scenario's payload factor applies to the drawn arm,
    then the payload mass; drawn noise levels and pulses replace the scenario's.
    """
    values = nominal_values(campaign, scenario)
    if index >= 0:
        for name, distribution in campaign.uncertain:
            rng = np.random.default_rng([campaign.seed, index, PARAMETERS.index(name)])
            values[name] = float(distribution.draw(rng, values[name]))
    plant = scenario.plant_params(ArmParams(**{key: values[key] for key in ARM_FIELDS}))
    if values['payload'] > 0.0:
        plant = plant.with_tip_mass(values['payload'])
    names = set(campaign.uncertain_names) if index >= 0 else set()
    noise = scenario.noise_std
    if names & set(NOISE_FIELDS):
        q_std, dq_std = math.radians(values['noise_q_deg']), math.radians(values['noise_dq_deg'])
        noise = (q_std, q_std, dq_std, dq_std)
    pulse = scenario.disturbance
    if names & set(PULSE_FIELDS):
        torque = values['disturbance_torque']
        pulse = Disturbance((torque, torque), values['disturbance_start'],
                            values['disturbance_duration'])
    return SampleInputs(index, values, plant, tuple(noise), pulse,
                        noise_seed(campaign.seed, index))


# The per-sample metrics of a campaign: column name, report header, value from the metrics
# that OnlineMetrics.result gives (one run: scalars and rows of 2 joints).
def _slower(metrics, key):
    """Return the larger joint's value (NaN, unsettled, if either joint's is NaN)."""
    return np.maximum(metrics['step']['joint1'][key], metrics['step']['joint2'][key])


METRICS = (
    ('itae', 'ITAE (rad s^2)', lambda m: np.sum(m['itae'], axis=-1)),
    ('rms_error_deg', 'RMS e (deg)', lambda m: m['rms_error_deg_overall']),
    ('max_error_deg', 'max e (deg)', lambda m: m['max_error_deg_overall']),
    ('final_error_deg', 'final e (deg)', lambda m: m['final_error_deg']),
    ('iae', 'IAE (rad s)', lambda m: np.sum(m['iae'], axis=-1)),
    ('control_energy', 'energy (N^2 m^2 s)', lambda m: m['control_energy']),
    ('peak_torque', 'peak tau (N m)', lambda m: np.max(m['peak_torque'], axis=-1)),
    ('saturation_pct', 'sat. (%)', lambda m: m['saturation_pct']),
)
STEP_METRICS = (
    ('ts_s', 'ts (s)', lambda m: _slower(m, 'ts')),
    ('overshoot_pct', 'OS (%)', lambda m: _slower(m, 'overshoot_pct')),
)


def metric_columns(metrics, step):
    """Return ``{column: values}`` of the campaign metrics from OnlineMetrics-style ones."""
    return {key: np.asarray(value(metrics), dtype=float)
            for key, _, value in METRICS + (STEP_METRICS if step else ())}


def offline_metrics(result, reference, tau_max):
    """Return the metrics of one scalar ``simulate`` run in the layout of OnlineMetrics."""
    metrics = tracking_metrics(result.t, result.q, result.q_ref, result.tau)
    limit = np.inf if tau_max is None else tau_max
    at_limit = np.any(np.abs(result.tau) >= limit * (1.0 - 1e-12), axis=1)
    metrics['saturation_pct'] = 100.0 * float(np.mean(at_limit))
    metrics['final_error_deg'] = math.degrees(float(np.max(np.abs(result.q_ref[-1]
                                                                  - result.q[-1]))))
    if isinstance(reference, JointStep):
        after = result.t >= reference.t_step
        metrics['step'] = step_metrics_per_joint(result.t[after], result.q[after],
                                                 result.q[after][0], reference.q_target)
    return metrics


@dataclass(frozen=True)
class Chunk:
    """One batch of a campaign: samples ``start`` to ``stop`` of one scenario and controller."""

    scenario: int
    controller: int
    start: int
    stop: int
    nominal: bool
    traced: tuple

    @property
    def key(self):
        """Return ``(scenario index, controller index)``."""
        return self.scenario, self.controller


@dataclass
class ChunkResult:
    """A chunk's per-sample metric columns, errors and overlay traces (index -1: nominal)."""

    chunk: Chunk
    columns: dict
    errors: list
    traces: dict
    nominal: dict = None


def plan(campaign):
    """Return the campaign's chunks, the longest runs first (they finish last otherwise)."""
    chunks = []
    for i, scenario in enumerate(campaign.scenarios):
        for j, _ in enumerate(campaign.controllers):
            for start in range(0, campaign.samples, campaign.chunk_size):
                stop = min(start + campaign.chunk_size, campaign.samples)
                traced = tuple(range(start, min(stop, campaign.overlay_samples)))
                chunks.append(Chunk(i, j, start, stop, start == 0, traced))
    cost = {True: 2.0, False: 1.0}
    return sorted(chunks, key=lambda c: -(c.stop - c.start) * campaign.scenarios[
        c.scenario].duration * cost[campaign.controllers[c.controller].name.endswith('exact')])


def run_options(campaign, scenario, spec):
    """Return the options of ``spec`` in ``scenario``: mean weights from the nominal run."""
    return with_mean_weights(spec.name, spec.options, scenario,
                             model_params=campaign.model_params, rates=campaign.rates,
                             tau_max=campaign.tau_max, seed=noise_seed(campaign.seed, -1))


def run_chunk(campaign, chunk):
    """Run one chunk through the batched loop; return its :class:`ChunkResult`."""
    scenario = campaign.scenarios[chunk.scenario]
    spec = campaign.controllers[chunk.controller]
    indices = list(range(chunk.start, chunk.stop)) + ([-1] if chunk.nominal else [])
    inputs = [sample_inputs(campaign, scenario, index) for index in indices]
    model = campaign.model_params
    reference = scenario.reference(model)
    controller, tuner = make_batch_controller(spec.name, [model] * len(inputs),
                                              run_options(campaign, scenario, spec))
    position = {index: k for k, index in enumerate(indices)}
    traced = [position[index] for index in chunk.traced] + (
        [len(indices) - 1] if chunk.nominal else [])
    every = max(1, int(round(campaign.rates.control / TRACE_RATE)))
    result = simulate_batch(
        [sample.plant for sample in inputs], reference, controller, scenario.duration,
        rates=campaign.rates, tuner=tuner, x0=scenario.initial_state_for(reference),
        tau_max=campaign.tau_max, disturbance=[sample.disturbance for sample in inputs],
        noise_std=np.array([sample.noise_std for sample in inputs]),
        seeds=[sample.seed for sample in inputs], trace=traced, trace_every=every)
    columns = metric_columns(result.metrics, isinstance(reference, JointStep))
    traces = {indices[k]: (trace.t, trace.q, trace.q_ref) for k, trace in
              result.traces.items()}
    count = chunk.stop - chunk.start
    nominal = None
    if chunk.nominal:
        nominal = {key: float(value[-1]) for key, value in columns.items()}
        nominal['error'] = result.errors[-1]
    return ChunkResult(chunk, {key: value[:count] for key, value in columns.items()},
                       result.errors[:count], traces, nominal)


@dataclass
class PairResult:
    """Every sample of one controller on one scenario, and the nominal run."""

    scenario: object
    spec: ControllerSpec
    columns: dict
    errors: list
    traces: dict
    nominal: dict


def _assemble(campaign, results):
    """Return ``{(scenario, controller): PairResult}`` from chunk results (any order)."""
    grouped = {}
    for result in results:
        grouped.setdefault(result.chunk.key, []).append(result)
    pairs = {}
    for (i, j), parts in sorted(grouped.items()):
        parts.sort(key=lambda part: part.chunk.start)
        columns = {key: np.concatenate([part.columns[key] for part in parts])
                   for key in parts[0].columns}
        traces = {}
        for part in parts:
            traces.update(part.traces)
        nominal = next(part.nominal for part in parts if part.nominal is not None)
        pairs[(i, j)] = PairResult(campaign.scenarios[i], campaign.controllers[j], columns,
                                   [error for part in parts for error in part.errors],
                                   traces, nominal)
    return pairs


def run_campaign(campaign, workers=1, scheduler=None, progress=None):
    """
    Run every chunk and return ``{(scenario index, controller index): PairResult}``.

    :param workers: processes on this machine (1: in this process).
    :param scheduler: the address of a Dask distributed scheduler to run the chunks on
        instead (``tcp://host:8786``), or a ``distributed.Client``.
    :param progress: a callable given each chunk's number of samples as it finishes.
    """
    chunks = plan(campaign)
    done = progress or (lambda count: None)
    results = []
    if scheduler is not None:
        results = _run_on_dask(campaign, chunks, scheduler, done)
    elif workers == 1:
        for chunk in chunks:
            results.append(run_chunk(campaign, chunk))
            done(chunk.stop - chunk.start)
    else:
        with process_pool(workers) as pool:
            futures = {pool.submit(run_chunk, campaign, chunk): chunk for chunk in chunks}
            for future in as_completed(futures):
                results.append(future.result())
                done(futures[future].stop - futures[future].start)
    return _assemble(campaign, results)


def _run_on_dask(campaign, chunks, scheduler, done):
    """Run ``chunks`` on a Dask cluster; return their results."""
    # Imported here: only campaigns sent to a cluster need distributed.
    from distributed import as_completed as dask_completed, Client
    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        shared = client.scatter(campaign, broadcast=True)
        futures = {client.submit(run_chunk, shared, chunk, pure=False): chunk
                   for chunk in chunks}
        results = []
        for future in dask_completed(list(futures)):
            results.append(future.result())
            done(futures[future].stop - futures[future].start)
        return results
    finally:
        if client is not scheduler:
            client.close()


def is_step(scenario):
    """Return whether ``scenario`` is a step (it then has settling and overshoot metrics)."""
    return scenario.trajectory.get('type') == 'step'


def verdicts(campaign, pair):
    """Return per sample ``(unstable, success)`` boolean arrays."""
    criteria, columns = campaign.success, pair.columns
    failed = np.array([error is not None for error in pair.errors], dtype=bool)
    with np.errstate(invalid='ignore'):
        unstable = failed | ~np.isfinite(columns['final_error_deg']) | (
            columns['max_error_deg'] > criteria.divergence_deg)
        success = ~unstable & (columns['final_error_deg'] <= criteria.final_error_deg) & (
            columns['saturation_pct'] <= criteria.max_saturation_pct)
    return unstable, success


def cvar(values, level=0.95):
    """Return the mean of the worst ``1 - level`` share of ``values`` (at least one value)."""
    ordered = np.sort(values)
    tail = max(1, int(math.ceil((1.0 - level) * len(ordered))))
    return float(np.mean(ordered[-tail:]))


def order_statistic(values, share):
    """
    Return the smallest value with at least ``share`` of ``values`` at or below it.

    The nearest-rank percentile: always one of the values, so a sample that failed
    (inf) is counted, never interpolated with a finite one.
    """
    ordered = np.sort(values)
    return float(ordered[max(0, int(math.ceil(share * len(ordered))) - 1)])


def pair_summary(campaign, pair):
    """
    Return the statistics of one controller on one scenario.

    A failed sample, and a metric a sample never reached (a settling time of a response
    that never settled), count as inf. ``median`` and ``p95`` are nearest-rank
    percentiles (:func:`order_statistic`).
    """
    unstable, success = verdicts(campaign, pair)
    failed = np.array([error is not None for error in pair.errors], dtype=bool)
    stats = {}
    for key, values in pair.columns.items():
        values = np.where(failed | np.isnan(values), np.inf, values)
        stats[key] = {'median': order_statistic(values, 0.5),
                      'p95': order_statistic(values, 0.95),
                      'worst': float(np.max(values)), 'nominal': pair.nominal.get(key)}
    itae = np.where(failed | np.isnan(pair.columns['itae']), np.inf, pair.columns['itae'])
    worst = int(np.argmax(itae))
    success_pct = 100.0 * float(np.mean(success))
    return {'controller': pair.spec.label, 'scenario': pair.scenario.name,
            'samples': len(pair.errors), 'success_pct': success_pct,
            'unstable': int(np.sum(unstable)), 'failed': int(np.sum(failed)),
            'passes': bool(not unstable.any()
                           and success_pct >= campaign.success.min_success_pct),
            'cvar95_itae': cvar(itae), 'metrics': stats,
            'worst_sample': {'index': worst, 'seed': campaign.seed,
                             'itae': float(itae[worst]), 'error': pair.errors[worst]},
            'nominal_error': pair.nominal.get('error')}


def replay(campaign, index, write=print, rtol=1e-9, atol=1e-12):
    """
    Run one sample through the scalar ``simulate`` and the batched loop; compare.

    Sample ``index`` of every selected scenario and controller: both metric sets are
    written, and the result says whether they agree (within ``rtol``, ``atol``; NaN
    equals NaN; both failing agrees).
    """
    agree = True
    model = campaign.model_params
    for i, scenario in enumerate(campaign.scenarios):
        sample = sample_inputs(campaign, scenario, index)
        write(f'sample {index} of seed {campaign.seed} on {scenario.name}: ' + ', '.join(
            f'{name} {sample.values[name]:.6g}' for name in PARAMETERS))
        for j, spec in enumerate(campaign.controllers):
            reference = scenario.reference(model)
            scalar_error = None
            try:
                controller, tuner = make_controller(spec.name, model,
                                                    **run_options(campaign, scenario, spec))
                run = simulate(sample.plant, reference, controller, scenario.duration,
                               rates=campaign.rates, tuner=tuner,
                               x0=scenario.initial_state_for(reference),
                               tau_max=campaign.tau_max, disturbance=sample.disturbance,
                               noise_std=np.array(sample.noise_std), seed=sample.seed)
                scalar = metric_columns(offline_metrics(run, reference, campaign.tau_max),
                                        isinstance(reference, JointStep))
            except ValueError as exc:
                scalar, scalar_error = None, f'{type(exc).__name__}: {exc}'
            batch = run_chunk(campaign, Chunk(i, j, index, index + 1, False, ()))
            write(f'  {spec.label}:')
            if scalar is None or batch.errors[0] is not None:
                same = (scalar is None) == (batch.errors[0] is not None)
                write(f'    scalar: {scalar_error or "ran"}; batched: '
                      f'{batch.errors[0] or "ran"} -> {"agree" if same else "DIFFER"}')
                agree &= same
                continue
            for key, header, _ in METRICS + STEP_METRICS:
                if key not in scalar:
                    continue
                a, b = float(scalar[key]), float(batch.columns[key][0])
                same = (math.isnan(a) and math.isnan(b)) or abs(a - b) <= atol + rtol * abs(a)
                agree &= same
                write(f'    {header:20s} scalar {a:.12g}  batched {b:.12g}'
                      + ('' if same else '  DIFFER'))
    return agree
