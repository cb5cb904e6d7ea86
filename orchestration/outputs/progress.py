"""Progress of long work on a terminal, and the wall time of a whole command: every progress
line adcosim draws is drawn here.

:func:`start` (the CLI calls it once per command) sets whether progress is drawn (stderr a
terminal, no ``--quiet``) and starts the command's clock; :func:`figure` reports each figure
written (:func:`orchestration.reporting.plots.save_figure` calls it, in whichever process
draws); :func:`elapsed` is the wall time the command prints, from its start to the end,
figures included. :class:`ProgressBar` is one run's bar, :class:`StudyProgress` a study's line
(cases done, failures, ETA); :func:`print_metrics` and :func:`wall_time_text` are the lines a
command prints at its end.
"""

from __future__ import annotations

import contextlib
import io
import sys
import time
from pathlib import Path

__all__ = ["start", "drawing", "figure", "plan", "unplan", "done", "elapsed", "ProgressBar", "wall_time_text",
           "print_metrics", "quiet", "StudyProgress"]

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


def wall_time_text(simulation: float | None = None) -> str:
    """``wall time 3.21 s`` of the whole command so far (figures included), with the
    simulation's own share when given; ends the figures' progress line."""
    done()
    share = f" (simulation {simulation:.2f} s)" if simulation is not None else ""
    return f"wall time {elapsed():.2f} s{share}"


def print_metrics(label, metrics):
    """One line per channel, with the units the model descriptions declare (none where none is)."""
    done()
    for name, m in metrics.get("channels", {}).items():
        e = f" {m['e_unit']}" if m.get("e_unit") else ""
        v = f" {m['v_unit']}" if m.get("v_unit") else ""
        print(f"{label:<28} {name}: RMS e = {m['rms_e']:.4f}{e}, max |e| (last {m['window_s']:g} s) = "
              f"{m['max_abs_e_last']:.4f}{e}, max |v| = {m['max_abs_v']:.1f}{v}")


class ProgressBar:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    quiet = False
    """Set by ``--quiet``: no bar at all."""

    def __init__(self, stream=None, width=30):
        self.stream = stream or sys.stderr
        self.width = width
        self.enabled = self.stream.isatty() and not self.quiet

    def __call__(self, label):
        """A progress callback ``(k, n)`` for the run called ``label`` (None when disabled)."""
        if not self.enabled:
            return None
        start = time.perf_counter()

        def update(k, n):
            frac = k / n if n else 1.0
            filled = int(round(frac * self.width))
            bar = "#" * filled + "." * (self.width - filled)
            end = "\n" if k >= n else ""
            self.stream.write(f"\r{label[:40]:<40} [{bar}] {frac:4.0%} {time.perf_counter() - start:5.1f} s{end}")
            self.stream.flush()

        return update


@contextlib.contextmanager
def quiet(enabled: bool = True):
    """``--quiet``: no progress bar and nothing on stdout while the command runs (errors go to stderr)."""
    if not enabled:
        yield
        return
    ProgressBar.quiet = True
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        ProgressBar.quiet = False


class StudyProgress:
    """One progress line for the whole study: cases done, failures, ETA (stderr, a terminal).

    Parameters
    ----------
    total : int
        Cases in the study.
    resumed : int
        Cases already done before this session (counted as done, not in the ETA).
    stream : file, optional
        Default ``sys.stderr``.
    enabled : bool, optional
        Default: only when ``stream`` is a terminal.
    """

    def __init__(self, total: int, resumed: int = 0, stream=None, enabled: bool | None = None, width=24,
                 label: str = "study"):
        self.stream = stream or sys.stderr
        self.enabled = (drawing() if stream is None else self.stream.isatty()) if enabled is None else enabled
        self.total, self.resumed, self.width, self.label = total, resumed, width, label
        self.done, self.failed, self.diverged = resumed, 0, 0
        self.start = time.perf_counter()
        self._drawn = 0  # length of the line on the terminal: a shorter one is padded over it

    def text(self) -> str:
        """The current line (without carriage return)."""
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(frac * self.width))
        ran = self.done - self.resumed
        left = self.total - self.done
        elapsed = time.perf_counter() - self.start
        eta = "--" if ran == 0 else _duration(elapsed / ran * left)
        return (f"{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} cases, "
                f"{self.failed} failed, {self.diverged} diverged, elapsed {_duration(elapsed)}, ETA {eta}")

    def update(self, outcome) -> None:
        """Count one finished case (an :class:`orchestration.studies.parallel.CaseOutcome`) and redraw."""
        self.done += 1
        self.failed += outcome.status == "failed"
        self.diverged += outcome.status == "diverged"
        self.draw()

    def draw(self, end: str = "") -> None:
        if self.enabled:
            line = self.text()
            self.stream.write("\r" + line + " " * max(0, self._drawn - len(line)) + end)
            self._drawn = 0 if end else len(line)
            self.stream.flush()

    def close(self) -> None:
        self.draw("\n")


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    if seconds < 3600:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds // 3600}h{seconds // 60 % 60:02d}m"
