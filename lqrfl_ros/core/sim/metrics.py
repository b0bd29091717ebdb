"""
Step-response and tracking metrics for recorded or simulated time series.

Step metrics follow Ogata's definitions, computed on the normalized response
``z = (y - y0) / (yf - y0)`` so that any start value, size and direction of step gives the
same times. The step is taken to be applied at ``t[0]``: every time is measured from
``t[0]``, so a log that starts at ``t = 5 s`` needs no shifting, but one that holds samples
from before the step must be sliced first.

Crossing times are interpolated linearly between samples and peaks refined with a
parabola through the three samples around them, so the results do not quantize to the
sample period. A metric the response never reaches within the record (for example a
settling time for a response that never stays in the band) is ``nan``.

Unlike ``control.step_info``, nothing here assumes ``y0 = 0``, and the delay time ``td``
is included. All returned numbers are plain Python floats (and lists of floats), so the
dicts serialize with ``json`` directly; note that ``json`` writes ``nan`` as ``NaN``,
which strict JSON parsers reject.

:class:`OnlineMetrics` computes the same metrics for N runs at once while they run, one
sample at a time, keeping only the few samples each definition needs (the two around a
crossing, the three around a peak, the two around the last exit from the band); the
interpolations at those samples are the functions the offline definitions use.
"""

import math

from lqrfl_ros.core.validation import as_array, as_scalar, ShapeError
import numpy as np

_JOINTS = 2


def _time_vector(t):
    """Return ``t`` as a strictly increasing 1-D float array of at least two samples."""
    try:
        n = len(t)
    except TypeError as exc:
        raise TypeError(f't must be a 1-D sequence of sample times, got {t!r}') from exc
    times = as_array(t, (n,), 't')
    if n < 2:
        raise ShapeError(f't must hold at least 2 samples, got {n}')
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        first = int(np.argmax(steps <= 0.0))
        raise ValueError(f't must be strictly increasing; t[{first + 1}] = {times[first + 1]} '
                         f'follows t[{first}] = {times[first]}. Sort the samples and drop '
                         f'duplicate time stamps')
    return times


def _series(value, times, name, columns=None):
    """
    Return ``value`` as a float array with one row per sample of ``times``.

    :param columns: the required number of columns, or ``None`` to accept shape ``(N,)``
        or ``(N, k)``.
    """
    try:
        shape = np.shape(value)
    except ValueError as exc:
        raise ShapeError(f'{name} must be a rectangular array, got a ragged sequence') from exc
    if not shape or shape[0] != len(times):
        rows = shape[0] if shape else 'no'
        raise ShapeError(f'{name} has {rows} samples but t has {len(times)}; pass one row of '
                         f'{name} per time sample')
    if columns is not None:
        expected = (len(times), columns)
    elif len(shape) in (1, 2):
        expected = shape
    else:
        raise ShapeError(f'{name} must have shape (N,) or (N, k), got {shape}')
    return as_array(value, expected, name)


def _settling_band(settling_band):
    band = as_scalar(settling_band, 'settling_band')
    if not 0.0 < band < 1.0:
        raise ValueError(f'settling_band must be a fraction in (0, 1) of the step size, e.g. '
                         f'0.02 for a 2 % band, got {band}')
    return band


def _level_time(t0, t1, z0, z1, level):
    """Return the time ``z`` reaches ``level`` between samples ``(t0, z0)`` and ``(t1, z1)``."""
    fraction = (level - z0) / (z1 - z0)
    return t0 + fraction * (t1 - t0)


def _crossing(times, z, level):
    """Return the first time ``z`` reaches ``level`` from below, or ``nan`` if it never does."""
    reached = np.flatnonzero(z >= level)
    if reached.size == 0:
        return math.nan
    i = reached[0]
    if i == 0:
        return float(times[0])
    return float(_level_time(times[i - 1], times[i], z[i - 1], z[i], level))


def _vertex(t0, t1, t2, z0, z1, z2):
    """
    Return ``(time, value)`` of the vertex of the parabola through three samples.

    Newton divided differences, so uneven sample spacing needs no special case. Where the
    parabola does not open downwards, the middle sample is returned. Floats or arrays.
    """
    slope_left = (z1 - z0) / (t1 - t0)
    slope_right = (z2 - z1) / (t2 - t1)
    curvature = (slope_right - slope_left) / (t2 - t0)
    opens_down = curvature < 0.0
    with np.errstate(divide='ignore', invalid='ignore'):
        slope_mid = slope_left + curvature * (t1 - t0)
        vertex = t1 - slope_mid / (2.0 * curvature)
        value = z1 + slope_mid * (vertex - t1) + curvature * (vertex - t1) ** 2
    return np.where(opens_down, vertex, t1), np.where(opens_down, value, z1)


def _peak(times, z, i):
    """
    Return ``(time, value)`` of the peak at sample ``i``, refined by a parabola.

    The vertex of the parabola through samples ``i - 1, i, i + 1`` lies between its outer
    samples whenever sample ``i`` is the largest of the three, so the refinement only moves
    the peak within the sample period; at the ends of the record the sample is returned.
    """
    if i == 0 or i == len(z) - 1 or not z[i - 1] <= z[i] >= z[i + 1]:
        return float(times[i]), float(z[i])
    vertex, value = _vertex(*times[i - 1:i + 2], *z[i - 1:i + 2])
    return float(vertex), float(value)


def _first_peak_time(times, z):
    """Return the time of the highest point of the first excursion above ``z = 1``."""
    above = z > 1.0
    start = int(np.argmax(above))
    back = np.flatnonzero(~above[start:])
    stop = start + back[0] if back.size else len(z)
    return _peak(times, z, start + int(np.argmax(z[start:stop])))[0]


def _settling_time(times, z, band):
    """Return the last time ``z`` leaves ``1 +- band``; ``nan`` if it ends outside."""
    outside = np.flatnonzero(np.abs(z - 1.0) > band)
    if outside.size == 0:
        return float(times[0])
    i = outside[-1]
    if i == len(z) - 1:
        return math.nan
    return float(_band_exit(times[i], times[i + 1], z[i], z[i + 1], band))


def _band_exit(t0, t1, z0, z1, band):
    """Return the time ``z`` enters ``1 +- band`` between an outside and an inside sample."""
    edge = np.where(z0 > 1.0, 1.0 + band, 1.0 - band)
    return _level_time(t0, t1, z0, z1, edge)


def step_info(t, y, y0=None, yf=None, settling_band=0.02):
    """
    Return Ogata's step-response metrics of ``y(t)``.

    With ``z = (y - y0) / (yf - y0)`` and times measured from ``t[0]``:

    - ``td`` delay time: first time ``z`` reaches 0.5.
    - ``tr`` rise time: for a response that overshoots (``max z > 1``), the time ``z`` first
      reaches 1 (0-100 %); otherwise the time from ``z = 0.1`` to ``z = 0.9`` (10-90 %).
    - ``tp`` peak time: time of the highest point of the first excursion above ``z = 1``;
      ``nan`` for a response that never overshoots, whose maximum would only be the end of
      the record.
    - ``ts`` settling time: last time ``|z - 1| > settling_band``; 0 if the response never
      leaves the band, ``nan`` if it is outside the band at the last sample.
    - ``overshoot_pct``: ``100 (max z - 1)``, or 0 if ``max z <= 1``.
    - ``final``: ``y[-1]``; ``steady_state_error``: ``yf - y[-1]``, both in units of ``y``.

    ``td`` and ``tr`` are ``nan`` if the levels they need are never reached.

    Ogata measures against the final value ``c(inf)``; pass ``yf=None`` for that. Passing
    the reference instead measures against the target, so a response with steady-state
    error that peaks between its final value and the target counts as not overshooting.

    :param t: sample times (s), shape ``(N,)``, strictly increasing, ``N >= 2``.
    :param y: response, shape ``(N,)``.
    :param y0: value before the step; defaults to ``y[0]``.
    :param yf: target value of the step; defaults to ``y[-1]``.
    :param settling_band: half-width of the settling band as a fraction of ``|yf - y0|``.
    :raises ValueError: for mismatched lengths, non-increasing ``t``, non-finite values,
        ``yf == y0``, or a band outside ``(0, 1)``.
    :raises TypeError: for non-numeric input.
    """
    times = _time_vector(t)
    response = _series(y, times, 'y')
    if response.ndim != 1:
        raise ShapeError(f'y must have shape ({len(times)},), got {response.shape}; '
                         f'call step_info once per signal')
    band = _settling_band(settling_band)
    start = float(response[0]) if y0 is None else as_scalar(y0, 'y0')
    target = float(response[-1]) if yf is None else as_scalar(yf, 'yf')
    if target == start:
        raise ValueError(f'the step has zero size: yf = y0 = {start}. Pass the target value '
                         f'as yf (and the initial value as y0 if y[0] is not it)')

    z = (response - start) / (target - start)
    elapsed = times - times[0]
    # Decide on the samples, so that a refined peak above 1 always has a sample above 1.
    overshoots = bool(np.max(z) > 1.0)
    peak = _peak(elapsed, z, int(np.argmax(z)))[1]
    if overshoots:
        rise = _crossing(elapsed, z, 1.0)
        peak_time = _first_peak_time(elapsed, z)
    else:
        rise = _crossing(elapsed, z, 0.9) - _crossing(elapsed, z, 0.1)
        peak_time = math.nan
    return {
        'td': _crossing(elapsed, z, 0.5),
        'tr': rise,
        'tp': peak_time,
        'ts': _settling_time(elapsed, z, band),
        'overshoot_pct': 100.0 * (peak - 1.0) if overshoots else 0.0,
        'final': float(response[-1]),
        'steady_state_error': target - float(response[-1]),
    }


def step_metrics_per_joint(t, q, q0, q_target, settling_band=0.02):
    """
    Apply :func:`step_info` to each joint of a 2-DOF step response.

    :param t: sample times (s), shape ``(N,)``.
    :param q: joint angles (rad), shape ``(N, 2)``.
    :param q0: initial angles (rad), shape ``(2,)``, or ``None`` for ``q[0]``.
    :param q_target: target angles (rad), shape ``(2,)``, or ``None`` for ``q[-1]``.
    :param settling_band: as in :func:`step_info`.
    :returns: ``{'joint1': {...}, 'joint2': {...}}``, each with ``td, tr, tp, ts`` (s),
        ``overshoot_pct`` and ``final_deg`` (the last sample in degrees).
    """
    times = _time_vector(t)
    angles = _series(q, times, 'q', columns=_JOINTS)
    start = angles[0] if q0 is None else as_array(q0, (_JOINTS,), 'q0')
    target = angles[-1] if q_target is None else as_array(q_target, (_JOINTS,), 'q_target')
    result = {}
    for j in range(_JOINTS):
        info = step_info(times, angles[:, j], start[j], target[j], settling_band)
        result[f'joint{j + 1}'] = {
            'td': info['td'],
            'tr': info['tr'],
            'tp': info['tp'],
            'ts': info['ts'],
            'overshoot_pct': info['overshoot_pct'],
            'final_deg': math.degrees(info['final']),
        }
    return result


def _integral(times, f):
    """Return the trapezoid-rule integral of ``f`` over ``times`` along the sample axis."""
    return np.trapezoid(f, times, axis=0)


def rms_error(t, e):
    """
    Return the time-weighted RMS ``sqrt(1/T integral e^2 dt)`` of each column of ``e``.

    :param t: sample times, shape ``(N,)``; ``T = t[-1] - t[0]``.
    :param e: error, shape ``(N,)`` or ``(N, k)``.
    :returns: a float, or an array of ``k`` floats.
    """
    times = _time_vector(t)
    error = _series(e, times, 'e')
    return np.sqrt(_integral(times, error ** 2) / (times[-1] - times[0]))


def peak_abs(x):
    """Return ``max |x|`` over the samples, per column of ``x`` of shape ``(N,)`` or ``(N, k)``."""
    try:
        shape = np.shape(x)
    except ValueError as exc:
        raise ShapeError('x must be a rectangular array, got a ragged sequence') from exc
    values = as_array(x, shape, 'x')
    if values.ndim not in (1, 2) or len(values) == 0:
        raise ShapeError(f'x must have shape (N,) or (N, k) with N >= 1, got {values.shape}')
    return np.max(np.abs(values), axis=0)


def iae(t, e):
    """Return the integral of absolute error ``integral |e| dt`` per column of ``e``."""
    times = _time_vector(t)
    return _integral(times, np.abs(_series(e, times, 'e')))


def itae(t, e):
    """Return ``integral t |e| dt`` per column of ``e``, with ``t`` measured from ``t[0]``."""
    times = _time_vector(t)
    error = _series(e, times, 'e')
    elapsed = times - times[0]
    weight = elapsed if error.ndim == 1 else elapsed[:, np.newaxis]
    return _integral(times, weight * np.abs(error))


def control_energy(t, tau):
    """Return ``integral tau^T tau dt`` for torques ``tau`` of shape ``(N,)`` or ``(N, k)``."""
    times = _time_vector(t)
    torque = _series(tau, times, 'tau')
    power = torque ** 2 if torque.ndim == 1 else np.sum(torque ** 2, axis=1)
    return float(_integral(times, power))


def tracking_metrics(t, q, q_ref, tau):
    """
    Return tracking and effort metrics of a 2-DOF run, with error ``e = q_ref - q``.

    Keys (per-joint values are lists ``[joint1, joint2]``):

    - ``rms_error_deg``: per-joint time-weighted RMS of ``e`` (deg).
    - ``rms_error_deg_overall``: RMS pooled over both joints,
      ``sqrt((rms1^2 + rms2^2) / 2)`` (deg).
    - ``max_error_deg``: per-joint ``max |e|`` (deg).
    - ``max_error_deg_overall``: the larger of the two (deg).
    - ``iae``: per-joint ``integral |e| dt`` (rad s).
    - ``itae``: per-joint ``integral t |e| dt``, ``t`` from ``t[0]`` (rad s^2).
    - ``control_energy``: ``integral tau^T tau dt`` over both joints (N^2 m^2 s).
    - ``peak_torque``: per-joint ``max |tau|`` (N m).

    :param t: sample times (s), shape ``(N,)``, strictly increasing.
    :param q: joint angles (rad), shape ``(N, 2)``.
    :param q_ref: reference angles (rad), shape ``(N, 2)``.
    :param tau: joint torques (N m), shape ``(N, 2)``.
    """
    times = _time_vector(t)
    error = (_series(q_ref, times, 'q_ref', columns=_JOINTS)
             - _series(q, times, 'q', columns=_JOINTS))
    torque = _series(tau, times, 'tau', columns=_JOINTS)
    rms_deg = np.degrees(rms_error(times, error))
    max_deg = np.degrees(peak_abs(error))
    return {
        'rms_error_deg': rms_deg.tolist(),
        'rms_error_deg_overall': float(np.sqrt(np.mean(rms_deg ** 2))),
        'max_error_deg': max_deg.tolist(),
        'max_error_deg_overall': float(np.max(max_deg)),
        'iae': iae(times, error).tolist(),
        'itae': itae(times, error).tolist(),
        'control_energy': control_energy(times, torque),
        'peak_torque': peak_abs(torque).tolist(),
    }


def _keep(mask, new, old):
    """Return ``new`` where ``mask``, else ``old``; ``mask`` True (every entry) skips the work."""
    return new if mask is True else np.where(mask, new, old)


class _Extremum:
    """
    The first largest sample of a signal, with its two neighbours, kept online.

    :meth:`store` replaces the kept sample where a strictly larger one comes (so the first
    of equal maxima stays, as ``np.argmax``), and the next sample given to
    :meth:`neighbour` becomes its right neighbour. Arrays hold one entry per signal.
    """

    def __init__(self, shape):
        self.value = np.full(shape, -np.inf)
        self.time, self.first = np.full(shape, np.nan), np.zeros(shape, dtype=bool)
        self.left_t, self.left_z = np.full(shape, np.nan), np.full(shape, np.nan)
        self.right_t, self.right_z = np.full(shape, np.nan), np.full(shape, np.nan)
        self.waiting = np.zeros(shape, dtype=bool)

    def neighbour(self, t, z, mask):
        """Give the entries (in ``mask``) that wait for a right neighbour the sample ``(t, z)``."""
        fill = self.waiting if mask is True else self.waiting & mask
        if fill.any():
            self.right_t = np.where(fill, t, self.right_t)
            self.right_z = np.where(fill, z, self.right_z)
            self.waiting &= ~fill

    def store(self, larger, t, z, t_prev, z_prev, first):
        """Keep ``(t, z)`` and its left neighbour where ``larger``; ``first``: it has none."""
        if larger.any():
            self.value = np.where(larger, z, self.value)
            self.time = np.where(larger, t, self.time)
            self.left_t = np.where(larger, t_prev, self.left_t)
            self.left_z = np.where(larger, z_prev, self.left_z)
            self.first = np.where(larger, first, self.first)
            self.waiting |= larger

    def refined(self):
        """Return ``(time, value)`` of each kept sample refined as :func:`_peak` does."""
        vertex, value = _vertex(self.left_t, self.time, self.right_t, self.left_z, self.value,
                                self.right_z)
        # At either end of the record the sample itself; the kept sample is never below a
        # neighbour, so the three samples always bracket it otherwise.
        edge = self.first | self.waiting
        return np.where(edge, self.time, vertex), np.where(edge, self.value, value)


class OnlineMetrics:
    """
    The offline metrics of N runs, accumulated sample by sample while the runs go.

    Those of :func:`tracking_metrics`, the torque saturation and, for steps, those of
    :func:`step_metrics_per_joint`. Memory does not grow with the length of the runs.
    Call :meth:`add` with every sample (the same times for every run) and :meth:`result`
    at the end. The integrals are the trapezoid rule of the offline functions, term by
    term (summed in time order, so they agree with them to rounding); the step metrics
    keep, per joint and run, the samples that their definitions read: the two around
    each level's first crossing, the three around the peak and around the highest point
    of the first excursion above the target, and the two around the last exit from the
    settling band.

    :param count: the number of runs N.
    :param tau_limit: the torque limit per joint (2,) for the saturation share, or None.
    :param step: None, or ``(q_target, t_step)``: the step's target angles (2, N) and the
        time it is applied (N,); its metrics then cover the samples from ``t_step`` on,
        from the angles at the first of them, as the experiment measures a step.
    :param settling_band: as in :func:`step_info`.
    """

    LEVELS = (0.1, 0.5, 0.9, 1.0)
    # Rows of the integrands: e^2 (2 joints), |e| (2), t |e| (2), tau^T tau (1).
    _ROWS = 7

    def __init__(self, count, tau_limit=None, step=None, settling_band=0.02):
        shape = (2, count)
        self.count, self.samples = count, 0
        self.limit = None if tau_limit is None else (
            np.asarray(tau_limit, dtype=float) * (1.0 - 1e-12))[:, None]
        self.t0 = self.t_prev = None
        self._previous = None
        # Twice the trapezoid integrals: the halving is exact, so it waits for the end.
        self.sums = np.zeros((self._ROWS, count))
        self.max_error, self.peak_torque = np.zeros(shape), np.zeros(shape)
        self.saturated = np.zeros(count)
        self.final_error = np.full(shape, np.nan)
        self.step = step is not None
        if self.step:
            self.band = _settling_band(settling_band)
            self.target = np.broadcast_to(np.asarray(step[0], dtype=float), shape).copy()
            self.t_step = np.broadcast_to(np.asarray(step[1], dtype=float), (count,)).copy()
            self.all_started = False
            self.started = np.zeros(shape, dtype=bool)
            self.start_q, self.start_t = np.full(shape, np.nan), np.full(shape, np.nan)
            self.z_prev, self.el_prev = np.full(shape, np.nan), np.full(shape, np.nan)
            self.crossings = {level: np.full(shape, np.nan) for level in self.LEVELS}
            self.peak, self.excursion = _Extremum(shape), _Extremum(shape)
            self.in_excursion = np.zeros(shape, dtype=bool)
            self.excursion_over = np.zeros(shape, dtype=bool)
            self.outside = np.zeros(shape, dtype=bool)
            self.exited = np.zeros(shape, dtype=bool)
            self.exit = [np.full(shape, np.nan) for _ in range(4)]  # t0, t1, z0, z1
            self.final_q = np.full(shape, np.nan)

    def add(self, t, q, q_ref, tau):
        """Add the sample at ``t``: angles ``q`` (2, N), ``q_ref`` (2, N or 1), ``tau`` (2, N)."""
        if self.t0 is None:
            self.t0 = t
        values = np.empty((self._ROWS, self.count))
        error = q_ref - q
        np.multiply(error, error, out=values[0:2])
        magnitude = np.abs(error, out=values[2:4])
        np.multiply(t - self.t0, magnitude, out=values[4:6])
        np.add(tau[0] * tau[0], tau[1] * tau[1], out=values[6])
        if self._previous is not None:
            self.sums += (t - self.t_prev) * (values + self._previous)
        self._previous, self.t_prev = values, t
        np.maximum(self.max_error, magnitude, out=self.max_error)
        torque = np.abs(tau)
        np.maximum(self.peak_torque, torque, out=self.peak_torque)
        if self.limit is not None:
            at_limit = torque >= self.limit
            self.saturated += at_limit[0] | at_limit[1]
        self.final_error = magnitude
        self.samples += 1
        if self.step:
            with np.errstate(divide='ignore', invalid='ignore'):
                self._add_step(t, q)

    def _add_step(self, t, q):
        first = False
        if self.all_started:
            after = True
        else:
            after = np.broadcast_to(t >= self.t_step, q.shape)
            if not after.any():
                return
            first = after & ~self.started
            self.start_q = np.where(first, q, self.start_q)
            self.start_t = np.where(first, t, self.start_t)
            self.started |= first
            self.all_started = bool(self.started.all())
            after = True if after.all() else after
        z = (q - self.start_q) / (self.target - self.start_q)
        el = t - self.start_t
        # The global peak, and each level's first crossing: where z rises above its maximum.
        self.peak.neighbour(el, z, after)
        larger = z > self.peak.value
        if after is not True:
            larger &= after
        if larger.any():
            for level, crossing in self.crossings.items():
                reached = larger & (z >= level) & (self.peak.value < level)
                if reached.any():
                    # Reached at the first sample: at time 0, as the offline crossing.
                    time = _level_time(self.el_prev, el, self.z_prev, z, level)
                    if first is not False:
                        time = np.where(first, el, time)
                    self.crossings[level] = np.where(reached, time, crossing)
            self.peak.store(larger, el, z, self.el_prev, self.z_prev, first)
        # The first excursion above 1 and its highest point.
        self.excursion.neighbour(el, z, after)
        above = z > 1.0
        if after is not True:
            above &= after
        if self.in_excursion.any():
            ending = self.in_excursion & ~above if after is True else \
                self.in_excursion & ~above & after
            self.excursion_over |= ending
            self.in_excursion &= ~ending
        if above.any():
            self.in_excursion |= above & ~self.excursion_over
            self.excursion.store(above & self.in_excursion & (z > self.excursion.value), el, z,
                                 self.el_prev, self.z_prev, first)
        # The last exit from the settling band: an outside sample followed by an inside one.
        outside = np.abs(z - 1.0) > self.band
        exits = self.outside & ~outside
        if after is not True:
            exits &= after
        if exits.any():
            for index, value in enumerate((self.el_prev, el, self.z_prev, z)):
                self.exit[index] = np.where(exits, value, self.exit[index])
            self.exited |= exits
        self.outside = _keep(after, outside, self.outside)
        self.z_prev, self.el_prev = _keep(after, z, self.z_prev), _keep(after, el, self.el_prev)
        self.final_q = _keep(after, q, self.final_q)

    def result(self):
        """
        Return the metrics as arrays with one entry (or one row of 2 joints) per run.

        Keys and units as :func:`tracking_metrics`, per joint shaped (N, 2), plus
        ``saturation_pct`` (N,), ``final_error_deg`` (N,, the larger joint's ``|e|`` at
        the last sample) and, for a step, ``step``: ``{'joint1': {...}, 'joint2': {...}}``
        with the keys of :func:`step_metrics_per_joint`, each (N,).
        """
        if self.samples < 2:
            raise ShapeError(f'need at least 2 samples, got {self.samples}')
        integrals = self.sums / 2.0
        span = self.t_prev - self.t0
        rms_deg = np.degrees(np.sqrt(integrals[0:2] / span)).T
        max_deg = np.degrees(self.max_error).T
        metrics = {
            'rms_error_deg': rms_deg,
            'rms_error_deg_overall': np.sqrt(np.mean(rms_deg ** 2, axis=1)),
            'max_error_deg': max_deg,
            'max_error_deg_overall': np.max(max_deg, axis=1),
            'iae': integrals[2:4].T,
            'itae': integrals[4:6].T,
            'control_energy': integrals[6],
            'peak_torque': self.peak_torque.T,
            'saturation_pct': 100.0 * (self.saturated / self.samples),
            'final_error_deg': np.degrees(np.max(self.final_error, axis=0)),
        }
        if self.step:
            with np.errstate(divide='ignore', invalid='ignore'):
                metrics['step'] = self._step_result()
        return metrics

    def _step_result(self):
        overshoots = self.peak.value > 1.0
        peak_value = self.peak.refined()[1]
        rise = np.where(overshoots, self.crossings[1.0], self.crossings[0.9] - self.crossings[0.1])
        peak_time = np.where(overshoots, self.excursion.refined()[0], np.nan)
        # Outside at the last sample: not settled; never outside: settled from the start.
        settling = np.where(self.outside, np.nan, np.where(
            self.exited, _band_exit(*self.exit, self.band), 0.0))
        values = {'td': self.crossings[0.5], 'tr': rise, 'tp': peak_time, 'ts': settling,
                  'overshoot_pct': np.where(overshoots, 100.0 * (peak_value - 1.0), 0.0),
                  'final_deg': np.degrees(self.final_q)}
        return {f'joint{j + 1}': {key: value[j] for key, value in values.items()}
                for j in range(_JOINTS)}
