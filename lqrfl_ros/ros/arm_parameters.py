"""The arm as ROS parameters, shared by nodes: its physical parameters (Table 2), its joints."""

from dataclasses import fields

from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.ros.messages import JOINT_NAMES
from lqrfl_ros.ros.parameters import ParameterSpec

# Per parameter stem: what an arm of this kind can have (lo, hi), and its description.
_STEMS = {
    'm': ((1e-3, 100.0), 'mass of link {i} (kg), paper Table 2'),
    'l': ((1e-3, 10.0), 'length of link {i} (m), paper Table 2'),
    'r': ((1e-4, 10.0), 'joint-to-centre-of-mass distance of link {i} (m), paper Table 2'),
    'iz': ((1e-7, 100.0), 'inertia about the centre of mass of link {i} (kg m^2), paper '
           'Table 2'),
    'gravity': ((0.0, 20.0), "gravity along -y of the arm's plane (m/s^2; 0: the paper's "
                'horizontal arm, 9.81: a vertical one)'),
    'b': ((0.0, 10.0), 'viscous friction of joint {i} (N m s/rad)'),
    'fc': ((0.0, 10.0), 'Coulomb friction of joint {i} (N m), smooth law '
           'fc tanh(dq / fc_speed)'),
    'fc_speed': ((1e-4, 10.0), 'joint rate (rad/s) at which the smooth Coulomb law reaches '
                 '76 % of fc; its slope at rest is fc / fc_speed'),
    'ir': ((0.0, 1.0), 'rotor inertia of motor {i} before its gear (kg m^2)'),
    'gear': ((1e-3, 1000.0), 'gear ratio of motor {i}: the armature ir gear^2 on joint {i}'),
}


def _stem(name):
    """Return ``(stem, link)`` of an ArmParams field: ``fc1`` -> ``('fc', '1')``."""
    return (name[:-1], name[-1]) if name[-1] in '12' else (name, '')


def arm_parameter_specs():
    """Return one ParameterSpec per ArmParams field, prefixed ``arm.``."""
    defaults = ArmParams()
    specs = []
    for field in fields(ArmParams):
        stem, link = _stem(field.name)
        (lo, hi), description = _STEMS[stem]
        specs.append(ParameterSpec(f'arm.{field.name}', getattr(defaults, field.name),
                                   description.format(i=link), lo=lo, hi=hi))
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
