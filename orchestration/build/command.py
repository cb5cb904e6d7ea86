"""``adcosim build`` as a library call: the catalog's FMUs or one shaped FMU, Python or
standalone, FMI 2.0 or 3.0, the options checked together (one-line :class:`ScenarioError`
naming the option)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from fmu_src.errors import ParameterError
from fmu_src.models import CATALOG

from . import DEFAULT_FMU_DIR, FINGERPRINT_FILE, FMU_OPTIONS, FMU_SCRIPTS, build_fmus, build_with_starts
from ..errors import ScenarioError
from ..outputs import folder
from ..standalone.build import DEFAULT_OUT, STANDALONE_MODELS, build_standalone, build_standalone_fmus
from ..standalone.generate import load_slave_class
from ..packaging.toolchain import parse_platforms
from .shapes import (ShapeError, ShapeSpec, build_shaped_fmu, build_standalone_shaped, check_standalone_size,
                     parse_assignments, typed_starts)

__all__ = ["build", "DEFAULT_FMU_DIR", "DEFAULT_MODEL_DIR", "model_starts"]

DEFAULT_MODEL_DIR = "build/custom"
"""Where ``build --model`` writes by default (``build/custom-standalone`` with ``--standalone``):
never the catalog's folders, whose FMUs keep their own start values."""


def build(*, kind: str | None = None, channels: int | None = None, order: int | None = None,
          regressor: Sequence[str] = (), parameters: Sequence[str] = (), sets: Sequence[str] = (),
          standalone: bool = False, platform: str = "linux64", fmi: str = "2.0",
          out: str | Path | None = None, model: str | None = None) -> dict[str, Path]:
    """Build the FMUs ``adcosim build`` is asked for; model identifier -> FMU file.

    ``kind`` (``adaptive``/``pd`` controller, ``plant``, ``reference``) with ``channels`` and
    ``order`` builds one shaped FMU (``regressor``, design constants ``parameters`` and start
    values ``sets`` as ``NAME=VALUE`` texts); ``model`` (a catalog identifier, e.g. ``DeadZone``)
    builds that one FMU with the start values ``sets``; without either the catalog's FMUs.
    ``out`` defaults to ``build/fmus`` (``build/standalone`` with ``standalone``; with ``model``
    :data:`DEFAULT_MODEL_DIR`).
    """
    if model is not None:
        if kind is not None or regressor or parameters:
            raise ScenarioError("--model", model, "builds a catalog FMU: without --controller, --plant, --reference, "
                                "--regressor or --parameter")
        return _build_model(model, sets, standalone, platform, fmi, out)
    if kind is not None:
        return _build_shaped(kind, channels, order, regressor, parameters, sets, standalone, platform, fmi, out)
    for option, value in (("channels", channels), ("order", order)):
        if value is not None:
            raise ScenarioError(f"--{option}", "", "needs --controller, --plant or --reference")
    for flag, value in (("--regressor", regressor), ("--set", sets), ("--parameter", parameters)):
        if value:
            raise ScenarioError(flag, "", "needs --controller adaptive" if flag == "--regressor"
                                else "needs --controller, --plant or --reference (a shaped FMU)"
                                + (" or --model (a catalog FMU)" if flag == "--set" else ""))
    fmi_version, platforms = _target(standalone, platform, fmi)
    if standalone:
        return build_standalone_fmus(out or DEFAULT_OUT, platforms=platforms, fmi_version=fmi_version)
    return build_fmus(out or DEFAULT_FMU_DIR, option="--out")


def _target(standalone: bool, platform: str, fmi: str):
    """``(FMI version, platforms)`` of ``--fmi`` and ``--platform`` (platforms None: the Python
    FMUs, linux64 and FMI 2.0 only)."""
    if standalone:
        fmi_version = _fmi_version(fmi, standalone)
        return fmi_version, parse_platforms(platform, fmi_version=fmi_version)
    if platform != "linux64":
        raise ScenarioError("--platform", platform, "needs --standalone (the Python FMUs carry linux64 only)")
    return _fmi_version(fmi, standalone), None


def _fmi_version(fmi: str, standalone: bool) -> str:
    """``--fmi`` as "2.0" or "3.0"; FMI 3.0 only with ``--standalone``."""
    from ..standalone.fmi3 import parse_fmi_version  # with its XML writer: not loaded by every command

    version = parse_fmi_version(fmi)
    if version != "2.0" and not standalone:
        raise ScenarioError("--fmi", fmi, "needs --standalone (the Python FMUs are FMI 2.0)")
    return version


def _build_shaped(kind, channels, order, regressor, parameters, sets, standalone, platform, fmi, out) -> dict[str, Path]:
    """One shaped FMU."""
    for option, value in (("channels", channels), ("order", order)):
        if value is None:
            raise ScenarioError(f"--{option}", "", "required with --controller, --plant or --reference")
    try:
        spec = shape_spec(kind, channels, order, regressor, parameters, sets)
        if standalone:
            check_standalone_size(spec)  # estimated, before any work
    except ShapeError as exc:
        option, _, name = exc.key.partition(".")
        problem = str(exc).split(": ", 1)[-1]
        raise ScenarioError("--parameter" if option == "parameters" else f"--{option}", name, problem) from None
    fmi_version, platforms = _target(standalone, platform, fmi)
    if standalone:
        path = build_standalone_shaped(spec, out or DEFAULT_OUT, platforms=platforms, fmi_version=fmi_version)
    else:
        path = build_shaped_fmu(spec, out or DEFAULT_FMU_DIR)
    return {spec.model_identifier: path}


def _build_model(identifier, sets, standalone, platform, fmi, out) -> dict[str, Path]:
    """The catalog FMU ``identifier`` with the start values of ``--set`` (checked first)."""
    if identifier not in CATALOG:
        raise ScenarioError("--model", identifier, f"allowed: {', '.join(CATALOG)}")
    if standalone and identifier not in STANDALONE_MODELS:
        why = CATALOG[identifier].python_only or "not built standalone"
        raise ScenarioError("--model", identifier, f"has no standalone build ({why}); "
                                                   f"allowed: {', '.join(STANDALONE_MODELS)}")
    try:
        starts = model_starts(identifier, parse_assignments(sets, "--set"))
    except ShapeError as exc:
        raise ScenarioError("--set", "", str(exc).split(": ", 1)[-1]) from None
    fmi_version, platforms = _target(standalone, platform, fmi)
    out = Path(out or (f"{DEFAULT_MODEL_DIR}-standalone" if standalone else DEFAULT_MODEL_DIR))
    if (out / FINGERPRINT_FILE).is_file() or (standalone and out.resolve() == Path(DEFAULT_OUT).resolve()):
        raise ScenarioError("--out", str(out), f"holds the catalog's FMUs, whose {identifier} keeps its own start "
                            "values: refused, nothing written (give another folder)")
    folder.check_own_folder(out, "--out", FINGERPRINT_FILE)  # a folder adcosim made, new or empty
    if standalone:
        path = build_standalone(identifier, out, platforms, fmi_version=fmi_version, starts=starts)
    else:
        script = FMU_SCRIPTS[identifier]
        path = build_with_starts(script.read_text(), script.stem, identifier, out, starts,
                                 FMU_OPTIONS.get(identifier, {}))
    return {identifier: path}


def model_starts(identifier: str, pairs) -> dict:
    """``(name, text)`` pairs of ``--set`` as the start values of the catalog model ``identifier``
    (a Real's text as a float), checked as its FMU checks them at initialization.

    Raises
    ------
    ScenarioError
        Key ``--set``: a repeated or unknown parameter (naming the allowed ones), a Real given
        something that is not a finite number, or a value the model refuses (its message).
    """
    probe = load_slave_class(CATALOG[identifier].script, identifier)(instance_name="adcosim-build")
    values = probe.parameter_values()
    starts = {}
    for name, text in pairs:
        if name in starts:
            raise ScenarioError("--set", name, "is given more than once")
        if name not in values:
            raise ScenarioError("--set", name, f"is not a parameter of {identifier}; allowed: {', '.join(values)}")
        if isinstance(values[name], str):
            starts[name] = text
            continue
        try:
            starts[name] = float(text)
        except ValueError:
            starts[name] = math.nan
        if not math.isfinite(starts[name]) or isinstance(values[name], int) and not starts[name].is_integer():
            kind = "an Integer" if isinstance(values[name], int) else "a Real"
            raise ScenarioError("--set", name, f"{kind} parameter of {identifier}, allowed a finite number, got {text!r}")
        starts[name] = type(values[name])(starts[name])
    try:
        probe._build({**values, **starts})
    except ParameterError as exc:
        raise ScenarioError("--set", "", str(exc)) from None
    return starts


def shape_spec(kind, channels, order, regressor=(), parameters=(), sets=()) -> ShapeSpec:
    """The :class:`~orchestration.build.shapes.ShapeSpec` of ``build`` with a shape:
    ``regressor``, the design constants of ``--parameter`` and the start values of ``--set``."""
    constants = []
    for name, text in parse_assignments(parameters, "--parameter"):
        try:
            constants.append((name, float(text)))
        except ValueError:
            raise ShapeError(f"parameters.{name}", f"must be a finite number, got {text!r}") from None
    spec = ShapeSpec(kind, channels, order, tuple(regressor), tuple(constants)).validate()
    assignments = parse_assignments(sets, "--set")
    names = [n for n, _ in assignments]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ShapeError("set", f"{repeated[0]} is given more than once")
    if assignments:
        spec = ShapeSpec(kind, channels, order, spec.regressor, spec.parameters,
                         typed_starts(spec, assignments)).validate()
    return spec
