"""
The LQR tracking law ``tau = -K (x - x_ref)``, with weights that can change online.

One object serves the offline simulation and the ROS controller node, so both compute the
same torque from the same state.
"""

from lqrfl_ros.core.arm.dynamics import ArmParams, inverse_dynamics
from lqrfl_ros.core.arm.linear_models import check_model_name, exact_model, paper_model
from lqrfl_ros.core.control.controller import Controller
from lqrfl_ros.core.control.riccati import check_weights, WarmRiccati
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
    """

    tunable = True

    def __init__(self, model='paper', params=None, q_diag=NOMINAL_Q_DIAG, r=NOMINAL_R,
                 feedforward=False, relinearize_period=0.01):
        self.model = check_model_name(model)
        self.params = params if params is not None else ArmParams()
        self.feedforward = bool(feedforward)
        self.relinearize_period = as_positive(relinearize_period, 'relinearize_period')
        self._next_relinearize = -np.inf
        self.a, self.b = paper_model() if model == 'paper' else exact_model(
            self.params, [0.0, 0.0])
        q_diag, r = check_weights(q_diag, r)
        self._riccati = WarmRiccati(self.a, self.b, q_diag, r)
        self.gain, self.q_diag, self.r = self._riccati.gain, q_diag, r

    def set_weights(self, q_diag, r):
        """Redesign ``K`` for ``Q = diag(q_diag)``, ``R = r I``; raises LqrDesignError."""
        q_diag, r = check_weights(q_diag, r)
        self.gain = self._riccati.solve(q_diag, r)[0]
        self.q_diag, self.r = q_diag, r
        return self.gain

    def set_operating_point(self, q, dq, ddq):
        """Re-linearize the ``exact`` model about ``(q, dq, ddq)`` and redesign ``K``."""
        a, b = exact_model(self.params, q, dq, ddq)
        previous = self._riccati.a, self._riccati.b
        self._riccati.retarget(a, b)
        try:
            self._riccati.solve(self.q_diag, self.r)
        except ValueError:
            self._riccati.retarget(*previous)
            raise
        self.a, self.b = a, b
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
