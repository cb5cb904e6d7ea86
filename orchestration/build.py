"""Build the six adcosim FMUs with pythonfmu and validate them with fmpy.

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
import sys
import tempfile
from pathlib import Path

__all__ = ["FMU_SCRIPTS", "FMU_OPTIONS", "BuildError", "build_fmu", "build_fmus", "build_script_fmu", "ensure_fmus",
           "source_fingerprint", "main_build"]

_ROOT = Path(__file__).resolve().parent.parent

FMU_SCRIPTS = {
    "Manipulator": _ROOT / "plant_fmu" / "adcosim_manipulator.py",
    "DeadZone": _ROOT / "plant_fmu" / "adcosim_deadzone.py",
    "AdaptiveController": _ROOT / "controller_fmu" / "adcosim_adaptive.py",
    "PDController": _ROOT / "controller_fmu" / "adcosim_pd.py",
    "NeuralController": _ROOT / "controller_fmu" / "adcosim_neural.py",
    "Reference": _ROOT / "controller_fmu" / "adcosim_reference.py",
    "TransportDelay": _ROOT / "plant_fmu" / "adcosim_transport_delay.py",
}
"""Model identifier -> slave script."""

PROJECT_PACKAGES = (_ROOT / "fmu_src", _ROOT / "fmu_shell")
"""Packages copied into every FMU's ``resources/``."""

BUILD_OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}
"""pythonfmu model options of every FMU (the ``handle-state`` and ``serialize-state`` switches)."""

FMU_OPTIONS = {"Manipulator": {"canHandleVariableCommunicationStepSize": False},
               "TransportDelay": {"canHandleVariableCommunicationStepSize": False}}
"""Per-FMU options: the plant fixes its internal RK4 grid at the first step, so later steps
must be multiples of it (it refuses others); the other FMUs take any step."""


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
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name}.fmu"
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
        problems = validate_fmu(str(tmp))
        if problems:
            raise BuildError(name, problems)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
    return target


def build_fmus(out_dir="build/fmus", names=None) -> dict[str, Path]:
    """Build and validate the adcosim FMUs.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Output directory, created if missing; existing FMUs there are replaced.
    names : iterable of str, optional
        Model identifiers to build (default: all six of :data:`FMU_SCRIPTS`).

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
    built = {name: build_fmu(name, out_dir) for name in names}
    if set(names) == set(FMU_SCRIPTS):
        (Path(out_dir) / FINGERPRINT_FILE).write_text(source_fingerprint() + "\n")
    return built


FINGERPRINT_FILE = ".adcosim-source"
"""File in the FMU directory holding the :func:`source_fingerprint` the FMUs were built from."""


def source_fingerprint() -> str:
    """SHA-256 over the sources an FMU carries (core, shell, slave scripts) and pythonfmu's version.

    FMUs built from other sources are stale: :func:`ensure_fmus` rebuilds them.
    """
    import hashlib

    import pythonfmu

    digest = hashlib.sha256(f"pythonfmu {pythonfmu.__version__}\n".encode())
    files = sorted(FMU_SCRIPTS.values()) + sorted(p for pkg in PROJECT_PACKAGES for p in pkg.glob("*.py"))
    for path in files:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def ensure_fmus(out_dir="build/fmus") -> dict[str, Path]:
    """The six FMUs in ``out_dir``, built first if any is missing or was built from other sources.

    Returns
    -------
    dict
        Model identifier -> path.
    """
    out_dir = Path(out_dir)
    stamp = out_dir / FINGERPRINT_FILE
    fingerprint = source_fingerprint()
    paths = {name: out_dir / f"{name}.fmu" for name in FMU_SCRIPTS}
    current = stamp.is_file() and stamp.read_text().strip() == fingerprint
    if current and all(p.is_file() for p in paths.values()):
        return paths
    return build_fmus(out_dir)


def main_build(out_dir="build/fmus", names=None) -> int:
    """CLI entry: build, print one line per FMU, return the exit status (0 or 1)."""
    try:
        built = build_fmus(out_dir, names)
    except (BuildError, KeyError) as exc:
        print(f"adcosim build: {exc}", file=sys.stderr)
        return 1
    for name, path in built.items():
        print(f"{name}: {path}")
    return 0
