"""Data safety (issue 19), through the real command line: ``compare`` and ``sweep`` check every
folder they write (their own, each case folder) before anything runs, and ``--force`` takes a
file over only when the command writes: a forced command refused by a later check changes
nothing, its folder's ``.adcosim-files`` included."""

import json

import pytest

from orchestration.outputs.folder import MANIFEST
from test_data_safety import one_line, snapshot
from test_reliability import adcosim

pytestmark = pytest.mark.fmu

SHORT = ("--stop", "0.05", "--workers", "1")
SWEEP = ("sweep", "--set", "controller.lambda1=10,5")


def refused(tmp_path, out, args, planted, fmu_dir):
    """Plant a user's file ``out/planted``, run ``args``: refused at once in one line naming the
    file, exit 2, and nothing under ``out`` changed (no manifest written); returns the line."""
    (out / planted).parent.mkdir(parents=True, exist_ok=True)
    (out / planted).write_text("mine\n")
    before = snapshot(out)
    line = one_line(adcosim(tmp_path, *args, *SHORT, "--out", out, "--fmus", fmu_dir), 2)
    assert planted.rpartition("/")[2] in line and "adcosim did not write" in line, line
    assert snapshot(out) == before
    return line


@pytest.mark.parametrize("args, planted", [
    (("compare",), "adaptive/results.csv"),
    (("compare", "--controllers", "pd"), "pd/tracking.png"),
    (("compare",), "comparison_tracking_error.png"),
    (("compare", "--format", "svg"), "comparison_control.svg"),
    (SWEEP, "run1/metrics.json"),
    (SWEEP, "sweep_metrics.png"),
    (SWEEP, "study_max_e_vs_controller.lambda1.png"),
    (SWEEP, "metrics.json"),
])
def test_compare_and_sweep_check_every_folder_before_anything_runs(tmp_path, fmu_dir, args, planted):
    out = tmp_path / "out"
    refused(tmp_path, out, args, planted, fmu_dir)
    assert not (out / MANIFEST).exists() and not (out / "runs.csv").exists()


def test_a_montecarlo_keeping_traces_checks_each_case_folder_first(tmp_path, fmu_dir):
    out = tmp_path / "out"
    args = ("montecarlo", "paper", "--samples", "2", "--vary", "plant.m2=uniform(2.5,3.5)", "--controllers", "pd",
            "--keep-traces", "--no-plots")
    refused(tmp_path, out, args, "cases/run1-pd/metrics.json", fmu_dir)
    assert not (out / "runs.csv").exists()


def test_only_the_exact_figure_names_are_asked_about(tmp_path, fmu_dir):
    """A user's ``comparison_notes.png`` beside the study is not a name compare writes: the
    refusal (of a case folder, checked after the study's own) names only the case's file."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "comparison_notes.png").write_text("my notes\n")
    (out / "sweep_tracking_error.pdf").write_text("another format\n")
    line = refused(tmp_path, out, ("compare",), "pd/results.csv", fmu_dir)
    assert "comparison_notes" not in line and "sweep_tracking" not in line and str(out / "pd") in line


def test_a_resumed_sweep_passes_its_own_case_folders(tmp_path, fmu_dir):
    out = tmp_path / "out"
    base = (*SWEEP, *SHORT, "--out", out, "--fmus", fmu_dir, "--no-plots")
    proc = adcosim(tmp_path, *base)
    assert proc.returncode == 0, proc.stderr
    assert (out / "run1" / "results.csv").is_file()
    (out / "run0" / "notes.txt").write_text("mine\n")  # not a name a run writes
    proc = adcosim(tmp_path, *base, "--resume")
    assert proc.returncode == 0, proc.stderr
    assert "2 resumed" in proc.stdout
    # a case file the user changed since is theirs: refused, even on a resume
    (out / "run1" / "metrics.json").write_text("{}\n")
    before = snapshot(out)
    assert "metrics.json" in one_line(adcosim(tmp_path, *base, "--resume"), 2)
    assert snapshot(out) == before


# -- --force takes over at the first write, not at the check ------------------------------

def test_a_forced_resume_refused_after_the_name_check_changes_nothing(tmp_path, fmu_dir):
    """The user's ``results.csv`` is taken over under --force at the name check; the checkpoint
    (of other FMUs) is refused after it: the manifest stays as it was (here: absent)."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text("my,own\n1,2\n")
    (out / "tracking.png").write_text("my figure\n")
    checkpoint = {"format": "adcosim-checkpoint-1", "k": 0, "time": 0.0, "wall_time_s": 0.0,
                  "writer": {"rows": 0, "offset": 0}, "fmus": {}, "scenario_fingerprint": "0" * 64,
                  "spec": {"scenario": "paper", "overrides": ["simulation.stop=0.05"], "fmu_dir": str(fmu_dir),
                           "plot": []}}
    (out / "checkpoint.json").write_text(json.dumps(checkpoint))
    before = snapshot(out)
    assert "another build" in one_line(adcosim(tmp_path, "resume", out, "--force"), 2)
    assert snapshot(out) == before
    assert not (out / MANIFEST).exists()


def test_a_forced_compare_refused_by_its_scenario_changes_nothing(tmp_path, fmu_dir):
    """Case folders pass the name check under --force; the scenario is refused later."""
    out = tmp_path / "out"
    (out / "adaptive").mkdir(parents=True)
    (out / "adaptive" / "results.csv").write_text("mine\n")
    (out / "metrics.json").write_text("{}\n")
    before = snapshot(out)
    line = one_line(adcosim(tmp_path, "compare", *SHORT, "--set", "plant.nonexistent=1", "--out", out,
                            "--fmus", fmu_dir, "--force"), 2)
    assert "nonexistent" in line, line
    assert snapshot(out) == before
    assert not (out / MANIFEST).exists() and not (out / "adaptive" / MANIFEST).exists()


def test_a_forced_run_replaces_the_users_file_and_records_it(tmp_path, fmu_dir):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text("my,own\n1,2\n")
    (out / "notes.txt").write_text("not a name a run writes\n")
    args = ("run", "paper", "--stop", "0.05", "--no-plots", "--out", out, "--fmus", fmu_dir)
    assert "results.csv" in one_line(adcosim(tmp_path, *args), 2)  # without --force: refused
    proc = adcosim(tmp_path, *args, "--force")
    assert proc.returncode == 0, proc.stderr
    assert (out / "results.csv").read_text().startswith("time,")
    assert (out / "notes.txt").read_text() == "not a name a run writes\n"
    records = {}
    for line in (out / MANIFEST).read_text().splitlines():
        name, _, what = line.partition("\t")
        records[name] = what
    st = (out / "results.csv").stat()
    assert records["results.csv"] == f"{st.st_size}:{st.st_mtime_ns}" and "notes.txt" not in records
    # adcosim's now: a second run replaces it without --force
    proc = adcosim(tmp_path, *args)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("args", [("compare", "paper"), ("sweep", "paper", "--set", "controller.lambda1=10,5"),
                                  ("montecarlo", "paper", "--samples", "2", "--vary", "plant.m2=uniform(2.5,3.5)")])
def test_a_refused_study_builds_no_fmus(tmp_path, args):
    """In a folder without ``build/fmus``, a study whose scenario is refused builds nothing
    there (the FMUs are put in place only once the scenario loads from the fresh builds)."""
    ws = tmp_path / "ws"
    ws.mkdir()
    proc = adcosim(tmp_path, *args, "--set", "plant.nonexistent=1", *SHORT, "--out", ws / "out", cwd=ws)
    assert "unknown parameter" in one_line(proc, 2)
    assert sorted(p.name for p in ws.iterdir()) == []
