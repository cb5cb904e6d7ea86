"""Write the checked-in reference results of the three controllers (``tests/reference/``).

Run from the project root after a change that is *meant* to change the numbers::

    python tests/reference/make_reference.py [--fmus build/fmus]

Each file ``paper-<controller>.csv`` holds the ``paper`` scenario (20 s, H = 1 ms,
Gauss-Seidel) co-simulated with the built FMUs, decimated to every 100th communication
point (0.1 s). ``tolerances.json`` gives the absolute tolerance per controller and column that
``tests/test_reference.py`` compares with (written from :data:`TOLERANCES`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CONTROLLERS = ("adaptive", "pd", "neural")
COLUMNS = ("plant.q1", "plant.q2", "plant.qd1", "plant.qd2", "controller.v1", "controller.v2",
           "controller.e1", "controller.e2")
DECIMATION = 100
STOP = 20.0
_TIGHT = {"q": 1e-8, "qd": 1e-7, "v": 1e-5, "e": 1e-8}
TOLERANCES = {
    # The sliding-mode law switches: a change of 1e-14 rad in q1(0) moves v by 0.1 N.m and
    # qd2 by 3e-4 rad/s over 20 s, while Jacobi coupling instead of Gauss-Seidel moves q by
    # 4e-3..2.5e-2 rad and v by 300 N.m.
    "adaptive": {"q": 1e-4, "qd": 2e-2, "v": 5.0, "e": 1e-4},
    # PD and the neural baseline are smooth: the same 1e-14 perturbation stays below 1e-10.
    "pd": _TIGHT,
    "neural": _TIGHT,
}
"""Absolute tolerances per controller and kind of column [rad, rad/s, N.m, rad]: about a
hundred times what a round-off perturbation of the initial state gives, and orders of
magnitude below the effect of any change of the model or the coupling."""


def tolerance(controller: str, column: str) -> float:
    """The absolute tolerance of ``column`` (e.g. ``"plant.qd1"``) for ``controller``."""
    variable = column.partition(".")[2]
    return TOLERANCES[controller][variable.rstrip("12")]


def decimated(result) -> tuple[np.ndarray, np.ndarray]:
    """Time and the :data:`COLUMNS` of a result, every :data:`DECIMATION`-th row."""
    rows = slice(0, None, DECIMATION)
    return result.time[rows], np.column_stack([result[c][rows] for c in COLUMNS])


def simulate(controller: str, fmus):
    from orchestration.hosts.execution import run
    from orchestration.scenario.load import load_scenario

    scenario = load_scenario("paper", [f"simulation.stop={STOP!r}"], controller, fmus=fmus)
    return run(scenario)


def write(path: Path, time: np.ndarray, values: np.ndarray) -> None:
    header = ",".join(("time",) + COLUMNS)
    np.savetxt(path, np.column_stack([time, values]), delimiter=",", header=header,
               comments="", fmt="%.17g")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", default="build/fmus")
    args = parser.parse_args(argv)
    from orchestration.build import ensure_fmus

    fmus = ensure_fmus(args.fmus)
    for controller in CONTROLLERS:
        time, values = decimated(simulate(controller, fmus))
        write(HERE / f"paper-{controller}.csv", time, values)
        print(f"wrote paper-{controller}.csv ({len(time)} rows)")
    (HERE / "tolerances.json").write_text(json.dumps(
        {"decimation": DECIMATION, "stop": STOP, "absolute": {
            c: {col: tolerance(c, col) for col in COLUMNS} for c in CONTROLLERS}},
        indent=2) + "\n")


if __name__ == "__main__":
    main()
