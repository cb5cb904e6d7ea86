"""The input dead-zone between the controller output v and the plant torque u (MODEL.md §2).

Per channel, with break points ``b_l < 0 < b_r``::

    u = g_r(v)   if v >= b_r        (linear default: g_r(v) = k_r * (v - b_r))
    u = 0        if b_l < v < b_r
    u = g_l(v)   if v <= b_l        (linear default: g_l(v) = k_l * (v - b_l))

The paper allows smooth nonlinear branches; they are given as expressions of ``v`` (compiled
by :mod:`fmu_src.expressions`, never evaluated as code) and checked for ``g(b) = 0`` at their
break point [gap: the check and the expression form are ours].
"""

from dataclasses import dataclass

from .errors import ParameterError, merge_flat, require, require_finite
from .expressions import ExpressionError, compile_expression

_BREAK_TOLERANCE = 1e-9


@dataclass(frozen=True)
class DeadZoneChannel:
    """One dead-zone channel.

    Parameters
    ----------
    b_l : float
        Left break point, N·m; must be < 0.
    b_r : float
        Right break point, N·m; must be > 0.
    k_l : float
        Slope of the linear left branch, 1; must be > 0. Unused when ``g_l`` is given.
    k_r : float
        Slope of the linear right branch, 1; must be > 0. Unused when ``g_r`` is given.
    g_l : str
        Optional nonlinear left branch, an expression of ``v`` with ``g_l(b_l) = 0``.
    g_r : str
        Optional nonlinear right branch, an expression of ``v`` with ``g_r(b_r) = 0``.
    """

    b_l: float = -0.5
    b_r: float = 0.5
    k_l: float = 0.5
    k_r: float = 1.5
    g_l: str = ""
    g_r: str = ""

    def validate(self, prefix=""):
        """Check the parameters; raise :class:`ParameterError` naming ``prefix`` + field.

        ``prefix`` maps field names to FMU names: with ``prefix="1"`` the fields are reported as
        ``b1l, b1r, k1l, k1r, g1l, g1r`` (the paper's and the FMU's naming).
        """
        names = _names(prefix)
        for field in ("b_l", "b_r", "k_l", "k_r"):
            require_finite(names[field], getattr(self, field))
        require(self.b_l < 0, names["b_l"], self.b_l, f"{names['b_l']} < 0")
        require(self.b_r > 0, names["b_r"], self.b_r, f"{names['b_r']} > 0")
        require(self.k_l > 0, names["k_l"], self.k_l, f"{names['k_l']} > 0")
        require(self.k_r > 0, names["k_r"], self.k_r, f"{names['k_r']} > 0")
        for field, brk, g in (("g_l", self.b_l, self._left), ("g_r", self.b_r, self._right)):
            text = getattr(self, field)
            if not text.strip():
                continue
            try:  # the branch compiled once, in __post_init__
                if getattr(g, "error", None) is not None:
                    raise g.error
                at_break = g(brk)
            except (ExpressionError, ArithmeticError, ValueError) as exc:
                raise ParameterError(names[field], text, f"an expression of v ({exc})") from None
            if abs(at_break) > _BREAK_TOLERANCE * max(1.0, abs(brk)):
                raise ParameterError(
                    names[field], text, f"an expression of v with {names[field]}({brk!r}) = 0, got {at_break!r}"
                )
            side = 1.0 if field == "g_r" else -1.0
            for distance in (1e-3, 0.1, 1.0, 10.0):
                v = brk + side * distance * max(1.0, abs(brk))
                try:
                    value = float(g(v))
                except (ArithmeticError, ValueError, TypeError) as exc:
                    raise ParameterError(names[field], text,
                                         f"an expression of v defined on its branch; at v = {v!r}: {exc}") from None
                if value != value:
                    raise ParameterError(names[field], text, f"an expression of v; it is NaN at v = {v!r}")
        return self

    def __post_init__(self):
        object.__setattr__(self, "_left", _branch(self.g_l, self.k_l, self.b_l))
        object.__setattr__(self, "_right", _branch(self.g_r, self.k_r, self.b_r))

    def __call__(self, v):
        """Torque delivered to the plant for the commanded torque ``v`` (N·m)."""
        if v >= self.b_r:
            return self._right(v)
        if v <= self.b_l:
            return self._left(v)
        return 0.0


def _names(prefix):
    if not prefix:
        return {f: f for f in ("b_l", "b_r", "k_l", "k_r", "g_l", "g_r")}
    return {
        "b_l": f"b{prefix}l", "b_r": f"b{prefix}r", "k_l": f"k{prefix}l",
        "k_r": f"k{prefix}r", "g_l": f"g{prefix}l", "g_r": f"g{prefix}r",
    }


def _branch(text, slope, brk):
    """The branch function: the compiled expression, or the linear ``slope*(v - brk)``."""
    if text and text.strip():
        try:
            return compile_expression(text, ("v",))
        except ExpressionError as exc:
            return _refuse(text, exc)
    return lambda v: slope * (v - brk)


def _refuse(text, error):
    """A branch that did not compile; :meth:`DeadZoneChannel.validate` reports its ``error``."""

    def branch(v):
        raise ExpressionError(f"dead-zone branch {text!r} did not compile; call validate() first")

    branch.error = error

    return branch


PAPER_CHANNELS = (
    DeadZoneChannel(b_l=-0.5, b_r=0.5, k_l=0.5, k_r=1.5),
    DeadZoneChannel(b_l=-2.5, b_r=2.0, k_l=1.5, k_r=2.5),
)
"""The paper's dead-zones: joint 1 and joint 2."""


@dataclass(frozen=True)
class DeadZone:
    """Two dead-zone channels, one per joint.

    Parameters
    ----------
    channels : tuple of DeadZoneChannel
        Channel of joint 1, then joint 2. Defaults to the paper's values.
    """

    channels: tuple = PAPER_CHANNELS

    @classmethod
    def from_flat(cls, values):
        """Build from FMU parameter names (``b1l, b1r, k1l, k1r, g1l, g1r, b2l, ...``);
        missing names keep the paper's values."""
        d = merge_flat("dead-zone", cls().flat(), values)
        return cls(tuple(DeadZoneChannel(d[f"b{i}l"], d[f"b{i}r"], d[f"k{i}l"], d[f"k{i}r"], d[f"g{i}l"], d[f"g{i}r"])
                         for i in (1, 2)))

    def flat(self):
        """The parameters under their FMU names."""
        d = {}
        for i, c in enumerate(self.channels, start=1):
            d.update({f"b{i}l": c.b_l, f"b{i}r": c.b_r, f"k{i}l": c.k_l, f"k{i}r": c.k_r})
        for i, c in enumerate(self.channels, start=1):
            d.update({f"g{i}l": c.g_l, f"g{i}r": c.g_r})
        return d

    def validate(self):
        """Validate each channel, reported with the FMU names ``b1l``, ``b2r``..."""
        for i, channel in enumerate(self.channels, start=1):
            channel.validate(str(i))
        return self

    def __call__(self, v1, v2):
        """Torques ``(u1, u2)`` in N·m for the commands ``(v1, v2)``."""
        c1, c2 = self.channels
        return c1(v1), c2(v2)
