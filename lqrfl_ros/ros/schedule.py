"""
Where each node's periodic work falls within the plant's period (realtime mode).

A timer that starts whenever its node happens to be constructed ticks at an arbitrary
phase, so now and then the reference, supervisor and diagnostics ticks land on the same
millisecond as a plant tick and delay the state or its answer past the next state. These
timers instead tick at ``k * period + phase`` on the node clock. In realtime mode that is
the system clock, which every process on the machine shares, so the phases hold across
processes too. The defaults put the plant's ticks on whole milliseconds and every other
tick about 0.4 ms later, once the controller has answered, each in its own millisecond of
a 10 ms cycle.
"""

import time

# Offsets (s) from whole multiples of each timer's period.
PLANT_PHASE = 0.0
REFERENCE_PHASE = 0.0004
SUPERVISOR_PHASE = 0.0054
# The controller's gain update from the supervisor's latest weights, in the millisecond after
# the supervisor's: done on receipt, the two took longer than the idle part of one period.
WEIGHTS_PHASE = 0.0064
# The diagnostics of each node (1 s period), in milliseconds of the 10 ms cycle that the
# reference and the supervisor (and the controller's weight update) leave free.
HEALTH_PHASES = {'plant_sim': 0.0024, 'lqr_controller': 0.0034,
                 'fuzzy_supervisor': 0.0074, 'ik_trajectory': 0.0084}

# The start-up timer fires this long before the first phased tick and waits out the rest,
# so the tick does not inherit the executor's wake-up latency.
START_LEAD_NS = 500_000
# A start further than this from its instant re-arms for the next one, up to
# MAX_START_ATTEMPTS times (the first is late whenever the executor starts spinning after the
# node is built).
START_TOLERANCE_NS = 100_000
MAX_START_ATTEMPTS = 5


class PhaseError(ValueError):
    """A timer phase outside ``[0, period)``."""


def check_phase(phase, period):
    """Return ``phase`` (s) as a float, or raise PhaseError unless ``0 <= phase < period``."""
    phase = float(phase)
    if not 0.0 <= phase < period:
        raise PhaseError(f'timer phase must be in [0, {period:g}) s (the period), got {phase:g}')
    return phase


def next_instant_ns(now_ns, period_ns, phase_ns):
    """Return the first time ``>= now_ns`` that is ``phase_ns`` past a multiple of the period."""
    return now_ns + (phase_ns - now_ns) % period_ns


class PhasedTimer:
    """
    A periodic timer of ``node`` whose calls fall at ``k * period + phase`` on its clock.

    A start-up timer fires ``START_LEAD_NS`` before the first such instant; its callback
    waits out the rest (bounded on the steady clock too, so a sim-time clock that stands
    still cannot hold it), starts the periodic timer and cancels itself. From then on the
    periodic timer keeps the phase: rcl schedules each call from the previous due time.
    ``phase_error_ns`` is how late the periodic timer started (None until it has).
    ``timer`` and ``starter`` are the two rclpy timers; the PhasedTimer owns them, so a node
    that is done with it calls :meth:`destroy`, not ``destroy_timer``.

    :param clock: the clock of the instants (default: the node's).
    """

    def __init__(self, node, period, callback, phase=0.0, clock=None):
        self._period_ns = int(round(period * 1e9))
        self._phase_ns = int(round(check_phase(phase, period) * 1e9))
        self._node, self._clock = node, node.get_clock() if clock is None else clock
        self.timer = node.create_timer(period, callback, autostart=False, clock=self._clock)
        self.attempts = 0
        self.phase_error_ns = None
        self.starter = node.create_timer(self._delay_to_start(), self._start, clock=self._clock)

    def destroy(self):
        """
        Destroy both timers (once; a second call does nothing).

        The EventsExecutor delivers an expiry it queued before the timer was destroyed, so
        the start-up callback may still come; it then finds no timer and does nothing.
        """
        timers, self.timer, self.starter = (self.timer, self.starter), None, None
        for timer in timers:
            if timer is not None:
                self._node.destroy_timer(timer)

    def _delay_to_start(self):
        """Aim at the next phased instant; return the start-up timer's delay (s)."""
        now = self._clock.now().nanoseconds
        self._target_ns = next_instant_ns(now + START_LEAD_NS, self._period_ns, self._phase_ns)
        self.attempts += 1
        return (self._target_ns - START_LEAD_NS - now) * 1e-9

    def _start(self):
        if self.starter is None:  # destroyed
            return
        now = self._clock.now().nanoseconds
        # The EventsExecutor queues a call for every expiry, so a start-up timer that expired
        # again while the executor was busy is called once more after it was re-armed.
        if self.phase_error_ns is not None or now < self._target_ns - 2 * START_LEAD_NS:
            return
        give_up_ns = time.monotonic_ns() + 2 * START_LEAD_NS
        while now < self._target_ns and time.monotonic_ns() < give_up_ns:
            now = self._clock.now().nanoseconds
        late = now - self._target_ns
        if abs(late) > START_TOLERANCE_NS and self.attempts < MAX_START_ATTEMPTS:
            # reset() counts the new delay from now.
            self.starter.timer_period_ns = self._delay_to_start() * 1e9
            self.starter.reset()
            return
        self.starter.cancel()
        self.timer.reset()
        self.phase_error_ns = late
