"""Every FMI 2.0 type through the master: Integer, Boolean, String, Enumeration.

The Reference FMUs of the FMI project (``../shared/tools/fmi-hosts/reference-fmus/2.0``)
run in adcosim's master and give fmusim's numbers on the same communication grid; variables
of every type are connected to variables of the same type, and a mismatch is refused at
load in one line.
"""

import csv
import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from orchestration.hosts.execution import build_cosimulation, run
from orchestration.cosim.fmi import string_text
from orchestration.errors import ScenarioError
from orchestration.scenario.load import load_scenario
from orchestration.studies import runner

pytestmark = pytest.mark.fmu

GRIDS = {"BouncingBall": (3.0, 0.01), "Dahlquist": (10.0, 0.1), "Feedthrough": (2.0, 0.1),
         "Resource": (1.0, 0.1), "Stair": (8.0, 0.2), "VanDerPol": (20.0, 0.01)}
"""Each Reference FMU's stop time and communication step [s] (its default experiment's; Stair
ends its run with Discard at 8.8 s, so it stops before)."""


def _scenario(path, text: str) -> str:
    path.write_text(text)
    return str(path)


def _single(tmp_path, fmu, stop, step) -> str:
    return _scenario(tmp_path / "one.toml", f"""
[simulation]
start = 0.0
stop = {stop}
step = {step}
[[component]]
name = "m"
fmu = "{fmu}"
""")


def _fmusim(hosts, fmu, stop, step, out) -> dict[str, np.ndarray]:
    subprocess.run([str(hosts / "fmusim"), "--interface-type", "cs", "--stop-time", str(stop),
                    "--output-interval", str(step), "--output-file", str(out), str(fmu)],
                   check=True, capture_output=True, timeout=120)
    with open(out, newline="") as stream:
        rows = list(csv.reader(stream))
    header, body = rows[0], rows[1:]
    columns = {}
    for j, name in enumerate(header):
        try:
            columns[name] = np.array([float(r[j]) for r in body])
        except ValueError:  # a String column
            columns[name] = np.array([r[j] for r in body])
    return columns


@pytest.mark.external
@pytest.mark.parametrize("model", sorted(GRIDS))
def test_reference_fmus_equal_fmusim(model, fmi_hosts, tmp_path):
    fmu = fmi_hosts / "reference-fmus" / "2.0" / f"{model}.fmu"
    stop, step = GRIDS[model]
    ours = run(load_scenario(_single(tmp_path, fmu, stop, step)))
    theirs = _fmusim(fmi_hosts, fmu, stop, step, tmp_path / "fmusim.csv")
    assert len(ours.time) == len(theirs["time"])
    np.testing.assert_allclose(ours.time, theirs["time"], rtol=0, atol=1e-12)
    compared = [n for n in theirs if n != "time" and f"m.{n}" in ours]
    assert compared, theirs.keys()
    for name in compared:
        if theirs[name].dtype.kind in "fi":
            np.testing.assert_allclose(ours[f"m.{name}"], theirs[name], rtol=1e-15, atol=1e-15,
                                       err_msg=name)
        else:  # a String: recorded as its text
            assert list(ours[f"m.{name}"]) == list(theirs[name]), name
    assert set(theirs) - {"time"} <= {n.split(".", 1)[1] for n in ours.names}  # every column fmusim writes


def test_every_type_connects_to_its_own_type(fmi_hosts, tmp_path):
    feedthrough = fmi_hosts / "reference-fmus" / "2.0" / "Feedthrough.fmu"
    stair = fmi_hosts / "reference-fmus" / "2.0" / "Stair.fmu"
    links = [("s.counter", "a.Int32_input")] + [
        (f"a.{kind}_output", f"b.{kind}_input")
        for kind in ("Int32", "Boolean", "String", "Enumeration", "Float64_continuous")]
    text = f"""
[simulation]
start = 0.0
stop = 3.0
step = 0.5
[[component]]
name = "s"
fmu = "{stair}"
[[component]]
name = "a"
fmu = "{feedthrough}"
[[component]]
name = "b"
fmu = "{feedthrough}"
""" + "".join(f'[[connection]]\nfrom = "{f}"\nto = "{t}"\n' for f, t in links)
    scenario = load_scenario(_scenario(tmp_path / "types.toml", text))
    assert {"a.String_output", "b.String_input", "b.String_output"} <= set(scenario.outputs)
    cosim = build_cosimulation(scenario)
    result = cosim.run()
    assert cosim.loop.startswith("Python body: variables other than Real")
    counter = result["s.counter"]
    assert list(counter) == [1, 1, 2, 2, 3, 3, 4] and counter.dtype == float
    np.testing.assert_array_equal(result["b.Int32_output"], counter)  # through two FMUs
    np.testing.assert_array_equal(result["b.Enumeration_output"], result["a.Enumeration_output"])
    np.testing.assert_array_equal(result["b.Boolean_output"], result["a.Boolean_output"])
    assert list(result["b.String_output"]) == ["Set me!"] * 7  # recorded as its text
    assert list(result["b.String_input"]) == list(result["a.String_output"]) == ["Set me!"] * 7
    assert {string_text(k) for k in result.values[:, result.names.index("b.String_output")]} == {"Set me!"}


@pytest.mark.parametrize("link, problem", [
    (("a.Int32_output", "b.Float64_continuous_input"),
     "type mismatch: a.Int32_output is Integer, b.Float64_continuous_input is Real"),
    (("a.Boolean_output", "b.Int32_input"), "type mismatch"),
    (("a.String_output", "b.Enumeration_input"), "type mismatch"),
])
def test_a_type_mismatch_is_refused_at_load(link, problem, fmi_hosts, tmp_path):
    feedthrough = fmi_hosts / "reference-fmus" / "2.0" / "Feedthrough.fmu"
    text = "".join(f'[[component]]\nname = "{n}"\nfmu = "{feedthrough}"\n' for n in "ab")
    text = "[simulation]\nstop = 1.0\nstep = 0.5\n" + text + \
        f'[[connection]]\nfrom = "{link[0]}"\nto = "{link[1]}"\n'
    path = _scenario(tmp_path / "bad.toml", text)
    with pytest.raises(ScenarioError, match=problem):
        load_scenario(path)
    proc = subprocess.run([sys.executable, "-m", "orchestration", "run", path, "--out",
                           str(tmp_path / "out"), "--no-plots"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "connection[1]" in proc.stderr and not (tmp_path / "out").exists()


def test_elements_are_refused_on_other_types(fmi_hosts, tmp_path):
    feedthrough = fmi_hosts / "reference-fmus" / "2.0" / "Feedthrough.fmu"
    head = "[simulation]\nstop = 1.0\nstep = 0.5\n" + "".join(
        f'[[component]]\nname = "{n}"\nfmu = "{feedthrough}"\n' for n in "ab")
    with pytest.raises(ScenarioError, match="act on Real connections only"):
        load_scenario(_scenario(tmp_path / "e.toml", head + (
            '[[connection]]\nfrom = "a.Int32_output"\nto = "b.Int32_input"\n'
            'elements = [{type = "gain", gain = 2.0}]\n')))


@pytest.mark.external
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_strings_are_recorded_as_fmusim_writes_them_and_survive_a_resume(version, fmi_hosts, tmp_path):
    """results.csv of a String output through a connection, interrupted, its checkpoint's frame
    keys scrambled (as another process's string table would read them) and resumed: the
    uninterrupted file byte for byte, pandas reads the Strings as strings, fmusim writes the same."""
    fmu = fmi_hosts / "reference-fmus" / version / "Feedthrough.fmu"
    path = _scenario(tmp_path / "s.toml", f"""
[simulation]
stop = 2.0
step = 0.1
master = "jacobi"
[[component]]
name = "a"
fmu = "{fmu}"
[[component]]
name = "b"
fmu = "{fmu}"
[[connection]]
from = "a.String_output"
to = "b.String_input"
[output]
variables = ["a.Int32_output", "a.String_output", "b.String_input", "b.String_output"]
""")
    spec = runner.RunSpec(path, checkpoint_every=0.5, plot=False)
    ref = runner.run_streamed(spec, tmp_path / "ref")
    assert ref.status == "completed", ref
    written = (tmp_path / "ref" / "results.csv").read_text()
    assert written.splitlines()[1] == '0.0,0.0,"Set me!","Set me!","Set me!"'
    frame = pd.read_csv(tmp_path / "ref" / "results.csv")
    assert list(frame["b.String_output"]) == ["Set me!"] * 21 and frame["a.Int32_output"].dtype == float

    def stop_at_one_second(k, n):
        if k >= 10:
            runner._state["flag"][0] = True

    out = tmp_path / "out"
    assert runner.run_streamed(spec, out, progress=stop_at_one_second).status == "interrupted"
    checkpoint = json.loads((out / "checkpoint.json").read_text())
    assert 0 < checkpoint["k"] < 20
    # every input is set from outputs read at the resumed step, so no frame key of the old process is used
    checkpoint["frame"] = [1e6 + j for j in range(len(checkpoint["frame"]))]  # keys of no text here
    (out / "checkpoint.json").write_text(json.dumps(checkpoint))
    assert runner.resume(out).status == "completed"
    assert (out / "results.csv").read_text() == written

    theirs = _fmusim(fmi_hosts, fmu, 2.0, 0.1, tmp_path / "fmusim.csv")
    assert list(frame["a.String_output"]) == list(theirs["String_output"])


@pytest.mark.external
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_an_fmu_that_ends_the_simulation_ends_the_run_as_fmusim_does(version, fmi_hosts, tmp_path, capsys):
    """The Reference FMU Stair ends the simulation at 9 s (FMI 2.0: fmi2Discard with
    fmi2Terminated; FMI 3.0: terminateSimulation): ``adcosim run`` exits 0 and writes fmusim's
    rows up to 9 s, the status ``terminated`` and who ended it when; a study counts the case
    as terminated, not failed."""
    from orchestration import cli

    fmu = fmi_hosts / "reference-fmus" / version / "Stair.fmu"
    scenario = _single(tmp_path, fmu, 12.0, 0.2)
    theirs = _fmusim(fmi_hosts, fmu, 12.0, 0.2, tmp_path / "fmusim.csv")
    assert theirs["time"][-1] == 9.0  # what fmusim does with it
    assert cli.main(["run", scenario, "--out", str(tmp_path / "run"), "--no-plots"]) == 0
    assert "one: terminated by m at t = 9 s" in capsys.readouterr().out
    ours = pd.read_csv(tmp_path / "run" / "results.csv")
    np.testing.assert_allclose(ours["time"], theirs["time"], rtol=0, atol=1e-12)  # fmusim sums its time
    np.testing.assert_array_equal(ours["m.counter"], theirs["counter"])
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert (metrics["status"], metrics["message"], metrics["time"]) == ("terminated", "terminated by m at t = 9 s", 9.0)
    assert (metrics["terminated_by"], metrics["terminated_at"]) == ("m", 9.0)
    assert cli.main(["sweep", scenario, "--set", "simulation.stop=5,12", "--out", str(tmp_path / "sweep"),
                     "--no-plots", "--workers", "1"]) == 0
    assert "2 cases: 1 ok, 0 failed, 0 diverged, 1 terminated" in capsys.readouterr().out
    rows = list(csv.DictReader(open(tmp_path / "sweep" / "runs.csv")))
    assert [(r["status"], r["reason"], r["fail_time"]) for r in rows] == [
        ("ok", "", ""), ("terminated", "terminated by m at t = 9 s", "9.0")]
