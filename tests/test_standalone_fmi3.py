"""Standalone FMI 3.0 FMUs (issue 17 item 2): the one FMI layer built for FMI 3.0 from the
same generated C as the FMI 2.0 build.

Each FMI 3.0 build must describe the same variables as its FMI 2.0 build (in FMI 3.0 form,
valid by fmpy's FMI 3.0 validation), run in fmusim, give the FMI 2.0 build's outputs bit for
bit on the same inputs, also across a saved, serialized and restored state, and the paper loop
with the FMI 3.0 controller among FMI 2.0 Python FMUs must write the all-FMI 2.0 rows.
"""

import csv
import math
import random
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback
from fmpy.validation import validate_fmu

from orchestration.hosts.execution import run as cosimulate
from orchestration.scenario.load import load_scenario
from orchestration.standalone.build import STANDALONE_MODELS, build_standalone_fmus
from orchestration.packaging.toolchain import ToolchainError, compiler_for, exported_symbols, linked_libraries
from orchestration.studies.commands import load
from tests.test_fmus import Loaded

pytestmark = pytest.mark.fmu

H = 1e-3
ROOT = Path(__file__).resolve().parent.parent


class Slave:
    """One instance of an FMI 2.0 or FMI 3.0 co-simulation FMU through fmpy, with one API."""

    def __init__(self, path, name="m"):
        self.md = read_model_description(str(path))
        self.v3 = self.md.fmiVersion.startswith("3")
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in self.md.modelVariables if v.causality == "output"]
        self.messages = []
        self.unzipdir = extract(str(path))
        if self.v3:
            self.fmu = FMU3Slave(guid=self.md.instantiationToken, unzipDirectory=self.unzipdir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
            self.fmu.instantiate(loggingOn=True, logMessage=self._log3)
        else:
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
            self.fmu.instantiate(loggingOn=True)

    def _log3(self, env, status, category, message):
        self.messages.append((status, message.decode("utf-8")))

    def initialize(self, **params):
        if self.v3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        for name, value in params.items():
            if isinstance(value, str):
                self.fmu.setString([self.vr[name]], [value])
            else:
                (self.fmu.setFloat64 if self.v3 else self.fmu.setReal)([self.vr[name]], [value])
        self.fmu.exitInitializationMode()
        self.initialized = True
        if self.v3:
            self.fmu.enterStepMode()
        return self

    def set_inputs(self, values):
        vrs = [self.vr[n] for n in self.inputs]
        (self.fmu.setFloat64 if self.v3 else self.fmu.setReal)(vrs, values)

    def read(self):
        vrs = [self.vr[n] for n in self.outputs]
        return list((self.fmu.getFloat64 if self.v3 else self.fmu.getReal)(vrs))

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def save(self):
        return self.fmu.getFMUState() if self.v3 else self.fmu.getFMUstate()

    def restore(self, state):
        (self.fmu.setFMUState if self.v3 else self.fmu.setFMUstate)(state)

    def serialize(self, state):
        return self.fmu.serializeFMUState(state) if self.v3 else self.fmu.serializeFMUstate(state)

    def deserialize(self, blob):
        return self.fmu.deserializeFMUState(blob) if self.v3 else self.fmu.deSerializeFMUstate(blob)

    initialized = False

    def free(self):
        if self.initialized:  # fmi*Terminate is legal in step mode only
            self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


def _drive(slaves, rng, steps, k0=0, scale=3.0):
    traces = [[] for _ in slaves]
    for k in range(k0, k0 + steps):
        u = [rng.uniform(-scale, scale) for _ in slaves[0].inputs]
        for s, trace in zip(slaves, traces):
            if u:
                s.set_inputs(u)
            trace.append(s.read())
            s.step(k * H, H)
    return traces


CASES = [
    ("Reference", {"A1": 0.7, "omega2": 2.5}),
    ("AdaptiveController", {}),
    ("AdaptiveController", {"c_rho1": 0.0, "lambda2": 2.5}),
    ("PDController", {"Kp1": 30.0}),
    ("DeadZone", {"b1l": -0.3}),
    ("Manipulator", {}),
    ("Manipulator", {"delay_source": "external", "dynamics_form": "physical"}),
    ("TransportDelay", {"max_delay1": 0.5}),
]


@pytest.mark.parametrize("name, params", CASES, ids=[f"{n}-{i}" for i, (n, _) in enumerate(CASES)])
def test_the_fmi3_build_gives_the_fmi2_build_numbers_bit_for_bit_also_across_a_restored_state(
        standalone_fmus, fmi3_fmus, name, params):
    rng = random.Random(len(name))
    two, three = (Slave(standalone_fmus[name]).initialize(**params), Slave(fmi3_fmus[name]).initialize(**params))
    try:
        assert three.inputs == two.inputs and three.outputs == two.outputs
        scale = 0.5 if name == "Manipulator" else 3.0
        first = _drive([two, three], rng, 400, scale=scale)
        assert first[1] == first[0]
        states = [two.save(), three.save()]
        blob = three.serialize(states[1])
        saved = rng.getstate()
        ahead = _drive([two, three], rng, 200, k0=400, scale=scale)
        assert ahead[1] == ahead[0]
        rng.setstate(saved)
        three.restore(three.deserialize(blob))
        two.restore(states[0])
        again = _drive([two, three], rng, 200, k0=400, scale=scale)
        assert again == ahead
    finally:
        two.free()
        three.free()


def _variables(md):
    """The variables, FMI 3.0 value references as FMI 2.0 ones (``time`` is 0, the rest moved up by 1)."""
    shift = 1 if md.fmiVersion.startswith("3") else 0
    return [(v.name, v.valueReference - shift, v.type.replace("Real", "Float64").replace("Integer", "Int32"), v.causality,
             v.variability, v.initial, v.start, v.unit, v.description)
            for v in md.modelVariables if v.causality != "independent"]


def _structure(md):
    return ([(u.variable.name, sorted(d.name for d in (u.dependencies or []))) for u in md.outputs],
            [u.variable.name for u in md.initialUnknowns])


@pytest.mark.parametrize("name", STANDALONE_MODELS)
def test_an_fmi3_build_describes_the_fmi2_variables_in_fmi3_form(standalone_fmus, fmi3_fmus, name, tmp_path):
    path = fmi3_fmus[name]
    md3 = read_model_description(str(path), validate=True, validate_variable_names=True,
                                 validate_model_structure=True)  # fmpy's FMI 3.0 schema and rules
    assert validate_fmu(str(path)) == []
    md2 = read_model_description(str(standalone_fmus[name]))
    assert md3.fmiVersion == "3.0" and md3.guid == md2.guid
    assert _variables(md3) == _variables(md2)
    assert _structure(md3) == _structure(md2)
    (time,) = [v for v in md3.modelVariables if v.causality == "independent"]
    assert time.name == "time" and time.valueReference == 0  # as in the Reference FMUs (OMSimulator needs it)
    cs = md3.coSimulation
    assert cs.modelIdentifier == name and not cs.needsExecutionTool and cs.canGetAndSetFMUstate
    assert cs.canSerializeFMUstate and not cs.hasEventMode and not cs.mightReturnEarlyFromDoStep
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        build = z.read("sources/buildDescription.xml").decode()
        z.extractall(tmp_path)
    assert f"binaries/x86_64-linux/{name}.so" in names and not any(n.startswith("binaries/linux64") for n in names)
    assert {"sources/model.c", "sources/fmi3_layer.c", "sources/adcosim_runtime.c", "sources/fmi3Functions.h"} <= names
    units = re.findall(r'<SourceFile name="([^"]+)"', build)
    assert sorted(units) == sorted(n[len("sources/"):] for n in names if n.startswith("sources/") and n.endswith(".c"))
    assert not any(n.endswith(".adcosim-files") for n in names)  # nothing of adcosim's bookkeeping
    library = tmp_path / "binaries" / "x86_64-linux" / f"{name}.so"
    if shutil.which("readelf"):
        exported = exported_symbols(library, "linux64")
        assert exported and all(s.startswith("fmi3") for s in exported) and "fmi3DoStep" in exported
        assert set(linked_libraries(library, "linux64")) <= {"libc.so.6", "libm.so.6"}


def _fmusim(hosts, fmu, out, *extra, stop=1.0):
    proc = subprocess.run([str(hosts / "fmusim"), "--interface-type", "cs", "--stop-time", str(stop),
                           "--output-interval", str(H), "--output-file", str(out), *map(str, extra), str(fmu)],
                          capture_output=True, text=True, timeout=120)
    return proc, (out.read_text() if out.is_file() else "")


def _inputs(slave, path, stop):
    with open(path, "w", newline="") as stream:
        w = csv.writer(stream)
        w.writerow(["time", *slave.inputs])
        for k in range(int(round(stop / H)) + 1):
            w.writerow([repr(k * H), *(repr(0.3 * math.sin(0.7 * k * H + j)) for j in range(len(slave.inputs)))])
    return path


@pytest.mark.external
@pytest.mark.parametrize("name", STANDALONE_MODELS)
def test_fmusim_runs_each_fmi3_build_as_the_fmi2_build(fmi_hosts, standalone_fmus, fmi3_fmus, name, tmp_path):
    """fmusim (FMI 3.0 CS) runs the FMI 3.0 build on given inputs and writes the rows it
    writes for the FMI 2.0 build of the same model."""
    probe = Slave(fmi3_fmus[name])
    extra = ("--input-file", _inputs(probe, tmp_path / "in.csv", 1.0)) if probe.inputs else ()
    probe.free()
    run3, rows3 = _fmusim(fmi_hosts, fmi3_fmus[name], tmp_path / "three.csv", *extra)
    run2, rows2 = _fmusim(fmi_hosts, standalone_fmus[name], tmp_path / "two.csv", *extra)
    assert run3.returncode == 0, run3.stderr + run3.stdout
    assert run2.returncode == 0, run2.stderr + run2.stdout
    assert len(rows3.splitlines()) == 1002 and rows3 == rows2


@pytest.mark.external
def test_fmusim_saves_and_restores_the_whole_fmi3_state(fmi_hosts, fmi3_fmus, tmp_path):
    """fmusim's serialized FMU state file (FMI 3.0): a run to 0.5 s saved and continued to
    1 s writes the rows of one run to 1 s (the plant's delay history is in the state); fmusim
    0.0.39 frees the state by value, which the layer recognizes. An instance asking for event
    mode is refused with the reason through the logger."""
    fmu = fmi3_fmus["Manipulator"]
    inputs = ("--input-file", _inputs(Slave(fmu), tmp_path / "in.csv", 1.0))
    whole = _fmusim(fmi_hosts, fmu, tmp_path / "whole.csv", *inputs)[1].splitlines()
    first = _fmusim(fmi_hosts, fmu, tmp_path / "a.csv", *inputs, "--final-fmu-state-file", tmp_path / "s.bin",
                    stop=0.5)
    assert first[0].returncode == 0, first[0].stderr
    second = _fmusim(fmi_hosts, fmu, tmp_path / "b.csv", *inputs, "--start-time", 0.5, "--initial-fmu-state-file",
                     tmp_path / "s.bin")
    assert second[0].returncode == 0, second[0].stderr
    values = [row.split(",", 1)[1] for row in second[1].splitlines()[1:]]  # fmusim's time is start + k h
    assert len(whole) == 1002 and values == [row.split(",", 1)[1] for row in whole[501:]]
    refused, _ = _fmusim(fmi_hosts, fmu, tmp_path / "c.csv", "--event-mode-used")
    assert refused.returncode != 0 and "event mode is not supported" in refused.stdout + refused.stderr
    blob = (tmp_path / "s.bin").read_bytes()  # damaged or cut: refused with the reason, fmusim unharmed
    for label, bad in (("cut", blob[:len(blob) // 3]), ("flipped", blob[:200] + bytes([blob[200] ^ 1]) + blob[201:])):
        (tmp_path / f"{label}.bin").write_bytes(bad)
        run, _ = _fmusim(fmi_hosts, fmu, tmp_path / f"{label}.csv", *inputs, "--start-time", 0.5,
                         "--initial-fmu-state-file", tmp_path / f"{label}.bin", "--log-fmi-calls")
        said = run.stdout + run.stderr
        assert run.returncode >= 0 and "not an FMU state of Manipulator" in said, said[-2000:]  # no signal
        assert "fmi3FreeInstance() -> OK" in said


def test_the_paper_loop_with_the_fmi3_controller_gives_the_all_fmi2_numbers(fmu_dir, fmi3_fmus, tmp_path):
    """``paper`` over 20 s with the standalone FMI 3.0 AdaptiveController and the Python FMI 2.0
    Reference and Manipulator (a mixed scenario in adcosim's master): the all-FMI 2.0 rows,
    bit for bit."""
    text = (ROOT / "orchestration" / "scenario" / "builtin" / "paper.toml").read_text()
    assert text.count('fmu = "AdaptiveController"') == 1
    mixed = tmp_path / "paper3.toml"
    mixed.write_text(text.replace('fmu = "AdaptiveController"', f'fmu = "{fmi3_fmus["AdaptiveController"]}"'))
    ours = cosimulate(load_scenario(mixed, fmus=str(fmu_dir)))
    theirs = cosimulate(load("paper", fmu_dir=str(fmu_dir)))
    assert ours.time[-1] == theirs.time[-1] == 20.0 and len(ours.time) == 20001
    assert ours.names == theirs.names
    assert ours.time.tolist() == theirs.time.tolist() and ours.values.tolist() == theirs.values.tolist()


def _cli(*args):
    return subprocess.run(["python", "-m", "orchestration", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)


@pytest.mark.parametrize("args, fragment", [
    (("--fmi", "3"), "--fmi: [3] needs --standalone"),
    (("--standalone", "--fmi", "4"), "allowed: 2 (FMI 2.0) or 3 (FMI 3.0)"),
])
def test_a_bad_fmi_version_is_one_line_exit_2_and_writes_nothing(tmp_path, args, fragment):
    out = tmp_path / "out"
    proc = _cli("build", "--out", str(out), *args)
    assert proc.returncode == 2 and fragment in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr and not out.exists()


def test_win64_builds_an_x86_64_windows_dll_exporting_only_fmi3(tmp_path):
    """``--platform linux64,win64 --fmi 3``: ``binaries/x86_64-windows/<id>.dll`` (MinGW-w64)
    beside the Linux library, exporting the FMI 3.0 functions and none of the internal fmi2 ones."""
    try:
        compiler_for("win64")
    except ToolchainError as exc:
        pytest.skip(f"win64 needs MinGW-w64: {exc}")
    path = build_standalone_fmus(tmp_path, names=["DeadZone"], platforms=("linux64", "win64"),
                                 fmi_version="3.0")["DeadZone"]
    with zipfile.ZipFile(path) as z:
        assert {"binaries/x86_64-linux/DeadZone.so", "binaries/x86_64-windows/DeadZone.dll"} <= set(z.namelist())
        z.extractall(tmp_path / "fmu")
    if shutil.which("x86_64-w64-mingw32-objdump"):
        exported = exported_symbols(tmp_path / "fmu" / "binaries" / "x86_64-windows" / "DeadZone.dll", "win64")
        assert "fmi3InstantiateCoSimulation" in exported and all(s.startswith("fmi3") for s in exported)


@pytest.mark.parametrize("name, params", [
    ("AdaptiveController", {"beta1": -1.0}),
    ("Manipulator", {"tau1_b": 0.5}),
    ("DeadZone", {"b2r": -1.0}),
    ("Manipulator", {"dynamics_form": "other"}),
])
def test_a_refused_parameter_reaches_the_fmi3_logger_with_the_fmi2_message(standalone_fmus, fmi3_fmus, name, params):
    """The layer's messages reach the FMI 3.0 host's ``logMessage``, with the FMI 2.0 build's
    status and text (the parameter checks of the Python core; a String fixed by the build)."""
    two = Loaded(standalone_fmus[name], "check")
    three = Slave(fmi3_fmus[name], "check")
    try:
        two.fmu.setupExperiment(startTime=0.0)
        two.fmu.enterInitializationMode()
        two.set(**params)
        with pytest.raises(Exception):
            two.fmu.exitInitializationMode()
        with pytest.raises(Exception):
            three.initialize(**params)
        assert two.messages and three.messages == two.messages
        assert all(status == 3 for status, _ in three.messages)  # fmi3Error
    finally:
        two.free()
        three.fmu.freeInstance()
        shutil.rmtree(three.unzipdir, ignore_errors=True)


@pytest.mark.external
def test_omsimulator_runs_the_fmi3_plant_as_the_fmi2_build(omsimulator, standalone_fmus, fmi3_fmus, tmp_path):
    """OMSimulator's command line loads the FMI 3.0 build and writes the rows it writes for
    the FMI 2.0 build (1 s, its default inputs; it also records the FMU's ``time``)."""
    rows = {}
    for label, fmu in (("three", fmi3_fmus["Manipulator"]), ("two", standalone_fmus["Manipulator"])):
        out = tmp_path / f"{label}.csv"
        proc = subprocess.run([str(omsimulator[0]), str(fmu), "--stopTime=1", "--stepSize=0.001",
                               f"--resultFile={out}"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
        said = proc.stdout + proc.stderr
        assert proc.returncode == 0 and "error:" not in said, said[-3000:]
        rows[label] = out.read_text().splitlines()
    header = rows["three"][0].split(",")
    assert header[:2] == ['"time"', '"time"']  # the master's time, then the FMU's independent variable
    three = [", ".join(row.split(", ")[:1] + row.split(", ")[2:]) for row in rows["three"][1:]]
    assert len(three) > 1000 and three == rows["two"][1:]


@pytest.mark.external
@pytest.mark.parametrize("name", [n for n in STANDALONE_MODELS if n != "Manipulator"])
def test_omsimulator_loads_every_fmi3_build_and_writes_the_fmi2_rows(omsimulator, standalone_fmus, fmi3_fmus, name,
                                                                     tmp_path):
    """OMSimulator 3.0 refused every FMI 3.0 build whose outputs depended on value reference 0
    ("bad dependency on variable with index 0"): time is 0 now, as in the Reference FMUs."""
    rows = {}
    for label, fmu in (("three", fmi3_fmus[name]), ("two", standalone_fmus[name])):
        out = tmp_path / f"{label}.csv"
        proc = subprocess.run([str(omsimulator[0]), str(fmu), "--stopTime=0.05", "--stepSize=0.001",
                               f"--resultFile={out}"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
        said = proc.stdout + proc.stderr
        assert proc.returncode == 0 and "error:" not in said and "warning:" not in said, said[-3000:]
        rows[label] = out.read_text().splitlines()
    three = [", ".join(row.split(", ")[:1] + row.split(", ")[2:]) for row in rows["three"][1:]]
    assert len(three) > 40 and three == rows["two"][1:]


def test_a_shaped_controller_in_fmi3_gives_its_fmi2_build_numbers(tmp_path):
    """``build --standalone --fmi 3 --controller adaptive --channels 1 --order 2``: the shaped
    FMU in FMI 3.0 gives the FMI 2.0 build's outputs bit for bit, also across a restored state."""
    from orchestration.build.shapes import ShapeSpec, build_standalone_shaped

    try:
        compiler_for("linux64")
    except ToolchainError as exc:
        pytest.skip(f"standalone FMUs need a C compiler: {exc}")
    spec = ShapeSpec("adaptive", 1, 2, ()).validate()
    paths = [build_standalone_shaped(spec, tmp_path / v, fmi_version=v) for v in ("2.0", "3.0")]
    assert read_model_description(str(paths[1]), validate=True).fmiVersion == "3.0"
    two, three = (Slave(p).initialize() for p in paths)
    rng = random.Random(3)
    try:
        first = _drive([two, three], rng, 300)
        assert first[1] == first[0]
        states = [two.save(), three.deserialize(three.serialize(three.save()))]
        saved = rng.getstate()
        ahead = _drive([two, three], rng, 100, k0=300)
        assert ahead[1] == ahead[0]
        rng.setstate(saved)
        two.restore(states[0])
        three.restore(states[1])
        assert _drive([two, three], rng, 100, k0=300) == ahead
    finally:
        two.free()
        three.free()
