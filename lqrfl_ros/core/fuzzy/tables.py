"""
The inference tables of a rule base: what the Mamdani kernels read besides the inputs.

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

This module precomputes, once per rule base, the cells of the input plane where every
membership is linear with the rules that can fire there (four at most when neighbouring
sets overlap pairwise), and the pieces with their polynomials. It imports no compiled code,
so a process that only builds tables (the supervisor node's worker) does not load numba.
"""

from itertools import combinations

from lqrfl_ros.core.fuzzy.rule_base import overlapping_subsets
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


def inference_tables(rule_base):
    """
    Return the tables of ``rule_base``: the arguments of the mamdani kernels after the inputs.

    C-ordered float64 and int64 arrays (and the cut count), in the order and with the
    meaning :mod:`~lqrfl_ros.core.fuzzy.mamdani` gives, so that one compiled version serves
    every rule base.
    """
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
    return (
        np.array([e_var.lo, e_var.hi, de_var.lo, de_var.hi]),
        np.array(rule_base.fallback, dtype=float),
        np.array(e_breaks, dtype=float), np.array(de_breaks, dtype=float),
        np.cumsum([0] + [len(cell) for cell in cells], dtype=np.int64),
        np.array([rule[:6] for rule in rules], dtype=float).reshape(-1, 6),
        np.array([rule[6] for rule in rules], dtype=np.int64).reshape(-1, len(outputs)),
        _padded_groups(groups), np.array(pieces, dtype=float), cut_offsets[-1])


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
