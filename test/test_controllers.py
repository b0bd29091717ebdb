"""One class per controller for one loop or N, and what its registry entry declares."""

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.control.baselines import ComputedTorque, JointPD
from lqrfl_ros.core.control.controller import StackError
from lqrfl_ros.core.control.lqr import LqrController
from lqrfl_ros.core.control.registry import (CONTROLLER_NAMES, get_controller,
                                             make_batch_controller, make_controller)
from lqrfl_ros.core.reference.generators import JointStep
from lqrfl_ros.core.sim.batch import simulate_batch
from lqrfl_ros.core.sim.simulation import Rates, simulate
from lqrfl_ros.tuning.config import load_tuning
from lqrfl_ros.tuning.space import candidate, search_space
import numpy as np
import pytest

NOMINAL = ArmParams()
# The N-loop path runs the one-loop law on arrays; numpy's cos and sin (computed torque,
# the exact model, the feedforward) may differ from libm's in the last bit.
TORQUE_RTOL = 1e-12
MEAN_WEIGHTS = {'q_diag': [1.1, 1.0, 0.2, 0.3], 'r': 0.9}


def _weights(name):
    return MEAN_WEIGHTS if get_controller(name).weights_of else {}


def _arms(count, seed):
    rng = np.random.default_rng(seed)
    return [ArmParams(**{key: value * rng.uniform(0.8, 1.2)
                         for key, value in NOMINAL.as_dict().items()}) for _ in range(count)]


@pytest.mark.parametrize('name', CONTROLLER_NAMES)
@pytest.mark.parametrize('feedforward', [False, True])
def test_a_stack_of_n_loops_is_the_class_of_one_giving_each_loops_torque(name, feedforward):
    """Three loops designed on three arms, random states and references, two instants."""
    entry = get_controller(name)
    if feedforward and 'feedforward' not in entry.options:
        pytest.skip(f'{name} has no feedforward')
    options = dict(_weights(name), **({'feedforward': True} if feedforward else {}))
    arms = _arms(3, seed=1)
    stack, _ = make_batch_controller(name, arms, options)
    loops = [make_controller(name, arm, **options)[0] for arm in arms]
    assert type(stack) is entry.controller is type(loops[0])
    assert stack.batched and stack.count == 3 and not loops[0].batched
    rng = np.random.default_rng(2)
    for t in (0.0, 0.5):
        x = rng.normal(0.0, 0.5, (4, 3))
        q_ref, dq_ref, ddq_ref = (rng.normal(0.0, 0.5, (2, 3)) for _ in range(3))
        tau = stack.torque(t, x, q_ref, dq_ref, ddq_ref)
        assert tau.shape == (2, 3)
        for i, loop in enumerate(loops):
            np.testing.assert_allclose(tau[:, i], loop.torque(t, x[:, i], q_ref[:, i],
                                                              dq_ref[:, i], ddq_ref[:, i]),
                                       rtol=TORQUE_RTOL, atol=1e-12)
    np.testing.assert_allclose(stack.gain, [loop.gain for loop in loops], rtol=1e-12,
                               atol=1e-12)


def test_a_stack_refuses_mixed_classes_and_options():
    pd = JointPD.from_bandwidth(NOMINAL)
    with pytest.raises(StackError, match='JointPD stack cannot hold a ComputedTorque'):
        JointPD.stack([pd, ComputedTorque(NOMINAL)])
    with pytest.raises(StackError, match='same feedforward'):
        LqrController.stack([LqrController(), LqrController(feedforward=True)])
    with pytest.raises(StackError, match='sample_period'):
        LqrController.stack([LqrController(sample_period=1e-3)])
    with pytest.raises(StackError, match='at least one'):
        JointPD.stack([])


def test_the_batched_loop_takes_n_loops_and_the_one_loop_simulate_runs_one():
    one, _ = make_controller('pd', NOMINAL)
    with pytest.raises(TypeError, match='runs one loop'):
        simulate_batch([NOMINAL], JointStep([0.1, 0.1]), one, 0.01)
    stack, _ = make_batch_controller('pd', [NOMINAL])
    with pytest.raises(TypeError, match='runs 1 loops; simulate runs one'):
        simulate(NOMINAL, JointStep([0.1, 0.1]), stack, 0.01, rates=Rates())


@pytest.mark.parametrize('name', CONTROLLER_NAMES)
def test_the_declared_options_are_in_range_and_their_defaults_are_the_controllers(name):
    """Building with every declared default (unset ones left out) = building without."""
    entry = get_controller(name)
    assert tuple(option.name for option in entry.parameters) == entry.options
    for option in entry.parameters:
        assert option.kind in ('bool', 'double', 'double_array') and option.description
        if option.default is None or option.kind == 'bool':
            continue
        values = np.atleast_1d(option.default)
        assert option.kind != 'double_array' or len(values) == option.size
        assert np.all(values >= option.lo) and np.all(values <= option.hi), option.name
    defaults = dict({option.name: option.default for option in entry.parameters}, kp=[])
    options = entry.parameter_options(defaults)
    assert 'kp' not in options and 'kd' not in options
    declared, _ = make_controller(name, NOMINAL, **options)
    plain, _ = make_controller(name, NOMINAL, **_weights(name))
    if entry.weights_of:
        plain, _ = make_controller(name, NOMINAL, **{key: defaults[key] for key in
                                                     ('q_diag', 'r')})
    x, q_ref = np.array([0.1, -0.2, 0.3, 0.0]), np.array([0.5, 0.4])
    np.testing.assert_array_equal(declared.torque(0.0, x, q_ref, np.zeros(2), np.zeros(2)),
                                  plain.torque(0.0, x, q_ref, np.zeros(2), np.zeros(2)))


@pytest.mark.parametrize('name', [name for name in CONTROLLER_NAMES
                                  if not get_controller(name).supervised])
def test_the_tuning_space_is_the_entrys_and_its_points_build(name):
    bounds = load_tuning().bounds
    space = search_space(bounds, name)
    tuning = get_controller(name).tuning
    assert tuple(dimension.name for dimension in space) == tuning.dimensions
    point = {dimension.name: float(np.sqrt(dimension.low * dimension.high))
             for dimension in space}
    item = candidate(name, point)
    controller, _ = make_controller(name, NOMINAL, **item.options)
    assert np.all(np.isfinite(controller.gain))
