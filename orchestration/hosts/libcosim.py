"""Run a scenario in libcosim (through ``libcosimpy``): the same FMUs in an established master.

libcosim's fixed-step algorithm steps all slaves, then transfers every connection (Jacobi
coupling), after propagating values during initialization. adcosim's Jacobi master does the
same, so the two agree to round-off on any scenario libcosim can express; that is the
cross-check of our master against another tool (``tests/test_external_hosts.py``).

libcosim connections cannot transform a signal, so scenarios with connection elements are
refused: use the ``DeadZone`` FMU instead (built-in scenario ``paper-deadzone-fmu``).
``libcosimpy`` is an optional dependency (``pip install 'adcosim[hosts]'``).
"""

from __future__ import annotations

import time as _time

import numpy as np

from fmu_src.models import ELEMENT_MODELS

from ..errors import ScenarioError, SimulationError
from ..cosim.model_description import model_description
from ..cosim.pythonfmu_runtime import release_all_pythonfmu_runtimes
from ..outputs.results import SimulationResult
from ..scenario.schema import Scenario

__all__ = ["run_libcosim"]

_NS = 1_000_000_000


def _step_ns(scenario: Scenario) -> int:
    """The step in libcosim's time unit (ns); refuses what libcosim cannot express."""
    sim = scenario.simulation
    step_ns = round(sim.step * _NS)
    if sim.start != 0.0 or abs(step_ns - sim.step * _NS) > 1e-6:
        raise ScenarioError(scenario.source, "simulation", "libcosim needs start = 0 and a step of whole ns")
    for i, c in enumerate(scenario.connections, start=1):
        if c.elements:
            raise ScenarioError(scenario.source, f"connection[{i}].elements",
                                "libcosim connections cannot transform a signal; use an FMU (e.g. "
                                f"{ELEMENT_MODELS['deadzone']})")
    return step_ns


def _add_slaves(execution, scenario: Scenario, slave_class):
    """Every component as a libcosim slave with its start values: ``(keep, index, variables)``
    (``keep``: the slaves, which libcosimpy frees when their Python objects go)."""
    keep = []
    index, variables = {}, {}
    setters = {"Real": execution.real_initial_value, "Integer": execution.integer_initial_value,
               "Boolean": execution.boolean_initial_value, "String": execution.string_initial_value}
    for c in scenario.components:
        slave = slave_class(fmu_path=str(c.path), instance_name=c.name)
        keep.append(slave)
        index[c.name] = execution.add_local_slave(slave)
        if index[c.name] < 0:
            raise SimulationError(c.name, "cosim_execution_add_slave", None, str(c.path))
        variables[c.name] = {v.name: v for v in model_description(c.path).modelVariables}
        for name, value in c.parameters:
            v = variables[c.name][name]
            if not setters[v.type](index[c.name], v.valueReference, value):
                raise SimulationError(c.name, "initial value", None, f"{name} = {value!r}")
    return keep, index, variables


def run_libcosim(scenario: Scenario) -> SimulationResult:
    """Co-simulate ``scenario`` with libcosim's fixed-step algorithm.

    Parameters
    ----------
    scenario : Scenario
        Without connection elements; ``start`` = 0 and a step of whole nanoseconds
        (libcosim's time unit).

    Returns
    -------
    SimulationResult
        The scenario's recorded *outputs* (libcosim samples inputs at other instants than
        adcosim records delivered values, so inputs are left out) at ``t_0 .. t_N``: the
        time-series observer keeps ``t_0 .. t_{N-1}``, a last-value observer gives the final
        point. Metadata as adcosim's own runs (scenario, master, grid, components).

    Raises
    ------
    ScenarioError
        If libcosim cannot express the scenario.
    SimulationError
        If libcosim reports a failure.
    """
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    sim = scenario.simulation
    step_ns = _step_ns(scenario)
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(step_size=step_ns)
    keep, index, variables = _add_slaves(execution, scenario, CosimLocalSlave)

    def ref(key):
        inst, _, var = key.partition(".")
        return index[inst], variables[inst][var].valueReference

    for c in scenario.connections:
        if execution.connect_real_variables(*ref(c.source), *ref(c.target)) != 0:
            raise SimulationError("libcosim", "connect", None, f"{c.source} -> {c.target}")
    outputs = [key for key in scenario.outputs
               if variables[key.partition(".")[0]][key.partition(".")[2]].causality == "output"]
    observer = CosimObserver.create_time_series(buffer_size=sim.n_steps + 2)
    execution.add_observer(observer)
    last = CosimObserver.create_last_value()
    execution.add_observer(last)
    for key in outputs:
        observer.start_time_series(*ref(key), CosimVariableType.REAL)
    tic = _time.perf_counter()
    if not execution.simulate_until(target_time=sim.n_steps * step_ns):
        raise SimulationError("libcosim", "simulate_until", None, "see libcosim's log")
    wall = _time.perf_counter() - tic
    n = sim.n_steps
    values = np.full((n + 1, len(outputs)), np.nan)
    for j, key in enumerate(outputs):
        _, steps, samples = observer.time_series_real_samples(*ref(key), from_step=0, sample_count=n + 1)
        values[np.asarray(steps, dtype=np.intp), j] = samples
    for j, key in enumerate(outputs):
        values[n, j] = last.last_real_values(ref(key)[0], [ref(key)[1]])[0]
    release_all_pythonfmu_runtimes()
    if np.isnan(values).any():
        raise SimulationError("libcosim", "time series observer", None, "samples missing")
    metadata = scenario.run_metadata("libcosim fixed-step")
    result = SimulationResult(sim.start + np.arange(n + 1) * sim.step, tuple(outputs), values, wall,
                              metadata)
    del keep, execution
    return result
