"""The drive: the actuator's torque lag and noise, the sensors' delay and quantization."""

import math

from lqrfl_ros.core.arm.drive import DriveError, DriveParams, make_drive
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.control.registry import make_batch_controller, make_controller
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.batch import simulate_batch
from lqrfl_ros.core.sim.simulation import Rates, simulate
import numpy as np
from numpy.testing import assert_allclose
import pytest

DT = 1e-3
RATES = Rates(physics=1000.0, control=1000.0, supervisor=100.0)
REFERENCE = JointStep(np.radians([75.0, 45.0]))


def test_the_lag_is_the_exact_step_response_of_a_first_order_system():
    drive = make_drive(DriveParams(torque_lag=0.02), DT, np.zeros(4))
    torques = [drive.applied([1.0, -2.0]) for _ in range(100)]
    t = DT * np.arange(1, 101)
    # T dtau/dt = u - tau from zero under u held: tau = u (1 - exp(-t / T)) at every step.
    assert_allclose([tau[0] for tau in torques], 1.0 - np.exp(-t / 0.02), rtol=0, atol=1e-14)
    assert_allclose([tau[1] for tau in torques], -2.0 * (1.0 - np.exp(-t / 0.02)), rtol=0,
                    atol=1e-14)


def test_the_sensors_read_the_state_of_delay_steps_ago_with_quantized_angles():
    counts = 4096
    drive = make_drive(DriveParams(delay_steps=3, encoder_counts=counts), DT,
                       np.array([0.1, 0.2, 0.0, 0.0]))
    states = [np.array([0.1 + k * 0.01, 0.2, k * 0.5, 1.0]) for k in range(1, 8)]
    readings = []
    for state in states:
        drive.record(state)
        readings.append(drive.measured(state))
    step = 2 * math.pi / counts
    # Until three steps have passed the sensors read the initial state.
    for k, reading in enumerate(readings):
        source = np.array([0.1, 0.2, 0.0, 0.0]) if k < 3 else states[k - 3]
        assert_allclose(reading[:2], np.round(source[:2] / step) * step, rtol=0, atol=0)
        assert np.all(np.abs(reading[:2] - source[:2]) <= step / 2)
        assert_allclose(reading[2:], source[2:], rtol=0, atol=0)


def test_torque_noise_has_its_std_and_repeats_with_its_seed():
    first = make_drive(DriveParams(torque_noise=0.05), DT, np.zeros(4), seeds=7)
    draws = np.array([first.applied([0.0, 0.0]) for _ in range(20000)])
    # 20000 draws: the std is within 3 % (about 6 standard errors) and the joints
    # are uncorrelated within 0.05.
    assert_allclose(draws.std(axis=0), [0.05, 0.05], rtol=0.03)
    assert abs(np.corrcoef(draws.T)[0, 1]) < 0.05
    again = make_drive(DriveParams(torque_noise=0.05), DT, np.zeros(4), seeds=7)
    assert_allclose(again.applied([0.0, 0.0]), draws[0], rtol=0, atol=0)


def test_an_ideal_drive_is_no_drive_and_changes_no_bit():
    assert make_drive(DriveParams(), DT, np.zeros(4)) is None
    control, tuner = make_controller('lqrfl_paper', ArmParams())
    plain = simulate(ArmParams(), REFERENCE, control, 1.0, rates=RATES, tuner=tuner,
                     x0=np.zeros(4), tau_max=10.0)
    control, tuner = make_controller('lqrfl_paper', ArmParams())
    ideal = simulate(ArmParams(), REFERENCE, control, 1.0, rates=RATES, tuner=tuner,
                     x0=np.zeros(4), tau_max=10.0, drive=DriveParams())
    assert np.array_equal(plain.x, ideal.x) and np.array_equal(plain.tau, ideal.tau)


DRIVES = [DriveParams(torque_lag=0.005, delay_steps=4, encoder_counts=8192,
                      torque_noise=0.01),
          DriveParams(),
          DriveParams(delay_steps=20),
          DriveParams(torque_lag=0.02, torque_noise=0.03)]


def test_the_batched_loop_with_drives_is_the_scalar_loop_rollout_by_rollout():
    arms = [ArmParams(), ArmParams(m2=0.4), ArmParams(gravity=9.81, b1=0.05), ArmParams()]
    seeds = [3, 4, 5, 6]
    controller, tuner = make_batch_controller('lqrfl_paper', [ArmParams()] * 4)
    batch = simulate_batch(arms, REFERENCE, controller, 1.0, rates=RATES, tuner=tuner,
                           x0=np.zeros(4), tau_max=10.0, seeds=seeds, drive=DRIVES,
                           trace=range(4))
    for k, (arm, drive) in enumerate(zip(arms, DRIVES)):
        control, tuner = make_controller('lqrfl_paper', ArmParams())
        scalar = simulate(arm, REFERENCE, control, 1.0, rates=RATES, tuner=tuner,
                          x0=np.zeros(4), tau_max=10.0, seed=seeds[k], drive=drive)
        assert_allclose(batch.traces[k].x, scalar.x, rtol=0, atol=1e-9)


def test_a_lag_and_a_delay_make_the_step_overshoot_more():
    def overshoot(drive):
        control, tuner = make_controller('lqr_paper', ArmParams())
        result = simulate(ArmParams(), REFERENCE, control, 3.0, rates=RATES, tuner=tuner,
                          x0=np.zeros(4), tau_max=10.0, drive=drive)
        return np.max(result.q[:, 0]) - np.radians(75.0)
    # Both take phase out of the loop: the LQR's step overshoots further.
    ideal = overshoot(None)
    assert overshoot(DriveParams(torque_lag=0.05)) > ideal + 1e-3
    assert overshoot(DriveParams(delay_steps=40)) > ideal + 1e-3


def test_a_delay_not_shorter_than_the_run_is_refused():
    control, tuner = make_controller('lqr_paper', ArmParams())
    with pytest.raises(DriveError, match='is not shorter than the run'):
        simulate(ArmParams(), REFERENCE, control, 0.05, rates=RATES, tuner=tuner,
                 drive=DriveParams(delay_steps=50))


@pytest.mark.parametrize('values, message', [
    ({'torque_lag': -0.1}, 'torque_lag must be >= 0'),
    ({'torque_noise': -1.0}, 'torque_noise must be >= 0'),
    ({'delay_steps': 2.5}, 'delay_steps must be an integer'),
    ({'delay_steps': -1}, 'delay_steps must be an integer'),
    ({'encoder_counts': True}, 'encoder_counts must be an integer'),
    ({'lag': 1.0}, 'unknown drive parameter'),
])
def test_bad_drive_parameters_are_refused_with_their_name(values, message):
    with pytest.raises(DriveError, match=message):
        DriveParams.from_dict(values)
