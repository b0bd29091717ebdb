"""The ament pep257 linter as a test, as ROS Python packages run it."""

from ament_pep257.main import main
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=['setup.py', 'lqrfl_ros', 'test'])
    assert rc == 0, 'Found code style errors / warnings'
