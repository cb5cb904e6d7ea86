"""Loading scenarios: TOML file (+ overrides) -> a checked :class:`~orchestration.scenario.schema.Scenario`.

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

Loading runs in small steps, each checking one table with the owner of the facts it checks:
:func:`_simulation` (the grid, :func:`fmu_src.grid.communication_steps`), :func:`_components`
(model descriptions, :func:`~orchestration.cosim.model_description.coerce_start_value` for types,
the core's ``validate`` through :func:`fmu_src.models.parameters_of` for ranges),
:func:`_connections` (variables, and each element built once by its own class, then
:meth:`~orchestration.cosim.elements.ConnectionElement.check_on_grid`), :func:`_order` (algebraic
loops) and :func:`_outputs`. The schema lives in :mod:`orchestration.scenario.schema`; this module
re-exports its names. An SSP archive (``FILE.ssp``) is read into the same document by
:func:`orchestration.scenario.ssd.read_ssp`; :func:`load_document` runs the steps on any document. A
component's ``fmu = {shape = ...}`` table names a shaped FMU (:mod:`orchestration.build.shapes`).
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from fmu_src.errors import ParameterError, finite_real
from fmu_src.expressions import ExpressionError
from fmu_src.grid import GridError, communication_steps
from fmu_src.models import CATALOG, CONTROLLERS as CONTROLLER_MODELS, parameters_of

from ..cosim.elements import ELEMENTS, element_parameters, make_element
from ..errors import AlgebraicLoopError, ElementError, ScenarioError
from ..cosim.graph import gauss_seidel_order
from .overrides import apply_element_override
from ..cosim.master import ALGORITHMS
from ..cosim.model_description import (
    CONNECTED_TYPES, RECORDED_TYPES, connectable_type,
    coerce_start_value, feedthrough_of, model_description, start_values, variables,
)
from ..build.provide import BuildError, find_fmus, provide_fmu, provide_fmus
from .assumptions import check_delay_rates
from ..outputs.channels import find_channels
from .wiring import LOG, expand_by_name, unconnected_inputs
from ..build.shapes import (
    ShapeError, check_shaped_parameters, check_spec_parameters, shaped_string_names, spec_from_description,
)
from .ssd import read_ssp
from .schema import (
    ComponentSpec, ConnectionSpec, ElementSpec, Override, Scenario, SimulationSettings,
    origin_of, parse_override, parse_value,
)
from .schema import __all__ as schema_names

__all__ = [
    "BUILTIN_FMUS",
    "controllers_for",
    "CONTROLLERS",
    "MASTERS",
    *(name for name in schema_names if name not in ("parse_override", "parse_value")),  # the scenario types, re-exported
    "origin_of",
    "load_scenario",
    "load_document",
    "with_parameters",
    "list_scenarios",
    "scenario_path",
    "parse_override",
    "parse_value",
    "find_fmus",
    "DEFAULT_FMU_DIR",
]

SCENARIO_DIR = Path(__file__).resolve().parent / "builtin"
DEFAULT_FMU_DIR = Path("build") / "fmus"
BUILTIN_FMUS = tuple(CATALOG)
"""Model identifiers of the adcosim FMUs (from the catalog, :data:`fmu_src.models.MODELS`)."""
CONTROLLERS = {name: model.identifier for name, model in CONTROLLER_MODELS.items()}
"""``--controller`` choice -> model identifier."""
MASTERS = tuple(ALGORITHMS)
"""The coupling algorithms of the master."""
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_GRID_KEYS = ("simulation.stop", "simulation.step", "simulation.start")


# -- built-in scenarios and FMU look-up --------------------------------------------------

def list_scenarios() -> list[str]:
    """Names of the built-in scenarios (files in ``orchestration/scenario/builtin/``)."""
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


# -- where a value came from -------------------------------------------------------------

class _Context:
    """Where a value came from: the file, or the option (``--set``, ``--stop``...) that set it."""

    def __init__(self, source: str):
        self.source = source
        self.overridden: dict[str, str] = {}
        self.original: dict[str, object] = {}
        """Key -> the file's own value of a ``simulation`` key an option replaced."""
        self.swapped: dict[str, str] = {}
        """Instance -> the ``adcosim build`` command of the controller swapped in for a shaped FMU by path."""

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.overridden.get(key, self.source), key, problem)


def _number(ctx: _Context, key: str, value) -> float:
    try:
        return finite_real(key, value)
    except ParameterError:
        raise ctx.error(key, f"must be a finite number, got {value!r}") from None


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


def _array(ctx: _Context, key: str, value, what: str) -> list:
    if not isinstance(value, list):
        raise ctx.error(key, f"must be an array of {what}")
    return value


def _check_finite_tree(ctx: _Context, key: str, value) -> None:
    """Refuse inf/nan anywhere (TOML allows them)."""
    if isinstance(value, float):
        _number(ctx, key, value)
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite_tree(ctx, f"{key}.{k}" if key else k, v)
    elif isinstance(value, list):
        for i, v in enumerate(value, start=1):
            label = v.get("name") if key == "component" and isinstance(v, dict) else None
            _check_finite_tree(ctx, f"{key}[{label if isinstance(label, str) else i}]", v)


def _range_problem(exc: ParameterError) -> str:
    """The message of a core range check (an expression text is named as such)."""
    if isinstance(exc.value, str):
        return f"unsafe or invalid expression {exc.value!r}: allowed {exc.allowed}"
    return f"{exc.value!r} is out of range: allowed {exc.allowed}"


# -- the entry point ---------------------------------------------------------------------

def load_scenario(name_or_path, overrides: Sequence[str] = (), controller: str | None = None,
                  fmus: Mapping[str, Path] | str | Path | None = None) -> Scenario:
    """Read, modify and validate a scenario.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A built-in scenario name (:func:`list_scenarios`), a TOML file, or an SSP archive
        (``.ssp``, read by :func:`orchestration.scenario.ssd.read_ssp`).
    overrides : sequence of str
        ``"instance.param=value"`` (``--set``), applied after the file; ``simulation.stop``
        and friends are accepted too. An :class:`~orchestration.scenario.schema.Override` names the
        option it came from (e.g. ``--stop``) in error messages.
    controller : {"adaptive", "pd", "neural"}, optional
        Replace the controller component's FMU (its parameters from the file are
        dropped, connections kept; recorded outputs it lacks are dropped).
    fmus : mapping or directory, optional
        Model identifier -> ``.fmu`` path, or a directory holding ``<identifier>.fmu``;
        default: ``build/fmus`` of the current folder, where the FMUs are built on first use
        (or rebuilt when their sources changed), as the CLI does.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        For any problem, naming the file (or the option), the key and what is allowed,
        parameter ranges of the adcosim FMUs included (checked by the core's validators).
    """
    if str(name_or_path).endswith(".ssp"):  # an SSP archive (orchestration.scenario.ssd reads it)
        path = Path(name_or_path)
        document = read_ssp(path, overrides)
    else:
        path = scenario_path(name_or_path)
        document = _read(path)
    return load_document(document, path, overrides, controller, fmus)


def load_document(raw: dict, path: Path, overrides: Sequence[str] = (), controller: str | None = None,
                  fmus: Mapping[str, Path] | str | Path | None = None) -> Scenario:
    """Modify and validate a scenario document: the dict a TOML file (or an SSP archive) gives.

    ``path`` is the file it came from (errors name it; relative FMU paths are relative to it);
    the other parameters are those of :func:`load_scenario`. ``raw`` is modified in place.
    """
    ctx = _Context(str(path))
    fmus = provide_fmus(fmus)  # None: as the CLI does, the FMUs in build/fmus, built there on first use
    _check_document(ctx, raw)
    swapped = _swap_controller(ctx, raw, controller) if controller is not None else None
    for text in overrides:
        _apply_override(ctx, raw, text)
    settings = _simulation(ctx, raw)
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ctx.error("description", "must be a string")
    components, descriptions = _components(ctx, raw, path, fmus)
    connections = _connections(ctx, raw, descriptions, settings)
    _warn_unconnected(ctx, components, descriptions, connections)
    check_delay_rates(components, connections, settings.start, settings.step, settings.n_steps, ctx.error)
    order = _order(ctx, components, descriptions, connections)
    outputs = _outputs(ctx, raw, descriptions, connections, swapped)
    return Scenario(name=path.stem, source=str(path), description=description,
                    simulation=settings, components=components, connections=connections,
                    outputs=outputs, order=order, channels=find_channels(descriptions, connections))


def _read(path: Path) -> dict:
    try:
        with open(path, "rb") as stream:
            return tomllib.load(stream)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), "", f"not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(str(path), "", "not valid TOML: nested too deeply") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "", f"cannot be read: {exc}") from None


def _check_document(ctx: _Context, raw: dict) -> None:
    _table(ctx, "", raw, ("description", "simulation", "component", "connection", "output",
                          "montecarlo"),  # [montecarlo]: read by orchestration.studies.montecarlo
           ("simulation", "component"))
    _check_finite_tree(ctx, "", raw)
    components = raw.get("component")
    if not isinstance(components, list) or not components:
        raise ctx.error("component", "must be a non-empty array of tables ([[component]])")


# -- modifications: --controller and overrides -------------------------------------------

SHAPED_CONTROLLERS = ("adaptive", "pd")
"""The controllers that exist as shaped FMUs (any m, n): a shaped controller swaps between them."""


def default_run_folder(name_or_path, controller: str | None = None) -> Path:
    """``adcosim run``'s folder without ``--out``: ``results/run-<scenario>[-<controller>]``."""
    return Path("results") / ("run-" + Path(scenario_path(name_or_path)).stem + (f"-{controller}" if controller else ""))


def scenario_descriptions() -> dict[str, str]:
    """Built-in scenario -> its ``description`` on one line (what ``adcosim scenarios`` lists)."""
    found = {}
    for name in list_scenarios():
        with open(scenario_path(name), "rb") as stream:
            found[name] = " ".join(str(tomllib.load(stream).get("description", "")).split())
    return found


def controllers_for(name_or_path) -> tuple[str, ...]:
    """The controllers ``--controller`` can put into the scenario: all of them for a
    controller of the arm, :data:`SHAPED_CONTROLLERS` for a shaped controller (the default of
    ``compare``). A file that cannot be read gets all of them: loading it reports why."""
    try:
        raw = _read(scenario_path(name_or_path))
    except ScenarioError:
        return tuple(CONTROLLERS)
    components = raw.get("component") if isinstance(raw.get("component"), list) else []
    where = scenario_path(name_or_path).parent
    shaped = any(isinstance(c, dict) and (isinstance(c.get("fmu"), dict) and c["fmu"].get("shape") in SHAPED_CONTROLLERS
                                          or _shaped_controller_file(c, where) is not None) for c in components)
    return SHAPED_CONTROLLERS if shaped else tuple(CONTROLLERS)


def _shaped_controller_file(comp, where: Path):
    """The :class:`~orchestration.build.shapes.ShapeSpec` of a component whose ``fmu`` is
    the path of a shaped controller FMU (read from its own description), else None."""
    fmu = comp.get("fmu") if isinstance(comp, dict) else None
    if not isinstance(fmu, str) or not fmu.endswith(".fmu"):
        return None
    spec = _spec_of_file(where / fmu)
    return spec if spec is not None and spec.kind in SHAPED_CONTROLLERS else None


def _spec_of_file(path: Path):
    """The shape of the FMU at ``path`` (:func:`~orchestration.build.shapes.spec_from_description`),
    None for another FMU or one that cannot be read (loading it says why)."""
    try:
        return spec_from_description(model_description(path)) if path.is_file() else None
    except Exception:  # noqa: BLE001 - fmpy raises anything for a file that is not an FMU
        return None


def _other_controller(spec, controller: str, where: Path):
    """What takes the place of the shaped controller FMU of ``spec`` for ``controller``: an FMU
    of that controller and shape beside it (its path), else the shape's table (built once
    beside the other FMUs)."""
    for candidate in sorted(where.glob("*.fmu")):
        other = _spec_of_file(candidate)
        if other is not None and (other.kind, other.channels, other.order) == (controller, spec.channels, spec.order):
            return str(candidate)
    return {"shape": controller, "channels": spec.channels, "order": spec.order}


def _swap_controller(ctx: _Context, raw: dict, controller: str) -> str | None:
    """Put ``controller``'s FMU into the one controller component; its name if it changed.

    A catalog controller (the arm's, by model identifier) becomes the catalog's ``controller``;
    a shaped controller (``fmu = {shape = "adaptive" | "pd", channels, order}``) becomes the
    shaped ``controller`` of the same m and n (controller A with the default regressor ``1``).
    Either way the file's parameters of that component are dropped, its connections kept.
    """
    if controller not in CONTROLLERS:
        raise ScenarioError("--controller", "", f"unknown controller {controller!r}; "
                            f"allowed: {', '.join(CONTROLLERS)}")
    ids = set(CONTROLLERS.values())
    where = Path(ctx.source).parent
    files = {id(c): _shaped_controller_file(c, where) for c in raw["component"]}
    found = [c for c in raw["component"] if isinstance(c, dict) and (
        isinstance(c.get("fmu"), str) and (c["fmu"] in ids or Path(c["fmu"]).stem in ids)
        or isinstance(c.get("fmu"), dict) and c["fmu"].get("shape") in SHAPED_CONTROLLERS
        or files[id(c)] is not None)]
    if len(found) != 1:
        raise ctx.error("component", f"has {len(found)} components that can take another controller (a "
                        f"controller of the arm, {', '.join(sorted(ids))}, or a shaped controller, shape = "
                        f"{' or '.join(repr(k) for k in SHAPED_CONTROLLERS)}); swapping the controller needs "
                        "exactly one")
    comp = found[0]
    old = comp.get("fmu")
    spec = files[id(comp)]
    if spec is not None:  # a shaped controller by path: as its shape table, from its own description
        if controller == spec.kind:
            return None
        beside = (where / old).parent
        old = {"shape": spec.kind, "channels": spec.channels, "order": spec.order}
    if isinstance(old, dict):
        if controller not in SHAPED_CONTROLLERS:
            raise ctx.error(f"component[{comp.get('name')}].fmu", f"is a shaped controller (m = {old.get('channels')}, "
                            f"n = {old.get('order')}); the {controller!r} controller exists for the arm only "
                            f"(2 joints, order 2); shaped controllers: {', '.join(SHAPED_CONTROLLERS)}")
        if old.get("shape") == controller:
            return None
        comp["fmu"] = {"shape": controller, "channels": old.get("channels"), "order": old.get("order")}
        if spec is not None:
            comp["fmu"] = _other_controller(spec, controller, beside)
            ctx.swapped[str(comp.get("name"))] = (f"adcosim build --controller {controller} --channels {spec.channels} "
                                                  f"--order {spec.order} --out {beside}")
    else:
        comp["fmu"] = CONTROLLERS[controller]
        if old == comp["fmu"]:
            return None
    comp.pop("parameters", None)
    return comp.get("name")


def _apply_override(ctx: _Context, raw: dict, text: str) -> None:
    origin = origin_of(text)
    element_key = apply_element_override(raw, text)  # plant.u1.deadzone.b_r=0.6
    if element_key is not None:
        ctx.overridden[element_key] = origin
        return
    instance, param, value = parse_override(text)
    if instance == "simulation":
        sim = raw.setdefault("simulation", {})
        if not isinstance(sim, dict):
            raise ctx.error("simulation", "must be a table")
        if param in sim:
            ctx.original.setdefault(f"simulation.{param}", sim[param])
        sim[param] = value
        ctx.overridden[f"simulation.{param}"] = origin
        return
    for comp in raw["component"]:
        if isinstance(comp, dict) and comp.get("name") == instance:
            params = comp.setdefault("parameters", {})
            if not isinstance(params, dict):
                raise ctx.error(f"component[{instance}].parameters", "must be a table")
            params[param] = value
            ctx.overridden[f"component[{instance}].parameters.{param}"] = origin
            return
    names = [c.get("name") for c in raw["component"] if isinstance(c, dict)]
    raise ScenarioError(origin, text, f"unknown component {instance!r}; components: "
                        f"{', '.join(map(str, names))} (or 'simulation')")


# -- [simulation] ------------------------------------------------------------------------

def _simulation(ctx: _Context, raw: dict) -> SimulationSettings:
    sim = _table(ctx, "simulation", raw["simulation"], ("start", "stop", "step", "master"),
                 ("stop", "step"))
    start = _number(ctx, "simulation.start", sim.get("start", 0.0))
    stop = _number(ctx, "simulation.stop", sim["stop"])
    step = _number(ctx, "simulation.step", sim["step"])
    try:
        communication_steps(start, stop, step)
    except GridError as exc:
        raise _grid_error(ctx, sim, exc) from None
    master = sim.get("master", "gauss-seidel")
    if master not in MASTERS:
        raise ctx.error("simulation.master", f"unknown master {master!r}; allowed: "
                        f"{', '.join(MASTERS)}")
    return SimulationSettings(stop=stop, step=step, start=start, master=master)


def _grid_error(ctx: _Context, sim: dict, exc: GridError) -> ScenarioError:
    """The refusal of a grid: blamed on the key the check names, unless the file's own grid is
    right there and an option moved it (then on that option: ``--stop`` that is no multiple of
    the file's step); a file's own bad step is its ``simulation.step``, whatever options came."""
    key = f"simulation.{exc.name}"
    if key not in ctx.overridden:
        own = {k: ctx.original.get(f"simulation.{k}", sim.get(k)) for k in ("start", "stop", "step")}
        try:
            communication_steps(float(own["start"] or 0.0), float(own["stop"]), float(own["step"]))
            wrong_in_file = False
        except GridError as first:
            wrong_in_file = first.name == exc.name
        except (TypeError, ValueError):
            wrong_in_file = False
        if not wrong_in_file:  # blame the option that moved the grid, if any
            key = next((k for k in _GRID_KEYS if k in ctx.overridden), key)
    return ctx.error(key, exc.problem)


# -- [[component]] -----------------------------------------------------------------------

def _components(ctx: _Context, raw: dict, path: Path, fmus: Mapping[str, Path],
                ) -> tuple[tuple[ComponentSpec, ...], dict[str, Any]]:
    """The components and their model descriptions (instance name -> description)."""
    specs: list[ComponentSpec] = []
    descriptions: dict[str, Any] = {}
    for i, comp in enumerate(raw["component"], start=1):
        spec, md = _component(ctx, f"component[{i}]", comp, path, fmus, descriptions)
        specs.append(spec)
        descriptions[spec.name] = md
    return tuple(specs), descriptions


def _component(ctx: _Context, key: str, comp, path: Path, fmus: Mapping[str, Path],
               declared: Mapping[str, Any]) -> tuple[ComponentSpec, Any]:
    _table(ctx, key, comp, ("name", "fmu", "parameters", "unconnected"), ("name", "fmu"))
    name = _text(ctx, f"{key}.name", comp["name"])
    if not _NAME.match(name) or name == "simulation":
        raise ctx.error(f"{key}.name", f"{name!r} is not a valid instance name "
                        "(letters, digits, _; not 'simulation')")
    if name in declared:
        raise ctx.error(f"{key}.name", f"component {name!r} is declared twice")
    key = f"component[{name}]"
    if isinstance(comp["fmu"], dict):  # {shape = ...}: a shaped FMU (orchestration.build.shapes)
        if isinstance(comp.get("parameters"), dict):  # --set plant.B1_1=2: the expression "2"
            comp["parameters"] = _numbers_as_text(comp["parameters"], shaped_string_names(comp["fmu"]))
        fmu, fmu_path = _shaped_fmu(ctx, key, comp["fmu"], comp.get("parameters", {}), fmus)
    else:
        fmu = _text(ctx, f"{key}.fmu", comp["fmu"])
        fmu_path = _resolve_fmu(ctx, f"{key}.fmu", fmu, path, fmus)
    md = _description(ctx, f"{key}.fmu", fmu_path)
    identifier = md.coSimulation.modelIdentifier
    values = _parameters(ctx, f"{key}.parameters", md, comp.get("parameters", {}))
    if identifier in CATALOG:
        _check_ranges(ctx, f"{key}.parameters", identifier, {**start_values(md), **values})
    elif not isinstance(comp["fmu"], dict):  # a shaped FMU by path: checked as its inline table would be
        _check_shaped_file(ctx, f"{key}.parameters", md, values)
    if not isinstance(comp["fmu"], dict):  # standalone: its build with the Strings compiled in
        fmu_path = _running_fmu(ctx, f"{key}.fmu", fmu, fmu_path, md, values, fmus)
    meant = tuple(_text(ctx, f"{key}.unconnected[{j}]", text) for j, text in
                  enumerate(_array(ctx, f"{key}.unconnected", comp.get("unconnected", []),
                                   "input names or patterns ('*_del')"), start=1))
    return ComponentSpec(name, fmu, fmu_path, identifier, tuple(values.items()), meant), md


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


def _check_shaped_file(ctx: _Context, key: str, md, values: dict) -> None:
    """The load-time check of a shaped FMU given by path (its shape, constants and start values
    from its description), as :func:`_shaped_fmu` checks an inline one; other FMUs: none."""
    spec = spec_from_description(md)
    if spec is not None:
        try:
            check_spec_parameters(spec, values)
        except ParameterError as exc:
            raise ctx.error(f"{key}.{exc.name}", _range_problem(exc)) from None


def _running_fmu(ctx: _Context, key: str, fmu: str, fmu_path: Path, md, values: dict, fmus) -> Path:
    """The FMU that runs a component named by identifier or path, from
    :func:`orchestration.build.provide.provide_fmu`: ``fmu_path`` itself, or with a standalone
    selection its build with the Strings compiled in (a catalog model's variant, a Python shaped
    FMU's twin; any other Python FMU runs as it is, said in one line)."""
    strings = {k: v for k, v in values.items() if isinstance(v, str)}
    try:
        return provide_fmu(fmu, fmus, strings, fmu_path, md,
                           warn=lambda text: LOG.warning("%s: [%s] %s", ctx.source, key, text))
    except ShapeError as exc:
        raise ctx.error(key, f"its standalone twin cannot be built: {exc}") from None


def _shaped_fmu(ctx: _Context, key: str, table: dict, params, fmus: Mapping[str, Path]) -> tuple[str, Path]:
    """``fmu = {shape = "adaptive", channels = 3, order = 2, ...}``: the shaped FMU, built
    once beside the other FMUs, its parameters checked as it will check them (see
    :mod:`orchestration.build.shapes`)."""
    try:
        if isinstance(params, dict):
            check_shaped_parameters(table, params)
        strings = {k: v for k, v in params.items() if isinstance(v, str)} if isinstance(params, dict) else {}
        path = provide_fmu(table, fmus, strings)
    except ShapeError as exc:
        raise ctx.error(f"{key}.fmu.{exc.key}", str(exc).split(": ", 1)[-1]) from None
    except ParameterError as exc:
        raise ctx.error(f"{key}.parameters.{exc.name}", f"{exc.value!r} is out of range: allowed {exc.allowed}") from None
    except (BuildError, ScenarioError) as exc:
        command = ctx.swapped.get(key.removeprefix("component[").removesuffix("]"))
        if command is None:
            raise
        reason = " ".join(str(exc).split())
        raise ctx.error(f"{key}.fmu", f"the {table.get('shape')} controller of this shape is not beside the "
                        f"scenario's and cannot be built here ({reason[:200]}); build it with: {command}") from None
    return path.stem, path


def _description(ctx: _Context, key: str, fmu_path: Path):
    try:
        md = model_description(fmu_path)
    except Exception as exc:  # fmpy raises anything from zipfile, lxml, its own checks
        raise ctx.error(key, f"cannot read the model description of {fmu_path}: "
                        f"{exc}") from None
    if md.coSimulation is None:
        raise ctx.error(key, f"{fmu_path} is not a co-simulation FMU (FMI 2.0 or 3.0)")
    return md


def _numbers_as_text(params: dict, string_names) -> dict:
    """``params`` with a number given to a String parameter that is an expression (or a number
    as text: its description says so) as its text: ``B1_1 = 2`` (or ``--set plant.B1_1=2``,
    ``--vary plant.F1=...``) is the expression ``"2"``; a choice (``delay_source = 1``) is not."""
    def text(value):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return value
        return repr(value) if isinstance(value, float) else str(value)

    return {k: text(v) if k in string_names else v for k, v in params.items()}


def _parameters(ctx: _Context, key: str, md, params) -> dict[str, Any]:
    """The scenario's start values, each checked against its declared type (the one type check)."""
    if not isinstance(params, dict):
        raise ctx.error(key, "must be a table")
    declared = variables(md, "parameter")
    params = _numbers_as_text(params, {n for n, v in declared.items() if v.type == "String" and any(
        word in (v.description or "") for word in ("expression", "a number"))})
    values = {}
    for pname, value in params.items():
        pkey = f"{key}.{pname}"
        var = declared.get(pname)
        if var is None:
            raise ctx.error(pkey, f"unknown parameter of {md.coSimulation.modelIdentifier}"
                            f"; parameters: {', '.join(declared)}")
        try:
            values[pname] = coerce_start_value(var, value)
        except TypeError as exc:
            raise ctx.error(pkey, f"type mismatch: {var.name} {exc}") from None
        except ValueError as exc:
            raise ctx.error(pkey, str(exc)) from None
    return values


def _check_ranges(ctx: _Context, key: str, identifier: str, values: dict) -> None:
    """The core's own range checks (the one range check), as the FMU runs them at init."""
    try:
        parameters_of(identifier, values)
    except ParameterError as exc:
        raise ctx.error(f"{key}.{exc.name}", _range_problem(exc)) from None
    except RecursionError:
        raise ctx.error(key, "an expression is nested too deeply") from None


# -- [[connection]] ----------------------------------------------------------------------

def _connections(ctx: _Context, raw: dict, descriptions: Mapping[str, Any],
                 settings: SimulationSettings) -> tuple[ConnectionSpec, ...]:
    outputs = {n: variables(md, "output") for n, md in descriptions.items()}
    inputs = {n: variables(md, "input") for n, md in descriptions.items()}
    specs: list[ConnectionSpec] = []
    targets: dict[str, str] = {}
    raw_conns = _array(ctx, "connection", raw.get("connection", []),
                       "tables ([[connection]])")
    for j, conn in enumerate(raw_conns, start=1):
        _table(ctx, f"connection[{j}]", conn, ("from", "to", "elements"), ("from", "to"))
    for key, conn in expand_by_name(raw_conns, outputs, inputs, ctx.error, ctx.source):
        source, out_var = _variable(ctx, f"{key}.from", conn["from"], outputs, "output",
                                    descriptions)
        target, in_var = _variable(ctx, f"{key}.to", conn["to"], inputs, "input", descriptions)
        if out_var.type not in CONNECTED_TYPES or getattr(out_var, "dimensions", None):
            raise ctx.error(f"{key}.from", f"{source} is {out_var.type}"
                            f"{' (an array)' if getattr(out_var, 'dimensions', None) else ''}, which is not "
                            f"connected; connected are scalars of {', '.join(sorted(CONNECTED_TYPES))}")
        if connectable_type(out_var) != connectable_type(in_var):
            raise ctx.error(key, f"type mismatch: {source} is {out_var.type}, {target} is "
                            f"{in_var.type}; a connection joins variables of the same type")
        if target in targets:
            raise ctx.error(f"{key}.to", f"input {target} is already connected by "
                            f"{targets[target]}; an input takes one connection")
        targets[target] = key
        label = f"{source} -> {target}"
        elements = _array(ctx, f"{key}.elements", conn.get("elements", []), "tables")
        if elements and out_var.type not in ("Real", "Float64"):  # a Float64 is a Real (FMI 3.0)
            raise ctx.error(f"{key}.elements", f"{source} is {out_var.type}; connection "
                            "elements act on Real connections only")
        specs.append(ConnectionSpec(source, target, tuple(
            _element(ctx, f"{key}.elements[{j}]", el, settings, label)
            for j, el in enumerate(elements, start=1))))
    return tuple(specs)


def _warn_unconnected(ctx: _Context, components, descriptions, connections) -> None:
    """One warning line naming the inputs no connection feeds (unless their component lists
    them under ``unconnected``): they stay at their start values for the whole run."""
    inputs = {n: variables(md, "input") for n, md in descriptions.items()}
    left = unconnected_inputs(inputs, {c.target for c in connections},
                              {c.name: c.unconnected for c in components})
    if left:
        LOG.warning("%s: %d input(s) stay at their start values, no connection feeds them: %s (connect them, "
                    "or list them under the component's unconnected = [...] if that is meant)",
                    ctx.source, len(left), ", ".join(left))


def _variable(ctx: _Context, key: str, ref, table: Mapping[str, Mapping[str, Any]], kind: str,
              descriptions: Mapping[str, Any]):
    ref = _text(ctx, key, ref)
    inst, dot, var = ref.partition(".")
    if not dot:
        raise ctx.error(key, f"{ref!r} must be 'instance.variable'")
    if inst not in table:
        raise ctx.error(key, f"unknown component {inst!r} in {ref!r}; components: "
                        f"{', '.join(table)}")
    if var not in table[inst]:
        raise ctx.error(key, f"unknown variable {var!r}: {inst} "
                        f"({descriptions[inst].coSimulation.modelIdentifier}) has the {kind}s "
                        f"{', '.join(table[inst]) or '(none)'}")
    return ref, table[inst][var]


def _element(ctx: _Context, key: str, raw, settings: SimulationSettings,
             label: str) -> ElementSpec:
    """Build the element once (its class checks it), then run it over the grid."""
    params = _element_table(ctx, key, raw)
    kind = raw["type"]
    try:
        element = make_element(kind, params, start=settings.start, step=settings.step,
                               label=label)
        element.check_on_grid(settings.start, settings.step, settings.n_steps)
    except (TypeError, ValueError, KeyError, ArithmeticError, MemoryError,
            RecursionError) as exc:
        name = None if isinstance(exc, MemoryError) else _element_parameter(params, exc)
        raise ctx.error(f"{key}.{name}" if name else key,
                        _element_problem(exc, params.get(name))) from None
    return ElementSpec(kind, tuple(params.items()), element)


def _element_table(ctx: _Context, key: str, raw) -> dict:
    """The element's parameters, with known names only and the required ones present."""
    if not isinstance(raw, dict):
        raise ctx.error(key, "must be a table like {type = \"delay\", ...}")
    allowed_types = ", ".join(sorted(ELEMENTS))
    if "type" not in raw:
        raise ctx.error(f"{key}.type", f"missing (required); allowed: {allowed_types}")
    kind = raw["type"]
    if not isinstance(kind, str) or kind not in ELEMENTS:
        raise ctx.error(f"{key}.type", f"unknown element type {kind!r}; allowed: "
                        f"{allowed_types}")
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
    return params


def _element_parameter(params: Mapping[str, Any], exc: BaseException) -> str | None:
    """The parameter an element's error is about: the one it names, else the element's one
    expression (text) parameter, else None (the element as a whole)."""
    name = getattr(exc, "name", None)
    if isinstance(name, str) and name in params:
        return name
    message = str(exc)
    named = [p for p in params if message.startswith(f"{p} ")]
    if not named:
        named = [p for p, v in params.items() if isinstance(v, str) and v.strip()]
    return named[0] if len(named) == 1 else None


def _element_problem(exc: BaseException, value) -> str:
    if isinstance(exc, ParameterError):
        return _range_problem(exc)
    if isinstance(exc, ExpressionError):
        return f"unsafe or invalid expression: {exc}"
    if isinstance(exc, MemoryError):
        return "too large: its history does not fit in memory"
    if isinstance(exc, RecursionError):
        return f"expression {value!r} is nested too deeply" if isinstance(value, str) else \
            "nested too deeply"
    if isinstance(exc, KeyError) and exc.args:
        return str(exc.args[0])
    text = str(exc) or type(exc).__name__
    if isinstance(value, str) and not isinstance(exc, ElementError):
        return f"invalid expression {value!r}: {text}"
    return text


# -- algebraic loops and [output] --------------------------------------------------------

def _order(ctx: _Context, components: Sequence[ComponentSpec], descriptions: Mapping[str, Any],
           connections: Sequence[ConnectionSpec]) -> tuple[str, ...]:
    feedthrough = {n: feedthrough_of(md) for n, md in descriptions.items()}
    edges = [(*c.source.split(".", 1), *c.target.split(".", 1)) for c in connections]
    try:
        return tuple(gauss_seidel_order([c.name for c in components], feedthrough, edges))
    except AlgebraicLoopError as exc:
        raise ctx.error("connection", f"{exc}; break the loop with a component without direct "
                        "feed-through on it") from None


def _outputs(ctx: _Context, raw: dict, descriptions: Mapping[str, Any],
             connections: Sequence[ConnectionSpec], swapped: str | None) -> tuple[str, ...]:
    outputs_of = {n: tuple(o for o, v in variables(md, "output").items()
                           if v.type in RECORDED_TYPES and not getattr(v, "dimensions", None))
                  for n, md in descriptions.items()}
    default = [f"{n}.{o}" for n, outs in outputs_of.items() for o in outs] + \
        [c.target for c in connections if c.target not in _strings(connections, descriptions)]
    out = _table(ctx, "output", raw.get("output", {}), ("variables",))
    if "variables" not in out:
        return tuple(dict.fromkeys(default))
    names = _array(ctx, "output.variables", out["variables"], "'instance.variable'")
    recorded = []
    for j, ref in enumerate(names, start=1):
        okey = f"output.variables[{j}]"
        ref = _text(ctx, okey, ref)
        if swapped and ref.startswith(f"{swapped}."):
            # --controller: record every output of the swapped-in controller instead
            recorded += [f"{swapped}.{o}" for o in outputs_of[swapped]]
        elif ref in default:
            recorded.append(ref)
        elif _unrecorded_type(ref, descriptions):
            raise ctx.error(okey, f"cannot record {ref!r}: a {_unrecorded_type(ref, descriptions)} is not "
                            "recorded (results.csv holds numbers and Strings)")
        else:
            raise ctx.error(okey, f"cannot record {ref!r}: allowed are the outputs of "
                            "the components and the connected inputs")
    return tuple(dict.fromkeys(recorded))


def _unrecorded_type(ref: str, descriptions: Mapping[str, Any]) -> str | None:
    """The type of the variable ``ref`` if the master does not record it (FMI 3.0 Binary, Clock, an array)."""
    inst, _, var = ref.partition(".")
    md = descriptions.get(inst)
    variable = next((v for v in md.modelVariables if v.name == var), None) if md else None
    if variable is None:
        return None
    if getattr(variable, "dimensions", None):
        return f"{variable.type} array"
    return None if variable.type in RECORDED_TYPES else variable.type


def _strings(connections: Sequence[ConnectionSpec], descriptions: Mapping[str, Any]) -> set[str]:
    """The connected inputs the master does not record (FMI 3.0 Binary, Clock, arrays)."""
    return {c.target for c in connections if _unrecorded_type(c.target, descriptions)}


# -- a study's case: the base scenario with other parameter values, checked without re-reading it --

def with_parameters(base: Scenario, overrides: Sequence[str]) -> Scenario | None:
    """``base`` with ``overrides`` of component parameters (``plant.m2=3.1``), checked as
    :func:`load_scenario` checks them — the declared type, the core's range checks, the delay
    rates on the grid — without reading, parsing and validating the file again (a study's
    case: about 0.1 ms against 1-2 ms). Equal to ``load_scenario(file, fixed + overrides)`` for
    the ``base`` of ``load_scenario(file, fixed)``.

    Returns None (load the scenario instead) when an override is anything else: a connection
    element's or the simulation's setting, an unknown component, a text value (a String may
    select another standalone variant), a shaped component (its own build-time checks).

    Raises
    ------
    ScenarioError
        A value of the wrong type or out of its range, named as :func:`load_scenario` names it.
    """
    ctx = _Context(base.source)
    components = {c.name: c for c in base.components}
    changed: dict[str, dict[str, Any]] = {}
    for text in overrides:
        instance, param, value = parse_override(text)
        comp = components.get(instance)
        if comp is None or "." in param or isinstance(value, str) or not (
                comp.fmu in CATALOG or comp.fmu.endswith(".fmu")):
            return None
        changed.setdefault(instance, {})[param] = value
        ctx.overridden[f"component[{instance}].parameters.{param}"] = origin_of(text)
    specs = []
    for comp in base.components:
        if comp.name in changed:
            key, md = f"component[{comp.name}].parameters", model_description(comp.path)
            values = {**comp.parameter_dict, **_parameters(ctx, key, md, changed[comp.name])}
            if comp.model_identifier in CATALOG:
                _check_ranges(ctx, key, comp.model_identifier, {**start_values(md), **values})
            comp = dataclasses.replace(comp, parameters=tuple(values.items()))
        specs.append(comp)
    sim = base.simulation
    check_delay_rates(tuple(specs), base.connections, sim.start, sim.step, sim.n_steps, ctx.error)
    return dataclasses.replace(base, components=tuple(specs))
