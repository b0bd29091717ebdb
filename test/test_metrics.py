"""Step and tracking metrics against closed-form responses and integrals."""

import json
import math

from lqrfl_ros.core.sim.metrics import (control_energy, iae, itae, peak_abs, rms_error, step_info,
                                        step_metrics_per_joint, tracking_metrics)
from lqrfl_ros.core.validation import NonFiniteError, ShapeError
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.optimize import brentq

DT = 1e-3
# Linear interpolation of crossings and parabolic refinement of peaks are second-order in
# the sample period; at DT = 1 ms the measured errors are below 1e-3 DT, so 1e-2 DT leaves
# margin while still failing on any method that quantizes to the samples.
TIME_TOL = 1e-2 * DT
BAND = 0.02

ZETA, WN = 0.3, 2.0
WD = WN * math.sqrt(1.0 - ZETA ** 2)
PHI = math.acos(ZETA)
TAU_FIRST_ORDER = 0.7


def underdamped(t):
    """Return the unit step response of the standard second-order system, 0 < zeta < 1."""
    t = np.asarray(t, dtype=float)
    return 1.0 - np.exp(-ZETA * WN * t) / math.sqrt(1.0 - ZETA ** 2) * np.sin(WD * t + PHI)


def first_order(t):
    """Return the unit step response ``1 - exp(-t / T)``."""
    return 1.0 - np.exp(-np.asarray(t, dtype=float) / TAU_FIRST_ORDER)


def exact_underdamped_settling_time(band):
    """
    Return the exact last time the underdamped response leaves ``1 +- band``.

    The error ``y - 1`` has its extrema at ``k pi / wd`` and its zeros at
    ``(k pi - phi) / wd``. Beyond the envelope time ``exp(-zeta wn t) / sqrt(1 - zeta^2) =
    band`` it stays inside, so the last extremum outside the band is found by stepping back
    from there, and the exit lies between that extremum and the next zero.
    """
    envelope = -math.log(band * math.sqrt(1.0 - ZETA ** 2)) / (ZETA * WN)
    k = math.floor(envelope * WD / math.pi)
    while abs(underdamped(k * math.pi / WD) - 1.0) <= band:
        k -= 1
    return brentq(lambda s: abs(underdamped(s) - 1.0) - band,
                  k * math.pi / WD, ((k + 1) * math.pi - PHI) / WD, xtol=1e-14)


def sample(response, duration, dt=DT, start=0.0):
    """Return ``(t, y)`` of ``response`` sampled every ``dt`` from ``start``."""
    t = start + np.arange(0.0, duration + dt / 2, dt)
    return t, response(t - start)


def test_underdamped_second_order_matches_closed_forms():
    t, y = sample(underdamped, 20.0)
    info = step_info(t, y, yf=1.0)
    tp = math.pi / WD
    assert_allclose(info['tp'], tp, atol=TIME_TOL)
    assert_allclose(info['tr'], (math.pi - PHI) / WD, atol=TIME_TOL)
    assert_allclose(info['td'], brentq(lambda s: underdamped(s) - 0.5, 0.0, tp, xtol=1e-14),
                    atol=TIME_TOL)
    assert_allclose(info['ts'], exact_underdamped_settling_time(BAND), atol=TIME_TOL)
    assert_allclose(info['overshoot_pct'],
                    100.0 * math.exp(-ZETA * math.pi / math.sqrt(1.0 - ZETA ** 2)), atol=1e-6)
    assert_allclose(info['final'], y[-1], atol=0.0)
    assert_allclose(info['steady_state_error'], 1.0 - y[-1], atol=0.0)


def test_settling_band_is_configurable():
    t, y = sample(underdamped, 20.0)
    band = 0.05
    info = step_info(t, y, yf=1.0, settling_band=band)
    assert_allclose(info['ts'], exact_underdamped_settling_time(band), atol=TIME_TOL)


def test_uneven_sampling_does_not_bias_times():
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.5 * DT, 1.5 * DT, size=20000))
    t -= t[0]
    info = step_info(t, underdamped(t), yf=1.0)
    assert_allclose(info['tp'], math.pi / WD, atol=TIME_TOL)
    assert_allclose(info['tr'], (math.pi - PHI) / WD, atol=TIME_TOL)
    assert_allclose(info['ts'], exact_underdamped_settling_time(BAND), atol=TIME_TOL)


def test_first_order_matches_closed_forms():
    t, y = sample(first_order, 10.0)
    info = step_info(t, y, yf=1.0)
    assert_allclose(info['tr'], TAU_FIRST_ORDER * math.log(9.0), atol=TIME_TOL)
    assert_allclose(info['td'], TAU_FIRST_ORDER * math.log(2.0), atol=TIME_TOL)
    assert_allclose(info['ts'], TAU_FIRST_ORDER * math.log(50.0), atol=TIME_TOL)
    assert_allclose(info['overshoot_pct'], 0.0, atol=0.0)
    assert math.isnan(info['tp'])


@pytest.mark.parametrize('response', [underdamped, first_order])
@pytest.mark.parametrize('y0, yf', [(3.0, 5.5), (2.0, -1.0), (-0.4, -10.0), (1e3, 1e3 + 1e-3)])
def test_shifted_scaled_and_reversed_steps_give_the_same_times(response, y0, yf):
    t, unit = sample(response, 20.0)
    reference = step_info(t, unit, yf=1.0)
    info = step_info(t, y0 + (yf - y0) * unit, y0=y0, yf=yf)
    for key in ('td', 'tr', 'tp', 'ts', 'overshoot_pct'):
        assert_allclose(info[key], reference[key], atol=1e-9, err_msg=key)


def test_times_are_measured_from_the_first_sample():
    t, y = sample(underdamped, 20.0)
    reference = step_info(t, y, yf=1.0)
    info = step_info(t + 5.0, y, yf=1.0)
    for key in ('td', 'tr', 'tp', 'ts'):
        assert_allclose(info[key], reference[key], atol=1e-9, err_msg=key)


def test_default_y0_and_yf_are_the_first_and_last_samples():
    t, y = sample(first_order, 30.0)
    y = 2.0 + 3.0 * y
    default = step_info(t, y)
    explicit = step_info(t, y, y0=y[0], yf=y[-1])
    assert default == explicit
    assert_allclose(default['steady_state_error'], 0.0, atol=0.0)


def test_unreached_metrics_are_nan():
    t, y = sample(first_order, 1.0)
    info = step_info(t, y, yf=1.0)
    assert_allclose(info['td'], TAU_FIRST_ORDER * math.log(2.0), atol=TIME_TOL)
    assert math.isnan(info['tr'])
    assert math.isnan(info['ts'])
    assert math.isnan(info['tp'])


def test_response_always_in_band_settles_at_the_start():
    t = np.linspace(0.0, 1.0, 11)
    info = step_info(t, np.full_like(t, 1.0), y0=0.0, yf=1.0)
    assert_allclose(info['ts'], 0.0, atol=0.0)
    assert_allclose(info['td'], 0.0, atol=0.0)


def test_step_metrics_per_joint_layout_and_units():
    t, unit_fast = sample(underdamped, 20.0)
    unit_slow = first_order(t)
    q0 = np.radians([10.0, -20.0])
    q_target = np.radians([75.0, 45.0])
    q = q0 + (q_target - q0) * np.column_stack([unit_fast, unit_slow])
    result = step_metrics_per_joint(t, q, q0, q_target)
    keys = {'td', 'tr', 'tp', 'ts', 'overshoot_pct', 'final_deg'}
    assert set(result) == {'joint1', 'joint2'}
    assert set(result['joint1']) == keys and set(result['joint2']) == keys
    assert_allclose(result['joint1']['tp'], math.pi / WD, atol=TIME_TOL)
    assert_allclose(result['joint2']['tr'], TAU_FIRST_ORDER * math.log(9.0), atol=TIME_TOL)
    assert_allclose(result['joint1']['final_deg'], np.degrees(q[-1, 0]), atol=1e-12)
    assert_allclose(result['joint2']['final_deg'], 45.0, atol=1e-3)
    json.dumps(result)


def test_rms_of_sinusoid_over_whole_periods():
    amplitude, period = 0.3, 0.5
    t = np.linspace(0.0, 4 * period, 4001)
    e = amplitude * np.sin(2 * math.pi * t / period)
    assert_allclose(rms_error(t, e), amplitude / math.sqrt(2.0), atol=1e-12)


def test_integral_criteria_of_a_constant_error():
    duration, c = 3.0, -0.25
    t = np.linspace(0.0, duration, 301)
    e = np.full_like(t, c)
    assert_allclose(rms_error(t, e), abs(c), atol=1e-12)
    assert_allclose(iae(t, e), abs(c) * duration, atol=1e-12)
    # t |c| is linear, so the trapezoid rule is exact.
    assert_allclose(itae(t, e), abs(c) * duration ** 2 / 2, atol=1e-12)


def trapezoid_error_bound(duration, dt, amplitude, omega):
    """Return the trapezoid-rule error bound ``T dt^2 max|f''| / 12`` for ``|A sin(w t)|``."""
    return duration * dt ** 2 * amplitude * omega ** 2 / 12


def test_iae_of_sinusoid_over_whole_periods():
    amplitude, period, duration = 0.3, 0.5, 2.0
    t = np.linspace(0.0, duration, 40001)
    e = amplitude * np.sin(2 * math.pi * t / period)
    # The grid holds every zero of e, so |e| is smooth between samples and the bound holds.
    bound = trapezoid_error_bound(duration, t[1], amplitude, 2 * math.pi / period)
    assert_allclose(iae(t, e), 2 * amplitude / math.pi * duration, atol=bound)


def test_control_energy_and_peak_torque():
    duration = 2.0
    t = np.linspace(0.0, duration, 2001)
    tau = np.column_stack([np.full_like(t, 1.5), 2.0 * np.cos(2 * math.pi * t)])
    # 1.5^2 T + 2^2 T / 2 over whole periods of the cosine.
    assert_allclose(control_energy(t, tau), 1.5 ** 2 * duration + 2.0 * duration, atol=1e-10)
    assert_allclose(peak_abs(tau), [1.5, 2.0], atol=1e-12)


def test_tracking_metrics_keys_and_values():
    duration, period = 2.0, 0.5
    t = np.linspace(0.0, duration, 4001)
    amplitude = np.radians(2.0)
    q_ref = np.column_stack([np.sin(t), np.cos(t)])
    error = np.column_stack([np.full_like(t, np.radians(1.0)),
                             amplitude * np.sin(2 * math.pi * t / period)])
    tau = np.column_stack([np.full_like(t, -3.0), np.full_like(t, 0.5)])
    result = tracking_metrics(t, q_ref - error, q_ref, tau)
    assert set(result) == {'rms_error_deg', 'rms_error_deg_overall', 'max_error_deg',
                           'max_error_deg_overall', 'iae', 'itae', 'control_energy',
                           'peak_torque'}
    rms = [1.0, 2.0 / math.sqrt(2.0)]
    assert_allclose(result['rms_error_deg'], rms, atol=1e-10)
    assert_allclose(result['rms_error_deg_overall'], math.sqrt((1.0 + 2.0) / 2), atol=1e-10)
    assert_allclose(result['max_error_deg'], [1.0, 2.0], atol=1e-10)
    assert_allclose(result['max_error_deg_overall'], 2.0, atol=1e-10)
    bound = trapezoid_error_bound(duration, t[1], amplitude, 2 * math.pi / period)
    assert_allclose(result['iae'], [np.radians(1.0) * duration,
                                    2 * amplitude / math.pi * duration], atol=bound)
    assert_allclose(result['itae'][0], np.radians(1.0) * duration ** 2 / 2, atol=1e-12)
    assert_allclose(result['control_energy'], (9.0 + 0.25) * duration, atol=1e-10)
    assert_allclose(result['peak_torque'], [3.0, 0.5], atol=0.0)
    json.dumps(result)


def test_tracking_error_sign_does_not_matter():
    t = np.linspace(0.0, 1.0, 101)
    q_ref = np.zeros((101, 2))
    q = np.column_stack([0.1 * t, -0.1 * t])
    tau = np.zeros((101, 2))
    result = tracking_metrics(t, q, q_ref, tau)
    assert_allclose(result['iae'], [0.05, 0.05], atol=1e-12)


@pytest.mark.parametrize('t, y, kwargs, error, match', [
    ([0.0, 1.0, 1.0, 2.0], [0, 1, 1, 1], {}, ValueError, 'strictly increasing'),
    ([0.0, 2.0, 1.0], [0, 1, 1], {}, ValueError, r't\[2\] = 1.0 follows t\[1\] = 2.0'),
    ([0.0, 1.0, 2.0], [0, 1], {}, ShapeError, 'y has 2 samples but t has 3'),
    ([0.0], [0.0], {}, ShapeError, 'at least 2 samples'),
    ([0.0, 1.0], [1.0, 1.0], {}, ValueError, 'zero size'),
    ([0.0, 1.0], [0.0, 1.0], {'y0': 2.0, 'yf': 2.0}, ValueError, 'zero size'),
    ([0.0, 1.0], [0.0, 1.0], {'settling_band': 0.0}, ValueError, r'in \(0, 1\)'),
    ([0.0, 1.0], [0.0, 1.0], {'settling_band': 1.0}, ValueError, r'in \(0, 1\)'),
    ([0.0, 1.0], [0.0, 1.0], {'settling_band': -0.02}, ValueError, r'in \(0, 1\)'),
    ([0.0, 1.0], [0.0, math.nan], {}, NonFiniteError, 'y must be finite'),
    ([0.0, 1.0], ['a', 'b'], {}, TypeError, 'y must be numeric'),
    (3.0, [0.0, 1.0], {}, TypeError, '1-D sequence'),
    ([0.0, 1.0], [[0.0, 1.0], [1.0, 2.0]], {}, ShapeError, 'once per signal'),
])
def test_step_info_rejects_bad_input(t, y, kwargs, error, match):
    with pytest.raises(error, match=match):
        step_info(t, y, **kwargs)


def test_tracking_metrics_rejects_bad_shapes():
    t = np.linspace(0.0, 1.0, 5)
    good = np.zeros((5, 2))
    with pytest.raises(ShapeError, match=r'q must have shape \(5, 2\), got \(5, 3\)'):
        tracking_metrics(t, np.zeros((5, 3)), good, good)
    with pytest.raises(ShapeError, match='tau has 4 samples but t has 5'):
        tracking_metrics(t, good, good, np.zeros((4, 2)))
    with pytest.raises(ShapeError, match='q_ref must be a rectangular array'):
        tracking_metrics(t, good, [[0.0, 0.0]] * 4 + [[0.0]], good)


def test_step_metrics_per_joint_rejects_bad_targets():
    t = np.linspace(0.0, 1.0, 5)
    with pytest.raises(ShapeError, match=r'q_target must have shape \(2,\)'):
        step_metrics_per_joint(t, np.zeros((5, 2)), [0.0, 0.0], [1.0, 1.0, 1.0])
