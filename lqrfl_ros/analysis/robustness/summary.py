"""The statistics of one controller on one scenario over a campaign's samples."""

import math

import numpy as np


def is_step(scenario):
    """Return whether ``scenario`` is a step (it then has settling and overshoot metrics)."""
    return scenario.trajectory.get('type') == 'step'


def verdicts(campaign, pair):
    """Return per sample ``(unstable, success)`` boolean arrays."""
    return sample_verdicts(campaign.success, pair.columns, pair.errors)


def sample_verdicts(criteria, columns, errors):
    """
    Return per sample ``(unstable, success)`` boolean arrays of metric ``columns``.

    ``criteria`` has ``final_error_deg``, ``max_saturation_pct`` and ``divergence_deg``
    (a campaign's ``Success``); ``errors[i]`` is None or why sample ``i`` failed.
    """
    failed = np.array([error is not None for error in errors], dtype=bool)
    with np.errstate(invalid='ignore'):
        unstable = failed | ~np.isfinite(columns['final_error_deg']) | (
            columns['max_error_deg'] > criteria.divergence_deg)
        success = ~unstable & (columns['final_error_deg'] <= criteria.final_error_deg) & (
            columns['saturation_pct'] <= criteria.max_saturation_pct)
    return unstable, success


def cvar(values, level=0.95):
    """Return the mean of the worst ``1 - level`` share of ``values`` (at least one value)."""
    ordered = np.sort(values)
    tail = max(1, int(math.ceil((1.0 - level) * len(ordered))))
    return float(np.mean(ordered[-tail:]))


def order_statistic(values, share):
    """
    Return the smallest value with at least ``share`` of ``values`` at or below it.

    The nearest-rank percentile: always one of the values, so a sample that failed
    (inf) is counted, never interpolated with a finite one.
    """
    ordered = np.sort(values)
    return float(ordered[max(0, int(math.ceil(share * len(ordered))) - 1)])


def metric_values(pair, key):
    """
    Return metric ``key`` of every sample of ``pair``, inf where it failed or is NaN.

    A failed sample, and a metric a sample never reached (a settling time of a response
    that never settled), count as inf.
    """
    failed = np.array([error is not None for error in pair.errors], dtype=bool)
    values = pair.columns[key]
    return np.where(failed | np.isnan(values), np.inf, values)


def pair_summary(campaign, pair):
    """
    Return the statistics of one controller on one scenario.

    The metrics are those of :func:`metric_values` (inf where a sample failed);
    ``median`` and ``p95`` are nearest-rank percentiles (:func:`order_statistic`).
    """
    unstable, success = verdicts(campaign, pair)
    failed = np.array([error is not None for error in pair.errors], dtype=bool)
    stats = {}
    for key in pair.columns:
        values = metric_values(pair, key)
        stats[key] = {'median': order_statistic(values, 0.5),
                      'p95': order_statistic(values, 0.95),
                      'worst': float(np.max(values)), 'nominal': pair.nominal.get(key)}
    itae = metric_values(pair, 'itae')
    worst = int(np.argmax(itae))
    success_pct = 100.0 * float(np.mean(success))
    return {'controller': pair.spec.label, 'scenario': pair.scenario.name,
            'samples': len(pair.errors), 'success_pct': success_pct,
            'unstable': int(np.sum(unstable)), 'failed': int(np.sum(failed)),
            'passes': bool(not unstable.any()
                           and success_pct >= campaign.success.min_success_pct),
            'cvar95_itae': cvar(itae), 'metrics': stats,
            'worst_sample': {'index': worst, 'seed': campaign.seed,
                             'itae': float(itae[worst]), 'error': pair.errors[worst]},
            'nominal_error': pair.nominal.get('error')}
