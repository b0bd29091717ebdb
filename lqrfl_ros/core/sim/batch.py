"""
N independent closed loops advanced together: :func:`simulate` for a batch of rollouts.

Every rollout has its own plant (ArmParams), controller design and weights (one
controller of N loops from ``registry.make_batch_controller``, the class ``simulate`` runs
for one), reference, initial state, torque pulse, measurement noise level and noise seed.
The loop is ``simulate``'s: the same three clocks (``Rates.clocks``), the same supervisor
schedule, torque limit, zero-order hold and RK4 step, on arrays with one entry per
rollout, through the same closed forms (``dynamics.make_batch_stepper``,
``FuzzyTuner.batch_weights``, the controller's torque law, ``WarmRiccati``). Each
rollout of a batch follows the scalar ``simulate`` of its own inputs to rounding.

The metrics are accumulated while the loop runs (``metrics.OnlineMetrics``), so memory
does not grow with rollouts x steps; full traces are kept only for the rollouts asked for.

A rollout that the scalar ``simulate`` would stop with an error (a non-finite state, a
gain redesign refused) is marked failed with that error and left out of the supervisor
from then on; its metrics are NaN. The other rollouts are unaffected.
"""

import ctypes
from dataclasses import dataclass
import functools
import sys

from lqrfl_ros.core.arm.drive import DriveParams, make_drive
from lqrfl_ros.core.arm.dynamics import clip_torque, torque_limit
from lqrfl_ros.core.arm.engines import make_engine_batch_stepper
from lqrfl_ros.core.normal_streams import NormalStreams
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.metrics import OnlineMetrics
from lqrfl_ros.core.sim.scenarios import Disturbance, pulse_on
from lqrfl_ros.core.sim.simulation import Rates, SimResult
from lqrfl_ros.core.validation import as_array, ShapeError
import numpy as np
from threadpoolctl import threadpool_limits

# glibc's mallopt parameters and the values the batch sets (see _keep_freed_memory).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_TRIM_THRESHOLD, _MMAP_THRESHOLD = 1 << 30, 32 << 20


@functools.lru_cache(maxsize=None)
def _keep_freed_memory():
    """
    Keep the batch's large temporaries in the heap once freed (glibc only; once per process).

    By default glibc serves each allocation over 128 KB with its own mapping and unmaps it
    when freed, or trims the heap top back to the OS, so every temporary of a large batch
    starts with page faults; the loop allocates hundreds per step. Raising the mapping and
    trim thresholds lets freed blocks be reused instead. Elsewhere this does nothing.
    """
    if not sys.platform.startswith('linux'):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD)
                and mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD))


@dataclass
class BatchResult:
    """
    The outcome of a batch: metrics per rollout, failures, the traces asked for.

    ``metrics`` maps each key of ``OnlineMetrics.result`` to an array with one entry (or
    row) per rollout, NaN for failed rollouts; ``errors[i]`` is None or why the rollout
    failed where the scalar ``simulate`` raises (a state that is no longer finite, a gain
    redesign refused); ``traces`` maps a rollout index to its
    :class:`SimResult`, sampled every ``trace_every`` control steps.
    """

    metrics: dict
    errors: list
    traces: dict


class _References:
    """The references of N rollouts, each distinct object sampled once per instant."""

    def __init__(self, reference, count):
        if hasattr(reference, 'sample'):
            self.distinct, self.index = [reference], None
        else:
            if len(reference) != count:
                raise ShapeError(f'give one reference or one per rollout: {len(reference)} '
                                 f'for {count} rollouts')
            ids = {}
            self.distinct = []
            index = []
            for item in reference:
                if id(item) not in ids:
                    ids[id(item)] = len(self.distinct)
                    self.distinct.append(item)
                index.append(ids[id(item)])
            self.index = np.array(index) if len(self.distinct) > 1 else None
        self.count = count
        self.per_rollout = [self.distinct[0]] * count if self.index is None else [
            self.distinct[i] for i in self.index]

    def sample(self, t):
        """Return ``(q_ref, dq_ref, ddq_ref)``, each (2, N), or (2, 1) if one is shared."""
        samples = [reference.sample(t) for reference in self.distinct]
        if self.index is None:
            return tuple(np.asarray(value, dtype=float)[:, None] for value in samples[0])
        return tuple(np.stack([np.asarray(sample[part], dtype=float) for sample in samples],
                              axis=1)[:, self.index] for part in range(3))


class _Noise:
    """Measurement noise of N rollouts, each from its own generator, drawn in blocks."""

    def __init__(self, noise_std, seeds, count):
        self.std = as_array(np.broadcast_to(noise_std, (count, 4)), (count, 4), 'noise_std').T
        self.on = bool(self.std.any())
        seeds = [seeds] * count if np.ndim(seeds) == 0 else list(seeds)
        if len(seeds) != count:
            raise ShapeError(f'give one seed or one per rollout: {len(seeds)} for {count}')
        self.draws = NormalStreams(
            [np.random.default_rng(seed) for seed in seeds] if self.on else [], 4)

    def __call__(self):
        """Return the next step's noise (4, N), scaled by each rollout's std."""
        return self.std * self.draws()


def _drive(drive, count, dt, duration, x, seeds):
    """Return the Drive of N rollouts (one DriveParams for all, or N), or None if ideal."""
    if drive is None:
        return None
    drives = [drive] * count if isinstance(drive, DriveParams) else list(drive)
    if len(drives) != count:
        raise ShapeError(f'give one drive or one per rollout: {len(drives)} for {count}')
    for one in drives:
        one.check_run(dt, duration)
    seeds = [seeds] * count if np.ndim(seeds) == 0 else list(seeds)
    return make_drive(drives, dt, x, seeds)


class _Pulses:
    """The torque pulses of N rollouts (``scenarios.Disturbance``), or none."""

    def __init__(self, disturbance, count):
        pulses = [disturbance] * count if disturbance is None or isinstance(
            disturbance, Disturbance) else list(disturbance)
        if len(pulses) != count:
            raise ShapeError(f'give one disturbance or one per rollout: {len(pulses)} for '
                             f'{count} rollouts')
        self.on = any(pulse is not None for pulse in pulses)
        pulses = [pulse or Disturbance() for pulse in pulses]
        self.torque = np.array([pulse.torque for pulse in pulses], dtype=float).T
        self.start = np.array([pulse.start for pulse in pulses], dtype=float)
        self.duration = np.array([pulse.duration for pulse in pulses], dtype=float)

    def __call__(self, t):
        """Return the disturbance torques (2, N) at time ``t``."""
        return np.where(pulse_on(self.start, self.duration, t), self.torque, 0.0)


class _Tuners:
    """The fuzzy supervisors of N rollouts: one for all, or one each (objects may repeat)."""

    def __init__(self, tuner, count):
        if tuner is None or hasattr(tuner, 'batch_weights_for_states'):
            self.distinct, self.index = [tuner] if tuner is not None else [], None
        else:
            tuners = list(tuner)
            if len(tuners) != count:
                raise ShapeError(f'give one tuner or one per rollout: {len(tuners)} for '
                                 f'{count} rollouts')
            ids = {}
            for item in tuners:
                ids.setdefault(id(item), (len(ids), item))
            self.distinct = [item for _, item in sorted(ids.values(), key=lambda v: v[0])]
            self.index = np.array([ids[id(item)][0] for item in tuners])
        self.on = bool(self.distinct)

    def weights(self, x, q_ref, dq_ref, rows):
        """Return ``(q_diag (R, 4), r (R,))`` of the rollouts ``rows``, each from its tuner."""
        if self.index is None:
            return self.distinct[0].batch_weights_for_states(
                x if len(rows) == x.shape[1] else x[:, rows], _columns(q_ref, rows),
                _columns(dq_ref, rows))
        q_diag, r = np.empty((len(rows), 4)), np.empty(len(rows))
        for k, tuner in enumerate(self.distinct):
            mine = np.flatnonzero(self.index[rows] == k)
            if len(mine):
                chosen = rows[mine]
                q_diag[mine], r[mine] = tuner.batch_weights_for_states(
                    x[:, chosen], _columns(q_ref, chosen), _columns(dq_ref, chosen))
        return q_diag, r


def _initial_states(x0, references, count):
    """Return the initial states (4, N): given, or each reference's start at rest."""
    if x0 is None:
        starts = {}
        for reference in references.per_rollout:
            if id(reference) not in starts:
                starts[id(reference)] = np.concatenate([reference.sample(0.0)[0], np.zeros(2)])
        return np.stack([starts[id(reference)] for reference in references.per_rollout], axis=1)
    return as_array(np.broadcast_to(x0, (count, 4)), (count, 4), 'x0').T.copy()


def _step_definition(references):
    """Return ``(q_target (2, N), t_step (N,))`` if every reference is a step, else None."""
    if not all(isinstance(reference, JointStep) for reference in references.per_rollout):
        return None
    return (np.stack([reference.q_target for reference in references.per_rollout], axis=1),
            np.array([reference.t_step for reference in references.per_rollout]))


class _Traces:
    """The full time series of the rollouts asked for, every ``every`` control steps."""

    def __init__(self, rows, every, n_steps):
        self.rows = np.array(sorted({int(row) for row in rows}), dtype=int)
        self.every = int(every)
        if self.every < 1:
            raise ValueError(f'trace_every must be a positive integer, got {every!r}')
        size = (n_steps - 1) // self.every + 1
        count = len(self.rows)
        self.t = np.empty(size)
        self.x, self.x_ref = np.empty((size, count, 4)), np.empty((size, count, 4))
        self.tau, self.q_diag = np.empty((size, count, 2)), np.full((size, count, 4), np.nan)
        self.r = np.full((size, count), np.nan)

    def add(self, k, t, x, q_ref, dq_ref, tau, controller):
        """Record control step ``k`` if it is one of the kept ones."""
        if not len(self.rows) or k % self.every:
            return
        i, rows = k // self.every, self.rows
        self.t[i] = t
        self.x[i] = x[:, rows].T
        self.x_ref[i, :, :2], self.x_ref[i, :, 2:] = _columns(q_ref, rows).T, _columns(
            dq_ref, rows).T
        self.tau[i] = tau[:, rows].T
        if controller.tunable:
            q_diag, r = controller.weights()
            self.q_diag[i], self.r[i] = q_diag[rows], r[rows]

    def results(self):
        """Return ``{rollout: SimResult}``."""
        return {int(row): SimResult(self.t.copy(), self.x[:, j].copy(), self.x_ref[:, j].copy(),
                                    self.tau[:, j].copy(), self.q_diag[:, j].copy(),
                                    self.r[:, j].copy())
                for j, row in enumerate(self.rows)}


def _columns(values, rows):
    """Return the columns ``rows`` of (2, N) ``values``; a shared (2, 1) one as it is."""
    return values if values.shape[1] == 1 else values[:, rows]


def simulate_batch(plant_params, reference, controller, duration, rates=Rates(), tuner=None,
                   x0=None, tau_max=None, disturbance=None, noise_std=0.0, seeds=0,
                   trace=(), trace_every=1, drive=None, engine='builtin'):
    """
    Run N closed loops for ``duration`` seconds and return a :class:`BatchResult`.

    The arguments are those of ``simulate``, one per rollout or one for all:

    :param plant_params: a sequence of N ArmParams, the simulated arms.
    :param reference: one reference for every rollout, or a sequence of N.
    :param controller: a controller of N loops (``registry.make_batch_controller``, or a
        class's ``stack``; reset at the start); with a ``tuner`` it must be tunable.
    :param tuner: a FuzzyTuner for every rollout (LQR-FL), a sequence of N (each
        rollout's own rule base), or None for fixed weights.
    :param x0: initial states, (4,) or (N, 4); default: each reference's start at rest.
    :param tau_max: torque limit per joint (N m), or None.
    :param disturbance: None, one ``scenarios.Disturbance`` or a sequence of N (or None).
    :param noise_std: measurement noise std, scalar, (4,) or (N, 4).
    :param seeds: the noise seed, one for all or a sequence of N.
    :param drive: None (ideal), one ``drive.DriveParams`` or a sequence of N.
    :param engine: the physics engine of every arm (``engines.ENGINES``): ``builtin``
        steps all arms at once, ``mujoco`` one MuJoCo model per arm, in turn.
    :param trace: indices of the rollouts whose time series are returned.
    :param trace_every: keep every this many control steps of those series.
    """
    count = len(plant_params)
    if not controller.batched:
        raise TypeError(f'this {type(controller).__name__} runs one loop; the batched loop '
                        'takes N loops (registry.make_batch_controller, or stack of its class)')
    if controller.count != count:
        raise ShapeError(f'the controller has {controller.count} loops for {count} plants')
    tuners = _Tuners(tuner, count)
    if tuners.on and not controller.tunable:
        raise TypeError(f'{type(controller).__name__} has no weights for the tuner to set')
    per_control, per_supervisor, times = rates.clocks(duration)
    step = make_engine_batch_stepper(engine, plant_params, 1.0 / rates.physics)
    controller.reset()
    references = _References(reference, count)
    x = _initial_states(x0, references, count)
    noise = _Noise(noise_std, seeds, count)
    drive = _drive(drive, count, 1.0 / rates.physics, duration, x, seeds)
    pulses = _Pulses(disturbance, count)
    limit = torque_limit(tau_max)
    limit_t = None if limit is None else limit[:, None]
    metrics = OnlineMetrics(count, limit, _step_definition(references))
    traces = _Traces(trace, trace_every, len(times))
    errors = [None] * count
    alive = np.ones(count, dtype=bool)
    _keep_freed_memory()
    # Parallelism comes from processes, one batch each: threaded BLAS on small products
    # only contends with them.
    with threadpool_limits(1, user_api='blas'), np.errstate(all='ignore'):
        for k, t in enumerate(times.tolist()):
            q_ref, dq_ref, ddq_ref = references.sample(t)
            x_read = x if drive is None else drive.measured(x)
            x_meas = x_read + noise() if noise.on else x_read
            if not np.isfinite(x_meas).all():
                finite = np.isfinite(x_meas).all(axis=0)
                for row in np.flatnonzero(alive & ~finite):
                    errors[row] = f'NonFiniteError: the measured state is not finite at t={t}'
                alive &= finite
            if tuners.on and k % per_supervisor == 0:
                rows = np.flatnonzero(alive)
                q_diag, r = tuners.weights(x_meas, q_ref, dq_ref, rows)
                controller.set_weights(q_diag, r, rows)
            tau = controller.torque(t, x_meas, q_ref, dq_ref, ddq_ref)
            if controller.errors:
                for row, message in controller.errors.items():
                    errors[row] = errors[row] or message
                    alive[row] = False
                controller.errors.clear()
            if limit_t is not None:
                tau = clip_torque(tau, limit_t)
            metrics.add(t, x[:2], q_ref, tau)
            traces.add(k, t, x, q_ref, dq_ref, tau, controller)
            state = x
            if drive is None:
                applied = tau + pulses(t) if pulses.on else tau
                for _ in range(per_control):
                    state = step(state, applied)
            else:
                external = pulses(t) if pulses.on else 0.0
                for _ in range(per_control):
                    state = step(state, drive.applied(tau) + external)
                    drive.record(state)
            x = np.array(state)
    result = metrics.result()
    failed = ~alive
    if failed.any():
        _blank(result, failed)
    return BatchResult(result, errors, traces.results())


def _blank(metrics, failed):
    """Set the metrics of the ``failed`` rollouts to NaN, in place."""
    for key, value in metrics.items():
        if isinstance(value, dict):
            _blank(value, failed)
        else:
            metrics[key] = np.where(failed if value.ndim == 1 else failed[:, None], np.nan,
                                    value)
