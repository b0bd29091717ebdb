# Mamdani fuzzy supervisor of the LQR weights (paper Section 3.2, Tables 1 and 3).
#
# Inference: AND = min, implication = min, aggregation = max, defuzzification = centroid.
# Everything here is editable; lqrfl_ros.core.rule_base checks the file on load and names
# the key to fix if something is wrong.
#
# Membership functions are written as explicit breakpoints (the paper's figures are lost;
# see doc/paper_reading.md for the reading taken):
#   tri:  [a, b, c]     rises from a to the peak b, falls to c
#   trap: [a, b, c, d]  rises from a to b, is 1 from b to c, falls to d
# Breakpoints must be nondecreasing and lie inside the variable's range. A vertical edge
# (a == b or c == d) is allowed only at an end of the range (a shoulder set).

# Samples of each universe for the scikit-fuzzy reference implementation. The fast path
# is exact and does not sample; the two agree when every breakpoint lies on this grid
# (true for the paper's sets, whose breakpoints are multiples of (hi - lo) / 4 or / 2).
universe_samples: 1001

# Which joint feeds the single two-input system (the paper does not say):
#   max_abs  the joint with the larger |e| supplies its signed e and its de (ties: joint 1)
#   joint1   always joint 1
#   joint2   always joint 2
selection: max_abs

# Inputs: e = q_ref - q (rad), de = dq_ref - dq (rad/s). Values outside the range are
# clipped to it. With w = (hi - lo) / 4 and c_k = lo + k w the sets are
# NB = trap(lo, lo, c0, c1), NM = tri(c0, c1, c2), Z = tri(c1, c2, c3),
# PM = tri(c2, c3, c4), PB = trap(c3, c4, hi, hi).
inputs:
  e:
    range: [-1.2, 1.25]
    sets:
      NB: {shape: trap, points: [-1.2, -1.2, -1.2, -0.5875]}
      NM: {shape: tri, points: [-1.2, -0.5875, 0.025]}
      Z: {shape: tri, points: [-0.5875, 0.025, 0.6375]}
      PM: {shape: tri, points: [0.025, 0.6375, 1.25]}
      PB: {shape: trap, points: [0.6375, 1.25, 1.25, 1.25]}
  de:
    range: [-2.0, 2.25]
    sets:
      NB: {shape: trap, points: [-2.0, -2.0, -2.0, -0.9375]}
      NM: {shape: tri, points: [-2.0, -0.9375, 0.125]}
      Z: {shape: tri, points: [-0.9375, 0.125, 1.1875]}
      PM: {shape: tri, points: [0.125, 1.1875, 2.25]}
      PB: {shape: trap, points: [1.1875, 2.25, 2.25, 2.25]}

# Outputs (Table 3): the diagonal of Q (q1..q4) and the scalar r of R = r I2. With
# m = (lo + hi) / 2: S = tri(lo, lo, m), M = tri(lo, m, hi), B = tri(m, hi, hi).
outputs:
  q1:
    range: [0.98, 1.21]
    sets:
      S: {shape: tri, points: [0.98, 0.98, 1.095]}
      M: {shape: tri, points: [0.98, 1.095, 1.21]}
      B: {shape: tri, points: [1.095, 1.21, 1.21]}
  q2:
    range: [1.0, 1.1]
    sets:
      S: {shape: tri, points: [1.0, 1.0, 1.05]}
      M: {shape: tri, points: [1.0, 1.05, 1.1]}
      B: {shape: tri, points: [1.05, 1.1, 1.1]}
  q3:
    range: [0.05, 0.3]
    sets:
      S: {shape: tri, points: [0.05, 0.05, 0.175]}
      M: {shape: tri, points: [0.05, 0.175, 0.3]}
      B: {shape: tri, points: [0.175, 0.3, 0.3]}
  q4:
    range: [0.1, 0.4]
    sets:
      S: {shape: tri, points: [0.1, 0.1, 0.25]}
      M: {shape: tri, points: [0.1, 0.25, 0.4]}
      B: {shape: tri, points: [0.25, 0.4, 0.4]}
  r:
    range: [0.8, 0.95]
    sets:
      S: {shape: tri, points: [0.8, 0.8, 0.875]}
      M: {shape: tri, points: [0.8, 0.875, 0.95]}
      B: {shape: tri, points: [0.875, 0.95, 0.95]}

# Table 1, as doc/paper_reading.md transcribes and corrects it. Rows are sets of e,
# columns sets of de; every (row, column) pair must be present. A cell reads
# 'q1 q2 q3 q4 / r', naming one output set per output; '-' means no rule for that pair. The table is point-symmetric:
# cell(e, de) == cell(-e, -de).
rules:
  NB: {NB: S B M M / B, NM: M M M M / M, Z: S S B B / B, PM: B M S S / S, PB: B M S S / S}
  NM: {NB: B B S M / S, NM: B M S M / S, Z: M M S M / S, PM: B M S M / S, PB: B M S M / S}
  Z: {NB: M B M S / M, NM: B B S S / M, Z: S S M M / B, PM: B B S S / M, PB: M B M S / M}
  PM: {NB: B M S M / S, NM: B M S M / S, Z: M M S M / S, PM: B M S M / S, PB: B B S M / S}
  PB: {NB: B M S S / S, NM: B M S S / S, Z: S S B B / B, PM: M M M M / M, PB: S B M M / B}

# Weights returned where no rule fires (only possible if the sets leave a gap or cells
# are '-'). Default: the middle of each output range.
fallback: {q1: 1.095, q2: 1.05, q3: 0.175, q4: 0.25, r: 0.875}
