"""
Nonlinear dynamics of the 2-DOF planar arm (paper Eq. 9), no gravity.

Notation: joint angles ``q = [q1, q2]`` (rad), rates ``dq``, torques ``tau`` (N m), state
``x = [q1, q2, dq1, dq2]``. The model is ``M(q) ddq + V(q, dq) dq = tau``.

The Coriolis matrix uses the energy-consistent sign ``V21 = +h dq1``
(doc/paper_reading.md): the paper's ``-h dq1`` would make ``dM/dt - 2V`` non-skew and the
unforced arm gain energy.

The closed forms of ``M^-1 (tau - V dq)`` and ``M ddq + V dq`` are written once, for
arguments that are either Python floats (one arm, ``math.cos``) or numpy arrays of one
value per arm (a batch of arms, ``np.cos``): the caller passes the ``cos`` and ``sin`` that
fit. The scalar path keeps the speed of float arithmetic; the batched path
(:func:`make_batch_stepper`, :func:`batch_inertia_constants`, and the controllers through
:func:`inverse_torques`) does the same operations in the same order on every arm at once.
"""

from dataclasses import asdict, dataclass, fields
import math

from lqrfl_ros.core.arm.integration import rk4
from lqrfl_ros.core.validation import as_array, as_positive, as_scalar
import numpy as np


@dataclass(frozen=True)
class ArmParams:
    """
    Physical parameters of the arm; defaults are the paper's Table 2.

    ``r1``, ``r2`` are the distances from each joint to its link's centre of mass and
    ``iz1``, ``iz2`` the link inertias about their centres of mass.
    """

    m1: float = 0.53
    m2: float = 0.33
    l1: float = 0.26
    l2: float = 0.38
    r1: float = 0.13
    r2: float = 0.19
    iz1: float = 0.013
    iz2: float = 0.016

    def __post_init__(self):
        for field in fields(self):
            object.__setattr__(self, field.name, as_positive(getattr(self, field.name),
                                                             f'ArmParams.{field.name}'))

    @classmethod
    def from_dict(cls, values):
        """Build from a mapping such as a YAML section; unknown keys raise ValueError."""
        if not isinstance(values, dict):
            raise TypeError(f'arm parameters must be a mapping, got {type(values).__name__}')
        known = {field.name for field in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f'unknown arm parameter(s) {unknown}; expected some of '
                             f'{sorted(known)}')
        return cls(**values)

    def as_dict(self):
        """Return the parameters as a plain dict."""
        return asdict(self)

    def with_payload(self, factor):
        """Return a copy with ``m2`` scaled by ``factor`` (a payload on link 2)."""
        values = self.as_dict()
        values['m2'] *= as_positive(factor, 'payload factor')
        return ArmParams(**values)

    def with_tip_mass(self, mass):
        """
        Return a copy carrying a point mass ``mass`` (kg) at the end of link 2.

        The load joins link 2: with ``m = m2 + mass``, its centre of mass moves to
        ``r2' = (m2 r2 + mass l2) / m`` and its inertia about it becomes
        ``iz2 + m2 (r2 - r2')^2 + mass (l2 - r2')^2`` (parallel axes).
        """
        mass = as_scalar(mass, 'tip mass')
        if mass < 0.0:
            raise ValueError(f'tip mass must be >= 0 kg, got {mass}')
        values = self.as_dict()
        total = self.m2 + mass
        r2 = (self.m2 * self.r2 + mass * self.l2) / total
        values.update(m2=total, r2=r2, iz2=(self.iz2 + self.m2 * (self.r2 - r2) ** 2
                                            + mass * (self.l2 - r2) ** 2))
        return ArmParams(**values)


def inertia_constants(params):
    """
    Return the constants ``(alpha, beta, delta)`` of the inertia matrix.

    ``M = [[alpha + 2 beta c2, delta + beta c2], [delta + beta c2, delta]]`` with
    ``alpha = m1 r1^2 + m2 (l1^2 + r2^2) + Iz1 + Iz2``, ``beta = m2 l1 r2``,
    ``delta = m2 r2^2 + Iz2``; ``V dq = beta sin(q2) [-2 dq1 dq2 - dq2^2, dq1^2]``.
    """
    alpha = (params.m1 * params.r1 ** 2 + params.m2 * (params.l1 ** 2 + params.r2 ** 2)
             + params.iz1 + params.iz2)
    return alpha, params.m2 * params.l1 * params.r2, params.m2 * params.r2 ** 2 + params.iz2


def batch_inertia_constants(params):
    """Return ``(alpha, beta, delta)`` of a sequence of ArmParams, each an array (one per arm)."""
    return tuple(np.array(values) for values in zip(*map(inertia_constants, params)))


def _accelerations(constants, q2, dq1, dq2, tau1, tau2, cos=math.cos, sin=math.sin):
    """
    Return ``ddq = M^-1 (tau - V dq)`` in closed form (the hot path of RK4).

    Floats with ``math.cos``/``math.sin`` for one arm, arrays with ``np.cos``/``np.sin``
    for a batch; the operations are the same.
    """
    alpha, beta, delta = constants
    # beta c once: 2 (beta c) is exactly (2 beta) c, doubling does not round.
    bc, h = beta * cos(q2), beta * sin(q2)
    m11, m12 = alpha + 2.0 * bc, delta + bc
    rhs1 = tau1 + h * (2.0 * dq1 * dq2 + dq2 * dq2)
    rhs2 = tau2 - h * dq1 * dq1
    det = m11 * delta - m12 * m12
    return (delta * rhs1 - m12 * rhs2) / det, (m11 * rhs2 - m12 * rhs1) / det


def inverse_torques(constants, q2, dq1, dq2, ddq1, ddq2, cos=math.cos, sin=math.sin):
    """Return ``tau = M ddq + V dq`` in closed form; floats or arrays as :func:`_accelerations`."""
    alpha, beta, delta = constants
    bc, h = beta * cos(q2), beta * sin(q2)
    m11, m12 = alpha + 2.0 * bc, delta + bc
    return (m11 * ddq1 + m12 * ddq2 - h * (dq2 * dq1 + (dq1 + dq2) * dq2),
            m12 * ddq1 + delta * ddq2 + h * dq1 * dq1)


def mass_matrix(params, q):
    """Return the 2x2 inertia matrix ``M(q)`` of Eq. 9."""
    q = as_array(q, (2,), 'q')
    alpha, beta, delta = inertia_constants(params)
    c = math.cos(q[1])
    m12 = delta + beta * c
    return np.array([[alpha + 2.0 * beta * c, m12], [m12, delta]])


def mass_matrix_dq2(params, q):
    """Return ``dM/dq2``; ``M`` does not depend on ``q1``."""
    q = as_array(q, (2,), 'q')
    h = inertia_constants(params)[1] * math.sin(q[1])
    return -h * np.array([[2.0, 1.0], [1.0, 0.0]])


def coriolis_matrix(params, q, dq):
    """
    Return the Coriolis/centrifugal matrix ``V(q, dq)`` with ``V dq`` the velocity torques.

    With ``h = m2 l1 r2 sin(q2)``: ``V = [[-h dq2, -h (dq1 + dq2)], [h dq1, 0]]``.
    """
    q = as_array(q, (2,), 'q')
    dq = as_array(dq, (2,), 'dq')
    h = inertia_constants(params)[1] * math.sin(q[1])
    return np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])


def forward_dynamics(params, q, dq, tau):
    """Return joint accelerations ``ddq = M(q)^-1 (tau - V(q, dq) dq)``."""
    q = as_array(q, (2,), 'q')
    dq = as_array(dq, (2,), 'dq')
    tau = as_array(tau, (2,), 'tau')
    return np.array(_accelerations(inertia_constants(params), q[1], dq[0], dq[1], tau[0],
                                   tau[1]))


def inverse_dynamics(params, q, dq, ddq):
    """Return the torques ``tau = M(q) ddq + V(q, dq) dq`` that produce ``ddq``."""
    q = as_array(q, (2,), 'q').tolist()
    dq = as_array(dq, (2,), 'dq').tolist()
    ddq = as_array(ddq, (2,), 'ddq').tolist()
    return np.array(inverse_torques(inertia_constants(params), q[1], dq[0], dq[1], ddq[0],
                                    ddq[1]))


def state_derivative(params, x, tau):
    """Return ``dx/dt`` for the state ``x = [q, dq]`` under constant torque ``tau``."""
    x = as_array(x, (4,), 'x')
    return np.concatenate([x[2:], forward_dynamics(params, x[:2], x[2:], tau)])


def kinetic_energy(params, x):
    """Return the kinetic energy ``dq^T M(q) dq / 2`` (J); the only energy without gravity."""
    x = as_array(x, (4,), 'x')
    return 0.5 * x[2:] @ mass_matrix(params, x[:2]) @ x[2:]


def torque_limit(tau_max):
    """Return ``tau_max`` (a scalar or one per joint) as a checked array, or None for none."""
    if tau_max is None:
        return None
    limit = as_array([tau_max, tau_max] if np.ndim(tau_max) == 0 else tau_max, (2,), 'tau_max')
    if np.any(limit <= 0.0):
        raise ValueError(f'tau_max must be > 0, got {limit.tolist()}')
    return limit


def saturate(tau, tau_max):
    """Clip each torque to ``[-tau_max_i, tau_max_i]``; ``tau_max`` None means no limit."""
    tau = as_array(tau, (2,), 'tau')
    limit = torque_limit(tau_max)
    return tau if limit is None else clip_torque(tau, limit)


def clip_torque(tau, limit):
    """Clip the 2 torques ``tau`` to ``[-limit_i, limit_i]``, both already checked."""
    return np.minimum(np.maximum(tau, -limit), limit)


def make_stepper(params, dt):
    """
    Return ``step(x, tau) -> x_next``: one RK4 step of ``dt`` under constant ``tau``.

    The fast path for simulation loops: ``params`` and ``dt`` are checked once here, and
    ``step`` takes and returns plain sequences of floats without re-checking them, so the
    caller must pass finite values (``rk4_step`` is the checked version).
    """
    return _stepper(inertia_constants(params), as_positive(dt, 'dt'), math.cos, math.sin)


def make_batch_stepper(params, dt):
    """
    Return ``step(x, tau) -> x_next`` for a batch of arms, one per entry of ``params``.

    ``x`` is a sequence of the 4 state components, each an array with one value per arm
    (for example the rows of a (4, N) array), and ``tau`` the 2 torques likewise; ``step``
    returns the 4 components of the next state as a list of arrays. The arithmetic is
    :func:`make_stepper`'s, arm by arm; as there, inputs are not re-checked.
    """
    return _stepper(batch_inertia_constants(params), as_positive(dt, 'dt'), np.cos, np.sin)


def _stepper(constants, dt, cos, sin):
    """Return the RK4 step of ``dt`` under constant torque for ``constants``."""
    def step(x, tau):
        tau1, tau2 = tau

        def derivative(state):
            return (state[2], state[3], *_accelerations(constants, state[1], state[2],
                                                        state[3], tau1, tau2, cos, sin))
        return rk4(derivative, x, dt)
    return step


def rk4_step(params, x, tau, dt):
    """Advance the state by ``dt`` with classical RK4, holding ``tau`` (zero-order hold)."""
    tau = as_array(tau, (2,), 'tau')
    x = as_array(x, (4,), 'x')
    return np.array(make_stepper(params, dt)(x.tolist(), tau.tolist()))
