"""A long run from the command line: streamed to disk, interruptible, checkpointed, resumable.

:func:`run_streamed` is what ``adcosim run`` (host adcosim) and ``adcosim resume`` call. Its
guarantees:

- rows go to ``results.csv.part`` as the run goes (memory bounded by one chunk, whatever the
  run length) and the file is renamed to ``results.csv`` when the run ends, however it ends;
- SIGINT and SIGTERM (:func:`orchestration.studies.signals.install_signal_handlers`) only set a flag that the master loop
  checks between two communication points: the run stops at the next point, never inside an
  FMU call, keeps its results and marks ``metrics.json`` ``"status": "interrupted"``;
- a divergence (a non-finite or overflowing state or output) or an FMU failure keeps the rows
  up to the last good point and gives ``"status": "diverged"`` / ``"failed"`` with a one-line
  message naming the time, the instance and the variable, and a hint where one is known;
- an FMU that ends the simulation (FMI 2.0 ``fmi2Terminated``, FMI 3.0 ``terminateSimulation``)
  ends the run as fmusim does: the rows up to the end of that step, the metrics over what ran,
  ``"status": "terminated"`` with the message ``terminated by INSTANCE at t = T s`` (also in
  ``terminated_by``, ``terminated_at``), exit 0;
- ``--out`` holds only this run's files: those of an earlier run are removed first;
- however it ends, the folder also holds the run's provenance (``scenario.toml`` and
  ``run.json``, :mod:`orchestration.reporting.provenance`) and, for a completed run, its figures;
- with ``checkpoint_every`` a whole-co-simulation checkpoint (serialized FMU states, element
  states, the step counter, the writer's position and metrics) is written atomically to
  ``checkpoint.json``; :func:`resume` continues from it and gives the same ``results.csv``
  byte for byte as an uninterrupted run. A checkpoint of other FMU files or another scenario
  is refused.

Checkpoints are JSON (FMU states base64-encoded): loading one evaluates nothing.
"""

from __future__ import annotations

import base64
import contextlib
import errno
import hashlib
import json
import math
import os
import signal
import sys
import time as _time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np


from ..outputs import folder, progress
from ..reporting import plots, provenance
from ..errors import DivergenceError, ScenarioError, SimulationError
from ..hosts.execution import build_cosimulation
from ..cosim.extraction import fmu_digest
from ..cosim.model_description import model_description
from ..reporting.provenance import RUN_FILE, SCENARIO_FILE
from ..outputs.results import METRICS_OWN_KEYS, CsvStreamWriter, SimulationResult, atomic_write_text, json_safe
from .failures import _describe_failure
from .signals import _fenced, _finishing, _state, received_signal
from .shared import CONTROLLER_LABELS, check_output_dir, figure_formats, load
from ..standalone.build import FmuSource
from ..reporting.style import FORMATS as FIGURE_FORMATS
from ..reporting.style import RUN_FIGURES as RUN_FIGURE_STEMS

__all__ = ["RunSpec", "RunOutcome", "run_streamed", "resume", "clear_run_files", "CHECKPOINT"]

CHECKPOINT = "checkpoint.json"
CHECKPOINT_FORMAT = "adcosim-checkpoint-1"
RUN_FILES = ("results.csv", "results.csv.part", "metrics.json", CHECKPOINT)
"""Files a run writes into its folder (besides its figures and provenance files)."""

CHUNK_ROWS = 4096

def check_run_options(output_interval: int = 1, checkpoint_every: float | None = None) -> None:
    """``--output-interval`` a whole number in [1, 1e9], ``--checkpoint-every`` a finite
    number of seconds > 0 (or None)."""
    if not 1 <= output_interval <= 10**9:
        raise ScenarioError("--output-interval", str(output_interval), "must be a whole number in [1, 1e9]")
    every = checkpoint_every
    if every is not None and not (every > 0 and every < float("inf")):
        raise ScenarioError("--checkpoint-every", repr(every), "must be a finite number of seconds > 0")


@dataclass
class RunSpec:
    """What a run was asked to do: enough to rebuild it from a checkpoint."""

    scenario: str
    controller: str | None = None
    overrides: list = field(default_factory=list)
    fmu_dir: str = "build/fmus"
    standalone: bool = False
    """Run the standalone build of every model that has one (``--standalone``)."""
    output_interval: int = 1
    checkpoint_every: float | None = None
    plot: list | bool = field(default_factory=lambda: ["png"])
    """The figure formats (e.g. ``["png", "svg"]``); empty or False: no figures, True: PNG."""


@dataclass
class RunOutcome:
    """How a streamed run ended."""

    status: str
    """completed, terminated (an FMU ended the simulation: ``message`` says which and when),
    interrupted, diverged or failed; also interrupted when a signal came after a
    completed simulation, while its figures were drawn (``metrics["status"]`` is then
    ``"completed"``: the results are whole)."""
    label: str
    metrics: dict
    files: list
    message: str = ""
    wall_time: float = 0.0


def report_outcome(outcome: RunOutcome, out, command: str, verbose: bool = False) -> int:
    """Print how a streamed run of ``adcosim command`` into ``out`` ended (``verbose``: every
    file written too); the command's exit code: 0 completed or terminated, 128 + the signal
    interrupted, 1 diverged or failed (with where its results stop)."""
    if verbose:
        for path in outcome.files:
            print(f"  {path}")
    if outcome.status in ("completed", "terminated"):
        progress.print_metrics(outcome.label, outcome.metrics)
        if outcome.status == "terminated":  # an FMU ended the simulation, as fmusim ends it
            print(f"{outcome.label}: {outcome.message}")
        print(f"{progress.wall_time_text(outcome.wall_time)}; wrote {len(outcome.files)} files to {out}")
        return 0
    if outcome.status == "interrupted":
        print(f"adcosim {command}: {outcome.message}", file=sys.stderr)
        return 128 + (received_signal() or 2)
    last = outcome.metrics.get("time")
    kept = f"results up to t = {last:.9g} s kept in {out}" if last is not None else f"no rows recorded (see {out})"
    print(f"adcosim {command}: {outcome.message}; {kept}", file=sys.stderr)
    return 1


def run_file_names() -> frozenset[str]:
    """Every file name a run can write into its folder: :data:`RUN_FILES`, the provenance
    files and each figure of :func:`orchestration.reporting.plots.plot_run` in each format."""
    return frozenset((*RUN_FILES, SCENARIO_FILE, RUN_FILE,
                      *(f"{stem}.{fmt}" for stem in RUN_FIGURE_STEMS for fmt in FIGURE_FORMATS)))


def clear_run_files(out_dir: Path, keep=()) -> None:
    """Remove what an earlier run left in ``out_dir``: results, metrics, checkpoint, figures,
    provenance files and temporary files (:func:`run_file_names`, ``.*.tmp``); only files
    adcosim wrote there (:mod:`orchestration.outputs.folder`), never a file in ``keep`` (e.g.
    the scenario itself) and no other file."""
    if not out_dir.is_dir():
        return
    keep = {Path(k).resolve() for k in keep}
    names = run_file_names()
    for path in out_dir.iterdir():
        stale = path.name in names or _temporary(path.name)
        if stale and path.is_file() and path.resolve() not in keep:
            folder.remove(path)  # only if adcosim wrote it


def _temporary(name: str) -> bool:
    """True for the name of a temporary file of an atomic write cut short (``.<name>.<random>.tmp``)."""
    return name.startswith(".") and (name.endswith(".tmp") or (
        name.split(".")[1] in RUN_FIGURE_STEMS and name.rpartition(".")[2] in FIGURE_FORMATS))


def remove_temporaries(out_dir: Path) -> None:
    """Remove the temporary files adcosim's atomic writes left in ``out_dir`` (a run killed while
    it wrote its checkpoint): a run or resume that ended calls it (its own writes are done)."""
    try:
        paths = [p for p in out_dir.iterdir() if _temporary(p.name)]
    except OSError:
        return
    for path in paths:
        folder.remove(path)  # only if adcosim wrote it, and a regular file


def _fingerprints(scenario) -> tuple[str, dict]:
    fmus = {c.name: {"path": str(c.path), "sha256": fmu_digest(c.path),
                     "guid": model_description(c.path).guid} for c in scenario.components}
    return hashlib.sha256(repr(scenario).encode()).hexdigest(), fmus


def _load(spec: RunSpec, build: bool = True):
    return load(spec.scenario, controller=spec.controller, overrides=spec.overrides,
                fmu_dir=FmuSource(spec.fmu_dir, spec.standalone), build=build)


def _label(scenario, spec: RunSpec) -> str:
    return scenario.name if spec.controller is None else \
        f"{scenario.name} / {CONTROLLER_LABELS[spec.controller]}"


def run_streamed(spec: RunSpec, out_dir, *, progress=None, _checkpoint: dict | None = None) -> RunOutcome:
    """Co-simulate ``spec`` into ``out_dir`` (see the module docstring for the guarantees).

    Raises
    ------
    ScenarioError
        Bad input (before anything in ``out_dir`` is touched).
    """
    started = provenance.utc_now()
    scenario = _load(spec, build=_checkpoint is None)  # a resume needs the FMUs it ran: it builds none
    formats = figure_formats(spec.plot)
    out_dir = _check_folder(out_dir, _checkpoint)
    scenario_fp, fmus = _fingerprints(scenario)
    if _checkpoint is not None:
        _check_compatible(_checkpoint, out_dir, scenario_fp, fmus)
    label = _label(scenario, spec)
    history = _history(_checkpoint, started)
    cosim = build_cosimulation(scenario, output_interval=spec.output_interval)
    if _checkpoint is not None:  # the checkpoint as a whole, against this run and its rows
        check_checkpoint_whole(_checkpoint, out_dir, cosim)
    if _checkpoint is None:  # only now: a run refused until here leaves the previous results
        clear_run_files(out_dir, keep=[scenario.source])
    else:  # only now, every check passed: the checkpoint asked for is this run's, edited or not
        folder.adopt(out_dir, [CHECKPOINT])
    resume_at = None if _checkpoint is None else (_checkpoint["writer"]["rows"],
                                                  _checkpoint["writer"]["offset"])
    writer = CsvStreamWriter(out_dir / "results.csv", cosim.record, resume=resume_at, channels=scenario.channels,
                             strings=cosim.string_columns)
    cosim.stream_to(_fenced(writer), CHUNK_ROWS)
    flag = cosim.stop_flag
    wall_before = 0.0 if _checkpoint is None else _checkpoint["wall_time_s"]
    tic = _time.perf_counter()
    every_k = None
    if spec.checkpoint_every:
        every_k = max(1, int(round(spec.checkpoint_every / cosim.step)))

    def checkpoint() -> None:
        cosim.flush()
        _write_checkpoint(out_dir, spec, cosim, writer, scenario_fp, fmus,
                          wall_before + _time.perf_counter() - tic, history)

    previous_flag = _state["flag"]
    _state["flag"] = flag
    if _state["signal"] is not None:
        flag[0] = True
    try:
        try:
            with _emergency(lambda sig: _emergency_stop(
                    sig, cosim, writer, spec, scenario, out_dir, wall_before + _time.perf_counter() - tic, label,
                    history, "run" if _checkpoint is None else "resume")):
                status, message = _simulate(cosim, writer, spec, scenario, out_dir, _checkpoint, every_k,
                                            checkpoint, progress)
        except OSError as exc:
            if exc.errno not in _DISK_FULL:
                raise
            return _disk_full(exc, writer, spec, scenario, out_dir, label, history, every_k,
                              wall_before + _time.perf_counter() - tic)
        wall = wall_before + _time.perf_counter() - tic
        if progress is not None and status != "completed":
            sys.stderr.write("\n")
        files, metrics = _record(cosim, writer, spec, scenario, out_dir, status, message, wall,
                                 label, history)
        remove_temporaries(out_dir)
        if status == "interrupted":
            sig = _state["signal"] or signal.SIGINT
            message = (f"interrupted by {signal.Signals(sig).name} at t = {writer.metrics.last_time:.9g} s; "
                       f"results up to there in {out_dir}"
                       + (f" (continue with: adcosim resume {out_dir})" if every_k else ""))
        if status in ("completed", "terminated") and formats:
            _state["flag"] = previous_flag  # from here a signal interrupts the drawing itself
            status, message = _draw(writer, out_dir, label, scenario, formats, flag, files, status, message)
    except BaseException:
        if _checkpoint is None:
            writer.discard()
        else:  # a failed resume keeps the rows it resumes from (and the checkpoint)
            writer.close()
        raise
    finally:
        _state["flag"] = previous_flag
    return RunOutcome(status, label, metrics, files, message, wall)


def _check_folder(out_dir, checkpoint: dict | None) -> Path:
    """Refuse, before anything is written, an unwritable folder or one holding files adcosim did
    not write under the names a run writes (a resume's checkpoint is not asked about: the
    resume adopts it, :func:`run_streamed`, once every other check has passed)."""
    out_dir = check_output_dir(out_dir)
    names = run_file_names() - ({CHECKPOINT} if checkpoint is not None else set())
    folder.check_names(out_dir, names)
    return out_dir


@contextlib.contextmanager
def _emergency(stop):
    """While the run steps: ``stop(signal)`` is what the watchdog calls on a hung FMU call
    (until the run has ended its stepping, :data:`_finishing`)."""
    _state["count"], _state["emergency"] = 0, stop
    try:
        yield
    finally:
        with _finishing:
            _state["emergency"] = None


def _history(checkpoint: dict | None, started: str) -> dict:
    """The run's command and start, with every resume (from the checkpoint, if resuming)."""
    if checkpoint is None:
        return {"command": list(sys.argv), "start_utc": started, "resumes": []}
    history = dict(checkpoint.get("provenance") or {"command": None, "start_utc": None, "resumes": []})
    history["resumes"] = [*history.get("resumes", []), {
        "command": list(sys.argv), "utc": started, "from_time": checkpoint["time"]}]
    return history


def _simulate(cosim, writer, spec, scenario, out_dir, checkpoint_data, every_k, checkpoint,
              progress) -> tuple[str, str]:
    """Initialize (and restore a checkpoint), step to the end or to an interrupt, checkpointing
    every ``every_k`` steps; ``(status, message)``, the FMUs closed in any case."""
    flag, n = cosim.stop_flag, cosim.n_steps
    status, message = "completed", ""
    try:
        cosim.initialize()
        if checkpoint_data is not None:
            try:
                _restore(cosim, writer, checkpoint_data, out_dir / CHECKPOINT)
            except ScenarioError:
                raise
            except (KeyError, TypeError, ValueError, IndexError, OverflowError, SimulationError) as exc:
                raise ScenarioError(str(out_dir / CHECKPOINT), "", f"damaged checkpoint, cannot resume "
                                    f"({type(exc).__name__}: {_summary(exc)})") from None
            if cosim.k > n:
                raise ScenarioError(str(out_dir / CHECKPOINT), "k", f"is past the run's last step {n}: "
                                    "damaged checkpoint, cannot resume")
        while cosim.k < n:
            k_end = n if every_k is None else min(n, (cosim.k // every_k + 1) * every_k)
            cosim.advance(k_end, progress=progress)
            if cosim.terminated is not None:  # an FMU ended the simulation: not a failure
                status, message = "terminated", cosim.terminated
                break
            if flag[0]:
                status = "interrupted"
                if every_k is not None:
                    checkpoint()
                cosim.finish(partial=True)
                break
            if every_k is not None and cosim.k < n:
                checkpoint()
        if status != "interrupted":
            cosim.finish(partial=status == "terminated")
        cosim.flush()
        cosim.terminate()
    except SimulationError as exc:
        error = exc
        try:
            cosim.flush()
        except DivergenceError as first:
            if exc.time is None or first.time <= exc.time:
                error = first
        status, message = _describe_failure(error, cosim, scenario, spec)
    finally:
        cosim.close()
    return status, message


def _summary(exc: BaseException, limit: int = 200) -> str:
    """``exc``'s message on one line, at most ``limit`` characters (a state's bytes are not dumped)."""
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _record(cosim, writer, spec, scenario, out_dir, status, message, wall, label, history):
    """Finish ``results.csv`` and write ``metrics.json``, the scenario and ``run.json``;
    ``(files, metrics)``."""
    files = [writer.finalize()]
    if status in ("completed", "terminated"):
        folder.remove(out_dir / CHECKPOINT)
    metrics = {
        "status": status,
        "time": writer.metrics.last_time,
        **({"message": message} if message else {}),
        **writer.metrics.metrics(),
        "wall_time_s": wall,
        "steps": cosim.k,
        "rows": writer.rows,
        "output_interval": spec.output_interval,
        **{k: v for k, v in cosim.metadata.items() if k not in METRICS_OWN_KEYS},
    }
    files.append(atomic_write_text(out_dir / "metrics.json",
                                   json.dumps(json_safe(metrics), indent=2) + "\n"))
    files.append(provenance.write_scenario(scenario, out_dir))
    files.append(provenance.write_run_json(out_dir, provenance.run_record(
        scenario, overrides=spec.overrides, start_utc=history.get("start_utc"), end_utc=provenance.utc_now(),
        wall_time_s=wall, command=history.get("command") or sys.argv,
        extra={"label": label, "status": status, "output_interval": spec.output_interval, "master_loop": cosim.loop,
               **({"resumes": history["resumes"]} if history.get("resumes") else {})})))
    return files, metrics


_DISK_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def _disk_full(exc: OSError, writer, spec, scenario, out_dir, label, history, every_k, wall) -> RunOutcome:
    """A write failed for want of space: keep the rows that reached the disk in ``results.csv``
    (cut after the last whole row), say so in ``metrics.json`` and ``run.json`` if they fit, and
    keep the last checkpoint for ``adcosim resume`` once space is freed; status ``failed``."""
    rows, last = writer.salvage()
    where = f"results up to t = {last:.9g} s ({rows} rows) kept in results.csv" if rows else "no rows kept"
    resume_hint = f"; free space, then continue with: adcosim resume {out_dir}" \
        if every_k and (out_dir / CHECKPOINT).is_file() else ""
    message = f"disk full writing into {out_dir} ({exc.strerror}){resume_hint}"
    metrics = {"status": "failed", "time": last, "message": f"{message}; {where}", "rows": rows, "wall_time_s": wall,
               "disk_full": True}
    files = [writer.path]
    for write in (lambda: atomic_write_text(out_dir / "metrics.json", json.dumps(json_safe(metrics), indent=2) + "\n"),
                  lambda: provenance.write_scenario(scenario, out_dir),
                  lambda: provenance.write_run_json(out_dir, provenance.run_record(
                      scenario, overrides=spec.overrides, start_utc=history.get("start_utc"),
                      end_utc=provenance.utc_now(), wall_time_s=wall, command=history.get("command") or sys.argv,
                      extra={"label": label, "status": "failed", "message": message}))):
        try:
            files.append(write())
        except OSError:  # still no room: the rows and this message are what is left
            pass
    return RunOutcome("failed", label, {"time": last}, files, message, wall)


def _emergency_stop(sig, cosim, writer, spec, scenario, out_dir, wall, label, history, command) -> None:
    """End a run whose main thread hangs in an FMU call (from the watchdog thread): the rows up
    to the last communication point recorded go to ``results.csv``, ``metrics.json`` and
    ``run.json`` say ``"interrupted"``, one line to stderr, then the process exits at once with
    128 + the signal, leaving the FMU where it hangs (no fmi2Terminate: it would not return
    either; the operating system frees what the process held)."""
    import os

    native = getattr(cosim, "_native", None)
    try:
        if native is not None:
            cosim.k, cosim._fill = native.plan.k, native.plan.fill
        t = cosim.start + cosim.k * cosim.step
        message = (f"stopped by a second {signal.Signals(sig).name} while an FMU call at t = {t:.9g} s did not "
                   f"return; results up to t = {{last:.9g}} s in {out_dir}")
        try:
            cosim.flush()
        except SimulationError:
            pass
        message = message.format(last=writer.metrics.last_time if writer.rows else float("nan"))
        _record(cosim, writer, spec, scenario, out_dir, "interrupted", message, wall, label, history)
        sys.stderr.write(f"adcosim {command}: {message}\n")
        sys.stderr.flush()
    finally:
        os._exit(128 + sig)


def _draw(writer, out_dir, label, scenario, formats, flag, files, status, message) -> tuple[str, str]:
    """Draw the figures of a completed run (appended to ``files``); a signal meanwhile makes it
    ``interrupted``, the results kept."""
    try:
        if flag[0]:
            raise KeyboardInterrupt
        files += _plots(writer.path, out_dir, label, scenario, formats)
    except KeyboardInterrupt:
        status = "interrupted"
        sig = _state["signal"] or signal.SIGINT
        message = (f"interrupted by {signal.Signals(sig).name} while drawing the figures; the run completed, "
                   f"its results are in {out_dir} (figures incomplete)")
    return status, message


def _plots(csv_path: Path, out_dir: Path, label: str, scenario, formats, max_rows: int = 50001) -> list:
    """The run's figures (those of :func:`orchestration.reporting.plots.plot_run`, dead-zones and delays
    of ``scenario`` included) in ``formats``, from its CSV (every m-th row when it holds more
    than ``max_rows``)."""
    with open(csv_path, encoding="utf-8") as stream:
        header = stream.readline().strip().split(",")
        rows = sum(1 for _ in stream)
    stride = max(1, math.ceil(rows / max_rows))
    with open(csv_path, encoding="utf-8") as stream:
        stream.readline()
        lines = (line for i, line in enumerate(stream) if i % stride == 0)
        result = SimulationResult.from_csv_lines(header, lines,
                                                 metadata=scenario.run_metadata(scenario.simulation.master))
    return plots.plot_run(result, out_dir, label=label, formats=formats,
                          loop=plots.loop_nonlinearities(scenario))


# -- checkpoints ---------------------------------------------------------------------------

def _write_checkpoint(out_dir: Path, spec: RunSpec, cosim, writer, scenario_fp, fmus, wall, history) -> None:
    rows, offset = writer.position()
    states = {}
    for s in cosim.slaves:
        state = s.get_state()
        try:
            states[s.name] = base64.b64encode(s.serialize_state(state)).decode("ascii")
        finally:
            s.free_state(state)
    data = {
        "format": CHECKPOINT_FORMAT,
        "spec": asdict(spec),
        "scenario_fingerprint": scenario_fp,
        "fmus": fmus,
        "k": cosim.k,
        "time": cosim.start + cosim.k * cosim.step,
        "frame": cosim._frame.tolist(),
        "slaves": states,
        "elements": [e.get_state() for e in cosim._elements],
        "writer": {"rows": rows, "offset": offset},
        "metrics": writer.metrics.get_state(),
        "wall_time_s": wall,
        "provenance": history,
    }
    atomic_write_text(out_dir / CHECKPOINT, json.dumps(data) + "\n")


def _restore(cosim, writer, data: dict, path: Path) -> None:
    for s in cosim.slaves:
        raw = base64.b64decode(data["slaves"][s.name])
        try:
            state = s.deserialize_state(raw)
        except SimulationError as exc:  # bytes that are no state of this FMU: summarised, not dumped
            raise ScenarioError(str(path), f"slaves.{s.name}", f"{len(raw)} bytes that {s.name} does not take as "
                                f"its state ({_summary(exc)}): damaged checkpoint, cannot resume") from None
        try:
            s.set_state(state)
        finally:
            s.free_state(state)
    for e, es in zip(cosim._elements, data["elements"]):
        e.set_state(es)
    cosim._frame[:] = data["frame"]
    cosim.set_position(data["k"])
    writer.metrics.set_state(data["metrics"])


def read_checkpoint(out_dir) -> dict:
    """The checkpoint in ``out_dir`` (:class:`ScenarioError` if absent or not one)."""
    path = Path(out_dir) / CHECKPOINT
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(str(out_dir), "", f"no {CHECKPOINT}: nothing to resume "
                            "(run with --checkpoint-every SECONDS)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ScenarioError(str(path), "", f"not a readable checkpoint ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise ScenarioError(str(path), "format", f"not an adcosim checkpoint (expected {CHECKPOINT_FORMAT})")
    _check_checkpoint(data, path)
    return data


def _whole(value, low, high) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and low <= value <= high


def _finite(value, low=-math.inf) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= low


def _check_checkpoint(data: dict, path: Path) -> None:
    """The fields a resume uses before restoring the states, each of its type and range (one
    line naming the field otherwise; the states themselves are checked as they are restored)."""
    spec = data.get("spec")
    checks = [
        ("spec", isinstance(spec, dict), "a table"),
        ("k", _whole(data.get("k"), 0, 10**9), "a whole number of steps in [0, 1e9]"),
        ("time", _finite(data.get("time")), "a finite time [s]"),
        ("wall_time_s", _finite(data.get("wall_time_s"), 0.0), "a finite number of seconds >= 0"),
        ("writer", isinstance(data.get("writer"), dict), "a table"),
        ("fmus", isinstance(data.get("fmus"), dict) and all(
            isinstance(f, dict) and isinstance(f.get("guid"), str) and isinstance(f.get("sha256"), str)
            for f in data.get("fmus", {}).values()), "a table of FMU guids and digests"),
    ]
    if isinstance(data.get("writer"), dict):
        checks += [("writer.rows", _whole(data["writer"].get("rows"), 0, 10**12), "a whole number >= 0"),
                   ("writer.offset", _whole(data["writer"].get("offset"), 0, 2**62), "a byte offset >= 0")]
    if isinstance(spec, dict):
        every = spec.get("checkpoint_every")
        plot = spec.get("plot", [])
        checks += [
            ("spec.scenario", isinstance(spec.get("scenario"), str), "a scenario name or file"),
            ("spec.controller", spec.get("controller") is None or isinstance(spec.get("controller"), str), "a name"),
            ("spec.overrides", isinstance(spec.get("overrides", []), list)
             and all(isinstance(o, str) for o in spec.get("overrides", [])), "a list of KEY=VALUE strings"),
            ("spec.fmu_dir", isinstance(spec.get("fmu_dir", ""), str), "a folder"),
            ("spec.output_interval", _whole(spec.get("output_interval", 1), 1, 10**9), "a whole number in [1, 1e9]"),
            ("spec.checkpoint_every", every is None or (_finite(every) and every > 0), "a finite number of seconds > 0"),
            ("spec.plot", isinstance(plot, bool) or isinstance(plot, list) and all(isinstance(f, str) for f in plot),
             "figure formats"),
        ]
    for key, ok, allowed in checks:
        if not ok:
            raise ScenarioError(str(path), key, f"must be {allowed}: damaged checkpoint, cannot resume")


def _check_compatible(data: dict, out_dir: Path, scenario_fp: str, fmus: dict) -> None:
    path = out_dir / CHECKPOINT
    for name, now in fmus.items():
        then = data["fmus"].get(name)
        if then is None or then["guid"] != now["guid"] or then["sha256"] != now["sha256"]:
            raise ScenarioError(str(path), f"fmus.{name}",
                                f"was written with another build of {Path(now['path']).name} "
                                f"(guid or content differs); cannot resume")
    if set(data["fmus"]) != set(fmus) or data["scenario_fingerprint"] != scenario_fp:
        raise ScenarioError(str(path), "scenario_fingerprint",
                            "was written for another scenario (file, overrides or FMU paths changed); cannot resume")
    part = out_dir / "results.csv.part"
    final = out_dir / "results.csv"
    have = part if part.exists() else final
    if not have.exists() or have.stat().st_size < data["writer"]["offset"]:
        raise ScenarioError(str(out_dir), "", "results.csv(.part) is missing or shorter than the checkpoint")


MAX_STATE_BYTES = 1 << 30
"""The largest serialized FMU state a checkpoint may hold [bytes]."""


def check_checkpoint_whole(data: dict, out_dir: Path, cosim) -> None:
    """Before a resume writes anything: every field of the checkpoint against the others, this
    run and its rows (the header, the writer's byte offset at the end of a row after exactly
    ``writer.rows`` rows, the last row's time, ``time`` = start + ``k`` steps, the metrics' row
    count, the FMU states (one per instance, base64 of 1 byte to :data:`MAX_STATE_BYTES`), the
    elements and the frame). A mismatch is refused in one line naming the field.

    Raises
    ------
    ScenarioError
        Exit 2: ``[field] ...: damaged checkpoint, cannot resume``.
    """
    path = out_dir / CHECKPOINT

    def refuse(key: str, problem: str):
        return ScenarioError(str(path), key, f"{problem}: damaged checkpoint, cannot resume")

    k, rows, offset = data["k"], data["writer"]["rows"], data["writer"]["offset"]
    if k > cosim.n_steps:
        raise refuse("k", f"is {k}, past the run's last step {cosim.n_steps}")
    if data["time"] != cosim.start + k * cosim.step:
        raise refuse("time", f"is {data['time']!r} s, not the time of step k = {k} "
                             f"({cosim.start + k * cosim.step!r} s)")
    _check_states(data, cosim, refuse)
    _check_rows(data, out_dir, ",".join(("time", *cosim.record)) + "\n", rows, offset, refuse)


def _check_states(data: dict, cosim, refuse) -> None:
    """The checkpoint's FMU states, element states, frame and metrics against this run."""
    slaves = data.get("slaves")
    names = [s.name for s in cosim.slaves]
    if not isinstance(slaves, dict) or sorted(slaves) != sorted(names):
        raise refuse("slaves", f"must hold one state for each of {', '.join(names)}")
    for name in names:
        text = slaves[name]
        size = len(text) // 4 * 3 if isinstance(text, str) else 0
        try:
            ok = 0 < size <= MAX_STATE_BYTES and len(base64.b64decode(text, validate=True)) > 0
        except (ValueError, TypeError):
            ok = False
        if not ok:
            raise refuse(f"slaves.{name}", f"must be base64 of 1 to {MAX_STATE_BYTES} bytes "
                                           f"(holds {len(text) if isinstance(text, str) else 0} characters)")
    elements = sum(len(c.elements) for c in cosim.connections)
    if not isinstance(data.get("elements"), list) or len(data["elements"]) != elements:
        raise refuse("elements", f"must hold {elements} element states")
    frame = data.get("frame")  # its length is checked as it is restored (the frame is laid out then)
    if not isinstance(frame, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in frame):
        raise refuse("frame", "must be a list of numbers")
    metrics = data.get("metrics")
    if not isinstance(metrics, dict) or not isinstance(metrics.get("rows"), int) \
            or not isinstance(metrics.get("pending"), list) \
            or metrics["rows"] + len(metrics["pending"]) != data["writer"]["rows"]:
        raise refuse("metrics.rows", f"must count the writer's {data['writer']['rows']} rows")


def _check_rows(data: dict, out_dir: Path, header: str, rows: int, offset: int, refuse) -> None:
    """The rows file (``results.csv.part``, else ``results.csv``) against the checkpoint: its
    header, ``writer.offset`` at the end of row ``writer.rows``, the last row's time."""
    part, final = out_dir / "results.csv.part", out_dir / "results.csv"
    have = part if os.path.lexists(part) else final
    try:
        fd = folder.open_file(have)
    except FileNotFoundError:
        raise ScenarioError(str(out_dir), "", "results.csv(.part) is missing: cannot resume") from None
    with os.fdopen(fd, "rb") as stream:
        size = os.fstat(stream.fileno()).st_size
        if size < offset:
            raise refuse("writer.offset", f"is {offset}, past the end of {have.name} ({size} bytes)")
        head = stream.read(min(offset, len(header.encode()) + 1))
        if not head.startswith(header.encode()):
            raise ScenarioError(str(have), "header", "is not the header of this run's columns "
                                "(another run's rows or a damaged file): cannot resume")
        count, last, done = 0, b"", len(header.encode())
        stream.seek(done)
        while done < offset:
            chunk = stream.read(min(1 << 20, offset - done))
            count += chunk.count(b"\n")
            last = (last + chunk)[-(1 << 16):]
            done += len(chunk)
    if offset < len(header.encode()) or (offset > len(header.encode()) and not last.endswith(b"\n")):
        raise refuse("writer.offset", f"is {offset}, not the end of a row of {have.name}")
    if count != rows:
        raise refuse("writer.rows", f"is {rows}, but {have.name} holds {count} rows up to writer.offset")
    if rows:
        first = last[:-1].rpartition(b"\n")[2].split(b",", 1)[0]
        recorded = data["metrics"].get("last_time")
        try:
            ok = float(first) == recorded and recorded <= data["time"]
        except (ValueError, TypeError):
            ok = False
        if not ok:
            raise refuse("metrics.last_time", f"is {recorded!r}, not the time of the last row ({first.decode()!r} s)")


def resume(out_dir, *, progress=None, plot=None) -> RunOutcome:
    """Continue the run whose checkpoint is in ``out_dir`` (same files, same numbers).

    ``plot``: the figure formats (as :attr:`RunSpec.plot`); None keeps the run's own.
    """
    data = read_checkpoint(out_dir)
    try:
        spec = RunSpec(**data["spec"])
    except TypeError as exc:
        raise ScenarioError(str(Path(out_dir) / CHECKPOINT), "spec", str(exc)) from None
    if plot is not None:
        spec.plot = plot
    return run_streamed(spec, out_dir, progress=progress, _checkpoint=data)
