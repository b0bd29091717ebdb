"""``lqrfl bench`` runs and reports what it measured; no timing is asserted (a loaded CI)."""

import json

from lqrfl_ros.bench.measure import FIGURE_KEYS, median_run, selected_steps, UnknownFigure
from lqrfl_ros.bench.offline import offline_speed
from lqrfl_ros.bench.table import CELLS, loop_row, TARGETS
from lqrfl_ros.cli.main import main
import pytest


def test_offline_fast_and_reference_loops_agree():
    offline = offline_speed(reference_horizon=0.02, repeats=1)
    # solve_ivp at rtol 1e-9 against RK4 at 1 ms, same supervisor and gains to ~1e-8.
    assert offline['agreement_rad'] < 1e-6
    assert len(offline['result'].t) == 10001
    assert offline['wall_s'] > 0.0 and offline['reference_ms_per_step'] > 0.0


@pytest.mark.slow
def test_bench_without_ros_writes_every_offline_key(tmp_path, capsys):
    path = tmp_path / 'bench.json'
    # Small batches, short runs and a small campaign: the keys, not the figures.
    assert main(['bench', '--skip-ros', '--json', str(path), '--reference-seconds', '0.02',
                 '--offline-repeats', '1', '--skfuzzy-calls', '10',
                 '--batch-sizes', '20', '40',
                 '--batch-seconds', '0.2', '--rss-samples', '30', '--rss-seconds', '0.1',
                 '--tune-seconds', '0.1']) == 0
    figures = json.loads(path.read_text())
    for key in ('fuzzy_speedup', 'gain_update_ms_median', 'offline_realtime_factor',
                'offline_speedup_vs_reference', 'batch_rollout_steps_per_s',
                'batch_speedup_vs_scalar', 'robustness_peak_rss_mb', 'tune_trials_per_min',
                'batch_built_rollout_steps_per_s', 'batch_vs_mujoco'):
        assert figures[key] > 0.0, key
    assert figures['details']['mujoco']['count'] == figures['details']['batch']['best_count']
    assert figures['details']['batch_built']['scenario'] == 'real_motors'
    # The batched and the scalar evaluation of the same trials agree to rounding.
    assert figures['details']['tune']['max_relative_difference'] < 1e-9
    assert figures['details']['batch']['best_count'] in (20, 40)
    assert figures['details']['robustness_rss']['samples'] == 30
    assert figures['details']['fuzzy']['max_abs_difference'] < 1e-6
    assert figures['details']['gain']['max_relative_error'] < 1e-6
    assert 'cores' in figures['machine']
    table = capsys.readouterr().out
    for key in ('fuzzy_speedup', 'offline_realtime_factor', 'batch_rollout_steps_per_s',
                'batch_speedup_vs_scalar', 'robustness_peak_rss_mb', 'tune_trials_per_min',
                'batch_vs_mujoco'):
        assert f'| {key} |' in table and TARGETS[key] in table


def test_bench_refuses_runs_no_longer_than_the_warm_up(capsys):
    assert main(['bench', '--seconds', '1']) == 2
    error = capsys.readouterr().err
    assert error.count('\n') == 1 and 'warm-up' in error, error


def test_loop_rows_name_the_realtime_settings_and_the_baseline():
    stats = {'served_pct': 99.7, 'latency_p50_ms': 0.4, 'latency_p99_ms': 0.8}
    plain = {'served_pct': 97.0, 'latency_p50_ms': 0.45, 'latency_p99_ms': 1.1}
    measured, baseline = loop_row({**stats, 'rt_priority': 50, 'pinned_cpus': True,
                                   'cpu_latency_us': 0, 'runs': 3}, plain, stats)
    assert measured == ('99.70 % served, p50 0.400 ms, p99 0.800 ms (median of 3 runs, CPU '
                        'wake-up latency 0 us, SCHED_FIFO 50, plant and controller pinned; '
                        'without: 97.00 % served, p50 0.450 ms, p99 1.100 ms)')
    assert baseline.startswith('bare rclpy: 99.70 % served')
    measured, _ = loop_row({**stats, 'rt_priority': 0, 'pinned_cpus': False,
                            'cpu_latency_us': 5, 'runs': 3}, plain, stats)
    assert measured.endswith('(median of 3 runs, CPU wake-up latency 5 us; without: 97.00 % '
                             'served, p50 0.450 ms, p99 1.100 ms)')
    measured, _ = loop_row({**plain, 'rt_priority': 0, 'pinned_cpus': False,
                            'cpu_latency_us': None, 'runs': 1}, None,
                           {'served_pct': 0.0, 'latency_p50_ms': None, 'latency_p99_ms': None})
    assert measured.endswith('(one run, normal scheduling)')


def test_every_figure_has_a_target_and_a_row():
    assert set(TARGETS) == set(FIGURE_KEYS) == set(CELLS)


def test_a_figure_selected_brings_the_steps_whose_results_it_uses():
    assert selected_steps(['gain_update_ms_median']) == ['offline', 'gain']
    assert selected_steps(['batch_vs_mujoco', 'fuzzy_speedup']) == ['fuzzy', 'batch', 'mujoco']
    assert selected_steps(['suite_cpu_cores_1khz', 'fleet_1khz'], skip_ros=True) == []
    everything = selected_steps()
    assert everything[:2] == ['fuzzy', 'offline'] and everything[-2:] == ['suite_cpu', 'fleet']
    with pytest.raises(UnknownFigure, match='no such figure: served'):
        selected_steps(['served'])


def test_median_run_is_the_middle_served_share():
    runs = [{'served_pct': value} for value in (99.6, 93.5, 99.8)]
    assert median_run(runs)['served_pct'] == 99.6
    assert median_run(runs[:2])['served_pct'] == 93.5
    assert median_run(runs[:1])['served_pct'] == 99.6


@pytest.mark.ros
@pytest.mark.slow
def test_bench_measures_the_processor_time_of_a_suite_and_a_fleet(tmp_path):
    path = tmp_path / 'bench.json'
    # Short runs: the keys and their consistency, not the figures.
    assert main(['bench', '--only', 'suite_cpu_cores_1khz', 'fleet_1khz', '--json', str(path),
                 '--cpu-seconds', '3', '5', '--seconds', '2', '--fleet-size', '2']) == 0
    report = json.loads(path.read_text())
    suite, bare = report['details']['suite_cpu'], report['details']['suite_cpu_bare_rclpy']
    for figure in (suite, bare):
        assert figure['seconds'] == [3.0, 5.0]
        # The longer run costs more; the difference over 2 s of loop is the figure, and no
        # loop of two cores takes more than two.
        assert figure['cpu_s'][1] > figure['cpu_s'][0] > 0.0
        assert figure['cpu_cores'] == pytest.approx(
            (figure['cpu_s'][1] - figure['cpu_s'][0]) / 2.0, rel=1e-12)
        assert 0.0 < figure['cpu_cores'] < 2.0 and figure['cpu_ms_per_state'] > 0.0
    assert report['suite_cpu_cores_1khz'] == suite['cpu_cores']
    # The suite's runs recorded every state and rebuilt the metrics from them. (A run this
    # short may end before its plant's first report of its timing, on a loaded machine.)
    for run in suite['runs']:
        assert run['metrics']['rms_error_deg_overall'] >= 0.0, run
    fleet = report['fleet_1khz']
    runs = report['details']['fleet_runs']
    assert fleet['suites'] == 2 and [run['namespace'] for run in runs] == ['/fleet_0', '/fleet_1']
    assert fleet['served_pct'] == [run['served_pct'] for run in runs]
    assert fleet['served_pct_min'] == min(fleet['served_pct'])  # every plant reported
    assert fleet['states'] == [run['states'] for run in runs]
    # Each suite's plant counted its own states, at 1 kHz over the last 2 s of its loop.
    assert all(0 < run['states'] <= 2000 and 0.0 <= run['served_pct'] <= 100.0 for run in runs)
    assert set(report) == {'suite_cpu_cores_1khz', 'fleet_1khz', 'details', 'machine'}
