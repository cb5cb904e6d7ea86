"""Simulation results and their export (CSV, JSON metrics), with atomic file writes.

A :class:`SimulationResult` is the time grid plus named columns ``"instance.variable"``
(numpy arrays); it writes itself (:meth:`SimulationResult.write_csv`,
:meth:`SimulationResult.write_metrics`, :meth:`SimulationResult.export`). Plotting lives
in :mod:`orchestration.reporting.plots`, not here.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import math
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Callable, Mapping, Sequence

import numpy as np
import orjson

from .channels import channels_from_metadata
from . import folder

__all__ = ["SimulationResult", "CsvStreamWriter", "TrackingAccumulator", "atomic_write", "atomic_write_text",
           "csv_rows", "file_mode", "json_safe", "metrics_window", "tracking_metrics", "METRICS_OWN_KEYS"]


def file_mode() -> int:
    """The mode a new file gets under the current umask (``0o666 & ~umask``)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write(path, fill: Callable[[BinaryIO], Any]) -> Path:
    """Write ``path`` through a temporary file beside it and :func:`os.replace`: the one
    atomic writer of the project (results, metrics, provenance, figures, SSP/OSP files).

    ``fill(stream)`` writes the content to a binary stream. A reader never sees a
    half-written file: on any error the temporary file (``.<name>.<random>.tmp``) is removed
    and ``path`` keeps its previous content (or stays absent). The file's mode follows the
    umask (:func:`file_mode`), as a plain :func:`open` would create it.
    """
    path = Path(path)
    folder.make_folders(path.parent)  # below a locked folder: never through a link
    folder.claim(path)  # only a file adcosim wrote is replaced (a regular file: never a link)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        folder.claim_created(tmp)  # should a kill leave it, the next run's clean-up removes it
        os.fchmod(fd, file_mode())  # mkstemp makes 0600; result files follow the umask
        with os.fdopen(fd, "wb") as stream:
            fill(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    folder.record(path)
    return path


def atomic_write_text(path, text: str) -> Path:
    """:func:`atomic_write` of ``text`` in UTF-8 with ``\\n`` line ends."""
    data = text.encode("utf-8")
    return atomic_write(path, lambda stream: stream.write(data))


def quote(text: str) -> str:
    """``text`` as a quoted CSV field (RFC 4180: in double quotes, a quote doubled)."""
    return '"' + text.replace('"', '""') + '"'


def csv_rows(time: np.ndarray, values: np.ndarray, strings: Mapping[int, Sequence[str]] | None = None) -> str:
    """CSV lines ``time,value,...`` of a block of rows; every float round-trips exactly.

    Finite blocks are formatted by :mod:`orjson` (Ryu: the shortest text that reads back
    as the same double, e.g. ``0.001``, ``1e-7``, ``1e+22``), about 5x faster than ``%``
    formatting with ``%.17g``; numpy, pandas and fmpy read either. A block holding NaN or
    infinity (JSON has no text for them) is written with ``%.17g`` (``nan``, ``inf``).
    ``strings`` (column of ``values`` -> its texts, one per row) are written as quoted
    fields (:func:`quote`) in place of those columns' numbers.
    """
    if strings:
        numbers = values.copy()
        numbers[:, list(strings)] = 0.0
        lines = csv_rows(time, numbers).splitlines()
        out = []
        for i, line in enumerate(lines):
            cells = line.split(",")
            for j, texts in strings.items():
                cells[j + 1] = quote(texts[i])
            out.append(",".join(cells) + "\n")
        return "".join(out)
    table = np.column_stack((time, values)) if values.size or len(time) else np.zeros((0, 1))
    n, m = table.shape
    if n == 0:
        return ""
    table = np.ascontiguousarray(table, dtype=np.float64)
    if not np.isfinite(table).all():
        line = ",".join(("%.17g",) * m) + "\n"
        return (line * n) % tuple(table.ravel().tolist())
    text = orjson.dumps(table, option=orjson.OPT_SERIALIZE_NUMPY)
    return text[2:-2].replace(b"],[", b"\n").decode("ascii") + "\n"


def metrics_window(duration: float, last: float = 5.0) -> float:
    """The final window of the metrics [s]: ``min(last, duration / 2)``, so a short run is not
    judged by its start-up (a 4 s run: the last 2 s)."""
    return min(float(last), 0.5 * float(duration))


def is_metric_input(name: str) -> bool:
    """Whether :meth:`SimulationResult.metrics` (and ``controller_instance``) may read the column
    ``name``: a controller's ``e{i}`` or ``v{i}`` (a study's case keeps only these of its run)."""
    return _METRIC_INPUT.search(name) is not None


_METRIC_INPUT = re.compile(r"\.[ev][0-9]+$")


def tracking_metrics(time: np.ndarray, e: np.ndarray, v: np.ndarray,
                     last: float = 5.0) -> dict[str, float]:
    """Tracking metrics of one channel.

    Parameters
    ----------
    time : ndarray
        Communication points [s].
    e : ndarray
        Tracking error ``y - yd`` (the arm: [rad]).
    v : ndarray
        Controller output before the dead-zone (the arm: [N.m]).
    last : float, optional
        Longest final window for ``max_abs_e_last`` [s] (see :func:`metrics_window`).

    Returns
    -------
    dict
        ``rms_e`` over the whole run; ``max_abs_e_last`` over ``t >= t_end - window_s``;
        ``window_s`` [s], the window used (:func:`metrics_window`); ``max_abs_v``;
        ``chattering`` [unit of v / s], the total variation of ``v`` divided by the duration.
    """
    duration = float(time[-1] - time[0])
    width = metrics_window(duration, last)
    window = time >= time[-1] - width - 1e-12
    return {
        "rms_e": float(np.sqrt(np.mean(e * e))),
        "max_abs_e_last": float(np.max(np.abs(e[window]))),
        "window_s": width,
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


METRICS_OWN_KEYS = ("channels", "controller")
"""Keys of :meth:`SimulationResult.metrics` that the metadata does not overwrite (the metadata's
``channels`` describe the channels; the metrics hold their numbers under that key)."""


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
    loop : str
        Which body of adcosim's master loop ran (``"C step runner"`` or ``"Python body: <why>"``;
        empty for other hosts), recorded in ``run.json``.
    strings : dict of str to ndarray
        The String columns: name -> its texts (object array, shape (n,)); ``result[name]``
        gives these, the CSV quotes them, :attr:`values` holds no meaningful number there.
    """

    time: np.ndarray
    names: tuple[str, ...]
    values: np.ndarray
    wall_time: float = 0.0
    metadata: dict[str, Any] = field(default_factory=dict)
    loop: str = ""
    strings: dict[str, np.ndarray] = field(default_factory=dict)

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
        if name in self.strings:
            return self.strings[name]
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
        """A :class:`pandas.DataFrame` with ``time`` and every column (needs pandas:
        ``pip install 'adcosim[pandas]'``)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SimulationResult.to_pandas needs pandas, which adcosim does not install by "
                              "default: pip install 'adcosim[pandas]' (or pandas itself)") from None

        return pd.DataFrame(self.columns())

    # -- CSV -----------------------------------------------------------------------------

    def to_csv_text(self) -> str:
        """CSV with header ``time,instance.variable,...``; floats round-trip exactly."""
        out = io.StringIO()
        out.write(",".join(("time",) + self.names) + "\n")
        for i in range(0, len(self.time), 4096):
            strings = {self._index[n]: texts[i:i + 4096] for n, texts in self.strings.items()}
            out.write(csv_rows(self.time[i:i + 4096], self.values[i:i + 4096], strings))
        return out.getvalue()

    def write_csv(self, path) -> Path:
        """Write :meth:`to_csv_text` atomically to ``path`` (e.g. ``results.csv``)."""
        return atomic_write_text(path, self.to_csv_text())

    @classmethod
    def read_csv(cls, path) -> "SimulationResult":
        """Read a file written by :meth:`write_csv`."""
        with open(path, encoding="utf-8", newline="") as stream:
            header = stream.readline().strip().split(",")
            return cls.from_csv_lines(header, stream)

    @classmethod
    def from_csv_lines(cls, header: Sequence[str], lines, **kwargs) -> "SimulationResult":
        """A result from the ``header`` cells and the data ``lines`` of a results CSV (an
        iterable of text lines); quoted fields are String columns (:attr:`strings`)."""
        lines = list(lines)
        if not any('"' in line for line in lines):
            table = np.loadtxt(lines, delimiter=",", ndmin=2) if lines else np.zeros((0, len(header)))
            return cls(table[:, 0].copy(), tuple(header[1:]), table[:, 1:].copy(), **kwargs)
        rows = list(csv.reader(lines, quoting=csv.QUOTE_NONNUMERIC))  # quoted: str, others: float
        texts = [j for j, cell in enumerate(rows[0]) if isinstance(cell, str)]
        table = np.array([[0.0 if j in texts else cell for j, cell in enumerate(row)] for row in rows])
        strings = {header[j]: np.array([row[j] for row in rows], dtype=object) for j in texts}
        return cls(table[:, 0].copy(), tuple(header[1:]), table[:, 1:].copy(), strings=strings, **kwargs)

    # -- metrics -------------------------------------------------------------------------

    def controller_instance(self) -> str | None:
        """The instance whose columns include ``e1`` and ``v1`` (the controller)."""
        candidates = sorted({n.rsplit(".", 1)[0] for n in self.names if n.endswith(".e1")}
                            & {n.rsplit(".", 1)[0] for n in self.names if n.endswith(".v1")})
        return candidates[0] if candidates else None

    def channels(self, controller: str | None = None) -> tuple:
        """The loop's channels (:class:`orchestration.outputs.channels.Channel`), from the
        metadata the host recorded, else from the columns."""
        controller = controller or self.controller_instance()
        return channels_from_metadata(self.metadata, self.names, controller)

    def metrics(self, controller: str | None = None, last: float = 5.0) -> dict[str, Any]:
        """Per-channel tracking metrics (see :func:`tracking_metrics`) and the wall time.

        ``channels``: channel name (``joint1``, ``y1``, ...) -> metrics, with the declared
        units of e and v (``e_unit``, ``v_unit``; "" where none is declared).

        Parameters
        ----------
        controller : str, optional
            Instance providing ``e_i, v_i`` (default: found from the columns).
        last : float, optional
            Longest final window for the maximum error [s].
        """
        controller = controller or self.controller_instance()
        channels: dict[str, Any] = {}
        if controller is not None:
            for channel in self.channels(controller):
                e, v = f"{controller}.e{channel.index}", f"{controller}.v{channel.index}"
                if e in self and v in self:
                    channels[channel.name] = {**tracking_metrics(self.time, self[e], self[v], last),
                                              "e_unit": channel.e_unit, "v_unit": channel.v_unit}
        return {
            "controller": controller,
            "channels": channels,
            "wall_time_s": self.wall_time,
            "steps": len(self.time) - 1,
            **{k: v for k, v in self.metadata.items() if k not in METRICS_OWN_KEYS},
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
        names = names or [n for n in self.names if n in other and n not in self.strings]
        return {n: float(np.max(np.abs(self[n] - other[n]))) for n in names}


class TrackingAccumulator:
    """The metrics of :func:`tracking_metrics`, accumulated block by block.

    Rows are summed in blocks of :attr:`BLOCK` rows counted from the first row, whatever
    blocks they arrive in: the metrics of a run do not depend on where it was flushed,
    checkpointed or resumed. Memory is bounded by the final window (``last`` seconds of
    rows) and one block, not by the run length.

    Parameters
    ----------
    names : sequence of str
        The recorded columns (without ``time``).
    last : float
        Longest final window for the maximum error [s] (see :func:`metrics_window`).
    channels : sequence of Channel or dict, optional
        The loop's channels (the scenario's); default: found from ``names``.
    """

    BLOCK = 4096

    def __init__(self, names, last: float = 5.0, channels=None):
        names = tuple(names)
        probe = SimulationResult(np.zeros(0), names, np.zeros((0, len(names))),
                                 metadata={"channels": list(channels or ())})
        self.controller = probe.controller_instance()
        self.last = float(last)
        self.joints: dict[str, tuple[int, int]] = {}
        """Channel name -> (column of e, column of v)."""
        self.units: dict[str, dict[str, str]] = {}
        if self.controller is not None:
            for channel in probe.channels():
                e, v = f"{self.controller}.e{channel.index}", f"{self.controller}.v{channel.index}"
                if e in names and v in names:
                    self.joints[channel.name] = (names.index(e), names.index(v))
                    self.units[channel.name] = {"e_unit": channel.e_unit, "v_unit": channel.v_unit}
        self._columns = [j for pair in self.joints.values() for j in pair]
        self.rows = 0
        self.t0 = self.t_end = None
        self.sum_sq = {j: 0.0 for j in self.joints}
        self.max_v = {j: 0.0 for j in self.joints}
        self.variation = {j: 0.0 for j in self.joints}
        self.last_v = {j: None for j in self.joints}
        self.tail: list[np.ndarray] = []  # blocks (time, |e| per joint) of the final window
        self.pending = np.zeros((0, 1 + len(self._columns)))
        self.last_time: float | None = None
        """Time of the last row taken [s]."""

    def add(self, time: np.ndarray, values: np.ndarray) -> None:
        """Take a block of rows (``time`` [s], ``values`` in the column order)."""
        if not len(time):
            return
        self.last_time = float(time[-1])
        block = np.column_stack((time, values[:, self._columns])) if self._columns else \
            np.asarray(time, dtype=float)[:, None]
        self.pending = np.concatenate((self.pending, block))
        while len(self.pending) >= self.BLOCK:
            self._process(self.pending[:self.BLOCK])
            self.pending = self.pending[self.BLOCK:]

    def _process(self, block: np.ndarray) -> None:
        time = block[:, 0]
        if self.t0 is None:
            self.t0 = float(time[0])
        self.t_end = float(time[-1])
        self.rows += len(block)
        tail = [time]
        with np.errstate(over="ignore", invalid="ignore"):
            for n, joint in enumerate(self.joints):
                e, v = block[:, 1 + 2 * n], block[:, 2 + 2 * n]
                self.sum_sq[joint] += float(np.dot(e, e))
                self.max_v[joint] = max(self.max_v[joint], float(np.max(np.abs(v))))
                tv = float(np.sum(np.abs(np.diff(v))))
                if self.last_v[joint] is not None:
                    tv += abs(float(v[0]) - self.last_v[joint])
                self.variation[joint] += tv
                self.last_v[joint] = float(v[-1])
                tail.append(np.abs(e))
        self.tail.append(np.column_stack(tail))
        edge = self.t_end - self.last - 1e-12
        while len(self.tail) > 1 and self.tail[1][0, 0] <= edge:
            del self.tail[0]

    def metrics(self) -> dict[str, Any]:
        """``{"controller": ..., "channels": {name: metrics}}`` as :meth:`SimulationResult.metrics`."""
        done = copy.deepcopy(self)
        if len(done.pending):
            done._process(done.pending)
        joints = {}
        if done.rows:
            duration = done.t_end - done.t0
            width = metrics_window(duration, done.last)
            tail = np.concatenate(done.tail)
            window = tail[:, 0] >= done.t_end - width - 1e-12
            for n, joint in enumerate(done.joints):
                joints[joint] = {
                    "rms_e": float(np.sqrt(done.sum_sq[joint] / done.rows)),
                    "max_abs_e_last": float(np.max(tail[window, 1 + n])),
                    "window_s": width,
                    "max_abs_v": done.max_v[joint],
                    "chattering": done.variation[joint] / duration if duration > 0 else 0.0,
                    **done.units[joint],
                }
        return {"controller": self.controller, "channels": joints}

    def get_state(self) -> dict:
        """A JSON-able copy of the accumulated state (floats round-trip exactly)."""
        return {"rows": self.rows, "t0": self.t0, "t_end": self.t_end, "sum_sq": self.sum_sq,
                "max_v": self.max_v, "variation": self.variation, "last_v": self.last_v,
                "tail": [t.tolist() for t in self.tail], "pending": self.pending.tolist(),
                "last_time": self.last_time}

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state`."""
        self.rows, self.t0, self.t_end = state["rows"], state["t0"], state["t_end"]
        self.sum_sq, self.max_v = dict(state["sum_sq"]), dict(state["max_v"])
        self.variation, self.last_v = dict(state["variation"]), dict(state["last_v"])
        # tail blocks: time, |e| per joint; pending rows: time, (e, v) per joint
        self.tail = [np.array(t, dtype=float).reshape(-1, 1 + len(self.joints)) for t in state["tail"]]
        self.pending = np.array(state["pending"], dtype=float).reshape(-1, 1 + len(self._columns))
        self.last_time = state["last_time"]


def _open_text(path: Path, flags: int):
    """A UTF-8 text stream (``\\n`` line ends) on ``path``, opened by
    :func:`orchestration.outputs.folder.open_file` (never through a link, never blocked)."""
    return os.fdopen(folder.open_file(path, flags, 0o666), "r+", encoding="utf-8", newline="\n")


class CsvStreamWriter:
    """Write rows to ``results.csv`` as the run goes, through ``results.csv.part``.

    The rows go to ``<name>.part`` in blocks (a sink for
    :meth:`orchestration.cosim.master.CoSimulation.stream_to`); :meth:`finalize` renames it to
    ``<name>`` (a reader never sees a half-written ``results.csv``), :meth:`discard`
    removes it. Metrics accumulate on the way (:attr:`metrics`).

    Parameters
    ----------
    path : path-like
        The final file, e.g. ``out/results.csv``.
    names : sequence of str
        Column names (``time`` is added first).
    resume : (int, int), optional
        ``(rows, offset)`` from :meth:`position`: reopen an existing ``.part`` (or the
        finished file) and continue after ``rows`` rows, at byte ``offset``.
    channels : sequence, optional
        The loop's channels, for the metrics (see :class:`TrackingAccumulator`).
    strings : mapping of int to callable, optional
        The String columns (index into ``names``) -> the text of a frame key, written quoted
        (:func:`csv_rows`); without them the rows are numbers only.
    """

    def __init__(self, path, names, *, resume: tuple[int, int] | None = None, channels=None,
                 strings: Mapping[int, Callable[[float], str]] | None = None):
        self.path = Path(path)
        self.strings = dict(strings or {})
        self.part = self.path.with_name(self.path.name + ".part")
        self.names = tuple(names)
        self.metrics = TrackingAccumulator(self.names, channels=channels)
        folder.claim(self.path)
        folder.claim(self.part)
        if resume is None:
            folder.make_folders(self.path.parent)
            self._stream = _open_text(self.part, os.O_RDWR | os.O_CREAT | os.O_TRUNC)
            self._stream.write(",".join(("time",) + self.names) + "\n")
            self.rows = 0
        else:  # reopened at the first row or position: a resume refused before touches nothing
            self._stream, self._resume = None, resume[1]
            self.rows = resume[0]

    def _reopen(self):
        """The part file of a resume, opened and cut after its checked rows (the rows a killed
        run wrote after its checkpoint), at the resume's first write."""
        if self._stream is None:
            if not os.path.lexists(self.part) and os.path.lexists(self.path):
                os.replace(self.path, self.part)
            self._stream = _open_text(self.part, os.O_RDWR)
            self._stream.seek(self._resume)
            self._stream.truncate()
        return self._stream

    def __call__(self, time: np.ndarray, values: np.ndarray) -> None:
        """Append a block of rows."""
        texts = {j: [text(key) for key in values[:, j]] for j, text in self.strings.items()}
        self._reopen().write(csv_rows(time, values, texts))
        self.rows += len(time)
        self.metrics.add(time, values)

    def position(self) -> tuple[int, int]:
        """``(rows, byte offset)`` after flushing everything to disk (``fsync``)."""
        stream = self._reopen()
        stream.flush()
        os.fsync(stream.fileno())
        return self.rows, stream.tell()

    def finalize(self) -> Path:
        """Flush, close and rename the part file to :attr:`path`."""
        if not self._reopen().closed:
            self.position()
            self._stream.close()
        os.replace(self.part, self.path)
        folder.record(self.path)
        return self.path

    def salvage(self) -> tuple[int, float | None]:
        """After a write failed (a full disk): keep what reached the disk as :attr:`path`.

        The part file is closed (what its buffer still holds is lost), cut after its last
        complete row and renamed to :attr:`path`; both need no free space.

        Returns
        -------
        (int, float or None)
            Rows kept and the time of the last one [s] (None if none).
        """
        try:
            if self._stream is not None:
                self._stream.close()
        except OSError:
            pass
        lines, last_end, size = 0, 0, 0
        with os.fdopen(folder.open_file(self.part, os.O_RDWR), "r+b") as stream:
            while chunk := stream.read(1 << 20):
                lines += chunk.count(b"\n")
                end = chunk.rfind(b"\n")
                if end >= 0:
                    last_end = size + end + 1
                size += len(chunk)
            stream.truncate(last_end)
            stream.seek(max(0, last_end - (1 << 16)))
            tail = stream.read(last_end).split(b"\n")
        os.replace(self.part, self.path)
        folder.record(self.path)
        self.rows = max(lines - 1, 0)  # the header is no row
        try:
            last = float(tail[-2].split(b",", 1)[0]) if self.rows else None
        except (ValueError, IndexError):
            last = None
        return self.rows, last

    def close(self) -> None:
        """Close the part file, keep it (e.g. for ``adcosim resume``)."""
        if self._stream is not None and not self._stream.closed:
            self._stream.close()

    def discard(self) -> None:
        """Close and delete the part file."""
        self.close()
        folder.remove(self.part)
