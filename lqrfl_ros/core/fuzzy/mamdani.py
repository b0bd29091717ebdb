"""
The Mamdani inference of :class:`~lqrfl_ros.core.fuzzy.inference.FuzzyTuner`, compiled.

For each input ``(e, de)``: clip both to their ranges, find the cell of the input plane
that holds the point (every membership is linear there), fire the cell's rules
``w = min(mu_e, mu_de)``, cut each output set at ``c_k``, the largest firing among the rules
that name it, and sum the exact area and moment of every output's aggregate from the
precomputed pieces: for the group ``T`` of a piece ``c_T = min_{k in T} c_k``,
``s = clip(c_T - t0, 0, t1 - t0)`` and the piece adds its polynomials in ``s, s^2, s^3``
(the derivation is in :mod:`~lqrfl_ros.core.fuzzy.tables`). The weights are the
centroids ``moment / area``, or the rule base's fallback where no rule fires (then every
``s``, hence every area, is exactly 0).

:func:`infer_row` is that computation for one input. One loop (:func:`infer_one`) and N
loops (:func:`infer`) call it, compiled by numba when this module is imported and cached
(:mod:`lqrfl_ros.core.compiled`), so the supervisor node, the one-loop simulation and the
batched loop run one definition, in microseconds for one input as for each of N.

The tables (:func:`~lqrfl_ros.core.fuzzy.tables.inference_tables` builds them) are:

- ``limits``: ``[e_lo, e_hi, de_lo, de_hi]``, the input ranges; ``fallback``: the five
  output values where no rule fires.
- ``e_breaks``, ``de_breaks``: the interior breakpoints of the input memberships, sorted;
  the cell of ``(e, de)`` is ``bisect_right(e_breaks, e) * (len(de_breaks) + 1) +
  bisect_right(de_breaks, de)``.
- ``cell_start``: the rules of cell ``c`` are rows ``cell_start[c]`` to
  ``cell_start[c + 1]`` of ``rules``, each ``(e_base, e_anchor, e_slope, de_base,
  de_anchor, de_slope)`` with ``mu = base + (x - anchor) slope``, and of ``rule_cuts``,
  the cut each rule raises, one per output.
- ``piece_sets``: per piece of the centroid sums, its output then the cuts of its group
  ``T`` (a smaller group repeats its first cut, which leaves the minimum alone);
  ``pieces``: per piece ``(t0, t1 - t0, area coefficients of s, s^2, s^3, moment
  coefficients of s, s^2, s^3)``, the inclusion-exclusion sign included.
"""

import numba
import numpy as np


@numba.njit(cache=True)
def bisect_right(breaks, x):
    """Return the number of ``breaks`` (sorted) that are ``<= x``, as ``bisect.bisect_right``."""
    lo, hi = 0, breaks.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if x < breaks[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@numba.njit(cache=True)
def infer_row(e, de, limits, fallback, e_breaks, de_breaks, cell_start, rules, rule_cuts,
              piece_sets, pieces, cuts, sums, out):
    """
    Write the weights ``[q1, q2, q3, q4, r]`` of the input ``(e, de)`` into ``out``.

    ``cuts`` (one per output set) and ``sums`` (2, outputs: areas, moments) are scratch.
    """
    e = min(max(e, limits[0]), limits[1])
    de = min(max(de, limits[2]), limits[3])
    cell = bisect_right(e_breaks, e) * (de_breaks.shape[0] + 1) + bisect_right(de_breaks, de)
    cuts[:] = 0.0
    for rule in range(cell_start[cell], cell_start[cell + 1]):
        firing = min(rules[rule, 0] + (e - rules[rule, 1]) * rules[rule, 2],
                     rules[rule, 3] + (de - rules[rule, 4]) * rules[rule, 5])
        for k in rule_cuts[rule]:
            if firing > cuts[k]:
                cuts[k] = firing
    sums[:, :] = 0.0
    for piece in range(pieces.shape[0]):
        c_t = cuts[piece_sets[piece, 1]]
        for member in range(2, piece_sets.shape[1]):
            c_t = min(c_t, cuts[piece_sets[piece, member]])
        s = min(max(c_t - pieces[piece, 0], 0.0), pieces[piece, 1])
        s2 = s * s
        s3 = s2 * s
        output = piece_sets[piece, 0]
        sums[0, output] += pieces[piece, 2] * s + pieces[piece, 3] * s2 + pieces[piece, 4] * s3
        sums[1, output] += pieces[piece, 5] * s + pieces[piece, 6] * s2 + pieces[piece, 7] * s3
    if sums[0].min() <= 0.0:
        out[:] = fallback
    else:
        for output in range(out.shape[0]):
            out[output] = sums[1, output] / sums[0, output]


# The tables' types, after the inputs: compiled when this module is imported (or loaded
# from numba's cache beside it), so that no node compiles in the middle of its loop.
_TABLES = 'f8[:], f8[:], f8[:], f8[:], i8[:], f8[:, :], i8[:, :], i8[:, :], f8[:, :], i8'


@numba.njit(f'(f8, f8, {_TABLES})', cache=True)
def infer_one(e, de, limits, fallback, e_breaks, de_breaks, cell_start, rules, rule_cuts,
              piece_sets, pieces, cut_count):
    """Return the weights ``[q1, q2, q3, q4, r]`` (5,) of one input (floats ``e``, ``de``)."""
    out = np.empty(fallback.shape[0])
    infer_row(e, de, limits, fallback, e_breaks, de_breaks, cell_start, rules, rule_cuts,
              piece_sets, pieces, np.empty(cut_count), np.empty((2, out.shape[0])), out)
    return out


@numba.njit(f'(f8[:], f8[:], {_TABLES})', cache=True)
def infer(e, de, limits, fallback, e_breaks, de_breaks, cell_start, rules, rule_cuts,
          piece_sets, pieces, cut_count):
    """Return the weights (N, 5) of N inputs, ``e`` and ``de`` arrays (N,)."""
    out = np.empty((e.shape[0], fallback.shape[0]))
    cuts, sums = np.empty(cut_count), np.empty((2, fallback.shape[0]))
    for row in range(e.shape[0]):
        infer_row(e[row], de[row], limits, fallback, e_breaks, de_breaks, cell_start, rules,
                  rule_cuts, piece_sets, pieces, cuts, sums, out[row])
    return out
