"""Simulation results and their export (CSV, JSON metrics), with atomic file writes.

A :class:`SimulationResult` is the time grid plus named columns ``"instance.variable"``
(numpy arrays); it writes itself (:meth:`SimulationResult.write_csv`,
:meth:`SimulationResult.write_metrics`, :meth:`SimulationResult.export`). Plotting lives
in :mod:`orchestration.plots`, not here.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SimulationResult", "atomic_write_text", "json_safe", "tracking_metrics"]


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and :func:`os.replace`.

    A reader never sees a half-written file: on any error the temporary file is
    removed and ``path`` keeps its previous content (or stays absent).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def tracking_metrics(time: np.ndarray, e: np.ndarray, v: np.ndarray,
                     last: float = 5.0) -> dict[str, float]:
    """Tracking metrics of one joint.

    Parameters
    ----------
    time : ndarray
        Communication points [s].
    e : ndarray
        Tracking error ``q - yd`` [rad].
    v : ndarray
        Controller output (before the dead-zone) [N.m].
    last : float, optional
        Length of the final window for ``max_abs_e_last`` [s].

    Returns
    -------
    dict
        ``rms_e`` [rad] over the whole run; ``max_abs_e_last`` [rad] over
        ``t >= t_end - last``; ``max_abs_v`` [N.m]; ``chattering`` [N.m/s], the total
        variation of ``v`` divided by the duration.
    """
    duration = float(time[-1] - time[0])
    window = time >= time[-1] - last - 1e-12
    return {
        "rms_e": float(np.sqrt(np.mean(e * e))),
        "max_abs_e_last": float(np.max(np.abs(e[window]))),
        "max_abs_v": float(np.max(np.abs(v))),
        "chattering": float(np.sum(np.abs(np.diff(v))) / duration) if duration > 0 else 0.0,
    }


def json_safe(value):
    """``value`` with non-finite floats replaced by None (JSON has no NaN), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


@dataclass
class SimulationResult:
    """Time series of a (co-)simulation run.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Communication points ``start + k*H`` [s].
    names : tuple of str
        Column names ``"instance.variable"``.
    values : ndarray, shape (n, len(names))
        Column ``j`` holds the values of ``names[j]`` at ``time`` (SI units).
    wall_time : float
        Wall-clock duration of the run [s].
    metadata : dict
        Free-form description (scenario, master, step, ...), exported to the metrics.
    """

    time: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray
    wall_time: float = 0.0
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        self.names = tuple(self.names)
        self._index = {name: j for j, name in enumerate(self.names)}
        if self.values.shape != (len(self.time), len(self.names)):
            raise ValueError(f"values has shape {self.values.shape}, expected "
                             f"{(len(self.time), len(self.names))}")

    def __getitem__(self, name: str) -> np.ndarray:
        """The column ``name`` (``"time"`` gives the time grid)."""
        if name == "time":
            return self.time
        try:
            return self.values[:, self._index[name]]
        except KeyError:
            raise KeyError(f"no column {name!r}; columns: {', '.join(self.names)}") from None

    def __contains__(self, name: str) -> bool:
        return name == "time" or name in self._index

    def columns(self) -> dict[str, np.ndarray]:
        """All columns by name (``time`` first)."""
        return {"time": self.time, **{n: self[n] for n in self.names}}

    def to_pandas(self):
        """A :class:`pandas.DataFrame` with ``time`` and every column."""
        import pandas as pd

        return pd.DataFrame(self.columns())

    # -- CSV -----------------------------------------------------------------------------

    def to_csv_text(self) -> str:
        """CSV with header ``time,instance.variable,...``; floats round-trip exactly."""
        out = io.StringIO()
        out.write(",".join(("time",) + self.names) + "\n")
        table = np.column_stack((self.time, self.values))
        np.savetxt(out, table, delimiter=",", fmt="%.17g")
        return out.getvalue()

    def write_csv(self, path) -> Path:
        """Write :meth:`to_csv_text` atomically to ``path`` (e.g. ``results.csv``)."""
        return atomic_write_text(path, self.to_csv_text())

    @classmethod
    def read_csv(cls, path) -> "SimulationResult":
        """Read a file written by :meth:`write_csv`."""
        with open(path, encoding="utf-8") as stream:
            header = stream.readline().strip().split(",")
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        return cls(table[:, 0].copy(), tuple(header[1:]), table[:, 1:].copy())

    # -- metrics -------------------------------------------------------------------------

    def controller_instance(self) -> str | None:
        """The instance whose columns include ``e1`` and ``v1`` (the controller)."""
        candidates = sorted({n.rsplit(".", 1)[0] for n in self.names if n.endswith(".e1")}
                            & {n.rsplit(".", 1)[0] for n in self.names if n.endswith(".v1")})
        return candidates[0] if candidates else None

    def metrics(self, controller: str | None = None, last: float = 5.0) -> dict[str, Any]:
        """Per-joint tracking metrics (see :func:`tracking_metrics`) and the wall time.

        Parameters
        ----------
        controller : str, optional
            Instance providing ``e1, e2, v1, v2`` (default: found from the columns).
        last : float, optional
            Final window for the maximum error [s].
        """
        controller = controller or self.controller_instance()
        joints: dict[str, Any] = {}
        if controller is not None:
            for i in (1, 2):
                e, v = f"{controller}.e{i}", f"{controller}.v{i}"
                if e in self and v in self:
                    joints[f"joint{i}"] = tracking_metrics(self.time, self[e], self[v], last)
        return {
            "controller": controller,
            "joints": joints,
            "wall_time_s": self.wall_time,
            "steps": len(self.time) - 1,
            **{k: v for k, v in self.metadata.items() if k not in ("joints", "controller")},
        }

    def write_metrics(self, path, **kwargs) -> Path:
        """Write :meth:`metrics` as JSON atomically to ``path`` (e.g. ``metrics.json``)."""
        text = json.dumps(json_safe(self.metrics(**kwargs)), indent=2, sort_keys=False)
        return atomic_write_text(path, text + "\n")

    def export(self, directory) -> dict[str, Path]:
        """Write ``results.csv`` and ``metrics.json`` into ``directory``."""
        directory = Path(directory)
        return {
            "results.csv": self.write_csv(directory / "results.csv"),
            "metrics.json": self.write_metrics(directory / "metrics.json"),
        }

    def max_abs_difference(self, other: "SimulationResult", names=None) -> dict[str, float]:
        """``max |self - other|`` per common column (same time grid required)."""
        if len(self.time) != len(other.time) or np.max(np.abs(self.time - other.time)) > 1e-9:
            raise ValueError("results are on different time grids")
        names = names or [n for n in self.names if n in other]
        return {n: float(np.max(np.abs(self[n] - other[n]))) for n in names}
