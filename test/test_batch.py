"""The batched closed loop against the scalar ``simulate``: every rollout, every controller."""

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.config_paths import config_path
from lqrfl_ros.core.control.registry import (CONTROLLER_NAMES, get_controller,
                                             make_batch_controller, make_controller)
from lqrfl_ros.core.control.riccati import WarmRiccati
from lqrfl_ros.core.fuzzy.inference import FuzzyTuner, paper_tuner
from lqrfl_ros.core.fuzzy.layout import rule_base_data
from lqrfl_ros.core.fuzzy.rule_base import parse_rule_base
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.batch import simulate_batch
from lqrfl_ros.core.sim.metrics import OnlineMetrics, step_metrics_per_joint, tracking_metrics
from lqrfl_ros.core.sim.scenarios import Disturbance, get_scenario
from lqrfl_ros.core.sim.simulation import Rates, simulate
from lqrfl_ros.core.validation import ShapeError
import numpy as np
import pytest
import yaml

NOMINAL = ArmParams()
# Two physics steps per control step, five control steps per supervisor update.
RATES = Rates(physics=1000.0, control=500.0, supervisor=100.0)
# Exactness: the two loops do the same operations; only the order of a few sums (BLAS)
# and the trigonometric functions (numpy's against libm's) may differ, by rounding.
STATE_ATOL = 1e-9
METRIC_RTOL = 1e-9
# lqr_flmean* are lqr_paper / lqr_exact on given weights (test_experiment checks them).
VARIANTS = [(name, {}) for name in CONTROLLER_NAMES if get_controller(name).weights_of is None] + [
    ('lqr_exact', {'feedforward': True}), ('lqrfl_exact', {'feedforward': True})]


def random_arms(count, seed):
    """Return ``count`` arms with every parameter within 20 % of the model's."""
    rng = np.random.default_rng(seed)
    return [ArmParams(**{key: value * rng.uniform(0.8, 1.2)
                         for key, value in NOMINAL.as_dict().items()}) for _ in range(count)]


def rollout_inputs(count, seed):
    """Return each rollout's arm, torque pulse, noise level and noise seed."""
    rng = np.random.default_rng(seed + 1)
    pulses = [Disturbance(tuple(rng.uniform(-1.0, 1.0, 2)), rng.uniform(0.1, 0.6), 0.1)
              for _ in range(count)]
    noise = np.abs(rng.normal(0.0, [0.003, 0.003, 0.02, 0.02], (count, 4)))
    return random_arms(count, seed), pulses, noise, list(range(100 + seed, 100 + seed + count))


def assert_metrics_agree(batch, index, offline):
    """Compare one rollout's online metrics with the offline ones of its scalar run."""
    for key in ('rms_error_deg', 'max_error_deg', 'iae', 'itae', 'control_energy',
                'peak_torque'):
        np.testing.assert_allclose(batch.metrics[key][index], offline[key], rtol=METRIC_RTOL,
                                   atol=1e-15, err_msg=key)


def test_every_rollout_of_every_controller_matches_the_scalar_loop():
    """
    Random arms, pulses, noise levels and seeds; every state sample of the whole run.

    The quintic reference moves throughout the run, so the feedforward and the exact
    model's re-linearization see nonzero rates and accelerations; the supervisor updates
    the weights 60 times, two physics steps run per control step.
    """
    scenario, duration = get_scenario('quintic'), 0.6
    reference = scenario.reference(NOMINAL)
    x0 = scenario.initial_state_for(reference)
    arms, pulses, noise, seeds = rollout_inputs(3, seed=5)
    worst = {}
    for name, options in VARIANTS:
        controller, tuner = make_batch_controller(name, [NOMINAL] * len(arms), options)
        batch = simulate_batch(arms, reference, controller, duration, rates=RATES,
                               tuner=tuner, x0=x0, tau_max=10.0, disturbance=pulses,
                               noise_std=noise, seeds=seeds, trace=range(len(arms)))
        assert batch.errors == [None] * len(arms)
        for i, arm in enumerate(arms):
            scalar_controller, scalar_tuner = make_controller(name, NOMINAL, **options)
            scalar = simulate(arm, reference, scalar_controller, duration, rates=RATES,
                              tuner=scalar_tuner, x0=x0, tau_max=10.0, disturbance=pulses[i],
                              noise_std=noise[i], seed=seeds[i])
            trace = batch.traces[i]
            np.testing.assert_array_equal(trace.t, scalar.t)
            np.testing.assert_allclose(trace.x, scalar.x, rtol=0.0, atol=STATE_ATOL)
            np.testing.assert_allclose(trace.tau, scalar.tau, rtol=0.0, atol=1e-9)
            np.testing.assert_allclose(trace.r, scalar.r, rtol=1e-12, atol=0.0)
            assert_metrics_agree(batch, i, tracking_metrics(scalar.t, scalar.q,
                                                            scalar.q_ref, scalar.tau))
            worst[name] = max(worst.get(name, 0.0), float(np.abs(trace.x - scalar.x).max()))
    assert set(worst) == {name for name, _ in VARIANTS}


def test_own_weights_references_and_a_failing_rollout():
    """Per-rollout LQR weights and step targets; a diverging rollout fails alone."""
    arms = random_arms(3, seed=9)
    weights = [{'q_diag': [1.0, 2.0, 0.1, 0.0], 'r': 0.5}, {'q_diag': [3.0, 1.0, 0.0, 0.2],
                                                            'r': 2.0}, {}]
    references = [JointStep(np.radians([75.0, 45.0]), t_step=0.1),
                  JointStep(np.radians([-30.0, 60.0])), JointStep(np.radians([10.0, 5.0]))]
    # A pulse no torque limit holds: the third arm's state overflows.
    pulses = [None, Disturbance((0.3, -0.2), 0.2, 0.1), Disturbance((1e308, 1e308), 0.3, 0.1)]
    controller, _ = make_batch_controller('lqr_paper', [NOMINAL] * 3, weights)
    batch = simulate_batch(arms, references, controller, 1.0, rates=RATES, x0=np.zeros(4),
                           tau_max=10.0, disturbance=pulses, trace=[0, 1])
    assert batch.errors[:2] == [None, None] and 'NonFiniteError' in batch.errors[2]
    assert np.all(np.isnan(batch.metrics['itae'][2]))
    for i in range(2):
        scalar_controller, _ = make_controller('lqr_paper', NOMINAL, **weights[i])
        scalar = simulate(arms[i], references[i], scalar_controller, 1.0, rates=RATES,
                          x0=np.zeros(4), tau_max=10.0, disturbance=pulses[i])
        np.testing.assert_allclose(batch.traces[i].x, scalar.x, rtol=0.0, atol=STATE_ATOL)
        after = scalar.t >= references[i].t_step
        offline = step_metrics_per_joint(scalar.t[after], scalar.q[after], scalar.q[after][0],
                                         references[i].q_target)
        for joint, values in offline.items():
            for key, value in values.items():
                np.testing.assert_allclose(batch.metrics['step'][joint][key][i], value,
                                           rtol=METRIC_RTOL, atol=1e-12, err_msg=key)
    # The scalar loop stops there too (math.cos of the overflowed angle).
    with pytest.raises(ValueError):
        simulate(arms[2], references[2], make_controller('lqr_paper', NOMINAL)[0], 1.0,
                 rates=RATES, x0=np.zeros(4), tau_max=10.0, disturbance=pulses[2])


def step_responses(count, samples, seed):
    """Return times (from 0.05 s) and second-order step responses per joint and run."""
    rng = np.random.default_rng(seed)
    t = 0.05 + np.arange(samples) * 0.002
    zeta = rng.uniform(0.2, 1.5, (2, count))
    wn = rng.uniform(3.0, 12.0, (2, count))
    tau = t[:, None, None] - 0.05
    damped = np.sqrt(np.abs(1.0 - zeta ** 2)) * wn
    under = 1.0 - np.exp(-zeta * wn * tau) * (np.cos(damped * tau) + zeta * wn / np.maximum(
        damped, 1e-9) * np.sin(damped * tau))
    over = 1.0 - np.exp(-wn * tau / (2.0 * zeta))
    z = np.where(zeta < 1.0, under, over)
    start = rng.uniform(-1.0, 1.0, (2, count))
    target = start + rng.choice([-1.0, 1.0], (2, count)) * rng.uniform(0.2, 1.5, (2, count))
    return t, start + z * (target - start), target


def test_online_step_and_tracking_metrics_equal_the_offline_definitions():
    """Under- and over-damped, rising and falling, some never settling within the record."""
    count, samples = 40, 700
    t, q, target = step_responses(count, samples, seed=2)
    # Half the runs see the step at 0.1 s: their metrics start from the sample there.
    t_step = np.where(np.arange(count) % 2 == 0, 0.0, 0.1)
    online = OnlineMetrics(count, tau_limit=[1.0, 1.0], step=(target, t_step))
    rng = np.random.default_rng(3)
    tau = rng.normal(0.0, 0.8, (samples, 2, count))
    q_ref = np.broadcast_to(target, (samples, 2, count))
    for k in range(samples):
        online.add(float(t[k]), q[k], q_ref[k], tau[k])
    result = online.result()
    settled = 0
    for i in range(count):
        offline = tracking_metrics(t, q[:, :, i], q_ref[:, :, i], tau[:, :, i])
        for key in ('rms_error_deg', 'max_error_deg', 'iae', 'itae', 'control_energy',
                    'peak_torque', 'rms_error_deg_overall', 'max_error_deg_overall'):
            np.testing.assert_allclose(result[key][i], offline[key], rtol=1e-12, err_msg=key)
        share = 100.0 * np.mean(np.any(np.abs(tau[:, :, i]) >= 1.0 - 1e-12, axis=1))
        assert result['saturation_pct'][i] == pytest.approx(share, rel=1e-12)
        after = t >= t_step[i]
        steps = step_metrics_per_joint(t[after], q[after][:, :, i], q[after][0, :, i],
                                       target[:, i])
        for joint, values in steps.items():
            for key, value in values.items():
                np.testing.assert_allclose(result['step'][joint][key][i], value, rtol=1e-12,
                                           atol=1e-12, err_msg=f'{joint} {key} run {i}')
            settled += np.isfinite(values['ts'])
    # The sample covers responses that settle, that do not, and that overshoot.
    assert 0 < settled < 2 * count
    assert np.any(result['step']['joint1']['overshoot_pct'] > 0.0)


def test_batched_gain_update_matches_warm_riccati_row_by_row():
    """Weights from the supervisor on random errors; rows updated in changing subsets."""
    tuner = paper_tuner()
    plain = make_controller('lqr_paper', NOMINAL)[0]
    a, b = plain.a, plain.b
    rng = np.random.default_rng(4)
    count = 12
    solvers = [WarmRiccati(a, b, [1.0, 1.0, 0.0, 0.0], 1.0) for _ in range(count)]
    batch = WarmRiccati.stack([WarmRiccati(a, b, [1.0, 1.0, 0.0, 0.0], 1.0)
                               for _ in range(count)])
    for update in range(20):
        rows = np.flatnonzero(rng.random(count) < 0.7)
        e, de = rng.uniform(-1.5, 1.5, len(rows)), rng.uniform(-2.5, 2.5, len(rows))
        q_diag, r = tuner.batch_weights(e, de)
        assert batch.solve(q_diag, r, rows) == {}
        for k, row in enumerate(rows):
            expected_q, expected_r = tuner.weights(e[k], de[k])
            # Exact: one compiled function computes both (core/fuzzy/mamdani.py).
            np.testing.assert_array_equal(np.append(q_diag[k], r[k]),
                                          np.append(expected_q, expected_r))
            solvers[row].solve(expected_q, expected_r)
            assert batch.iterations[row] == solvers[row].iterations
        # Bit for bit: the same compiled iteration runs each row, alone or in a stack.
        for row in range(count):
            np.testing.assert_array_equal(batch.gain[row], solvers[row].gain)


def test_each_rollout_may_have_a_rule_base_of_its_own():
    """Rollouts 0 and 2 on the paper's rule base, 1 on other output ranges: each = scalar."""
    base = yaml.safe_load(config_path('fuzzy.yaml').read_text())
    other = FuzzyTuner(parse_rule_base(rule_base_data(
        base, output_ranges={'q1': (5.0, 50.0), 'q3': (0.5, 2.0), 'r': (0.05, 0.2)})))
    paper = paper_tuner()
    tuners = [paper, other, paper]
    scenario, duration = get_scenario('quintic'), 0.6
    reference = scenario.reference(NOMINAL)
    arms, pulses, noise, seeds = rollout_inputs(3, seed=11)
    controller, _ = make_batch_controller('lqrfl_paper', [NOMINAL] * 3)
    batch = simulate_batch(arms, reference, controller, duration, rates=RATES, tuner=tuners,
                           tau_max=10.0, disturbance=pulses, noise_std=noise, seeds=seeds,
                           trace=range(3))
    for i, tuner in enumerate(tuners):
        scalar = simulate(arms[i], reference, make_controller('lqrfl_paper', NOMINAL)[0],
                          duration, rates=RATES, tuner=tuner, tau_max=10.0,
                          disturbance=pulses[i], noise_std=noise[i], seed=seeds[i])
        np.testing.assert_allclose(batch.traces[i].x, scalar.x, rtol=0.0, atol=STATE_ATOL)
        np.testing.assert_allclose(batch.traces[i].r, scalar.r, rtol=1e-12, atol=0.0)
    assert batch.traces[1].q_diag[:, 0].min() >= 5.0 > batch.traces[0].q_diag[:, 0].max()
    with pytest.raises(ShapeError, match='one per rollout'):
        simulate_batch(arms, reference, controller, duration, rates=RATES, tuner=tuners[:2])
