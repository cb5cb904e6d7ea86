"""Figures of the paper's section 4, for one run and as overlays of several runs.

The only module that imports matplotlib. It uses the object-oriented API
(:class:`matplotlib.figure.Figure`), so no GUI backend and no global pyplot state are
involved, and every PNG is written atomically (temporary file, then :func:`os.replace`).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from matplotlib.figure import Figure

__all__ = ["FIGURES", "plot_run", "plot_overlay", "plot_channels"]

FIGURES = {
    "tracking_error": ("e{i}", "tracking error $e_{i}$ [rad]"),
    "control": ("v{i}", "controller output $v_{i}$ [N·m]"),
    "weights": ("W_hat{i}", r"adaptive weight $\hat W_{i}$"),
}
"""Figure name -> (controller variable pattern, y-axis label), one panel per joint."""


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _columns(result, controller: str | None):
    controller = controller or result.controller_instance()
    if controller is None:
        raise ValueError("the result has no controller columns (e1, v1)")
    return controller


def plot_overlay(results: dict, figure: str, path, title: str = "", controllers: dict | None = None) -> Path | None:
    """One figure of :data:`FIGURES` with every run overlaid, one panel per joint.

    Parameters
    ----------
    results : dict of str -> SimulationResult
        Runs by legend label.
    figure : str
        A key of :data:`FIGURES`.
    path : path-like
        PNG file to write.
    title : str
        Figure title.
    controllers : dict of str -> str, optional
        Controller instance per label (default: found from each result's columns).

    Returns
    -------
    Path or None
        The file written, or None when no run has the variable (e.g. PD has no weights).
    """
    pattern, ylabel = FIGURES[figure]
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    drawn = False
    for label, result in results.items():
        controller = _columns(result, (controllers or {}).get(label))
        for i, ax in enumerate(axes, start=1):
            name = f"{controller}.{pattern.format(i=i)}"
            if name in result:
                ax.plot(result.time, result[name], label=label, linewidth=0.9)
                drawn = True
    if not drawn:
        return None
    for i, ax in enumerate(axes, start=1):
        ax.set_ylabel(ylabel.format(i=i))
        ax.grid(True, alpha=0.3)
        ax.set_title(f"joint {i}", fontsize=9, loc="left")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    return _save(fig, Path(path))


def plot_tracking(result, path, controller: str | None = None, plant: str = "plant",
                  reference: str = "reference", title: str = "") -> Path | None:
    """Joint angles against the reference, one panel per joint."""
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for i, ax in enumerate(axes, start=1):
        q, yd = f"{plant}.q{i}", f"{reference}.yd{i}"
        if q not in result:
            return None
        ax.plot(result.time, result[q], label=f"$q_{i}$", linewidth=0.9)
        if yd in result:
            ax.plot(result.time, result[yd], "--", label=f"$y_{{d{i}}}$", linewidth=0.9)
        ax.set_ylabel(f"joint {i} [rad]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    return _save(fig, Path(path))


def plot_run(result, out_dir, label: str = "", controller: str | None = None) -> list[Path]:
    """The figures of one run (tracking error, control, weights, tracking) into ``out_dir``."""
    out_dir = Path(out_dir)
    written = []
    for figure in FIGURES:
        path = plot_overlay({label or "run": result}, figure, out_dir / f"{figure}.png", title=label,
                            controllers={label or "run": controller} if controller else None)
        if path is not None:
            written.append(path)
    path = plot_tracking(result, out_dir / "tracking.png", title=label)
    if path is not None:
        written.append(path)
    return written


def plot_channels(results: dict, path, channels: int, variable: str = "e", ylabel: str = "tracking error $e_{i}$",
                  title: str = "", controller: str = "controller") -> Path:
    """``controller.<variable><i>`` of every run overlaid, one panel per channel (m channels).

    For the shaped FMUs of any number of channels (docs/OWN_PLANT.md); units are the plant's.
    """
    fig = Figure(figsize=(8, 1.9 * channels + 1.2), layout="constrained")
    axes = fig.subplots(channels, 1, sharex=True, squeeze=False)[:, 0]
    for label, result in results.items():
        for i, ax in enumerate(axes, start=1):
            ax.plot(result.time, result[f"{controller}.{variable}{i}"], label=label, linewidth=0.9)
    for i, ax in enumerate(axes, start=1):
        ax.set_ylabel(ylabel.format(i=i))
        ax.grid(True, alpha=0.3)
        ax.set_title(f"channel {i}", fontsize=9, loc="left")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    return _save(fig, Path(path))
