"""
The held-out comparison: paper, average-weight and tuned controllers on unseen arms.

Every controller runs the held-out scenarios on the held-out arms (sample indices that no
trial was trained on):

- ``<name>``: each tuned controller as the paper (or the registry default) has it;
- ``lqr_flmean`` (``lqr_flmean_exact``): LQR on the time-average weights of the paper's
  LQR-FL in that scenario (on the model arm), whenever an LQR or LQR-FL of that model is
  tuned;
- ``<name> tuned``: the best trial of each optimizer seed's study.

A scenario's cost of a controller is the mean over the arms. For the tuned ones there is
one per seed; the report gives their median and a 95 % bootstrap interval of the median
over the seeds. The paired tests (Wilcoxon signed-rank, ``scipy.stats.wilcoxon``, two
sided) pair the arms: each arm's cost under one controller against the same arm under the
other, a tuned controller's per-arm cost being its median over the seeds.
"""

from dataclasses import dataclass, field, replace

from lqrfl_ros.core.control.registry import get_controller, lqr_name
from lqrfl_ros.core.sim.mean_weights import scenario_mean_weights
from lqrfl_ros.tuning.evaluation import evaluate
from lqrfl_ros.tuning.space import Candidate
import numpy as np
from scipy import stats

# Resamples of the bootstrap interval, and its generator's seed (the numbers repeat).
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0
TUNED = ' tuned'


@dataclass
class Entry:
    """
    One compared controller: its label, the seeds it has (None: fixed), its costs.

    ``metrics`` holds the objectives of the tuning (none without), shaped like ``costs``.
    """

    label: str
    seeds: tuple
    # (seeds or 1, scenarios, arms), NaN where a run failed
    costs: np.ndarray
    errors: list
    metrics: dict = field(default_factory=dict)


def mean_label(model):
    """Return the registry name of the average-weight LQR of ``model``."""
    return 'lqr_flmean' if model == 'paper' else f'lqr_flmean_{model}'


def _fixed_candidates(tuning):
    """Return ``[(label, registry name, options function of the scenario)]``."""
    fixed, models = [], []
    for name in tuning.controllers:
        fixed.append((name, name, lambda scenario: {}))
        model = get_controller(name).model
        if model is not None and model not in models:
            models.append(model)
    for model in models:
        label = mean_label(model)
        twin = get_controller(label).weights_of

        def options(scenario, label=label):
            return scenario_mean_weights(
                label, scenario, model_params=tuning.campaign.model_params,
                rates=tuning.campaign.rates, tau_max=tuning.campaign.tau_max,
                seed=tuning.campaign.seed)
        fixed.append((label, lqr_name(False, get_controller(twin).model), options))
    return fixed


def compare(tuning, tuned):
    """
    Run the held-out comparison; return ``{label: Entry}`` in report order.

    :param tuned: ``{controller: {seed: Candidate}}``, each seed's best trial.
    """
    held_out = tuning.held_out
    fixed = _fixed_candidates(tuning)
    shape = (len(held_out.scenarios), held_out.samples)
    objectives = tuning.objectives or ()

    def entry(label, seeds):
        full = (1 if seeds is None else len(seeds),) + shape
        return Entry(label, seeds, np.full(full, np.nan), [],
                     {key: np.full(full, np.nan) for key in objectives})
    entries = {label: entry(label, None) for label, _, _ in fixed}
    for name, by_seed in tuned.items():
        entries[name + TUNED] = entry(name + TUNED, tuple(by_seed))
    for s, scenario in enumerate(held_out.scenarios):
        one = replace(held_out, scenarios=(scenario,))
        jobs = [(label, 0, Candidate(name, options(scenario)))
                for label, name, options in fixed]
        for name, by_seed in tuned.items():
            jobs += [(name + TUNED, k, item) for k, item in enumerate(by_seed.values())]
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


def median_interval(values, level=0.95):
    """Return ``(median, low, high)``: the median and its bootstrap interval."""
    values = np.asarray(values, dtype=float)
    median = float(np.median(values))
    if len(values) < 2 or not np.isfinite(values).all():
        return median, float('nan'), float('nan')
    if np.ptp(values) == 0.0:
        return median, median, median
    result = stats.bootstrap((values,), np.median, confidence_level=level,
                             n_resamples=BOOTSTRAP_RESAMPLES, method='percentile',
                             rng=np.random.default_rng(BOOTSTRAP_SEED))
    return median, float(result.confidence_interval.low), float(result.confidence_interval.high)


def arm_costs(entry):
    """Return the cost per (scenario, arm); for a tuned controller the median over seeds."""
    return np.median(entry.costs, axis=0)


def paired_test(entries, first, second, scenario):
    """
    Compare controllers ``first`` and ``second`` arm by arm on scenario index ``scenario``.

    :returns: ``{'arms', 'median_change_pct', 'wilcoxon_p', 'better'}``: the median over
        arms of ``100 (first / second - 1)``, the two-sided p value, and which of the two
        has the lower median cost.
    """
    a, b = arm_costs(entries[first])[scenario], arm_costs(entries[second])[scenario]
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    if len(a) == 0:
        return {'arms': 0, 'median_change_pct': float('nan'), 'wilcoxon_p': float('nan'),
                'better': None}
    differences = a - b
    p = 1.0 if not np.any(differences) else float(stats.wilcoxon(a, b).pvalue)
    return {'arms': int(len(a)), 'median_change_pct': float(np.median(100.0 * (a / b - 1.0))),
            'wilcoxon_p': p, 'better': first if np.median(a) < np.median(b) else second}


def adaptation_pairs(tuning):
    """Return the ``(LQR-FL, fixed-weight)`` pairs that say what the adaptation adds."""
    pairs = []
    for name in tuning.controllers:
        entry = get_controller(name)
        if not entry.supervised:
            continue
        pairs.append((name, mean_label(entry.model)))
        plain = lqr_name(False, entry.model)
        if plain in tuning.controllers:
            pairs.append((name + TUNED, plain + TUNED))
    return pairs
