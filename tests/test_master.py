"""The master loop and its coupling algorithms, on mock slaves (no FMUs)."""

import numpy as np
import pytest

from mock_slaves import adder, counter, integrator, passthrough
from orchestration.cosim.elements import Gain, Saturation, make_element
from orchestration.errors import AlgebraicLoopError, SimulationError
from orchestration.cosim.master import Connection, CoSimulation, GaussSeidel, Jacobi, ReadOutputs, SetInputs


def chain(log=None, algorithm="gauss-seidel", stop=1.0, step=0.1, elements=()):
    # Declared downstream first, so that the order must come from the graph.
    slaves = [integrator(log=log), passthrough(log=log), counter(log=log)]
    conns = [Connection("src.y", "mid.u"), Connection("mid.y", "sink.u", tuple(elements))]
    return CoSimulation(slaves, conns, start=0.0, stop=stop, step=step, algorithm=algorithm)


def test_gauss_seidel_order_follows_feedthrough():
    sim = chain()
    order = GaussSeidel().order(sim.slaves, sim.connections)
    assert order.index("src") < order.index("mid") < order.index("sink")


def test_schedules_are_typed_operations_in_coupling_order():
    sim = chain()
    needed = {"src": ["y"], "mid": ["y"], "sink": []}
    assert GaussSeidel().schedule(sim.slaves, sim.connections, needed) == [
        SetInputs("src"), ReadOutputs("src", ("y",)),  # consumed downstream only: read in its turn
        SetInputs("mid"), ReadOutputs("mid", ("y",)),  # feeds through: read after its inputs
        SetInputs("sink")]
    assert Jacobi().schedule(sim.slaves, sim.connections, needed) == [
        ReadOutputs("mid", ("y",)), ReadOutputs("src", ("y",)),
        SetInputs("sink"), SetInputs("mid"), SetInputs("src")]


def test_gauss_seidel_sets_inputs_before_reading_feedthrough_outputs():
    log = []
    sim = chain(log=log, stop=0.2)
    sim.run()
    first = [e for e in log if e[2] == 0.0]
    assert first.index(("set", "mid", 0.0)) < first.index(("get", "mid", 0.0))
    assert first.index(("get", "src", 0.0)) < first.index(("set", "mid", 0.0))
    # every doStep at t_k after every exchange at t_k
    last_exchange = max(i for i, e in enumerate(first) if e[0] != "step")
    assert all(e[0] == "step" for e in first[last_exchange + 1:])


def test_gauss_seidel_has_no_artificial_delay():
    res = chain().run()
    np.testing.assert_array_equal(res["mid.y"], res["src.y"])
    np.testing.assert_array_equal(res["src.y"], np.arange(11.0))
    np.testing.assert_array_equal(res["sink.u"], res["mid.y"])


def test_jacobi_delays_feedthrough_by_one_step():
    res = chain(algorithm="jacobi").run()
    # mid.y(t_k) is computed from the input it received at t_{k-1} ...
    np.testing.assert_array_equal(res["mid.y"][1:], res["src.y"][:-1])
    # ... and at t_0 from the consistent initial value (one Gauss-Seidel pass at the start)
    assert res["mid.y"][0] == res["src.y"][0]


def test_time_from_integer_counter():
    res = chain(stop=1.0, step=0.1).run()
    np.testing.assert_array_equal(res.time, np.arange(11) * 0.1)
    assert res.time[-1] == 1.0


def test_elements_applied_on_connection_and_delivered_value_recorded():
    res = chain(elements=(Gain(3.0),)).run()
    np.testing.assert_array_equal(res["sink.u"], 3.0 * res["mid.y"])
    # sink integrates 3*k*h by explicit Euler
    k = np.arange(11)
    np.testing.assert_allclose(res["sink.x"], 0.1 * 3.0 * k * (k - 1) / 2, rtol=1e-12)


def test_algebraic_loop_refused_and_named():
    a = passthrough("a")
    b = passthrough("b")
    sim = CoSimulation([a, b], [Connection("a.y", "b.u"), Connection("b.y", "a.u")],
                       start=0, stop=1, step=0.5)
    with pytest.raises(AlgebraicLoopError) as info:
        sim.run()
    assert "a.y -> b.u -> b.y -> a.u -> a.y" in str(info.value)
    assert a.closed and b.closed


def test_loop_through_state_is_not_algebraic():
    # integrator has no feed-through: the loop sink -> mid -> sink is fine
    sim = CoSimulation([integrator(), passthrough(gain=-1.0)],
                       [Connection("sink.x", "mid.u"), Connection("mid.y", "sink.u")],
                       start=0, stop=1, step=0.5)
    res = sim.run()
    # mid.y = -sink.x at every point; sink integrates it by explicit Euler: x <- x - 0.5 x
    np.testing.assert_array_equal(res["mid.y"], -res["sink.x"])
    np.testing.assert_array_equal(res["sink.u"], res["mid.y"])
    assert list(res["sink.x"]) == [0.0, 0.0, 0.0]


def test_loop_through_state_propagates_a_nonzero_state():
    # a source adds to the loop so that the feedback path carries a nonzero signal
    sim = CoSimulation([counter("src"), integrator("sink"), adder("mid")],
                       [Connection("src.y", "mid.a"), Connection("sink.x", "mid.b"),
                        Connection("mid.y", "sink.u")],
                       start=0, stop=1, step=0.25)
    res = sim.run()
    np.testing.assert_array_equal(res["mid.y"], res["src.y"] + res["sink.x"])
    x = [0.0]
    for k in range(4):
        x.append(x[-1] + 0.25 * (k + x[-1]))
    np.testing.assert_allclose(res["sink.x"], x, rtol=1e-15)


def test_mixed_plain_and_shaped_connections_into_one_slave():
    # one slave with a plain input and an input behind an element: both must arrive
    sim = CoSimulation([counter("src"), adder("mid")],
                       [Connection("src.y", "mid.a"), Connection("src.y", "mid.b", (Gain(10.0),))],
                       start=0, stop=1, step=0.25)
    res = sim.run()
    np.testing.assert_array_equal(res["mid.a"], res["src.y"])
    np.testing.assert_array_equal(res["mid.b"], 10.0 * res["src.y"])
    np.testing.assert_array_equal(res["mid.y"], 11.0 * res["src.y"])
    assert res["mid.y"][-1] == 44.0


def test_input_connected_twice_refused():
    with pytest.raises(ValueError, match="connected twice"):
        CoSimulation([counter("a"), counter("b"), integrator()],
                     [Connection("a.y", "sink.u"), Connection("b.y", "sink.u")],
                     start=0, stop=1, step=0.5)


def test_save_and_restore_state_reproduces_the_run():
    delay = make_element("delay", {"tau": 0.25, "max_delay": 0.3}, start=0.0, step=0.1)
    sim = chain(stop=2.0, elements=(delay,))
    sim.initialize()
    sim.advance(7)
    state = sim.save_state()
    sim.advance()
    sim.finish()
    first = sim.result()
    sim.restore_state(state)
    assert sim.k == 7
    sim.advance()
    sim.finish()
    second = sim.result()
    np.testing.assert_array_equal(first.values, second.values)
    sim.close()


def test_element_error_becomes_simulation_error_with_time():
    delay = make_element("delay", {"tau": "t", "max_delay": 0.5}, start=0.0, step=0.1,
                         label="mid.y -> sink.u")
    with pytest.raises(SimulationError, match=r"t = 0\.6 s.*mid\.y -> sink\.u"):
        chain(elements=(delay,)).run()


def test_progress_callback():
    calls = []
    chain(stop=10.0, step=0.01).run(progress=lambda k, n: calls.append((k, n)))
    assert calls[-1] == (1000, 1000)
    assert 90 <= len(calls) <= 101


def test_progress_reaches_the_end_when_steps_do_not_divide():
    calls = []
    chain(stop=1.999, step=0.001).run(progress=lambda k, n: calls.append((k, n)))
    assert calls[-1] == (1999, 1999)
    assert len(calls) == len(set(calls))


def test_result_before_finish_has_no_unevaluated_final_row():
    sim = chain(stop=0.3, step=0.1)
    try:
        sim.initialize()
        sim.advance()
        partial = sim.result()
        sim.finish()
        full = sim.result()
    finally:
        sim.close()
    assert len(partial.time) == 3 and len(full.time) == 4
    np.testing.assert_array_equal(full["src.y"], [0.0, 1.0, 2.0, 3.0])


def test_streamed_rows_stop_before_the_first_non_finite_value_each_row_sent_once():
    """A slave that overflows to inf and keeps going: the rows before it are sent once."""
    from mock_slaves import MockSlave
    from orchestration.errors import DivergenceError

    grow = MockSlave("g", outputs=["y"], output=lambda x, u, t: {"y": x},
                     step=lambda x, u, t, h: x * 1e100, x0=1.0)
    sent = []
    sim = CoSimulation([grow], [], start=0.0, stop=1.0, step=0.1)
    sim.stream_to(lambda t, v: sent.extend(t.tolist()), chunk_rows=2)
    with sim:
        with pytest.raises(DivergenceError) as info:
            sim.advance()
    assert sent == [0.0, 0.1, 0.2, 0.30000000000000004]  # y = 1, 1e100, 1e200, 1e300; then inf
    assert info.value.time == 0.4 and info.value.variable == "g.y"
    assert sim.flush() == 0  # nothing left to send twice


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_restarted_cosimulation_runs_as_a_new_one(algorithm):
    """restart() after a run (a study's next case on the same slaves): the same rows as a new
    object's, a delay element's history forgotten, the schedule kept (not built again)."""
    def delayed():
        return chain(algorithm=algorithm, elements=(make_element("delay", {"tau": 0.25, "max_delay": 0.3},
                                                                 start=0.0, step=0.1),))

    fresh = delayed().run()
    sim = delayed()
    first = sim.run()
    schedule = sim.schedule
    sim.restart()
    again = sim.run()
    assert sim.schedule is schedule
    for result in (first, again):
        np.testing.assert_array_equal(result.time, fresh.time)
        np.testing.assert_array_equal(result.values, fresh.values)


def test_a_result_of_some_columns_and_the_first_non_finite_recorded_row():
    """result(columns=...) holds the recorded columns it accepts, bit for bit those of the
    whole result; first_nonfinite_row() finds the first row with a non-finite recorded value,
    and a non-finite value the run does not record is none."""
    from mock_slaves import MockSlave

    sim = chain()
    whole = sim.run()
    part = sim.result(columns=lambda name: name == "sink.x")
    assert part.names == ("sink.x",) and part.values.flags.c_contiguous
    np.testing.assert_array_equal(part.time, whole.time)
    np.testing.assert_array_equal(part["sink.x"], whole["sink.x"])
    assert sim.first_nonfinite_row() is None

    def growing(record=None):
        grow = MockSlave("g", outputs=["y"], output=lambda x, u, t: {"y": x}, step=lambda x, u, t, h: x * 1e100, x0=1.0)
        sim = CoSimulation([grow, passthrough()], [Connection("g.y", "mid.u", (Saturation(-1.0, 1.0),))], start=0.0, stop=1.0,
                           step=0.1, record=record)
        with sim:
            sim.advance()
            sim.finish()
        return sim

    assert growing().first_nonfinite_row() == 4  # y = 1, 1e100, 1e200, 1e300, inf
    assert growing(record=["mid.y"]).first_nonfinite_row() is None  # y clipped: finite; the inf is not recorded
