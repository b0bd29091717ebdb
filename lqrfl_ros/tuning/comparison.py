"""
The held-out comparison: paper, average-weight and tuned controllers on unseen arms.

Every controller runs the held-out scenarios on the held-out arms (sample indices that no
trial was trained on):

- ``<label>``: each tuned controller as the paper (or the registry default) has it, with
  its fixed options;
- ``lqr_flmean`` (``lqr_flmean_exact``): LQR on the time-average weights of the paper's
  LQR-FL in that scenario (on the model arm), whenever an LQR or LQR-FL of that model is
  tuned; for tuned controllers with fixed options (feedforward, ...) the twin runs, and
  its weights are averaged, with those options, and its label names them
  (``lqr_flmean_exact (feedforward: true)``);
- ``<label> tuned``: the best trial of each optimizer seed's study.

A scenario's cost of a controller is the mean over the arms. For the tuned ones there is
one per seed; the report gives their median and a 95 % bootstrap interval of the median
over the seeds. The paired tests (``analysis/strata.py``: the median relative difference
with its bootstrap interval, the two-sided Wilcoxon signed-rank p) pair the arms: each
arm's cost under one controller against the same arm under the other, a tuned
controller's per-arm cost being its median over the seeds. They are made on all the
held-out arms and within each stratum of payload and of any other sampled parameter
asked for, with Holm's correction over the scenarios and strata of each pair.
"""

from dataclasses import dataclass, field, replace
import json

from lqrfl_ros.analysis.robustness.conditions import (campaign_strata, check_comparison,
                                                      Comparison)
from lqrfl_ros.analysis.strata import (DEFAULT_BINS, paired_rows, stratum_fields,
                                       with_holm)
from lqrfl_ros.core.control.registry import get_controller, lqr_name
from lqrfl_ros.core.sim.mean_weights import scenario_mean_weights
from lqrfl_ros.tuning.evaluation import evaluate
from lqrfl_ros.tuning.space import Candidate
import numpy as np

TUNED = ' tuned'


@dataclass
class Entry:
    """
    One compared controller: its label, the seeds it has (None: fixed), its costs.

    ``name`` and ``options`` are the registry controller it runs and its fixed options
    (the tuned ones' besides). ``metrics`` holds the objectives of the tuning (none
    without), shaped like ``costs``.
    """

    label: str
    seeds: tuple
    # (seeds or 1, scenarios, arms), NaN where a run failed
    costs: np.ndarray
    errors: list
    metrics: dict = field(default_factory=dict)
    name: str = None
    options: dict = field(default_factory=dict)


def mean_label(model):
    """Return the registry name of the average-weight LQR of ``model``."""
    return 'lqr_flmean' if model == 'paper' else f'lqr_flmean_{model}'


def options_text(options):
    """Return fixed options as ``key: value, ...`` (values as YAML has them)."""
    return ', '.join(f'{key}: {json.dumps(value)}' for key, value in options.items())


def twin_label(model, options):
    """Return the label of the average-weight LQR of ``model`` run with ``options``."""
    return mean_label(model) + (f' ({options_text(options)})' if options else '')


def _fixed_candidates(tuning):
    """
    Return ``[(label, registry name, fixed options, options function of the scenario)]``.

    One average-weight twin per model and fixed options of the tuned LQR and LQR-FL
    designs (the designs the twin's LQR and supervised controller are).
    """
    fixed, twins = [], {}
    for spec in tuning.controllers:
        fixed.append((spec.label, spec.name, spec.options,
                      lambda scenario, spec=spec: dict(spec.options)))
        model = get_controller(spec.name).model
        if model is not None and spec.name in (lqr_name(False, model), lqr_name(True, model)):
            twins.setdefault(twin_label(model, spec.options), (model, spec.options))
    for label, (model, given) in twins.items():
        name = mean_label(model)

        def options(scenario, name=name, given=given):
            return {**given, **scenario_mean_weights(
                name, scenario, model_params=tuning.campaign.model_params,
                rates=tuning.campaign.rates, tau_max=tuning.campaign.tau_max,
                seed=tuning.campaign.seed, **given)}
        twin = get_controller(name).weights_of
        fixed.append((label, lqr_name(False, get_controller(twin).model), given, options))
    return fixed


def compare(tuning, tuned):
    """
    Run the held-out comparison; return ``{label: Entry}`` in report order.

    :param tuned: ``{label: {seed: Candidate}}``, each seed's best trial.
    """
    held_out = tuning.held_out
    fixed = _fixed_candidates(tuning)
    shape = (len(held_out.scenarios), held_out.samples)
    objectives = tuning.objectives or ()

    def entry(label, seeds, name, options):
        full = (1 if seeds is None else len(seeds),) + shape
        return Entry(label, seeds, np.full(full, np.nan), [],
                     {key: np.full(full, np.nan) for key in objectives}, name, dict(options))
    entries = {label: entry(label, None, name, given) for label, name, given, _ in fixed}
    # In the tuning's order of the controllers.
    tuned = {spec.label: tuned[spec.label] for spec in tuning.controllers
             if spec.label in tuned}
    for label, by_seed in tuned.items():
        spec = tuning.spec(label)
        entries[label + TUNED] = entry(label + TUNED, tuple(by_seed), spec.name, spec.options)
    for s, scenario in enumerate(held_out.scenarios):
        one = replace(held_out, scenarios=(scenario,))
        jobs = [(label, 0, Candidate(name, options(scenario)))
                for label, name, _, options in fixed]
        for label, by_seed in tuned.items():
            jobs += [(label + TUNED, k, item) for k, item in enumerate(by_seed.values())]
        results = evaluate(tuning.campaign, [item for _, _, item in jobs], one, tuning.cost,
                           objectives)
        for (label, k, _), result in zip(jobs, results):
            entries[label].costs[k, s] = result.costs[0]
            for key in objectives:
                entries[label].metrics[key][k, s] = result.metrics[key][0]
            if result.error:
                entries[label].errors.append(f'{scenario.name}: {result.error}')
    return entries


def scenario_costs(entry):
    """Return the cost per (seed, scenario): the mean over the arms."""
    return np.mean(entry.costs, axis=2)


def arm_costs(entry):
    """Return the cost per (scenario, arm); for a tuned controller the median over seeds."""
    return np.median(entry.costs, axis=0)


def held_out_comparison(tuning, by=(), bins=None):
    """
    Return the :class:`Comparison` of the held-out arms: by payload, then by ``by``.

    Payload is always a stratum when the campaign samples it.

    :raises RobustnessError: for a ``by`` the campaign does not sample or bins under 2.
    """
    sampled = tuning.campaign.uncertain_names
    names = (['payload'] if 'payload' in sampled else []) + [
        name for name in by or () if name != 'payload']
    return check_comparison(tuning.campaign, Comparison(
        tuple(names), DEFAULT_BINS if bins is None else bins), where='--')


def held_out_strata(tuning, comparison):
    """Return ``{scenario index: [Stratum]}`` of the held-out arms (positions in them)."""
    return {s: campaign_strata(tuning.campaign, comparison, scenario,
                               tuning.held_out.indices)
            for s, scenario in enumerate(tuning.held_out.scenarios)}


def strata_rows(tuning, entries, strata):
    """
    Return the ``strata`` rows: per held-out scenario, stratum and controller, its cost.

    ``cost_median`` and ``cost_p95`` are over the arms of the stratum that ran (``n``
    counts them) of each arm's cost (a tuned controller's: its median over the seeds).
    """
    rows = []
    for s, scenario in enumerate(tuning.held_out.scenarios):
        for stratum in strata[s]:
            for label, entry in entries.items():
                costs = arm_costs(entry)[s][stratum.index]
                costs = costs[np.isfinite(costs)]
                row = stratum_fields(stratum)
                row.update(scenario=scenario.name, controller=label, n=int(len(costs)),
                           cost_median=float(np.median(costs)) if len(costs) else None,
                           cost_p95=float(np.quantile(costs, 0.95)) if len(costs) else None)
                rows.append(row)
    return rows


def pair_rows(tuning, entries, strata):
    """
    Return the ``pairs`` rows of :func:`adaptation_pairs`, on the cost, Holm-corrected.

    Per pair, held-out scenario and stratum; the family of Holm's correction is every
    scenario and stratum of one pair.
    """
    rows = []
    for first, second in adaptation_pairs(tuning):
        if first not in entries or second not in entries:
            continue
        for s, scenario in enumerate(tuning.held_out.scenarios):
            rows += paired_rows(first, second, arm_costs(entries[first])[s],
                                arm_costs(entries[second])[s], strata[s], 'cost',
                                scenario.name)
    return with_holm(rows)


def adaptation_pairs(tuning):
    """
    Return the ``(LQR-FL, fixed-weight)`` label pairs that say what the adaptation adds.

    Each LQR-FL against its average-weight twin (where the registry has one of it: not for
    the LQI ones), and its tuned self against the tuned fixed-weight design of its model and
    family with the same fixed options, if that was tuned too.
    """
    pairs = []
    for spec in tuning.controllers:
        entry = get_controller(spec.name)
        if not entry.supervised:
            continue
        if get_controller(mean_label(entry.model)).weights_of == spec.name:
            pairs.append((spec.label, twin_label(entry.model, spec.options)))
        plain = lqr_name(False, entry.model, entry.integral)
        pairs += [(spec.label + TUNED, other.label + TUNED) for other in tuning.controllers
                  if other.name == plain and other.options == spec.options]
    return pairs
