"""Fuzzy tuner: fast path vs scikit-fuzzy, rule-base checks, fallback, joint selection."""

import dataclasses
import math
import os

from lqrfl_ros.bench.fuzzy_reference import paper_reference, ReferenceTuner
from lqrfl_ros.bench.input_stalls import largest_rule_base
from lqrfl_ros.core.config_paths import config_path
from lqrfl_ros.core.fuzzy.inference import FuzzyTuner, paper_tuner
from lqrfl_ros.core.fuzzy.layout import input_sets, output_sets, rule_base_data
from lqrfl_ros.core.fuzzy.membership import MembershipError, MembershipFunction
from lqrfl_ros.core.fuzzy.rule_base import (load_rule_base, MAX_FILE_BYTES, MAX_OVERLAP,
                                            MAX_SETS, overlap_depth, overlapping_subsets,
                                            paper_rule_base, RuleBaseError)
from lqrfl_ros.core.validation import NonFiniteError
import numpy as np
from numpy.testing import assert_allclose
import pytest
from skfuzzy import membership as skmembership
import yaml

MIRROR = {'NB': 'PB', 'NM': 'PM', 'Z': 'Z', 'PM': 'NM', 'PB': 'NB'}


@pytest.fixture(scope='module')
def tuner():
    return paper_tuner()


def paper_data():
    return yaml.safe_load(config_path('fuzzy.yaml').read_text())


def write_yaml(tmp_path, data):
    path = tmp_path / 'fuzzy.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def sample_inputs(count=300):
    """Seeded random inputs, a quarter of them outside the ranges, plus every breakpoint."""
    rng = np.random.default_rng(20230801)
    e = rng.uniform(-1.2 - 0.6, 1.25 + 0.6, count)
    de = rng.uniform(-2.0 - 1.0, 2.25 + 1.0, count)
    e_points = [-1.2, -0.5875, 0.025, 0.6375, 1.25]
    de_points = [-2.0, -0.9375, 0.125, 1.1875, 2.25]
    corners = list(zip(e_points, de_points)) + list(zip(e_points, de_points[::-1]))
    return list(zip(e, de)) + corners


def fast_and_reference(fast, reference, inputs):
    """Return the fast path's and scikit-fuzzy's ``(n, 5)`` weights over ``inputs``."""
    e, de = np.transpose(inputs)
    rows = [np.append(*fast.weights(*point)) for point in inputs]
    return np.array(rows), np.column_stack(reference.weights_many(e, de))


def test_fast_path_matches_skfuzzy(tuner):
    fast, slow = fast_and_reference(tuner, paper_reference(), sample_inputs())
    assert_allclose(fast, slow, atol=1e-6, rtol=0)


def test_skfuzzy_array_mode_gives_its_scalar_numbers():
    reference = ReferenceTuner(paper_rule_base())
    inputs = sample_inputs(8)
    many = np.column_stack(reference.weights_many(*np.transpose(inputs)))
    one_by_one = [np.append(*reference.weights(*point)) for point in inputs]
    assert_allclose(many, one_by_one, atol=1e-12, rtol=0)


def test_fast_path_is_exact_for_overlapping_trapezoids(tmp_path):
    """Three-way overlaps, flat tops and an extra set that one rule names, off the paper."""
    data = paper_data()
    grid = np.linspace(0.98, 1.21, 1001).tolist()
    data['outputs']['q1']['sets'] = {
        'S': {'shape': 'trap', 'points': [grid[0], grid[0], grid[200], grid[700]]},
        'M': {'shape': 'tri', 'points': [grid[100], grid[450], grid[900]]},
        'B': {'shape': 'trap', 'points': [grid[300], grid[800], grid[950], grid[1000]]}}
    data['outputs']['r']['sets']['X'] = {'shape': 'tri', 'points': [0.8, 0.9, 0.95]}
    data['rules']['Z']['Z'] = 'S S M M / X'
    rule_base = load_rule_base(write_yaml(tmp_path, data))
    fast, slow = fast_and_reference(FuzzyTuner(rule_base), ReferenceTuner(rule_base),
                                    sample_inputs(60))
    assert_allclose(fast, slow, atol=1e-6, rtol=0)


def test_weights_types_and_ranges(tuner):
    rule_base = paper_rule_base()
    for e, de in sample_inputs(50):
        q_diag, r = tuner.weights(e, de)
        assert q_diag.shape == (4,) and q_diag.dtype == float
        assert isinstance(r, float)
        for value, var in zip(np.append(q_diag, r), rule_base.outputs):
            assert var.lo <= value <= var.hi


def test_inputs_are_clipped(tuner):
    assert_allclose(np.append(*tuner.weights(5.0, -9.0)),
                    np.append(*tuner.weights(1.25, -2.0)), atol=0, rtol=0)


@pytest.mark.parametrize('e, de', [(math.nan, 0.0), (0.0, math.nan), (math.inf, 0.0),
                                   (0.0, -math.inf)])
def test_non_finite_input_raises(tuner, e, de):
    with pytest.raises(NonFiniteError):
        tuner.weights(e, de)
    with pytest.raises(ValueError):
        tuner.weights_for_joints([e, 0.0], [de, 0.0])


def test_nan_in_unselected_joint_raises(tuner):
    with pytest.raises(NonFiniteError):
        tuner.weights_for_joints([0.9, math.nan], [0.0, 0.0])


def test_paper_rule_base_has_25_point_symmetric_rules():
    rules = paper_rule_base().rules
    assert len(rules) == 25
    then = {(rule.e_set, rule.de_set): rule.then for rule in rules}
    for (e_set, de_set), sets in then.items():
        assert then[MIRROR[e_set], MIRROR[de_set]] == sets
    assert then['PM', 'PB'] == ('B', 'B', 'S', 'M', 'S')


def test_no_rule_fired_returns_fallback(tmp_path):
    data = paper_data()
    data['rules']['Z'] = dict.fromkeys(data['rules']['Z'], '-')
    data['fallback'] = {'q1': 1.0, 'q2': 1.0, 'q3': 0.0, 'q4': 0.0, 'r': 1.0}
    gap = FuzzyTuner.from_yaml(write_yaml(tmp_path, data))
    assert len(gap.rule_base.rules) == 20
    q_diag, r = gap.weights(0.025, 0.5)  # e at the peak of Z only: no rule fires
    assert_allclose(q_diag, [1.0, 1.0, 0.0, 0.0], atol=0, rtol=0)
    assert r == 1.0
    q_diag, r = gap.weights(0.3, 0.5)  # PM still fires here
    assert np.all(np.isfinite(q_diag)) and math.isfinite(r)
    assert r != 1.0


def test_joint_selection_modes(tuner):
    e_vec, de_vec = [0.1, -0.8], [0.3, 1.0]
    assert tuner.select_joint(e_vec, de_vec) == (-0.8, 1.0)
    assert tuner.select_joint([0.5, -0.5], de_vec) == (0.5, 0.3)  # tie: joint 1
    assert_allclose(np.append(*tuner.weights_for_joints(e_vec, de_vec)),
                    np.append(*tuner.weights(-0.8, 1.0)), atol=0, rtol=0)
    for mode, joint in (('joint1', 0), ('joint2', 1)):
        fixed = FuzzyTuner(dataclasses.replace(paper_rule_base(), selection=mode))
        assert fixed.select_joint(e_vec, de_vec) == (e_vec[joint], de_vec[joint])


def set_cell(data, value):
    data['rules']['NM']['Z'] = value


def drop_cell(data):
    del data['rules']['Z']['PM']


def set_q2_range(data):
    data['outputs']['q2']['range'] = [1.1, 1.0]


def set_r_b_points(data):
    data['outputs']['r']['sets']['B']['points'] = [0.875, 0.95, 1.0]


def set_z_points(data):
    data['inputs']['e']['sets']['Z']['points'] = [0.6, 0.025, 0.7]


def set_selection(data):
    data['selection'] = 'biggest'


def set_interior_step(data):
    data['inputs']['de']['sets']['Z']['points'] = [0.0, 0.0, 0.125, 1.1875]
    data['inputs']['de']['sets']['Z']['shape'] = 'trap'


@pytest.mark.parametrize('edit, expected', [
    (lambda data: set_cell(data, 'S S X M / S'), ['rules.NM.Z', "unknown set 'X'", 'q3']),
    (lambda data: set_cell(data, 'S S M / S'), ['rules.NM.Z', 'q1 q2 q3 q4 / r']),
    (lambda data: set_cell(data, 'S S M M S'), ['rules.NM.Z', 'q1 q2 q3 q4 / r']),
    (drop_cell, ['rules.Z', "missing keys ['PM']"]),
    (set_q2_range, ['outputs.q2.range', 'lo < hi']),
    (set_r_b_points, ['outputs.r.sets.B', 'leave the range']),
    (set_z_points, ['inputs.e.sets.Z', 'nondecreasing']),
    (set_selection, ['selection', "'biggest'", 'max_abs']),
    (set_interior_step, ['inputs.de.sets.Z', 'vertical edge']),
])
def test_rule_base_errors_name_the_problem(tmp_path, edit, expected):
    data = paper_data()
    edit(data)
    path = write_yaml(tmp_path, data)
    with pytest.raises(RuleBaseError) as info:
        load_rule_base(path)
    assert isinstance(info.value, ValueError)
    for text in [str(path)] + expected:
        assert text in str(info.value)


def test_yaml_syntax_error_is_clear(tmp_path):
    path = tmp_path / 'broken.yaml'
    path.write_text('rules: [unclosed\n')
    with pytest.raises(RuleBaseError, match='broken.yaml: invalid YAML'):
        load_rule_base(path)


def test_missing_file_is_clear(tmp_path):
    with pytest.raises(RuleBaseError, match='nothere.yaml: cannot read'):
        FuzzyTuner.from_yaml(tmp_path / 'nothere.yaml')


@pytest.mark.parametrize('shape, points', [
    ('tri', [-1.0, 0.2, 1.5]), ('tri', [-2.0, -2.0, 0.5]), ('tri', [-0.5, 2.0, 2.0]),
    ('trap', [-1.7, -0.3, 0.4, 1.1]), ('trap', [-2.0, -2.0, -1.0, 0.3]),
    ('trap', [0.2, 1.3, 2.0, 2.0]), ('trap', [-1.0, 0.0, 0.0, 1.0]),
])
def test_membership_matches_skfuzzy(shape, points):
    grid = np.linspace(-2.0, 2.0, 2001)
    expected = {'tri': skmembership.trimf, 'trap': skmembership.trapmf}[shape](grid, points)
    assert_allclose(MembershipFunction(shape, points)(grid), expected, atol=1e-12, rtol=0)


@pytest.mark.parametrize('shape, points, message', [
    ('tri', [0.0, 1.0], 'needs 3 finite numbers'),
    ('trap', [0.0, 2.0, 1.0, 3.0], 'nondecreasing'),
    ('tri', [0.0, math.nan, 1.0], 'finite'),
    ('tri', [1.0, 1.0, 1.0], 'nonzero width'),
    ('gauss', [0.0, 1.0, 2.0], 'unknown membership shape'),
])
def test_membership_errors(shape, points, message):
    with pytest.raises(MembershipError, match=message):
        MembershipFunction(shape, points)


def test_the_layout_on_the_paper_ranges_is_the_packaged_rule_base():
    """``layout`` writes ``config/fuzzy.yaml``'s sets from its ranges (closed forms)."""
    data = paper_data()
    for name, var in data['inputs'].items():
        for set_name, spec in input_sets(*var['range']).items():
            assert spec['shape'] == var['sets'][set_name]['shape']
            assert_allclose(spec['points'], var['sets'][set_name]['points'], rtol=0, atol=1e-12)
    for name, var in data['outputs'].items():
        for set_name, spec in output_sets(*var['range']).items():
            assert_allclose(spec['points'], var['sets'][set_name]['points'], rtol=0, atol=1e-12)
    assert rule_base_data(data) == data


def test_a_rule_base_of_other_ranges_and_rules_loads_and_matches_skfuzzy(tmp_path):
    """Other ranges and consequents: the written YAML loads, fast path = scikit-fuzzy."""
    data = rule_base_data(paper_data(), input_ranges={'e': (-0.4, 0.9), 'de': (-3.0, 1.0)},
                          output_ranges={'q1': (2.0, 40.0), 'r': (0.01, 0.3)},
                          rules={('Z', 'Z'): ('B', 'S', 'S', 'B', 'S'), ('NB', 'PB'): '-'})
    assert data['fallback']['q1'] == pytest.approx(21.0, abs=1e-12)
    assert data['rules']['Z']['Z'] == 'B S S B / S' and data['rules']['NB']['PB'] == '-'
    rule_base = load_rule_base(write_yaml(tmp_path, data))
    fast = FuzzyTuner(rule_base)
    rng = np.random.default_rng(7)
    inputs = list(zip(rng.uniform(-0.6, 1.1, 60), rng.uniform(-3.5, 1.5, 60)))
    assert_allclose(*fast_and_reference(fast, ReferenceTuner(rule_base), inputs),
                    atol=1e-6 * 40, rtol=0)
    q_diag, r = fast.weights(0.25, -1.0)
    assert 2.0 <= q_diag[0] <= 40.0 and 0.01 <= r <= 0.3


@pytest.mark.parametrize('change, message', [
    ({'output_ranges': {'q1': (1.0, 1.0)}}, 'lo < hi'),
    ({'output_ranges': {'q9': (1.0, 2.0)}}, 'unknown output'),
    ({'input_ranges': {'e': (0.0,)}}, 'two numbers'),
    ({'rules': {('Z', 'XX'): ('S',) * 5}}, 'keyed by two of'),
    ({'rules': {('Z', 'Z'): ('S', 'S', 'S', 'S')}}, 'one of'),
])
def test_layout_refuses_bad_ranges_and_rules(change, message):
    with pytest.raises(RuleBaseError, match=message):
        rule_base_data(paper_data(), **change)


def chained_sets(lo, hi, names):
    """Return triangles on ``[lo, hi]``, each overlapping only its neighbours."""
    c = np.linspace(lo, hi, len(names)).tolist()
    bounds = [lo] + c + [hi]
    return {name: {'shape': 'tri', 'points': [bounds[k], bounds[k + 1], bounds[k + 2]]}
            for k, name in enumerate(names)}


def many_output_sets(count):
    """Return the paper's rule base with ``count`` sets on output q1, each in some rule."""
    data = paper_data()
    lo, hi = data['outputs']['q1']['range']
    names = ['S', 'M', 'B'] + [f'X{k}' for k in range(count - 3)]
    data['outputs']['q1']['sets'] = chained_sets(lo, hi, names)
    cells = [(row, column) for row in data['rules'] for column in data['rules'][row]]
    for k, (row, column) in enumerate(cells):
        rest = data['rules'][row][column].split(' ', 1)[1]
        data['rules'][row][column] = f'{names[k % len(names)]} {rest}'
    return data


def test_a_rule_base_of_the_most_sets_builds_exactly_from_few_groups(tmp_path):
    """Twelve chained output sets: 23 overlapping groups (not 4095), and exact inference."""
    rule_base = load_rule_base(write_yaml(tmp_path, many_output_sets(MAX_SETS)))
    assert len(overlapping_subsets(rule_base.outputs[0])) == 2 * MAX_SETS - 1
    fast = FuzzyTuner(rule_base)
    inputs = sample_inputs(40)
    assert_allclose(*fast_and_reference(fast, ReferenceTuner(rule_base), inputs),
                    atol=1e-6 * 50, rtol=0)


def test_the_largest_rule_base_is_accepted(tmp_path):
    """The most sets, the deepest overlaps in every variable and every rule written."""
    rule_base = load_rule_base(write_yaml(tmp_path, largest_rule_base()))
    assert len(rule_base.rules) == MAX_SETS ** 2
    assert all(len(var.sets) == MAX_SETS and overlap_depth(var) == MAX_OVERLAP
               for var in (*rule_base.inputs, *rule_base.outputs))


def test_more_sets_or_deeper_overlaps_than_the_bounds_are_refused(tmp_path):
    with pytest.raises(RuleBaseError, match=f'outputs.q1.sets: 33 sets, at most {MAX_SETS}'):
        load_rule_base(write_yaml(tmp_path, many_output_sets(33)))
    data = paper_data()
    lo, hi = data['outputs']['q1']['range']
    data['outputs']['q1']['sets'].update({name: {'shape': 'tri', 'points': [lo, hi, hi]}
                                          for name in ('X1', 'X2')})
    with pytest.raises(RuleBaseError, match=f'q1.sets: 4 sets overlap at one point, at most '
                                            f'{MAX_OVERLAP}'):
        load_rule_base(write_yaml(tmp_path, data))
    data = paper_data()
    data['universe_samples'] = 10 ** 9
    with pytest.raises(RuleBaseError, match='universe_samples: must be an integer in'):
        load_rule_base(write_yaml(tmp_path, data))


def test_only_a_regular_file_of_bounded_size_is_read(tmp_path):
    """A device, a FIFO and a directory are refused before they are read; so is a big file."""
    fifo = tmp_path / 'fifo'
    os.mkfifo(fifo)
    for path in ('/dev/zero', fifo, tmp_path):
        with pytest.raises(RuleBaseError, match='not a regular file'):
            load_rule_base(path)
    big = tmp_path / 'big.yaml'
    big.write_text('# padding\n' * (MAX_FILE_BYTES // 10 + 1))
    with pytest.raises(RuleBaseError, match=f'longer than {MAX_FILE_BYTES} bytes'):
        load_rule_base(big)
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'\xff\xfe' * 10)
    with pytest.raises(RuleBaseError, match='not a text file'):
        load_rule_base(binary)
