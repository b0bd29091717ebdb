"""
JointState fields read straight from a message's serialized (CDR) bytes.

A subscription made with ``raw=True`` hands its callback the bytes the publisher's
middleware sent. rclpy takes about 12 us to build a JointState from them; the nodes that
read every 1 kHz state (the controller and the supervisor) read the fields here in about
2 us instead, and check them with the same
:func:`~lqrfl_ros.ros.messages.joint_vectors` as a decoded message.

The bytes open with a 4-byte encapsulation header: ``00 00`` is plain CDR (XCDR1) big
endian, ``00 01`` little endian (what Fast DDS and Cyclone DDS send for ROS 2 types).
Alignment counts from the end of that header; a double aligns to 8. Any other
encapsulation goes through rclpy's ``deserialize_message``.
"""

import struct

from lqrfl_ros.ros.messages import InvalidMessage, joint_vectors
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

_HEADER_BYTES = 4
# The encapsulation header's second byte for XCDR1 -> the struct byte order.
_XCDR1_ORDER = {0: '>', 1: '<'}
_U32 = {order: struct.Struct(order + 'I') for order in '<>'}
_STAMP = {order: struct.Struct(order + 'iI') for order in '<>'}


def header_stamp_ns(data):
    """
    Return the header stamp (ns) of a serialized message whose first field is a Header.

    ``data`` is CDR: a 4-byte encapsulation (byte 1: 0 big, 1 little endian), then
    ``int32 sec, uint32 nanosec``. Returns None when the bytes are too short.
    """
    if len(data) < 12:
        return None
    sec, nanosec = _STAMP['<' if data[1] & 1 else '>'].unpack_from(data, _HEADER_BYTES)
    return sec * 1_000_000_000 + nanosec


def _parse_xcdr1(data, order):
    """Return :func:`parse_joint_state`'s fields from XCDR1 bytes; struct.error if short."""
    u32 = _U32[order].unpack_from
    sec, nanosec = _STAMP[order].unpack_from(data, _HEADER_BYTES)
    # header.frame_id: a length (with the terminating NUL), then the characters.
    pos = 16 + u32(data, 12)[0]
    pos += -pos % 4
    count = u32(data, pos)[0]
    pos += 4
    if 4 * count > len(data) - pos:
        raise struct.error(f'{count} joint names cannot fit in {len(data)} bytes')
    names = []
    for _ in range(count):
        pos += -pos % 4
        start = pos + 4
        pos = start + u32(data, pos)[0]
        if pos > len(data):
            raise struct.error('a joint name runs past the end')
        names.append(data[start:pos].rstrip(b'\0').decode())
    arrays = []
    for _ in range(3):
        pos += -pos % 4
        count = u32(data, pos)[0]
        pos += 4
        if count:
            pos += (_HEADER_BYTES - pos) % 8
        if 8 * count > len(data) - pos:
            raise struct.error(f'{count} values cannot fit in {len(data)} bytes')
        arrays.append(struct.unpack_from(f'{order}{count}d', data, pos))
        pos += 8 * count
    return (sec * 1_000_000_000 + nanosec, names, *arrays)


def parse_joint_state(data):
    """
    Return ``(stamp_ns, name, position, velocity, effort)`` of a serialized JointState.

    The fields are as sent, unchecked (lists and tuples of str and float).

    :raises InvalidMessage: if the bytes are not a whole JointState.
    """
    order = _XCDR1_ORDER.get(data[1]) if len(data) >= _HEADER_BYTES and data[0] == 0 else None
    try:
        if order is not None:
            return _parse_xcdr1(data, order)
        msg = deserialize_message(data, JointState)
    except (struct.error, UnicodeDecodeError, RuntimeError) as exc:
        raise InvalidMessage(f'not a serialized JointState ({len(data)} bytes): {exc}') from exc
    stamp = msg.header.stamp
    return (stamp.sec * 1_000_000_000 + stamp.nanosec, list(msg.name), msg.position,
            msg.velocity, msg.effort)


def read_serialized_joint_state(data):
    """
    Return ``(stamp_ns, (q, dq))`` of a serialized JointState, ordered ``joint1, joint2``.

    :raises InvalidMessage: as :func:`~lqrfl_ros.ros.messages.read_joint_state` does, or for
        bytes that are not a JointState.
    """
    stamp, names, position, velocity, _ = parse_joint_state(data)
    return stamp, joint_vectors(names, position, velocity)
