"""
The controller's safety state machine: stale states, the ramp back in, a lost supervisor.

It decides; the controller node acts (publishes, reports) on what it decides. Times are
integer nanoseconds of a steady clock (``time.monotonic_ns``), stamps integer nanoseconds
of the states' headers.

- **Stale state.** No valid state for ``state_timeout``: command zero torque once, report
  WARN and count a ``stale_state_events``. Stamps are then ordered afresh, so one state
  stamped in the future locks real states out for ``state_timeout`` at most.
- **Lockstep stamps.** In lockstep the loop waits for every node by design, so nothing goes
  stale; instead, once states have been refused for a stamp going back for
  ``state_timeout`` (from the first of them), the next one is taken, stamps are ordered
  afresh from it, and a ``stamps_reordered`` is counted. States stamped in the future then
  lock real ones out for ``state_timeout`` at most here too (in practice one re-send
  period of the plant, which re-sends an unanswered state).
- **Ramp-in.** When valid states return, the torque is scaled from 0 to 1 over
  ``resume_ramp``, so the arm gets no torque step.
- **Supervisor lost.** No weights for ``weights_timeout`` (counted from the first weights
  received): the last weights stay in force, report WARN and count a
  ``supervisor_lost_events``, once per loss.

The level is WARN while either fault lasts, ERROR after a failed command (cleared by the
next good one), OK otherwise.
"""

from dataclasses import dataclass

from lqrfl_ros.core.validation import as_positive

OK, WARN, ERROR = 'OK', 'WARN', 'ERROR'


@dataclass(frozen=True)
class SafetyLimits:
    """The three time limits (s); ``resume_ramp`` may be 0 (no ramp)."""

    state_timeout: float = 0.1
    weights_timeout: float = 1.0
    resume_ramp: float = 0.2

    def __post_init__(self):
        as_positive(self.state_timeout, 'state_timeout')
        as_positive(self.weights_timeout, 'weights_timeout')
        if not self.resume_ramp >= 0.0:
            raise ValueError(f'resume_ramp must be >= 0 s, got {self.resume_ramp}')


class ControllerSafety:
    """
    The safety state of one controller (see the module docstring).

    ``level`` and ``message`` are the report in force; ``counters`` the events so far (an
    event is a key once it has happened).
    """

    def __init__(self, limits=SafetyLimits(), lockstep=False):
        """Start waiting for the first state and reference (``lockstep``: the time mode)."""
        self.limits, self.lockstep = limits, lockstep
        self.level, self.message = WARN, 'waiting for joint states and a reference'
        self.counters = {}
        self.stale = False
        self.supervisor_lost = False
        self._last_stamp = None
        self._last_state_time = None
        self._refused_since = None
        self._last_weights_time = None
        self._resumed_at = None

    def _report(self, level, message):
        self.level, self.message = level, message

    def _count(self, event):
        self.counters[event] = self.counters.get(event, 0) + 1

    def state_refusal(self, stamp, now):
        """
        Return why a state stamped ``stamp``, received at ``now``, is refused, or None.

        A stamp going back is refused; in lockstep only until such refusals have lasted
        ``state_timeout`` (see the module docstring).
        """
        if self._last_stamp is None or stamp >= self._last_stamp:
            return None
        if self.lockstep:
            if self._refused_since is None:
                self._refused_since = now
            elif (now - self._refused_since) * 1e-9 > self.limits.state_timeout:
                return None
        return f'stamp went backward ({stamp} < {self._last_stamp} ns)'

    def state_received(self, stamp, now):
        """
        Take a valid state (one :meth:`state_refusal` let through) received at ``now``.

        Return True if stamps were ordered afresh: the WARN that says so lasts only until
        the command, so the node shows it at once.
        """
        reordered = self._last_stamp is not None and stamp < self._last_stamp
        if reordered:
            refused = (now - self._refused_since) * 1e-9
            self._count('stamps_reordered')
            self._report(WARN, f'states stamped before {self._last_stamp} ns refused for '
                               f'{refused:.3f} s: stamps ordered afresh from {stamp} ns')
        self._refused_since = None
        self._last_stamp, self._last_state_time = stamp, now
        if self.stale:
            self.stale = False
            self._resumed_at = now
            if self.supervisor_lost:
                self._report(WARN, 'joint states resumed: ramping torque in; supervisor still '
                                   'lost, keeping the last weights')
            else:
                self._report(OK, 'joint states resumed: ramping torque in')
        return reordered

    def weights_received(self, now):
        """Take weights that were accepted at ``now``."""
        self._last_weights_time = now
        if self.supervisor_lost:
            self.supervisor_lost = False
            if self.stale:
                self._report(WARN, 'supervisor weights resumed; still no valid joint state: '
                                   'zero torque')
            else:
                self._report(OK, 'supervisor weights resumed')

    def ramp(self, now):
        """Return the factor (0..1) the torque is scaled by at ``now``."""
        if self._resumed_at is None:
            return 1.0
        elapsed = (now - self._resumed_at) * 1e-9
        if elapsed >= self.limits.resume_ramp:
            self._resumed_at = None
            if not self.supervisor_lost:
                self._report(OK, 'controlling')
            return 1.0
        return elapsed / self.limits.resume_ramp

    def command_sent(self, problem=None):
        """Take the outcome of a command: ``problem`` says why it was zeroed, None if good."""
        if problem is not None:
            self._report(ERROR, problem)
        elif self.level != OK and not (self.stale or self.supervisor_lost):
            self._report(OK, 'controlling')

    def check(self, now, weights_text=''):
        """
        Look for timeouts at ``now``; return True if the controller must send zero torque.

        :param weights_text: the weights in force, for the supervisor-lost report.
        """
        if self._last_weights_time is not None and not self.supervisor_lost:
            silent = (now - self._last_weights_time) * 1e-9
            if silent > self.limits.weights_timeout:
                self.supervisor_lost = True
                self._count('supervisor_lost_events')
                self._report(WARN, f'no weights for {silent:.3f} s: supervisor lost, keeping '
                                   f'{weights_text}')
        if self._last_state_time is None or self.stale:
            return False
        age = (now - self._last_state_time) * 1e-9
        if age <= self.limits.state_timeout:
            return False
        self.stale = True
        self._last_stamp = None
        self._count('stale_state_events')
        self._report(WARN, f'no valid joint state for {age:.3f} s: zero torque')
        return True
