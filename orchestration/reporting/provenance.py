"""Provenance of a result folder: the resolved scenario as TOML and ``run.json``.

Every result folder holds, beside ``results.csv`` and ``metrics.json``:

- ``scenario.toml``: the scenario exactly as it ran (``--set`` overrides and
  ``--controller`` applied, outputs listed); ``adcosim run scenario.toml`` re-runs it to the
  same ``results.csv``, bit for bit, with the same FMUs;
- ``run.json``: the command line, the ``--set`` overrides, every parameter value of every
  component (model-description defaults included), the versions of adcosim, Python, fmpy,
  pythonfmu, numpy and matplotlib, the FMU files with their SHA-256 and the source
  fingerprint of their build, the start and end time (UTC) and the host name.

The TOML is written here (no dependency): strings as TOML basic strings with escapes,
floats with :func:`repr` (which round-trips exactly), keys bare when they can be.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import socket
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Sequence

from fmu_src.models import CATALOG

from ..build import FINGERPRINT_FILE, installed_version
from ..cosim.extraction import fmu_digest, use_of
from ..cosim.model_description import core_parameters
from ..outputs.results import atomic_write_text, json_safe
from ..standalone.build import build_kind

__all__ = [
    "SCENARIO_FILE", "RUN_FILE", "scenario_to_toml", "write_scenario", "versions",
    "version_string", "fmu_fingerprints", "run_record", "study_record", "write_run_json", "utc_now",
]

SCENARIO_FILE = "scenario.toml"
RUN_FILE = "run.json"
PACKAGES = ("adcosim", "fmpy", "pythonfmu", "numpy", "matplotlib", "libcosimpy")
"""Distributions whose versions a result records (absent ones are recorded as None)."""

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


# -- TOML ----------------------------------------------------------------------------------

def _string(text: str) -> str:
    out = ['"']
    for ch in text:
        code = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ch == "\r":
            out.append("\\r")
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _key(key: str) -> str:
    return key if _BARE_KEY.match(key) else _string(key)


def _value(value: Any) -> str:
    """One TOML value: bool, int, float, str, list or (inline) dict."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, Path):
        return _string(str(value))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(str(k))} = {_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {type(value).__name__} {value!r} as TOML")


def scenario_to_toml(scenario) -> str:
    """The resolved :class:`~orchestration.scenario.load.Scenario` as a scenario file.

    Components keep a built-in model identifier as written (it resolves against the FMU
    directory, ``--fmus``); any other FMU is written as its resolved absolute path.
    """
    sim = scenario.simulation
    lines = [
        f"# The resolved scenario {scenario.name!r} (from {scenario.source}), as it ran.",
        "# Re-run it with: adcosim run scenario.toml [--fmus DIR]",
        f"description = {_string(scenario.description)}",
        "",
        "[simulation]",
        f"start = {_value(float(sim.start))}",
        f"stop = {_value(float(sim.stop))}",
        f"step = {_value(float(sim.step))}",
        f"master = {_string(sim.master)}",
    ]
    for c in scenario.components:
        fmu = c.fmu if c.fmu in CATALOG else str(Path(c.path).resolve())
        lines += ["", "[[component]]", f"name = {_string(c.name)}", f"fmu = {_string(fmu)}"]
        if c.unconnected:
            lines.append(f"unconnected = {_value(list(c.unconnected))}")
        if c.parameters:
            lines.append("[component.parameters]")
            lines += [f"{_key(k)} = {_value(v)}" for k, v in c.parameters]
    for conn in scenario.connections:
        lines += ["", "[[connection]]", f"from = {_string(conn.source)}", f"to = {_string(conn.target)}"]
        if conn.elements:
            elements = [{"type": e.type, **dict(e.parameters)} for e in conn.elements]
            lines.append(f"elements = {_value(elements)}")
    lines += ["", "[output]", "variables = ["]
    lines += [f"    {_string(name)}," for name in scenario.outputs]
    lines += ["]", ""]
    return "\n".join(lines)


def write_scenario(scenario, directory) -> Path:
    """Write :func:`scenario_to_toml` as ``<directory>/scenario.toml`` (atomically)."""
    return atomic_write_text(Path(directory) / SCENARIO_FILE, scenario_to_toml(scenario))


# -- versions, fingerprints ----------------------------------------------------------------

def versions() -> dict[str, str | None]:
    """Versions of Python and of :data:`PACKAGES` (None when not installed)."""
    found: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        found[name] = installed_version(name)
        if found[name] is None:
            from importlib import metadata  # an unusual layout (egg, zip): the full lookup

            try:
                found[name] = metadata.version(name)
            except metadata.PackageNotFoundError:
                found[name] = None
    return found


def version_string() -> str:
    """``adcosim X (Python Y, fmpy Z, pythonfmu W, numpy V)``: what ``adcosim --version`` prints."""
    v = versions()
    deps = ", ".join(f"{name} {v[name]}" for name in ("python", "fmpy", "pythonfmu", "numpy") if v.get(name))
    return f"adcosim {v['adcosim'] or 'unknown'} ({deps.replace('python', 'Python', 1)})"


class VersionAction(argparse.Action):
    """``--version``: prints :func:`version_string` and exits; the versions are looked up only
    then (on every other start they would cost a scan of ``sys.path``)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="show adcosim's version and those of Python, fmpy, pythonfmu and numpy, and exit"):
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_string())
        parser.exit()


def fmu_fingerprints(scenario) -> dict[str, dict]:
    """Per component: the FMU file, its SHA-256, the source fingerprint of its build, and the
    extraction this process ran it from (:func:`orchestration.cosim.extraction.use_of`: the
    folder and whether it was a verified cache entry; None where it did not load it).

    ``build`` says which build ran: ``"standalone"`` (C, ``--standalone``), ``"python"``
    (pythonfmu), or None for an FMU made elsewhere. The source fingerprint is the content of :data:`orchestration.build.FINGERPRINT_FILE`
    beside the FMU (written by ``adcosim build``), None for FMUs built elsewhere.
    """
    out = {}
    for c in scenario.components:
        path = Path(c.path).resolve()
        stamp = path.parent / FINGERPRINT_FILE
        digest = fmu_digest(path)
        out[c.name] = {
            "model_identifier": c.model_identifier,
            "build": build_kind(path),
            "fmu": str(path),
            "sha256": digest,
            "source_fingerprint": stamp.read_text().strip() if stamp.is_file() else None,
            "extraction": use_of(digest),
        }
    return out


def _parameters(scenario) -> dict[str, dict]:
    """Every parameter value of every component, as the FMU holds it after set-up."""
    return {c.name: core_parameters(c) for c in scenario.components}


def utc_now() -> str:
    """The current time, ISO 8601 in UTC with microseconds."""
    return datetime.now(timezone.utc).isoformat(timespec="microseconds")


def run_record(scenario, *, overrides: Sequence[str] = (), start_utc: str | None = None,
               end_utc: str | None = None, wall_time_s: float | None = None, command: Sequence[str] | None = None,
               extra: dict | None = None) -> dict:
    """The content of ``run.json`` for one run of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        The resolved scenario that ran.
    overrides : sequence of str
        The ``--set`` overrides as given.
    start_utc, end_utc : str, optional
        Start and end of the run (ISO 8601, UTC).
    wall_time_s : float, optional
        Duration of the co-simulation [s].
    command : sequence of str, optional
        The command line (default: ``sys.argv``).
    """
    record = {
        "command": list(sys.argv if command is None else command),
        "scenario": {"name": scenario.name, "source": scenario.source, "resolved": SCENARIO_FILE},
        "overrides": list(overrides),
        "simulation": {"start": scenario.simulation.start, "stop": scenario.simulation.stop,
                       "step": scenario.simulation.step, "master": scenario.simulation.master},
        "parameters": _parameters(scenario),
        "versions": versions(),
        "fmus": fmu_fingerprints(scenario),
        "start_utc": start_utc,
        "end_utc": end_utc,
        "wall_time_s": wall_time_s,
        "host": socket.gethostname(),
        "platform": platform.platform(),
    }
    if extra:
        record.update(extra)
    return record


def write_run_json(directory, record: dict) -> Path:
    """Write ``record`` as ``<directory>/run.json`` (atomically)."""
    return atomic_write_text(Path(directory) / RUN_FILE, json.dumps(json_safe(record), indent=2) + "\n")


def study_record(*, overrides: Sequence[str] = (), start_utc: str | None = None, command=None, **extra) -> dict:
    """``run.json`` of a study folder (compare, sweep, reproduce): command, versions, times, host."""
    return {
        "command": list(sys.argv if command is None else command),
        "overrides": list(overrides),
        "versions": versions(),
        "start_utc": start_utc,
        "end_utc": utc_now(),
        "host": socket.gethostname(),
        "platform": platform.platform(),
        **extra,
    }
