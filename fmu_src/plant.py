"""The 2-DOF manipulator with time-varying state delay (MODEL.md §1).

With ``c = m2·l1·l2`` and the delayed values ``q̃ = q(t − τ1(t))``, ``q̃d = qd(t − τ2(t))``::

    F(q̃, q̃d) = (−c·q̃d1·q̃d2·sin q̃2 − c·q̃d2·(q̃d1 + q̃d2)·sin q̃2,  c·q̃d1²·sin q̃2)
    B(q)  = [[(m1+m2)·l1² + m2·l2² + 2c·cos q2,  m2·l2² + c·cos q2],
             [ m2·l2² + c·cos q2,                m2·l2²          ]]
    Bd(q) = diag(2c·(cos q2 + 2),  m2·l2²·(1 + 0.5·sin q1))
    D(q)  = ((m1+m2)·l1·g·cos q2 + m2·l2·g·cos(q1+q2),  m2·l2·cos(q1+q2))

    "paper" form (default):  q̈ = B(q)⁻¹·F + Bd(q)⁻¹·(D + u)
    "physical" form [gap]:   q̈ = B(q)⁻¹·(F + D + u)

Integration [gap]: RK4 with the internal step ``h = H / ceil(H / max_step)``; the history of
``(q, qd)`` is kept at every internal step on a uniform grid and read back by linear
interpolation (constant initial function before the start time).
"""

import math
from dataclasses import dataclass

from .delay import PAPER_TAU1, PAPER_TAU2, DelayProfile
from .errors import NonFiniteStateError, merge_flat, require, require_finite, require_positive
from .stepping import SteppedPlant

DYNAMICS_FORMS = ("paper", "physical")
DELAY_SOURCES = ("internal", "external")
STATE_NAMES = ("q1", "q2", "qd1", "qd2")


@dataclass(frozen=True)
class ManipulatorParams:
    """Parameters of the delayed manipulator; defaults are the paper's.

    Parameters
    ----------
    m1, m2 : float
        Link masses, kg (> 0).
    l1, l2 : float
        Link lengths, m (> 0).
    g : float
        Gravitational acceleration, m/s² (>= 0).
    q1_0, q2_0 : float
        Initial joint angles, rad; also the history before the start time [gap].
    qd1_0, qd2_0 : float
        Initial joint rates, rad/s.
    tau1, tau2 : DelayProfile
        Delays of the positions and of the rates, s.
    max_step : float
        Upper bound of the internal RK4 step, s (> 0) [gap].
    dynamics_form : str
        ``"paper"`` or ``"physical"`` [gap].
    delay_source : str
        ``"internal"`` (own history) or ``"external"`` (delayed values as inputs) [gap].
    """

    m1: float = 6.0
    m2: float = 3.0
    l1: float = 0.8
    l2: float = 0.4
    g: float = 9.81
    q1_0: float = 0.3
    q2_0: float = 0.5
    qd1_0: float = 0.0
    qd2_0: float = 0.0
    tau1: DelayProfile = PAPER_TAU1
    tau2: DelayProfile = PAPER_TAU2
    max_step: float = 1e-3
    dynamics_form: str = "paper"
    delay_source: str = "internal"

    def validate(self):
        """Raise :class:`ParameterError` for the first value out of range."""
        for name in ("m1", "m2", "l1", "l2", "g", "q1_0", "q2_0", "qd1_0", "qd2_0", "max_step"):
            require_finite(name, getattr(self, name))
        require_positive(self, ("m1", "m2", "l1", "l2", "max_step"))
        require(self.g >= 0, "g", self.g, "g >= 0")
        self.tau1.validate("tau1")
        self.tau2.validate("tau2")
        require(self.dynamics_form in DYNAMICS_FORMS, "dynamics_form", self.dynamics_form,
                "one of " + ", ".join(DYNAMICS_FORMS))
        require(self.delay_source in DELAY_SOURCES, "delay_source", self.delay_source,
                "one of " + ", ".join(DELAY_SOURCES))
        return self

    @classmethod
    def from_flat(cls, values):
        """Build from FMU parameter names (``m1``, ``tau1_a``...); missing names keep defaults."""
        d = merge_flat("plant", cls().flat(), values)
        taus = {k: DelayProfile(d.pop(f"{k}_a"), d.pop(f"{k}_b"), d.pop(f"{k}_omega"), d.pop(f"{k}_phi"))
                for k in ("tau1", "tau2")}
        return cls(**d, **taus)

    def flat(self):
        """The parameters under their FMU names, in model-description order."""
        d = {name: getattr(self, name) for name in
             ("m1", "m2", "l1", "l2", "g", "q1_0", "q2_0", "qd1_0", "qd2_0")}
        for k, tau in (("tau1", self.tau1), ("tau2", self.tau2)):
            d.update({f"{k}_a": tau.a, f"{k}_b": tau.b, f"{k}_omega": tau.omega, f"{k}_phi": tau.phi})
        d.update(max_step=self.max_step, dynamics_form=self.dynamics_form, delay_source=self.delay_source)
        return d

    @property
    def initial_state(self):
        """``(q1, q2, qd1, qd2)`` at the start time."""
        return (float(self.q1_0), float(self.q2_0), float(self.qd1_0), float(self.qd2_0))


def inertia(p, q2):
    """``B(q)`` as ``(b11, b12, b22)`` (symmetric), kg·m²."""
    c = p.m2 * p.l1 * p.l2
    b22 = p.m2 * p.l2 * p.l2
    b12 = b22 + c * math.cos(q2)
    b11 = (p.m1 + p.m2) * p.l1 * p.l1 + b22 + 2.0 * c * math.cos(q2)
    return b11, b12, b22


def acceleration(p, q, q_del, qd_del, u):
    """Joint accelerations ``q̈`` (rad/s²) of the equation of motion, for one state.

    :func:`make_rhs` with the parameters bound for this one call (tests compare it with the
    analytic facts of the model). The current rates do not enter: the Coriolis terms of the
    paper's model use the delayed rates.

    Parameters
    ----------
    p : ManipulatorParams
    q : tuple of float
        Current angles (rad).
    q_del, qd_del : tuple of float
        Delayed angles ``q(t − τ1)`` (rad) and rates ``qd(t − τ2)`` (rad/s).
    u : tuple of float
        Input torques after the dead-zone, N·m.
    """
    return make_rhs(p)(q, q_del[1], qd_del[0], qd_del[1], u)


def make_rhs(p):
    """Return ``accel(q, q2_del, qd1_del, qd2_del, u) -> (q̈1, q̈2)`` with the parameters bound.

    Of the delayed state, F needs ``q̃2``, ``q̃d1`` and ``q̃d2`` only.
    """
    c = p.m2 * p.l1 * p.l2
    b22 = p.m2 * p.l2 * p.l2
    b11_0 = (p.m1 + p.m2) * p.l1 * p.l1 + b22
    two_c = 2.0 * c
    d1_0 = (p.m1 + p.m2) * p.l1 * p.g
    d2_g = p.m2 * p.l2 * p.g
    d2_0 = p.m2 * p.l2
    physical = p.dynamics_form == "physical"
    sin, cos = math.sin, math.cos

    def accel(q, q2_del, w1, w2, u):
        q1, q2 = q[0], q[1]
        s_del = sin(q2_del)
        f1 = -c * w1 * w2 * s_del - c * w2 * (w1 + w2) * s_del
        f2 = c * w1 * w1 * s_del
        cq2 = cos(q2)
        c12 = cos(q1 + q2)
        d1 = d1_0 * cq2 + d2_g * c12
        d2 = d2_0 * c12
        b11 = b11_0 + two_c * cq2
        b12 = b22 + c * cq2
        det = b11 * b22 - b12 * b12
        if physical:
            r1, r2 = f1 + d1 + u[0], f2 + d2 + u[1]
            return (b22 * r1 - b12 * r2) / det, (b11 * r2 - b12 * r1) / det
        a1 = (b22 * f1 - b12 * f2) / det
        a2 = (b11 * f2 - b12 * f1) / det
        bd1 = two_c * (cq2 + 2.0)
        bd2 = b22 * (1.0 + 0.5 * sin(q1))
        return a1 + (d1 + u[0]) / bd1, a2 + (d2 + u[1]) / bd2

    return accel


class ManipulatorPlant(SteppedPlant):
    """The delayed manipulator as a stepping model with explicit, serializable state.

    Parameters
    ----------
    params : ManipulatorParams
        Validated on construction.
    t0 : float
        Start time, s.
    """

    OUTPUTS = STATE_NAMES

    def __init__(self, params=ManipulatorParams(), t0=0.0):
        self.params = params.validate()
        self._accel = make_rhs(params)
        self._tau1 = params.tau1
        self._tau2 = params.tau2
        self._window = max(params.tau1.max_delay, params.tau2.max_delay)
        self._max_step = params.max_step
        self._external = params.delay_source == "external"
        self.reset(t0)

    def do_step(self, step, u, delayed=None):
        """Integrate over one communication step with the input held.

        Parameters
        ----------
        step : float
            Communication step H, s (> 0).
        u : sequence of float
            ``(u1, u2)``, N·m, held over the step.
        delayed : sequence of float, optional
            ``(q1_del, q2_del, qd1_del, qd2_del)`` held over the step; required when
            ``delay_source == "external"``, ignored otherwise.

        Raises
        ------
        NonFiniteStateError
            If the state becomes non-finite. The plant is then unusable until it is reset or
            a saved state is restored (as after ``fmi2Error``).
        """
        if not step > 0:
            raise ValueError(f"communication step must be > 0, got {step!r}")
        n, tail = self._substeps_for(step)
        accel = self._accel
        u = (float(u[0]), float(u[1]))
        for name, value in zip(("u1", "u2"), u):
            if not math.isfinite(value):
                raise NonFiniteStateError(self.time, name, value, "input torque")
        x = self.state
        if self.history is None:
            if delayed is None:
                raise ValueError("delay_source = 'external' needs the delayed values as inputs")
            q2_del, w1, w2 = delayed[1], delayed[2], delayed[3]

            def rhs(t, x):
                a1, a2 = accel(x, q2_del, w1, w2, u)
                return (x[2], x[3], a1, a2)

            push = None
        else:
            history = self.history
            locate = history.locate
            tau1, tau2 = self._tau1, self._tau2

            def rhs(t, x):
                p, n, f = locate(t - tau1(t))
                q2_del = p[1] + f * (n[1] - p[1])
                p, n, f = locate(t - tau2(t))
                w1 = p[2] + f * (n[2] - p[2])
                w2 = p[3] + f * (n[3] - p[3])
                a1, a2 = accel(x, q2_del, w1, w2, u)
                return (x[2], x[3], a1, a2)

            push = history.push
        self._integrate(rhs, x, n, tail, _diverged, _check_finite, push)


def _diverged(t, x, exc):
    """The error of a step from ``t`` that failed with ``exc``, naming the largest component of ``x``."""
    name = max(zip(x, STATE_NAMES), key=lambda pair: abs(pair[0]))[1]
    return NonFiniteStateError(t, name, x[STATE_NAMES.index(name)],
                               f"the state diverged ({exc}) in the step from this time; the largest component is named")


def _check_finite(x, t):
    """Raise :class:`NonFiniteStateError` naming the first non-finite component of ``x``."""
    total = x[0] + x[1] + x[2] + x[3]
    if total - total != 0.0:
        name = _first_non_finite(x)
        raise NonFiniteStateError(t, name, x[STATE_NAMES.index(name)] if name in STATE_NAMES else total)


def _first_non_finite(x):
    """Name of the first non-finite state component, else the name of the whole state."""
    for name, value in zip(STATE_NAMES, x):
        if not math.isfinite(value):
            return name
    return "(q1, q2, qd1, qd2)"
