"""
Conversion between standard ROS messages and the core's numpy arrays.

Every ``read_*`` function checks what a subscriber must not trust and raises
:class:`InvalidMessage` with the reason, so a node can count the message and keep its last
good value instead of acting on NaN, a wrong length or a wrong joint.
"""

import math

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

JOINT_NAMES = ('joint1', 'joint2')
WEIGHT_LABELS = ('q1', 'q2', 'q3', 'q4', 'r')
_NAMES_IN_ORDER = list(JOINT_NAMES)


class InvalidMessage(ValueError):
    """A received message that cannot be used; the text says why."""


def joint_state(stamp, position, velocity, effort=()):
    """Return a JointState for ``joint1, joint2`` stamped ``stamp``."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(JOINT_NAMES)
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


def read_joint_state(msg):
    """
    Return ``(q, dq)`` ordered ``joint1, joint2`` from a JointState, or raise.

    Joints are matched by name, so any order is accepted; unknown, missing or duplicate
    names, wrong lengths and non-finite values are refused.
    """
    return joint_vectors(list(msg.name), msg.position, msg.velocity)


def joint_vectors(names, position, velocity):
    """Return :func:`read_joint_state` of a JointState's ``name``, ``position``, ``velocity``."""
    if names == _NAMES_IN_ORDER:
        return (_finite_vector(position, 'position', 2),
                _finite_vector(velocity, 'velocity', 2))
    if len(set(names)) != len(names):
        raise InvalidMessage(f'duplicate joint names {names}')
    if sorted(names) != sorted(JOINT_NAMES):
        raise InvalidMessage(f'joint names {names}, expected {list(JOINT_NAMES)}')
    position = _finite_vector(position, 'position', len(names))
    velocity = _finite_vector(velocity, 'velocity', len(names))
    order = [names.index(name) for name in JOINT_NAMES]
    return position[order], velocity[order]


def reference_vectors(names, position, velocity, acceleration):
    """
    Return ``(q, dq, ddq)`` ordered ``joint1, joint2``, checked as :func:`joint_vectors`.

    The reference with its acceleration, as a trajectory point carries it.
    """
    q, dq = joint_vectors(names, position, velocity)
    ddq = _finite_vector(acceleration, 'acceleration', len(names))
    if names != _NAMES_IN_ORDER:
        ddq = ddq[[names.index(name) for name in JOINT_NAMES]]
    return q, dq, ddq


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


TORQUE_LAYOUT = array_layout([('joint1,joint2', 2)])
WEIGHTS_LAYOUT = array_layout([(','.join(WEIGHT_LABELS), 5)])
GAIN_LAYOUT = array_layout([('joint', 2), ('state:q1,q2,dq1,dq2', 4)])


def torque_command(tau):
    """Return the torque command for ``joint1, joint2`` (N m)."""
    return float_array(tau, TORQUE_LAYOUT)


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
