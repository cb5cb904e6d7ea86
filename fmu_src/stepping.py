"""What every plant of adcosim shares: its state, time from an integer step counter, the
internal RK4 grid fixed at the first communication step, and the delay history on that grid.

Standard library only (it runs inside the FMUs).
"""

from .delay import DelayHistory
from .integrate import substeps

__all__ = ["SteppedPlant"]


class SteppedPlant:
    """Base of the plants: the bookkeeping around their ``do_step``.

    A subclass sets ``params`` (with ``initial_state``), ``_max_step`` (s, bound of the
    internal step), ``_window`` (s, the longest delay the history must cover) and
    ``_external`` (delayed values come from inputs, no history kept), then calls
    :meth:`reset`. Its ``do_step`` takes the number of internal steps from
    :meth:`_substeps_for`, integrates on the grid ``t0 + k·h`` and advances ``steps``.
    """

    def reset(self, t0=0.0):
        """Back to the initial state at time ``t0`` (s); the history is emptied."""
        self.t0 = float(t0)
        self.state = self.params.initial_state
        self.steps = 0
        self.h = None
        self.history = None

    @property
    def time(self):
        """Current time ``t0 + steps·h`` in s, from the internal step counter."""
        return self.t0 if self.h is None else self.t0 + self.steps * self.h

    @property
    def outputs(self):
        """The state, in the order of the plant's outputs."""
        return self.state

    def _substeps_for(self, step):
        """Internal steps in the communication step ``step`` (s); the first step fixes the grid.

        Raises
        ------
        ValueError
            If ``step`` is not a whole multiple of the internal step fixed at the first step.
        """
        if self.h is None:
            n = substeps(step, self._max_step)
            self.h = step / n
            if not self._external:
                self.history = DelayHistory(self.state, self.t0, self.h, self._window)
            return n
        n = round(step / self.h)
        if n < 1 or abs(n * self.h - step) > 1e-9 * step:
            raise ValueError(f"communication step {step!r} s is not a multiple of the internal step {self.h!r} s"
                             " fixed at the first step")
        return n

    def get_state(self):
        """JSON-able snapshot of the full state (time grid, state, history)."""
        return {"t0": self.t0, "steps": self.steps, "h": self.h, "state": list(self.state),
                "history": None if self.history is None else self.history.get_state()}

    def set_state(self, snapshot):
        """Restore a snapshot taken by :meth:`get_state`."""
        self.t0, self.steps, self.h = snapshot["t0"], snapshot["steps"], snapshot["h"]
        self.state = tuple(snapshot["state"])
        hist = snapshot["history"]
        self.history = None if hist is None else DelayHistory.from_state(hist)
