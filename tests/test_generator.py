"""The generator on its own: random user expressions traced into C, compiled with the
standalone flags, called through ctypes on random inputs, against the Python evaluator.

This is the test that fails the moment the C the generator writes and the Python it traces
disagree on the expression grammar (every operator and function, constants, nesting, exact
derivatives with their ``sign`` and ``min``/``max`` picks): bit for bit wherever Python
returns a number (where Python raises — ``log(-1)``, ``1/0``, an overflow — C returns NaN or
an infinity, and the case is skipped: the core turns those into an error or a discard).
"""

import ctypes
import math
import random
import re
import struct
import subprocess
from pathlib import Path

import pytest

from fmu_src import expressions
from fmu_src.expressions import Expression
from orchestration.standalone.emit import Emitter
from orchestration.packaging.toolchain import IEEE_FLAGS, ToolchainError, compiler_for
from orchestration.standalone.trace import TraceError, Tracer, patched, trace_paths, traced_math

VARIABLES = ("a", "b", "c")
UNARY = ("sin", "cos", "tan", "atan", "tanh", "exp", "log", "sqrt", "abs")


def _expression(rng, depth):
    if depth == 0 or rng.random() < 0.2:
        roll = rng.random()
        if roll < 0.5:
            return rng.choice(VARIABLES)
        if roll < 0.7:
            return repr(rng.choice([0.5, 2, 3, 0.1, 1e-3, 7.25, 1]))
        return repr(round(rng.uniform(-5, 5), rng.randint(0, 17)))
    roll = rng.random()
    if roll < 0.45:
        op = rng.choice(["+", "-", "*", "/", "**", "+", "*"])
        right = _expression(rng, depth - 1) if op != "**" else rng.choice(["2", "3", "0.5", "b", "-1"])
        return f"({_expression(rng, depth - 1)} {op} {right})"
    if roll < 0.55:
        return f"-{_expression(rng, depth - 1)}"
    if roll < 0.9:
        return f"{rng.choice(UNARY)}({_expression(rng, depth - 1)})"
    args = ", ".join(_expression(rng, depth - 1) for _ in range(rng.randint(2, 3)))
    return f"{rng.choice(['min', 'max'])}({args})"


def _c_function(index, expression):
    """The C of ``expression.at`` traced: ``int e<index>(const double *x, double *out)``."""
    tracer = Tracer()
    inputs = [tracer.input(f"x[{i}]") for i in range(len(VARIABLES))]
    tree = trace_paths(tracer, lambda: {"*out": expression.at(inputs)})
    emitter = Emitter(tracer, lambda nid: tracer.nodes[nid][1][0] if tracer.nodes[nid][0] == "in" else None)
    lines = emitter.tree(tree, lambda leaf: list(leaf.results.items()))
    return "\n".join([f"int e{index}(const double *x, double *out) {{", *lines, "}"])


def _same_function():
    """adc_same as the standalone header defines it (what a call reusing an earlier one tests)."""
    header = (Path(__file__).resolve().parent.parent / "orchestration" / "standalone" / "c" / "adcosim_model.h").read_text()
    return re.search(r"static inline int adc_same\(.*?\n}\n", header, re.S).group(0)


PRELUDE = ["#include <math.h>", "#include <string.h>", "enum { ADC_OK = 0 };", _same_function()]


def _bits(value):
    return "nan" if value != value else struct.pack("<d", value)


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    try:
        compiler = compiler_for("linux64")
    except ToolchainError as exc:
        pytest.skip(f"needs a C compiler: {exc}")
    rng = random.Random(16)
    texts, functions = [], []
    with patched([expressions]):
        for _ in range(300):
            text = _expression(rng, rng.randint(1, 4))
            try:
                expression = Expression(text, VARIABLES)
            except ValueError:
                continue
            derivative = expression.time_derivative({"a": "b", "b": "c"})
            for compiled in (expression, derivative):
                try:
                    functions.append(_c_function(len(texts), compiled))
                except (ValueError, ZeroDivisionError, OverflowError):
                    continue  # a constant part that Python refuses (log(-1)): the core refuses it too
                texts.append(compiled)
    source = "\n".join([*PRELUDE, *functions, ""])
    folder = tmp_path_factory.mktemp("expressions")
    (folder / "e.c").write_text(source)
    subprocess.run([*compiler, *IEEE_FLAGS, "-shared", "-fPIC", "-o", str(folder / "e.so"),
                    str(folder / "e.c"), "-lm"], check=True)
    library = ctypes.CDLL(str(folder / "e.so"))
    compiled = [Expression(e.text, VARIABLES, tree=e.tree) for e in texts]  # fresh: plain math
    return compiled, library


def test_random_expressions_and_their_derivatives_are_the_same_in_c(cases):
    expressions, library = cases
    rng = random.Random(1)
    values = (ctypes.c_double * 3)()
    out = ctypes.c_double()
    compared = 0
    for index, expression in enumerate(expressions):
        function = getattr(library, f"e{index}")
        for _ in range(40):
            x = [rng.choice([rng.uniform(-3, 3), rng.uniform(-50, 50), rng.uniform(0, 1e-3), 0.0, -0.0, 1.0])
                 for _ in VARIABLES]
            try:
                expected = expression.at(x)
            except (ValueError, ZeroDivisionError, OverflowError):
                continue
            values[:] = x
            function(values, ctypes.byref(out))
            assert _bits(out.value) == _bits(expected), (expression.text, x, out.value, expected)
            compared += 1
    assert compared > 10000


def test_a_call_whose_arguments_are_an_earlier_calls_at_run_time_takes_its_result(tmp_path):
    """Two calls of one libm function on the same expression of other inputs (a channel's
    ``pow(c_rho1*|qd|², 2)`` and the next one's with ``c_rho2``): the second takes the first's
    result when its arguments are the same bit for bit, else calls libm; bare inputs
    (``sin(a)``, ``sin(c)``) are no such pair. Bit for bit the Python value either way."""
    try:
        compiler = compiler_for("linux64")
    except ToolchainError as exc:
        pytest.skip(f"needs a C compiler: {exc}")
    text = "(a*(b + 1))**2 + 3*(c*(b + 1))**2 + sin(a) - sin(c) + cos(b*(a - 1)) * cos(b*(c - 1))"
    with patched([expressions]):
        function = _c_function(0, Expression(text, VARIABLES))
    assert function.count("adc_same(") == 2 and "? v" in function  # the second pow and the second cos
    assert not re.search(r"const double (v\d+) = [^;]*\b\1\b", function.split("{", 1)[1].replace("const double v", "\nconst double v"))
    (tmp_path / "e.c").write_text("\n".join([*PRELUDE, function, ""]))
    subprocess.run([*compiler, *IEEE_FLAGS, "-Wall", "-Werror", "-shared", "-fPIC", "-o", str(tmp_path / "e.so"),
                    str(tmp_path / "e.c"), "-lm"], check=True)
    e0 = ctypes.CDLL(str(tmp_path / "e.so")).e0
    plain, values, out = Expression(text, VARIABLES), (ctypes.c_double * 3)(), ctypes.c_double()
    for x in ([0.7, 1.3, 0.7], [0.7, 1.3, -0.7], [0.0, 2.0, -0.0], [1.5, -1.0, 2.5], [0.3, 0.1, 0.30000000000000004]):
        values[:] = x
        assert e0(values, ctypes.byref(out)) == 0
        assert _bits(out.value) == _bits(plain.at(x)), x


def test_a_value_the_c_cannot_keep_is_refused():
    tracer = Tracer()
    x = tracer.input("x[0]")
    for convert in (int, round, math.floor, lambda v: v // 2, traced_math.floor, traced_math.fsum):
        with pytest.raises(TraceError):
            convert(x) if convert is not traced_math.fsum else convert([x, 1.0])


def test_the_generator_reads_the_cores_only_through_their_public_trace_interface():
    """``orchestration/standalone/generate.py`` reads a plant, a delay bank and a law through
    ``trace_interface()``, ``trace_one_substep()`` and ``forget_cache()`` (documented on the
    cores), never a private attribute of theirs, and patches none: a new core of a family needs
    no change in the generator. The values are the cores' own."""
    import re
    from pathlib import Path

    from fmu_src.general import GeneralAdaptiveLaw
    from fmu_src.plant import ManipulatorParams, ManipulatorPlant
    from fmu_src.stepping import SteppedPlant
    from fmu_src.transport_delay import TransportDelayBank, TransportDelayParams

    source = (Path(__file__).resolve().parents[1] / "orchestration" / "standalone" / "generate.py").read_text()
    assert not re.findall(r"\b(?:plant|core|bank|law|interface)\._\w+", source)
    assert all(hasattr(cls, name) for cls, name in ((SteppedPlant, "trace_interface"), (SteppedPlant, "trace_one_substep"),
                                                    (TransportDelayBank, "trace_interface"),
                                                    (GeneralAdaptiveLaw, "forget_cache")))
    params = ManipulatorParams()
    assert ManipulatorPlant(params).trace_interface() == {
        "window": max(params.tau1.max_delay, params.tau2.max_delay), "max_step": params.max_step, "external": False}
    bank = TransportDelayBank(TransportDelayParams().validate())
    interface = bank.trace_interface()
    assert interface["max_delays"] == tuple(c.max_delay for c in bank.params.channels)
    assert interface["initials"] == bank.initials and interface["taus"] == bank.taus
