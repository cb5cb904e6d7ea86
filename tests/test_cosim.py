"""End to end: the built FMUs co-simulated through fmpy against the monolithic reference."""

import json

import numpy as np
import pytest

from orchestration.errors import ScenarioError, SimulationError
from orchestration.hosts.execution import build_cosimulation, run
from orchestration.cosim.fmi import FmuSlave
from orchestration.hosts.monolithic import run_monolithic
from orchestration.outputs.results import SimulationResult
from orchestration.scenario.load import load_scenario

pytestmark = pytest.mark.fmu

Q = ["plant.q1", "plant.q2"]


def scenario(built_fmus, name="paper", *overrides, stop=2.0, controller=None):
    return load_scenario(name, [f"simulation.stop={stop}", *overrides], controller,
                         fmus=built_fmus)


def max_diff(a, b, names=None):
    return max(a.max_abs_difference(b, names).values())


@pytest.mark.parametrize("controller", ["adaptive", "pd", "neural"])
def test_gauss_seidel_equals_monolithic_reference(built_fmus, controller):
    sc = scenario(built_fmus, stop=2.0 if controller == "adaptive" else 0.5,
                  controller=controller)
    cosim, mono = run(sc), run_monolithic(sc)
    assert cosim.names == mono.names
    np.testing.assert_array_equal(cosim.time, mono.time)
    # same core, same sampled-data semantics, same order of float operations
    assert max_diff(cosim, mono) <= 1e-12
    np.testing.assert_array_equal(cosim.values, mono.values)


def test_paper_tracks(built_fmus):
    res = run(scenario(built_fmus, stop=5.0))
    e1 = res["controller.e1"]
    assert abs(e1[0]) == pytest.approx(0.3)
    assert np.max(np.abs(e1[res.time > 3.0])) < 0.1


def test_jacobi_differs_by_a_vanishing_coupling_error(built_fmus):
    diffs = []
    for h in ("0.001", "0.0005"):
        gs = run(scenario(built_fmus, "paper", f"simulation.step={h}", stop=1.0))
        ja = run(scenario(built_fmus, "paper", f"simulation.step={h}",
                          "simulation.master=jacobi", stop=1.0))
        # consistent initial values: the first point equals Gauss-Seidel ...
        np.testing.assert_array_equal(ja.values[0], gs.values[0])
        # ... then the one-step delay: at t_1 the controller still sees the inputs of t_0
        assert ja["controller.e1"][1] == gs["plant.q1"][0] - gs["reference.yd1"][0]
        assert ja["controller.e1"][1] != gs["controller.e1"][1]
        diffs.append(max_diff(ja, gs, Q))
    assert diffs[0] > 1e-6           # far above round-off: a real coupling error
    assert diffs[1] < diffs[0] / 1.5  # shrinks at least like O(H)


def test_external_delay_agrees_with_internal(built_fmus):
    diffs = []
    for h in ("0.001", "0.0005"):
        internal = run(scenario(built_fmus, "paper", f"simulation.step={h}"))
        external = run(scenario(built_fmus, "paper-external-delay", f"simulation.step={h}"))
        diffs.append(max_diff(external, internal, Q))
        assert external["plant.q1_del"][0] == pytest.approx(0.3)
    assert diffs[0] < 1e-4
    assert diffs[1] < 0.7 * diffs[0]  # O(H): the sampled, held delay


def test_external_delay_monolithic_matches_cosim(built_fmus):
    sc = scenario(built_fmus, "paper-external-delay", stop=1.0)
    np.testing.assert_array_equal(run(sc).values, run_monolithic(sc).values)


def test_save_and_restore_whole_cosimulation_state(built_fmus):
    sim = build_cosimulation(scenario(built_fmus, "paper-external-delay", stop=1.5))
    try:
        sim.initialize()
        sim.advance(700)
        state = sim.save_state()
        sim.advance()
        sim.finish()
        first = sim.result()
        sim.restore_state(state)
        sim.advance()
        sim.finish()
        second = sim.result()
        state.free()
    finally:
        sim.close()
    np.testing.assert_array_equal(first.values, second.values)


def test_fmu_state_serialization(built_fmus):
    with FmuSlave(built_fmus["Manipulator"], "plant") as plant:
        plant.initialize(0.0, 1.0)
        for k in range(10):
            plant.do_step(k * 1e-3, 1e-3)
        state = plant.get_state()
        data = plant.serialize_state(state)
        before = plant.get_real(["q1", "qd2"])
        for k in range(10, 20):
            plant.do_step(k * 1e-3, 1e-3)
        assert plant.get_real(["q1", "qd2"]) != before
        plant.set_state(plant.deserialize_state(data))
        assert plant.get_real(["q1", "qd2"]) == before
        plant.free_state(state)


def test_parameters_checked_against_model_description(built_fmus):
    with pytest.raises(KeyError, match="no parameter 'mass'"):
        FmuSlave(built_fmus["Manipulator"], "plant", {"mass": 1.0})
    with pytest.raises(TypeError, match="delay_source.*String"):
        FmuSlave(built_fmus["Manipulator"], "plant", {"delay_source": 1.0})
    with pytest.raises(TypeError, match="n_hidden.*Integer"):
        FmuSlave(built_fmus["NeuralController"], "c", {"n_hidden": 2.5})
    with FmuSlave(built_fmus["NeuralController"], "c", {"n_hidden": 4, "seed1": 3}) as c:
        c.initialize(0.0)
        assert len(c.get_real(["v1", "v2"])) == 2


def test_fmu_error_names_instance_function_time_and_cause(built_fmus):
    slave = FmuSlave(built_fmus["Manipulator"], "plant", {"tau1_b": 0.5})
    with pytest.raises(SimulationError) as info:
        slave.initialize(0.0, 1.0)
    slave.close()
    message = str(info.value)
    assert "plant" in message and "fmi2ExitInitializationMode" in message
    assert "t = 0 s" in message and "tau1_b" in message


def test_runtime_error_in_fmu_names_time(built_fmus):
    # an absurd gain makes the loop overflow within a few steps
    sc = scenario(built_fmus, "paper", "controller.K1_1=1e12", stop=2.0)
    with pytest.raises(SimulationError) as info:
        run(sc)
    err = info.value
    assert err.instance in ("controller", "plant")
    assert err.function in ("fmi2GetReal", "fmi2DoStep") and 0 < err.time < 0.1
    assert f"{err.instance}: {err.function} failed at t = " in str(err)
    assert "FMU log:" in str(err)


def test_monolithic_refuses_other_shapes(built_fmus, tmp_path):
    sc = scenario(built_fmus)
    from dataclasses import replace

    broken = replace(sc, connections=sc.connections[:-1])
    with pytest.raises(ScenarioError, match="monolithic"):
        run_monolithic(broken)


def test_results_export_loads_in_pandas_and_fmpy(built_fmus, tmp_path):
    import pandas as pd
    from fmpy.util import read_csv

    res = run(scenario(built_fmus, stop=0.5))
    files = res.export(tmp_path)
    frame = pd.read_csv(files["results.csv"])
    assert list(frame.columns) == ["time", *res.names]
    np.testing.assert_array_equal(frame["plant.q1"].to_numpy(), res["plant.q1"])
    traj = read_csv(files["results.csv"])
    np.testing.assert_array_equal(traj["controller.v1"], res["controller.v1"])
    back = SimulationResult.read_csv(files["results.csv"])
    np.testing.assert_array_equal(back.values, res.values)
    metrics = json.loads(files["metrics.json"].read_text())
    assert set(metrics["channels"]) == {"joint1", "joint2"}
    assert set(metrics["channels"]["joint1"]) == {"rms_e", "max_abs_e_last", "window_s", "max_abs_v",
                                                  "chattering", "e_unit", "v_unit"}
    assert (metrics["channels"]["joint1"]["e_unit"], metrics["channels"]["joint1"]["v_unit"]) == ("rad", "N.m")
    assert metrics["wall_time_s"] > 0 and metrics["scenario"] == "paper"
    assert not list(tmp_path.glob("*.tmp"))


def test_monolithic_drives_any_catalog_loop_bit_for_bit(built_fmus):
    """The reference is a driver of the cores, not of one loop: the DeadZone FMU on the torque
    path (scenario paper-deadzone-fmu) is reproduced as well."""
    sc = scenario(built_fmus, "paper-deadzone-fmu", "simulation.master=gauss-seidel", stop=0.5)
    assert "DeadZone" in {c.model_identifier for c in sc.components}
    np.testing.assert_array_equal(run(sc).values, run_monolithic(sc).values)
