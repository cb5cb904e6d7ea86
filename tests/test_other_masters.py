"""adcosim's FMUs under other tools' masters: OMSimulator (t += H) and fmusim.

OMSimulator sums its communication time, ``t += H``: to a stop time of 2 s with H = 1 ms the
last step is 1.09e-13 s. The plant takes it as a final step off its internal grid, integrated
exactly (``fmu_src.stepping``); the loop then gives adcosim's numbers.
"""

import csv
import subprocess
import sys

import numpy as np
import pytest

from orchestration.hosts.execution import run
from orchestration.scenario.load import load_scenario

pytestmark = [pytest.mark.fmu, pytest.mark.external]

BY_HAND = '''
import sys
from OMSimulator import Capi as oms
stop, h, result, folder = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3], sys.argv[4]
oms.newModel("m"); oms.addSystem("m.root", 1)
for name, model in [("reference", "Reference"), ("controller", "AdaptiveController"),
                    ("deadzone", "DeadZone"), ("plant", "Manipulator")]:
    oms.addSubModel(f"m.root.{name}", f"{folder}/{model}.fmu")
links = [("reference." + s, "controller." + s) for s in ("yd1", "yd2", "yd1_dot", "yd2_dot", "yd1_ddot", "yd2_ddot")]
links += [("plant." + s, "controller." + s) for s in ("q1", "q2", "qd1", "qd2")]
links += [("controller.v1", "deadzone.v1"), ("controller.v2", "deadzone.v2"),
          ("deadzone.u1", "plant.u1"), ("deadzone.u2", "plant.u2")]
for a, b in links:
    oms.addConnection(f"m.root.{a}", f"m.root.{b}")
oms.setResultFile("m", result); oms.setStopTime("m", stop)
oms.setFixedStepSize("m.root", h); oms.setLoggingInterval("m", h)
oms.instantiate("m"); oms.initialize("m")
status = oms.simulate("m")
oms.terminate("m"); oms.delete("m")
print("simulate", status)
'''


def read_omsimulator_csv(path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """OMSimulator's result file: time and columns by ``instance.variable`` (without its system prefixes)."""
    with open(path, newline="") as stream:
        rows = list(csv.reader(stream))
    header = [h.strip() for h in rows[0]]
    data = np.array([[float(x) for x in row] for row in rows[1:]])
    return data[:, 0], {".".join(name.split(".")[-2:]): data[:, j] for j, name in enumerate(header)}


def at_times(time, column, grid) -> np.ndarray:
    """``column`` at the points of ``grid``: OMSimulator writes each point twice, before and
    after it sets the inputs of that point; the second row is the point's."""
    return column[np.searchsorted(time, grid + 1e-9) - 1]


def test_omsimulator_sums_its_time_and_the_plant_takes_the_last_short_step(omsimulator, fmu_dir, tmp_path):
    script = tmp_path / "by_hand.py"
    script.write_text(BY_HAND)
    proc = subprocess.run([sys.executable, str(script), "2.0", "1e-3", str(tmp_path / "oms.csv"), str(fmu_dir)],
                          env=omsimulator[1], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "not a multiple" not in proc.stdout + proc.stderr, proc.stdout + proc.stderr
    assert "simulate Status.ok" in proc.stdout, proc.stdout[-2000:]
    ours = run(load_scenario("paper-deadzone-fmu", ["simulation.stop=2.0"], fmus=_fmus(fmu_dir)))
    time, theirs = read_omsimulator_csv(tmp_path / "oms.csv")
    assert time[-1] == 2.0
    for name in ("plant.q1", "plant.q2", "plant.qd1", "plant.qd2"):
        # OMSimulator writes 12 significant digits
        np.testing.assert_allclose(at_times(time, theirs[name], ours.time), ours[name], rtol=0, atol=1e-10,
                                   err_msg=name)


def test_fmusim_runs_the_plant_on_its_grid(fmi_hosts, fmu_dir, tmp_path):
    from fmu_src.plant import ManipulatorParams, ManipulatorPlant

    out = tmp_path / "fmusim.csv"
    subprocess.run([str(fmi_hosts / "fmusim"), "--interface-type", "cs", "--stop-time", "2",
                    "--output-interval", "1e-3", "--output-file", str(out), str(fmu_dir / "Manipulator.fmu")],
                   check=True, capture_output=True, timeout=120)
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    plant = ManipulatorPlant(ManipulatorParams())
    states = [plant.state]
    for _ in range(2000):
        plant.do_step(1e-3, (0.0, 0.0))
        states.append(plant.state)
    # fmusim writes 16 significant digits
    np.testing.assert_allclose(table[:, 1:5], np.array(states), rtol=2e-16 * 10, atol=0)
    np.testing.assert_allclose(table[:, 0], 1e-3 * np.arange(2001), rtol=0, atol=1e-15)


def _fmus(folder):
    from orchestration.scenario.load import find_fmus

    return find_fmus(folder)


def test_a_diverging_plant_tells_hosts_that_only_read_the_logger_why_it_discards(fmi_hosts, fmu_dir, tmp_path):
    """doStep returns fmi2Discard; the reason goes to the logger as a Discard, with logging off too."""
    inputs = tmp_path / "torques.csv"
    inputs.write_text('"time","u1","u2"\n0,1e308,1e308\n1,1e308,1e308\n')
    proc = subprocess.run([str(fmi_hosts / "fmusim"), "--interface-type", "cs", "--stop-time", "0.1",
                           "--output-interval", "1e-3", "--input-file", str(inputs), "--output-file",
                           str(tmp_path / "out.csv"), str(fmu_dir / "Manipulator.fmu")],
                          capture_output=True, text=True, timeout=120)
    said = proc.stdout + proc.stderr
    assert "[Discard] t=0.0, variable q" in said and "the step is refused (fmi2Discard)" in said, said
    assert "[Error]" not in said
    check = subprocess.run([str(fmi_hosts / "fmuCheck.linux64"), "-h", "1e-3", "-s", "0.1", "-i", str(inputs),
                            "-o", str(tmp_path / "check.csv"), str(fmu_dir / "Manipulator.fmu")],
                           capture_output=True, text=True, timeout=120)
    assert "[logStatusDiscard][FMU status:Discard] t=0.0" in check.stdout + check.stderr


RUN_SSP = '''
import sys
from OMSimulator import SSP
path, stop, result = sys.argv[1], float(sys.argv[2]), sys.argv[3]
model = SSP(path)
instance = model.instantiate()
instance.setResultFile(result)
instance.setStopTime(stop)
instance.initialize()
instance.simulate()
instance.terminate()
instance.delete()
print("simulated")
'''


@pytest.fixture(scope="module")
def paper_ssp(fmu_dir, tmp_path_factory):
    """``paper-deadzone-fmu`` to 2 s exported as SSP, and adcosim's run of that archive."""
    from orchestration.scenario.ssp import export_ssp, load_ssp

    scenario = load_scenario("paper-deadzone-fmu", ["simulation.stop=2.0"], fmus=_fmus(fmu_dir))
    archive = export_ssp(scenario, _fmus(fmu_dir), tmp_path_factory.mktemp("ssp") / "paper-deadzone-fmu.ssp")
    return archive, run(load_ssp(archive))


def _same_loop(result_csv, ours) -> None:
    time, theirs = read_omsimulator_csv(result_csv)
    assert time[-1] == 2.0 and len(np.unique(time)) == len(ours.time)
    for name in ("plant.q1", "plant.q2", "plant.qd1", "plant.qd2", "plant.u1"):
        # 12 significant digits in OMSimulator's CSV; its own master, the same step. At t = 0 it
        # solves the start values iteratively (u1 within 1e-7 relative), from the first step on
        # it computes what adcosim does.
        first = 1 if name == "plant.u1" else 0
        np.testing.assert_allclose(at_times(time, theirs[name], ours.time)[first:], ours[name][first:],
                                   rtol=1e-10, atol=1e-10, err_msg=name)


def test_omsimulator_command_line_runs_our_ssp_like_adcosim(omsimulator, paper_ssp, tmp_path):
    archive, ours = paper_ssp
    out = tmp_path / "oms.csv"
    # the step comes from the archive (oms:FixedStepMaster); the command line sets the stop
    # time of an SSP itself (default 1 s), whatever the DefaultExperiment says
    proc = subprocess.run([str(omsimulator[0]), str(archive), "--stopTime=2", f"--resultFile={out}"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    said = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "error:" not in said and "info:    0 errors" in said, said[-3000:]
    _same_loop(out, ours)


def test_omsimulator_python_api_runs_our_ssp_like_adcosim(omsimulator, paper_ssp, tmp_path):
    archive, ours = paper_ssp
    script = tmp_path / "run_ssp.py"
    script.write_text(RUN_SSP)
    proc = subprocess.run([sys.executable, str(script), str(archive), "2.0", str(tmp_path / "api.csv")],
                          env=omsimulator[1], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "simulated" in proc.stdout, (proc.stdout + proc.stderr)[-3000:]
    _same_loop(tmp_path / "api.csv", ours)
