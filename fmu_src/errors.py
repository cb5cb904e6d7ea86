"""Errors raised by the numerical core.

Both carry the facts a user needs to fix the problem (the name, the value, the allowed range
or the time), so the FMI shells and the orchestrator can log them without a traceback.
"""


class ParameterError(ValueError):
    """A parameter value outside its allowed range.

    Parameters
    ----------
    name : str
        Parameter name, as it appears in the model description (e.g. ``"b1l"``).
    value : object
        The rejected value.
    allowed : str
        The allowed range, written as a condition (e.g. ``"b1l < 0"``).
    """

    def __init__(self, name, value, allowed):
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"parameter {name!r} = {value!r} is out of range: allowed {allowed}")


class NonFiniteStateError(ArithmeticError):
    """A state or output became NaN or infinite during a step.

    Parameters
    ----------
    time : float
        Simulation time at which it was detected, in s.
    variable : str
        Name of the offending variable.
    value : float
        The non-finite value (or the last finite one, when ``detail`` says why it overflowed).
    detail : str, optional
        What failed, e.g. the arithmetic error raised while integrating.
    """

    def __init__(self, time, variable, value, detail=""):
        self.time = time
        self.variable = variable
        self.value = value
        self.detail = detail
        message = f"non-finite {variable} = {value!r} at t = {time:.9g} s"
        super().__init__(f"{message} ({detail})" if detail else message)


class StepRefusedError(ArithmeticError):
    """A communication step the core cannot take (e.g. more internal steps than
    :data:`fmu_src.stepping.MAX_SUBSTEPS`): the FMU discards the step and says why."""


def require(condition, name, value, allowed):
    """Raise :class:`ParameterError` unless ``condition`` holds."""
    if not condition:
        raise ParameterError(name, value, allowed)


def finite_real(name, value):
    """``value`` as a float if it is a finite real number, else :class:`ParameterError`.

    The one test of "a finite real number" in adcosim: ``bool`` is not a number, and an
    integer too large for a float (``10**400``) is not finite.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, "a finite real number")
    try:
        number = float(value)
    except OverflowError:
        number = float("inf")
    if number != number or abs(number) == float("inf"):
        raise ParameterError(name, value, "a finite real number")
    return number


def require_finite(name, value):
    """Raise :class:`ParameterError` unless ``value`` is a finite real number."""
    finite_real(name, value)


def require_positive(obj, names):
    """Require ``getattr(obj, name) > 0`` for each name."""
    for name in names:
        value = getattr(obj, name)
        require(value > 0, name, value, f"{name} > 0")


def require_nonnegative(obj, names):
    """Require ``getattr(obj, name) >= 0`` for each name."""
    for name in names:
        value = getattr(obj, name)
        require(value >= 0, name, value, f"{name} >= 0")


def merge_flat(what, defaults, values):
    """``defaults`` updated with ``values``; a name not in ``defaults`` raises :class:`KeyError`.

    Used by the ``from_flat`` constructors of the parameter classes; ``what`` names the model
    in the message.
    """
    unknown = set(values) - set(defaults)
    if unknown:
        raise KeyError(f"unknown {what} parameter(s) {sorted(unknown)}; known: {', '.join(defaults)}")
    merged = dict(defaults)
    merged.update(values)
    return merged
