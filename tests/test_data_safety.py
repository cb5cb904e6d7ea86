"""Data safety (issue 19), through the real command line in subprocesses: one writer per folder,
ownership by record, refusals that write nothing, FMU builds only where adcosim owns the folder,
a full disk (a real tmpfs), a hung FMU stopped by a second signal."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from orchestration.outputs.folder import LOCK, MANIFEST
from test_reliability import adcosim, lines, start, wait_for

pytestmark = pytest.mark.fmu


def snapshot(folder):
    """Every file below ``folder``: relative path -> (size, mtime, SHA-256)."""
    out = {}
    for root, _, files in os.walk(folder):
        for name in files:
            path = os.path.join(root, name)
            st = os.stat(path)
            with open(path, "rb") as stream:
                out[os.path.relpath(path, folder)] = (st.st_size, st.st_mtime_ns, hashlib.sha256(stream.read()).hexdigest())
    return out


def one_line(proc, code):
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr and len(lines(proc.stderr)) == 1, proc.stderr
    return proc.stderr


# -- one writer per folder ----------------------------------------------------------------------

def test_a_second_command_on_a_folder_is_refused_at_once_naming_the_holder(tmp_path, fmu_dir):
    out = tmp_path / "out"
    first = start(tmp_path, "run", "paper", "--stop", "200", "--checkpoint-every", "1", "--out", out, "--fmus", fmu_dir,
                  "--no-plots")
    try:
        assert wait_for(lambda: (out / "checkpoint.json").exists()), first.communicate()
        before = (out / "checkpoint.json").read_bytes()
        for args in (["run", "paper", "--stop", "0.1", "--out", out], ["resume", out],
                     ["sweep", "--set", "controller.lambda1=10,5", "--stop", "0.1", "--out", out, "--workers", "1"]):
            line = one_line(adcosim(tmp_path, *args, "--fmus", fmu_dir) if args[0] != "resume"
                            else adcosim(tmp_path, *args), 2)
            assert f"is in use by process {first.pid}" in line and str(out) in line and "one command per folder" in line
        assert not (out / "runs.csv").exists() and (out / "results.csv.part").exists()
        assert json.loads((out / "checkpoint.json").read_bytes())["format"] == json.loads(before)["format"]
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=120)
    assert first.returncode == 130
    metrics = json.loads((out / "metrics.json").read_text())
    rows = (out / "results.csv").read_text().count("\n") - 1
    assert metrics["status"] == "interrupted" and metrics["rows"] == rows  # the first run's files agree
    assert not (out / LOCK).exists()


def test_a_dead_holders_lock_is_taken_over(tmp_path, fmu_dir):
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time\n"
                               "from orchestration.outputs.folder import FolderLock\n"
                               f"FolderLock({str(out)!r}).__enter__(); print('locked', flush=True); time.sleep(600)"],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "locked"
    assert "is in use by process" in one_line(adcosim(tmp_path, "run", "--stop", "0.05", "--no-plots", "--out", out,
                                                      "--fmus", fmu_dir), 2)
    holder.kill()  # SIGKILL: the lock file stays, its lock goes with the process
    holder.wait()
    assert (out / LOCK).exists()
    proc = adcosim(tmp_path, "run", "--stop", "0.05", "--no-plots", "--out", out, "--fmus", fmu_dir)
    assert proc.returncode == 0, proc.stderr
    assert (out / "results.csv").is_file() and not (out / LOCK).exists()


# -- ownership and refusals ---------------------------------------------------------------------

def test_a_finished_study_survives_refused_commands_and_foreign_files_are_never_replaced(tmp_path, fmu_dir):
    study = tmp_path / "done"
    base = ["montecarlo", "paper", "--samples", "2", "--vary", "plant.m2=uniform(2.5,3.5)", "--stop", "0.05",
            "--controllers", "pd", "--out", study, "--fmus", fmu_dir, "--no-plots"]
    proc = adcosim(tmp_path, *base, "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    done = snapshot(study)
    for extra, needle in ((["--workers", "0", "--resume"], "--workers"), (["--scheduler", "garbage"], "--scheduler"),
                          (["--samples", "1000000000000"], "--samples"), (["--output-interval", "0"], "unrecognized")):
        proc = adcosim(tmp_path, *base, *extra)
        assert proc.returncode == 2 and needle in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
        assert snapshot(study) == done  # not a byte written, not a time changed
    # a user's own files under the names a study writes: refused, left as they are
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "runs.csv").write_text("my,table\n")
    (mine / "summary.json").write_text("{}")
    line = one_line(adcosim(tmp_path, *base[:-5], "--out", mine, "--fmus", fmu_dir, "--no-plots", "--workers", "1"), 2)
    assert "runs.csv, summary.json" in line and "adcosim did not write" in line
    assert sorted(os.listdir(mine)) == ["runs.csv", "summary.json"] and (mine / "runs.csv").read_text() == "my,table\n"
    # a resume refused after its edited table was read adopts nothing: the manifest is as it was
    (study / "runs.csv").write_text("other,columns\n" + (study / "runs.csv").read_text().partition("\n")[2])
    manifest = (study / MANIFEST).read_bytes()
    assert "other columns" in one_line(adcosim(tmp_path, *base, "--workers", "1", "--resume"), 2)
    assert (study / MANIFEST).read_bytes() == manifest


def test_no_source_tree_or_git_work_tree_is_an_output_folder(tmp_path, fmu_dir):
    repo = tmp_path / "repo"
    (repo / ".git").mkdir(parents=True)
    assert "root of a git work tree" in one_line(adcosim(tmp_path, "run", "--stop", "0.05", "--out", repo,
                                                         "--fmus", fmu_dir), 2)
    assert "inside a .git folder" in one_line(adcosim(tmp_path, "run", "--stop", "0.05", "--out", repo / ".git" / "x",
                                                      "--fmus", fmu_dir), 2)
    docs = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs", "figures")
    figures = snapshot(docs)
    assert "adcosim's own sources" in one_line(adcosim(tmp_path, "run", "--stop", "0.05", "--out", docs,
                                                       "--fmus", fmu_dir), 2)
    assert snapshot(docs) == figures
    assert sorted(os.listdir(repo)) == [".git"] and os.listdir(repo / ".git") == []


def test_fmus_are_built_only_where_adcosim_owns_the_folder(tmp_path, fmu_dir):
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "Reference.fmu").write_bytes(b"my own FMU")
    for args in (["build", "--out", theirs], ["run", "--stop", "0.05", "--out", tmp_path / "o", "--fmus", theirs],
                 ["info", "AdaptiveController", "--fmus", theirs]):
        line = one_line(adcosim(tmp_path, *args), 2)
        assert str(theirs) in line and "did not make" in line
    assert os.listdir(theirs) == ["Reference.fmu"] and (theirs / "Reference.fmu").read_bytes() == b"my own FMU"
    assert not (tmp_path / "o").exists()
    # a resume builds nothing, whatever folder its checkpoint names
    out = tmp_path / "ck"
    proc = start(tmp_path, "run", "paper", "--stop", "200", "--checkpoint-every", "0.5", "--out", out, "--fmus",
                 fmu_dir, "--no-plots")
    assert wait_for(lambda: (out / "checkpoint.json").exists()), proc.communicate()
    proc.kill()
    proc.communicate()
    data = json.loads((out / "checkpoint.json").read_text())
    empty = tmp_path / "empty"
    empty.mkdir()
    data["spec"]["fmu_dir"] = str(empty)
    (out / "checkpoint.json").write_text(json.dumps(data))
    proc = adcosim(tmp_path, "resume", out)  # the killed run's lock file is taken over, in one line
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    taken, refused = lines(proc.stderr)
    assert "took over the lock left by process" in taken and "nothing built" in refused
    assert os.listdir(empty) == []
    # an edited checkpoint whose resume is refused (another scenario) is not adopted as adcosim's
    data["spec"]["fmu_dir"] = str(fmu_dir)
    data["scenario_fingerprint"] = "0" * 64
    (out / "checkpoint.json").write_text(json.dumps(data))
    before = snapshot(out)
    assert "another scenario" in one_line(adcosim(tmp_path, "resume", out), 2)
    assert snapshot(out) == before


@pytest.mark.parametrize("planted", ["report.md", "lambda/run1/results.csv", "comparison/pd/run.json"])
def test_a_refused_reproduce_writes_nothing(tmp_path, fmu_dir, planted):
    """Every folder of reproduce (its own, its studies', their cases') is checked before the first run."""
    out = tmp_path / "paper"
    (out / planted).parent.mkdir(parents=True)
    (out / planted).write_text("mine\n")
    before = snapshot(out)
    line = one_line(adcosim(tmp_path, "reproduce", "--out", out, "--stop", "0.01", "--no-crosscheck", "--workers", "1",
                            "--fmus", fmu_dir), 2)
    assert os.path.basename(planted) in line and "adcosim did not write" in line
    assert snapshot(out) == before


def test_a_refused_export_writes_and_builds_nothing(tmp_path, fmu_dir):
    ws = tmp_path / "ws"
    ws.mkdir()
    (ws / "mine.ssp").write_text("mine\n")  # the archive's name: refused before the FMUs are built
    (ws / "osp").mkdir()
    (ws / "osp" / "OspSystemStructure.xml").write_text("<mine/>\n")  # refused before the archive is written
    before = snapshot(ws)
    for args, name in ((["--ssp", ws / "mine.ssp", "--fmus", ws / "new-fmus"], "mine.ssp"),
                       (["--ssp", ws / "new.ssp", "--osp", ws / "osp", "--fmus", fmu_dir], "OspSystemStructure.xml")):
        line = one_line(adcosim(tmp_path, "export", "paper", *args), 2)
        assert name in line and "adcosim did not write" in line
        assert snapshot(ws) == before


# -- a hung FMU, a full disk ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def hanging_scenario(tmp_path_factory):
    """The paper scenario with a Reference FMU whose doStep never returns from t = 0.2 s."""
    from pathlib import Path

    from orchestration.build import build_script_fmu
    from orchestration.scenario.load import scenario_path

    folder = tmp_path_factory.mktemp("hang")
    script = Path(__file__).resolve().parents[1] / "controller_fmu" / "adcosim_reference.py"
    text = script.read_text()
    assert "    def _step(self, t, h):\n        pass\n" in text
    (folder / "src").mkdir()
    (folder / "src" / script.name).write_text(text.replace(
        "    def _step(self, t, h):\n        pass\n",
        "    def _step(self, t, h):\n        while t >= 0.2:\n            import time\n            time.sleep(0.05)\n"))
    fmu = build_script_fmu(folder / "src" / script.name, "Reference", folder / "fmu")
    scenario = folder / "hang.toml"
    scenario.write_text(scenario_path("paper").read_text().replace('fmu = "Reference"', f'fmu = "{fmu}"'))
    return scenario


def _patched_reference(folder, reference_fmu, code, prelude="", others=None):
    """The paper scenario with the standalone (C) Reference FMU, ``code`` inserted into its
    fmi2DoStep once the step's time ``t`` is known (``prelude`` before the runtime's first line),
    rebuilt from the FMU's own sources; ``others``: ``{identifier: .fmu}`` put in place of the
    scenario's other FMUs."""
    import zipfile

    from orchestration.scenario.load import scenario_path
    from orchestration.packaging.toolchain import compile_shared_library

    tree = folder / "tree"
    with zipfile.ZipFile(reference_fmu) as archive:
        archive.extractall(tree)
    src = tree / "sources"
    text = (src / "adcosim_runtime.c").read_text()
    anchor = "    t = adc_time(m);\n"
    assert text.count(anchor) == 1
    (src / "adcosim_runtime.c").write_text(prelude + text.replace(anchor, anchor + code))
    (tree / "binaries" / "linux64" / "Reference.so").unlink()  # extracted here: not adcosim's to replace
    compile_shared_library(sorted(src.glob("*.c")), [src],
                           tree / "binaries" / "linux64" / "Reference.so", "linux64", exported="fmi2")
    fmu = folder / "Reference.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(p for p in tree.rglob("*") if p.is_file()):
            archive.write(path, path.relative_to(tree).as_posix())
    scenario = folder / "scenario.toml"
    text = scenario_path("paper").read_text().replace('fmu = "Reference"', f'fmu = "{fmu}"')
    for identifier, path in (others or {}).items():
        text = text.replace(f'fmu = "{identifier}"', f'fmu = "{path}"')
    scenario.write_text(text)
    return scenario


@pytest.fixture(scope="module")
def hanging_c_scenario(tmp_path_factory, standalone_fmus):
    """A standalone (C) Reference FMU whose fmi2DoStep spins forever from t = 0.2 s: a C call
    that never returns and never gives the CPU back to Python."""
    return _patched_reference(tmp_path_factory.mktemp("hang-c"), standalone_fmus["Reference"],
                              '    while (t >= 0.2) __asm__ volatile("");\n')


@pytest.fixture(scope="module")
def slow_c_scenario(tmp_path_factory, standalone_fmus):
    """The paper loop of standalone (C) FMUs, the Reference FMU's fmi2DoStep taking 5 ms of wall
    time from t = 0.2 s."""
    others = {k: standalone_fmus[k] for k in ("AdaptiveController", "Manipulator")}
    return _patched_reference(
        tmp_path_factory.mktemp("slow-c"), standalone_fmus["Reference"],
        "    if (t >= 0.2) {\n        struct timespec a, b;\n        clock_gettime(CLOCK_MONOTONIC, &a);\n"
        "        do clock_gettime(CLOCK_MONOTONIC, &b);\n"
        "        while ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec) < 5e6);\n    }\n",
        prelude="#define _POSIX_C_SOURCE 199309L\n#include <time.h>\n", others=others)


def test_one_signal_stops_a_c_fmu_loop_at_its_next_point(tmp_path, fmu_dir, slow_c_scenario):
    """The C step runner with C FMUs runs no Python between its flushes and progress points
    (4096 rows, 1 % of the run: 20 s and 50 s here at 5 ms a step), where Python's signal
    handler would run: the watchdog thread sets the stop flag itself, so one SIGINT stops the
    run at its next communication point, not 20 s later."""
    out = tmp_path / "out"
    proc = start(tmp_path, "run", slow_c_scenario, "--stop", "1000", "--out", out, "--fmus", fmu_dir, "--no-plots")
    try:
        assert wait_for(lambda: (out / "results.csv.part").exists()), proc.communicate()
        time.sleep(1.5)  # past t = 0.2 s: 5 ms a step
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=10)
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr
    assert "interrupted by SIGINT" in stderr and "did not return" not in stderr, stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and 0.2 < metrics["time"] < 20
    table = (out / "results.csv").read_text().splitlines()
    assert len(table) == 1 + metrics["rows"] and float(table[-1].split(",")[0]) == metrics["time"]


@pytest.mark.parametrize("kind, second, code", [("python", signal.SIGINT, 130), ("python", signal.SIGTERM, 143),
                                                ("c", signal.SIGINT, 130), ("c-python-body", signal.SIGTERM, 143)])
def test_a_second_signal_ends_a_run_whose_fmu_call_never_returns(tmp_path, fmu_dir, request, kind, second, code):
    """A pythonfmu FMU sleeping in its step, and a C FMU spinning in fmi2DoStep, under the step
    runner in C (which releases the GIL around a C FMU's calls) and under the Python loop body."""
    out = tmp_path / "out"
    scenario = request.getfixturevalue("hanging_scenario" if kind == "python" else "hanging_c_scenario")
    env = {"ADCOSIM_NATIVE_STEPS": "0"} if kind == "c-python-body" else {}
    proc = start(tmp_path, "run", scenario, "--out", out, "--fmus", fmu_dir, "--no-plots", env=env)
    assert wait_for(lambda: (out / "results.csv.part").exists()), proc.communicate()
    time.sleep(1.5)  # at t = 0.2 s the reference hangs in doStep
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    assert proc.poll() is None  # one signal: the run waits for the FMU call, as promised
    proc.send_signal(second)
    try:
        _, stderr = proc.communicate(timeout=20)  # ends (within a second: HUNG_WAIT_S and the flush)
    finally:
        proc.kill()  # (failed: it spins on)
    assert proc.returncode == code, stderr
    assert len(lines(stderr)) == 1 and "did not return" in stderr and "Traceback" not in stderr, stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["time"] == 0.2
    assert json.loads((out / "run.json").read_text())["status"] == "interrupted"
    table = (out / "results.csv").read_text().splitlines()
    assert len(table) == 1 + 201 and table[-1].startswith("0.2,")  # every row up to the last point


def _mount_tmpfs(path, size):
    path.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    if done.returncode:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.decode().strip()}")


def test_a_full_disk_keeps_the_rows_and_the_run_resumes_once_space_is_freed(tmp_path, fmu_dir):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    ref = tmp_path / "ref"
    proc = adcosim(tmp_path, "run", "paper", "--stop", "6", "--out", ref, "--fmus", fmu_dir, "--no-plots")
    assert proc.returncode == 0, proc.stderr
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "1m")
    try:
        out = disk / "out"
        line = one_line(adcosim(tmp_path, "run", "paper", "--stop", "6", "--checkpoint-every", "1", "--out", out,
                                "--fmus", fmu_dir, "--no-plots"), 1)
        assert "disk full" in line and "adcosim resume" in line
        metrics = json.loads((out / "metrics.json").read_text())
        table = (out / "results.csv").read_bytes()
        assert metrics["status"] == "failed" and metrics["disk_full"] and table.endswith(b"\n")
        assert metrics["rows"] == table.count(b"\n") - 1 > 0
        assert (ref / "results.csv").read_bytes().startswith(table)  # the rows kept are the run's rows
        subprocess.run(["mount", "-o", "remount,size=20m", str(disk)], check=True)
        proc = adcosim(tmp_path, "resume", out)
        assert proc.returncode == 0, proc.stderr
        assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)
