"""
Campaign files: the scenarios, the controllers, the uncertain parameters, what counts.

A campaign file (YAML, ``config/robustness/default.yaml``) names the scenarios and the
controllers (as an experiment file does), the uncertain parameters with their
distributions, and what counts as a success. :func:`load_campaign` reads and validates
one into a :class:`Campaign`.
"""

from dataclasses import dataclass, field, replace
import functools
from pathlib import Path

from lqrfl_ros.analysis.experiment import controller_spec, ControllerSpec
from lqrfl_ros.analysis.robustness.conditions import (check_comparison, Comparison,
                                                      comparison_from_dict)
from lqrfl_ros.analysis.robustness.distributions import (check_distribution, number,
                                                         parse_distribution)
from lqrfl_ros.analysis.robustness.errors import RobustnessError
from lqrfl_ros.analysis.robustness.parameters import NOISE_FIELDS, PARAMETERS, PULSE_FIELDS
from lqrfl_ros.analysis.robustness.sampling import nominal_values
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.engines import ENGINES
from lqrfl_ros.core.config_paths import config_path, load_config
from lqrfl_ros.core.control.registry import CONTROLLER_NAMES
from lqrfl_ros.core.sim.scenarios import load_scenarios
from lqrfl_ros.core.sim.simulation import Rates
from lqrfl_ros.core.validation import as_count, as_positive_int

DEFAULT_CONFIG = 'robustness/default.yaml'
_KEYS = {'description', 'samples', 'seed', 'chunk_size', 'scenarios', 'scenarios_file',
         'controllers', 'rates', 'tau_max', 'max_duration', 'arm', 'overlay_samples',
         'uncertain', 'success', 'compare', 'engine'}
_SUCCESS_KEYS = {'final_error_deg', 'max_saturation_pct', 'divergence_deg',
                 'min_success_pct'}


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
    compare: Comparison = Comparison()
    engine: str = 'builtin'
    all_scenarios: dict = field(default=None, compare=False, repr=False)

    def select(self, scenarios=None, controllers=None, samples=None, seed=None,
               max_duration=None):
        """
        Return a copy with other scenarios, controllers, sample count, seed or duration cap.

        The duration cap, once set, applies to every scenario selected later too. Of the
        file's ``compare`` pairs, those of controllers no longer selected are dropped.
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
            specs = tuple(_controller(campaign.controllers, name) for name in controllers)
            campaign = replace(campaign, controllers=specs, compare=campaign.compare.among(
                [spec.label for spec in specs]))
        if samples is not None:
            campaign = replace(campaign, samples=as_positive_int(samples, 'samples',
                                                                 RobustnessError))
        if seed is not None:
            campaign = replace(campaign, seed=as_count(seed, 'seed', RobustnessError))
        campaign.check_scenarios()
        return campaign

    def compared(self, by=None, bins=None, pairs=None):
        """
        Return a copy whose ``compare`` has the given fields (None keeps the file's).

        :raises RobustnessError: naming the option (``--by``, ``--bins``, ``--pair``) if the
            campaign cannot make the comparison (:func:`check_comparison`).
        """
        return replace(self, compare=check_comparison(
            self, self.compare.override(by, bins, pairs), where='--'))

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
    criteria = Success(**{key: number(value, f'success.{key}')
                          for key, value in success.items()})
    tau_max = data.get('tau_max', Campaign.tau_max)
    if tau_max is not None and not number(tau_max, 'tau_max') > 0.0:
        raise RobustnessError(f'tau_max must be > 0 N m or null, got {tau_max}')
    campaign = Campaign(
        scenarios=tuple(_scenario(available, name) for name in names), controllers=specs,
        uncertain=distributions, success=criteria,
        samples=as_positive_int(data.get('samples', Campaign.samples), 'samples',
                                RobustnessError),
        seed=as_count(data.get('seed', 0), 'seed', RobustnessError),
        chunk_size=as_positive_int(data.get('chunk_size', Campaign.chunk_size), 'chunk_size',
                                   RobustnessError),
        rates=Rates(**(data.get('rates') or {})),
        tau_max=None if tau_max is None else float(tau_max), model_params=model,
        overlay_samples=as_count(data.get('overlay_samples', Campaign.overlay_samples),
                                 'overlay_samples', RobustnessError),
        description=str(data.get('description', '')), source=source,
        engine=_engine(data.get('engine', Campaign.engine)), all_scenarios=available)
    campaign = replace(campaign, compare=check_comparison(
        campaign, comparison_from_dict(data.get('compare'))))
    return campaign.select(max_duration=data.get('max_duration'))


def _engine(name):
    """Return the physics engine ``name`` of :data:`ENGINES`, checked to be usable."""
    if not isinstance(name, str) or name not in ENGINES:
        raise RobustnessError(f'engine must be one of {list(ENGINES)}, got {name!r}')
    if name == 'mujoco':
        try:
            import mujoco  # noqa: F401
        except ImportError:
            raise RobustnessError('engine mujoco needs the mujoco package (requirements.txt)'
                                  ) from None
    return name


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
