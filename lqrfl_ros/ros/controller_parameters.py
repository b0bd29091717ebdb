"""
The controller node's registry controller and that controller's options as ROS parameters.

``controller`` names any entry of ``core/control/registry.py``; ``''`` keeps the LQR design
that ``model`` and ``supervisor`` pick (``lqr_paper``, ``lqrfl_exact``, ...), so a node
started with ``-p model:=exact`` runs as it always has. The options are the
registry's (each entry declares its own, ``registry.Option``), one ROS parameter each
(:func:`controller_parameter_specs`), and :func:`controller_options` passes a controller
the ones it takes.
"""

from lqrfl_ros.core.arm.linear_models import check_model_name, MODELS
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


def _option_specs():
    """
    Return ``{name: ParameterSpec}``: a ROS parameter per registry option that has a default.

    An option without one (``sample_period``, which the node sets from ``control_rate``;
    the explicit gains ``kp``, ``kd``, for which ``wn`` and ``zeta`` stand) is not a
    parameter. One name means one option whichever controller takes it.
    """
    options = {}
    for entry in REGISTRY.values():
        for option in entry.parameters:
            if options.setdefault(option.name, option) != option:
                raise TypeError(f'registry option {option.name!r} is declared twice, '
                                'differently: one name, one option')
    return {name: ParameterSpec(name, option.default, option.description, lo=option.lo,
                                hi=option.hi)
            for name, option in options.items() if option.default is not None}


OPTION_SPECS = _option_specs()


def controller_parameter_specs():
    """Return ``controller``, the choice of ``''`` and every registry option as ParameterSpecs."""
    return [CONTROLLER_SPEC, *CHOICE_SPECS, *OPTION_SPECS.values()]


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
    options = entry.parameter_options({name: values[name] for name in entry.options
                                       if name in OPTION_SPECS})
    if 'sample_period' in entry.options:
        options['sample_period'] = 1.0 / values['control_rate']
    return options
