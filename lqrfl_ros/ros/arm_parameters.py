"""The arm as ROS parameters, shared by nodes: its physical parameters (Table 2), its joints."""

from dataclasses import fields

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.ros.messages import JOINT_NAMES
from lqrfl_ros.ros.parameters import ParameterSpec

_UNITS = {'m1': 'kg', 'm2': 'kg', 'l1': 'm', 'l2': 'm', 'r1': 'm', 'r2': 'm',
          'iz1': 'kg m^2', 'iz2': 'kg m^2'}
# What an arm of this kind can have: positive, and at most (kg, m, m, kg m^2).
_RANGES = {'m': (1e-3, 100.0), 'l': (1e-3, 10.0), 'r': (1e-4, 10.0), 'iz': (1e-7, 100.0)}
_MEANING = {'m': 'mass of link', 'l': 'length of link', 'r': 'joint-to-centre-of-mass distance '
            'of link', 'iz': 'inertia about the centre of mass of link'}


def arm_parameter_specs():
    """Return one ParameterSpec per ArmParams field, prefixed ``arm.``."""
    defaults = ArmParams()
    specs = []
    for field in fields(ArmParams):
        stem, link = field.name.rstrip('12'), field.name[-1]
        specs.append(ParameterSpec(
            f'arm.{field.name}', getattr(defaults, field.name),
            f'{_MEANING[stem]} {link} ({_UNITS[field.name]}), paper Table 2',
            lo=_RANGES[stem][0], hi=_RANGES[stem][1]))
    return specs


def arm_params_from(values):
    """Return ArmParams from a ``{'arm.m1': ..., ...}`` parameter dict (raises ValueError)."""
    return ArmParams(**{field.name: values[f'arm.{field.name}'] for field in fields(ArmParams)})


def joint_names_spec():
    """Return the ParameterSpec of ``joint_names``, the arm's joints as the messages name them."""
    return ParameterSpec(
        'joint_names', list(JOINT_NAMES), "names of the arm's two joints, shoulder first, as "
        'in the JointStates and the trajectories; other joints of a JointState (a gripper) '
        "are left out, and torque commands are in this order (ros2_control's "
        'forward_command_controller joints)', read_only=True)
