"""
Baseline controllers to compare LQR and LQR-FL against: joint PD and computed torque.

Both are :class:`~lqrfl_ros.core.control.controller.Controller` s (one loop, or N through
``stack``) with the tracking error ``e = q_ref - q``, ``de = dq_ref - dq``: ``gain`` is
``K = [Kp, Kd]`` (the feedback is ``K [e; de]``) and ``(a, b)`` the model the gain was
designed on.

Default gains follow one stated rule and are not tuned against any result: a critically
damped (``zeta = 1``) second-order error response with natural frequency
``wn = 2 pi 1.5 rad/s`` (2 % settling time ``5.83 / wn``, about 0.6 s), an order of
magnitude above the slowest periodic references of ``config/scenarios.yaml`` (0.17 Hz).
"""

from dataclasses import replace

from lqrfl_ros.core.arm.dynamics import (batch_passive_constants, full_torques,
                                         gravity_constants, inertia_constants, mass_matrix,
                                         passive_constants, passive_torques)
from lqrfl_ros.core.arm.linear_models import exact_model
from lqrfl_ros.core.control.controller import Controller, matvec
from lqrfl_ros.core.validation import as_array, as_positive, as_scalar
import numpy as np

DEFAULT_WN = 2.0 * np.pi * 1.5
DEFAULT_ZETA = 1.0


def second_order_gains(wn=DEFAULT_WN, zeta=DEFAULT_ZETA):
    """Return ``(kp, kd) = (wn^2, 2 zeta wn)``: ``dde + kd de + kp e = 0`` has these poles."""
    wn = as_positive(wn, 'wn')
    zeta = as_scalar(zeta, 'zeta')
    if zeta <= 0.0:
        raise ValueError(f'zeta must be > 0 for a stable error response, got {zeta}')
    return wn ** 2, 2.0 * zeta * wn


def gain_matrix(value, name):
    """Return a scalar, a (2,) diagonal or a 2x2 gain as a 2x2 float matrix."""
    shape = np.shape(value)
    if shape == ():
        return as_scalar(value, name) * np.eye(2)
    if shape == (2,):
        return np.diag(as_array(value, (2,), name))
    return as_array(value, (2, 2), name)


def _feedback_gain(kp, kd):
    """Return ``K = [Kp, Kd]`` (2x4), the feedback on the error state ``[e; de]``."""
    return np.hstack([kp, kd])


class JointPD(Controller):
    """
    Decentralized joint PD: ``tau = Kp e + Kd de``, no model, no feedforward.

    With ``gravity_compensation`` (PD with gravity compensation, ``pd_gravity``) the
    design model's ``g(q)`` at the measured ``q`` is added, and the linear model the gains
    are checked on is the arm without gravity, which that term cancels.

    :meth:`from_bandwidth` picks the gains by independent-joint design: each joint is
    taken as the inertia ``M_ii(0)`` it sees with the other joint held (the arm
    stretched out, ``q = 0``), and given ``Kp_i = M_ii(0) wn^2``, ``Kd_i = 2 zeta wn
    M_ii(0)``, so each joint alone would have the error poles of ``(wn, zeta)``; the
    coupling ``M12`` and the change of ``M`` with ``q2`` move the real poles from there.
    """

    shared = ('gravity_compensation',)
    per_loop = ('kp', 'kd', 'gain', 'a', 'b', 'gravity')

    def __init__(self, kp, kd, design_params=None, design_q=(0.0, 0.0),
                 gravity_compensation=False):
        """
        Build the controller from gains ``kp``, ``kd`` (scalars, (2,) or 2x2).

        ``design_params`` (ArmParams) and ``design_q`` give the linear model ``(a, b)``
        the gains are checked on (the exact linearization there); None leaves it unset.
        ``gravity_compensation`` adds ``g(q)`` of ``design_params``, which it then needs.
        """
        self.kp = gain_matrix(kp, 'kp')
        self.kd = gain_matrix(kd, 'kd')
        self.gain = _feedback_gain(self.kp, self.kd)
        self.gravity_compensation = bool(gravity_compensation)
        if self.gravity_compensation and design_params is None:
            raise TypeError('gravity_compensation needs the design model: give design_params')
        self.gravity = gravity_constants(design_params) if self.gravity_compensation else None
        if self.gravity_compensation:
            design_params = replace(design_params, gravity=0.0)
        self.a, self.b = (None, None) if design_params is None else exact_model(
            design_params, as_array(design_q, (2,), 'design_q'))
        self._prepare()

    def _prepare(self):
        self._kp, self._kd = self.operands(self.kp), self.operands(self.kd)
        self._gravity = None if self.gravity is None else self.operands(self.gravity)
        self._cos, self._tanh = self.lib.cos, self.lib.tanh

    @classmethod
    def from_bandwidth(cls, params, wn=DEFAULT_WN, zeta=DEFAULT_ZETA,
                       gravity_compensation=False):
        """Return the PD of the independent-joint rule at ``q = 0`` (see the class)."""
        kp, kd = second_order_gains(wn, zeta)
        inertia = np.diag(mass_matrix(params, np.zeros(2)))
        return cls(kp * inertia, kd * inertia, design_params=params,
                   gravity_compensation=gravity_compensation)

    def _torques(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return ``Kp e + Kd de``, plus ``g(q)`` with gravity compensation."""
        p = matvec(self._kp, (q_ref[0] - x[0], q_ref[1] - x[1]))
        d = matvec(self._kd, (dq_ref[0] - x[2], dq_ref[1] - x[3]))
        if self._gravity is None:
            return p[0] + d[0], p[1] + d[1]
        gravity = passive_torques(self._gravity, x[0], x[1], 0.0, 0.0, self._cos, self._tanh)
        return p[0] + d[0] + gravity[0], p[1] + d[1] + gravity[1]


class ComputedTorque(Controller):
    """
    Computed torque (feedback linearization with a PD outer loop) on the whole model.

    ``tau = M(q) v + V(q, dq) dq + g(q) + f(dq)``, ``v = ddq_ref + Kd de + Kp e``, with the
    model ``params`` as it is built (armature in ``M``, gravity ``g``, viscous and smooth
    Coulomb friction ``f``; ``dynamics.full_torques``, the model's own torques). On a
    perfect model the error obeys ``dde + Kd de + Kp e = 0`` exactly, so ``(a, b)`` is the
    double integrator the outer loop is designed on. Defaults: ``Kp = wn^2 I``,
    ``Kd = 2 zeta wn I`` of :data:`DEFAULT_WN`, :data:`DEFAULT_ZETA`.
    """

    uses_acceleration = True
    per_loop = ('kp', 'kd', 'gain', 'a', 'b', 'constants')

    def __init__(self, params, kp=None, kd=None):
        """Build the controller on the model ``params``; unset gains take the defaults."""
        default_kp, default_kd = second_order_gains()
        self.params = params
        self.constants = inertia_constants(params)
        self.passive = passive_constants(params)
        self.kp = gain_matrix(default_kp if kp is None else kp, 'kp')
        self.kd = gain_matrix(default_kd if kd is None else kd, 'kd')
        self.gain = _feedback_gain(self.kp, self.kd)
        self.a = np.block([[np.zeros((2, 2)), np.eye(2)], [np.zeros((2, 4))]])
        self.b = np.vstack([np.zeros((2, 2)), np.eye(2)])
        self._prepare()

    def _prepare(self):
        self._kp, self._kd = self.operands(self.kp), self.operands(self.kd)
        self._constants = self.operands(self.constants)
        self._lib = self.lib

    def _stacked(self, controllers):
        self.params = [c.params for c in controllers]
        # One tuple of arrays (None if no loop's model has gravity or friction).
        self.passive = batch_passive_constants(self.params)

    def _torques(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return ``M(q) v + V(q, dq) dq + g(q) + f(dq)``, ``v = ddq_ref + Kd de + Kp e``."""
        d = matvec(self._kd, (dq_ref[0] - x[2], dq_ref[1] - x[3]))
        p = matvec(self._kp, (q_ref[0] - x[0], q_ref[1] - x[1]))
        return full_torques(self._constants, self.passive, x[0], x[1], x[2], x[3],
                            ddq_ref[0] + d[0] + p[0], ddq_ref[1] + d[1] + p[1], self._lib)
