"""From a validated scenario to a running co-simulation: FMU slaves, elements, master.

The functions the CLI calls::

    scenario = load_scenario("paper", overrides=["simulation.stop=5"], controller="pd")
    result = run(scenario, progress=callback)        # -> SimulationResult
    result.export(out_dir)                            # results.csv, metrics.json
"""

from __future__ import annotations

from typing import Callable

from ..cosim.fmi import FmuSlave
from ..cosim.master import Connection, CoSimulation
from ..outputs.results import SimulationResult
from ..scenario.schema import Scenario

__all__ = ["build_cosimulation", "run"]


def build_cosimulation(scenario: Scenario, *, logging_on: bool = True,
                       output_interval: int = 1,
                       slave_factory: Callable[..., FmuSlave] = FmuSlave) -> CoSimulation:
    """Create the FMU slaves, connection elements and master of ``scenario``.

    Nothing runs yet: the FMUs are extracted and instantiated by
    :meth:`CoSimulation.initialize` (or :meth:`CoSimulation.run`).

    Parameters
    ----------
    scenario : Scenario
        From :func:`orchestration.scenario.load.load_scenario`.
    logging_on : bool, optional
        Ask the FMUs to send their log messages (they then appear in error messages).
    output_interval : int, optional
        Record every n-th communication point (see :class:`CoSimulation`).
    slave_factory : callable, optional
        ``slave_factory(path, name, parameters, logging_on=...)`` -> slave; default
        :class:`FmuSlave` (a new instance). The study workers pass a pool of loaded FMUs
        (:class:`orchestration.studies.parallel.SlavePool`).
    """
    sim = scenario.simulation
    slaves = [slave_factory(c.path, c.name, c.parameter_dict, logging_on=logging_on)
              for c in scenario.components]
    connections = [Connection(c.source, c.target, c.build_elements(sim.start, sim.step))
                   for c in scenario.connections]
    metadata = scenario.run_metadata(sim.master)
    return CoSimulation(slaves, connections, start=sim.start, stop=sim.stop, step=sim.step,
                        algorithm=sim.master, record=list(scenario.outputs),
                        metadata=metadata, output_interval=output_interval)


def run(scenario: Scenario, progress: Callable[[int, int], None] | None = None,
        ) -> SimulationResult:
    """Co-simulate ``scenario`` from start to stop and return the recorded result.

    Parameters
    ----------
    scenario : Scenario
    progress : callable, optional
        ``progress(k, n_steps)``, called about a hundred times.

    Raises
    ------
    SimulationError
        If an FMU call or a connection element fails (instance, function and time named).
    """
    return build_cosimulation(scenario).run(progress=progress)
