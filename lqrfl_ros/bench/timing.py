"""Small timing helpers for the benchmarks."""

import time

import numpy as np


def median_seconds(call, inputs):
    """Return the median wall time (s) of ``call(*args)`` over ``inputs`` (one call each)."""
    durations = []
    for args in inputs:
        start = time.perf_counter()
        call(*args)
        durations.append(time.perf_counter() - start)
    return float(np.median(durations))


def wall_seconds(call):
    """Return ``(result, wall seconds)`` of one ``call()``."""
    start = time.perf_counter()
    result = call()
    return result, time.perf_counter() - start
