"""The arm as it is built: gravity, friction and armature in the model and its linearization."""

import math

from lqrfl_ros.core.arm.dynamics import (ArmParams, array_tanh, batch_passive_constants,
                                         BUILT_FIELDS, check_physics_step, friction_step_bound,
                                         friction_step_bounds,
                                         friction_torques, gravity_torques, inverse_dynamics,
                                         kinetic_energy, make_batch_stepper, make_stepper,
                                         mass_matrix, potential_energy, state_derivative)
from lqrfl_ros.core.arm.linear_models import batch_exact_model, exact_model
import numpy as np
from numpy.testing import assert_allclose
import pytest

# A small geared arm of the paper's size, standing up (the values of config/scenarios.yaml's
# real-motors arm are of this order).
BUILT = ArmParams(gravity=9.81, b1=0.05, b2=0.03, fc1=0.04, fc2=0.02, fc_speed=0.05,
                  ir1=2e-5, ir2=1e-5, gear1=50.0, gear2=30.0)
LINEAR = ArmParams(gravity=9.81, b1=0.05, b2=0.03, ir1=2e-5, ir2=1e-5, gear1=50.0, gear2=30.0)
RNG = np.random.default_rng(11)
POINTS = [(RNG.uniform(-np.pi, np.pi, 2), RNG.uniform(-3, 3, 2), RNG.uniform(-5, 5, 2))
          for _ in range(6)]


def test_the_armature_is_the_rotor_inertia_through_the_gear_on_the_diagonal():
    rigid = mass_matrix(ArmParams(gravity=9.81), [0.2, 0.9])
    assert_allclose(mass_matrix(LINEAR, [0.2, 0.9]) - rigid,
                    np.diag([2e-5 * 50.0 ** 2, 1e-5 * 30.0 ** 2]), rtol=0, atol=1e-15)


def test_gravity_torques_are_the_gradient_of_the_potential_energy():
    for q, _, _ in POINTS:
        eps = 1e-6
        grad = [(potential_energy(BUILT, q + d) - potential_energy(BUILT, q - d)) / (2 * eps)
                for d in np.eye(2) * eps]
        assert_allclose(gravity_torques(BUILT, q), grad, rtol=0, atol=1e-8)


def test_gravity_by_hand_with_the_arm_along_x():
    # q = 0: both links along x, the full lever arms: (m1 r1 + m2 l1 + m2 r2) g and m2 r2 g.
    g1 = (0.53 * 0.13 + 0.33 * 0.26 + 0.33 * 0.19) * 9.81
    assert_allclose(gravity_torques(BUILT, [0.0, 0.0]), [g1, 0.33 * 0.19 * 9.81], atol=1e-15)
    assert_allclose(gravity_torques(BUILT, [np.pi / 2, 0.0]), [0.0, 0.0], atol=1e-15)


def test_the_smooth_coulomb_law_its_slope_and_its_limit():
    assert_allclose(friction_torques(BUILT, [0.05, -0.05]),
                    [0.05 * 0.05 + 0.04 * math.tanh(1.0), -0.03 * 0.05 - 0.02 * math.tanh(1.0)],
                    atol=1e-16)
    # Far from rest it is viscous plus fc; at rest its slope is b + fc / fc_speed.
    assert_allclose(friction_torques(BUILT, [10.0, 10.0]), [0.54, 0.32], atol=1e-15)
    eps = 1e-7
    slope = (friction_torques(BUILT, [eps, eps]) - friction_torques(BUILT, [-eps, -eps])) / (
        2 * eps)
    assert_allclose(slope, [0.05 + 0.04 / 0.05, 0.03 + 0.02 / 0.05], rtol=1e-9)


@pytest.mark.parametrize('q, dq, ddq', POINTS)
def test_the_exact_model_with_gravity_friction_and_armature_matches_finite_differences(
        q, dq, ddq):
    tau0 = (inverse_dynamics(LINEAR, q, dq, ddq) + gravity_torques(LINEAR, q)
            + friction_torques(LINEAR, dq))
    x0, eps = np.concatenate([q, dq]), 1e-6
    a_fd = np.column_stack([(state_derivative(LINEAR, x0 + d, tau0)
                             - state_derivative(LINEAR, x0 - d, tau0)) / (2 * eps)
                            for d in np.eye(4) * eps])
    b_fd = np.column_stack([(state_derivative(LINEAR, x0, tau0 + d)
                             - state_derivative(LINEAR, x0, tau0 - d)) / (2 * eps)
                            for d in np.eye(2) * eps])
    # The operating point is an equilibrium of the torque: f(x0, tau0) = [dq, ddq].
    assert_allclose(state_derivative(LINEAR, x0, tau0), np.concatenate([dq, ddq]), atol=1e-12)
    a, b = exact_model(LINEAR, q, dq, ddq)
    assert_allclose(a, a_fd, rtol=0, atol=1e-7)
    assert_allclose(b, b_fd, rtol=0, atol=1e-7)
    assert np.any(a[2:, 0] != 0.0)


def test_the_batched_exact_model_is_the_scalar_one_arm_by_arm():
    arms = [LINEAR, ArmParams(), ArmParams(gravity=3.0, b2=0.2)]
    from lqrfl_ros.core.arm.dynamics import batch_inertia_constants
    q = np.array([p[0] for p in POINTS[:3]]).T
    dq = np.array([p[1] for p in POINTS[:3]]).T
    ddq = np.array([p[2] for p in POINTS[:3]]).T
    a, b = batch_exact_model(batch_inertia_constants(arms), q[1], dq[0], dq[1], ddq[0],
                             ddq[1], q1=q[0], passive=batch_passive_constants(arms))
    for k, arm in enumerate(arms):
        a_k, b_k = exact_model(arm, q[:, k], dq[:, k], ddq[:, k])
        assert_allclose(a[k], a_k, rtol=1e-15, atol=1e-15)
        assert_allclose(b[k], b_k, rtol=1e-15, atol=1e-15)


def test_rk4_keeps_the_total_energy_of_the_frictionless_vertical_arm():
    arm = ArmParams(gravity=9.81, ir1=2e-5, gear1=50.0)
    step, x = make_stepper(arm, 1e-3), [0.4, -1.0, 2.0, -1.0]

    def energy(x):
        return kinetic_energy(arm, x) + potential_energy(arm, x[:2])
    start = energy(x)
    for _ in range(10000):
        x = step(x, [0.0, 0.0])
    # RK4's drift is O(dt^4) per unit time: over 10 s of a swinging arm it stays < 1e-8 J
    # against about 1 J of energy.
    assert abs(energy(x) - start) < 1e-8


def test_friction_only_takes_energy_out():
    step, x = make_stepper(BUILT, 1e-3), [0.4, -1.0, 2.0, -1.0]

    def energy(x):
        return kinetic_energy(BUILT, x) + potential_energy(BUILT, x[:2])
    previous = energy(x)
    for _ in range(3000):
        x = step(x, [0.0, 0.0])
        now = energy(x)
        # RK4's own error is far below what the friction takes in a step (>= 1e-9 J here
        # while the arm moves).
        assert now <= previous + 1e-12
        previous = now


def test_the_paper_arm_runs_the_same_operations_as_before():
    # Without the built terms the stepper is Eq. 9 alone: zero armature adds exact zeros.
    x, tau = [0.3, 0.2, 1.0, -2.0], [0.4, -0.1]
    plain, same = make_stepper(ArmParams(), 1e-3), make_stepper(ArmParams(gear1=7.0), 1e-3)
    assert plain(x, tau) == same(x, tau)


def test_the_batched_stepper_is_the_scalar_one_with_the_built_terms():
    arms = [BUILT, ArmParams(), LINEAR]
    batch = make_batch_stepper(arms, 1e-3)
    states = np.array([[0.3, -0.2, 1.0, 0.5], [1.0, 2.0, -0.5, 0.1], [-0.4, 0.3, 0.0, 0.02]])
    torques = np.array([[0.2, -0.3], [0.0, 0.0], [1.0, 0.4]])
    x = list(states.T)
    for _ in range(200):
        x = batch(x, list(torques.T))
    for k, arm in enumerate(arms):
        step, y = make_stepper(arm, 1e-3), states[k].tolist()
        for _ in range(200):
            y = step(y, torques[k].tolist())
        assert_allclose([xi[k] for xi in x], y, rtol=0, atol=1e-12)


def test_the_stiffest_friction_rk4_takes_stays_bounded_and_one_beyond_is_refused():
    arm = ArmParams(fc1=0.5, fc2=0.5, fc_speed=0.01)
    bound = friction_step_bound(arm)
    # At the bound the friction's fastest mode is damped by RK4 (its amplification factor
    # at -2 is 1/3): from a kick the arm comes to rest without oscillating up.
    step, x = make_stepper(arm, bound), [0.0, 0.0, 0.05, -0.05]
    rates = []
    for _ in range(2000):
        x = step(x, [0.0, 0.0])
        rates.append(max(abs(x[2]), abs(x[3])))
    assert max(rates) <= 0.05 + 1e-12
    assert rates[-1] < 1e-6
    with pytest.raises(ValueError, match='too stiff for RK4 at a physics step'):
        check_physics_step(arm, 1.01 * bound)
    with pytest.raises(ValueError, match='raise the physics rate above'):
        make_batch_stepper([ArmParams(), arm], 1.01 * bound)
    assert friction_step_bound(ArmParams()) == math.inf


def test_the_step_bounds_of_a_batch_are_each_arms_own():
    arms = [ArmParams(), BUILT, ArmParams(b2=0.3), ArmParams(), ArmParams(fc1=0.5, fc_speed=0.01)]
    bounds = friction_step_bounds(arms)
    assert bounds.tolist() == [friction_step_bound(arm) for arm in arms]
    assert bounds[0] == bounds[3] == math.inf and np.all(np.isfinite(bounds[[1, 2, 4]]))
    with pytest.raises(ValueError, match='b \\+ fc / fc_speed = 50, 0 N m s/rad'):
        make_batch_stepper(arms, 1.01 * bounds[4])


@pytest.mark.parametrize('arms, absent', [
    ([ArmParams(gravity=9.81), ArmParams(gravity=9.81, m1=0.6)], [2, 3, 4, 5]),
    ([ArmParams(b1=0.1), ArmParams(fc2=0.05)], [0, 1]), ([LINEAR, BUILT], [])])
def test_a_term_zero_on_every_arm_is_left_out_and_changes_no_bit(arms, absent):
    from lqrfl_ros.core.arm.dynamics import passive_torques
    passive = batch_passive_constants(arms)
    assert [k for k in range(6) if passive[k] is None] == absent
    every = tuple(np.zeros(len(arms)) if value is None else value for value in passive)
    q1, q2, dq1, dq2 = RNG.normal(0.0, 2.0, (4, len(arms)))
    for ours, full in zip(passive_torques(passive, q1, q2, dq1, dq2, np.cos, np.tanh),
                          passive_torques(every, q1, q2, dq1, dq2, np.cos, np.tanh)):
        assert np.array_equal(ours, full)


def test_the_batched_coulomb_laws_tanh_is_maths_to_rounding():
    # (1 - e) / (1 + e) with e = exp(-2 |x|) rounds 1 - e by up to one ulp of 1 (2.2e-16);
    # everywhere else the error is relative, below that near |tanh| = 1.
    x = np.concatenate([RNG.normal(0.0, 1.0, 20000), RNG.normal(0.0, 1e-3, 20000),
                        RNG.normal(0.0, 30.0, 2000), [0.0, 1e-300, 20.0, 400.0, 1e300, np.inf]])
    x = np.concatenate([x, -x])
    with np.errstate(over='raise', invalid='raise', divide='raise'):
        ours = array_tanh(x)
    assert_allclose(ours, [math.tanh(v) for v in x.tolist()], rtol=0, atol=3e-16)
    assert np.array_equal(np.signbit(ours), np.signbit(x))
    assert np.isnan(array_tanh(np.array([np.nan]))).all()


@pytest.mark.parametrize('name', BUILT_FIELDS)
def test_a_negative_built_term_is_refused_with_its_name(name):
    with pytest.raises(ValueError, match=f'ArmParams.{name} must be >= 0'):
        ArmParams(**{name: -0.1})


@pytest.mark.parametrize('name', ['gear1', 'gear2', 'fc_speed'])
def test_gears_and_the_coulomb_speed_must_be_positive(name):
    with pytest.raises(ValueError, match=f'ArmParams.{name} must be > 0'):
        ArmParams(**{name: 0.0})


@pytest.mark.parametrize('scenario_name', ['vertical', 'real_motors'])
def test_the_paper_designs_cannot_hold_the_vertical_arm(scenario_name):
    # No gravity term and no integral action: gravity pulls the arm far off the step's
    # target (doc/arm_model.md, "Scenarios"), where the horizontal arm reaches it.
    from lqrfl_ros.core.control.registry import make_controller
    from lqrfl_ros.core.sim.scenarios import get_scenario
    from lqrfl_ros.core.sim.simulation import simulate_scenario
    scenario = get_scenario(scenario_name)
    for name in ('lqr_paper', 'lqrfl_paper'):
        control, tuner = make_controller(name, scenario.arm_params(ArmParams()))
        result = simulate_scenario(scenario, control, tuner, tau_max=10.0)
        assert np.degrees(abs(result.q[-1, 0] - np.radians(75.0))) > 30.0


@pytest.mark.parametrize('arm', [ArmParams(fc1=0.5, fc2=0.5, fc_speed=0.01), BUILT,
                                 ArmParams(b2=0.3), ArmParams(b1=2.0, ir1=1e-3, gear1=3.0)])
def test_the_step_bound_is_that_of_numpys_eigenvalues_over_the_elbow_angle(arm):
    damping = np.diag([arm.b1 + arm.fc1 / arm.fc_speed, arm.b2 + arm.fc2 / arm.fc_speed])
    fastest = max(float(np.max(np.linalg.eigvals(np.linalg.solve(
        mass_matrix(arm, [0.0, q2]), damping)).real)) for q2 in np.radians(np.arange(181)))
    assert friction_step_bound(arm) == pytest.approx(2.0 / fastest, rel=1e-12)
