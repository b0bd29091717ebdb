"""Fixed-step integrators, independent of any particular model."""


def rk4(f, x, dt):
    """
    Return ``x(t + dt)`` for ``dx/dt = f(x)`` by one classical Runge-Kutta 4 step.

    :param f: callable mapping a state array to its time derivative.
    :param x: the state at ``t``.
    :param dt: the step (s).
    """
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
