"""Tier 1: the numerical core against facts that can be derived by hand."""

import json
import math
import random

import pytest

from fmu_src import controllers as ctl
from fmu_src.controllers import AdaptiveLaw, AdaptiveParams, NeuralLaw, NeuralParams, PDLaw, PDParams, sat, sgn
from fmu_src.deadzone import DeadZone, DeadZoneChannel
from fmu_src.delay import PAPER_TAU1, PAPER_TAU2, DelayHistory, DelayProfile
from fmu_src.errors import NonFiniteStateError, ParameterError
from fmu_src.expressions import ExpressionError, compile_expression
from fmu_src.integrate import rk4_step, substeps
from fmu_src.plant import ManipulatorParams, ManipulatorPlant, acceleration, inertia, make_rhs
from fmu_src.reference import Reference, SineReference


# ---------------------------------------------------------------- dead-zone

@pytest.mark.parametrize("v, u", [
    (-3.0, 0.5 * (-3.0 + 0.5)), (-0.5, 0.0), (-0.2, 0.0), (0.0, 0.0), (0.4999, 0.0),
    (0.5, 0.0), (1.0, 1.5 * 0.5), (10.0, 1.5 * 9.5),
])
def test_deadzone_table_joint1(v, u):
    assert DeadZone().channels[0](v) == pytest.approx(u, abs=1e-15)


def test_deadzone_joint2_and_pair():
    dz = DeadZone()
    assert dz(0.0, -3.0) == (0.0, pytest.approx(1.5 * (-3.0 + 2.5)))
    assert dz(0.0, 3.0) == (0.0, pytest.approx(2.5 * (3.0 - 2.0)))


@pytest.mark.parametrize("channel", [DeadZone().channels[0], DeadZone().channels[1],
                                     DeadZoneChannel(-1.0, 2.0, 1.0, 1.0, g_l="v + 1", g_r="(v - 2) + 0.3*(v - 2)**3")])
def test_deadzone_continuous_at_break_points(channel):
    for b in (channel.b_l, channel.b_r):
        for d in (1e-9, 1e-12):
            assert abs(channel(b - d) - channel(b + d)) < 1e-8


def test_deadzone_nonlinear_branch_and_validation():
    ch = DeadZoneChannel(-1.0, 1.0, 1.0, 1.0, g_r="2*(v - 1) + (v - 1)**2").validate("1")
    assert ch(3.0) == pytest.approx(8.0)
    with pytest.raises(ParameterError, match="g1r"):
        DeadZoneChannel(-1.0, 1.0, 1.0, 1.0, g_r="v").validate("1")
    with pytest.raises(ParameterError, match="g1l"):
        DeadZoneChannel(-1.0, 1.0, 1.0, 1.0, g_l="__import__('os')").validate("1")
    # real-valued only: (v + 1)**1.5 is complex for v < -1, sqrt(v - 1) undefined below 1
    with pytest.raises(ParameterError, match="g1l"):
        DeadZoneChannel(-1.0, 1.0, 1.0, 1.0, g_l="(v + 1)**1.5").validate("1")
    with pytest.raises(ParameterError, match="g1r"):
        DeadZoneChannel(-1.0, 1.0, 1.0, 1.0, g_r="sqrt(1 - v)").validate("1")
    assert DeadZoneChannel(-1.0, 1.0, 1.0, 1.0, g_l="-(-(v + 1))**1.5").validate("1")(-2.0) == -1.0


@pytest.mark.parametrize("kwargs, name", [
    (dict(b_l=0.0), "b1l"), (dict(b_r=0.0), "b1r"), (dict(k_l=0.0), "k1l"), (dict(k_r=-1.0), "k1r"),
    (dict(b_l=float("nan")), "b1l"),
])
def test_deadzone_refuses_bad_parameters(kwargs, name):
    with pytest.raises(ParameterError) as info:
        DeadZoneChannel(**kwargs).validate("1")
    assert info.value.name == name and "allowed" in str(info.value)


# ---------------------------------------------------------------- expressions

def test_expression_values():
    f = compile_expression("0.2*(1.1 + sin(t))", ("t",))
    assert f(0.3) == 0.2 * (1.1 + math.sin(0.3))
    g = compile_expression("max(abs(-x), 2) ** 2 - sqrt(y) / e + pi", ("x", "y"))
    assert g(3.0, 4.0) == pytest.approx(9.0 - 2.0 / math.e + math.pi)


@pytest.mark.parametrize("text", [
    "__import__('os')", "os.system('ls')", "t.real", "(1).__class__", "[1, 2]", "t[0]",
    "lambda: 1", "sin(t, x=1)", "'a'", "t if t else 1", "open('f')", "sin", "1 +", "True", "t == 1",
])
def test_expression_refuses_outside_whitelist(text):
    with pytest.raises(ExpressionError):
        compile_expression(text, ("t",))


# ---------------------------------------------------------------- delays

def test_delay_profile_paper_values():
    for t in (0.0, 0.7, 2.0):
        assert PAPER_TAU1(t) == pytest.approx(0.2 * (1.1 + math.sin(t)))
        assert PAPER_TAU2(t) == pytest.approx(1 - 0.5 * math.cos(t))
    assert PAPER_TAU1.validate() and PAPER_TAU2.validate()


@pytest.mark.parametrize("profile, name", [
    (DelayProfile(a=0.1, b=0.2), "tau_b"), (DelayProfile(a=2.0, b=1.0, omega=1.0), "tau_omega"),
    (DelayProfile(a=-1.0, b=0.0), "tau_a"), (DelayProfile(a=1.0, b=0.5, omega=float("inf")), "tau_omega"),
])
def test_delay_profile_refused(profile, name):
    with pytest.raises(ParameterError) as info:
        profile.validate("tau")
    assert info.value.name == name


def test_history_exact_on_linear_signal_and_bounded():
    h, window = 1e-3, 0.5
    hist = DelayHistory((1.0, -2.0), t0=0.0, h=h, window=window)
    size = hist.size
    for k in range(1, 5001):
        t = k * h
        hist.push((1.0 + 3.0 * t, -2.0 + 0.5 * t))
        for lag in (0.0, 0.00037, 0.1234, window):
            td = t - lag
            expect = (1.0 + 3.0 * max(td, 0.0), -2.0 + 0.5 * max(td, 0.0))
            got = hist.sample(td)
            assert got[0] == pytest.approx(expect[0], abs=1e-12) and got[1] == pytest.approx(expect[1], abs=1e-12)
    assert len(hist.buffer) == size == math.ceil(window / h) + 3
    assert hist.sample(-1.0) == [1.0, -2.0]
    assert hist.sample(6.0) == pytest.approx((1.0 + 15.0, -2.0 + 2.5))
    again = DelayHistory.from_state(json.loads(json.dumps(hist.get_state())))
    assert again.sample(4.9876) == hist.sample(4.9876)


# ---------------------------------------------------------------- RK4

def test_rk4_fourth_order_convergence():
    def f(t, x):
        return [x[1], -x[0]]

    errors = []
    for n in (10, 20, 40, 80):
        h, x = 1.0 / n, [1.0, 0.0]
        for i in range(n):
            x = rk4_step(f, i * h, x, h)
        errors.append(abs(x[0] - math.cos(1.0)) + abs(x[1] + math.sin(1.0)))
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:])]
    assert all(3.8 < p < 4.2 for p in orders), orders


def test_substeps():
    assert substeps(1e-3, 1e-3) == 1
    assert substeps(1e-3, 4e-4) == 3
    assert substeps(0.01, 1e-3) == 10


# ---------------------------------------------------------------- plant

def test_inertia_symmetric_positive_definite():
    p = ManipulatorParams()
    for q2 in [i * 0.1 for i in range(-70, 70)]:
        b11, b12, b22 = inertia(p, q2)
        assert b11 > 0 and b11 * b22 - b12 * b12 > 0


def _cancelling_torque(p, q, qd_del, q_del, a_des):
    """u with q̈ = a_des in the paper form: u = Bd·(a_des − B⁻¹F) − D."""
    c = p.m2 * p.l1 * p.l2
    s = math.sin(q_del[1])
    f1 = -c * qd_del[0] * qd_del[1] * s - c * qd_del[1] * (qd_del[0] + qd_del[1]) * s
    f2 = c * qd_del[0] ** 2 * s
    b11, b12, b22 = inertia(p, q[1])
    det = b11 * b22 - b12 * b12
    bf1, bf2 = (b22 * f1 - b12 * f2) / det, (b11 * f2 - b12 * f1) / det
    d1 = (p.m1 + p.m2) * p.l1 * p.g * math.cos(q[1]) + p.m2 * p.l2 * p.g * math.cos(q[0] + q[1])
    d2 = p.m2 * p.l2 * math.cos(q[0] + q[1])
    bd1 = 2 * c * (math.cos(q[1]) + 2)
    bd2 = p.m2 * p.l2 ** 2 * (1 + 0.5 * math.sin(q[0]))
    return bd1 * (a_des[0] - bf1) - d1, bd2 * (a_des[1] - bf2) - d2


def test_plant_with_cancelling_input_is_a_double_integrator():
    p = ManipulatorParams()
    rng = random.Random(3)
    for _ in range(50):
        q = (rng.uniform(-3, 3), rng.uniform(-3, 3))
        q_del = (rng.uniform(-3, 3), rng.uniform(-3, 3))
        qd_del = (rng.uniform(-2, 2), rng.uniform(-2, 2))
        a = (rng.uniform(-5, 5), rng.uniform(-5, 5))
        u = _cancelling_torque(p, q, qd_del, q_del, a)
        got = acceleration(p, q, q_del, qd_del, u)
        assert got == pytest.approx(a, abs=1e-9)
    # integrate the cancelled system with the plant's own right-hand side: exact parabola
    accel, a_des = make_rhs(p), (1.5, -0.75)

    def rhs(t, x):
        q, qd_del = (x[0], x[1]), (0.3 * math.sin(t), x[3])
        u = _cancelling_torque(p, q, qd_del, (0.0, x[1] - 0.2), a_des)
        return [x[2], x[3], *accel(q, x[1] - 0.2, qd_del[0], qd_del[1], u)]

    x, h = [0.3, 0.5, 0.1, -0.2], 1e-2
    for i in range(200):
        x = rk4_step(rhs, i * h, x, h)
    T = 2.0
    assert x == pytest.approx([0.3 + 0.1 * T + 0.75 * T * T, 0.5 - 0.2 * T - 0.375 * T * T,
                               0.1 + 1.5 * T, -0.2 - 0.75 * T], abs=1e-9)


def test_physical_form():
    p = ManipulatorParams(dynamics_form="physical")
    q, q_del, qd_del, u = (0.3, 0.5), (0.1, 0.2), (0.4, -0.3), (1.0, -2.0)
    b11, b12, b22 = inertia(p, q[1])
    c = p.m2 * p.l1 * p.l2
    s = math.sin(q_del[1])
    f = (-c * qd_del[0] * qd_del[1] * s - c * qd_del[1] * (qd_del[0] + qd_del[1]) * s, c * qd_del[0] ** 2 * s)
    d = ((p.m1 + p.m2) * p.l1 * p.g * math.cos(q[1]) + p.m2 * p.l2 * p.g * math.cos(q[0] + q[1]),
         p.m2 * p.l2 * math.cos(q[0] + q[1]))
    r = (f[0] + d[0] + u[0], f[1] + d[1] + u[1])
    got = acceleration(p, q, q_del, qd_del, u)
    # B·q̈ = F + D + u
    assert b11 * got[0] + b12 * got[1] == pytest.approx(r[0]) and b12 * got[0] + b22 * got[1] == pytest.approx(r[1])


def test_plant_internal_equals_external_with_the_same_delayed_values():
    """With delays longer than the run, internal look-ups return the initial state: so does external."""
    long = DelayProfile(a=5.0, b=0.0)
    internal = ManipulatorPlant(ManipulatorParams(tau1=long, tau2=long))
    external = ManipulatorPlant(ManipulatorParams(tau1=long, tau2=long, delay_source="external"))
    x0 = internal.params.initial_state
    for _ in range(100):
        internal.do_step(1e-3, (1.0, -0.5))
        external.do_step(1e-3, (1.0, -0.5), delayed=x0)
    assert internal.outputs == external.outputs
    assert internal.time == pytest.approx(0.1)


def test_plant_state_round_trip_is_bit_exact():
    plant = ManipulatorPlant()
    for _ in range(300):
        plant.do_step(1e-3, (2.0, 1.0))
    saved = json.loads(json.dumps(plant.get_state()))
    run1 = []
    for _ in range(300):
        plant.do_step(1e-3, (2.0, 1.0))
        run1.append(plant.outputs)
    plant.set_state(saved)
    run2 = []
    for _ in range(300):
        plant.do_step(1e-3, (2.0, 1.0))
        run2.append(plant.outputs)
    assert run1 == run2


def test_plant_substeps_and_step_checks():
    plant = ManipulatorPlant(ManipulatorParams(max_step=4e-4))
    plant.do_step(1e-3, (0.0, 0.0))
    assert plant.h == pytest.approx(1e-3 / 3) and plant.steps == 3
    plant.do_step(2e-3, (0.0, 0.0))
    assert plant.steps == 9
    plant.do_step(2e-3 * (1 + 1e-12), (0.0, 0.0))  # a multiple up to round-off: on the grid
    assert plant.steps == 15 and plant.tail == 0.0
    plant.do_step(1.5e-4, (0.0, 0.0))  # shorter than h: a final step, off the grid
    assert plant.steps == 15 and plant.tail == 1.5e-4 and plant.history.newest == 15
    with pytest.raises(ValueError, match="must be the last one"):
        plant.do_step(1e-3, (0.0, 0.0))


def test_plant_non_finite_state_is_reported():
    plant = ManipulatorPlant()
    with pytest.raises(NonFiniteStateError) as info:
        plant.do_step(1e-3, (float("nan"), 0.0))
    assert info.value.variable == "u1" and info.value.time == 0.0


@pytest.mark.parametrize("kwargs, name", [
    (dict(m1=-6.0), "m1"), (dict(l2=0.0), "l2"), (dict(max_step=0.0), "max_step"),
    (dict(tau1=DelayProfile(a=0.1, b=0.2)), "tau1_b"), (dict(tau2=DelayProfile(a=2.0, b=1.5)), "tau2_omega"),
    (dict(dynamics_form="other"), "dynamics_form"), (dict(delay_source="x"), "delay_source"),
])
def test_plant_refuses_bad_parameters(kwargs, name):
    with pytest.raises(ParameterError) as info:
        ManipulatorParams(**kwargs).validate()
    assert info.value.name == name


# ---------------------------------------------------------------- reference

def test_reference_paper_and_derivatives():
    ref = Reference()
    t = 0.8
    assert ref.outputs(t) == pytest.approx((math.sin(t), math.cos(t), math.cos(t), -math.sin(t),
                                            -math.sin(t), -math.cos(t)))
    r = SineReference(amplitude=0.5, omega=2.0, phase=0.1, offset=0.2)
    d = 1e-6
    y0, y1, y2 = r.evaluate(t)
    assert y1 == pytest.approx((r.evaluate(t + d)[0] - r.evaluate(t - d)[0]) / (2 * d), rel=1e-6)
    assert y2 == pytest.approx((r.evaluate(t + d)[1] - r.evaluate(t - d)[1]) / (2 * d), rel=1e-6)


# ---------------------------------------------------------------- controllers

def test_sgn_and_sat_edge_cases():
    assert (sgn(0.0), sgn(-0.0), sgn(2.0), sgn(-1e-300)) == (0.0, 0.0, 1.0, -1.0)
    assert sat(0.0, 0.0, 0.2) == (0.0, 0.0)
    assert sat(0.1, 0.0, 0.2) == (0.5, 0.0)
    assert sat(3.0, 4.0, 0.2) == (0.6, 0.8)
    assert sat(0.12, 0.16, 0.2) == pytest.approx((0.6, 0.8))


X0 = (0.3, 0.5, 0.1, -0.2, 0.0, 1.0, 1.0, 0.0, 0.0, -1.0)


def test_adaptive_law_term_by_term():
    p = AdaptiveParams()
    law = AdaptiveLaw(p)
    q1, q2, qd1, qd2, yd1, yd2, yd1d, yd2d, yd1dd, yd2dd = X0
    e = (0.3, -0.5)
    ed = (0.1 - 1.0, -0.2)
    s = (ed[0] + 10 * e[0], ed[1] + 5 * e[1])                      # (2.1, -2.7)
    nu = (-yd1dd + 10 * ed[0], -yd2dd + 5 * ed[1])                 # (-9.0, 0.0)
    phi = (math.cos(q2) + 2, 1 + 0.5 * math.sin(q1))
    phid = (-math.sin(q2) * qd2, 0.5 * math.cos(q1) * qd1)
    psi = [phi[i] * nu[i] + 0.5 * phid[i] * s[i] for i in range(2)]
    R = (1.92 * (qd1 ** 2 + qd2 ** 2)) ** 2
    ups = [R / (2 * 0.4 * 14) * s[i] / (s[i] ** 2 + 0.05 ** 2) for i in range(2)]
    W = (-0.1, 1.0)
    K1, beta = (10, 5), (0.3, 1.1)
    u1 = [-((K1[i] + 14) * abs(s[i]) + abs(W[i] * psi[i]) + abs(ups[i])) / beta[i] for i in range(2)]
    rho = (7.2 + 0.2 * math.hypot(*u1)) / (1 - 0.2 / 0.3)
    ns = math.hypot(*s)                                            # > eps_s: unit vector
    v = [math.copysign(1, s[i]) * u1[i] - s[i] / ns * rho / beta[i] for i in range(2)]
    out = law.output(X0)
    assert out == pytest.approx((v[0], v[1], e[0], e[1], s[0], s[1], W[0], W[1]), rel=1e-13)
    law.update(X0, 1e-3)
    assert law.W == pytest.approx([W[0] + 1e-3 * 0.02 * psi[0] * 14 * s[0], W[1] + 1e-3 * 0.1 * psi[1] * 14 * s[1]])
    assert law.output(X0)[6:] == tuple(law.W)  # the weights are reported from the new state


def test_adaptive_law_s_zero_and_no_upsilon():
    x = (0.2, 0.4, 0.1, -0.3, 0.2, 0.4, 0.1, -0.3, 1.0, 2.0)  # exact tracking: e = 0, s = 0
    out = AdaptiveLaw(AdaptiveParams(c_rho1=0.0, c_rho2=0.0)).output(x)
    assert out[2:6] == (0.0, 0.0, 0.0, 0.0)
    assert out[0] == 0.0 and out[1] == 0.0   # sgn(0) = 0 and sat(0) = 0


def test_adaptive_refuses_rho_denominator_and_beta():
    with pytest.raises(ParameterError, match="gamma2"):
        AdaptiveParams(gamma2=0.5).validate()
    with pytest.raises(ParameterError, match="beta1"):
        AdaptiveParams(beta1=0.0).validate()
    with pytest.raises(ParameterError, match="tau_bar"):
        AdaptiveParams(tau_bar=1.0).validate()


def test_pd_law():
    out = PDLaw(PDParams()).output(X0)
    assert out == pytest.approx((-45 * 0.3 - 10 * -0.9, -35 * -0.5 - 10 * -0.2, 0.3, -0.5))


def test_neural_initial_weights_reproducible_and_ordered():
    rng = random.Random(1)
    expect = [[rng.uniform(-0.5, 0.5) for _ in range(10)] for _ in range(6)]
    law = NeuralLaw(NeuralParams())
    assert law.V[0] == expect
    assert law.V[1] == ctl.initial_input_weights(2, 10)


def test_neural_law_band_and_update():
    law = NeuralLaw(NeuralParams())
    x_small = (1e-3, 1.0, 1.0, 0.0) + Reference().outputs(0.0)     # s1 = 1e-3*7.5 < c_s
    out = law.output(x_small)
    assert out[0] == pytest.approx(-3.0 * 7.5e-3)
    before = law.get_state()
    law.update(x_small, 1e-3)
    assert law.W[0] == before["W"][0] and law.V[0] == before["V"][0]
    # outside the band: Euler step of W from its value at t_k with the t_k signals
    law2 = NeuralLaw(NeuralParams())
    e, s, z, a, S, dS = law2._joint_signals(X0, 0)
    law2.update(X0, 1e-3)
    assert law2.W[0] == pytest.approx([1e-3 * 2.5 * (S[k] - dS[k] * a[k]) * s for k in range(10)])
    assert law2.V[0][0][0] == pytest.approx(before["V"][0][0][0] * (1 - 1e-3 * 15 * 0.01))  # W(t_k) = 0
    assert law2.psi[0] == pytest.approx(1e-3 * 3.5 * s * math.tanh(s / 0.15))


def test_law_state_round_trip():
    for law in (AdaptiveLaw(AdaptiveParams()), NeuralLaw(NeuralParams())):
        for _ in range(5):
            law.update(X0, 1e-3)
        saved = json.loads(json.dumps(law.get_state()))
        law.update(X0, 1e-3)
        after = law.output(X0)
        law.set_state(saved)
        law.update(X0, 1e-3)
        assert law.output(X0) == after


# ---------------------------------------------------------------- flat parameter views

def test_flat_parameters_round_trip_and_unknown_names():
    from fmu_src.models import PARAMETERS, parameters_of

    for name, cls in PARAMETERS.items():
        default = cls()
        assert cls.from_flat(default.flat()) == default, name
        with pytest.raises(KeyError):
            cls.from_flat({"no_such_parameter": 1.0})
    plant = parameters_of("Manipulator", {"tau2_b": 0.25, "m1": 7.0})
    assert plant.tau2 == DelayProfile(1.0, 0.25, 1.0, -math.pi / 2) and plant.m1 == 7.0
    with pytest.raises(ParameterError, match="b2r"):
        parameters_of("DeadZone", {"b2r": -1.0})


def test_history_holds_the_newest_value_up_to_one_step_ahead():
    """Between the newest point and the next one the history is constant (RK4 stages look
    there), never an interpolation towards a stale slot of the ring buffer."""
    hist = DelayHistory((0.0,), t0=0.0, h=1.0, window=1.0)
    for value in (1.0, 2.0, 3.0):
        hist.push((value,))
    assert hist.sample(3.0) == [3.0]
    assert hist.sample(3.5) == [3.0]
    assert hist.sample(2.5) == [2.5]
    assert hist.sample(-1.0) == [0.0]


def test_defaults_are_the_values_of_the_specification():
    """docs/MODEL.md §1-6, written out: a changed default is a changed model."""
    from fmu_src.models import PARAMETERS

    paper = {
        "Manipulator": dict(m1=6.0, m2=3.0, l1=0.8, l2=0.4, g=9.81, q1_0=0.3, q2_0=0.5, qd1_0=0.0,
                            qd2_0=0.0, tau1_a=0.22, tau1_b=0.2, tau1_omega=1.0, tau1_phi=0.0,
                            tau2_a=1.0, tau2_b=0.5, tau2_omega=1.0, tau2_phi=-math.pi / 2,
                            max_step=1e-3, dynamics_form="paper", delay_source="internal"),
        "DeadZone": dict(b1l=-0.5, b1r=0.5, k1l=0.5, k1r=1.5, b2l=-2.5, b2r=2.0, k2l=1.5, k2r=2.5,
                         g1l="", g1r="", g2l="", g2r=""),
        "Reference": dict(A1=1.0, omega1=1.0, phi1=0.0, offset1=0.0, A2=1.0, omega2=1.0,
                          phi2=math.pi / 2, offset2=0.0),
        "AdaptiveController": dict(lambda1=10.0, lambda2=5.0, gamma1=7.2, gamma2=0.2, Omega1=0.02,
                                   Omega2=0.1, K1_1=10.0, K1_2=5.0, beta1=0.3, beta2=1.1,
                                   alpha=14.0, eps_s=0.2, tau_bar=0.6, W_hat1_0=-0.1,
                                   W_hat2_0=1.0, c_rho1=1.92, c_rho2=1.92, eps_Y=0.05),
        "PDController": dict(Kp1=45.0, Kp2=35.0, Kd1=10.0, Kd2=10.0),
        "NeuralController": dict(lambda1=7.5, lambda2=5.0, k1_1=3.0, k1_2=3.2, k3_1=0.02,
                                 k3_2=0.02, eta1=0.15, eta2=0.2, gamma0_1=3.5, gamma0_2=3.5,
                                 c_s1=0.1, c_s2=0.1, sigma1=0.01, sigma2=0.01, sigma_w=0.1,
                                 sigma_v=0.01, Gamma_w=2.5, Gamma_v=15.0, n_hidden=10, seed1=1,
                                 seed2=2),
        # not in the paper: a pass-through (tau = 0) on each of the four channels by default
        "TransportDelay": {f"{name}{i}": value for i in range(1, 5)
                           for name, value in (("tau", "0"), ("max_delay", 1.0), ("initial", ""))},
    }
    assert set(paper) == set(PARAMETERS)
    for identifier, values in paper.items():
        assert PARAMETERS[identifier]().flat() == values, identifier
    assert (PAPER_TAU1.a, PAPER_TAU1.b, PAPER_TAU2.a, PAPER_TAU2.b) == (0.22, 0.2, 1.0, 0.5)


def test_delay_profile_bounds_are_the_specification():
    """|b| <= a (equality allowed) and |b·ω| < 1, with ω entering as a product."""
    DelayProfile(a=0.5, b=0.5, omega=1.0, phi=0.0).validate("tau1")
    DelayProfile(a=1.0, b=-0.5, omega=1.9, phi=0.0).validate("tau1")
    with pytest.raises(ParameterError, match="tau1_omega"):
        DelayProfile(a=1.0, b=0.5, omega=3.0, phi=0.0).validate("tau1")
    with pytest.raises(ParameterError, match="tau1_b"):
        DelayProfile(a=0.5, b=0.5000001, omega=1.0, phi=0.0).validate("tau1")


def test_history_grid_starts_at_its_own_t0():
    hist = DelayHistory((0.0,), t0=2.0, h=0.5, window=2.0)
    for value in (1.0, 2.0):
        hist.push((value,))
    assert hist.sample(2.25) == [0.5]
    assert hist.sample(2.75) == [1.5]
    assert hist.sample(1.0) == [0.0]


def test_expression_length_limit_is_inclusive():
    assert compile_expression(" " * 999 + "1", ("t",))(0.0) == 1.0  # 1000 characters
    with pytest.raises(ExpressionError, match="longer than 1000"):
        compile_expression(" " * 1000 + "1", ("t",))


XR = (0.31, -0.52, 0.13, -0.27, 0.05, 0.83, 0.61, -0.44, 0.29, -0.71)
"""The ten controller inputs, all different: an input read at the wrong index shows."""


@pytest.mark.parametrize("law", [AdaptiveLaw(AdaptiveParams()), PDLaw(PDParams()),
                                 NeuralLaw(NeuralParams())], ids=["adaptive", "pd", "neural"])
def test_laws_read_each_input_at_its_place(law):
    out = dict(zip(law.OUTPUTS, law.output(XR)))
    assert out["e1"] == XR[0] - XR[4] and out["e2"] == XR[1] - XR[5]
    if "s1" in out:
        lam = (law.params.lambda1, law.params.lambda2)
        for i in (0, 1):
            s = (XR[2 + i] - XR[6 + i]) + lam[i] * (XR[i] - XR[4 + i])
            assert out[f"s{i + 1}"] == pytest.approx(s, rel=1e-15)


def test_pd_law_on_distinct_inputs():
    v1, v2, _, _ = PDLaw(PDParams()).output(XR)
    assert v1 == pytest.approx(-45 * (XR[0] - XR[4]) - 10 * (XR[2] - XR[6]), rel=1e-15)
    assert v2 == pytest.approx(-35 * (XR[1] - XR[5]) - 10 * (XR[3] - XR[7]), rel=1e-15)


def test_neural_network_input_and_weight_norms():
    law = NeuralLaw(NeuralParams())
    for _ in range(3):
        law.update(XR, 1e-2)
    for i in (0, 1):
        e, s, z, a, S, dS = law._joint_signals(XR, i)
        assert z[:4] == XR[:4] and z[5] == 1.0
        assert S == pytest.approx([1.0 / (1.0 + math.exp(-ak)) for ak in a], rel=1e-15)
    out = dict(zip(law.OUTPUTS, law.output(XR)))
    assert law.W[0] != law.W[1]
    for i in (1, 2):
        norm = math.sqrt(sum(w * w for w in law.W[i - 1]))
        assert out[f"W_hat{i}"] == pytest.approx(norm, rel=1e-15)


def test_rk4_uses_the_stage_times():
    """x' = t³ from t = 1: RK4 is Simpson's rule here, exact for a cubic."""
    (x,) = rk4_step(lambda t, x: [t ** 3], 1.0, [0.0], 0.5)
    assert x == pytest.approx((1.5 ** 4 - 1.0) / 4, rel=1e-14)


def test_reference_offset_and_phase():
    ref = SineReference(amplitude=2.0, omega=3.0, phase=0.5, offset=0.25)
    y, yd, ydd = ref.evaluate(0.7)
    assert y == pytest.approx(2.0 * math.sin(2.6) + 0.25, rel=1e-15)
    assert yd == pytest.approx(6.0 * math.cos(2.6), rel=1e-15)
    assert ydd == pytest.approx(-18.0 * math.sin(2.6), rel=1e-15)


def test_external_plant_reads_each_delayed_input_at_its_place():
    p = ManipulatorParams(delay_source="external")
    plant = ManipulatorPlant(p)
    delayed = (0.11, 0.27, -0.35, 0.42)
    u = (1.5, -0.7)
    plant.do_step(1e-3, u, delayed)

    def f(t, x):
        return [x[2], x[3], *acceleration(p, (x[0], x[1]), delayed[:2], delayed[2:], u)]

    expected = rk4_step(f, 0.0, list(p.initial_state), 1e-3)
    assert list(plant.outputs) == pytest.approx(expected, rel=1e-13, abs=1e-15)


@pytest.mark.parametrize("tail", [1.0946799022804043e-13, 2.5e-4])
def test_a_final_step_off_the_grid_is_integrated_exactly(tail):
    """A master that sums t += H ends with a step of ~1e-13 s (OMSimulator to 2 s): it is one RK4
    step of exactly that length from the grid point, and the history keeps its grid."""
    params = ManipulatorParams()
    plant = ManipulatorPlant(params)
    for _ in range(50):
        plant.do_step(1e-3, (1.0, -0.5))
    before, steps, newest = plant.state, plant.steps, plant.history.newest
    slots = list(plant.history.buffer)
    history = plant.history
    rhs_time = plant.time
    plant.do_step(tail, (1.0, -0.5))
    assert plant.steps == steps and plant.history.newest == newest and plant.history.buffer == slots
    assert plant.time == rhs_time + tail

    def rhs(t, x):  # the plant's own right-hand side with its history, as in do_step
        p, n, f = history.locate(t - plant._tau1(t))
        q2_del = p[1] + f * (n[1] - p[1])
        p, n, f = history.locate(t - plant._tau2(t))
        a1, a2 = plant._accel(x, q2_del, p[2] + f * (n[2] - p[2]), p[3] + f * (n[3] - p[3]), (1.0, -0.5))
        return (x[2], x[3], a1, a2)

    assert plant.state == tuple(rk4_step(rhs, rhs_time, before, tail))
    assert plant.state != before
