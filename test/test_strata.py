"""Strata of a sampled parameter and the paired tests within them."""

from lqrfl_ros.analysis.strata import (holm, paired_difference, StrataError, stratify,
                                       whole)
import numpy as np
import pytest
from scipy import stats


def test_a_parameter_with_few_values_is_cut_by_value():
    values = [0.0, 0.2, 0.0, 0.1, 0.2, 0.2]
    strata = stratify('payload', values, bins=4)
    assert [s.value for s in strata] == [0.0, 0.1, 0.2]
    assert [s.edges for s in strata] == [None, None, None]
    assert [list(s.index) for s in strata] == [[0, 2], [3], [1, 4, 5]]
    assert strata[2].label() == 'payload = 0.2'


def test_a_continuous_parameter_is_cut_by_quantile_bins_that_cover_every_arm():
    values = np.random.default_rng(3).uniform(0.0, 0.3, 101)
    strata = stratify('payload', values, bins=4)
    edges = np.quantile(values, [0.0, 0.25, 0.5, 0.75, 1.0])
    assert len(strata) == 4
    for k, stratum in enumerate(strata):
        assert stratum.value is None
        assert stratum.edges == pytest.approx([edges[k], edges[k + 1]], abs=0.0)
        inside = values[stratum.index]
        assert np.all(inside >= edges[k]) and np.all(inside <= edges[k + 1])
    joined = np.sort(np.concatenate([s.index for s in strata]))
    assert np.array_equal(joined, np.arange(101))
    # Quartile bins of 101 distinct values hold 25 or 26 arms each.
    assert sorted(len(s.index) for s in strata) == [25, 25, 25, 26]


def test_discrete_can_be_forced_either_way():
    values = [1.0, 2.0, 3.0, 4.0, 5.0]
    assert len(stratify('m1', values, bins=2, discrete=True)) == 5
    assert len(stratify('m1', [1.0, 2.0], bins=4, discrete=False)) == 2


@pytest.mark.parametrize('bins', [1, 0, 2.5, True])
def test_bins_under_2_are_refused(bins):
    with pytest.raises(StrataError, match='bins must be an integer >= 2'):
        stratify('m1', [1.0, 2.0], bins=bins)


@pytest.mark.parametrize('values', [[], [[1.0]], [1.0, float('nan')]])
def test_values_that_cannot_be_cut_are_refused(values):
    with pytest.raises(StrataError, match='stratify'):
        stratify('m1', values)


def test_whole_is_every_arm():
    stratum = whole(5)
    assert stratum.param is None and stratum.label() == 'all'
    assert list(stratum.index) == [0, 1, 2, 3, 4]


def test_paired_difference_against_scipy_and_the_formula():
    rng = np.random.default_rng(1)
    b = rng.uniform(1.0, 2.0, 40)
    a = b * (1.0 + rng.normal(0.05, 0.02, 40))
    result = paired_difference(a, b)
    assert result['n'] == 40
    assert result['median_rel_diff_pct'] == pytest.approx(
        np.median(100.0 * (a - b) / b), rel=1e-15)
    assert result['p_wilcoxon'] == pytest.approx(stats.wilcoxon(a, b).pvalue, rel=1e-15)
    low, high = result['ci95']
    assert low < result['median_rel_diff_pct'] < high
    assert 3.0 < low and high < 7.0


def test_paired_difference_skips_arms_that_failed_and_ties():
    result = paired_difference([1.0, np.nan, 2.0], [1.0, 1.0, 2.0])
    assert result['n'] == 2
    assert result['median_rel_diff_pct'] == 0.0
    assert result['p_wilcoxon'] == 1.0
    assert result['ci95'] == [0.0, 0.0]
    empty = paired_difference([np.nan], [1.0])
    assert empty['n'] == 0 and np.isnan(empty['p_wilcoxon'])


def test_paired_difference_refuses_arrays_of_other_shapes():
    with pytest.raises(StrataError, match='two 1-D arrays of one length'):
        paired_difference([1.0, 2.0], [1.0])


def test_holm_by_hand():
    # m = 4: sorted 0.01, 0.02, 0.03, 0.5 -> 0.04, 0.06, 0.06 (monotone), 0.5.
    adjusted = holm([0.03, 0.01, 0.5, 0.02])
    assert adjusted == pytest.approx([0.06, 0.04, 0.5, 0.06], abs=1e-15)
    with_nan = holm([0.01, np.nan, 0.04])
    assert with_nan[0] == pytest.approx(0.02, abs=1e-15)
    assert np.isnan(with_nan[1])
    assert with_nan[2] == pytest.approx(0.04, abs=1e-15)
    assert holm([0.9, 0.8]) == pytest.approx([1.0, 1.0], abs=0.0)
