"""Mamdani fuzzy tuner of the LQR weights: ``(e, de) -> (diag(Q), r)`` in microseconds.

Inference (paper Section 3.2): memberships of the clipped inputs, rule firing
``w = min(mu_e, mu_de)``, each output set cut at the largest firing among its rules
(implication min, aggregation max), and the centroid of the aggregate
``f(y) = max_k min(cut_k, mu_k(y))``.

The fast path computes that centroid exactly instead of sampling the universe. ``f`` is
piecewise linear and its kinks lie among: the set breakpoints, the crossings of two set
edges, and the points where an edge reaches a cut level. The first two are fixed and
precomputed; the last are ``edge(cut)`` for every edge and cut. ``f`` is linear between
consecutive candidates, so the trapezoid rule on them integrates it exactly. All five
outputs are processed at once as rows of numpy arrays. scikit-fuzzy's
``ControlSystemSimulation`` computes the same centroid on a sampled universe; the two
differ by O(h^2) for sample spacing h (see ``test/test_fuzzy.py``).
"""

import numpy as np

from lqrfl_ros.core.rule_base import load_rule_base, paper_rule_base
from lqrfl_ros.core.validation import as_array, as_scalar


def _edge_lines(mf):
    """
    Return the rising and falling edges of ``mf`` as lines ``mu = p + s y``.

    A vertical edge sits at a range end (the rule base checks that) and every evaluated
    point lies inside the range, so it becomes the constant line ``mu = 1``.
    """
    a, b, c, d = mf.corners
    rise = (-a / (b - a), 1.0 / (b - a)) if b > a else (1.0, 0.0)
    fall = (d / (d - c), -1.0 / (d - c)) if d > c else (1.0, 0.0)
    return rise, fall


def _padded(rows, fill):
    """Stack ragged rows into an array, padding each with its own ``fill(row)``."""
    width = max(len(row) for row in rows)
    return np.array([list(row) + [fill(row)] * (width - len(row)) for row in rows])


class FuzzyTuner:
    """
    Fast Mamdani inference for a :class:`~lqrfl_ros.core.rule_base.RuleBase`.

    Everything that does not depend on the inputs is precomputed here, per output row:
    edge lines, the rule-to-set masks and the fixed kink candidates. Outputs with fewer
    sets are padded with copies of their first set that no rule names (cut 0).
    """

    def __init__(self, rule_base):
        """Precompute the inference tables of ``rule_base``."""
        self.rule_base = rule_base
        self.selection = rule_base.selection
        e_var, de_var = rule_base.inputs
        self._input_lines = [np.array([_edge_lines(s.mf) for s in var.sets])
                             for var in rule_base.inputs]
        self._input_ranges = [(var.lo, var.hi) for var in rule_base.inputs]
        self._rule_e = np.array([e_var.set_names.index(rule.e_set)
                                 for rule in rule_base.rules], dtype=int)
        self._rule_de = np.array([de_var.set_names.index(rule.de_set)
                                  for rule in rule_base.rules], dtype=int)
        outputs = rule_base.outputs
        corners = _padded([[s.mf.corners for s in var.sets] for var in outputs],
                          lambda row: row[0])
        a, b, c, d = np.moveaxis(corners, -1, 0)
        # Edge positions at level mu: rising a + mu (b - a), falling d - mu (d - c).
        self._edge_x0 = np.concatenate([a, d], axis=1)
        self._edge_dx = np.concatenate([b - a, c - d], axis=1)
        lines = _padded([[_edge_lines(s.mf) for s in var.sets] for var in outputs],
                        lambda row: row[0])
        self._line_p = lines[..., 0]
        self._line_s = lines[..., 1]
        self._mask = np.zeros(corners.shape[:2] + (len(rule_base.rules),))
        for index, rule in enumerate(rule_base.rules):
            for row, (var, set_name) in enumerate(zip(outputs, rule.then)):
                self._mask[row, var.set_names.index(set_name), index] = 1.0
        self._lo = np.array([[var.lo] for var in outputs])
        self._hi = np.array([[var.hi] for var in outputs])
        self._fixed = _padded([self._fixed_candidates(var) for var in outputs],
                              lambda row: row[0])
        self._fallback_q = np.array(rule_base.fallback[:4])
        self._fallback_r = rule_base.fallback[4]

    @staticmethod
    def _fixed_candidates(var):
        """Return the range ends, the set breakpoints and the edge-edge crossings."""
        points = [var.lo, var.hi] + [x for s in var.sets for x in s.mf.corners]
        lines = [line for s in var.sets for line in _edge_lines(s.mf) if line[1] != 0.0]
        points += [(p_j - p_k) / (s_k - s_j)
                   for k, (p_k, s_k) in enumerate(lines)
                   for p_j, s_j in lines[k + 1:] if s_k != s_j]
        return sorted({min(max(x, var.lo), var.hi) for x in points})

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
        inputs = (as_scalar(e, 'e'), as_scalar(de, 'de'))
        mu_e, mu_de = (
            np.clip((lines[:, :, 0] + lines[:, :, 1] * min(max(x, lo), hi)).min(axis=1),
                    0.0, 1.0)
            for x, lines, (lo, hi) in zip(inputs, self._input_lines, self._input_ranges))
        firing = np.minimum(mu_e[self._rule_e], mu_de[self._rule_de])
        cuts = (self._mask * firing).max(axis=2)
        moving = self._edge_x0[:, :, None] + self._edge_dx[:, :, None] * cuts[:, None, :]
        y = np.sort(np.concatenate(
            [self._fixed, np.clip(moving.reshape(len(cuts), -1), self._lo, self._hi)],
            axis=1), axis=1)
        mu = (self._line_p[..., None] + self._line_s[..., None] * y[:, None, None, :]).min(2)
        f = np.maximum(np.minimum(mu, cuts[..., None]).max(axis=1), 0.0)
        dy = np.diff(y, axis=1)
        f1, f2, y1, y2 = f[:, :-1], f[:, 1:], y[:, :-1], y[:, 1:]
        area = (dy * (f1 + f2)).sum(axis=1) / 2.0
        moment = (dy * (y1 * (2.0 * f1 + f2) + y2 * (f1 + 2.0 * f2))).sum(axis=1) / 6.0
        if not np.all(area > 0.0):
            return self._fallback_q.copy(), self._fallback_r
        centroid = moment / area
        return centroid[:4], float(centroid[4])

    def select_joint(self, e_vec, de_vec):
        """
        Return the ``(e, de)`` pair that feeds the system, per the selection mode.

        ``max_abs``: the joint with the larger ``|e|`` (joint 1 on a tie); ``joint1`` /
        ``joint2``: that joint. Both joints must be finite, so a NaN in the unused joint
        still raises ``NonFiniteError``.
        """
        e_vec = as_array(e_vec, (2,), 'e_vec')
        de_vec = as_array(de_vec, (2,), 'de_vec')
        if self.selection == 'max_abs':
            joint = int(abs(e_vec[1]) > abs(e_vec[0]))
        else:
            joint = int(self.selection == 'joint2')
        return e_vec[joint], de_vec[joint]

    def weights_for_joints(self, e_vec, de_vec):
        """Return :meth:`weights` for the joint picked by :meth:`select_joint`."""
        return self.weights(*self.select_joint(e_vec, de_vec))


def paper_tuner():
    """Return the tuner of the package's ``config/fuzzy.yaml`` (the paper's rule base)."""
    return FuzzyTuner(paper_rule_base())
