"""Running the cases of a study: in this process, in N worker processes, or on a Dask cluster.

A *case* is one validated scenario (:class:`CaseSpec`); running it gives a
:class:`CaseOutcome` (status, failure, metrics, optionally the full result). Every executor
runs the same function, :func:`run_case`, so a case gives the same numbers wherever it runs.

Warm start: each worker process (or Dask worker thread) keeps a :class:`SlavePool` of loaded
FMU instances, one per (instance name, ``.fmu`` file). The first case that needs an instance
extracts, loads and instantiates it; every later case calls ``fmi2Reset`` on it
(:meth:`orchestration.cosim.fmi.FmuSlave.reset`), sets that case's parameters and initializes it
again: no extraction, no library load, no ``fmi2Instantiate`` per case; and a case whose loop
differs from the last one's only in the components' parameters restarts that case's
co-simulation (:meth:`SlavePool.cosimulation`): its schedule and the step runner's plan are
not built again. pythonfmu's
``fmi2Reset`` builds a new Python slave object, so a warm case starts from exactly the
state of a fresh instance (same per-case results, bit for bit; ``tests/test_study.py``).
The instance that failed a case is closed, not reused (all of them if the failure is
not an FMU's).

Executors (:func:`execute`): ``workers == 1`` runs in this process; ``workers > 1`` a
:class:`concurrent.futures.ProcessPoolExecutor`; ``scheduler="tcp://host:8786"`` a Dask
distributed cluster (extra ``cluster``; start the workers with ``--nthreads 1``, one process
per core; the FMU files must be readable at the same path on every worker).
"""

from __future__ import annotations

import multiprocessing.util
import os
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

from . import signals
from ..errors import DivergenceError, ElementError, ScenarioError, SimulationError
from ..hosts.execution import build_cosimulation
from ..cosim.fmi import FmuSlave
from ..cosim.model_description import resolved
from ..outputs.results import SimulationResult, is_metric_input
from .failures import describe_failure
from .workers import client_for, default_workers, keep_freed_memory, terminate, worker_pool
from ..scenario.load import Scenario

__all__ = ["CaseSpec", "CaseOutcome", "ReusableSlave", "SlavePool", "run_case", "execute", "STATUSES"]

STATUSES = ("ok", "failed", "diverged", "terminated")
"""Case statuses: finished; failed (an FMU or element error, an invalid sample); diverged
(non-finite values, a non-finite plant state, or |e| above the study's bound); terminated (an
FMU ended the simulation before the stop time: metrics over what ran)."""


@dataclass(frozen=True)
class CaseSpec:
    """One case of a study, ready to run anywhere (picklable).

    Parameters
    ----------
    run : int
        Case number in the study (a Monte Carlo sample number, shared by the controllers).
    controller : str
        ``adaptive``, ``pd``, ``neural`` (or the scenario's own, by its short name).
    params : tuple of (str, str)
        The varied or swept parameters as in ``--set`` and their values as text.
    scenario : Scenario, optional
        The validated scenario; None if it did not validate (then ``invalid`` says why).
    invalid : str
        Why the case is not runnable (e.g. a sample out of range); the case fails at once.
    want_result : bool
        Send the full :class:`SimulationResult` back (traces, overlays).
    diverge_above : float
        A case whose ``|e|`` exceeds this bound (in e's unit) anywhere is ``diverged``.
    """

    run: int
    controller: str
    params: tuple[tuple[str, str], ...]
    scenario: Scenario | None
    invalid: str = ""
    want_result: bool = False
    diverge_above: float = 10.0


@dataclass
class CaseOutcome:
    """What a case gave: status, failure (reason, time), flat metrics, timings.

    ``finished_utc``: when the case ended (ISO 8601, UTC), ``worker``: ``host:pid``.
    ``metrics`` holds ``<channel>.<metric>`` (see :func:`flat_metrics`); ``timings`` the wall
    times [s] of the set-up (``setup_s``: slaves from the pool, reset, initialization) and of
    the master loop (``loop_s``), and ``total_s`` in the worker.
    """

    run: int
    controller: str
    params: tuple[tuple[str, str], ...]
    status: str
    reason: str = ""
    fail_time: float | None = None
    metrics: dict[str, float] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    result: SimulationResult | None = None
    worker: str = ""
    finished_utc: str = ""


# -- warm-started FMU instances ---------------------------------------------------------

class ReusableSlave(FmuSlave):
    """An :class:`FmuSlave` that survives its co-simulation and starts the next one warm.

    :meth:`initialize` loads and instantiates the FMU the first time; afterwards it resets
    the instance (``fmi2Reset``) and initializes it with the current :attr:`parameters`.
    :meth:`close` keeps it loaded (the master calls it after every run); :meth:`release`
    frees it for good.
    """

    warm_starts = 0

    def initialize(self, start: float, stop: float | None = None) -> None:
        if self._component is None:
            super().initialize(start, stop)
            return
        self.reset()
        self.log.clear()
        self._enter_initialization(start, stop)
        self.warm_starts += 1

    def set_parameters(self, parameters) -> None:
        """Replace the start values set at the next :meth:`initialize` (checked)."""
        self.parameters = {k: self._check_parameter(k, v) for k, v in (parameters or {}).items()}

    def close(self) -> None:
        """Keep the instance for the next case (see :meth:`release`)."""

    def release(self) -> None:
        """Free the instance, unload the library, delete the extraction."""
        FmuSlave.close(self)


class SlavePool:
    """Loaded FMU instances of one worker, reused case after case.

    Use as the ``slave_factory`` of :func:`orchestration.hosts.execution.build_cosimulation`.
    Not thread-safe: one pool per thread (:func:`local_pool`).
    """

    def __init__(self):
        keep_freed_memory()  # a process that runs cases reuses their arrays' memory
        self._slaves: dict[tuple[str, Path], ReusableSlave] = {}
        self.loads = 0
        self.builds = 0
        self._last: tuple[tuple, Any] | None = None  # (structure, co-simulation) of the last case

    def __call__(self, path, name: str, parameters=None, *, logging_on: bool = True) -> ReusableSlave:
        key = (name, resolved(path))
        slave = self._slaves.get(key)
        if slave is None:
            slave = ReusableSlave(path, name, parameters, logging_on=logging_on)
            self._slaves[key] = slave
            self.loads += 1
        else:
            slave.set_parameters(parameters)
        return slave

    def cosimulation(self, scenario: Scenario):
        """The co-simulation of ``scenario`` on this pool's instances: the last case's, restarted
        with ``scenario``'s parameters, when only the components' parameters differ (a Monte
        Carlo sample, a sweep point, a tuning trial: the schedule and the step runner's plan are
        kept), else a new one (:func:`~orchestration.hosts.execution.build_cosimulation`)."""
        structure = _structure(scenario)
        if self._last is not None and self._last[0] == structure:
            cosim = self._last[1]
            for c in scenario.components:
                self(c.path, c.name, c.parameter_dict)
            cosim.restart()
            return cosim
        cosim = build_cosimulation(scenario, slave_factory=self)
        self._last, self.builds = (structure, cosim), self.builds + 1
        return cosim

    def discard(self, slaves: Iterable[Any]) -> None:
        """Free these instances (after a failed case) so the next case loads them anew."""
        self._last = None
        for slave in slaves:
            for key, held in list(self._slaves.items()):
                if held is slave:
                    del self._slaves[key]
                    try:
                        held.release()
                    except Exception:  # pragma: no cover - best effort clean-up
                        pass

    def close(self) -> None:
        """Free every instance."""
        self.discard(list(self._slaves.values()))

    def __len__(self) -> int:
        return len(self._slaves)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _structure(scenario: Scenario) -> tuple:
    """What :func:`~orchestration.hosts.execution.build_cosimulation` builds from, but the
    components' parameters: two scenarios equal in it co-simulate the same loop."""
    return (scenario.name, scenario.simulation, scenario.connections, scenario.outputs, scenario.channels,
            tuple((c.name, c.path, c.model_identifier) for c in scenario.components))


_local = threading.local()
_pools: list[SlavePool] = []
_pools_lock = threading.Lock()


def local_pool() -> SlavePool:
    """The pool of the calling thread (created on first use, freed at process exit)."""
    pool = getattr(_local, "pool", None)
    if pool is None:
        pool = _local.pool = SlavePool()
        with _pools_lock:
            if not _pools:
                import atexit

                atexit.register(_close_pools)
                # worker processes of multiprocessing leave through os._exit: no atexit there
                multiprocessing.util.Finalize(None, _close_pools, exitpriority=10)
            _pools.append(pool)
    return pool


def _close_pools() -> None:
    with _pools_lock:
        pools, _pools[:] = list(_pools), []
    for pool in pools:
        pool.close()


# -- one case ---------------------------------------------------------------------------

METRIC_NAMES = ("max_abs_e_last", "rms_e", "max_abs_e", "max_abs_v", "chattering")
"""Per-channel metrics of a case (:func:`orchestration.outputs.results.tracking_metrics` and the
largest |e| over the whole run, ``max_abs_e``)."""

METRIC_SIGNALS = {"max_abs_e_last": "e", "rms_e": "e", "max_abs_e": "e", "max_abs_v": "v", "chattering": "v"}
"""Metric -> the signal whose unit it has (``chattering``: that unit per second)."""


def metric_columns(channels) -> tuple[str, ...]:
    """The metric columns of a study table: ``<channel>.<metric>`` per channel, in order."""
    return tuple(f"{c.name}.{m}" for c in channels for m in METRIC_NAMES)


def metric_units(channels) -> dict[str, str]:
    """Metric column -> its unit from the model descriptions ("" where none is declared)."""
    units = {}
    for c in channels:
        for m, signal in METRIC_SIGNALS.items():
            unit = c.unit(signal)
            units[f"{c.name}.{m}"] = f"{unit}/s" if unit and m == "chattering" else unit
    return units


def flat_metrics(result: SimulationResult) -> dict[str, float]:
    """``{"<channel>.max_abs_e_last": ..., "<channel>.rms_e": ..., ...}`` of a finished run."""
    metrics = result.metrics()
    flat: dict[str, float] = {}
    controller = metrics.get("controller")
    for channel in result.channels(controller):
        values = metrics.get("channels", {}).get(channel.name)
        if values is None:
            continue
        for name in METRIC_NAMES:
            if name in values:
                flat[f"{channel.name}.{name}"] = float(values[name])
        e = f"{controller}.e{channel.index}"
        if e in result:
            flat[f"{channel.name}.max_abs_e"] = float(np.max(np.abs(result[e])))
    return flat


def _diverged_message(text: str) -> bool:
    text = text.lower()
    return "diverged" in text or "non-finite" in text or "not finite" in text


def run_case(spec: CaseSpec, pool: SlavePool | None = None) -> CaseOutcome:
    """Co-simulate one case with warm-started FMUs; never raises for a failing case.

    Parameters
    ----------
    spec : CaseSpec
    pool : SlavePool, optional
        Default: the calling thread's pool (:func:`local_pool`).

    Returns
    -------
    CaseOutcome
        ``ok``, ``failed`` (reason and time of the failure) or ``diverged``.
    """
    outcome = _run_case(spec, pool)
    outcome.finished_utc = datetime.now(timezone.utc).isoformat(timespec="microseconds")
    return outcome


class _stop_on_signal:
    """While a case runs in the main thread of the adcosim process, SIGINT/SIGTERM set the
    master's stop flag (the handlers of :func:`orchestration.studies.signals.install_signal_handlers`):
    the case stops at its next communication point, never inside an FMU call, and the
    interrupt reaches the study as :class:`KeyboardInterrupt` (the case is no row: a resumed
    study runs it again). Elsewhere (worker processes, Dask threads) nothing changes."""

    def __init__(self, flag):
        self.flag, self.previous, self.active = flag, None, False

    def __enter__(self):

        self.active = threading.current_thread() is threading.main_thread()
        if self.active:
            self.previous, signals._state["flag"] = signals._state["flag"], self.flag
        return self

    def __exit__(self, exc_type, exc, tb):

        if self.active:
            signals._state["flag"] = self.previous
        if self.flag[0] and exc_type is None or self.flag[0] and issubclass(exc_type, Exception):
            raise KeyboardInterrupt
        return False


def _run_case(spec: CaseSpec, pool: SlavePool | None = None) -> CaseOutcome:
    """The body of :func:`run_case` (without the end time)."""
    tic = time.perf_counter()
    outcome = CaseOutcome(spec.run, spec.controller, spec.params, "failed",
                          worker=f"{os.uname().nodename}:{os.getpid()}")
    if spec.scenario is None:
        outcome.reason = spec.invalid or "invalid case"
        return outcome
    pool = local_pool() if pool is None else pool
    cosim = pool.cosimulation(spec.scenario)
    with _stop_on_signal(cosim.stop_flag):
        try:
            cosim.initialize()
            setup = time.perf_counter()
            result = cosim.run(columns=None if spec.want_result else is_metric_input)
            loop = time.perf_counter() - setup
        except (SimulationError, ElementError, ScenarioError, ArithmeticError, ValueError, KeyError,
                TypeError, RuntimeError, OSError) as exc:
            # the failing instance may be in an Error or Fatal state: free it; the others
            # stopped between two steps and are reset by the next case
            culprit = [s for s in cosim.slaves if s.name == getattr(exc, "instance", None)]
            pool.discard(culprit or cosim.slaves)
            outcome.reason = " ".join(str(exc).split())
            outcome.fail_time = getattr(exc, "time", None)
            diverged = isinstance(exc, DivergenceError) or _diverged_message(outcome.reason)
            if isinstance(exc, SimulationError) and not cosim.stop_flag[0]:
                # worded and classified as `adcosim run` does (non-finite or overflowing values)

                status, outcome.reason = describe_failure(exc, cosim, spec.scenario,
                                                          [f"{k}={v}" for k, v in spec.params])
                diverged = diverged or status == "diverged"
            outcome.status = "diverged" if diverged else "failed"
            outcome.timings = {"total_s": time.perf_counter() - tic}
            return outcome
    outcome.metrics = flat_metrics(result)
    outcome.timings = {"setup_s": setup - tic, "loop_s": loop, "total_s": time.perf_counter() - tic}
    bad = cosim.first_nonfinite_row()
    if bad is not None:
        outcome.status = "diverged"
        outcome.fail_time = float(result.time[bad])
        outcome.reason = "non-finite values recorded"
    else:
        worst, unit = max(((v, metric_units(spec.scenario.channels).get(k, "")) for k, v in outcome.metrics.items()
                           if k.endswith(".max_abs_e")), default=(0.0, ""))
        if worst > spec.diverge_above:
            unit = f" {unit}" if unit else ""
            outcome.status = "diverged"
            outcome.reason = f"max |e| = {worst:.3g}{unit} > {spec.diverge_above:g}{unit}"
        else:
            outcome.status = "ok"
    if outcome.status == "ok" and result.metadata.get("terminated_by") is not None:  # an FMU ended it
        outcome.status, outcome.fail_time = "terminated", result.metadata["terminated_at"]
        outcome.reason = f"terminated by {result.metadata['terminated_by']} at t = {outcome.fail_time:.9g} s"
    if spec.want_result:
        outcome.result = result
    return outcome


# -- executors --------------------------------------------------------------------------

def execute(specs: Sequence[CaseSpec], *, workers: int | None = None, scheduler: str | None = None,
            ) -> Iterator[CaseOutcome]:
    """Run the cases; yield their outcomes as they finish (any order).

    Parameters
    ----------
    specs : sequence of CaseSpec
    workers : int, optional
        Local worker processes (default :func:`default_workers`); 1 runs in this process.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``); then ``workers`` is
        ignored and the cluster's workers run the cases.

    Raises
    ------
    ScenarioError
        ``workers < 1``, or ``scheduler`` given without the ``cluster`` extra, or the
        scheduler cannot be reached.
    """
    if not specs:
        return
    if scheduler is not None:
        yield from _execute_dask(specs, scheduler)
        return
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ScenarioError("--workers", str(workers), "must be >= 1")
    workers = min(workers, len(specs))
    if workers == 1:
        with SlavePool() as pool:
            for spec in specs:
                yield run_case(spec, pool)
        return
    executor = worker_pool(workers)
    try:
        yield from run_in_chunks(executor, run_case, specs, workers)
    except BaseException:  # an interrupt (KeyboardInterrupt), or the consumer stopped early
        terminate(executor)
        raise
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


CHUNK_S = 0.05
"""About how long one task of a local pool runs [s]: the cases of a study go to the workers in
chunks this long (measured on the cases done so far), so that a worker seldom waits for its
next case (a pool hands a worker its next task only after the last one's result came back
to this process) while an interrupt loses at most this much work per worker."""

MAX_CHUNK = 32
"""The most cases in one task of a local pool."""


def _run_chunk(function, specs: Sequence[CaseSpec]) -> list[CaseOutcome]:
    """``function(spec)`` for each of ``specs``, in a worker (one task of :func:`run_in_chunks`)."""
    return [function(spec) for spec in specs]


def run_in_chunks(executor, function, specs: Sequence[CaseSpec], workers: int) -> Iterator[CaseOutcome]:
    """Run ``function(spec)`` for every spec on a local pool's workers; yield the outcomes as
    their chunks finish.

    The first cases go one by one; later chunks are sized to take about :data:`CHUNK_S` (from
    the workers' times of the cases done), smaller towards the end so that the workers finish
    together, with two chunks per worker in flight.
    """
    from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, wait

    flying: dict = {}
    position, done, seconds = 0, 0, 0.0

    def submit() -> list[CaseOutcome]:
        """Top the chunks in flight up; the cases a broken pool no longer takes, as failed rows."""
        nonlocal position
        while position < len(specs) and len(flying) < 2 * workers:
            left = len(specs) - position
            size = 1 if not done else int(min(MAX_CHUNK, max(1.0, CHUNK_S * done / max(seconds, 1e-9)),
                                              max(1, left // (2 * workers))))
            chunk = specs[position:position + size]
            try:
                flying[executor.submit(_run_chunk, function, chunk)] = chunk
            except BrokenExecutor as exc:  # a worker died (a crash in an FMU): the pool takes nothing more
                lost, position = specs[position:], len(specs)
                return [_worker_error(spec, exc) for spec in lost]
            position += len(chunk)
        return []

    outcomes = submit()
    while flying or outcomes:
        finished = wait(flying, return_when=FIRST_COMPLETED)[0] if flying else ()
        outcomes += [o for future in finished for o in _results_or_failures(future, flying.pop(future))]
        done += len(outcomes)
        seconds += sum(o.timings.get("total_s", 0.0) for o in outcomes)
        outcomes += submit()  # before handing the outcomes on: the workers keep busy while they are recorded
        yield from outcomes
        outcomes = []


def _results_or_failures(future, specs: Sequence[CaseSpec]) -> list[CaseOutcome]:
    """The outcomes of a chunk's future; a lost worker (a crash in an FMU) makes its cases failed rows."""
    try:
        return future.result()
    except Exception as exc:  # BrokenProcessPool, an unpicklable result
        return [_worker_error(spec, exc) for spec in specs]


def _result_or_failure(future, spec: CaseSpec) -> CaseOutcome:
    """The outcome of a future; a lost worker (a crash in an FMU) makes the case a failed row."""
    try:
        return future.result()
    except Exception as exc:  # BrokenProcessPool, a Dask worker lost, an unpicklable result
        return _worker_error(spec, exc)


def _worker_error(spec: CaseSpec, exc: Exception) -> CaseOutcome:
    return CaseOutcome(spec.run, spec.controller, spec.params, "failed",
                       reason=f"worker error: {type(exc).__name__}: {' '.join(str(exc).split())}")


def _execute_dask(specs: Sequence[CaseSpec], scheduler: str) -> Iterator[CaseOutcome]:
    try:
        from distributed import as_completed
    except ImportError:
        raise ScenarioError("--scheduler", scheduler,
                            "needs Dask distributed: pip install 'adcosim[cluster]'") from None
    client = client_for(scheduler)
    try:
        stamp = f"{os.getpid()}-{time.time_ns()}"
        futures = {client.submit(run_case, spec, pure=False, key=f"adcosim-case-{spec.run}-{spec.controller}-{i}-{stamp}"): spec
                   for i, spec in enumerate(specs)}
        for future in as_completed(list(futures)):
            yield _result_or_failure(future, futures[future])
            future.release()
    finally:
        client.close()
