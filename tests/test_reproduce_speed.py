"""``reproduce`` with drawing workers: every figure drawn once, the same files as in one
process, every figure in the report, and interrupts that leave nothing half-written.

The speed itself is measured by ``benchmarks/bench_reproduce.py``, not here.
"""

import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from orchestration.reporting import plots, style

from orchestration.studies import commands as studies
from test_reliability import _env

pytestmark = [pytest.mark.fmu, pytest.mark.external]  # the report's libcosim cross-check needs libcosimpy

FIGURE_SUFFIXES = tuple(f".{f}" for f in style.FORMATS)


def _adcosim(tmp_path, *args):
    env, _ = _env(tmp_path)
    return subprocess.run([sys.executable, "-m", "orchestration", *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=600)


def _figures_on_disk(out: Path) -> set[Path]:
    return {p for p in out.rglob("*") if p.suffix in FIGURE_SUFFIXES}


_WALL = re.compile(r"\| [0-9.]+ \|$|Wall time: .*$", re.M)


@pytest.fixture(scope="module")
def both(tmp_path_factory, fmu_dir):
    """``reproduce --stop 0.5`` in one process and with two workers (PNG and SVG)."""
    outs = {}
    for workers in (1, 2):
        tmp = tmp_path_factory.mktemp(f"workers{workers}")
        out = tmp / "paper"
        proc = _adcosim(tmp, "reproduce", "--stop", "0.5", "--out", out, "--fmus", fmu_dir, "--format", "png,svg",
                        "--workers", workers)
        assert proc.returncode == 0, proc.stderr
        assert list((tmp / "tmp").iterdir()) == []  # no extraction folder, no temporary file left
        outs[workers] = out
    return outs


def test_workers_write_the_same_files_as_one_process(both):
    serial, parallel = both[1], both[2]
    files = {p.relative_to(serial) for p in serial.rglob("*") if p.is_file()}
    assert files == {p.relative_to(parallel) for p in parallel.rglob("*") if p.is_file()}
    figures = [p for p in files if p.suffix in FIGURE_SUFFIXES]
    assert len(figures) > 80  # 52 figures in PNG and SVG: (7 + 7 + 5) + 3 x 7 runs, 8 overlays, 5 study figures
    for rel in figures:  # same figure, same bytes (SVG ids from a fixed salt, no dates)
        assert (serial / rel).read_bytes() == (parallel / rel).read_bytes(), rel
    assert (serial / "delay_crosscheck.json").read_text() == (parallel / "delay_crosscheck.json").read_text()
    reports = [_WALL.sub("", (d / "report.md").read_text()) for d in (serial, parallel)]
    assert reports[0] == reports[1]


def test_the_report_shows_every_study_figure_and_only_files_that_exist(both):
    for out in both.values():
        report = (out / "report.md").read_text()
        links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
        assert links and all((out / link).is_file() for link in links)
        overlays = {p.relative_to(out).as_posix() for p in (out / "comparison").glob("comparison_*.png")}
        overlays |= {p.relative_to(out).as_posix() for p in (out / "lambda").glob("sweep_*.png")}
        assert len(overlays) >= 7  # comparison: errors, controls, weights, sliding; sweep: the same (weights
        # when drawn) and the metrics per case
        assert overlays <= set(links)
        assert {"comparison/adaptive/deadzone.png", "comparison/adaptive/delays.png"} <= set(links)


@pytest.mark.parametrize("workers", [1, 2])
def test_no_figure_is_drawn_twice(tmp_path, fmu_dir, monkeypatch, workers):
    """Every figure file is drawn by exactly one call: counted at ``save_figure`` in this
    process, and, with workers, at the jobs this process hands them (one per target)."""
    saved, jobs = Counter(), Counter()
    save_figure = plots.save_figure

    def counting_save(fig, path, formats=style.DEFAULT_FORMATS):
        written = save_figure(fig, path, formats)
        saved.update(written)
        return written

    monkeypatch.setattr(plots, "save_figure", counting_save)
    submit = studies._Workers.submit

    def counting_submit(self, fn, /, *args, **kwargs):
        if fn is plots.plot_run_figure:
            jobs[Path(args[1]) / args[2]] += 1
        elif fn in (plots.plot_overlay, plots.plot_sweep_metrics):
            jobs[Path(args[2] if fn is plots.plot_overlay else args[1])] += 1
        return submit(self, fn, *args, **kwargs)

    monkeypatch.setattr(studies._Workers, "submit", counting_submit)
    out = tmp_path / "paper"
    studies.reproduce(out, stop=0.3, fmu_dir=fmu_dir, crosscheck=False, workers=workers)
    on_disk = _figures_on_disk(out)
    assert saved and max(saved.values()) == 1, [p for p, n in saved.items() if n > 1]
    if workers == 1:
        assert set(saved) == on_disk  # every figure drawn here, once
    else:
        assert jobs and max(jobs.values()) == 1, [p for p, n in jobs.items() if n > 1]
        # the workers drew the rest (run figures, one job per figure, and the overlays), this
        # process the study figures; a job draws nothing only for what PD does not have
        stems, here = {p.with_suffix("") for p in on_disk}, {p.with_suffix("") for p in saved}
        assert stems == here | (set(jobs) & stems) and not here & set(jobs)
        assert {p.relative_to(out).as_posix() for p in set(jobs) - stems} == {"comparison/pd/weights",
                                                                             "comparison/pd/sliding"}


def test_without_workers_nothing_is_started(tmp_path, fmu_dir, monkeypatch):
    import concurrent.futures

    def refuse(*args, **kwargs):
        raise AssertionError("a process pool was started with workers=1")

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", refuse)
    studies.reproduce(tmp_path / "paper", stop=0.2, fmu_dir=fmu_dir, crosscheck=False, workers=1)
    assert (tmp_path / "paper" / "report.md").is_file()


def test_bad_workers_exit_2_in_one_line_before_anything_is_written(tmp_path, fmu_dir):
    proc = _adcosim(tmp_path, "reproduce", "--stop", "0.2", "--out", tmp_path / "paper", "--fmus", fmu_dir,
                    "--workers", "0")
    assert proc.returncode == 2 and "--workers" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "paper").exists()


def test_a_folder_where_a_figure_goes_refuses_reproduce_in_one_line(tmp_path, fmu_dir):
    """A folder where a figure goes: refused in one line as a file that is not adcosim's to
    write (exit 2), the run's other files not reported as done, no temporary file left."""
    out = tmp_path / "paper"
    (out / "comparison" / "adaptive").mkdir(parents=True)
    (out / "comparison" / "adaptive" / "tracking_error.png").mkdir()  # a folder where the figure goes
    proc = _adcosim(tmp_path, "reproduce", "--stop", "0.2", "--out", out, "--fmus", fmu_dir, "--workers", "2",
                    "--no-crosscheck")
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "tracking_error.png: is a folder, not a regular file" in proc.stderr
    assert not (out / "report.md").exists()
    assert not [p for p in out.rglob(".*") if p.name != ".adcosim-files"]  # no temporary file left


def test_interrupt_while_workers_draw_stops_them_and_leaves_no_half_written_file(tmp_path, fmu_dir):
    out = tmp_path / "paper"
    env, tmp = _env(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "orchestration", "reproduce", "--stop", "2", "--out", str(out),
                             "--fmus", str(fmu_dir), "--workers", "2", "--format", "png,svg,pdf"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 120
    while time.monotonic() < end and not list((out / "comparison").glob("*/tracking_error.png")):
        time.sleep(0.01)  # the workers have begun drawing the comparison's figures
    assert proc.poll() is None, proc.communicate()
    children = _children(proc.pid)
    assert len(children) >= 2  # the drawing workers
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert len(stderr.strip().splitlines()) == 1 and "interrupted" in stderr and "Traceback" not in stderr, stderr
    assert not [p for p in out.rglob(".*") if p.name != ".adcosim-files"]  # no half-written figure
    assert not (out / "report.md").exists()
    # the figures queued behind the one drawn were not drawn: the comparison's overlays come last
    assert not list((out / "comparison").glob("comparison_*"))
    assert not [pid for pid in children if Path(f"/proc/{pid}").exists() and _state(pid) != "Z"]
    assert list(tmp.iterdir()) == []


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"
