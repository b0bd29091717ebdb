"""
The cost of many candidate controllers at once, on sampled arms, in the batched loop.

Every candidate runs every scenario of a :class:`~lqrfl_ros.tuning.config.SampleSet` on
every arm of it (the robustness campaign's samples: arm, payload, noise, torque pulse and
noise seed of sample ``i`` are the same for every candidate, common random numbers). All
the rollouts of one scenario go into one batched closed loop (``core/sim/batch.py``),
each with its own controller weights and, for LQR-FL, its own rule base. As in the
campaign, the controllers are designed on the scenario's arm (the model with the
scenario's own terms: a vertical arm's gravity, its friction) and each sampled arm runs
with its sampled drive (torque lag, delay, encoder).

A rollout's cost is ``sum_k w_k m_k`` over the tuning file's cost weights and the
campaign metrics ``m_k`` (ITAE, control energy, ...). A candidate fails, with the reason,
when its design is refused on the model at the control rate (the sampled loop, as the
controller node checks it), when a rollout fails in the loop (a non-finite state, a gain
redesign refused), or when a tracking error exceeds the campaign's divergence limit.
"""

from dataclasses import dataclass, field

from lqrfl_ros.analysis.robustness.metrics import metric_columns, offline_metrics
from lqrfl_ros.analysis.robustness.sampling import sample_inputs
from lqrfl_ros.core.control.registry import get_controller, make_controller
from lqrfl_ros.core.fuzzy.inference import FuzzyTuner
from lqrfl_ros.core.fuzzy.rule_base import parse_rule_base
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.batch import simulate_batch
from lqrfl_ros.core.sim.simulation import simulate
from lqrfl_ros.tuning.space import paper_rule_data, tuned_options
import numpy as np


@dataclass
class Evaluation:
    """
    A candidate's cost per scenario and arm (NaN where it failed) and why it failed.

    ``metrics`` holds the campaign metrics asked for (the objectives of a multi-objective
    study), each per scenario and arm like ``costs``.
    """

    costs: np.ndarray
    error: str = None
    metrics: dict = field(default_factory=dict)

    @property
    def cost(self):
        """Return the mean over scenarios of the mean over arms, NaN if the run failed."""
        return float('nan') if self.error else float(np.mean(np.mean(self.costs, axis=1)))

    def means(self, objectives):
        """Return each metric of ``objectives``: the mean over scenarios of the arms' mean."""
        return [float('nan') if self.error else float(np.mean(np.mean(
            self.metrics[key], axis=1))) for key in objectives]


def rollout_cost(columns, weights):
    """Return ``sum_k w_k m_k`` per rollout from metric columns (``metric_columns``)."""
    return sum(weight * columns[key] for key, weight in weights.items() if weight)


def design_model(campaign, scenario):
    """Return the arm the controllers of ``scenario`` are designed on: its own terms too."""
    return scenario.arm_params(campaign.model_params)


def design_error(campaign, candidate, scenarios):
    """
    Return why ``candidate``'s design is refused on a model, or None if it is not.

    An LQR design (for LQR-FL: at its fallback weights, the middle of its output ranges)
    must stabilize the design model of each of ``scenarios`` (:func:`design_model`)
    sampled at the control rate with a zero-order hold.
    """
    entry = get_controller(candidate.name)
    try:
        options = dict(candidate.options)
        if entry.supervised:
            rule_base = parse_rule_base(candidate.rule_base or paper_rule_data(),
                                        source='<candidate rule base>')
            options.update(q_diag=rule_base.fallback[:4], r=rule_base.fallback[4])
        for model in dict.fromkeys(design_model(campaign, s) for s in scenarios):
            if entry.model is None:
                make_controller(candidate.name, model, **options)
            else:
                entry.controller(model=entry.model, params=model,
                                 sample_period=1.0 / campaign.rates.control, **options)
    except ValueError as exc:
        return f'{type(exc).__name__}: {exc}'
    return None


def _groups(candidates):
    """
    Return lists of candidate indices that one batch can hold.

    Those of one class, model and supervision with the same options but the tuned ones
    (``space.tuned_options``): feedforward, re-linearization period and the like.
    """
    groups = {}
    for index, item in enumerate(candidates):
        entry = get_controller(item.name)
        tuned = tuned_options(item.name)
        fixed = repr(sorted((key, value) for key, value in item.options.items()
                            if key not in tuned))
        key = (entry.controller, entry.model, entry.supervised, fixed)
        groups.setdefault(key, []).append(index)
    return list(groups.values())


def evaluate(campaign, candidates, sample_set, weights, metrics=()):
    """
    Return one :class:`Evaluation` per candidate on every scenario and arm of ``sample_set``.

    :param campaign: the robustness Campaign whose arms, rates and torque limit apply.
    :param candidates: :class:`~lqrfl_ros.tuning.space.Candidate` s.
    :param weights: the cost weights, metric -> weight.
    :param metrics: campaign metrics to keep per scenario and arm (``Evaluation.metrics``).
    """
    indices = sample_set.indices
    shape = (len(sample_set.scenarios), len(indices))
    results = [Evaluation(np.full(shape, np.nan),
                          metrics={key: np.full(shape, np.nan) for key in metrics})
               for _ in candidates]
    for k, item in enumerate(candidates):
        results[k].error = design_error(campaign, item, sample_set.scenarios)
    runnable = [k for k, result in enumerate(results) if result.error is None]
    for group in _groups([candidates[k] for k in runnable]):
        members = [runnable[k] for k in group]
        for s, scenario in enumerate(sample_set.scenarios):
            _run_scenario(campaign, scenario, s, [candidates[k] for k in members],
                          [results[k] for k in members], indices, weights)
    return results


def _run_scenario(campaign, scenario, s, candidates, results, indices, weights):
    """Run ``candidates`` x ``indices`` of one scenario in one batch; fill ``results``."""
    model = design_model(campaign, scenario)
    inputs = [sample_inputs(campaign, scenario, index) for index in indices]
    count = len(indices)
    entry = get_controller(candidates[0].name)
    controllers, tuners = [], []
    for item in candidates:
        controller = make_controller(item.name, model, **item.options)[0]
        controllers += [controller] * count
        if entry.supervised:
            tuner = FuzzyTuner(parse_rule_base(item.rule_base or paper_rule_data(),
                                               source='<candidate rule base>'))
            tuners += [tuner] * count
    reference = scenario.reference(model)
    per_rollout = inputs * len(candidates)
    batch = simulate_batch(
        [sample.plant for sample in per_rollout], reference, entry.controller.stack(controllers),
        scenario.duration, rates=campaign.rates, tuner=tuners or None,
        x0=scenario.initial_state_for(reference), tau_max=campaign.tau_max,
        disturbance=[sample.disturbance for sample in per_rollout],
        noise_std=np.array([sample.noise_std for sample in per_rollout]),
        seeds=[sample.seed for sample in per_rollout],
        drive=[sample.drive for sample in per_rollout])
    columns = metric_columns(batch.metrics, isinstance(reference, JointStep))
    costs = rollout_cost(columns, weights)
    limit = campaign.success.divergence_deg
    for k, result in enumerate(results):
        rows = slice(k * count, (k + 1) * count)
        result.costs[s] = costs[rows]
        for key, values in result.metrics.items():
            values[s] = columns[key][rows]
        if result.error:
            continue
        for index, error, worst in zip(indices, batch.errors[rows],
                                       columns['max_error_deg'][rows]):
            if error is not None:
                result.error = f'{error} (arm {index} of {scenario.name})'
            elif not worst <= limit:
                result.error = (f'diverged: tracking error {worst:.0f} deg > {limit:g} deg '
                                f'(arm {index} of {scenario.name})')
            if result.error:
                break


def scalar_evaluation(campaign, candidate, sample_set, weights):
    """
    Return the :class:`Evaluation` of one candidate through the scalar ``simulate``.

    One rollout at a time with the offline metrics (``robustness.offline_metrics``): the
    reference the batched :func:`evaluate` is checked and timed against.
    """
    result = Evaluation(np.full((len(sample_set.scenarios), sample_set.samples), np.nan),
                        design_error(campaign, candidate, sample_set.scenarios))
    if result.error:
        return result
    for s, scenario in enumerate(sample_set.scenarios):
        model = design_model(campaign, scenario)
        reference = scenario.reference(model)
        for a, index in enumerate(sample_set.indices):
            sample = sample_inputs(campaign, scenario, index)
            controller, tuner = make_controller(candidate.name, model, **candidate.options)
            if candidate.rule_base is not None:
                tuner = FuzzyTuner(parse_rule_base(candidate.rule_base,
                                                   source='<candidate rule base>'))
            try:
                run = simulate(sample.plant, reference, controller, scenario.duration,
                               rates=campaign.rates, tuner=tuner,
                               x0=scenario.initial_state_for(reference),
                               tau_max=campaign.tau_max, disturbance=sample.disturbance,
                               noise_std=np.array(sample.noise_std), seed=sample.seed,
                               drive=sample.drive)
            except ValueError as exc:
                result.error = f'{type(exc).__name__}: {exc} (arm {index} of {scenario.name})'
                return result
            columns = metric_columns(offline_metrics(run, reference, campaign.tau_max),
                                     isinstance(reference, JointStep))
            result.costs[s, a] = float(rollout_cost(columns, weights))
    return result
