"""Connection elements: functions applied to a signal on its way from an output to an input.

Each connection of a scenario carries a chain of elements (possibly empty); the master
calls them in order at every communication point, ``value = element(t, value)``. The
contract every element implements (see :class:`ConnectionElement`):

- ``__call__(t, value) -> value``: called at the communication points
  ``t = start + k*H`` [s], with consecutive ``k``; ``value`` is a float in the unit of
  the signal. Stateful elements record ``value`` as part of their history. A point may be
  called again (Jacobi's start pass calls every element at ``t_0`` twice): the later call
  replaces the earlier sample, it does not add one.
- ``reset()``: back to the state before the first call.
- ``get_state()`` / ``set_state(state)``: a copy of the full internal state (saved and
  restored together with the FMUs' states by the master).
- ``stateful``: class flag, ``True`` when the output depends on past inputs.
- ``native_form()``: ``(kind, parameters)`` when the master's step runner in C evaluates the
  element itself (``orchestration/cosim/native/steps.c``, the same operations in the same
  order as ``__call__``; a stateful element's state is handed over through ``get_state`` /
  ``set_state`` around each run), else ``None`` (it calls the object).

Elements are created by name through a registry (:func:`make_element`), which also
accepts a class; :func:`register_element` adds new types. An element's constructor is its
only validator; :meth:`ConnectionElement.check_on_grid` runs its own run-time checks over the
whole communication grid at load time.
"""

from __future__ import annotations

import inspect
import math
from typing import Any, Callable, ClassVar, Mapping

from fmu_src.deadzone import DeadZoneChannel
from fmu_src.delay import DelayLine
from fmu_src.errors import ParameterError, finite_real
from fmu_src.expressions import compile_expression

from ..errors import ElementError

__all__ = [
    "ConnectionElement",
    "TransportDelay",
    "DeadZoneElement",
    "Gain",
    "Saturation",
    "ELEMENTS",
    "register_element",
    "element_class",
    "element_parameters",
    "make_element",
]

ELEMENTS: dict[str, type] = {}
"""Registry: element type name (as written in scenario files) -> class."""

_GRID_ARGUMENTS = ("start", "step")


def register_element(name: str) -> Callable[[type], type]:
    """Class decorator: register a connection element under ``name``."""

    def decorate(cls: type) -> type:
        ELEMENTS[name] = cls
        cls.type_name = name
        return cls

    return decorate


def element_class(kind) -> type:
    """Resolve an element type given by registry name or as a class.

    Raises
    ------
    KeyError
        If ``kind`` is a string not in the registry (the message lists the names).
    """
    if isinstance(kind, type):
        return kind
    try:
        return ELEMENTS[kind]
    except (KeyError, TypeError):
        raise KeyError(
            f"unknown element type {kind!r}; allowed: {', '.join(sorted(ELEMENTS))}"
        ) from None


def element_parameters(kind) -> tuple[dict[str, Any], tuple[str, ...]]:
    """The parameters an element type accepts in a scenario file.

    Returns
    -------
    (dict, tuple)
        Optional parameters with their defaults, and the names of the required ones.
        The communication grid (``start``, ``step``) is supplied by the master, not
        by the user.
    """
    signature = inspect.signature(element_class(kind).__init__)
    optional: dict[str, Any] = {}
    required = []
    for name, p in list(signature.parameters.items())[1:]:
        if name in _GRID_ARGUMENTS or p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
            continue
        if p.default is p.empty:
            required.append(name)
        else:
            optional[name] = p.default
    return optional, tuple(required)


def make_element(kind, parameters: Mapping[str, Any] | None = None, *,
                 start: float = 0.0, step: float | None = None, label: str = ""):
    """Create a connection element.

    Parameters
    ----------
    kind : str or type
        Registry name (``"delay"``, ``"deadzone"``, ``"gain"``, ``"saturation"``) or
        an element class.
    parameters : mapping, optional
        The element's parameters (as in the scenario file).
    start, step : float
        Communication grid [s]: start time and step ``H``, for elements that need it.
    label : str, optional
        Where the element sits (e.g. ``"plant.q1 -> plant.q1_del"``), used in its
        error messages.

    Raises
    ------
    KeyError
        Unknown element type or parameter (the message lists what is allowed).
    TypeError, ValueError
        Missing parameter or invalid value.
    """
    cls = element_class(kind)
    parameters = dict(parameters or {})
    optional, required = element_parameters(cls)
    unknown = sorted(set(parameters) - set(optional) - set(required))
    if unknown:
        allowed = ", ".join(list(required) + list(optional)) or "none"
        raise KeyError(f"element {cls.type_name!r} has no parameter {unknown[0]!r}; "
                       f"allowed: {allowed}")
    missing = [name for name in required if name not in parameters]
    if missing:
        raise TypeError(f"element {cls.type_name!r} needs parameter {missing[0]!r}")
    names = inspect.signature(cls.__init__).parameters
    grid = {"start": start, "step": step}
    parameters.update({k: v for k, v in grid.items() if k in names})
    element = cls(**parameters)
    element.label = label
    return element


def _number(name: str, value, *, positive: bool = False, nonnegative: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name} must be a number, got {value!r}")
    try:
        value = finite_real(name, value)
    except ParameterError:
        raise ValueError(f"{name} must be finite, got {value!r}") from None
    if positive and not value > 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and not value >= 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return value


class ConnectionElement:
    """Base class and contract of connection elements.

    Subclasses implement ``__call__(t, value)``; stateful ones set ``stateful = True``
    and override :meth:`reset`, :meth:`get_state` and :meth:`set_state`. Constructor
    keyword arguments are the element's scenario parameters; the arguments ``start``
    and ``step`` (if present) receive the communication grid [s].
    """

    stateful: ClassVar[bool] = False
    type_name: ClassVar[str] = "element"
    label: str = ""

    def __call__(self, t: float, value: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def reset(self) -> None:
        """Return to the state before the first call (no-op for stateless elements)."""

    def get_state(self) -> Any:
        """A copy of the internal state (``None`` for stateless elements)."""
        return None

    def set_state(self, state: Any) -> None:
        """Restore a state from :meth:`get_state`."""

    def native_form(self) -> tuple[str, tuple[float, ...]] | None:
        """The element as the C step runner evaluates it, or None: it calls ``__call__``.

        Returns
        -------
        (str, tuple of float) or None
            A kind of :data:`orchestration.cosim.native_steps.ELEMENT_KINDS` and its
            parameters (at most 4, in the order ``steps.c`` reads them), taken from this
            object; ``tests/test_native_steps.py`` checks both forms agree bit for bit.
        """
        return None

    def check_on_grid(self, start: float, step: float, n_steps: int) -> None:
        """Refuse, before the run, what the element would refuse on the grid ``start + k*step``.

        A stateful element (its output depends on past inputs and on ``t``, like a delay with
        ``tau(t)``) is called at every communication point ``k = 0 .. n_steps`` with the value
        0 and then reset, so its own checks (e.g. ``0 <= tau(t) <= max_delay``) run at load
        time. Stateless elements depend on the value only and were checked when built.

        Raises
        ------
        ElementError
            The first point the element refuses, or cannot evaluate.
        """
        if not self.stateful:
            return
        try:
            for k in range(n_steps + 1):
                t = start + k * step
                try:
                    self(t, 0.0)
                except (ArithmeticError, ValueError, TypeError) as exc:
                    if isinstance(exc, ElementError):
                        raise
                    raise ElementError(f"{self.type_name} on {self.label}: cannot be evaluated "
                                       f"at t = {t:.9g} s: {exc}") from None
        finally:
            self.reset()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.label}>"


@register_element("delay")
class TransportDelay(DelayLine, ConnectionElement):
    """Transport delay ``y(t) = x(t - tau(t))`` on the communication grid.

    The core's :class:`fmu_src.delay.DelayLine` as a connection element (the same class runs
    each channel of the ``TransportDelay`` FMU): the history holds the values delivered at the
    communication points ``t_j = start + j*H``; the delayed value is interpolated linearly
    between the two samples around ``t - tau(t)``, found by index arithmetic (O(1), no
    search). Before the first sample the initial function is constant: ``initial`` if given,
    else the first value delivered. Memory is the core's ring buffer of
    ``ceil(max_delay/H) + 2`` floats. This class adds the scenario parameters (``tau`` as
    text), their checks, and the element error type.

    Parameters
    ----------
    tau : float or str
        Delay [s]: a constant, or an expression of ``t`` [s] (safe arithmetic, see
        :func:`fmu_src.expressions.compile_expression`), e.g. ``"0.2*(1.1 + sin(t))"``.
    max_delay : float
        Upper bound of ``tau`` [s]; sizes the history (at most
        :data:`fmu_src.delay.MAX_SLOTS` points). ``tau(t)`` outside ``[0, max_delay]``
        raises :class:`~orchestration.errors.ElementError`.
    initial : float, optional
        Value of the constant initial function (default: the first value delivered).
    start, step : float
        Communication grid [s], supplied by the master.

    Notes
    -----
    A delay sampled at the communication points and held over the step differs from
    the plant's internal delay (interpolated at every RK4 stage) by O(H): that is the
    coupling error the ``paper-external-delay`` scenario measures.
    """

    stateful = True

    def __init__(self, tau, max_delay, initial=None, *, start=0.0, step=None):
        max_delay = _number("max_delay", max_delay, nonnegative=True)
        step = _number("step", step, positive=True)
        start = _number("start", start)
        initial = None if initial is None else _number("initial", initial)
        if isinstance(tau, str):
            self.tau_text = tau
            law = compile_expression(tau, ("t",))
        else:
            law = _number("tau", tau)
            self.tau_text = repr(law)
        super().__init__(law, max_delay, step, start, initial)

    def native_form(self):
        """``("delay", (step, start, max_delay, tau))``, ``tau`` NaN when it is an expression
        (the C step runner then tabulates this element's ``tau`` on the grid); the C step runner
        holds the state during its runs and hands it back (``get_state``/``set_state``)."""
        tau = math.nan if self.constant is None else self.constant
        return "delay", (self.step, self.start, self.max_delay, tau)

    def _refuse(self, exc) -> None:
        where = f" on {self.label}" if self.label else ""
        raise ElementError(f"delay{where}: {exc}") from None


@register_element("deadzone")
class DeadZoneElement(ConnectionElement):
    """Dead-zone nonlinearity of one channel (docs/MODEL.md §2).

    ``u = g_r(v)`` (default ``k_r*(v - b_r)``) for ``v >= b_r``, ``0`` inside
    ``(b_l, b_r)``, ``g_l(v)`` (default ``k_l*(v - b_l)``) for ``v <= b_l``.

    Parameters
    ----------
    b_l, b_r : float
        Break points [N.m], ``b_l < 0 < b_r``.
    k_l, k_r : float
        Slopes of the linear branches [-], ``> 0``.
    g_l, g_r : str, optional
        Nonlinear branches as expressions of ``v`` (empty: linear), checked for
        ``g(b) = 0`` by the core.
    """

    def __init__(self, b_l, b_r, k_l, k_r, g_l="", g_r=""):
        for name, text in (("g_l", g_l), ("g_r", g_r)):
            if not isinstance(text, str):
                raise TypeError(f"{name} must be a string (an expression of v), got {text!r}")
        self.channel = DeadZoneChannel(
            _number("b_l", b_l), _number("b_r", b_r), _number("k_l", k_l),
            _number("k_r", k_r), g_l, g_r,
        )
        self.channel.validate("")

    def native_form(self):
        """``("deadzone", (b_l, b_r, k_l, k_r))`` for linear branches; None with expressions."""
        c = self.channel
        if c.g_l.strip() or c.g_r.strip():
            return None
        return "deadzone", (c.b_l, c.b_r, c.k_l, c.k_r)

    def __call__(self, t: float, value: float) -> float:
        try:
            return self.channel(value)
        except (ArithmeticError, ValueError) as exc:
            raise ElementError(f"dead-zone on {self.label}: cannot evaluate at v = {value!r} "
                               f"(t = {t:.9g} s): {exc}") from None


@register_element("gain")
class Gain(ConnectionElement):
    """Multiply by a constant: ``y = k * x``.

    Parameters
    ----------
    k : float
        The gain (unit: output unit per input unit).
    """

    def __init__(self, k):
        self.k = _number("k", k)

    def native_form(self):
        """``("gain", (k,))``."""
        return "gain", (self.k,)

    def __call__(self, t: float, value: float) -> float:
        return self.k * value


@register_element("saturation")
class Saturation(ConnectionElement):
    """Clip to ``[lower, upper]`` (same unit as the signal).

    Parameters
    ----------
    lower, upper : float
        Bounds, ``lower < upper``; either may be ``-inf`` / ``inf`` in code (not in
        TOML, which the scenario validator keeps finite).
    """

    def __init__(self, lower, upper):
        self.lower = float(lower)
        self.upper = float(upper)
        if isinstance(lower, bool) or isinstance(upper, bool) or not self.lower < self.upper:
            raise ValueError(f"saturation needs lower < upper, got {lower!r}, {upper!r}")

    def native_form(self):
        """``("saturation", (lower, upper))``."""
        return "saturation", (self.lower, self.upper)

    def __call__(self, t: float, value: float) -> float:
        lower = self.lower
        if value < lower:
            return lower
        upper = self.upper
        return upper if value > upper else value
