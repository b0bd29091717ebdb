"""``lqrfl experiment``: the experiment file, the batch runner and the report."""

import io
import json

from lqrfl_ros.analysis.experiment import (experiment_from_dict, ExperimentError, GainRecorder,
                                           load_experiment, progress_bar, run_experiment, run_one,
                                           simulate_run)
from lqrfl_ros.analysis.experiment_report import fuzzy_pairs, write_report
from lqrfl_ros.cli.main import main
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.linear_models import exact_model
from lqrfl_ros.core.control.registry import CONTROLLER_NAMES, make_controller
from lqrfl_ros.core.sim.scenarios import load_scenarios
import numpy as np
import pytest
import yaml

CONTROLLERS = list(CONTROLLER_NAMES) + [{'controller': 'lqr_paper', 'feedforward': True},
                                        {'controller': 'lqrfl_exact', 'feedforward': True}]
LABELS = list(CONTROLLER_NAMES) + ['lqr_paper_ff', 'lqrfl_exact_ff']
# Low rates keep the whole file quick; 200 Hz is still 20 samples per closed-loop period.
QUICK_RATES = {'physics': 200.0, 'control': 200.0, 'supervisor': 50.0}


# The scenarios of the paper's arm: no arm terms of their own, an ideal drive.
PAPER_ARM_SCENARIOS = [name for name, scenario in load_scenarios().items()
                       if not scenario.arm and scenario.drive.is_ideal()]


def quick(**overrides):
    """Return an experiment mapping: every paper-arm scenario and controller, 1.5 s each."""
    data = {'controllers': CONTROLLERS, 'rates': QUICK_RATES, 'max_duration': 1.5,
            'seed': 3, 'scenarios': PAPER_ARM_SCENARIOS}
    data.update(overrides)
    return data


@pytest.fixture(scope='module')
def batch(tmp_path_factory):
    """Run the quick experiment on two workers and write its report."""
    experiment = experiment_from_dict(quick(), source='quick')
    runs = run_experiment(experiment, jobs=2, progress=None)
    out = tmp_path_factory.mktemp('experiment')
    write_report(experiment, runs, out, command='lqrfl experiment', wall_time=1.0, jobs=2)
    return experiment, runs, out


def test_every_scenario_runs_with_every_controller(batch):
    experiment, runs, _ = batch
    scenarios = PAPER_ARM_SCENARIOS
    assert len(scenarios) == 8
    assert [(run.scenario, run.controller) for run in runs] == [
        (scenario, label) for scenario in scenarios for label in LABELS]
    for run in runs:
        assert run.error is None, (run.scenario, run.controller, run.error)
        assert np.isfinite(run.metrics['rms_error_deg_overall'])
        assert run.metrics['stability']['design']['unstable_updates'] == 0
        assert ('step' in run.metrics) == (run.scenario in ('table4', 'disturbance', 'noise',
                                                            'payload'))
        assert max(run.metrics['peak_torque']) <= 10.0


def test_report_files_hold_every_controller_and_scenario(batch):
    _, runs, out = batch
    report = (out / 'report.md').read_text()
    for label in LABELS:
        assert f'| {label} |' in report
    for scenario in PAPER_ARM_SCENARIOS:
        assert f'### {scenario}' in report
        for kind in ('tracking', 'errors', 'torques', 'weights'):
            assert (out / 'plots' / f'{scenario}_{kind}.png').stat().st_size > 0
    assert '**' in report and '## Summary' in report

    def refuse(token):
        raise ValueError(f'results.json holds {token}')

    results = json.loads((out / 'results.json').read_text(), parse_constant=refuse)
    assert len(results['runs']) == len(runs)
    first = results['runs'][0]
    assert {'controller', 'scenario', 'metrics'} <= set(first)
    assert first['metrics']['step']['joint1']['td'] == pytest.approx(
        runs[0].metrics['step']['joint1']['td'])


def test_lqr_flmean_runs_on_the_time_average_of_the_supervised_runs_weights(batch):
    """Its weights are constant and equal the mean of the weights in the lqrfl run's trace."""
    _, runs, _ = batch
    by_key = {(run.scenario, run.controller): run for run in runs}
    for scenario in PAPER_ARM_SCENARIOS:
        for mean, twin in (('lqr_flmean', 'lqrfl_paper'), ('lqr_flmean_exact', 'lqrfl_exact')):
            fixed, supervised = by_key[(scenario, mean)].trace, by_key[(scenario, twin)].trace
            assert len(supervised.r) == len(fixed.r)
            np.testing.assert_allclose(fixed.r, supervised.r.mean(), rtol=1e-12, atol=0.0)
            np.testing.assert_allclose(fixed.q_diag, np.broadcast_to(
                supervised.q_diag.mean(axis=0), fixed.q_diag.shape), rtol=1e-12, atol=0.0)
            assert supervised.r.std() > 0.0, scenario
    with pytest.raises(ValueError, match='time-average weights of lqrfl_paper'):
        make_controller('lqr_flmean', ArmParams())


def test_same_seed_same_numbers_on_one_or_two_workers(batch):
    experiment, runs, _ = batch
    subset = experiment.select(['noise', 'circle'], ['lqrfl_paper', 'pd'])
    again = run_experiment(subset, jobs=1, progress=None)
    # Compared as JSON text, where NaN (a step that never peaks) equals itself.
    previous = {(run.scenario, run.controller): json.dumps(run.metrics) for run in runs}
    for run in again:
        assert json.dumps(run.metrics) == previous[(run.scenario, run.controller)]
    other_seed = experiment_from_dict(quick(seed=4, scenarios=['noise'],
                                            controllers=['lqrfl_paper']))
    changed = run_experiment(other_seed, jobs=1, progress=None)[0]
    assert json.dumps(changed.metrics) != previous[('noise', 'lqrfl_paper')]


def test_disturbance_is_rejected():
    """Every controller: back within 0.1 deg of its undisturbed run within 3 s of the pulse."""
    experiment = experiment_from_dict({'scenarios': ['disturbance'], 'controllers': CONTROLLERS,
                                       'rates': QUICK_RATES})
    for run in run_experiment(experiment, jobs=2, progress=None):
        pulse = run.metrics['disturbance']
        assert pulse['peak_deviation_deg'] > 1.0, run.controller
        assert pulse['recovery_s'] < 3.0, run.controller
        final_error = np.degrees(np.abs(run.trace.q_ref[-1] - run.trace.q[-1]))
        assert final_error.max() < 0.1, run.controller


def test_gain_recorder_keeps_the_design_model_of_each_gain():
    experiment = experiment_from_dict(quick(scenarios=['circle'], controllers=['lqr_exact'],
                                            max_duration=0.1))
    scenario, spec = experiment.scenarios[0], experiment.controllers[0]
    _, recorder, controller = simulate_run(experiment, scenario, spec, spec.options)
    assert isinstance(recorder, GainRecorder) and recorder.model == 'exact'
    assert len(recorder.updates) > 5
    for t, k, a, b, reference in recorder.updates:
        expected_a, expected_b = exact_model(experiment.model_params, *reference)
        np.testing.assert_allclose(a, expected_a)
        np.testing.assert_allclose(b, expected_b)
    run = run_one(experiment, scenario, spec)
    design, arm = run.metrics['stability']['design'], run.metrics['stability']['arm']
    assert design['updates'] == len(recorder.updates)
    # Designed on the arm's own Jacobian at the reference: both checks see the same model.
    assert design['min_damping_ratio'] == pytest.approx(arm['min_damping_ratio'])


def test_default_experiment_file():
    experiment = load_experiment()
    assert [s.name for s in experiment.scenarios] == PAPER_ARM_SCENARIOS
    labels = [spec.label for spec in experiment.controllers]
    assert {'lqr_paper', 'lqrfl_paper', 'lqr_flmean', 'lqr_exact', 'lqrfl_exact', 'pd',
            'computed_torque'} <= set(labels)
    assert experiment.tau_max == 10.0 and experiment.seed == 0


@pytest.mark.parametrize('data, match', [
    ({'controllers': ['pd'], 'speed': 1}, 'unknown experiment keys'),
    ({'controllers': ['pd'], 'scenarios': ['moon']}, 'unknown scenario'),
    ({'controllers': ['pd', 'pd']}, 'distinct'),
    ({'controllers': [{'controller': 'pd', 'feedforward': True}]}, 'does not take'),
    ({'controllers': ['nope']}, 'unknown controller'),
    ({'controllers': []}, 'non-empty list'),
    ({'controllers': ['pd'], 'seed': -1}, 'seed'),
    ({'controllers': ['pd'], 'tau_max': 0}, 'tau_max'),
])
def test_experiment_file_refusals(data, match):
    with pytest.raises(ValueError, match=match):
        experiment_from_dict(data)


def test_selection_refuses_unknown_names():
    experiment = experiment_from_dict(quick())
    with pytest.raises(ExperimentError, match='unknown controller'):
        experiment.select(controllers=['lqr'])
    assert [s.name for s in experiment.select(scenarios=['circle']).scenarios] == ['circle']


def test_progress_bar_text():
    stream = io.StringIO()
    for done in (1, 2):
        progress_bar(done, 2, 'table4 / pd', stream, width=10)
    assert stream.getvalue().endswith('] 2/2 table4 / pd' + ' ' * 29 + '\n')
    assert '[#####.....] 1/2' in stream.getvalue()


def test_command_line(tmp_path, capsys):
    config = tmp_path / 'mini.yaml'
    config.write_text(yaml.safe_dump(quick(max_duration=0.5)))
    out = tmp_path / 'out'
    code = main(['experiment', '--config', str(config), '--out', str(out), '--jobs', '1',
                 '--scenarios', 'table4', '--controllers', 'pd', 'lqr_paper'])
    assert code == 0
    assert '2 runs' in capsys.readouterr().out
    report = (out / 'report.md').read_text()
    assert '--scenarios table4 --controllers pd lqr_paper' in report
    assert main(['experiment', '--config', str(config), '--scenarios', 'moon']) == 2


def test_the_summary_pairs_lqrfl_with_plain_lqr_and_with_its_mean_weights():
    experiment = load_experiment()
    assert fuzzy_pairs(experiment.controllers) == (
        ('lqrfl_paper', 'lqr_paper'), ('lqrfl_paper', 'lqr_flmean'),
        ('lqrfl_exact', 'lqr_exact'), ('lqrfl_exact_ff', 'lqr_exact_ff'))


def test_the_arms_as_built_run_offline_with_every_controller():
    # The vertical arm and the real-motors arm at 1 kHz (the Coulomb law of real_motors is
    # too stiff for RK4 at the quick rates), half a second each.
    experiment = experiment_from_dict(
        {'controllers': CONTROLLERS, 'scenarios': ['vertical', 'real_motors'],
         'max_duration': 0.5, 'seed': 3}, source='built arms')
    runs = run_experiment(experiment, jobs=2, progress=None)
    assert len(runs) == 2 * len(LABELS)
    for run in runs:
        assert run.error is None, (run.scenario, run.controller, run.error)
        assert np.isfinite(run.metrics['rms_error_deg_overall'])


def test_report_head_names_the_file_and_the_command_when_there_is_one():
    from lqrfl_ros.analysis.report_head import report_head
    assert report_head('T', 'What it is.', 'Campaign', 'c.yaml', 'lqrfl robustness') == [
        '# T', '', 'What it is.', '', '- Campaign file: `c.yaml`',
        '- Re-run: `lqrfl robustness`']
    assert report_head('T', '', 'Score', 's.yaml') == ['# T', '', '- Score file: `s.yaml`']
