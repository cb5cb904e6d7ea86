"""Progress of long work on a terminal, and the wall time of a whole command.

One small module the commands share: :func:`start` (the CLI calls it once per command) sets
whether progress is drawn (stderr a terminal, no ``--quiet``) and starts the command's clock;
:func:`figure` reports each figure written (:func:`orchestration.reporting.plots.save_figure`
calls it, in whichever process draws); :func:`elapsed` is the wall time the command prints,
from its start to the end, figures included. The studies' per-case bar
(:class:`orchestration.studies.engine.StudyProgress`) asks :func:`drawing` whether to draw.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

__all__ = ["start", "drawing", "figure", "plan", "unplan", "done", "elapsed"]

_state = {"enabled": None, "started": time.perf_counter(), "figures": 0, "planned": 0, "width": 0}


def start(enabled: bool | None = None) -> None:
    """Start the command's clock; ``enabled``: draw progress (default: stderr is a terminal)."""
    _state.update(enabled=enabled, started=time.perf_counter(), figures=0, planned=0, width=0)


def plan(count: int = 1) -> None:
    """``count`` more figures are on their way (drawn in a worker process): the progress line
    counts them in its total, ``figure k/N``, until :func:`figure` reports each."""
    _state["planned"] += count


def unplan(count: int = 1) -> None:
    """``count`` planned figures drew nothing (a run without that figure)."""
    _state["planned"] = max(0, _state["planned"] - count)


def drawing() -> bool:
    """Whether progress is drawn: as :func:`start` said, else when stderr is a terminal."""
    enabled = _state["enabled"]
    return sys.stderr.isatty() if enabled is None else bool(enabled)


def figure(path, planned: bool = False) -> None:
    """Report a figure written (one line on a terminal, overwritten by the next): ``figure k/N``
    while figures are planned (:func:`plan`; ``planned``: this is one of them), else ``figure k``."""
    _state["figures"] += 1
    if planned:
        unplan()
    if drawing():
        k, pending = _state["figures"], _state["planned"]
        count = f"{k:>3}/{k + pending}" if pending or planned else f"{k:>3}"
        line = f"figure {count}: {Path(path).name[:60]}"
        sys.stderr.write("\r" + line + " " * max(0, _state["width"] - len(line)))  # no characters left behind
        _state["width"] = len(line)
        sys.stderr.flush()


def done() -> None:
    """End the progress line (before the command prints its summary)."""
    if drawing() and _state["figures"]:
        sys.stderr.write("\r" + " " * max(72, _state["width"]) + "\r")
        sys.stderr.flush()
    _state.update(figures=0, planned=0, width=0)


def elapsed() -> float:
    """Wall time since :func:`start` [s]."""
    return time.perf_counter() - _state["started"]
