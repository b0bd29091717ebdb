"""The per-sample metrics of a campaign, from the batched loop or one scalar run."""

import math

from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.metrics import step_metrics_per_joint, tracking_metrics
import numpy as np


# The per-sample metrics of a campaign: column name, report header, value from the metrics
# that OnlineMetrics.result gives (one run: scalars and rows of 2 joints).
def _slower(metrics, key):
    """Return the larger joint's value (NaN, unsettled, if either joint's is NaN)."""
    return np.maximum(metrics['step']['joint1'][key], metrics['step']['joint2'][key])


METRICS = (
    ('itae', 'ITAE (rad s^2)', lambda m: np.sum(m['itae'], axis=-1)),
    ('rms_error_deg', 'RMS e (deg)', lambda m: m['rms_error_deg_overall']),
    ('max_error_deg', 'max e (deg)', lambda m: m['max_error_deg_overall']),
    ('final_error_deg', 'final e (deg)', lambda m: m['final_error_deg']),
    ('iae', 'IAE (rad s)', lambda m: np.sum(m['iae'], axis=-1)),
    ('control_energy', 'energy (N^2 m^2 s)', lambda m: m['control_energy']),
    ('peak_torque', 'peak tau (N m)', lambda m: np.max(m['peak_torque'], axis=-1)),
    ('saturation_pct', 'sat. (%)', lambda m: m['saturation_pct']),
)
STEP_METRICS = (
    ('ts_s', 'ts (s)', lambda m: _slower(m, 'ts')),
    ('overshoot_pct', 'OS (%)', lambda m: _slower(m, 'overshoot_pct')),
)


def metric_columns(metrics, step):
    """Return ``{column: values}`` of the campaign metrics from OnlineMetrics-style ones."""
    return {key: np.asarray(value(metrics), dtype=float)
            for key, _, value in METRICS + (STEP_METRICS if step else ())}


def offline_metrics(result, reference, tau_max):
    """Return the metrics of one scalar ``simulate`` run in the layout of OnlineMetrics."""
    metrics = tracking_metrics(result.t, result.q, result.q_ref, result.tau)
    limit = np.inf if tau_max is None else tau_max
    at_limit = np.any(np.abs(result.tau) >= limit * (1.0 - 1e-12), axis=1)
    metrics['saturation_pct'] = 100.0 * float(np.mean(at_limit))
    metrics['final_error_deg'] = math.degrees(float(np.max(np.abs(result.q_ref[-1]
                                                                  - result.q[-1]))))
    if isinstance(reference, JointStep):
        after = result.t >= reference.t_step
        metrics['step'] = step_metrics_per_joint(result.t[after], result.q[after],
                                                 result.q[after][0], reference.q_target)
    return metrics
