"""Our master against an established one: the same FMUs co-simulated by libcosim.

libcosim (through libcosimpy) loads the FMUs with its own FMI library and couples them
with its fixed-step (Jacobi) algorithm. adcosim's Jacobi master must agree with it to
round-off; the Gauss-Seidel master must agree with the dead-zone as a connection element.
"""

import numpy as np
import pytest

from orchestration.hosts.execution import run
from orchestration.scenario.load import load_scenario

pytestmark = pytest.mark.fmu


def _needs_libcosim():
    return pytest.importorskip("libcosimpy", reason="install the test extra: pip install '.[test]'")


def test_deadzone_fmu_equals_deadzone_element_under_gauss_seidel(built_fmus):
    sets = ["simulation.stop=1.0"]
    element = run(load_scenario("paper", sets, fmus=built_fmus))
    fmu = run(load_scenario("paper-deadzone-fmu", sets, fmus=built_fmus))
    for name in ("plant.q1", "plant.q2", "controller.v1", "controller.W_hat1", "plant.u1"):
        np.testing.assert_array_equal(fmu[name], element[name])


@pytest.mark.external
def test_libcosim_agrees_with_our_jacobi_master(built_fmus):
    _needs_libcosim()
    from orchestration.hosts.libcosim import run_libcosim

    sc = load_scenario("paper-deadzone-fmu", ["simulation.stop=2.0", "simulation.step=0.0005",
                                              "simulation.master=jacobi"], fmus=built_fmus)
    theirs = run_libcosim(sc)
    ours = run(sc)
    assert len(theirs.time) == len(ours.time) and "plant.q1" in theirs.names
    assert theirs.time[-1] == ours.time[-1] == 2.0  # the final point is there
    assert theirs.metadata["components"] == ours.metadata["components"]
    assert theirs.metadata["stop"] == 2.0 and theirs.metadata["scenario"] == "paper-deadzone-fmu"
    for name in theirs.names:
        scale = max(1.0, float(np.max(np.abs(ours[name]))))
        diff = np.max(np.abs(theirs[name] - ours[name]))
        # libcosim converts its ns clock to seconds: t differs from start + k*H in the last
        # bit, and the switching law amplifies that round-off (to ~1e-6 rad over 20 s)
        assert diff <= 1e-9 * scale, (name, diff)
    # and the loop really ran: it tracks after the transient
    assert np.max(np.abs(theirs["controller.e1"][theirs.time > 1.5])) < 0.05


@pytest.mark.external
def test_cli_runs_a_scenario_in_libcosim(tmp_path, built_fmus):
    _needs_libcosim()
    import json
    import subprocess
    import sys

    fmu_dir = next(iter(built_fmus.values())).parent
    out = tmp_path / "lc"
    proc = subprocess.run([sys.executable, "-m", "orchestration", "run", "paper-deadzone-fmu", "--host", "libcosim",
                           "--master", "jacobi", "--step", "5e-4", "--stop", "0.5", "--out", str(out),
                           "--fmus", str(fmu_dir), "--no-plots"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["master"] == "libcosim fixed-step" and set(metrics["channels"]) == {"joint1", "joint2"}
    refused = subprocess.run([sys.executable, "-m", "orchestration", "run", "paper", "--host", "libcosim",
                              "--stop", "0.1", "--fmus", str(fmu_dir), "--out", str(tmp_path / "x")],
                             capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and "cannot transform a signal" in refused.stderr
    assert not (tmp_path / "x").exists()
