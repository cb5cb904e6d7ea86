"""A safe evaluator for small arithmetic expressions given as user text.

Scenario files and FMU string parameters carry expressions such as ``0.2*(1.1 + sin(t))`` (a
time-varying delay) or ``1.5*v + 0.1*v**3`` (a nonlinear dead-zone branch). They are parsed
with :mod:`ast` and compiled into a tree of closures over a whitelist; nothing is passed to
``eval``. Anything outside the whitelist (attribute access, subscripts, other names, keyword
arguments, comprehensions, strings, ...) is refused with :class:`ExpressionError`.
"""

import ast
import math
import operator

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

CONSTANTS = {"pi": math.pi, "e": math.e}
"""Names an expression may use besides its variables."""

_BINARY = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: math.pow,  # real-valued: a negative base with a fractional exponent is an error, not complex
}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_MAX_LENGTH = 1000


class ExpressionError(ValueError):
    """An expression that is malformed or uses something outside the whitelist."""


def compile_expression(text, variables=("t",)):
    """Compile arithmetic user text into a function of the named variables.

    Parameters
    ----------
    text : str
        The expression, e.g. ``"1 - 0.5*cos(t)"``. Allowed: numbers, the names in
        ``variables``, ``pi``, ``e``, ``+ - * / **``, unary ``+ -``, parentheses and calls to
        ``sin cos tan atan tanh exp log sqrt abs min max``.
    variables : tuple of str
        Names of the arguments of the returned function, in order.

    Returns
    -------
    callable
        ``f(*values) -> float``, taking the variables positionally.

    Raises
    ------
    ExpressionError
        If the text does not parse or uses anything outside the whitelist; the message names
        the offending element.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"expression must be text, got {type(text).__name__}")
    if len(text) > _MAX_LENGTH:
        raise ExpressionError(f"expression longer than {_MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse expression {text!r}: {exc.msg}") from None
    index = {name: i for i, name in enumerate(variables)}
    body = _compile(tree.body, index, text)

    def evaluate(*values):
        if len(values) != len(index):
            raise TypeError(f"expression {text!r} takes {len(index)} value(s), got {len(values)}")
        return body(values)

    evaluate.text = text
    evaluate.variables = tuple(variables)
    return evaluate


def _compile(node, index, text):
    """Turn one AST node into a closure ``f(values) -> number``."""
    if isinstance(node, ast.Constant):
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ExpressionError(f"in {text!r}: only numbers are allowed as constants, got {value!r}")
        value = float(value)
        return lambda values: value
    if isinstance(node, ast.Name):
        if node.id in index:
            i = index[node.id]
            return lambda values: values[i]
        if node.id in CONSTANTS:
            value = CONSTANTS[node.id]
            return lambda values: value
        allowed = ", ".join(list(index) + list(CONSTANTS))
        raise ExpressionError(f"in {text!r}: unknown name {node.id!r} (allowed names: {allowed})")
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        op = _BINARY[type(node.op)]
        left = _compile(node.left, index, text)
        right = _compile(node.right, index, text)
        return lambda values: op(left(values), right(values))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        op = _UNARY[type(node.op)]
        operand = _compile(node.operand, index, text)
        return lambda values: op(operand(values))
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            what = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            raise ExpressionError(
                f"in {text!r}: call of {what!r} is not allowed (allowed functions: {', '.join(FUNCTIONS)})"
            )
        if node.keywords:
            raise ExpressionError(f"in {text!r}: keyword arguments are not allowed")
        func = FUNCTIONS[node.func.id]
        args = tuple(_compile(a, index, text) for a in node.args)
        if len(args) == 1:
            (arg,) = args
            return lambda values: func(arg(values))
        return lambda values: func(*(a(values) for a in args))
    kind = type(node).__name__
    raise ExpressionError(f"in {text!r}: {kind} ({ast.unparse(node)!r}) is not allowed")
