"""Real-time settings: checks, refusal without permission, nodes and bootstrap."""

import gc
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import time
import weakref

from lqrfl_ros.core.sim.scenarios import get_scenario
from lqrfl_ros.nodes.registry import NODES
from lqrfl_ros.ros import realtime
from lqrfl_ros.ros.realtime import (check_cpu_latency, check_priority, CPU_LATENCY_DEVICE,
                                    cpu_latency_permitted, cpu_wakeup_latency, fifo_permitted,
                                    LatencyError, parse_cpus, PriorityError, realtime_priority,
                                    set_cpu_affinity, set_realtime_priority)
from lqrfl_ros.ros.spin import node_arguments, startup_heap_frozen
from lqrfl_ros.suite import bootstrap
from lqrfl_ros.suite.bootstrap import run_suite, SuiteConfig
from lqrfl_ros.suite.processes import CRITICAL_NODES, node_command
import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize('priority', [0, 1, 50, 99])
def test_priorities_in_range_are_accepted(priority):
    assert check_priority(priority) == priority


@pytest.mark.parametrize('priority', [-1, 100, 1.5, True, '50', None])
def test_priorities_out_of_range_are_refused(priority):
    with pytest.raises(PriorityError, match='integer 0..99'):
        check_priority(priority)


def test_priority_applies_inside_the_block_and_is_restored():
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    with realtime_priority(10) as problem:
        if problem is None:
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
            assert os.sched_getparam(0).sched_priority == 10
        else:
            assert 'cannot run at SCHED_FIFO priority 10' in problem
            assert os.sched_getscheduler(0) == before[0]
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_priority_zero_changes_nothing(monkeypatch):
    def refuse(*args):
        raise AssertionError('sched_setscheduler must not be called for priority 0')
    monkeypatch.setattr(realtime.os, 'sched_setscheduler', refuse)
    assert set_realtime_priority(0) is None


def test_refused_priority_is_reported_not_raised(monkeypatch):
    def refuse(*args):
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(realtime.os, 'sched_setscheduler', refuse)
    problem = set_realtime_priority(50)
    assert 'Operation not permitted' in problem
    assert 'ulimit -r' in problem


def test_node_arguments_take_priority_and_cpus_beside_ros_arguments():
    argv = ['plant_sim', '--rt-priority', '40', '--cpus', '0,1', '--ros-args', '-p',
            'publish_rate:=500.0']
    options = node_arguments(argv)
    assert (options.rt_priority, options.cpus) == (40, {0, 1})
    options = node_arguments(['plant_sim', '--ros-args', '-p', 'mode:=lockstep'])
    assert (options.rt_priority, options.cpus) == (0, set())


def test_node_arguments_take_a_cpu_latency():
    options = node_arguments(['plant_sim', '--cpu-latency-us', '0', '--ros-args'])
    assert options.cpu_latency_us == 0
    assert node_arguments(['plant_sim']).cpu_latency_us is None


@pytest.mark.parametrize('text, cpus', [('1', {1}), ('0,2', {0, 2}), ('3, 3', {3})])
def test_cpu_lists_parse(text, cpus):
    assert parse_cpus(text) == cpus


@pytest.mark.parametrize('text', ['', 'a', '1;2', '-1'])
def test_bad_cpu_lists_are_refused(text):
    with pytest.raises(ValueError, match='CPU'):
        parse_cpus(text)


def test_pinning_to_a_missing_cpu_is_reported_not_raised():
    before = os.sched_getaffinity(0)
    problem = set_cpu_affinity({4096})
    assert 'cannot pin to CPUs [4096]' in problem
    assert os.sched_getaffinity(0) == before
    assert set_cpu_affinity(set()) is None


@pytest.mark.parametrize('option, value', [('--rt-priority', '100'), ('--rt-priority', '-3'),
                                           ('--rt-priority', 'high'),
                                           ('--cpu-latency-us', '-1'),
                                           ('--cpu-latency-us', '0.5')])
def test_node_refuses_a_bad_realtime_option_with_usage(option, value):
    result = subprocess.run([sys.executable, '-m', 'lqrfl_ros.nodes.plant_sim', option,
                             value, '--ros-args'], cwd=REPO, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2, result.stderr
    assert 'usage:' in result.stderr and 'Traceback' not in result.stderr


def thread_policies(pid):
    """Return ``{thread name: [policy, ...]}`` of process ``pid``."""
    policies = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        # Field 41 of stat is the policy; the command name (field 2) may hold spaces.
        fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
        name = (task / 'comm').read_text().strip()
        policies.setdefault(name, []).append(int(fields[41 - 3]))
    return policies


def middleware_threads(policies):
    return {name: values for name, values in policies.items() if name.startswith('dds.')}


@pytest.mark.ros
def test_node_process_runs_every_thread_under_fifo():
    if not fifo_permitted(1):
        pytest.skip('SCHED_FIFO is not permitted here; the refusal is tested above')
    process = subprocess.Popen([sys.executable, '-m', 'lqrfl_ros.nodes.plant_sim',
                                '--rt-priority', '20', '--ros-args'], cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        # The middleware's threads exist once the node is up.
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and \
                len(middleware_threads(thread_policies(process.pid))) < 3:
            time.sleep(0.2)
        policies = middleware_threads(thread_policies(process.pid))
        # Every middleware thread, the ones carrying the loop's messages, runs under FIFO
        # (threads that numpy's BLAS starts at import, before the switch, do not).
        assert len(policies) >= 3, policies
        assert {policy for values in policies.values() for policy in values} == \
            {os.SCHED_FIFO}, policies
        assert os.sched_getscheduler(process.pid) == os.SCHED_FIFO
        assert os.sched_getparam(process.pid).sched_priority == 20
    finally:
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=30)
    assert process.returncode == 0, stderr


@pytest.mark.ros
def test_node_process_pins_itself():
    cpu = max(os.sched_getaffinity(0))
    process = subprocess.Popen([sys.executable, '-m', 'lqrfl_ros.nodes.lqr_controller', '--cpus',
                                str(cpu), '--ros-args'], cwd=REPO, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and \
                not middleware_threads(thread_policies(process.pid)):
            time.sleep(0.2)
        threads = list(Path(f'/proc/{process.pid}/task').iterdir())
        assert middleware_threads(thread_policies(process.pid))
        assert os.sched_getaffinity(process.pid) == {cpu}
        assert {frozenset(os.sched_getaffinity(int(task.name))) for task in threads
                if (task / 'comm').read_text().startswith('dds.')} == {frozenset({cpu})}
    finally:
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=30)
    assert process.returncode == 0, stderr


def test_bootstrap_gives_priority_and_cpus_to_the_critical_path_only():
    config = SuiteConfig(scenario=get_scenario('table4'), processes=True, rt_priority=30,
                         pin_cpus=True)
    cpus = sorted(os.sched_getaffinity(0))
    ros_args = ['--ros-args', '--params-file', 'params.yaml']
    for name in NODES:
        command = node_command(name, config, ros_args)
        assert command[2] == NODES[name].module
        assert command[-3:] == ros_args
        critical = name in CRITICAL_NODES
        assert ('--rt-priority' in command, '--cpus' in command) == (critical, critical)
        if critical:
            assert command[command.index('--rt-priority') + 1] == '30'
            assert command[command.index('--cpus') + 1] == str(
                cpus[CRITICAL_NODES.index(name)])
    assert CRITICAL_NODES == ('plant_sim', 'lqr_controller')


def test_pinning_needs_processes():
    config = SuiteConfig(scenario=get_scenario('table4'), pin_cpus=True)
    with pytest.raises(ValueError, match='needs processes=True'):
        run_suite(config, duration=0.1)


class _Cycle:
    """An object in a reference cycle: only the cyclic collector can free it."""

    def __init__(self):
        self.me = self


def _tracked(obj):
    # gc.get_objects() leaves out the frozen (permanent) generation.
    return any(candidate is obj for candidate in gc.get_objects())


def test_startup_heap_frozen_collects_then_freezes_what_exists():
    live = _Cycle()
    garbage = weakref.ref(_Cycle())  # unreachable at once, freed only by a collection
    with startup_heap_frozen():
        assert garbage() is None
        assert gc.get_freeze_count() > 0
        assert not _tracked(live)
        made_in_the_loop = _Cycle()
        assert _tracked(made_in_the_loop)
    assert gc.get_freeze_count() == 0
    assert _tracked(live)


@pytest.mark.parametrize('latency', [0, 1, 50, 2 ** 31 - 1])
def test_cpu_latencies_in_range_are_accepted(latency):
    assert check_cpu_latency(latency) == latency


@pytest.mark.parametrize('latency', [-1, 2 ** 31, 0.5, True, '0'])
def test_cpu_latencies_out_of_range_are_refused(latency):
    with pytest.raises(LatencyError, match='integer number of microseconds'):
        check_cpu_latency(latency)


def _open_files(path):
    """Return how many of this process's file descriptors are open on ``path``."""
    return sum(1 for fd in Path('/proc/self/fd').iterdir()
               if os.path.realpath(fd) == os.path.realpath(path))


def test_cpu_latency_request_is_written_and_held_only_inside_the_block(tmp_path):
    device = tmp_path / 'cpu_dma_latency'
    device.write_bytes(b'')
    with cpu_wakeup_latency(25, device=str(device)) as problem:
        assert problem is None
        assert device.read_bytes() == struct.pack('=i', 25)
        assert _open_files(device) == 1
    assert _open_files(device) == 0


def test_refused_cpu_latency_is_reported_not_raised(tmp_path):
    device = tmp_path / 'missing' / 'cpu_dma_latency'
    with cpu_wakeup_latency(0, device=str(device)) as problem:
        assert 'cannot request a CPU wake-up latency of 0 us' in problem
        assert 'No such file or directory' in problem
    with pytest.raises(LatencyError):
        with cpu_wakeup_latency(-1, device=str(device)):
            pass


def test_no_cpu_latency_opens_nothing(monkeypatch):
    def refuse(*args):
        raise AssertionError('os.open must not be called without a latency')
    monkeypatch.setattr(realtime.os, 'open', refuse)
    with cpu_wakeup_latency(None) as problem:
        assert problem is None


def _kernel_cpu_latency():
    with open(CPU_LATENCY_DEVICE, 'rb') as device:
        return struct.unpack('=i', device.read(4))[0]


def test_cpu_latency_request_reaches_the_kernel_and_is_withdrawn():
    if not cpu_latency_permitted(0):
        pytest.skip(f'{CPU_LATENCY_DEVICE} is not writable here; the refusal is tested above')
    before = _kernel_cpu_latency()
    with cpu_wakeup_latency(3) as problem:
        assert problem is None
        # The kernel applies the smallest request of all; another holder may ask for less.
        assert _kernel_cpu_latency() <= 3
    assert _kernel_cpu_latency() == before


@pytest.mark.ros
def test_node_process_holds_its_cpu_latency_while_it_runs():
    if not cpu_latency_permitted(0):
        pytest.skip(f'{CPU_LATENCY_DEVICE} is not writable here; the refusal is tested above')
    before = _kernel_cpu_latency()
    process = subprocess.Popen([sys.executable, '-m', 'lqrfl_ros.nodes.plant_sim',
                                '--cpu-latency-us', '4', '--ros-args'], cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and _kernel_cpu_latency() > 4:
            time.sleep(0.1)
        assert _kernel_cpu_latency() <= 4
    finally:
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=30)
    assert process.returncode == 0, stderr
    assert _kernel_cpu_latency() == before


def test_bootstrap_holds_the_cpu_latency_while_the_suite_runs(tmp_path, monkeypatch):
    device = tmp_path / 'cpu_dma_latency'
    device.write_bytes(b'')
    seen = []
    monkeypatch.setattr(bootstrap, 'cpu_wakeup_latency',
                        lambda latency: cpu_wakeup_latency(latency, device=str(device)))
    monkeypatch.setattr(bootstrap, '_run_suite',
                        lambda *args: seen.append((device.read_bytes(), _open_files(device))))
    run_suite(SuiteConfig(scenario=get_scenario('table4'), cpu_latency_us=12), duration=0.1)
    assert seen == [(struct.pack('=i', 12), 1)]
    assert _open_files(device) == 0
