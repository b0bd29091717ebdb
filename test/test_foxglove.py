"""
The Foxglove bridge, through a WebSocket client speaking foxglove.websocket.v1.

The client runs in a thread of its own while the test spins the executor: it connects,
reads the advertised channels, subscribes to the markers and decodes one, then publishes a
target point the way the Foxglove app does (a client channel, CDR or JSON). Web pages of
foreign origins are refused, and clients publish only where the bridge allows it.
"""

import json
import queue
import socket as sockets
import struct
import threading

from geometry_msgs.msg import PointStamped
from lqrfl_ros.cli.main import main
from lqrfl_ros.core.arm.dynamics import ArmParams
from lqrfl_ros.core.arm.kinematics import inverse_kinematics
from lqrfl_ros.nodes.arm_visualizer import ArmVisualizerNode
from lqrfl_ros.nodes.ik_trajectory import IkTrajectoryNode
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.qos import LATCHED_QOS
from lqrfl_ros.tools.foxglove_bridge import (ClientMessageError, FoxgloveBridge,
                                             message_from_dict)
from lqrfl_ros.tools.origin_gate import (handshake_origins, MAX_HEAD_BYTES, normal_origin,
                                         origin_allowed, OriginError, OriginGate)
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from ros_harness import TIMEOUT
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

CLIENT_CHANNEL = 7
# What the Foxglove app offers: the protocol's original name and the SDK's.
SUBPROTOCOLS = ('foxglove.websocket.v1', 'foxglove.sdk.v1')


def _binary_message(frame):
    """Return ``(subscription id, log time, payload)`` of a server MessageData frame."""
    assert frame[0] == 0x01, frame[:1]
    subscription, log_time = struct.unpack_from('<IQ', frame, 1)
    return subscription, log_time, frame[13:]


def client(port, results, target, encoding, done):
    """Talk to the server as the Foxglove app would; put what it saw into ``results``."""
    try:
        with connect(f'ws://127.0.0.1:{port}', subprotocols=list(SUBPROTOCOLS),
                     open_timeout=TIMEOUT) as socket:
            results.put(('subprotocol', socket.subprotocol))
            channels = {}
            while '/arm_markers' not in channels:
                message = json.loads(socket.recv(timeout=TIMEOUT))
                if message['op'] == 'serverInfo':
                    results.put(('server', message))
                elif message['op'] == 'advertise':
                    channels.update({c['topic']: c for c in message['channels']})
            results.put(('channels', channels))
            socket.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': 1, 'channelId': channels['/arm_markers']['id']}]}))
            while True:
                frame = socket.recv(timeout=TIMEOUT)
                if isinstance(frame, bytes):
                    results.put(('markers', _binary_message(frame)))
                    break
            socket.send(json.dumps({'op': 'advertise', 'channels': [{
                'id': CLIENT_CHANNEL, 'topic': '/target_point', 'encoding': encoding,
                'schemaName': 'geometry_msgs/msg/PointStamped'}]}))
            if encoding == 'cdr':
                payload = serialize_message(target)
            else:
                payload = json.dumps({'header': {'frame_id': 'base_link'}, 'point': {
                    'x': target.point.x, 'y': target.point.y, 'z': 0.0}}).encode()
            socket.send(struct.pack('<BI', 0x01, CLIENT_CHANNEL) + payload)
            results.put(('sent', encoding))
            # Stay connected until the test has seen the target arrive.
            done.wait(3 * TIMEOUT)
    except Exception as exc:  # noqa: B902 - any failure of the client is the test's failure
        results.put(('error', repr(exc)))


@pytest.mark.ros
@pytest.mark.parametrize('encoding', ['cdr', 'json'])
def test_foxglove_client_sees_the_arm_and_retargets_it(ros, encoding):
    ik = ros.add(IkTrajectoryNode(parameter_overrides=[Parameter('publish_rate', value=20.0),
                                                       Parameter('retarget_duration', value=0.3)]))
    ros.add(ArmVisualizerNode(parameter_overrides=[Parameter('rate', value=20.0)]))
    bridge = ros.add(FoxgloveBridge(port=0, publish=True))
    goals = ros.inbox(PointStamped, topics.TRAJECTORY_GOAL, LATCHED_QOS)
    target = PointStamped()
    target.point.x, target.point.y = 0.3, 0.3
    references = ros.inbox(JointState, topics.DESIRED_JOINT_STATES)
    results, done = queue.Queue(), threading.Event()
    seen = {}
    thread = threading.Thread(target=client, args=(bridge.port, results, target,
                                                   encoding, done), daemon=True)
    thread.start()

    def drain():
        while not results.empty():
            key, value = results.get()
            seen[key] = value
        assert 'error' not in seen, seen.get('error')
    try:
        def goal_reached():
            drain()
            return goals and np.allclose([goals.latest.point.x, goals.latest.point.y],
                                         [0.3, 0.3], atol=1e-12)
        assert ros.spin_until(goal_reached, timeout=3 * TIMEOUT), seen
    finally:
        done.set()
        thread.join(timeout=TIMEOUT)
    drain()
    assert seen['subprotocol'] in SUBPROTOCOLS
    assert 'clientPublish' in seen['server']['capabilities']
    assert set(seen['server']['supportedEncodings']) == {'cdr', 'json'}
    channels = seen['channels']
    for topic in ('/arm_markers', '/joint_states', '/desired_joint_states', '/lqr_weights',
                  '/lqr_gain', '/diagnostics', '/target_point'):
        assert topic in channels, sorted(channels)
        assert channels[topic]['encoding'] == 'cdr'
        assert channels[topic]['schemaEncoding'] == 'ros2msg'
    assert channels['/arm_markers']['schemaName'] == 'visualization_msgs/msg/MarkerArray'
    assert channels['/arm_markers']['schema'].startswith('Marker[] markers')
    subscription, log_time, payload = seen['markers']
    assert subscription == 1 and log_time > 0
    drawn = deserialize_message(payload, MarkerArray)
    assert 'workspace' in {marker.ns for marker in drawn.markers}
    # The target went through ik_trajectory: its reference moves there.
    assert bridge.published == 1 and bridge.dropped == 0
    assert 'refused_target_point' not in ik.health.counters
    goal = inverse_kinematics(ArmParams(), [0.3, 0.3], 'up')
    assert ros.spin_until(lambda: references and np.allclose(references.latest.position, goal,
                                                             rtol=0.0, atol=1e-12))


def test_json_client_messages_fill_nested_fields_and_refuse_unknown_ones():
    msg = message_from_dict(JointTrajectory, {
        'joint_names': ['joint1', 'joint2'],
        'points': [{'positions': [0.1, 0.2], 'time_from_start': {'sec': 1, 'nanosec': 5}}]})
    assert list(msg.joint_names) == ['joint1', 'joint2']
    assert list(msg.points[0].positions) == [0.1, 0.2]
    assert msg.points[0].time_from_start.nanosec == 5
    with pytest.raises(ClientMessageError, match="no field 'pointz'"):
        message_from_dict(PointStamped, {'pointz': {}})
    with pytest.raises(ClientMessageError, match='PointStamped.point'):
        message_from_dict(PointStamped, {'point': 3})
    with pytest.raises(ClientMessageError, match='Point.x'):
        message_from_dict(PointStamped, {'point': {'x': 'far'}})
    assert message_from_dict(PointStamped, {'point': {'x': 1}}).point.x == 1.0
    with pytest.raises(ClientMessageError, match='expected a number'):
        message_from_dict(PointStamped, {'point': {'y': True}})
    with pytest.raises(ClientMessageError, match='expected an integer'):
        message_from_dict(PointStamped, {'header': {'stamp': {'sec': 1.5}}})


def _handshake(port, origin=None):
    """Return the ``op`` of the server's first message, or the HTTP status that refused us."""
    try:
        with connect(f'ws://127.0.0.1:{port}', subprotocols=list(SUBPROTOCOLS), origin=origin,
                     open_timeout=TIMEOUT) as socket:
            return json.loads(socket.recv(timeout=TIMEOUT))
    except InvalidStatus as exc:
        return exc.response.status_code


def _in_thread(ros, function, *args):
    """Return ``function(*args)``, run on a thread while the test spins the executor."""
    results = queue.Queue()
    thread = threading.Thread(target=lambda: results.put(function(*args)), daemon=True)
    thread.start()
    assert ros.spin_until(lambda: not results.empty(), timeout=3 * TIMEOUT)
    thread.join(timeout=TIMEOUT)
    return results.get()


@pytest.mark.ros
def test_web_pages_of_foreign_origins_are_refused(ros):
    bridge = ros.add(FoxgloveBridge(port=0, allowed_origins=('http://localhost:3000',)))
    # What a page on any web site would send; and what a page could try to slip through.
    for origin in ('http://evil.example.com', 'https://app.foxglove.dev.evil.example.com',
                   'null', 'http://127.0.0.1:8765'):
        assert _in_thread(ros, _handshake, bridge.port, origin) == 403, origin
    assert bridge.refused_connections == 4
    # The Foxglove app, an origin allowed by the option, and a native client (no origin).
    for origin in ('https://app.foxglove.dev', 'http://localhost:3000', None):
        message = _in_thread(ros, _handshake, bridge.port, origin)
        assert isinstance(message, dict) and message['op'] == 'serverInfo', (origin, message)
    assert bridge.refused_connections == 4


def _publish_target(port, target):
    with connect(f'ws://127.0.0.1:{port}', subprotocols=list(SUBPROTOCOLS),
                 open_timeout=TIMEOUT) as socket:
        info = json.loads(socket.recv(timeout=TIMEOUT))
        socket.send(json.dumps({'op': 'advertise', 'channels': [{
            'id': CLIENT_CHANNEL, 'topic': '/target_point', 'encoding': 'cdr',
            'schemaName': 'geometry_msgs/msg/PointStamped'}]}))
        socket.send(struct.pack('<BI', 0x01, CLIENT_CHANNEL) + serialize_message(target))
        # A round trip after the message: the server has handled it once this answers.
        socket.send(json.dumps({'op': 'subscribe', 'subscriptions': [{'id': 1, 'channelId': 1}]}))
        socket.recv(timeout=TIMEOUT)
        return info


@pytest.mark.ros
def test_clients_publish_only_when_the_bridge_allows_it(ros):
    bridge = ros.add(FoxgloveBridge(port=0))
    targets = ros.inbox(PointStamped, topics.TARGET_POINT)
    target = PointStamped()
    target.point.x, target.point.y = 0.3, 0.3
    info = _in_thread(ros, _publish_target, bridge.port, target)
    assert 'clientPublish' not in info['capabilities']
    ros.spin_for(0.5)
    assert bridge.published == 0 and not targets


@pytest.mark.parametrize('argv, reason', [
    (['--foxglove-allow-origin', 'evil.example.com'], 'an origin is scheme://host[:port]'),
    (['--foxglove-allow-origin', 'http://a.example/path'], 'an origin is scheme://host[:port]'),
    (['--foxglove-publish'], 'need --foxglove'),
])
def test_foxglove_options_are_checked_before_the_suite_starts(capsys, argv, reason):
    try:
        status = main(['run', '--duration', '1', *argv])
    except SystemExit as exc:  # argparse's exit for a value its type refuses
        status = exc.code
    assert status == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert reason in lines[-1] and lines[-1].startswith('lqrfl run: '), lines


def test_origins_are_compared_as_browsers_send_them():
    allowed = {normal_origin('https://App.Foxglove.dev/'), normal_origin('file://')}
    head = (b'GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\norigin:  https://app.foxglove.dev\r\n'
            b'Upgrade: websocket\r\n\r\n')
    assert handshake_origins(head) == ['https://app.foxglove.dev']
    assert origin_allowed(handshake_origins(head), allowed)
    assert origin_allowed([], allowed)  # a native client
    assert origin_allowed(['file://'], allowed)
    for origins in (['https://app.foxglove.dev', 'https://app.foxglove.dev'], ['null'],
                    ['https://app.foxglove.dev:444'], ['http://app.foxglove.dev'], ['']):
        assert not origin_allowed(origins, allowed), origins
    for bad in ('app.foxglove.dev', 'https://', 'https://a.example/x', 3):
        with pytest.raises(OriginError, match='an origin is'):
            normal_origin(bad)


def test_the_gate_closes_a_connection_whose_head_is_too_long():
    refused = []
    with sockets.create_server(('127.0.0.1', 0)) as backend:
        gate = OriginGate(backend.getsockname()[1], '127.0.0.1', 0, (), refused.append)
        try:
            with sockets.create_connection(('127.0.0.1', gate.port), timeout=TIMEOUT) as client:
                client.sendall(b'GET / HTTP/1.1\r\nX: ' + b'x' * (2 * MAX_HEAD_BYTES))
                try:
                    answer = client.recv(1)
                except ConnectionResetError:  # closed with the rest of the head unread
                    answer = b''
                assert answer == b''  # closed, nothing passed on or answered
            backend.settimeout(0.0)
            with pytest.raises(BlockingIOError):
                backend.accept()
        finally:
            gate.close()
    assert refused == []
