"""The adcosim Python API end to end: load a scenario, change a parameter, run, read, plot.

Run it from the repository (the FMUs are built into ``build/fmus/`` on first use)::

    python examples/api_end_to_end.py                  # the paper's 20 s run
    python examples/api_end_to_end.py --stop 2 --out /tmp/example

It co-simulates the paper's loop twice, with the paper's sliding-surface slope λ₁ = 10 and
with λ₁ = 2.5, reads both results as pandas DataFrames, prints their tracking metrics and
draws the tracking errors of both runs into one figure with adcosim's plotting module.
"""

import argparse
from pathlib import Path

from orchestration.reporting import plots
from orchestration.build import ensure_fmus
from orchestration.hosts.execution import run
from orchestration.scenario.load import load_scenario


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop", type=float, default=20.0, help="stop time [s] (default: 20)")
    parser.add_argument("--out", default="results/example", help="output folder (default: results/example)")
    parser.add_argument("--fmus", default="build/fmus", help="FMU folder, built there if missing (default: build/fmus)")
    args = parser.parse_args(argv)

    fmus = ensure_fmus(args.fmus)                              # {model identifier: .fmu path}
    results = {}
    for lam in (10.0, 2.5):
        # A built-in scenario (or a path to your TOML file) with two parameter changes:
        scenario = load_scenario("paper", overrides=[f"controller.lambda1={lam!r}",
                                                     f"simulation.stop={args.stop!r}"], fmus=fmus)
        print(f"lambda1 = {scenario.component('controller').parameter_dict['lambda1']:g}: "
              f"{len(scenario.components)} FMUs, {len(scenario.connections)} connections, "
              f"H = {scenario.simulation.step:g} s")
        result = run(scenario)                                 # a SimulationResult
        results[f"lambda1={lam:g}"] = result

    for label, result in results.items():
        frame = result.to_pandas()                             # columns: time, plant.q1, controller.e1, ...
        last = frame[frame["time"] >= frame["time"].iloc[-1] - 1.0]
        print(f"{label}: {frame.shape[0]} rows x {frame.shape[1]} columns; "
              f"max |e1| over the last second = {last['controller.e1'].abs().max():.4f} rad; "
              f"metrics: {result.metrics()['channels']['joint1']}")

    out = Path(args.out)
    written = plots.plot_errors(results, out / "lambda_tracking_error", formats=("png",),
                                title="Tracking errors for two sliding-surface slopes")
    results["lambda1=10"].write_csv(out / "results.csv")
    print("wrote", ", ".join(str(p) for p in written + [out / "results.csv"]))


if __name__ == "__main__":
    main()
