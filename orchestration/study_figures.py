"""Figures of a study from its table of per-case metrics (``runs.csv`` rows).

Minimal figures called through one function, :func:`write_study_figures` (via
:func:`orchestration.study.study_figures`), so another plotting module can take their place:

``study_max_e.png``
    Distribution (box plot) of ``max |e|`` over the last 5 s per controller, both joints.
``study_max_e_vs_<parameter>.png``
    ``max |e1|`` over the last 5 s against each varied parameter, one colour per controller.
``study_success.png``
    Success rate per controller (ok / cases), with the failed and diverged counts.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

from matplotlib.figure import Figure

__all__ = ["write_study_figures"]


def _save(fig: Figure, path: Path) -> Path:
    from .plots import _save as save  # one atomic PNG writer

    return save(fig, path)


def _ok_values(rows, controller, column):
    return [float(r[column]) for r in rows
            if r["controller"] == controller and r["status"] == "ok" and r.get(column, "") != ""]


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def write_study_figures(rows: Sequence[dict], columns: Sequence[str], controllers: Sequence[str],
                        out_dir: Path) -> list[Path]:
    """Write the study figures into ``out_dir``; returns their paths.

    Parameters
    ----------
    rows : sequence of dict
        ``runs.csv`` rows (text values).
    columns : sequence of str
        The varied parameters (columns of ``rows``).
    controllers : sequence of str
        In the order to show them.
    """
    files = []
    controllers = list(controllers)
    if any(_ok_values(rows, c, "joint1.max_abs_e_last") for c in controllers):
        fig = Figure(figsize=(4 + 1.4 * len(controllers), 4), layout="constrained")
        axes = fig.subplots(1, 2, sharey=True)
        for i, ax in enumerate(axes, start=1):
            data = [_ok_values(rows, c, f"joint{i}.max_abs_e_last") for c in controllers]
            shown = [(c, d) for c, d in zip(controllers, data) if d]
            ax.boxplot([d for _, d in shown], showfliers=True)
            ax.set_xticks(range(1, len(shown) + 1), [c for c, _ in shown])
            ax.set_yscale("log")
            ax.set_title(f"joint {i}")
            ax.grid(True, which="both", alpha=0.3)
        axes[0].set_ylabel("max |e| over the last 5 s [rad] (ok cases)")
        files.append(_save(fig, out_dir / "study_max_e.png"))

    for column in columns:
        fig = Figure(figsize=(6, 4), layout="constrained")
        ax = fig.subplots()
        drawn = False
        for c in controllers:
            points = [(_number(r.get(column)), float(r["joint1.max_abs_e_last"])) for r in rows
                      if r["controller"] == c and r["status"] == "ok" and r.get("joint1.max_abs_e_last")]
            points = [(x, y) for x, y in points if x is not None]
            if points:
                ax.scatter(*zip(*points), s=12, alpha=0.7, label=c)
                drawn = True
        if not drawn:
            continue
        ax.set_yscale("log")
        ax.set_xlabel(column)
        ax.set_ylabel("max |e1| over the last 5 s [rad]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", column)
        files.append(_save(fig, out_dir / f"study_max_e_vs_{safe}.png"))

    fig = Figure(figsize=(2 + 1.4 * len(controllers), 3.5), layout="constrained")
    ax = fig.subplots()
    rates, notes = [], []
    for c in controllers:
        mine = [r for r in rows if r["controller"] == c]
        ok = sum(r["status"] == "ok" for r in mine)
        rates.append(ok / len(mine) if mine else 0.0)
        notes.append(f"{ok}/{len(mine)}")
    bars = ax.bar(controllers, rates, color="tab:green")
    for bar, note in zip(bars, notes):
        ax.annotate(note, (bar.get_x() + bar.get_width() / 2, bar.get_height()), ha="center", va="bottom")
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("success rate (ok / cases)")
    files.append(_save(fig, out_dir / "study_success.png"))
    return files
