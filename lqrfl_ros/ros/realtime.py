"""
Real-time scheduling of a node process: SCHED_FIFO and CPU affinity, as ros2_control does.

At 1 kHz with one process per node on a small machine, a state or a torque command that
waits behind another process's time slice misses its period. Under SCHED_FIFO the loop's
processes preempt everything else the moment their message arrives; pinned to CPUs of
their own, the plant and the controller also stop waiting for each other. Threads inherit
the policy and affinity of the thread that creates them, so both are set before
``rclpy.init`` creates the middleware's threads. SCHED_FIFO needs CAP_SYS_NICE or an rtprio
limit (``ulimit -r``); without them the process runs at normal priority and says so.
"""

import contextlib
import os

MAX_PRIORITY = 99


class PriorityError(ValueError):
    """A real-time priority outside 0..99."""


def check_priority(priority):
    """Return ``priority`` as an int in 0..99 (0: normal scheduling), or raise PriorityError."""
    if isinstance(priority, bool) or not isinstance(priority, int) \
            or not 0 <= priority <= MAX_PRIORITY:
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
