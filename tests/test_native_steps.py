"""The step runner in C (``orchestration/cosim/native/steps.c``) against the master loop's Python body:
the same schedule on the same FMUs gives the same rows bit for bit, the same errors, the same
stops. The Python body is the reference: a plan of ``None`` makes ``advance`` run it."""

import dataclasses

import numpy as np
import pytest

import ctypes

from orchestration.errors import ElementError, SimulationError
from orchestration.cosim.elements import DeadZoneElement, Gain, Saturation, make_element
from orchestration.hosts.execution import build_cosimulation
from orchestration.cosim import native_steps
from orchestration.cosim.native_steps import CHAIN, NativeSteps, _Op, _Plan, library, unavailable_reason
from orchestration.scenario.load import load_scenario

pytestmark = [pytest.mark.fmu,
              pytest.mark.skipif(library() is None, reason=f"no step runner: {unavailable_reason()}")]


@pytest.fixture(scope="module")
def fmus(built_fmus):
    return built_fmus


def _sim(fmus, name, overrides=(), python=False, **kwargs):
    sim = build_cosimulation(load_scenario(name, list(overrides), fmus=fmus), **kwargs)
    sim.initialize()
    assert sim._native is not None
    if python:
        sim._native = None  # the Python body
    return sim


def _both(fmus, name, overrides=(), **kwargs):
    out = []
    for python in (False, True):
        with _sim(fmus, name, overrides, python=python, **kwargs) as sim:
            out.append(sim.run())
    return out


@pytest.mark.parametrize("name, overrides", [
    ("paper", ["simulation.stop=1.0"]),
    ("paper", ["simulation.stop=1.0", "simulation.master=jacobi"]),
    ("paper-external-delay", ["simulation.stop=1.0"]),
    ("paper-external-delay", ["simulation.stop=1.0", "simulation.master=jacobi"]),
    ("chain3", ["simulation.stop=0.5"]),
    ("paper-deadzone-fmu", ["simulation.stop=1.0"]),
    ("three-axes", ["simulation.stop=0.5", "simulation.master=jacobi"]),
])
def test_the_runner_gives_the_python_body_rows_bit_for_bit(fmus, name, overrides):
    native, python = _both(fmus, name, overrides)
    assert native.values.shape == python.values.shape and native.values.shape[0] > 400
    assert native.values.tobytes() == python.values.tobytes()
    assert native.time.tobytes() == python.time.tobytes()


def test_every_nth_row_and_a_full_buffer_flushed_mid_run(fmus):
    rows = {}
    for python in (False, True):
        sim = build_cosimulation(load_scenario("paper", ["simulation.stop=0.7"], fmus=fmus), output_interval=3)
        chunks = []
        sim.stream_to(lambda t, v: chunks.append((t.copy(), v.copy())), chunk_rows=17)
        sim.initialize()
        if python:
            sim._native = None
        with sim:
            sim.advance(k_end=350)  # stop in the middle, then go on: the state carries over
            assert sim.k == 350
            sim.advance()
            sim.finish()
            sim.flush()
        rows[python] = (np.concatenate([t for t, _ in chunks]), np.concatenate([v for _, v in chunks]))
    assert len(rows[True][0]) == 700 // 3 + 2
    assert rows[False][0].tobytes() == rows[True][0].tobytes()
    assert rows[False][1].tobytes() == rows[True][1].tobytes()


def test_progress_and_the_stop_flag(fmus):
    seen = {}
    for python in (False, True):
        sim = _sim(fmus, "paper", ["simulation.stop=1.0"], python=python)
        calls = []

        def progress(k, n, sim=sim, calls=calls):
            calls.append((k, n))
            if k >= 500:
                sim.stop_flag[0] = True

        with sim:
            sim.advance(progress=progress)
            seen[python] = (calls, sim.k, sim.rows_recorded)
    assert seen[False] == seen[True]
    assert seen[False][1] == 500 and seen[False][0][0] == (10, 1000)


class Boom:
    """An element that fails at t >= 0.1 s."""

    def reset(self):
        pass

    def __call__(self, t, value):
        if t >= 0.1:
            raise ElementError("boom on controller.v1 -> plant.u1")
        return value


class Infinite(Boom):
    def __call__(self, t, value):
        return float("inf") if t >= 0.2 else value


@pytest.mark.parametrize("element, fragment", [(Boom, "boom on"), (Infinite, "fmi2DoStep")])
def test_an_element_error_or_a_refused_step_stops_both_alike(fmus, element, fragment):
    outcome = {}
    for python in (False, True):
        sim = build_cosimulation(load_scenario("paper", ["simulation.stop=1.0"], fmus=fmus))
        sim.connections = [dataclasses.replace(c, elements=c.elements + (element(),))
                           if c.target == "plant.u1" else c for c in sim.connections]
        sim.initialize()
        if python:
            sim._native = None
        with sim:
            with pytest.raises(SimulationError) as info:
                sim.advance()
            outcome[python] = (str(info.value), sim.k, sim.rows_recorded)
    assert outcome[False] == outcome[True]
    assert fragment in outcome[False][0]


# -- the connection elements in C ------------------------------------------------------------

_EDGES = [0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e308, -1e308, 1.7976931348623157e308, float("inf"),
          float("-inf"), float("nan"), 0.1, -0.1, 3.0, -7.25, 123456.789]


def _in_c(chain, values, t=0.25):
    """``chain`` applied by ``steps.c`` to each value (a plan of one CHAIN op, no FMUs)."""
    native = NativeSteps.__new__(NativeSteps)
    native.python_elements = []
    keep = []
    elements = (type(native._element(chain[0], keep)) * len(chain))(*(native._element(e, keep) for e in chain))
    ops = (_Op * 1)(_Op(kind=CHAIN, source=0, offset=1, elements=elements, n_elements=len(chain)))
    frame = np.zeros(2)
    rows = np.zeros((1, 2))
    stop = ctypes.c_int(0)
    plan = _Plan(ops=ops, n_ops=1, n_steppers=0, frame=frame.ctypes.data, width=2, rows=rows.ctypes.data,
                 capacity=1, start=t, h=1.0, every_row=1, stop=ctypes.addressof(stop), record_k=-1,
                 next_report=1 << 40, report_every=1)
    out = []
    for v in values:
        frame[0] = v
        plan.k, plan.k_end = 0, 1
        assert library().adcosim_steps(ctypes.byref(plan)) == 0
        out.append(frame[1])
    return np.array(out), native.python_elements


def _in_python(chain, values, t=0.25):
    out = []
    for v in values:
        for e in chain:
            v = e(t, v)
        out.append(v)
    return np.array(out, dtype=float)


@pytest.mark.parametrize("chain", [
    [DeadZoneElement(-0.5, 0.5, 0.5, 1.5)],
    [DeadZoneElement(-2.5, 2.0, 1.5, 2.5)],
    [DeadZoneElement(-1e-3, 3e-7, 7.0, 1e-9)],
    [Gain(1.7)], [Gain(-3e-5)],
    [Saturation(-1.5, 2.5)], [Saturation(float("-inf"), 0.3)],
    [Gain(0.9), DeadZoneElement(-0.5, 0.5, 0.5, 1.5), Saturation(-1.0, 1.0), Gain(2.0)],
])
def test_the_elements_in_c_give_their_python_call_bit_for_bit(chain):
    rng = np.random.default_rng(16)
    values = _EDGES + [b + d for e in chain for b in getattr(e, "native_form")()[1]
                       for d in (0.0, 1e-16, -1e-16, 1e-9)] + list(rng.normal(0.0, 3.0, 2000))
    c, python_elements = _in_c(chain, values)
    assert python_elements == []  # evaluated in C, not called
    assert c.tobytes() == _in_python(chain, values).tobytes()


class _Halved(Gain):
    """A subclass with its own maths: its inherited native form must not be used."""

    def __call__(self, t, value):
        return 0.5 * self.k * value


def test_elements_without_a_c_form_are_called_in_their_place():
    expression = make_element("deadzone", {"b_l": -0.5, "b_r": 0.5, "k_l": 0.5, "k_r": 1.5,
                                           "g_r": "1.5*(v - 0.5)**3"}, label="c.v1 -> p.u1")
    chain = [Gain(2.0), expression, _Halved(3.0), Saturation(-4.0, 4.0)]
    values = list(np.linspace(-3.0, 3.0, 601))
    c, python_elements = _in_c(chain, values)
    assert python_elements == ["deadzone on c.v1 -> p.u1", "gain on ?"]
    assert c.tobytes() == _in_python(chain, values).tobytes()


def test_a_run_with_gains_saturations_and_an_expression_matches_bit_for_bit_and_says_so(fmus):
    extra = {"plant.u1": (Gain(1.1), Saturation(-40.0, 40.0)),
             "plant.u2": (make_element("deadzone", {"b_l": -2.5, "b_r": 2.0, "k_l": 1.5, "k_r": 2.5,
                                                    "g_l": "1.5*(v + 2.5)"}, label="u2"),)}
    out, loops = [], []
    for python in (False, True):
        sim = build_cosimulation(load_scenario("paper", ["simulation.stop=1.0"], fmus=fmus))
        sim.connections = [dataclasses.replace(c, elements=c.elements + extra[c.target])
                           if c.target in extra else c for c in sim.connections]
        sim.initialize()
        loops.append(sim.loop)
        if python:
            sim._native = None
        with sim:
            out.append(sim.run())
    assert loops[0] == "C step runner; elements called in Python: deadzone on u2"
    assert out[0].values.tobytes() == out[1].values.tobytes()


def test_the_paper_loop_calls_no_python_element(fmus):
    with _sim(fmus, "paper", ["simulation.stop=0.1"]) as sim:
        assert sim.loop == "C step runner"
        assert sim._native.python_elements == []


def _with_delays(fmus, python, tau, max_delay, stop="1.0"):
    """``paper-external-delay`` with its four delay elements replaced by ``delay(tau, max_delay)``."""
    sim = build_cosimulation(load_scenario("paper-external-delay", [f"simulation.stop={stop}"], fmus=fmus))
    sim.connections = [dataclasses.replace(c, elements=tuple(
        make_element("delay", {"tau": tau, "max_delay": max_delay}, start=sim.start, step=sim.step, label=c.target)
        if e.type_name == "delay" else e for e in c.elements)) for c in sim.connections]
    sim.initialize()
    if python:
        sim._native = None
    return sim


@pytest.mark.parametrize("tau, max_delay", [(0.2, 0.42), (0.0, 0.1), (0.42, 0.42), ("0.2*(1.1 + sin(t))", 0.42),
                                            ("0.0005 + 0.1*t", 0.2)])
def test_the_delays_in_c_hand_their_state_over_bit_for_bit(fmus, tau, max_delay, monkeypatch):
    monkeypatch.setattr(native_steps, "TAU_CHUNK", 97)  # tau tabulated in many chunks
    seen = {}
    for python in (False, True):
        with _with_delays(fmus, python, tau, max_delay) as sim:
            assert python or sim._native.python_elements == []
            sim.advance(k_end=350)  # the delays' states go back to the elements between runs
            state = sim.save_state()
            states = [e.get_state() for e in sim._elements if e.type_name == "delay"]
            sim.advance(k_end=700)
            sim.restore_state(state)  # and come from them again
            sim.advance()
            sim.finish()
            seen[python] = (states, sim.result().values.tobytes())
    assert seen[False][0] == seen[True][0]
    assert seen[False][1] == seen[True][1]


def test_a_delay_out_of_range_in_c_fails_as_in_python(fmus):
    outcome = {}
    for python in (False, True):
        with _with_delays(fmus, python, "0.1 + t", 0.3) as sim:
            with pytest.raises(SimulationError) as info:
                sim.advance()
            outcome[python] = (str(info.value), sim.k, sim.rows_recorded)
    assert outcome[False] == outcome[True]
    assert "outside [0, max_delay" in outcome[False][0] and outcome[False][1] == 201  # 0.3 + 1e-12 slack at 200


def test_the_external_delay_scenario_calls_no_python_element(fmus):
    with _sim(fmus, "paper-external-delay", ["simulation.stop=0.1"]) as sim:
        assert sim.loop == "C step runner" and sim._native.python_elements == []
