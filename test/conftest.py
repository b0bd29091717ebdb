"""
Test isolation for DDS: every test session gets its own ROS domain, localhost only.

Set before any test imports rclpy, so parallel sessions (or another suite running on the
machine) never see each other's topics. The transport is the suite's UDPv4 (see
``lqrfl_ros.ros.transport``) in this process too: the tests kill node processes, and no
participant here may share shared-memory ports with them.
"""

from collections import Counter
import os

from lqrfl_ros.ros.transport import prefer_udp
import pytest  # pytest does not load rclpy: the lines below still come first

# Domain ids 1..100 stay clear of the default 0 and within Fast DDS's port range. A
# pytest-xdist worker inherits the domain of the session that started it and takes the
# one its number past it (gw0 the same, gw1 the next), so no two workers share one.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
WORKER = int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0')[2:])
if WORKER:
    os.environ['ROS_DOMAIN_ID'] = str(1 + (int(os.environ['ROS_DOMAIN_ID']) - 1 + WORKER) % 100)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
prefer_udp()


def pytest_collection_modifyitems(config, items):
    """
    Put the files with the most ``slow`` tests first, each file's tests in their order.

    ``make test`` hands the workers one file at a time, in this order: the longest file
    then starts at once instead of after the quick ones.
    """
    slow = Counter(item.path for item in items if item.get_closest_marker('slow'))
    items.sort(key=lambda item: -slow[item.path])


@pytest.fixture(autouse=True)
def no_participant_outlives_its_test():
    """Fail a test that leaves a DDS participant in this process (see ros_harness)."""
    yield
    from ros_harness import participants
    left = participants()
    assert not left, f'DDS participants left alive by this test: {left}'


@pytest.fixture
def ros():
    """Yield a ros_harness.RosHarness: a fresh rclpy context, executor and probe node."""
    # Imported here so rclpy loads only after the environment above is set.
    from ros_harness import RosHarness
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
