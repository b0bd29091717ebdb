"""
LQI: LQR with integral action on each joint's error, and its anti-windup.

The design state is ``[x; w]``, with ``w = integral of (q_ref - q) dt`` one integrator per
joint, and about the reference ``[x_ref; 0]`` it obeys

    d/dt [x - x_ref; w] = [[A, 0], [-C, 0]] [x - x_ref; w] + [[B], [0]] u,  C = [I 0],

the linear model ``(A, B)`` of the LQR design (:func:`integral_model`). The Riccati design
on it with ``Q = diag(q1..q4, qi1, qi2)`` and ``R = r I`` gives ``K = [K_x, K_w]`` (2x6)
and the law ``tau = K_x (x_ref - x) - K_w w`` plus what the LQR adds (feedforward,
gravity compensation, friction feedforward). A constant load torque then leaves no
steady-state error: at rest ``dw/dt = q_ref - q`` must vanish.

The integrator advances at each call by the time since the previous call (none at the
first), ``w += dt (q_ref - q)`` with the error of the call: deterministic in ``t``, so the
node in lockstep and the offline loop integrate alike. A time that goes back (a restarted
clock) integrates nothing.

Anti-windup by conditional integration: a step's integration is skipped when it would
push a joint's command that is already at or beyond ``torque_limit`` further out (the
command before the plant's limit, computed with the integrator as it was).
"""

from lqrfl_ros.core.control.controller import matvec
from lqrfl_ros.core.control.lqr import LqrController, NOMINAL_Q_DIAG, NOMINAL_R
from lqrfl_ros.core.control.riccati import LqrDesignError
from lqrfl_ros.core.validation import as_array, as_positive
import numpy as np

#: Integral weight per joint of ``Q`` (the design state's last two entries). With the
#: paper's weights, 30 integrates a torque pulse's deviation out within the 3 s that
#: test_experiment.py asks of every controller on the ``disturbance`` scenario; smaller
#: weights leave a slow tail (the integrator mode's pole nears the origin as qi -> 0).
DEFAULT_QI = (30.0, 30.0)
#: The command the anti-windup treats as saturated, N m: the plant's default limit.
DEFAULT_TORQUE_LIMIT = 10.0
_C = np.hstack([np.eye(2), np.zeros((2, 2))])


def integral_model(a, b):
    """
    Return ``([[A, 0], [-C, 0]], [[B], [0]])``: the model with ``dw/dt = q_ref - q``.

    ``a`` (..., 4, 4) and ``b`` (..., 4, 2), one model or a stack; the results have the
    same leading shape, (..., 6, 6) and (..., 6, 2).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    lead = a.shape[:-2]
    augmented_a = np.zeros(lead + (6, 6))
    augmented_a[..., :4, :4] = a
    augmented_a[..., 4:, :4] = -_C
    augmented_b = np.zeros(lead + (6, 2))
    augmented_b[..., :4, :] = b
    return augmented_a, augmented_b


def check_integral_weights(qi):
    """Return ``qi`` (one per joint) as a float array, or raise LqrDesignError."""
    qi = as_array(qi, (2,), 'qi').copy()
    if min(qi.tolist()) <= 0.0:
        raise LqrDesignError(f'qi must be > 0 for each joint (the integrators are marginal '
                             f'modes the design has to weight), got {qi.tolist()}')
    return qi


class LqiController(LqrController):
    """
    LQR with an integrator per joint (module docstring); tunable as the LQR.

    Options as :class:`LqrController`'s, plus ``qi`` (the integral weights, which stay
    fixed while the supervisor retunes ``q_diag`` and ``r``) and ``torque_limit`` (N m,
    the anti-windup's saturation). ``gain`` is ``K = [K_x, K_w]`` (2x6) and ``(a, b)`` the
    integral model it was designed on.
    """

    shared = LqrController.shared + ('torque_limit',)
    per_loop = LqrController.per_loop + ('qi',)

    def __init__(self, model='paper', params=None, q_diag=NOMINAL_Q_DIAG, r=NOMINAL_R,
                 qi=DEFAULT_QI, torque_limit=DEFAULT_TORQUE_LIMIT, **options):
        self.qi = check_integral_weights(qi)
        self.torque_limit = as_positive(torque_limit, 'torque_limit')
        self.reset()
        super().__init__(model, params, q_diag, r, **options)

    def _stacked(self, controllers):
        super()._stacked(controllers)
        self.reset()

    def reset(self):
        """Clear the integrators (a stack's, every loop's) and the time of the last call."""
        super().reset()
        zero = np.zeros(self.count) if self.batched else 0.0
        self._w, self._t_last = [zero, zero], None

    @property
    def integral_gain(self):
        """Return ``K_w``, the gain on the integrators: (2, 2); (N, 2, 2) for a stack."""
        return self.gain[..., 4:]

    def _design_model(self, a, b):
        return integral_model(a, b)

    def _design_weights(self, q_diag, rows=None):
        if not self.batched:
            return np.concatenate([q_diag, self.qi])
        return np.hstack([q_diag, self.qi[rows]])

    def _refresh(self, rows=None):
        super()._refresh(rows)
        self._integral = ([row[4:] for row in self._gain] if not self.batched
                          else self._gain[:, 4:])

    def _torques(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return the LQR's torque minus ``K_w w``, integrating ``w`` unless it winds up."""
        tau = super()._torques(t, x, q_ref, dq_ref, ddq_ref)
        w = self._w
        held = matvec(self._integral, w)
        command = [tau[0] - held[0], tau[1] - held[1]]
        dt = 0.0 if self._t_last is None else max(t - self._t_last, 0.0)
        self._t_last = t
        dw = (dt * (q_ref[0] - x[0]), dt * (q_ref[1] - x[1]))
        # The command changes by -K_w dw if the step integrates.
        change = matvec(self._integral, dw)
        limit = self.torque_limit
        winds_up = (((abs(command[0]) >= limit) & (command[0] * change[0] < 0.0))
                    | ((abs(command[1]) >= limit) & (command[1] * change[1] < 0.0)))
        # 1 where the step integrates, 0 where it is held: floats or arrays alike.
        step = 1.0 - winds_up
        self._w = [w[0] + step * dw[0], w[1] + step * dw[1]]
        return [command[0] - step * change[0], command[1] - step * change[1]]
