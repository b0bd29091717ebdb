"""
Batched closed-loop throughput against the scalar loop, and a campaign's peak memory.

The work is the Table 4 LQR-FL run (paper model) with the supervisor and the gain update
at 100 Hz, control and physics at 1 kHz: the scalar ``simulate`` runs it once on the
model arm, the batched loop on N arms that differ from the model (masses and inertias
+/- 10 %), one batch per worker process, every process at once. A rollout-step is one
control step of one rollout, the unit of both figures.
"""

import functools
import os
import resource
import subprocess
import sys
import tempfile
import time

from lqrfl_ros.analysis.reproduction import DURATION, step_reference
from lqrfl_ros.analysis.workers import process_pool
from lqrfl_ros.bench.timing import wall_seconds
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.control.registry import make_batch_controller, make_controller
from lqrfl_ros.core.sim.batch import simulate_batch
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates, simulate
import numpy as np

RATES = Rates(physics=1000.0, control=1000.0, supervisor=100.0)
CONTROLLER = 'lqrfl_paper'
# Batch sizes tried for the best throughput (larger batches spread numpy's per-call cost).
COUNTS = (1000, 2000, 4000, 8000)
# The parameters varied around the model: masses and link inertias.
VARIED = ('m1', 'm2', 'iz1', 'iz2')


def _arms(count, seed=0, nominal=None):
    """Return ``count`` arms with masses and link inertias +/- 10 % of ``nominal``'s."""
    rng = np.random.default_rng(seed)
    nominal = (nominal or ArmParams()).as_dict()
    return [ArmParams(**{key: value * (rng.uniform(0.9, 1.1) if key in VARIED else 1.0)
                         for key, value in nominal.items()}) for _ in range(count)]


@functools.lru_cache(maxsize=None)
def _scenario(name):
    """Return scenario ``name``, read once per process: reading it is not the loop's work."""
    return get_scenario(name)


def batch_run(count, duration, seed=0, scenario=None):
    """
    Return ``(wall seconds, rollout-steps)`` of one batch of ``count`` rollouts.

    :param scenario: the name of a scenario whose arm (gravity, friction, armature) and
        drive (lag, delay, encoder) the rollouts have; None: the paper's arm, ideal.
    """
    built = None if scenario is None else _scenario(scenario)
    model = ArmParams() if built is None else built.arm_params(ArmParams())
    controller, tuner = make_batch_controller(CONTROLLER, [model] * count)
    arms = _arms(count, seed, model)
    result, wall = wall_seconds(lambda: simulate_batch(
        arms, step_reference(), controller, duration, rates=RATES, tuner=tuner,
        x0=np.zeros(4), tau_max=10.0, drive=None if built is None else built.drive))
    if any(result.errors):
        raise RuntimeError(f'benchmark rollouts failed: {set(result.errors) - {None}}')
    return wall, count * len(RATES.clocks(duration)[2])


def scalar_run(duration, repeats=3):
    """Return the best wall seconds per control step of the scalar ``simulate``."""
    steps = len(RATES.clocks(duration)[2])
    best = np.inf
    for _ in range(repeats):
        controller, tuner = make_controller(CONTROLLER, ArmParams())
        _, wall = wall_seconds(lambda: simulate(ArmParams(), step_reference(), controller,
                                                duration, rates=RATES, tuner=tuner,
                                                x0=np.zeros(4), tau_max=10.0))
        best = min(best, wall / steps)
    return best


def _parallel(pool, workers, count, duration, scenario=None):
    """Run one batch per worker at once; return rollout-steps per wall second."""
    start = time.perf_counter()
    futures = [pool.submit(batch_run, count, duration, seed, scenario)
               for seed in range(workers)]
    steps = sum(future.result()[1] for future in futures)
    return steps / (time.perf_counter() - start)


def batch_throughput(counts=COUNTS, duration=DURATION, search_duration=1.0, workers=None,
                     scenario=None):
    """
    Return the batched throughput at the best N on ``workers`` processes and its speed-up.

    Each N of ``counts`` runs ``search_duration`` seconds (at most ``duration``) once per
    worker, all at once; the best then runs the whole ``duration``. The scalar loop runs
    the same ``duration`` in this process, alone. ``scenario``: the arm and drive, as
    :func:`batch_run` takes them.
    """
    workers = workers or os.cpu_count()
    search_duration = min(search_duration, duration)
    scalar = scalar_run(duration)
    with process_pool(workers) as pool:
        # Start the workers, their imports and their scenario before anything is timed.
        list(pool.map(batch_run, [2] * workers, [0.01] * workers, [0] * workers,
                      [scenario] * workers))
        search = {count: _parallel(pool, workers, count, search_duration, scenario)
                  for count in counts}
        best = max(search, key=search.get)
        rate = _parallel(pool, workers, best, duration, scenario)
    return {'rollout_steps_per_s': rate, 'best_count': best, 'workers': workers,
            'duration_s': duration, 'search_steps_per_s': search,
            'scalar_us_per_step': scalar * 1e6, 'speedup_vs_scalar': rate * scalar,
            'controller': CONTROLLER, 'supervisor_hz': RATES.supervisor, 'scenario': scenario}


def robustness_peak_rss(samples=10000, scenario='table4', controller=CONTROLLER,
                        max_duration=None):
    """
    Return the peak RSS (MB) of a ``lqrfl robustness`` campaign of ``samples`` samples.

    The campaign runs in a child process of a fresh helper process, on one worker so that
    one process holds all of it, and the helper reports its children's
    ``ru_maxrss``: nothing else this process started is counted.
    """
    with tempfile.TemporaryDirectory() as out:
        command = [sys.executable, '-m', 'lqrfl_ros.cli.main', 'robustness', '--samples',
                   str(samples), '--scenarios', scenario, '--controllers', controller,
                   '--workers', '1', '--out', out, '--quiet']
        if max_duration is not None:
            command += ['--max-duration', str(max_duration)]
        probe = subprocess.run(
            [sys.executable, '-m', 'lqrfl_ros.bench.batch_throughput', *command],
            capture_output=True, text=True, check=False)
    if probe.returncode != 0:
        raise RuntimeError(f'the campaign failed: {probe.stderr.strip()}')
    return {'peak_rss_mb': float(probe.stdout.split()[-1]), 'samples': samples,
            'scenario': scenario, 'controller': controller, 'max_duration_s': max_duration}


def _child_peak_rss(command):
    """Run ``command``, then print the largest RSS (MB) of the children waited for."""
    code = subprocess.run(command, check=False).returncode
    if code != 0:
        return code
    print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0)
    return 0


if __name__ == '__main__':
    sys.exit(_child_peak_rss(sys.argv[1:]))
