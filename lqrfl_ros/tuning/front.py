"""
The front of the fixed-weight designs on the held-out arms, and where LQR-FL lies to it.

A multi-objective study (``Tuning.objectives``) of a fixed-weight controller ends with its
Pareto-optimal trials on the training arms. Each of them, of every such study and seed,
runs the held-out scenarios on the held-out arms. Per scenario and per stratum of the
arms (all of them, and each payload of the campaign, ``analysis.strata.stratify``), a
design's point is its mean over the stratum's arms of each objective, and the front is
the non-dominated set of those points (``tuning.pareto``): the held-out front, which
need not contain every training-optimal design.

The compared controllers of the held-out comparison (``comparison.compare``: the paper's
controllers, ``lqr_flmean``, and each single-objective tuned controller at the best trial
over its seeds) are the points placed against it: dominated, on the front, or dominating
part of it, with the hypervolume each side covers that the other does not, against a
reference point beyond the worst value of the front and the points
(``pareto.reference_point``).
"""

from dataclasses import dataclass
import math

from lqrfl_ros.analysis.robustness.sampling import sample_inputs
from lqrfl_ros.analysis.strata import stratify, whole
from lqrfl_ros.analysis.workers import process_pool
from lqrfl_ros.tuning.comparison import TUNED
from lqrfl_ros.tuning.evaluation import evaluate
from lqrfl_ros.tuning.pareto import beyond, nondominated, reference_point, verdict
from lqrfl_ros.tuning.space import candidate
from lqrfl_ros.tuning.study import best_trial, study_objectives, trial_cost
import numpy as np

#: The sampled parameters the front is stratified by (when the campaign samples them).
STRATA = ('payload',)
VERDICT_TEXT = {'dominated': 'the front dominates it', 'on_front': 'on the front',
                'dominates_part': 'dominates part of the front'}


@dataclass(frozen=True)
class Design:
    """A Pareto-optimal training trial of a multi-objective study (its controller's label)."""

    controller: str
    seed: int
    trial: int
    params: dict


def front_designs(tuning, studies):
    """Return the :class:`Design` s of every multi-objective study's training front."""
    designs = []
    for label, by_seed in studies.items():
        if study_objectives(tuning, tuning.spec(label)) is None:
            continue
        for seed, study in by_seed.items():
            designs += [Design(label, seed, trial.number, dict(trial.params))
                        for trial in sorted(study.best_trials, key=lambda t: t.number)]
    return designs


def _point_values(tuning, studies, entries):
    """Return ``{label: (objectives, scenarios, arms)}`` of the compared controllers."""
    objectives = tuning.objectives
    points = {}
    for label, entry in entries.items():
        name = label[:-len(TUNED)] if label.endswith(TUNED) else None
        if name is not None and study_objectives(tuning, tuning.spec(name)) is not None:
            continue
        k = 0
        if entry.seeds is not None:
            # The best trial over the seeds: the one written as the tuned parameters.
            costs = [trial_cost(best_trial(studies[name][seed])) for seed in entry.seeds]
            k = int(np.argmin(costs))
        points[label] = np.stack([entry.metrics[key][k] for key in objectives])
    return points


def arm_strata(tuning, scenario):
    """Return the strata of the held-out arms: all of them, then by each of :data:`STRATA`."""
    held_out = tuning.held_out
    strata = [whole(held_out.samples)]
    for param in STRATA:
        if param in tuning.campaign.uncertain_names:
            values = [sample_inputs(tuning.campaign, scenario, index).values[param]
                      for index in held_out.indices]
            strata += stratify(param, values)
    return strata


def held_out_runs(tuning, items, workers):
    """Return the held-out :class:`Evaluation` of each candidate, on up to ``workers``."""
    objectives = tuning.objectives
    chunks = [chunk for chunk in np.array_split(np.arange(len(items)), workers) if len(chunk)]
    if len(chunks) < 2:
        return evaluate(tuning.campaign, items, tuning.held_out, tuning.cost, objectives)
    with process_pool(len(chunks)) as pool:
        futures = [pool.submit(evaluate, tuning.campaign, [items[k] for k in chunk],
                               tuning.held_out, tuning.cost, objectives) for chunk in chunks]
        return [run for future in futures for run in future.result()]


def _record(objectives, values, **extra):
    return {**{key: float(value) for key, value in zip(objectives, values)}, **extra}


def pareto_results(tuning, studies, entries, workers=1):
    """
    Return ``(results, failures)``: one front per held-out scenario and stratum.

    :param studies: ``{controller: {seed: study}}`` (``report.collect``).
    :param entries: the held-out comparison (``comparison.compare``), with the objectives.
    :param workers: processes the front designs' held-out runs are split over.
    :returns: the ``pareto`` list of ``results.json`` (see doc/tuning.md), and a line per
        front design that failed on the held-out arms (left out of every front).
    """
    objectives = tuning.objectives
    designs = front_designs(tuning, studies)
    if not objectives or not designs:
        return [], []
    runs = held_out_runs(tuning, [candidate(tuning.spec(d.controller), d.params)
                                  for d in designs],
                         workers)
    failures = [f'{d.controller} seed {d.seed} trial {d.trial}: {run.error}'
                for d, run in zip(designs, runs) if run.error]
    kept = [(d, run) for d, run in zip(designs, runs) if not run.error]
    if not kept:
        return [], failures
    values = np.array([[run.metrics[key] for key in objectives] for _, run in kept])
    points = _point_values(tuning, studies, entries)
    results = []
    for s, scenario in enumerate(tuning.held_out.scenarios):
        for stratum in arm_strata(tuning, scenario):
            means = values[:, :, s, stratum.index].mean(axis=-1)
            members = nondominated(means)
            members = members[np.argsort(means[members, 0], kind='stable')]
            front = means[members]
            placed = {label: value[:, s, stratum.index].mean(axis=-1)
                      for label, value in points.items()}
            finite = [value for value in placed.values() if np.isfinite(value).all()]
            reference = reference_point(front, *[value[None, :] for value in finite])
            rows = []
            for label, value in placed.items():
                if not np.isfinite(value).all():
                    rows.append(_record(objectives, value, label=label, verdict=None,
                                        hv_front_only=None, hv_point_only=None,
                                        beyond=None))
                    continue
                judged, front_only, point_only = verdict(front, value, reference)
                rows.append(_record(objectives, value, label=label, verdict=judged,
                                    hv_front_only=front_only, hv_point_only=point_only,
                                    beyond=[objectives[k] for k in beyond(front, value)]))
            results.append({
                'scenario': scenario.name, 'param': stratum.param, 'value': stratum.value,
                'bin': stratum.edges, 'reference_point': [float(v) for v in reference],
                'front': [_record(objectives, means[k], params=kept[k][0].params,
                                  controller=kept[k][0].controller, seed=kept[k][0].seed,
                                  trial=kept[k][0].trial) for k in members],
                'points': rows, 'arms': int(len(stratum.index)),
                'stratum': stratum.label()})
    return results, failures


def _number(value):
    return 'n/a' if value is None or not math.isfinite(value) else f'{value:.4g}'


def pareto_lines(results, objectives):
    """Return the report's Pareto section: a table per scenario and stratum."""
    first, second = objectives
    lines = []
    for result in results:
        reference = ', '.join(_number(v) for v in result['reference_point'])
        lines += ['', f'### {result["scenario"]}, {result["stratum"]} ({result["arms"]} arms)',
                  '',
                  f'Front: {len(result["front"])} fixed-weight designs; reference point '
                  f'({reference}).', '',
                  f'| point | {first} | {second} | verdict | hypervolume front only | '
                  'hypervolume point only | better than every front design in |',
                  '|---|---|---|---|---|---|---|']
        for row in result['points']:
            lines.append(f'| {row["label"]} | {_number(row[first])} | '
                         f'{_number(row[second])} | '
                         f'{VERDICT_TEXT.get(row["verdict"], "failed")} | '
                         f'{_number(row["hv_front_only"])} | {_number(row["hv_point_only"])} | '
                         f'{", ".join(row["beyond"] or []) or "-"} |')
    return lines
