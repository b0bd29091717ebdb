"""The MCAP recorder: definitions, and a recording read back with mcap_ros2."""

import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.messages import joint_state, weights_message
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
from lqrfl_ros.ros.spin import make_executor
from lqrfl_ros.tools.recorder import (generated_msg_text, McapRecorder, message_definition,
                                      SEPARATOR, SUITE_TOPICS, type_name)
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.reader import read_ros2_messages
from numpy.testing import assert_allclose
import pytest
import rclpy
from rclpy.serialization import serialize_message
from ros_harness import spin_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


def test_type_name_and_definition():
    assert type_name(JointState) == 'sensor_msgs/msg/JointState'
    text = message_definition(JointState)
    assert 'std_msgs/Header header' in text
    assert f'{SEPARATOR}\nMSG: std_msgs/Header\n' in text
    assert f'{SEPARATOR}\nMSG: builtin_interfaces/Time\n' in text
    assert text.count('MSG: ') == 2
    generated = message_definition(DiagnosticArray, search_paths=())
    assert generated.startswith('std_msgs/Header header\n'
                                'diagnostic_msgs/DiagnosticStatus[] status\n')
    assert 'MSG: diagnostic_msgs/KeyValue\nstring key\nstring value\n' in generated
    assert generated_msg_text(Time) == 'int32 sec\nuint32 nanosec\n'
    with pytest.raises(TypeError):
        message_definition(int)


@pytest.mark.parametrize('search_paths', [None, ()], ids=['msg_files', 'generated'])
def test_definitions_decode(tmp_path, search_paths):
    """Both definition texts (installed .msg, generated) decode the CDR of every type."""
    path = tmp_path / 'defs.mcap'
    samples = {
        JointState: joint_state(Time(sec=3, nanosec=7), [0.1, -0.2], [1.5, 2.5], [0.25, -4.0]),
        Float64MultiArray: weights_message([1.0, 2.0, 3.0, 4.0], 0.5),
        Clock: Clock(clock=Time(sec=9, nanosec=11)),
    }
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2')
        for i, (msg_type, msg) in enumerate(samples.items()):
            schema = writer.register_schema(
                type_name(msg_type), 'ros2msg',
                message_definition(msg_type, search_paths).encode())
            channel = writer.register_channel(f'/t{i}', 'cdr', schema)
            writer.add_message(channel, i + 1, serialize_message(msg), i + 1)
        writer.finish()
    decoded = [m.ros_msg for m in read_ros2_messages(str(path))]
    assert len(decoded) == 3
    assert_allclose(decoded[0].position, [0.1, -0.2], atol=0)
    assert_allclose(decoded[0].effort, [0.25, -4.0], atol=0)
    assert list(decoded[0].name) == ['joint1', 'joint2']
    assert_allclose(decoded[1].data, [1.0, 2.0, 3.0, 4.0, 0.5], atol=0)
    assert decoded[1].layout.dim[0].label == 'q1,q2,q3,q4,r'
    assert (decoded[2].clock.sec, decoded[2].clock.nanosec) == (9, 11)


@pytest.mark.ros
def test_record_and_read_back(tmp_path):
    path = tmp_path / 'run.mcap'
    rclpy.init()
    try:
        executor = make_executor()
        source = rclpy.create_node('recorder_test_source')
        executor.add_node(source)
        state_pub = source.create_publisher(JointState, topics.JOINT_STATES, STREAM_QOS)
        weights_pub = source.create_publisher(Float64MultiArray, topics.LQR_WEIGHTS,
                                              LATCHED_QOS)
        clock_pub = source.create_publisher(Clock, topics.CLOCK, STREAM_QOS)
        # Published before the recorder exists: it must still get it (TRANSIENT_LOCAL).
        weights_pub.publish(weights_message([10.0, 20.0, 1.0, 2.0], 0.01))

        recorder = McapRecorder(path, {topics.JOINT_STATES: JointState,
                                       topics.LQR_WEIGHTS: Float64MultiArray,
                                       topics.CLOCK: Clock})
        executor.add_node(recorder)
        assert sorted(recorder.recorded_topics) == ['/clock', '/joint_states', '/lqr_weights']
        assert spin_until(executor, lambda: state_pub.get_subscription_count() >= 1
                          and clock_pub.get_subscription_count() >= 1
                          and recorder.message_count >= 1)

        positions = [[0.1 * i, -0.05 * i] for i in range(5)]
        for i, position in enumerate(positions):
            stamp = Time(sec=100 + i, nanosec=250)
            state_pub.publish(joint_state(stamp, position, [i, -i], [0.5 * i, 0.25]))
            clock_pub.publish(Clock(clock=stamp))
        assert spin_until(executor, lambda: recorder.message_count >= 11)
        recorder.close()
        recorder.close()  # idempotent
        assert recorder.closed
        executor.remove_node(recorder)
        recorder.destroy_node()
        source.destroy_node()
    finally:
        rclpy.try_shutdown()

    messages = list(read_ros2_messages(str(path)))
    by_topic = {}
    for message in messages:
        by_topic.setdefault(message.channel.topic, []).append(message)
    assert {t: len(m) for t, m in by_topic.items()} == {
        '/joint_states': 5, '/clock': 5, '/lqr_weights': 1}
    schemas = {t: m[0].schema for t, m in by_topic.items()}
    assert schemas['/joint_states'].name == 'sensor_msgs/msg/JointState'
    assert schemas['/clock'].name == 'rosgraph_msgs/msg/Clock'
    assert schemas['/lqr_weights'].name == 'std_msgs/msg/Float64MultiArray'
    assert all(s.encoding == 'ros2msg' for s in schemas.values())
    assert all(m[0].channel.message_encoding == 'cdr' for m in by_topic.values())

    states = by_topic['/joint_states']
    for i, message in enumerate(states):
        msg = message.ros_msg
        assert list(msg.name) == ['joint1', 'joint2']
        assert_allclose(msg.position, positions[i], atol=0)
        assert_allclose(msg.velocity, [i, -i], atol=0)
        assert_allclose(msg.effort, [0.5 * i, 0.25], atol=0)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (100 + i, 250)
        assert message.publish_time_ns == (100 + i) * 1_000_000_000 + 250
        assert message.sequence_count == i
    log_times = [m.log_time_ns for m in states]
    assert log_times == sorted(log_times)
    assert abs(log_times[0] - time.time_ns()) < 3600 * 1_000_000_000  # UNIX receive time
    assert [m.ros_msg.clock.sec for m in by_topic['/clock']] == [100, 101, 102, 103, 104]
    assert_allclose(by_topic['/lqr_weights'][0].ros_msg.data, [10.0, 20.0, 1.0, 2.0, 0.01],
                    atol=0)

    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary.statistics.message_count == 11


@pytest.mark.ros
def test_default_topics_and_errors(tmp_path):
    rclpy.init()
    try:
        with pytest.raises(ValueError, match='compression'):
            McapRecorder(tmp_path / 'x.mcap', compression='gzip')
        with pytest.raises(TypeError):
            McapRecorder(tmp_path / 'x.mcap', {'/a': dict})
        with pytest.raises(OSError):
            McapRecorder(tmp_path / 'missing_dir' / 'x.mcap')
        recorder = McapRecorder(tmp_path / 'all.mcap')
        assert sorted(recorder.recorded_topics) == sorted(
            recorder.resolve_topic_name(t) for t in SUITE_TOPICS)
        recorder.on_shutdown()
        recorder.destroy_node()
    finally:
        rclpy.try_shutdown()
    assert list(read_ros2_messages(str(tmp_path / 'all.mcap'))) == []
