"""Scenario loading: every problem is a ScenarioError naming the file (or --set) and the key.

The FMUs are model-description-only fakes (tests/fake_fmus.py): validation reads nothing
else, so these tests need no build.
"""

import textwrap

import pytest

from fake_fmus import make_fake_fmus
from orchestration.errors import ScenarioError
from orchestration.scenario.load import (
    list_scenarios, load_scenario, parse_override, parse_value,
)

BASE = """
[simulation]
stop = 1.0
step = 0.001
{simulation}

[[component]]
name = "reference"
fmu = "Reference"

[[component]]
name = "controller"
fmu = "{controller_fmu}"
{controller_params}

[[component]]
name = "plant"
fmu = "Manipulator"
{plant_params}

{connections}
"""

STANDARD = "\n".join(
    f'[[connection]]\nfrom = "reference.{v}"\nto = "controller.{v}"\n'
    for v in ("yd1", "yd2", "yd1_dot", "yd2_dot", "yd1_ddot", "yd2_ddot")
) + "\n".join(
    f'[[connection]]\nfrom = "plant.{v}"\nto = "controller.{v}"\n'
    for v in ("q1", "q2", "qd1", "qd2")
) + """
[[connection]]
from = "controller.v1"
to = "plant.u1"
elements = [{type = "deadzone", b_l = -0.5, b_r = 0.5, k_l = 0.5, k_r = 1.5}]

[[connection]]
from = "controller.v2"
to = "plant.u2"
"""


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return make_fake_fmus(tmp_path_factory.mktemp("fake_fmus"))


@pytest.fixture
def write(tmp_path):
    def write(extra="", simulation="", controller_fmu="AdaptiveController",
              controller_params="", plant_params="", connections=STANDARD, text=None):
        path = tmp_path / "case.toml"
        body = text if text is not None else BASE.format(
            simulation=simulation, controller_fmu=controller_fmu,
            controller_params=controller_params, plant_params=plant_params,
            connections=connections) + textwrap.dedent(extra)
        path.write_text(body)
        return path

    return write


def fails(path, fmus, key, *words, overrides=(), controller=None, source=None):
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, overrides, controller, fmus=fmus)
    message = str(info.value)
    assert (source or str(path)) in message, message
    assert f"[{key}]" in message, message
    for word in words:
        assert word in message, message
    return message


def test_base_case_loads(write, fmus):
    s = load_scenario(write(), fmus=fmus)
    assert s.order == ("reference", "controller", "plant")
    assert s.simulation.n_steps == 1000
    assert "plant.u1" in s.outputs and "controller.W_hat1" in s.outputs


def test_builtin_scenarios_load(fmus):
    assert {"paper", "paper-external-delay"} <= set(list_scenarios())
    paper = load_scenario("paper", fmus=fmus)
    assert paper.simulation.stop == 20.0 and paper.simulation.step == 1e-3
    assert paper.simulation.master == "gauss-seidel"
    ext = load_scenario("paper-external-delay", fmus=fmus)
    assert ext.component("plant").parameter_dict["delay_source"] == "external"
    delays = [c for c in ext.connections if c.target.endswith("_del")]
    assert [c.elements[0].parameter_dict["max_delay"] for c in delays] == [0.42, 0.42, 1.5, 1.5]


def test_controller_swap_keeps_connections(fmus):
    pd = load_scenario("paper", controller="pd", fmus=fmus)
    assert pd.component("controller").model_identifier == "PDController"
    assert len(pd.connections) == 12
    assert "controller.W_hat1" not in pd.outputs and "controller.e1" in pd.outputs
    with pytest.raises(ScenarioError, match="allowed: adaptive, pd, neural"):
        load_scenario("paper", controller="lqr", fmus=fmus)


def test_unknown_component(write, fmus):
    path = write(connections=STANDARD.replace('from = "plant.q1"', 'from = "robot.q1"'))
    fails(path, fmus, "connection[7].from", "unknown component 'robot'", "plant")


def test_unknown_variable(write, fmus):
    path = write(connections=STANDARD.replace('to = "plant.u1"', 'to = "plant.u3"'))
    fails(path, fmus, "connection[11].to", "unknown variable 'u3'", "u1, u2")


def test_output_used_as_input(write, fmus):
    path = write(connections=STANDARD.replace('to = "plant.u1"', 'to = "plant.q1"'))
    fails(path, fmus, "connection[11].to", "unknown variable 'q1'", "inputs")


def test_unknown_parameter(write, fmus):
    path = write(plant_params="[component.parameters]\nmass1 = 6.0")
    fails(path, fmus, "component[plant].parameters.mass1", "unknown parameter", "m1")


@pytest.mark.parametrize("params, key, word", [
    ('m1 = "heavy"', "component[plant].parameters.m1", "Real"),
    ("delay_source = 1", "component[plant].parameters.delay_source", "String"),
])
def test_parameter_type_mismatch(write, fmus, params, key, word):
    path = write(plant_params=f"[component.parameters]\n{params}")
    fails(path, fmus, key, "type mismatch", word)


def test_integer_parameter_refuses_fraction(write, fmus):
    path = write(controller_fmu="NeuralController",
                 controller_params="[component.parameters]\nn_hidden = 2.5")
    fails(path, fmus, "component[controller].parameters.n_hidden", "Integer")


@pytest.mark.parametrize("simulation_key", ["stop", "step"])
def test_missing_simulation_key(write, fmus, simulation_key):
    text = write().read_text().replace(f"{simulation_key} = ", "# ", 1)
    fails(write(text=text), fmus, f"simulation.{simulation_key}", "missing")


def test_missing_component_and_connection_keys(write, fmus):
    text = write().read_text().replace('fmu = "Manipulator"', "")
    fails(write(text=text), fmus, "component[3].fmu", "missing")
    text = write().read_text().replace('to = "plant.u2"', "")
    fails(write(text=text), fmus, "connection[12].to", "missing")


def test_non_finite_numbers(write, fmus):
    text = write().read_text().replace("stop = 1.0", "stop = inf")
    fails(write(text=text), fmus, "simulation.stop", "finite")
    path = write(plant_params="[component.parameters]\nm1 = nan")
    fails(path, fmus, "component[plant].parameters.m1", "finite")


def test_unknown_element_type_and_parameter(write, fmus):
    path = write(connections=STANDARD.replace('type = "deadzone"', 'type = "backlash"'))
    fails(path, fmus, "connection[11].elements[1].type", "unknown element type 'backlash'",
          "deadzone, delay, gain, saturation")
    path = write(connections=STANDARD.replace("k_r = 1.5", "k_r = 1.5, slope = 2"))
    fails(path, fmus, "connection[11].elements[1].slope", "unknown parameter", "b_l")
    path = write(connections=STANDARD.replace("b_l = -0.5, ", ""))
    fails(path, fmus, "connection[11].elements[1].b_l", "missing")


def test_element_parameter_out_of_range(write, fmus):
    path = write(connections=STANDARD.replace("b_l = -0.5", "b_l = 0.5"))
    fails(path, fmus, "connection[11].elements[1].b_l", "b_l < 0")


def test_input_connected_twice(write, fmus):
    twice = STANDARD + '\n[[connection]]\nfrom = "controller.v2"\nto = "plant.u1"\n'
    fails(write(connections=twice), fmus, "connection[13].to", "already connected",
          "connection[11]")


def test_algebraic_loop_refused_and_named(write, fmus):
    extra = """
    [[component]]
    name = "dz"
    fmu = "DeadZone"
    """
    loop = STANDARD.replace('from = "plant.q1"', 'from = "dz.u1"') + \
        '\n[[connection]]\nfrom = "controller.v1"\nto = "dz.v1"\n'
    fails(write(connections=loop, extra=""), fmus, "connection[7].from",
                    "unknown component 'dz'")
    text = write(connections="").read_text() + textwrap.dedent(extra) + loop
    fails(write(text=text), fmus, "connection", "algebraic loop",
                    "controller.v1 -> dz.v1 -> dz.u1 -> controller.q1 -> controller.v1")


def test_delay_through_state_is_not_a_loop(write, fmus):
    conns = STANDARD + "".join(
        f'\n[[connection]]\nfrom = "plant.{s}"\nto = "plant.{s}_del"\n'
        f'elements = [{{type = "delay", tau = 0.1, max_delay = 0.1}}]\n'
        for s in ("q1", "q2", "qd1", "qd2"))
    s = load_scenario(write(connections=conns), fmus=fmus)
    assert len(s.connections) == 16


@pytest.mark.parametrize("tau, word", [
    ("__import__('os').system('true')", "__import__"),
    ("os.getcwd()", "os.getcwd"),
    ("t.real", "Attribute"),
    ("open('/etc/passwd')", "open"),
])
def test_unsafe_delay_expression(write, fmus, tau, word):
    conns = STANDARD + ('\n[[connection]]\nfrom = "plant.q1"\nto = "plant.q1_del"\n'
                        f'elements = [{{type = "delay", tau = "{tau}", max_delay = 1.0}}]\n')
    fails(write(connections=conns), fmus, "connection[13].elements[1].tau", "unsafe", word)


def test_unsafe_deadzone_branch_and_fmu_string_parameter(write, fmus):
    conns = STANDARD.replace("k_r = 1.5", "k_r = 1.5, g_r = \"__import__('os')\"")
    fails(write(connections=conns), fmus, "connection[11].elements[1].g_r", "unsafe",
          "__import__")
    extra = """
    [[component]]
    name = "dz"
    fmu = "DeadZone"
    [component.parameters]
    g1l = "v.__class__"
    """
    fails(write(extra=extra), fmus, "component[dz].parameters.g1l", "unsafe")


def test_delay_beyond_max_delay_found_at_load_time(write, fmus):
    conns = STANDARD + ('\n[[connection]]\nfrom = "plant.q1"\nto = "plant.q1_del"\n'
                        'elements = [{type = "delay", tau = "0.2*(1.1 + sin(t))", '
                        'max_delay = 0.3}]\n')
    fails(write(connections=conns), fmus, "connection[13].elements[1].tau", "max_delay = 0.3",
          "t = ")


def test_simulation_settings_checked(write, fmus):
    fails(write(simulation='master = "newton"'), fmus, "simulation.master",
          "gauss-seidel, jacobi")
    text = write().read_text().replace("step = 0.001", "step = 0.3")
    fails(write(text=text), fmus, "simulation.step", "whole multiple")
    text = write().read_text().replace("step = 0.001", "step = -0.001")
    fails(write(text=text), fmus, "simulation.step", "> 0")


def test_unknown_top_level_key_and_bad_toml(write, fmus):
    fails(write(extra="[solver]\nx = 1\n"), fmus, "solver", "allowed")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(write(text="[simulation\nstop = 1"), fmus=fmus)


def test_unknown_fmu(write, fmus, tmp_path):
    fails(write(controller_fmu="LQRController"), fmus, "component[controller].fmu",
          "unknown FMU", "AdaptiveController")
    fails(write(controller_fmu="missing/ctrl.fmu"), fmus, "component[controller].fmu",
          "no such FMU file")
    fails(write(), {}, "component[reference].fmu", "not built")


def test_duplicate_component(write, fmus):
    extra = '\n[[component]]\nname = "plant"\nfmu = "Manipulator"\n'
    fails(write(extra=extra), fmus, "component[4].name", "declared twice")


def test_output_variables_checked(write, fmus):
    path = write(extra='\n[output]\nvariables = ["plant.q1", "plant.m1"]\n')
    fails(path, fmus, "output.variables[2]", "cannot record 'plant.m1'")
    path = write(extra='\n[output]\nvariables = ["plant.q1", "plant.u1"]\n')
    assert load_scenario(path, fmus=fmus).outputs == ("plant.q1", "plant.u1")


def test_overrides(write, fmus):
    s = load_scenario(write(), ["plant.m1=7", "simulation.stop=0.5",
                                "plant.delay_source=external", "simulation.master='jacobi'"],
                      fmus=fmus)
    assert s.component("plant").parameter_dict == {"m1": 7.0, "delay_source": "external"}
    assert s.simulation.stop == 0.5 and s.simulation.master == "jacobi"
    fails(write(), fmus, "component[plant].parameters.m1", "type mismatch",
          overrides=["plant.m1=heavy"], source="--set")
    fails(write(), fmus, "simulation.stop", "finite", overrides=["simulation.stop=inf"],
          source="--set")
    fails(write(), fmus, "robot.m1=1", "unknown component 'robot'",
          overrides=["robot.m1=1"], source="--set")
    fails(write(), fmus, "m1", "instance.parameter=value", overrides=["m1"], source="--set")


def test_parse_value_never_evaluates():
    assert parse_value("3") == 3 and isinstance(parse_value("3"), int)
    assert parse_value("-1.5e-3") == -1.5e-3
    assert parse_value("true") is True
    assert parse_value("'physical'") == "physical"
    assert parse_value("__import__('os')") == "__import__('os')"
    assert parse_override("plant.m1=6") == ("plant", "m1", 6)


DELAYED = '\n[[connection]]\nfrom = "plant.q1"\nto = "plant.q1_del"\nelements = [{{type = "delay", {params}}}]\n'


@pytest.mark.parametrize("params, key, word", [
    # the safe evaluator checks arity, depth and literals when it compiles the text
    ('tau = "min()", max_delay = 1.0', "tau", "min() takes at least 2 argument(s), got 0"),
    ('tau = "sin(t, t)", max_delay = 1.0', "tau", "sin"),
    ('tau = "max(t)", max_delay = 1.0', "tau", "max() takes at least 2 argument(s), got 1"),
    ('tau = "' + "-" * 991 + '1", max_delay = 1.0', "tau", "nested deeper than"),
    ('tau = "1' + "0" * 400 + '", max_delay = 1.0', "tau", "is not a finite float"),
    # the ring buffer's own bound (fmu_src.delay.MAX_SLOTS), blamed on max_delay
    ("tau = 0.1, max_delay = 1e12", "max_delay", "max_delay / step <= 10000000"),
    ('tau = "log(t)", max_delay = 1.0', "tau", "t = 0 s"),
])
def test_hostile_delay_parameters_refused_at_load_time(write, fmus, params, key, word):
    path = write(connections=STANDARD + DELAYED.format(params=params))
    fails(path, fmus, "connection[13].elements[1]" + (f".{key}" if key else ""), word)


@pytest.mark.parametrize("branch, key, word", [
    ("g_l = 1.5", "g_l", "must be a string"),
    ('g_r = "sin(v, v)"', "g_r", "invalid expression"),
])
def test_hostile_deadzone_branches_refused_at_load_time(write, fmus, branch, key, word):
    path = write(connections=STANDARD.replace("k_r = 1.5", f"k_r = 1.5, {branch}"))
    fails(path, fmus, f"connection[11].elements[1].{key}", word)
