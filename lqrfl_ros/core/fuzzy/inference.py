"""
Mamdani fuzzy tuner of the LQR weights: ``(e, de) -> (diag(Q), r)`` in microseconds.

Inference (paper Section 3.2): memberships ``mu`` of the clipped inputs, rule firing
``w = min(mu_e, mu_de)``, each output set ``k`` cut at ``c_k``, the largest firing among
the rules that name it (implication min, aggregation max), and the centroid of the
aggregate ``f(y) = max_k min(c_k, mu_k(y))``.

The centroid is computed exactly, without sampling the output universe:

- Inclusion-exclusion, ``max_k x_k = sum over nonempty T of (-1)^(|T|+1) min_{k in T} x_k``,
  turns ``f`` into a signed sum of ``min(c_T, mu_T)`` with ``c_T = min_{k in T} c_k`` and
  ``mu_T = min_{k in T} mu_k``.
- Each ``mu_T`` is a convex fuzzy set: its level set at height ``t`` is the interval
  ``[L(t), R(t)]`` with ``L = max_k (a_k + t (b_k - a_k))`` and
  ``R = min_k (d_k - t (d_k - c_k))``. By the layer-cake formula
  ``area_T(c) = int_0^c (R - L) dt`` and ``moment_T(c) = int_0^c (R^2 - L^2) / 2 dt``.
- ``L`` and ``R`` are piecewise linear in ``t`` with breakpoints known in advance. On a
  piece ``[t0, t1]`` with ``s = clip(c - t0, 0, t1 - t0)`` the piece adds a quadratic in
  ``s`` to the area and a cubic to the moment, both without a constant term.

An input fires only the rules whose two input sets are both active (four at most when
neighbouring sets overlap pairwise), gathers the cuts and adds every piece's polynomials in
``s, s^2, s^3``. That step is one compiled function (:mod:`~lqrfl_ros.core.fuzzy.mamdani`)
for one input (:meth:`FuzzyTuner.weights`) and for N (:meth:`FuzzyTuner.batch_weights`);
this module builds its tables once per rule base.

scikit-fuzzy's ``ControlSystemSimulation`` computes the same centroid on a sampled
universe; the two differ by O(h^2) for sample spacing h, about 2e-7 for the paper's rule
base with 1001 samples (checked in ``test/test_fuzzy.py``).
"""

from itertools import combinations

from lqrfl_ros.core.fuzzy.mamdani import infer, infer_one
from lqrfl_ros.core.fuzzy.rule_base import (load_rule_base, overlapping_subsets,
                                            paper_rule_base)
from lqrfl_ros.core.validation import as_array, ShapeError
import numpy as np


def _input_pieces(var):
    """
    Return ``(breaks, pieces)``: between two breaks every membership of ``var`` is linear.

    ``pieces[bisect_right(breaks, x)]`` lists ``(set index, base, anchor, slope)`` for the
    sets that are nonzero inside the interval holding ``x``, whose membership there is
    ``base + (x - anchor) slope``; an edge is anchored at its foot, so it is exactly 0
    where the support ends. A vertical edge sits at a range end (the rule base checks
    that), where the clipped input never crosses it.
    """
    corners = [fuzzy_set.mf.corners for fuzzy_set in var.sets]
    breaks = sorted({point for points in corners for point in points if var.lo < point < var.hi})
    bounds = [var.lo] + breaks + [var.hi]
    pieces = []
    for left, right in zip(bounds, bounds[1:]):
        mid = (left + right) / 2.0
        piece = []
        for index, (a, b, c, d) in enumerate(corners):
            if a < mid < b:
                piece.append((index, 0.0, a, 1.0 / (b - a)))
            elif b <= mid <= c:
                piece.append((index, 1.0, 0.0, 0.0))
            elif c < mid < d:
                piece.append((index, 0.0, d, -1.0 / (d - c)))
        pieces.append(tuple(piece))
    return breaks, pieces


def _crossing(line, other):
    """Return the ``t`` where two lines ``v0 + v1 t`` meet, or None if parallel."""
    return (other[0] - line[0]) / (line[1] - other[1]) if line[1] != other[1] else None


def _at(line, t):
    return line[0] + line[1] * t


def _level_pieces(corners):
    """
    Yield ``(t0, t1, area_poly, moment_poly)`` for ``mu_T``, the min of trapezoids.

    On ``[t0, t1]`` the level-set ends are single lines, ``L = l0 + l1 s`` and
    ``R = r0 + r1 s`` in ``s = t - t0``, with ``R > L``. The polynomials hold the
    coefficients of ``s, s^2, s^3`` in the integrals of ``R - L`` and ``(R^2 - L^2) / 2``
    from 0 to ``s``.
    """
    lefts = [(a, b - a) for a, b, _, _ in corners]
    rights = [(d, c - d) for _, _, c, d in corners]
    lines = lefts + rights
    ts = {0.0, 1.0}
    for line, other in combinations(lines, 2):
        t = _crossing(line, other)
        if t is not None and 0.0 < t < 1.0:
            ts.add(t)
    ts = sorted(ts)
    for t0, t1 in zip(ts, ts[1:]):
        mid = (t0 + t1) / 2.0
        left = max(lefts, key=lambda line: _at(line, mid))
        right = min(rights, key=lambda line: _at(line, mid))
        if _at(right, mid) <= _at(left, mid):
            continue
        (l0, l1), (r0, r1) = (_at(left, t0), left[1]), (_at(right, t0), right[1])
        area = (r0 - l0, (r1 - l1) / 2.0, 0.0)
        moment = ((r0 * r0 - l0 * l0) / 2.0, (r0 * r1 - l0 * l1) / 2.0,
                  (r1 * r1 - l1 * l1) / 6.0)
        yield t0, t1, area, moment


def _output_pieces(var):
    """
    Yield ``(sign, subset, t0, t1, area_poly, moment_poly)`` for output ``var``.

    ``subset`` holds the indices of the sets in ``T``; ``sign`` is the
    inclusion-exclusion sign. Only the subsets whose sets overlap are formed: the others
    would yield nothing, and there are exponentially many of them.
    """
    for subset in overlapping_subsets(var):
        corners = [var.sets[k].mf.corners for k in subset]
        for piece in _level_pieces(corners):
            yield ((-1.0) ** (len(subset) + 1), subset) + piece


class FuzzyTuner:
    """
    Fast, exact Mamdani inference for a :class:`~lqrfl_ros.core.fuzzy.rule_base.RuleBase`.

    Everything that does not depend on the inputs is precomputed at construction: for each
    cell of the input plane where every membership is linear, the rules that can fire
    there; and the area/moment polynomial pieces of every output.
    """

    def __init__(self, rule_base):
        """Precompute the inference tables of ``rule_base`` (see :mod:`.mamdani`)."""
        self.rule_base = rule_base
        self.selection = rule_base.selection
        e_var, de_var = rule_base.inputs
        outputs = rule_base.outputs
        # Cut k belongs to one set of one output; then[i][j] lists the cuts that the rule
        # (e set i, de set j) raises, one per output, or is None where no rule is written.
        cut_offsets = np.cumsum([0] + [len(var.sets) for var in outputs]).tolist()
        then = [[None] * len(de_var.sets) for _ in e_var.sets]
        for rule in rule_base.rules:
            then[e_var.set_names.index(rule.e_set)][de_var.set_names.index(
                rule.de_set)] = tuple(offset + var.set_names.index(name) for offset, var, name
                                      in zip(cut_offsets, outputs, rule.then))
        e_breaks, e_pieces = _input_pieces(e_var)
        de_breaks, de_pieces = _input_pieces(de_var)
        cells = [cell for row in _rule_cells(e_pieces, de_pieces, then) for cell in row]
        rules = [rule for cell in cells for rule in cell]
        groups, pieces = [], []
        for row, (offset, var) in enumerate(zip(cut_offsets, outputs)):
            for sign, subset, start, stop, area, moment in _output_pieces(var):
                groups.append([row] + [offset + k for k in subset])
                pieces.append([start, stop - start, *np.multiply(sign, area),
                               *np.multiply(sign, moment)])
        # The arguments of the mamdani functions after the inputs, C-ordered float64 and
        # int64 arrays so that one compiled version serves every rule base.
        self._tables = (
            np.array([e_var.lo, e_var.hi, de_var.lo, de_var.hi]),
            np.array(rule_base.fallback, dtype=float),
            np.array(e_breaks, dtype=float), np.array(de_breaks, dtype=float),
            np.cumsum([0] + [len(cell) for cell in cells], dtype=np.int64),
            np.array([rule[:6] for rule in rules], dtype=float).reshape(-1, 6),
            np.array([rule[6] for rule in rules], dtype=np.int64).reshape(-1, len(outputs)),
            _padded_groups(groups), np.array(pieces, dtype=float), cut_offsets[-1])

    @classmethod
    def from_yaml(cls, path):
        """Build a tuner from a rule-base YAML file (see ``config/fuzzy.yaml``)."""
        return cls(load_rule_base(path))

    def weights(self, e, de):
        """
        Return the LQR weights ``(q_diag, r)`` for joint error ``e`` and its rate ``de``.

        Inputs outside their ranges are clipped to them. Where no rule fires, the rule
        base's ``fallback`` values are returned.

        :returns: ``q_diag``, a float ndarray of shape (4,), and ``r``, a float.
        :raises NonFiniteError: (a ValueError, from ``validation``) if ``e`` or ``de`` is
            NaN or Inf; callers such as the ROS node catch ValueError and skip the update.
        :raises TypeError: if an input is not a number.
        """
        e, de = as_array((e, de), (2,), '(e, de)').tolist()
        return self._infer(e, de)

    def _infer(self, e, de):
        """Return :meth:`weights` for finite floats ``e``, ``de``."""
        weights = infer_one(e, de, *self._tables)
        return weights[:4], weights[4].item()

    def batch_weights(self, e, de):
        """
        Return :meth:`weights` for N inputs at once: ``q_diag`` (N, 4) and ``r`` (N,).

        ``e`` and ``de`` are arrays of N finite values (not re-checked: the batched loop
        leaves non-finite rollouts out before it asks). Each row is what :meth:`weights`
        returns for that input, the same compiled function computing it.

        :raises ShapeError: if ``e`` and ``de`` are not two 1-D arrays of one length.
        """
        e = np.ascontiguousarray(e, dtype=float)
        de = np.ascontiguousarray(de, dtype=float)
        if e.ndim != 1 or de.shape != e.shape:
            raise ShapeError(f'e and de must be 1-D arrays of one length N, got shapes '
                             f'{e.shape} and {de.shape}')
        weights = infer(e, de, *self._tables)
        return weights[:, :4], weights[:, 4]

    def select_joint(self, e_vec, de_vec):
        """
        Return the ``(e, de)`` pair that feeds the system, per the selection mode.

        ``max_abs``: the joint with the larger ``|e|`` (joint 1 on a tie); ``joint1`` /
        ``joint2``: that joint. Both joints must be finite, so a NaN in the unused joint
        still raises ``NonFiniteError``.
        """
        e_vec = as_array(e_vec, (2,), 'e_vec').tolist()
        de_vec = as_array(de_vec, (2,), 'de_vec').tolist()
        joint = int(second_joint(self.selection, e_vec[0], e_vec[1]))
        return e_vec[joint], de_vec[joint]

    def weights_for_joints(self, e_vec, de_vec):
        """Return :meth:`weights` for the joint picked by :meth:`select_joint`."""
        return self._infer(*self.select_joint(e_vec, de_vec))

    def weights_for_state(self, x, q_ref, dq_ref):
        """Return :meth:`weights_for_joints` of the :func:`tracking_error` of state ``x``."""
        return self.weights_for_joints(*tracking_error(x, q_ref, dq_ref))

    def batch_weights_for_states(self, x, q_ref, dq_ref):
        """
        Return :meth:`batch_weights` for N states, each input picked as :meth:`select_joint`.

        ``x`` is (4, N), component first; ``q_ref``, ``dq_ref`` are (2, N) or (2, 1).
        """
        e, de = tracking_error(x, q_ref, dq_ref)
        second = second_joint(self.selection, e[0], e[1])
        return self.batch_weights(np.where(second, e[1], e[0]), np.where(second, de[1], de[0]))


def second_joint(selection, e1, e2):
    """
    Return whether joint 2 feeds the supervisor (True) rather than joint 1 (False).

    ``max_abs`` picks the joint with the larger ``|e|``, joint 1 on a tie; ``joint1`` and
    ``joint2`` pick that joint. ``e1``, ``e2`` are floats or arrays (then so is the answer).
    """
    if selection == 'max_abs':
        return abs(e2) > abs(e1)
    return selection == 'joint2'


def tracking_error(x, q_ref, dq_ref):
    """
    Return the supervisor's inputs ``(e, de) = (q_ref - q, dq_ref - dq)`` per joint.

    The error is reference minus measurement (doc/paper_reading.md), for the state
    ``x = [q1, q2, dq1, dq2]``, or for N states as a (4, N) array (then ``e`` and ``de``
    are (2, N)).
    """
    return np.asarray(q_ref) - x[:2], np.asarray(dq_ref) - x[2:]


def _rule_cells(e_pieces, de_pieces, then):
    """
    Return ``cells[m][n]``: the rules that can fire where e is in piece m and de in piece n.

    Each rule is ``(e_base, e_anchor, e_slope, de_base, de_anchor, de_slope, cuts)``: the
    two memberships are linear there (see :func:`_input_pieces`), and the rule raises
    ``cuts`` to the smaller of them.
    """
    return [[tuple((e_base, e_anchor, e_slope, de_base, de_anchor, de_slope, then[i][j])
                   for i, e_base, e_anchor, e_slope in e_piece
                   for j, de_base, de_anchor, de_slope in de_piece
                   if then[i][j] is not None)
             for de_piece in de_pieces]
            for e_piece in e_pieces]


def _padded_groups(groups):
    """
    Return the index groups as the rows of one int64 array, each ``[output, cut, ...]``.

    A shorter group repeats its first cut up to the longest group's width (a repeated
    member does not change a minimum).
    """
    width = max(len(group) for group in groups)
    return np.array([group + [group[1]] * (width - len(group)) for group in groups],
                    dtype=np.int64)


def paper_tuner():
    """Return the tuner of the package's ``config/fuzzy.yaml`` (the paper's rule base)."""
    return FuzzyTuner(paper_rule_base())
