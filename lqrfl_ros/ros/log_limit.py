"""
Rate limits for repeated log lines, so a flood of bad input cannot flood the log.

A line is known by its key: its kind and its text with every number blanked out, so
``stamp went backward (5 < 7 ns)`` and ``(8 < 9 ns)`` are one reason. A new key is logged
at once; the same key again within ``period`` seconds is counted instead, and the next
line of that key that goes out says how many were held back. Each key has its own limit.
"""

import re
import time

# Numbers as Python and the messages print them, nan and inf included.
_NUMBER = re.compile(r'[-+]?(?:\d+\.?\d*(?:e[-+]?\d+)?|\.\d+|nan|inf)', re.IGNORECASE)


def line_key(kind, text):
    """Return the key of a log line: ``kind`` and ``text`` with its numbers blanked."""
    return kind, _NUMBER.sub('#', text)


class LogLimiter:
    """Decides which repeated lines go out: at most one per key and ``period``."""

    def __init__(self, period=5.0, clock=time.monotonic):
        """Allow one line per key and ``period`` seconds of ``clock``."""
        self.period, self._clock = period, clock
        self._last = {}
        self._held = {}

    def admit(self, kind, text):
        """
        Return None if the line is to be held back, else the count held back before it.

        A line is admitted if its key is new or last went out ``period`` or more ago.
        """
        key, now = line_key(kind, text), self._clock()
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._held[key] = self._held.get(key, 0) + 1
            return None
        self._last[key] = now
        return self._held.pop(key, 0)


def with_held(text, held, period):
    """Return ``text`` with a note of the ``held`` lines like it, if any."""
    if not held:
        return text
    return f'{text} ({held} more like it in the last {period:g} s were not logged)'
