"""
Shared helpers of the ROS node tests: a fresh rclpy context per test and a probe node.

The ``ros`` fixture (defined in ``conftest.py``, built here) gives every test a
:class:`RosHarness`: ``rclpy.init()`` on entry, ``rclpy.try_shutdown()`` on exit, one
executor holding the node under test and a probe node that publishes and records the test
messages. Waits poll a predicate with a generous timeout and never assert on timing, so the
tests pass on a loaded machine.
"""

import os
import time

from lqrfl_ros.ros.modes import ns_to_stamp
from lqrfl_ros.ros.qos import STREAM_QOS
from lqrfl_ros.ros.spin import make_executor
import rclpy

# Generous: discovery plus a few callbacks on a loaded 2-core machine.
TIMEOUT = 20.0
SPIN_STEP = 0.02


def spin_until(executor, predicate, timeout=TIMEOUT):
    """Spin ``executor`` until ``predicate()`` holds or ``timeout`` passes; return it."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return bool(predicate())
        executor.spin_once(timeout_sec=SPIN_STEP)
    return True


def participants():
    """
    Return this process's Fast DDS participants, by their event threads ('dds.ev.N').

    A participant outlives its test only if something of it was left to the garbage
    collector; a collection during a later test then deletes it while that test's
    participant talks to it in the same process, where Fast DDS can deadlock.
    """
    names = []
    for task in os.listdir('/proc/self/task'):
        try:
            with open(f'/proc/self/task/{task}/comm') as comm:
                names.append(comm.read().strip())
        except OSError:  # the thread ended meanwhile
            pass
    return sorted(name for name in names if name.startswith('dds.ev.'))


def stamp(seconds):
    """Return ``seconds`` as a ``builtin_interfaces/Time``."""
    return ns_to_stamp(int(round(seconds * 1e9)))


class Inbox(list):
    """The messages received on one topic, oldest first."""

    def __init__(self, subscription=None):
        super().__init__()
        self.subscription = subscription

    @property
    def latest(self):
        """Return the newest message, or None."""
        return self[-1] if self else None


class RosHarness:
    """One rclpy context, one executor, a probe node and the nodes under test."""

    def __init__(self, executor='events'):
        rclpy.init()
        self.executor = make_executor(executor)
        self.probe = rclpy.create_node('lqrfl_test_probe')
        self.executor.add_node(self.probe)
        self.nodes = []

    def close(self):
        """Destroy every node and shut the context down."""
        for node in self.executor.get_nodes():
            self.executor.remove_node(node)
        for node in self.nodes + [self.probe]:
            node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown()

    def add(self, node):
        """Spin ``node`` on the executor from now on; return it."""
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def publisher(self, msg_type, topic, qos=STREAM_QOS):
        """Return a probe publisher."""
        return self.probe.create_publisher(msg_type, topic, qos)

    def inbox(self, msg_type, topic, qos=STREAM_QOS):
        """Subscribe the probe to ``topic``; return the Inbox its messages go into."""
        box = Inbox()
        box.subscription = self.probe.create_subscription(msg_type, topic, box.append, qos)
        return box

    def spin_until(self, predicate, timeout=TIMEOUT):
        """Spin until ``predicate()`` holds or ``timeout`` passes; return it."""
        return spin_until(self.executor, predicate, timeout)

    def spin_for(self, seconds):
        """Spin for ``seconds`` (to let messages that should not come have their chance)."""
        deadline = time.monotonic() + seconds
        spin_until(self.executor, lambda: time.monotonic() > deadline, seconds + 1.0)

    def wait_matched(self, *endpoints, timeout=TIMEOUT):
        """Wait until every probe publisher / subscription has a peer; return success."""
        def matched():
            return all((e.get_subscription_count() if hasattr(e, 'get_subscription_count')
                        else e.get_publisher_count()) >= 1 for e in endpoints)
        return self.spin_until(matched, timeout)

    def publish_until(self, publisher, msg, predicate, timeout=TIMEOUT, period=0.05):
        """
        Publish ``msg`` every ``period`` seconds while spinning until ``predicate()`` holds.

        For messages whose repetition is harmless; covers the discovery race of a first
        message. ``msg`` may be a callable returning the message to send.
        """
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return bool(predicate())
            publisher.publish(msg() if callable(msg) else msg)
            next_send = time.monotonic() + period
            spin_until(self.executor, lambda: predicate() or time.monotonic() > next_send,
                       period + 1.0)
        return True
