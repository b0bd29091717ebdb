"""JointState fields read from CDR bytes, against rclpy's own serializer and decoder."""

import math
import random
import re
import struct

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseStamped
from lqrfl_ros.ros import cdr, messages
from lqrfl_ros.ros.cdr import (gain_cdr, header_stamp_ns, joint_state_cdr, MAX_BYTES,
                               MAX_JOINTS, MAX_POINTS, parse_float_array, parse_joint_state,
                               parse_joint_trajectory, parse_path, read_serialized_joint_state,
                               read_serialized_reference_point, read_serialized_torque_command,
                               read_serialized_weights, reference_point_cdr, torque_command_cdr,
                               weights_cdr)
from lqrfl_ros.ros.messages import (array_layout, check_joint_names, float_array, gain_message,
                                    InvalidMessage, joint_state, read_joint_state,
                                    read_torque_command, read_weights, torque_command,
                                    weights_message)
from nav_msgs.msg import Path
import numpy as np
from numpy.testing import assert_array_equal
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

NAMES = ['joint1', 'joint2', 'j', 'elbow_joint', 'gelenk_\u00fc', '', 'abc']


def random_joint_state(rng, names=NAMES, max_length=4):
    """Return a JointState with every field length and alignment case mixed in."""
    def values(n):
        return [rng.choice([rng.uniform(-1e6, 1e6), rng.uniform(-1.0, 1.0), 0.0, -0.0, 1e-300,
                            math.inf, math.nan]) for _ in range(n)]
    return JointState(
        header=Header(stamp=Time(sec=rng.randint(-2**31, 2**31 - 1),
                                 nanosec=rng.randint(0, 999_999_999)),
                      frame_id='x' * rng.randint(0, 9)),
        name=[rng.choice(names) for _ in range(rng.randint(0, max_length))],
        position=values(rng.randint(0, max_length)),
        velocity=values(rng.randint(0, max_length)),
        effort=values(rng.randint(0, max_length)))


def fields_of(msg):
    stamp = msg.header.stamp
    return (stamp.sec * 1_000_000_000 + stamp.nanosec, list(msg.name), list(msg.position),
            list(msg.velocity), list(msg.effort))


def same(a, b):
    """Compare field tuples exactly, NaN equal to NaN and -0.0 told from 0.0."""
    pack = struct.Struct('<d').pack
    return (tuple(a[:2]) == tuple(b[:2])
            and all([pack(v) for v in x] == [pack(v) for v in y] for x, y in zip(a[2:], b[2:])))


def test_parse_matches_rclpy_on_random_messages():
    rng = random.Random(7)
    for _ in range(500):
        msg = random_joint_state(rng)
        parsed = parse_joint_state(serialize_message(msg))
        assert same([parsed[0], parsed[1], *map(list, parsed[2:])], fields_of(msg)), msg


def test_a_stream_of_one_layout_parses_as_rclpy_decodes_it():
    # The first message of a layout is read field by field and its layout kept; the rest are
    # read with one unpack. Each must still be what rclpy decodes, and a message of the same
    # length and head but other array lengths, or of other names, must not be misread.
    rng = random.Random(11)
    for names in (['joint1', 'joint2'], ['a', 'bb', 'ccc'], ['joint1', 'joint3']):
        for _ in range(50):
            values = [rng.uniform(-1e3, 1e3) for _ in range(3 * len(names))]
            msg = JointState(header=Header(stamp=Time(sec=rng.randint(0, 2**31 - 1),
                                                      nanosec=rng.randint(0, 999_999_999))),
                             name=names, position=values[:len(names)],
                             velocity=values[len(names):2 * len(names)],
                             effort=values[2 * len(names):])
            data = serialize_message(msg)
            parsed = parse_joint_state(data)
            assert same([parsed[0], parsed[1], *map(list, parsed[2:])], fields_of(msg)), msg
            # From the first message on, the stream is read by its layout.
            assert cdr._JOINT_STATE_LAYOUTS.read(data) is not None
    # Same length and head as the last layout (two names), the doubles shared otherwise.
    for lengths in ((3, 1, 2), (2, 0, 4), (0, 2, 4)):
        msg = JointState(name=['joint1', 'joint3'], position=[1.0] * lengths[0],
                         velocity=[2.0] * lengths[1], effort=[3.0] * lengths[2])
        parsed = parse_joint_state(serialize_message(msg))
        assert same([parsed[0], parsed[1], *map(list, parsed[2:])], fields_of(msg)), lengths
    for values in ([4.0, 5.0], [4.0, 5.0, 6.0]):
        data = serialize_message(torque_command(values[:2]) if len(values) == 2 else
                                 Float64MultiArray(data=values))
        assert parse_float_array(data) == tuple(values)
        assert parse_float_array(data) == tuple(values)


def written_out(order):
    """Return a JointState's CDR written out by the rules, in byte ``order``."""
    # Stamp 5 s 6 ns, frame_id 'f', one name 'j1', position [1.5], no velocity, effort
    # [-2, 4]; a double aligns to 8 counted from the end of the 4-byte encapsulation header.
    def u32(value):
        return struct.pack(order + 'I', value)
    return (b'\x00' + (b'\x01' if order == '<' else b'\x00') + b'\x00\x00'
            + struct.pack(order + 'iI', 5, 6) + u32(2) + b'f\0' + b'\0\0'
            + u32(1) + u32(3) + b'j1\0' + b'\0'
            + u32(1) + struct.pack(order + 'd', 1.5)
            + u32(0) + u32(2) + struct.pack(order + '2d', -2.0, 4.0))


def test_byte_orders_of_xcdr1():
    fields = (5_000_000_006, ['j1'], (1.5,), (), (-2.0, 4.0))
    msg = JointState(header=Header(stamp=Time(sec=5, nanosec=6), frame_id='f'), name=['j1'],
                     position=[1.5], effort=[-2.0, 4.0])
    # The little-endian layout is rclpy's, up to the padding bytes (at 18, 19 and 31),
    # which it does not zero; its buffer may also run on past the message.
    ours, theirs = written_out('<'), serialize_message(msg)
    assert [ours[i] for i in range(len(ours)) if i not in (18, 19, 31)] == \
        [theirs[i] for i in range(len(ours)) if i not in (18, 19, 31)]
    assert parse_joint_state(serialize_message(msg)) == fields
    assert parse_joint_state(written_out('<')) == fields
    assert parse_joint_state(written_out('>')) == fields


def test_other_encapsulations_go_through_rclpy():
    msg = joint_state(Time(sec=1, nanosec=2), [0.5, -0.5], [1.0, 2.0], [3.0, 4.0])
    data = bytearray(serialize_message(msg))
    data[1] = 0x07  # CDR2 little endian: not read here, handed to deserialize_message
    with pytest.raises(InvalidMessage, match='not a serialized JointState'):
        parse_joint_state(bytes(data))


def test_every_truncation_is_refused():
    data = joint_state_cdr(1_000_000_002, [0.5, -0.5], [1.0, 2.0], [3.0, 4.0])
    for size in range(len(data)):
        with pytest.raises(InvalidMessage):
            parse_joint_state(data[:size])


def test_garbage_is_refused_not_raised():
    rng = random.Random(3)
    base = serialize_message(joint_state(Time(sec=1, nanosec=2), [0.5, -0.5], [1.0, 2.0]))
    for _ in range(2000):
        data = bytearray(base)
        for _ in range(rng.randint(1, 4)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        try:
            parse_joint_state(bytes(data))
        except InvalidMessage:
            pass


def test_read_checks_as_the_decoded_message_does():
    rng = random.Random(11)
    checked = 0
    for _ in range(1000):
        # A good state with at most one thing wrong, so that both outcomes are common.
        msg = random_joint_state(rng, max_length=0)
        msg.name = rng.choice([['joint1', 'joint2'], ['joint2', 'joint1'], ['joint1', 'joint1'],
                               ['joint1'], ['joint1', 'joint3']])
        msg.position, msg.velocity = [rng.uniform(-3, 3) for _ in range(2)], [0.5, -0.5]
        broken = rng.choice(['position', 'velocity', None])
        if broken:
            setattr(msg, broken, rng.choice([[math.nan, 0.0], [0.0, -math.inf], [1.0],
                                             [1.0, 2.0, 3.0]]))
        try:
            expected = read_joint_state(deserialize_message(serialize_message(msg), JointState))
        except InvalidMessage as exc:
            with pytest.raises(InvalidMessage, match=re.escape(str(exc))):
                read_serialized_joint_state(serialize_message(msg))
            continue
        stamp, (q, dq) = read_serialized_joint_state(serialize_message(msg))
        assert stamp == fields_of(msg)[0]
        assert_array_equal(q, expected[0])
        assert_array_equal(dq, expected[1])
        checked += 1
    reordered = joint_state(Time(sec=0, nanosec=9), [1.0, 2.0], [3.0, 4.0])
    reordered.name = ['joint2', 'joint1']
    assert_array_equal(read_serialized_joint_state(serialize_message(reordered))[1],
                       [[2.0, 1.0], [4.0, 3.0]])
    assert checked > 100


def test_the_named_joints_are_read_among_more_in_any_order():
    # A robot's joint_state_broadcaster sends every joint: the arm's two are taken by name.
    rng = random.Random(3)
    arm = ('shoulder', 'elbow')
    for _ in range(200):
        names = rng.sample(['shoulder', 'elbow', 'gripper', 'wrist', 'finger'], rng.randint(2, 5))
        position = [rng.uniform(-3.0, 3.0) for _ in names]
        velocity = [rng.uniform(-3.0, 3.0) for _ in names]
        for other in set(names) - set(arm):
            velocity[names.index(other)] = math.nan  # not the arm's: not checked
        msg = joint_state(Time(sec=1, nanosec=2), position, velocity, joint_names=names)
        data = serialize_message(msg)
        if not set(arm) <= set(names):
            with pytest.raises(InvalidMessage, match='lack'):
                read_serialized_joint_state(data, arm)
            continue
        order = [names.index(name) for name in arm]
        stamp, (q, dq) = read_serialized_joint_state(data, arm)
        assert stamp == 1_000_000_002
        assert_array_equal(q, [position[i] for i in order])
        assert_array_equal(dq, [velocity[i] for i in order])
        assert_array_equal(read_joint_state(msg, arm)[0], q)


def test_a_repeated_name_list_is_looked_up_once():
    data = joint_state_cdr(5, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0],
                           joint_names=('gripper', 'elbow_x', 'shoulder_x'))
    arm = ('shoulder_x', 'elbow_x')
    assert_array_equal(read_serialized_joint_state(data, arm)[1][0], [0.3, 0.2])
    misses = messages._joint_indices.cache_info().misses
    for _ in range(50):
        read_serialized_joint_state(data, arm)
    assert messages._joint_indices.cache_info().misses == misses


def test_writers_name_the_joint_names():
    names = ('shoulder', 'elbow')
    msg = deserialize_message(joint_state_cdr(7, [1.0, 2.0], [3.0, 4.0], (), names), JointState)
    assert list(msg.name) == list(names)
    point = reference_point_cdr(7, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0], names)
    assert list(deserialize_message(point, JointTrajectory).joint_names) == list(names)
    assert_array_equal(read_serialized_reference_point(point, names)[1][2], [5.0, 6.0])
    with pytest.raises(InvalidMessage, match='lack'):
        read_serialized_reference_point(point)  # joint1, joint2 are not there
    command = deserialize_message(torque_command_cdr([1.5, -2.0], names), Float64MultiArray)
    assert command == torque_command([1.5, -2.0], names)
    assert command.layout.dim[0].label == 'shoulder,elbow'
    for bad in (['a'], ['a', 'a'], ['a', ''], ['a', 'b', 'c']):
        with pytest.raises(ValueError, match='joint_names'):
            check_joint_names(bad)


def test_header_stamp_of_cdr():
    data = serialize_message(joint_state(Time(sec=12, nanosec=345), [0.0, 0.0], [0.0, 0.0]))
    assert header_stamp_ns(data) == 12_000_000_345
    assert header_stamp_ns(b'\x00\x01') is None


def test_a_stamp_whose_nanoseconds_are_a_second_or_more_is_not_a_time():
    # (2**31 - 1, 2**32 - 1) would be a second past the largest one a header can carry.
    largest = Time(sec=2 ** 31 - 1, nanosec=999_999_999)
    data = serialize_message(joint_state(largest, [0.0, 0.0], [0.0, 0.0]))
    assert header_stamp_ns(data) == read_serialized_joint_state(data)[0] == 2 ** 31 * 10 ** 9 - 1
    over = serialize_message(joint_state(Time(sec=2 ** 31 - 1, nanosec=2 ** 32 - 1),
                                         [0.0, 0.0], [0.0, 0.0]))
    assert header_stamp_ns(over) is None
    with pytest.raises(InvalidMessage, match='stamp nanosec must be < 1000000000, got 4294967295'):
        read_serialized_joint_state(over)
    big_endian = b'\x00\x00' + over[2:4] + struct.pack('>iI', 0, 10 ** 9) + over[12:]
    assert header_stamp_ns(big_endian) is None


def test_written_joint_states_decode_to_the_message():
    rng = random.Random(5)
    for _ in range(300):
        stamp_ns = rng.randint(-2**31, 2**31 - 1) * 1_000_000_000 + rng.randint(0, 999_999_999)
        arrays = [[rng.uniform(-10.0, 10.0) for _ in range(rng.randint(0, 3))]
                  for _ in range(3)]
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        expected = joint_state(Time(sec=sec, nanosec=nanosec), *arrays)
        data = joint_state_cdr(stamp_ns, *arrays)
        assert deserialize_message(data, JointState) == expected
        assert parse_joint_state(data) == (stamp_ns, ['joint1', 'joint2'],
                                           *map(tuple, arrays))


def test_written_arrays_decode_to_the_message():
    gain = [[1.0, -2.0, 3.5, 4.0], [5.0, 6.0, -7.0, 8.25]]
    tiny_and_huge = [1e300, -1e-300]
    for data, expected in [(torque_command_cdr([1.5, -2.25]), torque_command([1.5, -2.25])),
                           (torque_command_cdr(tiny_and_huge), torque_command(tiny_and_huge)),
                           (weights_cdr([1.0, 2.0, 0.5, 0.25], 0.125),
                            weights_message([1.0, 2.0, 0.5, 0.25], 0.125)),
                           (gain_cdr(np.array(gain)), gain_message(gain))]:
        assert deserialize_message(data, Float64MultiArray) == expected
        assert parse_float_array(data) == tuple(expected.data)


def test_float_arrays_of_any_layout_parse():
    rng = random.Random(13)
    for _ in range(300):
        dims = [('x' * rng.randint(0, 6), rng.randint(1, 5)) for _ in range(rng.randint(0, 3))]
        values = [rng.uniform(-5.0, 5.0) for _ in range(rng.randint(0, 6))]
        msg = float_array(values, array_layout(dims))
        msg.layout.data_offset = rng.randint(0, 3)
        assert parse_float_array(serialize_message(msg)) == tuple(values)


def test_serialized_arrays_are_checked_as_messages_are():
    cases = [torque_command([1.0, 2.0]), torque_command([math.nan, 2.0]),
             torque_command([1.0, 2.0, 3.0]), weights_message([1.0, 2.0, 3.0, 4.0], 0.5),
             weights_message([1.0, -2.0, 3.0, 4.0], 0.5), weights_message([1.0] * 4, 0.0),
             weights_message([1.0] * 4, math.inf)]
    for read, read_serialized in [(read_torque_command, read_serialized_torque_command),
                                  (read_weights, read_serialized_weights)]:
        for msg in cases:
            try:
                expected = read(msg)
            except InvalidMessage as exc:
                with pytest.raises(InvalidMessage, match=re.escape(str(exc))):
                    read_serialized(serialize_message(msg))
                continue
            assert str(read_serialized(serialize_message(msg))) == str(expected)
    data = torque_command_cdr([1.0, 2.0])  # exactly the message: rclpy's buffer may run on
    for size in range(len(data)):
        with pytest.raises(InvalidMessage):
            parse_float_array(data[:size])


def random_path(rng, count):
    """Return a Path whose frame ids of every length shift the alignment of each pose."""
    return Path(header=Header(stamp=Time(sec=rng.randint(0, 100), nanosec=7),
                              frame_id='m' * rng.randint(0, 9)),
                poses=[PoseStamped(header=Header(stamp=Time(sec=k, nanosec=rng.randint(0, 9)),
                                                 frame_id='f' * rng.randint(0, 9)),
                                   pose=Pose(position=Point(x=rng.uniform(-1, 1),
                                                            y=rng.uniform(-1, 1), z=1.0)))
                       for k in range(count)])


def test_paths_parse_as_rclpy_decodes_them():
    rng = random.Random(5)
    for count in (0, 1, 2, 3, 7):
        msg = random_path(rng, count)
        stamp, poses = parse_path(serialize_message(msg))
        assert stamp == msg.header.stamp.sec * 1_000_000_000 + 7
        assert poses == [(pose.header.stamp.sec * 1_000_000_000 + pose.header.stamp.nanosec,
                          pose.pose.position.x, pose.pose.position.y) for pose in msg.poses]


def trajectory_bytes(names, points):
    msg = JointTrajectory(joint_names=names, points=[
        JointTrajectoryPoint(positions=[0.0] * len(names)) for _ in range(points)])
    return serialize_message(msg)


@pytest.mark.parametrize('parse, data, message', [
    # 100 000 points of two joints, a Path of 100 000 poses, states of 8 MB: by their size.
    (parse_joint_trajectory, trajectory_bytes(['joint1', 'joint2'], 100_000),
     f'a JointTrajectory of .* bytes, at most {MAX_BYTES[JointTrajectory]} accepted'),
    (parse_path, serialize_message(random_path(random.Random(1), 100_000)),
     f'a Path of .* bytes, at most {MAX_BYTES[Path]} accepted'),
    (parse_joint_state, serialize_message(JointState(name=['j'] * 10, position=[0.0] * 1_000_000)),
     f'a JointState of .* bytes, at most {MAX_BYTES[JointState]} accepted'),
    (parse_float_array, serialize_message(Float64MultiArray(data=[0.0] * 1_000_000)),
     'a Float64MultiArray of .* bytes, at most'),
    (parse_joint_trajectory, trajectory_bytes([f'j{k}' for k in range(40_000)], 0),
     'a JointTrajectory of .* bytes, at most'),
    # Small enough, but more items than accepted: by the sequence's length.
    (parse_joint_trajectory, trajectory_bytes([], MAX_POINTS + 1),
     f'{MAX_POINTS + 1} points, at most {MAX_POINTS} accepted'),
    (parse_joint_trajectory, trajectory_bytes([f'j{k}' for k in range(1000)], 0),
     f'1000 joint names, at most {MAX_JOINTS} accepted'),
    (parse_joint_state, serialize_message(JointState(name=[''] * 1000)),
     f'1000 joint names, at most {MAX_JOINTS} accepted'),
    (parse_joint_state, serialize_message(JointState(position=[0.0] * 1000)),
     f'1000 values, at most {MAX_JOINTS} accepted'),
])
def test_big_messages_are_refused_by_size_or_length_before_their_items_are_read(
        parse, data, message):
    with pytest.raises(InvalidMessage, match=message):
        parse(data)
    # The same through rclpy's decoder, which takes other encapsulations.
    other = bytearray(data)
    other[1] = 0x03
    with pytest.raises(InvalidMessage):
        parse(bytes(other))
