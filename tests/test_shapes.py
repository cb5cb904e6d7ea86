"""Tier 3: shaped FMUs (MODEL.md §8) built with pythonfmu and co-simulated through fmpy.

The general controller with the paper's expressions against ``AdaptiveController``, the
generic plant with the manipulator's expressions against ``Manipulator`` ("physical"), the
whole generic loop against ``paper``; the 3-channel and third-order examples; refusals at
initialization with a logged message; the shaped FMU as another tool loads it.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmu_src.controllers import AdaptiveParams
from fmu_src.general_plant import manipulator_as_general
from fmu_src.plant import ManipulatorParams
from orchestration.hosts.execution import run
from orchestration.scenario.load import SCENARIO_DIR, load_scenario
from orchestration.build.shapes import ShapeSpec, resolve_shaped_fmu, shaped_script

pytestmark = pytest.mark.fmu

PAPER_TEXT = (SCENARIO_DIR / "paper.toml").read_text()
CONTROLLER_NAMES = {"q1": "y1", "q2": "y2", "qd1": "y1_d1", "qd2": "y2_d1", "yd1_dot": "yd1_d1", "yd2_dot": "yd2_d1",
                    "yd1_ddot": "yd1_d2", "yd2_ddot": "yd2_d2"}
PLANT_NAMES = {"q1": "y1", "q2": "y2", "qd1": "y1_d1", "qd2": "y2_d1"}


def _toml_value(value):
    return json.dumps(value) if isinstance(value, str) else repr(float(value))


def paper_with(generic_controller=False, generic_plant=False):
    """The text of ``paper`` with the controller and/or the plant replaced by shaped FMUs."""
    text = PAPER_TEXT
    if generic_controller:
        params = {k: v for k, v in AdaptiveParams().general().flat().items() if not k.startswith("Phi")}
        table = ('fmu = {shape = "adaptive", channels = 2, order = 2, regressor = ["cos(y2) + 2", "1 + 0.5*sin(y1)"]}\n'
                 "[component.parameters]\n" + "\n".join(f"{k} = {_toml_value(v)}" for k, v in params.items()))
        text = text.replace('fmu = "AdaptiveController"', table)
        for old, new in sorted(CONTROLLER_NAMES.items(), key=lambda kv: -len(kv[0])):
            text = text.replace(f'"controller.{old}"', f'"controller.{new}"')
    if generic_plant:
        params = manipulator_as_general(ManipulatorParams(dynamics_form="physical"))
        table = ('fmu = {shape = "plant", channels = 2, order = 2}\n[component.parameters]\n'
                 + "\n".join(f"{k} = {_toml_value(v)}" for k, v in params.items()))
        text = text.replace('fmu = "Manipulator"', table)
        for old, new in sorted(PLANT_NAMES.items(), key=lambda kv: -len(kv[0])):
            text = text.replace(f'"plant.{old}"', f'"plant.{new}"')
    return text


def columns(result, names):
    """The columns of ``result`` under the 2-DOF names."""
    inverse = {f"{inst}.{new}": f"{inst}.{old}" for inst, table in (("plant", PLANT_NAMES), ("controller", CONTROLLER_NAMES))
               for old, new in table.items()}
    return {inverse.get(n, n): result[n] for n in names}


def compare(built_fmus, tmp_path, stop, **generic):
    path = tmp_path / "mixed.toml"
    path.write_text(paper_with(**generic))
    physical = [] if generic.get("generic_plant") else ["plant.dynamics_form=physical"]
    mixed = run(load_scenario(path, [f"simulation.stop={stop}", *physical], fmus=built_fmus))
    paper = run(load_scenario("paper", [f"simulation.stop={stop}", "plant.dynamics_form=physical"], fmus=built_fmus))
    ours = columns(mixed, mixed.names)
    assert set(ours) == set(paper.names)
    return max(float(np.max(np.abs(ours[n] - paper[n]))) for n in paper.names), mixed


@pytest.mark.parametrize("generic", [dict(generic_controller=True), dict(generic_plant=True),
                                     dict(generic_controller=True, generic_plant=True)])
def test_generic_fmus_equal_the_paper_fmus(built_fmus, tmp_path, generic):
    difference, _ = compare(built_fmus, tmp_path, 2.0, **generic)
    assert difference == 0.0          # the same floating-point operations: bit for bit


@pytest.mark.slow
@pytest.mark.parametrize("generic", [dict(generic_controller=True), dict(generic_plant=True)])
def test_generic_fmus_equal_the_paper_fmus_over_20_s(built_fmus, tmp_path, generic):
    difference, mixed = compare(built_fmus, tmp_path, 20.0, **generic)
    assert difference == 0.0 and mixed.time[-1] == 20.0


def test_paper_generic_scenario_equals_paper_physical(built_fmus):
    generic = run(load_scenario("paper-generic", ["simulation.stop=1"], fmus=built_fmus))
    paper = run(load_scenario("paper", ["simulation.stop=1", "plant.dynamics_form=physical"], fmus=built_fmus))
    ours = columns(generic, generic.names)
    for name in paper.names:
        np.testing.assert_array_equal(ours[name], paper[name])


def late_errors(result, channels, after):
    late = result.time >= after
    return [float(np.max(np.abs(result[f"controller.e{i}"][late]))) for i in range(1, channels + 1)]


def test_three_axes_adaptive_tracks_and_pd_does_not(built_fmus):
    a = late_errors(run(load_scenario("three-axes", ["simulation.stop=4"], fmus=built_fmus)), 3, 3.0)
    pd = late_errors(run(load_scenario("three-axes-pd", ["simulation.stop=4"], fmus=built_fmus)), 3, 3.0)
    assert max(a) < 0.006                 # measured 0.0019, 0.0040, 0.0013
    assert min(pd) > 0.1                  # measured 0.28, 0.12, 0.12


def test_chain3_adaptive_tracks(built_fmus):
    e = late_errors(run(load_scenario("chain3", ["simulation.stop=4"], fmus=built_fmus)), 2, 3.0)
    assert max(e) < 0.003                 # measured 0.0006, 0.0016


@pytest.mark.slow
def test_examples_over_20_s(built_fmus):
    a = late_errors(run(load_scenario("three-axes", fmus=built_fmus)), 3, 15.0)
    pd = late_errors(run(load_scenario("three-axes-pd", fmus=built_fmus)), 3, 15.0)
    chain = late_errors(run(load_scenario("chain3", fmus=built_fmus)), 2, 15.0)
    assert max(a) < 0.01                  # measured 0.0019, 0.0067, 0.0015
    assert min(pd) > 0.1                  # measured 0.32, 0.16, 0.12
    assert max(chain) < 0.003             # measured 0.0019, 0.0010


# ---------------------------------------------------------------- the shaped FMU as another tool sees it

@pytest.fixture(scope="module")
def three_channel_controller(built_fmus):
    table = {"shape": "adaptive", "channels": 3, "order": 2, "regressor": ["1; cos(y2)", "1", "1"]}
    return resolve_shaped_fmu(table, next(iter(built_fmus.values())).parent)


class Instance:
    def __init__(self, path, name="x"):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = []
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \
            fmi2CallbackFreeMemoryTYPE
        from fmpy import calloc, free

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, n, status, c, m: self.messages.append(m.decode()))
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)


def test_shaped_controller_interface(three_channel_controller):
    md = read_model_description(str(three_channel_controller))
    assert md.coSimulation.modelIdentifier == "AdaptiveController_m3_n2_l2x1x1"
    by = {c: [v.name for v in md.modelVariables if v.causality == c] for c in ("input", "output", "parameter")}
    assert by["input"] == ["y1", "y2", "y3", "y1_d1", "y2_d1", "y3_d1", "yd1", "yd2", "yd3", "yd1_d1", "yd2_d1", "yd3_d1",
                           "yd1_d2", "yd2_d2", "yd3_d2"]
    assert by["output"] == ["v1", "v2", "v3", "e1", "e2", "e3", "s1", "s2", "s3", "W_hat1_1", "W_hat1_2", "W_hat2", "W_hat3"]
    for name in ("lambda3_1", "K1_2", "beta1", "Omega1_2", "W_hat1_2_0", "Omega2", "Phi1", "rho3_2", "eps_Y"):
        assert name in by["parameter"]
    phi1 = next(v for v in md.modelVariables if v.name == "Phi1")
    assert phi1.type == "String" and phi1.start == "1; cos(y2)" and "highest" not in phi1.description
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps["e2"] == ["y2", "yd2"] and deps["s3"] == ["y3", "y3_d1", "yd3", "yd3_d1"] and deps["W_hat2"] == []
    assert len(deps["v1"]) == 15


@pytest.fixture(scope="module")
def three_channel_plant(built_fmus):
    return resolve_shaped_fmu({"shape": "plant", "channels": 3, "order": 2}, next(iter(built_fmus.values())).parent)


@pytest.mark.parametrize("which", ["controller", "plant"])
def test_shaped_fmu_state_is_bit_exact(three_channel_controller, three_channel_plant, which):
    inst = Instance(three_channel_controller if which == "controller" else three_channel_plant)
    fmu, vr = inst.fmu, inst.vr
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    if which == "plant":   # delayed F: the history is part of the state
        fmu.setString([vr["F1"], vr["tau1"], vr["tau2"]], ["-y1_del - y2_d1_del", "0.02*(1 + sin(t))", "0.03"])
        fmu.setReal([vr["tau1_max"], vr["tau2_max"]], [0.04, 0.03])
    fmu.exitInitializationMode()
    inputs = [v.valueReference for v in inst.md.modelVariables if v.causality == "input"]
    outputs = [v.valueReference for v in inst.md.modelVariables if v.causality == "output"]

    def steps(k0, k1):
        rows = []
        for k in range(k0, k1):
            fmu.setReal(inputs, [0.3 * np.sin(0.01 * k + j) for j in range(len(inputs))])
            rows.append(fmu.getReal(outputs))
            fmu.doStep(k * 1e-3, 1e-3)
        return rows

    steps(0, 50)
    state = fmu.getFMUstate()
    data = fmu.serializeFMUstate(state)
    first = steps(50, 100)
    fmu.setFMUstate(state)
    assert steps(50, 100) == first
    fmu.setFMUstate(fmu.deSerializeFMUstate(data))
    assert steps(50, 100) == first
    assert first[-1] != first[0]
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.parametrize("name, text, words", [
    ("Phi1", "cos(y2_d1); 1", ["Phi1", "highest derivative", "y2_d1"]),
    ("Phi2", "sin(q1)", ["Phi2", "unknown name 'q1'"]),
    ("Phi1", "1", ["Phi1", "2 expression(s)", "mismatched"]),
    ("rho1_2", "y1", ["rho1_2", "uses y1"]),
])
def test_shaped_controller_refuses_at_initialization_with_a_logged_message(three_channel_controller, name, text, words):
    inst = Instance(three_channel_controller)
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.fmu.setString([inst.vr[name]], [text])
    with pytest.raises(Exception):
        inst.fmu.exitInitializationMode()
    message = " ".join(inst.messages)
    assert all(w in message for w in words), message


def test_refused_lambda_logged(three_channel_controller):
    inst = Instance(three_channel_controller)
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.fmu.setReal([inst.vr["lambda2_1"]], [0.0])
    with pytest.raises(Exception):
        inst.fmu.exitInitializationMode()
    assert "lambda2_1" in " ".join(inst.messages)


def test_generated_script_names_the_shape():
    text = shaped_script(ShapeSpec("pd", 4, 3))
    assert "class PDController_m4_n3(ShapedPDController):" in text and "M = 4" in text and "N = 3" in text
    assert "def __init__" in text     # keeps the script namespace referenced (see orchestration.build.shapes)


# ---------------------------------------------------------------- the command line

def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "orchestration.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_cli_builds_a_shaped_controller(tmp_path):
    done = cli("build", "--controller", "adaptive", "--channels", "3", "--order", "3", "--regressor", "1",
               "--regressor", "cos(y1_d1); y2", "--regressor", "2", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "AdaptiveController_m3_n3_l1x2x1.fmu").is_file()


@pytest.mark.parametrize("args, words", [
    (["--controller", "adaptive", "--channels", "2", "--order", "2", "--regressor", "y1_d1", "--regressor", "1"],
     ["--regressor", "Phi1", "highest derivative"]),
    (["--controller", "adaptive", "--channels", "2", "--order", "2", "--regressor", "1"], ["--regressor", "mismatched"]),
    (["--controller", "pd", "--channels", "0", "--order", "2"], ["--channels"]),
    (["--plant", "--channels", "2", "--order", "1"], ["--order"]),
    (["--controller", "pd", "--order", "2"], ["--channels", "required"]),
])
def test_cli_refuses_bad_shapes_in_one_line(tmp_path, args, words):
    done = cli("build", *args, "--out", str(tmp_path))
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), done.stderr
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("tau", ["min()", "sin(t, t)", "max(t)", "-" * 991 + "t", "1" + "0" * 400])
def test_cli_hostile_delay_expressions_are_one_line_errors(built_fmus, tmp_path, tau):
    text = (SCENARIO_DIR / "paper-external-delay.toml").read_text().replace('tau = "0.2*(1.1 + sin(t))"', f'tau = "{tau}"', 1)
    (tmp_path / "s.toml").write_text(text)
    done = cli("run", str(tmp_path / "s.toml"), "--fmus", str(next(iter(built_fmus.values())).parent),
               "--out", str(tmp_path / "out"), "--no-plots")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize("g", ["min()", "sin(v, v)", "max(v)", "-" * 991 + "v", "1" + "0" * 400])
def test_cli_hostile_deadzone_expressions_are_one_line_errors(built_fmus, tmp_path, g):
    done = cli("run", "paper-deadzone-fmu", "--set", f"deadzone.g1r={g}", "--fmus",
               str(next(iter(built_fmus.values())).parent), "--out", str(tmp_path / "out"), "--no-plots", "--stop", "0.01")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "g1r" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize("setting, key", [
    ("controller.lambda1_1=-1", "component[controller].parameters.lambda1_1"),
    ("controller.Phi1='cos(y1_d1); 1'", "component[controller].parameters.Phi1"),
    ("controller.Phi1='1'", "component[controller].parameters.Phi1"),
    ("controller.rho2_2='y3'", "component[controller].parameters.rho2_2"),
    ("plant.tau1='min()'", "component[plant].parameters.tau1"),
    ("plant.B1_2='5'", "component[plant].parameters.B1_1"),
])
def test_shaped_parameters_are_checked_at_load_time(built_fmus, setting, key):
    from orchestration.errors import ScenarioError

    with pytest.raises(ScenarioError) as info:
        load_scenario("three-axes", [setting], fmus=built_fmus)
    assert info.value.key == key and "\n" not in str(info.value)
    assert info.value.source == "--set" or "positive definite" in str(info.value)   # B as a whole


@pytest.mark.parametrize("table, key", [
    ('{shape = "robot", channels = 2, order = 2}', "component[c].fmu.kind"),
    ('{shape = "adaptive", channels = "3", order = 2}', "component[c].fmu.channels"),
    ('{shape = "adaptive", channels = 2, order = 1}', "component[c].fmu.order"),
    ('{shape = "adaptive", channels = 2}', "component[c].fmu.order"),
    ('{shape = "pd", channels = 2, order = 2, regressor = ["1", "1"]}', "component[c].fmu.regressor"),
    ('{shape = "adaptive", channels = 2, order = 2, regressor = "1"}', "component[c].fmu.regressor"),
    ('{shape = "adaptive", channels = 2, order = 2, regressor = ["1", "y1_d1"]}', "component[c].fmu.regressor"),
    ('{shape = "adaptive", channels = 2, order = 2, colour = 1}', "component[c].fmu.colour"),
])
def test_bad_shape_tables_are_scenario_errors(built_fmus, tmp_path, table, key):
    from orchestration.errors import ScenarioError

    path = tmp_path / "s.toml"
    path.write_text(f'[simulation]\nstop = 0.01\nstep = 1e-3\n[[component]]\nname = "c"\nfmu = {table}\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, fmus=built_fmus)
    assert info.value.key == key, str(info.value)


def test_cli_controller_swap_on_a_shaped_scenario(built_fmus, tmp_path):
    """chain3 (m = 2, n = 3) runs under the shaped PD of its shape (default gains: Hurwitz for
    n = 3, so it tracks, if loosely); the neural controller, which exists for the arm only, is
    refused in one line naming the component."""
    fmus = str(next(iter(built_fmus.values())).parent)
    done = cli("run", "chain3", "--controller", "pd", "--fmus", fmus, "--stop", "1",
               "--out", str(tmp_path / "out"), "--no-plots")
    assert done.returncode == 0, done.stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["components"]["controller"] == "PDController_m2_n3" and set(metrics["channels"]) == {"y1", "y2"}
    done = cli("run", "chain3", "--controller", "neural", "--fmus", fmus, "--out", str(tmp_path / "n"))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "component[controller].fmu" in done.stderr and "arm only" in done.stderr and not (tmp_path / "n").exists()
