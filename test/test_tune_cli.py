"""
``lqrfl tune`` as a user runs it: kill -9 and resume, bad input, the best parameters.

The best parameters are files the node suite runs exactly as the offline loop does.
"""

import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

from lqrfl_ros.cli.main import main
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.config_paths import config_path
from lqrfl_ros.core.control.registry import make_controller
from lqrfl_ros.core.fuzzy.inference import FuzzyTuner
from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.core.sim.simulation import Rates, simulate_scenario
from lqrfl_ros.suite.bootstrap import run_suite, SuiteConfig
from lqrfl_ros.suite.params_files import ParamsFileError, suite_parameters
from lqrfl_ros.tuning.best import write_best
from lqrfl_ros.tuning.space import candidate, controller_of
from lqrfl_ros.tuning.study import open_storage
import numpy as np
from numpy.testing import assert_allclose
import optuna
import pytest
import yaml

RATES = Rates(physics=1000.0, control=1000.0, supervisor=100.0)
# The node suite in lockstep against the offline loop: the same arithmetic, to rounding.
SUITE_ATOL = 1e-12


def write_config(tmp_path, **overrides):
    """Write a tuning file of a few seconds of work; return its path."""
    data = yaml.safe_load(config_path('tuning/default.yaml').read_text())
    data.update(campaign=str(config_path('robustness/default.yaml')), max_duration=1.0,
                trials=40, batch=4, seeds=[0], controllers=['lqr_paper'],
                training={'scenarios': ['table4'], 'first_sample': 0, 'samples': 2},
                held_out={'scenarios': ['circle'], 'first_sample': 100, 'samples': 4})
    data.update(overrides)
    path = tmp_path / 'tune.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def tune_command(config, out):
    return [sys.executable, '-m', 'lqrfl_ros.cli.main', 'tune', '--config', str(config),
            '--out', str(out), '--workers', '1', '--quiet']


def finished_trials(url, name='lqr_paper-seed0'):
    """Return ``{number: (value, params)}`` of the study's complete trials (empty: none)."""
    try:
        # open_storage: a database being created is waited for, not created a second time.
        study = optuna.load_study(study_name=name, storage=open_storage(url))
    except KeyError:
        return {}
    return {t.number: (t.value, t.params) for t in study.get_trials(deepcopy=False)
            if t.state.name == 'COMPLETE'}


@pytest.mark.slow
def test_kill_9_mid_study_loses_no_completed_trial_and_the_rerun_resumes(tmp_path):
    trials = 24
    config = write_config(tmp_path, trials=trials,
                          held_out={'scenarios': ['circle'], 'first_sample': 100, 'samples': 2})
    out = tmp_path / 'out'
    url = f'sqlite:///{out / "study.db"}'
    process = subprocess.Popen(tune_command(config, out), start_new_session=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300.0
    before = {}
    while len(before) < 4:
        assert process.poll() is None, process.stderr.read().decode()
        assert time.monotonic() < deadline, 'no trial completed in 300 s'
        time.sleep(0.05)
        if (out / 'study.db').exists():
            try:
                before = finished_trials(url)
            except Exception:  # noqa: B902 - the database may be mid-creation
                before = {}
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    process.stderr.close()
    before = finished_trials(url)
    assert 4 <= len(before) < trials, 'the study finished before it could be killed'
    rerun = subprocess.run(tune_command(config, out), capture_output=True, text=True,
                           timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    after = finished_trials(url)
    for number, (value, params) in before.items():
        assert after[number] == (value, params)
    study = optuna.load_study(study_name='lqr_paper-seed0', storage=url)
    reasons = [t.user_attrs.get('fail_reason', '') for t in study.trials
               if t.state.name == 'FAIL']
    interrupted = sum(reason.startswith('interrupted') for reason in reasons)
    assert len(study.trials) - interrupted == trials
    assert not [t for t in study.trials if t.state.name == 'RUNNING']
    report = (out / 'report.md').read_text()
    assert f'| lqr_paper | 0 | {trials} |' in report and f'| {interrupted} |' in report
    assert (out / 'lqr_paper' / 'best.yaml').is_file()


@pytest.mark.parametrize('arguments, message', [
    (['--controller', 'lqr_moon'], "unknown controller 'lqr_moon'"),
    (['--controller', 'lqr_paper', '--rules'], '--rules tunes LQR-FL rule bases'),
    (['--storage', 'sqlite:////nonexistent/dir/study.db'], 'cannot use the storage'),
    (['--batch', '2'], 'population of at least 4'),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, arguments, message):
    config = write_config(tmp_path)
    code = main(['tune', '--config', str(config), '--out', str(tmp_path / 'o'), '--quiet']
                + arguments)
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count('\n') == 1, err


@pytest.mark.parametrize('arguments, message', [
    (['--by', 'moon'], '--by moon: not a sampled parameter of this campaign'),
    (['--by', 'm1', '--bins', '1'], '--bins must be an integer >= 2, got 1'),
])
def test_a_bad_stratum_is_one_line_and_exit_2_before_any_trial(tmp_path, capsys, monkeypatch,
                                                               arguments, message):
    def no_trial(*args, **kwargs):
        raise AssertionError('a trial ran')
    monkeypatch.setattr('lqrfl_ros.cli.tune.run_tuning', no_trial)
    code = main(['tune', '--config', str(write_config(tmp_path)), '--out',
                 str(tmp_path / 'o'), '--quiet'] + arguments)
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count('\n') == 1, err


def test_the_held_out_paired_tests_are_reported_per_stratum(tmp_path, capsys):
    config = write_config(tmp_path, controllers=['lqrfl_paper'], trials=4, max_duration=0.5,
                          held_out={'scenarios': ['circle'], 'first_sample': 100,
                                    'samples': 8})
    out = tmp_path / 'out'
    assert main(['tune', '--config', str(config), '--out', str(out), '--workers', '1',
                 '--quiet', '--by', 'm1', '--bins', '2']) == 0
    assert 'lqrfl_paper          vs lqr_flmean         payload = ' in capsys.readouterr().out
    results = json.loads((out / 'results.json').read_text())
    assert results['compare'] == {'by': ['payload', 'm1'], 'bins': 2, 'metrics': ['cost']}
    pairs = results['pairs']
    assert all(set(row) == {'a', 'b', 'scenario', 'param', 'value', 'bin', 'n', 'metric',
                            'median_rel_diff_pct', 'ci95', 'p_wilcoxon', 'p_holm'}
               for row in pairs)
    assert {(row['a'], row['b']) for row in pairs} == {('lqrfl_paper', 'lqr_flmean')}
    whole = [row for row in pairs if row['param'] is None]
    payload = [row for row in pairs if row['param'] == 'payload']
    m1 = [row for row in pairs if row['param'] == 'm1']
    assert len(whole) == 1 and whole[0]['n'] == 8 and len(m1) == 2
    assert sum(row['n'] for row in payload) == sum(row['n'] for row in m1) == 8
    assert all(row['bin'] is None and row['value'] is not None for row in payload)
    assert all(row['p_holm'] >= row['p_wilcoxon'] - 1e-15 for row in pairs)
    strata = results['strata']
    assert {row['controller'] for row in strata} == {'lqrfl_paper', 'lqr_flmean',
                                                     'lqrfl_paper tuned'}
    assert all(set(row) == {'param', 'value', 'bin', 'scenario', 'controller', 'n',
                            'cost_median', 'cost_p95'} for row in strata)
    report = (out / 'report.md').read_text()
    assert '| circle | all | lqrfl_paper | lqr_flmean | 8 |' in report
    assert '| circle | m1 in [' in report and 'Holm p' in report


def test_bad_bounds_in_the_file_exit_2(tmp_path, capsys):
    data = yaml.safe_load(config_path('tuning/default.yaml').read_text())
    data['bounds']['lqr']['r'] = [10.0, 1.0]
    data['campaign'] = str(config_path('robustness/default.yaml'))
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    assert main(['tune', '--config', str(path), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert 'bounds.lqr.r needs low < high' in err and str(path) in err


@pytest.mark.parametrize('group, key, value, message', [
    ('bounds', 'lqr', {'q1': [0.01, math.inf]}, 'bounds.lqr.q1 needs finite values'),
    ('bounds', 'ratio', [1.01, math.inf], 'bounds.ratio needs finite values'),
    ('bounds', 'pd', {'kd1': [math.nan, 1.0]}, 'bounds.pd.kd1 needs finite values'),
    ('cost', 'itae', math.nan, 'cost.itae is a finite weight >= 0, got nan'),
    ('cost', 'control_energy', math.inf, 'cost.control_energy is a finite weight'),
])
def test_non_finite_numbers_in_the_file_are_one_line_and_exit_2(tmp_path, capsys, group, key,
                                                                value, message):
    data = yaml.safe_load(config_path('tuning/default.yaml').read_text())
    data['campaign'] = str(config_path('robustness/default.yaml'))
    if isinstance(value, dict):
        data[group][key].update(value)
    else:
        data[group][key] = value
    path = tmp_path / 'bad.yaml'
    # YAML's own .inf and .nan, as a user writes them.
    path.write_text(yaml.safe_dump(data))
    assert '.inf' in path.read_text() or '.nan' in path.read_text()
    code = main(['tune', '--config', str(path), '--out', str(tmp_path / 'o'), '--quiet',
                 '--trials', '1'])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count('\n') == 1, err


def tuned_files(tmp_path, controller, values):
    """Write the best files of ``controller`` (name or entry) at ``values``; (paths, item)."""
    item = candidate(controller, values)
    trial = SimpleNamespace(number=7, value=0.123, values=[0.123])
    return write_best(tmp_path / controller_of(controller).label, controller, trial, 0, 100,
                      item), item


def _compare(ros, offline):
    n = len(ros.t)
    assert n > 100
    assert_allclose(ros.t, offline.t[:n], atol=1e-12, rtol=0)
    assert_allclose(ros.x, offline.x[:n], atol=SUITE_ATOL, rtol=0)
    assert_allclose(ros.tau[:-1], offline.tau[:n - 1], atol=SUITE_ATOL, rtol=0)


@pytest.mark.ros
def test_the_node_suite_runs_a_tuned_lqrfl_rule_base_as_the_offline_loop_does(tmp_path):
    values = {'q1_mid': 20.0, 'q1_ratio': 3.0, 'q2_mid': 8.0, 'q2_ratio': 2.0,
              'q3_mid': 0.3, 'q3_ratio': 4.0, 'q4_mid': 0.1, 'q4_ratio': 2.0,
              'r_mid': 0.05, 'r_ratio': 3.0}
    (best, rules), _ = tuned_files(tmp_path, 'lqrfl_paper', values)
    assert yaml.safe_load(best.read_text())['fuzzy_supervisor']['ros__parameters'][
        'rule_base'] == str(rules.resolve())
    scenario = get_scenario('quintic')
    config = SuiteConfig(scenario=scenario, controller='lqrfl_paper', mode='lockstep',
                         rates=RATES, params_file=str(best), visualizer=False)
    ros = run_suite(config, duration=1.0).result()
    controller, _ = make_controller('lqrfl_paper', ArmParams())
    offline = simulate_scenario(scenario, controller, FuzzyTuner.from_yaml(rules),
                                rates=RATES, tau_max=10.0)
    _compare(ros, offline)
    assert np.nanmin(offline.q_diag[:, 0]) >= 20.0 / 3.0 ** 0.5 - 1e-9
    with pytest.raises(ParamsFileError, match='contradicts'):
        suite_parameters(SuiteConfig(scenario=scenario, controller='lqr_paper',
                                     params_file=str(best)))


@pytest.mark.ros
def test_the_node_suite_runs_tuned_lqr_weights_as_the_offline_loop_does(tmp_path):
    values = {'q1': 40.0, 'q2': 15.0, 'q3': 0.4, 'q4': 0.1, 'r': 0.2}
    (best,), item = tuned_files(tmp_path, 'lqr_paper', values)
    scenario = get_scenario('circle')
    config = SuiteConfig(scenario=scenario, controller='lqr_paper', mode='lockstep',
                         rates=RATES, params_file=str(best), visualizer=False)
    ros = run_suite(config, duration=1.0).result()
    controller, _ = make_controller('lqr_paper', ArmParams(), **item.options)
    _compare(ros, simulate_scenario(scenario, controller, rates=RATES, tau_max=10.0))


@pytest.mark.ros
def test_the_node_suite_runs_tuned_weights_with_a_fixed_option_as_the_offline_loop_does(
        tmp_path):
    values = {'q1': 40.0, 'q2': 15.0, 'q3': 0.4, 'q4': 0.1, 'r': 0.2}
    entry = {'controller': 'lqr_paper', 'feedforward': True, 'label': 'LQR+ff'}
    (best,), item = tuned_files(tmp_path, entry, values)
    assert yaml.safe_load(best.read_text())['lqr_controller']['ros__parameters'][
        'feedforward'] is True
    scenario = get_scenario('circle')
    config = SuiteConfig(scenario=scenario, controller='lqr_paper', mode='lockstep',
                         rates=RATES, params_file=str(best), visualizer=False)
    ros = run_suite(config, duration=1.0).result()
    controller, _ = make_controller('lqr_paper', ArmParams(), feedforward=True,
                                    q_diag=[40.0, 15.0, 0.4, 0.1], r=0.2)
    _compare(ros, simulate_scenario(scenario, controller, rates=RATES, tau_max=10.0))


def test_labelled_entries_name_the_studies_report_rows_pairs_and_best_files(tmp_path):
    config = write_config(tmp_path, trials=4, max_duration=0.5, controllers=[
        {'controller': 'lqrfl_paper', 'feedforward': True, 'label': 'LQR-FL+ff'},
        {'controller': 'lqr_paper', 'feedforward': True, 'label': 'LQR+ff'}])
    out = tmp_path / 'out'
    assert main(['tune', '--config', str(config), '--out', str(out), '--workers', '1',
                 '--quiet']) == 0
    report = (out / 'report.md').read_text()
    assert ('- controllers: LQR-FL+ff (lqrfl_paper, feedforward: true), LQR+ff (lqr_paper, '
            'feedforward: true)') in report
    assert '| LQR-FL+ff | 0 | 4 |' in report and '| LQR+ff | 0 | 4 |' in report
    assert '- lqr_flmean (feedforward: true): LQR on the paper model' in report
    results = json.loads((out / 'results.json').read_text())
    assert results['controllers'] == [
        {'label': 'LQR-FL+ff', 'controller': 'lqrfl_paper', 'feedforward': True},
        {'label': 'LQR+ff', 'controller': 'lqr_paper', 'feedforward': True}]
    assert {(row['a'], row['b']) for row in results['pairs']} == {
        ('LQR-FL+ff', 'lqr_flmean (feedforward: true)'), ('LQR-FL+ff tuned', 'LQR+ff tuned')}
    assert yaml.safe_load((out / 'LQR+ff' / 'best.yaml').read_text())['lqr_controller'][
        'ros__parameters']['feedforward'] is True
    assert (out / 'LQR-FL+ff' / 'rule_base.yaml').is_file()
    storage = open_storage(f'sqlite:///{out / "study.db"}')
    assert sorted(s.study_name for s in optuna.get_all_study_summaries(storage)) == [
        'LQR+ff-seed0', 'LQR-FL+ff-seed0']


def test_a_fixed_option_the_tuning_sets_is_one_line_and_exit_2(tmp_path, capsys):
    config = write_config(tmp_path, controllers=[{'controller': 'lqr_paper', 'r': 0.5}])
    code = main(['tune', '--config', str(config), '--out', str(tmp_path / 'o'), '--quiet'])
    err = capsys.readouterr().err
    assert code == 2 and "['r'] are what its tuning sets" in err and err.count('\n') == 1, err


def test_pd_best_is_an_experiment_controller_entry(tmp_path):
    (path,), item = tuned_files(tmp_path, 'pd', {'kp1': 4.0, 'kp2': 3.0, 'kd1': 0.5,
                                                 'kd2': 0.2})
    entry = yaml.safe_load(path.read_text())[0]
    assert entry == {'controller': 'pd', 'label': 'pd_tuned', **item.options}
    assert Path(path).name == 'controller.yaml'
