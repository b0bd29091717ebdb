"""The controller's safety state machine, without ROS: timeouts, ramp-in, reports."""

from lqrfl_ros.core.control.safety import ControllerSafety, ERROR, OK, SafetyLimits, WARN
import pytest

MS = 1_000_000  # ns
LIMITS = SafetyLimits(state_timeout=0.1, weights_timeout=1.0, resume_ramp=0.2)


def controlling(safety, now=0):
    """Return ``safety`` after one state and a good command at ``now`` (ns)."""
    safety.state_received(now, now)
    safety.command_sent()
    return safety


def test_starts_waiting_and_the_first_good_command_is_ok():
    safety = ControllerSafety(LIMITS)
    assert (safety.level, safety.message) == (WARN, 'waiting for joint states and a reference')
    controlling(safety)
    assert (safety.level, safety.message) == (OK, 'controlling')
    assert safety.counters == {}


def test_a_stamp_going_back_is_refused_an_equal_one_is_not():
    safety = controlling(ControllerSafety(LIMITS), now=5 * MS)
    assert safety.state_refusal(5 * MS, 6 * MS) is None
    assert safety.state_refusal(4 * MS, 6 * MS) == 'stamp went backward (4000000 < 5000000 ns)'


def test_stale_state_zeroes_once_and_counts_once():
    safety = controlling(ControllerSafety(LIMITS))
    assert not safety.check(100 * MS)  # exactly the timeout: not yet
    assert safety.check(101 * MS)
    assert safety.stale and safety.counters == {'stale_state_events': 1}
    assert (safety.level, safety.message) == (WARN, 'no valid joint state for 0.101 s: zero '
                                                    'torque')
    assert not safety.check(500 * MS)  # one zero-torque command per stale episode
    assert safety.counters == {'stale_state_events': 1}


def test_after_stale_stamps_are_ordered_afresh():
    # A state stamped in the future would lock out every real state; stale ends that.
    safety = controlling(ControllerSafety(LIMITS), now=0)
    safety.state_received(10 ** 12, 1 * MS)
    assert safety.state_refusal(2 * MS, 2 * MS) is not None
    assert safety.check(200 * MS)
    assert safety.state_refusal(2 * MS, 200 * MS) is None


def test_in_realtime_refusals_alone_never_end_the_lock_out():
    # There the stale state does (above), with its zero torque and ramp-in.
    safety = controlling(ControllerSafety(LIMITS), now=0)
    safety.state_received(10 ** 12, 1 * MS)
    assert all(safety.state_refusal(t * MS, t * MS) is not None for t in range(2, 500, 50))


def test_in_lockstep_states_stamped_in_the_future_lock_real_ones_out_for_state_timeout():
    # Lockstep has no stale state: the plant re-sends its unanswered state every 0.2 s,
    # each refused until refusals have lasted state_timeout (0.1 s) from the first.
    safety = controlling(ControllerSafety(LIMITS, lockstep=True), now=0)
    future = 2 ** 31 * 10 ** 9 - 3  # near the largest stamp a header holds
    for k in range(3):
        assert safety.state_refusal(future + k, (1 + k) * MS) is None
        safety.state_received(future + k, (1 + k) * MS)
    future += 2
    real = 1 * MS
    assert safety.state_refusal(real, 10 * MS) is not None
    assert safety.state_refusal(real, 110 * MS) is not None  # exactly state_timeout: not yet
    assert safety.state_refusal(real, 210 * MS) is None
    assert safety.state_received(real, 210 * MS)
    assert safety.counters == {'stamps_reordered': 1}
    assert safety.level == WARN and safety.message == (
        f'states stamped before {future} ns refused for 0.200 s: stamps ordered afresh from '
        '1000000 ns')
    safety.command_sent()
    assert (safety.level, safety.message) == (OK, 'controlling')
    # Ordered afresh: the next stamp going back is refused again, for state_timeout.
    assert safety.state_refusal(real - 1, 220 * MS) is not None
    assert safety.state_refusal(real + 1, 230 * MS) is None


def test_resume_ramps_the_torque_in_linearly_then_reports_ok():
    safety = controlling(ControllerSafety(LIMITS))
    assert safety.check(200 * MS)
    safety.state_received(300 * MS, 300 * MS)
    assert (safety.level, safety.message) == (OK, 'joint states resumed: ramping torque in')
    assert safety.ramp(300 * MS) == 0.0
    assert safety.ramp(350 * MS) == pytest.approx(0.25, abs=1e-12)
    assert safety.ramp(450 * MS) == pytest.approx(0.75, abs=1e-12)
    assert safety.ramp(500 * MS) == 1.0
    assert (safety.level, safety.message) == (OK, 'controlling')
    assert safety.ramp(501 * MS) == 1.0


def test_no_ramp_resumes_at_full_torque():
    safety = controlling(ControllerSafety(SafetyLimits(resume_ramp=0.0)))
    assert safety.check(200 * MS)
    safety.state_received(300 * MS, 300 * MS)
    assert safety.ramp(300 * MS) == 1.0


def test_supervisor_lost_counts_from_the_first_weights_only():
    safety = controlling(ControllerSafety(LIMITS))
    assert not safety.check(50 * MS) and not safety.supervisor_lost  # no weights ever: no loss
    safety.weights_received(60 * MS)
    safety.state_received(1000 * MS, 1000 * MS)
    assert not safety.check(1060 * MS)
    safety.state_received(1061 * MS, 1061 * MS)
    safety.check(1061 * MS)
    assert safety.supervisor_lost and safety.counters == {'supervisor_lost_events': 1}
    assert safety.level == WARN
    assert safety.message == 'no weights for 1.001 s: supervisor lost, keeping '
    safety.state_received(1062 * MS, 1062 * MS)
    safety.check(1062 * MS, 'q_diag=[1.0], r=1.0')
    assert safety.counters == {'supervisor_lost_events': 1}  # once per loss
    safety.command_sent()
    assert safety.level == WARN  # a good command does not clear a lost supervisor
    safety.weights_received(1063 * MS)
    assert (safety.level, safety.message) == (OK, 'supervisor weights resumed')


def test_warn_lasts_while_either_fault_lasts_in_both_orders():
    safety = controlling(ControllerSafety(LIMITS))
    safety.weights_received(0)
    assert safety.check(1001 * MS)  # both silent: stale and lost
    assert safety.stale and safety.supervisor_lost
    # Weights first: still WARN, no state.
    safety.weights_received(1100 * MS)
    assert (safety.level, safety.message) == (WARN, 'supervisor weights resumed; still no '
                                                    'valid joint state: zero torque')
    safety.state_received(1200 * MS, 1200 * MS)
    assert safety.level == OK
    # The other order: both silent again, states first.
    assert safety.check(2300 * MS)
    assert safety.counters == {'stale_state_events': 2, 'supervisor_lost_events': 2}
    safety.state_received(2400 * MS, 2400 * MS)
    assert (safety.level, safety.message) == (WARN, 'joint states resumed: ramping torque in; '
                                                    'supervisor still lost, keeping the last '
                                                    'weights')
    assert safety.ramp(2700 * MS) == 1.0
    assert safety.level == WARN  # the ramp ending does not clear a lost supervisor
    safety.weights_received(2800 * MS)
    assert safety.level == OK


def test_a_failed_command_is_error_until_the_next_good_one():
    safety = controlling(ControllerSafety(LIMITS))
    safety.command_sent('non-finite torque [nan, 0.0]: sending zero')
    assert (safety.level, safety.message) == (ERROR, 'non-finite torque [nan, 0.0]: sending '
                                                     'zero')
    safety.command_sent()
    assert (safety.level, safety.message) == (OK, 'controlling')


@pytest.mark.parametrize('limits', [{'state_timeout': 0.0}, {'weights_timeout': -1.0},
                                    {'resume_ramp': -0.1}, {'state_timeout': float('nan')}])
def test_limits_are_checked(limits):
    with pytest.raises(ValueError):
        SafetyLimits(**limits)
