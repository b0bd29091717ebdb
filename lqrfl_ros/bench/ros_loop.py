"""
The suite's ROS loop: realtime at 1 kHz / 500 Hz, one process or one per node; lockstep.

``python -m lqrfl_ros.bench.ros_loop --seconds S [--namespace NS]`` runs one recording
suite in realtime at 1 kHz, as ``lqrfl run`` does, and prints its loop timing as JSON
(``bench/cpu_load.py`` runs it as a child process).
"""

import argparse
import json
from pathlib import Path
import tempfile
import time

from lqrfl_ros.core.sim.metrics import tracking_metrics
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates
from lqrfl_ros.suite.bootstrap import run_suite, SuiteConfig
from lqrfl_ros.suite.params_files import write_params_file

# The first second of the closed loop (the first weights, the first gain updates) is left
# out of the figures.
WARM_UP_S = 1.0


def check_run_seconds(seconds):
    """Return ``seconds`` if a realtime run that long outlasts the warm-up, else raise."""
    if not seconds > WARM_UP_S:
        raise ValueError(f'a realtime run must last longer than its {WARM_UP_S:g} s warm-up '
                         f'(--seconds), got {seconds:g} s')
    return seconds


def realtime_loop(rate, processes, seconds, rt_priority=0, namespace='', record=False,
                  settle=0.0):
    """
    Return the plant's loop timing for the LQR-FL suite in realtime at ``rate``.

    The circle keeps every node busy (moving reference, changing weights). The figures are
    the plant's own, reported on ``/diagnostics``, over every state from one second after
    the first torque command to the end of the run (the plant's ``timing_warm_up`` and
    ``timing_window``). With ``rt_priority`` the critical path runs under SCHED_FIFO; with
    ``processes`` too, the plant and the controller are also pinned to one CPU each.

    :param record: the probe records every state and reference and the run's tracking
        metrics are built from them, as ``lqrfl run --duration`` does (``metrics`` in the
        result); else it listens to ``/diagnostics`` only.
    :param settle: the run lasts this much longer (s), and the figures cover its last
        ``seconds`` only (suites started at once wait out each other's start-up).
    """
    check_run_seconds(seconds)
    with tempfile.TemporaryDirectory(prefix='lqrfl_bench_') as workdir:
        params_file = write_params_file(
            {'plant_sim': {'timing_window': int(round(rate * seconds)),
                           'timing_warm_up': WARM_UP_S}}, Path(workdir) / 'timing.yaml')
        config = SuiteConfig(scenario=get_scenario('circle'), controller='lqrfl_paper',
                             visualizer=False,
                             mode='realtime',
                             rates=Rates(physics=rate, control=rate, supervisor=100.0),
                             params_file=str(params_file), processes=processes,
                             rt_priority=rt_priority, pin_cpus=bool(rt_priority) and processes,
                             namespace=namespace)
        probe = run_suite(config, duration=seconds + settle, record=record)
    timing = probe.plant_loop_timing()
    if record:
        result = probe.result()
        timing['metrics'] = tracking_metrics(result.t, result.q, result.q_ref, result.tau)
    return timing


def lockstep_wall(record, duration=None):
    """
    Return wall seconds of the Table 4 LQR-FL run through the graph at 1 kHz.

    ``record``: with the probe recording every state and reference (what ``lqrfl demo``
    does), or listening to ``/clock`` only (the suite alone).
    """
    scenario = get_scenario('table4')
    config = SuiteConfig(scenario=scenario, controller='lqrfl_paper', mode='lockstep',
                         visualizer=False,
                         rates=Rates(physics=1000.0, control=1000.0, supervisor=100.0))
    start = time.perf_counter()
    probe = run_suite(config, duration=duration or scenario.duration, record=record)
    total = time.perf_counter() - start
    return {'total_wall_s': total, 'loop_wall_s': probe.loop_wall_seconds(),
            'simulated_s': probe.elapsed()}


def main(argv=None):
    """Run one recording suite at 1 kHz; print its loop timing as JSON."""
    parser = argparse.ArgumentParser(prog='python -m lqrfl_ros.bench.ros_loop',
                                     description=main.__doc__)
    parser.add_argument('--seconds', type=float, required=True,
                        help='plant seconds the figures cover')
    parser.add_argument('--settle', type=float, default=0.0,
                        help='seconds run before them (default: %(default)s)')
    parser.add_argument('--namespace', default='', help="the suite's namespace")
    args = parser.parse_args(argv)
    timing = realtime_loop(1000.0, False, args.seconds, namespace=args.namespace, record=True,
                           settle=args.settle)
    print(json.dumps(timing))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
