"""The adcosim orchestrator: FMU build, fmpy master, connection elements, scenarios, results.

Typical use (what the CLI does)::

    from orchestration import load_scenario, run, run_monolithic

    scenario = load_scenario("paper", overrides=["simulation.stop=5"], controller="pd")
    result = run(scenario)                 # Gauss-Seidel or Jacobi, as the scenario says
    result.export("out/")                  # results.csv, metrics.json
    reference = run_monolithic(scenario)   # the same loop without FMI

Modules: :mod:`~orchestration.fmi` (the one place that calls FMUs), :mod:`~orchestration.master`
(the master loop and coupling algorithms), :mod:`~orchestration.elements` (connection
elements), :mod:`~orchestration.schema` (the scenario's frozen dataclasses),
:mod:`~orchestration.scenario` (loading TOML scenarios), :mod:`~orchestration.model_description`
(what an FMU declares), :mod:`~orchestration.execution`
(scenario -> co-simulation), :mod:`~orchestration.monolithic` (reference loop),
:mod:`~orchestration.results` (results and export).
"""

from .errors import ScenarioError, SimulationError

__all__ = ["ScenarioError", "SimulationError", "load_scenario", "run", "run_monolithic"]


def __getattr__(name):
    # Lazy: importing the package must not load fmpy (the build step imports it early).
    if name == "load_scenario":
        from .scenario import load_scenario

        return load_scenario
    if name == "run":
        from .execution import run

        return run
    if name == "run_monolithic":
        from .monolithic import run_monolithic

        return run_monolithic
    raise AttributeError(f"module 'orchestration' has no attribute {name!r}")
