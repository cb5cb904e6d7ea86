"""The studies behind the CLI: one run, a controller comparison, a parameter sweep, the paper.

Each function is a plain library call that the CLI wraps (:mod:`orchestration.cli`); they
load and validate scenarios (:mod:`orchestration.scenario`), co-simulate them
(:mod:`orchestration.execution`), export results (:mod:`orchestration.results`) and draw the
figures (:mod:`orchestration.plots`). Nothing is written for a run that fails: files are
written only after a simulation completed, each one atomically. ``compare`` and ``sweep``
run their cases as a study (:mod:`orchestration.study`: worker processes or a Dask cluster,
``runs.csv`` with a row per case, failures included, ``--resume``).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path
from typing import Callable, Sequence

from fmu_src.models import CONTROLLERS

from . import plots, provenance, style
from .build import ensure_fmus
from .errors import ScenarioError
from .execution import run as cosimulate
from .report import paper_claims, write_report
from .results import SimulationResult, atomic_write_text, json_safe
from .scenario import Scenario, load_scenario

__all__ = [
    "CONTROLLER_LABELS", "HOSTS", "PAPER_LAMBDAS", "RunOutput", "run_one",
    "compare", "parse_sweep", "sweep", "delay_crosscheck", "reproduce",
]

CONTROLLER_LABELS = {name: model.label for name, model in CONTROLLERS.items()}
"""Legend labels of the controllers (from the catalog, :data:`fmu_src.models.MODELS`)."""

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


def load(name_or_path, *, controller=None, overrides: Sequence[str] = (), fmu_dir="build/fmus") -> Scenario:
    """Build the FMUs if needed, then load, modify and validate a scenario."""
    fmus = ensure_fmus(fmu_dir)
    return load_scenario(name_or_path, overrides=list(overrides), controller=controller, fmus=fmus)


def check_output_dir(out_dir, option="--out") -> Path:
    """Refuse an output folder that cannot be written, before anything runs; create nothing.

    Raises
    ------
    ScenarioError
        If ``out_dir`` is an existing file, or its nearest existing ancestor is not a writable
        folder.
    """
    import os

    if not str(out_dir).strip():
        raise ScenarioError(option, repr(str(out_dir)), "is empty (give a folder; '.' for the current one)")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ScenarioError(option, str(out_dir), "exists and is not a folder")
    probe = out_dir
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise ScenarioError(option, str(out_dir), f"cannot be written ({probe} is not a writable folder)")
    return out_dir


def figure_formats(plot) -> tuple[str, ...]:
    """The figure formats a ``plot`` argument asks for: False -> none, True -> PNG, or the formats given."""
    if not plot:
        return ()
    if plot is True:
        return style.DEFAULT_FORMATS
    try:
        return plots.check_formats([plot] if isinstance(plot, str) else plot)
    except ValueError as exc:
        raise ScenarioError("--format", ",".join(map(str, plot)), str(exc)) from None


def _export(result: SimulationResult, out_dir: Path, label: str, plot, scenario: Scenario | None = None,
            overrides: Sequence[str] = (), end_utc: str | None = None) -> list[Path]:
    """Write a run's results, metrics, figures and provenance (``scenario.toml``, ``run.json``).

    ``end_utc`` is when the run finished (default: now, for a run exported as soon as it ends);
    its start is that minus the run's wall time.
    """
    end = end_utc or provenance.utc_now()
    files = list(result.export(out_dir).values())
    formats = figure_formats(plot)
    if formats:
        loop = plots.loop_nonlinearities(scenario) if scenario is not None else None
        files += plots.plot_run(result, out_dir, label=label, formats=formats, loop=loop)
    if scenario is not None:
        start = datetime.fromisoformat(end) - timedelta(seconds=result.wall_time)
        files.append(provenance.write_scenario(scenario, out_dir))
        files.append(provenance.write_run_json(out_dir, provenance.run_record(
            scenario, overrides=overrides, start_utc=start.isoformat(timespec="microseconds"), end_utc=end,
            wall_time_s=result.wall_time, extra={"label": label})))
    return files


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
        from .libcosim_host import run_libcosim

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
        from .runner import clear_run_files

        clear_run_files(Path(out_dir), keep=[scenario.source])  # nothing stale: only this run's files
    files = _export(result, Path(out_dir), label, plot, scenario, overrides) if out_dir is not None else []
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
              plot=True) -> list[tuple[str, Path]]:
    figures = []
    formats = figure_formats(plot)
    for figure, caption in OVERLAY_CAPTIONS.items():
        paths = plots.plot_overlay(results, figure, out_dir / f"{prefix}_{figure}", title=f"{title}: {caption}",
                                   formats=formats)
        if paths:
            figures.append((f"{title}: {caption}", _embeddable(paths)))
    return figures


def _write_metrics(metrics: dict, path: Path) -> Path:
    return atomic_write_text(path, json.dumps(json_safe(metrics), indent=2) + "\n")


class StudyRuns(dict):
    """Label -> :class:`RunOutput` of the cases that finished, plus the whole study.

    ``failures``: label -> reason of the cases that failed or diverged; ``study``: the
    :class:`orchestration.study.StudyOutcome` (rows of ``runs.csv``, summary).
    """

    failures: dict
    study: object


def compare(name_or_path="paper", *, out_dir, controllers=tuple(CONTROLLER_LABELS), overrides: Sequence[str] = (),
            fmu_dir="build/fmus", plot=True, progress: Progress | None = None, workers: int | None = 1,
            scheduler: str | None = None, command: Sequence[str] | None = None, study_progress=False):
    """Run the scenario with each controller and overlay the results.

    Writes ``<out_dir>/<controller>/`` per finished run, ``comparison_*.png`` overlays of
    the runs that finished, a combined ``metrics.json`` (a failed controller has its
    ``status`` and ``reason`` there) and the study table ``runs.csv``/``summary.json``. All
    scenarios are validated before the first run starts; a controller that fails does not
    stop the others. ``workers``/``scheduler`` as in :func:`sweep`; ``study_progress``: one
    bar for the study on a terminal (``progress``, per run, is no longer drawn).

    Returns
    -------
    (StudyRuns of label -> RunOutput, list of (caption, figure path))
    """
    from .study import PlannedCase, Study, run_study

    out_dir = Path(out_dir)
    started = provenance.utc_now()
    figure_formats(plot)
    study = Study(str(name_or_path), tuple(overrides), [PlannedCase(0, c) for c in controllers], (),
                  kind="compare")
    outcome = run_study(study, out_dir=out_dir, fmus=ensure_fmus(fmu_dir), workers=workers, scheduler=scheduler,
                        want_results=True, plot=False, command=command, progress=study_progress)
    runs, metrics = _collect_runs(outcome, [
        (row, CONTROLLER_LABELS.get(row["controller"], row["controller"]), out_dir / row["controller"], overrides)
        for row in outcome.rows], plot, fail_time=True)
    results = {label: run.result for label, run in runs.items()}
    figures = _overlays(results, out_dir, "comparison", "Controller comparison", plot) if plot and results else []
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


def _collect_runs(outcome, cases, plot, fail_time=False) -> tuple[StudyRuns, dict]:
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
            files = _export(result, folder, label, plot, outcome.scenarios.get(key), overrides,
                            outcome.finished.get(key))
        elif row["status"] == "ok" and (folder / "results.csv").is_file():
            result = SimulationResult.read_csv(folder / "results.csv")  # resumed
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
    from .study import PlannedCase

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
          study_progress=False, diverge_above=10.0):
    """Run the scenario once per combination of the swept values and overlay the results.

    Every combination is a case, repeated values included. Writes ``<out_dir>/run<k>/`` per
    finished case, ``sweep_*.png`` overlays, a combined ``metrics.json`` keyed by the swept
    values, and the study table (:mod:`orchestration.study`: ``runs.csv`` with a column per
    swept key, ``summary.json``, figures). All combinations are validated first; a failing
    case is a row of ``runs.csv`` and does not stop the sweep.

    Parameters
    ----------
    workers : int, optional
        Worker processes (1: this process; None: one per core).
    scheduler : str, optional
        Dask scheduler address (``tcp://host:8786``, extra ``cluster``).
    resume : bool
        Keep the cases already in ``<out_dir>/runs.csv`` and run only the others.
    study_progress : bool
        One progress bar for the whole study on stderr (a terminal only); ``progress``
        (per run) is no longer drawn: the cases run in the workers.
    diverge_above : float
        A case whose ``|e|`` exceeds this bound [rad] counts as ``diverged``.

    Returns
    -------
    (StudyRuns of label -> RunOutput, list of (caption, figure path))
    """
    from .study import Study, run_study

    out_dir = Path(out_dir)
    started = provenance.utc_now()
    figure_formats(plot)
    sets, fixed, cases, columns = _sweep_plan(settings, grid, controller)
    study = Study(str(name_or_path), tuple(fixed), cases, tuple(columns), kind="sweep",
                  definition={"grid": bool(grid), "settings": list(settings)})
    outcome = run_study(study, out_dir=out_dir, fmus=ensure_fmus(fmu_dir), workers=workers, scheduler=scheduler,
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
    runs, metrics = _collect_runs(outcome, collected, plot)
    results = {label: run.result for label, run in runs.items()}
    figures = _overlays(results, out_dir, "sweep", "Parameter sweep", plot) if plot and results else []
    finished_metrics = {label: metrics[label] for label in runs}
    if plot and finished_metrics:
        paths = plots.plot_sweep_metrics(finished_metrics, out_dir / "sweep_metrics", figure_formats(plot),
                                         title="Parameter sweep: errors per case")
        if paths:
            figures.append(("Parameter sweep: errors per case", _embeddable(paths)))
    _write_metrics(metrics, out_dir / "metrics.json")
    provenance.write_run_json(out_dir, provenance.study_record(
        overrides=list(settings), start_utc=started, command=command, study="sweep", scenario=str(name_or_path),
        grid=grid, runs=labels, failures=dict(runs.failures)))
    return runs, figures


def delay_crosscheck(*, steps=(1e-3, 5e-4), overrides: Sequence[str] = (), fmu_dir="build/fmus",
                     progress: Progress | None = None) -> dict[float, float]:
    """Max ``|q_internal − q_external|`` over the run, per communication step.

    Runs ``paper`` (delays inside the plant) and ``paper-external-delay`` (delays as
    transport-delay elements on the plant's own feedback connections) at each step H; the
    difference is the coupling error of the interface delay and must shrink with H.

    Returns
    -------
    dict
        H (s) -> max over the run and both joints of ``|Δq|`` (rad).
    """
    out = {}
    for h in steps:
        sets = list(overrides) + [f"simulation.step={h!r}"]
        internal = cosimulate(load("paper", overrides=sets, fmu_dir=fmu_dir),
                              progress=progress(f"internal delay, H = {h:g} s") if progress else None)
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
        from .libcosim_host import run_libcosim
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
              progress: Progress | None = None, plot=True) -> Path:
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

    Returns
    -------
    Path
        The report.
    """
    out_dir = check_output_dir(out_dir)
    started = provenance.utc_now()
    formats = figure_formats(plot) or style.DEFAULT_FORMATS
    base = [f"simulation.stop={stop!r}"] if stop is not None else []
    comparison, comparison_figures = compare("paper", out_dir=out_dir / "comparison", overrides=base,
                                             fmu_dir=fmu_dir, progress=progress, plot=formats)
    lam_settings = base + [
        "controller.lambda1=" + ",".join(f"{a:g}" for a, _ in PAPER_LAMBDAS),
        "controller.lambda2=" + ",".join(f"{b:g}" for _, b in PAPER_LAMBDAS),
    ]
    lam_runs, lam_figures = sweep("paper", settings=lam_settings, out_dir=out_dir / "lambda",
                                  fmu_dir=fmu_dir, progress=progress, plot=formats)
    comparison_figures += _loop_figures(comparison, out_dir / "comparison")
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
    if crosscheck:
        sections += _crosscheck_sections(out_dir, base, fmu_dir, progress)
    summary = {CONTROLLERS[c].identifier: runs.result.metrics() for c, runs in
               ((c, comparison[CONTROLLER_LABELS[c]]) for c in CONTROLLER_LABELS if CONTROLLER_LABELS[c] in comparison)}
    lam_metrics = [lam_runs[label].result.metrics() for label in lam_runs]
    report = write_report(out_dir, sections, intro=intro,
                          summary=(summary, {m.identifier: m.label for m in CONTROLLERS.values()}),
                          claims=paper_claims(summary, lam_metrics))
    provenance.write_run_json(out_dir, provenance.study_record(
        start_utc=started, study="reproduce", stop=stop, crosscheck=crosscheck, formats=list(formats)))
    return report


def _crosscheck_sections(out_dir: Path, base, fmu_dir, progress) -> list[tuple]:
    """The report's two cross-checks (internal against interface delay; adcosim's master
    against libcosim), their metrics written beside the report."""
    sections = []
    diffs = delay_crosscheck(overrides=base, fmu_dir=fmu_dir, progress=progress)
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
    host = libcosim_crosscheck(overrides=base, fmu_dir=fmu_dir, progress=progress)
    if host is None:
        text = ("libcosimpy is not installed (`pip install '.[hosts]'`): the cross-check of our master "
                "against libcosim was not run.")
    else:
        rows = "\n".join(f"| `{n}` | {d:.2e} |" for n, d in host["max_abs_difference"].items())
        text = ("The same FMUs (`paper-deadzone-fmu`: reference → controller → DeadZone FMU → plant, "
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
