"""Mock slaves built from plain Python functions (no FMU), for algorithm tests.

A :class:`MockSlave` implements the slave interface of :mod:`orchestration.cosim.master`:
outputs are computed when read, from the state and the current inputs (like the
controller FMUs); ``do_step`` advances the state with the inputs held.
"""

from __future__ import annotations

import copy


class MockSlave:
    """A slave defined by ``output(x, u, t) -> dict`` and ``step(x, u, t, h) -> x``.

    Parameters
    ----------
    name : str
    inputs, outputs : sequence of str
    output : callable
        ``output(x, u, t) -> {output name: value}``; ``u`` maps input names to values.
    step : callable, optional
        ``step(x, u, t, h) -> new x`` (default: x unchanged).
    x0 : object, optional
        Initial state (deep-copied at initialization).
    feedthrough : dict, optional
        Output -> inputs it depends on (default: none).
    log : list, optional
        Shared event log receiving ``(event, name, t)`` for ``set``/``get``/``step``.
    """

    def __init__(self, name, inputs=(), outputs=(), output=None, step=None, x0=0.0,
                 feedthrough=None, log=None):
        self.name = name
        self.inputs = tuple(inputs)
        self.outputs = tuple(outputs)
        self.feedthrough = {o: tuple((feedthrough or {}).get(o, ())) for o in self.outputs}
        self._output = output or (lambda x, u, t: {o: 0.0 for o in self.outputs})
        self._step = step or (lambda x, u, t, h: x)
        self.x0 = x0
        self.log = log if log is not None else []
        self.closed = False

    def initialize(self, start, stop=None):
        self.t = start
        self.x = copy.deepcopy(self.x0)
        self.u = {i: 0.0 for i in self.inputs}

    def bind_outputs(self, names, buffer):
        names = list(names)

        def read(t):
            self.log.append(("get", self.name, t))
            values = self._output(self.x, self.u, self.t)
            for j, n in enumerate(names):
                buffer[j] = values[n]

        return read

    def bind_inputs(self, names, buffer):
        names = list(names)

        def write(t):
            self.log.append(("set", self.name, t))
            for j, n in enumerate(names):
                self.u[n] = buffer[j]

        return write

    def do_step(self, t, h):
        self.log.append(("step", self.name, t))
        self.x = self._step(self.x, dict(self.u), t, h)
        self.t = t + h

    def get_state(self):
        return copy.deepcopy((self.x, self.u, self.t))

    def set_state(self, state):
        self.x, self.u, self.t = copy.deepcopy(state)

    def free_state(self, state):
        pass

    def terminate(self):
        pass

    def close(self):
        self.closed = True


def counter(name="src", log=None):
    """Output ``y`` = number of steps done (no feed-through)."""
    return MockSlave(name, outputs=("y",), output=lambda x, u, t: {"y": float(x)},
                     step=lambda x, u, t, h: x + 1, x0=0, log=log)


def passthrough(name="mid", log=None, gain=1.0):
    """Output ``y = gain * u`` (direct feed-through)."""
    return MockSlave(name, inputs=("u",), outputs=("y",),
                     output=lambda x, u, t: {"y": gain * u["u"]},
                     feedthrough={"y": ("u",)}, log=log)


def integrator(name="sink", log=None):
    """State ``x' = u`` (Euler), output ``x`` (no feed-through)."""
    return MockSlave(name, inputs=("u",), outputs=("x",),
                     output=lambda x, u, t: {"x": x},
                     step=lambda x, u, t, h: x + h * u["u"], x0=0.0, log=log)


def adder(name="mid", log=None):
    """Output ``y = a + b`` (direct feed-through from both inputs)."""
    return MockSlave(name, inputs=("a", "b"), outputs=("y",),
                     output=lambda x, u, t: {"y": u["a"] + u["b"]},
                     feedthrough={"y": ("a", "b")}, log=log)
