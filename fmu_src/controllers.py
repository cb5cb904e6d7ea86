"""Sampled-data control laws: the direct adaptive controller (A), PD (B), neural baseline (C).

Every law follows MODEL.md §7: at a communication point it computes its outputs from its
current inputs and states (:meth:`SampledDataLaw.output`, pure), holds them over the step, and
advances its adaptive states by forward Euler with the inputs of that point
(:meth:`SampledDataLaw.update`). The inputs are always the ten signals of :data:`INPUTS`.

Parameter dataclasses use the FMU parameter names as field names, so the FMI shell and the
scenario files need no mapping table.
"""

import math
import random
from dataclasses import asdict, dataclass, fields

from .errors import ParameterError, merge_flat, require, require_finite, require_nonnegative, require_positive

INPUTS = ("q1", "q2", "qd1", "qd2", "yd1", "yd2", "yd1_dot", "yd2_dot", "yd1_ddot", "yd2_ddot")
"""Inputs of every law: joint angles (rad), rates (rad/s), reference and its derivatives."""


def sgn(x):
    """Sign with ``sgn(0) = 0``."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def sat(s1, s2, eps):
    """Vector saturation: ``s/eps`` if ``‖s‖ <= eps``, else ``s/‖s‖`` (unit vector)."""
    norm = math.sqrt(s1 * s1 + s2 * s2)
    if norm <= eps:
        return s1 / eps, s2 / eps
    return s1 / norm, s2 / norm


class FlatParams:
    """Mixin of the law parameter dataclasses: their fields already carry the FMU names."""

    @classmethod
    def from_flat(cls, values):
        """Build from FMU parameter names; missing names keep the defaults."""
        return cls(**merge_flat(cls.__name__, cls().flat(), values))

    def flat(self):
        """The parameters under their FMU names."""
        return asdict(self)


def _require_all_finite(params):
    for f in fields(params):
        value = getattr(params, f.name)
        if isinstance(value, float) or (isinstance(value, int) and not isinstance(value, bool)):
            require_finite(f.name, value)


class SampledDataLaw:
    """Contract of a control law with explicit state.

    Implementers define ``OUTPUTS`` (``v1, v2`` first), ``USES`` (the inputs the outputs depend
    on, for the model description's dependencies), :meth:`output`, :meth:`update` (when the
    law has adaptive states) and :meth:`reset`. State is exposed as a JSON-able dict.
    """

    OUTPUTS = ("v1", "v2")
    USES = INPUTS

    def __init__(self, params):
        self.params = params.validate()
        self.steps = 0
        self.reset()

    def reset(self):
        """Back to the initial adaptive state."""
        self.steps = 0

    def output(self, x):
        """Outputs (see ``OUTPUTS``) for the ten inputs ``x`` in the order of :data:`INPUTS`."""
        raise NotImplementedError

    def update(self, x, step):
        """Advance the adaptive states over ``step`` (s) by forward Euler with inputs ``x``."""
        self.steps += 1

    def get_state(self):
        """JSON-able snapshot of the state."""
        return {"steps": self.steps}

    def set_state(self, state):
        """Restore a snapshot taken by :meth:`get_state`."""
        self.steps = state["steps"]


# --------------------------------------------------------------------------------------------
# Controller A: the direct adaptive controller (MODEL.md §4)


@dataclass(frozen=True)
class AdaptiveParams(FlatParams):
    """Parameters of the direct adaptive controller; defaults are the paper's.

    Parameters
    ----------
    lambda1, lambda2 : float
        Sliding-surface slopes λ, 1/s (> 0).
    gamma1 : float
        γ1 of the robust gain ρ, N·m (>= 0).
    gamma2 : float
        γ2 of ρ, 1 (>= 0, with ``gamma2 * max(1/beta_i) < 1``).
    Omega1, Omega2 : float
        Adaptation gains Ω (>= 0).
    K1_1, K1_2 : float
        Feedback gains K1 (>= 0).
    beta1, beta2 : float
        Lower bounds β0 of the input gains (> 0).
    alpha : float
        α = α11 = α22 (> 0).
    eps_s : float
        Boundary layer ε of the saturation, rad/s (> 0).
    tau_bar : float
        Bound τ̄ of the delay rate, 1 (0 <= τ̄ < 1).
    W_hat1_0, W_hat2_0 : float
        Initial adaptive weights Ŵ(0).
    c_rho1, c_rho2 : float
        [gap] ϱ_i2 = c_ϱi·‖qd‖² (>= 0; 0 removes the Υ term). Default 2·m2·l1·l2 = 1.92.
    eps_Y : float
        [gap] regularization of 1/s_i in Υ, rad/s (> 0).
    """

    lambda1: float = 10.0
    lambda2: float = 5.0
    gamma1: float = 7.2
    gamma2: float = 0.2
    Omega1: float = 0.02
    Omega2: float = 0.1
    K1_1: float = 10.0
    K1_2: float = 5.0
    beta1: float = 0.3
    beta2: float = 1.1
    alpha: float = 14.0
    eps_s: float = 0.2
    tau_bar: float = 0.6
    W_hat1_0: float = -0.1
    W_hat2_0: float = 1.0
    c_rho1: float = 1.92
    c_rho2: float = 1.92
    eps_Y: float = 0.05

    def validate(self):
        """Raise :class:`ParameterError` for the first value out of range."""
        _require_all_finite(self)
        require_positive(self, ("lambda1", "lambda2", "beta1", "beta2", "alpha", "eps_s", "eps_Y"))
        require_nonnegative(self, ("gamma1", "gamma2", "Omega1", "Omega2", "K1_1", "K1_2", "c_rho1", "c_rho2"))
        require(0 <= self.tau_bar < 1, "tau_bar", self.tau_bar, "0 <= tau_bar < 1")
        if self.rho_denominator <= 0:
            raise ParameterError(
                "gamma2", self.gamma2,
                f"gamma2 * max(1/beta1, 1/beta2) < 1, here max(1/beta) = {self.max_inv_beta!r}"
                f" (rho denominator {self.rho_denominator!r} <= 0)",
            )
        return self

    @property
    def max_inv_beta(self):
        return max(1.0 / self.beta1, 1.0 / self.beta2)

    @property
    def rho_denominator(self):
        """``1 − γ2·max_i(1/β_i)``; the law needs it > 0."""
        return 1.0 - self.gamma2 * self.max_inv_beta


class AdaptiveLaw(SampledDataLaw):
    """The direct adaptive controller of Li, Chen, Fu, Sun for n = 2, m = 2 (MODEL.md §4).

    Outputs: ``v1, v2`` (N·m), tracking errors ``e1, e2`` (rad), sliding variables ``s1, s2``
    (rad/s) and adaptive weights ``W_hat1, W_hat2``.
    """

    OUTPUTS = ("v1", "v2", "e1", "e2", "s1", "s2", "W_hat1", "W_hat2")

    def reset(self):
        super().reset()
        self.W = [float(self.params.W_hat1_0), float(self.params.W_hat2_0)]

    def _signals(self, x):
        """Errors ``e``, sliding variables ``s`` and regressors ``Ψ`` for inputs ``x``."""
        p = self.params
        q1, q2, qd1, qd2, yd1, yd2, yd1_dot, yd2_dot, yd1_ddot, yd2_ddot = x
        lam1, lam2 = p.lambda1, p.lambda2
        e1, e2 = q1 - yd1, q2 - yd2
        ed1, ed2 = qd1 - yd1_dot, qd2 - yd2_dot
        s1, s2 = ed1 + lam1 * e1, ed2 + lam2 * e2
        nu1, nu2 = -yd1_ddot + lam1 * ed1, -yd2_ddot + lam2 * ed2
        phi1 = math.cos(q2) + 2.0
        phi2 = 1.0 + 0.5 * math.sin(q1)
        phid1 = -math.sin(q2) * qd2
        phid2 = 0.5 * math.cos(q1) * qd1
        psi1 = phi1 * nu1 + 0.5 * phid1 * s1
        psi2 = phi2 * nu2 + 0.5 * phid2 * s2
        return e1, e2, s1, s2, psi1, psi2

    def output(self, x):
        p = self.params
        e1, e2, s1, s2, psi1, psi2 = self._signals(x)
        W1, W2 = self.W
        rate2 = x[2] * x[2] + x[3] * x[3]
        r1 = (p.c_rho1 * rate2) ** 2
        r2 = (p.c_rho2 * rate2) ** 2
        scale = 2.0 * (1.0 - p.tau_bar) * p.alpha
        ups1 = r1 / scale * s1 / (s1 * s1 + p.eps_Y * p.eps_Y)
        ups2 = r2 / scale * s2 / (s2 * s2 + p.eps_Y * p.eps_Y)
        half_m_alpha = 0.5 * 2 * p.alpha
        u1_1 = -((p.K1_1 + half_m_alpha) * abs(s1) + abs(W1 * psi1) + abs(ups1)) / p.beta1
        u1_2 = -((p.K1_2 + half_m_alpha) * abs(s2) + abs(W2 * psi2) + abs(ups2)) / p.beta2
        rho = (p.gamma1 + p.gamma2 * math.sqrt(u1_1 * u1_1 + u1_2 * u1_2)) / p.rho_denominator
        sat1, sat2 = sat(s1, s2, p.eps_s)
        v1 = sgn(s1) * u1_1 - sat1 * rho / p.beta1
        v2 = sgn(s2) * u1_2 - sat2 * rho / p.beta2
        return v1, v2, e1, e2, s1, s2, W1, W2

    def update(self, x, step):
        p = self.params
        _, _, s1, s2, psi1, psi2 = self._signals(x)
        W = self.W
        self.W = [W[0] + step * (p.Omega1 * psi1 * p.alpha * s1),
                  W[1] + step * (p.Omega2 * psi2 * p.alpha * s2)]
        self.steps += 1

    def get_state(self):
        return {"steps": self.steps, "W": list(self.W)}

    def set_state(self, state):
        self.steps = state["steps"]
        self.W = [float(w) for w in state["W"]]


# --------------------------------------------------------------------------------------------
# Controller B: PD (MODEL.md §5)


@dataclass(frozen=True)
class PDParams(FlatParams):
    """PD gains; defaults are the paper's.

    Parameters
    ----------
    Kp1, Kp2 : float
        Proportional gains, N·m/rad (>= 0).
    Kd1, Kd2 : float
        Derivative gains, N·m·s/rad (>= 0).
    """

    Kp1: float = 45.0
    Kp2: float = 35.0
    Kd1: float = 10.0
    Kd2: float = 10.0

    def validate(self):
        _require_all_finite(self)
        require_nonnegative(self, [f.name for f in fields(self)])
        return self


class PDLaw(SampledDataLaw):
    """``v = −Kp∘e − Kd∘ė`` (MODEL.md §5). Outputs ``v1, v2`` (N·m), ``e1, e2`` (rad)."""

    OUTPUTS = ("v1", "v2", "e1", "e2")
    USES = ("q1", "q2", "qd1", "qd2", "yd1", "yd2", "yd1_dot", "yd2_dot")

    def output(self, x):
        p = self.params
        e1, e2 = x[0] - x[4], x[1] - x[5]
        ed1, ed2 = x[2] - x[6], x[3] - x[7]
        return -p.Kp1 * e1 - p.Kd1 * ed1, -p.Kp2 * e2 - p.Kd2 * ed2, e1, e2


# --------------------------------------------------------------------------------------------
# Controller C: adaptive neural baseline, a reconstruction after Zhang & Ge 2007 (MODEL.md §6)


@dataclass(frozen=True)
class NeuralParams(FlatParams):
    """Parameters of the neural baseline; defaults are the seed paper's values.

    [gap] The law is our reconstruction of Zhang & Ge (Automatica 2007), whose text we do not
    have; see MODEL.md §6.

    Parameters
    ----------
    lambda1, lambda2 : float
        Sliding-surface slopes λ, 1/s (> 0).
    k1_1, k1_2 : float
        Linear feedback gains k_i1 (>= 0).
    k3_1, k3_2 : float
        Robustifying gains k_i3 (>= 0).
    eta1, eta2 : float
        Widths η_i of ``tanh(s/η)``, rad/s (> 0).
    gamma0_1, gamma0_2 : float
        Adaptation gains γ_i0 of ψ̂ (>= 0).
    c_s1, c_s2 : float
        Half-widths of the exclusion band around s_i = 0, rad/s (>= 0).
    sigma1, sigma2 : float
        σ-modification of ψ̂ (>= 0).
    sigma_w, sigma_v : float
        σ-modifications of Ŵ and V̂ (>= 0).
    Gamma_w, Gamma_v : float
        Adaptation gains Γ_w, Γ_v (scalar multiples of the identity, >= 0).
    n_hidden : int
        Hidden nodes per joint network (>= 1).
    seed1, seed2 : int
        Seeds of ``random.Random`` for the initial V̂ of each joint.
    """

    lambda1: float = 7.5
    lambda2: float = 5.0
    k1_1: float = 3.0
    k1_2: float = 3.2
    k3_1: float = 0.02
    k3_2: float = 0.02
    eta1: float = 0.15
    eta2: float = 0.2
    gamma0_1: float = 3.5
    gamma0_2: float = 3.5
    c_s1: float = 0.1
    c_s2: float = 0.1
    sigma1: float = 0.01
    sigma2: float = 0.01
    sigma_w: float = 0.1
    sigma_v: float = 0.01
    Gamma_w: float = 2.5
    Gamma_v: float = 15.0
    n_hidden: int = 10
    seed1: int = 1
    seed2: int = 2

    def validate(self):
        _require_all_finite(self)
        require_positive(self, ("lambda1", "lambda2", "eta1", "eta2"))
        require_nonnegative(self, ("k1_1", "k1_2", "k3_1", "k3_2", "gamma0_1", "gamma0_2", "c_s1", "c_s2",
                                   "sigma1", "sigma2", "sigma_w", "sigma_v", "Gamma_w", "Gamma_v"))
        for name in ("n_hidden", "seed1", "seed2"):
            value = getattr(self, name)
            require(isinstance(value, int) and not isinstance(value, bool), name, value, f"{name} an integer")
        require(1 <= self.n_hidden <= 1000, "n_hidden", self.n_hidden, "1 <= n_hidden <= 1000")
        return self

    def joint(self, i):
        """The per-joint values of joint ``i`` (1 or 2) as a dict."""
        d = asdict(self)
        return {
            "lam": d[f"lambda{i}"], "k1": d[f"k1_{i}"], "k3": d[f"k3_{i}"], "eta": d[f"eta{i}"],
            "gamma0": d[f"gamma0_{i}"], "c_s": d[f"c_s{i}"], "sigma": d[f"sigma{i}"],
        }


N_NET_INPUTS = 6
"""Inputs of each joint network: q1, q2, qd1, qd2, ν_i and the bias 1."""


def initial_input_weights(seed, n_hidden):
    """``V̂(0)`` as a 6 × n_hidden nested list, uniform in [−0.5, 0.5] (MODEL.md §6 order)."""
    rng = random.Random(seed)
    return [[rng.uniform(-0.5, 0.5) for _ in range(n_hidden)] for _ in range(N_NET_INPUTS)]


def sigmoid(a):
    """Logistic function, without overflow for large ``|a|``."""
    if a >= 0.0:
        return 1.0 / (1.0 + math.exp(-a))
    z = math.exp(a)
    return z / (1.0 + z)


class NeuralLaw(SampledDataLaw):
    """The adaptive neural baseline (MODEL.md §6), one network per joint.

    Outputs ``v1, v2`` (N·m), ``e1, e2`` (rad), ``s1, s2`` (rad/s), the norms ``W_hat1,
    W_hat2`` of the output weights and the robust gains ``psi_hat1, psi_hat2``.
    """

    OUTPUTS = ("v1", "v2", "e1", "e2", "s1", "s2", "W_hat1", "W_hat2", "psi_hat1", "psi_hat2")

    def __init__(self, params):
        self._joints = (params.joint(1), params.joint(2))
        super().__init__(params)

    def reset(self):
        super().reset()
        p = self.params
        n = p.n_hidden
        self.W = [[0.0] * n, [0.0] * n]
        self.V = [initial_input_weights(p.seed1, n), initial_input_weights(p.seed2, n)]
        self.psi = [0.0, 0.0]
        self._cache = None

    def _joint_signals(self, x, i):
        """``(e, s, z, a, S, S')`` of joint ``i`` (0 or 1)."""
        lam = self._joints[i]["lam"]
        e = x[i] - x[4 + i]
        ed = x[2 + i] - x[6 + i]
        s = ed + lam * e
        nu = -x[8 + i] + lam * ed
        z = (x[0], x[1], x[2], x[3], nu, 1.0)
        z0, z1, z2, z3, z4, z5 = z
        a = [z0 * v0 + z1 * v1 + z2 * v2 + z3 * v3 + z4 * v4 + z5 * v5
             for v0, v1, v2, v3, v4, v5 in zip(*self.V[i])]
        S = [sigmoid(ak) for ak in a]
        dS = [sk * (1.0 - sk) for sk in S]
        return e, s, z, a, S, dS

    def _signals(self, x):
        """Both joints' signals for inputs ``x``, computed once per communication point.

        :meth:`output` and :meth:`update` of the same point see the same inputs and states;
        the cache is keyed on both and dropped when the states change.
        """
        cache = self._cache
        if cache is not None and cache[0] == x:
            return cache[1]
        signals = (self._joint_signals(x, 0), self._joint_signals(x, 1))
        self._cache = (x, signals)
        return signals

    def _joint_output(self, signals, i):
        c = self._joints[i]
        e, s, z, a, S, dS = signals[i]
        if abs(s) < c["c_s"]:
            return e, s, c["k1"] * s
        W = self.W[i]
        z2 = sum(zj * zj for zj in z)
        n1 = z2 * sum((wk * dk) ** 2 for wk, dk in zip(W, dS))
        n2 = sum((dk * ak) ** 2 for dk, ak in zip(dS, a))
        ws = sum(wk * sk for wk, sk in zip(W, S))
        alpha = c["k1"] * s + (ws + c["k3"] * s * (n1 + n2) + self.psi[i] * math.tanh(s / c["eta"]))
        return e, s, alpha

    def output(self, x):
        signals = self._signals(x)
        e1, s1, alpha1 = self._joint_output(signals, 0)
        e2, s2, alpha2 = self._joint_output(signals, 1)
        w1 = math.sqrt(sum(w * w for w in self.W[0]))
        w2 = math.sqrt(sum(w * w for w in self.W[1]))
        return -alpha1, -alpha2, e1, e2, s1, s2, w1, w2, self.psi[0], self.psi[1]

    def update(self, x, step):
        p = self.params
        gw, gv, sw, sv = p.Gamma_w, p.Gamma_v, p.sigma_w, p.sigma_v
        signals = self._signals(x)
        self._cache = None
        for i in (0, 1):
            c = self._joints[i]
            e, s, z, a, S, dS = signals[i]
            if abs(s) < c["c_s"]:
                continue
            W, V, psi = self.W[i], self.V[i], self.psi[i]
            self.W[i] = [wk + step * gw * ((sk - dk * ak) * s - sw * wk)
                         for wk, sk, dk, ak in zip(W, S, dS, a)]
            ws = [wk * dk * s for wk, dk in zip(W, dS)]
            self.V[i] = [[vjk + step * gv * (zj * wsk - sv * vjk) for vjk, wsk in zip(row, ws)]
                         for zj, row in zip(z, V)]
            self.psi[i] = psi + step * c["gamma0"] * (s * math.tanh(s / c["eta"]) - c["sigma"] * psi)
        self.steps += 1

    def get_state(self):
        return {"steps": self.steps, "W": [list(w) for w in self.W],
                "V": [[list(row) for row in v] for v in self.V], "psi": list(self.psi)}

    def set_state(self, state):
        self._cache = None
        self.steps = state["steps"]
        self.W = [[float(w) for w in ws] for ws in state["W"]]
        self.V = [[[float(v) for v in row] for row in vs] for vs in state["V"]]
        self.psi = [float(p) for p in state["psi"]]


LAWS = {"adaptive": (AdaptiveParams, AdaptiveLaw), "pd": (PDParams, PDLaw), "neural": (NeuralParams, NeuralLaw)}
"""Registry: controller name -> (parameter class, law class)."""
