"""The markdown report of ``adcosim reproduce``: summary, the paper's claims checked, metrics, figures.

The report opens with a summary table (controller × max |e| over the last 5 s, RMS e,
chattering, max |v|) and the paper's qualitative claims, each with the criterion that
decides it, the measured values and whether it holds: the verdicts are computed from the
metrics here (:func:`paper_claims`), never written in advance. References to the model are
to ``docs/MODEL.md`` of the adcosim repository.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

from fmu_src.models import CONTROLLERS

from ..outputs.results import atomic_write_text

__all__ = ["Claim", "PAPER_WINDOW", "TRACKING_BOUND", "NO_CONVERGENCE_BOUND", "metrics_table", "summary_table",
           "paper_claims", "claims_table", "write_report"]

_COLUMNS = (
    ("rms_e", "RMS e{e}", "{:.4f}"),
    ("max_abs_e_last", "max abs e, last {window}{e}", "{:.4f}"),
    ("max_abs_v", "max abs v{v}", "{:.1f}"),
    ("chattering", "TV(v)/T{rate}", "{:.0f}"),
)

_SUMMARY = (
    ("max_abs_e_last", "max \\|e\\|, last {window}{e}", "{:.3g}"),
    ("rms_e", "RMS e{e}", "{:.3g}"),
    ("chattering", "chattering TV(v)/T{rate}", "{:.3g}"),
    ("max_abs_v", "max \\|v\\|{v}", "{:.4g}"),
)

PAPER_WINDOW = 5.0
"""s: the final window of the paper's claims; a run whose metrics window is shorter (a run
under 10 s, see :func:`orchestration.outputs.results.metrics_window`) is too short to judge them."""

TRACKING_BOUND = 0.05
"""rad: "A tracks" means max |e_i| over the last 5 s below this on both joints ("a few
hundredths of a rad", docs/MODEL.md §7) and below the other controllers' on each joint."""

NO_CONVERGENCE_BOUND = 0.5
"""rad: "PD does not converge" means max |e_i| over the last 5 s at or above this on at least one
joint ("errors of the order of 1 rad", docs/MODEL.md §7)."""


@dataclass(frozen=True)
class Claim:
    """A qualitative claim of the paper, its criterion, what was measured and whether it holds."""

    claim: str
    criterion: str
    measured: str
    holds: bool | None  # None: cannot be decided (a run is missing, or too short)
    short: bool = False  # the runs are shorter than the paper's window: too short to judge


def _channels(m: Mapping) -> list[Mapping]:
    """A run's per-channel metrics, in channel order."""
    return list(m.get("channels", {}).values())


def _value(m: Mapping, channel: int, key: str) -> float | None:
    """Metric ``key`` of the ``channel``-th channel (1-based) of a run, None if absent."""
    channels = _channels(m)
    return channels[channel - 1].get(key) if 0 < channel <= len(channels) else None


def _units(metrics: Mapping[str, Mapping]) -> dict[str, str]:
    """The header texts of the units and window of a set of runs: `` [rad]`` or "" (none declared)."""
    first = next((c for m in metrics.values() for c in _channels(m)), {})
    e, v = first.get("e_unit", ""), first.get("v_unit", "")
    windows = sorted({c.get("window_s") for m in metrics.values() for c in _channels(m)} - {None})
    return {"e": f" [{_unit(e)}]" if e else "", "v": f" [{_unit(v)}]" if v else "",
            "rate": f" [{_unit(v)}/s]" if v else "",
            "window": f"{windows[0]:g} s" if len(windows) == 1 else "final window"}


def _unit(text: str) -> str:
    return text.replace("N.m", "N·m")


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"


def metrics_table(metrics: dict[str, dict]) -> str:
    """A markdown table, one row per run and channel, from ``SimulationResult.metrics()`` dicts.

    Empty when there are no metrics.
    """
    if not metrics:
        return ""
    units = _units(metrics)
    head = "| run | channel | " + " | ".join(title.format(**units) for _, title, _ in _COLUMNS) + " | wall time [s] |"
    rule = "|" + "---|" * (len(_COLUMNS) + 3)
    rows = [head, rule]
    for label, m in metrics.items():
        for name, values in m.get("channels", {}).items():
            cells = [fmt.format(values[key]) if values.get(key) is not None else "n/a"
                     for key, _, fmt in _COLUMNS]
            rows.append(f"| {label} | {name} | " + " | ".join(cells) + f" | {m.get('wall_time_s', 0.0):.2f} |")
    return "\n".join(rows) + "\n"


def summary_table(metrics: Mapping[str, Mapping], labels: Mapping[str, str] | None = None) -> str:
    """Controller × (max |e| over the final window, RMS e, chattering, max |v|), each cell the
    channels' values in order ("joint 1 / joint 2")."""
    if not metrics:
        return ""
    units = _units(metrics)
    names = list(dict.fromkeys(n for m in metrics.values() for n in m.get("channels", {})))
    head = "| controller | " + " | ".join(title.format(**units) for _, title, _ in _SUMMARY) + " |"
    rows = [head, "|---" * (len(_SUMMARY) + 1) + "|"]
    for key, m in metrics.items():
        cells = []
        for metric, _, fmt in _SUMMARY:
            values = [m.get("channels", {}).get(n, {}).get(metric) for n in names]
            cells.append(" / ".join("n/a" if v is None else fmt.format(v) for v in values))
        rows.append(f"| {(labels or {}).get(key, key)} | " + " | ".join(cells) + " |")
    return "\n".join(rows) + f"\n\nEach cell: {' / '.join(names)}. Chattering: total variation of v per second.\n"


def paper_claims(by_model: Mapping[str, Mapping], lambda_runs: Sequence[Mapping] = ()) -> list[Claim]:
    """The paper's qualitative claims decided from the metrics.

    Parameters
    ----------
    by_model : mapping of controller model identifier -> ``SimulationResult.metrics()``
        The controller comparison (``AdaptiveController``, ``PDController``, ``NeuralController``).
    lambda_runs : sequence of metrics dicts
        The λ study in the paper's order, λ decreasing.

    Returns
    -------
    list of Claim
        A tracks; PD does not converge; the neural baseline chatters most; a smaller λ tracks
        less tightly (when ``lambda_runs`` is given).
    """
    a, pd, nn = (by_model.get(CONTROLLERS[k].identifier) for k in ("adaptive", "pd", "neural"))
    claims = _paper_claims(a, pd, nn, lambda_runs)
    windows = [c.get("window_s") for m in [*by_model.values(), *lambda_runs] for c in _channels(m)]
    shortest = min((w for w in windows if w is not None), default=None)
    if shortest is not None and shortest < PAPER_WINDOW - 1e-9:
        return [Claim(c.claim, c.criterion, c.measured + f" (window {shortest:g} s)", None, short=True)
                for c in claims]
    return claims


def _paper_claims(a, pd, nn, lambda_runs) -> list[Claim]:
    claims = []

    if a is None:
        claims.append(Claim("Controller A tracks", "", "controller A did not run", None))
    else:
        finals = [_value(a, j, "max_abs_e_last") for j in (1, 2)]
        others = {name: m for name, m in (("PD", pd), ("neural", nn)) if m is not None}
        smallest = all(finals[j - 1] is not None and all(
            (_value(m, j, "max_abs_e_last") or float("inf")) > finals[j - 1] for m in others.values())
            for j in (1, 2))
        holds = all(f is not None and f < TRACKING_BOUND for f in finals) and smallest
        measured = f"A: {_fmt(finals[0])} / {_fmt(finals[1])} rad" + "".join(
            f"; {name}: {_fmt(_value(m, 1, 'max_abs_e_last'))} / {_fmt(_value(m, 2, 'max_abs_e_last'))} rad"
            for name, m in others.items())
        claims.append(Claim(
            "Controller A tracks (|e| of a few hundredths of a rad after the transient)",
            f"max |e_i| over the last 5 s < {TRACKING_BOUND:g} rad on both joints, and the smallest of the "
            "controllers on each joint", measured, holds))

    if pd is None:
        claims.append(Claim("PD does not converge", "", "PD did not run", None))
    else:
        finals = [_value(pd, j, "max_abs_e_last") for j in (1, 2)]
        holds = any(f is not None and f >= NO_CONVERGENCE_BOUND for f in finals)
        claims.append(Claim(
            "PD does not converge (errors of the order of 1 rad)",
            f"max |e_i| over the last 5 s ≥ {NO_CONVERGENCE_BOUND:g} rad on at least one joint",
            f"PD: {_fmt(finals[0])} / {_fmt(finals[1])} rad", holds))

    present = {name: m for name, m in (("A", a), ("PD", pd), ("neural", nn)) if m is not None}
    if nn is None or len(present) < 2:
        claims.append(Claim("The neural baseline chatters most", "", "the neural baseline or its rivals did not run",
                            None))
    else:
        holds = all((_value(nn, j, "chattering") or 0.0) > max((_value(m, j, "chattering") or 0.0)
                                                               for name, m in present.items() if name != "neural")
                    for j in (1, 2))
        measured = "; ".join(f"{name}: {_fmt(_value(m, 1, 'chattering'))} / {_fmt(_value(m, 2, 'chattering'))} N·m/s"
                             for name, m in present.items())
        claims.append(Claim("The neural baseline chatters most",
                            "its chattering index TV(v)/T is the largest of the controllers on each joint",
                            measured, holds))

    if len(lambda_runs) >= 2:
        rms = [[_value(m, j, "rms_e") for m in lambda_runs] for j in (1, 2)]
        holds = all(all(x is not None for x in series) and all(b > a for a, b in zip(series, series[1:]))
                    for series in rms)
        measured = "; ".join(f"joint {j}: " + " → ".join(_fmt(x) for x in series) + " rad"
                             for j, series in zip((1, 2), rms))
        claims.append(Claim("A smaller sliding-surface slope λ tracks less tightly (docs/MODEL.md §4)",
                            "RMS e_i grows at every step down in λ, on both joints", measured, holds))
    return claims


def claims_table(claims: Sequence[Claim]) -> str:
    """The claims as a markdown table: claim, criterion, measured (joint 1 / joint 2), verdict."""
    if not claims:
        return ""
    verdict = {True: "**holds**", False: "**does not hold**", None: "not decided"}
    rows = ["| paper's claim | criterion | measured (joint 1 / joint 2) | verdict |", "|---|---|---|---|"]
    cell = lambda text: text.replace("|", "\\|")  # noqa: E731
    rows += [f"| {cell(c.claim)} | {cell(c.criterion)} | {cell(c.measured)} | "
             f"{f'too short to judge (the paper judges the last {PAPER_WINDOW:g} s of 20 s)' if c.short else verdict[c.holds]} |"
             for c in claims]
    return "\n".join(rows) + "\n"


def _figure_lines(figures, out_dir: Path):
    lines = []
    for caption, path in figures:
        rel = os.path.relpath(path, out_dir)
        if Path(path).suffix == ".pdf":
            lines.append(f"[{caption} (PDF)]({rel})\n\n")
        else:
            lines.append(f"![{caption}]({rel})\n\n*{caption}*\n\n")
    return lines


def write_report(out_dir, sections: list[tuple[str, str, dict[str, dict], list]], intro: str = "",
                 summary: tuple[Mapping[str, Mapping], Mapping[str, str]] | None = None,
                 claims: Sequence[Claim] = ()) -> Path:
    """Write ``report.md`` into ``out_dir``.

    Parameters
    ----------
    out_dir : path-like
        Folder of the report; figure links are relative to it.
    sections : list of (title, text, metrics by run label, [(caption, figure path), ...])
        One section per study (controller comparison, λ study...).
    intro : str
        Markdown placed under the title.
    summary : (metrics by key, label by key), optional
        The controller comparison for the opening summary table (:func:`summary_table`).
    claims : sequence of Claim
        The paper's claims decided from the metrics (:func:`paper_claims`).
    """
    out_dir = Path(out_dir)
    parts = ["# adcosim: reproduction of the paper's simulation study\n\n"]
    if summary is not None and summary[0]:
        parts.append("## Summary\n\n" + summary_table(*summary) + "\n")
    if claims:
        parts.append("### The paper's claims against what was measured\n\n" + claims_table(claims) + "\n")
    if intro:
        parts.append(intro.strip() + "\n")
    for title, text, metrics, figures in sections:
        parts.append(f"\n## {title}\n\n{text.strip()}\n\n" if text else f"\n## {title}\n\n")
        parts.append(metrics_table(metrics))
        parts.append("\n")
        parts.extend(_figure_lines(figures, out_dir))
    return atomic_write_text(out_dir / "report.md", "".join(parts))
