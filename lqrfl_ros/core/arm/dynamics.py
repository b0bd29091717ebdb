"""
Nonlinear dynamics of the 2-DOF planar arm: paper Eq. 9, and the arm as it is built.

Notation: joint angles ``q = [q1, q2]`` (rad, ``q1`` from the x axis of the arm's plane,
``q2`` relative to link 1), rates ``dq``, torques ``tau`` (N m), state
``x = [q1, q2, dq1, dq2]``. The model is

    (M(q) + diag(a1, a2)) ddq + V(q, dq) dq + g(q) + f(dq) = tau

with the paper's Eq. 9 when the extra terms are zero (the defaults):

* ``a_i = ir_i gear_i^2``, the motor's rotor inertia seen through its gear (armature);
* ``g(q)``, gravity along -y of the arm's plane (``gravity`` 0 is the paper's horizontal
  arm): ``g1 = (m1 r1 + m2 l1) g0 cos q1 + m2 r2 g0 cos(q1 + q2)``,
  ``g2 = m2 r2 g0 cos(q1 + q2)``;
* ``f_i = b_i dq_i + fc_i tanh(dq_i / fc_speed)``: viscous friction and a smooth Coulomb
  law. ``tanh`` reaches 76 % of ``fc_i`` at ``dq_i = fc_speed``; its slope at rest,
  ``fc_i / fc_speed``, is a damping that explicit RK4 integrates stably while
  ``dt (b_i + fc_i / fc_speed) / M_ii <= 2`` (:func:`friction_step_bound`).

The Coriolis matrix uses the energy-consistent sign ``V21 = +h dq1``
(doc/paper_reading.md): the paper's ``-h dq1`` would make ``dM/dt - 2V`` non-skew and the
unforced arm gain energy.

The closed forms of ``M^-1 (tau - V dq)`` and ``M ddq + V dq`` are written once, for
arguments that are either Python floats (one arm, ``math.cos``) or numpy arrays of one
value per arm (a batch of arms, ``np.cos``): the caller passes the ``cos`` and ``sin`` that
fit. The scalar path keeps the speed of float arithmetic; the batched path
(:func:`make_batch_stepper`, :func:`batch_inertia_constants`, and the controllers through
:func:`inverse_torques`) does the same operations in the same order on every arm at once,
the Coulomb law's ``tanh`` evaluated through ``exp`` (:func:`array_tanh`).
"""

from dataclasses import asdict, dataclass, fields
import math

from lqrfl_ros.core.arm.integration import rk4
from lqrfl_ros.core.validation import as_array, as_positive, as_scalar, from_mapping
import numpy as np

#: The links' parameters (paper Table 2): each > 0.
LINK_FIELDS = ('m1', 'm2', 'l1', 'l2', 'r1', 'r2', 'iz1', 'iz2')
#: The terms of the arm as it is built, each >= 0 (0: absent, the paper's arm).
BUILT_FIELDS = ('gravity', 'b1', 'b2', 'fc1', 'fc2', 'ir1', 'ir2')
#: Each > 0: the gear ratios, and the rate that scales the smooth Coulomb law.
SCALE_FIELDS = ('gear1', 'gear2', 'fc_speed')
# RK4's stability limit on the real axis is 2.785; the bound keeps a margin below it.
RK4_DAMPING_LIMIT = 2.0


@dataclass(frozen=True)
class ArmParams:
    """
    Physical parameters of the arm; defaults are the paper's Table 2.

    ``r1``, ``r2`` are the distances from each joint to its link's centre of mass and
    ``iz1``, ``iz2`` the link inertias about their centres of mass. The terms of the arm
    as it is built (module docstring) default to none: ``gravity`` (m/s^2 along -y),
    viscous ``b1, b2`` (N m s/rad), Coulomb ``fc1, fc2`` (N m) with ``fc_speed`` (rad/s),
    rotor inertias ``ir1, ir2`` (kg m^2) behind gears ``gear1, gear2``.
    """

    m1: float = 0.53
    m2: float = 0.33
    l1: float = 0.26
    l2: float = 0.38
    r1: float = 0.13
    r2: float = 0.19
    iz1: float = 0.013
    iz2: float = 0.016
    gravity: float = 0.0
    b1: float = 0.0
    b2: float = 0.0
    fc1: float = 0.0
    fc2: float = 0.0
    fc_speed: float = 0.01
    ir1: float = 0.0
    ir2: float = 0.0
    gear1: float = 1.0
    gear2: float = 1.0

    def __post_init__(self):
        for field in fields(self):
            name = f'ArmParams.{field.name}'
            value = getattr(self, field.name)
            if field.name in BUILT_FIELDS:
                value = as_scalar(value, name)
                if value < 0.0:
                    raise ValueError(f'{name} must be >= 0 (0: none), got {value}')
            else:
                value = as_positive(value, name)
            object.__setattr__(self, field.name, value)

    def armature(self):
        """Return ``(a1, a2)``: each rotor inertia through its gear, ``ir gear^2``."""
        return self.ir1 * self.gear1 ** 2, self.ir2 * self.gear2 ** 2

    def is_paper_arm(self):
        """Return whether the arm has none of the built terms (the paper's Eq. 9)."""
        return not any(getattr(self, name) for name in BUILT_FIELDS)

    @classmethod
    def from_dict(cls, values):
        """Build from a mapping such as a YAML section; unknown keys raise ValueError."""
        return from_mapping(cls, values, 'arm parameter')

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
    Return the constants ``(alpha, beta, delta, epsilon)`` of the inertia matrix.

    ``M = [[alpha + 2 beta c2, delta + beta c2], [delta + beta c2, epsilon]]`` with
    ``alpha = m1 r1^2 + m2 (l1^2 + r2^2) + Iz1 + Iz2 + a1``, ``beta = m2 l1 r2``,
    ``delta = m2 r2^2 + Iz2`` and ``epsilon = delta + a2`` (``a`` the armatures, 0 on the
    paper's arm); ``V dq = beta sin(q2) [-2 dq1 dq2 - dq2^2, dq1^2]``.
    """
    a1, a2 = params.armature()
    alpha = (params.m1 * params.r1 ** 2 + params.m2 * (params.l1 ** 2 + params.r2 ** 2)
             + params.iz1 + params.iz2 + a1)
    delta = params.m2 * params.r2 ** 2 + params.iz2
    return alpha, params.m2 * params.l1 * params.r2, delta, delta + a2


def batch_inertia_constants(params):
    """Return :func:`inertia_constants` of a sequence of ArmParams, each an array (one per arm)."""
    return tuple(np.array(values) for values in zip(*map(inertia_constants, params)))


def passive_constants(params):
    """
    Return the constants of ``g(q) + f(dq)``, or None for an arm with neither.

    ``(g1, g2, b1, b2, fc1, fc2, fc_speed)`` with ``g1 = (m1 r1 + m2 l1) g0`` and
    ``g2 = m2 r2 g0`` the gravity torques' amplitudes. A pair that is zero (no gravity,
    no viscous or no Coulomb friction) is ``(None, None)``: its terms are left out of the
    sums, which they would not change (``x + 0 y`` is ``x`` for a finite ``y``).
    """
    g0 = params.gravity
    pairs = (((params.m1 * params.r1 + params.m2 * params.l1) * g0, params.m2 * params.r2 * g0)
             if g0 else (None, None),
             (params.b1, params.b2) if params.b1 or params.b2 else (None, None),
             (params.fc1, params.fc2) if params.fc1 or params.fc2 else (None, None))
    if all(pair[0] is None for pair in pairs):
        return None
    return (*pairs[0], *pairs[1], *pairs[2], params.fc_speed)


def gravity_constants(params):
    """Return the constants of ``g(q)`` alone, laid out as :func:`passive_constants` (f = 0)."""
    g0 = params.gravity
    return ((params.m1 * params.r1 + params.m2 * params.l1) * g0, params.m2 * params.r2 * g0,
            0.0, 0.0, 0.0, 0.0, params.fc_speed)


def friction_constants(params):
    """Return the constants of ``f(dq)`` alone, laid out as :func:`passive_constants` (g = 0)."""
    return 0.0, 0.0, params.b1, params.b2, params.fc1, params.fc2, params.fc_speed


def stack_constants(rows):
    """Return constant tuples of many arms (one tuple each) as one tuple of arrays."""
    return tuple(np.array(values) for values in zip(*rows))


def batch_passive_constants(params):
    """
    Return :func:`passive_constants` of many arms as arrays, None if no arm has any.

    A pair is None when it is None on every arm, else an array with 0 for the arms
    without it.
    """
    rows = [passive_constants(p) for p in params]
    if all(row is None for row in rows):
        return None
    rows = [row or (None,) * 6 + (p.fc_speed,) for row, p in zip(rows, params)]
    return tuple(None if all(value is None for value in column) else
                 np.array([0.0 if value is None else value for value in column])
                 for column in zip(*rows))


def array_tanh(x):
    """
    Return ``tanh(x)`` of an array as ``sign(x) (1 - e) / (1 + e)``, ``e = exp(-2 |x|)``.

    The batched stepper's Coulomb law: numpy's ``exp`` runs on SIMD lanes where its
    ``tanh`` may not (x86-64 with AVX2: a third of the time). ``e <= 1`` never overflows,
    and the result is within 3e-16 of ``tanh`` (the rounding of ``1 - e``), infinities
    and NaN included (``test_arm_model.py``).
    """
    e = np.exp(-2.0 * np.abs(x))
    return np.copysign((1.0 - e) / (1.0 + e), x)


def passive_torques(constants, q1, q2, dq1, dq2, cos=math.cos, tanh=math.tanh):
    """
    Return ``g(q) + f(dq)``; floats or arrays with the matching ``cos`` and ``tanh``.

    The sums run in the order ``g1 cos q1 + c12 + b1 dq1 + fc1 tanh(dq1 / fc_speed)``
    and ``c12 + b2 dq2 + fc2 tanh(dq2 / fc_speed)`` (``c12 = g2 cos(q1 + q2)``), without
    the pairs that are None (:func:`passive_constants`).
    """
    g1, g2, b1, b2, fc1, fc2, speed = constants
    p1 = p2 = None
    if g1 is not None:
        c12 = g2 * cos(q1 + q2)
        p1, p2 = g1 * cos(q1) + c12, c12
    if b1 is not None:
        p1, p2 = _plus(p1, b1 * dq1), _plus(p2, b2 * dq2)
    if fc1 is not None:
        p1, p2 = _plus(p1, fc1 * tanh(dq1 / speed)), _plus(p2, fc2 * tanh(dq2 / speed))
    return p1, p2


def _plus(total, term):
    """Return ``total + term``, or ``term`` when there is no total yet (None)."""
    return term if total is None else total + term


def full_torques(constants, passive, q1, q2, dq1, dq2, ddq1, ddq2, lib=math):
    """
    Return ``M ddq + V dq + g(q) + f(dq)`` from the model's constants.

    ``constants`` from :func:`inertia_constants` and ``passive`` from
    :func:`passive_constants` (None: no gravity or friction); floats with ``lib`` ``math``,
    or arrays (one value per arm or sample) with ``np``.
    """
    tau1, tau2 = inverse_torques(constants, q2, dq1, dq2, ddq1, ddq2, lib.cos, lib.sin)
    if passive is None:
        return tau1, tau2
    p1, p2 = passive_torques(passive, q1, q2, dq1, dq2, lib.cos, lib.tanh)
    return tau1 + p1, tau2 + p2


def model_torques(params, q1, q2, dq1, dq2, ddq1, ddq2, lib=math):
    """
    Return the torques the whole model needs at ``(q, dq, ddq)``: ``M ddq + V dq + g + f``.

    Floats with ``lib`` ``math``, or arrays of samples with ``np``.
    """
    return full_torques(inertia_constants(params), passive_constants(params), q1, q2, dq1,
                        dq2, ddq1, ddq2, lib)


def gravity_torques(params, q):
    """Return ``g(q)``, the torques that hold the arm still against gravity."""
    q = as_array(q, (2,), 'q')
    g0 = params.gravity
    c12 = params.m2 * params.r2 * g0 * math.cos(q[0] + q[1])
    return np.array([(params.m1 * params.r1 + params.m2 * params.l1) * g0 * math.cos(q[0])
                     + c12, c12])


def friction_torques(params, dq):
    """Return ``f(dq)``: viscous and smooth Coulomb friction of each joint."""
    dq = as_array(dq, (2,), 'dq')
    return np.array([b * v + fc * math.tanh(v / params.fc_speed) for b, fc, v in
                     ((params.b1, params.fc1, dq[0]), (params.b2, params.fc2, dq[1]))])


def friction_step_bound(params):
    """
    Return the largest RK4 step (s) that integrates the friction's damping stably.

    Near rest the friction damps like ``D = diag(b_i + fc_i / fc_speed)`` (the smooth
    Coulomb law's slope at zero), and the fastest mode decays at the largest eigenvalue of
    ``M(q)^-1 D``; RK4 is stable while ``dt`` times it is at most
    :data:`RK4_DAMPING_LIMIT`. The eigenvalue is taken at its largest over ``q2`` (a
    one-degree grid; ``M`` does not depend on ``q1``), in closed form: for the 2x2 matrix
    the largest real part is ``t / 2 + sqrt(max(0, t^2 / 4 - d))`` with ``t`` its trace and
    ``d`` its determinant. ``inf`` without friction.
    """
    return float(friction_step_bounds([params])[0])


def friction_step_bounds(params):
    """Return :func:`friction_step_bound` of each arm of a sequence, as one array."""
    d1 = np.array([p.b1 + p.fc1 / p.fc_speed for p in params])
    d2 = np.array([p.b2 + p.fc2 / p.fc_speed for p in params])
    bounds = np.full(len(params), math.inf)
    rubbing = np.flatnonzero((d1 != 0.0) | (d2 != 0.0))
    if not len(rubbing):
        return bounds
    alpha, beta, delta, epsilon = (values[:, None] for values in
                                   batch_inertia_constants([params[i] for i in rubbing]))
    d1, d2 = d1[rubbing, None], d2[rubbing, None]
    c = np.cos(np.radians(np.arange(181)))
    m11, m12 = alpha + 2.0 * beta * c, delta + beta * c
    det_m = m11 * epsilon - m12 * m12
    # M^-1 D = [[epsilon d1, -m12 d2], [-m12 d1, m11 d2]] / det M.
    trace = (epsilon * d1 + m11 * d2) / det_m
    det = d1 * d2 / det_m
    rate = trace / 2.0 + np.sqrt(np.maximum(0.0, trace * trace / 4.0 - det))
    bounds[rubbing] = RK4_DAMPING_LIMIT / np.max(rate, axis=1)
    return bounds


def check_physics_step(params, dt):
    """Return ``dt`` (s) if RK4 integrates the arm's friction stably at it, else raise."""
    return check_physics_steps([params], dt)


def check_physics_steps(params, dt):
    """Return ``dt`` (s) if RK4 integrates every arm's friction stably at it, else raise."""
    dt = as_positive(dt, 'dt')
    bounds = friction_step_bounds(params)
    stiff = np.flatnonzero(dt > bounds)
    if len(stiff):
        arm, bound = params[stiff[0]], bounds[stiff[0]]
        raise ValueError(
            f'the friction (b + fc / fc_speed = {arm.b1 + arm.fc1 / arm.fc_speed:.4g}'
            f', {arm.b2 + arm.fc2 / arm.fc_speed:.4g} N m s/rad) is too stiff for '
            f'RK4 at a physics step of {dt:g} s: raise the physics rate above '
            f'{1.0 / bound:.4g} Hz, or raise fc_speed or lower the friction')
    return dt


def _accelerations(constants, q2, dq1, dq2, tau1, tau2, cos=math.cos, sin=math.sin):
    """
    Return ``ddq = M^-1 (tau - V dq)`` in closed form (the hot path of RK4).

    Floats with ``math.cos``/``math.sin`` for one arm, arrays with ``np.cos``/``np.sin``
    for a batch; the operations are the same.
    """
    alpha, beta, delta, epsilon = constants
    # beta c once: 2 (beta c) is exactly (2 beta) c, doubling does not round.
    bc, h = beta * cos(q2), beta * sin(q2)
    m11, m12 = alpha + 2.0 * bc, delta + bc
    rhs1 = tau1 + h * (2.0 * dq1 * dq2 + dq2 * dq2)
    rhs2 = tau2 - h * dq1 * dq1
    det = m11 * epsilon - m12 * m12
    return (epsilon * rhs1 - m12 * rhs2) / det, (m11 * rhs2 - m12 * rhs1) / det


def inverse_torques(constants, q2, dq1, dq2, ddq1, ddq2, cos=math.cos, sin=math.sin):
    """
    Return ``tau = M ddq + V dq`` in closed form; floats or arrays as :func:`_accelerations`.

    The rigid-body and armature torques only: gravity and friction are
    :func:`gravity_torques` and :func:`friction_torques`.
    """
    alpha, beta, delta, epsilon = constants
    bc, h = beta * cos(q2), beta * sin(q2)
    m11, m12 = alpha + 2.0 * bc, delta + bc
    return (m11 * ddq1 + m12 * ddq2 - h * (dq2 * dq1 + (dq1 + dq2) * dq2),
            m12 * ddq1 + epsilon * ddq2 + h * dq1 * dq1)


def mass_matrix(params, q):
    """Return the 2x2 inertia matrix ``M(q)`` of Eq. 9, armature included."""
    q = as_array(q, (2,), 'q')
    alpha, beta, delta, epsilon = inertia_constants(params)
    c = math.cos(q[1])
    m12 = delta + beta * c
    return np.array([[alpha + 2.0 * beta * c, m12], [m12, epsilon]])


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
    """Return joint accelerations ``ddq = M(q)^-1 (tau - V(q, dq) dq - g(q) - f(dq))``."""
    q = as_array(q, (2,), 'q')
    dq = as_array(dq, (2,), 'dq')
    tau = as_array(tau, (2,), 'tau')
    passive = passive_constants(params)
    if passive is not None:
        tau = tau - passive_torques(passive, q[0], q[1], dq[0], dq[1])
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
    """Return the kinetic energy ``dq^T M(q) dq / 2`` (J), rotors included."""
    x = as_array(x, (4,), 'x')
    return 0.5 * x[2:] @ mass_matrix(params, x[:2]) @ x[2:]


def potential_energy(params, q):
    """Return the potential energy (J) in gravity, zero with the arm along the x axis."""
    q = as_array(q, (2,), 'q')
    g0 = params.gravity
    return g0 * ((params.m1 * params.r1 + params.m2 * params.l1) * math.sin(q[0])
                 + params.m2 * params.r2 * math.sin(q[0] + q[1]))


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

    :raises ValueError: if the arm's friction is too stiff for RK4 at ``dt``
        (:func:`friction_step_bound`).
    """
    dt = check_physics_step(params, dt)
    return _stepper(inertia_constants(params), passive_constants(params), dt, math)


def make_batch_stepper(params, dt):
    """
    Return ``step(x, tau) -> x_next`` for a batch of arms, one per entry of ``params``.

    ``x`` is a sequence of the 4 state components, each an array with one value per arm
    (for example the rows of a (4, N) array), and ``tau`` the 2 torques likewise; ``step``
    returns the 4 components of the next state as a list of arrays. The arithmetic is
    :func:`make_stepper`'s, arm by arm; as there, inputs are not re-checked.
    """
    return _stepper(batch_inertia_constants(params), batch_passive_constants(params),
                    check_physics_steps(params, dt), np)


def _stepper(constants, passive, dt, lib):
    """
    Return the RK4 step of ``dt`` under constant torque for ``constants``.

    ``passive`` (gravity and friction, evaluated at every stage) None leaves them out: the
    paper's arm runs the operations of Eq. 9 alone. ``lib`` is ``math`` for floats, ``np``
    for arrays.
    """
    cos, sin, tanh = lib.cos, lib.sin, (math.tanh if lib is math else array_tanh)

    def step(x, tau):
        tau1, tau2 = tau

        def derivative(state):
            t1, t2 = tau1, tau2
            if passive is not None:
                p1, p2 = passive_torques(passive, state[0], state[1], state[2], state[3],
                                         cos, tanh)
                t1, t2 = tau1 - p1, tau2 - p2
            return (state[2], state[3], *_accelerations(constants, state[1], state[2],
                                                        state[3], t1, t2, cos, sin))
        return rk4(derivative, x, dt)
    return step


def rk4_step(params, x, tau, dt):
    """Advance the state by ``dt`` with classical RK4, holding ``tau`` (zero-order hold)."""
    tau = as_array(tau, (2,), 'tau')
    x = as_array(x, (4,), 'x')
    return np.array(make_stepper(params, dt)(x.tolist(), tau.tolist()))
