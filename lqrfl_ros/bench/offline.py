"""
Offline speed: the Table 4 LQR-FL run at 1 kHz against a straightforward implementation.

The reference loop is what one would write first: ``solve_ivp`` over each control period,
scikit-fuzzy's ControlSystemSimulation and ``control.lqr`` on every step. It is too slow to
run for 10 s in a benchmark, so it runs a shorter horizon and is compared per step.
"""

import control
from lqrfl_ros.analysis.reproduction import DURATION, step_reference
from lqrfl_ros.bench.fuzzy_reference import paper_reference
from lqrfl_ros.bench.timing import wall_seconds
from lqrfl_ros.core.arm.dynamics import ArmParams, state_derivative
from lqrfl_ros.core.arm.linear_models import paper_model
from lqrfl_ros.core.control.registry import make_controller
from lqrfl_ros.core.sim.simulation import Rates, simulate
import numpy as np
from scipy.integrate import solve_ivp

# Supervisor and gain update at the control rate, as the performance target asks.
RATES = Rates(physics=1000.0, control=1000.0, supervisor=1000.0)


def fast_run(repeats=5):
    """Return the best wall time of the 10 s Table 4 LQR-FL run and that run's result."""
    best, result = np.inf, None
    for _ in range(repeats):
        controller, tuner = make_controller('lqrfl_paper', ArmParams())
        run, wall = wall_seconds(lambda: simulate(
            ArmParams(), step_reference(), controller, DURATION, rates=RATES, tuner=tuner,
            x0=np.zeros(4)))
        if wall < best:
            best, result = wall, run
    return best, result


def reference_run(duration):
    """Return ``(wall seconds, final state)`` of the straightforward loop over ``duration``."""
    params, (a, b) = ArmParams(), paper_model()
    tuner, reference = paper_reference(), step_reference()
    x, dt = np.zeros(4), 1.0 / RATES.control

    def loop():
        state = x
        for k in range(int(round(duration * RATES.control))):
            q_ref, dq_ref, _ = reference.sample(k * dt)
            e, de = q_ref - state[:2], dq_ref - state[2:]
            joint = int(abs(e[1]) > abs(e[0]))
            q_diag, r = tuner.weights(e[joint], de[joint])
            gain = control.lqr(a, b, np.diag(q_diag), r * np.eye(2))[0]
            tau = -gain @ (state - np.concatenate([q_ref, dq_ref]))
            state = solve_ivp(lambda t, y: state_derivative(params, y, tau), (0.0, dt), state,
                              rtol=1e-9, atol=1e-12).y[:, -1]
        return state
    final, wall = wall_seconds(loop)
    return wall, final


def offline_speed(reference_horizon=0.3, repeats=5):
    """
    Return the realtime factor, the per-step speed-up and the two runs' agreement.

    The fast loop's wall time is the best of ``repeats`` runs.
    """
    wall, result = fast_run(repeats)
    reference_wall, reference_final = reference_run(reference_horizon)
    steps = int(round(reference_horizon * RATES.control))
    per_step_fast = wall / (len(result.t))
    per_step_reference = reference_wall / steps
    return {'wall_s': wall, 'realtime_factor': DURATION / wall,
            'reference_ms_per_step': per_step_reference * 1e3,
            'fast_us_per_step': per_step_fast * 1e6,
            'speedup_vs_reference': per_step_reference / per_step_fast,
            'reference_horizon_s': reference_horizon,
            'agreement_rad': float(np.abs(result.x[steps] - reference_final).max()),
            'result': result}
