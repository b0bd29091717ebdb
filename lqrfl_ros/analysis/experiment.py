"""
Offline batch experiments: every listed scenario with every listed controller.

An experiment file (YAML, ``config/experiments/default.yaml``) names the scenarios of
``config/scenarios.yaml`` and the controllers of :mod:`lqrfl_ros.core.control.registry` to
run, the loop rates, the torque limit and the noise seed. Runs are independent and go to
a process pool; each run's numbers depend only on its inputs and the seed, so a rerun
gives the same numbers whatever the number of workers.
:mod:`lqrfl_ros.analysis.experiment_report` writes the results up.
"""

from concurrent.futures import as_completed
from dataclasses import dataclass, field, replace
import math
from pathlib import Path
import sys
import time

from lqrfl_ros.analysis.workers import process_pool
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.linear_models import exact_model
from lqrfl_ros.core.config_paths import config_path, load_config
from lqrfl_ros.core.control.baselines import ComputedTorque
from lqrfl_ros.core.control.registry import controller_options, make_controller
from lqrfl_ros.core.control.stability import updates_stability
from lqrfl_ros.core.sim.mean_weights import with_mean_weights
from lqrfl_ros.core.sim.metrics import step_metrics_per_joint, tracking_metrics
from lqrfl_ros.core.sim.scenarios import load_scenarios
from lqrfl_ros.core.sim.simulation import Rates, SimResult, simulate_scenario
import numpy as np

DEFAULT_CONFIG = 'experiments/default.yaml'
_KEYS = {'description', 'scenarios', 'controllers', 'rates', 'tau_max', 'seed',
         'max_duration', 'scenarios_file', 'arm'}
# A disturbed run has recovered once it stays this close to its undisturbed twin.
RECOVERY_BAND_DEG = 0.1
# Traces sent back for plotting are thinned to at most this many samples.
PLOT_SAMPLES = 2000


class ExperimentError(ValueError):
    """An experiment file or selection that cannot be run; the message says why."""


@dataclass(frozen=True)
class ControllerSpec:
    """A controller of the experiment: its report ``label``, registry ``name``, options."""

    label: str
    name: str
    options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Experiment:
    """A validated experiment: what to run and how."""

    scenarios: tuple
    controllers: tuple
    rates: Rates = Rates()
    tau_max: float = 10.0
    seed: int = 0
    model_params: ArmParams = ArmParams()
    description: str = ''
    source: str = None

    def select(self, scenarios=None, controllers=None):
        """Return a copy restricted to the named scenarios and controller labels."""
        return replace(self, scenarios=_pick(self.scenarios, scenarios, 'scenario'),
                       controllers=_pick(self.controllers, controllers, 'controller'))


@dataclass
class RunResult:
    """One run: its metrics, a thinned trace for plots, its wall time, or its error."""

    scenario: str
    controller: str
    metrics: dict
    trace: SimResult = None
    wall_time: float = 0.0
    error: str = None


def _pick(items, names, kind):
    """Return the ``items`` (having ``.name`` or ``.label``) named in ``names``, in order."""
    if names is None:
        return items
    key = {item.label if kind == 'controller' else item.name: item for item in items}
    unknown = [name for name in names if name not in key]
    if unknown:
        raise ExperimentError(f'unknown {kind}(s) {unknown}; this experiment has '
                              f'{list(key)}')
    return tuple(key[name] for name in names)


def controller_spec(entry):
    """Return a :class:`ControllerSpec` from a name or ``{controller: name, ...}``."""
    if isinstance(entry, str):
        entry = {'controller': entry}
    if not isinstance(entry, dict) or 'controller' not in entry:
        raise ExperimentError(f'a controller entry is a name or a mapping with a controller '
                              f'key, got {entry!r}')
    options = {key: value for key, value in entry.items() if key not in ('controller', 'label')}
    name = entry['controller']
    unknown = sorted(set(options) - set(controller_options(name)))
    if unknown:
        raise ExperimentError(f'controller {name!r} does not take {unknown}; it takes '
                              f'{list(controller_options(name))}')
    default_label = name + ('_ff' if options.get('feedforward') else '')
    return ControllerSpec(str(entry.get('label', default_label)), name, options)


def _as_list(value, key):
    if not isinstance(value, list) or not value:
        raise ExperimentError(f'{key} must be a non-empty list, got {value!r}')
    return value


def experiment_from_dict(data, base_dir='.', source=None):
    """
    Return an :class:`Experiment` from a mapping such as a parsed experiment file.

    Relative ``scenarios_file`` paths are taken from ``base_dir``. ``max_duration``
    shortens every longer scenario to that many seconds.
    """
    if not isinstance(data, dict):
        raise ExperimentError(f'an experiment must be a mapping, got {type(data).__name__}')
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ExperimentError(f'unknown experiment keys {unknown}; allowed {sorted(_KEYS)}')
    scenarios_file = data.get('scenarios_file')
    available = load_scenarios(None if scenarios_file is None
                               else Path(base_dir) / scenarios_file)
    names = _as_list(data.get('scenarios', list(available)), 'scenarios')
    missing = [name for name in names if name not in available]
    if missing:
        raise ExperimentError(f'unknown scenario(s) {missing}; known: {list(available)}')
    scenarios = [available[name] for name in names]
    if data.get('max_duration') is not None:
        limit = float(data['max_duration'])
        if not limit > 0.0:
            raise ExperimentError(f'max_duration must be > 0 s, got {limit}')
        scenarios = [replace(s, duration=min(s.duration, limit)) for s in scenarios]
    controllers = tuple(controller_spec(entry)
                        for entry in _as_list(data.get('controllers'), 'controllers'))
    labels = [spec.label for spec in controllers]
    if len(set(labels)) != len(labels):
        raise ExperimentError(f'controller labels must be distinct, got {labels}; give '
                              'repeated controllers a label')
    tau_max = data.get('tau_max', Experiment.tau_max)
    if tau_max is not None and not float(tau_max) > 0.0:
        raise ExperimentError(f'tau_max must be > 0 N m or null, got {tau_max}')
    seed = data.get('seed', 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ExperimentError(f'seed must be a non-negative integer, got {seed!r}')
    return Experiment(
        scenarios=tuple(scenarios), controllers=controllers,
        rates=Rates(**(data.get('rates') or {})),
        tau_max=None if tau_max is None else float(tau_max), seed=seed,
        model_params=ArmParams.from_dict(data.get('arm') or {}),
        description=str(data.get('description', '')), source=source)


def load_experiment(path=None):
    """Return the :class:`Experiment` of a YAML file (default ``config/experiments/default``)."""
    return load_config(path if path is not None else config_path(DEFAULT_CONFIG),
                       experiment_from_dict, ExperimentError)


class GainRecorder:
    """
    Wrap a controller and record ``(t, K, A, B, reference)`` whenever its gain changes.

    ``A``, ``B`` are the model the gain was designed on (the controller's ``a``, ``b``
    right after it computed the torque) and ``reference`` the ``(q_ref, dq_ref,
    ddq_ref)`` it tracked then. Every other attribute and the weights are the wrapped
    controller's, so ``simulate`` and the fuzzy supervisor drive the controller itself.
    """

    def __init__(self, controller):
        """Wrap ``controller``."""
        self.controller = controller
        self.tunable = controller.tunable
        self.updates = []

    def __getattr__(self, name):
        """Return the wrapped controller's attribute (``q_diag``, ``model``, ...)."""
        return getattr(self.controller, name)

    @property
    def gain(self):
        """Return the wrapped controller's gain."""
        return self.controller.gain

    def set_weights(self, q_diag, r):
        """Set the wrapped controller's weights."""
        return self.controller.set_weights(q_diag, r)

    def torque(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return the wrapped controller's torque, recording a changed gain."""
        tau = self.controller.torque(t, x, q_ref, dq_ref, ddq_ref)
        gain = self.controller.gain
        # By value: a gain redesigned in place is still a new gain.
        changed = not self.updates or not np.array_equal(self.updates[-1][1], gain)
        if gain is not None and changed:
            self.updates.append((t, np.array(gain), np.array(self.controller.a),
                                 np.array(self.controller.b),
                                 tuple(np.array(v) for v in (q_ref, dq_ref, ddq_ref))))
        return tau


def _step_target(scenario):
    """Return ``(q_target, t_step)`` of a step scenario, None for any other reference."""
    trajectory = scenario.trajectory
    if trajectory.get('type') != 'step':
        return None
    return np.radians(trajectory['q_target_deg']), float(trajectory.get('t_step', 0.0))


def _stability(recorder, controller, arm_params):
    """
    Return the stability of every gain update, on its design model and on the arm.

    On the arm means the frozen-time Jacobian of Eq. 9 of the simulated arm about the
    reference at the update, with the controller's own terms and states
    (``Controller.loop_model``: a gravity compensation's slope, an LQI's integrators); it
    does not apply to computed torque, whose torque is not ``-K (x - x_ref)`` (its error
    dynamics are the design model's on a perfect model).
    """
    design = updates_stability([update[:4] for update in recorder.updates])
    if isinstance(controller, ComputedTorque):
        arm = dict.fromkeys(design)
    else:
        arm = updates_stability([(t, k) + controller.loop_model(
            *exact_model(arm_params, *reference), reference[0])
            for t, k, _, _, reference in recorder.updates])
    return {'design': design, 'arm': arm}


def _disturbance_metrics(scenario, result, twin):
    """
    Return the effect of the scenario's torque pulse, against the undisturbed ``twin``.

    ``peak_deviation_deg``: largest ``|q - q_twin|`` over both joints; ``recovery_s``: time
    from the end of the pulse until the deviation stays within :data:`RECOVERY_BAND_DEG`
    (``nan`` if it never does within the run).
    """
    deviation = np.degrees(np.max(np.abs(result.q - twin.q), axis=1))
    end = scenario.disturbance.start + scenario.disturbance.duration
    outside = np.flatnonzero(deviation > RECOVERY_BAND_DEG)
    if outside.size and outside[-1] == len(deviation) - 1:
        recovery = math.nan
    else:
        last = result.t[outside[-1] + 1] if outside.size else end
        recovery = max(float(last) - end, 0.0)
    return {'peak_deviation_deg': float(np.max(deviation)), 'recovery_s': recovery}


def _thinned(result):
    """Return ``result`` with at most about :data:`PLOT_SAMPLES` samples."""
    every = max(1, len(result.t) // PLOT_SAMPLES)
    return SimResult(result.t[::every], result.x[::every], result.x_ref[::every],
                     result.tau[::every], result.q_diag[::every], result.r[::every])


def run_options(experiment, scenario, spec):
    """Return the controller options of ``spec`` in ``scenario`` (with mean weights if any)."""
    return with_mean_weights(spec.name, spec.options, scenario,
                             model_params=experiment.model_params, rates=experiment.rates,
                             tau_max=experiment.tau_max, seed=experiment.seed)


def simulate_run(experiment, scenario, spec, options):
    """Simulate one run with ``options``; return ``(SimResult, GainRecorder, controller)``."""
    controller, tuner = make_controller(spec.name, scenario.arm_params(experiment.model_params),
                                        **options)
    recorder = GainRecorder(controller)
    result = simulate_scenario(scenario, recorder, tuner=tuner,
                               model_params=experiment.model_params, rates=experiment.rates,
                               tau_max=experiment.tau_max, seed=experiment.seed)
    return result, recorder, controller


def run_metrics(experiment, scenario, spec):
    """
    Simulate one controller on one scenario; return ``(metrics, SimResult)``.

    Metrics: those of ``tracking_metrics``, plus ``step`` (Table 4 metrics per joint) for
    a step reference, ``disturbance`` for a scenario with a torque pulse,
    ``saturation_pct`` (share of samples with a torque at the limit) and ``stability``.
    """
    options = run_options(experiment, scenario, spec)
    result, recorder, controller = simulate_run(experiment, scenario, spec, options)
    metrics = tracking_metrics(result.t, result.q, result.q_ref, result.tau)
    step = _step_target(scenario)
    if step is not None:
        after = result.t >= step[1]
        metrics['step'] = step_metrics_per_joint(result.t[after], result.q[after],
                                                 result.q[after][0], step[0])
    if scenario.disturbance is not None:
        twin, _, _ = simulate_run(experiment, replace(scenario, disturbance=None), spec,
                                  options)
        metrics['disturbance'] = _disturbance_metrics(scenario, result, twin)
    limit = np.inf if experiment.tau_max is None else experiment.tau_max
    at_limit = np.any(np.abs(result.tau) >= limit * (1.0 - 1e-12), axis=1)
    metrics['saturation_pct'] = 100.0 * float(np.mean(at_limit))
    metrics['stability'] = _stability(recorder, controller,
                                      scenario.plant_params(scenario.arm_params(
                                          experiment.model_params)))
    return metrics, result


def run_one(experiment, scenario, spec):
    """Return the :class:`RunResult` of one run; a run that raises ValueError records it."""
    start = time.perf_counter()
    try:
        metrics, result = run_metrics(experiment, scenario, spec)
    except ValueError as exc:
        return RunResult(scenario.name, spec.label, {}, None, time.perf_counter() - start,
                         f'{type(exc).__name__}: {exc}')
    return RunResult(scenario.name, spec.label, metrics, _thinned(result),
                     time.perf_counter() - start)


def progress_bar(done, total, label, stream=sys.stderr, width=30):
    """Draw ``[####....] done/total label`` on one line of ``stream``."""
    filled = width * done // total
    stream.write(f'\r[{"#" * filled}{"." * (width - filled)}] {done}/{total} {label:<40}')
    if done == total:
        stream.write('\n')
    stream.flush()


def run_experiment(experiment, jobs=2, progress=sys.stderr):
    """
    Run every scenario with every controller on ``jobs`` processes.

    :param progress: a text stream for the progress bar, or None for none.
    :returns: the :class:`RunResult` list, scenario by scenario in the experiment's order,
        controllers in their order within each.
    """
    if not isinstance(jobs, int) or jobs < 1:
        raise ExperimentError(f'jobs must be a positive integer, got {jobs!r}')
    tasks = [(scenario, spec) for scenario in experiment.scenarios
             for spec in experiment.controllers]
    order = {(scenario.name, spec.label): index for index, (scenario, spec) in enumerate(tasks)}
    runs = []

    def finished(run):
        runs.append(run)
        if progress is not None:
            progress_bar(len(runs), len(tasks), f'{run.scenario} / {run.controller}', progress)

    if jobs == 1:
        for scenario, spec in tasks:
            finished(run_one(experiment, scenario, spec))
    else:
        with process_pool(jobs) as pool:
            futures = [pool.submit(run_one, experiment, scenario, spec)
                       for scenario, spec in tasks]
            for future in as_completed(futures):
                finished(future.result())
    return sorted(runs, key=lambda run: order[(run.scenario, run.controller)])
