"""The ``TransportDelay`` FMU's core: N transport-delay channels of :class:`~fmu_src.delay.DelayLine`.

Channel ``i`` delivers ``y_i(t_k) = u_i(t_k − τ_i(t_k))`` at the communication points
``t_k``, with ``τ_i`` an expression of ``t`` (the project's safe evaluator), bounded by
``max_delay_i``, linearly interpolated, and a constant initial function before the start.
It is the same numerics as the ``delay`` connection element, so a loop that puts the FMU
where the element was (Gauss-Seidel, the FMU right after the signal's source) gives the same
numbers bit for bit.

The communication grid is fixed at the first step (its start and size); before it, at the
start time, the output needs no grid: it is the input when ``τ = 0``, else the initial value.
"""

import math
from dataclasses import dataclass

from .delay import DelayLine
from .stepping import STEP_TOLERANCE
from .errors import ParameterError, merge_flat, require, require_finite
from .expressions import ExpressionError, compile_expression

CHANNELS = 4
"""Channels of the built FMU: the four state delays of ``paper-external-delay``."""


@dataclass(frozen=True)
class DelayChannel:
    """One channel's parameters.

    Parameters
    ----------
    tau : str
        ``τ(t)`` in s, an expression of ``t`` in s (e.g. ``"0.2*(1.1 + sin(t))"``; ``"0"``
        passes the input through).
    max_delay : float
        Bound of ``τ``, s (finite, >= 0); sizes the history (``ceil(max_delay/H) + 2``).
    initial : str
        Value of the constant initial function as a number, or empty: the first input value.
    """

    tau: str = "0"
    max_delay: float = 1.0
    initial: str = ""

    def validate(self, suffix=""):
        """Compile ``τ`` and check the bound and the initial value (names ``tau1``... with ``suffix="1"``)."""
        self.tau_function(suffix)
        require_finite("max_delay" + suffix, self.max_delay)
        require(self.max_delay >= 0, "max_delay" + suffix, self.max_delay, f"max_delay{suffix} >= 0")
        self.initial_value(suffix)
        return self

    def tau_function(self, suffix=""):
        """``τ`` compiled: a function of ``t`` (s) returning s."""
        try:
            return compile_expression(self.tau, ("t",))
        except ExpressionError as exc:
            raise ParameterError("tau" + suffix, self.tau, f"an expression of t ({exc})") from None

    def initial_value(self, suffix=""):
        """The initial value as a float, or None for 'the first input value'."""
        text = self.initial.strip()
        if not text:
            return None
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ParameterError("initial" + suffix, self.initial, "a finite number, or empty (the first input)")
        return value


@dataclass(frozen=True)
class TransportDelayParams:
    """The parameters of the ``TransportDelay`` FMU: :data:`CHANNELS` channels."""

    channels: tuple = (DelayChannel(),) * CHANNELS

    @classmethod
    def from_flat(cls, values):
        """Build from FMU parameter names (``tau1, max_delay1, initial1, tau2, ...``)."""
        d = merge_flat("transport delay", cls().flat(), values)
        return cls(tuple(DelayChannel(d[f"tau{i}"], d[f"max_delay{i}"], d[f"initial{i}"])
                         for i in range(1, CHANNELS + 1)))

    def flat(self):
        """The parameters under their FMU names."""
        d = {}
        for i, c in enumerate(self.channels, start=1):
            d.update({f"tau{i}": c.tau, f"max_delay{i}": c.max_delay, f"initial{i}": c.initial})
        return d

    def validate(self):
        """Validate each channel, reported with the FMU names ``tau1``, ``max_delay2``..."""
        for i, channel in enumerate(self.channels, start=1):
            channel.validate(str(i))
        return self


class TransportDelayBank:
    """The running channels: outputs at a communication point, the grid fixed at the first step.

    Parameters
    ----------
    params : TransportDelayParams
        Validated parameters.
    """

    def __init__(self, params):
        self.params = params
        self.taus = tuple(c.tau_function(str(i)) for i, c in enumerate(params.channels, start=1))
        self.initials = tuple(c.initial_value(str(i)) for i, c in enumerate(params.channels, start=1))
        self.lines = None
        self.grid = None
        self.ended = False  # a final step shorter than the grid's has run

    def trace_interface(self):
        """What the standalone generator reads of the bank (orchestration/standalone/generate.py):
        ``{"max_delays": (s, ...), "initials": (value or None, ...), "taus": (callable, ...)}``
        per channel, ``taus[i](t)`` the delay τ_i (s) at ``t`` (s)."""
        return {"max_delays": tuple(c.max_delay for c in self.params.channels), "initials": self.initials,
                "taus": self.taus}

    def _fix_grid(self, start, step):
        self.grid = (float(start), float(step))
        self.lines = [DelayLine(tau, c.max_delay, step, start, initial)
                      for tau, c, initial in zip(self.taus, self.params.channels, self.initials)]

    def outputs(self, t, u):
        """``(y_1 .. y_N)`` at the communication point ``t`` (s) for the inputs ``u`` held there.

        Raises
        ------
        fmu_src.delay.DelayOutOfRange
            ``τ_i(t)`` outside ``[0, max_delay_i]``.
        """
        if self.lines is None:
            out = []
            for tau, c, initial, x in zip(self.taus, self.params.channels, self.initials, u):
                value = tau(t)
                DelayLine.check_bounds(t, value, c.max_delay)
                out.append(x if value == 0.0 or initial is None else initial)
            return tuple(out)
        return tuple([line(t, x) for line, x in zip(self.lines, u)])

    def step(self, t, h, u):
        """Record the inputs ``u`` held over ``[t, t + h]`` (the grid is fixed at the first call).

        A step shorter than the first is taken as the final one that a stop time demands (a
        master that sums ``t += H`` ends with a step of about 1e-13 s); a step after it is refused.

        Raises
        ------
        ValueError
            ``h`` differs from the first step (the grid is fixed) other than by a shorter final
            step, or a channel's buffer would exceed :data:`fmu_src.delay.MAX_SLOTS` (a
            :class:`ParameterError`).
        """
        if self.lines is None:
            self._fix_grid(t, h)
        elif self.ended or (abs(h - self.grid[1]) > STEP_TOLERANCE * self.grid[1] and not h < self.grid[1]):
            raise ValueError(f"communication step {h!r} s differs from the first step {self.grid[1]!r} s; "
                             "the transport delay's grid is fixed at the first step"
                             + (" and a shorter final step has run" if self.ended else ""))
        elif abs(h - self.grid[1]) > STEP_TOLERANCE * self.grid[1]:
            self.ended = True
        for line, x in zip(self.lines, u):
            line(t, x)

    def get_state(self):
        """JSON-able state: the grid (or None before the first step) and each channel's line."""
        if self.lines is None:
            return None
        return {"grid": list(self.grid), "ended": self.ended, "lines": [line.get_state() for line in self.lines]}

    def set_state(self, state):
        """Restore :meth:`get_state` output."""
        if state is None:
            self.lines = self.grid = None
            self.ended = False
            return
        self._fix_grid(*state["grid"])
        self.ended = state.get("ended", False)
        for line, s in zip(self.lines, state["lines"]):
            line.set_state(s)
