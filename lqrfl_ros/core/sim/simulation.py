"""
Offline closed loop: nonlinear plant + controller + optional fuzzy supervisor + reference.

The loop runs three clocks, each an integer multiple of the next:
physics (RK4 steps) >= control (torque updates, zero-order hold) >= supervisor (weight
updates). The ROS node suite runs the same pieces, one per node.
"""

from dataclasses import dataclass

from lqrfl_ros.core.arm.drive import make_drive
from lqrfl_ros.core.arm.dynamics import ArmParams, clip_torque, torque_limit
from lqrfl_ros.core.arm.engines import make_engine_stepper
from lqrfl_ros.core.validation import as_array, as_positive
import numpy as np


class RateError(ValueError):
    """Loop rates that are not positive integer multiples of each other."""


@dataclass(frozen=True)
class Rates:
    """Loop rates (Hz); ``physics / control`` and ``control / supervisor`` are integers."""

    physics: float = 1000.0
    control: float = 1000.0
    supervisor: float = 100.0

    def __post_init__(self):
        for name in ('physics', 'control', 'supervisor'):
            as_positive(getattr(self, name), f'{name} rate')
        self.ratio(self.physics, self.control, 'physics', 'control')
        self.ratio(self.control, self.supervisor, 'control', 'supervisor')

    def clocks(self, duration):
        """
        Return ``(per_control, per_supervisor, t)`` of a run of ``duration`` seconds.

        Physics steps per control step, control steps per supervisor update, and the
        control instants ``t`` (s), the first at 0 and the last at ``duration``; the
        supervisor updates at every ``per_supervisor``-th of them, from the first.
        """
        duration = as_positive(duration, 'duration')
        per_control = self.ratio(self.physics, self.control, 'physics', 'control')
        per_supervisor = self.ratio(self.control, self.supervisor, 'control', 'supervisor')
        return (per_control, per_supervisor,
                np.arange(int(round(duration * self.control)) + 1) / self.control)

    @staticmethod
    def ratio(fast, slow, fast_name, slow_name):
        """Return ``fast / slow`` as an int, or raise RateError."""
        ratio = fast / slow
        if ratio < 1.0 or abs(ratio - round(ratio)) > 1e-9:
            raise RateError(f'{fast_name} rate ({fast} Hz) must be an integer multiple of the '
                            f'{slow_name} rate ({slow} Hz)')
        return int(round(ratio))


@dataclass
class SimResult:
    """Time series of one run, sampled at the control rate (SI units, radians)."""

    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    tau: np.ndarray
    q_diag: np.ndarray
    r: np.ndarray

    @property
    def q(self):
        """Return the joint angles, shape (N, 2)."""
        return self.x[:, :2]

    @property
    def q_ref(self):
        """Return the reference joint angles, shape (N, 2)."""
        return self.x_ref[:, :2]


def simulate(plant_params, reference, controller, duration, rates=Rates(), tuner=None,
             x0=None, tau_max=None, disturbance=None, noise_std=0.0, seed=0, drive=None,
             engine='builtin'):
    """
    Run the closed loop for ``duration`` seconds and return a :class:`SimResult`.

    :param plant_params: ArmParams of the simulated arm (may differ from the controller's).
    :param reference: an object with ``sample(t) -> (q_ref, dq_ref, ddq_ref)``.
    :param controller: a :class:`~lqrfl_ros.core.control.controller.Controller` of one
        loop (reset at the start); with a ``tuner`` it must be tunable.
    :param tuner: a FuzzyTuner for LQR-FL, or None for fixed weights.
    :param x0: initial state ``[q1, q2, dq1, dq2]``; default: the reference at t = 0, at rest.
    :param tau_max: torque limit per joint (N m), or None.
    :param disturbance: callable ``t -> tau_d`` added to the applied torque, or None.
    :param noise_std: standard deviation of Gaussian noise on the measured state.
    :param seed: seed of the measurement noise (and of the drive's torque noise).
    :param drive: the actuator and sensors (``drive.DriveParams``), or None: ideal.
    :param engine: the physics engine that steps the arm (``engines.ENGINES``); the drive,
        the disturbance and the noise are applied around it alike.
    """
    if controller.batched:
        raise TypeError(f'this {type(controller).__name__} runs {controller.count} loops; '
                        'simulate runs one (simulate_batch runs N)')
    per_control, per_supervisor, t_log = rates.clocks(duration)
    step = make_engine_stepper(engine, plant_params, 1.0 / rates.physics)
    controller.reset()
    n_steps = len(t_log)
    if x0 is None:
        x0 = np.concatenate([reference.sample(0.0)[0], np.zeros(2)])
    x = as_array(x0, (4,), 'x0').copy()
    noise_std = as_array(np.broadcast_to(noise_std, (4,)), (4,), 'noise_std')
    noisy = bool(noise_std.any())
    limit = torque_limit(tau_max)
    rng = np.random.default_rng(seed)
    if drive is not None:
        drive.check_run(1.0 / rates.physics, duration)
        drive = make_drive(drive, 1.0 / rates.physics, x, seed)

    x_log, x_ref_log = np.empty((n_steps, 4)), np.empty((n_steps, 4))
    tau_log, q_log, r_log = np.empty((n_steps, 2)), np.empty((n_steps, 4)), np.empty(n_steps)
    logs_weights = controller.tunable
    if not logs_weights:
        q_log[:], r_log[:] = np.nan, np.nan
    # Python floats: numpy scalars make every arithmetic step below slower.
    for k, t in enumerate(t_log.tolist()):
        q_ref, dq_ref, ddq_ref = reference.sample(t)
        x_read = x if drive is None else drive.measured(x)
        x_meas = x_read + noise_std * rng.standard_normal(4) if noisy else x_read
        if tuner is not None and k % per_supervisor == 0:
            controller.set_weights(*tuner.weights_for_state(x_meas, q_ref, dq_ref))
        tau = controller.torque(t, x_meas, q_ref, dq_ref, ddq_ref)
        if limit is not None:
            # The limit was checked once above; only the controller's output is checked here.
            tau = clip_torque(as_array(tau, (2,), 'tau'), limit)
        x_log[k], tau_log[k] = x, tau
        x_ref_log[k, :2], x_ref_log[k, 2:] = q_ref, dq_ref
        if logs_weights:
            q_log[k], r_log[k] = controller.q_diag, controller.r
        state = x.tolist()
        if drive is None:
            applied = (tau if disturbance is None else tau + disturbance(t)).tolist()
            for _ in range(per_control):
                state = step(state, applied)
        else:
            # The disturbance is a torque from outside: it does not go through the drive.
            external = 0.0 if disturbance is None else disturbance(t)
            for _ in range(per_control):
                state = step(state, (drive.applied(tau) + external).tolist())
                drive.record(state)
        x = np.array(state)
    return SimResult(t_log, x_log, x_ref_log, tau_log, q_log, r_log)


def simulate_scenario(scenario, controller, tuner=None, model_params=None, rates=Rates(),
                      tau_max=None, seed=0, engine='builtin'):
    """
    Run ``controller`` (designed on ``model_params``) through a :class:`Scenario`.

    ``model_params`` is the arm the controller was designed for, before the scenario's own
    ``arm`` terms (a vertical arm's gravity, say: ``Scenario.arm_params``), which the
    caller's design should include. The simulated arm is the scenario's (for example with a
    payload), driven through its drive and stepped by ``engine`` (``core/arm/engines.py``);
    the reference is planned on the model.
    """
    model_params = scenario.arm_params(model_params if model_params is not None
                                       else ArmParams())
    reference = scenario.reference(model_params)
    return simulate(scenario.plant_params(model_params), reference, controller,
                    scenario.duration, rates=rates, tuner=tuner,
                    x0=scenario.initial_state_for(reference), tau_max=tau_max,
                    disturbance=scenario.disturbance, noise_std=np.array(scenario.noise_std),
                    seed=seed, drive=scenario.drive, engine=engine)
