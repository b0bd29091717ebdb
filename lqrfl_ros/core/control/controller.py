"""
The controller interface every closed loop of the project drives.

A controller turns the measured state ``x = [q1, q2, dq1, dq2]`` and the reference
``(q_ref, dq_ref, ddq_ref)`` at time ``t`` into joint torques. Every controller also shows
its state-feedback gain ``gain`` (2x4, the feedback on the error ``x_ref - x``) and the
linear model ``(a, b)`` it was designed on, so its closed loop can be checked like an
LQR's (``core/control/stability.py``); ``a`` and ``b`` are None where no model applies.

A controller that uses the reference acceleration ``ddq_ref`` says so
(``uses_acceleration``), so that a loop which has the acceleration only at a cost (the node
suite: a second reference topic) feeds it to those alone; the others get zeros.

A *tunable* controller has LQR weights ``q_diag`` (4 values) and ``r`` that the fuzzy
supervisor may replace online through :meth:`Controller.set_weights`.
"""

import abc


class NotTunableError(TypeError):
    """Weights given to a controller that has none."""


class Controller(abc.ABC):
    """Base class of the controllers; see the module docstring for the contract."""

    #: True for the controllers whose LQR weights the supervisor may retune.
    tunable = False
    #: True for the controllers whose torque depends on ``ddq_ref``.
    uses_acceleration = False
    gain = None
    a = None
    b = None

    @abc.abstractmethod
    def torque(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return the joint torques (2,) for state ``x`` and the reference at time ``t``."""

    def set_weights(self, q_diag, r):
        """Redesign for ``Q = diag(q_diag)``, ``R = r I``; only tunable controllers can."""
        raise NotTunableError(f'{type(self).__name__} has no LQR weights to set; only LQR '
                              'designs take weights from the supervisor')
