"""The transport delay: the core DelayLine, the TransportDelay FMU, and the element they share.

The connection element ``delay`` and each channel of the ``TransportDelay`` FMU run the same
core class (:class:`fmu_src.delay.DelayLine`) on the project's one ring buffer; the FMU in a
Gauss-Seidel loop, right after the delayed signal's source, equals the element bit for bit.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from hypothesis import given, settings
from hypothesis import strategies as st

from fmu_src.delay import MAX_SLOTS, DelayHistory, DelayLine, DelayOutOfRange, RingBuffer
from fmu_src.errors import ParameterError
from fmu_src.transport_delay import CHANNELS, TransportDelayBank, TransportDelayParams
from orchestration.cosim.elements import TransportDelay
from orchestration.errors import ScenarioError
from orchestration.hosts.execution import run
from orchestration.scenario.load import SCENARIO_DIR, load_scenario


# ---------------------------------------------------------------- core

def test_element_and_plant_history_use_the_one_ring_buffer():
    element = TransportDelay("0.1 + 0.05*sin(t)", 0.2, step=1e-2)
    assert isinstance(element, DelayLine) and isinstance(element.ring, RingBuffer)
    history = DelayHistory((0.0,), 0.0, 1e-3, 0.5)
    assert isinstance(history.ring, RingBuffer) and history.buffer is history.ring.slots
    bank = TransportDelayBank(TransportDelayParams())
    bank.step(0.0, 1e-3, [0.0] * CHANNELS)
    assert all(type(line) is DelayLine for line in bank.lines)


@settings(max_examples=60, deadline=None)
@given(a=st.floats(0.0, 0.5), b=st.floats(0.0, 1.0), omega=st.floats(0.0, 5.0),
       slope=st.floats(-10, 10), offset=st.floats(-5, 5), h=st.sampled_from([1e-3, 5e-4, 1e-2, 0.0123]),
       start=st.floats(-2.0, 2.0))
def test_delay_element_is_exact_on_linear_signals_for_any_tau_within_its_bounds(a, b, omega, slope, offset, h, start):
    """x(t) = offset + slope·t, τ(t) = a + b·a·sin(ω t) in [0, max_delay = 2a]: y = x(max(t − τ, start)).

    The element (τ as expression text) and the core line it wraps give the same numbers.
    """
    max_delay = 2 * a
    text = f"{a!r} + {b * a!r}*sin({omega!r}*t)"
    element = TransportDelay(text, max_delay, start=start, step=h)
    tau = element.tau
    line = DelayLine(tau, max_delay, h, start)
    for k in range(400):
        t = start + k * h
        x = offset + slope * t
        got = element(t, x)
        assert line(t, x) == got
        delayed = max(t - tau(t), start)
        assert got == pytest.approx(offset + slope * delayed, abs=1e-12 * (1 + abs(slope) + abs(offset)))


def test_delay_line_refuses_tau_outside_bounds_and_huge_buffers():
    with pytest.raises(DelayOutOfRange, match=r"max_delay = 0\.1"):
        DelayLine(0.2, 0.1, 1e-3)
    line = DelayLine(lambda t: t, 0.1, 1e-2)
    with pytest.raises(DelayOutOfRange):
        for k in range(20):
            line(k * 1e-2, 1.0)
    with pytest.raises(ParameterError, match="max_delay / step <= 10000000"):
        DelayLine(0.0, 1e12, 1e-3)
    assert DelayLine(0.0, MAX_SLOTS * 1e-3, 1e-3).capacity == MAX_SLOTS + 2


def test_bank_output_at_the_start_needs_no_grid_and_matches_the_line():
    params = TransportDelayParams.from_flat({"tau1": "0", "tau2": "0.01", "initial2": "",
                                             "tau3": "0.01", "initial3": "7.5", "tau4": "0.2*(1.1 + sin(t))",
                                             "max_delay4": 0.42}).validate()
    bank = TransportDelayBank(params)
    u = [1.0, 2.0, 3.0, 4.0]
    assert bank.outputs(0.0, u) == (1.0, 2.0, 7.5, 4.0)
    bank.step(0.0, 1e-3, u)
    assert bank.outputs(0.0, u) == (1.0, 2.0, 7.5, 4.0)


@pytest.mark.parametrize("name, value, fragment", [
    ("tau1", "__import__('os')", "tau1"), ("tau2", "sin(", "tau2"), ("max_delay3", -1.0, "max_delay3 >= 0"),
    ("max_delay1", math.inf, "max_delay1"), ("initial4", "abc", "initial4"), ("initial2", "nan", "initial2"),
])
def test_bad_parameters_are_refused_by_name(name, value, fragment):
    with pytest.raises(ParameterError, match=fragment) as info:
        TransportDelayParams.from_flat({name: value}).validate()
    assert info.value.name == name


def test_bank_state_round_trips_through_json_bit_for_bit():
    params = TransportDelayParams.from_flat({f"tau{i}": f"0.0{i}*(1.5 + sin(3*t))" for i in range(1, 5)}).validate()
    bank = TransportDelayBank(params)
    h = 1e-3
    for k in range(300):
        bank.outputs(k * h, [math.sin(k * h + i) for i in range(4)])
        bank.step(k * h, h, [math.sin(k * h + i) for i in range(4)])
    state = json.loads(json.dumps(bank.get_state()))
    ahead = [bank.outputs(k * h, [math.cos(k * h + i) for i in range(4)]) for k in range(300, 301)]
    other = TransportDelayBank(params)
    other.set_state(state)
    assert [other.outputs(k * h, [math.cos(k * h + i) for i in range(4)]) for k in range(300, 301)] == ahead
    with pytest.raises(ValueError, match="fixed at the first step"):
        other.step(300 * h, 2 * h, [0.0] * 4)


def test_bank_takes_a_final_shorter_step_and_refuses_a_step_after_it():
    """A master that sums t += H ends a 2 s run at 1 ms with a step of 1.09e-13 s."""
    bank = TransportDelayBank(TransportDelayParams.from_flat({"tau1": "0.002"}).validate())
    h, t = 1e-3, 0.0
    for k in range(2000):
        bank.step(t, h, [k * h, 0.0, 0.0, 0.0])
        t += h
    assert 2.0 - t == 1.0946799022804043e-13
    bank.step(t, 2.0 - t, [2.0, 0.0, 0.0, 0.0])
    assert bank.ended and json.loads(json.dumps(bank.get_state()))["ended"] is True
    assert bank.outputs(2.0, [2.0, 0.0, 0.0, 0.0])[0] == pytest.approx(1.998, abs=1e-12)
    with pytest.raises(ValueError, match="a shorter final step has run"):
        bank.step(2.0, h, [0.0] * 4)


# ---------------------------------------------------------------- scenario checks

def test_huge_max_delay_is_refused_at_load_with_one_line(built_fmus, tmp_path):
    text = (SCENARIO_DIR / "paper-external-delay.toml").read_text().replace("max_delay = 0.42", "max_delay = 1e12", 1)
    path = tmp_path / "huge.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, fmus=built_fmus)
    message = str(info.value)
    assert "\n" not in message and "max_delay" in message and "10000000" in message


# ---------------------------------------------------------------- the built FMU

def _fmu_scenario(tmp_path):
    """paper-external-delay with the four delay elements replaced by one TransportDelay FMU."""
    text = (SCENARIO_DIR / "paper-external-delay.toml").read_text()
    head, _, _ = text.partition("# the state delays as transport-delay connections")
    _, _, outputs = text.partition("[output]")
    component = ('[[component]]\nname = "delay"\nfmu = "TransportDelay"\n[component.parameters]\n'
                 'tau1 = "0.2*(1.1 + sin(t))"\nmax_delay1 = 0.42\ntau2 = "0.2*(1.1 + sin(t))"\nmax_delay2 = 0.42\n'
                 'tau3 = "1 - 0.5*cos(t)"\nmax_delay3 = 1.5\ntau4 = "1 - 0.5*cos(t)"\nmax_delay4 = 1.5\n\n')
    head = head.replace("# reference signals", component + "# reference signals", 1)
    wiring = "".join(f'[[connection]]\nfrom = "plant.{s}"\nto = "delay.u{i}"\n\n'
                     f'[[connection]]\nfrom = "delay.y{i}"\nto = "plant.{s}_del"\n\n'
                     for i, s in enumerate(("q1", "q2", "qd1", "qd2"), start=1))
    path = tmp_path / "external-delay-fmu.toml"
    path.write_text(head + wiring + "[output]" + outputs)
    return path


@pytest.mark.fmu
def test_transport_delay_fmu_equals_the_delay_element_bit_for_bit(built_fmus, tmp_path):
    sets = ["simulation.stop=2.0"]
    element = run(load_scenario("paper-external-delay", sets, fmus=built_fmus))
    fmu = run(load_scenario(_fmu_scenario(tmp_path), sets, fmus=built_fmus))
    assert element.names == fmu.names
    np.testing.assert_array_equal(element.time, fmu.time)
    np.testing.assert_array_equal(element.values, fmu.values)
    assert np.ptp(fmu["plant.qd1_del"]) > 0.1  # the delays did something


@pytest.mark.fmu
def test_transport_delay_fmu_state_serializes_bit_for_bit(built_fmus):
    from test_fmus import Loaded

    params = {"tau1": "0.05*(1.1 + sin(7*t))", "max_delay1": 0.11, "tau2": "0.003", "max_delay2": 0.003,
              "initial3": "-2.5", "tau3": "0.01", "max_delay3": 0.01}
    a = Loaded(built_fmus["TransportDelay"], "a").initialize(**params)
    a.run(0, 150)
    state = a.fmu.getFMUstate()
    data = a.fmu.serializeFMUstate(state)
    reference = a.run(150, 100)
    a.fmu.setFMUstate(state)
    assert a.run(150, 100) == reference
    b = Loaded(built_fmus["TransportDelay"], "b", unzipdir=a.unzipdir).initialize(**params)
    restored = b.fmu.deSerializeFMUstate(data)
    b.fmu.setFMUstate(restored)
    assert b.run(150, 100) == reference
    a.fmu.freeFMUstate(state)
    b.fmu.freeFMUstate(restored)
    a.close()
    b.close()


@pytest.mark.fmu
@pytest.mark.parametrize("name, value", [("tau2", "sin("), ("max_delay1", -0.5), ("initial3", "x")])
def test_transport_delay_fmu_refuses_bad_parameters_at_exit_initialization(built_fmus, name, value):
    from test_fmus import Loaded

    bad = Loaded(built_fmus["TransportDelay"], "bad")
    bad.fmu.setupExperiment(startTime=0.0)
    bad.fmu.enterInitializationMode()
    bad.set(**{name: value})
    with pytest.raises(FMICallException) as info:
        bad.fmu.exitInitializationMode()
    assert info.value.status >= 3
    errors = [m for s, m in bad.messages if s == 3]
    assert len(errors) == 1 and name in errors[0] and "\n" not in errors[0]
    bad.free()


@pytest.mark.fmu
def test_scenario_load_refuses_bad_transport_delay_parameters(built_fmus, tmp_path):
    with pytest.raises(ScenarioError, match=r"component\[delay\]\.parameters\.tau3"):
        load_scenario(_fmu_scenario(tmp_path), ["delay.tau3=cos(", "simulation.stop=1"], fmus=built_fmus)


def test_the_slave_script_is_registered_for_the_build():
    from orchestration.build import FMU_OPTIONS, FMU_SCRIPTS

    assert FMU_SCRIPTS["TransportDelay"] == Path(__file__).resolve().parent.parent / "plant_fmu" / "adcosim_transport_delay.py"
    assert FMU_OPTIONS["TransportDelay"]["canHandleVariableCommunicationStepSize"] is False


def test_slave_in_process_delivers_the_bank_outputs_with_feedthrough():
    from plant_fmu.adcosim_transport_delay import TransportDelay as Slave

    slave = Slave(instance_name="in-process")
    slave.setup_experiment(0.5)
    slave.enter_initialization_mode()
    params = {"tau1": "0.02", "max_delay1": 0.02, "tau2": "0.01*(1 + sin(t))", "max_delay2": 0.02,
              "tau3": "0.005", "max_delay3": 0.01, "initial3": "9"}
    for name, value in params.items():
        (slave.set_string if isinstance(value, str) else slave.set_real)([slave.vr_of(name)], [value])
    slave.exit_initialization_mode()
    bank = TransportDelayBank(TransportDelayParams.from_flat(params).validate())
    inputs = [slave.vr_of(f"u{i}") for i in range(1, 5)]
    outputs = [slave.vr_of(f"y{i}") for i in range(1, 5)]
    h = 1e-3
    for k in range(100):
        t = 0.5 + k * h
        u = [math.sin(3 * t + i) for i in range(4)]
        slave.set_real(inputs, u)
        assert tuple(slave.get_real(outputs)) == bank.outputs(t, u)
        assert slave.get_real(outputs)[3] == u[3]  # tau4 = 0: direct feed-through
        assert slave.do_step(t, h)
        bank.step(t, h, u)
