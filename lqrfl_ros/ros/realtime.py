"""
Real-time settings of a node process: SCHED_FIFO, CPU affinity and a CPU wake-up latency.

At 1 kHz with one process per node on a small machine, a state or a torque command that
waits behind another process's time slice misses its period. Under SCHED_FIFO the loop's
processes preempt everything else the moment their message arrives; pinned to CPUs of
their own, the plant and the controller also stop waiting for each other. Threads inherit
the policy and affinity of the thread that creates them, so both are set before
``rclpy.init`` creates the middleware's threads. SCHED_FIFO needs CAP_SYS_NICE or an rtprio
limit (``ulimit -r``); without them the process runs at normal priority and says so.

Between two ticks the loop's threads sleep, and an idle CPU halts. On a virtual machine a
halted vCPU can take a millisecond or more to run again (doc/performance.md), a whole
period lost. The kernel's PM QoS interface keeps
CPUs out of idle states slower to leave than a requested latency for as long as a process
holds the request open; with 0 they poll instead of halting, as cyclictest and tuned's
latency-performance profile do. The request is machine-wide and costs idle power.
"""

import contextlib
import os
import struct

MAX_PRIORITY = 99
# The PM QoS device of the CPU wake-up latency; it takes a native 32-bit integer (us).
CPU_LATENCY_DEVICE = '/dev/cpu_dma_latency'
MAX_CPU_LATENCY_US = 2 ** 31 - 1


class PriorityError(ValueError):
    """A real-time priority outside 0..99."""


class LatencyError(ValueError):
    """A CPU wake-up latency that is not a whole number of microseconds >= 0."""


def _is_int_in(value, lo, hi):
    """Return True if ``value`` is an int (not a bool) with ``lo <= value <= hi``."""
    return isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi


def check_priority(priority):
    """Return ``priority`` as an int in 0..99 (0: normal scheduling), or raise PriorityError."""
    if not _is_int_in(priority, 0, MAX_PRIORITY):
        raise PriorityError(f'real-time priority must be an integer 0..{MAX_PRIORITY} '
                            f'(0: normal scheduling), got {priority!r}')
    return priority


def set_realtime_priority(priority):
    """
    Run the calling thread, and the threads it creates later, under SCHED_FIFO ``priority``.

    :returns: None on success or for ``priority`` 0, else the reason it was refused.
    """
    if check_priority(priority) == 0:
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return (f'cannot run at SCHED_FIFO priority {priority} ({exc.strerror}); running at '
                'normal priority. Allow it with CAP_SYS_NICE or an rtprio limit (ulimit -r).')
    return None


@contextlib.contextmanager
def realtime_priority(priority):
    """Apply :func:`set_realtime_priority` inside the block, restoring the policy after it."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    problem = set_realtime_priority(priority)
    try:
        yield problem
    finally:
        if priority and problem is None:
            os.sched_setscheduler(0, policy, param)


def fifo_permitted(priority):
    """Return True if this process may run under SCHED_FIFO ``priority``; nothing stays changed."""
    with realtime_priority(priority) as problem:
        return problem is None


def parse_cpus(text):
    """Return the CPU ids of ``text`` (``'1'`` or ``'0,2'``) as a set, or raise ValueError."""
    try:
        cpus = {int(part) for part in text.split(',')}
    except ValueError:
        raise ValueError(f'CPUs must be a comma-separated list of ids such as 0,1, got '
                         f'{text!r}') from None
    if min(cpus) < 0:
        raise ValueError(f'CPU ids must be >= 0, got {text!r}')
    return cpus


def set_cpu_affinity(cpus):
    """
    Restrict the calling thread, and the threads it creates later, to ``cpus``.

    :returns: None on success or for no ``cpus``, else the reason it was refused.
    """
    if not cpus:
        return None
    try:
        os.sched_setaffinity(0, cpus)
    except OSError as exc:
        return (f'cannot pin to CPUs {sorted(cpus)} ({exc.strerror}); this machine has '
                f'CPUs {sorted(os.sched_getaffinity(0))}')
    return None


def check_cpu_latency(latency_us):
    """Return ``latency_us`` as an int >= 0 (microseconds), or raise LatencyError."""
    if not _is_int_in(latency_us, 0, MAX_CPU_LATENCY_US):
        raise LatencyError(f'CPU wake-up latency must be an integer number of microseconds '
                           f'>= 0 (0: idle CPUs poll instead of halting), got {latency_us!r}')
    return latency_us


@contextlib.contextmanager
def cpu_wakeup_latency(latency_us, device=CPU_LATENCY_DEVICE):
    """
    Hold a PM QoS request that idle CPUs wake within ``latency_us`` inside the block.

    :param latency_us: microseconds, or None for no request.
    :yields: None while the request is held or for None, else the reason it was refused
        (the block then runs without it).
    """
    if latency_us is None:
        yield None
        return
    fd, problem = _open_latency_request(check_cpu_latency(latency_us), device)
    if problem:
        yield problem
        return
    # The request lasts while the file is open: closing it, here or at exit, withdraws it.
    try:
        yield None
    finally:
        os.close(fd)


def _open_latency_request(latency_us, device):
    """Return ``(fd, None)`` with the request written to ``device``, or ``(None, reason)``."""
    fd = None
    try:
        fd = os.open(device, os.O_WRONLY)
        os.write(fd, struct.pack('=i', latency_us))
    except OSError as exc:
        if fd is not None:
            os.close(fd)
        return None, (f'cannot request a CPU wake-up latency of {latency_us} us '
                      f'({exc.strerror}: {device}); running without it. It needs write '
                      f"access to {device}, which is root's by default.")
    return fd, None


def cpu_latency_permitted(latency_us):
    """Return True if this process may hold a CPU wake-up latency request; none stays held."""
    with cpu_wakeup_latency(latency_us) as problem:
        return problem is None
