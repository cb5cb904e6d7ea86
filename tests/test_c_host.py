"""The FMUs in a plain C host: no Python in the process, no preload, a bare environment.

``tests/c_host.c`` is compiled with the system C compiler at test time. It ``dlopen``s each
FMU's ``binaries/linux64/<id>.so`` with ``RTLD_LOCAL`` and runs, under
``env -i PATH=/usr/bin:/bin``, the loop of the ``paper-deadzone-fmu`` scenario
(reference -> AdaptiveController -> DeadZone -> Manipulator, Gauss-Seidel): the result must
equal adcosim's master (:func:`orchestration.hosts.execution.run`) with the same FMUs bit for bit.
"""

import ctypes
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract

from orchestration import build
from orchestration.packaging import bundle
from orchestration.hosts.execution import run
from orchestration.cosim.model_description import feedthrough_of, model_description
from orchestration.cosim.graph import gauss_seidel_order
from orchestration.scenario.load import load_scenario

pytestmark = pytest.mark.fmu

HERE = Path(__file__).resolve().parent
BARE = ["env", "-i", "PATH=/usr/bin:/bin"]
FMI2_FUNCTIONS = """fmi2GetTypesPlatform fmi2GetVersion fmi2SetDebugLogging fmi2Instantiate fmi2FreeInstance
fmi2SetupExperiment fmi2EnterInitializationMode fmi2ExitInitializationMode fmi2Terminate fmi2Reset
fmi2GetReal fmi2GetInteger fmi2GetBoolean fmi2GetString fmi2SetReal fmi2SetInteger fmi2SetBoolean
fmi2SetString fmi2GetFMUstate fmi2SetFMUstate fmi2FreeFMUstate fmi2SerializedFMUstateSize
fmi2SerializeFMUstate fmi2DeSerializeFMUstate fmi2GetDirectionalDerivative fmi2EnterEventMode
fmi2NewDiscreteStates fmi2EnterContinuousTimeMode fmi2CompletedIntegratorStep fmi2SetTime
fmi2SetContinuousStates fmi2GetDerivatives fmi2GetEventIndicators fmi2GetContinuousStates
fmi2GetNominalsOfContinuousStates fmi2SetRealInputDerivatives fmi2GetRealOutputDerivatives
fmi2DoStep fmi2CancelStep fmi2GetStatus fmi2GetRealStatus fmi2GetIntegerStatus
fmi2GetBooleanStatus fmi2GetStringStatus""".split()


def fmu_spec(path, instance):
    """``instance=ID:DIR:GUID`` of an FMU extracted by the test."""
    md = model_description(path)
    return f"{instance}={md.coSimulation.modelIdentifier}:{extract(str(path))}:{md.guid}"


def test_every_fmi2_function_is_exported(built_fmus):
    for name, path in built_fmus.items():
        lib = ctypes.CDLL(str(Path(extract(str(path))) / "binaries" / "linux64" / f"{name}.so"))
        missing = [f for f in FMI2_FUNCTIONS if not hasattr(lib, f)]
        assert not missing, f"{name}: {missing}"
        assert zipfile.ZipFile(path).getinfo(f"binaries/linux64/{name}{bundle.RUNTIME_SUFFIX}")


def test_c_host_equals_adcosim_master_bit_for_bit(built_fmus, c_host, tmp_path):
    step, stop = 1e-3, 2.0
    scenario = load_scenario("paper-deadzone-fmu", [f"simulation.stop={stop}", f"simulation.step={step}",
                                                    "simulation.master=gauss-seidel"], fmus=built_fmus)
    components = [c.name for c in scenario.components]
    paths = {c.name: c.path for c in scenario.components}
    mds = {n: model_description(p) for n, p in paths.items()}
    # the C host steps the FMUs in declaration order: it must be the Gauss-Seidel order
    edges = [(*c.source.split("."), *c.target.split(".")) for c in scenario.connections]
    assert gauss_seidel_order(components, {n: feedthrough_of(mds[n]) for n in components}, edges) == components
    assert all(not c.elements for c in scenario.connections)
    vr = {n: {v.name: v.valueReference for v in md.modelVariables} for n, md in mds.items()}
    index = {n: i for i, n in enumerate(components)}
    lines = [f"{index[d]} {vr[d][i]} {index[s]} {vr[s][o]}" for s, o, d, i in edges]
    for name in scenario.outputs:
        inst, var = name.split(".", 1)
        lines.append(f"record {index[inst]} {vr[inst][var]} {name}")
    wiring = tmp_path / "wiring.txt"
    wiring.write_text("\n".join(lines) + "\n")
    out = tmp_path / "c_host.csv"
    proc = subprocess.run([*BARE, str(c_host), "loop", repr(step), repr(stop), str(out), str(wiring),
                           *(fmu_spec(paths[n], n) for n in components)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    header = out.read_text().splitlines()[0].split(",")
    assert header == ["time", *scenario.outputs]

    reference = run(scenario)
    assert table.shape[0] == len(reference.time) == round(stop / step) + 1
    np.testing.assert_array_equal(table[:, 0], reference.time)
    for j, name in enumerate(scenario.outputs, start=1):
        np.testing.assert_array_equal(table[:, j], reference[name], err_msg=name)
    assert np.ptp(table[:, header.index("plant.q1")]) > 0.1  # the loop really moved


def test_missing_python_is_logged_with_what_to_set(built_fmus, c_host):
    spec = fmu_spec(built_fmus["Reference"], "reference")
    ok = subprocess.run([*BARE, str(c_host), "instantiate", spec], capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and "instantiated" in ok.stdout, ok.stderr
    # loggingOn is 0 in this call: the reason still reaches the logger callback
    bad = subprocess.run([*BARE, "ADCOSIM_LIBPYTHON=/nonexistent/libpython3.so", str(c_host), "instantiate", spec],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1
    assert "[reference] status 3" in bad.stderr and "set ADCOSIM_LIBPYTHON" in bad.stderr
    home = subprocess.run([*BARE, "ADCOSIM_PYTHONHOME=/nonexistent", str(c_host), "instantiate", spec],
                          capture_output=True, text=True, timeout=60)
    assert home.returncode == 1 and "set ADCOSIM_PYTHONHOME" in home.stderr


def test_without_a_compiler_the_plain_pythonfmu_binary_is_kept(tmp_path, monkeypatch, capfd):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    bundle._warned.clear()
    path = build.build_fmu("Reference", tmp_path)
    files = zipfile.ZipFile(path).namelist()
    assert "binaries/linux64/Reference.so" in files
    assert f"binaries/linux64/Reference{bundle.RUNTIME_SUFFIX}" not in files
    assert "no C compiler" in capfd.readouterr().err
