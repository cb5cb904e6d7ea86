"""Studies at scale on the real FMUs: warm starts, workers, the study table, resume, compare/sweep."""

import csv
import io
import json

import numpy as np
import pytest

from orchestration import cli
from orchestration.errors import ScenarioError
from orchestration.hosts.execution import run as cosimulate
from orchestration.studies.parallel import CaseSpec, SlavePool, execute, run_case
from orchestration.scenario.load import load_scenario
from orchestration.outputs.channels import ARM_CHANNELS
from orchestration.studies.parallel import metric_columns
from orchestration.studies.engine import (PlannedCase, Study, StudyProgress, read_runs, run_study,
                                 summarize)
from orchestration.studies.commands import compare, sweep

pytestmark = pytest.mark.fmu

SHORT = "simulation.stop=0.3"


def _spec(built_fmus, run, overrides, controller=None, **kw):
    scenario = load_scenario("paper", overrides=[SHORT, *overrides], controller=controller, fmus=built_fmus)
    kw.setdefault("want_result", True)
    return CaseSpec(run, controller or "adaptive", (), scenario, **kw)


def test_warm_start_gives_the_fresh_result_bit_for_bit(built_fmus):
    """fmi2Reset + parameters + initialization == a freshly loaded instance, case after case."""
    fresh = cosimulate(load_scenario("paper", overrides=[SHORT, "plant.m2=3.4"], fmus=built_fmus))
    with SlavePool() as pool:
        other = run_case(_spec(built_fmus, 0, ["plant.m2=2.6", "controller.lambda1=7"]), pool)
        loads = pool.loads
        warm = run_case(_spec(built_fmus, 1, ["plant.m2=3.4"]), pool)
        assert pool.loads == loads == 3  # reference, controller, plant: loaded once
        assert pool.builds == 1  # the first case's co-simulation, restarted (its schedule kept)
        assert all(s.warm_starts == 1 for s in pool._slaves.values())
    assert other.status == warm.status == "ok"
    assert warm.result.names == fresh.names
    assert np.array_equal(warm.result.values, fresh.values)
    assert not np.array_equal(other.result.values, fresh.values)


def test_a_case_of_another_loop_builds_its_own_cosimulation(built_fmus):
    """Only the components' parameters may differ for a case to restart the last case's
    co-simulation; another grid (or wiring) builds a new one on the same instances."""
    fresh = cosimulate(load_scenario("paper", overrides=["simulation.stop=0.2"], fmus=built_fmus))
    with SlavePool() as pool:
        run_case(_spec(built_fmus, 0, []), pool)
        shorter = run_case(CaseSpec(1, "adaptive", (), load_scenario(
            "paper", overrides=["simulation.stop=0.2"], fmus=built_fmus), want_result=True), pool)
        assert pool.builds == 2 and pool.loads == 3
    assert np.array_equal(shorter.result.time, fresh.time)
    assert np.array_equal(shorter.result.values, fresh.values)


def test_failed_case_discards_its_instances_and_the_next_case_runs(built_fmus):
    with SlavePool() as pool:
        bad = run_case(_spec(built_fmus, 0, ["controller.lambda1=1e6"]), pool)
        good = run_case(_spec(built_fmus, 1, []), pool)
        assert pool.loads == 4  # the failed case's three instances, then a new controller
        assert pool.builds == 2  # and a new co-simulation on them
    # an overflow is a divergence, worded as `adcosim run` words it (orchestration.studies.runner)
    assert bad.status == "diverged" and bad.reason.startswith("diverged at t = 0.004 s in controller (fmi2GetReal)")
    assert "OverflowError" in bad.reason and "; hint: " in bad.reason
    assert bad.fail_time == pytest.approx(0.004)
    fresh = cosimulate(load_scenario("paper", overrides=[SHORT], fmus=built_fmus))
    assert good.status == "ok" and np.array_equal(good.result.values, fresh.values)


def _metrics_table(path):
    _, rows = read_runs(path)
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in rows]


def test_two_workers_give_the_results_of_one_bit_for_bit(tmp_path, built_fmus):
    cases = [PlannedCase(k, c, (("plant.m2", m),))
             for k, m in enumerate(["2.5", "3.0", "3.5"]) for c in ("adaptive", "pd")]
    study = Study("paper", (SHORT,), cases, ("plant.m2",), kind="test")
    one = run_study(study, out_dir=tmp_path / "one", fmus=built_fmus, workers=1, keep_traces=True, plot=False)
    two = run_study(study, out_dir=tmp_path / "two", fmus=built_fmus, workers=2, keep_traces=True, plot=False)
    assert one.counts["ok"] == two.counts["ok"] == 6
    assert _metrics_table(tmp_path / "one" / "runs.csv") == _metrics_table(tmp_path / "two" / "runs.csv")
    for case in (tmp_path / "one" / "cases").iterdir():
        a = (case / "results.csv").read_bytes()
        b = (tmp_path / "two" / "cases" / case.name / "results.csv").read_bytes()
        assert a == b, case.name
    assert {p.name for p in (tmp_path / "two" / "cases").iterdir()} == {
        f"run{k}-{c}" for k in range(3) for c in ("adaptive", "pd")}


def test_execute_yields_every_case_and_refuses_zero_workers(built_fmus):
    specs = [_spec(built_fmus, k, [f"plant.m2={m}"], want_result=False) for k, m in enumerate([2.8, 3.2])]
    assert sorted(o.run for o in execute(specs, workers=2)) == [0, 1]
    with pytest.raises(ScenarioError, match="workers"):
        list(execute(specs, workers=0))


def test_sweep_keeps_failures_and_repeated_values_as_rows(tmp_path, fmu_dir, capsys):
    out = tmp_path / "sweep"
    code = cli.main(["sweep", "--set", "controller.lambda1=10,1e6,5,5", "--stop", "0.3", "--out", str(out),
                     "--fmus", str(fmu_dir), "--no-plots", "--workers", "2"])
    stdout = capsys.readouterr().out
    assert code == 0
    assert "4 cases: 3 ok, 0 failed, 1 diverged" in stdout and "FAILED: diverged at t = 0.004 s" in stdout
    header, rows = read_runs(out / "runs.csv")
    assert header[:6] == ["run", "controller", "status", "reason", "fail_time", "controller.lambda1"]
    assert [r["controller.lambda1"] for r in rows] == ["10", "1e6", "5", "5"]
    assert [r["status"] for r in rows] == ["ok", "diverged", "ok", "ok"]
    assert "OverflowError" in rows[1]["reason"] and float(rows[1]["fail_time"]) > 0
    assert rows[1]["reason"].endswith("hint: the loop is unstable with controller.lambda1=1e6: "
                                      "try milder values or a smaller --step")
    assert rows[2]["joint1.rms_e"] == rows[3]["joint1.rms_e"] != ""
    assert (out / "run0").is_dir() and not (out / "run1").exists() and (out / "run3").is_dir()
    assert len(json.loads((out / "metrics.json").read_text())) == 4
    summary = json.loads((out / "summary.json").read_text())
    assert summary["adaptive"]["success_rate"] == 0.75 and summary["adaptive"]["diverged"] == 1
    assert "joint1.max_abs_e_last" in summary["adaptive"]["metrics"]
    assert (out / "command.txt").read_text().startswith("adcosim sweep --set controller.lambda1=10,1e6,5,5")
    assert (out / "scenario.toml").is_file() and (out / "scenario.resolved.json").is_file()


def test_resume_runs_only_the_missing_cases(tmp_path, fmu_dir):
    settings = ["controller.lambda1=10,8,6", SHORT]
    out = tmp_path / "sweep"
    first, _ = sweep("paper", settings=settings, out_dir=out, fmu_dir=fmu_dir, plot=False)
    assert first.study.ran == 3
    full = (out / "runs.csv").read_text()
    lines = full.splitlines(keepends=True)
    (out / "runs.csv").write_text(lines[0] + lines[2] + lines[3][:20])  # run 1 done, run 2 cut off
    again, _ = sweep("paper", settings=settings, out_dir=out, fmu_dir=fmu_dir, plot=False, resume=True)
    assert (again.study.resumed, again.study.ran) == (1, 2)
    before = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(io.StringIO(full))]
    assert _metrics_table(out / "runs.csv") == before
    assert len(again) == 3  # resumed runs read back from run<k>/results.csv for the overlays
    done, _ = sweep("paper", settings=settings, out_dir=out, fmu_dir=fmu_dir, plot=False, resume=True)
    assert (done.study.resumed, done.study.ran) == (3, 0)
    with pytest.raises(ScenarioError, match="different study"):
        sweep("paper", settings=["controller.lambda1=10,8,6", "simulation.stop=0.2"], out_dir=out,
              fmu_dir=fmu_dir, plot=False, resume=True)


def test_compare_keeps_the_controllers_that_finished(tmp_path, fmu_dir, capsys):
    out = tmp_path / "cmp"
    code = cli.main(["compare", "--controllers", "adaptive,neural", "--set", "controller.lambda1=1e6",
                     "--stop", "0.05", "--out", str(out), "--fmus", str(fmu_dir), "--workers", "1"])
    stdout = capsys.readouterr().out
    assert code == 0
    assert "direct adaptive (A)          FAILED" in stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["direct adaptive (A)"]["status"] == "diverged"
    assert "channels" in metrics["adaptive neural (C)"]
    assert (out / "neural" / "results.csv").is_file() and not (out / "adaptive").exists()
    assert (out / "comparison_tracking_error.png").is_file()


def test_compare_in_parallel_equals_sequential(tmp_path, fmu_dir):
    one, _ = compare("paper", out_dir=tmp_path / "a", overrides=[SHORT], fmu_dir=fmu_dir, plot=False, workers=1)
    two, _ = compare("paper", out_dir=tmp_path / "b", overrides=[SHORT], fmu_dir=fmu_dir, plot=False, workers=3)
    assert list(one) == list(two) and len(one) == 3
    for label in one:
        assert np.array_equal(one[label].result.values, two[label].result.values)


def test_study_figures_and_summary(tmp_path, built_fmus):
    cases = [PlannedCase(k, c, (("plant.m2", m),)) for k, m in enumerate(["2.5", "3.5"]) for c in ("adaptive", "pd")]
    outcome = run_study(Study("paper", (SHORT,), cases, ("plant.m2",)), out_dir=tmp_path, fmus=built_fmus)
    names = {p.name for p in outcome.files}
    assert {"study_max_e.png", "study_max_e_vs_plant.m2.png", "study_success.png", "runs.csv",
            "summary.json"} <= names
    summary = summarize(outcome.rows, ["adaptive", "pd"], outcome.channels)
    values = sorted(float(r["joint1.rms_e"]) for r in outcome.rows if r["controller"] == "pd")
    assert summary["pd"]["metrics"]["joint1.rms_e"]["median"] == pytest.approx(sum(values) / 2)
    assert summary["pd"]["metrics"]["joint1.rms_e"]["p95"] == pytest.approx(values[0] + 0.95 * (values[1] - values[0]))
    assert set(metric_columns(ARM_CHANNELS)) <= set(outcome.rows[0])
    assert summary["pd"]["metrics"]["joint1.rms_e"]["unit"] == "rad"


def test_progress_line_counts_cases_failures_and_eta():
    stream = io.StringIO()
    bar = StudyProgress(4, resumed=1, stream=stream, enabled=True)

    class Outcome:
        status = "failed"

    bar.update(Outcome())
    text = bar.text()
    assert "2/4 cases" in text and "1 failed" in text and "ETA" in text and "ETA --" not in text
    bar.close()
    assert stream.getvalue().endswith("\n")


def test_a_lost_worker_makes_its_case_a_failed_row():
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    from orchestration.studies.parallel import _result_or_failure

    future = Future()
    future.set_exception(BrokenProcessPool("A process in the process pool was terminated abruptly"))
    outcome = _result_or_failure(future, CaseSpec(3, "pd", (("plant.m2", "3"),), None))
    assert (outcome.run, outcome.controller, outcome.status) == (3, "pd", "failed")
    assert outcome.reason.startswith("worker error: BrokenProcessPool: A process")


def test_a_warm_start_logs_at_its_own_start_time(built_fmus):
    from orchestration.cosim import fmi

    previous = fmi.set_log_sink(lambda *message: None)  # --fmu-log / --verbose: the times are tracked
    try:
        with SlavePool() as pool:
            assert run_case(_spec(built_fmus, 0, []), pool).status == "ok"
            controller = next(s for s in pool._slaves.values() if s.name == "controller")
            assert fmi._log_time["controller"] > 0.29  # the last step of the case
            controller.initialize(0.0, 0.3)  # warm: fmi2Reset, then the initialization
            assert controller.warm_starts >= 1 and fmi._log_time["controller"] == 0.0
    finally:
        fmi.set_log_sink(previous)


def _children(pid):
    import pathlib

    return [p for p in pathlib.Path("/proc").iterdir() if p.name.isdigit() and
            (p / "stat").is_file() and _ppid(p) == pid]


def _ppid(proc):
    try:
        return int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [("SIGTERM", 143), ("SIGINT", 130)])
def test_an_interrupted_study_stops_its_workers_and_resumes(tmp_path, fmu_dir, sig, code):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "mc"
    args = [sys.executable, "-m", "orchestration", "montecarlo", "paper", "--samples", "16", "--seed", "3",
            "--vary", "plant.m2=uniform(2.5,3.5)", "--stop", "4", "--workers", "2", "--no-plots",
            "--fmus", str(fmu_dir), "--out", str(out)]
    # a session of its own: SIGINT goes to the whole group, as Ctrl-C on a terminal does
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "runs.csv").is_file() and len(read_runs(out / "runs.csv")[1]) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the study ended before the signal"
    workers = _children(proc.pid)
    assert workers  # the pool's processes (and possibly a resource tracker)
    if sig == "SIGINT":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        os.kill(proc.pid, signal.SIGTERM)  # kill PID: the adcosim process alone
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    assert not [p for p in workers if p.exists() and "Z" not in (p / "stat").read_text().rsplit(")", 1)[1][:3]]
    _, rows = read_runs(out / "runs.csv")
    assert 2 <= len(rows) < 16 and all(r["status"] == "ok" for r in rows)  # no row for a stopped case
    resumed = subprocess.run(args + ["--resume"], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"16 cases: 16 ok, 0 failed, 0 diverged ({len(rows)} resumed from runs.csv)" in resumed.stdout
    assert sorted(int(r["run"]) for r in read_runs(out / "runs.csv")[1]) == list(range(16))


@pytest.mark.slow
def test_a_worker_dies_on_sigterm_and_its_case_is_a_failed_row(tmp_path, fmu_dir):
    """The workers do not inherit adcosim's handlers (which only set a stop flag)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "mc"
    args = [sys.executable, "-m", "orchestration", "montecarlo", "paper", "--samples", "8", "--seed", "3",
            "--vary", "plant.m2=uniform(2.5,3.5)", "--stop", "4", "--workers", "2", "--no-plots",
            "--fmus", str(fmu_dir), "--out", str(out)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "runs.csv").is_file() and read_runs(out / "runs.csv")[1]:
            break
        time.sleep(0.05)
    workers = [p for p in _children(proc.pid) if b"forkserver" not in (p / "cmdline").read_bytes()
               and b"resource_tracker" not in (p / "cmdline").read_bytes()]
    assert proc.poll() is None and workers
    os.kill(int(workers[0].name), signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    _, rows = read_runs(out / "runs.csv")
    assert len(rows) == 8 and any("worker error" in r["reason"] for r in rows if r["status"] == "failed")


def _quick_case(spec):
    """A case that takes 2 ms in a worker (for the chunking test: module level, so it pickles)."""
    import os
    import time

    from orchestration.studies.parallel import CaseOutcome

    time.sleep(0.002)
    return CaseOutcome(spec.run, spec.controller, spec.params, "ok", timings={"total_s": 0.002},
                       worker=str(os.getpid()))


class _CountingPool:
    """A real worker pool that counts the tasks it is given."""

    def __init__(self, executor):
        self.executor, self.sizes = executor, []

    def submit(self, function, run, chunk):
        self.sizes.append(len(chunk))
        return self.executor.submit(function, run, chunk)


def test_short_cases_go_to_the_workers_in_chunks_each_case_once():
    """Cases of a few ms go in chunks of about CHUNK_S (a pool hands a worker its next task only
    after the last result came back), one by one at first and smaller towards the end; every
    case comes back once."""
    from orchestration.studies.parallel import CHUNK_S, run_in_chunks
    from orchestration.studies.workers import worker_pool

    specs = [CaseSpec(k, "adaptive", (), None) for k in range(300)]
    executor = worker_pool(2)
    try:
        pool = _CountingPool(executor)
        outcomes = list(run_in_chunks(pool, _quick_case, specs, 2))
    finally:
        executor.shutdown(wait=True)
    assert sorted(o.run for o in outcomes) == list(range(300))
    assert len({o.worker for o in outcomes}) == 2
    assert pool.sizes[:4] == [1, 1, 1, 1] and sum(pool.sizes) == 300
    assert max(pool.sizes) == round(CHUNK_S / 0.002) and len(pool.sizes) < 40
    assert pool.sizes[-1] == 1


def test_the_summary_median_and_p95_are_numpys_bit_for_bit():
    """summarize's median and 95th percentile without arrays are numpy.median's and
    numpy.percentile(…, 95)'s numbers bit for bit: odd and even counts, ties, a few values,
    spreads over many decades; and numpy's own where a value is not finite or is -0.0."""
    import random
    import struct

    from orchestration.studies.engine import median_and_p95

    rng = random.Random(27)
    for _ in range(3000):
        n = rng.choice([1, 2, 3, 4, 5, 20, 21, 39, 40, 400, rng.randint(1, 500)])
        pick = rng.random()
        values = ([rng.uniform(0, 1) for _ in range(n)] if pick < 0.4 else
                  [rng.lognormvariate(0, 8) for _ in range(n)] if pick < 0.7 else
                  [rng.choice([0.0, 1.0, 2.5, 1e-300, 7.0]) for _ in range(n)] if pick < 0.9 else
                  [rng.choice([0.0, -0.0, 1.0, float("inf"), float("nan")]) for _ in range(n)])
        with np.errstate(invalid="ignore"):
            expected = (float(np.median(values)), float(np.percentile(values, 95)))
            got = median_and_p95(values)
        assert [struct.pack("<d", v) for v in got] == [struct.pack("<d", v) for v in expected], values
