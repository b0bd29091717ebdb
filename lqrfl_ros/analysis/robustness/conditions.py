"""
A campaign by condition: its statistics per stratum of a sampled parameter, and pairs.

A pooled statistic can hide a controller that wins on some conditions and loses on
others. A :class:`Comparison` names the sampled parameters to stratify by (keys of the
campaign's ``uncertain``), the quantile bins of a continuous one, and the pairs of
controllers to compare arm by arm; :func:`strata_rows` and :func:`pair_rows` give the rows
of ``results.json``'s ``strata`` and ``pairs``. A parameter drawn from a list of values is
cut by value, any other by quantile bins (``analysis/strata.py``).
"""

from dataclasses import dataclass, replace

from lqrfl_ros.analysis.robustness.errors import RobustnessError
from lqrfl_ros.analysis.robustness.sampling import sample_inputs
from lqrfl_ros.analysis.robustness.summary import metric_values, order_statistic, verdicts
from lqrfl_ros.analysis.strata import (DEFAULT_BINS, paired_rows, stratify, stratum_fields,
                                       whole, with_holm)
from lqrfl_ros.core.validation import as_count
import numpy as np

#: The metrics every pair is compared on.
PAIR_METRICS = ('itae', 'control_energy')
_KEYS = {'by', 'bins', 'pairs'}


@dataclass(frozen=True)
class Comparison:
    """The parameters to stratify by, the bins of a continuous one, the pairs to compare."""

    by: tuple = ()
    bins: int = DEFAULT_BINS
    pairs: tuple = ()

    def override(self, by=None, bins=None, pairs=None):
        """Return a copy with the given fields replaced (None keeps this one's)."""
        return replace(self, by=self.by if by is None else tuple(by),
                       bins=self.bins if bins is None else bins,
                       pairs=self.pairs if pairs is None else tuple(map(tuple, pairs)))

    def among(self, labels):
        """Return a copy with only the pairs whose two controllers are in ``labels``."""
        return replace(self, pairs=tuple(pair for pair in self.pairs
                                         if set(pair) <= set(labels)))


def comparison_from_dict(data):
    """Return the :class:`Comparison` of a campaign file's ``compare`` mapping (unchecked)."""
    if data is None:
        return Comparison()
    if not isinstance(data, dict) or set(data) - _KEYS:
        raise RobustnessError(f'compare must be a mapping with some of {sorted(_KEYS)}, got '
                              f'{data!r}')
    by = data.get('by', [])
    if not isinstance(by, list) or not all(isinstance(name, str) for name in by):
        raise RobustnessError(f'compare.by must be a list of parameter names, got {by!r}')
    pairs = data.get('pairs', [])
    if not isinstance(pairs, list) or not all(
            isinstance(pair, list) and len(pair) == 2
            and all(isinstance(label, str) for label in pair) for pair in pairs):
        raise RobustnessError(f'compare.pairs must be a list of [A, B] controller labels, '
                              f'got {pairs!r}')
    return Comparison(tuple(by), data.get('bins', DEFAULT_BINS),
                      tuple(tuple(pair) for pair in pairs))


def check_comparison(campaign, comparison, where='compare.'):
    """
    Return ``comparison``, each name once, if ``campaign`` can make it, else raise.

    Every ``by`` must be a key of the campaign's ``uncertain``, every pair name two
    different controllers the campaign runs, and ``bins`` be an integer >= 2. ``where``
    prefixes the names in the messages (``compare.`` in a file, ``--`` on the command line).
    """
    as_count(comparison.bins, f'{where}bins', RobustnessError, minimum=2)
    uncertain = campaign.uncertain_names
    for name in comparison.by:
        if name not in uncertain:
            raise RobustnessError(f'{where}by {name}: not a sampled parameter of this '
                                  f'campaign; its uncertain parameters are {list(uncertain)}')
    labels = [spec.label for spec in campaign.controllers]
    for a, b in comparison.pairs:
        for label in (a, b):
            if label not in labels:
                raise RobustnessError(f'{where}pair {a} {b}: this campaign does not run '
                                      f'{label!r}; it runs {labels}')
        if a == b:
            raise RobustnessError(f'{where}pair {a} {b}: compare two different controllers')
    # A parameter or pair named twice is made once (it would count twice in Holm's family).
    return replace(comparison, by=tuple(dict.fromkeys(comparison.by)),
                   pairs=tuple(dict.fromkeys(comparison.pairs)))


def campaign_strata(campaign, comparison, scenario, indices=None):
    """
    Return the strata of ``scenario``'s samples: all of them, then by each ``by``.

    :param indices: the sample indices (default: the campaign's, 0 to N - 1); a stratum's
        ``index`` holds positions in it.
    """
    indices = range(campaign.samples) if indices is None else indices
    strata = [whole(len(indices))]
    if not comparison.by:
        return strata
    kinds = dict(campaign.uncertain)
    samples = [sample_inputs(campaign, scenario, index).values for index in indices]
    for name in comparison.by:
        strata += stratify(name, [values[name] for values in samples], comparison.bins,
                           discrete=kinds[name].kind in ('choice', 'fixed'))
    return strata


def strata_rows(campaign, results, strata):
    """
    Return the ``strata`` rows: per scenario, stratum and controller, its statistics.

    :param results: ``{(scenario index, controller index): PairResult}``.
    :param strata: ``{scenario index: [Stratum]}`` (:func:`campaign_strata`).
    """
    rows = []
    for i, scenario in enumerate(campaign.scenarios):
        for stratum in strata[i]:
            for j, spec in enumerate(campaign.controllers):
                result = results[(i, j)]
                _, success = verdicts(campaign, result)
                itae = metric_values(result, 'itae')[stratum.index]
                energy = metric_values(result, 'control_energy')[stratum.index]
                row = stratum_fields(stratum)
                row.update(scenario=scenario.name, controller=spec.label,
                           n=int(len(stratum.index)),
                           itae_median=order_statistic(itae, 0.5),
                           itae_p95=order_statistic(itae, 0.95),
                           control_energy_median=order_statistic(energy, 0.5),
                           success_pct=100.0 * float(np.mean(success[stratum.index])))
                rows.append(row)
    return rows


def pair_rows(campaign, results, strata, comparison):
    """
    Return the ``pairs`` rows of every pair of ``comparison``, Holm-corrected.

    Per pair, scenario, stratum and metric of :data:`PAIR_METRICS`: the arms where both
    controllers ran (a failed arm is left out; ``n`` counts the rest), the median relative
    difference ``100 (A - B) / B``, its bootstrap interval and the Wilcoxon p; ``p_holm``
    is corrected over every scenario and stratum of one pair and metric.
    """
    index = {spec.label: j for j, spec in enumerate(campaign.controllers)}
    rows = []
    for a, b in comparison.pairs:
        for metric in PAIR_METRICS:
            for i, scenario in enumerate(campaign.scenarios):
                rows += paired_rows(a, b, metric_values(results[(i, index[a])], metric),
                                    metric_values(results[(i, index[b])], metric),
                                    strata[i], metric, scenario.name)
    return with_holm(rows)
