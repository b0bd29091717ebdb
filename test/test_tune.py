"""
``lqrfl tune`` without ROS: the file, the spaces, the cost, the studies, the statistics.

The batched cost is checked against the scalar loop, the studies in a SQLite database
(resume, sharing, failed and interrupted trials), the statistics against SciPy.
"""

from dataclasses import replace
import math
import re
import socket
import subprocess
import sys
import time

from lqrfl_ros.analysis.robustness.sampling import sample_inputs
from lqrfl_ros.analysis.strata import median_interval, paired_rows, whole
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.config_paths import config_path
from lqrfl_ros.core.control.registry import make_controller
from lqrfl_ros.core.fuzzy.rule_base import parse_rule_base
from lqrfl_ros.core.sim.mean_weights import scenario_mean_weights
from lqrfl_ros.core.sim.metrics import control_energy, itae
from lqrfl_ros.core.sim.simulation import simulate
from lqrfl_ros.tuning.comparison import adaptation_pairs, compare
from lqrfl_ros.tuning.config import load_tuning, sampler_name, tuning_from_dict, TuningError
from lqrfl_ros.tuning.evaluation import evaluate, scalar_evaluation
from lqrfl_ros.tuning.runner import groups, run_tuning
from lqrfl_ros.tuning.space import Candidate, candidate, output_range, search_space
from lqrfl_ros.tuning.study import budget_used, fail_interrupted, open_storage, open_study
import numpy as np
import optuna
import pytest
from scipy import stats
import yaml

# The batched loop against the scalar one: the same operations up to the order of a few
# sums, so the costs agree to rounding.
COST_RTOL = 1e-9


def quick_data(**overrides):
    """Return the default tuning file's mapping, shortened to seconds of work."""
    data = yaml.safe_load(config_path('tuning/default.yaml').read_text())
    data.update(max_duration=0.3, trials=8, batch=4, seeds=[0, 1],
                training={'scenarios': ['table4', 'circle'], 'first_sample': 0, 'samples': 2},
                held_out={'scenarios': ['quintic', 'payload'], 'first_sample': 50,
                          'samples': 6})
    data.update(overrides)
    return data


def quick(**overrides):
    return tuning_from_dict(quick_data(**overrides), base_dir=config_path('tuning'))


def test_default_file_is_valid_and_its_arm_sets_are_disjoint():
    tuning = load_tuning()
    assert [spec.label for spec in tuning.controllers] == ['lqr_paper', 'lqrfl_paper']
    assert len(tuning.seeds) >= 5
    assert not set(tuning.training.indices) & set(tuning.held_out.indices)
    assert tuning.cost == {'itae': 1.0, 'control_energy': 0.01}
    assert all(s.duration <= 6.0 for s in tuning.held_out.scenarios)


@pytest.mark.parametrize('change, message', [
    ({'controllers': ['lqr_moon']}, 'unknown controller'),
    ({'controllers': ['lqr_flmean']}, 'tune lqr_paper instead'),
    ({'seeds': [1, 1]}, 'distinct'),
    ({'trials': 0}, 'positive integer'),
    ({'batch': 3}, 'population of at least 4'),
    ({'sampler': 'grid'}, 'sampler'),
    ({'cost': {'itae': 1.0, 'speed': 2.0}}, 'unknown metrics'),
    ({'cost': {'itae': 0.0}}, 'positive weight'),
    ({'held_out': {'scenarios': ['quintic'], 'first_sample': 1, 'samples': 3}}, 'overlap'),
    ({'training': {'scenarios': ['mars'], 'first_sample': 0, 'samples': 2}}, 'mars'),
    ({'campaign': 'robustness/none.yaml'}, 'not found'),
    ({'speed': 3}, 'unknown keys'),
    ({'controllers': [{'controller': 'lqr_paper', 'r': 0.5}]},
     r"controller lqr_paper: \['r'\] are what its tuning sets \(the lqr search space\)"),
    ({'controllers': [{'controller': 'pd', 'kp': [1.0, 2.0], 'label': 'PD'}]},
     r"controller PD: \['kp'\] are what its tuning sets"),
    ({'controllers': [{'controller': 'lqrfl_paper', 'q_diag': [1.0, 1.0, 0.0, 0.0]}]},
     r"\['q_diag'\] are what its tuning sets \(the fuzzy search space\)"),
    ({'controllers': [{'controller': 'lqr_paper', 'speed': 1.0}]}, 'does not take'),
    ({'controllers': [{'controller': 'lqr_paper', 'label': 'a/b'}]}, 'letters, digits'),
    ({'controllers': ['lqr_paper', {'controller': 'lqr_paper'}]}, 'distinct labels'),
    ({'controllers': [{'label': 'LQR'}]}, 'with a controller key'),
])
def test_bad_tuning_files_name_what_to_fix(change, message):
    with pytest.raises(TuningError, match=message):
        quick(**change)


def test_the_population_check_follows_the_sampler_the_run_uses():
    tuning = quick(sampler='cmaes', controllers=['lqrfl_paper'])
    with pytest.raises(TuningError, match='population of at least 4'):
        tuning.select(batch=2)
    # The rule consequents are categorical and tuned with TPE, which has no population.
    rules = tuning.select(batch=2, rules=True)
    assert rules.batch == 2 and sampler_name(rules, rules=True) == 'tpe'
    assert sampler_name(rules, rules=False) == 'cmaes'


@pytest.mark.parametrize('group, key, value, message', [
    ('lqr', 'r', [1.0, 0.5], 'low < high'),
    ('lqr', 'q1', [0.0, 1.0], 'low > 0'),
    ('inputs', 'e_lo', [-1.0, 0.5], 'below every e_hi'),
    ('pd', 'kp1', 'fast', r'\[low, high\]'),
])
def test_bad_bounds_are_refused(group, key, value, message):
    data = quick_data()
    data['bounds'][group][key] = value
    with pytest.raises(TuningError, match=message):
        tuning_from_dict(data, base_dir=config_path('tuning'))
    data = quick_data()
    data['bounds']['ratio'] = [0.5, 4.0]
    with pytest.raises(TuningError, match='ratio'):
        tuning_from_dict(data, base_dir=config_path('tuning'))


def test_search_spaces_and_their_candidates():
    """Names per family, the output range from its middle and ratio (closed form)."""
    bounds = quick().bounds
    assert [d.name for d in search_space(bounds, 'lqr_exact')] == ['q1', 'q2', 'q3', 'q4', 'r']
    fuzzy = search_space(bounds, 'lqrfl_paper')
    assert len(fuzzy) == 10 and all(d.log for d in fuzzy)
    with_rules = search_space(bounds, 'lqrfl_paper', rules=True)
    assert len(with_rules) == 10 + 4 + 25 * 5
    assert len({d.name for d in with_rules}) == len(with_rules)
    with pytest.raises(ValueError, match='only for LQR-FL'):
        search_space(bounds, 'lqr_paper', rules=True)
    lo, hi = output_range({'q1_mid': 10.0, 'q1_ratio': 4.0}, 'q1')
    assert lo == pytest.approx(5.0, rel=1e-15) and hi == pytest.approx(20.0, rel=1e-15)
    values = {d.name: (d.choices[0] if d.choices else (d.low * d.high) ** 0.5 if d.log
                       else (d.low + d.high) / 2.0) for d in with_rules}
    values['rule_Z_Z_r'] = 'B'
    item = candidate('lqrfl_paper', values)
    rule_base = parse_rule_base(item.rule_base)
    rule = next(r for r in rule_base.rules if (r.e_set, r.de_set) == ('Z', 'Z'))
    assert rule.then == ('S', 'S', 'S', 'S', 'B')
    assert rule_base.inputs[0].lo == pytest.approx((-3.0 + -0.1) / 2.0, abs=1e-12)
    assert candidate('lqr_paper', {'q1': 1.0, 'q2': 2.0, 'q3': 3.0, 'q4': 4.0, 'r': 0.5}) \
        .options == {'q_diag': [1.0, 2.0, 3.0, 4.0], 'r': 0.5}
    assert candidate('pd', {'kp1': 1.0, 'kp2': 2.0, 'kd1': 3.0, 'kd2': 4.0}).options == {
        'kp': [1.0, 2.0], 'kd': [3.0, 4.0]}


def test_batched_costs_equal_the_scalar_loop_rollout_by_rollout():
    """Tuned LQR, tuned LQR-FL ranges, the paper's LQR-FL and PD in one evaluation."""
    tuning = quick()
    space = search_space(tuning.bounds, 'lqrfl_paper')
    fuzzy_values = {d.name: (d.low * d.high) ** 0.5 for d in space}
    items = [candidate('lqr_paper', {'q1': 30.0, 'q2': 20.0, 'q3': 0.5, 'q4': 0.2, 'r': 0.1}),
             candidate('lqrfl_paper', fuzzy_values), Candidate('lqrfl_paper', {}),
             candidate('pd', {'kp1': 40.0, 'kp2': 20.0, 'kd1': 4.0, 'kd2': 2.0})]
    results = evaluate(tuning.campaign, items, tuning.training, tuning.cost)
    for item, result in zip(items, results):
        scalar = scalar_evaluation(tuning.campaign, item, tuning.training, tuning.cost)
        assert result.error is None and scalar.error is None
        np.testing.assert_allclose(result.costs, scalar.costs, rtol=COST_RTOL, atol=0.0,
                                   err_msg=item.name)
        assert result.cost == pytest.approx(np.mean(result.costs), rel=1e-15)
    # The scalar reference itself: one rollout's cost from the offline definitions.
    sample = sample_inputs(tuning.campaign, tuning.training.scenarios[0], 1)
    reference = tuning.training.scenarios[0].reference(tuning.campaign.model_params)
    run = simulate(sample.plant, reference, make_controller('pd', ArmParams(), **items[3]
                                                            .options)[0],
                   tuning.training.scenarios[0].duration, rates=tuning.campaign.rates,
                   x0=np.zeros(4), tau_max=10.0, disturbance=sample.disturbance,
                   noise_std=np.array(sample.noise_std), seed=sample.seed)
    expected = itae(run.t, run.q_ref - run.q).sum() + 0.01 * control_energy(run.t, run.tau)
    assert results[3].costs[0, 1] == pytest.approx(expected, rel=COST_RTOL)


def test_a_design_the_sampled_loop_refuses_and_a_diverging_run_fail_with_reasons():
    tuning = quick()
    # A large velocity weight over a tiny r: a fast pole that 1 kHz sampling cannot hold.
    refused = candidate('lqr_paper', {'q1': 90.0, 'q2': 4.4, 'q3': 0.26, 'q4': 36.0,
                                      'r': 0.0019})
    good = candidate('lqr_paper', {'q1': 30.0, 'q2': 20.0, 'q3': 0.5, 'q4': 0.2, 'r': 0.1})
    first = evaluate(tuning.campaign, [refused, good], tuning.training, tuning.cost)
    assert 'does not stabilize the loop sampled at 1000 Hz' in first[0].error
    assert math.isnan(first[0].cost) and first[1].error is None
    # With a divergence limit below the 75 deg step, every step run "diverges".
    strict = replace(tuning.campaign, success=replace(tuning.campaign.success,
                                                      divergence_deg=10.0))
    second = evaluate(strict, [good], tuning.training, tuning.cost)
    assert re.fullmatch(r'diverged: tracking error 7\d deg > 10 deg \(arm 0 of table4\)',
                        second[0].error), second[0].error


def test_studies_resume_share_a_database_and_record_failed_trials(tmp_path):
    """Budget reached exactly, rerun adds nothing, a second process finds the studies."""
    tuning = quick(controllers=['lqr_paper'], trials=8, batch=4)
    url = f'sqlite:///{tmp_path / "study.db"}'
    counts = []
    assert run_tuning(tuning, url, progress=counts.append) == 16
    assert counts[0] == 0 and counts[-1] == 16
    storage = open_storage(url)
    for seed in tuning.seeds:
        study = open_study(storage, tuning, 'lqr_paper', seed, rules=False)
        assert budget_used(study) == 8
        for trial in study.trials:
            assert trial.state.name in ('COMPLETE', 'FAIL')
            if trial.state.name == 'FAIL':
                assert trial.user_attrs['fail_reason']
    assert run_tuning(tuning, url) == 0
    more = tuning.select(trials=11)
    assert run_tuning(more, url, workers=2) == 6
    with pytest.raises(TuningError, match='another setup'):
        run_tuning(quick(controllers=['lqr_paper'], cost={'itae': 1.0}), url)


def test_a_trial_left_running_by_a_dead_process_is_failed_and_asked_again(tmp_path):
    tuning = quick(controllers=['lqr_paper'], trials=4, batch=4, seeds=[0])
    url = f'sqlite:///{tmp_path / "study.db"}'
    storage = open_storage(url)
    study = open_study(storage, tuning, 'lqr_paper', 0, rules=False)
    orphan = study.ask()
    # Above any pid_max: no such process.
    orphan.set_user_attr('owner', f'{socket.gethostname()}:{2 ** 22 + 1}')
    unowned = study.ask()
    assert fail_interrupted(storage, study) == 1
    assert fail_interrupted(storage, study, orphan_age=0.0) == 1
    # Enqueued by a process that died before asking it: popped and failed.
    study.enqueue_trial({}, user_attrs={'enqueued_by': f'{socket.gethostname()}:{2 ** 22 + 1}'})
    assert fail_interrupted(storage, study) == 1
    assert not [t for t in study.trials if t.state.name in ('WAITING', 'RUNNING')]
    assert run_tuning(tuning, url) == 4
    study = open_study(storage, tuning, 'lqr_paper', 0, rules=False)
    reasons = [t.user_attrs.get('fail_reason', '') for t in study.trials]
    assert reasons[0].startswith('interrupted: process') and budget_used(study) == 4
    assert reasons[1] == 'interrupted: its process ended before recording itself'
    assert reasons[2].startswith('interrupted: enqueued by a process')
    assert unowned.number == 1 and len(study.trials) == 7


def test_a_run_that_asked_a_foreign_waiting_trial_leaves_none_of_its_own_waiting(tmp_path):
    # A process on another host enqueued a trial and was killed before asking it (its pid
    # cannot be checked from here): the next ask() of this run pops that one, and the
    # trial this run enqueued for itself stays waiting unless the run fails it at its end.
    tuning = quick(controllers=['lqr_paper'], trials=8, batch=4, seeds=[0])
    url = f'sqlite:///{tmp_path / "study.db"}'
    storage = open_storage(url)
    study = open_study(storage, tuning, 'lqr_paper', 0, rules=False)
    study.enqueue_trial({}, user_attrs={'enqueued_by': 'another-host:12345'})
    assert run_tuning(tuning, url) == 8
    study = open_study(storage, tuning, 'lqr_paper', 0, rules=False)
    assert budget_used(study) == 8
    assert not [t for t in study.trials if t.state.name in ('WAITING', 'RUNNING')]
    reasons = [t.user_attrs.get('fail_reason', '') for t in study.trials
               if t.state.name == 'FAIL' and t.user_attrs['fail_reason'].startswith('interr')]
    assert reasons == ['interrupted: enqueued, not asked: its process had asked an older '
                       'waiting trial']


def test_unreachable_or_malformed_storage_is_one_clear_error(tmp_path):
    with pytest.raises(TuningError, match='cannot use the storage'):
        open_storage(f'sqlite:///{tmp_path}/missing/dir/study.db')
    with pytest.raises(TuningError, match='cannot use the storage'):
        open_storage('nosuchdb://host/x')


# Each process waits for the file GO, then opens the storage URL: all at the same moment.
OPEN_AT_ONCE = """
import sys, time
from pathlib import Path
from lqrfl_ros.tuning.study import open_storage
while not Path(sys.argv[2]).exists():
    time.sleep(0.001)
open_storage(sys.argv[1])
"""


@pytest.mark.slow
def test_processes_starting_on_one_new_database_at_once_all_open_it(tmp_path):
    url = f'sqlite:///{tmp_path / "study.db"}'
    processes = [subprocess.Popen([sys.executable, '-c', OPEN_AT_ONCE, url,
                                   str(tmp_path / 'go')], stderr=subprocess.PIPE, text=True)
                 for _ in range(4)]
    # Past their imports (generous on a loaded machine), every process polls for the file.
    time.sleep(10.0)
    (tmp_path / 'go').touch()
    errors = [process.communicate(timeout=300)[1] for process in processes]
    assert [process.returncode for process in processes] == [0] * 4, errors
    study = optuna.create_study(storage=url, study_name='shared')
    assert study.study_name == 'shared'


def test_groups_cover_every_study_once():
    tuning = quick(controllers=['lqr_paper', 'lqrfl_paper'], seeds=[0, 1, 2, 3, 4])
    for workers in (1, 2, 3, 8):
        plan = groups(tuning, workers)
        covered = sorted((spec.label, seed) for spec, seeds in plan for seed in seeds)
        assert covered == sorted((spec.label, s) for spec in tuning.controllers
                                 for s in tuning.seeds)
        assert len(plan) >= min(workers, 10)


def test_median_interval_and_paired_rows_against_scipy():
    values = np.array([3.0, 1.0, 4.0, 1.5, 9.0, 2.6])
    median, low, high = median_interval(values)
    assert median == 2.8 and low <= median <= high
    assert low >= values.min() and high <= values.max()
    assert median_interval([2.0])[0] == 2.0 and math.isnan(median_interval([2.0])[1])

    rng = np.random.default_rng(3)
    a = rng.uniform(1.0, 2.0, 20)
    b = a * rng.uniform(1.01, 1.3, 20)
    (row,) = paired_rows('A', 'B', a, b, [whole(20)], 'cost', 'table4')
    assert row['p_wilcoxon'] == pytest.approx(stats.wilcoxon(a, b).pvalue, rel=1e-12)
    assert row['n'] == 20 and row['median_rel_diff_pct'] < 0.0
    assert row['median_rel_diff_pct'] == pytest.approx(np.median(100 * (a / b - 1)),
                                                       rel=1e-12)
    assert row['param'] is None and row['bin'] is None and row['metric'] == 'cost'


def test_held_out_comparison_runs_paper_mean_and_tuned_controllers():
    tuning = quick()
    tuned = {'lqr_paper': {0: candidate('lqr_paper', {'q1': 30.0, 'q2': 20.0, 'q3': 0.5,
                                                      'q4': 0.2, 'r': 0.1})}}
    entries = compare(tuning, tuned)
    assert list(entries) == ['lqr_paper', 'lqrfl_paper', 'lqr_flmean', 'lqr_paper tuned']
    for entry in entries.values():
        assert entry.costs.shape[1:] == (2, 6) and np.isfinite(entry.costs).all()
    assert entries['lqr_paper tuned'].seeds == (0,)
    # On the quintic path the tuned weights, far stronger than the paper's, track better
    # on every arm (the step's cost in 0.3 s is mostly the energy of the first push).
    assert (entries['lqr_paper tuned'].costs[0, 0] < entries['lqr_paper'].costs[0, 0]).all()
    assert not np.array_equal(entries['lqr_flmean'].costs, entries['lqr_paper'].costs)


def test_rules_mode_tunes_input_ranges_and_consequents_with_tpe(tmp_path):
    """--rules: a TPE study whose trials each carry a rule base of their own."""
    tuning = quick(controllers=['lqrfl_paper'], trials=4, batch=4, seeds=[0])
    url = f'sqlite:///{tmp_path / "study.db"}'
    assert run_tuning(tuning, url, rules=True) == 4
    study = open_study(open_storage(url), tuning, 'lqrfl_paper', 0, rules=True)
    assert study.study_name == 'lqrfl_paper-rules-seed0'
    assert type(study.sampler).__name__ == 'TPESampler'
    complete = [t for t in study.trials if t.state.name == 'COMPLETE']
    assert complete
    for trial in complete:
        assert len(trial.params) == 139
        rule_base = parse_rule_base(candidate('lqrfl_paper', trial.params).rule_base)
        assert rule_base.inputs[0].lo == pytest.approx(trial.params['e_lo'], rel=1e-12)


FF = {'controller': 'lqr_paper', 'feedforward': True, 'label': 'LQR+ff'}
WEIGHTS = {'q1': 30.0, 'q2': 20.0, 'q3': 0.5, 'q4': 0.2, 'r': 0.1}


def weight_options(values):
    return {'q_diag': [values[key] for key in ('q1', 'q2', 'q3', 'q4')], 'r': values['r']}


def test_a_controller_entry_fixes_its_options_in_every_trial_and_its_label_names_the_study(
        tmp_path):
    tuning = quick(controllers=[FF, 'lqr_paper'], trials=4, batch=4, seeds=[0])
    assert [(spec.label, spec.name, spec.options) for spec in tuning.controllers] == [
        ('LQR+ff', 'lqr_paper', {'feedforward': True}), ('lqr_paper', 'lqr_paper', {})]
    assert [spec.label for spec in tuning.select(controllers=['LQR+ff']).controllers] == [
        'LQR+ff']
    url = f'sqlite:///{tmp_path / "study.db"}'
    assert run_tuning(tuning, url) == 8
    storage = open_storage(url)
    assert sorted(s.study_name for s in optuna.get_all_study_summaries(storage)) == [
        'LQR+ff-seed0', 'lqr_paper-seed0']
    fixed = open_study(storage, tuning, tuning.spec('LQR+ff'), 0, rules=False)
    plain = open_study(storage, tuning, 'lqr_paper', 0, rules=False)
    assert fixed.user_attrs['setup']['options'] == {'feedforward': True}
    assert 'options' not in plain.user_attrs['setup']
    # Each trial's cost is the scalar loop's with feedforward (the circle moves: it adds
    # a torque), not without.
    complete = [t for t in fixed.trials if t.state.name == 'COMPLETE']
    assert complete
    for trial in complete:
        options = weight_options(trial.params)
        with_ff = scalar_evaluation(tuning.campaign, Candidate('lqr_paper', {
            'feedforward': True, **options}), tuning.training, tuning.cost)
        without = scalar_evaluation(tuning.campaign, Candidate('lqr_paper', options),
                                    tuning.training, tuning.cost)
        assert trial.value == pytest.approx(with_ff.cost, rel=COST_RTOL)
        assert abs(without.cost / trial.value - 1.0) > 1e-6
    # The same label with other options is another setup.
    with pytest.raises(TuningError, match=r'another setup \(options differ\)'):
        run_tuning(quick(controllers=[{'controller': 'lqr_paper', 'label': 'LQR+ff'}],
                         trials=4, batch=4, seeds=[0]), url)


def test_the_held_out_comparison_runs_the_fixed_options_and_pairs_by_label():
    fuzzy = {'controller': 'lqrfl_paper', 'feedforward': True, 'label': 'LQR-FL+ff'}
    tuning = quick(controllers=[fuzzy, FF])
    space = search_space(tuning.bounds, 'lqrfl_paper')
    middle = {d.name: (d.low * d.high) ** 0.5 for d in space}
    tuned = {'LQR+ff': {0: candidate(tuning.spec('LQR+ff'), WEIGHTS)},
             'LQR-FL+ff': {0: candidate(tuning.spec('LQR-FL+ff'), middle)}}
    assert tuned['LQR-FL+ff'][0].options == {'feedforward': True}
    entries = compare(tuning, tuned)
    twin = 'lqr_flmean (feedforward: true)'
    assert list(entries) == ['LQR-FL+ff', 'LQR+ff', twin, 'LQR-FL+ff tuned', 'LQR+ff tuned']
    assert adaptation_pairs(tuning) == [('LQR-FL+ff', twin), ('LQR-FL+ff tuned',
                                                              'LQR+ff tuned')]
    assert (entries[twin].name, entries[twin].options) == ('lqr_paper', {'feedforward': True})
    # Against the scalar loop: the untuned designs with feedforward, the tuned LQR at its
    # weights with it, and LQR on the time average of lqrfl_paper's weights with it.
    campaign, held_out = tuning.campaign, tuning.held_out
    for label, item in (('LQR-FL+ff', Candidate('lqrfl_paper', {'feedforward': True})),
                        ('LQR+ff', Candidate('lqr_paper', {'feedforward': True})),
                        ('LQR+ff tuned', Candidate('lqr_paper', {
                            'feedforward': True, **weight_options(WEIGHTS)}))):
        scalar = scalar_evaluation(campaign, item, held_out, tuning.cost)
        np.testing.assert_allclose(entries[label].costs[0], scalar.costs, rtol=COST_RTOL,
                                   atol=0.0, err_msg=label)
    for s, scenario in enumerate(held_out.scenarios):
        weights = scenario_mean_weights('lqr_flmean', scenario,
                                        model_params=campaign.model_params,
                                        rates=campaign.rates, tau_max=campaign.tau_max,
                                        seed=campaign.seed, feedforward=True)
        scalar = scalar_evaluation(campaign, Candidate('lqr_paper', {
            'feedforward': True, **weights}), replace(held_out, scenarios=(scenario,)),
            tuning.cost)
        np.testing.assert_allclose(entries[twin].costs[0, s], scalar.costs[0],
                                   rtol=COST_RTOL, atol=0.0)


def real_arm_tuning(**overrides):
    data = quick_data(campaign='robustness/real_arm.yaml', controllers=[
        {'controller': 'lqr_paper', 'feedforward': True, 'label': 'LQR'}],
        training={'scenarios': ['real_motors', 'real_motors_quintic'], 'first_sample': 0,
                  'samples': 2},
        held_out={'scenarios': ['real_motors_quintic'], 'first_sample': 50, 'samples': 2})
    data.update(overrides)
    return tuning_from_dict(data, base_dir=config_path('tuning'))


def test_the_real_arm_files_are_valid_and_draw_around_real_motors():
    tuning = load_tuning(config_path('tuning/real_arm.yaml'))
    assert not set(tuning.training.indices) & set(tuning.held_out.indices)
    assert {s.name for s in tuning.held_out.scenarios} == {'real_motors',
                                                           'real_motors_quintic'}
    motors, moving = (tuning.campaign.all_scenarios[name]
                      for name in ('real_motors', 'real_motors_quintic'))
    # One arm and drive, the moving reference's given as aliases of the step's.
    assert moving.arm == motors.arm and moving.drive == motors.drive
    assert moving.trajectory['type'] == 'quintic'
    sampled = set(tuning.campaign.uncertain_names)
    assert {'payload', 'b1', 'fc1', 'ir1', 'torque_lag', 'delay_steps'} <= sampled


def test_the_trials_run_on_the_scenarios_arm_and_drive():
    tuning = real_arm_tuning()
    item = candidate(tuning.spec('LQR'), WEIGHTS)
    (batched,) = evaluate(tuning.campaign, [item], tuning.training, tuning.cost)
    scalar = scalar_evaluation(tuning.campaign, item, tuning.training, tuning.cost)
    assert batched.error is None and scalar.error is None
    np.testing.assert_allclose(batched.costs, scalar.costs, rtol=COST_RTOL, atol=0.0)
    # One rollout by hand: the controller designed on the vertical arm with the friction
    # and rotors of config/scenarios.yaml's real_motors, the sampled arm behind its sampled
    # drive.
    scenario = tuning.training.scenarios[1]
    sample = sample_inputs(tuning.campaign, scenario, 1)
    assert sample.plant.gravity == 9.81 and sample.drive.delay_steps in (1, 2, 3)
    design = ArmParams(gravity=9.81, b1=0.011, b2=0.0044, fc1=0.093, fc2=0.077,
                       fc_speed=0.01, ir1=6.3e-5, ir2=6.3e-5, gear1=6.0, gear2=6.0)
    controller, _ = make_controller('lqr_paper', design, **item.options)
    reference = scenario.reference(design)
    run = simulate(sample.plant, reference, controller, scenario.duration,
                   rates=tuning.campaign.rates, x0=scenario.initial_state_for(reference),
                   tau_max=10.0, disturbance=sample.disturbance,
                   noise_std=np.array(sample.noise_std), seed=sample.seed, drive=sample.drive)
    expected = itae(run.t, run.q_ref - run.q).sum() + 0.01 * control_energy(run.t, run.tau)
    assert batched.costs[1, 1] == pytest.approx(expected, rel=COST_RTOL)
    # The model arm and the ideal drive give another cost.
    model_run = simulate(sample.plant, reference, make_controller(
        'lqr_paper', ArmParams(), **item.options)[0], scenario.duration,
        rates=tuning.campaign.rates, x0=scenario.initial_state_for(reference), tau_max=10.0,
        disturbance=sample.disturbance, noise_std=np.array(sample.noise_std),
        seed=sample.seed)
    other = (itae(model_run.t, model_run.q_ref - model_run.q).sum()
             + 0.01 * control_energy(model_run.t, model_run.tau))
    assert abs(other / expected - 1.0) > 1e-6
