"""Per-node health: a level, a reason and counters, published as a DiagnosticArray."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lqrfl_ros.ros.log_limit import bounded, LogLimiter
from lqrfl_ros.ros.qos import STREAM_QOS
from lqrfl_ros.ros.schedule import PhasedTimer
from lqrfl_ros.ros.topics import DIAGNOSTICS
from rclpy.clock import Clock, ClockType

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
# Each reason of a log line goes out at most once per this many seconds.
LOG_PERIOD = 5.0
# The diagnostic level of each level name of the ROS-free core (core/control/safety.py).
LEVELS = {'OK': OK, 'WARN': WARN, 'ERROR': ERROR}


class Health:
    """
    Health of one node, published on ``/diagnostics`` once a second.

    It goes out ``phase`` seconds past each whole second of the system clock (see
    ``schedule``): the node clock in realtime; in lockstep the node clock is the simulated
    time, which stands still while the loop waits, and the report must go on then too.

    ``refuse(kind, reason)`` counts a rejected input and logs why. Every line this goes
    through a :class:`~lqrfl_ros.ros.log_limit.LogLimiter`: a new reason at once, each
    reason repeated at most once per ``LOG_PERIOD``, a few lines of one kind per
    ``LOG_PERIOD`` at most, each line cut to a few hundred characters, so a flood of bad
    messages does not flood the log.
    """

    def __init__(self, node, phase, period=1.0):
        self._node = node
        self._publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS, STREAM_QOS)
        self.level, self.message = OK, 'running'
        self.counters = {}
        self.values = {}
        self._sources = []
        self._timer = PhasedTimer(node, period, self.publish, phase,
                                  clock=Clock(clock_type=ClockType.SYSTEM_TIME))
        self._limiter = LogLimiter(LOG_PERIOD)

    def log(self, level, kind, text):
        """Log ``text`` at ``level`` unless its reason of ``kind`` went out recently."""
        text = self._limiter.line(kind, text)
        if text is None:
            return
        # rclpy refuses one call site logging at several severities: one line each.
        log = self._node.get_logger()
        if level == OK:
            log.info(text)
        elif level == WARN:
            log.warning(text)
        else:
            log.error(text)

    def report(self, level, message):
        """Set the level and reason; log when they change (rate-limited per reason)."""
        message = bounded(message)
        if (level, message) != (self.level, self.message):
            self.log(level, f'report {level}', message)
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
        self.log(WARN, f'refused {kind}', f'refused {kind} (#{total}): {reason}')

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
