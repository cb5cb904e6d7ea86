"""The markdown report of ``adcosim reproduce``: metrics tables and the paper's figures."""

from __future__ import annotations

import os
from pathlib import Path

from .results import atomic_write_text

__all__ = ["metrics_table", "write_report"]

_COLUMNS = (
    ("rms_e", "RMS e [rad]", "{:.4f}"),
    ("max_abs_e_last", "max abs e, last 5 s [rad]", "{:.4f}"),
    ("max_abs_v", "max abs v [N·m]", "{:.1f}"),
    ("chattering", "TV(v)/T [N·m/s]", "{:.0f}"),
)


def metrics_table(metrics: dict[str, dict]) -> str:
    """A markdown table, one row per run and joint, from ``SimulationResult.metrics()`` dicts.

    Empty when there are no metrics.
    """
    if not metrics:
        return ""
    head = "| run | joint | " + " | ".join(title for _, title, _ in _COLUMNS) + " | wall time [s] |"
    rule = "|" + "---|" * (len(_COLUMNS) + 3)
    rows = [head, rule]
    for label, m in metrics.items():
        for joint, values in m.get("joints", {}).items():
            cells = [fmt.format(values[key]) if values.get(key) is not None else "n/a"
                     for key, _, fmt in _COLUMNS]
            rows.append(f"| {label} | {joint[-1]} | " + " | ".join(cells) + f" | {m.get('wall_time_s', 0.0):.2f} |")
    return "\n".join(rows) + "\n"


def _figure_lines(figures, out_dir: Path):
    lines = []
    for caption, path in figures:
        rel = os.path.relpath(path, out_dir)
        lines.append(f"![{caption}]({rel})\n\n*{caption}*\n\n")
    return lines


def write_report(out_dir, sections: list[tuple[str, str, dict[str, dict], list]], intro: str = "") -> Path:
    """Write ``report.md`` into ``out_dir``.

    Parameters
    ----------
    out_dir : path-like
        Folder of the report; figure links are relative to it.
    sections : list of (title, text, metrics by run label, [(caption, png path), ...])
        One section per study (controller comparison, λ study...).
    intro : str
        Markdown placed under the title.
    """
    out_dir = Path(out_dir)
    parts = ["# adcosim: reproduction of the paper's simulation study\n\n", intro.strip() + "\n" if intro else ""]
    for title, text, metrics, figures in sections:
        parts.append(f"\n## {title}\n\n{text.strip()}\n\n" if text else f"\n## {title}\n\n")
        parts.append(metrics_table(metrics))
        parts.append("\n")
        parts.extend(_figure_lines(figures, out_dir))
    return atomic_write_text(out_dir / "report.md", "".join(parts))
