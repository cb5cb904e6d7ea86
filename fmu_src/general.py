"""The paper's controllers for any plant of its class: m channels, order n (MODEL.md §8).

The class (paper eq. 1): channels ``i = 1..m``, states ``x_1 .. x_n`` with ``x_k = y^(k−1)``,
``B(x)·ẋ_n = F(x(t − τ(t))) + D(x, t) + u`` behind dead-zones. The direct adaptive controller
(controller A) for it, per channel, with ``e_i^(k) = y_i^(k) − yd_i^(k)``::

    s_i  = e_i^(n−1) + λ_i1·e_i^(n−2) + … + λ_i,n−1·e_i
    ν_i  = −yd_i^(n) + λ_i1·e_i^(n−1) + … + λ_i,n−1·ė_i
    Ψ_i  = Φ_Bi·ν_i + ½·Φ̇_Bi·s_i          (Φ_Bi ∈ R^l: the user's regressor, expressions)
    R_i  = Σ_k ϱ_ik(x_k)²                  (ϱ_ik: the user's bounds, expressions of block k)
    Υ_i  = R_i / (2(1 − τ̄)·α) · s_i / (s_i² + ε_Υ²)                         [gap: ε_Υ]
    u1_i = −(1/β_i)·((K1_i + (m/2)·α)·|s_i| + |Ŵ_iᵀ·Ψ_i| + |Υ_i|)
    ρ    = (γ1 + γ2·‖u1‖) / (1 − γ2·max_i(1/β_i)),    u2 = −β⁻¹·sat(s, ε_s)·ρ
    v_i  = sgn(s_i)·u1_i + u2_i,           dŴ_i/dt = Ω_i·Ψ_i·α·s_i   (Ω_i diagonal)

``Φ̇_Bi = Σ_j ∂Φ_Bi/∂x_j·ẋ_j`` is the exact derivative of the expression tree
(:meth:`fmu_src.expressions.Expression.time_derivative`), with ``ẋ_j`` the next measured
state. That closed form needs a regressor of ``x_1 .. x_(n−1)`` only: one using ``x_n`` is
refused, naming it [gap: the paper's general Ψ needs the unmeasured ẋ_n]. The PD baseline
generalises as ``v_i = −Σ_k Kp_ik·e_i^(k)``, ``k = 0..n−1``.

Inputs of both laws: one flat sequence, block by block (derivative by derivative), channel
by channel inside a block — ``y1 .. ym, y1_d1 .. ym_d1, …, yd1 .. ydm, yd1_d1 …, yd1_dn ..
ydm_dn`` (:func:`controller_inputs`). With m = n = 2 this is the order of the 2-DOF laws'
inputs ``q1 q2 qd1 qd2 yd1 yd2 yd1_dot …``, so the 2-DOF laws are these laws with the paper's
expressions (:mod:`fmu_src.controllers`).

Parameter names (the shaped FMUs' names; one owner: the ``*_name`` functions here)::

    lambda{i}_{k}  k = 1..n−1     K1_{i}  beta{i}      Omega{w}  W_hat{w}_0   (w: weight_suffix)
    Phi{i}  (regressor, "expr; expr; …")   rho{i}_{k}  k = 1..n  (bounds)
    gamma1 gamma2 alpha eps_s tau_bar eps_Y           Kp{i}_{k}  k = 0..n−1  (PD)
"""

import math
from dataclasses import dataclass, field

from .errors import ParameterError, require, require_finite
from .expressions import Expression, ExpressionError
from .sampled import SampledDataLaw

MAX_CHANNELS = 64
"""Most channels a shaped model may have [ours]."""
MAX_ORDER = 8
"""Highest order n a shaped model may have [ours]."""
MAX_REGRESSOR = 16
"""Longest regressor per channel [ours]."""
SEPARATOR = ";"
"""Separates the components of a regressor in its String parameter."""


# -- names ---------------------------------------------------------------------------------------

def state_name(i, k):
    """Channel ``i`` (from 1), derivative ``k`` (from 0): ``y1``, ``y1_d1``, ``y1_d2`` …"""
    return f"y{i}" if k == 0 else f"y{i}_d{k}"


def reference_name(i, k):
    """Reference of channel ``i``, derivative ``k``: ``yd1``, ``yd1_d1`` …"""
    return f"yd{i}" if k == 0 else f"yd{i}_d{k}"


def state_names(m, n):
    """The states ``x_1 .. x_n`` of ``m`` channels, block by block."""
    return tuple(state_name(i, k) for k in range(n) for i in range(1, m + 1))


def reference_names(m, n):
    """The reference and its ``n`` derivatives, block by block."""
    return tuple(reference_name(i, k) for k in range(n + 1) for i in range(1, m + 1))


def controller_inputs(m, n):
    """Inputs of a controller of shape ``(m, n)``, in the order the laws read them."""
    return state_names(m, n) + reference_names(m, n)


def weight_suffix(i, j, length):
    """Suffix of weight ``j`` (from 1) of channel ``i``: ``"1"`` if the regressor has one
    component (``W_hat1``, as the 2-DOF controller), else ``"1_2"`` (``W_hat1_2``)."""
    return f"{i}" if length == 1 else f"{i}_{j}"


def weight_suffixes(i, length):
    return [weight_suffix(i, j, length) for j in range(1, length + 1)]


def split_regressor(text):
    """The components of a regressor String parameter (``"cos(y2) + 2; y1"``)."""
    return [part.strip() for part in str(text).split(SEPARATOR)]


# -- the shape ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Shape:
    """The shape a controller or plant is built for.

    Parameters
    ----------
    channels : int
        m, 1 .. :data:`MAX_CHANNELS`.
    order : int
        n, 2 .. :data:`MAX_ORDER`.
    lengths : tuple of int
        Regressor length l_i of each channel (controllers; default 1 each).
    """

    channels: int
    order: int
    lengths: tuple = ()

    def __post_init__(self):
        if not self.lengths and isinstance(self.channels, int) and 0 < self.channels <= MAX_CHANNELS:
            object.__setattr__(self, "lengths", (1,) * self.channels)

    def validate(self):
        m, n = self.channels, self.order
        for name, value, low, high in (("channels", m, 1, MAX_CHANNELS), ("order", n, 2, MAX_ORDER)):
            require(isinstance(value, int) and not isinstance(value, bool) and low <= value <= high,
                    name, value, f"an integer {low} <= {name} <= {high}")
        require(len(self.lengths) == m and all(isinstance(l, int) and 1 <= l <= MAX_REGRESSOR for l in self.lengths),
                "lengths", self.lengths, f"{m} regressor lengths, each 1 .. {MAX_REGRESSOR}")
        return self


def _check_lengths(name, value, count, what):
    if not isinstance(value, (tuple, list)) or len(value) != count:
        raise ParameterError(name, value, f"{count} {what} (mismatched length)")


def is_hurwitz(coefficients) -> bool:
    """Routh's test: are all roots of ``c_0 p^d + c_1 p^(d−1) + … + c_d`` (``c_0 > 0``) in the
    open left half-plane? The one test of the project (λ of s_i, the PD gains)."""
    coefficients = [float(c) for c in coefficients]
    if coefficients[0] <= 0 or any(c <= 0 for c in coefficients):
        return False
    rows = [coefficients[0::2], coefficients[1::2]]
    while len(rows) < len(coefficients):
        upper, lower = rows[-2], rows[-1]
        if not lower or lower[0] <= 0:
            return False
        rows.append([(lower[0] * upper[j + 1] - upper[0] * (lower[j + 1] if j + 1 < len(lower) else 0.0)) / lower[0]
                     for j in range(len(upper) - 1)])
    return all(row and row[0] > 0 for row in rows)


def _check_hurwitz(i, lambdas):
    """``p^(n−1) + λ_1 p^(n−2) + … + λ_(n−1)`` must be Hurwitz (Routh's test); names ``lambda{i}_k``."""
    for k, lam in enumerate(lambdas, start=1):
        require_finite(f"lambda{i}_{k}", lam)
        require(lam > 0, f"lambda{i}_{k}", lam, f"lambda{i}_{k} > 0 (s_i must be a Hurwitz combination)")
    if not is_hurwitz([1.0, *lambdas]):
        raise ParameterError(f"lambda{i}_1", tuple(lambdas),
                             f"lambda{i}_1 .. lambda{i}_{len(lambdas)} the coefficients of a Hurwitz polynomial "
                             "p^(n-1) + lambda_1 p^(n-2) + ... (Routh's test fails)")


def _compile(name, text, variables, allowed=None, constants=None, shown=None):
    """Compile a String parameter; a :class:`ParameterError` naming it on any problem.

    ``allowed``: the variables it may use (default: all); ``constants``: design constants
    (name -> value); ``shown``: the variables an error lists as allowed (default ``allowed``).
    """
    try:
        expression = Expression(text, variables, constants=constants)
    except ExpressionError as exc:
        names = list(shown or allowed or variables) + list(constants or ())
        message = str(exc)
        if shown is not None:  # the parser lists every variable; say what is allowed here
            message = message.split(" (allowed names:")[0]
        raise ParameterError(name, text, f"an expression of {', '.join(names)}: {message}") from None
    if allowed is not None and not expression.used <= set(allowed):
        extra = sorted(expression.used - set(allowed))
        raise ParameterError(name, text, f"an expression of {', '.join(allowed)} only; it uses {', '.join(extra)}")
    return expression


# -- controller A, general ------------------------------------------------------------------------

def _defaults_adaptive(shape):
    m, n = shape.channels, shape.order
    return dict(
        regressor=("1",) * m,
        bounds=(("0",) * n,) * m,
        lambdas=(tuple(float(math.comb(n - 1, k) * 5.0 ** k) for k in range(1, n)),) * m,
        K1=(5.0,) * m, beta=(1.0,) * m,
        Omega=tuple((0.1,) * l for l in shape.lengths),
        W_hat_0=tuple((1.0,) * l for l in shape.lengths),
    )


@dataclass(frozen=True)
class GeneralAdaptiveParams:
    """Parameters of controller A for a shape; per channel ``i`` where the paper has an index.

    Parameters
    ----------
    shape : Shape
    regressor : tuple of str
        Per channel, Φ_Bi as ``"expr; expr; …"`` (l_i expressions of ``x_1 .. x_(n−1)``:
        ``y1 .. ym, y1_d1 …``), e.g. ``"cos(y2) + 2"``. Default ``"1"`` [ours].
    bounds : tuple of tuple of str
        Per channel, ϱ_i1 .. ϱ_in, each an expression of block k (``"0"``: none) [gap: the
        paper leaves ϱ open].
    lambdas : tuple of tuple of float
        Per channel λ_i1 .. λ_i,n−1 (> 0, Hurwitz), 1/s.
    K1, beta : tuple of float
        Per channel feedback gain K1_i (>= 0) and input-gain bound β_i (> 0).
    Omega, W_hat_0 : tuple of tuple of float
        Per channel, the diagonal of Ω_i (>= 0) and Ŵ_i(0), l_i values each.
    gamma1, gamma2, alpha, eps_s, tau_bar, eps_Y : float
        As in MODEL.md §4 (α = α_ii of every channel; ε_Υ [gap]).
    constants : tuple of (str, float)
        Design constants: Real parameters (name, value) the regressor and the bounds may use.
    """

    shape: Shape
    regressor: tuple = ()
    bounds: tuple = ()
    lambdas: tuple = ()
    K1: tuple = ()
    beta: tuple = ()
    Omega: tuple = ()
    W_hat_0: tuple = ()
    gamma1: float = 7.2
    gamma2: float = 0.2
    alpha: float = 14.0
    eps_s: float = 0.2
    tau_bar: float = 0.6
    eps_Y: float = 0.05
    constants: tuple = ()
    compiled: tuple = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if isinstance(self.shape, Shape) and self.shape.lengths:
            for key, value in _defaults_adaptive(self.shape).items():
                if getattr(self, key) == ():
                    object.__setattr__(self, key, value)

    # flat names -------------------------------------------------------------------------
    def flat(self):
        """The parameters under the shaped FMU's names."""
        shape = self.shape
        d = {}
        for i in range(1, shape.channels + 1):
            for k, lam in enumerate(self.lambdas[i - 1], start=1):
                d[f"lambda{i}_{k}"] = lam
        for i in range(1, shape.channels + 1):
            d[f"K1_{i}"] = self.K1[i - 1]
            d[f"beta{i}"] = self.beta[i - 1]
        for i, l in enumerate(shape.lengths, start=1):
            for suffix, omega, w0 in zip(weight_suffixes(i, l), self.Omega[i - 1], self.W_hat_0[i - 1]):
                d[f"Omega{suffix}"] = omega
                d[f"W_hat{suffix}_0"] = w0
        d.update(gamma1=self.gamma1, gamma2=self.gamma2, alpha=self.alpha, eps_s=self.eps_s,
                 tau_bar=self.tau_bar, eps_Y=self.eps_Y)
        d.update(self.constants)
        for i in range(1, shape.channels + 1):
            d[f"Phi{i}"] = self.regressor[i - 1]
            for k, text in enumerate(self.bounds[i - 1], start=1):
                d[f"rho{i}_{k}"] = text
        return d

    @classmethod
    def from_flat(cls, shape, values, constants=()):
        """From the shaped FMU's names; missing names keep the defaults of the shape (and of
        the design ``constants``, (name, default) pairs).

        Raises
        ------
        KeyError
            For a name the shape does not have.
        """
        d = cls(shape, constants=tuple(constants)).flat()
        unknown = set(values) - set(d)
        if unknown:
            raise KeyError(f"unknown parameter(s) {sorted(unknown)} of a controller of shape {shape}")
        d.update(values)
        m, n = shape.channels, shape.order
        rng = range(1, m + 1)
        return cls(
            shape,
            regressor=tuple(d[f"Phi{i}"] for i in rng),
            bounds=tuple(tuple(d[f"rho{i}_{k}"] for k in range(1, n + 1)) for i in rng),
            lambdas=tuple(tuple(d[f"lambda{i}_{k}"] for k in range(1, n)) for i in rng),
            K1=tuple(d[f"K1_{i}"] for i in rng), beta=tuple(d[f"beta{i}"] for i in rng),
            Omega=tuple(tuple(d[f"Omega{s}"] for s in weight_suffixes(i, l)) for i, l in zip(rng, shape.lengths)),
            W_hat_0=tuple(tuple(d[f"W_hat{s}_0"] for s in weight_suffixes(i, l)) for i, l in zip(rng, shape.lengths)),
            gamma1=d["gamma1"], gamma2=d["gamma2"], alpha=d["alpha"], eps_s=d["eps_s"],
            tau_bar=d["tau_bar"], eps_Y=d["eps_Y"], constants=tuple((k, d[k]) for k, _ in constants),
        )

    # checks ------------------------------------------------------------------------------
    def validate(self):
        """Check every value and compile every expression; raise :class:`ParameterError`
        naming the (shaped FMU) parameter. The compiled expressions are kept."""
        if not isinstance(self.shape, Shape):
            raise ParameterError("shape", self.shape, "a Shape(channels, order, lengths)")
        shape = self.shape.validate()
        m, n = shape.channels, shape.order
        _check_lengths("Phi", self.regressor, m, "regressor texts, one per channel")
        _check_lengths("rho", self.bounds, m, "tuples of bounds, one per channel")
        _check_lengths("lambda", self.lambdas, m, "tuples of slopes, one per channel")
        _check_lengths("K1", self.K1, m, "gains, one per channel")
        _check_lengths("beta", self.beta, m, "bounds, one per channel")
        _check_lengths("Omega", self.Omega, m, "tuples of adaptation gains, one per channel")
        _check_lengths("W_hat_0", self.W_hat_0, m, "tuples of initial weights, one per channel")
        for name in ("gamma1", "gamma2", "alpha", "eps_s", "tau_bar", "eps_Y"):
            require_finite(name, getattr(self, name))
        for name, value in self.constants:
            require_finite(name, value)
        for i in range(1, m + 1):
            _check_lengths(f"lambda{i}", self.lambdas[i - 1], n - 1, f"slopes lambda{i}_1 .. lambda{i}_{n - 1} (n - 1)")
            _check_hurwitz(i, self.lambdas[i - 1])
            require_finite(f"K1_{i}", self.K1[i - 1])
            require(self.K1[i - 1] >= 0, f"K1_{i}", self.K1[i - 1], f"K1_{i} >= 0")
            require_finite(f"beta{i}", self.beta[i - 1])
            require(self.beta[i - 1] > 0, f"beta{i}", self.beta[i - 1], f"beta{i} > 0")
            l = shape.lengths[i - 1]
            for what, values in (("Omega", self.Omega[i - 1]), ("W_hat", self.W_hat_0[i - 1])):
                _check_lengths(f"{what}{i}", values, l, f"values, one per regressor component (l{i} = {l})")
            for suffix, omega, w0 in zip(weight_suffixes(i, l), self.Omega[i - 1], self.W_hat_0[i - 1]):
                require_finite(f"Omega{suffix}", omega)
                require(omega >= 0, f"Omega{suffix}", omega, f"Omega{suffix} >= 0")
                require_finite(f"W_hat{suffix}_0", w0)
            _check_lengths(f"rho{i}", self.bounds[i - 1], n, f"bounds rho{i}_1 .. rho{i}_{n} (n)")
        for name in ("alpha", "eps_s", "eps_Y"):
            require(getattr(self, name) > 0, name, getattr(self, name), f"{name} > 0")
        for name in ("gamma1", "gamma2"):
            require(getattr(self, name) >= 0, name, getattr(self, name), f"{name} >= 0")
        require(0 <= self.tau_bar < 1, "tau_bar", self.tau_bar, "0 <= tau_bar < 1")
        if self.rho_denominator <= 0:
            raise ParameterError("gamma2", self.gamma2,
                                 f"gamma2 * max(1/beta_i) < 1, here max(1/beta) = {self.max_inv_beta!r}"
                                 f" (rho denominator {self.rho_denominator!r} <= 0)")
        object.__setattr__(self, "compiled", self._compile_expressions())
        return self

    @property
    def max_inv_beta(self):
        return max(1.0 / b for b in self.beta)

    @property
    def rho_denominator(self):
        """``1 − γ2·max_i(1/β_i)``; the law needs it > 0."""
        return 1.0 - self.gamma2 * self.max_inv_beta

    def _compile_expressions(self):
        """Per channel: (Φ_Bi expressions, their time derivatives, the nonzero bounds)."""
        m, n = self.shape.channels, self.shape.order
        variables = state_names(m, n)
        measured = state_names(m, n - 1)
        rates = {state_name(i, k): state_name(i, k + 1) for i in range(1, m + 1) for k in range(n - 1)}
        constants = dict(self.constants)
        compiled = []
        for i in range(1, m + 1):
            text = self.regressor[i - 1]
            if not isinstance(text, str):
                raise ParameterError(f"Phi{i}", text, "text: expressions separated by ';'")
            parts = split_regressor(text)
            l = self.shape.lengths[i - 1]
            if len(parts) != l:
                raise ParameterError(f"Phi{i}", text, f"{l} expression(s) separated by '{SEPARATOR}' "
                                     f"(the controller was built for l{i} = {l}; mismatched length)")
            phis = []
            for part in parts:
                phi = _compile(f"Phi{i}", part, variables, constants=constants, shown=measured)
                highest = sorted(phi.used - set(measured))
                if highest:
                    raise ParameterError(f"Phi{i}", text,
                                         f"an expression of {', '.join(measured)} (x_1 .. x_(n-1)); it uses "
                                         f"{', '.join(highest)}, the highest derivative x_n, whose rate is not "
                                         "measured [gap: the paper's general Psi needs it]")
                phis.append(phi)
            phids = [phi.time_derivative(rates) for phi in phis]
            bounds = []
            for k, text_k in enumerate(self.bounds[i - 1], start=1):
                if not isinstance(text_k, str):
                    raise ParameterError(f"rho{i}_{k}", text_k, "an expression (text)")
                block = [state_name(j, k - 1) for j in range(1, m + 1)]
                bound = _compile(f"rho{i}_{k}", text_k, variables, block, constants)
                if not bound.is_zero:
                    bounds.append(bound)
            compiled.append((tuple(phis), tuple(phids), tuple(bounds)))
        return tuple(compiled)


class GeneralAdaptiveLaw(SampledDataLaw):
    """Controller A for any shape (see the module docstring).

    Outputs ``v1 .. vm``, ``e1 .. em``, ``s1 .. sm`` and the weights ``W_hat…`` (channel by
    channel). The signals ``e, s, Ψ, Υ`` depend on the inputs only; they are computed once
    per input vector and shared by :meth:`output` and :meth:`update` of the same point.
    """

    def __init__(self, params):
        params = params.validate()
        shape = params.shape
        m, n = shape.channels, shape.order
        self.shape = shape
        self.OUTPUTS = (tuple(f"v{i}" for i in range(1, m + 1)) + tuple(f"e{i}" for i in range(1, m + 1))
                        + tuple(f"s{i}" for i in range(1, m + 1))
                        + tuple(f"W_hat{s}" for i, l in enumerate(shape.lengths, 1) for s in weight_suffixes(i, l)))
        self.INPUTS = controller_inputs(m, n)
        mn = m * n
        unique = {}   # one evaluation per point of a bound that several channels share
        for i in range(m):
            for b in params.compiled[i][2]:
                unique.setdefault(b.text, b.at)
        self._bounds = tuple(unique.values())
        texts = list(unique)
        self._channels = tuple(
            _channel_signals(tuple(k * m + i for k in range(n)), tuple(mn + k * m + i for k in range(n + 1)),
                             tuple(params.lambdas[i]), tuple(phi.at for phi in params.compiled[i][0]),
                             tuple(d.at for d in params.compiled[i][1]),
                             tuple(texts.index(b.text) for b in params.compiled[i][2]),
                             2.0 * (1.0 - params.tau_bar) * params.alpha, params.eps_Y * params.eps_Y,
                             all(l == 1 for l in shape.lengths))
            for i in range(m))
        self._single = all(l == 1 for l in shape.lengths)
        self._lengths = tuple(shape.lengths)
        self._K1_total = tuple(k1 + 0.5 * m * params.alpha for k1 in params.K1)
        self._beta = tuple(params.beta)
        self._Omega = tuple(tuple(params.Omega[i]) for i in range(m))
        self._Omega1 = tuple(o[0] for o in self._Omega)
        self._rho_denominator = params.rho_denominator
        self._scale = 2.0 * (1.0 - params.tau_bar) * params.alpha
        self._eps_Y2 = params.eps_Y * params.eps_Y
        self._gamma1, self._gamma2, self._eps_s, self._alpha = params.gamma1, params.gamma2, params.eps_s, params.alpha
        self._W_hat_0 = params.W_hat_0
        self._key = None
        self._signals_cache = None
        self.general_params = params
        if self.UNROLL and m == 2 and self._single:
            self.output, self.update = self._output_two, self._update_two
            self._c1, self._c2 = self._channels
        super().__init__(params)

    UNROLL = True
    """Use the kernels unrolled for two channels with one-component regressors (the paper's
    shape) when they apply; the same operations in the same order as the generic ones."""

    def reset(self):
        super().reset()
        self.weights = [[float(w) for w in ws] for ws in self._W_hat_0]

    def forget_cache(self):
        """Drop the signals cached for the last input vector, so the next evaluation computes
        them (the standalone generator calls it before each traced evaluation: traced inputs
        compare equal to the last ones)."""
        self._key = None

    def _signals(self, x):
        """``(e, s, Ψ, Υ)``, each a tuple over the channels, cached for the input vector ``x``."""
        key = tuple(x)
        if key == self._key:
            return self._signals_cache
        squares = [bound(x) ** 2 for bound in self._bounds]
        signals = tuple(zip(*[channel(x, squares) for channel in self._channels]))
        self._key, self._signals_cache = key, signals
        return signals

    def output(self, x):
        es, ss, psis, upss = self._signals(x)
        if self._single:   # psis are the scalars Ψ_i, weights one per channel
            u1 = [-(k1 * abs(s) + abs(w * psi) + abs(ups)) / beta
                  for k1, s, w, psi, ups, beta in zip(self._K1_total, ss, self._w, psis, upss, self._beta)]
        else:
            u1 = [-(k1 * abs(s) + abs(_dot(ws, psi)) + abs(ups)) / beta
                  for k1, s, ws, psi, ups, beta in zip(self._K1_total, ss, self.weights, psis, upss, self._beta)]
        norm2 = 0.0
        for u in u1:
            norm2 += u * u
        s2 = 0.0
        for s in ss:
            s2 += s * s
        rho = (self._gamma1 + self._gamma2 * math.sqrt(norm2)) / self._rho_denominator
        ns = math.sqrt(s2)
        eps_s = self._eps_s
        denominator = eps_s if ns <= eps_s else ns
        v = tuple([(1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)) * u - s / denominator * rho / beta
                   for s, u, beta in zip(ss, u1, self._beta)])
        return v + es + ss + tuple(self._w)

    def update(self, x, step):
        alpha = self._alpha
        _, ss, psis, _ = self._signals(x)
        if self._single:
            self._w = [w + step * (omega * psi * alpha * s) for s, psi, w, omega in zip(ss, psis, self._w, self._Omega1)]
        else:
            self.weights = [[w + step * (omega * p * alpha * s) for w, omega, p in zip(ws, omegas, psi)]
                            for s, psi, ws, omegas in zip(ss, psis, self.weights, self._Omega)]
        self.steps += 1

    def _signals_two(self, x):
        key = tuple(x)
        if key == self._key:
            return self._signals_cache
        squares = [bound(x) ** 2 for bound in self._bounds]
        signals = self._c1(x, squares), self._c2(x, squares)
        self._key, self._signals_cache = key, signals
        return signals

    def _output_two(self, x):
        """:meth:`output` for m = 2, l = 1, unrolled: (0.0 + a) + b is a + b, so the sums agree."""
        (e1, s1, psi1, ups1), (e2, s2, psi2, ups2) = self._signals_two(x)
        w1, w2 = self._w
        k1, k2 = self._K1_total
        b1, b2 = self._beta
        u1 = -(k1 * abs(s1) + abs(w1 * psi1) + abs(ups1)) / b1
        u2 = -(k2 * abs(s2) + abs(w2 * psi2) + abs(ups2)) / b2
        rho = (self._gamma1 + self._gamma2 * math.sqrt(u1 * u1 + u2 * u2)) / self._rho_denominator
        ns = math.sqrt(s1 * s1 + s2 * s2)
        eps_s = self._eps_s
        denominator = eps_s if ns <= eps_s else ns
        v1 = (1.0 if s1 > 0.0 else (-1.0 if s1 < 0.0 else 0.0)) * u1 - s1 / denominator * rho / b1
        v2 = (1.0 if s2 > 0.0 else (-1.0 if s2 < 0.0 else 0.0)) * u2 - s2 / denominator * rho / b2
        return v1, v2, e1, e2, s1, s2, w1, w2

    def _update_two(self, x, step):
        (_, s1, psi1, _), (_, s2, psi2, _) = self._signals_two(x)
        w1, w2 = self._w
        o1, o2 = self._Omega1
        alpha = self._alpha
        self._w = [w1 + step * (o1 * psi1 * alpha * s1), w2 + step * (o2 * psi2 * alpha * s2)]
        self.steps += 1

    @property
    def weights(self):
        """The weights Ŵ_i of each channel (lists)."""
        w, out, k = self._w, [], 0
        for l in self._lengths:
            out.append(w[k:k + l])
            k += l
        return out

    @weights.setter
    def weights(self, value):
        self._w = [float(w) for ws in value for w in ws]

    def get_state(self):
        return {"steps": self.steps, "W": [list(ws) for ws in self.weights]}

    def set_state(self, state):
        self.steps = state["steps"]
        self.weights = [[float(w) for w in ws] for ws in state["W"]]


def _dot(ws, psi):
    """``Ŵᵀ·Ψ`` summed in order (no compensated sum: the same rounding on every Python)."""
    acc = ws[0] * psi[0]
    for j in range(1, len(psi)):
        acc += ws[j] * psi[j]
    return acc


def _psi_tuple(pairs, x, nu, s):
    """``(Ψ_1 .. Ψ_l)`` of one channel, ``Ψ_j = Φ_j ν + ½ Φ̇_j s``, from its ``(Φ_j, Φ̇_j)`` pairs (a
    function of its own, so that no comprehension inside a channel's closure turns the closure's
    locals into cells: the scalar path would pay for them)."""
    return tuple(phi(x) * nu + 0.5 * phid(x) * s for phi, phid in pairs)


def _channel_signals(ys, yds, lambdas, phis, phids, bounds, scale, eps_Y2, scalar):
    """``channel(x, squares) -> (e_i, s_i, Ψ_i, Υ_i)`` for one channel, unrolled for n = 2 and one
    bound; ``bounds`` are indices into ``squares``, the values ϱ² of the point. Ψ_i is a float
    when every channel's regressor has one component (``scalar``), else a tuple.

    The arithmetic is the same in every variant: ``s = e^(n−1) + Σ_k λ_k e^(n−1−k)``,
    ``ν = −yd^(n) + Σ_k λ_k e^(n−k)``, ``Ψ_j = Φ_j ν + ½ Φ̇_j s``, ``R = Σ ϱ²``.
    """
    if len(ys) == 2 and len(bounds) <= 1:
        (a0, a1), (b0, b1, b2), (lam,) = ys, yds, lambdas
        pairs = tuple(zip(phis, phids))
        bound = bounds[0] if bounds else None
        phi, phid = pairs[0] if scalar else (None, None)   # scalar: exactly one pair

        def channel(x, squares):
            e0 = x[a0] - x[b0]
            e1 = x[a1] - x[b1]
            s = e1 + lam * e0
            nu = -x[b2] + lam * e1
            r = 0.0 if bound is None else 0.0 + squares[bound]
            psi = phi(x) * nu + 0.5 * phid(x) * s if scalar else _psi_tuple(pairs, x, nu, s)
            return e0, s, psi, r / scale * s / (s * s + eps_Y2)

        return channel

    top = len(ys) - 1
    steps = tuple(enumerate(lambdas, start=1))

    def channel(x, squares):
        e = [x[a] - x[b] for a, b in zip(ys, yds)]
        s = e[top]
        nu = -x[yds[-1]]
        for k, lk in steps:
            s += lk * e[top - k]
            nu += lk * e[top + 1 - k]
        r = 0.0
        for bound in bounds:
            r += squares[bound]
        psi = tuple(phi(x) * nu + 0.5 * phid(x) * s for phi, phid in zip(phis, phids))
        return e[0], s, (psi[0] if scalar else psi), r / scale * s / (s * s + eps_Y2)

    return channel


# -- controller B, general -----------------------------------------------------------------------

def default_pd_gains(order: int) -> tuple[float, ...]:
    """The default PD gains ``Kp_0 .. Kp_(n−1)`` for order n [ours].

    n = 2: (45, 10), the paper's joint-1 PD gains (p² + 10p + 45 is Hurwitz). n ≥ 3: the
    coefficients of (p + 5)^n, Kp_k = C(n, k)·5^(n−k) — Hurwitz by construction (all roots at
    −5), and checked by :func:`is_hurwitz` in the tests for every n. (The earlier 45, 10, 1, …
    failed Routh's test from n = 3: p³ + p² + 10p + 45.)
    """
    if order == 2:
        return (45.0, 10.0)
    return tuple(float(math.comb(order, k) * 5 ** (order - k)) for k in range(order))


def pd_polynomial(gains) -> list[float]:
    """``[1, Kp_(n−1), …, Kp_0]``: the closed loop p^n + Kp_(n−1) p^(n−1) + … + Kp_0 of PD on a
    unit-gain channel of order n, for :func:`is_hurwitz`."""
    return [1.0, *reversed([float(g) for g in gains])]


@dataclass(frozen=True)
class GeneralPDParams:
    """``v_i = −Σ_k Kp_ik·e_i^(k)``, k = 0..n−1.

    Parameters
    ----------
    shape : Shape
    gains : tuple of tuple of float
        Per channel ``Kp_i0 .. Kp_i,n−1`` (>= 0); FMU names ``Kp{i}_{k}``. Default
        :func:`default_pd_gains` [ours]: the closed loop of a unit-gain channel,
        p^n + Kp_i,n−1 p^(n−1) + … + Kp_i0, is Hurwitz for every n.
    """

    shape: Shape
    gains: tuple = ()

    def __post_init__(self):
        if self.gains == () and isinstance(self.shape, Shape) and isinstance(self.shape.order, int):
            row = default_pd_gains(self.shape.order)
            object.__setattr__(self, "gains", (row,) * self.shape.channels)

    def flat(self):
        return {f"Kp{i}_{k}": g for i, row in enumerate(self.gains, start=1) for k, g in enumerate(row)}

    @classmethod
    def from_flat(cls, shape, values):
        d = cls(shape).flat()
        unknown = set(values) - set(d)
        if unknown:
            raise KeyError(f"unknown parameter(s) {sorted(unknown)} of a PD controller of shape {shape}")
        d.update(values)
        return cls(shape, tuple(tuple(d[f"Kp{i}_{k}"] for k in range(shape.order))
                                for i in range(1, shape.channels + 1)))

    def validate(self):
        shape = self.shape.validate()
        _check_lengths("Kp", self.gains, shape.channels, "tuples of gains, one per channel")
        for i, row in enumerate(self.gains, start=1):
            _check_lengths(f"Kp{i}", row, shape.order, f"gains Kp{i}_0 .. Kp{i}_{shape.order - 1} (n)")
            for k, g in enumerate(row):
                require_finite(f"Kp{i}_{k}", g)
                require(g >= 0, f"Kp{i}_{k}", g, f"Kp{i}_{k} >= 0")
        return self


class GeneralPDLaw(SampledDataLaw):
    """PD for any shape. Outputs ``v1 .. vm``, ``e1 .. em``."""

    def __init__(self, params):
        params = params.validate()
        m, n = params.shape.channels, params.shape.order
        self.OUTPUTS = tuple(f"v{i}" for i in range(1, m + 1)) + tuple(f"e{i}" for i in range(1, m + 1))
        self.INPUTS = controller_inputs(m, n)
        mn = m * n
        self._channels = tuple((tuple(k * m + i for k in range(n)), tuple(mn + k * m + i for k in range(n)),
                                tuple(params.gains[i])) for i in range(m))
        self.general_params = params
        super().__init__(params)

    def output(self, x):
        v, e0 = [], []
        for ys, yds, gains in self._channels:
            e = [x[a] - x[b] for a, b in zip(ys, yds)]
            acc = -gains[0] * e[0]
            for g, ek in zip(gains[1:], e[1:]):
                acc -= g * ek
            v.append(acc)
            e0.append(e[0])
        return (*v, *e0)
