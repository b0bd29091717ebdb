"""
Conversion between standard ROS messages and the core's numpy arrays.

Every ``read_*`` function checks what a subscriber must not trust and raises
:class:`InvalidMessage` with the reason, so a node can count the message and keep its last
good value instead of acting on NaN, a wrong length or a wrong joint.
"""

import functools
import math

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

# The arm's joints by default, shoulder first: every node's ``joint_names`` parameter.
JOINT_NAMES = ('joint1', 'joint2')
WEIGHT_LABELS = ('q1', 'q2', 'q3', 'q4', 'r')


class InvalidMessage(ValueError):
    """A received message that cannot be used; the text says why."""


def check_joint_names(joint_names):
    """
    Return ``joint_names`` as a tuple: the arm's two joints, shoulder first, distinct.

    :raises ValueError: unless they are two distinct non-empty names.
    """
    names = tuple(joint_names)
    if len(names) != 2 or len(set(names)) != 2 or not all(
            isinstance(name, str) and name for name in names):
        raise ValueError(f'joint_names must be two distinct non-empty names (shoulder, elbow), '
                         f'got {list(names)}')
    return names


def joint_state(stamp, position, velocity, effort=(), joint_names=JOINT_NAMES):
    """Return a JointState for ``joint_names`` stamped ``stamp``."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(joint_names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def _finite_vector(values, name, length):
    # Runs on every message at 1 kHz: Python floats and math.isfinite beat numpy here.
    values = list(values)
    if len(values) != length:
        raise InvalidMessage(f'{name} has {len(values)} values, expected {length}')
    if not all(map(math.isfinite, values)):
        raise InvalidMessage(f'{name} is not finite: {values}')
    return np.array(values)


def read_joint_state(msg, joint_names=JOINT_NAMES):
    """
    Return ``(q, dq)`` ordered as ``joint_names`` from a JointState, or raise.

    Joints are matched by name, so any order is accepted and joints beyond the named ones
    (a gripper, a wrist) are left out; a missing named joint, duplicate names, wrong
    lengths and non-finite values of the named joints are refused.
    """
    return joint_vectors(list(msg.name), msg.position, msg.velocity, joint_names)


@functools.lru_cache(maxsize=64)
def _joint_indices(names, joint_names):
    if len(set(names)) != len(names):
        raise InvalidMessage(f'duplicate joint names {list(names)}')
    missing = [name for name in joint_names if name not in names]
    if missing:
        raise InvalidMessage(f'joint names {list(names)} lack {missing}; expected '
                             f'{list(joint_names)} among them (parameter joint_names)')
    return tuple(names.index(name) for name in joint_names)


def joint_indices(names, joint_names=JOINT_NAMES):
    """
    Return the index in ``names`` (a message's joint names) of each of ``joint_names``.

    The map is cached per pair of name lists, so a stream whose names repeat pays for
    the name search once, not on every message.

    :raises InvalidMessage: for duplicate names or a named joint that is missing.
    """
    return _joint_indices(tuple(names), tuple(joint_names))


def named_values(values, name, order, length):
    """
    Return the values at ``order`` of a field that holds ``length`` (one per joint name).

    :raises InvalidMessage: for a wrong length or a non-finite value taken.
    """
    # Runs on every message at 1 kHz: Python floats and math.isfinite beat numpy here.
    if len(values) != length:
        raise InvalidMessage(f'{name} has {len(values)} values for {length} joint names')
    taken = [values[i] for i in order]
    if not all(map(math.isfinite, taken)):
        raise InvalidMessage(f'{name} is not finite: {taken}')
    return np.array(taken)


def joint_vectors(names, position, velocity, joint_names=JOINT_NAMES):
    """Return :func:`read_joint_state` of a JointState's ``name``, ``position``, ``velocity``."""
    order = joint_indices(names, joint_names)
    return (named_values(position, 'position', order, len(names)),
            named_values(velocity, 'velocity', order, len(names)))


def reference_vectors(names, position, velocity, acceleration, joint_names=JOINT_NAMES):
    """
    Return ``(q, dq, ddq)`` ordered as ``joint_names``, checked as :func:`joint_vectors`.

    The reference with its acceleration, as a trajectory point carries it.
    """
    order = joint_indices(names, joint_names)
    return (named_values(position, 'position', order, len(names)),
            named_values(velocity, 'velocity', order, len(names)),
            named_values(acceleration, 'acceleration', order, len(names)))


def array_layout(dims):
    """Return the MultiArrayLayout for ``dims`` = [(label, size), ...], row-major."""
    layout = MultiArrayLayout()
    stride = int(np.prod([size for _, size in dims]))
    for label, size in dims:
        layout.dim.append(MultiArrayDimension(label=label, size=size, stride=stride))
        stride //= size
    return layout


def float_array(values, layout):
    """Return a Float64MultiArray of ``values`` (flattened) with ``layout``."""
    return Float64MultiArray(layout=layout, data=np.ravel(values).tolist())


def torque_layout(joint_names=JOINT_NAMES):
    """Return the layout of a torque command: one value per joint, in ``joint_names``' order."""
    return array_layout([(','.join(joint_names), len(joint_names))])


WEIGHTS_LAYOUT = array_layout([(','.join(WEIGHT_LABELS), 5)])
GAIN_LAYOUT = array_layout([('joint', 2), ('state:q1,q2,dq1,dq2', 4)])


def torque_command(tau, joint_names=JOINT_NAMES):
    """Return the torque command (N m), one value per joint in ``joint_names``' order."""
    return float_array(tau, torque_layout(joint_names))


def read_torque_command(msg):
    """Return the two commanded torques, or raise InvalidMessage."""
    return torque_values(msg.data)


def torque_values(data):
    """Return :func:`read_torque_command` of a Float64MultiArray's ``data``."""
    return _finite_vector(data, 'torque command', 2)


def weights_message(q_diag, r):
    """Return ``[q1, q2, q3, q4, r]`` with its labels in the layout."""
    return float_array(list(q_diag) + [r], WEIGHTS_LAYOUT)


def read_weights(msg):
    """Return ``(q_diag, r)`` from a weights message, or raise InvalidMessage."""
    return weights_values(msg.data)


def weights_values(data):
    """Return :func:`read_weights` of a Float64MultiArray's ``data``."""
    values = _finite_vector(data, 'weights', 5)
    if np.any(values[:4] < 0.0):
        raise InvalidMessage(f'q1..q4 must be >= 0, got {values[:4].tolist()}')
    if values[4] <= 0.0:
        raise InvalidMessage(f'r must be > 0, got {values[4]}')
    return values[:4], float(values[4])


def gain_message(gain):
    """Return the 2x4 gain row-major with its layout (rows: joints, columns: state)."""
    return float_array(gain, GAIN_LAYOUT)
