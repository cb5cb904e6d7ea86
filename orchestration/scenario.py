"""Scenario files: TOML, read with :mod:`tomllib`, validated once at load time.

A scenario names the FMU instances, their parameters, the connections (with connection
elements) and what to record::

    description = "..."                      # optional
    [simulation]
    start = 0.0                              # s, optional (default 0)
    stop = 20.0                              # s
    step = 1e-3                              # s, the communication step H
    master = "gauss-seidel"                  # or "jacobi" (optional)

    [[component]]
    name = "plant"
    fmu = "Manipulator"                      # a model identifier, or a path to an .fmu
    [component.parameters]
    m1 = 6.0

    [[connection]]
    from = "controller.v1"
    to = "plant.u1"
    elements = [{type = "deadzone", b_l = -0.5, b_r = 0.5, k_l = 0.5, k_r = 1.5}]

    [output]
    variables = ["plant.q1", "controller.e1"] # optional; default: every output of every
                                              # component and every connected input

:func:`load_scenario` returns a frozen :class:`Scenario`; any problem raises
:class:`~orchestration.errors.ScenarioError` naming the file (or ``--set``), the key (e.g.
``component[plant].parameters.m1``, ``connection[2].to``; connections and elements are
counted from 1) and what is allowed. Nothing is evaluated as code: numbers in overrides are
parsed, expressions (``tau``, dead-zone branches) are compiled by the core's safe
evaluator.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from .errors import AlgebraicLoopError, ScenarioError
from .graph import gauss_seidel_order
from .shapes import ShapeError, check_shaped_parameters, resolve_shaped_fmu

__all__ = [
    "BUILTIN_FMUS",
    "CONTROLLERS",
    "MASTERS",
    "SimulationSettings",
    "ComponentSpec",
    "ElementSpec",
    "ConnectionSpec",
    "Scenario",
    "load_scenario",
    "list_scenarios",
    "scenario_path",
    "parse_override",
    "find_fmus",
    "DEFAULT_FMU_DIR",
]

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
DEFAULT_FMU_DIR = Path("build") / "fmus"
BUILTIN_FMUS = ("Manipulator", "DeadZone", "AdaptiveController", "PDController",
                "NeuralController", "Reference", "TransportDelay")
CONTROLLERS = {"adaptive": "AdaptiveController", "pd": "PDController",
               "neural": "NeuralController"}
"""``--controller`` choice -> model identifier."""
MASTERS = ("gauss-seidel", "jacobi")
_EXPRESSION_PARAMETERS = {"DeadZone": ("g1l", "g1r", "g2l", "g2r")}
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


# -- the frozen configuration ------------------------------------------------------------

@dataclass(frozen=True)
class SimulationSettings:
    """The ``[simulation]`` table.

    Parameters
    ----------
    start, stop, step : float
        Communication grid [s]: ``t_k = start + k*step``, ``k = 0 .. n_steps``.
    master : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    """

    stop: float
    step: float
    start: float = 0.0
    master: str = "gauss-seidel"

    @property
    def n_steps(self) -> int:
        """Number of communication steps from start to stop."""
        return int(round((self.stop - self.start) / self.step))


@dataclass(frozen=True)
class ComponentSpec:
    """One ``[[component]]``: an FMU instance and its parameter start values.

    Parameters
    ----------
    name : str
        Instance name.
    fmu : str
        As written in the file (model identifier or path).
    path : pathlib.Path
        Resolved ``.fmu`` file.
    model_identifier : str
        From the model description.
    parameters : tuple of (str, value)
        Start values, already converted to the declared FMI type.
    """

    name: str
    fmu: str
    path: Path
    model_identifier: str
    parameters: tuple[tuple[str, Any], ...] = ()

    @property
    def parameter_dict(self) -> dict[str, Any]:
        return dict(self.parameters)


@dataclass(frozen=True)
class ElementSpec:
    """One connection element: registry ``type`` and its parameters."""

    type: str
    parameters: tuple[tuple[str, Any], ...] = ()

    @property
    def parameter_dict(self) -> dict[str, Any]:
        return dict(self.parameters)


@dataclass(frozen=True)
class ConnectionSpec:
    """One ``[[connection]]``: ``source`` and ``target`` as ``"instance.variable"``."""

    source: str
    target: str
    elements: tuple[ElementSpec, ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring for the file format).

    Parameters
    ----------
    name : str
        Scenario name (file stem).
    source : str
        The file it was read from.
    description : str
    simulation : SimulationSettings
    components : tuple of ComponentSpec
    connections : tuple of ConnectionSpec
    outputs : tuple of str
        Columns to record, ``"instance.variable"``.
    order : tuple of str
        Gauss-Seidel order of the instances (upstream first).
    """

    name: str
    source: str
    description: str
    simulation: SimulationSettings
    components: tuple[ComponentSpec, ...]
    connections: tuple[ConnectionSpec, ...]
    outputs: tuple[str, ...]
    order: tuple[str, ...] = ()

    def component(self, name: str) -> ComponentSpec:
        """The component called ``name``."""
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def controller(self) -> ComponentSpec | None:
        """The component whose FMU is one of the three controllers, if exactly one."""
        found = [c for c in self.components if c.model_identifier in CONTROLLERS.values()]
        return found[0] if len(found) == 1 else None


# -- registry and FMU look-up ------------------------------------------------------------

def list_scenarios() -> list[str]:
    """Names of the built-in scenarios (files in ``orchestration/scenarios/``)."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def scenario_path(name_or_path) -> Path:
    """Resolve a built-in scenario name or a path to a scenario file."""
    text = str(name_or_path)
    builtin = SCENARIO_DIR / f"{text}.toml"
    if "/" not in text and not text.endswith(".toml") and builtin.is_file():
        return builtin
    path = Path(text)
    if path.is_file():
        return path
    raise ScenarioError(text, "", "no such scenario file, and not a built-in scenario; "
                        f"built-in: {', '.join(list_scenarios())}")


def find_fmus(directory=DEFAULT_FMU_DIR) -> dict[str, Path]:
    """Model identifier -> path of every ``<identifier>.fmu`` in ``directory``."""
    directory = Path(directory)
    return {p.stem: p for p in sorted(directory.glob("*.fmu"))} if directory.is_dir() else {}


# -- overrides ---------------------------------------------------------------------------

_INT = re.compile(r"^[+-]?\d+$")
_FLOAT = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?(inf|nan)$", re.I)


def parse_value(text: str):
    """Parse an override value without ``eval``.

    ``true``/``false`` -> bool, whole numbers -> int, decimal numbers -> float, text in
    single or double quotes -> that text, anything else -> the text as is.
    """
    stripped = text.strip()
    if stripped in ("true", "false"):
        return stripped == "true"
    if _INT.match(stripped):
        return int(stripped)
    if _FLOAT.match(stripped):
        return float(stripped)
    if len(stripped) >= 2 and stripped[0] == stripped[-1] and stripped[0] in "\"'":
        return stripped[1:-1]
    return stripped


def parse_override(text: str) -> tuple[str, str, Any]:
    """Split ``"instance.param=value"`` into ``(instance, param, value)``.

    ``instance`` may be ``simulation`` (then ``param`` is ``start``, ``stop``, ``step``
    or ``master``).
    """
    key, sep, value = text.partition("=")
    instance, dot, param = key.strip().partition(".")
    if not sep or not dot or not instance or not param:
        raise ScenarioError("--set", text, "expected instance.parameter=value, e.g. "
                            "plant.m1=6 or simulation.stop=5")
    return instance, param, parse_value(value)


# -- loading -----------------------------------------------------------------------------

class _Context:
    """Where a value came from: the file, or ``--set`` for overridden keys."""

    def __init__(self, source: str):
        self.source = source
        self.overridden: set[str] = set()

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError("--set" if key in self.overridden else self.source, key, problem)


def _number(ctx: _Context, key: str, value, *, positive=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ctx.error(key, f"must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ctx.error(key, f"must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise ctx.error(key, f"must be > 0, got {value!r}")
    return value


def _text(ctx: _Context, key: str, value) -> str:
    if not isinstance(value, str):
        raise ctx.error(key, f"must be a string, got {value!r}")
    return value


def _table(ctx: _Context, key: str, value, allowed: Iterable[str], required=()) -> dict:
    if not isinstance(value, dict):
        raise ctx.error(key, f"must be a table, got {value!r}")
    allowed = tuple(allowed)
    for k in value:
        if k not in allowed:
            raise ctx.error(f"{key}.{k}" if key else k,
                            f"unknown key; allowed: {', '.join(allowed)}")
    for k in required:
        if k not in value:
            raise ctx.error(f"{key}.{k}" if key else k, "missing (required)")
    return value


def _check_finite_tree(ctx: _Context, key: str, value) -> None:
    """Refuse inf/nan anywhere (TOML allows them)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ctx.error(key, f"must be finite, got {value!r}")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite_tree(ctx, f"{key}.{k}" if key else k, v)
    elif isinstance(value, list):
        for i, v in enumerate(value, start=1):
            label = v.get("name") if key == "component" and isinstance(v, dict) else None
            _check_finite_tree(ctx, f"{key}[{label if isinstance(label, str) else i}]", v)


def load_scenario(name_or_path, overrides: Sequence[str] = (), controller: str | None = None,
                  fmus: Mapping[str, Path] | str | Path | None = None) -> Scenario:
    """Read, modify and validate a scenario.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A built-in scenario name (:func:`list_scenarios`) or a TOML file.
    overrides : sequence of str
        ``"instance.param=value"`` (``--set``), applied after the file; ``simulation.stop``
        and friends are accepted too.
    controller : {"adaptive", "pd", "neural"}, optional
        Replace the controller component's FMU (its parameters from the file are
        dropped, connections kept; recorded outputs it lacks are dropped).
    fmus : mapping or directory, optional
        Model identifier -> ``.fmu`` path, or a directory holding ``<identifier>.fmu``
        (default ``build/fmus``).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        For any problem, naming the file (or ``--set``), the key and what is allowed,
        parameter ranges of the adcosim FMUs included (checked by the core's validators).
    """
    if str(name_or_path).endswith(".ssp"):  # an SSP archive: read by orchestration.ssp
        from .ssp import load_ssp

        return load_ssp(name_or_path, overrides, controller, fmus)
    path = scenario_path(name_or_path)
    ctx = _Context(str(path))
    try:
        with open(path, "rb") as stream:
            raw = tomllib.load(stream)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), "", f"not valid TOML: {exc}") from None
    if fmus is None or isinstance(fmus, (str, Path)):
        fmus = find_fmus(DEFAULT_FMU_DIR if fmus is None else fmus)
    _table(ctx, "", raw, ("description", "simulation", "component", "connection", "output",
                          "montecarlo"),  # [montecarlo]: read by orchestration.montecarlo
           ("simulation", "component"))
    _check_finite_tree(ctx, "", raw)
    components = raw.get("component")
    if not isinstance(components, list) or not components:
        raise ctx.error("component", "must be a non-empty array of tables ([[component]])")

    if controller is not None:
        _swap_controller(ctx, raw, controller)
    for text in overrides:
        _apply_override(ctx, raw, text)
    scenario = _validate(ctx, path, raw, fmus)
    _check_ranges(ctx, scenario)
    return scenario


def _check_ranges(ctx: _Context, scenario: Scenario) -> None:
    """Validate the parameters of the adcosim components with the core's own range checks.

    The FMUs refuse bad values too (at ``fmi2ExitInitializationMode``); checking here makes
    it a load-time error naming the file (or ``--set``) and the key, before anything runs.
    """
    from fmu_src.errors import ParameterError
    from fmu_src.models import PARAMETERS, parameters_of

    from .monolithic import core_parameters

    for component in scenario.components:
        if component.model_identifier not in PARAMETERS:
            continue
        try:
            parameters_of(component.model_identifier, core_parameters(component))
        except ParameterError as exc:
            raise ctx.error(f"component[{component.name}].parameters.{exc.name}",
                            f"{exc.value!r} is out of range: allowed {exc.allowed}") from None


def _swap_controller(ctx: _Context, raw: dict, controller: str) -> None:
    if controller not in CONTROLLERS:
        raise ScenarioError("--controller", "", f"unknown controller {controller!r}; "
                            f"allowed: {', '.join(CONTROLLERS)}")
    ids = set(CONTROLLERS.values())
    found = [c for c in raw["component"] if isinstance(c, dict) and isinstance(c.get("fmu"), str) and
             (c.get("fmu") in ids or Path(c.get("fmu", "")).stem in ids)]
    if len(found) != 1:
        raise ScenarioError("--controller", "", f"{ctx.source} has {len(found)} controller "
                            "components; --controller needs exactly one")
    comp = found[0]
    old = comp.get("fmu")
    comp["fmu"] = CONTROLLERS[controller]
    if old != comp["fmu"]:
        comp.pop("parameters", None)
        raw["_swapped"] = comp.get("name")


def _apply_override(ctx: _Context, raw: dict, text: str) -> None:
    from .overrides import apply_element_override  # plant.u1.deadzone.b_r=0.6

    element_key = apply_element_override(raw, text)
    if element_key is not None:
        ctx.overridden.add(element_key)
        return
    instance, param, value = parse_override(text)
    if instance == "simulation":
        sim = raw.setdefault("simulation", {})
        if not isinstance(sim, dict):
            raise ctx.error("simulation", "must be a table")
        sim[param] = value
        ctx.overridden.add(f"simulation.{param}")
        return
    for comp in raw["component"]:
        if isinstance(comp, dict) and comp.get("name") == instance:
            comp.setdefault("parameters", {})[param] = value
            ctx.overridden.add(f"component[{instance}].parameters.{param}")
            return
    names = [c.get("name") for c in raw["component"] if isinstance(c, dict)]
    raise ScenarioError("--set", text, f"unknown component {instance!r}; components: "
                        f"{', '.join(map(str, names))} (or 'simulation')")


def _validate(ctx: _Context, path: Path, raw: dict, fmus: Mapping[str, Path]) -> Scenario:
    from .elements import make_element, element_class
    from .fmi import coerce_start_value, feedthrough_of, model_description

    sim = _table(ctx, "simulation", raw["simulation"], ("start", "stop", "step", "master"),
                 ("stop", "step"))
    start = _number(ctx, "simulation.start", sim.get("start", 0.0))
    stop = _number(ctx, "simulation.stop", sim["stop"])
    step = _number(ctx, "simulation.step", sim["step"], positive=True)
    if not stop > start:
        raise ctx.error("simulation.stop", f"must be > start = {start!r}, got {stop!r}")
    n = round((stop - start) / step)
    if n < 1 or abs(start + n * step - stop) > 1e-9 * max(1.0, abs(stop)):
        raise ctx.error("simulation.step", f"(stop - start) = {stop - start!r} s must be a "
                        f"whole multiple of step = {step!r} s")
    master = sim.get("master", "gauss-seidel")
    if master not in MASTERS:
        raise ctx.error("simulation.master", f"unknown master {master!r}; allowed: "
                        f"{', '.join(MASTERS)}")
    settings = SimulationSettings(stop=stop, step=step, start=start, master=master)
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ctx.error("description", "must be a string")

    # components
    specs: list[ComponentSpec] = []
    mds: dict[str, Any] = {}
    for i, comp in enumerate(raw["component"], start=1):
        key = f"component[{i}]"
        _table(ctx, key, comp, ("name", "fmu", "parameters"), ("name", "fmu"))
        name = _text(ctx, f"{key}.name", comp["name"])
        if not _NAME.match(name) or name == "simulation":
            raise ctx.error(f"{key}.name", f"{name!r} is not a valid instance name "
                            "(letters, digits, _; not 'simulation')")
        if name in mds:
            raise ctx.error(f"{key}.name", f"component {name!r} is declared twice")
        key = f"component[{name}]"
        if isinstance(comp["fmu"], dict):
            fmu, fmu_path = _shaped_fmu(ctx, key, comp["fmu"], comp.get("parameters", {}), fmus)
        else:
            fmu = _text(ctx, f"{key}.fmu", comp["fmu"])
            fmu_path = _resolve_fmu(ctx, f"{key}.fmu", fmu, path, fmus)
        try:
            md = model_description(fmu_path)
        except Exception as exc:
            raise ctx.error(f"{key}.fmu", f"cannot read the model description of "
                            f"{fmu_path}: {exc}") from None
        if md.coSimulation is None:
            raise ctx.error(f"{key}.fmu", f"{fmu_path} is not an FMI 2.0 co-simulation FMU")
        mds[name] = md
        params = comp.get("parameters", {})
        if not isinstance(params, dict):
            raise ctx.error(f"{key}.parameters", "must be a table")
        variables = {v.name: v for v in md.modelVariables}
        allowed = [v.name for v in md.modelVariables if v.causality == "parameter"]
        values = []
        for pname, value in params.items():
            pkey = f"{key}.parameters.{pname}"
            var = variables.get(pname)
            if var is None or var.causality != "parameter":
                raise ctx.error(pkey, f"unknown parameter of {md.coSimulation.modelIdentifier}"
                                f"; parameters: {', '.join(allowed)}")
            try:
                value = coerce_start_value(var, value)
            except TypeError as exc:
                raise ctx.error(pkey, f"type mismatch: {var.name} {exc}") from None
            if pname in _EXPRESSION_PARAMETERS.get(md.coSimulation.modelIdentifier, ()) and value:
                _check_expression(ctx, pkey, value, ("v",))
            values.append((pname, value))
        specs.append(ComponentSpec(name, fmu, fmu_path, md.coSimulation.modelIdentifier,
                                   tuple(values)))

    outputs_of = {n: {v.name: v for v in md.modelVariables if v.causality == "output"}
                  for n, md in mds.items()}
    inputs_of = {n: {v.name: v for v in md.modelVariables if v.causality == "input"}
                 for n, md in mds.items()}

    def variable(key: str, ref, table: dict, kind: str):
        ref = _text(ctx, key, ref)
        inst, dot, var = ref.partition(".")
        if not dot:
            raise ctx.error(key, f"{ref!r} must be 'instance.variable'")
        if inst not in table:
            raise ctx.error(key, f"unknown component {inst!r} in {ref!r}; components: "
                            f"{', '.join(table)}")
        if var not in table[inst]:
            raise ctx.error(key, f"unknown variable {var!r}: {inst} "
                            f"({mds[inst].coSimulation.modelIdentifier}) has the {kind}s "
                            f"{', '.join(table[inst]) or '(none)'}")
        return ref, table[inst][var]

    # connections
    conns: list[ConnectionSpec] = []
    targets: dict[str, int] = {}
    raw_conns = raw.get("connection", [])
    if not isinstance(raw_conns, list):
        raise ctx.error("connection", "must be an array of tables ([[connection]])")
    for i, conn in enumerate(raw_conns, start=1):
        key = f"connection[{i}]"
        _table(ctx, key, conn, ("from", "to", "elements"), ("from", "to"))
        source, out_var = variable(f"{key}.from", conn["from"], outputs_of, "output")
        target, in_var = variable(f"{key}.to", conn["to"], inputs_of, "input")
        if out_var.type != in_var.type or out_var.type != "Real":
            raise ctx.error(key, f"type mismatch: {source} is {out_var.type}, {target} is "
                            f"{in_var.type}; only Real -> Real connections are supported")
        if target in targets:
            raise ctx.error(f"{key}.to", f"input {target} is already connected by "
                            f"connection[{targets[target]}]; an input takes one connection")
        targets[target] = i
        elements = conn.get("elements", [])
        if not isinstance(elements, list):
            raise ctx.error(f"{key}.elements", "must be an array of tables")
        element_specs = []
        for j, el in enumerate(elements, start=1):
            ekey = f"{key}.elements[{j}]"
            element_specs.append(_element(ctx, ekey, el, settings, f"{source} -> {target}",
                                          make_element, element_class))
        conns.append(ConnectionSpec(source, target, tuple(element_specs)))

    # algebraic loops and order
    feedthrough = {n: feedthrough_of(md) for n, md in mds.items()}
    edges = [(*c.source.split(".", 1), *c.target.split(".", 1)) for c in conns]
    try:
        order = gauss_seidel_order([c.name for c in specs], feedthrough, edges)
    except AlgebraicLoopError as exc:
        raise ctx.error("connection", f"{exc}; break the loop with a component without direct "
                        "feed-through on it") from None

    # outputs
    default = [f"{n}.{o}" for n in mds for o in outputs_of[n]] + [c.target for c in conns]
    out = raw.get("output", {})
    _table(ctx, "output", out, ("variables",))
    if "variables" in out:
        names = out["variables"]
        if not isinstance(names, list):
            raise ctx.error("output.variables", "must be an array of 'instance.variable'")
        swapped = raw.get("_swapped")
        recorded = []
        for j, ref in enumerate(names, start=1):
            okey = f"output.variables[{j}]"
            ref = _text(ctx, okey, ref)
            if swapped and ref.startswith(f"{swapped}."):
                # --controller: record every output of the swapped-in controller instead
                recorded += [f"{swapped}.{o}" for o in outputs_of[swapped]]
            elif ref in default:
                recorded.append(ref)
            else:
                raise ctx.error(okey, f"cannot record {ref!r}: allowed are the outputs of "
                                "the components and the connected inputs")
        outputs = tuple(dict.fromkeys(recorded))
    else:
        outputs = tuple(dict.fromkeys(default))

    return Scenario(name=path.stem, source=str(path), description=description,
                    simulation=settings, components=tuple(specs), connections=tuple(conns),
                    outputs=outputs, order=tuple(order))


def _resolve_fmu(ctx: _Context, key: str, fmu: str, scenario: Path,
                 fmus: Mapping[str, Path]) -> Path:
    if fmu in BUILTIN_FMUS:
        found = fmus.get(fmu)
        if found is None or not Path(found).is_file():
            raise ctx.error(key, f"FMU {fmu!r} is not built (looked in the FMU directory, "
                            f"default {DEFAULT_FMU_DIR}); build it first (adcosim build)")
        return Path(found)
    if not fmu.endswith(".fmu"):
        raise ctx.error(key, f"unknown FMU {fmu!r}; allowed: {', '.join(BUILTIN_FMUS)} or a "
                        "path to an .fmu file")
    candidate = Path(fmu)
    if not candidate.is_absolute():
        candidate = scenario.parent / candidate
    if not candidate.is_file():
        raise ctx.error(key, f"no such FMU file: {candidate}")
    return candidate


def _shaped_fmu(ctx: _Context, key: str, table: dict, params, fmus: Mapping[str, Path]) -> tuple[str, Path]:
    """``fmu = {shape = "adaptive", channels = 3, order = 2, ...}``: the shaped FMU, built
    once beside the other FMUs, its parameters checked as it will check them (see
    :mod:`orchestration.shapes`)."""
    from fmu_src.errors import ParameterError

    directory = Path(next(iter(fmus.values()))).parent if fmus else DEFAULT_FMU_DIR
    try:
        if isinstance(params, dict):
            check_shaped_parameters(table, params)
        path = resolve_shaped_fmu(table, directory)
    except ShapeError as exc:
        raise ctx.error(f"{key}.fmu.{exc.key}", str(exc).split(": ", 1)[-1]) from None
    except ParameterError as exc:
        raise ctx.error(f"{key}.parameters.{exc.name}", f"{exc.value!r} is out of range: allowed {exc.allowed}") from None
    return path.stem, path


def _check_expression(ctx: _Context, key: str, text: str, variables) -> None:
    from fmu_src.expressions import ExpressionError, compile_expression

    try:
        compile_expression(text, variables)
    except ExpressionError as exc:
        raise ctx.error(key, f"unsafe or invalid expression: {exc}") from None


def _element(ctx: _Context, key: str, raw, settings: SimulationSettings, label: str,
             make_element, element_class) -> ElementSpec:
    from .elements import ELEMENTS, element_parameters

    if not isinstance(raw, dict):
        raise ctx.error(key, "must be a table like {type = \"delay\", ...}")
    if "type" not in raw:
        raise ctx.error(f"{key}.type", f"missing (required); allowed: {', '.join(sorted(ELEMENTS))}")
    kind = raw["type"]
    if kind not in ELEMENTS:
        raise ctx.error(f"{key}.type", f"unknown element type {kind!r}; allowed: "
                        f"{', '.join(sorted(ELEMENTS))}")
    params = {k: v for k, v in raw.items() if k != "type"}
    optional, required = element_parameters(kind)
    allowed = list(required) + list(optional)
    for p in params:
        if p not in allowed:
            raise ctx.error(f"{key}.{p}", f"unknown parameter of element {kind!r}; "
                            f"allowed: {', '.join(allowed)}")
    for p in required:
        if p not in params:
            raise ctx.error(f"{key}.{p}", f"missing (required by element {kind!r})")
    for p in ("tau", "g_l", "g_r"):
        if isinstance(params.get(p), str) and params[p].strip():
            _check_expression(ctx, f"{key}.{p}", params[p], ("t",) if p == "tau" else ("v",))
    try:
        element = make_element(kind, params, start=settings.start, step=settings.step,
                               label=label)
    except (TypeError, ValueError, KeyError) as exc:
        name = getattr(exc, "name", None)
        pkey = f"{key}.{name}" if isinstance(name, str) and name in params else key
        raise ctx.error(pkey, str(exc).strip("'\"")) from None
    if kind == "delay" and element._constant is None:
        _check_delay_profile(ctx, f"{key}.tau", element, settings)
    return ElementSpec(kind, tuple(params.items()))


def _check_delay_profile(ctx: _Context, key: str, element, settings: SimulationSettings) -> None:
    """Evaluate ``tau(t)`` on the whole communication grid: 0 <= tau <= max_delay."""
    start, h = settings.start, settings.step
    for k in range(settings.n_steps + 1):
        t = start + k * h
        try:
            tau = element.tau(t)
        except (ArithmeticError, ValueError) as exc:
            raise ctx.error(key, f"tau({t:.9g}) cannot be evaluated: {exc}") from None
        if not (0.0 <= tau <= element.max_delay):
            raise ctx.error(key, f"tau(t) = {tau!r} s at t = {t:.9g} s is outside "
                            f"[0, max_delay = {element.max_delay!r} s]")


def with_simulation(scenario: Scenario, **changes) -> Scenario:
    """A copy of ``scenario`` with ``[simulation]`` fields replaced (e.g. ``stop=2``).

    Re-validation of the grid is the caller's concern; prefer ``--set simulation.x=...``
    through :func:`load_scenario` for user input.
    """
    return replace(scenario, simulation=replace(scenario.simulation, **changes))
