"""Fixed-step classical Runge-Kutta integration (MODEL.md §1, [gap]: RK4 with sub-stepping)."""

import math


def rk4_step(f, t, x, h):
    """Advance ``x' = f(t, x)`` by one classical fourth-order Runge-Kutta step.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> sequence of float``, the right-hand side.
    t : float
        Time at the start of the step, s.
    x : sequence of float
        State at ``t``.
    h : float
        Step, s.

    Returns
    -------
    list of float
        State at ``t + h``.
    """
    h2 = 0.5 * h
    k1 = f(t, x)
    k2 = f(t + h2, [a + h2 * b for a, b in zip(x, k1)])
    k3 = f(t + h2, [a + h2 * b for a, b in zip(x, k2)])
    k4 = f(t + h, [a + h * b for a, b in zip(x, k3)])
    h6 = h / 6.0
    return [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]


def substeps(step, max_step):
    """Number of internal steps ``ceil(H / max_step)`` for a communication step ``H``.

    The internal step is then ``H / substeps(H, max_step) <= max_step``. A relative slack of
    1e-12 keeps ``H = max_step`` from becoming two steps through round-off.
    """
    return max(1, int(math.ceil(step / max_step * (1.0 - 1e-12))))
