"""End to end through the ``adcosim`` command line, in subprocesses, on the built FMUs."""

import json
import subprocess
import sys

import pytest

from orchestration import cli
from orchestration.errors import ScenarioError
from orchestration.studies.commands import parse_sweep

pytestmark = pytest.mark.fmu


def adcosim(*args, cwd=None):
    """Run ``python -m orchestration ARGS``; return the completed process."""
    return subprocess.run([sys.executable, "-m", "orchestration", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("command", ["build", "run", "compare", "sweep", "reproduce", "info", "scenarios", "resume"])
def test_help_of_every_subcommand(command, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main([command, "--help"])
    assert info.value.code == 0
    assert "usage: adcosim " + command in capsys.readouterr().out


def test_run_writes_results_metrics_and_figures(tmp_path, fmu_dir):
    out = tmp_path / "run"
    proc = adcosim("run", "paper", "--stop", "1", "--out", out, "--fmus", fmu_dir)
    assert proc.returncode == 0, proc.stderr
    assert {p.name for p in out.iterdir()} >= {"results.csv", "metrics.json", "tracking_error.png",
                                               "control.png", "weights.png", "tracking.png"}
    import pandas as pd
    from fmpy.util import read_csv

    frame = pd.read_csv(out / "results.csv")
    assert list(frame.columns[:1]) == ["time"]
    assert {"plant.q1", "plant.u1", "controller.v1", "controller.e1", "controller.W_hat1"} <= set(frame.columns)
    assert len(frame) == 1001 and frame["time"].iloc[-1] == pytest.approx(1.0)
    structured = read_csv(out / "results.csv")
    assert structured["plant.q1"][0] == pytest.approx(0.3)
    metrics = json.loads((out / "metrics.json").read_text())
    for joint in ("joint1", "joint2"):
        m = metrics["channels"][joint]
        assert 0 < m["rms_e"] < 1 and m["max_abs_v"] > 0 and m["chattering"] >= 0
    assert metrics["wall_time_s"] > 0


@pytest.mark.parametrize("args, needle", [
    (["run", "nosuch"], "not a built-in scenario"),
    (["run", "--set", "plant.m1=-1"], "m1"),
    (["run", "--set", "plant.nosuch=1"], "unknown parameter"),
    (["run", "--set", "nosuch.x=1"], "unknown component"),
    (["run", "--set", "controller.gamma2=0.9"], "gamma2"),
    (["run", "--stop", "-1"], "stop"),
    (["sweep", "--set", "controller.lambda1=1,2", "--set", "controller.lambda2=1,2,3"], "different lengths"),
    (["compare", "--controllers", "adaptive,lqr"], "lqr"),
])
def test_user_errors_exit_2_without_traceback_or_files(tmp_path, fmu_dir, args, needle):
    out = tmp_path / "out"
    proc = adcosim(*args, "--out", out, "--fmus", fmu_dir)
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()


def test_unwritable_output_folder_is_refused_before_running(tmp_path, fmu_dir):
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    proc = adcosim("run", "--stop", "0.1", "--out", afile, "--fmus", fmu_dir)
    assert proc.returncode == 2 and "is not a folder" in proc.stderr and "Traceback" not in proc.stderr
    assert afile.read_text() == "keep me"
    proc = adcosim("compare", "--stop", "0.1", "--out", afile / "sub", "--fmus", fmu_dir)
    assert proc.returncode == 2 and "cannot be written" in proc.stderr and "Traceback" not in proc.stderr


def test_usage_error_from_argparse_exits_2(tmp_path):
    proc = adcosim("run", "--master", "newton")
    assert proc.returncode == 2 and "invalid choice" in proc.stderr


def test_simulation_failure_exits_1_and_keeps_the_good_rows(tmp_path, fmu_dir):
    """A PD loop with absurd gains diverges: the run stops cleanly, the rows before are kept."""
    out = tmp_path / "out"
    proc = adcosim("run", "--controller", "pd", "--set", "controller.Kp1=1e6", "--set", "controller.Kd1=1e5",
                   "--stop", "2", "--out", out, "--fmus", fmu_dir)
    assert proc.returncode == 1, proc.stderr
    assert "diverged at t = 0.258 s" in proc.stderr and "Traceback" not in proc.stderr
    # no figures; the provenance of the rows kept
    assert sorted(p.name for p in out.iterdir() if p.name != ".adcosim-files") == ["metrics.json", "results.csv", "run.json", "scenario.toml"]
    assert json.loads((out / "run.json").read_text())["status"] == "diverged"


def test_info_lists_variables_and_capabilities(fmu_dir):
    proc = adcosim("info", "AdaptiveController", "--fmus", fmu_dir)
    assert proc.returncode == 0, proc.stderr
    assert "canGetAndSetFMUstate=True" in proc.stdout
    assert "lambda1" in proc.stdout and "v1" in proc.stdout and "depends on" in proc.stdout


def test_parse_sweep_zip_grid_and_fixed():
    sets = parse_sweep(["controller.lambda1=10,5", "controller.lambda2=5,2.5", "simulation.stop=2"])
    assert sets == [["simulation.stop=2", "controller.lambda1=10", "controller.lambda2=5"],
                    ["simulation.stop=2", "controller.lambda1=5", "controller.lambda2=2.5"]]
    assert len(parse_sweep(["a.x=1,2", "a.y=3,4,5"], grid=True)) == 6
    assert parse_sweep(["a.g='max(v,1)'", "a.x=1,2"])[0][0] == "a.g='max(v,1)'"
    with pytest.raises(ScenarioError):
        parse_sweep(["simulation.stop=2"])


def test_sweep_and_compare_short(tmp_path, fmu_dir):
    out = tmp_path / "sweep"
    proc = adcosim("sweep", "--set", "controller.lambda1=10,5", "--set", "controller.lambda2=5,2.5",
                   "--stop", "0.5", "--out", out, "--fmus", fmu_dir)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert len(metrics) == 2 and (out / "run1" / "results.csv").is_file()
    assert (out / "sweep_tracking_error.png").is_file()


@pytest.mark.external  # the report's libcosim cross-check needs libcosimpy
def test_reproduce_short(tmp_path, fmu_dir):
    out = tmp_path / "paper"
    proc = adcosim("reproduce", "--stop", "1", "--out", out, "--fmus", fmu_dir)
    assert proc.returncode == 0, proc.stderr
    report = (out / "report.md").read_text()
    assert "Controller comparison" in report and "λ" in report and "internal delay against interface delay" in report
    assert "master against libcosim" in report and "`plant.q1` |" in report  # libcosimpy is in the test extra
    for link in ("comparison/comparison_tracking_error.png", "lambda/sweep_tracking_error.png"):
        assert link in report and (out / link).is_file()


@pytest.mark.slow
def test_full_paper_comparison_ranks_the_controllers_as_the_paper(tmp_path, fmu_dir):
    """MODEL.md §7 on the full 20 s run: A tracks to hundredths, PD ~1 rad, neural in between."""
    out = tmp_path / "cmp"
    proc = adcosim("compare", "paper", "--out", out, "--fmus", fmu_dir, "--no-plots")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    e = {label: m["channels"]["joint1"]["max_abs_e_last"] for label, m in metrics.items()}
    rms = {label: m["channels"]["joint1"]["rms_e"] for label, m in metrics.items()}
    a, pd_, nn = e["direct adaptive (A)"], e["PD (B)"], e["adaptive neural (C)"]
    assert a < 0.05, e
    assert pd_ > 0.5, e
    assert a < nn < pd_, e
    assert rms["direct adaptive (A)"] < rms["adaptive neural (C)"] < rms["PD (B)"], rms


_LEAVING = """
import atexit, sys, threading
from pathlib import Path
mark = Path(sys.argv[1])
atexit.register(lambda: mark.write_text("ran"))  # as a pool or a temporary folder does
if sys.argv[2] == "thread":  # a thread that exit waits for: the interpreter's own exit
    threading.Thread(target=lambda: (__import__("time").sleep(0.3), mark.with_suffix(".thread").write_text("done"))).start()
sys.argv = ["adcosim", *sys.argv[3:]]
from orchestration.__main__ import main
sys.exit(main())
"""


@pytest.mark.parametrize("thread", ["none", "thread"])
def test_the_command_leaves_with_its_code_its_output_and_its_exit_handlers_done(tmp_path, thread):
    """adcosim ends its process without the interpreter's teardown, but only once the atexit
    handlers ran and stdout and stderr are flushed, with the command's exit code; with
    another thread running it waits for it as any exit does."""
    mark = tmp_path / "mark"
    for args, code, stream in ((["--version"], 0, "stdout"), (["run", "no-such-scenario"], 2, "stderr")):
        done = subprocess.run([sys.executable, "-c", _LEAVING, str(mark), thread, *args], capture_output=True,
                              text=True)
        assert done.returncode == code, done.stderr
        assert ("adcosim" in done.stdout) if stream == "stdout" else ("no such scenario" in done.stderr)
        assert mark.read_text() == "ran"
        mark.unlink()
        if thread == "thread":
            assert mark.with_suffix(".thread").read_text() == "done"
