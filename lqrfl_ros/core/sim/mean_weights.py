"""
The time-average LQR weights of a supervised run: what ``lqr_flmean`` is designed with.

The supervisor holds its weights between updates, and the control samples are equally
spaced, so the mean over the control samples of a run is the time average of the weights
the controller used.
"""

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.control.registry import get_controller, make_controller
from lqrfl_ros.core.sim.simulation import Rates, simulate_scenario
import numpy as np


def mean_weights(result):
    """Return ``{'q_diag': [4 floats], 'r': float}``, the time average over a SimResult."""
    q_diag, r = np.asarray(result.q_diag, dtype=float), np.asarray(result.r, dtype=float)
    if not len(r) or not (np.isfinite(q_diag).all() and np.isfinite(r).all()):
        raise ValueError('the run has no weights to average: give the SimResult of a '
                         'tunable controller (LQR or LQR-FL)')
    return {'q_diag': q_diag.mean(axis=0).tolist(), 'r': float(r.mean())}


def scenario_mean_weights(name, scenario, model_params=None, rates=Rates(), tau_max=None,
                          seed=0, **options):
    """
    Return the weights ``lqr_flmean``-style controller ``name`` uses in ``scenario``.

    The supervised twin (``ControllerEntry.weights_of``) runs the scenario on the model
    arm (with the scenario's own arm terms, ``Scenario.arm_params``) with the same rates,
    torque limit, noise seed and ``options`` (feedforward, ...).
    """
    twin = get_controller(name).weights_of
    if twin is None:
        raise ValueError(f'controller {name!r} takes no mean weights (it has no supervised '
                         'twin)')
    design = scenario.arm_params(model_params if model_params is not None else ArmParams())
    controller, tuner = make_controller(twin, design, **options)
    return mean_weights(simulate_scenario(scenario, controller, tuner=tuner,
                                          model_params=model_params, rates=rates,
                                          tau_max=tau_max, seed=seed))


def with_mean_weights(name, options, scenario, **run):
    """Return ``options`` with the mean weights added if ``name`` takes them, else as is."""
    if get_controller(name).weights_of is None:
        return dict(options)
    return {**options, **scenario_mean_weights(name, scenario, **run, **options)}
