"""
The controller node's registry controller and that controller's options as ROS parameters.

``controller`` names any entry of ``core/control/registry.py``; ``''`` keeps the LQR design
that ``model`` and ``supervisor`` pick (``lqr_paper``, ``lqrfl_exact``, ...), so a node
started with ``-p model:=exact`` runs as it always has. The options every registry
controller takes are declared once each (:func:`controller_parameter_specs`), and
:func:`controller_options` passes a controller the ones it takes.
"""

from lqrfl_ros.core.arm.linear_models import check_model_name, MODELS
from lqrfl_ros.core.control.baselines import DEFAULT_WN, DEFAULT_ZETA
from lqrfl_ros.core.control.lqr import NOMINAL_Q_DIAG, NOMINAL_R
from lqrfl_ros.core.control.registry import (CONTROLLER_NAMES, get_controller, lqr_name,
                                             REGISTRY)
from lqrfl_ros.ros.parameters import ParameterSpec

CONTROLLER_SPEC = ParameterSpec(
    'controller', '', f'the registry controller this node runs, one of {list(CONTROLLER_NAMES)}'
    " (doc/usage.md); '' = the LQR design of model and supervisor", read_only=True)
# Which controller '' runs; with a controller named, a value other than the default
# must agree with that controller.
CHOICE_SPECS = (
    ParameterSpec('model', 'paper', f"controller '': linear model for the LQR design, one of "
                  f'{MODELS}'),
    ParameterSpec('supervisor', True, "controller '': take the weights from the fuzzy "
                  'supervisor on lqr_weights (LQR-FL); false: q_diag and r only (plain LQR)',
                  read_only=True),
)
# One ROS parameter per registry option, in the registry's own terms.
OPTION_SPECS = {spec.name: spec for spec in (
    ParameterSpec('q_diag', list(NOMINAL_Q_DIAG), 'LQR designs: diagonal of Q = diag(q1..q4), '
                  'each >= 0; the weights in force until the supervisor sends others',
                  lo=0.0, hi=1e6),
    ParameterSpec('r', NOMINAL_R, 'LQR designs: R = r I (> 0)', lo=1e-9, hi=1e6),
    ParameterSpec('feedforward', False, 'LQR designs: add M(q_ref) ddq_ref + V dq_ref; the '
                  'reference then comes with ddq_ref on desired_trajectory_point'),
    ParameterSpec('relinearize_period', 0.01, "LQR on the 'exact' model: re-linearization "
                  'period (s)', lo=1e-4, hi=1e3),
    ParameterSpec('wn', DEFAULT_WN, 'pd, computed_torque: natural frequency (rad/s) of the '
                  'critically damped error response the gains are designed for', lo=1e-3,
                  hi=1e4),
    ParameterSpec('zeta', DEFAULT_ZETA, 'pd, computed_torque: damping ratio of that response',
                  lo=1e-3, hi=100.0),
)}
# Registry options that are not parameters of their own: the node sets sample_period from
# control_rate; explicit gains kp, kd have no default a parameter could hold (wn and zeta
# give the gains).
NOT_PARAMETERS = ('sample_period', 'kp', 'kd')


def controller_parameter_specs():
    """Return ``controller``, the choice of ``''`` and every registry option as ParameterSpecs."""
    options = {name for entry in REGISTRY.values() for name in entry.options}
    undeclared = sorted(options - set(OPTION_SPECS) - set(NOT_PARAMETERS))
    if undeclared:
        raise TypeError(f'registry options {undeclared} have no ROS parameter: add them to '
                        'OPTION_SPECS or NOT_PARAMETERS')
    return [CONTROLLER_SPEC, *CHOICE_SPECS,
            *(spec for name, spec in OPTION_SPECS.items() if name in options)]


def hosted_controller(values):
    """
    Return the registry entry that the parameter ``values`` choose.

    :raises ValueError: for an unknown name, or ``model`` / ``supervisor`` set to other
        than the default and the named controller's own.
    """
    name = values['controller']
    if not name:
        return get_controller(lqr_name(values['supervisor'], check_model_name(values['model'])))
    entry = get_controller(name)
    own = {'model': entry.model, 'supervisor': entry.supervised}
    clash = {spec.name: values[spec.name] for spec in CHOICE_SPECS
             if values[spec.name] not in (spec.default, own[spec.name])}
    if clash:
        raise ValueError(f'{clash} contradicts controller {name!r} (model {entry.model!r}, '
                         f'supervisor {entry.supervised}): leave them out, the name decides')
    return entry


def controller_options(entry, values):
    """Return the ``make_controller`` options of ``entry`` from the parameter ``values``."""
    options = {name: values[name] for name in entry.options if name in OPTION_SPECS}
    if 'sample_period' in entry.options:
        options['sample_period'] = 1.0 / values['control_rate']
    return options
