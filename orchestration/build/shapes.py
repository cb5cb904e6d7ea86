"""Shaped FMUs: the general controllers, plant and reference built for m channels of order n.

A shaped FMU is an ordinary pythonfmu FMU. Its slave script is generated here — a subclass of
one of the shaped slave classes with the shape as class constants::

    from fmu_shell.law import ShapedAdaptiveController

    class AdaptiveController_m3_n2(ShapedAdaptiveController):
        M = 3
        N = 2
        REGRESSOR = ('1', '1', '1')

        def __init__(self, **kwargs):
            super().__init__(**kwargs)

— written into a temporary directory and built by the one build path,
:func:`orchestration.build.build_script_fmu`. The model identifier names the kind and the
shape (``AdaptiveController_m3_n2``, ``PDController_m3_n2``, ``DelayedPlant_m3_n2``,
``ShapedReference_m3_n2``; ``…_l2x1x1`` when a regressor has more than one component).

A scenario refers to a shaped FMU by an inline table in place of a model identifier::

    [[component]]
    name = "controller"
    fmu = {shape = "adaptive", channels = 3, order = 2, regressor = ["1", "1", "1"]}

The ``__init__`` is not decoration: pythonfmu 0.7's runtime drops one reference too many to
the script module's namespace when its state is released
(:func:`orchestration.cosim.pythonfmu_runtime.release_pythonfmu_runtime`); a script whose namespace no function
refers to then has it freed under the live module, and the process crashes at exit (measured:
a segmentation fault in the final garbage collection, the module ``AdaptiveController_m2_n2``
pointing to a freed dict). A method keeps a reference (its ``__globals__``).

(:func:`resolve_shaped_fmu`: built once into ``<FMU directory>/shaped/<fingerprint>/``, reused
while the sources and the shape are unchanged).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

from fmu_src.errors import ParameterError, finite_real
from fmu_src.expressions import CONSTANTS, FUNCTIONS
from fmu_src.general import (
    MAX_CHANNELS, MAX_ORDER, MAX_REGRESSOR, GeneralAdaptiveParams, GeneralPDParams, Shape, split_regressor,
)
from fmu_src.general_plant import GeneralPlant, GeneralPlantParams, ShapedReferenceParams
from fmu_src.models import SHAPES, shaped_identifier

from fmu_shell.design import apply_starts

from . import build_script_fmu, source_fingerprint
from ..standalone.build import build_standalone, generator_fingerprint, with_strings
from ..standalone.trace import MAX_PATHS

__all__ = ["KINDS", "ShapeSpec", "ShapeError", "shaped_script", "build_shaped_fmu", "resolve_shaped_fmu",
           "shape_from_table"]

KINDS = {
    "adaptive": ("fmu_shell.law", "ShapedAdaptiveController", SHAPES["adaptive"][0]),
    "pd": ("fmu_shell.law", "ShapedPDController", SHAPES["pd"][0]),
    "plant": ("fmu_shell.shaped", "ShapedPlant", SHAPES["plant"][0]),
    "reference": ("fmu_shell.shaped", "ShapedReferenceSlave", SHAPES["reference"][0]),
}
"""Kind -> (module of the slave class, slave class, stem of the model identifier)."""

_OPTIONS = {"plant": {"canHandleVariableCommunicationStepSize": False}}
"""pythonfmu options per kind: the plant fixes its RK4 grid at the first step (as Manipulator)."""


class ShapeError(ValueError):
    """A shape that cannot be built; the message names the key and the allowed values."""

    def __init__(self, key, problem):
        self.key = key
        super().__init__(f"{key}: {problem}")


@dataclass(frozen=True)
class ShapeSpec:
    """What to build.

    Parameters
    ----------
    kind : str
        A key of :data:`KINDS`.
    channels, order : int
        m and n.
    regressor : tuple of str, optional
        Controller A only: the default regressor of each channel, ``"expr; expr"``; its
        component counts are the FMU's regressor lengths (fixed at build time).
    parameters : tuple of (str, float), optional
        Controller A and the plant: design constants, Real parameters (name, default) that
        the FMU's expressions may use by name (``--parameter k=4``).
    starts : tuple of (str, float or str), optional
        Start values of any of its parameters other than the defaults (``--set F1=-k*y1_del``).
    """

    kind: str
    channels: int
    order: int
    regressor: tuple = ()
    parameters: tuple = ()
    starts: tuple = ()

    def validate(self):
        if not isinstance(self.kind, str) or self.kind not in KINDS:  # a TOML list is unhashable
            raise ShapeError("kind", f"unknown {self.kind!r}; allowed: {', '.join(KINDS)}")
        for key, value, high in (("channels", self.channels, MAX_CHANNELS), ("order", self.order, MAX_ORDER)):
            low = 1 if key == "channels" else (1 if self.kind == "reference" else 2)
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise ShapeError(key, f"must be an integer {low} .. {high}, got {value!r}")
        if self.regressor:
            if self.kind != "adaptive":
                raise ShapeError("regressor", "only controller A (adaptive) has a regressor")
            if len(self.regressor) != self.channels:
                raise ShapeError("regressor", f"one text per channel: {self.channels} expected, got "
                                 f"{len(self.regressor)} (mismatched length)")
            for i, text in enumerate(self.regressor, start=1):
                if not isinstance(text, str) or not all(split_regressor(text)):
                    raise ShapeError("regressor", f"channel {i}: {text!r} must be expressions separated by ';'")
                if len(split_regressor(text)) > MAX_REGRESSOR:
                    raise ShapeError("regressor", f"channel {i}: at most {MAX_REGRESSOR} components")
        if self.parameters:
            check_constants(self)
        if self.regressor:
            self._check_regressor()
        if self.starts:
            check_starts(self)
        return self

    def _check_regressor(self):
        """Compile the default regressor now, so that a bad one fails the build, not the FMU."""
        lengths = tuple(len(split_regressor(t)) for t in self.regressor)
        try:
            GeneralAdaptiveParams(Shape(self.channels, self.order, lengths), regressor=self.regressor,
                                  constants=tuple(self.parameters)).validate()
        except ParameterError as exc:
            raise ShapeError("regressor", str(exc)) from None

    @property
    def lengths(self):
        return tuple(len(split_regressor(t)) for t in self.regressor) if self.regressor else (1,) * self.channels

    @property
    def model_identifier(self):
        stem = KINDS[self.kind][2]
        name = f"{stem}_m{self.channels}_n{self.order}"
        if any(l != 1 for l in self.lengths):
            name += "_l" + "x".join(map(str, self.lengths))
        return name


def shaped_script(spec: ShapeSpec) -> str:
    """The slave script of a shaped FMU (a subclass with the shape as class constants)."""
    spec.validate()
    module, base, _ = KINDS[spec.kind]
    lines = [f'"""Shaped FMU {spec.model_identifier}: {base} for {spec.channels} channel(s) of order '
             f'{spec.order}; generated by adcosim (orchestration/build/shapes.py)."""', "",
             f"from {module} import {base}", "", "",
             f"class {spec.model_identifier}({base}):", f"    M = {spec.channels}", f"    N = {spec.order}"]
    if spec.regressor:
        lines.append(f"    REGRESSOR = {tuple(spec.regressor)!r}")
    if spec.parameters:
        lines.append(f"    PARAMETERS = {tuple(spec.parameters)!r}")
    if spec.starts:
        lines.insert(3, "from fmu_shell.design import apply_starts")
        lines.append(f"    STARTS = {tuple(spec.starts)!r}")
    lines += ["", "    def __init__(self, **kwargs):", "        super().__init__(**kwargs)"]
    if spec.starts:
        lines.append("        apply_starts(self)")
    return "\n".join(lines) + "\n"


def build_shaped_fmu(spec: ShapeSpec, out_dir) -> Path:
    """Build and validate the FMU of ``spec`` into ``out_dir/<model identifier>.fmu``.

    Raises
    ------
    ShapeError
        For a shape out of range.
    orchestration.build.BuildError
        If pythonfmu or the validation fails.
    """
    script_text = shaped_script(spec)
    name = spec.model_identifier
    with tempfile.TemporaryDirectory(prefix="adcosim-shape-") as tmp:
        script = Path(tmp) / f"{name}.py"
        script.write_text(script_text)
        return build_script_fmu(script, name, out_dir, _OPTIONS.get(spec.kind, {}))


_TABLE_KEYS = ("shape", "channels", "order", "regressor", "parameters")


def shape_from_table(table) -> ShapeSpec:
    """A :class:`ShapeSpec` from a scenario's inline table ``{shape = "adaptive", channels = 3, …}``.

    Raises
    ------
    ShapeError
        Naming the key.
    """
    unknown = [k for k in table if k not in _TABLE_KEYS]
    if unknown:
        raise ShapeError(unknown[0], f"unknown key; allowed: {', '.join(_TABLE_KEYS)}")
    for key in ("shape", "channels", "order"):
        if key not in table:
            raise ShapeError(key, "missing (required)")
    regressor = table.get("regressor", ())
    if isinstance(regressor, str) or not isinstance(regressor, (list, tuple)):
        raise ShapeError("regressor", "must be an array of texts, one per channel")
    parameters = table.get("parameters", {})
    if not isinstance(parameters, dict):
        raise ShapeError("parameters", "must be a table of design constants, e.g. {k = 4, c = 0.3}")
    return ShapeSpec(table["shape"], table["channels"], table["order"], tuple(regressor),
                     tuple(parameters.items())).validate()


def resolve_shaped_fmu(table, fmu_dir) -> Path:
    """The ``.fmu`` of a scenario's shape table, built once into ``fmu_dir/shaped/<fingerprint>/``.

    The fingerprint covers the shape and the sources the FMU carries, so a changed source or
    shape builds anew and an unchanged one is reused.
    """
    spec = shape_from_table(table)
    digest = hashlib.sha256((source_fingerprint() + shaped_script(spec)).encode()).hexdigest()[:16]
    directory = Path(fmu_dir) / "shaped" / digest
    path = directory / f"{spec.model_identifier}.fmu"
    if not path.is_file():
        build_shaped_fmu(spec, directory)
    return path


def shaped_slave_class(spec: ShapeSpec, strings=None) -> type:
    """The slave class of ``spec`` (what :func:`shaped_script` writes), with ``strings`` (String
    parameter name -> text) as its start values: the values a standalone build fixes."""
    spec.validate()
    module, base, _ = KINDS[spec.kind]
    base_class = getattr(importlib.import_module(module), base)
    return with_strings(_slave_class(spec, base_class), strings)


def _slave_class(spec, base_class):
    """The class :func:`shaped_script` writes, made here (no validation)."""
    attrs = {"M": spec.channels, "N": spec.order, "__module__": __name__,
             "PARAMETERS": tuple(spec.parameters), "STARTS": tuple(spec.starts)}
    if spec.regressor:
        attrs["REGRESSOR"] = tuple(spec.regressor)
    if spec.starts:
        def __init__(self, **kwargs):
            base_class.__init__(self, **kwargs)
            apply_starts(self)

        attrs["__init__"] = __init__
    return type(spec.model_identifier, (base_class,), attrs)


def build_standalone_shaped(spec: ShapeSpec, out_dir, strings=None, platforms=("linux64",),
                            fmi_version="2.0") -> Path:
    """The standalone FMU of ``spec`` with the expressions ``strings`` compiled into its C
    (defaults: the shape's), into ``out_dir/<model identifier>.fmu``, for FMI ``fmi_version``
    ("2.0" or "3.0").

    Raises
    ------
    ShapeError
        For a shape out of range.
    orchestration.standalone.build.StandaloneError, orchestration.packaging.toolchain.ToolchainError
        The expressions cannot be generated, or no compiler.
    """
    check_standalone_size(spec)  # before any tracing: a shape past the generator's limits is refused at once
    cls = shaped_slave_class(spec, strings)
    return build_standalone(spec.model_identifier, out_dir, platforms, slave_cls=cls,
                            options=_OPTIONS.get(spec.kind, {}), fmi_version=fmi_version)


STANDALONE_DEPTH = 960
"""Longest chain of decisions (parameter checks) a standalone kernel may trace: the generator
walks its decision tree recursively, within Python's recursion limit (about 990 levels)."""


def standalone_size(kind: str, channels: int, order: int) -> tuple[int, int]:
    """``(decisions, paths)``: at least how long the longest chain of decisions of a shaped
    kernel is and how many paths its step has, when traced for the standalone build (counted
    on the kernels with one-term regressors; a regressor with branches, ``abs`` ``min``
    ``max``, adds more). Controller A's step branches three ways per channel (its
    projections), twice overall; every parameter check is one decision at initialization."""
    m, n = channels, order
    if kind == "adaptive":
        return 40 + m * (8 + 12 * n), 2 * 3 ** m
    if kind == "pd":
        return 6 * n * m, 1
    if kind == "plant":
        return 3 + 4 * n + 2 * m * n, 1 + (n + 1) * m
    return 8 * m, 1


def check_standalone_size(spec: ShapeSpec) -> None:
    """Refuse, before any work, a shape whose standalone kernel would exceed the generator's
    limits (:data:`STANDALONE_DEPTH` decisions, :data:`orchestration.standalone.trace.MAX_PATHS`
    paths): estimated by :func:`standalone_size`, a lower bound, so nothing that builds is
    refused; one line naming the channels and the most the order allows.

    Raises
    ------
    ShapeError
    """
    decisions, paths = standalone_size(spec.kind, spec.channels, spec.order)
    if decisions <= STANDALONE_DEPTH and paths <= MAX_PATHS:
        return
    most = max((m for m in range(1, MAX_CHANNELS + 1) if standalone_size(spec.kind, m, spec.order)[0]
                <= STANDALONE_DEPTH and standalone_size(spec.kind, m, spec.order)[1] <= MAX_PATHS), default=0)
    what = (f"about {paths} paths through its step, more than {MAX_PATHS}" if paths > MAX_PATHS else
            f"a chain of about {decisions} decisions, more than {STANDALONE_DEPTH}")
    raise ShapeError("channels", f"a standalone {spec.kind} of {spec.channels} channels, order {spec.order}, would "
                     f"trace {what}: refused before building; at most {most} channels with order {spec.order} "
                     "(or use the Python build)")


def resolve_standalone_shaped(table, strings, fmu_dir) -> Path:
    """The standalone ``.fmu`` of a shape table with the component's String parameters fixed,
    built once into ``fmu_dir/shaped/<fingerprint>/`` (the fingerprint covers the generator,
    the core, the shape and the expressions)."""
    return resolve_standalone_twin(shape_from_table(table), strings, fmu_dir)


_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
CONSTANT_KINDS = ("adaptive", "plant")
"""The shapes whose FMU has expressions, so design constants."""


def shaped_string_names(table) -> frozenset:
    """The expressions among the String parameters of the FMU of a shape table (not the plant's
    ``delay_source``, a choice); none for a table that is refused (loading it says why)."""
    try:
        spec = shape_from_table(table)
    except (ShapeError, TypeError):
        return frozenset()
    return frozenset(n for n, (c, kind) in _variable_names(spec).items()
                     if c == "parameter" and kind == "String" and n != "delay_source")


def _variable_names(spec):
    """Every variable of the FMU of ``spec`` without its design constants: name -> (causality,
    type ``"Real"`` or ``"String"``)."""
    return {name: (causality, kind) for name, (causality, kind, _) in _variables_of(spec).items()}


def _variables_of(spec):
    """:func:`_variable_names` with each variable's default start value: name -> (causality,
    type, start)."""
    return _names_of_shape(spec.kind, spec.channels, spec.order, tuple(spec.regressor))


@functools.lru_cache(maxsize=64)
def _names_of_shape(kind, channels, order, regressor):
    """:func:`_variables_of` of a probe slave of the shape (made once per shape and process)."""
    module, base, _ = KINDS[kind]
    slave = _slave_class(ShapeSpec(kind, channels, order, regressor), getattr(importlib.import_module(module), base))(
        instance_name="adcosim-shape-probe")
    return {slave.vars[vr].name: (slave.vars[vr].causality.name, "String" if vr in slave._string_vrs else "Real",
                                  slave._store[vr]) for vr in range(len(slave._store))}


def spec_from_description(md):
    """The :class:`ShapeSpec` of a shaped FMU from its model description (fmpy's), or None for
    an FMU that is not one: the kind, m and n from the model identifier, the regressor from
    the start values of ``Phi{i}``, the design constants from the Real parameters beyond the
    shape's, the start values that differ from the shape's defaults. None unless every
    variable of the shape is there, with its causality."""
    identifier = md.coSimulation.modelIdentifier if md.coSimulation else ""
    shaped = shaped_identifier(identifier)
    if shaped is None or "adcosim" not in (md.description or ""):
        return None
    kind, m, n, _ = shaped
    found = {v.name: v for v in md.modelVariables}
    regressor = ()
    if kind == "adaptive":
        regressor = tuple(found[f"Phi{i}"].start if f"Phi{i}" in found else "" for i in range(1, m + 1))
    spec = ShapeSpec(kind, m, n, regressor if any(t != "1" for t in regressor) else ())
    try:  # its variables (validated below, with the constants its expressions may use)
        shape = _variables_of(spec)
    except (ShapeError, ParameterError, TypeError, ValueError):
        return None
    if spec.model_identifier != identifier or any(
            name not in found or found[name].causality != causality for name, (causality, _, _) in shape.items()):
        return None
    constants = tuple((v.name, float(v.start)) for v in md.modelVariables
                      if v.name not in shape and v.causality == "parameter" and v.type in ("Real", "Float64"))
    starts = []
    for name, (causality, kind_, default) in shape.items():
        start = found[name].start
        value = float(start) if kind_ == "Real" and start is not None else start
        if causality == "parameter" and value is not None and value != default and not (
                kind == "adaptive" and re.fullmatch(r"Phi\d+", name)):  # the regressor: in the spec already
            starts.append((name, value))
    try:
        return ShapeSpec(kind, m, n, spec.regressor, constants, tuple(starts)).validate()
    except ShapeError:
        return None


def resolve_standalone_twin(spec, strings, fmu_dir) -> Path:
    """The standalone twin of a shaped FMU given by path: the build of ``spec`` (its shape,
    constants and start values, read from its description by :func:`spec_from_description`)
    with the component's String parameters ``strings`` compiled in, built once into
    ``fmu_dir/shaped/<fingerprint>/``."""
    key = json.dumps(sorted((k, v) for k, v in strings.items()))
    digest = hashlib.sha256((generator_fingerprint() + shaped_script(spec) + key).encode()).hexdigest()[:16]
    path = Path(fmu_dir) / "shaped" / digest / f"{spec.model_identifier}.fmu"
    if not path.is_file():
        build_standalone_shaped(spec, path.parent, strings)
    return path


def check_constants(spec) -> None:
    """Refuse design constants that are not names, not finite numbers, given twice, or that
    clash with a variable of the FMU, a function, a constant of the expressions or ``t``.

    Raises
    ------
    ShapeError
        Key ``parameters.<name>``, naming the constant and what it clashes with.
    """
    if spec.kind not in CONSTANT_KINDS:
        raise ShapeError("parameters", f"only {' and '.join(CONSTANT_KINDS)} FMUs have expressions that could "
                         f"use a design constant (this is {spec.kind!r})")
    names = dict(_variable_names(spec))
    seen = set()
    for pair in spec.parameters:
        if not isinstance(pair, tuple) or len(pair) != 2:
            raise ShapeError("parameters", f"{pair!r} must be NAME=VALUE")
        name, value = pair
        if not isinstance(name, str) or not _IDENTIFIER.match(name):
            raise ShapeError(f"parameters.{name}", f"{name!r} is not a name (letters, digits, _; not starting with a digit)")
        clash = ("the function " + name if name in FUNCTIONS else f"the constant {name} of the expressions"
                 if name in CONSTANTS else "the time t" if name == "t" else
                 f"the {names[name][0]} {name} of {spec.model_identifier}" if name in names else
                 f"the design constant {name} given before" if name in seen else None)
        if clash:
            raise ShapeError(f"parameters.{name}", f"{name} clashes with {clash}; choose another name")
        try:
            finite_real(name, value)
        except ParameterError:
            raise ShapeError(f"parameters.{name}", f"must be a finite number, got {value!r}") from None
        seen.add(name)


def check_starts(spec) -> None:
    """Refuse start values (``--set``) of parameters the FMU does not have, of the wrong type,
    or that its initialization would refuse (an expression, a range).

    Raises
    ------
    ShapeError
        Key ``set``, naming the parameter and what it allows.
    """
    names = dict(_variable_names(spec))
    names.update({name: ("parameter", "Real") for name, _ in spec.parameters})
    values = {}
    for name, value in spec.starts:
        causality, kind = names.get(name, (None, None))
        if causality != "parameter":
            allowed = ", ".join(n for n, (c, _) in names.items() if c == "parameter")
            raise ShapeError("set", f"{name}: unknown parameter of {spec.model_identifier}; parameters: {allowed}")
        if kind == "Real":
            try:
                value = finite_real(name, value)
            except ParameterError:
                raise ShapeError("set", f"{name}: a Real parameter, allowed a finite number, got {value!r}") from None
        elif not isinstance(value, str):
            raise ShapeError("set", f"{name}: a String parameter (an expression), got {value!r}")
        values[name] = value
    try:
        check_spec_parameters(spec, values)
    except ParameterError as exc:
        raise ShapeError("set", f"{exc.name}: {exc.value!r} is refused: allowed {exc.allowed}") from None


def typed_starts(spec, pairs):
    """(name, text) pairs of ``--set`` with the texts of Real parameters as numbers (String
    parameters keep their text), for :attr:`ShapeSpec.starts`; unknown names are left to
    :func:`check_starts`.

    Raises
    ------
    ShapeError
        Key ``set``: a Real parameter given something that is not a finite number.
    """
    names = dict(_variable_names(spec))
    names.update({name: ("parameter", "Real") for name, _ in spec.parameters})
    typed = []
    for name, text in pairs:
        value = text
        if names.get(name, (None, None))[1] == "Real" and isinstance(text, str):
            try:
                value = finite_real(name, float(text))
            except (ValueError, ParameterError):
                raise ShapeError("set", f"{name}: a Real parameter, allowed a finite number, got {text!r}") from None
        typed.append((name, value))
    return tuple(typed)


def parse_assignments(texts, option):
    """``NAME=VALUE`` texts of ``option`` as (name, text) pairs, a :class:`ShapeError` (key
    ``option`` without dashes) for one without ``=`` or a name."""
    pairs = []
    for text in texts:
        name, eq, value = text.partition("=")
        if not eq or not name.strip():
            raise ShapeError(option.lstrip("-"), f"{text!r} must be NAME=VALUE")
        pairs.append((name.strip(), value.strip()))
    return tuple(pairs)


def check_shaped_parameters(table, values) -> None:
    """Validate a shaped component's parameters at load time, as its FMU will at initialization.

    Parameters
    ----------
    table : dict
        The component's ``fmu = {shape = ...}`` table.
    values : dict
        Its parameters (file and ``--set``). Names the shape does not have, and values of the
        wrong type, are left to the scenario's own checks.

    Raises
    ------
    fmu_src.errors.ParameterError
        Naming the parameter, for a value out of range or an expression that is refused.
    """
    check_spec_parameters(shape_from_table(table), values)


def check_spec_parameters(spec, values) -> None:
    """:func:`check_shaped_parameters` of a :class:`ShapeSpec` (its start values first, then
    ``values``)."""
    m, n = spec.channels, spec.order
    values = {**dict(spec.starts), **values}
    try:
        if spec.kind == "adaptive":
            merged = {f"Phi{i}": text for i, text in enumerate(spec.regressor, start=1)}
            merged.update(values)
            GeneralAdaptiveParams.from_flat(Shape(m, n, spec.lengths), merged, spec.parameters).validate()
        elif spec.kind == "pd":
            GeneralPDParams.from_flat(Shape(m, n), values).validate()
        elif spec.kind == "plant":
            GeneralPlant(GeneralPlantParams.from_flat(m, n, values, spec.parameters))
        else:
            ShapedReferenceParams.from_flat(m, n, values).validate()
    except (KeyError, TypeError):
        return
