"""The 2-DOF control laws: the direct adaptive controller (A), PD (B), neural baseline (C).

Every law follows MODEL.md §7 (:class:`fmu_src.sampled.SampledDataLaw`). The inputs are always
the ten signals of :data:`INPUTS`. Controllers A and B are the general laws of
:mod:`fmu_src.general` (m channels, order n) for m = n = 2 with the paper's expressions —
one implementation — behind the 2-DOF parameter names.

Parameter dataclasses use the FMU parameter names as field names, so the FMI shell and the
scenario files need no mapping table.
"""

import math
import random
from dataclasses import asdict, dataclass, fields

from .errors import ParameterError, merge_flat, require, require_finite, require_nonnegative, require_positive
from .general import GeneralAdaptiveLaw, GeneralAdaptiveParams, GeneralPDLaw, GeneralPDParams, Shape
from .sampled import SampledDataLaw, sgn  # noqa: F401 - the laws' contract, re-exported

INPUTS = ("q1", "q2", "qd1", "qd2", "yd1", "yd2", "yd1_dot", "yd2_dot", "yd1_ddot", "yd2_ddot")
"""Inputs of every law: joint angles (rad), rates (rad/s), reference and its derivatives."""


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

    def validate(self):
        """Raise :class:`ParameterError` for the first value out of range: every number finite, then the
        law's own ranges (``_check_ranges``); return ``self``."""
        _require_all_finite(self)
        self._check_ranges()
        return self


def _require_all_finite(params):
    for f in fields(params):
        value = getattr(params, f.name)
        if isinstance(value, float) or (isinstance(value, int) and not isinstance(value, bool)):
            require_finite(f.name, value)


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

    def _check_ranges(self):
        require_positive(self, ("lambda1", "lambda2", "beta1", "beta2", "alpha", "eps_s", "eps_Y"))
        require_nonnegative(self, ("gamma1", "gamma2", "Omega1", "Omega2", "K1_1", "K1_2", "c_rho1", "c_rho2"))
        require(0 <= self.tau_bar < 1, "tau_bar", self.tau_bar, "0 <= tau_bar < 1")
        if self.rho_denominator <= 0:
            raise ParameterError(
                "gamma2", self.gamma2,
                f"gamma2 * max(1/beta1, 1/beta2) < 1, here max(1/beta) = {self.max_inv_beta!r}"
                f" (rho denominator {self.rho_denominator!r} <= 0)",
            )

    @property
    def max_inv_beta(self):
        return max(1.0 / self.beta1, 1.0 / self.beta2)

    @property
    def rho_denominator(self):
        """``1 − γ2·max_i(1/β_i)``; the law needs it > 0."""
        return 1.0 - self.gamma2 * self.max_inv_beta


    def general(self):
        """The same controller as :class:`fmu_src.general.GeneralAdaptiveParams` (m = n = 2):
        Φ_B1 = cos q2 + 2, Φ_B2 = 1 + 0.5·sin q1, ϱ_i1 = 0, ϱ_i2 = c_ϱi·‖qd‖² (MODEL.md §4)."""
        rate2 = "(y1_d1*y1_d1 + y2_d1*y2_d1)"
        return GeneralAdaptiveParams(
            Shape(2, 2, (1, 1)),
            regressor=PAPER_REGRESSOR,
            bounds=(("0", f"{float(self.c_rho1)!r}*{rate2}"), ("0", f"{float(self.c_rho2)!r}*{rate2}")),
            lambdas=((self.lambda1,), (self.lambda2,)), K1=(self.K1_1, self.K1_2), beta=(self.beta1, self.beta2),
            Omega=((self.Omega1,), (self.Omega2,)), W_hat_0=((self.W_hat1_0,), (self.W_hat2_0,)),
            gamma1=self.gamma1, gamma2=self.gamma2, alpha=self.alpha, eps_s=self.eps_s,
            tau_bar=self.tau_bar, eps_Y=self.eps_Y,
        )


PAPER_REGRESSOR = ("cos(y2) + 2", "1 + 0.5*sin(y1)")
"""The paper's known regressor Φ_B1, Φ_B2 in the general laws' variable names (y = q, y_d1 = qd)."""


class AdaptiveLaw(GeneralAdaptiveLaw):
    """The direct adaptive controller of Li, Chen, Fu, Sun for n = 2, m = 2 (MODEL.md §4):
    :class:`fmu_src.general.GeneralAdaptiveLaw` with the paper's expressions.

    Outputs: ``v1, v2`` (N·m), tracking errors ``e1, e2`` (rad), sliding variables ``s1, s2``
    (rad/s) and adaptive weights ``W_hat1, W_hat2``.
    """

    OUTPUTS = ("v1", "v2", "e1", "e2", "s1", "s2", "W_hat1", "W_hat2")

    def __init__(self, params):
        super().__init__(params.validate().general())
        self.params = params

    @property
    def W(self):
        """The weights ``[Ŵ1, Ŵ2]``."""
        return [ws[0] for ws in self.weights]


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

    def _check_ranges(self):
        require_nonnegative(self, [f.name for f in fields(self)])

    def general(self):
        """The same PD as :class:`fmu_src.general.GeneralPDParams` (m = n = 2)."""
        return GeneralPDParams(Shape(2, 2), ((self.Kp1, self.Kd1), (self.Kp2, self.Kd2)))


class PDLaw(GeneralPDLaw):
    """``v = −Kp∘e − Kd∘ė`` (MODEL.md §5): :class:`fmu_src.general.GeneralPDLaw` for m = n = 2.
    Outputs ``v1, v2`` (N·m), ``e1, e2`` (rad)."""

    OUTPUTS = ("v1", "v2", "e1", "e2")

    def __init__(self, params):
        super().__init__(params.validate().general())
        self.params = params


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

    def _check_ranges(self):
        require_positive(self, ("lambda1", "lambda2", "eta1", "eta2"))
        require_nonnegative(self, ("k1_1", "k1_2", "k3_1", "k3_2", "gamma0_1", "gamma0_2", "c_s1", "c_s2",
                                   "sigma1", "sigma2", "sigma_w", "sigma_v", "Gamma_w", "Gamma_v"))
        for name in ("n_hidden", "seed1", "seed2"):
            value = getattr(self, name)
            require(isinstance(value, int) and not isinstance(value, bool), name, value, f"{name} an integer")
        require(1 <= self.n_hidden <= 1000, "n_hidden", self.n_hidden, "1 <= n_hidden <= 1000")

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
