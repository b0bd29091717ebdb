"""
The registry's controllers for N closed loops at once.

A batch controller is built from N scalar controllers of one class (their designs,
gains, weights and options, one per loop) and computes the torques of every loop in one
call. States come component first, ``x`` of shape (4, N), references (2, N) (or (2, 1),
one reference for every loop), and torques go back as (2, N): one array per component
keeps every operation a plain elementwise one over the loops. The arithmetic is the
scalar controller's, loop by loop, through the same closed forms (``dynamics``,
``linear_models``) and the same warm-started Riccati iteration
(``riccati.BatchWarmRiccati``).

A loop whose gain redesign is refused keeps its previous gain and weights, as the scalar
controller does, and its error is kept in ``errors`` (loop index -> message): the scalar
``simulate`` stops with that error, so the batched loop reports that rollout as failed.
"""

from lqrfl_ros.core.arm.dynamics import batch_inertia_constants, batch_inverse_dynamics
from lqrfl_ros.core.arm.linear_models import batch_exact_model
from lqrfl_ros.core.control.baselines import ComputedTorque, JointPD
from lqrfl_ros.core.control.controller import NotTunableError
from lqrfl_ros.core.control.lqr import LqrController
from lqrfl_ros.core.control.riccati import BatchWarmRiccati, check_weights, LqrDesignError
import numpy as np


class BatchError(ValueError):
    """Scalar controllers that cannot form one batch (mixed classes or options)."""


def _same(controllers, kind, attributes):
    """Check every controller is a ``kind`` with equal ``attributes``; return the first."""
    if not controllers:
        raise BatchError('a batch needs at least one controller')
    first = controllers[0]
    for controller in controllers:
        if not isinstance(controller, kind):
            raise BatchError(f'a {kind.__name__} batch cannot hold a '
                             f'{type(controller).__name__}')
        for name in attributes:
            if getattr(controller, name) != getattr(first, name):
                raise BatchError(f'every controller of a batch needs the same {name}, got '
                                 f'{getattr(first, name)!r} and {getattr(controller, name)!r}')
    return first


def _matvec(matrix, vector):
    """
    Return ``matrix @ vector`` per loop as a list of rows.

    ``matrix`` is (rows, cols, N) and ``vector`` a sequence of ``cols`` arrays of N; the
    products are summed in column order, as the scalar ``dot`` of a row does.
    """
    rows = []
    for row in matrix:
        total = row[0] * vector[0]
        for weight, value in zip(row[1:], vector[1:]):
            total = total + weight * value
        rows.append(total)
    return rows


class BatchController:
    """Base of the batch controllers: N loops, their errors, no weights."""

    tunable = False

    def __init__(self, count):
        """Start with ``count`` loops and no error."""
        self.count = count
        self.errors = {}

    def torque(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return the torques (2, N) for states ``x`` (4, N) and references (2, N) at ``t``."""
        raise NotImplementedError(f'{type(self).__name__} must implement torque')

    def set_weights(self, q_diag, r, rows):
        """Redesign ``rows`` for new weights; only tunable controllers can."""
        raise NotTunableError(f'{type(self).__name__} has no LQR weights to set')

    def _fail(self, row, exc):
        self.errors.setdefault(int(row), f'{type(exc).__name__}: {exc}')


class LqrBatch(BatchController):
    """N :class:`~lqrfl_ros.core.control.lqr.LqrController` s: same model and options."""

    tunable = True

    def __init__(self, controllers):
        """Stack ``controllers`` (LqrController, one per loop)."""
        first = _same(controllers, LqrController, ('model', 'feedforward', 'sample_period'))
        if first.sample_period is not None:
            raise BatchError('the batched LQR does not check the sampled loop: build the '
                             'controllers without sample_period')
        super().__init__(len(controllers))
        self.model, self.feedforward = first.model, first.feedforward
        self.constants = batch_inertia_constants([c.params for c in controllers])
        self.relinearize_period = np.array([c.relinearize_period for c in controllers])
        self._next_relinearize = np.array([c._next_relinearize for c in controllers])
        self._riccati = BatchWarmRiccati([c._riccati for c in controllers])
        self.q_diag = np.stack([c.q_diag for c in controllers])
        self.r = np.array([c.r for c in controllers])
        self._refresh(slice(None))

    @property
    def gain(self):
        """Return the gains (N, 2, 4)."""
        return self._riccati.gain

    def _refresh(self, rows):
        """Copy the gains of ``rows`` into the component-first layout the torque reads."""
        if isinstance(rows, slice):
            self._gain_t = self._riccati.gain.transpose(1, 2, 0).copy()
        else:
            self._gain_t[:, :, rows] = self._riccati.gain[rows].transpose(1, 2, 0)

    def set_weights(self, q_diag, r, rows):
        """
        Redesign ``rows`` (index array) for ``Q = diag(q_diag[i])``, ``R = r[i] I``.

        Weights that :func:`~lqrfl_ros.core.control.riccati.check_weights` refuses, and
        designs that fail, leave that loop as it was and record the error.
        """
        rows = np.asarray(rows)
        valid = (np.isfinite(q_diag).all(axis=1) & (q_diag.min(axis=1) >= 0.0)
                 & np.isfinite(r) & (r > 0.0))
        for row, q_row, r_row in zip(rows[~valid], q_diag[~valid], r[~valid]):
            try:
                check_weights(q_row, r_row)
            except LqrDesignError as exc:
                self._fail(row, exc)
        if not valid.all():
            rows, q_diag, r = rows[valid], q_diag[valid], r[valid]
        errors = self._riccati.solve(q_diag, r, rows)
        if errors:
            ok = ~np.isin(rows, list(errors))
            rows, q_diag, r = rows[ok], q_diag[ok], r[ok]
            for row, exc in errors.items():
                self._fail(row, exc)
        self.q_diag[rows], self.r[rows] = q_diag, r
        self._refresh(rows)

    def _relinearize(self, t, q_ref, dq_ref, ddq_ref):
        """Re-linearize the loops that are due, as ``LqrController.set_operating_point``."""
        due = np.flatnonzero(t >= self._next_relinearize)
        if not len(due):
            return
        constants = tuple(value[due] for value in self.constants)
        q_ref, dq_ref, ddq_ref = (np.broadcast_to(value, (2, self.count))[:, due]
                                  for value in (q_ref, dq_ref, ddq_ref))
        a, b = batch_exact_model(constants, q_ref[1], dq_ref[0], dq_ref[1], ddq_ref[0],
                                 ddq_ref[1])
        previous = self._riccati.a[due].copy(), self._riccati.b[due].copy()
        self._riccati.retarget(a, b, due)
        errors = self._riccati.solve(self.q_diag[due], self.r[due], due)
        failed = np.isin(due, list(errors))
        if errors:
            self._riccati.retarget(previous[0][failed], previous[1][failed], due[failed])
            for row, exc in errors.items():
                self._fail(row, exc)
        done = due[~failed]
        self._next_relinearize[done] = t + self.relinearize_period[done]
        self._refresh(done)

    def torque(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return ``-K (x - x_ref)`` (plus the feedforward) per loop, as LqrController."""
        if self.model == 'exact':
            self._relinearize(t, q_ref, dq_ref, ddq_ref)
        error = (q_ref[0] - x[0], q_ref[1] - x[1], dq_ref[0] - x[2], dq_ref[1] - x[3])
        tau = _matvec(self._gain_t, error)
        if self.feedforward:
            feedforward = batch_inverse_dynamics(self.constants, q_ref[1], dq_ref[0], dq_ref[1],
                                                 ddq_ref[0], ddq_ref[1])
            tau = [tau[0] + feedforward[0], tau[1] + feedforward[1]]
        return np.array(tau)


def _stack_t(matrices):
    """Return N (2, 2) matrices as one (2, 2, N) array, loop last."""
    return np.stack(matrices).transpose(1, 2, 0).copy()


class JointPDBatch(BatchController):
    """N :class:`~lqrfl_ros.core.control.baselines.JointPD` s, each with its own gains."""

    def __init__(self, controllers):
        """Stack ``controllers`` (JointPD, one per loop)."""
        _same(controllers, JointPD, ())
        super().__init__(len(controllers))
        self.kp = _stack_t([c.kp for c in controllers])
        self.kd = _stack_t([c.kd for c in controllers])

    def torque(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return ``Kp e + Kd de`` per loop."""
        e = (q_ref[0] - x[0], q_ref[1] - x[1])
        de = (dq_ref[0] - x[2], dq_ref[1] - x[3])
        p, d = _matvec(self.kp, e), _matvec(self.kd, de)
        return np.array([p[0] + d[0], p[1] + d[1]])


class ComputedTorqueBatch(BatchController):
    """N :class:`~lqrfl_ros.core.control.baselines.ComputedTorque` s (own models, gains)."""

    def __init__(self, controllers):
        """Stack ``controllers`` (ComputedTorque, one per loop)."""
        _same(controllers, ComputedTorque, ())
        super().__init__(len(controllers))
        self.constants = batch_inertia_constants([c.params for c in controllers])
        self.kp = _stack_t([c.kp for c in controllers])
        self.kd = _stack_t([c.kd for c in controllers])

    def torque(self, t, x, q_ref, dq_ref, ddq_ref):
        """Return ``M(q) (ddq_ref + Kd de + Kp e) + V(q, dq) dq`` per loop."""
        e = (q_ref[0] - x[0], q_ref[1] - x[1])
        de = (dq_ref[0] - x[2], dq_ref[1] - x[3])
        d, p = _matvec(self.kd, de), _matvec(self.kp, e)
        v = (ddq_ref[0] + d[0] + p[0], ddq_ref[1] + d[1] + p[1])
        return np.array(batch_inverse_dynamics(self.constants, x[1], x[2], x[3], *v))
