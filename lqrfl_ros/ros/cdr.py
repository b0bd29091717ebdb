"""
The suite's 1 kHz messages read from and written as their serialized (CDR) bytes.

Building an rclpy message from the bytes a ``raw=True`` subscription receives, and
building and serializing one to publish, cost several times what reading and writing the
few fields of these messages directly does (doc/design.md has the figures); a Python
ROS loop at 1 kHz would spend much of its time there. The nodes on the 1 kHz path read the
fields here instead, check them with the same functions as a decoded message
(:func:`~lqrfl_ros.ros.messages.joint_vectors` and the like), and publish the bytes
written here (``Publisher.publish`` takes bytes as they are).
The messages on the wire are the standard types, so ``ros2 topic echo`` shows them as usual.

The names say what comes back: ``parse_<message>(data)`` returns the fields as sent,
unchecked; ``read_serialized_<message>(data)`` returns what
``lqrfl_ros.ros.messages.read_<message>(msg)`` returns for the decoded message, checked
the same way, with the header's stamp first where the message has one; ``<message>_cdr``
writes the bytes.

The bytes open with a 4-byte encapsulation header: ``00 00`` is plain CDR (XCDR1) big
endian, ``00 01`` little endian (what Fast DDS and Cyclone DDS send for ROS 2 types, and
what is written here). Alignment counts from the end of that header; a double aligns to 8.
Any other encapsulation is read through rclpy's ``deserialize_message``.

Every message is refused by its size before anything in it is read, and every sequence by
its length before its first item: a JointTrajectory of 100 000 points, a Path of as many
poses or a JointState of 40 000 names costs one comparison, not seconds of the loop's time.
The bounds (:data:`MAX_BYTES`, :data:`MAX_JOINTS`, :data:`MAX_POINTS`) are far above what
the suite's arm, or a robot driving it through extra joints, sends.
"""

import functools
import struct

from lqrfl_ros.ros.messages import (GAIN_LAYOUT, InvalidMessage, JOINT_NAMES, joint_vectors,
                                    reference_vectors, torque_layout, torque_values,
                                    WEIGHTS_LAYOUT, weights_values)
from nav_msgs.msg import Path
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

_HEADER_BYTES = 4
_LITTLE_ENDIAN_XCDR1 = b'\x00\x01\x00\x00'
# The encapsulation header's second byte for XCDR1 -> the struct byte order.
_XCDR1_ORDER = {0: '>', 1: '<'}
_U32 = {order: struct.Struct(order + 'I') for order in '<>'}
_STAMP = {order: struct.Struct(order + 'iI') for order in '<>'}
_POSE = {order: struct.Struct(order + '7d') for order in '<>'}

# The most joints a JointState or JointTrajectory may name, and the most points (poses) a
# JointTrajectory (Path) may hold.
MAX_JOINTS = 256
MAX_POINTS = 1000
# The most bytes of each message type: a JointState of MAX_JOINTS joints with names of 64
# characters is under 24 KiB; a trajectory of MAX_POINTS points of two joints, or a Path of
# MAX_POINTS poses with frame ids, under 128 KiB.
MAX_BYTES = {JointState: 64 * 1024, Float64MultiArray: 64 * 1024,
             JointTrajectory: 256 * 1024, Path: 256 * 1024}
# The most dimensions a Float64MultiArray's layout may have.
MAX_DIMENSIONS = 16


def _padding(offset, alignment):
    """Return the bytes of padding that align a field at ``offset`` (from the data start)."""
    return (_HEADER_BYTES - offset) % alignment


def _time_ns(sec, nanosec):
    """
    Return a builtin_interfaces/Time as integer ns.

    :raises InvalidMessage: for ``nanosec`` of a second or more, which is not a time: the
        nanoseconds of the largest ``sec`` would carry over into a second no header holds.
    """
    if nanosec >= 1_000_000_000:
        raise InvalidMessage(f'stamp nanosec must be < 1000000000, got {nanosec}')
    return sec * 1_000_000_000 + nanosec


def _msg_time_ns(time):
    """Return a decoded Time or Duration message as integer ns (checked as ``_time_ns``)."""
    return _time_ns(time.sec, time.nanosec)


def header_stamp_ns(data):
    """
    Return the header stamp (ns) of a serialized message whose first field is a Header.

    ``data`` is CDR: a 4-byte encapsulation (byte 1: 0 big, 1 little endian), then
    ``int32 sec, uint32 nanosec``. Returns None when the bytes are too short or the stamp is
    not a time.
    """
    if len(data) < 12:
        return None
    try:
        return _time_ns(*_STAMP['<' if data[1] & 1 else '>'].unpack_from(data, _HEADER_BYTES))
    except InvalidMessage:
        return None


class _Reader:
    """XCDR1 fields read in order from ``data``; a read past the end raises struct.error."""

    def __init__(self, data, order):
        self._data, self._order, self._pos = data, order, _HEADER_BYTES
        self._u32 = _U32[order].unpack_from

    @property
    def position(self):
        """Return the offset of the next field (bytes from the start of ``data``)."""
        return self._pos

    @property
    def data(self):
        """Return the bytes read."""
        return self._data

    @property
    def order(self):
        """Return the byte order of the fields: ``<`` little or ``>`` big endian."""
        return self._order

    def u32(self):
        """Read a uint32 (also a sequence's length)."""
        # The header is 4 bytes, so 4-byte alignment from it is 4-byte alignment from 0.
        pos = self._pos + -self._pos % 4
        self._pos = pos + 4
        return self._u32(self._data, pos)[0]

    def count(self, item_bytes, limit, what):
        """
        Read a sequence's length, refused if that many items cannot fit in the rest.

        :raises InvalidMessage: for more than ``limit`` items of ``what``.
        """
        count = self.u32()
        check_count(count, limit, what)
        if count * item_bytes > len(self._data) - self._pos:
            raise struct.error(f'{count} items cannot fit in {len(self._data)} bytes')
        return count

    def string(self):
        """Read a string: its length with the terminating NUL, then the characters."""
        length = self.count(1, len(self._data), 'characters')
        start, self._pos = self._pos, self._pos + length
        return self._data[start:self._pos].rstrip(b'\0').decode()

    def stamp_ns(self):
        """Read a builtin_interfaces/Time (int32 sec, uint32 nanosec) as integer ns."""
        pos = self._pos + -self._pos % 4
        self._pos = pos + 8
        return _time_ns(*_STAMP[self._order].unpack_from(self._data, pos))

    def pose(self):
        """Read a geometry_msgs/Pose: position x, y, z, orientation x, y, z, w."""
        pos = self._pos + _padding(self._pos, 8)
        self._pos = pos + 56
        return _POSE[self._order].unpack_from(self._data, pos)

    def doubles(self):
        """Read a sequence of at most :data:`MAX_JOINTS` doubles as a tuple."""
        count = self.count(8, MAX_JOINTS, 'values')
        if count:
            self._pos += _padding(self._pos, 8)
        # Past the end only through the padding: unpack_from raises struct.error then.
        values = struct.unpack_from(f'{self._order}{count}d', self._data, self._pos)
        self._pos += 8 * count
        return values


def check_count(count, limit, what):
    """Refuse a sequence of ``count`` items of ``what`` if over ``limit``."""
    if count > limit:
        raise InvalidMessage(f'{count} {what}, at most {limit} accepted')


def check_size(data, msg_type):
    """Refuse serialized bytes longer than :data:`MAX_BYTES` allows for ``msg_type``."""
    limit = MAX_BYTES[msg_type]
    if len(data) > limit:
        raise InvalidMessage(f'a {msg_type.__name__} of {len(data)} bytes, at most {limit} '
                             'accepted')


def _parse(data, msg_type, read_xcdr1, fields_of):
    """
    Return ``read_xcdr1(reader)`` for XCDR1 bytes, else ``fields_of`` the decoded message.

    :raises InvalidMessage: if the bytes are too many or not a whole ``msg_type``.
    """
    check_size(data, msg_type)
    order = _XCDR1_ORDER.get(data[1]) if len(data) >= _HEADER_BYTES and data[0] == 0 else None
    try:
        if order is not None:
            return read_xcdr1(_Reader(data, order))
        return fields_of(deserialize_message(data, msg_type))
    except (struct.error, UnicodeDecodeError, RuntimeError) as exc:
        raise InvalidMessage(f'not a serialized {msg_type.__name__} ({len(data)} bytes): '
                             f'{exc}') from exc


class _Layouts:
    """
    The layouts of the messages of a type seen so far, so that a repeat is read in one step.

    A stream repeats everything of its messages but a stamp and the values: the same frame
    id, joint names and array lengths, so the same bytes up to the first array of doubles
    (the head) and the same total length. For a message whose length and head are those
    of one seen before, the doubles lie where they lay in that one, and one ``unpack``
    reads them all; anything else goes through :class:`_Reader`, field by field, and its
    layout is kept (the last :data:`LIMIT` lengths). The head starts at ``head_start``:
    after the stamp, which changes, or right after the encapsulation.
    """

    LIMIT = 8

    def __init__(self, head_start):
        self._head_start = head_start
        self._known = {}

    def learn(self, data, arrays_start, counts, fields):
        """Keep the layout of little-endian ``data``: its arrays at ``arrays_start``."""
        if len(self._known) >= self.LIMIT:
            self._known.pop(next(iter(self._known)))
        self._known[len(data)] = (bytes(data[:_HEADER_BYTES]),
                                  bytes(data[self._head_start:arrays_start]), arrays_start,
                                  _sequences_struct(arrays_start, counts), counts, fields)

    def read(self, data):
        """
        Return ``(fields, arrays)`` of ``data`` if its layout is known, else None.

        ``fields`` are those read from the head when the layout was learnt, ``arrays``
        a tuple of each array's values.
        """
        known = self._known.get(len(data))
        if known is None:
            return None
        encapsulation, head, arrays_start, arrays, counts, fields = known
        if data[:_HEADER_BYTES] != encapsulation or \
                data[self._head_start:arrays_start] != head:
            return None
        values = arrays.unpack_from(data, arrays_start)
        sequences, start = [], 0
        for count in counts:
            if values[start] != count:
                return None
            sequences.append(values[start + 1:start + 1 + count])
            start += 1 + count
        return fields, tuple(sequences)


def _learnt(layouts, reader, arrays_start, sequences, fields):
    """Keep the layout of what ``reader`` read, if little endian; return ``sequences``."""
    if reader.order == '<':
        layouts.learn(reader.data, arrays_start, tuple(map(len, sequences)), fields)
    return sequences


# JointStates: the head runs from the end of the stamp to the position array.
_JOINT_STATE_LAYOUTS = _Layouts(_HEADER_BYTES + 8)


def _joint_state_xcdr1(reader):
    stamp = reader.stamp_ns()
    reader.string()  # header.frame_id
    names = [reader.string() for _ in range(reader.count(4, MAX_JOINTS, 'joint names'))]
    start = reader.position
    arrays = _learnt(_JOINT_STATE_LAYOUTS, reader, start,
                     (reader.doubles(), reader.doubles(), reader.doubles()), tuple(names))
    return (stamp, names, *arrays)


def _joint_state_fields(msg):
    check_count(len(msg.name), MAX_JOINTS, 'joint names')
    for values in (msg.position, msg.velocity, msg.effort):
        check_count(len(values), MAX_JOINTS, 'values')
    return _msg_time_ns(msg.header.stamp), list(msg.name), msg.position, msg.velocity, msg.effort


def parse_joint_state(data):
    """
    Return ``(stamp_ns, name, position, velocity, effort)`` of a serialized JointState.

    The fields are as sent, unchecked (lists and tuples of str and float).

    :raises InvalidMessage: if the bytes are not a whole JointState.
    """
    known = _JOINT_STATE_LAYOUTS.read(data)
    if known is not None:
        names, arrays = known
        return (_time_ns(*_STAMP['<'].unpack_from(data, _HEADER_BYTES)), list(names),
                *arrays)
    return _parse(data, JointState, _joint_state_xcdr1, _joint_state_fields)


def _joint_trajectory_xcdr1(reader):
    stamp = reader.stamp_ns()
    reader.string()  # header.frame_id
    names = [reader.string() for _ in range(reader.count(4, MAX_JOINTS, 'joint names'))]
    # A point is at least four sequence lengths and a Duration.
    points = [(reader.doubles(), reader.doubles(), reader.doubles(), reader.doubles(),
               reader.stamp_ns()) for _ in range(reader.count(24, MAX_POINTS, 'points'))]
    return stamp, names, points


def _joint_trajectory_fields(msg):
    check_count(len(msg.joint_names), MAX_JOINTS, 'joint names')
    check_count(len(msg.points), MAX_POINTS, 'points')
    for point in msg.points:
        for values in (point.positions, point.velocities, point.accelerations, point.effort):
            check_count(len(values), MAX_JOINTS, 'values')
    return _msg_time_ns(msg.header.stamp), list(msg.joint_names), [
        (p.positions, p.velocities, p.accelerations, p.effort, _msg_time_ns(p.time_from_start))
        for p in msg.points]


def parse_joint_trajectory(data):
    """
    Return ``(stamp_ns, joint_names, points)`` of a serialized JointTrajectory.

    Each point is ``(positions, velocities, accelerations, effort, time_from_start_ns)``,
    unchecked.

    :raises InvalidMessage: if the bytes are not a whole JointTrajectory.
    """
    return _parse(data, JointTrajectory, _joint_trajectory_xcdr1, _joint_trajectory_fields)


def _path_xcdr1(reader):
    stamp = reader.stamp_ns()
    reader.string()  # header.frame_id
    poses = []
    # A pose is at least a Time, a string length and seven doubles.
    for _ in range(reader.count(68, MAX_POINTS, 'poses')):
        pose_stamp = reader.stamp_ns()
        reader.string()  # the pose's header.frame_id
        x, y = reader.pose()[:2]
        poses.append((pose_stamp, x, y))
    return stamp, poses


def _path_fields(msg):
    check_count(len(msg.poses), MAX_POINTS, 'poses')
    return _msg_time_ns(msg.header.stamp), [
        (_msg_time_ns(pose.header.stamp), pose.pose.position.x, pose.pose.position.y)
        for pose in msg.poses]


def parse_path(data):
    """
    Return ``(stamp_ns, poses)`` of a serialized nav_msgs/Path, poses ``(stamp_ns, x, y)``.

    The positions' z and the orientations are not returned (the arm moves in a plane).

    :raises InvalidMessage: if the bytes are not a whole Path, or too many.
    """
    return _parse(data, Path, _path_xcdr1, _path_fields)


def read_serialized_reference_point(data, joint_names=JOINT_NAMES):
    """
    Return ``(stamp_ns, (q, dq, ddq))`` of a serialized one-point JointTrajectory.

    The values are ordered as ``joint_names`` (see
    :func:`~lqrfl_ros.ros.messages.joint_indices`).

    That is how ``desired_trajectory_point`` carries the reference with its acceleration
    (see :func:`reference_point_cdr`).

    :raises InvalidMessage: unless it holds exactly one point with positions, velocities and
        accelerations of every joint it names, the named joints among them and finite.
    """
    stamp, names, points = parse_joint_trajectory(data)
    if len(points) != 1:
        raise InvalidMessage(f'a reference point message holds one point, got {len(points)}')
    positions, velocities, accelerations, _, _ = points[0]
    return stamp, reference_vectors(names, positions, velocities, accelerations, joint_names)


# Float64MultiArrays: the head is the layout, from the encapsulation to the data array.
_FLOAT_ARRAY_LAYOUTS = _Layouts(_HEADER_BYTES)


def _float_array_xcdr1(reader):
    # layout.dim: label, size, stride
    for _ in range(reader.count(12, MAX_DIMENSIONS, 'layout dimensions')):
        reader.string()
        reader.u32()
        reader.u32()
    reader.u32()  # layout.data_offset
    start = reader.position
    return _learnt(_FLOAT_ARRAY_LAYOUTS, reader, start, (reader.doubles(),), ())[0]


def parse_float_array(data):
    """
    Return the ``data`` of a serialized Float64MultiArray (its layout is not returned).

    :raises InvalidMessage: if the bytes are not a whole Float64MultiArray.
    """
    known = _FLOAT_ARRAY_LAYOUTS.read(data)
    if known is not None:
        return known[1][0]
    return _parse(data, Float64MultiArray, _float_array_xcdr1, lambda msg: msg.data)


def read_serialized_joint_state(data, joint_names=JOINT_NAMES):
    """
    Return ``(stamp_ns, (q, dq))`` of a serialized JointState, ordered as ``joint_names``.

    :raises InvalidMessage: as :func:`~lqrfl_ros.ros.messages.read_joint_state` does, or for
        bytes that are not a JointState.
    """
    stamp, names, position, velocity, _ = parse_joint_state(data)
    return stamp, joint_vectors(names, position, velocity, joint_names)


def read_serialized_torque_command(data):
    """Return :func:`~lqrfl_ros.ros.messages.read_torque_command` of serialized bytes."""
    return torque_values(parse_float_array(data))


def read_serialized_weights(data):
    """Return :func:`~lqrfl_ros.ros.messages.read_weights` of serialized bytes."""
    return weights_values(parse_float_array(data))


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


class _NamedHead:
    """
    The fixed bytes of a JointState and a one-point JointTrajectory naming ``joint_names``.

    ``state_pack(encapsulation, sec, nanosec, state_middle)`` writes a JointState up to its
    arrays, which start at byte ``state_arrays``: the middle is frame_id '' and the names.
    ``point_pack`` and ``point_middle`` do the same for a JointTrajectory up to its one
    point, whose arrays start at ``point_arrays``.
    """

    def __init__(self, joint_names):
        writer = _Writer(12).string('').u32(len(joint_names))
        for name in joint_names:
            writer.string(name)
        self.state_middle, self.state_arrays = writer.written(), writer.size
        self.state_pack = struct.Struct(f'<4siI{len(self.state_middle)}s').pack
        # A one-point JointTrajectory has a JointState's header and names, then the count.
        count = _Writer(self.state_arrays).u32(1)
        self.point_middle, self.point_arrays = self.state_middle + count.written(), count.size
        self.point_pack = struct.Struct(f'<4siI{len(self.point_middle)}s').pack


@functools.lru_cache(maxsize=16)
def _named_head(joint_names):
    """Return the :class:`_NamedHead` of ``joint_names`` (a tuple), written once."""
    return _NamedHead(joint_names)


class _FloatArrayWriter:
    """Float64MultiArray bytes with a fixed layout, written once."""

    def __init__(self, layout):
        writer = _Writer().u32(len(layout.dim))
        for dim in layout.dim:
            writer.string(dim.label).u32(dim.size).u32(dim.stride)
        writer.u32(layout.data_offset)
        self._head, self._data_start = _LITTLE_ENDIAN_XCDR1 + writer.written(), writer.size

    def __call__(self, values):
        """Return the bytes of the array of ``values`` (a sequence of floats)."""
        return self._head + _sequences_struct(self._data_start, (len(values),)).pack(
            len(values), *values)


# The parts that never change, written once.
_POINT_TIME_FROM_START = bytes(8)
_WEIGHTS = _FloatArrayWriter(WEIGHTS_LAYOUT)
_GAIN = _FloatArrayWriter(GAIN_LAYOUT)


def joint_state_cdr(stamp_ns, position, velocity, effort=(), joint_names=JOINT_NAMES):
    """
    Return the bytes of ``messages.joint_state`` for a stamp given in integer nanoseconds.

    ``position``, ``velocity`` and ``effort`` are sequences of floats (lists are fastest);
    ``joint_names`` a tuple.
    """
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    head = _named_head(joint_names)
    arrays = _sequences_struct(head.state_arrays, (len(position), len(velocity), len(effort)))
    return (head.state_pack(_LITTLE_ENDIAN_XCDR1, sec, nanosec, head.state_middle)
            + arrays.pack(len(position), *position, len(velocity), *velocity, len(effort),
                          *effort))


def reference_point_cdr(stamp_ns, position, velocity, acceleration, joint_names=JOINT_NAMES):
    """
    Return the bytes of a JointTrajectory of one point: the reference at ``stamp_ns``.

    ``joint_names`` (a tuple) name the joints; the point has the positions, velocities and
    accelerations, no effort and ``time_from_start`` zero: it is the reference at the
    header stamp (what ``desired_trajectory_point`` carries).
    """
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    head = _named_head(joint_names)
    arrays = _sequences_struct(head.point_arrays, (len(position), len(velocity),
                                                   len(acceleration), 0))
    # The effort sequence is empty, so the Duration after it is 4-aligned already.
    return (head.point_pack(_LITTLE_ENDIAN_XCDR1, sec, nanosec, head.point_middle)
            + arrays.pack(len(position), *position, len(velocity), *velocity,
                          len(acceleration), *acceleration, 0)
            + _POINT_TIME_FROM_START)


@functools.lru_cache(maxsize=16)
def _torque_writer(joint_names):
    return _FloatArrayWriter(torque_layout(joint_names))


def torque_command_cdr(tau, joint_names=JOINT_NAMES):
    """
    Return the bytes of ``messages.torque_command(tau, joint_names)``.

    ``tau`` is a sequence of floats in ``joint_names``' order, ``joint_names`` a tuple.
    """
    return _torque_writer(joint_names)(tau)


def weights_cdr(q_diag, r):
    """Return the bytes of ``messages.weights_message(q_diag, r)``."""
    return _WEIGHTS(list(q_diag) + [r])


def gain_cdr(gain):
    """Return the bytes of ``messages.gain_message(gain)`` for the 2x4 gain."""
    return _GAIN(np.ravel(gain).tolist())
