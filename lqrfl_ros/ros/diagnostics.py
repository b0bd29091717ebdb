"""Per-node health: a level, a reason and counters, published as a DiagnosticArray."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lqrfl_ros.ros.qos import STREAM_QOS
from lqrfl_ros.ros.schedule import PhasedTimer
from lqrfl_ros.ros.topics import DIAGNOSTICS

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
# The diagnostic level of each level name of the ROS-free core (core/control/safety.py).
LEVELS = {'OK': OK, 'WARN': WARN, 'ERROR': ERROR}


class Health:
    """
    Health of one node, published on ``/diagnostics`` once a second.

    It goes out ``phase`` seconds past each whole second of the node clock (see ``schedule``).

    ``refuse(kind, reason)`` counts a rejected input and logs the first of each kind (and
    then every 100th) so a flood of bad messages does not flood the log.
    """

    def __init__(self, node, phase, period=1.0):
        self._node = node
        self._publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS, STREAM_QOS)
        self.level, self.message = OK, 'running'
        self.counters = {}
        self.values = {}
        self._sources = []
        self._timer = PhasedTimer(node, period, self.publish, phase)

    def report(self, level, message):
        """Set the level and reason; log when they change."""
        if (level, message) != (self.level, self.message):
            # rclpy refuses one call site logging at several severities: one line each.
            log = self._node.get_logger()
            if level == OK:
                log.info(message)
            elif level == WARN:
                log.warning(message)
            else:
                log.error(message)
        self.level, self.message = level, message

    def add_source(self, values):
        """Add a callable whose ``{key: value}`` joins the status each time it is built."""
        self._sources.append(values)

    def count(self, key, amount=1):
        """Increment counter ``key``."""
        self.counters[key] = self.counters.get(key, 0) + amount

    def refuse(self, kind, reason):
        """Count a refused input of ``kind`` and log why."""
        self.count(f'refused_{kind}')
        total = self.counters[f'refused_{kind}']
        if total == 1 or total % 100 == 0:
            self._node.get_logger().warning(f'refused {kind} (#{total}): {reason}')

    def status(self):
        """Return the DiagnosticStatus of this node."""
        pairs = {**{k: str(v) for k, v in self.counters.items()},
                 **{k: str(v) for k, v in self.values.items()}}
        for source in self._sources:
            pairs.update({k: str(v) for k, v in source().items()})
        return DiagnosticStatus(level=self.level, name=self._node.get_fully_qualified_name(),
                                message=self.message, hardware_id='lqrfl_ros',
                                values=[KeyValue(key=k, value=v)
                                        for k, v in sorted(pairs.items())])

    def publish(self):
        """Publish the status now."""
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [self.status()]
        self._publisher.publish(msg)
