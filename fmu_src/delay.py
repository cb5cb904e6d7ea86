"""Time-varying delays and the delay history of the plant (MODEL.md §1).

:class:`DelayProfile` is ``τ(t) = a + b·sin(ω t + φ)`` [gap: the paper gives two such delays,
the parametrization is ours]. :class:`DelayHistory` stores a signal on a uniform time grid in
a ring buffer sized from the largest delay, and returns delayed values by linear
interpolation in O(1) (index arithmetic, no search), with a constant initial function before
the first stored time.
"""

import math
from dataclasses import dataclass

from .errors import require, require_finite


@dataclass(frozen=True)
class DelayProfile:
    """A time-varying delay ``τ(t) = a + b·sin(ω t + φ)``, in s.

    Parameters
    ----------
    a : float
        Mean delay, s; ``|b| <= a`` keeps ``τ >= 0``.
    b : float
        Amplitude of the variation, s.
    omega : float
        Angular frequency, rad/s; ``|b·ω| < 1`` is the paper's ``dτ/dt <= τ̄ < 1``.
    phi : float
        Phase, rad.
    """

    a: float = 0.22
    b: float = 0.2
    omega: float = 1.0
    phi: float = 0.0

    def validate(self, prefix="tau"):
        """Check ``τ(t) >= 0`` for all t and ``|dτ/dt| < 1``; names are ``prefix_a``..."""
        for field in ("a", "b", "omega", "phi"):
            require_finite(f"{prefix}_{field}", getattr(self, field))
        require(self.a >= 0, f"{prefix}_a", self.a, f"{prefix}_a >= 0")
        require(abs(self.b) <= self.a, f"{prefix}_b", self.b,
                f"|{prefix}_b| <= {prefix}_a = {self.a!r} (the delay must stay >= 0)")
        require(abs(self.b * self.omega) < 1, f"{prefix}_omega", self.omega,
                f"|{prefix}_b * {prefix}_omega| < 1 (delay rate below 1), here {prefix}_b = {self.b!r}")
        return self

    @property
    def max_delay(self):
        """Largest value ``τ`` can take, s."""
        return self.a + abs(self.b)

    def __call__(self, t):
        """``τ(t)`` in s."""
        return self.a + self.b * math.sin(self.omega * t + self.phi)


PAPER_TAU1 = DelayProfile(a=0.22, b=0.2, omega=1.0, phi=0.0)
"""Position delay of the paper: ``τ1(t) = 0.2(1.1 + sin t)``."""
PAPER_TAU2 = DelayProfile(a=1.0, b=0.5, omega=1.0, phi=-math.pi / 2)
"""Rate delay of the paper: ``τ2(t) = 1 − 0.5 cos t``."""


class DelayHistory:
    """Past values of a vector signal on the grid ``t0 + k·h``, in a ring buffer.

    The buffer holds ``ceil(window / h) + 3`` points, enough for any look-up at most
    ``window`` seconds behind the newest point plus one step ahead of it (the stages of a
    Runge-Kutta step), so memory stays bounded however long the run.

    Parameters
    ----------
    initial : sequence of float
        Value at ``t0``; also the constant initial function for ``t < t0``.
    t0 : float
        Time of the first point, s.
    h : float
        Grid spacing, s (> 0).
    window : float
        Largest delay that will be looked up, s (>= 0).
    """

    def __init__(self, initial, t0, h, window):
        if not h > 0:
            raise ValueError(f"history grid step must be > 0, got {h!r}")
        self.t0 = float(t0)
        self.h = float(h)
        self.size = int(math.ceil(window / h)) + 3
        first = tuple(float(v) for v in initial)
        self.initial = first
        self.buffer = [first] * self.size
        self.newest = 0

    def push(self, value):
        """Append the value at the next grid time ``t0 + (newest + 1)·h``."""
        self.newest += 1
        self.buffer[self.newest % self.size] = value

    def locate(self, t):
        """The stored points around time ``t`` (s) and the fraction between them.

        Returns ``(p, n, f)`` such that the value at ``t`` is ``p + f·(n − p)`` per component:
        the initial value before ``t0``, the newest value after the newest point (a delay
        shorter than one grid step is resolved to that step). O(1): index arithmetic only.
        """
        x = (t - self.t0) / self.h
        if x <= 0.0:
            return self.initial, self.initial, 0.0
        k = int(x)
        newest = self.newest
        size = self.size
        if k >= newest:
            last = self.buffer[newest % size]
            return last, last, 0.0
        return self.buffer[k % size], self.buffer[(k + 1) % size], x - k

    def sample(self, t):
        """Linearly interpolated value at time ``t`` (s), every component (see :meth:`locate`)."""
        p, n, f = self.locate(t)
        return [a + f * (b - a) for a, b in zip(p, n)]

    def get_state(self):
        """JSON-able state: grid, buffer and newest index."""
        return {
            "t0": self.t0, "h": self.h, "size": self.size, "newest": self.newest,
            "initial": list(self.initial), "buffer": [list(v) for v in self.buffer],
        }

    @classmethod
    def from_state(cls, state):
        """Rebuild a history from :meth:`get_state` output."""
        self = cls.__new__(cls)
        self.t0 = state["t0"]
        self.h = state["h"]
        self.size = state["size"]
        self.newest = state["newest"]
        self.initial = tuple(state["initial"])
        self.buffer = [tuple(v) for v in state["buffer"]]
        return self
