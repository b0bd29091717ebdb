"""
Record the suite's topics into an MCAP file that Foxglove and the ``mcap`` tools open.

Messages are taken serialized (``raw=True``) and written unchanged as CDR, each channel with a
``ros2msg`` schema holding the full message definition (the ``.msg`` text followed by every
type it uses, as rosbag2 writes it). The subscription callback only queues the bytes and the
receive time; a writer thread encodes the records and compresses the chunks, so recording
costs the 1 kHz loop little more than the delivery of the messages. The writer thread
closes a chunk and syncs the file at least once a second (``mcap_file.McapFile``), so a
recorder killed before it finishes the file loses the messages of its last second, and any
still waiting in its queue; ``lqrfl recover`` turns what it left into a finished file.

Times: ``log_time`` is the receive time (UNIX ns); ``publish_time`` is the header stamp for
messages that start with a ``std_msgs/Header`` (sim time in lockstep mode) and the receive
time otherwise.
"""

import importlib
import os
from pathlib import Path
import queue
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from lqrfl_ros.ros import topics
from lqrfl_ros.ros.cdr import header_stamp_ns
from lqrfl_ros.ros.qos import LATCHED_QOS, LISTENER_QOS
from lqrfl_ros.tools.mcap_file import check_compression, McapFile
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from rosidl_parser import definition
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

# ik_trajectory's inputs, named from outside that node (``~/`` would be the recorder's own),
# relative so that they follow the suite's namespace.
IK_JOINT_TRAJECTORY = 'ik_trajectory/' + topics.JOINT_TRAJECTORY[2:]
IK_CARTESIAN_PATH = 'ik_trajectory/' + topics.CARTESIAN_PATH[2:]

# Every topic of the suite and its message type.
SUITE_TOPICS = {
    topics.JOINT_STATES: JointState,
    topics.DESIRED_JOINT_STATES: JointState,
    topics.DESIRED_TRAJECTORY_POINT: JointTrajectory,
    topics.JOINT_TORQUE_CMD: Float64MultiArray,
    topics.LQR_WEIGHTS: Float64MultiArray,
    topics.LQR_GAIN: Float64MultiArray,
    topics.TARGET_POINT: PointStamped,
    topics.TRAJECTORY_GOAL: PointStamped,
    IK_JOINT_TRAJECTORY: JointTrajectory,
    IK_CARTESIAN_PATH: PathMsg,
    topics.ARM_MARKERS: MarkerArray,
    topics.CLOCK: Clock,
    topics.DIAGNOSTICS: DiagnosticArray,
}

LATCHED_TOPICS = frozenset({topics.LQR_WEIGHTS, topics.LQR_GAIN, topics.TRAJECTORY_GOAL})

SEPARATOR = '=' * 80

# IDL basic type (as in SLOT_TYPES) -> .msg type.
_MSG_BASIC_TYPES = {
    'boolean': 'bool', 'octet': 'byte', 'char': 'char',
    'int8': 'int8', 'uint8': 'uint8', 'int16': 'int16', 'uint16': 'uint16',
    'int32': 'int32', 'uint32': 'uint32', 'int64': 'int64', 'uint64': 'uint64',
    'short': 'int16', 'unsigned short': 'uint16', 'long': 'int32', 'unsigned long': 'uint32',
    'long long': 'int64', 'unsigned long long': 'uint64',
    'float': 'float32', 'double': 'float64',
}

_HEADER = ('std_msgs', 'Header')
_STOP = object()


def qos_for(topic):
    """Return the QoS the recorder subscribes ``topic`` with (the topic's own durability)."""
    if topic in LATCHED_TOPICS:
        return LATCHED_QOS
    return LISTENER_QOS


def _check_message_type(msg_type):
    if not (isinstance(msg_type, type) and hasattr(msg_type, 'SLOT_TYPES')
            and hasattr(msg_type, 'get_fields_and_field_types')):
        raise TypeError(f'{msg_type!r} is not a ROS message class')


def type_name(msg_type):
    """Return ``pkg/msg/Type`` of a message class, e.g. ``sensor_msgs/msg/JointState``."""
    _check_message_type(msg_type)
    package, interface = msg_type.__module__.split('.')[:2]
    return f'{package}/{interface}/{msg_type.__name__}'


def message_class(slot):
    """Return the message class of a field of type ``slot``, or None for a basic type."""
    if not isinstance(slot, definition.NamespacedType):
        return None
    module = importlib.import_module('.'.join(slot.namespaces))
    return getattr(module, slot.name)


def _short_name(namespaced):
    return f'{namespaced.namespaces[0]}/{namespaced.name}'


def _msg_field_type(slot_type):
    """Return the .msg spelling of one SLOT_TYPES entry."""
    if isinstance(slot_type, definition.Array):
        return f'{_msg_field_type(slot_type.value_type)}[{slot_type.size}]'
    if isinstance(slot_type, definition.BoundedSequence):
        return f'{_msg_field_type(slot_type.value_type)}[<={slot_type.maximum_size}]'
    if isinstance(slot_type, definition.UnboundedSequence):
        return f'{_msg_field_type(slot_type.value_type)}[]'
    if isinstance(slot_type, definition.BoundedString):
        return f'string<={slot_type.maximum_size}'
    if isinstance(slot_type, definition.UnboundedString):
        return 'string'
    if isinstance(slot_type, definition.BoundedWString):
        return f'wstring<={slot_type.maximum_size}'
    if isinstance(slot_type, definition.UnboundedWString):
        return 'wstring'
    if isinstance(slot_type, definition.NamespacedType):
        return _short_name(slot_type)
    if isinstance(slot_type, definition.BasicType) and slot_type.typename in _MSG_BASIC_TYPES:
        return _MSG_BASIC_TYPES[slot_type.typename]
    raise TypeError(f'no .msg equivalent for the field type {slot_type!r}')


def generated_msg_text(msg_type):
    """
    Return a .msg text generated from a message class's fields (no comments, no constants).

    The fallback when the interface's ``.msg`` file is not installed: it describes the same
    CDR layout, which is all a reader needs to decode.
    """
    _check_message_type(msg_type)
    names = msg_type.get_fields_and_field_types().keys()
    lines = [f'{_msg_field_type(slot)} {name}'
             for slot, name in zip(msg_type.SLOT_TYPES, names)]
    return '\n'.join(lines) + '\n'


def _share_dirs(package_module):
    """Yield the ``share`` directories where an interface package's files may be installed."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            yield Path(prefix) / 'share'
    yield Path(sys.prefix) / 'share'
    module_file = getattr(package_module, '__file__', None)
    if module_file:
        for parent in Path(module_file).resolve().parents:
            yield parent / 'share'


def msg_file_text(msg_type, search_paths=None):
    """
    Return the installed ``.msg`` text of a message class, or None when not found.

    ``search_paths``: ``share`` directories to look in; default: ``$AMENT_PREFIX_PATH/share``,
    ``sys.prefix/share`` and the ``share`` directories above the Python package.
    """
    package, interface = msg_type.__module__.split('.')[:2]
    if search_paths is None:
        search_paths = _share_dirs(importlib.import_module(package))
    for share in search_paths:
        path = Path(share) / package / interface / f'{msg_type.__name__}.msg'
        if path.is_file():
            return path.read_text(encoding='utf-8')
    return None


def _dependencies(msg_type):
    """Return the message types ``msg_type`` uses, depth first, each once."""
    found = {}

    def visit(cls):
        for slot in cls.SLOT_TYPES:
            while isinstance(slot, definition.AbstractNestedType):
                slot = slot.value_type
            if isinstance(slot, definition.NamespacedType):
                name = _short_name(slot)
                if name not in found:
                    found[name] = message_class(slot)
                    visit(found[name])
    visit(msg_type)
    return found


def message_definition(msg_type, search_paths=None):
    """
    Return the full ros2msg definition of a message class (the MCAP ``ros2msg`` schema).

    That is the type's ``.msg`` text, then one block per type it uses (recursively)::

        ================================================================================
        MSG: std_msgs/Header
        <text of std_msgs/Header>

    Each text is the installed ``.msg`` file when found (see :func:`msg_file_text`) and is
    otherwise generated from the Python class (:func:`generated_msg_text`); ``search_paths=()``
    forces the generated text.
    """
    _check_message_type(msg_type)
    search_paths = None if search_paths is None else list(search_paths)

    def text(cls):
        found = msg_file_text(cls, search_paths)
        return (found if found is not None else generated_msg_text(cls)).rstrip('\n')
    blocks = [text(msg_type)]
    for name, cls in _dependencies(msg_type).items():
        blocks.append(f'{SEPARATOR}\nMSG: {name}\n{text(cls)}')
    return '\n'.join(blocks) + '\n'


def _starts_with_header(msg_type):
    first = msg_type.SLOT_TYPES[0] if msg_type.SLOT_TYPES else None
    return (isinstance(first, definition.NamespacedType)
            and (first.namespaces[0], first.name) == _HEADER)


class McapRecorder(Node):
    """
    Record topics into an MCAP file (node ``lqrfl_recorder``).

    ``topics_to_record``: ``{topic: message class}``, default :data:`SUITE_TOPICS`.
    ``compression``: ``'zstd'`` (default), ``'lz4'`` or ``'none'``. Call :meth:`close` (or
    ``on_shutdown``) to finish the file; an unfinished MCAP file has no summary, but holds
    every chunk up to its last second (see :func:`~lqrfl_ros.tools.mcap_file.recover`).
    """

    def __init__(self, path, topics_to_record=None, compression='zstd', **kwargs):
        check_compression(compression)
        topics_to_record = dict(SUITE_TOPICS if topics_to_record is None else topics_to_record)
        if not topics_to_record:
            raise ValueError('no topic to record')
        for msg_type in topics_to_record.values():
            _check_message_type(msg_type)
        definitions = {msg_type: message_definition(msg_type)
                       for msg_type in set(topics_to_record.values())}
        super().__init__('lqrfl_recorder', **kwargs)
        self.path = Path(path)
        try:
            self._mcap = McapFile(self.path, compression, library='lqrfl_ros recorder')
        except OSError:
            self.destroy_node()
            raise
        schema_ids = {msg_type: self._mcap.register_schema(type_name(msg_type), 'ros2msg',
                                                           text.encode('utf-8'))
                      for msg_type, text in definitions.items()}
        self._queue = queue.SimpleQueue()
        self._closed = False
        self._error = None
        self._counts = {}
        self._stamped = {}
        self._recorded = {}
        for topic, msg_type in topics_to_record.items():
            name = self.resolve_topic_name(topic)
            if name in self._recorded:
                raise ValueError(f'topic {name} given twice')
            channel_id = self._mcap.register_channel(name, 'cdr', schema_ids[msg_type])
            self._counts[channel_id] = 0
            self._stamped[channel_id] = _starts_with_header(msg_type)
            self._recorded[name] = self.create_subscription(
                msg_type, name, self._callback_for(channel_id), qos_for(topic), raw=True)
        self._thread = threading.Thread(target=self._write_loop, name='lqrfl_recorder_writer',
                                        daemon=True)
        self._thread.start()

    def _callback_for(self, channel_id):
        put = self._queue.put
        clock = time.time_ns

        def callback(data):
            put((channel_id, clock(), data))
        return callback

    def _write_loop(self):
        while True:
            # Waking when a sync is due puts the last chunk on disk even if the topics fall
            # silent.
            timeout = None if self._error is not None else self._mcap.seconds_to_sync()
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                item = None
            if item is _STOP:
                return
            if self._error is not None:
                continue
            try:
                if item is None:
                    self._mcap.sync_if_due()
                else:
                    self._write(*item)
            except (OSError, ValueError) as exc:
                self._error = exc
                self.get_logger().error(f'recording to {self.path} failed: {exc}')

    def _write(self, channel_id, log_time, data):
        publish_time = header_stamp_ns(data) if self._stamped[channel_id] else None
        self._mcap.add_message(channel_id, log_time, data,
                               log_time if publish_time is None else publish_time,
                               sequence=self._counts[channel_id])
        self._counts[channel_id] += 1

    @property
    def recorded_topics(self):
        """Return the resolved names of the recorded topics."""
        return list(self._recorded)

    @property
    def message_count(self):
        """Return the number of messages written so far."""
        return sum(self._counts.values())

    @property
    def closed(self):
        """Return True once the file is finished."""
        return self._closed

    def close(self):
        """
        Write what is queued, finish and close the file (idempotent).

        Messages arriving afterwards are ignored. Raises OSError if writing failed.
        """
        if self._closed:
            return
        self._closed = True
        for subscription in self._recorded.values():
            self.destroy_subscription(subscription)
        self._queue.put(_STOP)
        self._thread.join()
        try:
            if self._error is None:
                self._mcap.finish()
        except OSError as exc:
            self._error = exc
        finally:
            self._mcap.close()
        if self._error is not None:
            raise OSError(f'recording to {self.path} failed: {self._error}') from self._error

    def on_shutdown(self):
        """Finish the file (called by ``shutdown_nodes``)."""
        self.close()

    def destroy_node(self):
        """Finish the file, then destroy the node."""
        if hasattr(self, '_thread'):
            self.close()
        return super().destroy_node()


def recording(path):
    """Return ``make(ros_args)`` of a McapRecorder into ``path``: ``run_suite``'s recorder."""
    return lambda ros_args: McapRecorder(path, cli_args=ros_args)
