"""Writing a traced decision tree (:mod:`orchestration.standalone.trace`) as a C function.

Every node becomes one ``const double vN = …;`` (or ``int`` for a comparison), defined once
per scope, just before its first use; a decision becomes ``if (vN) { … } else { … }``; a
leaf assigns its results (all values are computed before the first assignment, so a result
may overwrite an input of the same kernel) or reports its error through ``adc_fail`` with the
message's traced values printed at run time. Constants are written with ``repr`` (the
shortest decimal that reads back as the same double; C compilers round decimal literals
correctly), so the C sees the same doubles Python computed.
"""

import math

from .trace import LIBM_OPS, MARKER, Branch, Leaf

_INFIX = {"add": "+", "sub": "-", "mul": "*", "div": "/", "lt": "<", "le": "<=", "gt": ">", "ge": ">=",
          "eq": "==", "ne": "!="}
_INT_OPS = ("lt", "le", "gt", "ge", "eq", "ne", "isfinite")
_CALLS = {"pow": "pow", "pymod": "adc_pymod", "copysign": "copysign", "atan2": "atan2", "hypot": "hypot"}
# every operation's C expression, its operands as {0}, {1}, {2}; an unlisted one is a one-argument C function
_EXPRESSIONS = {**{op: "{0} " + c + " {1}" for op, c in _INFIX.items()},
                **{op: c + "({0}, {1})" for op, c in _CALLS.items()},
                "neg": "-{0}", "select": "{0} ? {1} : {2}", "ulp": "adc_ulp({0})", "isfinite": "isfinite({0}) != 0"}


def c_double(value):
    """A C literal of the double ``value`` (exact)."""
    value = float(value)
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    text = repr(value)
    return f"({text})" if text.startswith("-") else text


SAFE_CHARACTERS = frozenset(b"abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 !#%&'()*+,-./:;<=>[]^_{|}~")
"""Bytes written into a C string literal as they are; every other byte (``"``, ``\\``, ``?``,
control characters, non-ASCII) becomes a three-digit octal escape, so no C standard reads the
literal otherwise: no trigraph (``??/``), no backslash-newline, no early end."""


def c_string(text):
    """``text`` as a C string literal: its UTF-8 bytes, those outside :data:`SAFE_CHARACTERS`
    as octal escapes (always three digits, so a following digit is never part of one)."""
    return '"' + "".join(chr(byte) if byte in SAFE_CHARACTERS else f"\\{byte:03o}"
                         for byte in str(text).encode("utf-8")) + '"'


class Emitter:
    """C for the nodes of one tracer; ``resolve(node_id)`` may give a C expression for a node
    that is not computed locally (an input, or a constant kept in the instance).

    ``kept`` (node id -> slot) are libm calls that both the outputs and the step of a kernel
    evaluate (a law's ``sin(q2)``, once for its output and again for its adaptation): with
    ``keep="put"`` each result is kept in ``m->memo[slot]`` with its arguments, with
    ``keep="get"`` a result kept for the same arguments (bit for bit) is taken instead of
    calling libm again, so the value is the one the call gives, whatever changed in between.

    A libm call whose arguments are the same expressions as an earlier call's in its block but
    for other inputs or constants (:meth:`twin`) takes that call's result when its arguments are
    the same bit for bit at run time: the paper's law with ``c_rho1 == c_rho2`` computes its
    bound once, as the monolithic C program does (one ``pow`` a step fewer).
    """

    def __init__(self, tracer, resolve, kept=None, keep=None):
        self.tracer = tracer
        self.resolve = resolve
        self.kept = kept or {}
        self.keep = keep
        self.calls: dict[str, list[int]] = {}  # libm op -> the nodes calling it, as defined

    def operand(self, arg):
        if isinstance(arg, tuple):
            return c_double(arg[1])
        return self.name(arg)

    def name(self, node_id):
        outside = self.resolve(node_id)
        return outside if outside is not None else f"v{node_id}"

    def define(self, node_id, scope, lines, indent):
        """Lines defining ``node_id`` and what it needs, unless already in ``scope``."""
        stack = [(node_id, False)]
        while stack:
            nid, ready = stack.pop()
            if nid in scope or self.resolve(nid) is not None:
                continue
            op, args = self.tracer.nodes[nid]
            deps = [a for a in args if not isinstance(a, tuple)]
            if op in ("lp", "lq", "lf"):
                deps = [args[0]]
            if not ready:
                stack.append((nid, True))
                stack.extend((d, False) for d in deps if d not in scope)
                continue
            scope.add(nid)
            lines.append(indent + self.statement(nid, op, args, scope))

    def statement(self, nid, op, args, scope):
        """The C defining ``nid``, in a block where the nodes ``scope`` are defined."""
        o = [self.operand(a) if not (op in ("lp", "lq") and i == 1) else None for i, a in enumerate(args)]
        if op == "locate":
            return (f"double v{nid}_p[ADC_NSTATE], v{nid}_q[ADC_NSTATE], v{nid}_f; "
                    f"adc_locate(m, {o[0]}, v{nid}_p, v{nid}_q, &v{nid}_f);")
        if op in ("lp", "lq"):
            return f"const double v{nid} = v{args[0]}_{op[1]}[{int(args[1][1])}];"
        if op == "lf":
            return f"const double v{nid} = v{args[0]}_f;"
        kind = "int" if op in _INT_OPS else "double"
        if op == "in":
            raise AssertionError(f"input {args[0]!r} has no C expression")
        expr = _EXPRESSIONS.get(op, op + "({0})").format(*o)
        slot = self.kept.get(nid) if self.keep else None
        if slot is not None:
            memo, key = f"&m->memo[{slot}]", ", ".join((o + ["0.0"])[:2])
            expr = (f"adc_memo_put({memo}, {key}, {expr})" if self.keep == "put"
                    else f"adc_memo_has({memo}, {key}) ? m->memo[{slot}].r : {expr}")
        elif op in LIBM_OPS:
            twin = self.twin(nid, op, args, scope)
            if twin is not None:
                same = " && ".join(f"adc_same({self.operand(a)}, {self.operand(b)})"
                                   for a, b in zip(args, self.tracer.nodes[twin][1]) if a != b)
                expr = f"{same} ? v{twin} : {expr}" if same else f"v{twin}"  # no other argument: the same call
            if nid not in self.calls.setdefault(op, []):  # a node is defined again in each branch that needs it
                self.calls[op].append(nid)
        return f"const {kind} v{nid} = {expr};"

    def twin(self, nid, op, args, scope):
        """An earlier call of the same libm function, defined where ``nid`` is, whose arguments
        are the same expressions of other inputs or constants: a channel's ``pow(c_rho1*|qd|², 2)``
        and the next channel's ``pow(c_rho2*|qd|², 2)``. Equal at run time (equal design
        constants, bit for bit), the second is the first's result instead of a second call; a
        call of bare inputs (``sin(q1)``, ``sin(q2)``) has none."""
        for other in reversed(self.calls.get(op, ())):
            if other != nid and other in scope and self._alike(args, self.tracer.nodes[other][1], 3, top=True):
                return other
        return None

    def _alike(self, args, others, depth, top=False):
        """The same expressions but for leaves from outside the kernel (inputs, parameters,
        constants of the build); at least one operand computed alike, not only such leaves."""
        if len(args) != len(others):
            return False
        shared = False
        for a, b in zip(args, others):
            if isinstance(a, tuple) or isinstance(b, tuple):
                if a != b:
                    return False
                continue
            if a == b:
                shared = shared or self.resolve(a) is None
                continue
            outside_a, outside_b = self.resolve(a) is not None, self.resolve(b) is not None
            if outside_a and outside_b:
                continue
            if outside_a or outside_b or depth == 0:
                return False
            (op_a, args_a), (op_b, args_b) = self.tracer.nodes[a], self.tracer.nodes[b]
            if op_a != op_b or op_a in ("locate", "lp", "lq", "lf") or not self._alike(args_a, args_b, depth - 1):
                return False
            shared = True
        return shared or not top

    def value(self, value):
        if isinstance(value, float) and not hasattr(value, "id") or isinstance(value, int):
            return c_double(value)
        return self.name(value.id)

    def tree(self, tree, on_results, scope=None, indent="    "):
        """The C lines of ``tree``; ``on_results(leaf) -> [(lvalue, value)]`` for a leaf.

        A decision with an error on one side is a check (``if (…) return adc_fail(…);``) and
        the code goes on unnested after it.
        """
        scope = set() if scope is None else scope
        lines = []
        while isinstance(tree, Branch):
            self.define(tree.condition, scope, lines, indent)
            check = None
            for fails, rest, test in ((tree.yes, tree.no, ""), (tree.no, tree.yes, "!")):
                if isinstance(fails, Leaf) and fails.error is not None:
                    check = (fails, rest, test)
                    break
            if check is None:
                lines.append(f"{indent}if ({self.name(tree.condition)}) {{")
                lines += self.tree(tree.yes, on_results, set(scope), indent + "    ")
                lines.append(f"{indent}}} else {{")
                lines += self.tree(tree.no, on_results, set(scope), indent + "    ")
                lines.append(f"{indent}}}")
                return lines
            condition = tree.condition
            fails, tree, test = check
            lines.append(f"{indent}if ({test}{self.name(condition)}) {{")
            lines += self.tree(fails, on_results, set(scope), indent + "    ")
            lines.append(f"{indent}}}")
        return lines + self.leaf(tree, on_results, scope, indent)

    def leaf(self, tree, on_results, scope, indent):
        lines = []
        if tree.error is not None:
            parts = MARKER.split(tree.error)
            fmt, args = [], []
            for i, part in enumerate(parts):
                if i % 2:
                    nid = int(part)
                    self.define(nid, scope, lines, indent)
                    fmt.append("%.17g")
                    args.append(self.name(nid))
                else:
                    fmt.append(part.replace("%", "%%"))
            status = "ADC_DISCARD" if tree.status == "discard" else "ADC_ERROR"
            lines.append(f"{indent}return adc_fail(m, {status}, {c_string(''.join(fmt))}"
                         + "".join(f", {a}" for a in args) + ");")
            return lines
        pairs = on_results(tree)
        for _, value in pairs:
            if hasattr(value, "id"):
                self.define(value.id, scope, lines, indent)
        for lvalue, value in pairs:
            lines.append(f"{indent}{lvalue} = {self.value(value)};")
        lines.append(f"{indent}return ADC_OK;")
        return lines
