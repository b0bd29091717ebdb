"""The numba kernels: every one is compiled by ``python -m lqrfl_ros.core.compiled``."""

from pathlib import Path
import subprocess
import sys

from lqrfl_ros.core.compiled import KERNEL_MODULES

PACKAGE = Path(__file__).resolve().parents[1] / 'lqrfl_ros'


def test_every_module_with_a_kernel_is_listed():
    defining = sorted('.'.join(('lqrfl_ros',) + path.relative_to(PACKAGE).with_suffix('').parts)
                      for path in PACKAGE.rglob('*.py') if 'numba.njit' in path.read_text())
    assert defining == sorted(KERNEL_MODULES)


def test_the_command_makes_every_kernel_ready():
    shown = subprocess.run([sys.executable, '-m', 'lqrfl_ros.core.compiled'],
                           capture_output=True, text=True, check=True, timeout=600)
    ready = [line.split(':')[0] for line in shown.stdout.splitlines()]
    assert ready == list(KERNEL_MODULES)
