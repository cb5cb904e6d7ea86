"""The built FMUs co-simulated end to end against the checked-in reference results.

``tests/reference/paper-<controller>.csv`` were written by ``tests/reference/make_reference.py``
from the co-simulation of the ``paper`` scenario (20 s, H = 1 ms, Gauss-Seidel), decimated to
0.1 s; ``tolerances.json`` holds the absolute tolerance per controller and column. The
monolithic reference (the same cores without FMI) is held to the same files.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from orchestration.hosts.execution import run
from orchestration.hosts.monolithic import run_monolithic
from orchestration.scenario.load import load_scenario

REFERENCE = Path(__file__).resolve().parent / "reference"
SETTINGS = json.loads((REFERENCE / "tolerances.json").read_text())

pytestmark = [pytest.mark.fmu, pytest.mark.slow]


def _reference(controller: str):
    path = REFERENCE / f"paper-{controller}.csv"
    with open(path, encoding="utf-8") as stream:
        columns = stream.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return columns, data


def _compare(result, controller: str) -> None:
    columns, data = _reference(controller)
    rows = slice(0, None, SETTINGS["decimation"])
    assert result.time[rows] == pytest.approx(data[:, 0], abs=1e-12)
    tolerances = SETTINGS["absolute"][controller]
    failures = []
    for j, column in enumerate(columns[1:], start=1):
        error = np.abs(result[column][rows] - data[:, j])
        worst = int(np.argmax(error))
        if error[worst] > tolerances[column]:
            failures.append(f"{column}: |Δ| = {error[worst]:.3g} at t = {data[worst, 0]:g} s "
                            f"> {tolerances[column]:g}")
    assert not failures, f"{controller} differs from tests/reference: " + "; ".join(failures)


@pytest.fixture(scope="module", params=["adaptive", "pd", "neural"])
def scenario(request, built_fmus):
    stop = SETTINGS["stop"]
    return request.param, load_scenario("paper", [f"simulation.stop={stop!r}"], request.param,
                                        fmus=built_fmus)


def test_cosimulation_matches_reference_results(scenario):
    controller, loaded = scenario
    _compare(run(loaded), controller)


def test_monolithic_reference_matches_reference_results(scenario):
    controller, loaded = scenario
    _compare(run_monolithic(loaded), controller)
