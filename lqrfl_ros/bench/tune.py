"""
Tuning throughput: trials per minute of the batched evaluation against the scalar loop.

The trials are LQR-FL (paper model) output-range points of the default tuning file,
drawn log-uniformly with a fixed seed, on its training set (scenarios x sampled arms).
The batched figure evaluates ``trials`` of them in one call, as one round of a ``make
tune`` worker does (two studies of its group, ten trials each; the groups hold two or
three); the scalar figure evaluates the first ``scalar_trials`` of the same points one
rollout at a time through ``simulate``, in the same process and run.
"""

from dataclasses import replace

from lqrfl_ros.bench.timing import wall_seconds
from lqrfl_ros.tuning.config import load_tuning
from lqrfl_ros.tuning.evaluation import evaluate, scalar_evaluation
from lqrfl_ros.tuning.space import candidate, search_space
import numpy as np

CONTROLLER = 'lqrfl_paper'


def _points(tuning, count, seed=0):
    rng = np.random.default_rng(seed)
    space = search_space(tuning.bounds, CONTROLLER)
    return [candidate(CONTROLLER, {d.name: float(np.exp(rng.uniform(np.log(d.low),
                                                                    np.log(d.high))))
                                   for d in space}) for _ in range(count)]


def tune_throughput(trials=20, scalar_trials=1, max_duration=None):
    """
    Return trials per minute batched and scalar, their ratio and their agreement.

    :param max_duration: cap (s) on the training scenarios (default: the tuning file's).
    """
    tuning = load_tuning()
    if max_duration is not None:
        tuning = replace(tuning, campaign=tuning.campaign.select(max_duration=max_duration))
        tuning = tuning.select(scenarios=[s.name for s in tuning.training.scenarios])
    points = _points(tuning, trials)
    batched, batch_wall = wall_seconds(lambda: evaluate(tuning.campaign, points,
                                                        tuning.training, tuning.cost))
    scalar, scalar_wall = wall_seconds(lambda: [scalar_evaluation(
        tuning.campaign, item, tuning.training, tuning.cost) for item in points[:scalar_trials]])
    difference = max(float(np.nanmax(np.abs(a.costs - b.costs) / np.abs(b.costs)))
                     for a, b in zip(batched, scalar))
    batch_rate, scalar_rate = 60.0 * trials / batch_wall, 60.0 * scalar_trials / scalar_wall
    return {'trials_per_min': batch_rate, 'scalar_trials_per_min': scalar_rate,
            'speedup_vs_scalar': batch_rate / scalar_rate, 'trials': trials,
            'scalar_trials': scalar_trials, 'failed': sum(bool(e.error) for e in batched),
            'max_relative_difference': difference,
            'scenarios': [s.name for s in tuning.training.scenarios],
            'arms': tuning.training.samples,
            'durations_s': [s.duration for s in tuning.training.scenarios]}
