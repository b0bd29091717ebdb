"""The paper's Table 4 scenario: a step from rest to 75 / 45 deg, LQR against LQR-FL."""

from lqrfl_ros.analysis.json_data import json_ready
from lqrfl_ros.core.arm.arm_config import load_arm_params
from lqrfl_ros.core.control.registry import (get_controller, LQR_LABEL, lqr_name, LQRFL_LABEL,
                                             make_controller)
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.metrics import step_metrics_per_joint
from lqrfl_ros.core.sim.simulation import Rates, simulate
import numpy as np

TARGET_DEG = (75.0, 45.0)
DURATION = 10.0
# The two designs the paper compares, by their labels: plain LQR and the fuzzy-tuned one.
LABELS = (LQR_LABEL, LQRFL_LABEL)
METRIC_KEYS = ('td', 'tr', 'tp', 'ts', 'overshoot_pct', 'final_deg')

# Table 4 of the paper (doc/paper_reading.md): final value (deg) and td, tr, tp, ts (s).
PAPER_TABLE4 = {
    LQR_LABEL: {'joint1': {'final_deg': 75.1, 'td': 0.9, 'tr': 4.0, 'tp': 5.0, 'ts': 6.0},
                'joint2': {'final_deg': 44.8, 'td': 0.9, 'tr': 4.0, 'tp': 6.0, 'ts': 6.5}},
    LQRFL_LABEL: {'joint1': {'final_deg': 75.1, 'td': 0.5, 'tr': 1.8, 'tp': 2.0, 'ts': 2.0},
                  'joint2': {'final_deg': 44.5, 'td': 0.4, 'tr': 1.5, 'tp': 2.5, 'ts': 2.5}},
}


def step_reference():
    """Return the Table 4 reference: a step at t = 0 from rest at zero to 75 / 45 deg."""
    return JointStep(np.radians(TARGET_DEG))


def table4_controllers(model='paper'):
    """Return the registry names of plain LQR and LQR-FL on ``model`` (:data:`LABELS` order)."""
    return tuple(lqr_name(supervised, model) for supervised in (False, True))


def run_table4(model='paper', rates=Rates(), params=None):
    """Simulate both controllers on the Table 4 step; return ``{label: SimResult}``."""
    # The arm of config/params.yaml, the one the node suite simulates.
    params = params if params is not None else load_arm_params()
    results = {}
    for name in table4_controllers(model):
        controller, tuner = make_controller(name, params)
        results[get_controller(name).label] = simulate(
            params, step_reference(), controller, DURATION, rates=rates, tuner=tuner,
            x0=np.zeros(4))
    return results


def table4_metrics(results):
    """Return ``{controller: {'joint1': {...}, 'joint2': {...}}}`` from simulation results."""
    return {name: step_metrics_per_joint(result.t, result.q, np.zeros(2),
                                         np.radians(TARGET_DEG))
            for name, result in results.items()}


def _cell(value, digits=2):
    return 'n/a' if value is None or not np.isfinite(value) else f'{value:.{digits}f}'


def comparison_table(metrics, title='measured'):
    """Return a Markdown table of measured metrics beside the paper's Table 4."""
    lines = [f'| Joint | In (deg) | Final (deg) {title} / paper | td (s) | tr (s) | tp (s) '
             f'| ts (s) | overshoot (%) |',
             '|---|---|---|---|---|---|---|---|']
    for name in LABELS:
        for index, joint in enumerate(('joint1', 'joint2')):
            ours, paper = metrics[name][joint], PAPER_TABLE4[name][joint]
            times = ' | '.join(f'{_cell(ours[key])} / {_cell(paper[key], 1)}'
                               for key in ('td', 'tr', 'tp', 'ts'))
            lines.append(f'| {name}-{index + 1} | {TARGET_DEG[index]:.0f} | '
                         f'{_cell(ours["final_deg"])} / {paper["final_deg"]} | {times} | '
                         f'{_cell(ours["overshoot_pct"])} |')
    return '\n'.join(lines)


def json_metrics(metrics):
    """Return the metrics in the ``--json`` layout, NaN written as None."""
    return json_ready({name: {joint: {key: values[key] for key in METRIC_KEYS}
                              for joint, values in joints.items()}
                       for name, joints in metrics.items()})
