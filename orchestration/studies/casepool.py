"""Workers kept across batches of cases: what a search asking for cases batch by batch runs on.

:func:`orchestration.studies.parallel.execute` starts its workers for one list of cases and
stops them at its end. A search (:mod:`orchestration.studies.tune`) asks for a few cases at a
time, each batch depending on the last; starting a process pool (and loading every FMU in
it) per batch would cost more than the cases. :class:`CasePool` keeps the same executors
alive from batch to batch: this process with one :class:`~orchestration.studies.parallel.SlavePool`
(``workers == 1``), one pool of :func:`orchestration.studies.workers.worker_pool` whose workers keep
their FMUs loaded (``workers > 1``), or a Dask cluster (``scheduler``). Every case runs
:func:`orchestration.studies.parallel.run_case`, as in every study: the same numbers wherever
it runs, its metrics computed as ``adcosim run`` computes those of ``metrics.json``
(:func:`run_case_as_run`): re-running a case's scenario gives its numbers bit for bit.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Iterator, Sequence

from ..errors import ScenarioError
from ..outputs.results import TrackingAccumulator
from .parallel import METRIC_NAMES, CaseOutcome, CaseSpec, SlavePool, _execute_dask, run_case, run_in_chunks
from .workers import terminate, worker_pool

__all__ = ["CasePool", "run_case_as_run"]


def run_case_as_run(spec: CaseSpec, pool: SlavePool | None = None) -> CaseOutcome:
    """:func:`~orchestration.studies.parallel.run_case`, with the per-channel metrics summed as
    ``adcosim run`` sums those of its ``metrics.json`` (block-wise,
    :class:`~orchestration.outputs.results.TrackingAccumulator`; the in-memory sums of a study
    table may differ in the last bit): a tuning's best value is what re-running its scenario
    reports. The full result is sent back only if ``spec.want_result``."""
    return _as_run(run_case(replace(spec, want_result=True), pool), spec)


def _as_run(outcome: CaseOutcome, spec: CaseSpec) -> CaseOutcome:
    """The outcome of ``spec`` run with its result: the metrics summed as ``adcosim run`` does."""
    result = outcome.result
    if result is not None:
        accumulator = TrackingAccumulator(result.names, channels=spec.scenario.channels)
        accumulator.add(result.time, result.values)
        for name, values in accumulator.metrics()["channels"].items():
            outcome.metrics.update({f"{name}.{m}": float(values[m]) for m in METRIC_NAMES if m in values})
        outcome.result = result if spec.want_result else None
    return outcome


class CasePool:
    """Run batches of cases on workers started once (see the module docstring).

    Parameters
    ----------
    workers : int
        Local worker processes; 1 runs the cases in this process (a SIGINT/SIGTERM stops a
        case at its next communication point).
    scheduler : str, optional
        A Dask scheduler's address (``tcp://host:8786``); then ``workers`` is ignored.
    """

    def __init__(self, workers: int = 1, scheduler: str | None = None):
        if int(workers) < 1:
            raise ScenarioError("--workers", str(workers), "must be >= 1")
        self.workers, self.scheduler = int(workers), scheduler
        self._slaves: SlavePool | None = None
        self._executor = None

    def run(self, specs: Sequence[CaseSpec]) -> Iterator[CaseOutcome]:
        """Run ``specs``; yield their outcomes as they finish (any order with workers)."""
        if self.scheduler is not None:
            by_run = {spec.run: spec for spec in specs}  # the results come back: the metrics are summed here
            for outcome in _execute_dask([replace(spec, want_result=True) for spec in specs], self.scheduler):
                yield _as_run(outcome, by_run[outcome.run])
            return
        if self.workers == 1:
            if self._slaves is None:
                self._slaves = SlavePool()
            for spec in specs:
                yield run_case_as_run(spec, self._slaves)
            return
        yield from self._run_processes(specs)

    def _run_processes(self, specs: Sequence[CaseSpec]) -> Iterator[CaseOutcome]:
        if self._executor is None:
            self._executor = worker_pool(self.workers)
        try:
            yield from run_in_chunks(self._executor, run_case_as_run, specs, self.workers)
        except BaseException:  # an interrupt, or the consumer stopped early: the workers go now
            self._stop()
            raise

    def _stop(self) -> None:
        executor, self._executor = self._executor, None
        if executor is not None:
            terminate(executor)
            executor.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        """Stop the workers and free this process's FMU instances."""
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
        if self._slaves is not None:
            self._slaves.close()
            self._slaves = None

    def __enter__(self) -> "CasePool":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self._stop()
        self.close()
