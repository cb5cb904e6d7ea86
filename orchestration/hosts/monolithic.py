"""The reference result: the slaves' cores driven in one process, without FMI.

A second driver of the same cores the FMUs wrap (the catalog's parameter and law classes,
:class:`fmu_src.plant.ManipulatorPlant`, :class:`fmu_src.reference.Reference`,
:class:`fmu_src.deadzone.DeadZone`, :class:`fmu_src.transport_delay.TransportDelayBank`),
through the scenario's own connections and elements (the ones the loader built), with the sampled-data semantics of a Gauss-Seidel co-simulation
(``docs/MODEL.md`` §7). At every communication point ``t_k``, for each instance in the
scenario's Gauss-Seidel order: its inputs are set from the outputs they are connected to (each
through its connection's elements), then its outputs are evaluated. After recording, every
core advances by ``H`` with the inputs of ``t_k``.

Variable names come from each component's model description (what its slave registered); a
core maps them by position, as its slave does. A Gauss-Seidel co-simulation of the same
scenario therefore matches this bit for bit with the adcosim FMUs. Scenarios with other FMUs
(shaped FMUs, ``.fmu`` files from elsewhere), or with an input a core reads left unconnected,
are refused by name.
"""

from __future__ import annotations

import time as _time
from typing import Callable

import numpy as np

from fmu_src.models import CATALOG, parameters_of
from fmu_src.plant import ManipulatorPlant
from fmu_src.transport_delay import TransportDelayBank

from ..errors import ScenarioError
from ..cosim.model_description import core_parameters, model_description, variables
from ..outputs.results import SimulationResult
from ..scenario.schema import ComponentSpec, Scenario

__all__ = ["run_monolithic"]


class _Core:
    """One component's core behind the slave interface the driver needs.

    ``inputs``/``outputs`` are the model description's names; ``x`` holds the input values
    (start values until set); :meth:`evaluate` returns the outputs in declared order.
    """

    def __init__(self, component: ComponentSpec, start: float):
        md = model_description(component.path)
        self.name = component.name
        self.inputs = tuple(variables(md, "input"))
        self.outputs = tuple(variables(md, "output"))
        self.x = [float(v.start or 0.0) for v in variables(md, "input").values()]
        self.reads = self.inputs
        self.setup(parameters_of(component.model_identifier, core_parameters(component)),
                   component, start)

    def setup(self, params, component: ComponentSpec, start: float) -> None:
        raise NotImplementedError

    def evaluate(self, t: float) -> tuple:
        raise NotImplementedError

    def step(self, t: float, h: float) -> None:
        """Advance the core's states from ``t`` to ``t + h`` (stateless cores: nothing)."""


class _ReferenceCore(_Core):
    def setup(self, params, component, start):
        self.evaluate = params.outputs


class _DeadZoneCore(_Core):
    """An unconnected channel holds its input's start value, as in the FMU."""

    def setup(self, params, component, start):
        self.deadzone = params
        self.reads = ()

    def evaluate(self, t):
        return self.deadzone(self.x[0], self.x[1])


class _PlantCore(_Core):
    """Inputs: the two torques, then the four delayed states (read when external)."""

    def setup(self, params, component, start):
        self.plant = ManipulatorPlant(params, t0=start)
        self.external = params.delay_source == "external"
        self.reads = self.inputs if self.external else self.inputs[:2]

    def evaluate(self, t):
        return self.plant.outputs

    def step(self, t, h):
        x = self.x
        self.plant.do_step(h, (x[0], x[1]), x[2:6] if self.external else None)


class _LawCore(_Core):
    def setup(self, params, component, start):
        self.law = CATALOG[component.model_identifier].law(params)

    def evaluate(self, t):
        return self.law.output(tuple(self.x))

    def step(self, t, h):
        self.law.update(tuple(self.x), h)


class _TransportDelayCore(_Core):
    """The ``TransportDelay`` FMU's bank; an unconnected channel delays its input's start value."""

    def setup(self, params, component, start):
        self.bank = TransportDelayBank(params)
        self.reads = ()

    def evaluate(self, t):
        return self.bank.outputs(t, tuple(self.x))

    def step(self, t, h):
        self.bank.step(t, h, tuple(self.x))


_CORES = {"reference": _ReferenceCore, "deadzone": _DeadZoneCore, "plant": _PlantCore,
          "transport_delay": _TransportDelayCore}
"""Core name (:attr:`fmu_src.models.Model.core`) -> the core of a catalog model that is not a
controller (controllers run their catalog law, :class:`_LawCore`). A model without one is
refused by name."""


def _core_class(identifier: str):
    model = CATALOG.get(identifier)
    if model is not None and model.law is not None:
        return _LawCore
    return _CORES.get(model.core) if model is not None else None


def _refusal(scenario: Scenario, problem: str) -> ScenarioError:
    return ScenarioError(scenario.source, "", f"the monolithic reference cannot run this "
                         f"scenario: {problem}")


def _cores(scenario: Scenario) -> dict[str, _Core]:
    cores = {}
    for component in scenario.components:
        cls = _core_class(component.model_identifier)
        if cls is None:
            raise _refusal(scenario, f"{component.name} ({component.model_identifier}) has no "
                           "core in the catalog (shaped FMUs and FMUs from elsewhere run in "
                           "co-simulation only)")
        cores[component.name] = cls(component, scenario.simulation.start)
    return cores


def _wiring(scenario: Scenario, cores: dict[str, _Core]):
    """Per instance in Gauss-Seidel order: ``(core, [(input index, source core, output
    index, elements)])``; and the connected input values' places for recording."""
    into: dict[str, list] = {name: [] for name in cores}
    sim = scenario.simulation
    for c in scenario.connections:
        src, out = c.source.split(".", 1)
        dst, inp = c.target.split(".", 1)
        source, target = cores[src], cores[dst]
        into[dst].append((target.inputs.index(inp), source, source.outputs.index(out),
                          c.build_elements(sim.start, sim.step)))
    for name, core in cores.items():
        connected = {core.inputs[i] for i, *_ in into[name]}
        missing = [f"{name}.{i}" for i in core.reads if i not in connected]
        if missing:
            raise _refusal(scenario, f"every input a core reads must be connected; "
                           f"{', '.join(missing)} is not")
    return [(cores[name], into[name]) for name in scenario.order]


def _recorder(scenario: Scenario, cores: dict[str, _Core], values: dict[str, tuple]):
    """``row()``: the recorded columns at the current point, in ``scenario.outputs`` order."""
    getters = []
    for column in scenario.outputs:
        inst, var = column.split(".", 1)
        core = cores[inst]
        if var in core.outputs:
            getters.append((values, inst, core.outputs.index(var)))
        else:
            getters.append((None, core.x, core.inputs.index(var)))
    return lambda: [(table[key] if table is not None else key)[j] for table, key, j in getters]


def run_monolithic(scenario: Scenario, progress: Callable[[int, int], None] | None = None,
                   ) -> SimulationResult:
    """Simulate a scenario of adcosim FMUs in-process, without FMI.

    Parameters
    ----------
    scenario : Scenario
        E.g. ``load_scenario("paper")``; its master setting is ignored (the reference is
        sequential, as Gauss-Seidel).
    progress : callable, optional
        ``progress(k, n_steps)``, called about a hundred times.

    Returns
    -------
    SimulationResult
        The columns of ``scenario.outputs``, on the same time grid as the co-simulation.

    Raises
    ------
    ScenarioError
        A component without a core in the catalog, or an input a core reads unconnected.
    """
    tic = _time.perf_counter()
    sim = scenario.simulation
    start, h, n = sim.start, sim.step, sim.n_steps
    cores = _cores(scenario)
    schedule = _wiring(scenario, cores)
    values: dict[str, tuple] = {}
    row = _recorder(scenario, cores, values)
    data = np.empty((n + 1, len(scenario.outputs)))
    every = max(1, n // 100)
    for k in range(n + 1):
        t = start + k * h
        values.clear()
        for core, inputs in schedule:
            x = core.x
            for i, source, j, elements in inputs:
                out = values.get(source.name)
                if out is None:  # an output without feed-through, needed upstream
                    out = values[source.name] = source.evaluate(t)
                value = out[j]
                for element in elements:
                    value = element(t, value)
                x[i] = value
            values[core.name] = core.evaluate(t)
        data[k] = row()
        if k == n:
            break
        for core, _ in schedule:
            core.step(t, h)
        if progress is not None and (k + 1) % every == 0:
            progress(k + 1, n)
    time = start + np.arange(n + 1) * h
    metadata = scenario.run_metadata("monolithic")
    return SimulationResult(time, scenario.outputs, data, _time.perf_counter() - tic, metadata)
