"""The ament flake8 linter as a test, as ROS Python packages run it."""

from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    # In a process of its own: flake8 forks its workers, and a fork of a test process whose
    # middleware threads ran the ROS tests can hang (a forked worker dies holding the pool's
    # task, and the pool waits for it for ever).
    result = subprocess.run([sys.executable, '-m', 'ament_flake8.main', 'setup.py', 'lqrfl_ros',
                             'test'], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
