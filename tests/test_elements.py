"""Connection elements: transport delay, dead-zone, gain, saturation, registry."""

import math

import numpy as np
import pytest

from orchestration.cosim.elements import (
    ELEMENTS, ConnectionElement, DeadZoneElement, Gain, Saturation, TransportDelay,
    element_class, element_parameters, make_element,
)
from orchestration.errors import ElementError

H = 1e-3


def feed(element, signal, n, start=0.0, h=H):
    """Deliver signal(t_k) for k = 0..n-1; return the outputs."""
    return np.array([element(start + k * h, signal(start + k * h)) for k in range(n)])


def test_constant_delay_is_exact_on_a_linear_signal():
    d = make_element("delay", {"tau": 0.0123, "max_delay": 0.02}, start=0.0, step=H)
    out = feed(d, lambda t: 2.0 + 3.0 * t, 1000)
    t = np.arange(1000) * H
    expected = np.where(t - 0.0123 < 0, 2.0, 2.0 + 3.0 * (t - 0.0123))
    # before tau: the constant initial function (the first value); after: exact
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-13)


def test_time_varying_delay_interpolates_exactly_on_a_linear_signal():
    tau = "0.2*(1.1 + sin(t))"
    d = make_element("delay", {"tau": tau, "max_delay": 0.42}, start=0.0, step=H)
    n = 5000
    out = feed(d, lambda t: -1.0 + 0.5 * t, n)
    t = np.arange(n) * H
    delayed = t - 0.2 * (1.1 + np.sin(t))
    expected = np.where(delayed < 0, -1.0, -1.0 + 0.5 * delayed)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)


def test_delay_with_explicit_initial_value_and_start_time():
    d = TransportDelay(0.5, 0.5, initial=7.0, start=10.0, step=0.1)
    out = feed(d, lambda t: t, 12, start=10.0, h=0.1)
    np.testing.assert_allclose(out[:5], 7.0)
    np.testing.assert_allclose(out[5:], 10.0 + 0.1 * np.arange(7), atol=1e-12)


def test_zero_delay_passes_the_current_value():
    d = TransportDelay(0.0, 0.0, step=H)
    np.testing.assert_array_equal(feed(d, math.sin, 100), np.sin(np.arange(100) * H))


def test_delay_memory_is_bounded_by_max_delay():
    d = TransportDelay("0.2*(1.1 + sin(t))", 0.42, step=H)
    assert d.capacity == 422
    feed(d, math.cos, 20000)
    assert len(d.get_state()["buffer"]) == 422


def test_delay_refuses_tau_above_max_delay_and_negative_tau():
    d = TransportDelay("0.1 + t", 0.3, step=0.01, start=0.0)
    d.label = "plant.q1 -> plant.q1_del"
    with pytest.raises(ElementError, match=r"plant\.q1 -> plant\.q1_del.*max_delay = 0\.3"):
        feed(d, math.sin, 100, h=0.01)
    d = TransportDelay("-0.1 + t", 0.3, step=0.01)
    with pytest.raises(ElementError, match="outside"):
        d(0.0, 1.0)
    with pytest.raises(ElementError):
        TransportDelay(0.4, 0.3, step=0.01)
    with pytest.raises(ElementError):
        TransportDelay(-0.1, 0.3, step=0.01)


def test_delay_refuses_unsafe_expression():
    from fmu_src.expressions import ExpressionError

    with pytest.raises(ExpressionError):
        TransportDelay("__import__('os').getcwd()", 1.0, step=H)


def test_delay_state_round_trip_and_reset():
    d = TransportDelay(0.05, 0.1, step=0.01)
    feed(d, math.sin, 30, h=0.01)
    state = d.get_state()
    a = [d(k * 0.01, math.cos(k)) for k in range(30, 50)]
    d.set_state(state)
    b = [d(k * 0.01, math.cos(k)) for k in range(30, 50)]
    assert a == b
    d.reset()
    assert d(0.0, 3.0) == 3.0


@pytest.mark.parametrize("v, u", [
    (-3.0, 0.5 * (-3.0 + 0.5)), (-0.5, 0.0), (-0.2, 0.0), (0.0, 0.0), (0.49, 0.0),
    (0.5, 0.0), (2.0, 1.5 * (2.0 - 0.5)),
])
def test_deadzone_table_paper_channel_1(v, u):
    dz = make_element("deadzone", {"b_l": -0.5, "b_r": 0.5, "k_l": 0.5, "k_r": 1.5})
    assert dz(0.0, v) == pytest.approx(u, abs=1e-15)


def test_deadzone_nonlinear_branch_and_validation():
    from fmu_src.errors import ParameterError

    dz = DeadZoneElement(-1.0, 1.0, 1.0, 1.0, g_r="(v - 1)**3")
    assert dz(0.0, 3.0) == 8.0
    with pytest.raises(ParameterError, match="b_l"):
        DeadZoneElement(0.5, 1.0, 1.0, 1.0)
    with pytest.raises(ParameterError, match="g_r"):
        DeadZoneElement(-1.0, 1.0, 1.0, 1.0, g_r="v")  # g(b) != 0


def test_gain_and_saturation():
    assert Gain(2.5)(0.0, 2.0) == 5.0
    sat = Saturation(-1.0, 2.0)
    assert [sat(0.0, v) for v in (-5.0, 0.5, 5.0)] == [-1.0, 0.5, 2.0]
    with pytest.raises(ValueError):
        Saturation(1.0, -1.0)


def test_registry_names_classes_and_parameters():
    assert set(ELEMENTS) >= {"delay", "deadzone", "gain", "saturation"}
    assert element_class("gain") is Gain
    assert element_class(Gain) is Gain
    assert not Gain.stateful and TransportDelay.stateful
    with pytest.raises(KeyError, match="allowed: deadzone, delay, gain, saturation"):
        make_element("lowpass")
    with pytest.raises(KeyError, match="no parameter 'gain'.*allowed: k"):
        make_element("gain", {"gain": 1.0})
    with pytest.raises(TypeError, match="needs parameter 'max_delay'"):
        make_element("delay", {"tau": 0.1}, step=H)


def test_custom_element_class_accepted():
    class Offset(ConnectionElement):
        def __init__(self, b):
            self.b = b

        def __call__(self, t, value):
            return value + self.b

    assert make_element(Offset, {"b": 1.0})(0.0, 1.0) == 2.0


def test_element_parameters_leave_out_the_grid():
    assert element_parameters("delay") == ({"initial": None}, ("tau", "max_delay"))
    assert element_parameters("gain") == ({}, ("k",))


def test_make_element_grid_starts_at_zero_by_default():
    delay = make_element("delay", {"tau": 0.1, "max_delay": 0.1}, step=0.1)
    assert [delay(k * 0.1, float(k + 1)) for k in range(3)] == [1.0, 1.0, 2.0]


def test_booleans_are_not_numbers():
    with pytest.raises(TypeError, match="k must be a number"):
        Gain(True)
    with pytest.raises(TypeError, match="b_l must be a number"):
        make_element("deadzone", {"b_l": False, "b_r": 0.5, "k_l": 1.0, "k_r": 1.0})


def test_check_on_grid_covers_the_last_point_and_resets():
    delay = make_element("delay", {"tau": "t*1.0005", "max_delay": 1.0}, step=0.001)
    with pytest.raises(ElementError, match="t = 1 s"):
        delay.check_on_grid(0.0, 0.001, 1000)
    delay.check_on_grid(0.0, 0.001, 999)
    assert delay.get_state()["last"] == -1
