"""
The LQR tracking law ``tau = -K (x - x_ref)``, with weights that can change online.

One class serves the offline simulation, the batched loop (N loops through
``LqrController.stack``) and the ROS controller node, so all compute the same torque from
the same state.
"""

from dataclasses import replace
from functools import partial

from lqrfl_ros.core.arm.dynamics import (ArmParams, batch_passive_constants, friction_constants,
                                         gravity_constants, inertia_constants, inverse_torques,
                                         passive_torques)
from lqrfl_ros.core.arm.linear_models import (batch_exact_model, check_model_name,
                                              exact_model, paper_model)
from lqrfl_ros.core.control.controller import Controller, matvec, StackError
from lqrfl_ros.core.control.riccati import (check_sampled_stability, check_weights,
                                            LqrDesignError, WarmRiccati, zero_order_hold)
from lqrfl_ros.core.validation import as_positive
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

    The arm as it is built (``params`` with gravity and friction, ``core/arm/dynamics.py``):
    ``gravity_compensation`` adds the design model's ``g(q)`` at the measured ``q``; the
    feedback then sees an arm without gravity, so the ``exact`` model is linearized without
    it (no ``dg/dq`` in ``A``). ``friction_feedforward`` adds the design model's friction
    at the reference rate, ``f(dq_ref)`` (viscous and smooth Coulomb); the viscous friction
    of the deviation from ``dq_ref`` stays in the ``exact`` model's ``A``, as it stays in
    the arm.

    With ``sample_period`` (s), a gain is accepted only if it also stabilizes the design
    model sampled at that period with a zero-order hold, the loop as it runs
    (:func:`~lqrfl_ros.core.control.riccati.check_sampled_stability`); a stack of loops
    does not check that, so its loops are built without it.
    """

    tunable = True
    shared = ('model', 'feedforward', 'sample_period', 'gravity_compensation',
              'friction_feedforward')
    per_loop = ('q_diag', 'r', 'constants', 'relinearize_period', '_next_relinearize',
                'gravity', 'friction')

    def __init__(self, model='paper', params=None, q_diag=NOMINAL_Q_DIAG, r=NOMINAL_R,
                 feedforward=False, relinearize_period=0.01, sample_period=None,
                 gravity_compensation=False, friction_feedforward=False):
        self.model = check_model_name(model)
        self.sample_period = None if sample_period is None else as_positive(
            sample_period, 'sample_period')
        self.params = params if params is not None else ArmParams()
        self.constants = inertia_constants(self.params)
        self.feedforward = bool(feedforward)
        self.gravity_compensation = bool(gravity_compensation)
        self.friction_feedforward = bool(friction_feedforward)
        # The arm the feedback sees: without gravity where g(q) is compensated.
        self.linearized = (replace(self.params, gravity=0.0) if self.gravity_compensation
                           else self.params)
        self.gravity = gravity_constants(self.params) if self.gravity_compensation else None
        self.friction = friction_constants(self.params) if self.friction_feedforward else None
        self.relinearize_period = as_positive(relinearize_period, 'relinearize_period')
        self._next_relinearize = -np.inf
        a, b = self._design_model(*(paper_model() if model == 'paper' else exact_model(
            self.linearized, [0.0, 0.0])))
        q_diag, r = check_weights(q_diag, r)
        self._riccati = WarmRiccati(a, b, self._design_weights(q_diag), r)
        self._sampled = self._sample(a, b)
        self._check_sampled(self._sampled, self._riccati.gain)
        self.q_diag, self.r = q_diag, r
        self._prepare()

    def _stacked(self, controllers):
        if self.sample_period is not None:
            raise StackError('a stack of LQR loops does not check the sampled loop: build '
                             'the controllers without sample_period')
        self.params = [c.params for c in controllers]
        self.linearized = [c.linearized for c in controllers]
        # The gravity and viscous friction of the stack's re-linearizations (None: none).
        self._passive = batch_passive_constants(self.linearized)
        self._riccati = WarmRiccati.stack([c._riccati for c in controllers])

    def _prepare(self):
        self._relinearizes = self.model == 'exact'
        self._constants = self.operands(self.constants)
        self._gravity, self._friction = (None if value is None else self.operands(value)
                                         for value in (self.gravity, self.friction))
        self._cos, self._sin = self.trig
        self._tanh = self.lib.tanh
        self._refresh()

    def reset(self):
        """Re-linearize the ``exact`` model at the next step (every loop of a stack)."""
        self._next_relinearize = np.full(self.count, -np.inf) if self.batched else -np.inf

    def _design_model(self, a, b):
        """Return the model ``(A, B)`` the Riccati equation is solved on (a hook)."""
        return a, b

    def loop_model(self, a, b, q):
        """Return :meth:`Controller.loop_model` as the design model has it (an LQI's: 6)."""
        return self._design_model(*super().loop_model(a, b, q))

    def _design_weights(self, q_diag, rows=None):
        """Return the Riccati weights of ``q_diag`` (a stack: of its ``rows``; a hook)."""
        return q_diag

    @property
    def gain(self):
        """Return the gain in force, (2, n) (n = 4, or 6 for an LQI); (N, 2, n) for a stack."""
        return self._riccati.gain

    @property
    def a(self):
        """Return the design model's ``A`` in force, (n, n); (N, n, n) for a stack."""
        return self._riccati.a

    @property
    def b(self):
        """Return the design model's ``B`` in force, (n, 2); (N, n, 2) for a stack."""
        return self._riccati.b

    def _refresh(self, rows=None):
        """Copy the gains (of ``rows`` of a stack, default all) into the torque's operands."""
        if not self.batched:
            # The one loop's gain changes at every supervisor update: tolist directly.
            self._gain = self._riccati.gain.tolist()
        elif rows is None:
            self._gain = self.operands(self.gain)
        else:
            self._gain[:, :, rows] = self.gain[rows].transpose(1, 2, 0)

    def _sample(self, a, b):
        """Return the sampled model ``(Ad, Bd)``, or None without a sample period."""
        return None if self.sample_period is None else zero_order_hold(a, b, self.sample_period)

    def _check_sampled(self, sampled, gain):
        if sampled is not None:
            check_sampled_stability(*sampled, gain, self.sample_period)

    def _sampled_check(self, sampled):
        """Return the check of a new gain on ``sampled`` for WarmRiccati.solve (None: none)."""
        return None if sampled is None else partial(self._check_sampled, sampled)

    @property
    def uses_acceleration(self):
        """Return True if ``ddq_ref`` enters the torque: feedforward, or the exact model."""
        return self.feedforward or self.model == 'exact'

    def set_weights(self, q_diag, r, rows=None):
        """
        Redesign ``K`` for ``Q = diag(q_diag)``, ``R = r I``.

        One loop: raises LqrDesignError (the previous gain stays) and returns the gain.
        A stack: ``rows`` (index array) are redesigned for ``q_diag[i]``, ``r[i]``; weights
        that :func:`~lqrfl_ros.core.control.riccati.check_weights` refuses and designs that
        fail leave that loop as it was and record the error in ``errors``.
        """
        if self.batched:
            return self._set_rows(q_diag, r, np.asarray(rows))
        q_diag, r = check_weights(q_diag, r)
        gain = self._riccati.solve(self._design_weights(q_diag), r,
                                   check=self._sampled_check(self._sampled))[0]
        self.q_diag, self.r = q_diag, r
        self._refresh()
        return gain

    def _set_rows(self, q_diag, r, rows):
        valid = (np.isfinite(q_diag).all(axis=1) & (q_diag.min(axis=1) >= 0.0)
                 & np.isfinite(r) & (r > 0.0))
        for row, q_row, r_row in zip(rows[~valid], q_diag[~valid], r[~valid]):
            try:
                check_weights(q_row, r_row)
            except LqrDesignError as exc:
                self.fail(row, exc)
        if not valid.all():
            rows, q_diag, r = rows[valid], q_diag[valid], r[valid]
        errors = self._riccati.solve(self._design_weights(q_diag, rows), r, rows)
        if errors:
            ok = ~np.isin(rows, list(errors))
            rows, q_diag, r = rows[ok], q_diag[ok], r[ok]
            for row, exc in errors.items():
                self.fail(row, exc)
        self.q_diag[rows], self.r[rows] = q_diag, r
        self._refresh(rows)

    def set_operating_point(self, q, dq, ddq):
        """Re-linearize the ``exact`` model of one loop about ``(q, dq, ddq)``; redesign."""
        a, b = self._design_model(*exact_model(self.linearized, q, dq, ddq))
        previous = self._riccati.a, self._riccati.b
        sampled = self._sample(a, b)
        self._riccati.retarget(a, b)
        try:
            self._riccati.solve(self._design_weights(self.q_diag), self.r,
                                check=self._sampled_check(sampled))
        except ValueError:
            self._riccati.retarget(*previous)
            raise
        self._sampled = sampled
        self._refresh()

    def _relinearize(self, t, q_ref, dq_ref, ddq_ref):
        """Re-linearize the loops that are due, as :meth:`set_operating_point`."""
        if not self.batched:
            if t >= self._next_relinearize:
                self.set_operating_point(q_ref, dq_ref, ddq_ref)
                self._next_relinearize = t + self.relinearize_period
            return
        due = np.flatnonzero(t >= self._next_relinearize)
        if not len(due):
            return
        constants = tuple(value[due] for value in self._constants)
        q_ref, dq_ref, ddq_ref = (np.broadcast_to(value, (2, self.count))[:, due]
                                  for value in (q_ref, dq_ref, ddq_ref))
        passive = None if self._passive is None else tuple(
            None if value is None else value[due] for value in self._passive)
        a, b = self._design_model(*batch_exact_model(
            constants, q_ref[1], dq_ref[0], dq_ref[1], ddq_ref[0], ddq_ref[1], q1=q_ref[0],
            passive=passive))
        previous = self._riccati.a[due].copy(), self._riccati.b[due].copy()
        self._riccati.retarget(a, b, due)
        errors = self._riccati.solve(self._design_weights(self.q_diag[due], due), self.r[due],
                                     due)
        failed = np.isin(due, list(errors))
        if errors:
            self._riccati.retarget(previous[0][failed], previous[1][failed], due[failed])
            for row, exc in errors.items():
                self.fail(row, exc)
        done = due[~failed]
        self._next_relinearize[done] = t + self.relinearize_period[done]
        self._refresh(done)

    def _torques(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return ``-K (x - x_ref)``, plus the feedforward and compensation in force."""
        if self._relinearizes:
            self._relinearize(t, q_ref, dq_ref, ddq_ref)
        tau = matvec(self._gain, (q_ref[0] - x[0], q_ref[1] - x[1], dq_ref[0] - x[2],
                                  dq_ref[1] - x[3]))
        if self.feedforward:
            feedforward = inverse_torques(self._constants, q_ref[1], dq_ref[0], dq_ref[1],
                                          ddq_ref[0], ddq_ref[1], self._cos, self._sin)
            tau = [tau[0] + feedforward[0], tau[1] + feedforward[1]]
        if self._gravity is not None:
            gravity = passive_torques(self._gravity, x[0], x[1], 0.0, 0.0, self._cos,
                                      self._tanh)
            tau = [tau[0] + gravity[0], tau[1] + gravity[1]]
        if self._friction is not None:
            friction = passive_torques(self._friction, 0.0, 0.0, dq_ref[0], dq_ref[1],
                                       self._cos, self._tanh)
            tau = [tau[0] + friction[0], tau[1] + friction[1]]
        return tau
