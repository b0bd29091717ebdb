"""Time modes of the suite and the lockstep clock arithmetic shared by the nodes."""

from builtin_interfaces.msg import Time

MODES = ('realtime', 'lockstep')


def check_mode(mode):
    """Return ``mode`` if known, else raise ValueError."""
    if mode not in MODES:
        raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
    return mode


def period_ns(rate):
    """Return the period of ``rate`` (Hz) in integer nanoseconds, the lockstep time base."""
    return int(round(1e9 / rate))


def ns_to_stamp(nanoseconds):
    """Return integer nanoseconds as a ``builtin_interfaces/Time``."""
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def stamp_ns(stamp):
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec
