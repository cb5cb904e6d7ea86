"""Tier 2: the slave classes in-process, without building FMUs.

The slaves are instantiated as pythonfmu's runtime would (``instance_name=...``) and driven
through the methods the runtime calls: ``set_real``/``get_real``, ``do_step``, the FMU state
functions, ``to_xml``.
"""

import ast
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu
from pythonfmu.enums import Fmi2Status

from controller_fmu.adcosim_adaptive import AdaptiveController
from controller_fmu.adcosim_neural import NeuralController
from controller_fmu.adcosim_pd import PDController
from controller_fmu.adcosim_reference import Reference
from fmu_src.controllers import INPUTS, AdaptiveLaw, AdaptiveParams, NeuralLaw, NeuralParams, PDLaw, PDParams
from fmu_src.errors import ParameterError
from fmu_src.models import CATALOG
from fmu_shell.units import BASE_UNITS
from fmu_src.plant import ManipulatorParams, ManipulatorPlant
from fmu_src.reference import Reference as ReferenceModel
from plant_fmu.adcosim_deadzone import DeadZone
from plant_fmu.adcosim_manipulator import Manipulator

SLAVES = [Manipulator, DeadZone, Reference, AdaptiveController, PDController, NeuralController]
CONTROLLERS = [(AdaptiveController, AdaptiveParams, AdaptiveLaw), (PDController, PDParams, PDLaw),
               (NeuralController, NeuralParams, NeuralLaw)]
H = 1e-3
X = [0.3, 0.5, 0.1, -0.2, 0.0, 1.0, 1.0, 0.0, 0.0, -1.0]


def make(cls, start=0.0, **params):
    """Instantiate, set parameters by name, initialize."""
    slave = cls(instance_name=f"test-{cls.__name__}")
    slave.setup_experiment(start)
    slave.enter_initialization_mode()
    for name, value in params.items():
        vr = slave.vr_of(name)
        if isinstance(value, str):
            slave.set_string([vr], [value])
        elif isinstance(value, int):
            slave.set_integer([vr], [value])
        else:
            slave.set_real([vr], [value])
    slave.exit_initialization_mode()
    return slave


def names_to_vrs(slave, names):
    return [slave.vr_of(n) for n in names]


def outputs(slave):
    return slave.get_real(slave._output_vr_list)


def drive(slave, k):
    """Deterministic inputs for step ``k`` (any slave)."""
    vrs = names_to_vrs(slave, slave._input_names)
    if vrs:
        slave.set_real(vrs, [0.1 * math.sin(0.01 * k + j) + (0.5 if j == 0 else 0.0) for j in range(len(vrs))])


def run(slave, k0, n):
    """``n`` steps from step ``k0``; the outputs read at each point."""
    trace = []
    for k in range(k0, k0 + n):
        drive(slave, k)
        trace.append(outputs(slave))
        assert slave.do_step(k * H, H)
    trace.append(outputs(slave))
    return trace


@pytest.mark.parametrize("cls", SLAVES)
def test_every_parameter_has_its_default_unit_or_description(cls):
    slave = cls(instance_name="x")
    for name in slave._parameter_names:
        var = slave.vars[slave.vr_of(name)]
        assert var.description, name
    reals = [n for n in slave._parameter_names if slave.vr_of(n) in slave._real_vrs]
    assert reals
    # the defaults are the core's (the catalog's parameter class), under the same names
    core = CATALOG[cls.__name__].parameters().flat()
    assert slave.parameter_values() == core
    # a parameter without a unit is dimensionless or of mixed unit: its description says what it is
    for name in reals:
        vr = slave.vr_of(name)
        if vr in slave._units:
            assert slave._units[vr] in BASE_UNITS, name
        else:
            assert len(slave.vars[vr].description) > 10, name


def test_manipulator_defaults_are_the_paper_values():
    slave = Manipulator(instance_name="x")
    params = slave.parameter_values()
    paper = ManipulatorParams()
    for name in ("m1", "m2", "l1", "l2", "g", "q1_0", "q2_0", "qd1_0", "qd2_0", "max_step"):
        assert params[name] == getattr(paper, name)
    assert params["tau2_phi"] == -math.pi / 2 and params["tau1_a"] == 0.22
    assert params["dynamics_form"] == "paper" and params["delay_source"] == "internal"


@pytest.mark.parametrize("cls, params_cls, _", CONTROLLERS)
def test_controller_defaults_are_the_core_defaults(cls, params_cls, _):
    slave = cls(instance_name="x")
    assert slave.parameter_values() == vars(params_cls())


def test_manipulator_follows_the_core_bit_for_bit():
    slave = make(Manipulator)
    plant = ManipulatorPlant(ManipulatorParams())
    u_vrs = names_to_vrs(slave, ("u1", "u2"))
    for k in range(300):
        u = (1.0 + 0.01 * k, -0.5)
        slave.set_real(u_vrs, list(u))
        assert slave.do_step(k * H, H)
        plant.do_step(H, u)
        assert outputs(slave) == list(plant.outputs)


@pytest.mark.parametrize("cls, params_cls, law_cls", CONTROLLERS)
def test_controller_outputs_are_the_law_of_the_current_inputs(cls, params_cls, law_cls):
    slave = make(cls)
    law = law_cls(params_cls())
    for k in range(50):
        x = [v + 0.01 * k for v in X]
        slave.set_real(names_to_vrs(slave, INPUTS), x)
        assert outputs(slave) == list(law.output(x))
        assert slave.do_step(k * H, H)
        law.update(x, H)


@pytest.mark.parametrize("cls, _, __", CONTROLLERS)
def test_reading_outputs_one_by_one_evaluates_the_law_once(cls, _, __):
    slave = make(cls)
    calls = []
    output = slave.law.output
    slave.law.output = lambda x: calls.append(1) or output(x)
    slave.set_real(names_to_vrs(slave, INPUTS), X)
    for vr in slave._output_vr_list:
        slave.get_real([vr])
    assert len(calls) == 1
    slave.do_step(0.0, H)
    slave.get_real(slave._output_vr_list[:2])
    slave.get_real(slave._output_vr_list[2:])
    assert len(calls) == 2
    slave.get_real(names_to_vrs(slave, INPUTS))  # inputs only: no evaluation
    assert len(calls) == 2


def test_deadzone_is_the_paper_dead_zone_with_feedthrough():
    slave = make(DeadZone)
    v = names_to_vrs(slave, ("v1", "v2"))
    for (v1, v2), expected in [((1.5, 3.0), (1.5, 2.5)), ((0.2, -1.0), (0.0, 0.0)), ((-1.5, -3.5), (-0.5, -1.5))]:
        slave.set_real(v, [v1, v2])
        assert outputs(slave) == pytest.approx(expected, abs=1e-15)


def test_reference_time_comes_from_the_step_counter():
    slave = make(Reference, start=2.0)
    model = ReferenceModel()
    assert outputs(slave) == list(model.outputs(2.0))
    t = 2.0
    for k in range(1000):
        slave.do_step(t, H)
        t += H  # an accumulating master: the FMU must not drift with it
    assert outputs(slave) == list(model.outputs(2.0 + 1000 * H))
    assert slave.time == 2.0 + 1000 * H


def test_a_step_size_change_rebases_the_counter_and_a_time_jump_is_an_error():
    slave = make(Reference)
    slave.do_step(0.0, H)
    slave.do_step(H, 2 * H)
    assert slave.time == H + 2 * H
    with pytest.raises(ValueError, match="communication point 5.0 is not"):
        slave.do_step(5.0, 2 * H)  # not the instance's time (the C build: the same error)
    assert slave.time == H + 2 * H
    for bad in (0.0, -H, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="communication step size"):
            slave.do_step(slave.time, bad)
    assert slave.time == H + 2 * H


@pytest.mark.parametrize("cls", SLAVES)
def test_state_round_trip_reproduces_the_continuation_bit_for_bit(cls):
    slave = make(cls)
    run(slave, 0, 400)
    state = slave._get_fmu_state()
    reference = run(slave, 400, 200)
    # restore twice from the same object: the saved state must not alias the live one
    for _ in range(2):
        slave._set_fmu_state(state)
        assert run(slave, 400, 200) == reference
    data = cls._fmu_state_to_bytes(state)
    assert data == cls._fmu_state_to_bytes(state)
    fresh = make(cls)
    fresh._set_fmu_state(cls._fmu_state_from_bytes(data))
    assert run(fresh, 400, 200) == reference


def test_state_from_before_initialization_restarts_the_model():
    slave = AdaptiveController(instance_name="x")
    slave.setup_experiment(0.0)
    early = slave._get_fmu_state()
    slave.exit_initialization_mode()
    first = run(slave, 0, 100)
    slave._set_fmu_state(early)
    slave.exit_initialization_mode()
    assert run(slave, 0, 100) == first


def test_state_restores_parameters_too():
    a = make(PDController, Kp1=1.0)
    state = json.loads(PDController._fmu_state_to_bytes(a._get_fmu_state()))
    b = make(PDController)
    b._set_fmu_state(state)
    assert b.parameter_values()["Kp1"] == 1.0
    b.set_real(names_to_vrs(b, INPUTS), X)
    assert b.law.params.Kp1 == 1.0 and outputs(b)[0] == -1.0 * (X[0] - X[4]) - 10.0 * (X[2] - X[6])


def test_state_of_another_model_is_refused():
    state = make(PDController)._get_fmu_state()
    with pytest.raises(ValueError, match="not an FMU state of AdaptiveController"):
        make(AdaptiveController)._set_fmu_state(state)


@pytest.mark.parametrize("cls, name, value, fragment", [
    (Manipulator, "m1", -1.0, "parameter 'm1' = -1.0 is out of range: allowed m1 > 0"),
    (Manipulator, "tau1_b", 0.5, "tau1_b"),
    (Manipulator, "dynamics_form", "wrong", "dynamics_form"),
    (DeadZone, "b1l", 0.5, "b1l < 0"),
    (DeadZone, "g1r", "v**2", "g1r"),
    (AdaptiveController, "gamma2", 0.5, "gamma2"),
    (PDController, "Kd2", -1.0, "Kd2 >= 0"),
    (NeuralController, "n_hidden", 0, "n_hidden"),
    (Reference, "omega1", float("nan"), "omega1"),
])
def test_bad_parameter_is_refused_at_exit_initialization_with_an_error_message(cls, name, value, fragment):
    slave = cls(instance_name="bad")
    slave.setup_experiment(0.0)
    vr = slave.vr_of(name)
    {str: slave.set_string, int: slave.set_integer, float: slave.set_real}[type(value)]([vr], [value])
    with pytest.raises(ParameterError):
        slave.exit_initialization_mode()
    errors = [m for m in slave.log_queue if m.status == Fmi2Status.error]
    assert len(errors) == 1 and fragment in errors[0].msg and name in errors[0].msg


@pytest.mark.parametrize("value", [float("inf"), float("-inf"), float("nan")])
def test_a_non_finite_input_discards_the_step_naming_the_variable(value):
    slave = make(Manipulator)
    slave.set_real(names_to_vrs(slave, ("u2",)), [value])
    assert slave.do_step(0.0, H) is False and slave.time == 0.0
    [message] = [m for m in slave.log_queue if m.status != Fmi2Status.ok]
    assert message.status == Fmi2Status.discard and "input 'u2'" in message.msg and "not finite" in message.msg


def test_non_finite_state_refuses_the_step_and_logs_time_variable_value():
    slave = make(Manipulator)
    slave.set_real(names_to_vrs(slave, ("u1",)), [1.7e308])  # finite: the state overflows
    ok = True
    for k in range(10):
        ok = slave.do_step(k * H, H)
        if not ok:
            break
    assert not ok
    [message] = [m for m in slave.log_queue if m.status != Fmi2Status.ok]
    assert message.status == Fmi2Status.discard and message.category == "logStatusDiscard"  # as do_step returns
    assert message.msg.startswith("t=") and ", variable " in message.msg and ", value " in message.msg
    assert "refused (fmi2Discard)" in message.msg


def test_parameters_are_fixed_after_initialization():
    slave = make(Manipulator)
    with pytest.raises(TypeError, match="m1"):
        slave.set_real([slave.vr_of("m1")], [7.0])
    with pytest.raises(TypeError):
        slave.set_real([slave.vr_of("q1")], [0.0])  # an output
    with pytest.raises(TypeError):
        slave.get_real([slave.vr_of("dynamics_form")])
    assert slave.get_string([slave.vr_of("dynamics_form")]) == ["paper"]


def test_external_delay_source_reads_the_delayed_inputs():
    internal = make(Manipulator)
    external = make(Manipulator, delay_source="external")
    delayed = names_to_vrs(external, ("q1_del", "q2_del", "qd1_del", "qd2_del"))
    external.set_real(delayed, [0.3, 0.5, 0.0, 0.0])
    internal.do_step(0.0, H)
    external.do_step(0.0, H)
    assert outputs(internal) == outputs(external)  # history before t = 0 is the initial state
    other = make(Manipulator, delay_source="external")
    other.set_real(delayed, [0.3, 1.2, 0.7, -0.4])   # F depends on q2_del, qd1_del, qd2_del
    other.do_step(0.0, H)
    assert outputs(other) != outputs(external)
    ignored = make(Manipulator)                      # internal mode ignores those inputs
    ignored.set_real(delayed, [0.3, 1.2, 0.7, -0.4])
    ignored.do_step(0.0, H)
    assert outputs(ignored) == outputs(internal)


def _model_description(slave, tmp_path):
    root = slave.to_xml()
    (tmp_path / "modelDescription.xml").write_bytes(ET.tostring(root, encoding="UTF-8", xml_declaration=True))
    return root


@pytest.mark.parametrize("cls", SLAVES)
def test_model_description_validates(cls, tmp_path):
    root = _model_description(cls(instance_name="x"), tmp_path)
    assert validate_fmu(str(tmp_path)) == []
    tags = [child.tag for child in root]
    assert tags.index("UnitDefinitions") == tags.index("CoSimulation") + 1
    structure = [child.tag for child in root.find("ModelStructure")]
    assert structure == ["Outputs", "InitialUnknowns"]


def test_model_description_units_and_dependencies(tmp_path):
    root = _model_description(Manipulator(instance_name="x"), tmp_path)
    units = {u.get("name"): u.find("BaseUnit").attrib for u in root.iter("Unit")}
    assert units["N.m"] == {"kg": "1", "m": "2", "s": "-2"}
    assert units["rad/s"] == {"s": "-1", "rad": "1"}
    variables = {v.get("name"): v for v in root.find("ModelVariables")}
    assert variables["u1"].find("Real").get("unit") == "N.m"
    assert float(variables["tau2_phi"].find("Real").get("start")) == -math.pi / 2
    assert all(u.get("dependencies") == "" for u in root.find("ModelStructure/Outputs"))

    root = _model_description(DeadZone(instance_name="x"), tmp_path)
    index = {v.get("name"): str(i) for i, v in enumerate(root.find("ModelVariables"), start=1)}
    deps = {u.get("index"): u.get("dependencies") for u in root.find("ModelStructure/Outputs")}
    assert deps == {index["u1"]: index["v1"], index["u2"]: index["v2"]}

    root = _model_description(AdaptiveController(instance_name="x"), tmp_path)
    index = {v.get("name"): str(i) for i, v in enumerate(root.find("ModelVariables"), start=1)}
    deps = {u.get("index"): u.get("dependencies") for u in root.find("ModelStructure/Outputs")}
    assert deps[index["v1"]].split() == [index[n] for n in INPUTS]
    assert deps[index["e1"]].split() == [index["q1"], index["yd1"]]
    assert deps[index["W_hat1"]] == ""


def test_a_checked_group_is_checked_again_when_what_is_writable_changes():
    """The loader passes one cached tuple per group and the shell checks each tuple once;
    leaving initialization makes parameters read-only even for a tuple checked before."""
    slave = AdaptiveController(instance_name="groups")
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    group = (slave.vr_of("lambda1"), slave.vr_of("q1"))
    slave._set_real(group, [3.0, 0.25])
    slave.exit_initialization_mode()
    with pytest.raises(TypeError, match="cannot set as Real"):
        slave._set_real(group, [4.0, 0.5])
    inputs = tuple(slave.vr_of(n) for n in INPUTS)
    slave._set_real(inputs, X)
    outputs = tuple(slave._output_vr_list)
    first = slave._get_real(outputs)
    assert slave._get_real(outputs) == first
    slave._set_real(inputs, [x + 0.1 for x in X])
    assert slave._get_real(outputs) != first  # new inputs: the outputs are evaluated again
    with pytest.raises(TypeError, match="cannot get as Real"):
        slave._get_real((outputs[0], 10_000))
    scattered = (outputs[3], outputs[0])  # not contiguous, reversed
    assert slave._get_real(scattered) == [slave._get_real(outputs)[3], slave._get_real(outputs)[0]]
    slave._set_real((inputs[2], inputs[0]), [0.7, 0.9])
    assert slave._store[inputs[0]] == 0.9 and slave._store[inputs[2]] == 0.7


@pytest.mark.parametrize("model", sorted(CATALOG))
def test_every_slave_class_defines_a_method_in_its_own_script(model):
    """pythonfmu's runtime runs a slave script again at each instantiation and releases its
    module namespace once too often; a function the script's class defines keeps it alive. A
    class without one (all its variables declared as constants) crashed the host at its second
    instance (fmu_shell.law.LawSlave)."""
    script = Path(__file__).resolve().parent.parent / CATALOG[model].script
    classes = [node for node in ast.parse(script.read_text(encoding="utf-8")).body
               if isinstance(node, ast.ClassDef) and node.name == model]
    assert len(classes) == 1
    assert any(isinstance(node, ast.FunctionDef) for node in classes[0].body), script
