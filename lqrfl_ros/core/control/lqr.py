"""
The LQR tracking law ``tau = -K (x - x_ref)``, with weights that can change online.

One object serves the offline simulation and the ROS controller node, so both compute the
same torque from the same state.
"""

from lqrfl_ros.core.arm.dynamics import ArmParams, inverse_dynamics
from lqrfl_ros.core.arm.linear_models import check_model_name, exact_model, paper_model
from lqrfl_ros.core.control.controller import Controller
from lqrfl_ros.core.control.riccati import (check_sampled_stability, check_weights,
                                            LqrDesignError, WarmRiccati, zero_order_hold)
from lqrfl_ros.core.validation import as_array, as_positive, ShapeError
import numpy as np

# The paper's baseline weights (Section 4.1): Q = C^T C = diag(1, 1, 0, 0), R = 1.
NOMINAL_Q_DIAG = (1.0, 1.0, 0.0, 0.0)
NOMINAL_R = 1.0


class LqrController(Controller):
    """
    LQR state feedback about a moving reference; tunable (the supervisor sets its weights).

    ``model`` is ``'paper'`` (Eq. 22-23, fixed) or ``'exact'`` (Eq. 9 linearized about the
    reference, re-linearized every ``relinearize_period`` seconds). ``feedforward`` adds
    ``M(q_ref) ddq_ref + V(q_ref, dq_ref) dq_ref`` to the feedback torque.
    A weight change or re-linearization that fails leaves the previous gain in force.

    With ``sample_period`` (s), a gain is accepted only if it also stabilizes the design
    model sampled at that period with a zero-order hold, the loop as it runs
    (:func:`~lqrfl_ros.core.control.riccati.check_sampled_stability`).
    """

    tunable = True

    def __init__(self, model='paper', params=None, q_diag=NOMINAL_Q_DIAG, r=NOMINAL_R,
                 feedforward=False, relinearize_period=0.01, sample_period=None):
        self.model = check_model_name(model)
        self.sample_period = None if sample_period is None else as_positive(
            sample_period, 'sample_period')
        self.params = params if params is not None else ArmParams()
        self.feedforward = bool(feedforward)
        self.relinearize_period = as_positive(relinearize_period, 'relinearize_period')
        self._next_relinearize = -np.inf
        self.a, self.b = paper_model() if model == 'paper' else exact_model(
            self.params, [0.0, 0.0])
        q_diag, r = check_weights(q_diag, r)
        self._riccati = WarmRiccati(self.a, self.b, q_diag, r)
        self._sampled = self._sample(self.a, self.b)
        self._check_sampled(self._sampled, self._riccati.gain)
        self.gain, self.q_diag, self.r = self._riccati.gain, q_diag, r

    def _sample(self, a, b):
        """Return the sampled model ``(Ad, Bd)``, or None without a sample period."""
        return None if self.sample_period is None else zero_order_hold(a, b, self.sample_period)

    def _check_sampled(self, sampled, gain):
        if sampled is not None:
            check_sampled_stability(*sampled, gain, self.sample_period)

    @property
    def uses_acceleration(self):
        """Return True if ``ddq_ref`` enters the torque: feedforward, or the exact model."""
        return self.feedforward or self.model == 'exact'

    def set_weights(self, q_diag, r):
        """Redesign ``K`` for ``Q = diag(q_diag)``, ``R = r I``; raises LqrDesignError."""
        q_diag, r = check_weights(q_diag, r)
        previous = self._riccati.gain, self._riccati.p
        gain = self._riccati.solve(q_diag, r)[0]
        try:
            self._check_sampled(self._sampled, gain)
        except LqrDesignError:
            self._riccati.gain, self._riccati.p = previous
            raise
        self.gain, self.q_diag, self.r = gain, q_diag, r
        return self.gain

    def set_operating_point(self, q, dq, ddq):
        """Re-linearize the ``exact`` model about ``(q, dq, ddq)`` and redesign ``K``."""
        a, b = exact_model(self.params, q, dq, ddq)
        previous = self._riccati.a, self._riccati.b, self._riccati.gain, self._riccati.p
        sampled = self._sample(a, b)
        self._riccati.retarget(a, b)
        try:
            self._check_sampled(sampled, self._riccati.solve(self.q_diag, self.r)[0])
        except ValueError:
            self._riccati.retarget(*previous[:2])
            self._riccati.gain, self._riccati.p = previous[2:]
            raise
        self.a, self.b, self._sampled = a, b, sampled
        self.gain = self._riccati.gain

    def torque(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return the joint torques for measured state ``x`` and the reference at time ``t``."""
        x = as_array(x, (4,), 'x')
        x_ref = np.concatenate((q_ref, dq_ref))
        if x_ref.shape != (4,):
            raise ShapeError(f'q_ref and dq_ref must have 2 values each, got {x_ref.size} in all')
        if self.model == 'exact' and t >= self._next_relinearize:
            self.set_operating_point(q_ref, dq_ref, ddq_ref)
            self._next_relinearize = t + self.relinearize_period
        tau = self.gain.dot(x_ref - x)
        if self.feedforward:
            tau = tau + inverse_dynamics(self.params, x_ref[:2], x_ref[2:], ddq_ref)
        return tau
