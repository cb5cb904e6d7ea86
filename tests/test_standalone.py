"""Standalone FMUs (issue 16): C generated from the Python models, against the Python FMUs.

The Python core is the reference. Each standalone FMU is driven through fmpy beside its
pythonfmu FMU on the same inputs and must give the same outputs bit for bit, also after
saving, serializing and restoring its state; the paper loop with every standalone FMU must
write the same ``results.csv``. These are the tests that fail the moment the generator (the
tracer, the C it writes, the FMI layer) and the Python core disagree: change an operation of
the core and the C follows it, break the generator and these go red.
"""

import csv
import json
import random
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from orchestration.cosim.pythonfmu_runtime import release_pythonfmu_runtime
from orchestration.hosts.execution import run as cosimulate
from orchestration.standalone.build import (
    STANDALONE_MODELS, FmuSource, build_kind, build_standalone_fmus, resolve_standalone_variant)
from orchestration.studies.commands import load
from tests.test_fmus import Loaded

pytestmark = pytest.mark.fmu

H = 1e-3


def _pair(built_fmus, standalone_fmus, name, **params):
    py = Loaded(built_fmus[name], "python").initialize(**params)
    c = Loaded(standalone_fmus[name], "standalone").initialize(**params)
    return py, c


def _drive(fmus, rng, steps, h=H, k0=0, scale=3.0):
    """Random inputs each step; the outputs of every FMU at every point."""
    traces = [[] for _ in fmus]
    for k in range(k0, k0 + steps):
        u = [rng.uniform(-scale, scale) for _ in fmus[0].inputs]
        for f, trace in zip(fmus, traces):
            if u:
                f.fmu.setReal([f.vr[n] for n in f.inputs], u)
            trace.append(f.read())
            f.fmu.doStep(k * h, h)
    return traces


CASES = [
    ("Reference", {}),
    ("Reference", {"A1": 0.7, "omega2": 2.5, "phi1": 0.3, "offset2": -0.2}),
    ("AdaptiveController", {}),
    ("AdaptiveController", {"c_rho1": 0.0, "lambda2": 2.5, "gamma2": 0.0, "beta2": 0.25}),
    ("PDController", {"Kp1": 30.0, "Kd2": 4.0}),
    ("DeadZone", {"b1l": -0.3, "k2r": 0.7}),
    ("Manipulator", {}),
    ("Manipulator", {"dynamics_form": "physical", "max_step": 2.5e-4, "tau2_b": 0.1}),
    ("Manipulator", {"delay_source": "external", "m2": 2.0}),
    ("Manipulator", {"delay_source": "external", "dynamics_form": "physical"}),
]


@pytest.mark.parametrize("name, params", CASES, ids=[f"{n}-{i}" for i, (n, _) in enumerate(CASES)])
def test_same_outputs_as_the_python_fmu_bit_for_bit_also_across_a_restored_state(
        built_fmus, standalone_fmus, name, params):
    rng = random.Random(hash(name) % 1000)
    py, c = _pair(built_fmus, standalone_fmus, name, **params)
    try:
        scale = 0.5 if name == "Manipulator" else 3.0
        first = _drive([py, c], rng, 700, scale=scale)
        assert first[1] == first[0]
        states = [f.fmu.getFMUstate() for f in (py, c)]
        blob = c.fmu.serializeFMUstate(states[1])
        state = random.getstate(), rng.getstate()
        ahead = _drive([py, c], rng, 300, k0=700, scale=scale)
        assert ahead[1] == ahead[0]
        rng.setstate(state[1])
        restored = c.fmu.deSerializeFMUstate(blob)
        c.fmu.setFMUstate(restored)
        py.fmu.setFMUstate(states[0])
        again = _drive([py, c], rng, 300, k0=700, scale=scale)
        assert again[1] == ahead[1] and again[0] == ahead[0]
        for f, s in zip((py, c), states):
            f.fmu.freeFMUstate(s)
        c.fmu.freeFMUstate(restored)
    finally:
        py.free()
        c.free()


@pytest.mark.parametrize("name", ["AdaptiveController", "PDController", "Reference"])
def test_a_step_after_new_inputs_does_not_take_the_libm_results_of_the_outputs_read_before(
        built_fmus, standalone_fmus, name):
    """The C step takes a libm result (the law's sin(q2)...) from the outputs computed at its
    point only for the same arguments: with inputs set after the outputs were read (zeros of
    the other sign among them) the step computes anew, as the Python FMU does."""
    rng = random.Random(7)
    py, c = _pair(built_fmus, standalone_fmus, name)
    try:
        for k in range(400):
            read_at, stepped_with = ([rng.uniform(-3.0, 3.0) for _ in py.inputs] for _ in range(2))
            if k % 50 == 1:  # the signed zeros of the values the outputs were read at
                read_at, stepped_with = [0.0] * len(read_at), [-0.0] * len(read_at)
            for f in (py, c):
                if read_at:
                    f.fmu.setReal([f.vr[n] for n in f.inputs], read_at)
            assert c.read() == py.read()  # the outputs at the step's point, for read_at
            for f in (py, c):
                if stepped_with:
                    f.fmu.setReal([f.vr[n] for n in f.inputs], stepped_with)  # not read: the step reads them
                f.fmu.doStep(k * H, H)
        assert c.read() == py.read()
    finally:
        py.free()
        c.free()


def test_the_transport_delay_built_with_its_expressions_gives_the_python_numbers(built_fmus, tmp_path):
    """The ``TransportDelay`` with ``tau_i`` and ``initial_i`` compiled in (the build with
    these Strings, as ``run --standalone`` makes for such a component): the Python FMU's
    delayed values bit for bit, also across a serialized and restored state."""
    strings = {"tau1": "0.2*(1.1 + sin(t))", "tau2": "1 - 0.5*cos(t)", "tau3": "0", "tau4": "0.0105",
               "initial1": "0.25"}
    path = resolve_standalone_variant("TransportDelay", strings, tmp_path)
    assert path.parent.parent.name == "variants" and build_kind(path) == "standalone"
    params = dict(strings, max_delay1=0.42, max_delay2=1.5, max_delay4=0.02)
    py = Loaded(built_fmus["TransportDelay"], "python").initialize(**params)
    c = Loaded(path, "standalone").initialize(**params)
    rng = random.Random(5)
    try:
        first = _drive([py, c], rng, 1200, scale=1.0)
        assert first[1] == first[0]
        states = [f.fmu.getFMUstate() for f in (py, c)]
        restored = c.fmu.deSerializeFMUstate(c.fmu.serializeFMUstate(states[1]))
        saved = rng.getstate()
        ahead = _drive([py, c], rng, 300, k0=1200, scale=1.0)
        assert ahead[1] == ahead[0]
        rng.setstate(saved)
        c.fmu.setFMUstate(restored)
        py.fmu.setFMUstate(states[0])
        assert _drive([py, c], rng, 300, k0=1200, scale=1.0) == ahead
    finally:
        py.free()
        c.free()


def test_states_before_and_after_the_build_of_one_instance_have_their_own_lengths(standalone_fmus):
    """A state taken before initialization (no delay buffers yet) and one after steps (buffers
    filled) of one instance: each is as long as its fields (the runtime counts a state's fixed
    part once per instance) and the later one, restored from its bytes, steps as the original."""
    c = Loaded(standalone_fmus["TransportDelay"], "standalone")
    try:
        early = c.fmu.serializeFMUstate(c.fmu.getFMUstate())
        c.initialize(max_delay1=0.5)
        rng = random.Random(3)
        _drive([c], rng, 200, scale=1.0)
        blob = c.fmu.serializeFMUstate(c.fmu.getFMUstate())
        assert len(blob) > len(early) + 8 * 400  # the 1 ms buffer of 0.5 s is in it
        saved = rng.getstate()
        ahead = _drive([c], rng, 50, k0=200, scale=1.0)
        rng.setstate(saved)
        c.fmu.setFMUstate(c.fmu.deSerializeFMUstate(blob))
        assert _drive([c], rng, 50, k0=200, scale=1.0) == ahead
        c.fmu.setFMUstate(c.fmu.deSerializeFMUstate(early))  # back before initialization
        assert c.fmu.serializeFMUstate(c.fmu.getFMUstate()) == early
    finally:
        c.free()


@pytest.mark.parametrize("params", [{}, {"max_step": 2.5e-4}, {"delay_source": "external"}])
def test_a_final_step_off_the_plant_grid_is_the_same_and_ends_the_run(built_fmus, standalone_fmus, params):
    """A step that is not a multiple of the internal step is whole internal steps and then one
    RK4 step of the rest (a master that sums ``t += H`` ends with about 1e-13 s): the same
    state in both builds; a step after it is refused by both."""
    fmus = [Loaded(p, "tail").initialize(**params) for p in (built_fmus["Manipulator"], standalone_fmus["Manipulator"])]
    try:
        rng = random.Random(7)
        _drive(fmus, rng, 50, scale=0.5)
        for last in (1.0900000000000002e-13, 7.3e-4):
            states = [f.fmu.getFMUstate() for f in fmus]
            for f in fmus:
                f.fmu.doStep(50 * H, last)
            assert fmus[0].read() == fmus[1].read()
            for f in fmus:
                with pytest.raises(FMICallException):
                    f.fmu.doStep(50 * H + last, H)
            for f, state in zip(fmus, states):
                f.fmu.setFMUstate(state)
                f.fmu.freeFMUstate(state)
    finally:
        for f in fmus:
            f.free()


def _variables(path):
    md = read_model_description(str(path))
    return [(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial, v.start, v.unit,
             v.description.split(" [standalone build:")[0] if v.description else v.description)
            for v in md.modelVariables], md


@pytest.mark.parametrize("name", STANDALONE_MODELS)
def test_a_drop_in_replacement_with_its_sources_and_no_python(built_fmus, standalone_fmus, name):
    path = standalone_fmus[name]
    assert validate_fmu(str(path)) == []
    ours, md = _variables(path)
    theirs, py = _variables(built_fmus[name])
    assert ours == theirs
    assert md.coSimulation.modelIdentifier == py.coSimulation.modelIdentifier == name
    assert [(u.variable.name, [d.name for d in u.dependencies or []]) for u in md.outputs] == \
        [(u.variable.name, [d.name for d in u.dependencies or []]) for u in py.outputs]
    assert not md.coSimulation.needsExecutionTool
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        xml = z.read("modelDescription.xml").decode()
    sources = sorted(n[len("sources/"):] for n in names if n.startswith("sources/") and n.endswith(".c"))
    assert sources == sorted(re.findall(r'<File name="([^"]+)"', xml)) and "adcosim_runtime.c" in sources
    for header in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h", "adcosim_config.h"):
        assert f"sources/{header}" in names
    assert f"binaries/linux64/{name}.so" in names and not any(n.startswith("resources/") for n in names)
    assert 'generationTool="adcosim standalone' in xml
    assert build_kind(path) == "standalone" and build_kind(built_fmus[name]) == "python"


@pytest.mark.skipif(not (shutil.which("readelf") and shutil.which("nm")), reason="needs readelf and nm (binutils)")
def test_the_library_needs_only_the_c_library(standalone_fmus, tmp_path):
    with zipfile.ZipFile(standalone_fmus["Manipulator"]) as z:
        z.extract("binaries/linux64/Manipulator.so", tmp_path)
    lib = tmp_path / "binaries/linux64/Manipulator.so"
    dynamic = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True, check=True).stdout
    needed = sorted(line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line)
    assert set(needed) <= {"libc.so.6", "libm.so.6"}, needed
    symbols = subprocess.run(["nm", "-D", str(lib)], capture_output=True, text=True, check=True).stdout
    assert "Py" not in symbols


@pytest.mark.parametrize("name, params, fragment", [
    ("AdaptiveController", {"beta1": -1.0}, "'beta1'"),
    ("AdaptiveController", {"gamma2": 0.5}, "'gamma2'"),
    ("Manipulator", {"tau1_b": 0.5}, "'tau1_b'"),
    ("DeadZone", {"b2r": -1.0}, "'b2r'"),
])
def test_parameter_checks_are_the_python_ones(built_fmus, standalone_fmus, name, params, fragment):
    for path in (built_fmus[name], standalone_fmus[name]):
        f = Loaded(path, "check")
        f.fmu.setupExperiment(startTime=0.0)
        f.fmu.enterInitializationMode()
        f.set(**params)
        with pytest.raises(Exception):
            f.fmu.exitInitializationMode()
        assert any(fragment in message for _, message in f.messages), f.messages
        f.free()


def test_a_string_fixed_by_the_build_is_refused_at_initialization(standalone_fmus):
    f = Loaded(standalone_fmus["DeadZone"], "strings")
    f.fmu.setupExperiment(startTime=0.0)
    f.fmu.enterInitializationMode()
    f.set(g1r="1.5*(v - 0.5)")
    with pytest.raises(Exception):
        f.fmu.exitInitializationMode()
    assert any("'g1r'" in m and "fixed by this standalone build" in m for _, m in f.messages), f.messages
    f.free()
    md = read_model_description(str(standalone_fmus["DeadZone"]))
    g1r = next(v for v in md.modelVariables if v.name == "g1r")
    assert "fixed to ''" in g1r.description


def test_a_diverging_plant_discards_the_step_in_both_builds_and_logs_why(built_fmus, standalone_fmus):
    refused = []
    for path in (built_fmus["Manipulator"], standalone_fmus["Manipulator"]):
        f = Loaded(path, "diverge").initialize()
        f.set(u1=1e307, u2=-1e307)
        for k in range(50):
            try:
                f.fmu.doStep(k * H, H)
            except FMICallException as exc:
                refused.append((k, exc.status, f.read()))
                break
        assert any(re.search(r"\b(q|qd)[12]\b", m) for _, m in f.messages), f.messages
        f.free()
    assert len(refused) == 2 and refused[0] == refused[1] and refused[0][1] == 2  # fmi2Discard, same step


def _run(tmp_path, fmu_dir, label, scenario, *extra):
    out = tmp_path / label
    subprocess.run(["python", "-m", "orchestration", "run", scenario, "--no-plots", "--quiet", "--fmus", str(fmu_dir),
                    "--out", str(out), *extra], check=True, cwd=Path(__file__).resolve().parent.parent)
    with open(out / "results.csv") as handle:
        return list(csv.reader(handle)), json.loads((out / "run.json").read_text())


@pytest.fixture(scope="module")
def linked_fmus(fmu_dir, tmp_path_factory):
    """``build/fmus`` of a fresh folder holding the session's Python FMUs (links): its
    ``build/standalone`` is empty until a command asks for ``--standalone``."""
    fmus = tmp_path_factory.mktemp("linked") / "build" / "fmus"
    fmus.mkdir(parents=True)
    for path in Path(fmu_dir).glob("*.fmu"):
        (fmus / path.name).symlink_to(path)
    stamp = Path(fmu_dir) / ".adcosim-source"
    (fmus / stamp.name).write_text(stamp.read_text())
    return fmus


@pytest.mark.slow
def test_the_paper_loop_with_standalone_fmus_writes_the_same_results(linked_fmus, tmp_path):
    """``run paper --standalone`` builds the standalone FMUs beside --fmus on first use and
    writes, over 20 s, the rows the Python FMUs write, bit for bit."""
    python_rows, python_run = _run(tmp_path, linked_fmus, "python", "paper")
    rows, run = _run(tmp_path, linked_fmus, "standalone", "paper", "--standalone")
    assert len(rows) == 20002 and rows == python_rows
    assert {k: v["build"] for k, v in run["fmus"].items()} == {
        "reference": "standalone", "controller": "standalone", "plant": "standalone"}
    assert {v["build"] for v in python_run["fmus"].values()} == {"python"}
    assert (linked_fmus.parent / "standalone" / "Manipulator.fmu").is_file()


def _rows(result):
    return result.time.tolist(), result.values.tolist()


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["paper-external-delay", "paper-deadzone-fmu", "three-axes", "chain3"])
def test_the_scenarios_with_standalone_fmus_give_the_python_numbers_over_20_s(linked_fmus, scenario):
    """Every FMU standalone, the shaped ones (three-axes, chain3) built standalone with their
    scenario's expressions: the rows of the Python FMUs, bit for bit, with no chattering
    caveat (the same operations in the same order, the same libm)."""
    python = load(scenario, fmu_dir=str(linked_fmus))
    standalone = load(scenario, fmu_dir=FmuSource(linked_fmus, standalone=True))
    assert {build_kind(c.path) for c in standalone.components} == {"standalone"}
    assert {build_kind(c.path) for c in python.components} == {"python"}
    ours, theirs = cosimulate(standalone), cosimulate(python)
    assert ours.time[-1] == theirs.time[-1] == 20.0
    assert ours.names == theirs.names
    assert _rows(ours) == _rows(theirs)


def _cli(*args, env=None, cwd=None):
    import os

    return subprocess.run(["python", "-m", "orchestration", *args], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, **(env or {})})


@pytest.mark.parametrize("args, env, fragment", [
    (("build", "--standalone", "--platform", "mac"), {}, "--platform: unknown platform 'mac'"),
    (("build", "--platform", "win64"), {}, "needs --standalone"),
    (("build", "--standalone"), {"CC": "/nonexistent/cc"}, "no C compiler"),
    (("build", "--standalone", "--controller", "adaptive", "--channels", "2", "--order", "2",
      "--regressor", "cos(y2", "--regressor", "1"), {}, "'Phi1'"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, env, fragment):
    out = tmp_path / "out"
    done = _cli(*args, "--out", str(out), env=env, cwd=Path(__file__).resolve().parent.parent)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], done.stderr
    assert not out.exists()


def test_a_standalone_build_refuses_a_folder_adcosim_did_not_make(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "Reference.fmu").write_text("the user's own file")
    done = _cli("build", "--standalone", "--out", str(mine), cwd=Path(__file__).resolve().parent.parent)
    assert done.returncode == 2 and "adcosim did not make" in done.stderr, done.stderr
    assert sorted(p.name for p in mine.iterdir()) == ["Reference.fmu"]
    assert (mine / "Reference.fmu").read_text() == "the user's own file"


def test_host_env_says_a_standalone_fmu_needs_nothing(standalone_fmus, capsys):
    from orchestration.packaging.hostenv import main_host_env

    assert main_host_env(standalone_fmus["AdaptiveController"]) == 0
    out = capsys.readouterr().out
    assert "standalone FMU" in out and "needs: nothing" in out


def test_reset_gives_a_fresh_instance(standalone_fmus):
    """``fmi2Reset`` (the studies' warm starts) brings back the instantiated state: the same
    run again, also after other parameter values."""
    f = Loaded(standalone_fmus["AdaptiveController"], "reset").initialize()
    rng = random.Random(9)
    state = rng.getstate()
    first = _drive([f], rng, 200)[0]
    f.fmu.reset()
    f.initialize(lambda1=3.0)
    _drive([f], rng, 50)
    f.fmu.reset()
    f.initialize()
    rng.setstate(state)
    assert _drive([f], rng, 200)[0] == first
    f.free()


def test_a_step_a_few_ulps_off_h_is_h_and_a_changed_step_re_bases_in_both_builds(built_fmus, standalone_fmus):
    """A master that sums its clock and passes ``t(k+1) - t(k)`` (as OMSimulator does): each
    build gives the outputs of the fixed grid ``k·H`` bit for bit (the step counter is not
    re-based by a step within 1e-12 relative of H); a step 1e-9 off is a new step size."""
    for path in (built_fmus["Reference"], standalone_fmus["Reference"]):
        fixed, summed = Loaded(path, "fixed").initialize(), Loaded(path, "summed").initialize()
        t, off = 0.0, 0
        for k in range(1000):
            h = (t + H) - t
            off += h != H
            fixed.fmu.doStep(k * H, H)
            summed.fmu.doStep(t, h)
            t += h
            assert summed.read() == fixed.read(), (path, k)
        assert off > 100, off  # the summed clock is off H in most steps
        for f, h in ((fixed, H), (summed, H * (1 + 1e-9))):
            f.fmu.doStep(1000 * H, h)
        assert summed.read() != fixed.read()
        fixed.free()
        summed.free()


STEP_POLICY = [  # (model, how the step is taken, the status both builds return, a fragment of its one log line)
    ("Manipulator", lambda f: (f.set(u2=float("nan")), f.fmu.doStep(0.0, H)), 2, "input 'u2' = nan is not finite"),
    ("AdaptiveController", lambda f: (f.set(q1=float("inf")), f.fmu.doStep(0.0, H)), 2, "input 'q1' = inf"),
    ("Manipulator", lambda f: f.fmu.doStep(0.0, 1e300), 2, "sub-steps"),
    ("Manipulator", lambda f: f.fmu.doStep(0.0, 0.0), 3, "communicationStepSize = 0"),
    ("AdaptiveController", lambda f: f.fmu.doStep(0.0, -H), 3, "communicationStepSize = -0.001"),
    ("DeadZone", lambda f: f.fmu.doStep(0.0, float("nan")), 3, "communicationStepSize = nan"),
    ("Reference", lambda f: f.fmu.doStep(0.5, H), 3, "is not the instance's time"),
]


@pytest.mark.parametrize("name, step, status, fragment", STEP_POLICY)
def test_both_builds_refuse_a_bad_step_or_input_alike(built_fmus, standalone_fmus, name, step, status, fragment):
    """One model, two builds: a non-finite input or a plant step of more than 10^7 sub-steps is
    a discard, a step not > 0 and finite or off the instance's time an error, each with one log
    line saying which (pythonfmu reports its errors as fmi2Error or fmi2Fatal)."""
    for path in (built_fmus[name], standalone_fmus[name]):
        f = Loaded(path, "policy").initialize()
        with pytest.raises(FMICallException) as info:
            step(f)
        said = [m for s, m in f.messages if s >= 2 and not m.startswith("Fatal py exception")]  # pythonfmu's own
        assert (info.value.status == status or status == 3 and info.value.status == 4) and len(said) == 1, said
        assert fragment in said[0], said
        release_pythonfmu_runtime(f.fmu.dll)
        f.fmu.freeInstance()
        shutil.rmtree(f.unzipdir, ignore_errors=True)


def test_a_non_finite_output_is_never_ok_in_either_build(built_fmus, standalone_fmus):
    """A finite input whose output overflows: reading it is an error naming the output."""
    for path in (built_fmus["DeadZone"], standalone_fmus["DeadZone"]):
        f = Loaded(path, "overflow").initialize(k1r=1e300)
        f.set(v1=1e300)
        with pytest.raises(FMICallException):
            f.read()
        assert any("output 'u1'" in m and "not finite" in m for s, m in f.messages if s >= 3), f.messages
        release_pythonfmu_runtime(f.fmu.dll)
        f.fmu.freeInstance()
        shutil.rmtree(f.unzipdir, ignore_errors=True)


def test_finite_values_whose_sum_overflows_are_accepted_in_both_builds(built_fmus, standalone_fmus):
    """The C build checks a step's inputs and the outputs it computes by one sum (a NaN or an
    infinity makes it non-finite), then one by one only if the sum is not finite: inputs and
    outputs near the largest double, whose sum overflows, are still a step and a read with
    status OK, as in the Python build."""
    big = 1.5e308
    for path in (built_fmus["DeadZone"], standalone_fmus["DeadZone"]):
        f = Loaded(path, "big").initialize(k1r=1.0, k2r=1.0)
        f.set(v1=big, v2=big)
        assert f.read() == [big, big]  # k (v - b_r) with k = 1: b_r is below big's ulp; both finite, their sum inf
        f.fmu.doStep(0.0, H)
        assert not [m for s, m in f.messages if s >= 2], f.messages
        f.free()


def test_a_non_finite_input_refuses_every_step_until_it_is_replaced_in_both_builds(built_fmus, standalone_fmus):
    """The C build screens the inputs as they are set and checks them at the step only after a
    non-finite one was set or a state restored: a NaN set in one call and a finite value set to
    the other input in the next still refuse the step, as does a restored state holding the NaN;
    once replaced, the step is taken."""
    for path in (built_fmus["DeadZone"], standalone_fmus["DeadZone"]):
        f = Loaded(path, "screen").initialize()
        statuses = []

        def step(t):
            try:
                f.fmu.doStep(t, H)
                statuses.append(0)
            except FMICallException as exc:
                statuses.append(exc.status)

        f.set(v1=float("nan"))
        state = f.fmu.getFMUstate()
        f.set(v2=1.0)
        step(0.0)
        f.set(v1=1.0)
        step(0.0)
        f.fmu.setFMUstate(state)  # back to t = 0 with v1 = NaN
        step(0.0)
        f.set(v1=2.0)
        step(0.0)
        f.set(v2=float("inf"))  # after a step that found the inputs finite
        step(H)
        assert statuses == [2, 0, 2, 0, 2], (path, statuses)
        f.fmu.freeFMUstate(state)
        f.free()



def test_one_bad_value_reference_among_good_ones_refuses_the_whole_call_in_both_builds(built_fmus,
                                                                                       standalone_fmus):
    """The C build checks a call's value references by the OR of their access bits (one test
    after the loop): one reference not allowed anywhere in the array (an output, a parameter
    after initialization, an unknown reference, a String read as Real) refuses the whole call
    with one log line (pythonfmu adds its own), as in the Python build, and no value is set."""
    for path, lines in ((built_fmus["DeadZone"], (1, 2)), (standalone_fmus["DeadZone"], (1,))):
        f = Loaded(path, "mixed").initialize()
        vr = f.vr
        f.fmu.setReal([vr["v1"], vr["v2"]], [0.5, -0.5])
        outputs = f.read()
        for call, refs, values in [
            (f.fmu.setReal, [vr["v1"], vr["u1"]], [5.0, 5.0]),                    # an output, last
            (f.fmu.setReal, [vr["b1l"], vr["v1"], vr["v2"]], [0.1, 5.0, 5.0]),   # a parameter, first
            (f.fmu.setReal, [vr["v1"], vr["v2"], 100000], [5.0, 5.0, 5.0]),      # an unknown reference
            (f.fmu.getReal, [vr["u1"], vr["g1l"]], None),                          # a String as Real
        ]:
            count = len(f.messages)
            with pytest.raises(FMICallException):
                call(refs, values) if values is not None else call(refs)
            assert len([m for s, m in f.messages[count:] if s >= 3]) in lines, (path, refs, f.messages[count:])
        assert f.fmu.getReal([vr["v1"], vr["v2"]]) == [0.5, -0.5] and f.read() == outputs, path
        f.free()
