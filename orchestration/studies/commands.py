"""The studies behind the CLI: one run, a controller comparison, a parameter sweep, the paper.

Each function is a plain library call that the CLI wraps (:mod:`orchestration.cli`); they
load and validate scenarios (:mod:`orchestration.scenario.load`), co-simulate them
(:mod:`orchestration.hosts.execution`), export results (:mod:`orchestration.outputs.results`) and draw the
figures (:mod:`orchestration.reporting.plots`). Nothing is written for a run that fails: files are
written only after a simulation completed, each one atomically. ``compare`` and ``sweep``
run their cases as a study (:mod:`orchestration.studies.engine`: worker processes or a Dask cluster,
``runs.csv`` with a row per case, failures included, ``--resume``).
"""

from __future__ import annotations

import itertools
import json
import sys
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from fmu_src.models import CONTROLLERS, ELEMENT_MODELS

from ..cosim import fmi

from ..outputs import folder
from ..reporting import plots, provenance, style
from ..outputs import progress as figure_progress
from ..errors import ScenarioError
from ..hosts.execution import run as cosimulate
from ..reporting.report import paper_claims, write_report
from ..outputs.results import SimulationResult, atomic_write_text, json_safe
from ..scenario.load import controllers_for
from .engine import PlannedCase, Study, run_study, study_fmus
from .shared import CONTROLLER_LABELS, check_output_dir, export_run, figure_formats, load
from .workers import default_workers, run_job, terminate, worker_pool
from .engine import study_figure_names, study_file_names
from .runner import clear_run_files, run_file_names

__all__ = [
    "HOSTS", "PAPER_LAMBDAS", "RunOutput", "run_one",
    "compare", "parse_sweep", "sweep", "delay_crosscheck", "reproduce",
]

PAPER_LAMBDAS = ((10.0, 5.0), (5.0, 2.5), (2.5, 1.25))
"""The λ cases of the paper's parameter study (docs/MODEL.md §4)."""

Progress = Callable[[str], Callable[[int, int], None] | None]
"""Factory: label -> progress callback ``(k, n)`` for that run (or None)."""


@dataclass
class RunOutput:
    """A finished run: its label, result, and the files written for it."""

    label: str
    result: SimulationResult
    files: list[Path]

    def print_summary(self, out_dir, verbose: bool = False) -> None:
        """What ``adcosim run`` prints: the metrics per channel (``verbose``: the files), the wall time."""
        figure_progress.print_metrics(self.label, self.result.metrics())
        _print_files(self.files, verbose)
        print(f"{figure_progress.wall_time_text(self.result.wall_time)}; wrote {len(self.files)} files to {out_dir}")


def _print_files(files, verbose: bool) -> None:
    if verbose:
        for path in files:
            print(f"  {path}")


HOSTS = ("adcosim", "libcosim")
"""Who co-simulates a run: adcosim's own master, or libcosim (``hosts`` extra)."""


def _host_runner(host):
    if host == "adcosim":
        return cosimulate
    if host == "libcosim":
        try:
            import libcosimpy  # noqa: F401
        except ImportError:
            raise ScenarioError("--host", "libcosim", "needs libcosimpy: pip install 'adcosim[hosts]'") from None
        from ..hosts.libcosim import run_libcosim

        return lambda scenario, progress=None: run_libcosim(scenario)
    raise ScenarioError("--host", str(host), f"allowed: {', '.join(HOSTS)}")


def run_one(name_or_path="paper", *, controller=None, overrides: Sequence[str] = (), out_dir=None,
            fmu_dir="build/fmus", plot=True, progress: Progress | None = None, host="adcosim") -> RunOutput:
    """Co-simulate one scenario and export ``results.csv``, ``metrics.json`` and figures.

    Parameters
    ----------
    name_or_path : str or Path
        Built-in scenario name or TOML file.
    controller : {"adaptive", "pd", "neural"}, optional
        Swap the scenario's controller.
    overrides : sequence of str
        ``instance.param=value`` (including ``simulation.stop=...``).
    out_dir : path-like, optional
        Where to write; nothing is written when None.
    fmu_dir : path-like
        Directory of the built FMUs (built there if missing or stale).
    plot : bool
        Also write the PNG figures.
    progress : callable, optional
        Progress factory, see :data:`Progress`.
    host : {"adcosim", "libcosim"}
        Who co-simulates: our master (Gauss-Seidel or Jacobi, as the scenario says) or
        libcosim's fixed-step master (scenarios without connection elements; its results hold
        the outputs at ``t_0 .. t_N``).
    """
    runner = _host_runner(host)
    scenario = load(name_or_path, controller=controller, overrides=overrides, fmu_dir=fmu_dir)
    if out_dir is not None:
        check_output_dir(out_dir)
    label = scenario.name if controller is None else f"{scenario.name} / {CONTROLLER_LABELS[controller]}"
    if host != "adcosim":
        label += f" ({host})"
    result = runner(scenario, progress=progress(label) if progress else None)
    if out_dir is not None:
        clear_run_files(Path(out_dir), keep=[scenario.source])  # nothing stale: only this run's files
    files = export_run(result, Path(out_dir), label, plot, scenario, overrides) if out_dir is not None else []
    return RunOutput(label, result, files)


OVERLAY_CAPTIONS = {
    "tracking_error": "tracking errors",
    "control": "controller outputs",
    "weights": "adaptive weights",
    "sliding": "sliding variables",
}
"""Overlay figure -> caption in the report."""


def _embeddable(paths: list[Path]) -> Path:
    """The file a markdown report shows: PNG, else SVG, else the first (a PDF is linked)."""
    for suffix in (".png", ".svg"):
        for p in paths:
            if p.suffix == suffix:
                return p
    return paths[0]


def _overlays(results: dict[str, SimulationResult], out_dir: Path, prefix: str, title: str,
              plot=True, pool=None) -> list[tuple[str, Path]]:
    """The overlay figures of a study, as (caption, figure) for the report; with a ``pool``,
    (caption, future of the files) to pass through :func:`_figures` later."""
    pending = []
    formats = figure_formats(plot)
    for figure, caption in OVERLAY_CAPTIONS.items():
        args = (results, figure, out_dir / f"{prefix}_{figure}")
        kwargs = dict(title=f"{title}: {caption}", formats=formats)
        pending.append((f"{title}: {caption}", pool.submit(plots.plot_overlay, *args, **kwargs) if pool is not None
                        else plots.plot_overlay(*args, **kwargs)))
    return pending if pool is not None else _figures(pending)


def _figures(pending) -> list[tuple[str, Path]]:
    """(caption, file shown in the report) of the figures drawn, from (caption, files or a
    future of them); a figure with nothing to draw has no entry."""
    figures = []
    for caption, paths in pending:
        paths = _resolved([paths])
        if paths:
            figures.append((caption, _embeddable(paths)))
    return figures


def _resolved(files) -> list[Path]:
    """``files`` with every future of a list of files (a figure drawn by a worker) replaced
    by that list, in order: waits for the drawing, raises its error."""
    out = []
    for item in files:
        if isinstance(item, Future):
            out += item.result()
        elif isinstance(item, list):
            out += item
        else:
            out.append(item)
    return out


def _write_metrics(metrics: dict, path: Path) -> Path:
    return atomic_write_text(path, json.dumps(json_safe(metrics), indent=2) + "\n")


class StudyRuns(dict):
    """Label -> :class:`RunOutput` of the cases that finished, plus the whole study.

    ``failures``: label -> reason of the cases that failed or diverged; ``study``: the
    :class:`orchestration.studies.engine.StudyOutcome` (rows of ``runs.csv``, summary).
    """

    failures: dict
    study: object

    def print_summary(self, out_dir, verbose: bool = False) -> None:
        """What ``compare`` and ``sweep`` print: the metrics of each finished run (``verbose``:
        its files too), the failures, the study line with the wall time."""
        for label, run in self.items():
            figure_progress.print_metrics(label, run.result.metrics())
            _print_files(run.files, verbose)
        for label, reason in self.failures.items():
            print(f"{label:<28} FAILED: {reason}")
        print(f"{self.study.line()}; {figure_progress.wall_time_text()}; wrote {out_dir}")


def compare_controllers(name_or_path, text: str | None = None) -> list[str]:
    """The controllers of ``compare``: ``text`` (``--controllers``, comma-separated), else what
    the scenario's controller can be (:func:`orchestration.scenario.load.controllers_for`)."""
    controllers = (list(controllers_for(name_or_path)) if text is None
                   else [c.strip() for c in text.split(",") if c.strip()])
    unknown = [c for c in controllers if c not in CONTROLLER_LABELS]
    if unknown or not controllers:
        raise ScenarioError("--controllers", "", f"unknown controller(s) {unknown}; allowed: {', '.join(CONTROLLER_LABELS)}")
    return controllers


def compare(name_or_path="paper", *, out_dir, controllers=tuple(CONTROLLER_LABELS), overrides: Sequence[str] = (),
            fmu_dir="build/fmus", plot=True, progress: Progress | None = None, workers: int | None = 1,
            scheduler: str | None = None, command: Sequence[str] | None = None, study_progress=False, pool=None):
    """Run the scenario with each controller and overlay the results.

    Writes ``<out_dir>/<controller>/`` per finished run, ``comparison_*.png`` overlays of
    the runs that finished, a combined ``metrics.json`` (a failed controller has its
    ``status`` and ``reason`` there) and the study table ``runs.csv``/``summary.json``. Every
    folder it writes is checked (:func:`_check_study_folders`) and all scenarios are validated
    before the first run starts; a controller that fails does not stop the others. ``workers``/``scheduler`` as in :func:`sweep`; ``study_progress``: one
    bar for the study on a terminal (``progress``, per run, is no longer drawn). ``pool``
    (:func:`reproduce`'s drawing workers): the figures are drawn there, the runs' ``files``
    and the figures returned hold futures until :func:`_resolved`/:func:`_figures`.

    Returns
    -------
    (StudyRuns of label -> RunOutput, list of (caption, figure path))
    """
    out_dir = Path(out_dir)
    started = provenance.utc_now()
    _check_study_folders(out_dir, controllers, _study_figure_names("comparison", figure_formats(plot)))
    study = Study(str(name_or_path), tuple(overrides), [PlannedCase(0, c) for c in controllers], (),
                  kind="compare")
    outcome = run_study(study, out_dir=out_dir, fmus=study_fmus(study, fmu_dir), workers=workers, scheduler=scheduler,
                        want_results=True, plot=False, command=command, progress=study_progress)
    runs, metrics = _collect_runs(outcome, [
        (row, CONTROLLER_LABELS.get(row["controller"], row["controller"]), out_dir / row["controller"], overrides)
        for row in outcome.rows], plot, fail_time=True, pool=pool)
    results = {label: run.result for label, run in runs.items()}
    figures = _overlays(results, out_dir, "comparison", "Controller comparison", plot, pool) if plot and results else []
    _write_metrics(metrics, out_dir / "metrics.json")
    provenance.write_run_json(out_dir, provenance.study_record(
        overrides=overrides, start_utc=started, command=command, study="compare", scenario=str(name_or_path),
        runs={CONTROLLER_LABELS.get(row["controller"], row["controller"]): row["controller"] for row in outcome.rows},
        failures=dict(runs.failures)))
    return runs, figures


def parse_sweep(settings: Sequence[str], grid: bool = False) -> list[list[str]]:
    """Expand ``--set`` values with commas into the list of override sets of a sweep.

    ``controller.lambda1=10,5,2.5`` is a sweep axis, ``simulation.stop=5`` a fixed override;
    a quoted value is never split. Axes are zipped (equal lengths required) unless ``grid``,
    which takes their Cartesian product.

    Raises
    ------
    ScenarioError
        No axis, or axes of different lengths without ``grid``.
    """
    fixed, axes = [], []
    for text in settings:
        key, sep, value = text.partition("=")
        stripped = value.strip()
        if not sep or "," not in stripped or stripped[:1] in ("'", '"'):
            fixed.append(text)
            continue
        values = [v.strip() for v in stripped.split(",")]
        if any(not v for v in values):
            raise ScenarioError("--set", text, "empty value in the list (expected e.g. controller.lambda1=10,5,2.5)")
        axes.append([f"{key.strip()}={v}" for v in values])
    if not axes:
        raise ScenarioError("--set", "", "a sweep needs at least one --set key=v1,v2,... with several values")
    if grid:
        combos = itertools.product(*axes)
    else:
        lengths = {len(a) for a in axes}
        if len(lengths) != 1:
            raise ScenarioError("--set", "", f"sweep axes have different lengths {sorted(lengths)}; "
                                "give equal lengths or use --grid")
        combos = zip(*axes)
    return [fixed + list(combo) for combo in combos]


def _sweep_label(overrides: Sequence[str], fixed: Sequence[str]) -> str:
    """``lambda1=10, lambda2=5`` from the swept overrides (instance prefix kept if they differ)."""
    swept = [o for o in overrides if o not in fixed]
    instances = {o.partition(".")[0] for o in swept}
    if len(instances) == 1:
        swept = [o.partition(".")[2] for o in swept]
    return ", ".join(swept)


def _collect_runs(outcome, cases, plot, fail_time=False, pool=None) -> tuple[StudyRuns, dict]:
    """The runs of a study and their metrics, exporting each finished case.

    ``cases``: ``(row, label, folder, overrides)`` per row of ``runs.csv``. A finished case
    is exported to ``folder`` (or, resumed, read back from its ``results.csv``); any other is
    a failure, with its status and reason (and ``fail_time`` if asked) as its metrics.
    """
    runs, metrics = StudyRuns(), {}
    runs.failures, runs.study = {}, outcome
    for row, label, folder, overrides in cases:
        key = (int(row["run"]), row["controller"])
        result = outcome.results.get(key)
        files = []
        if result is not None:
            files = export_run(result, folder, label, plot, outcome.scenarios.get(key), overrides,
                            outcome.finished.get(key), pool=pool)
        elif row["status"] in ("ok", "terminated") and (folder / "results.csv").is_file():
            result = SimulationResult.read_csv(folder / "results.csv")  # resumed
            result.metadata["channels"] = [c.as_dict() for c in outcome.channels]
        if result is None:
            runs.failures[label] = row["reason"] or row["status"]
            metrics[label] = {"status": row["status"], "reason": row["reason"]}
            if fail_time:
                metrics[label]["fail_time"] = float(row["fail_time"]) if row["fail_time"] else None
            continue
        runs[label] = RunOutput(label, result, files)
        metrics[label] = result.metrics()
    return runs, metrics


def _sweep_plan(settings: Sequence[str], grid: bool, controller):
    """The override sets of a sweep, the overrides they share, one case per set and the
    swept keys (the columns of ``runs.csv``)."""
    sets = parse_sweep(settings, grid)
    fixed = [s for s in settings if all(s in combo for combo in sets)]
    cases, columns = [], []
    for k, combo in enumerate(sets):
        params = []
        for text in [o for o in combo if o not in fixed]:
            key, _, value = text.partition("=")
            params.append((key.strip(), value.strip()))
            if key.strip() not in columns:
                columns.append(key.strip())
        cases.append(PlannedCase(k, controller, tuple(params)))
    return sets, fixed, cases, columns


def sweep(name_or_path="paper", *, settings: Sequence[str], out_dir, controller=None, grid=False,
          fmu_dir="build/fmus", plot=True, progress: Progress | None = None, workers: int | None = 1,
          scheduler: str | None = None, resume=False, command: Sequence[str] | None = None,
          study_progress=False, diverge_above=10.0, pool=None):
    """Run the scenario once per combination of the swept values and overlay the results.

    Every combination is a case, repeated values included. Writes ``<out_dir>/run<k>/`` per
    finished case, ``sweep_*.png`` overlays, a combined ``metrics.json`` keyed by the swept
    values, and the study table (:mod:`orchestration.studies.engine`: ``runs.csv`` with a column per
    swept key, ``summary.json``, figures). Every folder it writes is checked
    (:func:`_check_study_folders`) and all combinations are validated first; a failing case is
    a row of ``runs.csv`` and does not stop the sweep.

    Parameters
    ----------
    workers : int, optional
        Worker processes (1: this process; None: one per core).
    scheduler : str, optional
        Dask scheduler address (``tcp://host:8786``, extra ``cluster``).
    resume : bool
        Keep the cases already in ``<out_dir>/runs.csv`` and run only the others.
    study_progress : bool or str
        One progress bar for the whole study on stderr (a terminal only; a str: its label); ``progress``
        (per run) is no longer drawn: the cases run in the workers.
    diverge_above : float
        A case whose ``|e|`` exceeds this bound [rad] counts as ``diverged``.
    pool : optional
        :func:`reproduce`'s drawing workers, as in :func:`compare`.

    Returns
    -------
    (StudyRuns of label -> RunOutput, list of (caption, figure path))
    """
    out_dir = Path(out_dir)
    started = provenance.utc_now()
    sets, fixed, cases, columns = _sweep_plan(settings, grid, controller)
    _check_study_folders(out_dir, [f"run{case.run}" for case in cases],
                         _study_figure_names("sweep", figure_formats(plot), columns), resume)
    study = Study(str(name_or_path), tuple(fixed), cases, tuple(columns), kind="sweep",
                  definition={"grid": bool(grid), "settings": list(settings)})
    outcome = run_study(study, out_dir=out_dir, fmus=study_fmus(study, fmu_dir), workers=workers, scheduler=scheduler,
                        resume=resume, want_results=True, plot=plot, command=command, progress=study_progress,
                        diverge_above=diverge_above)
    labels, taken, collected = {}, set(), []
    for row in outcome.rows:
        k = int(row["run"])
        label = _sweep_label(sets[k], fixed) if k < len(sets) else f"run {k}"
        if label in taken:
            label = f"{label} (run {k})"
        taken.add(label)
        labels[f"run{k}"] = label
        collected.append((row, label, out_dir / f"run{k}", sets[k] if k < len(sets) else ()))
    runs, metrics = _collect_runs(outcome, collected, plot, pool=pool)
    results = {label: run.result for label, run in runs.items()}
    figures = _overlays(results, out_dir, "sweep", "Parameter sweep", plot, pool) if plot and results else []
    finished_metrics = {label: metrics[label] for label in runs}
    if plot and finished_metrics:
        args = (finished_metrics, out_dir / "sweep_metrics", figure_formats(plot))
        title = "Parameter sweep: errors per case"
        if pool is not None:
            figures.append((title, pool.submit(plots.plot_sweep_metrics, *args, title=title)))
        else:
            figures += _figures([(title, plots.plot_sweep_metrics(*args, title=title))])
    _write_metrics(metrics, out_dir / "metrics.json")
    provenance.write_run_json(out_dir, provenance.study_record(
        overrides=list(settings), start_utc=started, command=command, study="sweep", scenario=str(name_or_path),
        grid=grid, runs=labels, failures=dict(runs.failures)))
    return runs, figures


def delay_crosscheck(*, steps=(1e-3, 5e-4), overrides: Sequence[str] = (), fmu_dir="build/fmus",
                     progress: Progress | None = None, known: Sequence[tuple] = ()) -> dict[float, float]:
    """Max ``|q_internal − q_external|`` over the run, per communication step.

    Runs ``paper`` (delays inside the plant) and ``paper-external-delay`` (delays as
    transport-delay elements on the plant's own feedback connections) at each step H; the
    difference is the coupling error of the interface delay and must shrink with H.

    Parameters
    ----------
    known : sequence of (Scenario, SimulationResult)
        Runs already done (e.g. the comparison's controller A run): one whose scenario is
        equal to the ``paper`` run of a step is taken instead of running that again.

    Returns
    -------
    dict
        H (s) -> max over the run and both joints of ``|Δq|`` (rad).
    """
    out = {}
    for h in steps:
        sets = list(overrides) + [f"simulation.step={h!r}"]
        scenario = load("paper", overrides=sets, fmu_dir=fmu_dir)
        internal = next((result for done, result in known if done == scenario), None)
        if internal is None:
            internal = cosimulate(scenario, progress=progress(f"internal delay, H = {h:g} s") if progress else None)
        external = cosimulate(load("paper-external-delay", overrides=sets, fmu_dir=fmu_dir),
                              progress=progress(f"external delay, H = {h:g} s") if progress else None)
        diff = internal.max_abs_difference(external, ["plant.q1", "plant.q2"])
        out[h] = max(diff.values())
    return out


def libcosim_crosscheck(*, step=5e-4, overrides: Sequence[str] = (), fmu_dir="build/fmus",
                        progress: Progress | None = None) -> dict | None:
    """Our Jacobi master against libcosim's fixed-step master on ``paper-deadzone-fmu``.

    Returns
    -------
    dict or None
        ``{"step": H, "max_abs_difference": {column: value}, "libcosim_wall_s", "adcosim_wall_s"}``,
        or None when ``libcosimpy`` is not installed.
    """
    try:
        from ..hosts.libcosim import run_libcosim
    except ImportError:  # pragma: no cover - optional dependency
        return None
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        return None
    sets = list(overrides) + [f"simulation.step={step!r}", "simulation.master=jacobi"]
    scenario = load("paper-deadzone-fmu", overrides=sets, fmu_dir=fmu_dir)
    ours = cosimulate(scenario, progress=progress(f"adcosim Jacobi, H = {step:g} s") if progress else None)
    theirs = run_libcosim(scenario)
    names = [n for n in theirs.names if n.startswith(("plant.", "controller."))]
    diff = {n: float(abs(theirs[n] - ours[n]).max()) for n in names}
    return {"step": step, "max_abs_difference": diff, "libcosim_wall_s": theirs.wall_time,
            "adcosim_wall_s": ours.wall_time}


def reproduce(out_dir="results/paper", *, stop=None, fmu_dir="build/fmus", crosscheck=True,
              progress: Progress | None = None, plot=True, workers: int | None = None,
              study_progress=False) -> Path:
    """The paper's study: controller comparison, λ study, delay cross-check and ``report.md``.

    Parameters
    ----------
    out_dir : path-like
        Output folder (``comparison/``, ``lambda/``, ``report.md``).
    stop : float, optional
        Shorter stop time (s) for a quick look; the paper's is 20 s.
    crosscheck : bool
        Also run the internal-vs-interface delay cross-check at H = 1 ms and 0.5 ms.
    plot : bool or sequence of str
        Figure formats (True: PNG); the report shows PNG or SVG and links PDF.
    workers : int, optional
        Worker processes that draw the figures (each one once) while this process runs
        the simulations, and run the cross-checks meanwhile (default: one per core; 1:
        everything in this process, in order). The files are the same either way.
    study_progress : bool
        A bar per study (the comparison, the λ study: cases done) on a terminal, as
        :func:`compare` draws it, each named after its study.

    Returns
    -------
    Path
        The report.
    """
    out_dir = check_output_dir(out_dir)
    formats = figure_formats(plot) or style.DEFAULT_FORMATS
    base = [f"simulation.stop={stop!r}"] if stop is not None else []
    _check_reproduce_folders(out_dir, formats, base)
    started = provenance.utc_now()
    comparison, comparison_figures, lam_runs, lam_figures, crosscheck_sections = _reproduce_studies(
        out_dir, base, formats, fmu_dir, progress, crosscheck, workers, study_progress)
    sections = [
        ("Controller comparison (paper's section 4)",
         "The paper's closed loop (Gauss-Seidel, H = 1 ms, internal time-varying delays, dead-zones on the "
         "controller-to-plant connections) under the three controllers. Expected (docs/MODEL.md §7): the direct "
         "adaptive controller tracks with |e1| of a few hundredths of a rad after the transient, PD does not "
         "converge, the neural baseline lies in between, with bursts. The neural baseline is our "
         "reconstruction of Zhang & Ge (2007) [gap].",
         {label: run.result.metrics() for label, run in comparison.items()}, comparison_figures),
        ("Parameter study: the sliding-surface slope λ",
         "Controller A with λ = (10, 5), (5, 2.5), (2.5, 1.25).",
         {label: run.result.metrics() for label, run in lam_runs.items()}, lam_figures),
    ]
    intro = ("Generated by `adcosim reproduce`. Li, Chen, Fu, Sun: *Direct Adaptive Controller for Uncertain "
             "MIMO Dynamic Systems with Time-varying Delay and Dead-zone Inputs*. Every run's `results.csv`, "
             "`metrics.json`, `scenario.toml` (the scenario as it ran: `adcosim run scenario.toml` re-runs it) "
             "and `run.json` (command, parameters, versions, FMU fingerprints, times, host) are in the "
             "sub-folders.")
    if stop is not None:
        intro += (f"\n\nShortened run: stop = {stop:g} s (the paper's is 20 s); the claims above refer to "
                  "the paper's 20 s run and need not hold on a shorter one.")
    sections += crosscheck_sections
    sections.append(_figure_index(out_dir, sections, formats))
    summary = {CONTROLLERS[c].identifier: runs.result.metrics() for c, runs in
               ((c, comparison[CONTROLLER_LABELS[c]]) for c in CONTROLLER_LABELS if CONTROLLER_LABELS[c] in comparison)}
    lam_metrics = [lam_runs[label].result.metrics() for label in lam_runs]
    report = write_report(out_dir, sections, intro=intro,
                          summary=(summary, {m.identifier: m.label for m in CONTROLLERS.values()}),
                          claims=paper_claims(summary, lam_metrics))
    provenance.write_run_json(out_dir, provenance.study_record(
        start_utc=started, study="reproduce", stop=stop, crosscheck=crosscheck, formats=list(formats)))
    return report


def _figure_index(out_dir: Path, sections, formats) -> tuple:
    """The report's last section: a link to every figure :func:`reproduce` wrote that no section
    shows (each run's own figures, the λ study's summary figures), by folder."""
    shown = {Path(path).resolve() for *_, figures in sections for _, path in figures}
    folders = sorted({p.parent for study in ("comparison", "lambda") for p in (out_dir / study).glob("*/*")}
                     | {out_dir / "lambda"})
    lines = []
    for where in folders:
        files = [p for p in sorted(where.glob("*")) if p.suffix.lstrip(".") in formats and p.resolve() not in shown]
        if files:
            rel = where.relative_to(out_dir).as_posix()
            lines.append(f"- `{rel}/`: " + ", ".join(f"[{p.name}]({rel}/{p.name})" for p in files))
    text = ("Every other figure the study wrote, by folder (each run's own figures in its folder, beside its "
            "`results.csv`):\n\n" + "\n".join(lines)) if lines else "Every figure is shown above."
    return ("Every other figure", text, {}, [])


REPRODUCE_FILES = ("report.md", "run.json", "delay_crosscheck.json", "libcosim_crosscheck.json")
"""The files :func:`reproduce` writes into its folder itself (besides its studies' folders)."""


def _study_figure_names(prefix: str, formats, columns=None) -> list[str]:
    """The figures :func:`compare` (``prefix`` ``comparison``) or :func:`sweep` (``sweep``, varying
    ``columns``) writes into its folder in ``formats``: the overlays and, for a sweep, its
    metrics figure and the study's (:func:`orchestration.studies.engine.study_figure_names`).
    Only these names: a file of the user's such as ``comparison_notes.png`` is not asked about."""
    names = [f"{prefix}_{figure}.{fmt}" for figure in OVERLAY_CAPTIONS for fmt in formats]
    if columns is not None:
        names += [f"{prefix}_metrics.{fmt}" for fmt in formats] + study_figure_names(columns, formats)
    return names


def _check_study_folders(study_dir, case_names, figures, resume: bool = False) -> Path:
    """Every folder check of a study (:func:`compare`, :func:`sweep`), before anything is written:
    the files it writes into ``study_dir`` (:data:`orchestration.studies.engine.STUDY_FILES`,
    ``metrics.json``, ``figures``) and those a run writes into each of its case folders
    ``study_dir/<case>`` (:func:`orchestration.studies.runner.run_file_names`). With ``resume``,
    an existing ``runs.csv`` is not asked about: the study engine takes it over once every other
    check passed. A resumed case's folder was written by adcosim (recorded): it passes.

    Raises
    ------
    ScenarioError
        A folder that cannot be written, or files adcosim did not write under a name it would
        write (:func:`orchestration.outputs.folder.check_names`), named.
    """
    study_dir = check_output_dir(study_dir)
    folder.check_names(study_dir, [*study_file_names(study_dir, resume), "metrics.json", *figures])
    for case in case_names:
        folder.check_names(check_output_dir(study_dir / case), run_file_names())
    return study_dir


def _lambda_settings(base: Sequence[str]) -> list[str]:
    """The ``--set`` values of :func:`reproduce`'s λ study (:data:`PAPER_LAMBDAS`)."""
    return list(base) + [
        "controller.lambda1=" + ",".join(f"{a:g}" for a, _ in PAPER_LAMBDAS),
        "controller.lambda2=" + ",".join(f"{b:g}" for _, b in PAPER_LAMBDAS),
    ]


def _check_reproduce_folders(out_dir: Path, formats, base: Sequence[str]) -> None:
    """Every folder check of :func:`reproduce`, before anything is written: its own files, its
    two studies' folders (``comparison/``, ``lambda/``) and each of their case folders
    (:func:`_check_study_folders`), for the figures in ``formats``.

    Raises
    ------
    ScenarioError
        As :func:`_check_study_folders`.
    """
    folder.check_names(out_dir, REPRODUCE_FILES)
    _check_study_folders(out_dir / "comparison", list(CONTROLLER_LABELS), _study_figure_names("comparison", formats))
    _, _, cases, columns = _sweep_plan(_lambda_settings(base), False, None)
    _check_study_folders(out_dir / "lambda", [f"run{case.run}" for case in cases],
                         _study_figure_names("sweep", formats, columns))


def _reproduce_studies(out_dir: Path, base, formats, fmu_dir, progress, crosscheck, workers, study_progress=False):
    """The comparison, the λ study and the cross-checks of :func:`reproduce`, their figures
    drawn (in the ``workers``); returns the runs and figures of both studies and the
    cross-check sections of the report."""
    crosscheck_sections = []
    with _Workers(workers) as pool:
        # The cross-checks write nothing but their numbers: with workers, they run there from the
        # start (while this process runs the studies), unless FMU log messages are wanted here.
        early = crosscheck and pool.parallel and _no_fmu_log()
        checks = {5e-4: pool.submit(delay_crosscheck, steps=(5e-4,), overrides=base, fmu_dir=fmu_dir),
                  "host": pool.submit(libcosim_crosscheck, overrides=base, fmu_dir=fmu_dir)} if early else {}
        comparison, comparison_figures = compare("paper", out_dir=out_dir / "comparison", overrides=base,
                                                 fmu_dir=fmu_dir, progress=progress, plot=formats,
                                                 pool=pool.drawing, study_progress=study_progress and "comparison")
        pool.check()
        known = _known_runs(comparison)
        if early:  # H = 1 ms: the comparison's controller A run is that cross-check's internal run
            checks[1e-3] = pool.submit(delay_crosscheck, steps=(1e-3,), overrides=base, fmu_dir=fmu_dir, known=known)
        lam_runs, lam_figures = sweep("paper", settings=_lambda_settings(base), out_dir=out_dir / "lambda",
                                      fmu_dir=fmu_dir, progress=progress, plot=formats, pool=pool.drawing,
                                      study_progress=study_progress and "λ study")
        pool.check()
        if crosscheck and not early:  # in this process, in the report's order, as always
            checks = {"delays": pool.submit(delay_crosscheck, overrides=base, fmu_dir=fmu_dir, progress=progress,
                                            known=known),
                      "host": pool.submit(libcosim_crosscheck, overrides=base, fmu_dir=fmu_dir, progress=progress)}
        for run in list(comparison.values()) + list(lam_runs.values()):
            run.files = _resolved(run.files)
        comparison_figures = _figures(comparison_figures) + _loop_figures(comparison, out_dir / "comparison")
        lam_figures = _figures(lam_figures)
        if crosscheck:
            diffs = checks["delays"].result() if "delays" in checks else \
                {**checks[1e-3].result(), **checks[5e-4].result()}
            crosscheck_sections = _crosscheck_sections(out_dir, diffs, checks["host"].result())
    return comparison, comparison_figures, lam_runs, lam_figures, crosscheck_sections


def _figure_done(future: Future) -> None:
    """A figure drawn in a worker: reported here, in the adcosim process (the workers draw no
    progress), or taken off the plan when it drew nothing."""
    paths = None if future.cancelled() or future.exception() is not None else future.result()
    if paths:
        figure_progress.figure(paths[0], planned=True)
    else:
        figure_progress.unplan()


def _figure_worker_setup() -> None:
    """A figure worker imports matplotlib now, before the first figure, and reports nothing
    (the adcosim process reports the figures: :func:`_figure_done`)."""
    figure_progress.start(enabled=False)
    plots.warm_up()


class _Workers:
    """Worker processes for :func:`reproduce`: figures and cross-checks, each job once.

    ``workers`` as in :func:`reproduce`; with one, :attr:`parallel` is False and nothing is
    started (:attr:`drawing` is None: the studies draw in this process, as they always did).
    The workers are started at once, while no FMU is loaded in this process (so a ``fork``
    is safe, see :func:`orchestration.studies.workers.worker_pool`). Leaving the ``with`` block on an
    error or an interrupt cancels the jobs not started and stops the running ones (SIGTERM:
    their temporary files are removed), then waits for the workers.
    """

    def __init__(self, workers: int | None = None):
        n = default_workers() if workers is None else int(workers)
        if n < 1:
            raise ScenarioError("--workers", str(workers), "must be >= 1")
        self.parallel = n > 1
        self.drawing = self if self.parallel else None
        self._futures: list[Future] = []
        self._executor = None
        if self.parallel:
            plots.warm_up()  # the forked workers inherit matplotlib
            sys.stdout.flush()
            sys.stderr.flush()
            self._executor = worker_pool(n, unwind=True, setup=_figure_worker_setup)
            self.submit(int)  # with fork: starts every worker now

    def submit(self, fn, /, *args, **kwargs) -> Future:
        """Run ``fn(*args, **kwargs)`` in a worker (here and now without workers)."""
        if not self.parallel:
            future = Future()
            future.set_result(fn(*args, **kwargs))
            return future
        future = self._executor.submit(run_job, fn, args, kwargs)
        self._futures.append(future)
        if getattr(fn, "__module__", None) == plots.__name__:  # one figure: counted in the progress line's k/N
            figure_progress.plan()
            future.add_done_callback(_figure_done)
        return future

    def check(self) -> None:
        """Raise the error of the first job that failed so far (a figure that could not be
        written stops the study as soon as it is known, as without workers)."""
        for future in self._futures:
            if future.done() and not future.cancelled() and future.exception() is not None:
                raise future.exception()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._executor is None:
            return
        if exc_type is not None:  # the jobs not started are cancelled, the running ones stopped; a job
            # blocked in C (libcosim) does not see SIGTERM soon: it writes no file, so it is killed
            terminate(self._executor, grace=2.0, kill=True, cancel=True)
        self._executor.shutdown(wait=True, cancel_futures=True)


def _no_fmu_log() -> bool:
    """No FMU log sink is set (``--fmu-log``, ``--verbose``): runs may go to worker processes."""
    return fmi._log_sink is None


def _known_runs(comparison: StudyRuns) -> list[tuple]:
    """(scenario, result) of the comparison's controller A run, for :func:`delay_crosscheck`."""
    run = comparison.get(CONTROLLER_LABELS["adaptive"])
    scenarios = getattr(getattr(comparison, "study", None), "scenarios", None) or {}
    scenario = next((sc for (_, c), sc in scenarios.items() if c == "adaptive"), None)
    return [(scenario, run.result)] if run is not None and scenario is not None else []


def _crosscheck_sections(out_dir: Path, diffs: dict, host: dict | None) -> list[tuple]:
    """The report's two cross-checks (internal against interface delay; adcosim's master
    against libcosim) from their numbers, which are written beside the report."""
    sections = []
    rows = "\n".join(f"| {h * 1e3:g} ms | {d:.3e} |" for h, d in diffs.items())
    hs = sorted(diffs, reverse=True)
    ratio = diffs[hs[0]] / diffs[hs[-1]] if diffs[hs[-1]] > 0 else float("inf")
    text = ("The plant's delayed state computed inside the plant (`paper`) against the same delays applied by "
            "transport-delay elements on the plant's own feedback connections (`paper-external-delay`). "
            "The difference is the coupling error of the interface delay (delayed values held over a step) "
            f"and shrinks with H (ratio {ratio:.2f} for a halved step).\n\n"
            "| H | max abs Δq over the run [rad] |\n|---|---|\n" + rows + "\n")
    _write_metrics({f"{h:g}": d for h, d in diffs.items()}, out_dir / "delay_crosscheck.json")
    sections.append(("Cross-check: internal delay against interface delay", text, {}, []))
    if host is None:
        text = ("libcosimpy is not installed (`pip install '.[hosts]'`): the cross-check of our master "
                "against libcosim was not run.")
    else:
        rows = "\n".join(f"| `{n}` | {d:.2e} |" for n, d in host["max_abs_difference"].items())
        text = (f"The same FMUs (`paper-deadzone-fmu`: reference → controller → {ELEMENT_MODELS['deadzone']} FMU → plant, "
                f"H = {host['step'] * 1e3:g} ms) co-simulated by libcosim's fixed-step algorithm and by "
                "adcosim's Jacobi master, which propagates initial values the same way. Largest "
                "differences over the run. They start at round-off (libcosim converts its ns clock to "
                "seconds, so its t_k differs from start + k·H in the last bit: the reference differs "
                "at 1e-17 from the first steps) and the switching of the sliding-mode law amplifies "
                "them over the run:\n\n"
                "| column | max abs difference |\n|---|---|\n" + rows + "\n\n"
                f"Wall time: libcosim {host['libcosim_wall_s']:.2f} s, adcosim {host['adcosim_wall_s']:.2f} s. "
                "With the dead-zone as a separate FMU a Jacobi master delays the torque by two steps; at "
                "H = 1 ms that destabilizes the paper's high-gain loop, hence H = 0.5 ms here.\n")
        _write_metrics(host, out_dir / "libcosim_crosscheck.json")
    sections.append(("Cross-check: adcosim's master against libcosim", text, {}, []))
    return sections


def _loop_figures(comparison: dict[str, RunOutput], out_dir: Path) -> list[tuple[str, Path]]:
    """The dead-zone and delay figures of the comparison's controller A run, for the report."""
    run = comparison.get(CONTROLLER_LABELS["adaptive"])
    if run is None:
        return []
    figures = []
    for stem, caption in (("deadzone", "The dead-zones u(v) with their breakpoints, and the (v, u) visited under "
                                       "controller A"),
                          ("delays", "The time-varying delays τ₁(t), τ₂(t) as the plant used them")):
        paths = [p for p in run.files if p.stem == stem and p.suffix != ".pdf"] or \
                [p for p in run.files if p.stem == stem]
        if paths:
            figures.append((caption, _embeddable(paths)))
    return figures
