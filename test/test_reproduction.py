"""The offline reproduction of Table 4 and the ``lqrfl reproduce`` command."""

import json

from lqrfl_ros.analysis.reproduction import (comparison_table, json_metrics, METRIC_KEYS,
                                             PAPER_TABLE4, run_table4, table4_metrics)
from lqrfl_ros.cli.main import main
from lqrfl_ros.core.sim.simulation import Rates
import numpy as np
from numpy.testing import assert_allclose
import pytest

# A coarser control rate keeps the test quick; the settling claim does not depend on it.
RATES = Rates(physics=1000.0, control=500.0, supervisor=50.0)


@pytest.fixture(scope='module', params=['paper', 'exact'])
def results(request):
    return request.param, run_table4(model=request.param, rates=RATES)


def test_both_controllers_settle_at_the_target(results):
    _, runs = results
    for name, run in runs.items():
        final = np.degrees(run.q[-1])
        assert_allclose(final, [75.0, 45.0], atol=0.5, err_msg=name)
        # And they stay there: the last second is inside the 0.5 deg band.
        last_second = np.degrees(run.q[run.t >= run.t[-1] - 1.0])
        assert np.abs(last_second - [75.0, 45.0]).max() < 0.5, name


def test_metrics_layout_and_values(results):
    model, runs = results
    metrics = json_metrics(table4_metrics(runs))
    assert set(metrics) == {'LQR', 'LQR-FL'}
    for joints in metrics.values():
        assert set(joints) == {'joint1', 'joint2'}
        for values in joints.values():
            assert set(values) == set(METRIC_KEYS)
            assert 0.0 < values['td'] < values['ts'] < 10.0
    json.dumps(metrics)  # NaN became None, so the JSON is standard


def test_lqrfl_weights_stay_inside_table3_ranges(results):
    _, runs = results
    weights = np.column_stack([runs['LQR-FL'].q_diag, runs['LQR-FL'].r])
    lo = [0.98, 1.0, 0.05, 0.1, 0.8]
    hi = [1.21, 1.1, 0.3, 0.4, 0.95]
    assert np.all(weights >= lo) and np.all(weights <= hi)
    assert_allclose(runs['LQR'].q_diag, np.tile([1.0, 1.0, 0.0, 0.0], (len(runs['LQR'].t), 1)),
                    atol=0.0)


def test_comparison_table_shows_the_paper_beside_the_measurement(results):
    _, runs = results
    table = comparison_table(table4_metrics(runs))
    for name in PAPER_TABLE4:
        assert f'| {name}-1 |' in table and f'| {name}-2 |' in table
    assert '/ 6.0' in table and '/ 44.5' in table


def test_reproduce_command_writes_json_and_plots(tmp_path, capsys):
    out = tmp_path / 'table4.json'
    assert main(['reproduce', '--control-rate', '200', '--supervisor-rate', '20',
                 '--json', str(out), '--plots', str(tmp_path / 'plots')]) == 0
    printed = capsys.readouterr().out
    assert 'measured / paper' in printed
    data = json.loads(out.read_text())
    assert set(data) == {'LQR', 'LQR-FL'}
    pngs = sorted(p.name for p in (tmp_path / 'plots').glob('*.png'))
    assert pngs == ['positions.png', 'torques.png', 'velocities.png', 'weights.png']
    assert all((tmp_path / 'plots' / name).stat().st_size > 10000 for name in pngs)


def test_reproduce_refuses_bad_rates(capsys):
    assert main(['reproduce', '--control-rate', '300', '--physics-rate', '1000']) == 2
    assert 'integer multiple' in capsys.readouterr().err
