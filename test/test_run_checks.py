"""
``lqrfl run``: names and ports rcl or the OS would not take, and the rates of each mode.

Each is refused with one line and exit 2; a constraint of one time mode applies in that
mode only.
"""

import socket
import subprocess
import sys

from lqrfl_ros.cli.main import main
from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.suite.namespaces import LONGEST_NAME
import pytest
from test_namespaces import REPO, RUN_TIMEOUT


def lqrfl_run(*args):
    """Run ``lqrfl run`` with ``args`` to its end; return the CompletedProcess."""
    return subprocess.run([sys.executable, '-m', 'lqrfl_ros.cli.main', 'run', *args], cwd=REPO,
                          capture_output=True, text=True, timeout=RUN_TIMEOUT)


def assert_one_error_line(stderr, *parts):
    errors = [line for line in stderr.splitlines() if 'error:' in line]
    assert len(errors) == 1 and 'Traceback' not in stderr, stderr
    for part in parts:
        assert part in errors[0], errors[0]


@pytest.mark.parametrize('namespace, reason', [
    ('a__b', 'is not a ROS namespace'),
    ('arm\n', 'is not a ROS namespace'),
    ('a' * 300, 'a namespace of 300 characters is too long'),
])
def test_a_namespace_rcl_refuses_is_one_line_and_exit_2(capsys, namespace, reason):
    # Refused before the middleware starts (rcl would raise on its remapping or its params).
    assert main(['run', '--namespace', namespace, '--duration', '0.1']) == 2
    assert_one_error_line(capsys.readouterr().err, 'lqrfl run: error: ', reason)


@pytest.mark.parametrize('port', ['70000', '-1', 'http'])
def test_a_port_that_is_no_port_is_one_line_and_exit_2(capsys, port):
    with pytest.raises(SystemExit) as stop:
        main(['run', '--foxglove', port])
    assert stop.value.code == 2
    assert_one_error_line(capsys.readouterr().err, 'argument --foxglove: ')


@pytest.mark.ros
@pytest.mark.slow
def test_a_port_in_use_is_one_line_and_exit_2():
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = lqrfl_run('--foxglove', str(port), '--duration', '0.1', '--no-viz')
    assert result.returncode == 2, result.stderr
    assert_one_error_line(result.stderr, f'cannot serve Foxglove on port {port}: ',
                          'Address already in use')


@pytest.mark.ros
@pytest.mark.slow
def test_a_clock_rate_of_lockstep_constrains_lockstep_only():
    # /clock (100 Hz) must divide the state rate in lockstep, where the plant publishes it.
    args = ['--control-rate', '250', '--supervisor-rate', '50', '--duration', '0.2', '--no-viz']
    result = lqrfl_run('--mode', 'realtime', *args)
    assert result.returncode == 0, result.stderr
    result = lqrfl_run('--mode', 'lockstep', *args)
    assert result.returncode == 2, result.stderr
    assert_one_error_line(result.stderr, 'must be an integer multiple of the clock rate')


@pytest.mark.ros
def test_the_longest_name_of_the_suite_is_the_one_the_namespace_check_uses(ros):
    args = ['--ros-args', '-r', '__ns:=/n']
    for spec in NODES.values():
        ros.add(spec.node_class(cli_args=args))

    def names():
        return [name for name, _ in ros.probe.get_topic_names_and_types()
                + ros.probe.get_service_names_and_types() if name.startswith('/n/')]
    assert ros.spin_until(lambda: f'/n/{LONGEST_NAME}' in names())
    assert max(map(len, names())) == len(f'/n/{LONGEST_NAME}')
