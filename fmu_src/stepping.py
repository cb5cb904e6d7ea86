"""What every plant of adcosim shares: its state, time from an integer step counter, the
internal RK4 grid fixed at the first communication step, and the delay history on that grid.

Standard library only (it runs inside the FMUs).
"""

from .delay import DelayHistory
from .errors import StepRefusedError
from .grid import GRID_TOLERANCE
from .integrate import rk4_step, substeps

__all__ = ["STEP_TOLERANCE", "MAX_SUBSTEPS", "SteppedPlant"]

MAX_SUBSTEPS = 10_000_000
"""The internal steps one communication step may take; a longer step is refused (discarded),
in both builds of a plant (the C build's ``ADC_MAX_SUBSTEPS``)."""


def _refuse_substeps(step, count):
    raise StepRefusedError(f"communication step {step!r} s needs {count!r} sub-steps of the plant's internal step "
                           f"(at most {MAX_SUBSTEPS}): the step is refused (fmi2Discard); take shorter steps")

STEP_TOLERANCE = GRID_TOLERANCE
"""Relative round-off up to which a communication step is a multiple of the internal step
(the communication grid's tolerance, :data:`fmu_src.grid.GRID_TOLERANCE`)."""


class SteppedPlant:
    """Base of the plants: the bookkeeping around their ``do_step``.

    A subclass sets ``params`` (with ``initial_state``), ``_max_step`` (s, bound of the
    internal step), ``_window`` (s, the longest delay the history must cover) and
    ``_external`` (delayed values come from inputs, no history kept), then calls
    :meth:`reset`. Its ``do_step`` takes the number of internal steps (and a final piece off
    the grid) from :meth:`_substeps_for`, integrates on the grid ``t0 + k·h`` (the piece
    after it, not pushed into the history) and records them with :meth:`_advanced`.
    """

    def reset(self, t0=0.0):
        """Back to the initial state at time ``t0`` (s); the history is emptied."""
        self.t0 = float(t0)
        self.state = self.params.initial_state
        self.steps = 0
        self.h = None
        self.tail = 0.0
        self.history = None

    @property
    def time(self):
        """Current time ``t0 + steps·h + tail`` in s, from the internal step counter."""
        return self.t0 if self.h is None else self.t0 + self.steps * self.h + self.tail

    @property
    def outputs(self):
        """The state, in the order of the plant's outputs."""
        return self.state

    @property
    def external(self):
        """True when the delayed values come from inputs (no history kept)."""
        return self._external

    # -- what the standalone generator reads (orchestration/standalone/generate.py) ----------

    def trace_interface(self):
        """The constants of the plant's C build: ``{"window": s, "max_step": s, "external": bool}``
        (the longest delay the history covers, the bound of the internal step, delayed values
        from inputs). With :meth:`trace_one_substep`, the public plant's side of the generator:
        a new plant built on this class needs no change there."""
        return {"window": self._window, "max_step": self._max_step, "external": self._external}

    def trace_one_substep(self, hs):
        """Make every later :meth:`do_step` of this instance one internal RK4 step of ``hs``
        (s, possibly a traced value) off the grid, whatever the communication step: how the
        generator traces the body of one internal step. Only for tracing: the instance is then
        no longer a simulation of the plant."""
        self._substeps_for = lambda step: (0, hs)

    def _substeps_for(self, step):
        """The internal steps of the communication step ``step`` (s): ``(n, tail)``.

        The first step fixes the grid ``t0 + k·h``. A step is ``n`` internal steps of ``h``
        when it is a multiple of ``h`` up to the relative round-off :data:`STEP_TOLERANCE`
        (``tail = 0``), else ``n = floor(step / h)`` steps and then one RK4 step of
        ``tail = step - n·h`` (s), which ends off the grid: a final step that the stop time
        demands (a master that sums ``t += H`` ends with a step of about 1e-13 s), integrated
        exactly. Its end is kept out of the history, so the history stays on its grid.

        Raises
        ------
        ValueError
            If a step follows a step that ended off the grid.
        fmu_src.errors.StepRefusedError
            If the step needs more than :data:`MAX_SUBSTEPS` internal steps.
        """
        if self.h is None:
            if not step / self._max_step * (1.0 - 1e-12) <= MAX_SUBSTEPS:  # also NaN, infinity
                _refuse_substeps(step, step / self._max_step)
            n = substeps(step, self._max_step)
            self.h = step / n
            if not self._external:
                self.history = DelayHistory(self.state, self.t0, self.h, self._window)
            return n, 0.0
        if self.tail:
            raise ValueError(f"communication step {step!r} s after a step that ended off the internal grid "
                             f"(h = {self.h!r} s, fixed at the first step): a step that is not a multiple of "
                             "h must be the last one")
        if not step / self.h <= MAX_SUBSTEPS + 0.5:  # round() would exceed it
            _refuse_substeps(step, step / self.h)
        n = round(step / self.h)
        if n >= 1 and abs(n * self.h - step) <= STEP_TOLERANCE * step:
            return n, 0.0
        n = int(step // self.h)
        return n, step - n * self.h

    def _integrate(self, rhs, x, count, tail, diverged, check, push):
        """Run ``count`` RK4 steps of ``h`` and a ``tail`` (s, 0: none) from the current time,
        then store the state. ``diverged(t, x, exc)`` is the error raised when a step fails with
        an arithmetic error, ``check(x, t)`` refuses a non-finite state at the end of each step,
        ``push(x)`` (or None) records the state after each whole step in the history."""
        k0, t0, h = self.steps, self.t0, self.h
        for i in range(count + (1 if tail else 0)):
            t = t0 + (k0 + i) * h
            hi = h if i < count else tail
            try:
                x = rk4_step(rhs, t, x, hi)
            except (ValueError, OverflowError, ZeroDivisionError) as exc:
                raise diverged(t, x, exc) from None
            check(x, t + hi)
            if push is not None and i < count:
                push(x)
        self.state = tuple(x)
        self._advanced(k0, count, tail)

    def _advanced(self, k0, n, tail):
        """Record that a step of ``n`` internal steps from step ``k0`` and a ``tail`` (s) ran."""
        self.steps = k0 + n
        self.tail = tail

    def get_state(self):
        """JSON-able snapshot of the full state (time grid, state, history)."""
        return {"t0": self.t0, "steps": self.steps, "h": self.h, "tail": self.tail, "state": list(self.state),
                "history": None if self.history is None else self.history.get_state()}

    def set_state(self, snapshot):
        """Restore a snapshot taken by :meth:`get_state`."""
        self.t0, self.steps, self.h = snapshot["t0"], snapshot["steps"], snapshot["h"]
        self.tail = snapshot.get("tail", 0.0)
        self.state = tuple(snapshot["state"])
        hist = snapshot["history"]
        self.history = None if hist is None else DelayHistory.from_state(hist)
