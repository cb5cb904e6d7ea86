"""A study: many cases of one scenario, run anywhere, recorded as a table, resumable.

A study is a scenario, fixed overrides and a list of planned cases (:class:`PlannedCase`:
a run number, a controller, the varied parameters as in ``--set``). :func:`run_study`
validates every case, runs the pending ones (:func:`orchestration.studies.parallel.execute`: this
process, worker processes, or a Dask cluster) and writes, into the output folder:

``runs.csv``
    One row per case: ``run``, ``controller``, ``status`` (``ok``/``failed``/``diverged``/``terminated``),
    ``reason``, ``fail_time`` [s], one column per varied parameter (named as in ``--set``),
    the metrics ``<channel>.<metric>`` per channel of the loop (``joint1.rms_e``, ``y3.rms_e``;
    :data:`orchestration.studies.parallel.METRIC_NAMES`) and
    ``wall_s``. Rows are appended as cases finish (an interrupted study keeps them), and the
    file is rewritten in plan order at the end. Floats are written with ``repr``: exact.
``summary.json``
    Per controller: cases, counts per status, success rate, median and 95th percentile of
    every metric over the ``ok`` cases, with the metric's unit from the model descriptions.
``study.json``, ``scenario.toml``, ``scenario.resolved.json``, ``command.txt``
    The study's definition, the scenario file as read, the validated scenario with the
    fixed overrides, and the command line.
``cases/run<k>-<controller>/``
    ``results.csv``, ``metrics.json``, ``scenario.toml`` and ``run.json`` of each case
    (:func:`orchestration.studies.shared.export_run`: with its provenance), only with ``keep_traces``.
figures
    :func:`study_figures` in the ``--format`` formats (distribution of max|e| per controller, max|e| against each
    varied parameter, success rate).

Resume: with ``resume=True`` the rows already in ``runs.csv`` are kept and their cases are
not run again; a case is known by its controller and its resolved parameter values (a value
repeated in a sweep is a separate case: the k-th occurrence of a key matches the k-th row).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import shlex
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..outputs import folder
from ..outputs.progress import StudyProgress
from ..reporting import plots
from ..errors import ScenarioError
from .parallel import CaseOutcome, CaseSpec, STATUSES, execute, metric_columns, metric_units
from ..reporting.provenance import RUN_FILE, SCENARIO_FILE, write_scenario
from ..outputs.results import SimulationResult, atomic_write_text, json_safe
from ..scenario.load import CONTROLLERS, Scenario, load_scenario, scenario_path, with_parameters
from ..standalone.build import select_fmus
from .shared import check_output_dir, export_run, figure_formats

__all__ = ["study_fmus", "PlannedCase", "Study", "StudyOutcome", "StudyProgress", "run_study", "read_runs",
           "summarize", "study_figures", "study_figure_names", "study_file_names", "STUDY_FIGURES", "controller_name"]

_HEAD = ("run", "controller", "status", "reason", "fail_time")


@dataclass(frozen=True)
class PlannedCase:
    """One case of a study before validation.

    Parameters
    ----------
    run : int
        Case number (a Monte Carlo sample number is shared by the controllers).
    controller : str or None
        ``adaptive``/``pd``/``neural``; None keeps the scenario's own controller.
    params : tuple of (str, str)
        ``(key as in --set, value text)``; the overrides are ``key=value``.
    """

    run: int
    controller: str | None
    params: tuple[tuple[str, str], ...] = ()


@dataclass
class Study:
    """What to run: scenario, fixed overrides, planned cases and their parameter columns.

    ``strict``: an invalid case is a usage error before anything runs (a sweep's values);
    otherwise it is a ``failed`` row (a Monte Carlo sample out of a parameter's range).
    ``definition``: extra facts for ``study.json`` (distributions, seed, ...).
    """

    scenario: str
    fixed: tuple[str, ...]
    cases: list[PlannedCase]
    columns: tuple[str, ...]
    kind: str = "study"
    strict: bool = True
    definition: dict = field(default_factory=dict)


@dataclass
class StudyOutcome:
    """A finished study: the rows (plan order), summary, files, and optional results."""

    out_dir: Path
    rows: list[dict[str, str]]
    summary: dict
    files: list[Path]
    results: dict[tuple[int, str], SimulationResult]
    resumed: int
    ran: int
    scenarios: dict[tuple[int, str], Scenario] = field(default_factory=dict)
    """(run, controller) -> the validated scenario of each case run in this session."""
    finished: dict[tuple[int, str], str] = field(default_factory=dict)
    """(run, controller) -> when that case ended (ISO 8601, UTC)."""
    channels: tuple = ()
    """The loop's channels (:class:`orchestration.outputs.channels.Channel`): the columns of the table."""

    @property
    def counts(self) -> dict[str, int]:
        """Cases per status over the whole study."""
        counts = Counter(row["status"] for row in self.rows)
        return {s: counts.get(s, 0) for s in STATUSES}

    def line(self) -> str:
        """``12 cases: 10 ok, 1 failed, 1 diverged (3 resumed)``."""
        c = self.counts
        text = f"{len(self.rows)} cases: {c['ok']} ok, {c['failed']} failed, {c['diverged']} diverged"
        text += f", {c['terminated']} terminated" if c["terminated"] else ""
        return text + (f" ({self.resumed} resumed from runs.csv)" if self.resumed else "")


def controller_name(scenario: Scenario) -> str:
    """``adaptive``/``pd``/``neural`` for the scenario's controller, shaped ones included
    (``AdaptiveController_m3_n2`` is ``adaptive``); "" if there is not exactly one."""
    names = {v: k for k, v in CONTROLLERS.items()}
    found = [names.get(re.sub(r"_m\d+_n\d+(_l[\dx]+)?$", "", c.model_identifier)) for c in scenario.components]
    found = [name for name in found if name]
    if len(found) != 1:
        return ""
    return found[0]


def _text(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _key(controller: str, params) -> tuple:
    return (controller, tuple((k, str(v)) for k, v in params))


# -- progress ----------------------------------------------------------------------------

# -- the table ---------------------------------------------------------------------------

def _header(columns: Sequence[str], channels: Sequence) -> list[str]:
    return [*_HEAD, *columns, *metric_columns(channels), "wall_s"]


def _row(outcome: CaseOutcome) -> dict[str, str]:
    row = {"run": str(outcome.run), "controller": outcome.controller, "status": outcome.status,
           "reason": outcome.reason, "fail_time": _text(outcome.fail_time)}
    row.update({k: str(v) for k, v in outcome.params})
    row.update({k: _text(v) for k, v in outcome.metrics.items()})  # the header picks the metric columns
    row["wall_s"] = _text(round(outcome.timings.get("total_s", 0.0), 4))
    return row


def _csv_text(header, rows) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=header, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: row.get(k, "") for k in header})
    return buffer.getvalue()


def read_runs(path) -> tuple[list[str], list[dict[str, str]]]:
    """Header and complete rows of a ``runs.csv`` (an unfinished last line is dropped)."""
    text = Path(path).read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.DictReader(io.StringIO(text))
    header = list(reader.fieldnames or [])
    rows = [row for row in reader if None not in row and all(v is not None for v in row.values())]
    return header, rows


def median_and_p95(values: Sequence[float]) -> tuple[float, float]:
    """``(numpy.median(values), numpy.percentile(values, 95))``, the same numbers bit for bit
    (numpy's linear interpolation between the order statistics), without the arrays: numpy's
    pair imports ``numpy.ma`` (8 ms of a study's end) and sorts twice. Where a value is not
    finite or is -0.0 (whose place among equal zeros is numpy's sort's), numpy's own."""
    if not all(math.isfinite(v) and (v != 0.0 or math.copysign(1.0, v) > 0) for v in values):
        return float(np.median(values)), float(np.percentile(values, 95))
    a, n = sorted(values), len(values)
    median = a[n // 2] if n % 2 else (a[n // 2 - 1] + a[n // 2]) / 2
    at = (n - 1) * 0.95  # numpy's virtual index of the 95th percentile
    if at >= n - 1:
        return median, a[-1]
    low = math.floor(at)
    t, x, y = at - low, a[low], a[low + 1]
    return median, (y - (y - x) * (1 - t)) if t >= 0.5 else (x + (y - x) * t)


def summarize(rows: Sequence[dict[str, str]], controllers: Sequence[str], channels: Sequence) -> dict:
    """Per controller: cases, status counts, success rate, median and p95 of every metric.

    Metrics are over the ``ok`` cases, one per channel of ``channels`` (the loop's, see
    :class:`orchestration.outputs.channels.Channel`), each with its ``unit`` ("" where the
    model descriptions declare none); the success rate is ``ok / cases``.
    """
    summary = {}
    units = metric_units(channels)
    for controller in controllers:
        mine = [r for r in rows if r["controller"] == controller]
        counts = Counter(r["status"] for r in mine)
        ok = [r for r in mine if r["status"] == "ok"]
        metrics = {}
        for column in metric_columns(channels):
            values = [float(r[column]) for r in ok if r.get(column, "") != ""]
            if values:
                median, p95 = median_and_p95(values)
                metrics[column] = {"median": median, "p95": p95, "min": min(values), "max": max(values),
                                   "unit": units[column]}
        summary[controller] = {
            "cases": len(mine),
            **{s: counts.get(s, 0) for s in STATUSES},
            "success_rate": (len(ok) / len(mine)) if mine else None,
            "metrics": metrics,
        }
    return summary


STUDY_FIGURES = ("study_max_e", "study_success")
"""File stems of a study's figures, besides ``study_max_e_vs_<parameter>`` per varied parameter."""


def study_figures(rows, columns, controllers, out_dir, formats=("png",), channels=()) -> list[Path]:
    """The figures of a study, in each of ``formats`` (drawn by :mod:`orchestration.reporting.plots`).

    ``study_max_e``: distribution of max |e| over the final window per controller (box
    plots, a panel per channel of ``channels``); ``study_max_e_vs_<parameter>``: max |e| against each varied
    parameter; ``study_success``: success rate per controller, with the counts.
    """

    out_dir = Path(out_dir)
    rank = {c: k for k, c in enumerate(controllers)}
    rows = sorted(rows, key=lambda r: rank.get(r["controller"], len(rank)))
    files = plots.plot_mc_distribution(rows, out_dir / "study_max_e", formats, channels=channels,
                                       title="max |e| over the final window, per controller (ok cases)")
    for column in columns:
        # the stem keeps its dots (plant.m2): the suffix given here is replaced per format
        files += plots.plot_mc_against(rows, column, out_dir / f"study_max_e_vs_{_safe(column)}.png", formats,
                                       channels=channels, title=f"max |e| over the final window against {column}")
    files += plots.plot_mc_success(rows, out_dir / "study_success", formats, title="cases that finished (ok)")
    return files


def study_figure_names(columns, formats) -> list[str]:
    """The file names :func:`study_figures` writes for a study varying ``columns``, in ``formats``
    (for the folder check before anything runs)."""
    stems = [STUDY_FIGURES[0], *(f"study_max_e_vs_{_safe(column)}" for column in columns), *STUDY_FIGURES[1:]]
    return [f"{stem}.{fmt}" for stem in stems for fmt in formats]


def _safe(column: str) -> str:
    """A varied parameter as part of a file name (``plant.m2`` keeps its dot)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", column)


# -- running -----------------------------------------------------------------------------

def _definition(study: Study, source: Path) -> dict:
    return {"kind": study.kind, "scenario": str(source), "fixed": list(study.fixed),
            "columns": list(study.columns), **study.definition}


def _check_resume(out_dir: Path, definition: dict, header: list[str], expected: list[str]) -> None:
    path = out_dir / "study.json"
    if path.is_file():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            old = {}
        # more samples (plain sampling draws a prefix-stable sequence) or more controllers
        # extend a study; anything else makes it another study
        free = {"samples", "controllers"} - ({"samples"} if definition.get("lhs") else set())
        for key in sorted(set(old) | set(definition)):
            if key not in free and old.get(key) != definition.get(key):
                raise ScenarioError("--resume", str(out_dir), f"holds a different study ({key}: "
                                    f"{old.get(key)!r} there, {definition.get(key)!r} now); "
                                    "use another --out or drop --resume")
    if header != expected:
        raise ScenarioError("--resume", str(out_dir / "runs.csv"), "has other columns than this study; "
                            "use another --out or drop --resume")


def study_fmus(study: Study, fmu_dir):
    """The FMUs of ``study`` (:func:`orchestration.standalone.build.select_fmus`), put into
    ``fmu_dir`` only once the study's scenario, with its fixed overrides and each of its
    controllers, loads from the fresh builds: a refused study builds nothing.

    Raises
    ------
    ScenarioError
        The scenario does not validate (nothing built).
    """
    def check(staged):
        check_study_keys(study, staged)

    return select_fmus(fmu_dir, check=check)


_STRUCTURAL = ("unknown", "type mismatch", "no connection", "expected ")
"""How the loader's messages about a key (not about a value's range) begin."""


def check_study_keys(study: Study, fmus, base: Scenario | None = None) -> None:
    """Refuse a study whose keys do not fit every controller it runs, before anything runs:
    the scenario loads with the fixed overrides and each controller, and with each
    controller's first case, whose refusal is about a key (an unknown instance or
    parameter, a type) rather than a value out of range (that case is then ``invalid``).
    ``base``: the scenario loaded with the fixed overrides, which a controller's loads derive
    from where they can (:func:`_derived`).

    Raises
    ------
    ScenarioError
        Naming the option (``--set``, ``--vary``), the key and the controller.
    """
    controllers = list(dict.fromkeys(case.controller for case in study.cases)) or [None]
    option = "--vary" if study.kind == "montecarlo" else "--set"
    for controller in controllers:
        with_controller = f" (with the {controller} controller)" if controller and len(controllers) > 1 else ""
        own = _derives(base, controller)
        try:
            if not own:
                load_scenario(study.scenario, overrides=list(study.fixed), controller=controller, fmus=fmus)
        except ScenarioError as exc:
            raise ScenarioError(exc.source, exc.key, exc.problem + with_controller) from None
        first = next((case for case in study.cases if case.controller == controller and case.params), None)
        if first is None:
            continue
        try:
            _derived(study, base if own else None, first, fmus)
        except ScenarioError as exc:
            if exc.problem.startswith(_STRUCTURAL):
                raise ScenarioError(option, exc.key, exc.problem + with_controller) from None


def run_study(study: Study, *, out_dir, fmus, workers: int | None = 1, scheduler: str | None = None,
              resume: bool = False, keep_traces: bool = False, want_results: bool = False,
              diverge_above: float = 10.0, plot=True, command: Sequence[str] | None = None,
              progress: StudyProgress | bool | None = None,
              on_outcome: Callable[[CaseOutcome], None] | None = None) -> StudyOutcome:
    """Validate, run and record a study (see the module docstring for the files).

    Parameters
    ----------
    study : Study
    out_dir : path-like
        Output folder (created).
    fmus : mapping
        Model identifier -> ``.fmu`` path (:func:`orchestration.build.ensure_fmus`).
    workers, scheduler
        Where the cases run (:func:`orchestration.studies.parallel.execute`).
    resume : bool
        Keep the rows of an existing ``runs.csv`` and run only the missing cases.
    keep_traces : bool
        Write ``cases/run<k>-<controller>/results.csv`` and ``metrics.json`` per case.
    want_results : bool
        Keep every finished case's :class:`SimulationResult` in memory (for overlays).
    diverge_above : float
        Bound on ``|e|`` [rad] above which a finished case counts as ``diverged``.
    plot : bool or sequence of str
        Draw the study's figures: True for PNG, or the formats (``--format``).
    command : sequence of str, optional
        The command line, saved to ``command.txt``.
    progress : StudyProgress or bool, optional
        True: a bar on stderr when it is a terminal.

    Raises
    ------
    ScenarioError
        A fixed override or (``strict`` studies) a case does not validate, ``--resume``
        meets a different study, or a file adcosim did not write is under a name the study
        would write (its files and figures, with ``keep_traces`` each case's folder); nothing
        is run or written then.
    """

    formats = figure_formats(plot)
    out_dir = check_output_dir(out_dir)
    resumed_table = resume and (out_dir / "runs.csv").is_file()  # adopted, edited or not, once all checks passed
    folder.check_names(out_dir, [*study_file_names(out_dir, resume), *study_figure_names(study.columns, formats)])
    base = load_scenario(study.scenario, overrides=list(study.fixed), fmus=fmus)
    definition = _definition(study, scenario_path(study.scenario))
    header = _header(study.columns, base.channels)
    done = _resumed_rows(out_dir, definition, header) if resume else []
    default_controller = controller_name(base)
    pending, order = _plan(study, default_controller, done)
    if keep_traces:  # each case's folder too, before anything runs
        _check_trace_folders(out_dir, pending, default_controller)
    specs = _case_specs(study, pending, default_controller, fmus,
                        want_result=keep_traces or want_results, diverge_above=diverge_above, base=base)
    if resumed_table:  # only now, every check passed: the table asked to be resumed is the study's
        folder.adopt(out_dir, ["runs.csv"])
    files = _write_inputs(out_dir, definition, base, command, resume, header, done)

    if progress is True or progress is None or isinstance(progress, str):  # a str: the bar's label
        progress = StudyProgress(len(study.cases), len(study.cases) - len(pending), enabled=None if progress else False,
                                 label=progress if isinstance(progress, str) else "study")
    scenarios = {(spec.run, spec.controller): spec.scenario for spec in specs if spec.scenario is not None}
    overrides = {(spec.run, spec.controller): list(study.fixed) + [f"{k}={v}" for k, v in spec.params]
                 for spec in specs}
    new_rows, results, finished = _run_cases(
        specs, out_dir, header, workers=workers, scheduler=scheduler, keep_traces=keep_traces,
        want_results=want_results, scenarios=scenarios, overrides=overrides,
        on_outcome=on_outcome, progress=progress)

    rows = _plan_order(done + new_rows, order)
    files.append(atomic_write_text(out_dir / "runs.csv", _csv_text(header, rows)))
    controllers = list(dict.fromkeys(c for _, c in order))
    summary = summarize(rows, controllers, base.channels)
    files.append(atomic_write_text(out_dir / "summary.json", json.dumps(json_safe(summary), indent=2) + "\n"))
    finished_before = resume and not new_rows and all(
        (out_dir / f"study_success.{fmt}").is_file() for fmt in formats)
    if formats and rows and not finished_before:  # a finished study resumed returns at once
        files += study_figures(rows, study.columns, controllers, out_dir, formats, base.channels)
    return StudyOutcome(out_dir, rows, summary, files, results, resumed=len(done), ran=len(new_rows),
                        scenarios=scenarios, finished=finished, channels=base.channels)


TRACE_FILES = ("results.csv", "metrics.json", SCENARIO_FILE, RUN_FILE)
"""The files :func:`orchestration.studies.shared.export_run` writes into a case's folder (``keep_traces``, no figures)."""


def study_file_names(out_dir: Path, resume: bool) -> list[str]:
    """The files of :data:`STUDY_FILES` a study writes into ``out_dir``, for the folder check: with
    ``resume``, an existing ``runs.csv`` is not asked about (it is taken over once every check
    passed)."""
    resumed_table = resume and (Path(out_dir) / "runs.csv").is_file()
    return [n for n in STUDY_FILES if not (resumed_table and n == "runs.csv")]


def _check_trace_folders(out_dir: Path, pending, default_controller: str) -> None:
    """Refuse, before anything runs, a case folder ``cases/run<k>-<controller>/`` (``keep_traces``)
    holding files adcosim did not write under the names a case's traces take."""
    for case in pending:
        case_dir = check_output_dir(out_dir / "cases" / f"run{case.run}-{case.controller or default_controller}")
        folder.check_names(case_dir, TRACE_FILES)


STUDY_FILES = ("study.json", "scenario.toml", "scenario.resolved.json", "command.txt", "runs.csv", "summary.json",
               "run.json")
"""The files every study writes into its folder (besides its figures and case folders)."""


def _resumed_rows(out_dir: Path, definition: dict, header) -> list[dict[str, str]]:
    """The rows of an existing ``runs.csv`` of the same study (none if there is no table)."""
    runs_path = out_dir / "runs.csv"
    if not runs_path.is_file():
        return []
    old_header, done = read_runs(runs_path)
    _check_resume(out_dir, definition, old_header, header)
    return done


def _plan(study: Study, default_controller: str, done) -> tuple[list[PlannedCase], dict[tuple, int]]:
    """The cases still to run (those without a row in ``done``), and each (run, controller)'s
    position in the plan."""
    available = Counter(_key(r["controller"], [(c, r[c]) for c in study.columns]) for r in done)
    pending: list[PlannedCase] = []
    order: dict[tuple, int] = {}
    for case in study.cases:
        controller = case.controller or default_controller
        key = _key(controller, case.params)
        order.setdefault((case.run, controller), len(order))
        if available[key] > 0:
            available[key] -= 1
        else:
            pending.append(case)
    return pending, order


def _case_specs(study: Study, pending, default_controller: str, fmus, *, want_result: bool,
                diverge_above: float, base: Scenario | None = None) -> list[CaseSpec]:
    """One :class:`CaseSpec` per pending case; a case that does not validate is recorded as
    ``invalid`` (or raises, for ``strict`` studies); a study's keys are checked first
    (:func:`check_study_keys`). A case that only sets component parameters of ``base`` (the
    scenario with the fixed overrides) is derived from it
    (:func:`orchestration.scenario.load.with_parameters`: the file is not read again)."""
    if not study.strict:  # a strict study's every case is loaded below anyway
        check_study_keys(study, fmus, base)
    specs = []
    for case in pending:
        controller = case.controller or default_controller
        try:
            scenario = _derived(study, base if _derives(base, case.controller) else None, case, fmus)
            invalid = ""
        except ScenarioError as exc:
            if study.strict:
                raise
            scenario, invalid = None, f"invalid: {exc}"
        specs.append(CaseSpec(case.run, controller, tuple(case.params), scenario, invalid,
                              want_result=want_result, diverge_above=diverge_above))
    return specs


def _derives(base: Scenario | None, controller: str | None) -> bool:
    """Whether a case with ``controller`` is ``base`` with other parameters: its controller is the
    file's (swapping to the same FMU keeps the file's)."""
    return base is not None and (controller is None or any(
        c.fmu == CONTROLLERS.get(controller) for c in base.components))


def _derived(study: Study, base: Scenario | None, case, fmus) -> Scenario:
    """The scenario of ``case``: ``base`` with its parameters where that is all it changes
    (:func:`orchestration.scenario.load.with_parameters`), else loaded from the file."""
    params = [f"{k}={v}" for k, v in case.params]
    return base is not None and with_parameters(base, params) or \
        load_scenario(study.scenario, overrides=list(study.fixed) + params, controller=case.controller, fmus=fmus)


def _write_inputs(out_dir: Path, definition: dict, base, command, resume: bool, header, done) -> list[Path]:
    """``study.json``, the resolved scenario, ``command.txt`` and the table so far."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files = [atomic_write_text(out_dir / "study.json", json.dumps(json_safe(definition), indent=2) + "\n")]
    if not (out_dir / "scenario.toml").exists() or not resume:  # the resolved scenario, re-runnable
        write_scenario(base, out_dir)
    files.append(out_dir / "scenario.toml")
    files.append(atomic_write_text(out_dir / "scenario.resolved.json",
                                   json.dumps(json_safe(asdict(base)), indent=2, default=str) + "\n"))
    if command is not None:
        files.append(atomic_write_text(out_dir / "command.txt", shlex.join(list(command)) + "\n"))
    # the table so far (drops an unfinished line of an interrupted run), then append
    atomic_write_text(out_dir / "runs.csv", _csv_text(header, done))
    return files


def _run_cases(specs, out_dir: Path, header, *, workers, scheduler, keep_traces: bool,
               want_results: bool, scenarios, overrides, on_outcome, progress):
    """Run the cases, appending each row to ``runs.csv`` as it finishes.

    Returns the new rows, the kept results and each case's finishing time (UTC).
    """
    results: dict[tuple[int, str], SimulationResult] = {}
    finished: dict[tuple[int, str], str] = {}
    new_rows = []
    folder.appending(out_dir / "runs.csv")
    with os.fdopen(folder.open_file(out_dir / "runs.csv", os.O_WRONLY | os.O_APPEND), "a", encoding="utf-8",
                   newline="") as table, \
            contextlib.closing(execute(specs, workers=workers, scheduler=scheduler)) as outcomes:
        # closing: an interrupt stops the workers at once (the rows written so far stay)
        writer = csv.DictWriter(table, fieldnames=header, lineterminator="\n", extrasaction="ignore")
        for outcome in outcomes:
            row = _row(outcome)
            writer.writerow({k: row.get(k, "") for k in header})
            table.flush()
            new_rows.append(row)
            key = (outcome.run, outcome.controller)
            finished[key] = outcome.finished_utc
            if outcome.result is not None:
                if keep_traces:  # results, metrics and the case's provenance (scenario.toml, run.json)
                    export_run(outcome.result, out_dir / "cases" / f"run{outcome.run}-{outcome.controller}",
                            f"run {outcome.run} / {outcome.controller}", False, scenarios.get(key),
                            overrides.get(key, ()), outcome.finished_utc or None)
                if want_results:
                    results[key] = outcome.result
                outcome.result = None if not want_results else outcome.result
            if on_outcome is not None:
                on_outcome(outcome)
            if progress:
                progress.update(outcome)
    folder.record(out_dir / "runs.csv")
    if progress:
        progress.close()
    return new_rows, results, finished


def _plan_order(rows, order) -> list[dict[str, str]]:
    def position(row):
        try:
            return order.get((int(row["run"]), row["controller"]), math.inf), int(row["run"])
        except ValueError:
            return math.inf, 0
    return sorted(rows, key=position)
