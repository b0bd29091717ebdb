"""The supervisor's two costs: fuzzy inference and the gain update after new weights."""

import control
from lqrfl_ros.bench.fuzzy_reference import paper_reference
from lqrfl_ros.bench.timing import median_seconds
from lqrfl_ros.core.arm.linear_models import paper_model
from lqrfl_ros.core.control.riccati import check_weights, lqr_gain, WarmRiccati, weight_matrices
from lqrfl_ros.core.fuzzy.inference import paper_tuner
import numpy as np


def _inputs(count, seed):
    # Distinct inputs each call: ControlSystemSimulation caches a repeated input.
    rng = np.random.default_rng(seed)
    return list(zip(rng.uniform(-1.5, 1.5, count), rng.uniform(-2.5, 2.5, count)))


def fuzzy_speedup(fast_calls=5000, reference_calls=60, seed=1):
    """
    Return fast-path and scikit-fuzzy medians (s/call), their ratio and max deviation.

    ``reference_calls`` scikit-fuzzy calls are timed, one input each; the deviation is the
    largest over those inputs.
    """
    fast, reference = paper_tuner(), paper_reference()
    fast_median = median_seconds(fast.weights, _inputs(fast_calls, seed))
    reference_inputs = _inputs(reference_calls, seed + 1)
    reference_median = median_seconds(reference.weights, reference_inputs)
    fast_weights = [np.append(*fast.weights(e, de)) for e, de in reference_inputs]
    reference_weights = np.column_stack(reference.weights_many(*np.transpose(reference_inputs)))
    deviation = np.abs(np.array(fast_weights) - reference_weights).max()
    return {'fast_us': fast_median * 1e6, 'skfuzzy_ms': reference_median * 1e3,
            'speedup': reference_median / fast_median, 'max_abs_difference': float(deviation)}


def gain_update(q_diags, rs):
    """
    Return the warm-started gain update's median (ms) beside ``control.lqr``'s.

    ``q_diags``, ``rs``: a weight sequence as the supervisor produces it (the Table 4
    LQR-FL run), so the warm start sees realistic step-to-step changes.
    """
    a, b = paper_model()
    sequence = [check_weights(q_diag, r) for q_diag, r in zip(q_diags, rs)]
    solver = WarmRiccati(a, b, *sequence[0])
    warm = median_seconds(solver.solve, sequence)
    matrices = [weight_matrices(q_diag, r) for q_diag, r in sequence[::20]]
    full = median_seconds(lambda q, r: control.lqr(a, b, q, r), matrices)
    errors = []
    for q_diag, r in sequence[::100]:
        exact = lqr_gain(a, b, *weight_matrices(q_diag, r))[0]
        errors.append(np.abs(solver.solve(q_diag, r)[0] - exact).max() / np.abs(exact).max())
    return {'warm_ms': warm * 1e3, 'control_lqr_ms': full * 1e3, 'speedup': full / warm,
            'max_relative_error': float(max(errors)),
            'method': 'warm-started Newton-Kleinman (10x10 symmetric Lyapunov solve per step)'}
