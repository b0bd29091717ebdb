"""
Comparisons by condition: strata of a sampled parameter, and paired tests within them.

A campaign's arms differ in many parameters at once; a statistic pooled over all of them
can hide a controller that wins on some conditions and loses on others. :func:`stratify`
cuts the arms by one sampled parameter: by value when it takes few distinct values (a
``choice`` distribution), else by quantile bins whose edges are returned. Within a
stratum, :func:`paired_difference` compares two controllers arm by arm (the same arms
under both), and :func:`holm` corrects the p values of a family of such tests.
"""

from dataclasses import dataclass

from lqrfl_ros.core.validation import as_count
import numpy as np
from scipy import stats

#: Quantile bins of a continuous parameter unless asked otherwise.
DEFAULT_BINS = 4
# Resamples of the bootstrap interval, and its generator's seed (the numbers repeat).
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0


class StrataError(ValueError):
    """A stratification that cannot be made; the message says what to fix."""


@dataclass(frozen=True)
class Stratum:
    """
    The arms of one condition.

    ``value`` is the parameter's value for a stratum by value (``edges`` None), ``edges``
    the ``[lo, hi]`` of a quantile bin (``value`` None; the results' ``bin``); ``index``
    the arms in it. ``param`` None is the whole campaign.
    """

    param: object
    value: object
    edges: object
    index: np.ndarray

    def label(self):
        """Return the stratum as a report's row names it."""
        if self.param is None:
            return 'all'
        if self.edges is None:
            return f'{self.param} = {self.value:g}'
        return f'{self.param} in [{self.edges[0]:.4g}, {self.edges[1]:.4g}]'


def stratum_label(row):
    """Return the stratum of a result row (``param``, ``value``, ``bin``) as tables name it."""
    return Stratum(row['param'], row['value'], row['bin'], None).label()


def whole(count):
    """Return the stratum of all ``count`` arms."""
    return Stratum(None, None, None, np.arange(int(count)))


def stratify(param, values, bins=DEFAULT_BINS, discrete=None):
    """
    Return the strata of ``values``, the parameter ``param`` of every arm, in order.

    :param bins: quantile bins of a continuous parameter (>= 2).
    :param discrete: True to cut by value, False by bins; None cuts by value when there are
        at most ``bins`` distinct values.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim != 1 or len(values) == 0:
        raise StrataError(f'stratify {param!r}: need a 1-D array of at least one value, '
                          f'got shape {values.shape}')
    if not np.isfinite(values).all():
        raise StrataError(f'stratify {param!r}: the values must be finite')
    as_count(bins, f'stratify {param!r}: bins', StrataError, minimum=2)
    distinct = np.unique(values)
    if discrete is None:
        discrete = len(distinct) <= bins
    if discrete:
        return [Stratum(param, float(value), None, np.flatnonzero(values == value))
                for value in distinct]
    edges = np.quantile(values, np.linspace(0.0, 1.0, bins + 1))
    # Each arm goes to the last bin whose lower edge it reaches; the top edge closes the
    # last bin. Repeated edges (many equal values) leave some bins empty: they are dropped.
    which = np.clip(np.searchsorted(edges, values, side='right') - 1, 0, bins - 1)
    strata = []
    for k in range(bins):
        index = np.flatnonzero(which == k)
        if len(index):
            strata.append(Stratum(param, None, [float(edges[k]), float(edges[k + 1])],
                                  index))
    return strata


def paired_difference(a, b, level=0.95):
    """
    Compare ``a`` against ``b``, one value of each per arm, on the arms where both are finite.

    :returns: ``{'n', 'median_rel_diff_pct', 'ci95', 'p_wilcoxon'}``: the median over the
        arms of ``100 (a - b) / b``, its percentile bootstrap interval, and the two-sided
        Wilcoxon signed-rank p value of ``a - b`` (1 when every difference is zero; NaN
        with no arm).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise StrataError(f'paired_difference needs two 1-D arrays of one length, got '
                          f'shapes {a.shape} and {b.shape}')
    keep = np.isfinite(a) & np.isfinite(b) & (b != 0.0)
    a, b = a[keep], b[keep]
    n = int(len(a))
    if n == 0:
        return {'n': 0, 'median_rel_diff_pct': float('nan'),
                'ci95': [float('nan'), float('nan')], 'p_wilcoxon': float('nan')}
    median, low, high = median_interval(100.0 * (a - b) / b, level)
    p = 1.0 if not np.any(a - b) else float(stats.wilcoxon(a, b).pvalue)
    return {'n': n, 'median_rel_diff_pct': median, 'ci95': [low, high], 'p_wilcoxon': p}


def median_interval(values, level=0.95):
    """
    Return ``(median, low, high)``: the median of ``values`` and its bootstrap interval.

    The percentile bootstrap of :data:`BOOTSTRAP_RESAMPLES` resamples, seeded (the numbers
    repeat); the interval is NaN with fewer than two values or a non-finite one, and the
    value itself when they are all equal.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim != 1 or len(values) == 0:
        raise StrataError(f'median_interval needs a 1-D array of at least one value, got '
                          f'shape {values.shape}')
    median = float(np.median(values))
    if len(values) < 2 or not np.isfinite(values).all():
        return median, float('nan'), float('nan')
    if np.ptp(values) == 0.0:
        return median, median, median
    result = stats.bootstrap((values,), np.median, confidence_level=level,
                             n_resamples=BOOTSTRAP_RESAMPLES, method='percentile',
                             rng=np.random.default_rng(BOOTSTRAP_SEED))
    return median, float(result.confidence_interval.low), float(result.confidence_interval.high)


def holm(p_values):
    """
    Return the Holm-Bonferroni adjusted ``p_values`` (NaN stays NaN and is not counted).

    The ``k``-th smallest of ``m`` p values becomes ``max_{j <= k} min(1, (m - j + 1) p_j)``.
    """
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1:
        raise StrataError(f'holm needs a 1-D array of p values, got shape {p.shape}')
    adjusted = np.full(p.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(p))
    m = len(finite)
    if m == 0:
        return adjusted
    order = finite[np.argsort(p[finite], kind='stable')]
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted[order] = np.maximum.accumulate(scaled)
    return adjusted


def stratum_fields(stratum):
    """Return the ``param``, ``value`` and ``bin`` fields of a result row of ``stratum``."""
    return {'param': stratum.param, 'value': stratum.value, 'bin': stratum.edges}


def paired_rows(a, b, values_a, values_b, strata, metric, scenario):
    """
    Return one pair row per stratum: controller ``a`` against ``b`` on ``metric``.

    ``values_a`` and ``values_b`` hold the metric of every arm under each (the same arms,
    in the order of the strata's indices). A row has the fields ``a, b, scenario, param,
    value, bin, n, metric, median_rel_diff_pct, ci95, p_wilcoxon``; :func:`with_holm` adds
    ``p_holm``.
    """
    values_a, values_b = np.asarray(values_a, dtype=float), np.asarray(values_b, dtype=float)
    rows = []
    for stratum in strata:
        row = {'a': a, 'b': b, 'scenario': scenario}
        row.update(stratum_fields(stratum))
        test = paired_difference(values_a[stratum.index], values_b[stratum.index])
        row.update(n=test['n'], metric=metric)
        row.update((key, test[key]) for key in ('median_rel_diff_pct', 'ci95', 'p_wilcoxon'))
        rows.append(row)
    return rows


def with_holm(rows):
    """
    Return ``rows`` with ``p_holm``: Holm's correction within each family.

    A family is every row of one pair ``(a, b)`` and one metric: all its scenarios and
    strata, the whole-campaign rows included.
    """
    families = {}
    for k, row in enumerate(rows):
        families.setdefault((row['a'], row['b'], row['metric']), []).append(k)
    rows = [dict(row) for row in rows]
    for members in families.values():
        adjusted = holm([rows[k]['p_wilcoxon'] for k in members])
        for k, p in zip(members, adjusted):
            rows[k]['p_holm'] = float(p)
    return rows
