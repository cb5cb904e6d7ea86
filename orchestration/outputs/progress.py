"""Progress of long work on a terminal, and the wall time of a whole command.

One small module the commands share: :func:`start` (the CLI calls it once per command) sets
whether progress is drawn (stderr a terminal, no ``--quiet``) and starts the command's clock;
:func:`figure` reports each figure written (:func:`orchestration.outputs.plots.save_figure`
calls it, in whichever process draws); :func:`elapsed` is the wall time the command prints,
from its start to the end, figures included. The studies' per-case bar
(:class:`orchestration.studies.engine.StudyProgress`) asks :func:`drawing` whether to draw.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

__all__ = ["start", "drawing", "figure", "done", "elapsed"]

_state = {"enabled": None, "started": time.perf_counter(), "figures": 0}


def start(enabled: bool | None = None) -> None:
    """Start the command's clock; ``enabled``: draw progress (default: stderr is a terminal)."""
    _state.update(enabled=enabled, started=time.perf_counter(), figures=0)


def drawing() -> bool:
    """Whether progress is drawn: as :func:`start` said, else when stderr is a terminal."""
    enabled = _state["enabled"]
    return sys.stderr.isatty() if enabled is None else bool(enabled)


def figure(path) -> None:
    """Report a figure written (one line on a terminal, overwritten by the next)."""
    _state["figures"] += 1
    if drawing():
        sys.stderr.write(f"\rfigure {_state['figures']:>3}: {Path(path).name[:60]:<60}")
        sys.stderr.flush()


def done() -> None:
    """End the progress line (before the command prints its summary)."""
    if drawing() and _state["figures"]:
        sys.stderr.write("\r" + " " * 72 + "\r")
        sys.stderr.flush()
    _state["figures"] = 0


def elapsed() -> float:
    """Wall time since :func:`start` [s]."""
    return time.perf_counter() - _state["started"]
