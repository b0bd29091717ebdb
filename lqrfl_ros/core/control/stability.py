"""
Closed-loop stability of state feedback ``u = -K x`` on ``dx = A x + B u``.

The damping ratio of a pole ``s`` is ``zeta = -Re(s) / |s|``: 1 for a real stable pole,
``cos`` of the angle to the negative real axis for a complex one, <= 0 for a pole on or
right of the imaginary axis. A pole at the origin, where the ratio is 0 / 0, is given
``zeta = 0``, so ``zeta > 0`` holds exactly for the poles with ``Re(s) < 0``.

A gain that changes with time (fuzzy weights, re-linearization) is checked frozen at each
update; frozen-time stability is an indicator, not a proof for the time-varying loop.
"""

from lqrfl_ros.core.control.riccati import closed_loop_poles
import numpy as np


def damping_ratios(poles):
    """Return ``-Re(s) / |s|`` of each pole, with 0 for a pole at the origin."""
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
    magnitude = np.abs(poles)
    ratio = np.divide(-poles.real, magnitude, out=np.zeros(poles.shape),
                      where=magnitude > 0.0)
    return ratio


def least_damping_ratio(poles):
    """Return the smallest damping ratio of ``poles``: the least damped mode."""
    return float(np.min(damping_ratios(poles)))


def is_stable(poles):
    """Return True if every pole has a negative real part."""
    return bool(np.all(np.real(poles) < 0.0))


def gain_stability(a, b, k):
    """Return ``{'poles', 'min_damping_ratio', 'stable'}`` of ``A - B K``."""
    poles = closed_loop_poles(a, b, k)
    return {'poles': poles, 'min_damping_ratio': least_damping_ratio(poles),
            'stable': is_stable(poles)}


def updates_stability(updates):
    """
    Summarize the stability of a sequence of gain updates ``(t, K, A, B)``.

    Each gain is checked on the model ``(A, B)`` it was designed for.

    :returns: ``{'updates', 'min_damping_ratio', 'unstable_updates', 'first_unstable_t'}``;
        ``min_damping_ratio`` over all updates (``nan`` with no update) and
        ``first_unstable_t`` the time of the first unstable one (None if none is).
    """
    ratios, unstable = [], []
    for t, k, a, b in updates:
        check = gain_stability(a, b, k)
        ratios.append(check['min_damping_ratio'])
        if not check['stable']:
            unstable.append(float(t))
    return {'updates': len(ratios),
            'min_damping_ratio': float(min(ratios)) if ratios else float('nan'),
            'unstable_updates': len(unstable),
            'first_unstable_t': unstable[0] if unstable else None}
