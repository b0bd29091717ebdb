"""
How a campaign runs: chunks of samples through the batched loop, locally or on Dask.

The samples run in chunks of fixed size through the batched loop (``core/sim/batch.py``),
on this machine's cores or on a Dask cluster; a chunk's numbers depend only on its inputs,
so the campaign's numbers do not depend on where it ran.
"""

from concurrent.futures import as_completed
from dataclasses import dataclass

from lqrfl_ros.analysis.experiment import ControllerSpec
from lqrfl_ros.analysis.robustness.metrics import metric_columns
from lqrfl_ros.analysis.robustness.sampling import noise_seed, sample_inputs
from lqrfl_ros.analysis.workers import process_pool
from lqrfl_ros.core.control.registry import get_controller, make_batch_controller
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.batch import simulate_batch
from lqrfl_ros.core.sim.mean_weights import with_mean_weights
import numpy as np

# Overlay traces are kept at this rate (Hz).
TRACE_RATE = 100.0
# The time per rollout of a design on the exact model over one on a fixed model.
EXACT_MODEL_COST = 2.0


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
    return sorted(chunks, key=lambda c: -(c.stop - c.start) * campaign.scenarios[
        c.scenario].duration * relative_cost(campaign.controllers[c.controller].name))


def relative_cost(name):
    """Return a guess of the time per rollout of controller ``name``, LQR on a fixed model 1."""
    # The registry says which designs use the exact model: they relinearize along the
    # reference and redesign their gains, about twice the time of one fixed design.
    return EXACT_MODEL_COST if get_controller(name).model == 'exact' else 1.0


def run_options(campaign, scenario, spec):
    """Return the options of ``spec`` in ``scenario``: mean weights from the nominal run."""
    return with_mean_weights(spec.name, spec.options, scenario,
                             model_params=campaign.model_params, rates=campaign.rates,
                             tau_max=campaign.tau_max, seed=noise_seed(campaign.seed, -1))


def run_chunk(campaign, chunk):
    """Run one chunk through the batched loop on the campaign's engine; return its result."""
    scenario = campaign.scenarios[chunk.scenario]
    spec = campaign.controllers[chunk.controller]
    indices = list(range(chunk.start, chunk.stop)) + ([-1] if chunk.nominal else [])
    inputs = [sample_inputs(campaign, scenario, index) for index in indices]
    # The controllers know the scenario's arm (a vertical one's gravity, say).
    model = scenario.arm_params(campaign.model_params)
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
        seeds=[sample.seed for sample in inputs], trace=traced, trace_every=every,
        drive=[sample.drive for sample in inputs], engine=campaign.engine)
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
