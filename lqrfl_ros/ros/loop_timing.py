"""Round-trip timing of the control loop, measured where it matters: at the plant."""

import numpy as np


class _Ring:
    """The last ``size`` values appended, in a preallocated array."""

    def __init__(self, size, dtype):
        self._values = np.zeros(size, dtype=dtype)
        self._appended = 0

    def append(self, value):
        """Append ``value``, overwriting the oldest once the ring is full."""
        self._values[self._appended % len(self._values)] = value
        self._appended += 1

    def values(self):
        """Return the values held, in no particular order."""
        return self._values[:min(self._appended, len(self._values))]


def percentiles(values, percents):
    """
    Return ``np.percentile(values, percents)`` (linear interpolation) from one partition.

    np.percentile does the same partition behind layers of Python that cost far more when
    they run once a second inside the loop, where they run cold; this is one C call.
    """
    values = np.asarray(values, dtype=float)
    last = len(values) - 1
    positions = [percent / 100.0 * last for percent in percents]
    lows = [int(position) for position in positions]
    highs = [min(low + 1, last) for low in lows]
    part = np.partition(values, sorted(set(lows + highs)))
    return [float(part[low] + (position - low) * (part[high] - part[low]))
            for position, low, high in zip(positions, lows, highs)]


class LoopTiming:
    """
    Served share and latency of the last ``window`` states since the loop closed.

    A state is served when a command arrives before the next state goes out; its latency
    runs from publishing the state to receiving the command (steady clock). The loop closes
    with the first command: the states sent before the one it answers are left out (no
    controller was there to answer them), and so are those of the ``warm_up_ns`` after it.
    """

    def __init__(self, window=2000, warm_up_ns=0):
        # Kept as arrays, so stats() (once a second, in the plant's thread) needs no
        # conversion of 2000 Python ints first.
        self._served = _Ring(window, bool)
        self._latencies_ns = _Ring(window, float)
        self._warm_up_ns = warm_up_ns
        self._count_from_ns = None
        self._sent_ns = None

    def _counts(self, sent_ns):
        return self._count_from_ns is not None and sent_ns >= self._count_from_ns

    def state_sent(self, now_ns):
        """Record that a state went out; an unanswered previous one counts as missed."""
        if self._sent_ns is not None and self._counts(self._sent_ns):
            self._served.append(False)
        self._sent_ns = now_ns

    def command_received(self, now_ns):
        """Record a command; the first after a state answers it."""
        if self._count_from_ns is None:
            self._count_from_ns = (now_ns if self._sent_ns is None else self._sent_ns) + \
                self._warm_up_ns
        if self._sent_ns is not None:
            if self._counts(self._sent_ns):
                self._latencies_ns.append(now_ns - self._sent_ns)
                self._served.append(True)
            self._sent_ns = None

    def stats(self):
        """Return ``served_pct``, ``latency_p50_ms``, ``latency_p99_ms`` and ``states`` counted."""
        latencies = self._latencies_ns.values()
        served = self._served.values()
        if not len(latencies):
            return {'served_pct': 0.0, 'latency_p50_ms': None, 'latency_p99_ms': None,
                    'states': len(served)}
        p50, p99 = (value * 1e-6 for value in percentiles(latencies, (50.0, 99.0)))
        return {'served_pct': 100.0 * int(np.count_nonzero(served)) / len(served),
                'latency_p50_ms': p50, 'latency_p99_ms': p99, 'states': len(served)}
