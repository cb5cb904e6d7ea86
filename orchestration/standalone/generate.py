"""The standalone FMUs' generator: the Python slave of a model, traced into its C model part.

A model's C is produced from the same Python that the pythonfmu FMU runs: the slave class
(its registration gives the variables, value references and start values; its hooks
``_build``, ``_outputs``, ``_step``, ``_core_state`` are the model), run once with traced
values (:mod:`orchestration.standalone.trace`). Three kinds of kernels come out, each a C
function of the instance ``m``:

``adc_build_<v>``
    ``_build`` of the parameters: every check the core makes (a failed one returns its
    :class:`fmu_src.errors.ParameterError` message), the constants the core derives from the
    parameters (kept in ``m->c``), and the initial core state (``m->st``).
``adc_outputs_<v>``
    ``_outputs(t)``: the outputs from the inputs, the state and the time ``t``.
``adc_step_<v>``
    ``_step(t, h)``: a controller's forward-Euler update (``m->st``), or one RK4 sub-step of
    a plant (the plant's loop over sub-steps, its grid and its delay history live in the
    shared runtime, ``c/adcosim_runtime.c``, the C twin of :mod:`fmu_src.stepping` and
    :class:`fmu_src.delay.DelayHistory`).

``<v>`` numbers the *variants*: each combination of String parameter values the FMU was built
for (the manipulator's ``dynamics_form`` × ``delay_source``; for every other model the build's
values). Strings are fixed by the build: another value is refused at initialization.
"""

import importlib
import sys
from dataclasses import dataclass, field

from fmu_src.delay import DelayOutOfRange
from fmu_src.errors import NonFiniteStateError, ParameterError
from fmu_src.expressions import ExpressionError
from fmu_src.plant import DELAY_SOURCES, DYNAMICS_FORMS

from .emit import Emitter, c_double, c_string
from .trace import LIBM_OPS, MARKER, Branch, Leaf, Sym, TraceError, Tracer, _arg, patched, trace_paths

__all__ = ["GeneratedModel", "generate_model", "load_slave_class", "TraceError"]

_BUILD_ERRORS = {ParameterError: "error", ExpressionError: "error"}
_STEP_ERRORS = {NonFiniteStateError: "discard", DelayOutOfRange: "error", ValueError: "error"}
_CAUSALITY = {"parameter": 0, "input": 1, "output": 2}


@dataclass
class GeneratedModel:
    """The model part of one standalone FMU: ``model.c`` text and what the FMU layer needs."""

    identifier: str
    family: str
    source: str
    variants: list = field(default_factory=list)
    config: str = ""


def load_slave_class(script, identifier, package=None):
    """The slave class ``identifier`` of a slave script (a path relative to the project root)."""
    module = script.replace("/", ".").removesuffix(".py")
    return getattr(importlib.import_module(module), identifier)


def _core_modules():
    return [mod for name, mod in sorted(sys.modules.items())
            if mod is not None and (name.startswith("fmu_src.") or name.startswith("fmu_shell."))]


def _flatten(value, out):
    if isinstance(value, dict):
        for key in value:
            _flatten(value[key], out)
    elif isinstance(value, (list, tuple)):
        for item in value:
            _flatten(item, out)
    elif value is None or isinstance(value, str):
        pass
    else:
        out.append(value)
    return out


def _rebuild(value, leaves):
    if isinstance(value, dict):
        return {key: _rebuild(item, leaves) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_rebuild(item, leaves) for item in value) if isinstance(value, tuple) else \
            [_rebuild(item, leaves) for item in value]
    if value is None or isinstance(value, str):
        return value
    return next(leaves)


def _string_variants(slave):
    """The variants: the Manipulator's two enumerated Strings, else the build's values."""
    names = [slave.vars[vr].name for vr in sorted(slave._string_vrs)]
    base = {name: slave._store[slave.vr_of(name)] for name in names}
    if set(names) == {"dynamics_form", "delay_source"}:
        return [dict(base, dynamics_form=f, delay_source=s) for f in DYNAMICS_FORMS for s in DELAY_SOURCES]
    return [base]


class _History:
    """The plant's delay history during a trace: look-ups become ``adc_locate`` calls."""

    def __init__(self, tracer, size):
        self.tracer, self.size = tracer, size

    def locate(self, t):
        node = self.tracer.node("locate", (_arg(t),))
        p = tuple(self.tracer.node("lp", (node.id, ("k", float(j)))) for j in range(self.size))
        q = tuple(self.tracer.node("lq", (node.id, ("k", float(j)))) for j in range(self.size))
        return p, q, self.tracer.node("lf", (node.id,))

    def push(self, value):
        pass


class _Variant:
    def __init__(self, index, strings):
        self.index, self.strings = index, strings
        self.kernels = []


def _outputs_sum(slave):
    """``ADC_OUTPUTS_SUM(r)``: the sum of the outputs ``r[vr]`` (ADC_OUTPUT_VRS, in order), written
    out for the runtime's finite check of the outputs (adc_refresh_outputs): an add per output,
    without the loop over the table."""
    return "#define ADC_OUTPUTS_SUM(r) (0.0" + "".join(f" + (r)[{vr}]" for vr in _output_vrs(slave)) + ")"


def _output_vrs(slave):
    """The outputs' value references, in order (ADC_CAUSALITY 2: neither parameters nor inputs)."""
    fixed = set(slave._vr_by_name[p] for p in (*slave._parameter_names, *slave._input_names))
    return [vr for vr in range(len(slave._store)) if vr not in fixed]


def generate_model(slave_cls, identifier, family=None):
    """Trace ``slave_cls`` (an :class:`fmu_shell.AdcosimSlave`) into a :class:`GeneratedModel`.

    Raises
    ------
    TraceError
        If the core does something that cannot be written as C (the message says what).
    """
    probe = slave_cls(instance_name="adcosim-generator")
    family = family or ("plant" if hasattr(probe, "plant") else "delay" if hasattr(probe, "bank") else "law")
    variants = []
    lines = []
    nstate = 0
    nconst = 0
    nmemo = 0
    count = 0
    for index, strings in enumerate(_string_variants(probe)):
        text, ns, nc, nm, kernels = _trace_variant(slave_cls, family, index, strings, count)
        count += kernels
        lines.append(text)
        nstate, nconst, nmemo = max(nstate, ns), max(nconst, nc), max(nmemo, nm)
        variants.append(strings)
    header = _tables(probe, identifier, family, variants, count)
    config = "\n".join([
        "/* Generated by adcosim: the sizes of this model's instance. */",
        "#ifndef ADCOSIM_CONFIG_H", "#define ADCOSIM_CONFIG_H",
        f"#define ADC_NSTATE {max(1, nstate)}", f"#define ADC_NCONST {max(1, nconst)}",
        f"#define ADC_NMEMO {max(1, nmemo)}",
        f"#define ADC_PLANT {1 if family == 'plant' else 0}", f"#define ADC_DELAY {1 if family == 'delay' else 0}",
        f"#define ADC_NLINES {max(1, len(probe._input_names)) if family == 'delay' else 1}",
        _outputs_sum(probe), "#endif", ""])
    return GeneratedModel(identifier, family, header + "\n".join(lines), variants, config)


def _fresh(slave_cls, tracer, strings):
    slave = slave_cls(instance_name="adcosim-generator")
    store = slave._store
    for vr in range(len(store)):
        if vr in slave._real_vrs and vr not in slave._output_vrs:
            store[vr] = tracer.input(f"m->r[{vr}]")
    for name, value in strings.items():
        store[slave.vr_of(name)] = value
    slave._t_base = tracer.input("m->t_base")
    return slave


def _trace_variant(slave_cls, family, index, strings, first):
    """C of one String variant: its build function and, per way through the build that
    succeeds (e.g. ``c_rho1 == 0`` drops a bound), one pair of kernels, numbered from ``first``."""
    tracer = Tracer()
    with patched(_core_modules()):
        slave = _fresh(slave_cls, tracer, strings)
        built = {}

        def build():
            slave._build(slave.parameter_values())
            core = slave.plant if family == "plant" else getattr(slave, "law", None) or _core_of(slave)
            built[tuple(outcome for _, outcome in tracer.taken)] = core
            return {}

        tracer.phase = "init"
        init_tree = trace_paths(tracer, build, _BUILD_ERRORS)
        successes = _successes(init_tree, ())
        if not successes:
            raise TraceError(f"no way through the parameter checks of {slave_cls.__name__}")
        tracer.phase = "kernel"
        kernels = []
        for number, (path, leaf) in enumerate(successes):
            core = built[path]
            _attach(slave, family, core)
            initial, extra, nstate, outputs, step = _kernels(slave, family, core, tracer)
            out_tree = trace_paths(tracer, outputs, _STEP_ERRORS)
            step_tree = trace_paths(tracer, step, _STEP_ERRORS)
            kernels.append((leaf, first + number, initial, extra, out_tree, step_tree))
    text = []
    slots_of = {}
    nmemo = 0
    for leaf, variant, initial, extra, out_tree, step_tree in kernels:
        consts = {}

        def resolve_kernel(nid, consts=consts):
            op, args = tracer.nodes[nid]
            if op == "in":
                return args[0]
            if tracer.phase_of[nid] == "init":
                if nid not in consts:
                    consts[nid] = len(consts)
                return f"m->c[{consts[nid]}]"
            return None

        kept = _shared_calls(tracer, out_tree, step_tree, resolve_kernel)
        nmemo = max(nmemo, len(kept))
        kernel = Emitter(tracer, resolve_kernel, kept, "put")
        text += [f"static int adc_outputs_{variant}(Instance *m, double t) {{", "    (void)t;"]
        text += kernel.tree(out_tree, lambda leaf: list(leaf.results.items())) + ["}", ""]
        args = "double t, double k" if family == "plant" else "double t, double h"
        text += [f"static int adc_step_{variant}(Instance *m, {args}) {{", "    (void)m; (void)t; (void)"
                 + args.split()[-1] + ";"]
        kernel = Emitter(tracer, resolve_kernel, kept, "get")
        text += kernel.tree(step_tree, lambda leaf: list(leaf.results.items())) + ["}", ""]
        leaf.results = {}
        slots_of[id(leaf)] = (variant, consts, initial, extra)

    def init_results(leaf):
        variant, consts, initial, extra = slots_of[id(leaf)]
        pairs = [("m->variant", variant)]
        pairs += [(f"m->c[{slot}]", _sym(tracer, nid)) for nid, slot in consts.items()]
        pairs += [(f"m->st[{j}]", v) for j, v in enumerate(initial)]
        pairs += list(extra.items())
        return pairs

    build = Emitter(tracer, lambda nid: tracer.nodes[nid][1][0] if tracer.nodes[nid][0] == "in" else None)
    body = build.tree(init_tree, init_results)
    text = [f"static int adc_build_{index}(Instance *m) {{"] + body + ["}", ""] + text
    nstate = max(len(k[2]) for k in kernels)
    nconst = max(len(slots_of[id(k[0])][1]) for k in kernels)
    return "\n".join(text), nstate, nconst, nmemo, len(kernels)


def _tree_nodes(tracer, tree) -> set[int]:
    """Every node the C of ``tree`` may compute: its conditions, results and error values and
    what they are computed from."""
    roots, stack = [], [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, Branch):
            roots.append(node.condition)
            stack += [node.yes, node.no]
        elif node.error is not None:
            roots += [int(part) for part in MARKER.split(node.error)[1::2]]
        else:
            roots += [v.id for v in (node.results or {}).values() if hasattr(v, "id")]
    seen: set[int] = set()
    while roots:
        nid = roots.pop()
        if nid in seen:
            continue
        seen.add(nid)
        op, args = tracer.nodes[nid]
        roots += [args[0]] if op in ("lp", "lq", "lf") else [a for a in args if isinstance(a, int)]
    return seen


def _shared_calls(tracer, out_tree, step_tree, resolve) -> dict[int, int]:
    """Node id -> memo slot of the libm calls both the outputs and the step compute (not the
    build's constants): the step takes them from the outputs at its point (:class:`.emit.Emitter`)."""
    shared = _tree_nodes(tracer, out_tree) & _tree_nodes(tracer, step_tree)
    calls = sorted(n for n in shared if tracer.nodes[n][0] in LIBM_OPS and resolve(n) is None)
    return {nid: slot for slot, nid in enumerate(calls)}


def _core_of(slave):
    for name in ("reference", "deadzone", "bank"):
        if getattr(slave, name, None) is not None:
            return getattr(slave, name)
    return None


def _attach(slave, family, core):
    """Make ``core`` (built on one way through the checks) the slave's core again."""
    if family == "plant":
        slave.plant = core
        return
    for name in ("law", "reference", "deadzone", "bank"):
        if hasattr(slave, name) and getattr(slave, name) is not None:
            setattr(slave, name, core)
            return


def _successes(tree, path):
    """``[(decisions, leaf)]`` of the leaves that end without an error."""
    if isinstance(tree, Leaf):
        return [] if tree.error is not None else [(path, tree)]
    return _successes(tree.yes, path + (True,)) + _successes(tree.no, path + (False,))


def _kernels(slave, family, core, tracer):
    """``(initial state, other build results, state size, outputs(), step())`` of a built core."""
    if family == "plant":
        plant = core
        initial = list(plant.state)
        interface = plant.trace_interface()
        extra = {"m->p.window": interface["window"], "m->p.max_step": interface["max_step"],
                 "m->p.internal": 0.0 if interface["external"] else 1.0}
        nstate = len(initial)
        external = interface["external"]

        def set_plant_state():
            plant.state = tuple(tracer.input(f"m->st[{j}]") for j in range(nstate))

        def outputs():
            set_plant_state()
            return dict(zip((f"m->r[{vr}]" for vr in slave._output_vr_list), slave._outputs(tracer.input("t"))))

        def step():
            set_plant_state()
            plant.trace_one_substep(tracer.input("m->p.hs"))
            plant.h = tracer.input("m->p.h")
            plant.steps = tracer.input("k")
            plant.t0 = tracer.input("m->p.t0")
            plant.history = None if external else _History(tracer, nstate)
            slave._step(tracer.input("t"), 1.0)
            return {f"m->st[{j}]": v for j, v in enumerate(plant.state)}

        return initial, extra, nstate, outputs, step
    if family == "delay":
        interface = core.trace_interface()
        extra = {}
        for i, (max_delay, initial_value) in enumerate(zip(interface["max_delays"], interface["initials"])):
            extra[f"m->d.max_delay[{i}]"] = max_delay
            extra[f"m->d.has_initial[{i}]"] = 0.0 if initial_value is None else 1.0
            extra[f"m->d.initial[{i}]"] = 0.0 if initial_value is None else initial_value

        def taus():
            t = tracer.input("t")
            return {f"m->d.tau[{i}]": tau(t) for i, tau in enumerate(interface["taus"])}

        return [], extra, 0, taus, lambda: {}
    shape = slave._core_state()
    initial = _flatten(shape, [])
    nstate = len(initial)

    def set_state():
        if shape is not None:
            slave._set_core_state(_rebuild(shape, iter([tracer.input(f"m->st[{j}]") for j in range(nstate)])))
        forget = getattr(core, "forget_cache", None)  # a core that caches per input vector
        if forget is not None:
            forget()

    def outputs():
        set_state()
        values = slave._outputs(tracer.input("t"))
        return dict(zip((f"m->r[{vr}]" for vr in slave._output_vr_list), values))

    def step():
        set_state()
        slave._step(tracer.input("t"), tracer.input("h"))
        return {f"m->st[{j}]": v for j, v in enumerate(_flatten(slave._core_state(), []))}

    return initial, {}, nstate, outputs, step


def _sym(tracer, nid):
    return Sym(tracer, nid)


def _leaves(tree):
    if isinstance(tree, Leaf):
        return [tree]
    return _leaves(tree.yes) + _leaves(tree.no)


def _tables(slave, identifier, family, variants, count):
    """The C tables of the variables (type, causality, start value) and the variants."""
    n = len(slave._store)
    types, causes, access, reals, ints, strings = [], [], [], [], [], []
    params = set(slave._vr_by_name[p] for p in slave._parameter_names)
    inputs = set(slave._vr_by_name[p] for p in slave._input_names)
    for vr in range(n):
        value = slave._store[vr]
        kind = "'R'" if vr in slave._real_vrs else ("'I'" if vr in slave._integer_vrs else "'S'")
        types.append(kind)
        cause = 0 if vr in params else (1 if vr in inputs else 2)
        causes.append(str(cause))
        access.append(str(1 << (3 * ("'R'", "'I'", "'S'").index(kind) + cause)))  # ADC_ACCESS_BIT(type, causality)
        reals.append(c_double(value) if vr in slave._real_vrs else "0.0")
        ints.append(str(int(value)) if vr in slave._integer_vrs else "0")
        strings.append(c_string(value) if vr in slave._string_vrs else "NULL")
    names = [slave.vars[vr].name for vr in range(n)]
    string_vrs = sorted(slave._string_vrs)
    real_inputs = sorted(vr for vr in inputs if vr in slave._real_vrs)
    outputs = _output_vrs(slave)  # ADC_CAUSALITY 2, in order
    lines = [
        "/* Generated by adcosim (orchestration/standalone/generate.py) from the Python model; do not edit. */",
        f"/* Model {c_string(identifier)[1:-1].replace('*', '#')}: family {family}, {len(variants)} variant(s). */",
        "#include \"adcosim_model.h\"",
        "",
        f"const char *const ADC_MODEL_IDENTIFIER = {c_string(identifier)};",
        f"const int ADC_NVR = {n};",
        f"const char ADC_TYPE[{n}] = {{{', '.join(types)}}};",
        f"const signed char ADC_CAUSALITY[{n}] = {{{', '.join(causes)}}};",
        f"const unsigned short ADC_ACCESS[{n}] = {{{', '.join(access)}}};",
        f"const double ADC_REAL_START[{n}] = {{{', '.join(reals)}}};",
        f"const int ADC_INT_START[{n}] = {{{', '.join(ints)}}};",
        f"const char *const ADC_STRING_START[{n}] = {{{', '.join(strings)}}};",
        f"const char *const ADC_NAME[{n}] = {{{', '.join(c_string(x) for x in names)}}};",
        f"const int ADC_NSTRINGS = {len(string_vrs)};",
        f"const int ADC_STRING_VRS[{max(1, len(string_vrs))}] = {{{', '.join(map(str, string_vrs)) or '0'}}};",
        f"const int ADC_NVARIANTS = {len(variants)};",
        f"const int ADC_NKERNELS = {count};",
        f"const int ADC_NINPUTS = {len(real_inputs)};",
        f"const int ADC_INPUT_VRS[{max(1, len(real_inputs))}] = {{{', '.join(map(str, real_inputs)) or '0'}}};",
        f"const int ADC_NOUTPUTS = {len(outputs)};",
        f"const int ADC_OUTPUT_VRS[{max(1, len(outputs))}] = {{{', '.join(map(str, outputs)) or '0'}}};",
        "const char *const ADC_VARIANT_STRINGS[] = {"
        + ", ".join(c_string(v[slave.vars[vr].name]) for v in variants for vr in string_vrs) + (" NULL" if not string_vrs else "") + "};",
        "",
    ]
    for k in range(len(variants)):
        lines += [f"static int adc_build_{k}(Instance *m);"]
    for k in range(count):
        lines += [f"static int adc_outputs_{k}(Instance *m, double t);",
                  f"static int adc_step_{k}(Instance *m, double t, double {'k' if family == 'plant' else 'h'});"]
    lines += [
        f"const AdcBuild ADC_BUILD[] = {{{', '.join(f'adc_build_{k}' for k in range(len(variants)))}}};",
        f"const AdcOutputs ADC_OUTPUTS[] = {{{', '.join(f'adc_outputs_{k}' for k in range(count))}}};",
        f"const AdcStep ADC_STEP[] = {{{', '.join(f'adc_step_{k}' for k in range(count))}}};",
        "",
    ]
    return "\n".join(lines) + "\n"
