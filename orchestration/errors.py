"""Exceptions raised by the orchestrator.

Two kinds of failure reach the user: a scenario that cannot be accepted
(:class:`ScenarioError`, raised at load time, before any FMU is instantiated) and a
simulation that fails while running (:class:`SimulationError`, raised by the one
choke point that calls FMUs, or by a connection element).
"""

from __future__ import annotations

__all__ = ["ScenarioError", "SimulationError", "DivergenceError", "ElementError", "AlgebraicLoopError",
           "TerminationRequest"]


class ScenarioError(ValueError):
    """A scenario file (or an override) is invalid.

    Parameters
    ----------
    source : str
        File (or ``"--set"`` / ``"<scenario>"``) the offending value came from.
    key : str
        Dotted key path of the offending value, e.g. ``"connection[2].to"``.
    problem : str
        What is wrong and what is allowed.
    """

    def __init__(self, source: str, key: str, problem: str):
        self.source = str(source)
        self.key = key
        self.problem = problem
        where = f"{_one_line(self.source)}: [{_one_line(key)}]" if key else \
            f"{_one_line(self.source)}:"
        super().__init__(f"{where} {_one_line(problem)}")

    def __reduce__(self):  # picklable (from a worker process) with its three parts
        return type(self), (self.source, self.key, self.problem)


def _one_line(text: str) -> str:
    """``text`` with control characters escaped, so that a message stays on one line."""
    text = str(text)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii")
                   for c in text)


class SimulationError(RuntimeError):
    """A co-simulation failed while running.

    Parameters
    ----------
    instance : str
        Name of the component instance (or connection) that failed.
    function : str
        FMI function (e.g. ``"fmi2DoStep"``) or operation that failed.
    time : float or None
        Communication time of the failure [s]; ``None`` before initialization.
    detail : str, optional
        Further explanation, e.g. the last log message of the FMU.
    """

    def __init__(self, instance: str, function: str, time: float | None, detail: str = ""):
        self.instance = instance
        self.function = function
        self.time = time
        self.detail = detail
        when = "before initialization" if time is None else f"at t = {time:.9g} s"
        message = f"{instance}: {function} failed {when}"
        if detail:
            message += f": {detail}"
        super().__init__(message)


class DivergenceError(SimulationError):
    """The co-simulation diverged: a state or output became non-finite or overflowed.

    Parameters
    ----------
    instance, function, time, detail
        As for :class:`SimulationError`.
    variable : str, optional
        The offending column, ``"instance.variable"``.
    value : float, optional
        Its value (non-finite, or the largest finite one before an overflow).
    """

    def __init__(self, instance: str, function: str, time: float | None, detail: str = "", *,
                 variable: str = "", value: float | None = None):
        super().__init__(instance, function, time, detail)
        self.variable = variable
        self.value = value


class ElementError(ValueError):
    """A connection element received or produced a value it cannot handle.

    Raised by elements inside the master loop (e.g. a delay ``tau(t)`` outside
    ``[0, max_delay]``); the master re-raises it as a :class:`SimulationError`
    naming the connection.
    """


class AlgebraicLoopError(ValueError):
    """The connection graph contains a cycle of direct feed-through.

    Parameters
    ----------
    loop : sequence of str
        The variables on the cycle, ``"instance.variable"``, in signal order, the
        first repeated at the end.
    """

    def __init__(self, loop):
        self.loop = tuple(loop)
        super().__init__(
            "algebraic loop (cycle of direct feed-through): " + " -> ".join(self.loop)
        )


class TerminationRequest(Exception):
    """An FMU asked to end the simulation after its step from ``time``: not a failure.

    FMI 2.0: ``fmi2DoStep`` returned ``fmi2Discard`` and ``fmi2GetBooleanStatus(fmi2Terminated)``
    is true; FMI 3.0: ``fmi3DoStep`` set ``terminateSimulation``. The master completes that
    communication step and ends the run there, as fmusim does
    (:meth:`orchestration.cosim.master.CoSimulation.advance`).

    Parameters
    ----------
    instance : str
        The component instance that asked.
    time : float
        Communication time of the step's start [s].
    reached : float
        Where the FMU says it got to (FMI 2.0 ``fmi2LastSuccessfulTime``) [s]; NaN: the end
        of the step (FMI 3.0, or not said).
    """

    def __init__(self, instance: str, time: float, reached: float = float("nan")):
        self.instance = instance
        self.time = time
        self.reached = reached
        super().__init__(f"{instance} asked to terminate the simulation in its step from t = {time:.9g} s")

    def __reduce__(self):
        return type(self), (self.instance, self.time, self.reached)
