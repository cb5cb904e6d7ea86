"""The FMUs a scenario asks for: the build package's one door for the scenario loader.

The loader checks a scenario; whatever FMU it needs it asks for here, and this module decides
what to build: the folder's FMUs (built on first use), a shaped FMU for a ``fmu = {shape = ...}``
table, and with a standalone selection the standalone build of a component with its String
values compiled in (a catalog model's variant, a shaped FMU's twin). Each build is made once
and reused while its sources are unchanged (see the functions it calls).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping

from . import DEFAULT_FMU_DIR, BuildError, ensure_fmus
from ..standalone.build import STANDALONE_MODELS, build_kind, resolve_standalone_variant
from .shapes import ShapeError, resolve_shaped_fmu, resolve_standalone_shaped, resolve_standalone_twin, spec_from_description

__all__ = ["BuildError", "ShapeError", "find_fmus", "provide_fmu", "provide_fmus"]


def find_fmus(directory=DEFAULT_FMU_DIR) -> dict[str, Path]:
    """Model identifier -> path of every ``<identifier>.fmu`` in ``directory`` (nothing built)."""
    directory = Path(directory)
    return {p.stem: p for p in sorted(directory.glob("*.fmu"))} if directory.is_dir() else {}


def provide_fmus(fmus: Mapping[str, Path] | str | Path | None = None) -> Mapping[str, Path]:
    """The FMU selection a scenario's components are looked up in: ``None``, the FMUs of
    ``build/fmus`` (built there on first use, rebuilt when their sources changed, as the CLI
    does); a folder, the FMUs in it as they are; a mapping (a standalone selection of
    :func:`orchestration.standalone.build.select_fmus` too), itself."""
    if fmus is None:
        return ensure_fmus(DEFAULT_FMU_DIR)
    if isinstance(fmus, (str, Path)):
        return find_fmus(fmus)
    return fmus


def provide_fmu(fmu, fmus: Mapping[str, Path], strings: Mapping[str, str] | None = None, found: Path | None = None,
                description=None, warn: Callable[[str], None] | None = None) -> Path:
    """The FMU that runs one component, built where needed.

    Parameters
    ----------
    fmu : dict or str
        The component's ``fmu``: a shape table (its FMU is built once beside the selection's
        FMUs), or a model identifier or path (the FMU ``found``).
    fmus : mapping
        The selection of :func:`provide_fmus`; a standalone one (``fmus.standalone``) asks for
        standalone builds, made in ``fmus.directory``.
    strings : mapping, optional
        The component's String values: a standalone build compiles them in.
    found : pathlib.Path, optional
        For an identifier or path, the FMU the loader looked up and read.
    description : optional
        Its model description (fmpy's): a shaped FMU given by path has a standalone twin built
        from the shape it records.
    warn : callable, optional
        Told, in one line, that a Python FMU without a standalone build runs as it is.

    Raises
    ------
    ShapeError
        A shape table out of range, or a twin that cannot be built.
    BuildError
        A build that failed.
    """
    standalone = getattr(fmus, "standalone", False)
    strings = dict(strings or {})
    if isinstance(fmu, dict):
        directory = Path(next(iter(fmus.values()))).parent if fmus else Path(DEFAULT_FMU_DIR)
        return resolve_standalone_shaped(fmu, strings, directory) if standalone else resolve_shaped_fmu(fmu, directory)
    if not standalone:
        return found
    if fmu in STANDALONE_MODELS:
        return resolve_standalone_variant(fmu, strings, fmus.directory)
    if build_kind(found) != "python":
        return found  # standalone already, or another tool's FMU: it is what runs
    spec = spec_from_description(description)
    if spec is None:
        if warn is not None:
            warn(f"{found} is a Python FMU without a standalone build (not a shaped FMU adcosim built); "
                 "--standalone runs it as it is")
        return found
    return resolve_standalone_twin(spec, strings, fmus.directory)
