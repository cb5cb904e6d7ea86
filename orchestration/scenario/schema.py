"""The scenario schema: frozen dataclasses of a checked scenario, and the override syntax.

:mod:`orchestration.scenario.load` builds these from a TOML file (and ``--set`` overrides); every
other module reads them. Nothing here checks values against FMUs: a :class:`Scenario` exists
only after the loader checked it.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..cosim.elements import make_element
from ..errors import ScenarioError

__all__ = [
    "SimulationSettings",
    "ComponentSpec",
    "ElementSpec",
    "ConnectionSpec",
    "Scenario",
    "Override",
    "parse_override",
    "parse_value",
]


@dataclass(frozen=True)
class SimulationSettings:
    """The ``[simulation]`` table.

    Parameters
    ----------
    start, stop, step : float
        Communication grid [s]: ``t_k = start + k*step``, ``k = 0 .. n_steps``.
    master : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    """

    stop: float
    step: float
    start: float = 0.0
    master: str = "gauss-seidel"

    @property
    def n_steps(self) -> int:
        """Number of communication steps from start to stop."""
        return int(round((self.stop - self.start) / self.step))


@dataclass(frozen=True)
class ComponentSpec:
    """One ``[[component]]``: an FMU instance and its parameter start values.

    Parameters
    ----------
    name : str
        Instance name.
    fmu : str
        As written in the file (model identifier or path).
    path : pathlib.Path
        Resolved ``.fmu`` file.
    model_identifier : str
        From the model description.
    parameters : tuple of (str, value)
        Start values, already converted to the declared FMI type.
    unconnected : tuple of str
        Inputs (names or ``fnmatch`` patterns) meant to stay at their start values: no
        warning when no connection feeds them (:mod:`orchestration.scenario.wiring`).
    """

    name: str
    fmu: str
    path: Path
    model_identifier: str
    parameters: tuple[tuple[str, Any], ...] = ()
    unconnected: tuple[str, ...] = ()

    @property
    def parameter_dict(self) -> dict[str, Any]:
        return dict(self.parameters)


@dataclass(frozen=True)
class ElementSpec:
    """One connection element: registry ``type`` and its parameters.

    ``element`` is the element the loader built (and thereby checked) once, on the scenario's
    grid; :meth:`build` hands out fresh copies of it, so expressions are compiled once per run.
    """

    type: str
    parameters: tuple[tuple[str, Any], ...] = ()
    element: Any = field(default=None, compare=False, repr=False)

    @property
    def parameter_dict(self) -> dict[str, Any]:
        return dict(self.parameters)

    def __getstate__(self):
        # a built element holds compiled expressions (closures): pickle the spec only
        return {"type": self.type, "parameters": self.parameters, "element": None}

    def __setstate__(self, state):
        for name, value in state.items():
            object.__setattr__(self, name, value)

    def build(self, start: float, step: float, label: str = ""):
        """A fresh element on the grid ``start + k*step`` [s] (reset, sharing nothing mutable
        with other copies); built from ``type`` and ``parameters`` if the loader did not."""
        if self.element is None:
            return make_element(self.type, self.parameter_dict, start=start, step=step,
                                label=label)
        element = copy.copy(self.element)
        element.reset()
        return element


@dataclass(frozen=True)
class ConnectionSpec:
    """One ``[[connection]]``: ``source`` and ``target`` as ``"instance.variable"``."""

    source: str
    target: str
    elements: tuple[ElementSpec, ...] = ()

    @property
    def label(self) -> str:
        """``"source -> target"``, as element error messages name the connection."""
        return f"{self.source} -> {self.target}"

    def build_elements(self, start: float, step: float) -> tuple:
        """Fresh elements of this connection, in order (see :meth:`ElementSpec.build`)."""
        return tuple(e.build(start, step, self.label) for e in self.elements)


@dataclass(frozen=True)
class Scenario:
    """A checked scenario (see :mod:`orchestration.scenario.load` for the file format).

    Parameters
    ----------
    name : str
        Scenario name (file stem).
    source : str
        The file it was read from.
    description : str
    simulation : SimulationSettings
    components : tuple of ComponentSpec
    connections : tuple of ConnectionSpec
    outputs : tuple of str
        Columns to record, ``"instance.variable"``.
    order : tuple of str
        Gauss-Seidel order of the instances (upstream first), found by the load-time check
        for algebraic loops.
    channels : tuple of Channel
        The loop's channels (:func:`orchestration.outputs.channels.find_channels`): names and
        units of ``e_i``, ``v_i`` for every output.
    """

    name: str
    source: str
    description: str
    simulation: SimulationSettings
    components: tuple[ComponentSpec, ...]
    connections: tuple[ConnectionSpec, ...]
    outputs: tuple[str, ...]
    order: tuple[str, ...] = ()
    channels: tuple = ()

    def run_metadata(self, master: str) -> dict[str, Any]:
        """What a host records of the run beside its columns (:attr:`SimulationResult.metadata`):
        scenario, ``master``, the time grid, the components' models and the channels."""
        sim = self.simulation
        return {"scenario": self.name, "master": master, "start": sim.start, "stop": sim.stop,
                "step": sim.step, "components": {c.name: c.model_identifier for c in self.components},
                "channels": [c.as_dict() for c in self.channels]}

    def component(self, name: str) -> ComponentSpec:
        """The component called ``name``."""
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)


# -- overrides ---------------------------------------------------------------------------

class Override(str):
    """An override ``"instance.param=value"`` that remembers the option it came from.

    ``Override("simulation.stop=5.0", "--stop")`` is blamed on ``--stop`` in error messages;
    a plain string is blamed on ``--set``.
    """

    origin: str

    def __new__(cls, text: str, origin: str = "--set"):
        self = super().__new__(cls, text)
        self.origin = origin
        return self


def simulation_overrides(sets, **simulation) -> list:
    """The ``--set`` overrides ``sets``, then one per simulation option given (``stop=``,
    ``step=``, ``master=``; None: not given), each blamed on its own option (``--stop``...)."""
    found = list(sets)
    for key, value in simulation.items():
        if value is not None:
            text = f"simulation.{key}={value!r}" if isinstance(value, float) else f"simulation.{key}={value}"
            found.append(Override(text, f"--{key}"))
    return found


def origin_of(text: str) -> str:
    """The option an override came from: its :class:`Override` origin, else ``"--set"``."""
    return getattr(text, "origin", "--set")


_INT = re.compile(r"^[+-]?\d+$")
_FLOAT = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?(inf|nan)$", re.I)


def parse_value(text: str):
    """Parse an override value without ``eval``.

    ``true``/``false`` -> bool, whole numbers -> int, decimal numbers -> float, text in
    single or double quotes -> that text, anything else -> the text as is.
    """
    stripped = text.strip()
    if stripped in ("true", "false"):
        return stripped == "true"
    if _INT.match(stripped):
        return int(stripped)
    if _FLOAT.match(stripped):
        return float(stripped)
    if len(stripped) >= 2 and stripped[0] == stripped[-1] and stripped[0] in "\"'":
        return stripped[1:-1]
    return stripped


def parse_override(text: str) -> tuple[str, str, Any]:
    """Split ``"instance.param=value"`` into ``(instance, param, value)``.

    ``instance`` may be ``simulation`` (then ``param`` is ``start``, ``stop``, ``step``
    or ``master``).
    """
    key, sep, value = text.partition("=")
    instance, dot, param = key.strip().partition(".")
    if not sep or not dot or not instance or not param:
        raise ScenarioError(origin_of(text), text, "expected instance.parameter=value, e.g. "
                            "plant.m1=6 or simulation.stop=5")
    return instance, param, parse_value(value)
