"""The paper's closed loop simulated in one process, without FMI: the reference result.

The same core objects the FMUs wrap (:class:`fmu_src.reference.Reference`, the control laws
of :mod:`fmu_src.controllers`, :class:`fmu_src.plant.ManipulatorPlant`) and the same
connection elements the master applies (dead-zone, delays) are called directly, with the
sampled-data semantics of MODEL.md section 7 and the same order of floating-point
operations as a Gauss-Seidel co-simulation, at every communication point ``t_k``:

1. ``yd = reference.outputs(t_k)``, ``q = plant.outputs`` (states at ``t_k``);
2. ``out = law.output(q + yd)``; ``u_i = elements(t_k, v_i)`` (dead-zone on the
   connection); with external delays, ``q_del = delay(t_k, q)``;
3. record; then ``law.update(q + yd, H)`` and ``plant.do_step(H, u, q_del)``.

A Gauss-Seidel co-simulation of the same scenario therefore matches this to round-off
(bit for bit with the adcosim FMUs). Only scenarios of the paper's shape are accepted:
one ``Reference``, one controller, one ``Manipulator``, connected by variable name.
"""

from __future__ import annotations

import time as _time
from typing import Callable

import numpy as np

from fmu_src.controllers import AdaptiveLaw, NeuralLaw, PDLaw
from fmu_src.models import parameters_of
from fmu_src.plant import ManipulatorPlant

from .elements import make_element
from .errors import ScenarioError
from .fmi import model_description
from .results import SimulationResult
from .scenario import Scenario

__all__ = ["run_monolithic", "core_parameters"]

_LAWS = {"AdaptiveController": AdaptiveLaw, "PDController": PDLaw, "NeuralController": NeuralLaw}
_STATES = ("q1", "q2", "qd1", "qd2")
_REFERENCE = ("yd1", "yd2", "yd1_dot", "yd2_dot", "yd1_ddot", "yd2_ddot")
_DELAYED = ("q1_del", "q2_del", "qd1_del", "qd2_del")


def core_parameters(component) -> dict:
    """A component's parameters: the model description's start values, then the scenario's.

    Parameters
    ----------
    component : orchestration.scenario.ComponentSpec

    Returns
    -------
    dict
        Parameter name -> value (float, int or str, by FMI type), exactly what the FMU
        holds after its parameters were set.
    """
    values = {}
    for v in model_description(component.path).modelVariables:
        if v.causality != "parameter" or v.start is None:
            continue
        if v.type == "Real":
            values[v.name] = float(v.start)
        elif v.type in ("Integer", "Enumeration"):
            values[v.name] = int(v.start)
        elif v.type == "Boolean":
            values[v.name] = v.start in ("true", "1", True)
        else:
            values[v.name] = str(v.start)
    values.update(component.parameter_dict)
    return values


def _build_law(model_identifier, p):
    return _LAWS[model_identifier](parameters_of(model_identifier, p))


def _refuse(scenario: Scenario, problem: str) -> ScenarioError:
    return ScenarioError(scenario.source, "", "the monolithic reference supports only the "
                         f"paper's loop (Reference, one controller, Manipulator): {problem}")


def run_monolithic(scenario: Scenario, progress: Callable[[int, int], None] | None = None,
                   ) -> SimulationResult:
    """Simulate a paper-shaped scenario in-process, without FMI.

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
        If the scenario is not of the paper's shape.
    """
    tic = _time.perf_counter()
    by_id = {}
    for c in scenario.components:
        by_id.setdefault(c.model_identifier, []).append(c)
    ref_c = by_id.get("Reference", [])
    plant_c = by_id.get("Manipulator", [])
    law_c = [c for mid in _LAWS for c in by_id.get(mid, [])]
    if len(ref_c) != 1 or len(plant_c) != 1 or len(law_c) != 1 or \
            len(scenario.components) != 3:
        raise _refuse(scenario, "wrong components")
    ref_c, plant_c, law_c = ref_c[0], plant_c[0], law_c[0]
    sim = scenario.simulation
    start, h, n = sim.start, sim.step, sim.n_steps

    reference = parameters_of("Reference", core_parameters(ref_c))
    law = _build_law(law_c.model_identifier, core_parameters(law_c))
    plant_params = parameters_of("Manipulator", core_parameters(plant_c))
    plant = ManipulatorPlant(plant_params, t0=start)
    external = plant_params.delay_source == "external"

    conns = {c.target: c for c in scenario.connections}
    R, C, P = ref_c.name, law_c.name, plant_c.name

    def chain(target: str, source: str):
        c = conns.get(target)
        if c is None or c.source != source:
            raise _refuse(scenario, f"{target} must be connected from {source}")
        return tuple(make_element(e.type, e.parameter_dict, start=start, step=h,
                                  label=f"{c.source} -> {c.target}") for e in c.elements)

    for name in _STATES:
        if chain(f"{C}.{name}", f"{P}.{name}"):
            raise _refuse(scenario, f"{P}.{name} -> {C}.{name} must have no elements")
    for name in _REFERENCE:
        if chain(f"{C}.{name}", f"{R}.{name}"):
            raise _refuse(scenario, f"{R}.{name} -> {C}.{name} must have no elements")
    u_chains = (chain(f"{P}.u1", f"{C}.v1"), chain(f"{P}.u2", f"{C}.v2"))
    d_chains = tuple(chain(f"{P}.{d}", f"{P}.{s}") for d, s in zip(_DELAYED, _STATES)) \
        if external else ()
    expected = 12 + (4 if external else 0)
    if len(scenario.connections) != expected:
        raise _refuse(scenario, f"expected {expected} connections")

    names = ([f"{P}.{s}" for s in _STATES] + [f"{R}.{s}" for s in _REFERENCE]
             + [f"{C}.{o}" for o in law.OUTPUTS] + [f"{P}.u1", f"{P}.u2"]
             + ([f"{P}.{d}" for d in _DELAYED] if external else []))
    index = {name: j for j, name in enumerate(names)}
    missing = [o for o in scenario.outputs if o not in index]
    if missing:
        raise _refuse(scenario, f"cannot record {', '.join(missing)}")
    select = np.array([index[o] for o in scenario.outputs], dtype=np.intp)
    data = np.empty((n + 1, len(names)))

    outputs_of, output = reference.outputs, law.output
    update, do_step = law.update, plant.do_step
    (u1_chain, u2_chain) = u_chains
    every = max(1, n // 100)
    for k in range(n + 1):
        t = start + k * h
        x = plant.outputs + outputs_of(t)
        out = output(x)
        u1 = out[0]
        for element in u1_chain:
            u1 = element(t, u1)
        u2 = out[1]
        for element in u2_chain:
            u2 = element(t, u2)
        if external:
            delayed = []
            for value, elements in zip(x, d_chains):
                for element in elements:
                    value = element(t, value)
                delayed.append(value)
            row = x + out + (u1, u2) + tuple(delayed)
        else:
            delayed = None
            row = x + out + (u1, u2)
        data[k] = row
        if k == n:
            break
        update(x, h)
        do_step(h, (u1, u2), delayed)
        if progress is not None and (k + 1) % every == 0:
            progress(k + 1, n)
    time = start + np.arange(n + 1) * h
    values = np.ascontiguousarray(data[:, select])
    metadata = {"scenario": scenario.name, "master": "monolithic", "start": start,
                "stop": sim.stop, "step": h,
                "components": {c.name: c.model_identifier for c in scenario.components}}
    return SimulationResult(time, scenario.outputs, values, _time.perf_counter() - tic,
                            metadata)
