"""What every study stands on: loading a scenario, checking an output folder, exporting a run.

The commands (:mod:`orchestration.studies.commands`), the study engine
(:mod:`orchestration.studies.engine`) and the case runner (:mod:`orchestration.studies.runner`)
all load scenarios the same way (FMUs built on first use), refuse an unwritable output folder
before anything runs, read a ``plot`` argument as figure formats and write one run's files
(results, metrics, figures, provenance) the same way. Those helpers live here, below all three,
so imports flow one way: commands -> engine -> parallel -> runner -> shared.
"""

from __future__ import annotations

import contextlib
import os
from datetime import datetime, timedelta
from pathlib import Path
from typing import Sequence

from fmu_src.models import CONTROLLERS

from ..standalone.build import select_fmus
from ..errors import ScenarioError
from ..outputs import folder
from ..reporting import plots, provenance, style
from ..outputs.results import SimulationResult
from ..scenario.load import Scenario, load_scenario

__all__ = ["CONTROLLER_LABELS", "load", "check_output_dir", "figure_formats", "export_run"]

CONTROLLER_LABELS = {name: model.label for name, model in CONTROLLERS.items()}
"""Legend labels of the controllers (from the catalog, :data:`fmu_src.models.MODELS`)."""


def load(name_or_path, *, controller=None, overrides: Sequence[str] = (), fmu_dir="build/fmus",
         build: bool = True) -> Scenario:
    """Build the FMUs if needed (``build``; else refuse missing or stale ones), then load, modify
    and validate a scenario. FMUs are put into ``fmu_dir`` only once the scenario loaded from the
    fresh builds validates: a refused scenario builds nothing there. ``fmu_dir`` may be a
    :class:`~orchestration.standalone.build.FmuSource` asking for the standalone builds."""
    fmus = select_fmus(fmu_dir, build=build, check=lambda staged: load_scenario(
        name_or_path, overrides=list(overrides), controller=controller, fmus=staged))  # refused: nothing built
    return load_scenario(name_or_path, overrides=list(overrides), controller=controller, fmus=fmus)


def check_output_dir(out_dir, option="--out") -> Path:
    """Refuse an output folder that cannot be written, before anything runs; create nothing.

    Raises
    ------
    ScenarioError
        If ``out_dir`` is an existing file, a git work tree's root or in the project's sources
        (:func:`orchestration.outputs.folder.check_folder`), or its nearest existing ancestor
        is not a writable folder.
    """
    if not str(out_dir).strip():
        raise ScenarioError(option, repr(str(out_dir)), "is empty (give a folder; '.' for the current one)")
    out_dir = Path(out_dir)
    folder.check_folder(out_dir, option)
    if out_dir.exists() and not out_dir.is_dir():
        raise ScenarioError(option, str(out_dir), "exists and is not a folder")
    probe = out_dir
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise ScenarioError(option, str(out_dir), f"cannot be written ({probe} is not a writable folder)")
    return out_dir


def figure_formats(plot) -> tuple[str, ...]:
    """The figure formats a ``plot`` argument asks for: False -> none, True -> PNG, or the formats given."""
    if not plot:
        return ()
    if plot is True:
        return style.DEFAULT_FORMATS
    try:
        return plots.check_formats([plot] if isinstance(plot, str) else plot)
    except ValueError as exc:
        raise ScenarioError("--format", ",".join(map(str, plot)), str(exc)) from None


def export_run(result: SimulationResult, out_dir: Path, label: str, plot, scenario: Scenario | None = None,
            overrides: Sequence[str] = (), end_utc: str | None = None, pool=None) -> list[Path]:
    """Write a run's results, metrics, figures and provenance (``scenario.toml``, ``run.json``).

    ``end_utc`` is when the run finished (default: now, for a run exported as soon as it ends);
    its start is that minus the run's wall time. ``pool``: a :class:`orchestration.studies.commands._Workers` that draws the
    figures, one future per figure in the list
    (:func:`orchestration.studies.commands._resolved` turns them into paths).
    """
    end = end_utc or provenance.utc_now()
    files = list(result.export(out_dir).values())
    formats = figure_formats(plot)
    if formats and pool is not None:
        files += [pool.submit(plots.plot_run_figure, result, out_dir, figure, label=label, formats=formats,
                              scenario=scenario) for figure in style.RUN_FIGURES]
    elif formats:
        loop = plots.loop_nonlinearities(scenario) if scenario is not None else None
        files += plots.plot_run(result, out_dir, label=label, formats=formats, loop=loop)
    if scenario is not None:
        start = datetime.fromisoformat(end) - timedelta(seconds=result.wall_time)
        files.append(provenance.write_scenario(scenario, out_dir))
        files.append(provenance.write_run_json(out_dir, provenance.run_record(
            scenario, overrides=overrides, start_utc=start.isoformat(timespec="microseconds"), end_utc=end,
            wall_time_s=result.wall_time,
            extra={"label": label, **({"master_loop": result.loop} if result.loop else {})})))
    return files


@contextlib.contextmanager
def locked_output_folder(path, option: str, force: bool = False):
    """A command's output folder ``path`` (given by ``option``) checked and locked for its whole
    run (one writer per folder), with ``force`` in effect (:mod:`orchestration.outputs.folder`);
    no folder (None or blank: the command refuses it, before anything is written): nothing."""
    if path is None or not str(path).strip():
        yield
        return
    previous = folder.set_force(force)
    try:
        check_output_dir(path, option)
        with folder.FolderLock(path, option):
            yield
    finally:
        folder.set_force(previous)
