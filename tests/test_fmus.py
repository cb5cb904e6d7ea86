"""Tier 3 (FMU layer): the built FMUs, loaded through fmpy's C interface.

Checks what only the built artefact can show: the model description validates, the zip
carries its own sources, the FMI state functions reproduce a run bit for bit, instances are
independent, unloading and reloading works, and errors arrive as FMI statuses with a logged
message (pythonfmu 0.7: a Python exception gives fmi2Fatal, a refused step fmi2Discard;
messages reach the logger callback only with ``loggingOn``).
"""

import gc
import json
import math
import shutil
import re
import zipfile

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy import calloc, free
from fmpy.validation import validate_fmu

from orchestration.build import FMU_SCRIPTS, build_fmus
from orchestration.cosim.pythonfmu_runtime import release_pythonfmu_runtime
from plant_fmu.adcosim_manipulator import Manipulator

pytestmark = pytest.mark.fmu

H = 1e-3
ALL = sorted(FMU_SCRIPTS)


class Loaded:
    """One FMU instance through fmpy, with a logger callback that keeps the messages."""

    def __init__(self, path, instance_name, unzipdir=None, logging_on=True):
        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.messages = []
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._own_unzipdir = unzipdir is None  # extracted here: removed by free()
        self.unzipdir = unzipdir or extract(str(path))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)

    def _log(self, env, name, status, category, message):
        self.messages.append((status, message.decode("utf-8")))

    def set(self, **values):
        for name, value in values.items():
            vr = [self.vr[name]]
            {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
             "String": self.fmu.setString}[self.types[name]](vr, [value])

    def initialize(self, start=0.0, **params):
        self.fmu.setupExperiment(startTime=start)
        self.fmu.enterInitializationMode()
        self.set(**params)
        self.fmu.exitInitializationMode()
        return self

    def read(self):
        return self.fmu.getReal([self.vr[n] for n in self.outputs])

    def drive(self, k):
        if self.inputs:
            self.fmu.setReal([self.vr[n] for n in self.inputs],
                             [0.1 * math.sin(0.01 * k + j) + (0.5 if j == 0 else 0.0) for j in range(len(self.inputs))])

    def run(self, k0, n):
        trace = []
        for k in range(k0, k0 + n):
            self.drive(k)
            trace.append(self.read())
            self.fmu.doStep(k * H, H)
        trace.append(self.read())
        return trace

    def free(self):
        release_pythonfmu_runtime(self.fmu.dll)  # while loaded: fmpy's freeInstance unloads
        self.fmu.freeInstance()
        if self._own_unzipdir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)

    def close(self):
        self.fmu.terminate()
        self.free()


def live_slaves(instance_name):
    """Python slave objects alive in this process with that instance name."""
    gc.collect()
    return [o for o in gc.get_objects()
            if getattr(type(o), "__name__", "") in FMU_SCRIPTS and getattr(o, "instance_name", None) == instance_name]


def test_all_fmus_built_and_valid(built_fmus):
    assert sorted(built_fmus) == ALL
    for name, path in built_fmus.items():
        assert path.name == f"{name}.fmu"
        assert validate_fmu(str(path)) == [], name
        md = read_model_description(str(path))
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        assert md.coSimulation.canHandleVariableCommunicationStepSize == (name not in ("Manipulator", "TransportDelay"))


def test_fmus_carry_their_sources(built_fmus):
    for name, path in built_fmus.items():
        files = zipfile.ZipFile(path).namelist()
        info = json.loads(zipfile.ZipFile(path).read("resources/adcosim-host.json"))  # hermetic layout
        assert f"resources/{FMU_SCRIPTS[name].stem}_{info['fingerprint']}.py" in files
        package = f"resources/{info['package']}"
        assert f"{package}/fmu_src/plant.py" in files and f"{package}/fmu_shell/slave.py" in files
        assert not [f for f in files if "__pycache__" in f]


def _description_without_ids(path):
    text = zipfile.ZipFile(path).read("modelDescription.xml").decode("utf-8")
    return re.sub(r' (guid|generationDateAndTime)="[^"]*"', "", text)


def test_build_is_deterministic_and_atomic(built_fmus, tmp_path):
    again = build_fmus(tmp_path, ["Manipulator", "NeuralController"])
    for name, path in again.items():
        assert _description_without_ids(path) == _description_without_ids(built_fmus[name])
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != ".adcosim-files") == ["Manipulator.fmu", "NeuralController.fmu"]


@pytest.mark.parametrize("name", ALL)
def test_state_save_restore_and_serialize_reproduce_the_run(built_fmus, name):
    a = Loaded(built_fmus[name], "a").initialize()
    a.run(0, 400)
    state = a.fmu.getFMUstate()
    data = a.fmu.serializeFMUstate(state)
    reference = a.run(400, 200)
    a.fmu.setFMUstate(state)
    assert a.run(400, 200) == reference
    a.fmu.setFMUstate(state)  # the same state again: nothing of it was consumed or aliased
    assert a.run(400, 200) == reference
    a.fmu.freeFMUstate(state)

    b = Loaded(built_fmus[name], "b", unzipdir=a.unzipdir).initialize()
    restored = b.fmu.deSerializeFMUstate(data)
    b.fmu.setFMUstate(restored)
    b.fmu.freeFMUstate(restored)
    assert b.run(400, 200) == reference
    a.close()
    b.close()


def test_fmu_runs_the_same_numbers_as_the_slave_in_process(built_fmus):
    fmu = Loaded(built_fmus["Manipulator"], "fmu").initialize()
    slave = Manipulator(instance_name="in-process")
    slave.setup_experiment(0.0)
    slave.exit_initialization_mode()
    u = [slave.vr_of("u1"), slave.vr_of("u2")]
    for k in range(500):
        fmu.fmu.setReal(u, [1.0, -0.5 + 1e-3 * k])
        slave.set_real(u, [1.0, -0.5 + 1e-3 * k])
        fmu.fmu.doStep(k * H, H)
        slave.do_step(k * H, H)
    assert fmu.read() == slave.get_real(slave._output_vr_list)
    fmu.close()


def test_two_instances_do_not_share_state(built_fmus):
    path = built_fmus["Manipulator"]
    a = Loaded(path, "one").initialize()
    b = Loaded(path, "two", unzipdir=a.unzipdir).initialize(q1_0=-0.3)
    solo = Loaded(path, "solo", unzipdir=a.unzipdir).initialize()
    for k in range(300):
        a.fmu.setReal([a.vr["u1"]], [2.0])
        b.fmu.setReal([b.vr["u1"]], [-2.0])
        solo.fmu.setReal([solo.vr["u1"]], [2.0])
        for x in (a, b, solo):
            x.fmu.doStep(k * H, H)
    assert a.read() == solo.read()
    assert b.read() != a.read()
    for x in (a, b, solo):
        x.close()


def test_loading_again_after_freeing_works(built_fmus):
    path = built_fmus["AdaptiveController"]
    first = Loaded(path, "first").initialize()
    trace = first.run(0, 50)
    first.close()
    second = Loaded(path, "second").initialize()
    assert second.run(0, 50) == trace
    second.close()
    assert live_slaves("first") == [] and live_slaves("second") == []


@pytest.mark.parametrize("name, param, value, fragment", [
    ("Manipulator", "m1", -1.0, "parameter 'm1' = -1.0 is out of range: allowed m1 > 0"),
    ("DeadZone", "g1l", "sin(", "g1l"),
    ("NeuralController", "n_hidden", 0, "n_hidden"),
])
def test_bad_parameter_gives_an_error_status_and_a_logged_message(built_fmus, name, param, value, fragment):
    bad = Loaded(built_fmus[name], "bad")
    bad.fmu.setupExperiment(startTime=0.0)
    bad.fmu.enterInitializationMode()
    bad.set(**{param: value})
    with pytest.raises(FMICallException) as info:
        bad.fmu.exitInitializationMode()
    assert info.value.status >= 3
    errors = [m for s, m in bad.messages if s == 3]
    assert len(errors) == 1 and fragment in errors[0] and param in errors[0]
    # the runtime dropped its references on the exception; the shell compensated, so the
    # instance is still alive now and freed exactly once below (no crash, no leak)
    assert len(live_slaves("bad")) == 1
    bad.free()
    assert live_slaves("bad") == []


def test_non_finite_state_gives_a_discard_status_and_logs_it_as_one(built_fmus):
    plant = Loaded(built_fmus["Manipulator"], "nan").initialize()
    plant.fmu.setReal([plant.vr["u1"]], [1.7e308])  # finite: the state overflows
    with pytest.raises(FMICallException) as info:
        plant.fmu.doStep(0.0, H)
    assert info.value.status == 2  # fmi2Discard: pythonfmu 0.7 maps a refused step to Discard
    [message] = [m for s, m in plant.messages if s == 2]  # logged with the status it returns
    assert message.startswith("t=") and ", variable " in message and ", value " in message
    plant.close()


def test_error_while_reading_outputs_is_fatal_with_a_message_and_frees_cleanly(built_fmus):
    dz = Loaded(built_fmus["DeadZone"], "dz").initialize(g1r="(v - 0.5) / (v - 1)")
    dz.fmu.setReal([dz.vr["v1"]], [1.0])
    with pytest.raises(FMICallException) as info:
        dz.fmu.getReal([dz.vr["u1"]])
    assert info.value.status == 4
    assert any("ZeroDivisionError" in m for s, m in dz.messages if s == 3)
    dz.free()
    assert live_slaves("dz") == []


def test_messages_need_logging_on(built_fmus):
    quiet = Loaded(built_fmus["PDController"], "quiet", logging_on=False)
    quiet.fmu.setupExperiment(startTime=0.0)
    quiet.fmu.enterInitializationMode()
    quiet.set(Kp1=-1.0)
    with pytest.raises(FMICallException):
        quiet.fmu.exitInitializationMode()
    assert quiet.messages == []
    quiet.free()


def test_start_values_are_a_new_dict_each_call(built_fmus):
    """start_values reads a model description once; what a caller changes in the dict it got
    (core_parameters puts the scenario's values in it) is not seen by the next caller."""
    from orchestration.cosim.model_description import model_description, start_values

    md = model_description(built_fmus["Manipulator"])
    first = start_values(md)
    assert first["m2"] == 3.0 and start_values(md) == first and start_values(md) is not first
    first["m2"] = 99.0
    assert start_values(md)["m2"] == 3.0
