"""Tier 1: the general controllers and plant of MODEL.md §8, and the expression compiler.

The 2-DOF laws are now the general laws with the paper's expressions; the specialised law
of before is kept here (:func:`specialised_adaptive`) as the independent reference they must
equal bit for bit.
"""

import ast
import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmu_src.controllers import AdaptiveLaw, AdaptiveParams, PDLaw, PDParams, sat, sgn
from fmu_src.errors import NonFiniteStateError, ParameterError
from fmu_src.expressions import _ALLOWED_NODES, ExpressionError, compile_expression
from fmu_src.general import (
    GeneralAdaptiveLaw,
    GeneralAdaptiveParams,
    GeneralPDLaw,
    GeneralPDParams,
    Shape,
    controller_inputs,
    state_names,
)
from fmu_src.general_plant import GeneralPlant, GeneralPlantParams, manipulator_as_general
from fmu_src.plant import ManipulatorParams, ManipulatorPlant


def specialised_adaptive(p, W, x, step):
    """The 2-DOF law as it was written before the general core: ``(outputs, new W)``."""
    q1, q2, qd1, qd2, yd1, yd2, yd1_dot, yd2_dot, yd1_ddot, yd2_ddot = x
    e1, e2 = q1 - yd1, q2 - yd2
    ed1, ed2 = qd1 - yd1_dot, qd2 - yd2_dot
    s1, s2 = ed1 + p.lambda1 * e1, ed2 + p.lambda2 * e2
    nu1, nu2 = -yd1_ddot + p.lambda1 * ed1, -yd2_ddot + p.lambda2 * ed2
    phi1, phi2 = math.cos(q2) + 2.0, 1.0 + 0.5 * math.sin(q1)
    phid1, phid2 = -math.sin(q2) * qd2, 0.5 * math.cos(q1) * qd1
    psi1, psi2 = phi1 * nu1 + 0.5 * phid1 * s1, phi2 * nu2 + 0.5 * phid2 * s2
    rate2 = qd1 * qd1 + qd2 * qd2
    r1, r2 = (p.c_rho1 * rate2) ** 2, (p.c_rho2 * rate2) ** 2
    scale = 2.0 * (1.0 - p.tau_bar) * p.alpha
    ups1 = r1 / scale * s1 / (s1 * s1 + p.eps_Y * p.eps_Y)
    ups2 = r2 / scale * s2 / (s2 * s2 + p.eps_Y * p.eps_Y)
    half_m_alpha = 0.5 * 2 * p.alpha
    u1_1 = -((p.K1_1 + half_m_alpha) * abs(s1) + abs(W[0] * psi1) + abs(ups1)) / p.beta1
    u1_2 = -((p.K1_2 + half_m_alpha) * abs(s2) + abs(W[1] * psi2) + abs(ups2)) / p.beta2
    rho = (p.gamma1 + p.gamma2 * math.sqrt(u1_1 * u1_1 + u1_2 * u1_2)) / p.rho_denominator
    sat1, sat2 = sat(s1, s2, p.eps_s)
    v1 = sgn(s1) * u1_1 - sat1 * rho / p.beta1
    v2 = sgn(s2) * u1_2 - sat2 * rho / p.beta2
    new = [W[0] + step * (p.Omega1 * psi1 * p.alpha * s1), W[1] + step * (p.Omega2 * psi2 * p.alpha * s2)]
    return (v1, v2, e1, e2, s1, s2, W[0], W[1]), new


def random_inputs(rng, size):
    return tuple(rng.uniform(-2.0, 2.0) for _ in range(size))


@pytest.mark.parametrize("params", [AdaptiveParams(), AdaptiveParams(lambda1=5.0, lambda2=2.5, c_rho1=0.0, eps_s=5.0)])
def test_adaptive_law_is_the_specialised_law_bit_for_bit(params):
    rng = random.Random(7)
    law, W = AdaptiveLaw(params), [params.W_hat1_0, params.W_hat2_0]
    for _ in range(500):
        x = random_inputs(rng, 10)
        expected, W = specialised_adaptive(params, W, x, 1e-3)
        assert law.output(x) == expected
        law.update(x, 1e-3)
        assert law.W == W


def test_pd_law_is_the_specialised_law_bit_for_bit():
    rng = random.Random(3)
    p, law = PDParams(Kp1=40.0, Kd2=7.0), PDLaw(PDParams(Kp1=40.0, Kd2=7.0))
    for _ in range(200):
        x = random_inputs(rng, 10)
        e1, e2, ed1, ed2 = x[0] - x[4], x[1] - x[5], x[2] - x[6], x[3] - x[7]
        assert law.output(x) == (-p.Kp1 * e1 - p.Kd1 * ed1, -p.Kp2 * e2 - p.Kd2 * ed2, e1, e2)


def test_inputs_of_the_general_laws_follow_the_2dof_order():
    assert controller_inputs(2, 2) == ("y1", "y2", "y1_d1", "y2_d1", "yd1", "yd2", "yd1_d1", "yd2_d1", "yd1_d2", "yd2_d2")
    assert controller_inputs(1, 3)[-1] == "yd1_d3"


# ---------------------------------------------------------------- the exact derivative of the regressor

REGRESSORS = ["cos(y2) + 2", "1 + 0.5*sin(y1)", "y1*y2_d1 - exp(0.3*y3)", "sqrt(2 + y1*y1)*atan(y2_d1)",
              "tanh(y3_d1)/(1.5 + cos(y1))", "abs(y2) ** 1.5 + max(y1, y3, y2_d1)", "log(3 + sin(y1_d1)) * tan(0.3*y2)",
              "(1 + y1*y1) ** y2 / 2", "min(2*y1, y2) - -y3"]


@pytest.mark.parametrize("text", REGRESSORS)
def test_regressor_derivative_matches_finite_differences(text):
    """Φ̇ = Σ_j ∂Φ/∂x_j·ẋ_j against a central difference along the flow x + δ·ẋ (n = 3, m = 3)."""
    names = state_names(3, 3)
    phi = compile_expression(text, names)
    rates = {n: n + "_d1" if "_d" not in n else n[:-1] + str(int(n[-1]) + 1) for n in names if not n.endswith("_d2")}
    phid = phi.time_derivative(rates)
    rng = random.Random(hash(text) % 1000)
    delta = 1e-6
    for _ in range(50):
        x = [rng.uniform(-1.0, 1.0) for _ in names]
        flow = [x[names.index(rates[n])] if n in rates else 0.0 for n in names]
        plus = phi.at([a + delta * b for a, b in zip(x, flow)])
        minus = phi.at([a - delta * b for a, b in zip(x, flow)])
        estimate = (plus - minus) / (2 * delta)
        # central difference: O(δ²) truncation plus O(ε/δ) round-off
        assert phid.at(x) == pytest.approx(estimate, rel=1e-6, abs=1e-7), (text, x)


def test_paper_regressor_derivative_is_the_hand_derivative():
    names = state_names(2, 2)
    rates = {"y1": "y1_d1", "y2": "y2_d1"}
    d1 = compile_expression("cos(y2) + 2", names).time_derivative(rates)
    d2 = compile_expression("1 + 0.5*sin(y1)", names).time_derivative(rates)
    rng = random.Random(11)
    for _ in range(200):
        q1, q2, qd1, qd2 = (rng.uniform(-3, 3) for _ in range(4))
        assert d1(q1, q2, qd1, qd2) == -math.sin(q2) * qd2
        assert d2(q1, q2, qd1, qd2) == 0.5 * math.cos(q1) * qd1


def test_general_law_for_three_channels_of_order_three_by_hand():
    shape = Shape(1, 3, (2,))
    p = GeneralAdaptiveParams(shape, regressor=("1; y1*y1_d1",), bounds=(("0", "2*y1_d1", "y1_d2"),),
                              lambdas=((4.0, 3.0),), K1=(2.0,), beta=(0.8,), Omega=((0.1, 0.2),), W_hat_0=((1.0, -0.5),),
                              gamma1=1.0, gamma2=0.1, alpha=3.0, eps_s=0.5, tau_bar=0.5, eps_Y=0.1)
    law = GeneralAdaptiveLaw(p)
    y, yd, ydd, r, rd, rdd, rddd = 0.3, -0.2, 0.4, 0.1, 0.5, -0.3, 0.2
    x = (y, yd, ydd, r, rd, rdd, rddd)
    e = (y - r, yd - rd, ydd - rdd)
    s = e[2] + 4 * e[1] + 3 * e[0]
    nu = -rddd + 4 * e[2] + 3 * e[1]
    phi, phid = (1.0, y * yd), (0.0, yd * yd + y * ydd)
    psi = [phi[j] * nu + 0.5 * phid[j] * s for j in range(2)]
    R = (2 * yd) ** 2 + ydd ** 2
    ups = R / (2 * 0.5 * 3.0) * s / (s * s + 0.01)
    u1 = -((2.0 + 0.5 * 3.0) * abs(s) + abs(1.0 * psi[0] - 0.5 * psi[1]) + abs(ups)) / 0.8
    rho = (1.0 + 0.1 * abs(u1)) / (1 - 0.1 / 0.8)
    sat = s / 0.5 if abs(s) <= 0.5 else math.copysign(1.0, s)
    v = math.copysign(1.0, s) * u1 - sat * rho / 0.8
    assert law.output(x) == pytest.approx((v, e[0], s, 1.0, -0.5), rel=1e-13)
    law.update(x, 0.01)
    assert law.weights[0] == pytest.approx([1.0 + 0.01 * 0.1 * psi[0] * 3.0 * s, -0.5 + 0.01 * 0.2 * psi[1] * 3.0 * s])


def test_general_pd_for_order_three():
    law = GeneralPDLaw(GeneralPDParams(Shape(2, 3), ((1.0, 2.0, 3.0), (4.0, 5.0, 6.0))))
    x = (1.0, 2.0, 0.5, 0.25, 0.1, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 9.0, 9.0)
    assert law.output(x) == (-1.0 - 1.0 - 0.3, -8.0 - 1.25 - 1.2, 1.0, 2.0)


# ---------------------------------------------------------------- refusals, one line naming the parameter

def refused(**changes):
    base = dict(shape=Shape(2, 2), regressor=("cos(y2) + 2", "1"))
    base.update(changes)
    with pytest.raises(ParameterError) as info:
        GeneralAdaptiveParams(**base).validate()
    assert "\n" not in str(info.value)
    return info.value


def test_refuses_a_regressor_of_the_highest_derivative():
    exc = refused(regressor=("cos(y2_d1)", "1"))
    assert exc.name == "Phi1" and "highest derivative" in exc.allowed and "y2_d1" in exc.allowed


def test_refuses_an_unknown_variable():
    exc = refused(regressor=("1", "sin(q1)"))
    assert exc.name == "Phi2" and "'q1'" in str(exc)
    exc = refused(bounds=(("0", "y1"), ("0", "0")))
    assert exc.name == "rho1_2" and "uses y1" in exc.allowed


@pytest.mark.parametrize("lambdas, name", [(((0.0,), (5.0,)), "lambda1_1"), (((10.0,), (-1.0,)), "lambda2_1")])
def test_refuses_lambda_not_positive(lambdas, name):
    assert refused(lambdas=lambdas).name == name


def test_refuses_a_non_hurwitz_surface_of_order_four():
    with pytest.raises(ParameterError, match="Hurwitz") as info:
        GeneralAdaptiveParams(Shape(1, 4), lambdas=((1.0, 1.0, 5.0),)).validate()   # a·b = 1 < c = 5
    assert info.value.name == "lambda1_1"
    GeneralAdaptiveParams(Shape(1, 4), lambdas=((3.0, 3.0, 1.0),)).validate()      # (p + 1)³: Hurwitz


def test_refuses_mismatched_lengths():
    assert refused(regressor=("1; cos(y1)", "1")).name == "Phi1"                     # built for l1 = 1
    assert refused(lambdas=((10.0, 2.0), (5.0,))).name == "lambda1"
    assert refused(K1=(1.0,)).name == "K1"
    assert refused(Omega=((0.1, 0.1), (0.1,))).name == "Omega1"


def test_refuses_bad_plant_expressions():
    def plant(**values):
        return GeneralPlant(GeneralPlantParams.from_flat(2, 2, values))

    with pytest.raises(ParameterError) as info:
        plant(F1="y1 + 1")                    # F takes the delayed states only
    assert info.value.name == "F1" and "unknown name 'y1'" in str(info.value)
    with pytest.raises(ParameterError, match="positive definite"):
        plant(B1_2="2")
    with pytest.raises(ParameterError) as info:
        plant(tau1="0.5")                     # above tau1_max = 0
    assert info.value.name == "tau1"
    with pytest.raises(ParameterError, match="D2"):
        plant(D2="log(y1)")                   # undefined at the initial state y1 = 0


# ---------------------------------------------------------------- the generic plant

def test_generic_plant_is_the_manipulator_physical_bit_for_bit():
    mp = ManipulatorParams(dynamics_form="physical")
    generic = GeneralPlant(GeneralPlantParams.from_flat(2, 2, manipulator_as_general(mp)))
    manipulator = ManipulatorPlant(mp)
    for k in range(2000):
        u = (8 * math.sin(0.01 * k), 3 * math.cos(0.013 * k))
        generic.do_step(1e-3, u)
        manipulator.do_step(1e-3, u)
        assert generic.state == tuple(manipulator.state)


def test_generic_plant_of_three_channels_is_a_chain_of_integrators_by_default():
    plant = GeneralPlant(GeneralPlantParams.from_flat(3, 3, {"B2_2": "2"}))
    for _ in range(100):
        plant.do_step(1e-2, (1.0, 1.0, -1.0))
    y1, y2, y3 = plant.state[:3]
    assert y1 == pytest.approx(1.0 / 6.0, rel=1e-9) and y2 == pytest.approx(1.0 / 12.0, rel=1e-9)
    assert y3 == pytest.approx(-1.0 / 6.0, rel=1e-9)


def test_generic_plant_state_round_trip_and_tau_checked_in_the_run():
    values = {"tau1": "0.1*(1 + sin(t))", "tau1_max": 0.2, "F1": "-y1_del", "F2": "-y2_d1_del"}
    a = GeneralPlant(GeneralPlantParams.from_flat(2, 2, values))
    for _ in range(30):
        a.do_step(1e-2, (1.0, 0.5))
    saved = a.get_state()
    a.do_step(1e-2, (1.0, 0.5))
    b = GeneralPlant(GeneralPlantParams.from_flat(2, 2, values))
    b.set_state(saved)
    b.do_step(1e-2, (1.0, 0.5))
    assert a.state == b.state
    late = GeneralPlant(GeneralPlantParams.from_flat(2, 2, {**values, "tau1": "0.1*t", "tau1_max": 0.05}))
    with pytest.raises(NonFiniteStateError, match="tau1"):
        for _ in range(100):
            late.do_step(1e-2, (0.0, 0.0))


# ---------------------------------------------------------------- the expression compiler (issue 8)

@pytest.mark.parametrize("text", ["min()", "sin(t, t)", "max(t)", "-" * 991 + "t", "1" + "0" * 400, "1e400",
                                  "(" * 300 + "t" + ")" * 300, "t % 2", "\x00", "abs()", "exp(t, 1)"])
def test_hostile_expressions_raise_the_compilers_own_error(text):
    with pytest.raises(ExpressionError) as info:
        compile_expression(text, ("t",))
    assert "\n" not in str(info.value) and len(str(info.value)) < 400


TOKENS = list("tv0123456789.+-*/()e ,_[]'=<>%@") + ["sin", "min", "**", "max(", "pi", "1e308", "lambda", "__", "if"]


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.text(max_size=40), st.lists(st.sampled_from(TOKENS), max_size=30).map("".join)))
def test_any_text_compiles_or_raises_expression_error_and_evaluates_only_its_grammar(text):
    try:
        f = compile_expression(text, ("t", "v"))
    except ExpressionError:
        return
    for node in ast.walk(ast.parse(text.strip(), mode="eval")):
        assert isinstance(node, _ALLOWED_NODES), type(node).__name__
    try:
        value = f(0.7, -1.3)
    except (ArithmeticError, ValueError):
        return
    assert isinstance(value, float)


@st.composite
def grammar(draw, depth=0):
    """(text, value at t = 0.4, v = -1.7) of an expression of the grammar, built with its value."""
    if depth > 4 or draw(st.booleans()):
        kind = draw(st.sampled_from(["num", "t", "v", "pi"]))
        if kind == "num":
            x = draw(st.floats(0.1, 9.0))
            return repr(x), x
        return {"t": ("t", 0.4), "v": ("v", -1.7), "pi": ("pi", math.pi)}[kind]
    op = draw(st.sampled_from(["+", "-", "*", "neg", "sin", "cos", "atan", "tanh", "abs", "max", "min"]))
    a, av = draw(grammar(depth + 1))
    if op in ("+", "-", "*", "max", "min"):
        b, bv = draw(grammar(depth + 1))
        if op in ("max", "min"):
            return f"{op}({a}, {b})", (max if op == "max" else min)(av, bv)
        return f"({a}) {op} ({b})", {"+": av + bv, "-": av - bv, "*": av * bv}[op]
    if op == "neg":
        return f"-({a})", -av
    return f"{op}({a})", {"sin": math.sin, "cos": math.cos, "atan": math.atan, "tanh": math.tanh, "abs": abs}[op](av)


@settings(max_examples=300, deadline=None)
@given(grammar())
def test_expressions_of_the_grammar_evaluate_to_their_value(case):
    text, value = case
    assert compile_expression(text, ("t", "v"))(0.4, -1.7) == value


class Generic(GeneralAdaptiveLaw):
    UNROLL = False


@pytest.mark.parametrize("params", [AdaptiveParams().general(), AdaptiveParams(c_rho2=0.0, eps_s=3.0).general(),
                                    GeneralAdaptiveParams(Shape(2, 2), regressor=("1", "cos(y1)"),
                                                          bounds=(("0", "y1_d1*y2_d1"), ("y2", "0")))])
def test_unrolled_two_channel_kernel_equals_the_generic_path(params):
    rng = random.Random(5)
    fast, generic = GeneralAdaptiveLaw(params), Generic(params)
    assert fast.output == fast._output_two and generic.output != generic._output_two  # which kernel runs
    for _ in range(300):
        x = random_inputs(rng, 10)
        assert fast.output(x) == generic.output(x)
        fast.update(x, 1e-3)
        generic.update(x, 1e-3)
        assert fast.get_state() == generic.get_state()


def test_generic_plant_external_delays_read_the_held_inputs():
    plant = GeneralPlant(GeneralPlantParams.from_flat(2, 2, {"F1": "-y1_del", "F2": "y2_d1_del", "delay_source": "external"}))
    for _ in range(100):
        plant.do_step(1e-2, (0.0, 0.0), delayed=(0.5, 0.0, 0.0, 0.25))   # y1_del = 0.5, y2_d1_del = 0.25
    y1, y2, y1d, y2d = plant.state
    assert y1 == pytest.approx(-0.25, rel=1e-12) and y2d == pytest.approx(0.25, rel=1e-12)
    with pytest.raises(ValueError, match="external"):
        GeneralPlant(GeneralPlantParams.from_flat(2, 2, {"delay_source": "external"})).do_step(1e-2, (0.0, 0.0))
