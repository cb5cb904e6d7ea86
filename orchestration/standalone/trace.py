"""Tracing the Python core into straight-line C: the standalone FMUs' generator (its front end).

The C of a standalone FMU is not written by hand: the Python core's own functions are run
with :class:`Sym` values in place of floats, and every floating-point operation they do is
recorded, in the order Python does it, into one graph of operations (value-numbered: one node
per distinct operation). A Python ``if`` on a traced value asks :class:`Tracer` for a
decision; :func:`trace_paths` runs the function once per path (depth first, both outcomes of
every decision) and the paths form a tree of decisions whose leaves are either results
(``{destination: value}``) or a raised error (its message, with the traced values in it as
markers). :mod:`orchestration.standalone.emit` writes that tree as C.

What keeps the two builds equal (IEEE semantics, same operations in the same order):

- ``+ - * /``, unary ``-``, ``abs`` and ``**`` (``pow(x, y)`` with ``y`` a double, as CPython's
  float power) are recorded as they are written; constants stay as Python computed them
  (an operation of two plain floats is done by Python itself, exactly as C would);
- ``math.sin`` & co. go to the same C library functions CPython calls (libm);
- ``float(x)`` keeps a traced value (the core's modules see :class:`traced_float`);
- ``min``/``max`` of traced values become selections with CPython's rule (the first of the
  largest: ``item > best`` replaces it), so they add no branch;
- anything that would turn a traced value into a Python number (``int()``, ``round``,
  ``math.floor``, ``math.fsum``, hashing into a dict by value…) raises :class:`TraceError`:
  a kernel that needs it cannot be generated, and the build says so, rather than baking a
  value into the C.

Standard library only; nothing here evaluates user text (the expressions the core compiled
are traced as the closures the core runs).
"""

import builtins
import contextlib
import math
import re
import warnings

from fmu_src import expressions

__all__ = ["Sym", "Tracer", "TraceError", "trace_paths", "traced_math"]


class TraceError(RuntimeError):
    """The Python core did something the generator cannot reproduce in C."""


class Tracer:
    """The graph of recorded operations and the decisions of the path being traced.

    ``nodes[i]`` is ``(op, args)`` with ``args`` a tuple of node ids (int) or constants
    (``("k", float)``); ``inputs[name]`` is the node of a named input.
    """

    def __init__(self):
        _SYMS.clear()
        self.nodes = []
        self.table = {}
        self.inputs = {}
        self.decisions = []   # forced outcomes of the current path
        self.taken = []       # (condition node, outcome) in the order asked
        self.phase = "init"
        self.phase_of = []

    def node(self, op, args):
        key = (op, args)
        found = self.table.get(key)
        if found is None:
            found = len(self.nodes)
            self.nodes.append(key)
            self.phase_of.append(self.phase)
            self.table[key] = found
        return Sym(self, found)

    def input(self, name):
        """The node of the named input (a C expression, e.g. ``r[3]``)."""
        if name not in self.inputs:
            self.inputs[name] = self.node("in", (name,)).id
        return Sym(self, self.inputs[name])

    def decide(self, condition):
        position = len(self.taken)
        outcome = self.decisions[position] if position < len(self.decisions) else True
        self.taken.append((condition.id, outcome))
        return outcome


_ACTIVE = []


def _arg(value):
    if isinstance(value, Sym):
        return value.id
    if isinstance(value, bool):
        raise TraceError("a bool in arithmetic")
    if isinstance(value, (int, float)):
        return ("k", float(value))
    raise TraceError(f"cannot trace an operation on {type(value).__name__}")


def _op(name, *values):
    tracer = next(v.tracer for v in values if isinstance(v, Sym))
    return tracer.node(name, tuple(_arg(v) for v in values))


def _untraceable(name):
    def method(self, *args):
        raise TraceError(f"{name} of a traced value (it would become a constant in C)")
    return method


class Sym(float):
    """A traced double: a node of a :class:`Tracer`'s graph (its float value is NaN, never used)."""

    __slots__ = ("tracer", "id")

    def __new__(cls, tracer, node_id):
        self = float.__new__(cls, math.nan)
        self.tracer = tracer
        self.id = node_id
        _SYMS[node_id] = self
        return self

    # the binary operators (+ - * / ** % and the comparisons) are set below the class, from _BINARY
    def __neg__(self): return _op("neg", self)
    def __pos__(self): return self
    def __abs__(self): return _op("fabs", self)
    __hash__ = object.__hash__

    def __bool__(self):
        op = self.tracer.nodes[self.id][0]
        if op not in ("lt", "le", "gt", "ge", "eq", "ne", "not"):
            return bool(_op("ne", self, 0.0))
        return self.tracer.decide(self)

    def __float__(self):
        return self

    def __repr__(self):
        return f"_adcsym_{self.id}_"

    __str__ = __repr__

    def __format__(self, spec):
        return repr(self)

    def __deepcopy__(self, memo):
        return self

    def __copy__(self):
        return self

    __int__ = _untraceable("int()")
    __index__ = _untraceable("int()")
    __trunc__ = _untraceable("trunc()")
    __floor__ = _untraceable("floor()")
    __ceil__ = _untraceable("ceil()")
    __round__ = _untraceable("round()")
    __floordiv__ = _untraceable("//")
    __rfloordiv__ = _untraceable("//")
    __divmod__ = _untraceable("divmod()")


def _binary(name, reflected):
    if reflected:
        return lambda self, o, mod=None: _op(name, o, self)
    return lambda self, o, mod=None: _op(name, self, o)


# Python's operator -> the traced operation; the arithmetic ones have a reflected form (__radd__ ...)
_BINARY = {"add": "add", "sub": "sub", "mul": "mul", "truediv": "div", "pow": "pow", "mod": "pymod"}
for _method, _name in _BINARY.items():
    setattr(Sym, f"__{_method}__", _binary(_name, False))
    setattr(Sym, f"__r{_method}__", _binary(_name, True))
for _name in ("lt", "le", "gt", "ge", "eq", "ne"):
    setattr(Sym, f"__{_name}__", _binary(_name, False))


def select(condition, yes, no):
    """``yes if condition else no`` with no branch (C's ``?:``)."""
    return _op("select", condition, yes, no)


_UNARY = ("sin", "cos", "tan", "atan", "tanh", "exp", "log", "sqrt", "fabs", "asin", "acos", "sinh", "cosh")

LIBM_OPS = tuple(n for n in _UNARY if n not in ("sqrt", "fabs")) + ("pow", "atan2", "hypot")
"""The traced operations that are calls of libm functions (not one instruction, as ``sqrt`` and
``fabs`` are): what a step may take from the outputs computed at its point (:mod:`.emit`)."""


class _TracedMath:
    """``math`` for traced code: the C library's functions on traced values, ``math`` otherwise."""

    def __getattr__(self, name):
        real = getattr(math, name)
        if name in _UNARY:
            def unary(x, _real=real, _name=name):
                return _op(_name, x) if isinstance(x, Sym) else _real(x)
            return unary
        if name in ("pow", "copysign", "atan2", "hypot"):
            def binary(x, y, _real=real, _name=name):
                return _op(_name, x, y) if isinstance(x, Sym) or isinstance(y, Sym) else _real(x, y)
            return binary
        if name == "isfinite":
            return lambda x: _op("isfinite", x) if isinstance(x, Sym) else math.isfinite(x)
        if name == "ulp":
            return lambda x: _op("ulp", x) if isinstance(x, Sym) else math.ulp(x)
        if name == "isnan":
            return lambda x: _op("ne", x, x) if isinstance(x, Sym) else math.isnan(x)
        if callable(real):
            def guarded(*args, _real=real, _name=name):
                if any(isinstance(a, Sym) for a in args):
                    raise TraceError(f"math.{_name} of a traced value")
                return _real(*args)
            return guarded
        return real


traced_math = _TracedMath()


def _select_extreme(greater):
    real = builtins.max if greater else builtins.min

    def extreme(*args, **kwargs):
        items = list(args[0]) if len(args) == 1 else list(args)
        if kwargs or not any(isinstance(v, Sym) for v in items):
            return real(*args, **kwargs)
        best = items[0]
        for item in items[1:]:
            better = (item > best) if greater else (item < best)
            best = select(better, item, best) if isinstance(better, Sym) else (item if better else best)
        return best

    return extreme


class _FloatType(type):
    def __instancecheck__(cls, obj):
        return isinstance(obj, builtins.float)

    def __subclasscheck__(cls, sub):
        return issubclass(sub, builtins.float)


class traced_float(metaclass=_FloatType):
    """``float`` for traced code: a traced value stays itself (``float(x)`` of a float
    subclass would be a plain float of its value), anything else is ``float(x)``."""

    def __new__(cls, value=0.0):
        return value if isinstance(value, Sym) else builtins.float(value)


traced_max = _select_extreme(True)
traced_min = _select_extreme(False)


@contextlib.contextmanager
def patched(modules):
    """Within: ``math``, ``max``, ``min`` of ``modules`` are the traced versions; the expression
    compiler's function table too (the closures it builds call them)."""
    saved = []
    for module in modules:
        for name, value in (("math", traced_math), ("max", traced_max), ("min", traced_min),
                            ("float", traced_float)):
            saved.append((module, name, module.__dict__.get(name, _MISSING)))
            setattr(module, name, value)
    constants = expressions.CONSTANTS
    expressions.CONSTANTS = _TracedConstants(constants)
    table = dict(expressions.FUNCTIONS)
    ops = dict(expressions._OPS)
    special = {"abs": abs, "min": traced_min, "max": traced_max}
    for name in list(expressions.FUNCTIONS):
        expressions.FUNCTIONS[name] = special[name] if name in special else getattr(traced_math, name)
    expressions._OPS["pow"] = traced_math.pow
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # __float__ returning a Sym
            yield
    finally:
        for module, name, value in reversed(saved):
            if value is _MISSING:
                delattr(module, name)
            else:
                setattr(module, name, value)
        expressions.CONSTANTS = constants
        expressions.FUNCTIONS.clear()
        expressions.FUNCTIONS.update(table)
        expressions._OPS.clear()
        expressions._OPS.update(ops)


_MISSING = object()
MARKER = re.compile(r"_adcsym_(\d+)_")
"""How a traced value prints (``repr``, ``str``, f-strings): in messages, and in the text of
an expression the core writes from a parameter (the 2-DOF controller's bound
``c_rho1*(...)``), where :class:`_TracedConstants` reads it back as that traced value."""

_SYMS = {}


class _TracedConstants(dict):
    """The expression compiler's named constants, plus the printed names of traced values."""

    def __contains__(self, name):
        return super().__contains__(name) or MARKER.fullmatch(name) is not None and int(name[8:-1]) in _SYMS

    def __getitem__(self, name):
        if super().__contains__(name):
            return super().__getitem__(name)
        return _SYMS[int(name[8:-1])]


class Leaf:
    """The end of one path: ``results`` (destination -> value) or ``error`` (a message)."""

    def __init__(self, results=None, error=None, status="error"):
        self.results = results
        self.error = error
        self.status = status


class Branch:
    """A decision: ``condition`` (node id) and the subtrees for True and False."""

    def __init__(self, condition, yes, no):
        self.condition = condition
        self.yes = yes
        self.no = no


MAX_PATHS = 4096


def trace_paths(tracer, run, errors=()):
    """The decision tree of ``run()`` (which returns ``{destination: value}``).

    ``errors`` maps exception classes to a status (``"discard"``/``"error"``): such an
    exception ends its path as a :class:`Leaf` with its message; any other propagates.
    """
    paths = []
    pending = [[]]
    while pending:
        decisions = pending.pop()
        tracer.decisions = decisions
        tracer.taken = []
        try:
            leaf = Leaf(results=run())
        except tuple(errors) as exc:
            status = next(s for cls, s in errors.items() if isinstance(exc, cls))
            leaf = Leaf(error=str(exc), status=status)
        taken = list(tracer.taken)
        for position in range(len(decisions), len(taken)):
            pending.append([outcome for _, outcome in taken[:position]] + [False])
        paths.append((taken, leaf))
        if len(paths) > MAX_PATHS:
            raise TraceError(f"more than {MAX_PATHS} paths through the kernel")
    return _tree(paths, 0)


def _tree(paths, depth):
    ends = [leaf for taken, leaf in paths if len(taken) == depth]
    if ends:
        if len(paths) != 1:
            raise TraceError("a path ended where another one decided: the kernel is not deterministic")
        return ends[0]
    condition = paths[0][0][depth][0]
    yes = [p for p in paths if p[0][depth][1]]
    no = [p for p in paths if not p[0][depth][1]]
    if any(p[0][depth][0] != condition for p in paths):
        raise TraceError("paths with the same decisions asked different questions")
    return Branch(condition, _tree(yes, depth + 1), _tree(no, depth + 1))
