"""
Test isolation for DDS: every test session gets its own ROS domain, localhost only.

Set before any test imports rclpy, so parallel sessions (or another suite running on the
machine) never see each other's topics.
"""

import os

import pytest  # pytest does not load rclpy: the lines below still come first

# Domain ids 1..100 stay clear of the default 0 and within Fast DDS's port range.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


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
