"""
Several suites on one DDS domain: namespaces, and who stops when two share one.

Two suites in one namespace of one domain would mix their messages. Each suite announces
when it started on the latched topic ``suite_started`` of its namespace
(std_msgs/Header: the start time, and who it is), and watches the graph for plant_sim
nodes there. The suite that came later stops; the one that was there first runs on. A
suite looks for :data:`CONFLICT_LOOK` seconds before it starts any node, so that, as far
as discovery allows, a later suite stops before it has sent the first one's arm anything.
"""

import os
import re
import socket
import time

from lqrfl_ros.ros import topics
from lqrfl_ros.ros.modes import ns_to_stamp, stamp_ns
from lqrfl_ros.ros.qos import LATCHED_QOS
from rclpy.exceptions import NameValidationException
from rclpy.validate_full_topic_name import validate_full_topic_name
from std_msgs.msg import Header

# A namespace: '/'-separated names of letters, digits and '_', none starting with a digit,
# and no '__' (rcl's remapping rules, by which a namespace reaches the nodes, read '__' as
# the start of a token such as '__ns').
_NAMESPACE = re.compile(r'(/[A-Za-z_][A-Za-z0-9_]*)+')
# The longest name the suite makes under its namespace (a parameter service of a node): a
# namespace is as long as rcl takes only if this name under it is too.
LONGEST_NAME = 'fuzzy_supervisor/set_parameters_atomically'
SUITE_STARTED = 'suite_started'
# How long after start-up a suite looks for another plant in its namespace (s):
# discovering the other participants of a domain takes a second or two, more on a loaded
# machine.
CONFLICT_WINDOW = 5.0
# How long of that window a suite looks before it starts its nodes (s): discovery takes a
# fraction of a second, or a few seconds when the new participant's first announcements go
# unanswered and the next periodic ones find it.
CONFLICT_LOOK = 3.0
# How long a second plant may be in the graph before its suite's announcement must have
# come (s); a plant without one (started by hand) counts as earlier than this suite.
ANNOUNCEMENT_GRACE = 1.0


def check_namespace(namespace):
    """Return ``namespace`` as an absolute ROS namespace ('' for the root), or raise."""
    if not namespace or namespace == '/':
        return ''
    absolute = (namespace if namespace.startswith('/') else f'/{namespace}').rstrip('/')
    if not _NAMESPACE.fullmatch(absolute) or '__' in absolute:
        raise ValueError(f'namespace {namespace!r} is not a ROS namespace: names of letters, '
                         "digits and '_' separated by '/', none starting with a digit, and "
                         "no '__'")
    try:
        validate_full_topic_name(f'{absolute}/{LONGEST_NAME}', is_service=True)
    except NameValidationException as exc:
        rcl = str(exc).splitlines()[0].rstrip(':')
        raise ValueError(f'a namespace of {len(namespace)} characters is too long: the names of '
                         f'the suite under it would be up to '
                         f'{len(absolute) + 1 + len(LONGEST_NAME)} characters ({rcl})') from None
    return absolute


def namespace_arguments(namespace):
    """Return the ROS arguments that put a node, and its /clock, into ``namespace``."""
    if not namespace:
        return []
    return ['-r', f'__ns:={namespace}', '-r', f'{topics.CLOCK}:={topics.CLOCK.lstrip("/")}']


class ConflictWatch:
    """
    Decides whether this suite must stop, from what it has seen (no ROS here).

    ``me`` is ``(start time ns, identity)``; announcements and plant counts come in as
    they are seen. This suite stops if a suite announced an earlier start, or if more
    plants are in the graph than later suites have announced themselves, for longer than
    :data:`ANNOUNCEMENT_GRACE`.
    """

    def __init__(self, me, grace=ANNOUNCEMENT_GRACE):
        """Watch for the suite ``me``."""
        self.me, self.grace = me, grace
        self.earlier = None
        self.later = set()
        self._crowded_since = None

    def announced(self, other):
        """Take another suite's ``(start time ns, identity)``."""
        if other == self.me or other[1] == self.me[1]:
            return
        if other < self.me:
            self.earlier = other
        else:
            self.later.add(other[1])

    def must_stop(self, plants, now, mine=1):
        """
        Return True if this suite must stop, with ``plants`` plant_sim nodes seen now.

        :param mine: how many of them are this suite's own (0 before it has started).
        """
        if self.earlier is not None:
            return True
        if plants - mine <= len(self.later):
            self._crowded_since = None
            return False
        if self._crowded_since is None:
            self._crowded_since = now
        return now - self._crowded_since > self.grace


class PlantConflict:
    """The ROS side of a :class:`ConflictWatch`, on ``node`` (the suite's probe)."""

    def __init__(self, node, namespace):
        """Announce this suite and start watching for :data:`CONFLICT_WINDOW` seconds."""
        self._node, self._namespace = node, namespace or '/'
        start = time.time_ns()
        self._watch = ConflictWatch((start, f'{socket.gethostname()}:{os.getpid()}'))
        now = time.monotonic()
        self._looked, self._until = now + CONFLICT_LOOK, now + CONFLICT_WINDOW
        self._next = 0.0
        self._started = False
        node.create_subscription(Header, SUITE_STARTED, self._on_started, LATCHED_QOS)
        node.create_publisher(Header, SUITE_STARTED, LATCHED_QOS).publish(
            Header(stamp=ns_to_stamp(start), frame_id=self._watch.me[1]))

    def _on_started(self, msg):
        self._watch.announced((stamp_ns(msg.stamp), msg.frame_id))

    def looked(self):
        """Return True once the look before the start has passed."""
        return time.monotonic() > self._looked

    def started(self):
        """Take note that this suite's nodes (its plant among them) have been started."""
        self._started = True

    def watching(self):
        """Return True until the window has passed."""
        return time.monotonic() <= self._until

    def found(self):
        """Return the reason to stop, or None (asks the graph a few times a second)."""
        now = time.monotonic()
        if now > self._until or now < self._next:
            return None
        self._next = now + 0.2
        plants = sum(1 for name, namespace in self._node.get_node_names_and_namespaces()
                     if name == 'plant_sim' and namespace == self._namespace)
        if not self._watch.must_stop(plants, now, mine=int(self._started)):
            return None
        domain = os.environ.get('ROS_DOMAIN_ID', '0')
        return (f'another plant_sim runs in namespace {self._namespace!r} on ROS_DOMAIN_ID '
                f'{domain}: the two suites would mix their messages; start this one with '
                '--namespace NAME or another ROS_DOMAIN_ID')
