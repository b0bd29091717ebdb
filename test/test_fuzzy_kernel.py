"""The compiled Mamdani kernel (core/fuzzy/mamdani.py) at its edges, one input and N."""

import bisect
import pickle

from lqrfl_ros.bench.fuzzy_reference import ReferenceTuner
from lqrfl_ros.core.config_paths import config_path
from lqrfl_ros.core.fuzzy.inference import FuzzyTuner, paper_tuner
from lqrfl_ros.core.fuzzy.mamdani import bisect_right
from lqrfl_ros.core.fuzzy.rule_base import NO_RULE, parse_rule_base
from lqrfl_ros.core.validation import ShapeError
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest
import yaml

E_RANGE, DE_RANGE = (-1.2, 1.25), (-2.0, 2.25)
# On the scikit-fuzzy reference's 1001 samples of e, so that the two agree to O(h^2).
E_GRID = np.linspace(*E_RANGE, 1001).tolist()
# Where the uneven rule base below fires no rule: e's sets Z and below are 0 there and
# de's sets Z and above are 0.
SILENT_E, SILENT_DE = E_GRID[800], -0.9375
FALLBACK = {'q1': 1.0, 'q2': 1.05, 'q3': 0.2, 'q4': 0.3, 'r': 0.9}


def uneven_rule_base():
    """
    Return the paper's rule base with cells of 0 to 6 rules.

    e's sets overlap three at a time (NB, NM and Z on ``(E_GRID[200], E_GRID[300])``, say),
    and the rules of PM and PB with de's NB and NM are removed, which leaves the region
    ``e >= SILENT_E, de <= SILENT_DE`` without a rule that fires.
    """
    data = yaml.safe_load(config_path('fuzzy.yaml').read_text())
    g = E_GRID
    data['inputs']['e']['sets'] = {
        'NB': {'shape': 'trap', 'points': [g[0], g[0], g[100], g[400]]},
        'NM': {'shape': 'tri', 'points': [g[0], g[300], g[600]]},
        'Z': {'shape': 'tri', 'points': [g[200], g[500], g[800]]},
        'PM': {'shape': 'tri', 'points': [g[450], g[700], g[1000]]},
        'PB': {'shape': 'trap', 'points': [g[650], g[900], g[1000], g[1000]]}}
    for e_set in ('PM', 'PB'):
        for de_set in ('NB', 'NM'):
            data['rules'][e_set][de_set] = NO_RULE
    data['fallback'] = FALLBACK
    return parse_rule_base(data)


@pytest.fixture(scope='module')
def uneven():
    return FuzzyTuner(uneven_rule_base())


def rows(tuner, inputs):
    """Return :meth:`FuzzyTuner.weights` of each input as the rows of an (n, 5) array."""
    return np.array([np.append(*tuner.weights(e, de)) for e, de in inputs])


def test_the_uneven_rule_base_has_cells_of_0_to_6_rules(uneven):
    """The rules per cell, ``np.diff(cell_start)``: every count the tests below cover."""
    cell_start = uneven._tables[4]
    assert sorted(set(np.diff(cell_start).tolist())) == [0, 2, 3, 4, 5, 6]


def test_bisect_right_is_the_standard_librarys():
    """At every break, between breaks and beyond both ends; and with no breaks at all."""
    breaks = np.array([-0.9375, 0.125, 1.1875])
    points = [-3.0, -2.0, -0.9375, -0.5, 0.125, 0.125 + 1e-12, 1.1875, 2.25, 9.0]
    for x in points:
        assert bisect_right(breaks, x) == bisect.bisect_right(breaks.tolist(), x)
        assert bisect_right(breaks[:0], x) == 0


def test_uneven_cells_match_skfuzzy_and_one_input_is_exactly_n(uneven):
    """Random inputs, every corner of e's sets, beyond the ranges; outside the silent region."""
    rng = np.random.default_rng(27)
    e = np.concatenate([rng.uniform(E_RANGE[0] - 0.5, E_RANGE[1] + 0.5, 200),
                        [E_GRID[k] for k in (0, 100, 200, 300, 400, 450, 500, 600, 650)]])
    de = np.concatenate([rng.uniform(DE_RANGE[0] - 0.5, DE_RANGE[1] + 0.5, 200),
                         [-2.0, -0.9375, 0.125, 1.1875, 2.25, -2.5, 0.0, 3.0, -1.0]])
    # Off the silent region by a margin, where scikit-fuzzy's sampled sets still fire.
    firing = (e < SILENT_E - 0.01) | (de > SILENT_DE + 0.01)
    e, de = e[firing], de[firing]
    fast = rows(uneven, zip(e, de))
    reference = np.column_stack(ReferenceTuner(uneven.rule_base).weights_many(e, de))
    # O(h^2) sampling error of the reference (module docstring of inference.py).
    assert_allclose(fast, reference, atol=1e-6, rtol=0)
    q_diag, r = uneven.batch_weights(e, de)
    assert_array_equal(np.column_stack([q_diag, r]), fast)  # one function: exact


def test_no_rule_fires_in_the_silent_region_one_input_and_n(uneven):
    """Inside it, on its edges (memberships exactly 0) and beyond the range ends."""
    e = np.array([SILENT_E, 1.0, E_RANGE[1], 5.0, SILENT_E, 1.1, 7.0])
    de = np.array([SILENT_DE, -1.5, DE_RANGE[0], -9.0, DE_RANGE[0], SILENT_DE, -1.2])
    expected = np.tile(list(FALLBACK.values()), (len(e), 1))
    assert_array_equal(rows(uneven, zip(e, de)), expected)
    q_diag, r = uneven.batch_weights(e, de)
    assert_array_equal(np.column_stack([q_diag, r]), expected)
    # A rule fires just off the region, and the weights leave the fallback.
    assert not np.array_equal(rows(uneven, [(SILENT_E - 0.05, SILENT_DE)]), expected[:1])


@pytest.mark.parametrize('make', [paper_tuner, lambda: FuzzyTuner(uneven_rule_base())])
def test_inputs_at_and_beyond_the_range_ends(make):
    """Beyond an end is the end exactly; at the ends, scikit-fuzzy's numbers."""
    tuner = make()
    ends = [(e, de) for e in E_RANGE for de in DE_RANGE] + [
        (E_RANGE[0], 0.3), (E_RANGE[1], 1.0), (-0.2, DE_RANGE[0]), (0.4, DE_RANGE[1])]
    ends = [(e, de) for e, de in ends if not (e >= SILENT_E and de <= SILENT_DE)]
    beyond = [(e + np.sign(e - 0.0125) * 3.0 if e in E_RANGE else e,
               de + np.sign(de - 0.125) * 4.0 if de in DE_RANGE else de) for e, de in ends]
    at = rows(tuner, ends)
    assert_array_equal(rows(tuner, beyond), at)
    q_diag, r = tuner.batch_weights(*np.transpose(beyond))
    assert_array_equal(np.column_stack([q_diag, r]), at)
    reference = np.column_stack(ReferenceTuner(tuner.rule_base).weights_many(
        *np.transpose(ends)))
    assert_allclose(at, reference, atol=1e-6, rtol=0)


def test_a_pickled_tuner_gives_the_same_weights(uneven):
    """The supervisor node builds its tuner in a worker process (core/background.py)."""
    copy = pickle.loads(pickle.dumps(uneven))
    inputs = [(0.1, -0.3), (-1.0, 2.0), (1.2, -1.9)]
    assert_array_equal(rows(copy, inputs), rows(uneven, inputs))


def test_batch_weights_refuses_inputs_of_different_shapes(uneven):
    with pytest.raises(ShapeError, match='1-D arrays of one length'):
        uneven.batch_weights(np.zeros(3), np.zeros(4))
    with pytest.raises(ShapeError, match='1-D arrays of one length'):
        uneven.batch_weights(np.zeros((2, 2)), np.zeros((2, 2)))
    q_diag, r = uneven.batch_weights(np.zeros(0), np.zeros(0))
    assert q_diag.shape == (0, 4) and r.shape == (0,)
