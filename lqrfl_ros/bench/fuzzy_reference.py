"""
The rule base as a scikit-fuzzy ``ControlSystem``: the slow reference for the fast path.

Each variable's universe is ``universe_samples`` evenly spaced points on its range and
each set is skfuzzy's ``trimf`` / ``trapmf`` sampled there; inference is Mamdani
(min / min / max / centroid). Used by the tests and by ``lqrfl bench``.
"""

import functools

from lqrfl_ros.core.fuzzy.rule_base import OUTPUT_NAMES, paper_rule_base
from lqrfl_ros.core.validation import as_scalar
import numpy as np
from skfuzzy import control as ctrl
from skfuzzy import membership

SKFUZZY_MF = {'tri': membership.trimf, 'trap': membership.trapmf}


class ReferenceTuner:
    """A scikit-fuzzy ``ControlSystemSimulation`` of a :class:`RuleBase`."""

    def __init__(self, rule_base):
        """Build the antecedents, consequents and rules of ``rule_base``."""
        self.rule_base = rule_base
        samples = rule_base.universe_samples
        e, de = (_variable(ctrl.Antecedent, var, samples) for var in rule_base.inputs)
        outputs = [_variable(ctrl.Consequent, var, samples) for var in rule_base.outputs]
        rules = [ctrl.Rule(e[rule.e_set] & de[rule.de_set],
                           [output[name] for output, name in zip(outputs, rule.then)])
                 for rule in rule_base.rules]
        self.system = ctrl.ControlSystem(rules)
        self.simulation = ctrl.ControlSystemSimulation(self.system)

    def weights(self, e, de):
        """Return ``(q_diag, r)`` like :meth:`FuzzyTuner.weights`, inputs clipped alike."""
        for var, value in zip(self.rule_base.inputs, (e, de)):
            self.simulation.input[var.name] = float(np.clip(as_scalar(value, var.name),
                                                            var.lo, var.hi))
        self.simulation.compute()
        values = [self.simulation.output[name] for name in OUTPUT_NAMES]
        return np.array(values[:4]), float(values[4])

    def weights_many(self, e, de):
        """
        Return ``(q_diags, rs)``, shapes ``(n, 4)`` and ``(n,)``, for input arrays of ``n``.

        One run of scikit-fuzzy's array mode: point by point the numbers of
        :meth:`weights`, several times quicker than ``n`` calls of it.
        """
        inputs = [np.asarray(value, dtype=float) for value in (e, de)]
        if inputs[0].ndim != 1 or inputs[0].shape != inputs[1].shape:
            raise ValueError('e and de must be 1-D arrays of one length, got shapes '
                             f'{inputs[0].shape} and {inputs[1].shape}')
        # A simulation of its own: one that has run on arrays refuses scalars afterwards.
        simulation = ctrl.ControlSystemSimulation(self.system)
        for var, value in zip(self.rule_base.inputs, inputs):
            simulation.input[var.name] = np.clip(value, var.lo, var.hi)
        simulation.compute()
        values = np.column_stack([simulation.output[name] for name in OUTPUT_NAMES])
        return values[:, :4], values[:, 4]


def _variable(kind, var, samples):
    fuzzy_var = kind(np.linspace(var.lo, var.hi, samples), var.name)
    for fuzzy_set in var.sets:
        fuzzy_var[fuzzy_set.name] = SKFUZZY_MF[fuzzy_set.mf.shape](
            fuzzy_var.universe, list(fuzzy_set.mf.points))
    return fuzzy_var


@functools.lru_cache(maxsize=1)
def paper_reference():
    """Return the :class:`ReferenceTuner` of the package's ``config/fuzzy.yaml``."""
    return ReferenceTuner(paper_rule_base())
