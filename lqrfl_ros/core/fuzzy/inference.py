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

A call fires only the rules whose two input sets are both active (four at most when
neighbouring sets overlap pairwise), gathers the cuts, forms ``s, s^2, s^3`` for every
piece and multiplies by one precomputed matrix, for all five outputs at once.

:meth:`FuzzyTuner.batch_weights` evaluates the same tables for N inputs at once: the rules
of every cell are padded to a common count with rules that never fire, so each input's
cell is one row of an array, and the cuts, pieces and polynomials are those of the scalar
path (:meth:`FuzzyTuner._sums` serves both).

scikit-fuzzy's ``ControlSystemSimulation`` computes the same centroid on a sampled
universe; the two differ by O(h^2) for sample spacing h, about 2e-7 for the paper's rule
base with 1001 samples (checked in ``test/test_fuzzy.py``).
"""

from bisect import bisect_right
from itertools import combinations

from lqrfl_ros.core.fuzzy.rule_base import (load_rule_base, overlapping_subsets,
                                            paper_rule_base)
from lqrfl_ros.core.validation import as_array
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
        """Precompute the inference tables of ``rule_base``."""
        self.rule_base = rule_base
        self.selection = rule_base.selection
        e_var, de_var = rule_base.inputs
        outputs = rule_base.outputs
        # Cut k belongs to one set of one output; then[i][j] lists the cuts that the rule
        # (e set i, de set j) raises, one per output, or is None where no rule is written.
        cut_offsets = np.cumsum([0] + [len(var.sets) for var in outputs]).tolist()
        self._cut_count = cut_offsets[-1]
        then = [[None] * len(de_var.sets) for _ in e_var.sets]
        for rule in rule_base.rules:
            then[e_var.set_names.index(rule.e_set)][de_var.set_names.index(
                rule.de_set)] = tuple(offset + var.set_names.index(name) for offset, var, name
                                      in zip(cut_offsets, outputs, rule.then))
        self._e_range, self._de_range = (e_var.lo, e_var.hi), (de_var.lo, de_var.hi)
        self._e_breaks, e_pieces = _input_pieces(e_var)
        self._de_breaks, de_pieces = _input_pieces(de_var)
        self._cells = _rule_cells(e_pieces, de_pieces, then)
        self._batch_cells = _padded_cells(self._cells, self._cut_count)
        member_groups, t0, dt, poly = [], [], [], []
        for row, (offset, var) in enumerate(zip(cut_offsets, outputs)):
            for sign, subset, start, stop, area, moment in _output_pieces(var):
                member_groups.append([offset + k for k in subset])
                t0.append(start)
                dt.append(stop - start)
                # Columns [areas..., moments...]; rows the powers s, s^2, s^3.
                column = np.zeros((3, 2 * len(outputs)))
                column[:, row] = np.multiply(sign, area)
                column[:, len(outputs) + row] = np.multiply(sign, moment)
                poly.append(column)
        self._members = _member_columns(member_groups)
        self._t0, self._dt = np.array(t0), np.array(dt)
        # Rows ordered [s of every piece, s^2 of every piece, s^3 of every piece].
        self._poly = np.stack(poly, axis=1).reshape(3 * len(poly), -1)
        self._fallback = list(rule_base.fallback)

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
        e = min(max(e, self._e_range[0]), self._e_range[1])
        de = min(max(de, self._de_range[0]), self._de_range[1])
        cuts = [0.0] * self._cut_count
        cell = self._cells[bisect_right(self._e_breaks, e)][bisect_right(self._de_breaks, de)]
        for e_base, e_anchor, e_slope, de_base, de_anchor, de_slope, raised in cell:
            firing = min(e_base + (e - e_anchor) * e_slope, de_base + (de - de_anchor) * de_slope)
            for k in raised:
                if firing > cuts[k]:
                    cuts[k] = firing
        sums = self._sums(np.array(cuts)).tolist()
        area, moment = sums[:len(sums) // 2], sums[len(sums) // 2:]
        # Every s is exactly 0 when no rule fires, so the areas are exactly 0.
        if min(area) <= 0.0:
            return np.array(self._fallback[:4]), self._fallback[4]
        centroid = [m / a for m, a in zip(moment, area)]
        return np.array(centroid[:4]), centroid[4]

    def _sums(self, cuts):
        """
        Return the areas then the moments of the five aggregates, from the output cuts.

        ``cuts`` has shape (..., cut count): one input (the scalar path) or one row per
        input (the batched path); the result has shape (..., 10).
        """
        # c_T, the smallest cut of each subset T.
        c_t = cuts.take(self._members[0], axis=-1)
        for column in self._members[1:]:
            c_t = np.minimum(c_t, cuts.take(column, axis=-1))
        s = np.minimum(np.maximum(c_t - self._t0, 0.0), self._dt)
        s2 = s * s
        return np.concatenate((s, s2, s2 * s), axis=-1).dot(self._poly)

    def batch_weights(self, e, de):
        """
        Return :meth:`weights` for N inputs at once: ``q_diag`` (N, 4) and ``r`` (N,).

        ``e`` and ``de`` are arrays of N finite values (not re-checked: the batched loop
        leaves non-finite rollouts out before it asks). Clipping, the cells, the cuts and
        the centroid are those of :meth:`weights`, input by input.
        """
        e = np.minimum(np.maximum(e, self._e_range[0]), self._e_range[1])
        de = np.minimum(np.maximum(de, self._de_range[0]), self._de_range[1])
        params, raises = self._batch_cells
        cell = (np.searchsorted(self._e_breaks, e, side='right') * len(self._cells[0])
                + np.searchsorted(self._de_breaks, de, side='right'))
        rule = params[cell]
        firing = np.minimum(rule[..., 0] + (e[:, None] - rule[..., 1]) * rule[..., 2],
                            rule[..., 3] + (de[:, None] - rule[..., 4]) * rule[..., 5])
        # Each cut is the largest firing among the rules that raise it, and 0 if none does.
        raised = raises[cell]
        cuts = np.zeros(raised.shape[::2])
        for k in range(raised.shape[1]):
            cuts = np.maximum(cuts, firing[:, k, None] * raised[:, k])
        sums = self._sums(cuts)
        half = sums.shape[-1] // 2
        area, moment = sums[:, :half], sums[:, half:]
        unfired = area.min(axis=1) <= 0.0
        with np.errstate(divide='ignore', invalid='ignore'):
            centroid = moment / area
        centroid[unfired] = self._fallback
        return centroid[:, :4], centroid[:, 4]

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


def _padded_cells(cells, cut_count):
    """
    Return ``(params, raises)``: the rules of every cell as arrays, for the batched path.

    Cell ``(m, n)`` is row ``m * len(cells[0]) + n``. ``params[row, k]`` holds rule ``k``'s
    ``(e_base, e_anchor, e_slope, de_base, de_anchor, de_slope)`` and ``raises[row, k]`` is 1
    for the cuts it raises. Cells with fewer rules are padded with rules whose memberships
    are 0 everywhere and that raise nothing, so they change no cut.
    """
    flat = [cell for row in cells for cell in row]
    count = max(1, max(len(cell) for cell in flat))
    params = np.zeros((len(flat), count, 6))
    raises = np.zeros((len(flat), count, cut_count))
    for row, cell in enumerate(flat):
        for k, (*memberships, raised) in enumerate(cell):
            params[row, k] = memberships
            raises[row, k, list(raised)] = 1.0
    return params, raises


def _member_columns(groups):
    """
    Return index groups as columns: ``min`` over ``x[column]`` gives each group's minimum.

    Column ``g`` holds member ``g`` of every group, or the group's first member where the
    group is smaller (a repeated member does not change a minimum).
    """
    width = max(len(group) for group in groups)
    return tuple(np.array([group[g] if g < len(group) else group[0] for group in groups])
                 for g in range(width))


def paper_tuner():
    """Return the tuner of the package's ``config/fuzzy.yaml`` (the paper's rule base)."""
    return FuzzyTuner(paper_rule_base())
