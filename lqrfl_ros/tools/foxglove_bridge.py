"""
The live suite served to the Foxglove app through foxglove-sdk's WebSocket server.

A node (``lqrfl_foxglove``) in the bootstrap's process subscribes the suite's topics
serialized and logs the CDR bytes unchanged on a Foxglove channel per topic, each with its
``ros2msg`` schema (the recorder's full message definition), so the app decodes them as it
decodes a ROS 2 bag: the arm as a 3D scene from ``arm_markers``, plots of the joints, the
weights and the gain, and the diagnostics. Nothing is converted on the way.

Clients connect through an :class:`~lqrfl_ros.tools.origin_gate.OriginGate` on the
bridge's port: a browser page of an origin other than the Foxglove app's (and those allowed
with ``allowed_origins``) is refused before it reaches the server, which listens on a free
loopback port of its own; native clients, which send no origin, connect.

With ``publish=True`` (``lqrfl run --foxglove-publish``), and only then, clients may
publish (the ``clientPublish`` capability, as foxglove_bridge's ``client_publish``) on
``target_point`` and on ik_trajectory's ``joint_trajectory`` and ``cartesian_path`` inputs,
in ``cdr`` or ``json``: a point clicked in the 3D panel (its publish tool set to
``/target_point``) retargets the arm. The server's callbacks run on the SDK's own thread;
they only queue the data, and the executor's thread publishes it on ROS at its next poll
(every 20 ms). A client message on another topic, in another encoding, or that does not
decode is dropped with a warning.
"""

import json
import os
import queue
import time

import foxglove
from foxglove.websocket import Capability, ServerListener
from geometry_msgs.msg import PointStamped
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.log_limit import LogLimiter, with_held
from lqrfl_ros.ros.qos import STREAM_QOS
from lqrfl_ros.suite.errors import SuiteError
from lqrfl_ros.tools.origin_gate import FOXGLOVE_APP_ORIGINS, OriginGate
from lqrfl_ros.tools.recorder import (IK_CARTESIAN_PATH, IK_JOINT_TRAJECTORY, message_class,
                                      message_definition, qos_for, SUITE_TOPICS, type_name)
from nav_msgs.msg import Path as PathMsg
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosidl_parser import definition
from trajectory_msgs.msg import JointTrajectory

DEFAULT_PORT = 8765
# What a client may publish, and as which type (names relative: in the suite's namespace).
CLIENT_TOPICS = {
    topics.TARGET_POINT: PointStamped,
    IK_JOINT_TRAJECTORY: JointTrajectory,
    IK_CARTESIAN_PATH: PathMsg,
}
CLIENT_ENCODINGS = ('cdr', 'json')
# How often client messages are handed to ROS (s).
CLIENT_POLL_PERIOD = 0.02
# The longest refused origin quoted in the log (characters).
ORIGIN_LOG_LENGTH = 100


class ClientMessageError(ValueError):
    """A client message that cannot be published; the text says why."""


_STRINGS = (definition.AbstractString, definition.AbstractWString)


def _field_value(slot, value):
    """
    Return ``value`` checked (and converted) for a field of type ``slot``.

    rclpy's message setters check nothing unless asked to (ROS_PYTHON_CHECK_FIELDS), and a
    wrong type would be serialized as garbage, so every value is checked here.
    """
    nested = message_class(slot)
    if nested is not None:
        return message_from_dict(nested, value)
    if isinstance(slot, definition.AbstractNestedType):
        if not isinstance(value, list):
            raise ClientMessageError(f'expected a list, got {value!r}')
        return [_field_value(slot.value_type, item) for item in value]
    if isinstance(slot, _STRINGS):
        if not isinstance(value, str):
            raise ClientMessageError(f'expected a string, got {value!r}')
        return value
    kind = slot.typename
    if kind == 'boolean':
        if not isinstance(value, bool):
            raise ClientMessageError(f'expected true or false, got {value!r}')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ClientMessageError(f'expected a number ({kind}), got {value!r}')
    if kind in ('float', 'double'):
        return float(value)
    if not isinstance(value, int):
        raise ClientMessageError(f'expected an integer ({kind}), got {value!r}')
    return value


def message_from_dict(msg_type, values):
    """
    Return a ``msg_type`` message with the fields of ``values`` (a decoded JSON object).

    Nested messages and sequences are filled recursively, every value checked against its
    field's type; fields left out keep their defaults.

    :raises ClientMessageError: for an unknown field or a value of the wrong type.
    """
    if not isinstance(values, dict):
        raise ClientMessageError(f'{msg_type.__name__} must be a JSON object, got {values!r}')
    msg = msg_type()
    fields = dict(zip(msg_type.get_fields_and_field_types(), msg_type.SLOT_TYPES))
    for name, value in values.items():
        if name not in fields:
            raise ClientMessageError(f'{msg_type.__name__} has no field {name!r}; fields: '
                                     f'{sorted(fields)}')
        try:
            setattr(msg, name, _field_value(fields[name], value))
        except (AssertionError, TypeError, ValueError) as exc:
            # With ROS_PYTHON_CHECK_FIELDS set, rclpy's setters check with assert.
            raise ClientMessageError(f'{msg_type.__name__}.{name}: {exc}') from exc
    return msg


class _Listener(ServerListener):
    """The server listener: client publishing handed to the bridge, the rest as by default."""

    def __init__(self, bridge):
        self.on_client_advertise = bridge.on_client_advertise
        self.on_client_unadvertise = bridge.on_client_unadvertise
        self.on_message_data = bridge.on_message_data


class FoxgloveBridge(Node):
    """
    The suite's topics on a Foxglove WebSocket server (node ``lqrfl_foxglove``).

    ``port`` 0 picks a free one (read it from :attr:`port`). Web pages may connect from the
    Foxglove app's origins and ``allowed_origins``; clients may publish only with
    ``publish``. Call :meth:`close` (or ``on_shutdown``) to stop the server.
    """

    def __init__(self, port=DEFAULT_PORT, host='127.0.0.1', topics_to_serve=None,
                 publish=False, allowed_origins=(), **kwargs):
        super().__init__('lqrfl_foxglove', **kwargs)
        self.server = self.gate = None
        served = dict(SUITE_TOPICS if topics_to_serve is None else topics_to_serve)
        self._foxglove_context = foxglove.Context()
        self.channels = {}
        for topic, msg_type in served.items():
            name = self.resolve_topic_name(topic)
            schema = foxglove.Schema(name=type_name(msg_type), encoding='ros2msg',
                                     data=message_definition(msg_type).encode('utf-8'))
            channel = foxglove.Channel(name, schema=schema, message_encoding='cdr',
                                       context=self._foxglove_context)
            self.channels[name] = channel
            self.create_subscription(msg_type, name, self._forwarder(channel), qos_for(topic),
                                     raw=True)
        # By resolved name: a client advertises the names the server's channels have.
        self.publish = publish
        self._client_publishers = {
            self.resolve_topic_name(topic): (self.create_publisher(msg_type, topic, STREAM_QOS),
                                             msg_type)
            for topic, msg_type in CLIENT_TOPICS.items()} if publish else {}
        self._client_channels = {}
        self._incoming = queue.SimpleQueue()
        # A steady-clock poll: the EventsExecutor takes no guard conditions.
        self.create_timer(CLIENT_POLL_PERIOD, self._publish_incoming,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.published = 0
        self.dropped = 0
        self.refused_connections = 0
        self._refusal_log = LogLimiter()
        self.server = foxglove.start_server(
            name='lqrfl_ros', host='127.0.0.1', port=0,
            capabilities=[Capability.ClientPublish] if publish else [],
            supported_encodings=list(CLIENT_ENCODINGS), server_listener=_Listener(self),
            context=self._foxglove_context)
        try:
            self.gate = OriginGate(self.server.port, host, port,
                                   (*FOXGLOVE_APP_ORIGINS, *allowed_origins), self._on_refused)
        except BaseException:
            self.close()
            raise
        self.port = self.gate.port
        self.get_logger().info(
            f'Foxglove WebSocket server on ws://{host}:{self.port} ({len(self.channels)} '
            f'topics; web pages of {sorted(self.gate.allowed)} may connect; clients '
            + ('may publish' if publish else 'may not publish: --foxglove-publish') + ')')

    def _on_refused(self, origins):
        """Count and log a refused connection (on the gate's thread, rate-limited)."""
        self.refused_connections += 1
        held = self._refusal_log.admit('refused_origin', 'refused')
        if held is not None:
            quoted = [origin[:ORIGIN_LOG_LENGTH] for origin in origins]
            self.get_logger().warning(with_held(
                f'refused a WebSocket connection from the web origin(s) {quoted}: allow one '
                'with --foxglove-allow-origin', held, self._refusal_log.period))

    @staticmethod
    def _forwarder(channel):
        log, has_sinks, clock = channel.log, channel.has_sinks, time.time_ns

        def forward(data):
            if has_sinks():
                log(data, log_time=clock())
        return forward

    # The server's callbacks (the ServerListener protocol, through _Listener): on the
    # server's thread, so they only record and queue.
    def on_client_advertise(self, client, channel):
        """Accept a client channel on a topic of :data:`CLIENT_TOPICS`, in a known encoding."""
        if not self.publish:
            self.get_logger().warning(
                f'client {client.id} advertised {channel.topic!r}, but clients may not '
                'publish (lqrfl run --foxglove-publish allows it): its messages are dropped')
            return
        if (channel.topic not in self._client_publishers
                or channel.encoding not in CLIENT_ENCODINGS):
            self.get_logger().warning(
                f'client {client.id} advertised {channel.topic!r} in {channel.encoding!r}; '
                f'clients may publish on {sorted(self._client_publishers)} in '
                f'{list(CLIENT_ENCODINGS)}: its messages are dropped')
            return
        self._client_channels[(client.id, channel.id)] = (channel.topic, channel.encoding)

    def on_client_unadvertise(self, client, client_channel_id):
        """Forget a client channel."""
        self._client_channels.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id, data):
        """Queue a client message for the executor's thread."""
        if not self.publish:
            self.dropped += 1  # no channel was accepted, and none is logged per message
            return
        self._incoming.put((self._client_channels.get((client.id, client_channel_id)),
                            bytes(data)))

    def _publish_incoming(self):
        while True:
            try:
                channel, data = self._incoming.get_nowait()
            except queue.Empty:
                return
            try:
                if channel is None:
                    raise ClientMessageError('on a channel not accepted (see above)')
                topic, encoding = channel
                publisher, msg_type = self._client_publishers[topic]
                if encoding == 'cdr':
                    message = deserialize_message(data, msg_type)
                else:
                    message = message_from_dict(msg_type, json.loads(data))
            except (ClientMessageError, RuntimeError, ValueError) as exc:
                # deserialize_message raises RuntimeError for bytes that are not the type.
                self.dropped += 1
                self.get_logger().warning(f'dropped a client message: {exc}')
                continue
            publisher.publish(message)
            self.published += 1

    def close(self):
        """Stop the gate and the server (idempotent)."""
        if self.gate is not None:
            self.gate.close()
            self.gate = None
        if self.server is not None:
            self.server.stop()
            self.server = None

    def on_shutdown(self):
        """Stop the server (called by ``shutdown_nodes``)."""
        self.close()

    def destroy_node(self):
        """Stop the server, then destroy the node."""
        if hasattr(self, 'gate'):
            self.close()
        return super().destroy_node()


def serving(**options):
    """
    Return ``make(ros_args)`` of a FoxgloveBridge of ``options``: a ``run_suite`` listener.

    A bridge that cannot serve (the port is in use, say) is a SuiteError with the reason.
    """
    def make(ros_args):
        try:
            return FoxgloveBridge(**options, cli_args=ros_args)
        except (RuntimeError, OSError) as exc:
            # foxglove-sdk's error, or the origin gate's bind.
            reason = os.strerror(exc.errno) if getattr(exc, 'errno', None) else exc
            raise SuiteError(f'cannot serve Foxglove on port '
                             f'{options.get("port", DEFAULT_PORT)}: {reason}') from None
    return make
