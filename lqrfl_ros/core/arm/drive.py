"""
The drive between a controller and the arm: the actuator's torque response and the sensors.

Per physics step of ``dt``, for the torque command ``u`` (after the torque limit):

* **torque response**: a first-order lag of time constant ``torque_lag`` (s),
  ``tau_k = tau_{k-1} + a (u_k - tau_{k-1})`` with ``a = 1 - exp(-dt / torque_lag)``, the
  exact step response of ``T dtau/dt = u - tau`` under a command held over the step; 0 is
  an ideal actuator (``tau = u``). The torque starts at zero.
* **torque noise**: Gaussian, std ``torque_noise`` (N m) on each joint, drawn anew every
  physics step and added to the lagged torque.

The arm then integrates one step under that torque (plus any external disturbance). What
the controller reads:

* **delay**: the state of ``delay_steps`` physics steps ago (angles and rates alike); the
  history before the start is the initial state;
* **quantization**: the angles rounded to the encoder's ``2 pi / encoder_counts`` (0: no
  encoder quantization); the rates are not quantized (a drive's velocity estimate).

The measurement noise of the loops is added after these. One :class:`Drive` serves one
loop or N: every quantity is an array whose last axis is the rollout when there are N.
An ideal drive (every parameter 0) is never built: the loops then run as without one.
"""

from dataclasses import dataclass
import math

from lqrfl_ros.core.normal_streams import NormalStreams
from lqrfl_ros.core.validation import as_scalar, from_mapping
import numpy as np

#: The longest measurement delay (physics steps): 10 s at 1 kHz.
MAX_DELAY_STEPS = 10000
#: The finest encoder (counts per revolution): 32 bits.
MAX_ENCODER_COUNTS = 2 ** 32
# The generator stream of the torque noise, beside the measurement noise's of a seed.
TORQUE_NOISE_STREAM = 1


class DriveError(ValueError):
    """A drive parameter out of its range; the message names it."""


@dataclass(frozen=True)
class DriveParams:
    """The actuator and sensor of each joint (module docstring); defaults: ideal."""

    torque_lag: float = 0.0
    torque_noise: float = 0.0
    delay_steps: int = 0
    encoder_counts: int = 0

    def __post_init__(self):
        for name in ('torque_lag', 'torque_noise'):
            value = as_scalar(getattr(self, name), f'DriveParams.{name}')
            if value < 0.0:
                raise DriveError(f'DriveParams.{name} must be >= 0 (0: ideal), got {value}')
            object.__setattr__(self, name, value)
        for name, top in (('delay_steps', MAX_DELAY_STEPS),
                          ('encoder_counts', MAX_ENCODER_COUNTS)):
            value = getattr(self, name)
            if isinstance(value, bool) or not float(value).is_integer() or not (
                    0 <= value <= top):
                raise DriveError(f'DriveParams.{name} must be an integer in [0, {top}] '
                                 f'(0: none), got {value!r}')
            object.__setattr__(self, name, int(value))

    @classmethod
    def from_dict(cls, values):
        """Build from a mapping such as a scenario's; unknown keys raise DriveError."""
        return from_mapping(cls, values, 'drive parameter', DriveError)

    def is_ideal(self):
        """Return whether the drive changes nothing (every parameter 0)."""
        return not (self.torque_lag or self.torque_noise or self.delay_steps
                    or self.encoder_counts)

    def check_run(self, dt, duration):
        """Raise DriveError if the delay is not shorter than a run of ``duration`` s."""
        if self.delay_steps * dt >= duration:
            raise DriveError(f'delay_steps {self.delay_steps} ({self.delay_steps * dt:g} s '
                             f'at a {dt:g} s physics step) is not shorter than the run '
                             f'({duration:g} s): lower it or run longer')


def make_drive(params, dt, x0, seeds=0):
    """
    Return the :class:`Drive` of ``params`` (one DriveParams, or one per rollout), or None.

    None when every drive is ideal: the loop then applies the command as it is and reads
    the state as it is.
    """
    many = not isinstance(params, DriveParams)
    drives = list(params) if many else [params]
    if all(drive.is_ideal() for drive in drives):
        return None
    return Drive(drives, dt, x0, seeds, many)


class Drive:
    """The drive of one loop or of N (``make_drive`` builds it); see the module docstring."""

    def __init__(self, drives, dt, x0, seeds, many):
        count = len(drives)
        self.many = many
        shape = (count,) if many else ()
        lag = np.array([d.torque_lag for d in drives])
        self.ideal_lag = lag == 0.0
        with np.errstate(divide='ignore'):
            alpha = np.where(self.ideal_lag, 1.0, -np.expm1(-dt / np.where(
                self.ideal_lag, 1.0, lag)))
        self.lagged = bool((~self.ideal_lag).any())
        # Rollouts with an ideal actuator among lagged ones take the command as it is.
        self.some_ideal = self.lagged and bool(self.ideal_lag.any())
        self.alpha = alpha.reshape(shape)
        self.torque = np.zeros((2,) + shape)
        self.noise_std = np.array([d.torque_noise for d in drives]).reshape(shape)
        self.noisy = bool(np.any(self.noise_std))
        seeds = [seeds] * count if np.ndim(seeds) == 0 else list(seeds)
        self.draws = NormalStreams(
            [np.random.default_rng([int(seed), TORQUE_NOISE_STREAM]) for seed in seeds]
            if self.noisy else [], 2)
        self.delay = np.array([d.delay_steps for d in drives]).reshape(shape)
        # One delay for every rollout (the usual case) reads one row of the history.
        self.same_delay = int(self.delay.flat[0]) if np.all(self.delay == self.delay.flat[0]) \
            else None
        length = int(np.max(self.delay)) + 1
        x0 = np.broadcast_to(np.asarray(x0, dtype=float), (4,) + shape)
        self.history = np.repeat(x0[None], length, axis=0)
        self.position_in_history = 0
        counts = np.array([d.encoder_counts for d in drives], dtype=float)
        self.quantized = bool(counts.any())
        self.resolution = np.where(counts > 0, 2.0 * math.pi / np.where(counts > 0, counts, 1.0),
                                   0.0).reshape(shape)
        self.divisor = np.where(self.resolution > 0, self.resolution, 1.0)
        self.every_quantized = bool(np.all(counts > 0))

    def applied(self, command):
        """Return the torque the arm gets over the next physics step for ``command``."""
        command = np.asarray(command, dtype=float)
        if self.lagged:
            lagged = self.torque + self.alpha * (command - self.torque)
            self.torque = np.where(self.ideal_lag, command, lagged) if self.some_ideal \
                else lagged
        else:
            self.torque = command
        if not self.noisy:
            return self.torque
        return self.torque + self.noise_std * self._noise()

    def _noise(self):
        """Return the next physics step's standard normal draws, (2,) or (2, N)."""
        draw = self.draws()
        return draw if self.many else draw[:, 0]

    def record(self, x):
        """Keep the state ``x`` the arm reached after a physics step, for the delay."""
        self.position_in_history = (self.position_in_history + 1) % len(self.history)
        self.history[self.position_in_history] = x

    def measured(self, x):
        """Return what the sensors read of the current state ``x``: delayed, quantized."""
        if len(self.history) > 1:
            if self.same_delay is not None:
                x = self.history[(self.position_in_history - self.same_delay)
                                 % len(self.history)]
            else:
                rows = (self.position_in_history - self.delay) % len(self.history)
                x = self.history[rows, :, np.arange(len(rows))].T
        if not self.quantized:
            return x
        x = np.array(x, dtype=float)
        quantized = np.round(x[:2] / self.divisor) * self.resolution
        if not self.every_quantized:
            quantized = np.where(self.resolution > 0, quantized, x[:2])
        x[:2] = quantized
        return x
