"""A plant of the paper's class given by expressions (MODEL.md §8), and a shaped reference.

Channels ``i = 1..m``, order ``n``, states ``x_k = y^(k−1)`` (block by block in one flat
vector: ``y1 .. ym, y1_d1 .. ym_d1, …``)::

    ẋ_k = x_(k+1)  (k < n),     B(x, t)·ẋ_n = F(x(t − τ(t))) + D(x, t) + u

with block ``x_k`` delayed by ``τ_k(t)`` in F (``y1_del`` is ``y1(t − τ_1(t))``, ``y1_d1_del``
is ``y1_d1(t − τ_2(t))`` …). Everything is an expression of the safe evaluator
[gap: the expression syntax is ours]:

- ``B{i}_{j}`` (i <= j, the upper triangle of the symmetric B) of the states and ``t``;
- ``F{i}`` of the delayed states ``…_del``; ``D{i}`` of the states and ``t``;
- ``tau{k}`` of ``t``, with the bound ``tau{k}_max`` (s) that sizes the history
  [gap: the bound is ours; ``0 <= tau_k(t) <= tau{k}_max`` is checked at every evaluation].

Integration and history as the manipulator (MODEL.md §1): classical RK4 with the internal
step ``H / ceil(H / max_step)``, the state history on that grid in a ring buffer read by
linear interpolation, the initial state as the constant initial function. ``B·ẋ_n = r`` is
solved in closed form for m <= 2 (the manipulator's arithmetic) and by Cholesky above.
With :func:`manipulator_as_general` this is the ``Manipulator`` ("physical" form).
"""

import math
from dataclasses import dataclass

from .errors import NonFiniteStateError, ParameterError, finite_real, require, require_finite
from .expressions import Expression, ExpressionError
from .general import MAX_CHANNELS, MAX_ORDER, reference_name, state_name, state_names
from .delay import bound_limit, within_bound
from .stepping import SteppedPlant

DELAY_SOURCES = ("internal", "external")


def delayed_names(m, n):
    """The delayed states ``y1_del .. ym_d{n-1}_del``, block by block."""
    return tuple(f"{name}_del" for name in state_names(m, n))


def initial_name(i, k):
    return f"{state_name(i, k)}_0"


@dataclass(frozen=True)
class GeneralPlantParams:
    """Parameters of a plant of the class; defaults [ours]: ``B = I``, ``F = D = 0``, no delay
    (then ``y^(n) = u``: a chain of integrators per channel), zero initial state."""

    channels: int
    order: int
    values: tuple = ()
    """(name, value) pairs overriding the defaults of :meth:`defaults`."""
    constants: tuple = ()
    """Design constants: (name, default) pairs of Real parameters the expressions may use
    (their values among ``values``)."""

    @staticmethod
    def defaults(m, n):
        d = {}
        for k in range(n):
            for i in range(1, m + 1):
                d[initial_name(i, k)] = 0.0
        for k in range(1, n + 1):
            d[f"tau{k}_max"] = 0.0
        d["max_step"] = 1e-3
        for i in range(1, m + 1):
            for j in range(i, m + 1):
                d[f"B{i}_{j}"] = "1" if i == j else "0"
        for i in range(1, m + 1):
            d[f"F{i}"] = "0"
        for i in range(1, m + 1):
            d[f"D{i}"] = "0"
        for k in range(1, n + 1):
            d[f"tau{k}"] = "0"
        d["delay_source"] = "internal"
        return d

    @classmethod
    def from_flat(cls, m, n, values, constants=()):
        unknown = set(values) - set(cls.defaults(m, n)) - {name for name, _ in constants}
        if unknown:
            raise KeyError(f"unknown parameter(s) {sorted(unknown)} of a plant with m = {m}, n = {n}")
        return cls(m, n, tuple(values.items()), tuple(constants))

    def flat(self):
        d = self.defaults(self.channels, self.order)
        d.update(self.constants)
        d.update(dict(self.values))
        return d

    def validate(self):
        """Check the values, compile the expressions; :class:`ParameterError` naming the parameter."""
        m, n = self.channels, self.order
        require(isinstance(m, int) and 1 <= m <= MAX_CHANNELS, "channels", m, f"1 <= channels <= {MAX_CHANNELS}")
        require(isinstance(n, int) and 2 <= n <= MAX_ORDER, "order", n, f"2 <= order <= {MAX_ORDER}")
        d = self.flat()
        defaults = {**self.defaults(m, n), **dict(self.constants)}
        for name, value in d.items():
            if isinstance(defaults[name], float):  # a Real parameter: a finite number, not text
                d[name] = finite_real(name, value)
        constants = {name: d[name] for name, _ in self.constants}
        require(d["max_step"] > 0, "max_step", d["max_step"], "max_step > 0")
        for k in range(1, n + 1):
            require(d[f"tau{k}_max"] >= 0, f"tau{k}_max", d[f"tau{k}_max"], f"tau{k}_max >= 0")
        require(d["delay_source"] in DELAY_SOURCES, "delay_source", d["delay_source"], "one of " + ", ".join(DELAY_SOURCES))
        states = state_names(m, n) + ("t",)
        compiled = {
            "B": {(i, j): _compile(f"B{i}_{j}", d[f"B{i}_{j}"], states, constants)
                  for i in range(1, m + 1) for j in range(i, m + 1)},
            "F": [_compile(f"F{i}", d[f"F{i}"], delayed_names(m, n), constants) for i in range(1, m + 1)],
            "D": [_compile(f"D{i}", d[f"D{i}"], states, constants) for i in range(1, m + 1)],
            "tau": [_compile(f"tau{k}", d[f"tau{k}"], ("t",), constants) for k in range(1, n + 1)],
        }
        object.__setattr__(self, "compiled", compiled)
        return self

    @property
    def initial_state(self):
        d = self.flat()
        return tuple(float(d[initial_name(i, k)]) for k in range(self.order) for i in range(1, self.channels + 1))


def _compile(name, text, variables, constants=None):
    if not isinstance(text, str):
        raise ParameterError(name, text, "an expression (text)")
    try:
        return Expression(text, variables, constants=constants)
    except ExpressionError as exc:
        raise ParameterError(name, text, f"an expression of {', '.join((*variables, *(constants or ())))}: "
                             f"{exc}") from None


class GeneralPlant(SteppedPlant):
    """The plant of :class:`GeneralPlantParams` as a stepping model with serializable state.

    Parameters
    ----------
    params : GeneralPlantParams
    t0 : float
        Start time, s.

    Raises
    ------
    ParameterError
        Also for a B that is not positive definite, or a τ_k outside ``[0, tau{k}_max]``, at
        the initial state and ``t0``; F and D must be finite there.
    """

    def __init__(self, params, t0=0.0):
        self.params = params.validate()
        m, n = params.channels, params.order
        self.m, self.n = m, n
        d = params.flat()
        c = params.compiled
        self._B = [[c["B"][(min(i, j), max(i, j))].at for j in range(1, m + 1)] for i in range(1, m + 1)]
        self._F = [f.at for f in c["F"]]
        self._D = [f.at for f in c["D"]]
        self._tau = [f.at for f in c["tau"]]
        self._tau_max = [float(d[f"tau{k}_max"]) for k in range(1, n + 1)]
        self._window = max(self._tau_max)
        self._external = d["delay_source"] == "external"
        self._max_step = float(d["max_step"])
        used = set()
        for f in c["F"]:
            used |= f.used
        names = delayed_names(m, n)
        self._delayed_used = tuple(j for j, name in enumerate(names) if name in used)
        self._accel = self._accelerations()
        blocks = {}
        for j in self._delayed_used:
            blocks.setdefault(j // m, []).append(j)
        self._delay_plan = tuple((k, self._tau[k], self._tau_max[k], bound_limit(self._tau_max[k]), tuple(js))
                                 for k, js in sorted(blocks.items()))
        self.reset(t0)
        self._check_initial(d)

    def _check_initial(self, d):
        t, x = self.t0, list(self.state)
        for k, (tau, high) in enumerate(zip(self._tau, self._tau_max), start=1):
            try:
                value = tau((t,))
            except (ArithmeticError, ValueError) as exc:
                raise ParameterError(f"tau{k}", d[f"tau{k}"], f"an expression of t defined at t = {t!r} ({exc})") from None
            require(within_bound(value, high), f"tau{k}", d[f"tau{k}"],
                    f"0 <= tau{k}(t) <= tau{k}_max = {high!r}; tau{k}({t!r}) = {value!r}")
        values = x + [t]
        for i, row in enumerate(self._B, start=1):
            for j, b in enumerate(row, start=1):
                try:
                    value = b(values)
                except (ArithmeticError, ValueError) as exc:
                    raise ParameterError(f"B{min(i, j)}_{max(i, j)}", d[f"B{min(i, j)}_{max(i, j)}"],
                                         f"an expression defined at the initial state ({exc})") from None
                require(math.isfinite(value), f"B{min(i, j)}_{max(i, j)}", d[f"B{min(i, j)}_{max(i, j)}"],
                        "finite at the initial state")
        if _cholesky([[b(values) for b in row] for row in self._B]) is None:
            raise ParameterError("B1_1", d["B1_1"], "B(x) symmetric positive definite at the initial state")
        for group, funcs, arguments in (("F", self._F, x), ("D", self._D, values)):
            for i, f in enumerate(funcs, start=1):
                try:
                    value = f(arguments)
                except (ArithmeticError, ValueError) as exc:
                    raise ParameterError(f"{group}{i}", d[f"{group}{i}"], f"defined at the initial state ({exc})") from None
                require(math.isfinite(value), f"{group}{i}", d[f"{group}{i}"], "finite at the initial state")

    def _accelerations(self):
        """``accel(t, x, delayed, u) -> ẋ_n`` with the expressions bound."""
        m = self.m
        B, F, D = self._B, self._F, self._D
        if m == 1:
            b = B[0][0]

            def accel(values, delayed, u):
                return ((F[0](delayed) + D[0](values) + u[0]) / b(values),)
        elif m == 2:
            b11, b12, b22 = B[0][0], B[0][1], B[1][1]
            f1, f2, d1, d2 = F[0], F[1], D[0], D[1]

            def accel(values, delayed, u):
                r1 = f1(delayed) + d1(values) + u[0]
                r2 = f2(delayed) + d2(values) + u[1]
                a11, a12, a22 = b11(values), b12(values), b22(values)
                det = a11 * a22 - a12 * a12
                return (a22 * r1 - a12 * r2) / det, (a11 * r2 - a12 * r1) / det
        else:
            def accel(values, delayed, u):
                r = [f(delayed) + dd(values) + ui for f, dd, ui in zip(F, D, u)]
                lower = _cholesky([[b(values) for b in row] for row in B])
                if lower is None:
                    raise ZeroDivisionError("B(x) is not positive definite")
                return _cholesky_solve(lower, r)
        return accel

    def do_step(self, step, u, delayed=None):
        """Integrate over one communication step with ``u`` (and, external, the delayed states) held."""
        if not step > 0:
            raise ValueError(f"communication step must be > 0, got {step!r}")
        count, tail = self._substeps_for(step)
        m, n = self.m, self.n
        mn = m * n
        u = tuple(float(v) for v in u)
        for i, value in enumerate(u, start=1):
            if not math.isfinite(value):
                raise NonFiniteStateError(self.time, f"u{i}", value, "input")
        accel = self._accel
        if self.history is None:
            if delayed is None:
                raise ValueError("delay_source = 'external' needs the delayed states as inputs")
            held = list(delayed)

            def rhs(t, x):
                values = list(x)
                values.append(t)
                return list(x[m:]) + list(accel(values, held, u))
        else:
            locate = self.history.locate
            plan = self._delay_plan
            zero = [0.0] * mn

            def rhs(t, x):
                dl = list(zero)
                for k, tau, high, limit, js in plan:
                    lag = tau((t,))
                    if not 0.0 <= lag <= limit:
                        raise NonFiniteStateError(t, f"tau{k + 1}", lag, f"outside [0, tau{k + 1}_max = {high!r}]")
                    p, q, f = locate(t - lag)
                    for j in js:
                        dl[j] = p[j] + f * (q[j] - p[j])
                values = list(x)
                values.append(t)
                return list(x[m:]) + list(accel(values, dl, u))
        def diverged(t, x, exc):
            worst = max(range(mn), key=lambda j: abs(x[j]))
            return NonFiniteStateError(t, state_names(m, n)[worst], x[worst],
                                       f"the state diverged ({exc}) in the step from this time")

        def check(x, t):
            for j, value in enumerate(x):
                if not math.isfinite(value):
                    raise NonFiniteStateError(t, state_names(m, n)[j], value)

        history = self.history
        push = None if history is None else (lambda x: history.push(tuple(x)))
        self._integrate(rhs, self.state, count, tail, diverged, check, push)


def _cholesky(a):
    """Lower Cholesky factor of the symmetric ``a``, or None if it is not positive definite."""
    size = len(a)
    lower = [[0.0] * size for _ in range(size)]
    for i in range(size):
        for j in range(i + 1):
            acc = a[i][j] - sum(lower[i][k] * lower[j][k] for k in range(j))
            if i == j:
                if not acc > 0.0:
                    return None
                lower[i][i] = math.sqrt(acc)
            else:
                lower[i][j] = acc / lower[j][j]
    return lower


def _cholesky_solve(lower, r):
    size = len(r)
    y = [0.0] * size
    for i in range(size):
        y[i] = (r[i] - sum(lower[i][k] * y[k] for k in range(i))) / lower[i][i]
    x = [0.0] * size
    for i in reversed(range(size)):
        x[i] = (y[i] - sum(lower[k][i] * x[k] for k in range(i + 1, size))) / lower[i][i]
    return x


def manipulator_as_general(p):
    """The flat parameters of the generic plant that make it the 2-DOF manipulator of MODEL.md §1
    in the "physical" form, for :class:`fmu_src.plant.ManipulatorParams` ``p`` (the constants
    folded as the manipulator folds them, so both evaluate the same floating-point operations)."""
    c = p.m2 * p.l1 * p.l2
    b22 = p.m2 * p.l2 * p.l2
    b11_0 = (p.m1 + p.m2) * p.l1 * p.l1 + b22
    d1_0 = (p.m1 + p.m2) * p.l1 * p.g
    d2_g = p.m2 * p.l2 * p.g
    d2_0 = p.m2 * p.l2
    w1, w2, q2d = "y1_d1_del", "y2_d1_del", "sin(y2_del)"
    values = {
        "y1_0": p.q1_0, "y2_0": p.q2_0, "y1_d1_0": p.qd1_0, "y2_d1_0": p.qd2_0,
        "tau1_max": p.tau1.max_delay, "tau2_max": p.tau2.max_delay, "max_step": p.max_step,
        "B1_1": f"{b11_0!r} + {2.0 * c!r}*cos(y2)", "B1_2": f"{b22!r} + {c!r}*cos(y2)", "B2_2": f"{b22!r}",
        "F1": f"-{c!r}*{w1}*{w2}*{q2d} - {c!r}*{w2}*({w1} + {w2})*{q2d}",
        "F2": f"{c!r}*{w1}*{w1}*{q2d}",
        "D1": f"{d1_0!r}*cos(y2) + {d2_g!r}*cos(y1 + y2)",
        "D2": f"{d2_0!r}*cos(y1 + y2)",
        "delay_source": p.delay_source,
    }
    for k, tau in ((1, p.tau1), (2, p.tau2)):
        values[f"tau{k}"] = f"{tau.a!r} + {tau.b!r}*sin({tau.omega!r}*t + {tau.phi!r})"
    return values


# -- a shaped reference: per channel A·sin(ω t + φ) + offset and n derivatives ----------------------

@dataclass(frozen=True)
class ShapedReferenceParams:
    """Per channel ``yd_i = A_i·sin(ω_i t + φ_i) + offset_i`` (names ``A{i} omega{i} phi{i}
    offset{i}``); defaults ``A = 1, ω = 1, φ = 0, offset = 0`` [ours]."""

    channels: int
    order: int
    values: tuple = ()

    @staticmethod
    def defaults(m):
        d = {}
        for i in range(1, m + 1):
            d.update({f"A{i}": 1.0, f"omega{i}": 1.0, f"phi{i}": 0.0, f"offset{i}": 0.0})
        return d

    @classmethod
    def from_flat(cls, m, n, values):
        unknown = set(values) - set(cls.defaults(m))
        if unknown:
            raise KeyError(f"unknown parameter(s) {sorted(unknown)} of a reference with m = {m}")
        return cls(m, n, tuple(values.items()))

    def flat(self):
        d = self.defaults(self.channels)
        d.update(dict(self.values))
        return d

    def validate(self):
        for name, value in self.flat().items():
            require_finite(name, value)
        return self

    def outputs(self, t):
        """``yd, yd', …, yd^(n)`` of every channel at ``t``, block by block."""
        d = self.flat()
        m = self.channels
        rows = [[] for _ in range(self.order + 1)]
        for i in range(1, m + 1):
            a, w = d[f"A{i}"], d[f"omega{i}"]
            arg = w * t + d[f"phi{i}"]
            s, c = math.sin(arg), math.cos(arg)
            coefficient = a
            for k in range(self.order + 1):
                value = (coefficient * s, coefficient * c, -coefficient * s, -coefficient * c)[k % 4]
                rows[k].append(value + d[f"offset{i}"] if k == 0 else value)
                coefficient *= w
        return tuple(v for row in rows for v in row)

    @staticmethod
    def names(m, n):
        return tuple(reference_name(i, k) for k in range(n + 1) for i in range(1, m + 1))
