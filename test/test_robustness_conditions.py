"""``lqrfl robustness --by/--bins/--pair``: strata and paired comparisons, their refusals."""

import csv
import json

from lqrfl_ros.analysis.robustness.campaign import campaign_from_dict
from lqrfl_ros.analysis.robustness.chunks import plan, relative_cost
from lqrfl_ros.analysis.robustness.errors import RobustnessError
from lqrfl_ros.analysis.strata import paired_difference
from lqrfl_ros.cli.main import main
import numpy as np
import pytest
from test_robustness import assert_refused, write_config

# 12 arms of 0.3 s on the Table 4 step: LQR-FL against LQR on its mean weights.
SMALL = {
    'samples': 12, 'seed': 5, 'chunk_size': 12, 'overlay_samples': 2,
    'scenarios': ['table4'], 'controllers': ['lqrfl_paper', 'lqr_flmean', 'pd'],
    'rates': {'physics': 1000.0, 'control': 500.0, 'supervisor': 100.0},
    'max_duration': 0.3,
    'uncertain': {'m1': '+/- 20 %', 'payload': [0.0, 0.2],
                  'noise_q_deg': {'uniform': [0.0, 0.2]}},
    'success': {'final_error_deg': 90.0},
}
STRATA_FIELDS = {'param', 'value', 'bin', 'scenario', 'controller', 'n', 'itae_median',
                 'itae_p95', 'control_energy_median', 'success_pct'}
PAIR_FIELDS = {'a', 'b', 'scenario', 'param', 'value', 'bin', 'n', 'metric',
               'median_rel_diff_pct', 'ci95', 'p_wilcoxon', 'p_holm'}


def test_strata_and_pairs_in_results_json_and_report(tmp_path, capsys):
    config = write_config(tmp_path, SMALL)
    out = tmp_path / 'out'
    assert main(['robustness', '--config', str(config), '--out', str(out), '--workers', '1',
                 '--quiet', '--by', 'payload', 'm1', '--bins', '2',
                 '--pair', 'lqrfl_paper', 'lqr_flmean', '--pair', 'pd', 'lqr_flmean']) == 0
    printed = capsys.readouterr().out
    assert 'lqrfl_paper vs lqr_flmean payload = 0.2: n ' in printed
    results = json.loads((out / 'results.json').read_text())
    assert results['compare'] == {'by': ['payload', 'm1'], 'bins': 2,
                                  'pairs': [['lqrfl_paper', 'lqr_flmean'],
                                            ['pd', 'lqr_flmean']],
                                  'metrics': ['itae', 'control_energy']}
    strata, pairs = results['strata'], results['pairs']
    assert all(set(row) == STRATA_FIELDS for row in strata)
    assert all(set(row) == PAIR_FIELDS for row in pairs)
    # Whole campaign, payload 0 and 0.2 by value, m1 in 2 quantile bins; x 3 controllers.
    assert len(strata) == 5 * 3
    payload = [row for row in strata if row['param'] == 'payload']
    assert {row['value'] for row in payload} == {0.0, 0.2}
    assert all(row['bin'] is None for row in payload)
    m1 = [row for row in strata if row['param'] == 'm1' and row['controller'] == 'pd']
    assert [row['value'] for row in m1] == [None, None]
    assert m1[0]['bin'][1] == m1[1]['bin'][0] and m1[0]['bin'][0] < m1[1]['bin'][1]
    # Every arm is in one stratum of each parameter.
    assert sum(row['n'] for row in payload if row['controller'] == 'pd') == 12
    assert sum(row['n'] for row in m1) == 12
    # 2 pairs x 2 metrics x 5 strata of the one scenario.
    assert len(pairs) == 2 * 2 * 5
    for row in pairs:
        assert row['p_holm'] >= row['p_wilcoxon'] - 1e-15
        assert row['ci95'][0] <= row['median_rel_diff_pct'] <= row['ci95'][1]
    # The whole-campaign row of a pair from the per-sample metrics of samples.csv.
    with open(out / 'samples.csv') as stream:
        rows = list(csv.DictReader(stream))
    itae = {name: np.array([float(row['itae']) for row in rows if row['controller'] == name])
            for name in ('lqrfl_paper', 'lqr_flmean')}
    expected = paired_difference(itae['lqrfl_paper'], itae['lqr_flmean'])
    (whole,) = [row for row in pairs if row['a'] == 'lqrfl_paper' and row['param'] is None
                and row['metric'] == 'itae']
    assert whole['n'] == expected['n'] == 12
    assert whole['median_rel_diff_pct'] == pytest.approx(expected['median_rel_diff_pct'],
                                                         rel=1e-9)
    assert whole['p_wilcoxon'] == pytest.approx(expected['p_wilcoxon'], rel=1e-9)
    # Holm within one family (pair and metric) of 5 rows: at most 5 times the raw p.
    family = [row for row in pairs if row['a'] == 'lqrfl_paper' and row['metric'] == 'itae']
    smallest = min(family, key=lambda row: row['p_wilcoxon'])
    assert smallest['p_holm'] == pytest.approx(min(1.0, 5 * smallest['p_wilcoxon']),
                                               rel=1e-12)
    report = (out / 'report.md').read_text()
    for text in ('## By condition', '### Median ITAE (rad s^2) and success per stratum',
                 '| scenario | stratum | n | lqrfl_paper | lqr_flmean | pd |',
                 '### lqrfl_paper (A) against lqr_flmean (B)',
                 '### pd (A) against lqr_flmean (B)', '| table4 | payload = 0.2 |',
                 '| table4 | m1 in [', '| table4 | all | 12 |', 'Holm p'):
        assert text in report, text


def test_the_campaign_files_compare_is_the_default_and_the_command_line_overrides_it(
        tmp_path):
    data = dict(SMALL, compare={'by': ['noise_q_deg'], 'bins': 3,
                                'pairs': [['lqrfl_paper', 'lqr_flmean']]})
    campaign = campaign_from_dict(data)
    assert campaign.compare.by == ('noise_q_deg',) and campaign.compare.bins == 3
    assert campaign.compared(by=['payload']).compare.by == ('payload',)
    assert campaign.compared(pairs=[['pd', 'lqrfl_paper']]).compare.pairs == (
        ('pd', 'lqrfl_paper'),)
    twice = campaign.compared(by=['m1', 'm1'], pairs=[['pd', 'lqr_flmean']] * 2).compare
    assert twice.by == ('m1',) and twice.pairs == (('pd', 'lqr_flmean'),)
    # Selecting controllers keeps only the file's pairs of controllers still run.
    assert campaign.select(controllers=['lqrfl_paper', 'pd']).compare.pairs == ()


@pytest.mark.parametrize('arguments, message', [
    (['--by', 'l1'], '--by l1: not a sampled parameter of this campaign; its uncertain '
                     "parameters are ['m1', 'payload', 'noise_q_deg']"),
    (['--by', 'payload', 'mass'], '--by mass: not a sampled parameter'),
    (['--pair', 'lqrfl_paper', 'lqr_paper'], '--pair lqrfl_paper lqr_paper: this campaign '
                                             "does not run 'lqr_paper'"),
    (['--pair', 'pd', 'pd'], 'compare two different controllers'),
    (['--bins', '1'], '--bins must be an integer >= 2, got 1'),
    (['--bins', '-3', '--by', 'm1'], '--bins must be an integer >= 2, got -3'),
])
def test_bad_comparisons_are_one_line_and_exit_2_before_any_rollout(
        tmp_path, capsys, monkeypatch, arguments, message):
    def no_rollout(*args, **kwargs):
        raise AssertionError('a rollout ran')
    monkeypatch.setattr('lqrfl_ros.cli.robustness.run_campaign', no_rollout)
    assert_refused(tmp_path, capsys, SMALL, arguments, message)


@pytest.mark.parametrize('compare, message', [
    ({'by': ['l2']}, 'compare.by l2: not a sampled parameter'),
    ({'pairs': [['lqrfl_paper', 'computed_torque']]},
     "compare.pair lqrfl_paper computed_torque: this campaign does not run 'computed_torque'"),
    ({'bins': 1}, 'compare.bins must be an integer >= 2'),
    ({'pairs': [['lqrfl_paper']]}, 'compare.pairs must be a list of [A, B]'),
    ({'by': 'payload'}, 'compare.by must be a list'),
    ({'strata': 2}, 'compare must be a mapping with some of'),
])
def test_a_bad_compare_in_the_file_is_refused(compare, message):
    with pytest.raises(RobustnessError, match='^' + message.replace('[', r'\[')):
        campaign_from_dict(dict(SMALL, compare=compare))


def test_the_chunk_cost_guess_asks_the_registry():
    assert relative_cost('lqrfl_exact') == relative_cost('lqr_flmean_exact') == 2.0
    assert relative_cost('lqr_paper') == relative_cost('pd') == 1.0
    campaign = campaign_from_dict(dict(SMALL, controllers=['pd', 'lqr_exact']))
    assert [campaign.controllers[chunk.controller].name for chunk in plan(campaign)] == [
        'lqr_exact', 'pd']
