"""The communication grid ``t_k = start + k*step``, ``k = 0 .. n``: the one check of it.

Used by the scenario loader (load time) and available to the master and the plant, so that
"is ``stop`` on the grid" has one answer, with one tolerance. Standard library only.
"""

__all__ = ["GRID_TOLERANCE", "MAX_POINTS", "MIN_STEP", "GridError", "communication_steps"]

GRID_TOLERANCE = 1e-9
"""Relative tolerance of ``start + n*step == stop``."""

MIN_STEP = 1e-9
"""Smallest communication step [s] (1 ns, libcosim's time unit)."""

MAX_POINTS = 10**9
"""Most communication points of one run."""


class GridError(ValueError):
    """A grid that cannot be run; ``name`` is the setting to change (``"stop"`` or ``"step"``)."""

    def __init__(self, name, problem):
        self.name = name
        self.problem = problem
        super().__init__(problem)


def communication_steps(start, stop, step):
    """The number ``n`` of communication steps from ``start`` to ``stop`` [s].

    Parameters
    ----------
    start, stop, step : float
        Finite numbers [s].

    Raises
    ------
    GridError
        ``step`` not > 0 or below :data:`MIN_STEP`, ``stop`` not after ``start``, more than
        :data:`MAX_POINTS` points, or ``stop - start`` not a whole multiple of ``step``
        (relative tolerance :data:`GRID_TOLERANCE`).
    """
    if not step > 0:
        raise GridError("step", f"must be > 0, got {step!r}")
    if not stop > start:
        raise GridError("stop", f"must be > start = {start!r}, got {stop!r}")
    if step < MIN_STEP:
        raise GridError("step", f"must be at least {MIN_STEP:g} s (1 ns), got {step!r}")
    points = (stop - start) / step
    if points > MAX_POINTS:
        raise GridError("stop", f"(stop - start) / step = {points:.3g} communication points; "
                                f"at most {MAX_POINTS:.0e}")
    n = round(points)
    if n < 1 or abs(start + n * step - stop) > GRID_TOLERANCE * max(1.0, abs(stop)):
        raise GridError("step", f"(stop - start) = {stop - start!r} s must be a whole multiple "
                                f"of step = {step!r} s")
    return n
