"""Time modes of the suite and the lockstep clock arithmetic shared by the nodes."""

from builtin_interfaces.msg import Time

MODES = ('realtime', 'lockstep')


def check_mode(mode):
    """Return ``mode`` if known, else raise ValueError."""
    if mode not in MODES:
        raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
    return mode


def check_sim_time(mode, use_sim_time, clock_source=False):
    """
    Return ``use_sim_time`` if it is what ``mode`` needs, else raise ValueError.

    In lockstep the plant (``clock_source``) publishes ``/clock`` from its own steps and
    every other node runs on it; in realtime every node runs on the wall clock.
    """
    if clock_source and use_sim_time:
        raise ValueError('use_sim_time must be false: this node is the clock (it publishes '
                         '/clock in lockstep mode)')
    needed = mode == 'lockstep' and not clock_source
    if use_sim_time != needed:
        what = ("this node runs on the plant's /clock: set use_sim_time:=true" if needed
                else 'the nodes run on the wall clock: use_sim_time must be false')
        raise ValueError(f'in {mode} mode {what}')
    return use_sim_time


def period_ns(rate):
    """Return the period of ``rate`` (Hz) in integer nanoseconds, the lockstep time base."""
    return int(round(1e9 / rate))


def ns_to_stamp(nanoseconds):
    """Return integer nanoseconds as a ``builtin_interfaces/Time``."""
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def stamp_ns(stamp):
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec
