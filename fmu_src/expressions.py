"""A safe compiler for small arithmetic expressions given as user text, with exact derivatives.

Scenario files and FMU string parameters carry expressions such as ``0.2*(1.1 + sin(t))`` (a
time-varying delay), ``1.5*v + 0.1*v**3`` (a nonlinear dead-zone branch) or ``cos(y2) + 2`` (a
controller's regressor). They are parsed with :mod:`ast`, checked against a whitelist, turned
into a small tree of tuples and compiled once into a tree of closures; nothing is passed to
``eval`` or ``exec``. Anything outside the grammar (attribute access, subscripts, other names,
keyword arguments, comprehensions, strings, calls with the wrong number of arguments, numbers
that are not finite floats, nesting deeper than :data:`MAX_DEPTH`) is refused with
:class:`ExpressionError` when the text is compiled, so evaluating a compiled expression can
only fail with an arithmetic error of its inputs (``ValueError`` for a math domain error such
as ``log(-1)``, ``ZeroDivisionError``, ``OverflowError``).

The tree can be differentiated symbolically (:meth:`Expression.time_derivative`): the exact
time derivative ``Σ_j ∂f/∂x_j · ẋ_j`` of an expression of states whose rates are other
variables (``ẏ1 = y1_d1``), compiled the same way.

Grammar::

    expr := number | name | expr (+ - * / **) expr | (+ -) expr | ( expr )
          | f(expr)          f in sin cos tan atan tanh exp log sqrt abs
          | g(expr, expr, ...)   g in min max (two or more arguments)
"""

import ast
import math
import operator
import sys
import warnings

FUNCTIONS = {
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "atan": math.atan,
    "tanh": math.tanh,
    "exp": math.exp,
    "log": math.log,
    "sqrt": math.sqrt,
    "abs": abs,
    "min": min,
    "max": max,
}
"""Functions an expression may call."""

ARITY = {name: (1, 1) for name in FUNCTIONS}
ARITY.update(min=(2, None), max=(2, None))
"""Function name -> (fewest, most) arguments (None: no upper bound)."""

CONSTANTS = {"pi": math.pi, "e": math.e}
"""Names an expression may use besides its variables."""

MAX_LENGTH = 1000
"""Longest accepted text, characters."""
MAX_DEPTH = 60
"""Deepest accepted nesting of operations (keeps compiling and evaluating far from Python's
recursion limit, also inside an FMU's embedded interpreter)."""

_BINARY = {ast.Add: "add", ast.Sub: "sub", ast.Mult: "mul", ast.Div: "div", ast.Pow: "pow"}
_UNARY = {ast.USub: "neg", ast.UAdd: "pos"}
_OPS = {"add": operator.add, "sub": operator.sub, "mul": operator.mul, "div": operator.truediv,
        "pow": math.pow}  # real-valued **: a negative base with a fractional exponent is an error
_ALLOWED_NODES = (ast.Expression, ast.Constant, ast.Name, ast.Load, ast.BinOp, ast.UnaryOp, ast.Call,
                  *_BINARY, *_UNARY)
"""Every AST node type an accepted expression can contain."""


class ExpressionError(ValueError):
    """An expression that is malformed or uses something outside the grammar."""


# -- parsing: text -> tree of tuples -------------------------------------------------------------
#
# ("const", value) ("var", index) ("neg", a) ("add"|"sub"|"mul"|"div"|"pow", a, b)
# ("call", name, (args...)) and, only in derivatives, ("sign", a) and ("pick", name, args, picks):
# the pick whose position is that of the min/max of the args.


def parse(text, variables=("t",)):
    """Parse and check user text; the tree of tuples of the expression.

    Raises
    ------
    ExpressionError
        Naming the offending element.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"expression must be text, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression longer than {MAX_LENGTH} characters")
    short = text if len(text) <= 60 else text[:57] + "..."
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. "invalid decimal literal": the text is refused or fine
            tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse expression {short!r}: {exc.msg}") from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise ExpressionError(f"cannot parse expression {short!r}: {type(exc).__name__}") from None
    _check_depth(tree, short)
    index = {name: i for i, name in enumerate(variables)}
    return _convert(tree.body, index, short)


def _check_depth(tree, text):
    stack = [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ExpressionError(f"in {text!r}: nested deeper than {MAX_DEPTH} levels")
        if not isinstance(node, _ALLOWED_NODES):
            kind = type(node).__name__
            try:
                shown = ast.unparse(node) or "an operator"
            except Exception:  # noqa: BLE001 - only for the message
                shown = kind
            raise ExpressionError(f"in {text!r}: {kind} ({shown[:40]}) is not allowed")
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))


def _convert(node, index, text):
    if isinstance(node, ast.Constant):
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ExpressionError(f"in {text!r}: only numbers are allowed as constants, got {value!r}"[:200])
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            raise ExpressionError(f"in {text!r}: the number {str(value)[:20]}... is not a finite float")
        return ("const", number)
    if isinstance(node, ast.Name):
        if node.id in index:
            return ("var", index[node.id])
        if node.id in CONSTANTS:
            return ("const", CONSTANTS[node.id])
        allowed = ", ".join(list(index) + list(CONSTANTS))
        raise ExpressionError(f"in {text!r}: unknown name {node.id!r} (allowed names: {allowed})")
    if isinstance(node, ast.BinOp):
        tree = (_BINARY[type(node.op)], _convert(node.left, index, text), _convert(node.right, index, text))
        return _check_range(tree, node, text)
    if isinstance(node, ast.UnaryOp):
        operand = _convert(node.operand, index, text)
        if _UNARY[type(node.op)] != "neg":
            return operand
        return ("const", -operand[1]) if operand[0] == "const" else ("neg", operand)
    # ast.Call
    if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
        what = node.func.id if isinstance(node.func, ast.Name) else type(node.func).__name__
        raise ExpressionError(f"in {text!r}: call of {what!r} is not allowed (allowed functions: {', '.join(FUNCTIONS)})")
    name = node.func.id
    if node.keywords:
        raise ExpressionError(f"in {text!r}: keyword arguments are not allowed")
    fewest, most = ARITY[name]
    count = len(node.args)
    if count < fewest or (most is not None and count > most):
        wanted = f"exactly {fewest}" if fewest == most else f"at least {fewest}"
        raise ExpressionError(f"in {text!r}: {name}() takes {wanted} argument(s), got {count}")
    return _check_range(("call", name, tuple(_convert(a, index, text) for a in node.args)), node, text)


_PLAIN_FUNCTIONS, _PLAIN_OPS = dict(FUNCTIONS), dict(_OPS)
"""The functions as :mod:`math` has them (a build that traces the models replaces
:data:`FUNCTIONS` meanwhile): for :func:`_check_range`."""


def _constant(tree):
    """The value of a tree without variables (plain floats), None if it has one."""
    kind = tree[0]
    if kind == "const":
        return tree[1]
    if kind == "var":
        return None
    if kind == "neg":
        value = _constant(tree[1])
        return None if value is None else -value
    if kind == "call":
        args = [_constant(a) for a in tree[2]]
        return None if any(a is None for a in args) else _PLAIN_FUNCTIONS[tree[1]](*args)
    left, right = _constant(tree[1]), _constant(tree[2])
    if left is None or right is None:
        return None
    return math.pow(left, right) if kind == "pow" else _PLAIN_OPS[kind](left, right)


def _check_range(tree, node, text):
    """Refuse a part without variables whose value is beyond the double range (``10**400``,
    ``1e308*10``, ``exp(1000)``), in every build alike (it is checked where the text is parsed);
    other arithmetic errors of constants (``log(0)``) stay errors of the evaluation."""
    try:
        value = _constant(tree)
    except OverflowError:
        value = math.inf
    except (ValueError, ZeroDivisionError, TypeError):
        return tree
    if value is not None and math.isinf(value):
        shown = ast.unparse(node)
        shown = shown if len(shown) <= 40 else shown[:37] + "..."
        raise ExpressionError(f"in {text!r}: {shown} is beyond the double range (at most "
                              f"{sys.float_info.max:.4g} in magnitude)")
    return tree


def variables_used(tree):
    """Indices of the variables a tree uses (a set)."""
    used, stack = set(), [tree]
    while stack:
        node = stack.pop()
        kind = node[0]
        if kind == "var":
            used.add(node[1])
        elif kind == "call":
            stack.extend(node[2])
        elif kind == "pick":
            stack.extend(node[2])
            stack.extend(node[3])
        elif kind != "const":
            stack.extend(node[1:])
    return used


def bind_constants(tree, first, values):
    """The tree with the variables ``first, first + 1, …`` (design constants) replaced by their
    values ``values`` as constants, for compiling; a tree that uses none is returned as it is.

    The values are bound when the expression is compiled (an FMU's initialization), so a
    constant costs nothing per evaluation and evaluates the operations its variable would;
    differentiation and :attr:`Expression.is_zero` see the unbound tree (a constant's rate
    is 0, and a text of constants is never taken for the constant 0). A value may be any
    float-like object (the standalone generator binds its traced parameters).
    """
    if not values or not any(i >= first for i in variables_used(tree)):
        return tree
    kind = tree[0]
    if kind == "var":
        return ("const", values[tree[1] - first]) if tree[1] >= first else tree
    if kind == "const":
        return tree
    if kind == "call":
        return ("call", tree[1], tuple(bind_constants(a, first, values) for a in tree[2]))
    if kind == "pick":
        return ("pick", tree[1], tuple(bind_constants(a, first, values) for a in tree[2]),
                tuple(bind_constants(p, first, values) for p in tree[3]))
    return (kind, *(bind_constants(a, first, values) for a in tree[1:]))


# -- compiling: tree -> closure f(values) -----------------------------------------------------------

def compile_tree(tree):
    """A closure ``f(values) -> float`` evaluating the tree on a sequence of variable values."""
    kind = tree[0]
    if kind == "const":
        value = tree[1]
        return lambda values: value
    if kind == "var":
        return operator.itemgetter(tree[1])
    if kind == "neg":
        if _is_call_of_var(tree[1]):
            func, i = FUNCTIONS[tree[1][1]], tree[1][2][0][1]
            return lambda values: -func(values[i])
        a = compile_tree(tree[1])
        return lambda values: -a(values)
    if kind in _OPS:
        return _compile_binary(kind, tree[1], tree[2])
    if kind == "call":
        func = FUNCTIONS[tree[1]]
        args = tuple(compile_tree(a) for a in tree[2])
        if len(args) == 1:
            arg = tree[2][0]
            if arg[0] == "var":
                i = arg[1]
                return lambda values: func(values[i])
            (a,) = args
            return lambda values: func(a(values))
        return lambda values: func([a(values) for a in args])
    if kind == "sign":
        a = compile_tree(tree[1])

        def sign(values):
            x = a(values)
            return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)

        return sign
    if kind == "pick":
        choose = min if tree[1] == "min" else max
        args = tuple(compile_tree(a) for a in tree[2])
        picks = tuple(compile_tree(p) for p in tree[3])

        def pick(values):
            results = [a(values) for a in args]
            return picks[results.index(choose(results))](values)

        return pick
    raise ExpressionError(f"unknown expression node {kind!r}")


def _is_call_of_var(tree):
    return tree[0] == "call" and len(tree[2]) == 1 and tree[2][0][0] == "var"


def _compile_binary(kind, left, right):
    """Binary operations, with the common operand shapes unrolled (fewer calls per evaluation)."""
    if kind in ("add", "mul") and _is_call_of_var(left) and right[0] in ("const", "var"):
        f, i = FUNCTIONS[left[1]], left[2][0][1]
        if right[0] == "const":
            c = right[1]
            return (lambda v: f(v[i]) + c) if kind == "add" else (lambda v: f(v[i]) * c)
        j = right[1]
        return (lambda v: f(v[i]) + v[j]) if kind == "add" else (lambda v: f(v[i]) * v[j])
    if kind == "mul" and left[0] == "neg" and _is_call_of_var(left[1]) and right[0] == "var":
        f, i, j = FUNCTIONS[left[1][1]], left[1][2][0][1], right[1]
        return lambda v: -f(v[i]) * v[j]
    if kind in ("add", "mul") and left[0] == "const" and _is_call_of_var(right):
        c, f, i = left[1], FUNCTIONS[right[1]], right[2][0][1]
        return (lambda v: c + f(v[i])) if kind == "add" else (lambda v: c * f(v[i]))
    if kind == "add" and left[0] == "mul" and right[0] == "mul" and all(
            t[0] == "var" for t in (left[1], left[2], right[1], right[2])):
        i, j, k, l = left[1][1], left[2][1], right[1][1], right[2][1]
        return lambda v: v[i] * v[j] + v[k] * v[l]
    a, b = compile_tree(left), compile_tree(right)
    lc, rc = left[0] == "const", right[0] == "const"
    lv, rv = left[0] == "var", right[0] == "var"
    if kind == "add":
        if lc:
            c = left[1]
            return lambda v: c + b(v)
        if rc:
            c = right[1]
            return lambda v: a(v) + c
        return lambda v: a(v) + b(v)
    if kind == "sub":
        if rc:
            c = right[1]
            return lambda v: a(v) - c
        return lambda v: a(v) - b(v)
    if kind == "mul":
        if lc and rv:
            c, j = left[1], right[1]
            return lambda v: c * v[j]
        if lv and rv:
            i, j = left[1], right[1]
            return lambda v: v[i] * v[j]
        if lc:
            c = left[1]
            return lambda v: c * b(v)
        if rv:
            j = right[1]
            return lambda v: a(v) * v[j]
        return lambda v: a(v) * b(v)
    if kind == "div":
        return lambda v: a(v) / b(v)
    pow_ = math.pow
    return lambda v: pow_(a(v), b(v))


# -- differentiation ---------------------------------------------------------------------------------

_ZERO, _ONE = ("const", 0.0), ("const", 1.0)


def _is(tree, value):
    return tree[0] == "const" and tree[1] == value


# an operation's identities, tried in order: (the operand tested (0: a, 1: b), the constant it is, the result
# from (a, b)): x + 0, x - 0, 0 - x, x * 0, x * 1, 0 / x, x / 1
_FOLDS = {
    "add": ((0, 0.0, lambda a, b: b), (1, 0.0, lambda a, b: a)),
    "sub": ((1, 0.0, lambda a, b: a), (0, 0.0, lambda a, b: _neg(b))),
    "mul": ((0, 0.0, lambda a, b: _ZERO), (1, 0.0, lambda a, b: _ZERO), (0, 1.0, lambda a, b: b),
            (1, 1.0, lambda a, b: a)),
    "div": ((0, 0.0, lambda a, b: _ZERO), (1, 1.0, lambda a, b: a)),
}


def _fold(op, a, b):
    """The tree ``(op, a, b)``, or what it is by the first of its identities that holds."""
    for operand, value, result in _FOLDS[op]:
        if _is((a, b)[operand], value):
            return result(a, b)
    return (op, a, b)


def _add(a, b):
    return _fold("add", a, b)


def _sub(a, b):
    return _fold("sub", a, b)


def _mul(a, b):
    return _fold("mul", a, b)


def _div(a, b):
    return _fold("div", a, b)


def _neg(a):
    if a[0] == "const":
        return ("const", -a[1])
    if a[0] == "neg":
        return a[1]
    return ("neg", a)


def _call(name, a):
    return ("call", name, (a,))


def differentiate(tree, rates):
    """The tree of ``Σ_j ∂f/∂x_j · rates[j]``, simplified (zeros and ones folded away).

    Parameters
    ----------
    tree : tuple
        A tree from :func:`parse`.
    rates : dict
        Variable index -> tree of its time derivative; variables not in it are constant.
    """
    kind = tree[0]
    if kind == "const":
        return _ZERO
    if kind == "var":
        return rates.get(tree[1], _ZERO)
    if kind == "neg":
        return _neg(differentiate(tree[1], rates))
    if kind in ("add", "sub"):
        da, db = differentiate(tree[1], rates), differentiate(tree[2], rates)
        return _add(da, db) if kind == "add" else _sub(da, db)
    if kind == "mul":
        a, b = tree[1], tree[2]
        return _add(_mul(differentiate(a, rates), b), _mul(a, differentiate(b, rates)))
    if kind == "div":
        a, b = tree[1], tree[2]
        da, db = differentiate(a, rates), differentiate(b, rates)
        return _sub(_div(da, b), _div(_mul(a, db), _mul(b, b)))
    if kind == "pow":
        a, b = tree[1], tree[2]
        da, db = differentiate(a, rates), differentiate(b, rates)
        if db == _ZERO:
            if b[0] == "const":
                if b[1] == 0.0:
                    return _ZERO
                power = a if b[1] == 2.0 else ("pow", a, ("const", b[1] - 1.0))
                return _mul(_mul(b, power), da)
            return _mul(_mul(b, ("pow", a, ("sub", b, _ONE))), da)
        return _mul(tree, _add(_mul(db, _call("log", a)), _div(_mul(b, da), a)))
    if kind == "call":
        name, args = tree[1], tree[2]
        if name in ("min", "max"):
            picks = tuple(differentiate(a, rates) for a in args)
            if all(p == _ZERO for p in picks):
                return _ZERO
            return ("pick", name, args, picks)
        (a,) = args
        da = differentiate(a, rates)
        if da == _ZERO:
            return _ZERO
        outer = {
            "sin": lambda: _call("cos", a),
            "cos": lambda: _neg(_call("sin", a)),
            "tan": lambda: _div(_ONE, _mul(_call("cos", a), _call("cos", a))),
            "atan": lambda: _div(_ONE, _add(_ONE, _mul(a, a))),
            "tanh": lambda: _sub(_ONE, _mul(tree, tree)),
            "exp": lambda: tree,
            "log": lambda: _div(_ONE, a),
            "sqrt": lambda: _div(("const", 0.5), tree),
            "abs": lambda: ("sign", a),
        }[name]()
        return _mul(outer, da)
    if kind == "sign":
        return _ZERO  # piecewise constant (its derivative at 0 is taken as 0)
    if kind == "pick":
        picks = tuple(differentiate(p, rates) for p in tree[3])
        return _ZERO if all(p == _ZERO for p in picks) else ("pick", tree[1], tree[2], picks)
    raise ExpressionError(f"unknown expression node {kind!r}")


# -- the public objects --------------------------------------------------------------------------------

class Expression:
    """A compiled expression of named variables.

    Parameters
    ----------
    text : str
        The expression (see the module docstring for the grammar).
    variables : tuple of str
        Names of the variables, in the order of the value sequences it is evaluated on.
    tree : tuple, optional
        An already parsed tree (of ``variables`` and then ``constants``).
    constants : dict, optional
        Design constants, name -> value: names the text may use, bound at compilation
        (:func:`bind_constants`), not passed at evaluation.

    Attributes
    ----------
    at : callable
        ``at(values) -> float`` for a sequence of the variables' values: the fast path.
    used : frozenset of str
        The variables the expression actually uses.
    constants_used : frozenset of str
        The design constants it uses.
    """

    def __init__(self, text, variables=("t",), tree=None, constants=None):
        self.text = text
        self.variables = tuple(variables)
        self.constants = dict(constants or {})
        names = self.variables + tuple(self.constants)
        self.tree = parse(text, names) if tree is None else tree
        self.at = compile_tree(bind_constants(self.tree, len(self.variables), tuple(self.constants.values())))
        used = variables_used(self.tree)
        self.used = frozenset(names[i] for i in used if i < len(self.variables))
        self.constants_used = frozenset(names[i] for i in used if i >= len(self.variables))

    def __call__(self, *values):
        """Value at the positional variable values."""
        if len(values) != len(self.variables):
            raise TypeError(f"expression {self.text!r} takes {len(self.variables)} value(s), got {len(values)}")
        return self.at(values)

    @property
    def is_zero(self):
        """True if the expression is the constant 0."""
        return _is(self.tree, 0.0)

    def time_derivative(self, rates):
        """The exact time derivative, an :class:`Expression` of the same variables.

        Parameters
        ----------
        rates : dict
            Variable name -> name of the variable that is its time derivative (e.g.
            ``{"y1": "y1_d1"}``); variables not named are constant in time.
        """
        index = {name: i for i, name in enumerate(self.variables)}
        tree = differentiate(self.tree, {index[k]: ("var", index[v]) for k, v in rates.items()})
        return Expression(f"d/dt({self.text})", self.variables, tree, self.constants)


def compile_expression(text, variables=("t",), constants=None):
    """Compile arithmetic user text into a function of the named variables.

    Parameters
    ----------
    text : str
        The expression, e.g. ``"1 - 0.5*cos(t)"``. Allowed: numbers, the names in
        ``variables``, ``pi``, ``e``, ``+ - * / **``, unary ``+ -``, parentheses and calls to
        ``sin cos tan atan tanh exp log sqrt abs`` (one argument) and ``min max`` (two or more).
    variables : tuple of str
        Names of the arguments of the returned function, in order.
    constants : dict, optional
        Design constants: name -> value, names the text may use besides ``variables``; their
        values are bound now (:func:`bind_constants`).

    Returns
    -------
    Expression
        Callable as ``f(*values) -> float``, taking the variables positionally; ``f.at(seq)``
        takes them as one sequence.

    Raises
    ------
    ExpressionError
        If the text does not parse or uses anything outside the grammar; the message names
        the offending element. Nothing else is raised for any text.
    """
    return Expression(text, variables, constants=constants)
