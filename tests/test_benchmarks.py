"""The benchmark suite compares like with like: its hand-written programs compute adcosim's rows.

``benchmarks/monolithic_program.py`` (pure Python, no FMI) and ``benchmarks/fmpy_loop.py``
(fmpy's ``FMU2Slave`` on the same FMUs) are the B sides of two ratios of
``benchmarks/run_all.py``; a ratio is meaningful only if they do the same work, so their rows
must equal the co-simulation's, bit for bit. (No timing here: the suite measures.)
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from orchestration.hosts.execution import build_cosimulation
from orchestration.scenario.load import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import fmpy_loop  # noqa: E402
import monolithic_program  # noqa: E402

pytestmark = pytest.mark.fmu

STOP = 0.5


@pytest.fixture(scope="module")
def cosim_rows(built_fmus):
    result = build_cosimulation(load_scenario("paper", [f"simulation.stop={STOP}"], fmus=built_fmus)).run()
    assert tuple(["time", *result.names]) == monolithic_program.COLUMNS
    return np.column_stack((result.time, result.values))


def test_the_pure_python_program_computes_the_cosimulation_rows(cosim_rows):
    assert np.array_equal(np.array(monolithic_program.simulate(STOP, 1e-3)), cosim_rows)


def test_the_hand_written_fmpy_loop_computes_the_cosimulation_rows(cosim_rows, built_fmus):
    assert np.array_equal(np.array(fmpy_loop.simulate(built_fmus, STOP, 1e-3)), cosim_rows)
