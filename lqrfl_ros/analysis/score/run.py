"""
How a score runs: one batch per controller and reference, every rollout of the file in it.

A batch is every rollout (:func:`levels.rollouts`) of one controller on one reference,
through the batched loop (``core/sim/batch.py``); its numbers depend only on its inputs,
so the score does not depend on the workers. The batches run on this machine's cores
(``analysis/workers.py``), the longest first.
"""

from concurrent.futures import as_completed
from dataclasses import dataclass

from lqrfl_ros.analysis.robustness.chunks import relative_cost
from lqrfl_ros.analysis.robustness.metrics import metric_columns
from lqrfl_ros.analysis.robustness.summary import sample_verdicts
from lqrfl_ros.analysis.score.levels import rollout_inputs, rollouts
from lqrfl_ros.analysis.workers import process_pool
from lqrfl_ros.core.control.registry import make_batch_controller
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.batch import simulate_batch
from lqrfl_ros.core.sim.mean_weights import with_mean_weights
import numpy as np


@dataclass(frozen=True)
class Batch:
    """Every rollout of controller ``controller`` on reference ``reference`` (indices)."""

    controller: int
    reference: int


@dataclass
class BatchResult:
    """A batch's per-rollout metric columns, errors and verdicts (in rollouts order)."""

    batch: Batch
    columns: dict
    errors: list
    unstable: np.ndarray
    success: np.ndarray


def plan(config):
    """Return the batches, the longest first (they would finish last otherwise)."""
    batches = [Batch(j, i) for j in range(len(config.controllers))
               for i in range(len(config.references))]
    return sorted(batches, key=lambda b: -config.references[b.reference].duration
                  * relative_cost(config.controllers[b.controller].name))


def run_batch(config, batch):
    """Run one batch through the batched loop; return its :class:`BatchResult`."""
    scenario = config.references[batch.reference]
    spec = config.controllers[batch.controller]
    inputs = [rollout_inputs(config, scenario, rollout) for rollout in rollouts(config)]
    # The controllers know the arm's own terms (gravity, friction, gears), not the changes.
    model = scenario.arm_params(config.model_params)
    reference = scenario.reference(model)
    options = with_mean_weights(spec.name, spec.options, scenario,
                                model_params=config.model_params, rates=config.rates,
                                tau_max=config.tau_max, seed=config.seed)
    controller, tuner = make_batch_controller(spec.name, [model] * len(inputs), options)
    result = simulate_batch(
        [sample.plant for sample in inputs], reference, controller, scenario.duration,
        rates=config.rates, tuner=tuner, x0=scenario.initial_state_for(reference),
        tau_max=config.tau_max, disturbance=[sample.disturbance for sample in inputs],
        noise_std=np.array([sample.noise_std for sample in inputs]),
        seeds=[sample.seed for sample in inputs], drive=[sample.drive for sample in inputs])
    columns = metric_columns(result.metrics, isinstance(reference, JointStep))
    unstable, success = sample_verdicts(config.criterion, columns, result.errors)
    return BatchResult(batch, columns, result.errors, unstable, success)


def run_score(config, workers=1, progress=None):
    """
    Run every batch; return ``{(controller index, reference index): BatchResult}``.

    :param workers: processes on this machine (1: in this process).
    :param progress: a callable given each batch's number of rollouts as it finishes.
    """
    batches = plan(config)
    done = progress or (lambda count: None)
    count = len(rollouts(config))
    results = {}
    if workers == 1:
        for batch in batches:
            results[(batch.controller, batch.reference)] = run_batch(config, batch)
            done(count)
    else:
        with process_pool(min(workers, len(batches))) as pool:
            futures = [pool.submit(run_batch, config, batch) for batch in batches]
            for future in as_completed(futures):
                result = future.result()
                results[(result.batch.controller, result.batch.reference)] = result
                done(count)
    return results
