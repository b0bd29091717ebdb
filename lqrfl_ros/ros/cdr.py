"""
The suite's 1 kHz messages read from and written as their serialized (CDR) bytes.

rclpy takes about 12 us to build a JointState from the bytes a ``raw=True`` subscription
receives, and about 18 us to build and serialize one to publish; a Python ROS loop at 1 kHz
spends much of its time there. The nodes on the 1 kHz path read the fields they need here in
about 2 us, checked by the same :func:`~lqrfl_ros.ros.messages.joint_vectors` as a decoded
message, and publish the bytes written here (``Publisher.publish`` takes bytes as they are).
The messages on the wire are the standard types, so ``ros2 topic echo`` shows them as usual.

The bytes open with a 4-byte encapsulation header: ``00 00`` is plain CDR (XCDR1) big
endian, ``00 01`` little endian (what Fast DDS and Cyclone DDS send for ROS 2 types, and
what is written here). Alignment counts from the end of that header; a double aligns to 8.
Any other encapsulation is read through rclpy's ``deserialize_message``.
"""

import functools
import struct

from lqrfl_ros.ros.messages import InvalidMessage, JOINT_NAMES, joint_vectors, TORQUE_LAYOUT
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

_HEADER_BYTES = 4
_LITTLE_ENDIAN_XCDR1 = b'\x00\x01\x00\x00'
# The encapsulation header's second byte for XCDR1 -> the struct byte order.
_XCDR1_ORDER = {0: '>', 1: '<'}
_U32 = {order: struct.Struct(order + 'I') for order in '<>'}
_STAMP = {order: struct.Struct(order + 'iI') for order in '<>'}


def _padding(offset, alignment):
    """Return the bytes of padding that align a field at ``offset`` (from the data start)."""
    return (_HEADER_BYTES - offset) % alignment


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
    pos += _padding(pos, 4)
    count = u32(data, pos)[0]
    pos += 4
    if 4 * count > len(data) - pos:
        raise struct.error(f'{count} joint names cannot fit in {len(data)} bytes')
    names = []
    for _ in range(count):
        pos += _padding(pos, 4)
        start = pos + 4
        pos = start + u32(data, pos)[0]
        if pos > len(data):
            raise struct.error('a joint name runs past the end')
        names.append(data[start:pos].rstrip(b'\0').decode())
    arrays = []
    for _ in range(3):
        pos += _padding(pos, 4)
        count = u32(data, pos)[0]
        pos += 4
        if count:
            pos += _padding(pos, 8)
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


class _Writer:
    """Little-endian XCDR1 bytes of fixed fields, appended from byte ``start`` on."""

    def __init__(self, start=_HEADER_BYTES):
        self._parts, self.size = [], start

    def _add(self, data):
        self._parts.append(data)
        self.size += len(data)

    def u32(self, value):
        """Append a uint32."""
        self._add(bytes(_padding(self.size, 4)) + _U32['<'].pack(value))
        return self

    def string(self, text):
        """Append a string: its length with the terminating NUL, then the characters."""
        data = text.encode() + b'\0'
        self.u32(len(data))
        self._add(data)
        return self

    def written(self):
        """Return what has been written."""
        return b''.join(self._parts)


@functools.lru_cache(maxsize=64)
def _sequences_struct(start, counts):
    """
    Return the Struct that writes sequences of ``counts`` doubles from byte ``start``.

    Its ``pack`` takes, for each sequence, the length and then the values.
    """
    codes, offset = ['<'], start
    for count in counts:
        pad = _padding(offset, 4)
        codes.append(f'{pad}xI')
        offset += pad + 4
        if count:
            pad = _padding(offset, 8)
            codes.append(f'{pad}x{count}d')
            offset += pad + 8 * count
    return struct.Struct(''.join(codes))


def _joint_state_middle():
    """Return what follows a JointState's stamp up to its arrays (frame_id '', the names)."""
    writer = _Writer(12).string('').u32(len(JOINT_NAMES))
    for name in JOINT_NAMES:
        writer.string(name)
    return writer.written(), writer.size


def _torque_layout():
    """Return a torque command up to its data (the layout), and where its data starts."""
    writer = _Writer().u32(len(TORQUE_LAYOUT.dim))
    for dim in TORQUE_LAYOUT.dim:
        writer.string(dim.label).u32(dim.size).u32(dim.stride)
    writer.u32(TORQUE_LAYOUT.data_offset)
    return _LITTLE_ENDIAN_XCDR1 + writer.written(), writer.size


# The parts that never change, written once.
_JOINT_STATE_MIDDLE, _JOINT_STATE_ARRAYS = _joint_state_middle()
_JOINT_STATE_HEAD = struct.Struct(f'<4siI{len(_JOINT_STATE_MIDDLE)}s')
_TORQUE_HEAD, _TORQUE_DATA = _torque_layout()


def joint_state_cdr(stamp_ns, position, velocity, effort=()):
    """
    Return the bytes of ``messages.joint_state`` for a stamp given in integer nanoseconds.

    ``position``, ``velocity`` and ``effort`` are sequences of floats (lists are fastest).
    """
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    arrays = _sequences_struct(_JOINT_STATE_ARRAYS, (len(position), len(velocity), len(effort)))
    return (_JOINT_STATE_HEAD.pack(_LITTLE_ENDIAN_XCDR1, sec, nanosec, _JOINT_STATE_MIDDLE)
            + arrays.pack(len(position), *position, len(velocity), *velocity, len(effort),
                          *effort))


def torque_command_cdr(tau):
    """Return the bytes of ``messages.torque_command(tau)``, ``tau`` a sequence of floats."""
    return _TORQUE_HEAD + _sequences_struct(_TORQUE_DATA, (len(tau),)).pack(len(tau), *tau)
