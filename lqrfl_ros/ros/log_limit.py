"""
Rate and length limits for log lines, so a flood of bad input cannot flood the log.

A line is known by its key: its kind and its text with every number blanked out, so
``stamp went backward (5 < 7 ns)`` and ``(8 < 9 ns)`` are one reason. A new key is logged
at once; the same key again within ``period`` seconds is counted instead, and the next
line of that key that goes out says how many were held back. Each key has its own limit,
and each kind at most ``per_kind`` lines per ``period`` whatever their keys, so input that
makes every reason new (random joint names, say) is held back too.

Every line is cut to :data:`MAX_LINE_CHARS` before anything else looks at it: a reason may
quote a whole message, megabytes of it.
"""

from collections import deque
import re
import time

# Numbers as Python and the messages print them, nan and inf included.
_NUMBER = re.compile(r'[-+]?(?:\d+\.?\d*(?:e[-+]?\d+)?|\.\d+|nan|inf)', re.IGNORECASE)
# The longest log line a node writes (characters), its held-back note aside.
MAX_LINE_CHARS = 400
# Lines of one kind per period, over all its keys.
PER_KIND = 3


def bounded(text, limit=MAX_LINE_CHARS):
    """Return ``text`` cut to ``limit`` characters, saying how long it was if it was cut."""
    if len(text) <= limit:
        return text
    return f'{text[:limit]}... (cut, {len(text)} characters in all)'


def line_key(kind, text):
    """Return the key of a log line: ``kind`` and ``text`` with its numbers blanked."""
    return kind, _NUMBER.sub('#', text)


class LogLimiter:
    """Decides which repeated lines go out: at most one per key and ``period``."""

    def __init__(self, period=5.0, clock=time.monotonic, per_kind=PER_KIND):
        """Allow one line per key, ``per_kind`` per kind, per ``period`` s of ``clock``."""
        self.period, self._clock, self._per_kind = period, clock, per_kind
        self._last = {}
        self._held = {}
        self._sent = {}

    def admit(self, kind, text):
        """
        Return None if the line is to be held back, else the count held back before it.

        A line is admitted if its key is new or last went out ``period`` or more ago, and
        fewer than ``per_kind`` lines of its kind went out in the last ``period``. The
        count includes the lines of its kind held back by that second limit.
        """
        key, now = line_key(kind, bounded(text)), self._clock()
        self._forget_before(now - self.period)
        last = self._last.get(key)
        sent = self._sent.setdefault(kind, deque())
        if last is not None and now - last < self.period:
            self._hold(key, 1)
            return None
        if len(sent) >= self._per_kind:
            self._hold((kind, None), 1)
            return None
        self._last[key] = now
        sent.append(now)
        return self._held.pop(key, 0) + self._held.pop((kind, None), 0)

    def _hold(self, key, count):
        self._held[key] = self._held.get(key, 0) + count

    def _forget_before(self, start):
        """Drop the keys last sent at ``start`` or before: one period's worth is kept."""
        for key in [key for key, last in self._last.items() if last <= start]:
            del self._last[key]
            held = self._held.pop(key, 0)
            if held:
                # Told with the next line of the kind, whatever its key.
                self._hold((key[0], None), held)
        for sent in self._sent.values():
            while sent and sent[0] <= start:
                sent.popleft()

    def line(self, kind, text):
        """Return the line to log for ``text`` (bounded, with its held-back note) or None."""
        held = self.admit(kind, text)
        return None if held is None else with_held(bounded(text), held, self.period)


def with_held(text, held, period):
    """Return ``text`` with a note of the ``held`` lines like it, if any."""
    if not held:
        return text
    return f'{text} ({held} more like it in the last {period:g} s were not logged)'
