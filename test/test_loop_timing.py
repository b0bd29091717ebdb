"""LoopTiming: served share and latency percentiles against hand-counted sequences."""

from lqrfl_ros.ros.loop_timing import LoopTiming, percentiles
import numpy as np
from numpy.testing import assert_allclose

MS = 1_000_000


def test_no_command_yet_reports_nothing_served():
    timing = LoopTiming()
    timing.state_sent(0)
    assert timing.stats() == {'served_pct': 0.0, 'latency_p50_ms': None,
                              'latency_p99_ms': None, 'states': 0}


def test_a_state_answered_before_the_next_is_served():
    timing = LoopTiming()
    # States every 1 ms; the third is never answered, the others after 0.1 .. 0.4 ms.
    answers = {0: 100_000, 1: 200_000, 3: 300_000, 4: 400_000}
    for k in range(5):
        timing.state_sent(k * MS)
        if k in answers:
            timing.command_received(k * MS + answers[k])
            timing.command_received(k * MS + answers[k] + 1)  # a second command: no state
    timing.state_sent(5 * MS)  # closes the window: state 4 was answered
    stats = timing.stats()
    assert_allclose(stats['served_pct'], 80.0, atol=1e-12)
    latencies = np.array([0.1, 0.2, 0.3, 0.4])
    assert_allclose(stats['latency_p50_ms'], np.percentile(latencies, 50), atol=1e-12)
    assert_allclose(stats['latency_p99_ms'], np.percentile(latencies, 99), atol=1e-12)


def test_counting_starts_with_the_first_command_and_its_warm_up():
    timing = LoopTiming(warm_up_ns=3 * MS)
    # States every 1 ms. Before the first command (at 5.2 ms, answering state 5) no
    # controller runs; the warm-up then leaves out the states sent before 8 ms.
    answered = {k: 200_000 + 10_000 * k for k in range(5, 16) if k != 12}
    for k in range(16):
        timing.state_sent(k * MS)
        if k in answered:
            timing.command_received(k * MS + answered[k])
    timing.state_sent(16 * MS)
    stats = timing.stats()
    # States 8..15 count: 12 went unanswered.
    assert stats['states'] == 8
    assert_allclose(stats['served_pct'], 700.0 / 8, atol=1e-12)
    latencies = np.array([answered[k] for k in range(8, 16) if k != 12]) / MS
    assert_allclose(stats['latency_p50_ms'], np.percentile(latencies, 50), atol=1e-12)


def test_only_the_last_window_counts():
    timing = LoopTiming(window=10)
    for k in range(10):
        timing.state_sent(k * MS)  # ten unanswered states, then ten answered ones
    for k in range(10, 20):
        timing.state_sent(k * MS)
        timing.command_received(k * MS + 500_000)
    stats = timing.stats()
    assert_allclose(stats['served_pct'], 100.0, atol=1e-12)
    assert_allclose([stats['latency_p50_ms'], stats['latency_p99_ms']], [0.5, 0.5], atol=1e-12)


def test_percentiles_equal_numpys():
    rng = np.random.default_rng(2)
    for size in (1, 2, 3, 10, 101, 2000):
        values = rng.exponential(0.2, size)
        values[rng.integers(size)] = values[0]  # a repeated value
        percents = (0.0, 1.0, 50.0, 99.0, 99.9, 100.0)
        assert_allclose(percentiles(values, percents), np.percentile(values, percents),
                        rtol=0.0, atol=1e-15)
