"""The controller node's choice of registry controller and its options (no ROS needed)."""

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.control.registry import CONTROLLER_NAMES, get_controller, make_controller
from lqrfl_ros.ros.controller_parameters import (controller_options, controller_parameter_specs,
                                                 hosted_controller)
from numpy.testing import assert_array_equal
import pytest


def defaults(**values):
    """Return the default value of every controller parameter, then ``values``."""
    result = {spec.name: spec.default for spec in controller_parameter_specs()}
    result['control_rate'] = 1000.0
    result.update(values)
    return result


def test_no_controller_named_is_the_lqr_design_of_model_and_supervisor():
    for model in ('paper', 'exact'):
        for supervisor, prefix in ((True, 'lqrfl'), (False, 'lqr')):
            entry = hosted_controller(defaults(model=model, supervisor=supervisor))
            assert entry.name == f'{prefix}_{model}'
    with pytest.raises(ValueError, match='model must be one of'):
        hosted_controller(defaults(model='nonsense'))


def test_a_named_controller_refuses_a_model_or_supervisor_of_another():
    for name in CONTROLLER_NAMES:
        entry = get_controller(name)
        assert hosted_controller(defaults(controller=name)) is entry
        # Its own values, said again, are no contradiction.
        own = {'supervisor': entry.supervised, **({'model': entry.model} if entry.model else {})}
        assert hosted_controller(defaults(controller=name, **own)) is entry
    for values in ({'controller': 'lqr_paper', 'model': 'exact'},
                   {'controller': 'pd', 'model': 'exact'},
                   {'controller': 'lqrfl_paper', 'supervisor': False}):
        with pytest.raises(ValueError, match='contradicts controller'):
            hosted_controller(defaults(**values))
    with pytest.raises(ValueError, match='unknown controller'):
        hosted_controller(defaults(controller='lqr'))


def test_the_options_are_those_each_controller_takes():
    assert controller_options(get_controller('pd'), defaults()).keys() == {'wn', 'zeta'}
    paper = controller_options(get_controller('lqr_paper'), defaults(control_rate=500.0))
    assert paper.keys() == {'feedforward', 'q_diag', 'r', 'sample_period',
                            'gravity_compensation', 'friction_feedforward'}
    assert {'qi', 'torque_limit'} <= controller_options(get_controller('lqrfl_lqi_exact'),
                                                        defaults()).keys()
    assert paper['sample_period'] == 1.0 / 500.0
    assert 'relinearize_period' in controller_options(get_controller('lqrfl_exact'), defaults())
    # Every option a registry entry takes is a parameter with the registry's default and
    # range, but those without a default: sample_period (from control_rate), kp and kd.
    specs = {spec.name: spec for spec in controller_parameter_specs()}
    for name in CONTROLLER_NAMES:
        for option in get_controller(name).parameters:
            if option.default is None:
                assert option.name in ('sample_period', 'kp', 'kd') and option.name not in specs
            else:
                spec = specs[option.name]
                assert (spec.default, spec.lo, spec.hi) == (option.default, option.lo,
                                                            option.hi), option.name


@pytest.mark.parametrize('name', CONTROLLER_NAMES)
def test_the_parameter_defaults_build_the_registry_defaults(name):
    # What makes the suite equal the offline loop: the node, given no option, builds the
    # controller the registry builds without options (lqr_flmean: given its weights).
    weights = {'q_diag': [2.0, 1.0, 0.5, 0.25], 'r': 0.5}
    entry = get_controller(name)
    values = defaults(controller=name, **(weights if entry.weights_of else {}))
    node_side = make_controller(name, ArmParams(), **controller_options(entry, values))[0]
    offline = make_controller(name, ArmParams(), **(weights if entry.weights_of else {}))[0]
    assert_array_equal(node_side.gain, offline.gain)
    assert node_side.uses_acceleration == offline.uses_acceleration
