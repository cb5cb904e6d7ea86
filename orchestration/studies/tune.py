"""Tuning a scenario's parameters: an Optuna search over co-simulations (``adcosim tune``).

``adcosim tune [SCENARIO] --param INSTANCE.NAME=LOW:HIGH[:log] ... --objective METRIC [--objective METRIC2]
[--constraint METRIC<=VALUE ...] [--vary PARAM=DIST ... --samples K --aggregate worst|mean|p90]
--trials N --seed S --out DIR``

What is searched and how (checked first, :mod:`orchestration.studies.tune_spec`): each ``--param``
a Real (``suggest_float``) or Integer (whole numbers) parameter of a component, or a connection
element's number, on a linear or log scale. A trial's *metric* is a per-channel metric of
``metrics.json`` (:data:`~orchestration.studies.tune_spec.METRICS`) at its worst channel (the
largest value); with ``--vary`` every trial runs on the same K Monte Carlo plants (drawn once
from the seed: common random numbers) and the K values are aggregated (``worst``: the largest,
``mean``, ``p90``). One objective is minimised by Optuna's TPE (default), CMA-ES or random
sampler; two give a Pareto front (NSGA-II by default). ``--constraint`` bounds a metric the same
way (Optuna's ``Trial.set_constraint``: TPE and NSGA-II search the feasible region). The scenario's own
values, where they lie in the ranges, are the first trial.

Optuna is driven through ask/tell: the cases run on adcosim's own study engine
(:func:`orchestration.studies.parallel.run_case` in a :class:`~orchestration.studies.casepool.CasePool`:
this process, ``--workers N`` processes that keep their FMUs loaded, or a Dask cluster). A batch
of trials is asked (as many as keep the workers busy: one with one worker), its cases run, and the
trials are told in their order: the same seed and the same worker count give the same trials.
A case that fails or diverges makes its trial ``failed``/``diverged`` with the reason, never the
end of the search. Optuna is told such a trial as stopped early (PRUNED) with a violated
constraint ``finished``: TPE counts it among the infeasible trials and learns to stay away from
where the loop diverges (a FAIL trial it would ignore, and sample there again); its state FAIL
is kept for a trial an interrupt stopped.

Files in ``--out`` (an output folder as every command's: locked, only adcosim's files replaced):

``optuna.journal``
    Optuna's journal storage (one JSON line per event, appended as it happens): ``--resume``
    loads it and continues until N trials finished; a finished trial is never evaluated again,
    one interrupted mid-way is recorded ``interrupted`` and does not count.
``trials.csv``
    A row per trial: ``number``, ``status`` (ok/failed/diverged/interrupted), ``reason``, the
    parameters, the objective(s) (named by metric), each constraint's metric (``constraint.<M><=<V>``),
    ``feasible``, ``wall_s``. Floats by ``repr``: exact.
``best.toml``
    The scenario with the best trial's values (two objectives: the knee of the Pareto front,
    the front member nearest the ideal point after scaling each objective to [0, 1]);
    ``adcosim run best.toml`` gives the nominal plant's metrics, bit for bit those of the trial
    when nothing is varied.
``summary.json``, ``report.md``, ``tune.json``, ``command.txt``, ``scenario.toml``
    The result (start, best, improvement, counts, Pareto front), the report with its figures
    (``tune_history``, ``tune_<param>``, ``tune_pareto``), the definition, the command line,
    the starting scenario; ``start/`` and ``best/`` hold the nominal runs of the starting and
    the best values (results, metrics, figures, provenance).
"""

from __future__ import annotations

import csv
import io
import json
import math
import shlex
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import ScenarioError
from ..outputs import folder
from ..reporting import plots
from ..reporting.provenance import scenario_to_toml, write_scenario
from ..outputs.results import atomic_write_text, json_safe
from ..scenario.load import load_scenario, with_parameters
from ..scenario.schema import Override
from .casepool import CasePool
from .engine import Study, StudyProgress, controller_name, study_fmus
from .shared import check_output_dir, export_run, figure_formats
from .parallel import CaseOutcome, CaseSpec
from .tune_spec import TuneSpec, tune_spec
from . import tune_report

import optuna
from optuna.storages.journal import BaseJournalBackend
from optuna.trial import TrialState

__all__ = ["tune", "TuneOutcome", "TUNE_FILES", "JOURNAL", "trial_rows", "tune_file_names"]

JOURNAL = "optuna.journal"
TUNE_FILES = ("tune.json", "command.txt", "scenario.toml", "trials.csv", "best.toml", "summary.json", "report.md",
              JOURNAL)
"""The files a tuning writes into its folder (besides its figures and the ``start/``, ``best/`` runs)."""
_STUDY = "adcosim-tune"


@dataclass
class TuneOutcome:
    """A finished (or interrupted) tuning: its rows, summary and files."""

    out_dir: Path
    rows: list[dict[str, str]]
    summary: dict
    files: list[Path] = field(default_factory=list)
    ran: int = 0

    def lines(self) -> list[str]:
        """What ``adcosim tune`` prints: the trials' counts, then the best trial's objectives
        (against the start) and parameters; only the counts when no trial finished."""
        best, start, counts = self.summary["best"], self.summary["start"], self.summary["counts"]
        lines = [f"{len(self.rows)} trials: {counts['ok']} ok, {counts['failed']} failed, {counts['diverged']} "
                 f"diverged, {counts['interrupted']} interrupted ({self.ran} run now)"]
        if best is None:
            return lines
        for metric, value in best["objectives"].items():
            was = (start["objectives"] or {}).get(metric)
            gain = best["improvement"].get(metric)
            change = f" (start {was:.6g}, {tune_report.change_text(gain)})" if was is not None and gain is not None else ""
            lines.append(f"best trial {best['number']}: {metric} = {value:.6g}{change}")
        lines.append("  " + ", ".join(f"{k} = {v!r}" for k, v in best["params"].items()))
        return lines


# -- the journal: Optuna's storage in the output folder ------------------------------------------

class _Journal(BaseJournalBackend):
    """Optuna's journal as a file of the output folder: one JSON line per log, appended and
    flushed (the folder's lock keeps every other writer out, so no lock file and no fsync per
    line); an unfinished last line (a kill mid-write) is dropped when the journal is opened."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.logs: list[dict] = []
        if self.path.is_file():
            text = self.path.read_text(encoding="utf-8")
            complete = text[: text.rfind("\n") + 1]
            self.logs = [json.loads(line) for line in complete.splitlines() if line.strip()]
            if complete != text:
                atomic_write_text(self.path, complete)
        folder.appending(self.path)
        self.stream = open(self.path, "a", encoding="utf-8")

    def read_logs(self, log_number_from: int):
        return self.logs[log_number_from:]

    def append_logs(self, logs: list[dict]) -> None:
        self.logs.extend(logs)
        self.stream.write("".join(json.dumps(log, separators=(",", ":")) + "\n" for log in logs))
        self.stream.flush()

    def close(self) -> None:
        if not self.stream.closed:
            self.stream.close()
            folder.record(self.path)


def _constraints_of(trial) -> list[float]:
    """``metric - bound`` per constraint (<= 0 is feasible), as told to Optuna (``Trial.set_constraint``:
    TPE and NSGA-II search the feasible region)."""
    return list(trial.constraints.values())


def _sampler(spec: TuneSpec):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if spec.sampler == "tpe":
            return optuna.samplers.TPESampler(seed=spec.seed)
        if spec.sampler == "nsga2":
            return optuna.samplers.NSGAIISampler(seed=spec.seed)
        if spec.sampler == "cmaes":
            return optuna.samplers.CmaEsSampler(seed=spec.seed, warn_independent_sampling=False)
        return optuna.samplers.RandomSampler(seed=spec.seed)


def _open_study(spec: TuneSpec, journal: _Journal):
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.JournalStorage(journal)
    study = optuna.create_study(storage=storage, study_name=_STUDY, sampler=_sampler(spec), load_if_exists=True,
                                directions=["minimize"] * len(spec.objectives))
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):  # killed mid-way
        study.tell(trial.number, state=TrialState.FAIL)
    if not study.get_trials(deepcopy=False):
        start = {p.key: spec.start.get(p.key) for p in spec.params}
        if all(p.contains(start[p.key]) for p in spec.params):
            study.enqueue_trial(start)
    return study


def _finished(study) -> int:
    """Trials that count towards N: complete ones and those that failed or diverged (PRUNED)."""
    return sum(1 for t in study.get_trials(deepcopy=False)
               if t.state in (TrialState.COMPLETE, TrialState.PRUNED))


# -- one trial: its cases, its score --------------------------------------------------------------

@dataclass
class _Score:
    status: str = "ok"
    reason: str = ""
    values: list[float] = field(default_factory=list)
    metrics: dict[str, float] = field(default_factory=dict)
    wall_s: float = 0.0


def _cases(spec: TuneSpec, values: dict, first_run: int, controller: str, samples=None,
           want_result: bool = False) -> list[CaseSpec]:
    """The cases of one set of parameter values: one per Monte Carlo plant (run numbers from
    ``first_run``); a combination the model refuses is a failed case naming why."""
    cases = []
    params = tuple((p.key, p.text(values[p.key])) for p in spec.params)
    for k, plant in enumerate(spec.samples if samples is None else samples):
        texts = [*(Override(f"{key}={text}", "--param") for key, text in params), *(f"{key}={text}" for key, text in plant)]
        try:  # derived from the base scenario where only component parameters change (no file read)
            scenario = with_parameters(spec.base, texts) or load_scenario(spec.scenario, overrides=[*spec.fixed, *texts],
                                                                          fmus=spec.fmus)
            invalid = ""
        except ScenarioError as exc:
            scenario, invalid = None, f"invalid: {exc}"
        cases.append(CaseSpec(first_run + k, controller, params + tuple(plant), scenario, invalid,
                              want_result=want_result, diverge_above=spec.diverge_above))
    return cases


def _worst_channel(outcome: CaseOutcome, metric: str) -> float:
    found = [v for k, v in outcome.metrics.items() if k.rpartition(".")[2] == metric]
    return max(found) if found else math.nan


def _aggregate(values: np.ndarray, how: str) -> float:
    if how == "mean":
        return float(np.mean(values))
    if how == "p90":
        return float(np.percentile(values, 90))
    return float(np.max(values))


def score(spec: TuneSpec, outcomes: Sequence[CaseOutcome]) -> _Score:
    """A trial's score from its cases (one per plant): every metric asked for, at the worst
    channel, aggregated over the plants; the first case that did not finish fails the trial."""
    result = _Score(wall_s=sum(o.timings.get("total_s", 0.0) for o in outcomes))
    outcomes = sorted(outcomes, key=lambda o: o.run)
    for k, outcome in enumerate(outcomes):
        if outcome.status != "ok":
            where = f"plant {k}: " if spec.robust else ""
            result.status, result.reason = outcome.status, where + (outcome.reason or outcome.status)
            return result
    for metric in dict.fromkeys([*spec.objectives, *(c.metric for c in spec.constraints)]):
        values = np.array([_worst_channel(o, metric) for o in outcomes])
        if not np.all(np.isfinite(values)):
            result.status, result.reason = "failed", f"no finite {metric} (no channel reports it)"
            return result
        result.metrics[metric] = _aggregate(values, spec.aggregate)
    result.values = [result.metrics[m] for m in spec.objectives]
    return result


def _tell(study, trial, result: _Score, spec: TuneSpec) -> None:
    trial.set_user_attr("status", result.status)
    trial.set_user_attr("reason", result.reason)
    trial.set_user_attr("wall_s", round(result.wall_s, 6))
    if result.status != "ok":
        trial.set_constraint("finished", 1.0)
        study.tell(trial, state=TrialState.PRUNED)
        return
    trial.set_user_attr("metrics", result.metrics)
    for constraint in spec.constraints:
        trial.set_constraint(constraint.name, result.metrics[constraint.metric] - constraint.bound)
    study.tell(trial, result.values)


# -- the search -----------------------------------------------------------------------------------

class TuneProgress(StudyProgress):
    """The study's progress line for trials, with the best value so far."""

    best: str = "--"

    def text(self) -> str:
        return super().text().replace("study [", "tune [", 1).replace(" cases,", " trials,", 1) + f", best {self.best}"

    def trial(self, status: str, best: str) -> None:
        self.done += 1
        self.failed += status == "failed"
        self.diverged += status == "diverged"
        self.best = best
        self.draw()


def _best_text(study, spec: TuneSpec) -> str:
    rows = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
            if all(c <= 0 for c in _constraints_of(t))]
    if not rows:
        return "--"
    if len(spec.objectives) == 1:
        return f"{spec.objectives[0]} = {min(t.values[0] for t in rows):.6g}"
    return f"{len(rows)} feasible"


def _search(study, spec: TuneSpec, pool: CasePool, batch: int, progress) -> int:
    """Ask, run and tell until N trials finished; returns how many ran now. An interrupt tells
    the finished trials of its batch, marks the others FAIL (``interrupted``: not counted)
    and goes on up."""
    distributions = {p.key: p.distribution() for p in spec.params}
    controller, k, ran = controller_name(spec.base), len(spec.samples), 0
    while (left := spec.trials - _finished(study)) > 0:
        trials = [study.ask(distributions) for _ in range(min(left, batch))]
        cases = [c for t in trials for c in _cases(spec, t.params, t.number * k, controller)]
        done: dict[int, list[CaseOutcome]] = {t.number: [] for t in trials}
        told = set()
        try:
            for outcome in pool.run(cases):
                done[outcome.run // k].append(outcome)
            for trial in trials:
                _tell(study, trial, score(spec, done[trial.number]), spec)
                told.add(trial.number)
                ran += 1
                if progress:
                    progress.trial(trial.user_attrs["status"], _best_text(study, spec))
        except BaseException:
            for trial in trials:
                if trial.number not in told:
                    study.tell(trial, state=TrialState.FAIL)
            raise
    return ran


def tune_file_names(spec: TuneSpec, formats) -> list[str]:
    """Every file name a tuning writes into its folder (for the folder check before anything runs)."""
    return [*TUNE_FILES, *tune_report.figure_names(spec, formats)]


def _write_inputs(out_dir: Path, spec: TuneSpec, command) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    files = [atomic_write_text(out_dir / "tune.json", json.dumps(json_safe(spec.definition()), indent=2) + "\n"),
             write_scenario(spec.base, out_dir)]
    if command is not None:
        files.append(atomic_write_text(out_dir / "command.txt", shlex.join(list(command)) + "\n"))
    return files


def _check_resume(out_dir: Path, spec: TuneSpec) -> bool:
    """True if ``out_dir`` holds this tuning's journal to continue; a different tuning is refused."""
    path = out_dir / "tune.json"
    if not (out_dir / JOURNAL).is_file():
        return False
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        old = {}
    new = json_safe(spec.definition())
    for key in sorted(set(old) | set(new)):
        if key != "trials" and old.get(key) != new.get(key):
            raise ScenarioError("--resume", str(out_dir), f"holds a different tuning ({key}: {old.get(key)!r} there, "
                                f"{new.get(key)!r} now); use another --out or drop --resume")
    return True


def _prepare(out_dir, spec: TuneSpec, resume: bool, formats) -> Path:
    """The folder checked (nothing written yet): names, the case folders, a journal to resume."""
    out_dir = check_output_dir(out_dir)
    continuing = resume and _check_resume(out_dir, spec)
    names = [n for n in tune_file_names(spec, formats) if not (continuing and n == JOURNAL)]
    folder.check_names(out_dir, names)
    for run in ("start", "best"):
        folder.check_names(check_output_dir(out_dir / run), tune_report.run_file_names(formats))
    if continuing:
        folder.adopt(out_dir, [JOURNAL])
    elif (out_dir / JOURNAL).is_file():
        folder.remove(out_dir / JOURNAL)  # a new tuning: the old trials go
    return out_dir


def trial_rows(study, spec: TuneSpec) -> list[dict[str, str]]:
    """The rows of ``trials.csv`` (see the module docstring), in trial order."""
    rows = []
    for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number):
        if t.state not in (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL):
            continue
        status = {TrialState.COMPLETE: "ok", TrialState.FAIL: "interrupted"}.get(t.state) or t.user_attrs["status"]
        row = {"number": str(t.number), "status": status, "reason": t.user_attrs.get("reason", "")}
        row.update({p.key: p.text(t.params[p.key]) for p in spec.params if p.key in t.params})
        metrics = t.user_attrs.get("metrics", {})
        row.update({m: repr(metrics[m]) for m in spec.objectives if m in metrics})
        row.update({f"constraint.{c.name}": repr(metrics[c.metric]) for c in spec.constraints if c.metric in metrics})
        if status == "ok":
            row["feasible"] = str(all(v <= 0 for v in _constraints_of(t))).lower()
        row["wall_s"] = repr(t.user_attrs.get("wall_s", 0.0))
        rows.append(row)
    return rows


def trial_header(spec: TuneSpec) -> list[str]:
    return ["number", "status", "reason", *(p.key for p in spec.params), *spec.objectives,
            *(f"constraint.{c.name}" for c in spec.constraints), "feasible", "wall_s"]


def _write_trials(out_dir: Path, study, spec: TuneSpec) -> tuple[list[dict], Path]:
    rows = trial_rows(study, spec)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=trial_header(spec), lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: row.get(k, "") for k in trial_header(spec)} for row in rows)
    return rows, atomic_write_text(out_dir / "trials.csv", buffer.getvalue())


def _nominal_run(spec: TuneSpec, values: dict, pool: CasePool, run: int, out_dir: Path, label: str, plot):
    """Run ``values`` on the nominal plant (the result kept) and export it to ``out_dir``."""
    case = _cases(spec, values, run, controller_name(spec.base), samples=[()], want_result=True)[0]
    outcome = list(pool.run([case]))[0]
    files = []
    if outcome.result is not None:
        overrides = [*spec.fixed, *(f"{k}={v}" for k, v in case.params)]
        files = export_run(outcome.result, out_dir, label, False, case.scenario, overrides, outcome.finished_utc)
        for figure in tune_report.RUN_FIGURES if plot else ():  # the two the report shows
            files += plots.plot_run_figure(outcome.result, out_dir, figure, label=label, formats=plot)
    return outcome, case.scenario, files


def _evaluate_start(spec: TuneSpec, pool: CasePool, out_dir: Path, plot):
    """The starting values: their score (on every plant) and their nominal run in ``start/``."""
    start = {p.key: spec.start.get(p.key) for p in spec.params}
    if any(v is None for v in start.values()):
        return None, None, []
    controller = controller_name(spec.base)
    outcome, _, files = _nominal_run(spec, start, pool, -1, out_dir / "start", "start", plot)
    outcomes = list(pool.run(_cases(spec, start, -1 - len(spec.samples), controller))) if spec.robust else [outcome]
    return score(spec, outcomes), outcome, files


def _write_best(out_dir: Path, spec: TuneSpec, best, pool: CasePool, plot, started=None) -> tuple[list[Path], dict]:
    """``best.toml`` and the nominal run of the best values in ``best/``, overlaid on the start's
    (``started``: its outcome) in ``tune_*``; nothing without a best trial."""
    if best is None:
        return [], {}
    outcome, scenario, files = _nominal_run(spec, best.params, pool, -2, out_dir / "best", "best", plot)
    files += tune_report.overlays(out_dir, started.result if started is not None else None, outcome.result, plot)
    if scenario is None:
        return files, {}
    head = (f"# adcosim tune: the best trial ({best.number}) of {spec.scenario!r}, "
            + ", ".join(f"{p.key} = {p.text(best.params[p.key])}" for p in spec.params) + "\n")
    files.append(atomic_write_text(out_dir / "best.toml", head + scenario_to_toml(scenario)))
    return files, outcome.metrics


def tune(name_or_path="paper", *, out_dir, params: Sequence[str], objectives: Sequence[str],
         constraints: Sequence[str] = (), vary: Sequence[str] = (), samples: int | None = None,
         aggregate: str = "worst", sampler: str | None = None, seed: int = 0, trials: int = 50,
         overrides: Sequence[str] = (), fmu_dir="build/fmus", workers: int = 1, scheduler: str | None = None,
         resume: bool = False, plot=True, command: Sequence[str] | None = None, progress=False,
         diverge_above: float = 10.0) -> TuneOutcome:
    """Tune the parameters of a scenario (see the module docstring); the library call of ``adcosim tune``.

    Raises
    ------
    ScenarioError
        Any option wrong (:func:`orchestration.studies.tune_spec.tune_spec`), the folder not
        adcosim's, ``--resume`` meeting another tuning: nothing run or written then.
    """
    formats = figure_formats(plot)
    probe = Study(str(name_or_path), tuple(overrides), [], ())
    fmus = study_fmus(probe, fmu_dir)
    spec = tune_spec(name_or_path, params=params, objectives=objectives, constraints=constraints, vary=vary,
                     samples=samples, aggregate=aggregate, sampler=sampler, seed=seed, trials=trials,
                     overrides=overrides, fmus=fmus, diverge_above=diverge_above)
    out_dir = _prepare(out_dir, spec, resume, formats)
    files = _write_inputs(out_dir, spec, command)
    journal = _Journal(out_dir / JOURNAL)
    batch = max(1, math.ceil((workers or 1) / len(spec.samples)))
    try:
        study = _open_study(spec, journal)
        shown = TuneProgress(spec.trials, _finished(study), enabled=None if progress else False)
        with CasePool(workers, scheduler) as pool:
            started = _evaluate_start(spec, pool, out_dir, formats)
            try:
                ran = _search(study, spec, pool, batch, shown)
            finally:
                shown.close()
                rows, path = _write_trials(out_dir, study, spec)
                files.append(path)
            best = tune_report.best_trial(study, spec)
            best_files, best_metrics = _write_best(out_dir, spec, best, pool, formats, started[1])
    finally:
        journal.close()
    files += started[2] + best_files
    summary = tune_report.summary(spec, study, rows, best, started[0], best_metrics)
    files.append(atomic_write_text(out_dir / "summary.json", json.dumps(json_safe(summary), indent=2) + "\n"))
    files += tune_report.write_report(out_dir, spec, study, rows, summary, formats)
    return TuneOutcome(out_dir, rows, summary, files, ran)
