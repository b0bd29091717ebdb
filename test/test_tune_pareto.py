"""
``lqrfl tune --objectives``: multi-objective studies of fixed weights and their front.

The objectives are checked before any rollout; a fixed-weight study minimizes the two
metrics (the same means the batched evaluation gives), LQR-FL's its cost; a single- and
a multi-objective study never share a storage entry; the held-out front and the verdicts
in results.json follow from the rollouts.
"""

import json

from lqrfl_ros.analysis.robustness.sampling import sample_inputs
from lqrfl_ros.analysis.strata import stratify
from lqrfl_ros.cli.main import main
from lqrfl_ros.core.config_paths import config_path
from lqrfl_ros.tuning import study as study_module
from lqrfl_ros.tuning.config import load_tuning, tuning_from_dict, TuningError
from lqrfl_ros.tuning.evaluation import evaluate
from lqrfl_ros.tuning.front import held_out_runs
from lqrfl_ros.tuning.pareto import dominates, nondominated, verdict
from lqrfl_ros.tuning.runner import run_tuning
from lqrfl_ros.tuning.space import candidate
from lqrfl_ros.tuning.study import open_storage, open_study
import numpy as np
import pytest
import yaml

# A trial's stored objectives against the same rollouts run again: to rounding.
VALUE_RTOL = 1e-9
OBJECTIVES = ['itae', 'control_energy']


def quick_data(**overrides):
    """Return the Pareto tuning file's mapping, shortened to seconds of work."""
    data = yaml.safe_load(config_path('tuning/pareto.yaml').read_text())
    data.update(campaign=str(config_path('robustness/default.yaml')), max_duration=0.3,
                trials=8, batch=4, seeds=[0],
                training={'scenarios': ['table4', 'circle'], 'first_sample': 0, 'samples': 2},
                held_out={'scenarios': ['table4', 'circle'], 'first_sample': 50,
                          'samples': 8})
    data.update(overrides)
    return data


def quick(**overrides):
    return tuning_from_dict(quick_data(**overrides), base_dir=config_path('tuning'))


def test_the_pareto_file_is_valid():
    tuning = load_tuning(config_path('tuning/pareto.yaml'))
    assert tuning.objectives == tuple(OBJECTIVES)
    assert [spec.label for spec in tuning.controllers] == ['lqr_paper', 'lqrfl_paper']
    assert {'table4', 'payload', 'quintic', 'circle'} <= {
        s.name for s in tuning.held_out.scenarios}


@pytest.mark.parametrize('change, message', [
    ({'objectives': ['itae', 'wobble']}, "unknown objective 'wobble'"),
    ({'objectives': ['itae']}, 'give 2 metrics'),
    ({'objectives': ['itae', 'iae', 'control_energy']}, 'give 2 metrics'),
    ({'objectives': ['itae', 'itae']}, 'distinct'),
    ({'objectives': 'itae'}, 'list of 2 metric names'),
    ({'sampler': 'cmaes'}, 'cmaes sampler optimizes one objective'),
    ({'controllers': ['lqrfl_paper']}, 'add lqr_paper'),
    ({'sampler': 'nsga2', 'batch': 1}, 'NSGA-II sampler needs a population'),
])
def test_objectives_a_study_cannot_use_are_refused(change, message):
    with pytest.raises(TuningError, match=message):
        quick(**change)


def _no_rollout(*args, **kwargs):
    raise AssertionError('a rollout ran before the input was checked')


@pytest.mark.parametrize('extra, message', [
    (['--objectives', 'itae', 'overshoot'], "unknown objective 'overshoot'"),
    (['--objectives', 'itae'], 'give 2 metrics'),
    (['--objectives', 'itae', 'control_energy', '--sampler', 'cmaes'],
     'optimizes one objective'),
    (['--objectives', 'itae', 'control_energy', '--controller', 'lqrfl_paper'],
     'add lqr_paper'),
])
def test_bad_objectives_exit_2_with_one_line_before_any_rollout(
        tmp_path, monkeypatch, capsys, extra, message):
    monkeypatch.setattr(study_module, 'evaluate', _no_rollout)
    config = tmp_path / 'tune.yaml'
    config.write_text(yaml.safe_dump(quick_data(objectives=None, sampler='cmaes')))
    out = tmp_path / 'out'
    code = main(['tune', '--config', str(config), '--out', str(out), '--workers', '1',
                 '--quiet'] + extra)
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (out / 'study.db').exists()


def test_fixed_weights_get_a_two_objective_study_and_lqrfl_keeps_its_cost(tmp_path):
    tuning = quick()
    url = f'sqlite:///{tmp_path / "study.db"}'
    assert run_tuning(tuning, url) == 16
    storage = open_storage(url)
    lqr = open_study(storage, tuning, 'lqr_paper', 0, rules=False)
    fuzzy = open_study(storage, tuning, 'lqrfl_paper', 0, rules=False)
    assert len(lqr.directions) == 2 and len(fuzzy.directions) == 1
    assert lqr.user_attrs['setup']['objectives'] == OBJECTIVES
    assert 'objectives' not in fuzzy.user_attrs['setup']
    complete = [t for t in lqr.trials if t.state.name == 'COMPLETE']
    assert complete
    trial = complete[0]
    again = evaluate(tuning.campaign, [candidate('lqr_paper', trial.params)],
                     tuning.training, tuning.cost, OBJECTIVES)[0]
    np.testing.assert_allclose(trial.values, again.means(OBJECTIVES), rtol=VALUE_RTOL)
    assert trial.user_attrs['cost'] == pytest.approx(again.cost, rel=VALUE_RTOL)
    # The training front is Optuna's: none of its trials dominates another.
    values = np.array([t.values for t in lqr.best_trials])
    assert len(nondominated(values)) == len(values)
    # The same study names without objectives are another setup: refused, not mixed.
    single = quick(objectives=None, sampler='tpe')
    with pytest.raises(TuningError, match=r"'lqr_paper-seed0'.*another setup \(objectives"):
        run_tuning(single, url)


def test_the_report_places_the_lqrfl_points_against_the_held_out_front(tmp_path):
    config = tmp_path / 'pareto.yaml'
    config.write_text(yaml.safe_dump(quick_data()))
    out = tmp_path / 'out'
    assert main(['tune', '--config', str(config), '--out', str(out), '--workers', '1',
                 '--quiet']) == 0
    results = json.loads((out / 'results.json').read_text())
    tuning = load_tuning(config)
    scenarios = [s.name for s in tuning.held_out.scenarios]
    pareto = results['pareto']
    assert results['objectives'] == OBJECTIVES
    assert [r['scenario'] for r in pareto if r['param'] is None] == scenarios
    by_scenario = {}
    for result in pareto:
        by_scenario.setdefault(result['scenario'], []).append(result)
    for name, results_of in by_scenario.items():
        s = scenarios.index(name)
        whole = results_of[0]
        assert whole['param'] is None and whole['arms'] == tuning.held_out.samples
        assert all(row['param'] == 'payload' and row['bin'] is None
                   for row in results_of[1:])
        for result in results_of:
            front = np.array([[row[k] for k in OBJECTIVES] for row in result['front']])
            assert len(front) and len(nondominated(front)) == len(front)
            assert np.all(np.diff(front[:, 0]) >= 0.0)
            labels = [row['label'] for row in result['points']]
            assert labels == ['lqr_paper', 'lqrfl_paper', 'lqr_flmean',
                              'lqrfl_paper tuned']
            for row in result['points']:
                point = [row[k] for k in OBJECTIVES]
                expected = verdict(front, point, result['reference_point'])
                assert row['verdict'] == expected[0]
                assert [row['hv_front_only'], row['hv_point_only']] == pytest.approx(
                    list(expected[1:]), rel=VALUE_RTOL, abs=0.0)
                assert dominates(point, result['reference_point'])
                assert row['beyond'] == [OBJECTIVES[k] for k in range(2)
                                         if point[k] < front[:, k].min()]
        # A front design, run again on the held-out arms, gives the stored means.
        first = whole['front'][0]
        again = evaluate(tuning.campaign, [candidate(first['controller'], first['params'])],
                         tuning.held_out, tuning.cost, OBJECTIVES)[0]
        for key in OBJECTIVES:
            assert first[key] == pytest.approx(float(np.mean(again.metrics[key][s])),
                                               rel=VALUE_RTOL)
        payloads = [sample_inputs(tuning.campaign, tuning.held_out.scenarios[s], index)
                    .values['payload'] for index in tuning.held_out.indices]
        strata = stratify('payload', payloads)
        assert [(r['value'], r['arms']) for r in results_of[1:]] == [
            (stratum.value, len(stratum.index)) for stratum in strata]
        assert (out / 'plots' / f'pareto_{name}.png').stat().st_size > 0
    report = (out / 'report.md').read_text()
    assert '## Pareto front of the fixed weights' in report
    assert '### table4, all (8 arms)' in report


def test_the_front_designs_run_alike_on_one_or_two_workers():
    tuning = quick()
    items = [candidate('lqr_paper', {'q1': q, 'q2': q, 'q3': 0.1, 'q4': 0.1, 'r': 0.1})
             for q in (1.0, 10.0, 100.0)]
    one, two = held_out_runs(tuning, items, 1), held_out_runs(tuning, items, 2)
    for a, b in zip(one, two):
        assert a.error is None and b.error is None
        for key in OBJECTIVES:
            np.testing.assert_allclose(a.metrics[key], b.metrics[key], rtol=VALUE_RTOL)


def test_nsga2_runs_a_two_objective_study(tmp_path):
    tuning = quick(controllers=['lqr_paper'], sampler='nsga2', trials=4, batch=2)
    url = f'sqlite:///{tmp_path / "study.db"}'
    assert run_tuning(tuning, url) == 4
    study = open_study(open_storage(url), tuning, 'lqr_paper', 0, rules=False)
    assert type(study.sampler).__name__ == 'NSGAIISampler'
    assert study.user_attrs['setup']['sampler'] == 'nsga2'
    assert all(len(t.values) == 2 for t in study.trials if t.state.name == 'COMPLETE')
