"""Fixed-step integrators, independent of any particular model."""


def rk4(f, x, dt):
    """
    Return ``x(t + dt)`` for ``dx/dt = f(x)`` by one classical Runge-Kutta 4 step.

    States are plain sequences of floats: for the 4-state arm, Python arithmetic on lists
    is several times faster than numpy's per-call overhead.

    :param f: callable mapping a state sequence to its time derivative.
    :param x: the state at ``t``.
    :param dt: the step (s).
    """
    half = 0.5 * dt
    k1 = f(x)
    k2 = f([xi + half * ki for xi, ki in zip(x, k1)])
    k3 = f([xi + half * ki for xi, ki in zip(x, k2)])
    k4 = f([xi + dt * ki for xi, ki in zip(x, k3)])
    sixth = dt / 6.0
    return [xi + sixth * (a + 2.0 * b + 2.0 * c + d)
            for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
