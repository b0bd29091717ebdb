"""
Mamdani fuzzy tuner of the LQR weights: ``(e, de) -> (diag(Q), r)`` in microseconds.

:class:`FuzzyTuner` holds a rule base and its tables (``core/fuzzy/tables.py``, where the
exact centroid is derived) and evaluates them with one compiled function
(:mod:`~lqrfl_ros.core.fuzzy.mamdani`) for one input (:meth:`FuzzyTuner.weights`) and for
N (:meth:`FuzzyTuner.batch_weights`).

scikit-fuzzy's ``ControlSystemSimulation`` computes the same centroid on a sampled
universe; the two differ by O(h^2) for sample spacing h, about 2e-7 for the paper's rule
base with 1001 samples (checked in ``test/test_fuzzy.py``).
"""

from lqrfl_ros.core.fuzzy.mamdani import infer, infer_one
from lqrfl_ros.core.fuzzy.rule_base import load_rule_base, paper_rule_base
from lqrfl_ros.core.fuzzy.tables import inference_tables
from lqrfl_ros.core.validation import as_array, ShapeError
import numpy as np


class FuzzyTuner:
    """
    Fast, exact Mamdani inference for a :class:`~lqrfl_ros.core.fuzzy.rule_base.RuleBase`.

    Everything that does not depend on the inputs is precomputed at construction: for each
    cell of the input plane where every membership is linear, the rules that can fire
    there; and the area/moment polynomial pieces of every output.
    """

    def __init__(self, rule_base, tables=None):
        """
        Hold ``rule_base`` and its inference tables, built here unless given.

        ``tables`` is what :func:`~lqrfl_ros.core.fuzzy.tables.inference_tables` returns
        for ``rule_base`` (built elsewhere, in the supervisor node's worker process).
        """
        self.rule_base = rule_base
        self.selection = rule_base.selection
        self._tables = inference_tables(rule_base) if tables is None else tables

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


def paper_tuner():
    """Return the tuner of the package's ``config/fuzzy.yaml`` (the paper's rule base)."""
    return FuzzyTuner(paper_rule_base())
