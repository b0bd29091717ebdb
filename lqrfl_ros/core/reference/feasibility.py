"""
What the arm can follow: a reference bounded by joint speed and by the torque it needs.

To follow a reference ``(q, dq, ddq)`` the arm of the model (Eq. 9) needs the torque
``tau = M(q) ddq + V(q, dq) dq + g(q) + f(dq)``, gravity and friction included
(:func:`~lqrfl_ros.core.arm.dynamics.model_torques`).
Where that is more than the torque limit, no controller can follow it: the tracking error
grows and a feedback law on it winds the arm up (a circle of period 1 ms asks for hundreds
of rad/s and far more torque than the arm has). So the acceleration a reference may ask
for is the one the torque limit gives at its position and speed, and its joint speed is
bounded too. A reference is refused whole when a joint is faster than ``speed`` or needs
more than ``torque`` at any checked sample: :data:`MOTION_CHECK_SAMPLES` over its
duration (one period for a periodic one), or those of each segment of a trajectory of
points (``motion_samples``).

A step (:class:`~lqrfl_ros.core.reference.generators.JointStep`) carries no rates: it is
a set point, not a motion, and always passes.
"""

from dataclasses import dataclass

from lqrfl_ros.core.arm.dynamics import model_torques
from lqrfl_ros.core.validation import as_array, as_positive
import numpy as np

MOTION_CHECK_SAMPLES = 1000


class ReferenceTooDemanding(ValueError):
    """A reference faster than the joints may turn, or needing more torque than the arm has."""


@dataclass(frozen=True)
class MotionLimits:
    """The most a reference may ask of each joint: ``speed`` (rad/s), ``torque`` (N m)."""

    speed: float
    torque: tuple

    def __post_init__(self):
        object.__setattr__(self, 'speed', as_positive(self.speed, 'speed limit'))
        torque = as_array(self.torque, (2,), 'torque limit')
        if np.any(torque <= 0.0):
            raise ValueError(f'the torque limit must be > 0, got {torque.tolist()}')
        object.__setattr__(self, 'torque', tuple(torque.tolist()))


def motion_violation(params, limits, times, q, dq, ddq):
    """
    Return where samples of a reference ask more than ``limits`` allow, or None.

    :param times: (n,) sample times (s); ``q``, ``dq``, ``ddq`` (n, 2) the reference there.
    """
    q, dq, ddq = (np.asarray(values, dtype=float).reshape(-1, 2) for values in (q, dq, ddq))
    torque = np.column_stack(model_torques(params, q[:, 0], q[:, 1], dq[:, 0], dq[:, 1],
                                           ddq[:, 0], ddq[:, 1], np))
    too_fast = np.abs(dq) > limits.speed
    too_strong = np.abs(torque) > np.asarray(limits.torque)
    for over, values, unit, bound in ((too_fast, dq, 'rad/s', 'speed'),
                                      (too_strong, torque, 'N m', 'torque')):
        if over.any():
            k, joint = np.argwhere(over)[0]
            limit = limits.speed if bound == 'speed' else limits.torque[joint]
            return (f'joint{joint + 1} needs {bound} {values[k, joint]:.6g} {unit} at '
                    f't={times[k]:.6g} s, over the {limit:g} {unit} this arm has')
    return None


def check_followable(trajectory, params, limits):
    """Refuse ``trajectory`` (:class:`ReferenceTooDemanding`) if the arm cannot follow it."""
    times, q, dq, ddq = trajectory.motion_samples(MOTION_CHECK_SAMPLES)
    problem = motion_violation(params, limits, times, q, dq, ddq)
    if problem is not None:
        raise ReferenceTooDemanding(f'the arm cannot follow this reference: {problem}; make '
                                    'it slower')
