"""The terminal monitor: render() of a snapshot, and a MonitorNode fed by test publishers."""

import argparse
import io
import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from lqrfl_ros.cli import monitor as monitor_command
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.messages import gain_message, joint_state, torque_command, weights_message
from lqrfl_ros.ros.qos import LATCHED_QOS, STREAM_QOS
from lqrfl_ros.ros.spin import make_executor
from lqrfl_ros.tools.monitor import (MonitorNode, NodeStatus, RateMeter, render, run_monitor,
                                     Snapshot)
from numpy.testing import assert_allclose
import pytest
import rclpy
from ros_harness import spin_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

DEG = math.pi / 180.0


def hand_built_snapshot():
    return Snapshot(
        position=[74.0 * DEG, 44.5 * DEG], velocity=[10.0 * DEG, -5.0 * DEG],
        applied_torque=[1.25, -0.5], state_stamp=12.5,
        reference_position=[75.0 * DEG, 45.0 * DEG], reference_velocity=[0.0, 0.0],
        torque=[1.25, -0.5], q_diag=[1000.0, 200.0, 3.5, 4.25], r=0.01,
        gain=[[31.62, 1.5, 8.25, 0.75], [-2.5, 14.14, 0.125, 5.5]],
        target=[0.3, 0.45, 0.0], target_frame='base_link', clock=12.5,
        rates={'/joint_states': 1000.0, '/lqr_gain': 0.0},
        counts={'/joint_states': 2000, '/lqr_gain': 1}, refused={'/joint_states': 3},
        diagnostics={'/plant_sim': NodeStatus(0, 'simulating in realtime mode',
                                              {'sim_time': '12.500'}, 0.4),
                     '/lqr_controller': NodeStatus(1, 'waiting for a reference', {}, 0.2)},
        elapsed=3.0)


def test_render_shows_the_numbers():
    text = render(hand_built_snapshot())
    for expected in ['74.000', '44.500', '75.000', '45.000',  # q and reference (deg)
                     '1.000', '0.500',  # error ref - q (deg)
                     '10.000', '-5.000', '-10.000',  # dq, dq error (deg/s)
                     '1.2500', '-0.5000',  # torques
                     'q1 1000', 'q2 200', 'q3 3.5', 'q4 4.25', 'r 0.01',
                     '31.62', '14.14', '0.125', '-2.5',  # K
                     'x 0.3000', 'y 0.4500', 'base_link',
                     '/clock 12.500 s', 'state stamp 12.500 s',
                     '/joint_states', '1000.0', '(2000, 3 refused)', '/lqr_gain',
                     '/plant_sim', 'OK', 'simulating in realtime mode', 'sim_time=12.500',
                     '/lqr_controller', 'WARN', 'waiting for a reference']:
        assert expected in text, f'{expected!r} missing from\n{text}'
    error_line = next(line for line in text.splitlines() if line.startswith('error'))
    assert error_line.split()[-2:] == ['1.000', '0.500']


def test_render_of_an_empty_snapshot():
    text = render(Snapshot())
    assert '--' in text
    assert 'nan' not in text.lower()


def test_rate_meter():
    meter = RateMeter(window=1.0, now=0.0)
    for i in range(100):
        meter.tick(now=0.5 + i * 0.005)  # 200 msg/s for 0.5 s
    assert meter.rate(now=1.0) == pytest.approx(100.0)  # 100 messages in the first 1 s
    assert meter.rate(now=1.2) == pytest.approx(100.0)
    assert meter.rate(now=3.0) == 0.0
    assert meter.count == 100
    with pytest.raises(ValueError):
        RateMeter(window=0.0)


def test_cli_parser():
    parser = argparse.ArgumentParser()
    monitor_command.register(parser.add_subparsers(dest='command'))
    args = parser.parse_args(['monitor', '--once', '--period', '0.2'])
    assert args.once and args.period == 0.2 and args.run is monitor_command.run
    assert parser.parse_args(['monitor']).period == 0.5
    with pytest.raises(SystemExit):
        parser.parse_args(['monitor', '--period', '0'])


@pytest.mark.ros
def test_monitor_node_fills_its_snapshot():
    rclpy.init()
    try:
        executor = make_executor()
        source = rclpy.create_node('monitor_test_source')
        monitor = MonitorNode()
        executor.add_node(source)
        executor.add_node(monitor)
        state_pub = source.create_publisher(JointState, topics.JOINT_STATES, STREAM_QOS)
        ref_pub = source.create_publisher(JointState, topics.DESIRED_JOINT_STATES, STREAM_QOS)
        torque_pub = source.create_publisher(Float64MultiArray, topics.JOINT_TORQUE_CMD,
                                             STREAM_QOS)
        weights_pub = source.create_publisher(Float64MultiArray, topics.LQR_WEIGHTS,
                                              LATCHED_QOS)
        gain_pub = source.create_publisher(Float64MultiArray, topics.LQR_GAIN, LATCHED_QOS)
        target_pub = source.create_publisher(PointStamped, topics.TARGET_POINT, STREAM_QOS)
        clock_pub = source.create_publisher(Clock, topics.CLOCK, STREAM_QOS)
        diag_pub = source.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, STREAM_QOS)
        weights_pub.publish(weights_message([10.0, 20.0, 1.0, 2.0], 0.05))
        gain_pub.publish(gain_message([[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]]))
        stream_pubs = [state_pub, ref_pub, torque_pub, target_pub, clock_pub, diag_pub]
        assert spin_until(executor, lambda: all(p.get_subscription_count() >= 1
                                                for p in stream_pubs))

        def publish():
            stamp = Time(sec=0, nanosec=500_000_000)
            state_pub.publish(joint_state(stamp, [0.5, -0.25], [0.125, 1.0], [2.0, -3.0]))
            ref_pub.publish(joint_state(stamp, [0.75, -0.5], [0.0, 0.0]))
            torque_pub.publish(torque_command([2.0, -3.0]))
            target = PointStamped()
            target.header.frame_id = 'base_link'
            target.point.x, target.point.y = 0.3, 0.4
            target_pub.publish(target)
            clock_pub.publish(Clock(clock=stamp))
            diag = DiagnosticArray()
            diag.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name='/plant_sim',
                                            message='no torque command',
                                            values=[KeyValue(key='sim_time', value='1.0')])]
            diag_pub.publish(diag)
        source.create_timer(0.02, publish)
        # Bad joint names: refused and counted, the last good state is kept.
        assert spin_until(executor, lambda: monitor.snapshot().counts['/joint_states'] >= 20)
        state_pub.publish(joint_state(Time(), [9.0], [9.0]))
        assert spin_until(executor, lambda: monitor.snapshot().refused['/joint_states'] >= 1
                          and monitor.snapshot().q_diag is not None
                          and monitor.snapshot().gain is not None)
        snapshot = monitor.snapshot()
        monitor.destroy_node()
        source.destroy_node()
    finally:
        rclpy.try_shutdown()

    assert_allclose(snapshot.position, [0.5, -0.25], atol=0)
    assert_allclose(snapshot.velocity, [0.125, 1.0], atol=0)
    assert_allclose(snapshot.applied_torque, [2.0, -3.0], atol=0)
    assert_allclose(snapshot.reference_position, [0.75, -0.5], atol=0)
    assert_allclose(snapshot.torque, [2.0, -3.0], atol=0)
    assert_allclose(snapshot.q_diag, [10.0, 20.0, 1.0, 2.0], atol=0)
    assert snapshot.r == 0.05
    assert_allclose(snapshot.gain, [[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]], atol=0)
    assert_allclose(snapshot.target, [0.3, 0.4, 0.0], atol=0)
    assert snapshot.target_frame == 'base_link'
    assert snapshot.clock == 0.5
    assert snapshot.state_stamp == 0.5
    status = snapshot.diagnostics['/plant_sim']
    assert (status.level, status.message, status.values) == (
        1, 'no torque command', {'sim_time': '1.0'})
    for topic in ['/joint_states', '/desired_joint_states', '/joint_torque_cmd',
                  '/target_point', '/clock', '/diagnostics']:
        assert snapshot.rates[topic] > 0.0, topic
    assert snapshot.counts['/lqr_weights'] == 1 and snapshot.counts['/lqr_gain'] == 1
    text = render(snapshot)
    assert 'WARN' in text and 'no torque command' in text


@pytest.mark.ros
def test_run_monitor_once_prints_the_latched_weights():
    rclpy.init()
    try:
        source = rclpy.create_node('monitor_once_source')
        pub = source.create_publisher(Float64MultiArray, topics.LQR_WEIGHTS, LATCHED_QOS)
        pub.publish(weights_message([11.0, 22.0, 3.0, 4.0], 0.125))
        out = io.StringIO()
        assert run_monitor(once=True, out=out, collect=3.0) == 0
        assert rclpy.ok()  # the test's context stays up
        source.destroy_node()
    finally:
        rclpy.try_shutdown()
    text = out.getvalue()
    assert '\x1b[' not in text
    assert 'q1 11' in text and 'q2 22' in text and 'r 0.125' in text
    with pytest.raises(ValueError):
        run_monitor(period=0.0)
