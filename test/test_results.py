"""The headline results: every number of README.md's results and doc/ comes from a file."""

import json
from pathlib import Path
import re
import shutil

from lqrfl_ros.analysis.headline import (blocks, generated_files, HeadlineError, HEADLINES,
                                         pair_tables, robustness_render, robustness_summary,
                                         splice, table4_summary)
from lqrfl_ros.cli.main import main
import pytest

REPO = Path(__file__).resolve().parents[1]
# The README sections that report results: outside their generated blocks they state no
# measured number (no decimal, no percentage, no "N x" ratio).
RESULT_SECTIONS = ('Table 4 against the paper',
                   'Is LQR-FL worth it on an arm that is not the model?',
                   'Does the online adaptation help? Equal-budget tuning')
MEASURED = re.compile(r'\d+\.\d+|\d+\s*%|\b\d+(\.\d+)?x\b')


def _sections(text):
    parts = re.split(r'^## (.+)$', text, flags=re.MULTILINE)
    return dict(zip(parts[1::2], parts[2::2]))


def test_every_generated_file_is_what_the_committed_summaries_give():
    files = generated_files(REPO)
    assert REPO / 'README.md' in files
    stale = [str(path) for path, text in files.items() if path.read_text() != text]
    assert not stale, f'run lqrfl results: {stale}'


def test_every_readme_block_has_a_summary_and_every_summary_a_block():
    readme = (REPO / 'README.md').read_text()
    names = set(blocks(readme))
    summaries = {path.stem for path in (REPO / 'doc' / 'results').glob('*.json')}
    assert 'table4' in names
    assert names <= summaries


@pytest.mark.parametrize('section', RESULT_SECTIONS)
def test_the_readme_types_no_measured_number_outside_its_blocks(section):
    body = _sections((REPO / 'README.md').read_text())[section]
    outside = re.sub(r'<!-- results: .*?<!-- /results -->', '', body, flags=re.DOTALL)
    assert blocks(body), f'section {section!r} has no results block'
    assert not MEASURED.findall(outside.replace('Table 4', '')), outside


def test_the_table4_summary_is_the_reproduction():
    from lqrfl_ros.analysis.reproduction import json_metrics, run_table4, table4_metrics
    summary = json.loads((REPO / 'doc' / 'results' / 'table4.json').read_text())
    fresh = table4_summary(json.loads(json.dumps(json_metrics(table4_metrics(run_table4())))))
    # The same run to rounding: a change in the order of float operations moves the last
    # digits, never the rendered ones.
    for label, joints in summary.items():
        for joint, values in joints.items():
            for key, value in values.items():
                # None: a metric the response never reaches (no peak without overshoot).
                expected = value if value is None else pytest.approx(value, rel=1e-9, abs=1e-12)
                assert fresh[label][joint][key] == expected, (label, joint, key)


def _pair(a, b, diff, p, param=None, value=None, bin_=None, scenario='table4'):
    return {'a': a, 'b': b, 'scenario': scenario, 'param': param, 'value': value,
            'bin': bin_, 'n': 10, 'metric': 'itae', 'median_rel_diff_pct': diff,
            'ci95': [diff - 1.0, diff + 1.0], 'p_wilcoxon': p, 'p_holm': p}


def test_a_pair_is_judged_on_its_holm_p_and_the_sign_of_its_difference():
    pairs = [_pair('A', 'B', -3.0, 0.001), _pair('A', 'B', 2.0, 0.01, 'payload', 0.2),
             _pair('A', 'B', -9.0, 0.2, 'm1', None, [1.0, 2.0])]
    text = '\n'.join(pair_tables(pairs, ['table4'], 'ITAE'))
    assert '| all arms | -3.00 [-4.00, -2.00] n=10, A better |' in text
    assert '| payload = 0.2 | +2.00 [+1.00, +3.00] n=10, B better |' in text
    assert '| m1 in [1, 2] | -9.00 [-10.00, -8.00] n=10, no difference |' in text
    assert 'Of 3 comparisons (conditions x scenarios): 1 A better, 1 B better, 1 no ' \
           'difference.' in text


def test_the_robustness_headline_reads_a_campaign_results_file():
    data = {'campaign': {'samples': 4, 'seed': 1, 'scenarios': ['table4'],
                         'controllers': [{'label': 'A'}, {'label': 'B'}]},
            'results': [{'scenario': 'table4', 'controller': label, 'success_pct': 100.0,
                         'metrics': {'itae': {'median': 1.5, 'p95': 2.25}}}
                        for label in ('A', 'B')],
            'pairs': [_pair('A', 'B', -3.0, 0.001),
                      dict(_pair('A', 'B', -3.0, 0.001), metric='control_energy')]}
    text = robustness_render(robustness_summary(data))
    assert '| `A` | 1.5 / 2.25 | 100 % |' in text
    assert text.count('n=10, A better') == 1
    with pytest.raises(HeadlineError, match="no 'results'"):
        robustness_summary({'campaign': data['campaign']})


def test_splice_replaces_one_block_and_refuses_a_missing_one():
    text = 'a\n<!-- results: x -->\nold\n<!-- /results -->\nb\n<!-- results: y -->\n' \
           'keep\n<!-- /results -->\n'
    new = splice(text, 'x', 'new\n')
    assert blocks(new) == {'x': 'new\n', 'y': 'keep\n'}
    with pytest.raises(HeadlineError, match='no <!-- results: z -->'):
        splice(text, 'z', '')


def test_lqrfl_results_writes_and_checks_a_tree(tmp_path, capsys):
    root = tmp_path / 'tree'
    (root / 'doc').mkdir(parents=True)
    shutil.copytree(REPO / 'doc' / 'results', root / 'doc' / 'results')
    (root / 'README.md').write_text('x\n<!-- results: table4 -->\nstale\n<!-- /results -->\n')
    assert main(['results', '--check', '--root', str(root)]) == 1
    assert 'README.md differs from the summaries' in capsys.readouterr().out
    assert main(['results', '--root', str(root)]) == 0
    assert main(['results', '--check', '--root', str(root)]) == 0
    assert blocks((root / 'README.md').read_text())['table4'] == \
        (REPO / 'doc' / 'results' / 'table4.md').read_text()


def test_lqrfl_results_refuses_a_source_that_is_not_json_or_lacks_a_field(tmp_path, capsys):
    bad = tmp_path / 'bad.json'
    bad.write_text('{not json')
    assert main(['results', '--table4', str(bad), '--root', str(tmp_path)]) == 2
    assert 'not JSON' in capsys.readouterr().err
    bad.write_text('{}')
    assert main(['results', '--table4', str(bad), '--root', str(tmp_path)]) == 2
    assert "no 'LQR'" in capsys.readouterr().err
    assert set(HEADLINES) == {'table4', 'robustness', 'tuning', 'tuning_real', 'pareto',
                              'score'}


def test_the_pair_overview_gives_all_arms_and_the_strata_where_each_is_better():
    from lqrfl_ros.analysis.headline import pair_overview
    pairs = [_pair('A', 'B', -3.0, 0.001), _pair('A', 'B', 2.0, 0.01, 'payload', 0.2),
             _pair('A', 'B', -9.0, 0.2, 'payload', 0.0),
             _pair('A', 'B', -4.0, 0.001, 'payload', 0.1)]
    text = '\n'.join(pair_overview(pairs, ['table4'], 'ITAE'))
    assert '| table4 | -3.00 [-4.00, -2.00] n=10, A better | payload = 0.1 | payload = 0.2 |' \
        in text


def test_the_pareto_headline_counts_the_strata_and_says_when_a_point_is_past_the_front():
    from lqrfl_ros.analysis.headline import pareto_by_condition, pareto_render, pareto_summary

    def point(label, verdict, beyond=()):
        return {'label': label, 'verdict': verdict, 'itae': 1.0, 'control_energy': 2.0,
                'hv_front_only': 0.5, 'hv_point_only': 0.0, 'beyond': list(beyond)}
    data = {'pareto': [
        {'scenario': 'table4', 'param': None, 'value': None, 'bin': None, 'front': [{}],
         'points': [point('A', 'dominated'), point('B', 'on_front', ['itae'])]},
        {'scenario': 'table4', 'param': 'payload', 'value': 0.1, 'bin': None, 'front': [{}],
         'points': [point('A', 'dominates_part'), point('B', 'on_front')]}]}
    summary = pareto_summary(data)
    short = pareto_render(summary)
    assert "| table4 | dominated (strata: 1 dominates part) | on front, past the front's " \
           'ITAE end (strata: 1 on front) |' in short
    full = pareto_by_condition(summary)
    assert '| table4 | payload = 0.1 | `A` | 1 | 2 | dominates part | 0.5 | 0 |' in full
    assert 'Of 4 points:' in full
