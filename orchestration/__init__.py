"""The adcosim orchestrator: FMU build, fmpy master, connection elements, scenarios, results.

Typical use (what the CLI does)::

    from orchestration import load_scenario, run, run_monolithic

    scenario = load_scenario("paper", overrides=["simulation.stop=5"], controller="pd")
    result = run(scenario)                 # Gauss-Seidel or Jacobi, as the scenario says
    result.export("out/")                  # results.csv, metrics.json
    reference = run_monolithic(scenario)   # the same loop without FMI

Modules: :mod:`~orchestration.cosim.fmi` (the one place that calls FMUs), :mod:`~orchestration.cosim.master`
(the master loop and coupling algorithms), :mod:`~orchestration.cosim.elements` (connection
elements), :mod:`~orchestration.scenario.schema` (the scenario's frozen dataclasses),
:mod:`~orchestration.scenario.load` (loading TOML scenarios), :mod:`~orchestration.cosim.model_description`
(what an FMU declares), :mod:`~orchestration.hosts.execution`
(scenario -> co-simulation), :mod:`~orchestration.hosts.monolithic` (reference loop),
:mod:`~orchestration.outputs.results` (results and export).
"""

from .errors import ScenarioError, SimulationError

__all__ = ["ScenarioError", "SimulationError", "load_scenario", "run", "run_monolithic"]


def __getattr__(name):
    # Lazy: importing the package must not load fmpy (the build step imports it early).
    if name == "load_scenario":
        from .scenario.load import load_scenario

        return load_scenario
    if name == "run":
        from .hosts.execution import run

        return run
    if name == "run_monolithic":
        from .hosts.monolithic import run_monolithic

        return run_monolithic
    raise AttributeError(f"module 'orchestration' has no attribute {name!r}")
