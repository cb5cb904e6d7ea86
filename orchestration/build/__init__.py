"""Build the adcosim FMUs (the catalog, :data:`fmu_src.models.MODELS`) with pythonfmu and validate them with fmpy.

Each FMU carries its slave script and the ``fmu_src`` and ``fmu_shell`` packages in its
``resources/``, and pythonfmu's runtime library in ``binaries/``. An FMU is written
atomically (built under a temporary name in the output directory, then renamed), so a
failed or interrupted build never leaves a half-written ``.fmu`` behind, and then checked
with :func:`fmpy.validation.validate_fmu`; any problem raises :class:`BuildError`.

Building twice gives the same ``modelDescription.xml`` apart from ``guid`` and
``generationDateAndTime``.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

from fmu_src.models import MODELS

from ..errors import ScenarioError
from ..outputs import folder
from ..packaging.bundle import BUNDLE_SOURCE, LOADER_SOURCE, make_hermetic, python_for_hosts
from ..packaging.toolchain import TOOLCHAIN_SOURCE

__all__ = ["DEFAULT_FMU_DIR", "FMU_SCRIPTS", "FMU_OPTIONS", "BuildError", "build_fmu", "build_fmus", "build_script_fmu", "ensure_fmus",
           "source_fingerprint", "installed_version", "build_with_starts"]

_ROOT = Path(__file__).resolve().parent.parent.parent

DEFAULT_FMU_DIR = "build/fmus"
"""Where the Python FMUs are built by default (the commands' ``--fmus`` default too)."""

FMU_SCRIPTS = {m.identifier: _ROOT / m.script for m in MODELS}
"""Model identifier -> slave script (from the catalog, :data:`fmu_src.models.MODELS`)."""

PROJECT_PACKAGES = (_ROOT / "fmu_src", _ROOT / "fmu_shell")
"""Packages copied into every FMU's ``resources/``."""

BUILD_OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}
"""pythonfmu model options of every FMU (the ``handle-state`` and ``serialize-state`` switches)."""

FMU_OPTIONS = {m.identifier: {"canHandleVariableCommunicationStepSize": False} for m in MODELS if m.fixed_grid}
"""Per-FMU pythonfmu options, from the catalog (:attr:`fmu_src.models.Model.fixed_grid`): the
plant fixes its internal RK4 grid at the first step, so later steps must be multiples of it (it
refuses others); the other FMUs take any step."""


class BuildError(RuntimeError):
    """An FMU could not be built, or the built FMU does not validate.

    Parameters
    ----------
    name : str
        Model identifier.
    problems : list of str
        What went wrong (fmpy's validation messages, or the builder's error).
    """

    def __init__(self, name: str, problems):
        self.name = name
        self.problems = list(problems)
        listing = "\n  ".join(self.problems)
        super().__init__(f"FMU {name!r} failed to build or validate:\n  {listing}")


def build_fmu(name: str, out_dir="build/fmus") -> Path:
    """Build and validate one FMU of the registry.

    Parameters
    ----------
    name : str
        A key of :data:`FMU_SCRIPTS`.
    out_dir : str or pathlib.Path
        Directory for ``<name>.fmu`` (created if missing).

    Returns
    -------
    pathlib.Path
        The FMU file.

    Raises
    ------
    KeyError
        Unknown name.
    BuildError
        pythonfmu failed, or fmpy's validation reported a problem.
    """
    return build_script_fmu(FMU_SCRIPTS[name], name, out_dir, FMU_OPTIONS.get(name, {}))


def build_script_fmu(script, name: str, out_dir, options=None) -> Path:
    """Build and validate the FMU of one slave script: the one build path of every FMU.

    Parameters
    ----------
    script : pathlib.Path
        The slave script (its slave class is the model identifier ``name``).
    name : str
        Model identifier; the FMU is written to ``out_dir/<name>.fmu``.
    out_dir : str or pathlib.Path
        Directory for the FMU (created if missing).
    options : dict, optional
        pythonfmu model options added to :data:`BUILD_OPTIONS`.

    Returns
    -------
    pathlib.Path
        The FMU file, written atomically.

    Raises
    ------
    BuildError
        pythonfmu failed, or fmpy's validation reported a problem.
    """
    from fmpy.validation import validate_fmu
    from pythonfmu import FmuBuilder

    script = Path(script)
    out_dir = Path(out_dir)
    folder.check_own_folder(out_dir, "--fmus", FINGERPRINT_FILE, [f"{n}.fmu" for n in FMU_SCRIPTS])
    target = out_dir / f"{name}.fmu"
    folder.claim(target)  # never over an FMU adcosim did not write
    fd, tmp_name = tempfile.mkstemp(prefix=f".{name}-", suffix=".fmu", dir=out_dir)
    os.close(fd)
    tmp = Path(tmp_name)
    saved_path = list(sys.path)
    saved_module = sys.modules.get(script.stem)
    try:
        try:
            options = {**BUILD_OPTIONS, **(options or {})}
            FmuBuilder.build_FMU(script, dest=tmp, project_files=PROJECT_PACKAGES, **options)
        except Exception as exc:
            raise BuildError(name, [f"pythonfmu: {exc!r}"]) from exc
        finally:
            # the builder puts the script directory on sys.path and imports the script as a
            # top-level module; undo both so a later FMU load imports its own resources
            sys.path[:] = saved_path
            if saved_module is None:
                sys.modules.pop(script.stem, None)
            else:
                sys.modules[script.stem] = saved_module
        try:
            make_hermetic(tmp, name)
        except ValueError as exc:
            raise BuildError(name, [str(exc)]) from exc
        problems = validate_fmu(str(tmp))
        if problems:
            raise BuildError(name, problems)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
        folder.record(target)
    finally:
        if tmp.exists():
            tmp.unlink()
    return target


_STARTS_CLASS = '''


class {name}({name}):
    """{name} with its own start values (adcosim build --model, adcosim export)."""

    STARTS = {starts!r}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, value in self.STARTS.items():
            self._store[self.vr_of(name)] = value
'''
"""Appended to a slave script: the subclass whose start values are ``STARTS``."""


def build_with_starts(script_text: str, stem: str, name: str, out_dir, starts: dict, options=None) -> Path:
    """Build and validate the FMU of the slave script ``script_text`` (module ``stem``) whose
    class ``name`` starts with ``starts`` (parameter -> float or text) instead of its defaults;
    written to ``out_dir/<name>.fmu`` as :func:`build_script_fmu` does."""
    with tempfile.TemporaryDirectory(prefix="adcosim-starts-") as tmp:
        source = Path(tmp) / f"{stem}.py"
        source.write_text(script_text + _STARTS_CLASS.format(name=name, starts=dict(starts)))
        return build_script_fmu(source, name, out_dir, options)


def build_fmus(out_dir="build/fmus", names=None, option: str = "--fmus") -> dict[str, Path]:
    """Build and validate the adcosim FMUs.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Output directory, created if missing; existing FMUs there are replaced.
    names : iterable of str, optional
        Model identifiers to build (default: all of :data:`FMU_SCRIPTS`).
    option : str
        The option that named ``out_dir``, for a refusal (:class:`ScenarioError`: not a
        folder adcosim owns).

    Returns
    -------
    dict
        Model identifier -> path of the built ``.fmu``, in the order built.

    Raises
    ------
    BuildError
        On the first FMU that fails to build or validate.
    """
    names = list(FMU_SCRIPTS) if names is None else list(names)
    unknown = [n for n in names if n not in FMU_SCRIPTS]
    if unknown:
        raise KeyError(f"unknown FMU(s) {unknown}; known: {sorted(FMU_SCRIPTS)}")
    out_dir = Path(out_dir)
    folder.check_own_folder(out_dir, option, FINGERPRINT_FILE, [f"{n}.fmu" for n in FMU_SCRIPTS])
    with folder.FolderLock(out_dir, option, wait=True):
        return _build_locked(out_dir, names)


def _build_locked(out_dir: Path, names) -> dict[str, Path]:
    built = {name: build_fmu(name, out_dir) for name in names}
    if set(names) == set(FMU_SCRIPTS):
        stamp = out_dir / FINGERPRINT_FILE
        folder.claim(stamp)
        stamp.write_text(source_fingerprint() + "\n")
        folder.record(stamp)
    return built


FINGERPRINT_FILE = ".adcosim-source"
"""File in the FMU directory holding the :func:`source_fingerprint` the FMUs were built from."""


def source_fingerprint() -> str:
    """SHA-256 over the sources an FMU carries (core, shell, slave scripts), pythonfmu's version,
    the packaging (this module, :mod:`orchestration.packaging.bundle`, the loader's C source) and the
    Python recorded for C hosts.

    FMUs built from other sources are stale: :func:`ensure_fmus` rebuilds them.
    """
    import hashlib
    import json

    digest = hashlib.sha256(f"pythonfmu {installed_version('pythonfmu') or _imported_version('pythonfmu')}\n".encode())
    digest.update(json.dumps(python_for_hosts(), sort_keys=True).encode())
    files = (sorted(FMU_SCRIPTS.values()) + sorted(p for pkg in PROJECT_PACKAGES for p in pkg.glob("*.py"))
             + [Path(__file__).resolve(), BUNDLE_SOURCE, LOADER_SOURCE, TOOLCHAIN_SOURCE])
    for path in files:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def installed_version(name: str) -> str | None:
    """The version in the name of ``name``'s ``<name>-<version>.dist-info`` folder on
    ``sys.path`` (the installed layout, PEP 427), without importing :mod:`importlib.metadata`
    and the email parser it brings (15 ms of every run's start), nor the package: the version
    :func:`orchestration.reporting.provenance.versions` records and a build's fingerprint holds."""
    prefix = name.replace("-", "_").lower() + "-"
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for folder in names:
            if folder.endswith(".dist-info") and folder.lower().startswith(prefix):
                return folder[len(prefix):-len(".dist-info")]
    return None


def _imported_version(name: str) -> str:
    """``name.__version__`` (an unusual layout, without a dist-info folder: the package imported)."""
    import importlib

    return importlib.import_module(name).__version__


def ensure_fmus(out_dir="build/fmus", build: bool = True, check=None) -> dict[str, Path]:
    """The FMUs in ``out_dir``, built first if any is missing or was built from other sources.

    Builds go only into a folder adcosim owns (new, empty, or made by adcosim:
    :func:`orchestration.outputs.folder.check_own_folder`), never over a file it did not write,
    one build at a time (a second waits for the first, then finds the FMUs built).

    Parameters
    ----------
    build : bool
        False: refuse missing or stale FMUs instead of building them (``adcosim resume``).
    check : callable, optional
        ``check(fmus)`` (model identifier -> path) on freshly built FMUs before they are put
        into ``out_dir``: the FMUs are built in a private temporary folder, so a check that
        refuses (the scenario) leaves ``out_dir`` as it was.

    Returns
    -------
    dict
        Model identifier -> path.

    Raises
    ------
    ScenarioError
        The folder is not adcosim's, or (``build=False``) the FMUs are missing or stale.
    """
    out_dir = Path(out_dir)
    paths = {name: out_dir / f"{name}.fmu" for name in FMU_SCRIPTS}
    fingerprint = source_fingerprint()

    def current() -> bool:
        stamp = out_dir / FINGERPRINT_FILE
        return stamp.is_file() and stamp.read_text().strip() == fingerprint and all(p.is_file() for p in paths.values())

    if current():
        return paths
    if not build:
        raise ScenarioError("--fmus", str(out_dir), "does not hold the FMUs of these sources (missing or stale); "
                            "nothing built (build them with: adcosim build --out DIR)")
    folder.check_own_folder(out_dir, "--fmus", FINGERPRINT_FILE, [f"{n}.fmu" for n in FMU_SCRIPTS])
    with folder.temporary_folder("adcosim-build-") as staging:  # a killed build's: removed by the next
        staged = _build_locked(Path(staging), list(FMU_SCRIPTS))
        if check is not None:
            check(staged)  # a refusal: nothing is put into out_dir
        with folder.FolderLock(out_dir, "--fmus", wait=True):
            if not current():  # else built meanwhile by another process
                _install(Path(staging), out_dir, list(staged.values()) + [Path(staging) / FINGERPRINT_FILE])
    return paths


def fmu_file(name_or_path, fmu_dir="build/fmus") -> Path:
    """An FMU given as a path to an ``.fmu``, or as a model identifier: its FMU in ``fmu_dir``
    (built there if missing)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    candidate = Path(fmu_dir) / f"{name_or_path}.fmu"
    if candidate.is_file():
        return candidate
    if name_or_path not in FMU_SCRIPTS:
        raise ScenarioError(str(name_or_path), "", f"no such FMU file, and not a model identifier ({', '.join(FMU_SCRIPTS)})")
    return ensure_fmus(fmu_dir)[name_or_path]


def _install(staging: Path, out_dir: Path, files) -> None:
    """Copy the built files into ``out_dir``, each atomically and only over adcosim's own, the
    fingerprint last (until it is there, the FMUs count as stale)."""
    for source in files:
        target = out_dir / source.name
        folder.claim(target)
        fd, tmp = tempfile.mkstemp(prefix=f".{source.stem}-", suffix=source.suffix, dir=out_dir)
        try:
            with os.fdopen(fd, "wb") as stream, open(source, "rb") as data:
                shutil.copyfileobj(data, stream)
            os.chmod(tmp, 0o644)
            os.replace(tmp, target)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        folder.record(target)
