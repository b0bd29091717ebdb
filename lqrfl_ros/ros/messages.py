"""
Conversion between standard ROS messages and the core's numpy arrays.

Every ``read_*`` function checks what a subscriber must not trust and raises
:class:`InvalidMessage` with the reason, so a node can count the message and keep its last
good value instead of acting on NaN, a wrong length or a wrong joint.
"""

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

JOINT_NAMES = ('joint1', 'joint2')
WEIGHT_LABELS = ('q1', 'q2', 'q3', 'q4', 'r')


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
    if len(values) != length:
        raise InvalidMessage(f'{name} has {len(values)} values, expected {length}')
    vector = np.array(values, dtype=float)
    if not np.all(np.isfinite(vector)):
        raise InvalidMessage(f'{name} is not finite: {vector.tolist()}')
    return vector


def read_joint_state(msg):
    """
    Return ``(q, dq)`` ordered ``joint1, joint2`` from a JointState, or raise.

    Joints are matched by name, so any order is accepted; unknown, missing or duplicate
    names, wrong lengths and non-finite values are refused.
    """
    names = list(msg.name)
    if len(set(names)) != len(names):
        raise InvalidMessage(f'duplicate joint names {names}')
    if sorted(names) != sorted(JOINT_NAMES):
        raise InvalidMessage(f'joint names {names}, expected {list(JOINT_NAMES)}')
    position = _finite_vector(msg.position, 'position', len(names))
    velocity = _finite_vector(msg.velocity, 'velocity', len(names))
    order = [names.index(name) for name in JOINT_NAMES]
    return position[order], velocity[order]


def float_array(values, dims):
    """Return a Float64MultiArray with ``dims`` = [(label, size), ...] as its layout."""
    msg = Float64MultiArray()
    stride = int(np.prod([size for _, size in dims]))
    for label, size in dims:
        msg.layout.dim.append(MultiArrayDimension(label=label, size=size, stride=stride))
        stride //= size
    msg.data = [float(v) for v in np.ravel(values)]
    return msg


def torque_command(tau):
    """Return the torque command for ``joint1, joint2`` (N m)."""
    return float_array(tau, [('joint1,joint2', 2)])


def read_torque_command(msg):
    """Return the two commanded torques, or raise InvalidMessage."""
    return _finite_vector(msg.data, 'torque command', 2)


def weights_message(q_diag, r):
    """Return ``[q1, q2, q3, q4, r]`` with its labels in the layout."""
    return float_array(list(q_diag) + [r], [(','.join(WEIGHT_LABELS), 5)])


def read_weights(msg):
    """Return ``(q_diag, r)`` from a weights message, or raise InvalidMessage."""
    values = _finite_vector(msg.data, 'weights', 5)
    if np.any(values[:4] < 0.0):
        raise InvalidMessage(f'q1..q4 must be >= 0, got {values[:4].tolist()}')
    if values[4] <= 0.0:
        raise InvalidMessage(f'r must be > 0, got {values[4]}')
    return values[:4], float(values[4])


def gain_message(gain):
    """Return the 2x4 gain row-major with its layout (rows: joints, columns: state)."""
    return float_array(gain, [('joint', 2), ('state:q1,q2,dq1,dq2', 4)])
