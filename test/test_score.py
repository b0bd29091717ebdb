"""``lqrfl score``: the pass rule and scores, levels, workers, outputs, refusals."""

import json

from lqrfl_ros.analysis.headline import score_render, score_summary
from lqrfl_ros.analysis.robustness.metrics import metric_columns, offline_metrics
from lqrfl_ros.analysis.score.config import load_score, score_from_dict
from lqrfl_ros.analysis.score.levels import rollout_inputs, rollout_seed, rollouts
from lqrfl_ros.analysis.score.realtime import run_realtime, unmeasured_row
from lqrfl_ros.analysis.score.report import all_scores, level_rows, realtime_lines
from lqrfl_ros.analysis.score.run import BatchResult, run_score
from lqrfl_ros.analysis.score.scores import (category_score, controller_scores, leaderboard,
                                             level_passes, overall_score)
from lqrfl_ros.cli.main import main
from lqrfl_ros.core.control.registry import CONTROLLER_NAMES, make_controller
from lqrfl_ros.core.sim.simulation import simulate
import numpy as np
import pytest
import yaml

# Small and quick, on the paper's horizontal arm (no gravity: the paper's LQR holds it):
# 1.5 s runs, three levels per category, three repetitions of the noisy ones.
TINY = {
    'scenario': 'table4',
    'references': {
        'step': {'trajectory': {'type': 'step', 'q_target_deg': [75.0, 45.0]},
                 'duration': 1.5},
        'circle': {'trajectory': {'type': 'circle', 'center': [0.3, 0.3], 'radius': 0.1,
                                  'period': 4.0}, 'duration': 1.0}},
    # A PD of tiny gains cannot reach the target: it must fail where the LQR succeeds.
    'controllers': ['lqr_paper', {'controller': 'pd', 'kp': [0.01, 0.01],
                                  'kd': [0.01, 0.01], 'label': 'pd_weak'}],
    'seed': 5,
    'rates': {'physics': 1000.0, 'control': 500.0, 'supervisor': 100.0},
    'success': {'final_error_deg': 10.0},
    'categories': {
        'model_inaccuracy': {'levels': 3, 'parameters': {'m1': [0.5, 1.5], 'iz2': [0.5, 1.5]}},
        'velocity_noise': {'range': [0.0, 0.5], 'levels': 3, 'repetitions': 3},
        'torque_noise': {'range': [0.0, 1.0], 'levels': 3, 'repetitions': 3},
        'torque_response': {'range': [0.0, 40.0], 'levels': 3},
        'time_delay': {'range': [0.0, 40.0], 'levels': 3},
        'perturbation': {'range': [0.0, 3.0], 'levels': 3, 'repetitions': 3,
                         'duration': 0.1, 'start': [0.2, 0.5]}},
}


def write_config(tmp_path, data, name='score.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def columns_text(results):
    """Return every rollout's metrics as text, where NaN equals NaN."""
    return {key: {name: repr(values.tolist()) for name, values in result.columns.items()}
            for key, result in results.items()}


@pytest.fixture(scope='module')
def config():
    return score_from_dict(TINY, source='tiny')


@pytest.fixture(scope='module')
def in_process(config):
    return run_score(config, workers=1)


@pytest.mark.parametrize('successes, passes', [
    ([True], True), ([False], False), ([True, False], False), ([True, True, False], True),
    ([False, True, False], False), ([True, False, True, False, True], True),
    ([True, True, False, False], False)])
def test_a_level_passes_with_more_than_half_of_its_repetitions(successes, passes):
    assert level_passes(successes) is passes


def test_the_scores_are_shares_of_levels_and_their_mean():
    assert category_score([True, False, False, True]) == 0.5
    assert category_score([True] * 3 + [False] * 18) == pytest.approx(1.0 / 7.0, abs=1e-15)
    assert overall_score({'a': 1.0, 'b': 0.25, 'c': 0.5}) == pytest.approx(
        7.0 / 12.0, abs=1e-15)
    board = leaderboard(['delay'], {'b': {'delay': 0.5, 'overall': 0.5},
                                    'a': {'delay': 0.5, 'overall': 0.5},
                                    'c': {'delay': 1.0, 'overall': 1.0}})
    assert [line.split(' | ')[:2] for line in board[2:]] == [
        ['| 1', '`c`'], ['| 2', '`a`'], ['| 2', '`b`']]
    rows = [{'category': 'delay', 'success': flag} for flag in (True, True, False, False)] + [
        {'category': 'noise', 'success': flag} for flag in (True, False, False)]
    assert controller_scores(rows, ['delay', 'noise']) == pytest.approx(
        {'delay': 0.5, 'noise': 1.0 / 3.0, 'overall': 5.0 / 12.0}, abs=1e-15)
    for empty in ([], [[True]]):
        with pytest.raises(ValueError, match='give one'):
            level_passes(empty)


def test_a_repetition_succeeds_on_every_reference_and_a_level_by_majority(config):
    """Made-up verdicts, counted by hand: the rows and scores follow the rule."""
    count = len(rollouts(config))
    # On the step every rollout succeeds; on the circle only even-numbered ones.
    step = np.ones(count, dtype=bool)
    circle = np.arange(count) % 2 == 0
    results = {}
    for j in range(2):
        for i, success in enumerate((step, circle)):
            results[(j, i)] = BatchResult(None, {'final_error_deg': np.zeros(count)},
                                          [None] * count, np.zeros(count, dtype=bool),
                                          success if j == 0 else np.zeros(count, dtype=bool))
    rows = level_rows(config, results)
    mine = [row for row in rows if row['controller'] == 'lqr_paper']
    # model_inaccuracy: 6 levels of one repetition at rollouts 0..5, the even ones pass.
    model = [row['success'] for row in mine if row['category'] == 'model_inaccuracy']
    assert model == [True, False, True, False, True, False]
    # velocity_noise: rollouts 6..14 in threes: (6, 7, 8) has 2 even, (9, 10, 11) 1,
    # (12, 13, 14) 2.
    noise = [(row['successes'], row['success']) for row in mine
             if row['category'] == 'velocity_noise']
    assert noise == [(2, True), (1, False), (2, True)]
    scores = all_scores(config, rows)
    assert scores['lqr_paper']['model_inaccuracy'] == 0.5
    assert scores['lqr_paper']['velocity_noise'] == pytest.approx(2.0 / 3.0, abs=1e-15)
    assert scores['pd_weak'] == dict.fromkeys(scores['pd_weak'], 0.0)


def test_same_numbers_on_one_or_two_workers(config, in_process):
    assert columns_text(run_score(config, workers=2)) == columns_text(in_process)


def test_a_rollout_seed_is_its_place_alone_and_every_controller_sees_it(config):
    every = rollouts(config)
    seeds = [rollout_seed(config, rollout) for rollout in every]
    assert len(set(seeds)) == len(seeds)
    assert rollout_seed(config.select(seed=6), every[0]) != seeds[0]
    # The same rollout in a file of other controllers and categories: the same seed.
    other = score_from_dict({**TINY, 'controllers': ['pd'], 'categories': {
        'perturbation': TINY['categories']['perturbation']}})
    pulses = rollouts(other)
    assert [rollout_seed(other, rollout) for rollout in pulses] == [
        seed for rollout, seed in zip(every, seeds) if rollout.level.category == 'perturbation']
    inputs = [rollout_inputs(config, config.references[0], rollout) for rollout in every]
    pulsed = [sample.disturbance for sample in inputs if sample.disturbance is not None]
    assert [abs(pulse.torque[0]) for pulse in pulsed] == [0.0] * 3 + [1.5] * 3 + [3.0] * 3
    assert all(0.2 <= pulse.start <= 0.5 and pulse.duration == 0.1 for pulse in pulsed)
    delays = [sample.drive.delay_steps for rollout, sample in zip(every, inputs)
              if rollout.level.category == 'time_delay']
    assert delays == [0, 20, 40]
    # The controller's model stays the nominal arm: only the plant changes.
    heavy = next(sample for rollout, sample in zip(every, inputs)
                 if rollout.level.parameter == 'm1' and rollout.level.value == 1.5)
    assert heavy.plant.m1 == pytest.approx(1.5 * config.references[0].arm_params(
        config.model_params).m1, rel=1e-15)


def test_a_batched_rollout_follows_the_scalar_loop_of_its_inputs(config, in_process):
    """The pulse level of 3 N m, second repetition, of LQR on the step, run by simulate."""
    every = rollouts(config)
    k = next(k for k, rollout in enumerate(every) if rollout.level.category == 'perturbation'
             and rollout.level.value == 3.0 and rollout.repetition == 1)
    scenario = config.references[0]
    sample = rollout_inputs(config, scenario, every[k])
    model = scenario.arm_params(config.model_params)
    reference = scenario.reference(model)
    controller, tuner = make_controller('lqr_paper', model)
    run = simulate(sample.plant, reference, controller, scenario.duration, rates=config.rates,
                   tuner=tuner, x0=scenario.initial_state_for(reference),
                   tau_max=config.tau_max, disturbance=sample.disturbance,
                   noise_std=np.array(sample.noise_std), seed=sample.seed, drive=sample.drive)
    scalar = metric_columns(offline_metrics(run, reference, config.tau_max), True)
    for key in ('final_error_deg', 'max_error_deg', 'itae', 'saturation_pct'):
        assert in_process[(0, 0)].columns[key][k] == pytest.approx(float(scalar[key]),
                                                                   rel=1e-9, abs=1e-12), key


def test_a_controller_that_cannot_reach_the_target_scores_lower(config, in_process):
    rows = level_rows(config, in_process)
    scores = all_scores(config, rows)

    def nominal(label, category):
        return next(row for row in rows if row['controller'] == label
                    and row['category'] == category and row['value'] == 0.0)
    # At the level that changes nothing the LQR reaches the target and the weak PD does not.
    for category in ('velocity_noise', 'torque_noise', 'perturbation'):
        assert nominal('lqr_paper', category)['success'], category
        assert not nominal('pd_weak', category)['success'], category
        assert nominal('pd_weak', category)['by_reference']['step']['final_error_deg'][0] > 10.0
    assert scores['pd_weak']['overall'] == 0.0 < scores['lqr_paper']['overall']


def test_command_line_outputs(tmp_path, capsys):
    config = write_config(tmp_path, TINY)
    out = tmp_path / 'new' / 'nested'
    assert main(['score', '--config', str(config), '--out', str(out), '--workers', '1',
                 '--controllers', 'pd_weak', 'lqr_paper', '--quiet']) == 0
    printed = capsys.readouterr().out
    assert '2 controllers x 2 references x 39 rollouts = 156 runs' in printed
    data = json.loads((out / 'results.json').read_text())
    assert set(data['scores']) == {'pd_weak', 'lqr_paper'}
    categories = list(TINY['categories'])
    for scores in data['scores'].values():
        assert list(scores) == categories + ['overall']
    assert len(data['rows']) == 2 * 21
    for row in data['rows']:
        assert {'controller', 'category', 'level', 'value', 'success'} <= set(row)
    assert data['realtime'] == []
    report = (out / 'report.md').read_text()
    for text in ('## Leaderboard', '| 1 | `lqr_paper` |', '## Success', 'more than half'):
        assert text in report, text
    for name in categories + ['summary']:
        assert (out / 'plots' / f'{name}.png').stat().st_size > 1000, name
    # The headline of lqrfl results: the same leaderboard, from results.json alone.
    block = score_render(score_summary(data))
    assert 'final error within 10 deg' in ' '.join(block.split())
    assert block.count('\n| ') == 3 and '| 1 | `lqr_paper` |' in block
    assert block.index('| 1 | `lqr_paper` |') == block.index('| 1 |')


@pytest.mark.ros
def test_the_realtime_level_is_the_arm_delay_and_the_latency_the_suite_measured():
    """The PD on the step through the node suite in realtime: what the row holds."""
    # The plant reports its loop timing on /diagnostics once a second, and the probe hears
    # it once discovery has matched them: a run of seconds, as the default file's.
    step = {'trajectory': TINY['references']['step']['trajectory'], 'duration': 6.0}
    config = score_from_dict({**TINY, 'scenario': 'real_motors', 'controllers': ['pd'],
                              'references': {'step': step},
                              'realtime': {'controllers': ['pd'], 'reference': 'step'}})
    [row] = run_realtime(config, report=lambda line: None)
    assert row['controller'] == 'pd' and row['level'] == 'realtime'
    # real_motors reads the arm 2 physics steps late, at 1 kHz.
    assert row['modelled_delay_ms'] == 2.0
    assert row['latency_p50_ms'] > 0.0 and 0.0 < row['served_pct'] <= 100.0
    assert row['value'] == row['modelled_delay_ms'] + row['latency_p50_ms']
    assert row['success'] is (row['final_error_deg'] <= 10.0 and not row['unstable']
                              and row['saturation_pct'] <= 10.0)
    assert row['error'] is None


def test_a_realtime_run_the_suite_refused_is_reported_with_its_reason(config):
    """The suite refuses a run (another plant in its namespace): the row says why."""
    reason = "another plant_sim publishes in namespace '/'"
    row = unmeasured_row(config, 'pd_weak', reason)
    assert row['value'] is None and row['success'] is None and row['error'] == reason
    [line] = realtime_lines([row])[2:]
    assert line.startswith('| `pd_weak` | step | n/a |') and line.endswith(
        f'| not measured: {reason} |')


def test_the_default_file_scores_every_registry_controller_on_the_real_motors_arm():
    config = load_score()
    # Every registry controller as it is, then the gravity-compensated LQR designs.
    plain = [spec.name for spec in config.controllers if not spec.options]
    assert sorted(plain) == sorted(CONTROLLER_NAMES)
    compensated = [spec for spec in config.controllers if spec.options]
    assert [(spec.name, spec.options) for spec in compensated] == [
        (name, {'gravity_compensation': True}) for name in ('lqr_exact', 'lqrfl_exact')]
    assert config.scenario.name == 'real_motors'
    assert [category.name for category in config.categories] == list(TINY['categories'])
    assert {len({level.index for level in category.levels}) for category in
            config.categories} == {21}
    delays = next(c for c in config.categories if c.name == 'time_delay').levels
    assert [level.value for level in delays] == pytest.approx(
        [2.0 * k for k in range(21)], abs=1e-12)


def with_category(name, **spec):
    return {**TINY, 'categories': {**TINY['categories'], name: {
        **TINY['categories'][name], **spec}}}


@pytest.mark.parametrize('data, arguments, message', [
    ({**TINY, 'categories': {'latency': {'range': [0, 1]}}}, [], "got ['latency']"),
    (with_category('time_delay', range=[0.0, 3.0], levels=3), [],
     'the delay 1.5 ms is not a whole number of physics steps'),
    (with_category('model_inaccuracy', parameters={'l1': [0.9, 1.1]}), [],
     'categories.model_inaccuracy.parameters: give some of'),
    # The real-motors arm's Coulomb friction, tripled, is too stiff for RK4 at 1 kHz.
    ({**with_category('model_inaccuracy', parameters={'fc2': [0.0, 3.0]}),
      'scenario': 'real_motors'}, [], 'categories.model_inaccuracy.parameters.fc2: at x 3,'),
    (with_category('velocity_noise', range=[0.5, 0.0]), [], 'categories.velocity_noise.range'),
    (with_category('perturbation', start=[0.2, 0.95]), [], 'must end before the circle'),
    (with_category('torque_noise', repetitions=0), [], 'categories.torque_noise.repetitions'),
    ({**TINY, 'realtime': {'controllers': ['pd_weak']}}, [], 'realtime.controllers: pd_weak'),
    ({**TINY, 'success': {'final_error_deg': -1.0}}, [], 'success.final_error_deg'),
    ({**TINY, 'references': {}}, [], 'references must name at least one'),
    (TINY, ['--controllers', 'nope'], "--controllers: unknown controller 'nope'"),
])
def test_a_bad_score_file_or_selection_is_refused_in_one_line(tmp_path, capsys, data,
                                                              arguments, message):
    config = write_config(tmp_path, data)
    code = main(['score', '--config', str(config), '--out', str(tmp_path / 'out'),
                 '--no-realtime', '--quiet'] + arguments)
    error = capsys.readouterr().err
    assert code == 2
    assert error.count('\n') == 1 and error.startswith('lqrfl score: error: '), error
    assert message in error, error
