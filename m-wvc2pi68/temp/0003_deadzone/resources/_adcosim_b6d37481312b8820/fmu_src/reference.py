"""The reference trajectory (MODEL.md §3): per joint ``A·sin(ω t + φ) + offset``.

The paper's reference is ``yd = (sin t, cos t)``, i.e. joint 2 has ``φ = π/2``.
"""

import math
from dataclasses import dataclass

from .errors import merge_flat, require_finite


@dataclass(frozen=True)
class SineReference:
    """One joint's reference ``y(t) = A·sin(ω t + φ) + offset`` with analytic derivatives.

    Parameters
    ----------
    amplitude : float
        A, rad.
    omega : float
        ω, rad/s.
    phase : float
        φ, rad.
    offset : float
        Constant offset, rad.
    """

    amplitude: float = 1.0
    omega: float = 1.0
    phase: float = 0.0
    offset: float = 0.0

    def validate(self, suffix=""):
        """Require finite values (reported as ``A1``, ``omega1``... with ``suffix="1"``)."""
        for field, name in (("amplitude", "A"), ("omega", "omega"), ("phase", "phi"), ("offset", "offset")):
            require_finite(name + suffix, getattr(self, field))
        return self

    def evaluate(self, t):
        """Return ``(y, y_dot, y_ddot)`` at time ``t`` (s): rad, rad/s, rad/s²."""
        a, w = self.amplitude, self.omega
        arg = w * t + self.phase
        s, c = math.sin(arg), math.cos(arg)
        return a * s + self.offset, a * w * c, -a * w * w * s


@dataclass(frozen=True)
class Reference:
    """The two-joint reference; defaults give the paper's ``(sin t, cos t)``."""

    joint1: SineReference = SineReference()
    joint2: SineReference = SineReference(phase=math.pi / 2)

    OUTPUTS = ("yd1", "yd2", "yd1_dot", "yd2_dot", "yd1_ddot", "yd2_ddot")

    @classmethod
    def from_flat(cls, values):
        """Build from FMU parameter names (``A1, omega1, phi1, offset1, A2, ...``);
        missing names keep the paper's values."""
        d = merge_flat("reference", cls().flat(), values)
        return cls(*(SineReference(d[f"A{i}"], d[f"omega{i}"], d[f"phi{i}"], d[f"offset{i}"]) for i in (1, 2)))

    def flat(self):
        """The parameters under their FMU names."""
        d = {}
        for i, j in ((1, self.joint1), (2, self.joint2)):
            d.update({f"A{i}": j.amplitude, f"omega{i}": j.omega, f"phi{i}": j.phase, f"offset{i}": j.offset})
        return d

    def validate(self):
        self.joint1.validate("1")
        self.joint2.validate("2")
        return self

    def outputs(self, t):
        """The six reference signals at ``t`` (s), in the order of :attr:`OUTPUTS`."""
        y1, yd1, ydd1 = self.joint1.evaluate(t)
        y2, yd2, ydd2 = self.joint2.evaluate(t)
        return y1, y2, yd1, yd2, ydd1, ydd2
