"""Phased timers: closed-form instants, phase checks, and a timer started on its phase."""

from lqrfl_ros.ros.schedule import (check_phase, HEALTH_PHASES, MAX_START_ATTEMPTS,
                                    next_instant_ns, PhasedTimer, PhaseError, PLANT_PHASE,
                                    REFERENCE_PHASE, START_TOLERANCE_NS, SUPERVISOR_PHASE,
                                    WEIGHTS_PHASE)
import pytest
import rclpy

MS = 1_000_000


@pytest.mark.parametrize('now, period, phase, expected', [
    (1_234_567, MS, 400_000, 1_400_000),
    (1_400_000, MS, 400_000, 1_400_000),  # already on the phase: now
    (1_400_001, MS, 400_000, 2_400_000),
    (7 * MS, 10 * MS, 0, 10 * MS),
    (10 * MS, 10 * MS, 0, 10 * MS),
    (10**18 + 3, 10 * MS, 5_400_000, 10**18 + 5_400_000),
])
def test_next_instant_is_the_first_phased_time_from_now(now, period, phase, expected):
    assert next_instant_ns(now, period, phase) == expected


def test_check_phase_accepts_zero_up_to_the_period():
    assert check_phase(0, 0.01) == 0.0
    assert check_phase(0.0099, 0.01) == 0.0099
    for phase in (-1e-6, 0.01, 1.0):
        with pytest.raises(PhaseError, match=r'\[0, 0.01\)'):
            check_phase(phase, 0.01)


def test_default_phases_keep_the_periodic_work_in_separate_milliseconds():
    # Every non-plant tick sits 0.4 ms into its own millisecond of the 10 ms cycle.
    phases = [REFERENCE_PHASE, SUPERVISOR_PHASE, WEIGHTS_PHASE, *HEALTH_PHASES.values()]
    slots = [int(phase * 1e3) for phase in phases]
    assert len(set(slots)) == len(slots)
    assert PLANT_PHASE == 0.0
    for phase in phases:
        assert (phase * 1e3) % 1.0 == pytest.approx(0.4, abs=1e-9)


@pytest.mark.ros
def test_phased_timer_ticks_on_its_phase(ros):
    node = ros.add(rclpy.create_node('phased_timer_test'))
    clock = node.get_clock()
    period_ns = 10 * MS
    # Half a period away from now: a timer started at construction would be ~5 ms off.
    phase_ns = (clock.now().nanoseconds + period_ns // 2) % period_ns
    calls = []
    timer = PhasedTimer(node, period_ns * 1e-9, lambda: calls.append(clock.now().nanoseconds),
                        phase_ns * 1e-9)
    assert ros.spin_until(lambda: len(calls) >= 5)
    assert timer.phase_error_ns is not None
    assert abs(timer.phase_error_ns) <= START_TOLERANCE_NS or timer.attempts == MAX_START_ATTEMPTS
    # rcl schedules every call from the previous due time: the next one is still on phase
    # (plus the start's lateness, plus what reading the clock costs under load).
    due = clock.now().nanoseconds + timer.timer.time_until_next_call()
    offset = (due - phase_ns + period_ns // 2) % period_ns - period_ns // 2
    assert timer.phase_error_ns - 0.2 * MS <= offset <= timer.phase_error_ns + 2 * MS


@pytest.mark.ros
def test_a_stale_start_up_call_long_before_the_instant_starts_nothing(ros):
    # The EventsExecutor can deliver an expiry queued before a re-arm; it must be ignored.
    node = ros.add(rclpy.create_node('phased_timer_stale'))
    now = node.get_clock().now().nanoseconds
    period_ns = 10_000 * MS
    timer = PhasedTimer(node, period_ns * 1e-9, lambda: None,
                        ((now + period_ns // 2) % period_ns) * 1e-9)
    timer._start()
    assert timer.phase_error_ns is None and timer.attempts == 1
    assert timer.timer.is_canceled()


@pytest.mark.ros
def test_a_destroyed_timer_ignores_a_start_up_call_queued_before(ros):
    # The EventsExecutor delivers an expiry it had queued before the destroy.
    node = ros.add(rclpy.create_node('phased_timer_destroyed'))
    timer = PhasedTimer(node, 0.01, lambda: None)
    timers = (timer.timer, timer.starter)
    timer.destroy()
    timer.destroy()
    timer._start()
    assert timer.timer is timer.starter is None and timer.phase_error_ns is None
    assert not any(t in node.timers for t in timers)
