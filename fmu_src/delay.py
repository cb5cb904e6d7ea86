"""Time-varying delays: the one ring buffer, the plant's history and the sampled delay line.

:class:`DelayProfile` is ``τ(t) = a + b·sin(ω t + φ)`` [gap: the paper gives two such delays,
the parametrization is ours]. :class:`RingBuffer` is the project's only delay buffer: the
values of a signal at consecutive grid indices, the last ``size`` of them, addressed by
index arithmetic (O(1), no search) with a constant initial function before the first index.
Two users share it:

- :class:`DelayHistory`, the plant's internal history on its RK4 grid, looked up at any time
  (the stages of a step), ``ceil(window / h) + 3`` slots;
- :class:`DelayLine`, a transport delay ``y(t_k) = x(t_k − τ(t_k))`` of a signal sampled at
  communication points, ``ceil(max_delay / H) + 2`` slots: the numerics of the ``delay``
  connection element and of every channel of the ``TransportDelay`` FMU.

Both interpolate linearly between the two stored points around the delayed time.
"""

import math
from dataclasses import dataclass

from .errors import require, require_finite

BOUND_ULPS = 4
"""A delay at its bound is compared with a slack of this many ulps of the bound: ``0.1 +
0.05*cos(2*t)`` at t = 0 is 0.15000000000000002, one ulp above ``tau_max = 0.15``."""


def bound_limit(bound: float) -> float:
    """The largest delay taken as within ``bound``: ``bound`` + :data:`BOUND_ULPS` ulps."""
    return bound + BOUND_ULPS * math.ulp(bound)


def within_bound(tau: float, bound: float) -> bool:
    """``0 <= tau <= bound`` up to :data:`BOUND_ULPS` ulps of ``bound`` (round-off, not a
    longer delay: the histories keep two slots beyond their bound)."""
    return 0.0 <= tau <= bound_limit(bound)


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


MAX_SLOTS = 10_000_000
"""Largest ring buffer (points) a delay may ask for: 80 MB of references; a longer delay or a
finer grid is refused (``max_delay / step`` beyond this is a typo, e.g. ``max_delay = 1e12``)."""


def ring_slots(window, h, extra, name="max_delay"):
    """Slots of a ring buffer covering ``window`` seconds on a grid of step ``h``.

    ``ceil(window / h − 1e-9) + extra``; the ``1e-9`` keeps a window that is a whole number
    of steps from rounding up one slot.

    Raises
    ------
    ParameterError
        (named ``name``) if ``window`` is not finite and >= 0, or the buffer would exceed
        :data:`MAX_SLOTS`.
    """
    require_finite(name, window)
    require(window >= 0.0, name, window, f"{name} >= 0")
    ratio = window / h
    require(ratio <= MAX_SLOTS, name, window,
            f"{name} / step <= {MAX_SLOTS} (here step = {h!r} s: a history of "
            f"{ratio:.3g} points; shorten {name} or lengthen the step)")
    return int(math.ceil(ratio - 1e-9)) + extra


class RingBuffer:
    """The values of a signal at consecutive grid indices ``k``, the newest ``size`` of them.

    The one delay buffer of the project (see the module docstring). ``slots[k % size]`` holds
    the value at index ``k`` once it was written; every slot starts as ``fill``, the constant
    initial function. Values are opaque (floats, or tuples for a vector signal).

    Parameters
    ----------
    size : int
        Number of slots (>= 1).
    fill : object
        Initial content of every slot.
    """

    __slots__ = ("size", "slots")

    def __init__(self, size, fill):
        if not 1 <= size <= MAX_SLOTS + 3:
            raise ValueError(f"ring buffer size must be in [1, {MAX_SLOTS + 3}], got {size!r}")
        self.size = int(size)
        self.slots = [fill] * self.size

    def put(self, k, value):
        """Store ``value`` at grid index ``k`` (overwrites index ``k − size``)."""
        self.slots[k % self.size] = value

    def get(self, k):
        """The value stored at grid index ``k`` (valid for the newest ``size`` indices)."""
        return self.slots[k % self.size]

    def get_state(self):
        """A copy of the slots (a list)."""
        return list(self.slots)

    def set_state(self, slots):
        """Restore :meth:`get_state` output (the same size), in place: ``slots`` keeps its identity."""
        if len(slots) != self.size:
            raise ValueError(f"ring buffer state holds {len(slots)} slots, expected {self.size}")
        self.slots[:] = slots


class DelayHistory:
    """Past values of a vector signal on the grid ``t0 + k·h``, in a ring buffer.

    The buffer holds ``ceil(window / h) + 3`` points, enough for any look-up at most
    ``window`` seconds behind the newest point plus one step ahead of it (the stages of a
    Runge-Kutta step), so memory stays bounded however long the run.

    The points live in a :class:`RingBuffer`; ``buffer`` is its slot list.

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
        self.ring = RingBuffer(self.size, first)
        self.buffer = self.ring.slots
        self.newest = 0

    def push(self, value):
        """Append the value at the next grid time ``t0 + (newest + 1)·h``."""
        self.newest += 1
        self.ring.put(self.newest, value)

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
        self.ring = RingBuffer(self.size, self.initial)
        self.ring.set_state([tuple(v) for v in state["buffer"]])
        self.buffer = self.ring.slots
        return self


class DelayOutOfRange(ValueError):
    """``τ(t)`` left ``[0, max_delay]`` at a communication point.

    Parameters
    ----------
    time : float
        Communication time, s.
    tau : float
        The delay there, s.
    max_delay : float
        The bound, s.
    """

    def __init__(self, time, tau, max_delay):
        self.time = time
        self.tau = tau
        self.max_delay = max_delay
        super().__init__(f"tau(t) = {tau!r} s at t = {time:.9g} s is outside "
                         f"[0, max_delay = {max_delay!r} s]")


class DelayLine:
    """Transport delay ``y(t_k) = x(t_k − τ(t_k))`` of a signal sampled at ``t_k = start + k·step``.

    Each call delivers the sample at one communication point and returns the delayed value,
    interpolated linearly between the two samples around ``t_k − τ(t_k)`` (index arithmetic,
    O(1)). Before the first sample the initial function is constant: ``initial`` if given,
    else the first value delivered. A point may be delivered again (the later value replaces
    the earlier one); points must otherwise be consecutive. Memory: a :class:`RingBuffer` of
    ``ceil(max_delay / step − 1e-9) + 2`` floats. The numerics of the ``delay`` connection
    element and of each channel of the ``TransportDelay`` FMU.

    Parameters
    ----------
    tau : callable or float
        ``τ(t)`` in s as a function of ``t`` in s (e.g. from
        :func:`fmu_src.expressions.compile_expression`), or a constant (checked here).
    max_delay : float
        Upper bound of ``τ``, s (finite, >= 0); sizes the buffer.
    step : float
        Communication step ``H``, s (> 0).
    start : float
        Time of grid index 0, s.
    initial : float or None
        Value of the constant initial function (None: the first value delivered).

    Raises
    ------
    ParameterError
        ``max_delay`` not finite and >= 0, or a buffer beyond :data:`MAX_SLOTS`.
    DelayOutOfRange
        A constant ``tau`` outside ``[0, max_delay]``.
    """

    def __init__(self, tau, max_delay, step, start=0.0, initial=None):
        require_finite("step", step)
        require(step > 0.0, "step", step, "step > 0")
        self.step = float(step)
        self.start = float(start)
        self.capacity = ring_slots(max_delay, self.step, 2)
        self.max_delay = float(max_delay)
        self.initial = None if initial is None else float(initial)
        if callable(tau):
            self.tau = tau
            self.constant = None
        else:
            value = float(tau)
            self.tau = lambda t, value=value: value
            self.constant = value
            self.check(self.start, value)
        self.reset()

    def check(self, t, tau):
        """Refuse (:meth:`_refuse`) ``tau`` unless ``0 <= tau <= max_delay`` (:func:`within_bound`)."""
        try:
            self.check_bounds(t, tau, self.max_delay)
        except DelayOutOfRange as exc:
            self._refuse(exc)

    def _refuse(self, exc):
        """Raise ``exc`` (a :class:`DelayOutOfRange` or ``ValueError``); users may translate it."""
        raise exc

    @staticmethod
    def check_bounds(t, tau, max_delay):
        """Raise :class:`DelayOutOfRange` unless ``0 <= tau <= max_delay`` (:func:`within_bound`)."""
        if not within_bound(tau, max_delay):
            raise DelayOutOfRange(t, tau, max_delay)

    def reset(self):
        """Back to the state before the first sample."""
        self.ring = RingBuffer(self.capacity, 0.0)
        self._slots = self.ring.slots  # the hot path indexes the slot list directly
        self.first = -1  # grid index of the first sample; -1 before any
        self.last = -1
        self.phi = self.initial

    def __call__(self, t, value):
        """Deliver ``value`` at the communication point ``t`` (s); the delayed value there.

        Raises
        ------
        DelayOutOfRange
            ``τ(t)`` outside ``[0, max_delay]``.
        ValueError
            ``t`` is neither the last point again nor the next one.

        Both go through :meth:`_refuse`, which a subclass may override (the connection
        element raises its own error type, naming the connection).
        """
        step = self.step
        k = int((t - self.start) / step + 0.5)
        buffer = self._slots
        cap = self.capacity
        last = self.last
        if last < 0:
            self.first = k
            if self.phi is None:
                self.phi = value
        elif k != last + 1 and k != last:
            self._refuse(ValueError(f"called at grid index {k} after {last}; communication points "
                                    "must be consecutive"))
        buffer[k % cap] = value
        self.last = k
        tau = self.constant
        if tau is None:
            tau = self.tau(t)
            if not 0.0 <= tau <= self.max_delay:
                self.check(t, tau)
        s = k - tau / step
        j = math.floor(s)
        if j < self.first:
            return self.phi
        x0 = buffer[j % cap]
        frac = s - j
        if frac == 0.0:
            return x0
        return x0 + frac * (buffer[(j + 1) % cap] - x0)

    def get_state(self):
        """JSON-able state: the ring buffer's slots, first and last index, initial value."""
        return {"buffer": self.ring.get_state(), "first": self.first, "last": self.last,
                "phi": self.phi}

    def set_state(self, state):
        """Restore :meth:`get_state` output."""
        self.ring.set_state(state["buffer"])
        self.first = state["first"]
        self.last = state["last"]
        self.phi = state["phi"]
