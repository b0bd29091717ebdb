"""``lqrfl robustness``: campaign files, sampling, workers and Dask, outputs, replay, refusals."""

import csv
import json

from lqrfl_ros.analysis.robustness.campaign import campaign_from_dict, load_campaign
from lqrfl_ros.analysis.robustness.chunks import run_campaign
from lqrfl_ros.analysis.robustness.distributions import parse_distribution
from lqrfl_ros.analysis.robustness.errors import RobustnessError
from lqrfl_ros.analysis.robustness.parameters import PARAMETERS
from lqrfl_ros.analysis.robustness.sampling import sample_inputs
from lqrfl_ros.cli.main import main
import numpy as np
import pytest
import yaml

# Small and quick: 6 samples in chunks of 4 (two chunks, the second short), 0.3 s runs.
QUICK = {
    'samples': 6, 'seed': 11, 'chunk_size': 4, 'overlay_samples': 3,
    'scenarios': ['table4', 'circle'], 'controllers': ['lqrfl_paper', 'pd'],
    'rates': {'physics': 1000.0, 'control': 500.0, 'supervisor': 100.0},
    'max_duration': 0.3,
    'uncertain': {'m1': '+/- 20 %', 'm2': {'std': 0.03}, 'iz2': [0.014, 0.018],
                  'payload': {'uniform': [0.0, 0.2]}, 'noise_q_deg': 0.1,
                  'disturbance_torque': {'uniform': [-0.5, 0.5]},
                  'disturbance_start': 0.1, 'disturbance_duration': 0.05},
    'success': {'final_error_deg': 90.0},
}


def write_config(tmp_path, data, name='campaign.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def assert_refused(tmp_path, capsys, data, arguments, message):
    """Run ``lqrfl robustness`` on campaign ``data``: exit 2 and one line with ``message``."""
    config = write_config(tmp_path, data)
    code = main(['robustness', '--config', str(config), '--out', str(tmp_path / 'out'),
                 '--quiet'] + arguments)
    error = capsys.readouterr().err
    assert code == 2
    assert error.count('\n') == 1 and error.startswith('lqrfl robustness: error: '), error
    assert message in error, error


def columns_text(pairs):
    """Return every sample's metrics as text, where NaN equals NaN."""
    return {key: {name: repr(values.tolist()) for name, values in pair.columns.items()}
            for key, pair in pairs.items()}


@pytest.fixture(scope='module')
def campaign():
    return campaign_from_dict(QUICK, source='quick')


@pytest.fixture(scope='module')
def in_process(campaign):
    return run_campaign(campaign, workers=1)


def test_same_numbers_on_one_or_two_local_workers(campaign, in_process):
    assert columns_text(run_campaign(campaign, workers=2)) == columns_text(in_process)
    pair = in_process[(0, 0)]
    assert len(pair.errors) == 6 and pair.errors == [None] * 6
    assert sorted(pair.traces) == [-1, 0, 1, 2]


def test_same_numbers_on_a_dask_cluster(campaign, in_process):
    """
    Two worker processes of a local Dask cluster run the chunks; the numbers are the same.

    The workers fork from a fresh forkserver, as the local worker pools do: a fork of the
    test process itself, whose threads (pytest-xdist's, the middleware's of earlier ROS
    tests) may hold a lock at that instant, left a worker hung on its stdout's lock.
    """
    dask = pytest.importorskip('dask')
    distributed = pytest.importorskip('distributed')
    # One scenario: its four chunks are enough to use both workers.
    step = campaign.select(scenarios=['table4'])
    with dask.config.set({'distributed.worker.multiprocessing-method': 'forkserver'}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        on_cluster = run_campaign(step, scheduler=client)
        assert len(client.scheduler_info()['workers']) == 2
    assert columns_text(on_cluster) == {key: value for key, value in
                                        columns_text(in_process).items() if key[0] == 0}


def test_a_sample_is_the_same_arm_whatever_the_campaign_size(campaign):
    larger = campaign.select(samples=50)
    scenario = campaign.scenarios[0]
    assert sample_inputs(larger, scenario, 4) == sample_inputs(campaign, scenario, 4)
    assert sample_inputs(campaign.select(seed=12), scenario, 4) != sample_inputs(
        campaign, scenario, 4)
    values = [sample_inputs(larger, scenario, index).values for index in range(50)]
    m1 = np.array([value['m1'] for value in values])
    assert np.all(np.abs(m1 / 0.53 - 1.0) <= 0.2) and m1.std() > 0.02
    assert {value['iz2'] for value in values} == {0.014, 0.018}
    assert all(value['noise_q_deg'] == 0.1 for value in values)
    # The payload sits at the tip: more mass on link 2, its centre of mass further out.
    sample = sample_inputs(larger, scenario, 0)
    assert sample.plant.m2 == pytest.approx(sample.values['m2'] + sample.values['payload'])
    assert sample.plant.r2 > sample.values['r2']


def test_command_line_outputs_and_replay(tmp_path, capsys):
    config = write_config(tmp_path, QUICK)
    out = tmp_path / 'new' / 'nested'
    assert main(['robustness', '--config', str(config), '--out', str(out), '--workers', '1',
                 '--scenarios', 'table4', '--quiet']) == 0
    printed = capsys.readouterr().out
    assert '12 runs' in printed
    report = (out / 'report.md').read_text()
    for text in ('## Uncertainty', '## Summary', '### table4', '| lqrfl_paper |',
                 'CVaR95 ITAE', '--replay'):
        assert text in report, text
    with open(out / 'samples.csv') as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 6 * 2
    assert set(PARAMETERS) | {'itae', 'success', 'noise_seed'} <= set(rows[0])
    results = json.loads((out / 'results.json').read_text())
    worst = results['results'][0]['worst_sample']
    assert 0 <= worst['index'] < 6 and worst['seed'] == 11
    for kind in ('overlay', 'itae_ecdf', 'boxes'):
        assert (out / 'plots' / f'table4_{kind}.png').stat().st_size > 0
    code = main(['robustness', '--config', str(config), '--replay', str(worst['index']),
                 '--controllers', 'lqrfl_paper', '--scenarios', 'table4'])
    printed = capsys.readouterr().out
    assert code == 0 and 'agree' in printed and 'DIFFER' not in printed
    assert 'ITAE' in printed and 'ts (s)' in printed


def edited(**changes):
    data = json.loads(json.dumps(QUICK))
    for key, value in changes.items():
        if key == 'uncertain':
            data['uncertain'] = value
        else:
            data[key] = value
    return data


@pytest.mark.parametrize('data, arguments, message', [
    (edited(uncertain={'mass1': '+/- 5 %'}), [], "unknown uncertain parameter(s) ['mass1']"),
    (edited(uncertain={'m2': {'std': -0.1}}), [], 'std must be >= 0'),
    (edited(uncertain={'iz1': '+/- 120 %'}), [], 'makes iz1 non-positive'),
    (edited(uncertain={'m1': '+/- 100 %'}), [], 'makes m1 non-positive'),
    (edited(uncertain={'m1': {'mean': 0.1, 'std': 0.05}}), [], 'makes m1 non-positive'),
    (edited(uncertain={'payload': {'uniform': [-0.1, 0.1]}}), [], 'makes payload negative'),
    (edited(uncertain={'m1': 'lots'}), [], 'is not a distribution'),
    (QUICK, ['--controllers', 'nope'], "unknown controller 'nope'"),
    (QUICK, ['--scenarios', 'moon'], "unknown scenario 'moon'"),
    (edited(controllers=['nope']), [], "unknown controller 'nope'"),
    (edited(scenarios=['moon']), [], "unknown scenario 'moon'"),
    (QUICK, ['--replay', '-1'], '--replay needs a sample index >= 0'),
    (edited(engine='bullet'), [], "engine must be one of ['builtin', 'mujoco'], got 'bullet'"),
])
def test_bad_input_is_one_clear_line_and_exit_2(tmp_path, capsys, data, arguments, message):
    assert_refused(tmp_path, capsys, data, arguments, message)


@pytest.mark.parametrize('spec, kind, values', [
    ('+/- 12.5 %', 'percent', (12.5,)), ({'std': 0.2}, 'normal', (None, 0.2)),
    ({'mean': 1.0, 'std': 0.2}, 'normal', (1.0, 0.2)), ({'uniform': [1, 2]}, 'uniform', (1, 2)),
    ([1, 2, 3], 'choice', (1.0, 2.0, 3.0)), (0.5, 'fixed', (0.5,)),
])
def test_distribution_formats(spec, kind, values):
    distribution = parse_distribution(spec, 'x')
    assert distribution.kind == kind and distribution.values == values


def test_default_campaign_file():
    campaign = load_campaign()
    labels = [spec.label for spec in campaign.controllers]
    assert {'lqr_paper', 'lqrfl_paper', 'lqr_exact', 'lqrfl_exact', 'lqr_exact_ff',
            'lqrfl_exact_ff', 'lqr_flmean', 'pd', 'computed_torque'} == set(labels)
    assert campaign.samples >= 500 and len(campaign.scenarios) >= 3
    assert campaign.compare.pairs == (('lqrfl_paper', 'lqr_flmean'),)
    assert campaign.compare.by == ('payload', 'noise_q_deg', 'disturbance_torque')
    with pytest.raises(RobustnessError, match='unknown campaign keys'):
        campaign_from_dict(dict(QUICK, speed=2))


def test_the_draw_of_a_parameter_keeps_its_place_when_others_are_added():
    # A sample's generator of a parameter is seeded with its position in PARAMETERS: the
    # links, payload, noise and pulse keep the positions they had before the arm as built
    # and the drive joined, so a campaign of them draws the arms it drew then.
    assert PARAMETERS[:17] == ('m1', 'm2', 'l1', 'l2', 'r1', 'r2', 'iz1', 'iz2', 'payload',
                               'noise_q_deg', 'noise_dq_deg', 'disturbance_torque',
                               'disturbance_start', 'disturbance_duration', 'gravity', 'b1',
                               'b2')


def test_a_campaign_on_the_real_motors_arm_draws_its_friction_and_drive_and_replays():
    data = {'samples': 4, 'seed': 5, 'chunk_size': 4, 'overlay_samples': 0,
            'scenarios': ['real_motors'], 'controllers': ['lqrfl_paper', 'pd', 'lqr_exact'],
            'max_duration': 0.3, 'uncertain': {
                'b1': '+/- 50 %', 'fc2': {'uniform': [0.0, 0.1]},
                'torque_lag': {'uniform': [0.0, 0.01]}, 'delay_steps': [0, 2, 5],
                'encoder_counts': [0, 4096]},
            'success': {'final_error_deg': 90.0}}
    campaign = campaign_from_dict(data, source='real motors')
    scenario = campaign.scenarios[0]
    samples = [sample_inputs(campaign, scenario, index) for index in range(4)]
    for sample in samples:
        # Around the scenario's arm: gravity and its friction, the drawn terms.
        assert sample.plant.gravity == 9.81
        assert abs(sample.plant.b1 / 0.011 - 1.0) <= 0.5
        assert sample.drive.delay_steps in (0, 2, 5)
        assert sample.drive.encoder_counts in (0, 4096)
        assert 0.0 <= sample.drive.torque_lag <= 0.01
    assert len({sample.drive for sample in samples}) > 1
    # The batched loop with a drive per sample is the scalar loop, sample by sample; LQR on
    # the exact model relinearizes with the arm's gravity and viscous friction in both.
    lines = []
    from lqrfl_ros.analysis.robustness.replay import replay
    assert replay(campaign, 2, write=lines.append)
    assert not any('DIFFER' in line for line in lines), lines


def _engine_campaign(scenario, engine):
    """Return a 3-sample, 1 s campaign of ``scenario`` stepped by ``engine``."""
    return campaign_from_dict({
        'samples': 3, 'seed': 2, 'chunk_size': 3, 'overlay_samples': 0,
        'scenarios': [scenario], 'controllers': ['lqrfl_paper', 'pd'], 'max_duration': 1.0,
        'uncertain': {'m1': '+/- 20 %', 'iz2': '+/- 20 %', 'payload': [0.0, 0.2],
                      'noise_q_deg': 0.05},
        'success': {'final_error_deg': 90.0}, 'engine': engine}, source=engine)


# The paper's arm: both engines run the same RK4 on the same equations, to rounding (1e-9
# rad over 10 s of random torques, test_engines.py), which the closed loop does not grow.
# The real_motors arm: MuJoCo holds the Coulomb law over each physics step where the
# builtin RK4 evaluates it at every stage, a first-order error (below 1e-3 rad on a 1 s
# free swing, test_engines.py) that moves the two runs apart by about 1e-3 deg and the
# metrics by up to 1.6e-4 of their values (measured); 1e-3 leaves a margin of 6.
@pytest.mark.parametrize('scenario, rtol', [('table4', 1e-9), ('real_motors', 1e-3)])
def test_a_campaign_on_mujoco_gives_each_arm_the_builtin_engines_metrics(scenario, rtol):
    pytest.importorskip('mujoco')
    builtin = run_campaign(_engine_campaign(scenario, 'builtin'))
    mujoco = run_campaign(_engine_campaign(scenario, 'mujoco'))
    assert sorted(builtin) == sorted(mujoco) == [(0, 0), (0, 1)]
    for key, ours in builtin.items():
        theirs = mujoco[key]
        assert ours.errors == theirs.errors == [None] * 3
        for name, values in ours.columns.items():
            np.testing.assert_allclose(theirs.columns[name], values, rtol=rtol, atol=1e-12,
                                       err_msg=f'{key} {name}')
            if name in ours.nominal:
                assert theirs.nominal[name] == pytest.approx(ours.nominal[name], rel=rtol,
                                                             abs=1e-12, nan_ok=True), name


def test_the_engine_of_a_campaign_is_in_its_report_and_results(tmp_path, capsys):
    pytest.importorskip('mujoco')
    config = write_config(tmp_path, edited(engine='mujoco', samples=2, chunk_size=2,
                                           overlay_samples=0, controllers=['pd'],
                                           scenarios=['table4'], max_duration=0.1))
    assert main(['robustness', '--config', str(config), '--out', str(tmp_path), '--workers',
                 '1', '--quiet']) == 0
    capsys.readouterr()
    assert json.loads((tmp_path / 'results.json').read_text())['campaign']['engine'] == \
        'mujoco'
    assert 'physics engine mujoco' in (tmp_path / 'report.md').read_text()
    assert campaign_from_dict(QUICK).engine == 'builtin'
