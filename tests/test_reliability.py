"""Long runs, interrupts and faults, through the real command line in subprocesses.

Every run here gets its own ``TMPDIR`` so that the FMU extraction folders it leaves (none,
unless it is killed with SIGKILL) can be counted.
"""

import json
import os
import signal
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest

from orchestration.errors import ScenarioError
from orchestration.hosts.execution import build_cosimulation, run
from orchestration.cosim.fmi import FmuSlave
from orchestration.outputs.folder import MANIFEST
from orchestration.outputs.results import CsvStreamWriter, SimulationResult
from orchestration.scenario.load import load_scenario

pytestmark = pytest.mark.fmu


def _env(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir(exist_ok=True)
    return {**os.environ, "TMPDIR": str(tmp)}, tmp


def adcosim(tmp_path, *args, cwd=None):
    env, _ = _env(tmp_path)
    return subprocess.run([sys.executable, "-m", "orchestration", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def start(tmp_path, *args, env=None):
    """``adcosim ARGS`` started in the background (``env``: variables added to the tests' own)."""
    base, _ = _env(tmp_path)
    return subprocess.Popen([sys.executable, "-m", "orchestration", *map(str, args)], env={**base, **(env or {})},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(predicate, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return False


def lines(text):
    return [line for line in text.splitlines() if line.strip()]


# -- interrupts -------------------------------------------------------------------------

@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_at_a_point_keeps_results_and_cleans_up(tmp_path, fmu_dir, sig, code):
    out = tmp_path / "out"
    proc = start(tmp_path, "run", "paper", "--stop", "200", "--out", out, "--fmus", fmu_dir, "--no-plots")
    part = out / "results.csv.part"
    # in the master loop: rows have reached the disk
    assert wait_for(lambda: part.exists() and part.stat().st_size > 200_000), proc.communicate()
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, stderr
    assert len(lines(stderr)) == 1 and "interrupted" in stderr and "Traceback" not in stderr
    assert sorted(p.name for p in out.iterdir() if p.name != MANIFEST) == ["metrics.json", "results.csv", "run.json", "scenario.toml"]
    assert json.loads((out / "run.json").read_text())["status"] == "interrupted"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and 0 < metrics["time"] < 200
    import pandas as pd

    frame = pd.read_csv(out / "results.csv")
    assert frame["time"].iloc[-1] == metrics["time"] and np.isfinite(frame.to_numpy()).all()
    assert metrics["rows"] == len(frame)
    np.testing.assert_allclose(np.diff(frame["time"]), 1e-3, rtol=1e-6)
    _, tmp = _env(tmp_path)
    assert list(tmp.iterdir()) == []  # no FMU extraction folders, no temporary files


def test_signal_while_the_figures_are_drawn_stops_drawing_keeps_the_whole_results(tmp_path, fmu_dir):
    out = tmp_path / "out"
    proc = start(tmp_path, "run", "paper", "--stop", "1", "--out", out, "--fmus", fmu_dir, "--format", "png,svg,pdf")
    # metrics.json is written when the simulation has ended, before the figures
    assert wait_for(lambda: (out / "metrics.json").exists()), proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert len(lines(stderr)) == 1 and "while drawing the figures" in stderr and "Traceback" not in stderr, stderr
    assert json.loads((out / "metrics.json").read_text())["status"] == "completed"
    assert len(SimulationResult.read_csv(out / "results.csv").time) == 1001
    assert not [p for p in out.iterdir() if p.name.startswith(".") and p.name != MANIFEST]  # no half-written figure
    _, tmp = _env(tmp_path)
    assert list(tmp.iterdir()) == []


# -- divergence and failures ----------------------------------------------------------------

def test_divergence_is_one_line_keeps_good_rows_and_replaces_stale_files(tmp_path, fmu_dir):
    """Files under the names a run writes that adcosim did not write are refused (nothing
    touched), then replaced under --force."""
    out = tmp_path / "out"
    out.mkdir()
    stale = ("tracking.png", "control.png", "sliding.svg", "deadzone.pdf", "checkpoint.json", "results.csv",
             "metrics.json", "run.json")
    for name in stale:
        (out / name).write_text("from an earlier run")
    (out / "notes.txt").write_text("mine")
    args = ("run", "paper", "--set", "controller.lambda1=1e6", "--out", out, "--fmus", fmu_dir)
    proc = adcosim(tmp_path, *args)
    assert proc.returncode == 2 and len(lines(proc.stderr)) == 1 and "adcosim did not write" in proc.stderr
    assert "checkpoint.json, control.png, deadzone.pdf, metrics.json, results.csv and 3 more" in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted([*stale, "notes.txt"])  # nothing written
    assert {(out / name).read_text() for name in stale} == {"from an earlier run"}
    proc = adcosim(tmp_path, *args, "--force")
    assert proc.returncode == 1, proc.stderr
    assert len(lines(proc.stderr)) == 1 and "Traceback" not in proc.stderr, proc.stderr
    message = proc.stderr
    assert "diverged at t = 0.004 s" in message and "controller" in message and "plant.u1 = " in message
    assert "hint:" in message and "lambda1=1e6" in message
    assert sorted(p.name for p in out.iterdir() if p.name != MANIFEST) == ["metrics.json", "notes.txt", "results.csv", "run.json",
                                                     "scenario.toml"]
    assert json.loads((out / "run.json").read_text())["status"] == "diverged"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "diverged" and metrics["time"] == 0.003 and "diverged" in metrics["message"]
    back = SimulationResult.read_csv(out / "results.csv")
    assert len(back.time) == 4 and np.isfinite(back.values).all()
    _, tmp = _env(tmp_path)
    assert list(tmp.iterdir()) == []


def test_nonfinite_torque_names_the_variable(tmp_path, fmu_dir):
    out = tmp_path / "out"
    proc = adcosim(tmp_path, "run", "--controller", "pd", "--set", "controller.Kp1=1e6", "--set",
                   "controller.Kd1=1e5", "--stop", "2", "--out", out, "--fmus", fmu_dir, "--no-plots")
    assert proc.returncode == 1 and len(lines(proc.stderr)) == 1, proc.stderr
    # the controller refuses its non-finite output itself, naming it (issue 22: never -inf with OK)
    assert "diverged at t = 0.258 s in controller" in proc.stderr and "output 'v1' = -inf" in proc.stderr
    back = SimulationResult.read_csv(out / "results.csv")
    assert back.time[-1] == 0.257 and np.isfinite(back.values).all()


def test_jacobi_with_an_fmu_on_the_torque_path_hints_at_a_smaller_step(tmp_path, fmu_dir):
    out = tmp_path / "out"
    proc = adcosim(tmp_path, "run", "paper-deadzone-fmu", "--master", "jacobi", "--out", out, "--fmus", fmu_dir,
                   "--no-plots")
    assert proc.returncode == 1 and len(lines(proc.stderr)) == 1, proc.stderr
    assert "diverged at t = " in proc.stderr and "Jacobi" in proc.stderr and "--step 0.0005" in proc.stderr
    assert json.loads((out / "metrics.json").read_text())["status"] == "diverged"


def test_a_failure_that_is_not_a_divergence_is_status_failed(built_fmus):
    from orchestration.errors import SimulationError
    from orchestration.studies.failures import _describe_failure
    from orchestration.studies.runner import RunSpec

    sc = load_scenario("paper", ["simulation.stop=0.1"], fmus=built_fmus)
    sim = build_cosimulation(sc)
    with sim:
        sim.initialize()
        sim.advance(10)
        error = SimulationError("plant", "fmi2DoStep", 0.01, "status Error; FMU log: license check failed")
        status, message = _describe_failure(error, sim, sc, RunSpec("paper"))
        assert status == "failed" and "diverged" not in message and "license check failed" in message
        sim._frame[3] = float("nan")
        status, message = _describe_failure(error, sim, sc, RunSpec("paper"))
        assert status == "diverged" and "plant.qd2 = nan" in message


# -- checkpoints -------------------------------------------------------------------------------

def test_resume_after_kill_9_gives_the_uninterrupted_file_bit_for_bit(tmp_path, fmu_dir):
    ref = tmp_path / "ref"
    proc = adcosim(tmp_path, "run", "paper-external-delay", "--stop", "8", "--output-interval", "3", "--out", ref,
                   "--fmus", fmu_dir, "--no-plots")
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "out"
    proc = start(tmp_path, "run", "paper-external-delay", "--stop", "8", "--output-interval", "3", "--checkpoint-every", "0.5",
                 "--out", out, "--fmus", fmu_dir, "--format", "svg")

    def checkpoint_past_two_seconds():
        try:
            return json.loads((out / "checkpoint.json").read_text())["time"] >= 2.0
        except (OSError, ValueError):
            return False

    assert wait_for(checkpoint_past_two_seconds), proc.communicate()
    proc.kill()  # SIGKILL: no clean-up at all
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    assert (out / "results.csv.part").exists() and not (out / "results.csv").exists()
    proc = adcosim(tmp_path, "resume", out)
    assert proc.returncode == 0, proc.stderr
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()
    # the figures in the run's own formats, and the provenance of the whole run
    from orchestration.reporting.style import RUN_FIGURES

    figures = sorted(f"{stem}.svg" for stem in RUN_FIGURES)
    assert sorted(p.name for p in out.iterdir() if p.name != MANIFEST) == sorted(["metrics.json", "results.csv", "run.json",
                                                            "scenario.toml", *figures])
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "completed" and record["command"][1:3] == ["run", "paper-external-delay"]
    assert len(record["resumes"]) == 1 and record["resumes"][0]["command"][1:] == ["resume", str(out)]
    assert record["resumes"][0]["from_time"] >= 2.0 and record["start_utc"] < record["resumes"][0]["utc"]
    assert (out / "scenario.toml").read_text() == (ref / "scenario.toml").read_text()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed" and metrics["steps"] == 8000
    uninterrupted = json.loads((ref / "metrics.json").read_text())
    for m in (metrics, uninterrupted):
        del m["wall_time_s"]
    assert metrics == uninterrupted  # the metrics too: summed in blocks counted from row 0


def test_resume_after_an_interrupt_and_refusals(tmp_path, fmu_dir):
    out = tmp_path / "out"
    proc = start(tmp_path, "run", "paper", "--stop", "12", "--checkpoint-every", "1", "--out", out,
                 "--fmus", fmu_dir, "--no-plots")
    assert wait_for(lambda: (out / "checkpoint.json").exists()), proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "adcosim resume" in stderr, stderr
    checkpoint = json.loads((out / "checkpoint.json").read_text())
    assert checkpoint["time"] == json.loads((out / "metrics.json").read_text())["time"]

    # another build of an FMU
    tampered = dict(checkpoint, fmus={**checkpoint["fmus"],
                                      "plant": {**checkpoint["fmus"]["plant"], "sha256": "0" * 64}})
    (out / "checkpoint.json").write_text(json.dumps(tampered))
    proc = adcosim(tmp_path, "resume", out)
    assert proc.returncode == 2 and "another build of Manipulator.fmu" in proc.stderr, proc.stderr
    # another scenario
    tampered = dict(checkpoint, spec={**checkpoint["spec"], "overrides": ["simulation.stop=12", "plant.m1=3"]})
    (out / "checkpoint.json").write_text(json.dumps(tampered))
    proc = adcosim(tmp_path, "resume", out)
    assert proc.returncode == 2 and "another scenario" in proc.stderr, proc.stderr
    # a damaged checkpoint: refused in one line, the rows it would resume from are kept
    size = (out / "results.csv").stat().st_size
    tampered = dict(checkpoint, metrics={**checkpoint["metrics"], "pending": [[1.0, 2.0]]})
    (out / "checkpoint.json").write_text(json.dumps(tampered))
    proc = adcosim(tmp_path, "resume", out)
    assert proc.returncode == 2 and "damaged checkpoint" in proc.stderr and len(lines(proc.stderr)) == 1, proc.stderr
    kept = out / "results.csv.part" if (out / "results.csv.part").exists() else out / "results.csv"
    assert kept.stat().st_size >= checkpoint["writer"]["offset"] and size >= checkpoint["writer"]["offset"]
    # not a checkpoint, no checkpoint
    (out / "checkpoint.json").write_text("{]")
    proc = adcosim(tmp_path, "resume", out)
    assert proc.returncode == 2 and "not a readable checkpoint" in proc.stderr and len(lines(proc.stderr)) == 1
    proc = adcosim(tmp_path, "resume", tmp_path)
    assert proc.returncode == 2 and "nothing to resume" in proc.stderr
    # the real checkpoint: the interrupted run continues to the uninterrupted file
    (out / "checkpoint.json").write_text(json.dumps(checkpoint))
    proc = adcosim(tmp_path, "resume", out, "--format", "pdf")  # figures, though the run was started without
    assert proc.returncode == 0, proc.stderr
    assert (out / "tracking_error.pdf").is_file() and not list(out.glob("*.png"))
    ref = tmp_path / "ref"
    assert adcosim(tmp_path, "run", "paper", "--stop", "12", "--out", ref, "--fmus", fmu_dir,
                   "--no-plots").returncode == 0
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()


# -- streaming -----------------------------------------------------------------------------------

def test_streamed_rows_equal_in_memory_rows_with_a_bounded_buffer(tmp_path, built_fmus):
    sc = load_scenario("paper-external-delay", ["simulation.stop=1.5"], fmus=built_fmus)
    memory = run(sc)
    for every in (1, 7):
        sim = build_cosimulation(sc, output_interval=every)
        writer = CsvStreamWriter(tmp_path / f"r{every}.csv", sim.record, channels=sc.channels)
        sim.stream_to(writer, chunk_rows=100)
        with sim:
            sim.advance()
            sim.finish()
            sim.flush()
            assert len(sim._data) == 100  # memory: one chunk, whatever the run length
        writer.finalize()
        back = SimulationResult.read_csv(tmp_path / f"r{every}.csv")
        keep = list(range(0, 1501, every)) + ([1500] if 1500 % every else [])
        np.testing.assert_array_equal(back.time, memory.time[keep])
        np.testing.assert_array_equal(back.values, memory.values[keep])
        if every == 1:
            assert (tmp_path / "r1.csv").read_text() == memory.to_csv_text()
            metrics = writer.metrics.metrics()["channels"]["joint1"]
            exact = memory.metrics()["channels"]["joint1"]
            for key, value in exact.items():
                assert metrics[key] == (value if isinstance(value, str) else pytest.approx(value, rel=1e-12)), key


def test_metrics_state_round_trips_through_json_past_several_blocks():
    """A checkpoint after more than one block of rows (the final window then holds blocks)."""
    from orchestration.outputs.results import TrackingAccumulator

    names = ("controller.e1", "controller.v1", "controller.e2", "controller.v2", "plant.q1")
    rng = np.random.default_rng(8)
    n = 5 * TrackingAccumulator.BLOCK + 123
    time = np.arange(n) * 1e-3
    values = rng.normal(size=(n, len(names)))
    whole = TrackingAccumulator(names)
    whole.add(time, values)
    cut = 3 * TrackingAccumulator.BLOCK + 77
    first = TrackingAccumulator(names)
    first.add(time[:cut], values[:cut])
    assert first.tail  # the state to restore holds final-window blocks
    second = TrackingAccumulator(names)
    second.set_state(json.loads(json.dumps(first.get_state())))
    second.add(time[cut:], values[cut:])
    assert second.metrics() == whole.metrics()


def test_a_refused_output_while_streaming_sends_each_good_row_once(tmp_path, built_fmus):
    from orchestration.errors import SimulationError

    sc = load_scenario("paper", ["simulation.stop=2", "controller.Kp1=1e6", "controller.Kd1=1e5"], "pd",
                       fmus=built_fmus)
    sim = build_cosimulation(sc)
    writer = CsvStreamWriter(tmp_path / "r.csv", sim.record)
    sim.stream_to(writer, chunk_rows=3)
    with sim:
        with pytest.raises(SimulationError) as info:
            sim.advance()  # the controller's output v1 = -inf is refused by the FMU (never -inf with OK)
        sim.flush()  # every row before is finite
    writer.finalize()
    back = SimulationResult.read_csv(tmp_path / "r.csv")
    np.testing.assert_array_equal(back.time, np.arange(len(back.time)) * 1e-3)
    assert back.time[-1] == 0.257 and info.value.time == 0.258 and "output 'v1' = -inf" in str(info.value)


def test_results_load_exactly_in_pandas_and_fmpy(tmp_path, fmu_dir):
    out = tmp_path / "out"
    proc = adcosim(tmp_path, "run", "paper", "--stop", "1", "--out", out, "--fmus", fmu_dir, "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert "max |e| (last 0.5 s)" in proc.stdout  # the window actually used: min(5 s, half the run)
    import pandas as pd
    from fmpy.util import read_csv

    ours = SimulationResult.read_csv(out / "results.csv")
    frame = pd.read_csv(out / "results.csv")
    np.testing.assert_array_equal(frame.to_numpy()[:, 1:], ours.values)
    structured = read_csv(out / "results.csv")
    np.testing.assert_array_equal(structured["plant.q1"], ours["plant.q1"])
    # mode follows the umask (the test process's: usually 022)
    mask = os.umask(0)
    os.umask(mask)
    for name in ("results.csv", "metrics.json"):
        assert (out / name).stat().st_mode & 0o777 == 0o666 & ~mask


def test_no_plots_removes_stale_figures_and_default_folder_is_not_reproduces(tmp_path, fmu_dir):
    proc = adcosim(tmp_path, "run", "paper-external-delay", "--stop", "0.3", "--fmus", fmu_dir,
                   "--format", "png,svg,pdf", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "results" / "run-paper-external-delay"
    from orchestration.reporting.style import RUN_FIGURES

    drawn = {p.name for p in out.iterdir() if p.suffix in (".png", ".svg", ".pdf")}
    assert {"tracking.png", "delays.svg", "sliding.pdf"} <= drawn
    assert {p.rsplit(".", 1)[0] for p in drawn} == set(RUN_FIGURES)  # the cleaner knows every figure
    assert not (tmp_path / "results" / "paper").exists()
    (out / "notes.pdf").write_text("not ours")
    proc = adcosim(tmp_path, "run", "paper-external-delay", "--stop", "0.3", "--fmus", fmu_dir, "--no-plots",
                   cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir() if p.name != MANIFEST) == ["metrics.json", "notes.pdf", "results.csv", "run.json",
                                                     "scenario.toml"]


# -- bad input ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("args, needle", [
    (["run", "--out", ""], "--out"),
    (["run", "--step", "-1e-3"], "must be > 0"),
    (["run", "--stop", "-2e0"], "stop"),
    (["run", "--output-interval", "0"], "--output-interval"),
    (["run", "--checkpoint-every", "-1"], "--checkpoint-every"),
])
def test_bad_run_options_exit_2_in_one_line(tmp_path, fmu_dir, args, needle):
    proc = adcosim(tmp_path, *args, "--fmus", fmu_dir, cwd=tmp_path)
    assert proc.returncode == 2 and needle in proc.stderr and len(lines(proc.stderr)) == 1, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tmp"]


def _zip(path, entries):
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    return path


@pytest.mark.parametrize("make, needle", [
    (lambda p: (p.write_text("not a zip"), p)[1], "not a zip file"),
    (lambda p: _zip(p, {"readme.txt": "x"}), "no modelDescription.xml"),
    (lambda p: _zip(p, {"modelDescription.xml": "<fmiModelDescription"}), "not a valid FMU"),
    (lambda p: _zip(p, {"modelDescription.xml": "<a/>"}), "not a valid FMU"),
])
def test_info_on_broken_files_exits_2_in_one_line(tmp_path, make, needle):
    path = make(tmp_path / "broken.fmu")
    proc = adcosim(tmp_path, "info", path)
    assert proc.returncode == 2 and needle in proc.stderr and len(lines(proc.stderr)) == 1, proc.stderr


def _without_resources(src, dst):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("resources/"):
                zout.writestr(item, zin.read(item.filename))
    return dst


def test_fmu_without_resources_is_refused_before_loading(tmp_path, built_fmus):
    broken = _without_resources(built_fmus["Reference"], tmp_path / "Reference.fmu")
    with pytest.raises(ScenarioError, match="without resources/slavemodule.txt"):
        FmuSlave(broken, "reference")
    # through the command line, from a scenario that names the file: one line, exit 2, no crash
    scenario = tmp_path / "s.toml"
    from orchestration.scenario.load import scenario_path

    text = scenario_path("paper").read_text()
    assert 'fmu = "Reference"' in text
    scenario.write_text(text.replace('fmu = "Reference"', f'fmu = "{broken}"'))
    proc = adcosim(tmp_path, "run", scenario, "--stop", "0.1", "--out", tmp_path / "o",
                   "--fmus", built_fmus["Reference"].parent)
    assert proc.returncode == 2 and "resources/slavemodule.txt" in proc.stderr, proc.stderr
    assert len(lines(proc.stderr)) == 1 and not (tmp_path / "o").exists()
