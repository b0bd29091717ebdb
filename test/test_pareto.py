"""
The Pareto front's arithmetic: dominance, the non-dominated set, hypervolume, verdicts.

Closed forms on hand-made sets, the hypervolume against a brute-force count of the unit
cells of an integer grid and against Optuna's own hypervolume.
"""

import itertools

from lqrfl_ros.tuning.pareto import (beyond, DOMINATED, dominates, DOMINATES_PART, hypervolume,
                                     nondominated, ON_FRONT, ParetoError, reference_point,
                                     verdict)
import numpy as np
import pytest

# Sums of a few products of floats: equal to rounding.
HV_RTOL = 1e-12

FRONT = [[1.0, 4.0], [2.0, 2.0], [4.0, 1.0]]
REF = [5.0, 5.0]
# Boxes [1,5]x[4,5] + [2,5]x[2,4] + [4,5]x[1,2]: 4 + 6 + 1.
FRONT_HV = 11.0


def grid_hypervolume(points, reference):
    """Count the unit cells of the integer grid below ``reference`` that a point dominates."""
    points = np.asarray(points, dtype=int)
    count = 0
    for x, y in itertools.product(range(int(reference[0])), range(int(reference[1]))):
        # Cell [x, x+1] x [y, y+1] is dominated when its lower corner is.
        count += bool(np.any((points[:, 0] <= x) & (points[:, 1] <= y)))
    return float(count)


def test_dominance_is_strict_in_one_objective():
    assert dominates([1, 1], [1, 2]) and dominates([0, 0], [1, 1])
    assert not dominates([1, 2], [1, 2])
    assert not dominates([1, 3], [2, 1]) and not dominates([2, 1], [1, 3])


def test_nondominated_keeps_the_front_in_order_and_ties():
    points = [[3, 3], [1, 4], [2, 2], [4, 1], [2, 2], [5, 5], [1, 5]]
    assert nondominated(points).tolist() == [1, 2, 3, 4]
    assert nondominated([[1, 1]]).tolist() == [0]


def test_hypervolume_closed_form_and_points_beyond_the_reference():
    assert hypervolume(FRONT, REF) == pytest.approx(FRONT_HV, rel=HV_RTOL)
    # A dominated point and one outside the box add nothing; order does not matter.
    more = FRONT[::-1] + [[3.0, 3.0], [6.0, 0.5], [0.5, 5.0]]
    assert hypervolume(more, REF) == pytest.approx(FRONT_HV, rel=HV_RTOL)
    assert hypervolume([[0.0, 0.0]], [2.0, 3.0]) == pytest.approx(6.0, rel=HV_RTOL)
    assert hypervolume([], REF) == 0.0


def test_hypervolume_equals_a_brute_force_grid_count():
    rng = np.random.default_rng(7)
    for _ in range(40):
        points = rng.integers(0, 12, size=(rng.integers(1, 9), 2))
        reference = [12, 12]
        assert hypervolume(points, reference) == grid_hypervolume(points, reference)


def test_hypervolume_equals_optunas():
    from optuna._hypervolume import compute_hypervolume
    rng = np.random.default_rng(3)
    for _ in range(20):
        points = rng.lognormal(size=(rng.integers(1, 30), 2))
        reference = points.max(axis=0) * 1.1
        assert hypervolume(points, reference) == pytest.approx(
            compute_hypervolume(points, reference), rel=HV_RTOL)


def test_verdicts_and_the_hypervolume_of_each_side():
    # Behind the front: (3, 3) is dominated by (2, 2); its box [3, 5]^2 (4) lies inside.
    label, front_only, point_only = verdict(FRONT, [3.0, 3.0], REF)
    assert (label, point_only) == (DOMINATED, 0.0)
    assert front_only == pytest.approx(FRONT_HV - 4.0, rel=HV_RTOL)
    # On the front: (3, 1.5) beats none and none beats it. Its box is 2 x 3.5 = 7, the
    # union 11 + [3, 4] x [1.5, 2] = 11.5.
    label, front_only, point_only = verdict(FRONT, [3.0, 1.5], REF)
    assert label == ON_FRONT
    assert point_only == pytest.approx(0.5, rel=HV_RTOL)
    assert front_only == pytest.approx(11.5 - 7.0, rel=HV_RTOL)
    # Beyond part of it: (1.5, 1.5) dominates (2, 2). Its box is 3.5^2 = 12.25, the union
    # 4 + 3.5 x 2.5 + 1 x 0.5 = 13.25.
    label, front_only, point_only = verdict(FRONT, [1.5, 1.5], REF)
    assert label == DOMINATES_PART
    assert point_only == pytest.approx(13.25 - FRONT_HV, rel=HV_RTOL)
    assert front_only == pytest.approx(13.25 - 12.25, rel=HV_RTOL)
    # A point equal to a front point lies on the front and adds nothing of its own.
    label, _, point_only = verdict(FRONT, [2.0, 2.0], REF)
    assert (label, point_only) == (ON_FRONT, 0.0)


def test_beyond_names_the_objectives_past_the_front_ends():
    assert beyond(FRONT, [0.5, 4.5]) == [0]
    assert beyond(FRONT, [4.5, 0.5]) == [1]
    assert beyond(FRONT, [0.5, 0.5]) == [0, 1]
    assert beyond(FRONT, [3.0, 1.5]) == [] and beyond(FRONT, [1.0, 1.0]) == []


def test_reference_point_lies_beyond_every_point():
    front = np.array(FRONT)
    ref = reference_point(front, [[10.0, 0.5]])
    assert ref.tolist() == pytest.approx([10.0 + 0.1 * 9.0, 4.0 + 0.1 * 3.5], rel=HV_RTOL)
    # One point: its magnitude sets the margin; at zero, 1.
    assert reference_point([[2.0, 0.0]]).tolist() == pytest.approx([2.2, 0.1], rel=HV_RTOL)


@pytest.mark.parametrize('call, message', [
    (lambda: nondominated([[1.0, 2.0, 3.0]]), 'shape'),
    (lambda: nondominated([[1.0, float('nan')]]), 'finite'),
    (lambda: hypervolume(FRONT, [1.0, 2.0, 3.0]), 'reference'),
    (lambda: verdict([[1.0, 1.0], [2.0, 2.0]], [3.0, 3.0], REF), 'non-dominated'),
])
def test_bad_points_are_refused_with_what_to_fix(call, message):
    with pytest.raises(ParetoError, match=message):
        call()
