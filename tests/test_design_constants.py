"""Every parameter from the command line, and design constants (issue 23, items 1, 2 and 4).

``adcosim build --set NAME=VALUE`` gives a shaped FMU the start values of any of its parameters
(the expressions compiled in with ``--standalone``); ``--parameter NAME=VALUE`` declares a
design constant, a Real FMU parameter its expressions use by name, which a host changes
without a rebuild. The FMUs are real (pythonfmu, the standalone C) and run through fmpy.
"""

import subprocess
import sys
import zipfile

import numpy as np
import pytest

from fmu_src.expressions import Expression, ExpressionError
from fmu_src.general import GeneralAdaptiveParams, Shape
from fmu_src.errors import ParameterError

pytestmark = pytest.mark.fmu

SPRING = ["--plant", "--channels", "1", "--order", "2", "--set", "y1_0=1", "--set", "tau1=0.05", "--set",
          "tau1_max=0.05"]


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "orchestration.cli", *args], capture_output=True, text=True,
                          cwd=cwd)


def simulate(path, **start):
    from fmpy import simulate_fmu

    return simulate_fmu(str(path), stop_time=1.0, output_interval=1e-3, start_values=start)["y1"]


def built(tmp_path, name, *args):
    done = cli("build", *args, "--out", str(tmp_path / name))
    assert done.returncode == 0, done.stderr
    return tmp_path / name / "DelayedPlant_m1_n2.fmu"


def test_expression_constants_bound_at_compilation_and_rate_zero():
    f = Expression("k*y1 + sin(c)", ("y1",), constants={"k": 4.0, "c": 0.5})
    assert f(2.0) == 4.0 * 2.0 + np.sin(0.5)
    assert f.used == {"y1"} and f.constants_used == {"k", "c"}
    assert f.time_derivative({"y1": "y1"})(3.0) == 4.0 * 3.0  # d/dt(k*y1) = k*y1', c constant
    assert not Expression("k", ("y1",), constants={"k": 0.0}).is_zero  # a text of constants is not "0"
    with pytest.raises(ExpressionError, match="allowed names: y1, k, pi, e"):
        Expression("q*y1", ("y1",), constants={"k": 1.0})


def test_regressor_lists_what_it_accepts():
    params = GeneralAdaptiveParams(Shape(1, 2, (1,)), regressor=("zz",))
    with pytest.raises(ParameterError) as info:
        params.validate()
    assert "an expression of y1:" in info.value.allowed and "y1_d1" not in info.value.allowed


def test_set_and_parameter_give_the_literal_plant_bit_for_bit(tmp_path):
    literal = built(tmp_path, "literal", *SPRING, "--set", "F1=-4.0*y1_del - 0.3*y1_d1_del")
    eight = built(tmp_path, "eight", *SPRING, "--set", "F1=-8.0*y1_del - 0.3*y1_d1_del")
    constants = built(tmp_path, "constants", *SPRING, "--parameter", "k=4", "--parameter", "c=0.3",
                      "--set", "F1=-k*y1_del - c*y1_d1_del")
    text = zipfile.ZipFile(constants).read("modelDescription.xml").decode()
    assert 'name="k"' in text and '<Real start="4.0"/>' in text and 'start="-k*y1_del - c*y1_d1_del"' in text
    assert np.array_equal(simulate(constants), simulate(literal))
    assert np.array_equal(simulate(constants, k=8.0), simulate(eight))  # the host changes k, no rebuild
    assert not np.array_equal(simulate(constants), simulate(eight))


def test_standalone_build_compiles_the_expressions_and_reads_the_constant(tmp_path):
    from orchestration.packaging.toolchain import ToolchainError, compiler_for

    try:
        compiler_for("linux64")
    except ToolchainError as exc:
        pytest.skip(f"no C compiler: {exc}")
    args = (*SPRING, "--parameter", "k=4", "--parameter", "c=0.3", "--set", "F1=-k*y1_del - c*y1_d1_del")
    python = built(tmp_path, "python", *args)
    for fmi in ("2", "3"):
        standalone = built(tmp_path, f"c{fmi}", "--standalone", "--fmi", fmi, *args)
        source = zipfile.ZipFile(standalone).read("sources/model.c").decode()
        assert "m->r[16]" in source  # k (value reference 16) is read at run time, not folded in
        for start in ({}, {"k": 8.0, "c": 0.5}):  # FMI 2.0 and 3.0: the Python FMU's numbers, k read at run time
            assert np.array_equal(simulate(standalone, **start), simulate(python, **start)), (fmi, start)


@pytest.mark.parametrize("args, message", [
    (["--parameter", "y1=4"], "--parameter: [y1] y1 clashes with the output y1 of DelayedPlant_m1_n2"),
    (["--parameter", "sin=4"], "[sin] sin clashes with the function sin"),
    (["--parameter", "pi=4"], "clashes with the constant pi of the expressions"),
    (["--parameter", "tau1_max=4"], "clashes with the parameter tau1_max of DelayedPlant_m1_n2"),
    (["--parameter", "k=1", "--parameter", "k=2"], "k clashes with the design constant k given before"),
    (["--parameter", "k=abc"], "[k] must be a finite number, got 'abc'"),
    (["--set", "F1=-q*y1_del"], "--set: F1: '-q*y1_del' is refused"),
    (["--set", "tau1_max=x"], "tau1_max: a Real parameter, allowed a finite number, got 'x'"),
    (["--set", "foo=1"], "foo: unknown parameter of DelayedPlant_m1_n2; parameters: y1_0"),
    (["--set", "F1=0", "--set", "F1=1"], "F1 is given more than once"),
])
def test_build_refusals_are_one_line(tmp_path, capsys, args, message):
    from orchestration import cli as adcosim

    code = adcosim.main(["build", "--plant", "--channels", "1", "--order", "2", *args, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x").exists()


def test_set_needs_a_shape_and_constants_need_expressions(tmp_path):
    done = cli("build", "--set", "m1=3", "--out", str(tmp_path / "x"))
    assert done.returncode == 2 and "--set: needs --controller, --plant or --reference" in done.stderr
    done = cli("build", "--controller", "pd", "--channels", "1", "--order", "2", "--parameter", "k=1")
    assert done.returncode == 2 and "only adaptive and plant FMUs have expressions" in done.stderr
    done = cli("build", "--controller", "adaptive", "--channels", "1", "--order", "2", "--set", "Phi1=y1_d1")
    assert done.returncode == 2 and "the highest derivative x_n" in done.stderr


def test_scenario_constants_are_parameters_set_and_varied_without_rebuild(fmu_dir, tmp_path):
    from orchestration.scenario.load import load_scenario

    scenario = load_scenario("spring", overrides=["plant.k=8"], fmus=fmu_dir)
    plant = next(c for c in scenario.components if c.name == "plant")
    assert dict(plant.parameters)["k"] == 8.0
    shaped = sorted((fmu_dir / "shaped").rglob("DelayedPlant_m1_n2.fmu"))
    done = cli("montecarlo", "spring", "--fmus", str(fmu_dir), "--samples", "3", "--stop", "0.2", "--workers", "1",
               "--vary", "plant.k=uniform(2,6)", "--vary", "controller.k_max=uniform(6,8)", "--out",
               str(tmp_path / "mc"), "--no-plots")
    assert done.returncode == 0, done.stderr
    assert "3/3 ok" in done.stdout
    assert sorted((fmu_dir / "shaped").rglob("DelayedPlant_m1_n2.fmu")) == shaped  # built once, not per sample
    import csv

    rows = list(csv.DictReader(open(tmp_path / "mc" / "runs.csv")))
    assert len({row["plant.k"] for row in rows}) == 3 and {row["status"] for row in rows} == {"ok"}
    finals = {row["plant.k"]: row for row in rows}
    assert len({row[next(c for c in row if c.endswith("max_abs_e_last"))] for row in finals.values()}) == 3


def test_scenario_constant_clash_names_the_key(fmu_dir, tmp_path):
    from orchestration.scenario.load import scenario_path

    text = scenario_path("spring").read_text().replace("parameters = {k = 4.0", "parameters = {F1 = 4.0")
    path = tmp_path / "clash.toml"
    path.write_text(text)
    done = cli("run", str(path), "--fmus", str(fmu_dir), "--out", str(tmp_path / "r"))
    assert done.returncode == 2, done.stderr
    assert "[component[plant].fmu.parameters.F1] F1 clashes with the parameter F1 of DelayedPlant_m1_n2" in done.stderr


@pytest.mark.parametrize("args, message", [
    (["--vary", "controller.lambda1_1=uniform(5,10)", "--controllers", "adaptive,pd"],
     "--vary: [component[controller].parameters.lambda1_1] unknown parameter of PDController_m1_n2"),
    (["--vary", "plant.zz=uniform(1,2)"], "[component[plant].parameters.zz] unknown parameter of DelayedPlant_m1_n2"),
    (["--vary", "plantx.k=uniform(1,2)"], "unknown component 'plantx'"),
    (["--vary", "plant.k=uniform(2,1)"], "uniform(a, b) needs b > a"),
    (["--vary", "plant.k=uniform(1,2)", "--set", "controller.lambda1_1=3", "--controllers", "adaptive,pd"],
     "unknown parameter of PDController_m1_n2"),
])
def test_montecarlo_checks_every_key_before_running(fmu_dir, tmp_path, args, message):
    out = tmp_path / "mc"
    done = cli("montecarlo", "spring", "--fmus", str(fmu_dir), "--samples", "2", "--stop", "0.1", "--workers", "1",
               *args, "--out", str(out), "--no-plots")
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not out.exists() or not any(out.iterdir())


def test_a_number_given_to_a_string_parameter_is_that_expression(fmu_dir):
    from orchestration.scenario.load import load_scenario

    scenario = load_scenario("spring", overrides=["plant.B1_1=2", "plant.F1=0.5"], fmus=fmu_dir)
    plant = dict(next(c for c in scenario.components if c.name == "plant").parameters)
    assert plant["B1_1"] == "2" and plant["F1"] == "0.5"


def test_ssp_round_trip_keeps_unconnected_and_binds_the_constant(built_fmus, fmu_dir, tmp_path, caplog):
    import logging

    from orchestration.scenario.load import load_scenario
    from orchestration.scenario.ssp import export_ssp
    from orchestration.scenario.wiring import ONCE

    scenario = load_scenario("spring", overrides=["plant.k=8"], fmus=fmu_dir)
    archive = export_ssp(scenario, built_fmus, tmp_path / "spring.ssp")
    ONCE.seen.clear()
    with caplog.at_level(logging.WARNING):
        again = load_scenario(archive, fmus=fmu_dir)
    assert "stay at their start values" not in caplog.text
    plant = next(c for c in again.components if c.name == "plant")
    assert plant.unconnected == ("*_del",) and dict(plant.parameters)["k"] == 8.0


LOOP = """[simulation]
stop = 0.5
step = 1e-3
[[component]]
name = "reference"
fmu = "ShapedReference_m1_n2.fmu"
[[component]]
name = "controller"
fmu = "AdaptiveController_m1_n2.fmu"
[[component]]
name = "plant"
fmu = "DelayedPlant_m1_n2.fmu"
unconnected = ["*_del"]
[[connection]]
from = "reference"
to = "controller"
[[connection]]
from = "plant"
to = "controller"
[[connection]]
from = "controller.v1"
to = "plant.u1"
elements = [{type = "deadzone", b_l = -0.2, b_r = 0.2, k_l = 1.0, k_r = 1.0}]
"""


@pytest.fixture(scope="module")
def path_loop(tmp_path_factory):
    """A loop of shaped FMUs built from the command line, named by path in its scenario."""
    folder = tmp_path_factory.mktemp("mine")
    shape = ("--channels", "1", "--order", "2", "--out", str(folder))
    for args in (("--controller", "adaptive", "--parameter", "k_max=6", "--set", "rho1_1=k_max*y1", "--set", "beta1=0.5"),
                 ("--plant", "--parameter", "k=4", "--parameter", "c=0.3", "--set", "F1=-k*y1_del - c*y1_d1_del",
                  "--set", "tau1=0.05*(1 + sin(t))", "--set", "tau1_max=0.1"),
                 ("--reference", "--set", "A1=0.5")):
        done = cli("build", *args, *shape)
        assert done.returncode == 0, done.stderr
    (folder / "loop.toml").write_text(LOOP)
    return folder


def test_path_fmus_compare_and_swap_controllers(path_loop, fmu_dir, tmp_path):
    from orchestration.scenario.load import controllers_for, load_scenario

    scenario = path_loop / "loop.toml"
    assert controllers_for(scenario) == ("adaptive", "pd")
    done = cli("compare", str(scenario), "--fmus", str(fmu_dir), "--workers", "1", "--no-plots", "--out",
               str(tmp_path / "cmp"))
    assert done.returncode == 0, done.stderr
    assert "direct adaptive (A)" in done.stdout and "PD (B)" in done.stdout and "2 ok" in done.stdout
    swapped = load_scenario(scenario, controller="pd", fmus=fmu_dir)
    assert next(c for c in swapped.components if c.name == "controller").model_identifier == "PDController_m1_n2"
    # a PD FMU of that shape beside the scenario's FMUs is the one taken
    done = cli("build", "--controller", "pd", "--channels", "1", "--order", "2", "--set", "Kp1_0=30", "--out",
               str(path_loop))
    assert done.returncode == 0, done.stderr
    swapped = load_scenario(scenario, controller="pd", fmus=fmu_dir)
    assert next(c for c in swapped.components if c.name == "controller").path == path_loop / "PDController_m1_n2.fmu"


def test_a_swap_that_cannot_be_built_says_the_command_that_builds_it(path_loop, fmu_dir, tmp_path, monkeypatch):
    import shutil

    from orchestration.build import BuildError, provide
    from orchestration.errors import ScenarioError
    from orchestration.scenario import load

    for name in ("ShapedReference_m1_n2.fmu", "AdaptiveController_m1_n2.fmu", "DelayedPlant_m1_n2.fmu", "loop.toml"):
        shutil.copy(path_loop / name, tmp_path / name)  # no PD beside them

    def refuse(table, directory):
        raise BuildError(table["shape"], ["pythonfmu: no room left"])

    monkeypatch.setattr(provide, "resolve_shaped_fmu", refuse)
    with pytest.raises(ScenarioError) as info:
        load.load_scenario(tmp_path / "loop.toml", controller="pd", fmus=fmu_dir)
    assert info.value.key == "component[controller].fmu"
    assert f"build it with: adcosim build --controller pd --channels 1 --order 2 --out {tmp_path}" in info.value.problem
    assert "no room left" in info.value.problem


def test_path_fmus_are_checked_at_load_as_inline_shapes_are(path_loop, fmu_dir):
    from orchestration.errors import ScenarioError
    from orchestration.scenario.load import load_scenario

    with pytest.raises(ScenarioError) as info:
        load_scenario(path_loop / "loop.toml", overrides=["plant.F1=-q*y1_del"], fmus=fmu_dir)
    assert info.value.key == "component[plant].parameters.F1" and "unknown name 'q'" in info.value.problem
    assert "y1_del, y1_d1_del, k, c" in info.value.problem  # the FMU's own constants, from its description


def test_run_standalone_with_path_fmus_uses_their_twins(path_loop, fmu_dir, tmp_path):
    import json

    from orchestration.packaging.toolchain import ToolchainError, compiler_for

    try:
        compiler_for("linux64")
    except ToolchainError as exc:
        pytest.skip(f"no C compiler: {exc}")
    runs = {}
    for build in ("python", "standalone"):
        out = tmp_path / build
        done = cli("run", str(path_loop / "loop.toml"), "--fmus", str(fmu_dir), "--no-plots", "--out", str(out),
                   "--set", "plant.k=5", *(["--standalone"] if build == "standalone" else []))
        assert done.returncode == 0, done.stderr
        run = json.loads((out / "run.json").read_text())
        assert {k: v["build"] for k, v in run["fmus"].items()} == {n: build for n in ("reference", "controller", "plant")}
        runs[build] = (out / "results.csv").read_text()
    assert runs["python"] == runs["standalone"]  # the twins: the recorded shape, constants and expressions


def test_run_standalone_says_it_runs_a_python_fmu_by_path(fmu_dir, tmp_path):
    from orchestration.scenario.load import scenario_path

    text = scenario_path("paper").read_text().replace('fmu = "Reference"', f'fmu = "{fmu_dir / "Reference.fmu"}"')
    path = tmp_path / "by-path.toml"
    path.write_text(text)
    done = cli("run", str(path), "--fmus", str(fmu_dir), "--stop", "0.01", "--no-plots", "--standalone", "--out",
               str(tmp_path / "r"))
    assert done.returncode == 0, done.stderr
    line = next(l for l in done.stderr.splitlines() if "Reference.fmu" in l)
    assert "is a Python FMU without a standalone build" in line and "--standalone runs it as it is" in line


def test_tau_max_below_the_delay_on_the_grid_is_refused_at_load(fmu_dir):
    from orchestration.errors import ScenarioError
    from orchestration.scenario.load import load_scenario

    with pytest.raises(ScenarioError) as info:  # tau1(0) = 0.05 is fine: the run would fail at t = 7.85 s
        load_scenario("spring", overrides=["plant.tau1_max=0.08"], fmus=fmu_dir)
    assert info.value.key == "component[plant].parameters.tau1_max"
    assert "0.08 is below the largest delay tau1 = '0.05*(1 + sin(t))'" in info.value.problem
    assert "at t = 7.854 s" in info.value.problem
    load_scenario("spring", overrides=["plant.tau1_max=0.08", "simulation.stop=0.5"], fmus=fmu_dir)  # not on this grid
    # a delay written with a design constant is sampled with the constant's value
    scenario = load_scenario("spring", overrides=["plant.tau1=k*(1 + sin(t))/80", "plant.tau1_max=0.1",
                                                  "simulation.stop=2"], fmus=fmu_dir)
    with pytest.raises(ScenarioError, match="tau1_max.*below the largest delay"):
        load_scenario("spring", overrides=["plant.tau1=k*(1 + sin(t))/80", "plant.k=8", "simulation.stop=2"],
                      fmus=fmu_dir)
    assert scenario is not None


def test_a_regressor_may_use_a_design_constant():
    from orchestration.build.shapes import ShapeError, ShapeSpec

    spec = ShapeSpec("adaptive", 2, 2, ("a + cos(y2)", "1; a*sin(y1)"), (("a", 2.0),)).validate()
    assert spec.model_identifier == "AdaptiveController_m2_n2_l1x2"
    with pytest.raises(ShapeError, match="unknown name 'a'"):
        ShapeSpec("adaptive", 2, 2, ("a + cos(y2)", "1")).validate()
