"""A tuning's result: its best trial (or Pareto front), ``summary.json``, ``report.md`` and figures.

:func:`best_trial` picks the best finished trial: one objective, the smallest value among the
feasible trials (those meeting every ``--constraint``; if none does, the one violating them
least, marked ``feasible: false``); two objectives, the knee of the feasible Pareto front (each
objective scaled to [0, 1] over the front, the smallest sum). Ties go to the earlier trial.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..reporting import plots
from ..outputs.results import atomic_write_text
from .tune_spec import TuneSpec

from optuna.trial import TrialState

__all__ = ["best_trial", "pareto_front", "summary", "write_report", "figure_names", "run_file_names", "change_text", "RUN_FIGURES", "overlays"]

_RUN_FILES = ("results.csv", "metrics.json", "scenario.toml", "run.json")
RUN_FIGURES = ("tracking_error", "control")
"""The figures of the ``start/`` and ``best/`` runs (the report shows them side by side)."""


def run_file_names(formats) -> list[str]:
    """The files of the ``start/`` and ``best/`` runs (results, metrics, provenance, figures)."""
    return [*_RUN_FILES, *(f"{stem}.{fmt}" for stem in RUN_FIGURES for fmt in formats)]


def _stems(spec: TuneSpec) -> list[str]:
    stems = ["tune_history", *(f"tune_{p.key}" for p in spec.params), *(f"tune_{f}" for f in RUN_FIGURES)]
    return stems + (["tune_pareto"] if len(spec.objectives) == 2 else [])


def overlays(out_dir: Path, start, best, formats) -> list[Path]:
    """``tune_tracking_error`` and ``tune_control``: the nominal runs of the start and of the
    best values overlaid (each a :class:`~orchestration.outputs.results.SimulationResult` or None)."""
    results = {label: r for label, r in (("start", start), ("best", best)) if r is not None}
    if not formats or len(results) < 2:
        return []
    return [path for f in RUN_FIGURES for path in plots.plot_overlay(
        results, f, Path(out_dir) / f"tune_{f}", title=f"start and best values ({f.replace('_', ' ')})",
        formats=formats)]


def figure_names(spec: TuneSpec, formats) -> list[str]:
    """The figure files :func:`write_report` draws for ``spec`` in ``formats``."""
    return [f"{stem}.{fmt}" for stem in _stems(spec) for fmt in formats]


def _violation(trial) -> float:
    return sum(max(0.0, c) for c in trial.constraints.values())


def _complete(study) -> list:
    return sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number)


def pareto_front(trials) -> list:
    """The trials no other trial dominates (at most as large in both objectives, smaller in one)."""
    front = []
    for t in trials:
        a = t.values
        if not any(all(b <= x for b, x in zip(o.values, a)) and any(b < x for b, x in zip(o.values, a))
                   for o in trials if o is not t):
            front.append(t)
    return front


def best_trial(study, spec: TuneSpec):
    """The best finished trial (see the module docstring), or None if no trial finished."""
    done = _complete(study)
    if not done:
        return None
    feasible = [t for t in done if _violation(t) == 0.0]
    if not feasible:
        return min(done, key=lambda t: (_violation(t), t.number))
    if len(spec.objectives) == 1:
        return min(feasible, key=lambda t: (t.values[0], t.number))
    front = pareto_front(feasible)
    values = np.array([t.values for t in front], dtype=float)
    span = np.ptp(values, axis=0)
    scaled = (values - values.min(axis=0)) / np.where(span > 0, span, 1.0)
    return front[int(np.argmin(scaled.sum(axis=1)))]


def _improvement(start, best) -> float | None:
    if start is None or best is None or not math.isfinite(start) or start == 0:
        return None
    return (start - best) / abs(start)


def change_text(gain: float | None) -> str:
    """A relative change from the start as words: ``12.3 % lower``, ``4.1 % higher``, ``–``."""
    if gain is None:
        return "–"
    return f"{100 * abs(gain):.1f} % {'lower' if gain >= 0 else 'higher'}"


def summary(spec: TuneSpec, study, rows, best, start, best_nominal: dict) -> dict:
    """The content of ``summary.json``: definition, counts, start, best, improvement, Pareto front."""
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "failed", "diverged", "interrupted")}
    start_values = dict(zip(spec.objectives, start.values)) if start is not None and start.status == "ok" else None
    out = {**spec.definition(), "counts": counts, "trials_finished": counts["ok"] + counts["failed"] + counts["diverged"],
           "start": {"params": {p.key: spec.start.get(p.key) for p in spec.params}, "objectives": start_values,
                     "metrics": start.metrics if start_values is not None else None,
                     "status": None if start is None else start.status, "reason": "" if start is None else start.reason},
           "best": None}
    if best is not None:
        objectives = dict(zip(spec.objectives, best.values))
        out["best"] = {"number": best.number, "params": dict(best.params), "objectives": objectives,
                       "metrics": best.user_attrs.get("metrics", {}), "feasible": _violation(best) == 0.0,
                       "nominal_metrics": best_nominal,
                       "improvement": {m: _improvement((start_values or {}).get(m), v) for m, v in objectives.items()}}
    if len(spec.objectives) == 2:
        feasible = [t for t in _complete(study) if _violation(t) == 0.0]
        out["pareto"] = [{"number": t.number, "params": dict(t.params), "objectives": dict(zip(spec.objectives, t.values))}
                         for t in sorted(pareto_front(feasible), key=lambda t: t.values[0])]
    return out


def _figures(out_dir: Path, spec: TuneSpec, study, summary_: dict, formats) -> list[Path]:
    """History, each parameter against the (first) objective, and the Pareto front."""
    done = _complete(study)
    if not formats or not done:
        return []
    numbers = np.array([t.number for t in done])
    failed = study.get_trials(deepcopy=False, states=(TrialState.PRUNED,))
    files = []
    for j, metric in enumerate(spec.objectives[:1]):
        values = np.array([t.values[j] for t in done])
        feasible = np.array([_violation(t) == 0.0 for t in done])
        files += plots.plot_tune_history(numbers, values, feasible, out_dir / "tune_history", formats, metric=metric,
                                         title=f"{metric} per trial ({spec.sampler}) and the best so far")
        for p in spec.params:
            x = np.array([float(t.params[p.key]) for t in done])
            xf = np.array([float(t.params[p.key]) for t in failed if p.key in t.params])
            files += plots.plot_tune_parameter(x, values, xf, out_dir / f"tune_{p.key}.png", formats, parameter=p.key,
                                               metric=metric, log=p.log, title=f"{metric} against {p.key}")
    if len(spec.objectives) == 2:
        front = {item["number"] for item in summary_.get("pareto", [])}
        values = np.array([t.values for t in done])
        chosen = (summary_.get("best") or {}).get("number")
        files += plots.plot_tune_pareto(values, np.array([t.number in front for t in done]), out_dir / "tune_pareto",
                                        formats, metrics=spec.objectives, title="the trials and their Pareto front",
                                        best=next((k for k, t in enumerate(done) if t.number == chosen), None))
    return files


def _table(header, rows) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]


def _number(value) -> str:
    return "–" if value is None else f"{value:.6g}" if isinstance(value, float) else str(value)


def _searched(spec: TuneSpec, summary_: dict) -> list[str]:
    best = summary_.get("best") or {}
    rows = [(f"`{p.key}`", f"[{p.low:g}, {p.high:g}]", "log" if p.log else "linear",
             "integer" if p.integer else "real", _number(spec.start.get(p.key)),
             _number((best.get("params") or {}).get(p.key))) for p in spec.params]
    lines = ["## What was searched, and how", ""]
    lines += _table(("parameter", "range", "scale", "type", "start", "best"), rows)
    how = (f"{spec.trials} trials, Optuna's {spec.sampler} sampler, seed {spec.seed}; each trial minimises "
           + " and ".join(f"`{m}`" for m in spec.objectives) + " at the worst channel")
    if spec.robust:
        how += (f", {spec.aggregate} over the same {len(spec.samples)} Monte Carlo plants ("
                + ", ".join(f"`{k}` ~ {d}" for k, d in spec.vary.items()) + ")")
    if spec.constraints:
        how += "; subject to " + ", ".join(f"`{c.name}`" for c in spec.constraints)
    counts = summary_["counts"]
    return lines + ["", how + ".", "", f"Trials: {counts['ok']} ok, {counts['failed']} failed, "
                    f"{counts['diverged']} diverged, {counts['interrupted']} interrupted.", ""]


def _result(spec: TuneSpec, summary_: dict) -> list[str]:
    best, start = summary_.get("best"), summary_["start"]
    lines = ["## Result", ""]
    if best is None:
        return lines + ["No trial finished: see the reasons in `trials.csv`.", ""]
    rows = []
    for m in spec.objectives:
        gain = best["improvement"].get(m)
        rows.append((f"`{m}`", _number((start["objectives"] or {}).get(m)), _number(best["objectives"][m]),
                     change_text(gain)))
    for c in spec.constraints:
        was, now = (start["metrics"] or {}).get(c.metric), best["metrics"].get(c.metric)
        rows.append((f"`{c.name}` (constraint)", _number(was), _number(now),
                     "met" if now is not None and now <= c.bound else "violated"))
    lines += [f"Best trial: {best['number']}" + ("" if best["feasible"] else " (no trial met every constraint: "
                                                 "the one violating them least)") + ".", ""]
    lines += _table(("objective", "start", "best", "better by"), rows)
    return lines + ["", "`best.toml` is the scenario with the best values: `adcosim run best.toml` reproduces it"
                    + (" on the nominal plant." if spec.robust else ", its metrics bit for bit."), ""]


def write_report(out_dir: Path, spec: TuneSpec, study, rows, summary_: dict, formats) -> list[Path]:
    """``report.md`` with its figures (history, parameters, Pareto front, start beside best)."""
    files = _figures(out_dir, spec, study, summary_, formats)
    fmt = "png" if "png" in formats else (formats[0] if formats else None)
    lines = [f"# Tuning `{spec.scenario}`", "", *_searched(spec, summary_), *_result(spec, summary_)]
    if fmt:
        lines += ["## Optimisation history", "", f"![history](tune_history.{fmt})", "",
                  "## Each parameter against the objective", ""]
        lines += [f"![{p.key}](tune_{p.key}.{fmt})" for p in spec.params] + [""]
        if len(spec.objectives) == 2:
            lines += ["## Pareto front", "", f"![Pareto front](tune_pareto.{fmt})", ""]
            lines += _table(("trial", *spec.objectives), [(t["number"], *(_number(t["objectives"][m]) for m in spec.objectives))
                                                          for t in summary_.get("pareto", [])]) + [""]
        lines += ["## The best run beside the start (nominal plant)", "",
                  *(f"![start and best: {f}](tune_{f}.{fmt})" for f in RUN_FIGURES), ""]
        lines += _table(("start", "best"), [(f"![start {f}](start/{f}.{fmt})", f"![best {f}](best/{f}.{fmt})")
                                            for f in RUN_FIGURES]) + [""]
    files.append(atomic_write_text(out_dir / "report.md", "\n".join(lines)))
    return files
