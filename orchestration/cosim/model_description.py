"""What an FMU declares, read from its ``modelDescription.xml``: no FMU code runs here.

The scenario loader, the master's slaves (:class:`orchestration.cosim.fmi.FmuSlave`), the monolithic
reference and ``adcosim info`` read model descriptions through this module: the cached
description (:func:`model_description`), the variables of one causality (:func:`variables`),
direct feed-through (:func:`feedthrough_of`), parameter start values (:func:`start_values`) and
the one check of a start value against its declared FMI type (:func:`coerce_start_value`).
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Any

from fmpy import read_model_description

from .archives import ArchiveLimits, check_archive
from ..errors import ScenarioError

from fmu_src.errors import ParameterError, finite_real

__all__ = [
    "INTEGER_RANGE",
    "INTEGER_RANGES",
    "CONNECTED_TYPES",
    "RECORDED_TYPES",
    "coerce_start_value",
    "connectable_type",
    "core_parameters",
    "feedthrough_of",
    "model_description",
    "resolved",
    "start_values",
    "variables",
]

INTEGER_RANGE = (-2**31, 2**31 - 1)
"""``fmi2Integer`` is a C ``int`` (32 bits): larger values would wrap silently."""

INTEGER_RANGES = {"Integer": INTEGER_RANGE, "Enumeration": INTEGER_RANGE,
                  **{f"Int{b}": (-2**(b - 1), 2**(b - 1) - 1) for b in (8, 16, 32, 64)},
                  **{f"UInt{b}": (0, 2**b - 1) for b in (8, 16, 32, 64)}}
"""Integer type (FMI 2.0 and 3.0) -> its range (an FMI 3.0 Enumeration is an Int64, checked as
an FMI 2.0 one: within 32 bits)."""

_FLOATS = ("Real", "Float64", "Float32")

_cache: dict[Path, Any] = {}


def model_description(path) -> Any:
    """Read (and cache) the model description of an FMU.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.fmu`` file.

    Returns
    -------
    fmpy.model_description.ModelDescription

    Raises
    ------
    orchestration.errors.ScenarioError
        The archive exceeds its size limits (:mod:`orchestration.cosim.archives`), checked
        before fmpy reads it.
    """
    key = resolved(path)
    md = _cache.get(key)
    if md is None:
        if key.is_file():
            _check_size(key)
        md = read_model_description(str(key), validate=False)
        _cache[key] = md
    return md


_resolved: dict[str, Path] = {}


def resolved(path) -> Path:
    """``Path(path).resolve()``, remembered for an absolute path: a study asks for the same few
    FMUs thousands of times, and each resolution costs a system call per folder of the path."""
    text = os.fspath(path)
    if not os.path.isabs(text):
        return Path(text).resolve()
    key = _resolved.get(text)
    if key is None:
        key = _resolved[text] = Path(text).resolve()
    return key


def _check_size(path: Path) -> None:
    limits = ArchiveLimits.from_environment()
    with zipfile.ZipFile(path) as archive:
        check_archive(archive, path, limits)
        size = archive.getinfo("modelDescription.xml").file_size
    if size > limits.xml:
        raise ScenarioError(str(path), "modelDescription.xml", f"is {size / (1 << 20):.1f} MiB, more than "
                            f"{limits.describe('xml')} read into memory: refused")


def variables(md, causality: str) -> dict[str, Any]:
    """Name -> model variable of every variable of ``causality`` (e.g. ``"output"``), in order."""
    return {v.name: v for v in md.modelVariables if v.causality == causality}


def feedthrough_of(md) -> dict[str, tuple[str, ...]]:
    """Direct feed-through of every output, from ``ModelStructure/Outputs``.

    Parameters
    ----------
    md : fmpy.model_description.ModelDescription

    Returns
    -------
    dict of str to tuple of str
        Output name -> names of the inputs it depends on directly. An output whose
        ``dependencies`` attribute is absent depends on every input (FMI 2.0, 5.2.4);
        an empty attribute means no direct feed-through.
    """
    inputs = tuple(variables(md, "input"))
    result = {name: inputs for name in variables(md, "output")}
    for unknown in md.outputs:
        deps = unknown.dependencies
        if deps is not None:
            result[unknown.variable.name] = tuple(
                d.name for d in deps if d.causality == "input"
            )
    return result


_starts: dict[int, tuple[Any, dict[str, Any]]] = {}


def start_values(md) -> dict[str, Any]:
    """Parameter name -> declared start value, converted to the Python type of its FMI type
    (a new dict each call; the values are read once per model description: a study asks for
    them several times per case)."""
    known = _starts.get(id(md))
    if known is None or known[0] is not md:
        known = _starts[id(md)] = (md, _read_start_values(md))  # md kept: its id is not reused
    return dict(known[1])


def _read_start_values(md) -> dict[str, Any]:
    values = {}
    for v in variables(md, "parameter").values():
        if v.start is None:
            continue
        if v.type in _FLOATS:
            values[v.name] = float(v.start)
        elif v.type in INTEGER_RANGES:
            values[v.name] = int(v.start)
        elif v.type == "Boolean":
            values[v.name] = v.start in ("true", "1", True)
        else:
            values[v.name] = str(v.start)
    return values


def core_parameters(component) -> dict[str, Any]:
    """A component's parameters: its model description's start values, then the scenario's.

    Parameters
    ----------
    component : orchestration.scenario.schema.ComponentSpec

    Returns
    -------
    dict
        Parameter name -> value (float, int, bool or str, by FMI type), exactly what the FMU
        holds after its parameters were set.
    """
    values = start_values(model_description(component.path))
    values.update(component.parameter_dict)
    return values


RECORDED_TYPES = frozenset(("Real", "Integer", "Enumeration", "Boolean", "String", *_FLOATS, *INTEGER_RANGES))
"""Types the master records (as numbers; a String as its text, a quoted CSV field)."""

CONNECTED_TYPES = RECORDED_TYPES | {"String"}
"""Types the master connects (an FMI 3.0 Binary or Clock is neither connected nor recorded)."""

_SAME_TYPE = {"Real": "Float64", "Integer": "Int32"}
"""FMI 2.0 type -> the FMI 3.0 type it is the same as (a Real connects to a Float64)."""


def connectable_type(variable) -> str:
    """What a variable connects to: variables of the same value of this (FMI 2.0 and 3.0
    names of one type agree; an Enumeration connects to the same enumeration type only)."""
    kind = _SAME_TYPE.get(variable.type, variable.type)
    if kind == "Enumeration" and variable.declaredType is not None:
        kind += f" {variable.declaredType.name}"
    return kind


def coerce_start_value(variable, value):
    """Check a parameter value against its declared FMI type and convert it.

    Parameters
    ----------
    variable : fmpy.model_description.ModelVariable
        The variable (its ``type`` is Real, Integer, Boolean, String or Enumeration).
    value : float, int, bool or str
        The value from a scenario file or an override.

    Returns
    -------
    float, int, bool or str
        The value converted to the Python type of the FMI type.

    Raises
    ------
    TypeError
        If the value does not fit the type (e.g. a string for a Real, a non-finite
        number, a float for an Integer).
    ValueError
        An Integer outside :data:`INTEGER_RANGE`.
    """
    kind = variable.type
    if kind in _FLOATS:
        try:
            return finite_real(variable.name, value)
        except ParameterError:
            raise TypeError(f"expects a finite {kind} (a number), got {value!r}") from None
    if kind in INTEGER_RANGES:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"expects an {kind} (a whole number), got {value!r}")
        low, high = INTEGER_RANGES[kind]
        if not low <= value <= high:
            raise ValueError(f"{value!r} is out of range: an {kind} is within [{low}, {high}]")
        return value
    if kind == "Boolean":
        if not isinstance(value, bool):
            raise TypeError(f"expects a Boolean (true or false), got {value!r}")
        return value
    if kind == "String":
        if not isinstance(value, str):
            raise TypeError(f"expects a String, got {value!r}")
        return value
    raise TypeError(f"has type {kind}, which cannot be set")


def describe_fmu(path) -> str:
    """A human-readable description of an FMU: capabilities and a table of variables.

    Raises
    ------
    ScenarioError
        If ``path`` is not an FMU whose model description can be read.
    """
    try:
        md = model_description(path)
    except ScenarioError:
        raise
    except Exception as exc:  # fmpy raises zipfile, KeyError, XML and attribute errors alike
        if isinstance(exc, zipfile.BadZipFile):
            problem = "not an FMU: not a zip file"
        elif isinstance(exc, KeyError) and "modelDescription.xml" in str(exc):
            problem = "not an FMU: no modelDescription.xml in the zip"
        else:
            problem = f"not a valid FMU: {type(exc).__name__}: {exc}"
        raise ScenarioError(str(path), "", f"cannot read the model description: {problem}") from None
    lines = [f"{md.modelName}  (FMI {md.fmiVersion}, {md.generationTool})"]
    if md.description:
        lines.append(md.description)
    cs = md.coSimulation
    if cs is not None:
        caps = ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate", "canSerializeFMUstate",
                "canBeInstantiatedOnlyOncePerProcess", "needsExecutionTool")
        lines.append("co-simulation: " + ", ".join(f"{c}={getattr(cs, c, None)}" for c in caps))
    if md.defaultExperiment is not None:
        de = md.defaultExperiment
        lines.append(f"default experiment: start={de.startTime} stop={de.stopTime} step={de.stepSize}")
    deps = feedthrough_of(md)
    for causality in ("input", "output", "parameter"):
        rows = variables(md, causality).values()
        if not rows:
            continue
        lines.append(f"\n{causality}s:")
        for v in rows:
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
            start = "" if v.start is None else f"= {v.start}"
            extra = ""
            if causality == "output":
                extra = f"  [depends on: {', '.join(deps.get(v.name, ())) or 'no inputs'}]"
            lines.append(f"  {v.name:<14} {v.type:<8} {unit:<9} {start:<22} {v.description or ''}{extra}")
    return "\n".join(lines)
