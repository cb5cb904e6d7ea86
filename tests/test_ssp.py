"""SSP 1.0 / OSP export and the SSP reader: schema-valid, runs in libcosim, reads back exactly."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestration.errors import ScenarioError
from orchestration.hosts.execution import run
from orchestration.hosts.monolithic import run_monolithic
from orchestration.cosim.model_description import model_description, start_values
from orchestration.scenario.load import SCENARIO_DIR, load_scenario
from orchestration.scenario.ssp import export_osp, export_ssp, load_ssp

pytestmark = pytest.mark.fmu

SHORT = ["simulation.stop=2.0", "simulation.step=0.0005"]


def _schema():
    import fmpy

    lxml = pytest.importorskip("lxml.etree")
    folder = Path(fmpy.__file__).parent / "ssp" / "schema"
    return lxml, lxml.XMLSchema(lxml.parse(str(folder / "SystemStructureDescription.xsd")))


@pytest.fixture(scope="module")
def exported(built_fmus, tmp_path_factory):
    """The two paper scenarios exported (Gauss-Seidel and Jacobi) as SSP and OSP."""
    folder = tmp_path_factory.mktemp("exported")
    out = {}
    for name in ("paper-external-delay", "paper-deadzone-fmu"):
        for master in ("gauss-seidel", "jacobi"):
            sc = load_scenario(name, [*SHORT, f"simulation.master={master}"], fmus=built_fmus)
            out[name, master] = (sc, export_ssp(sc, built_fmus, folder / f"{name}-{master}.ssp"),
                                 export_osp(sc, built_fmus, folder / f"{name}-{master}-osp").parent)
    return out


def test_ssd_validates_against_the_ssp_1_0_schema(exported):
    lxml, schema = _schema()
    for _, ssp, _ in exported.values():
        document = lxml.fromstring(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))
        assert schema.validate(document), schema.error_log


def test_archive_layout_names_parameters_and_step(exported):
    """String parameters are the exported FMUs' own start values, not bindings (OMSimulator 3.0
    aborts on ``ssv:String``): the plant in resources/ is built with ``delay_source = "external"``,
    each delay expression has its TransportDelay; the element notes sit at system level."""
    sc, ssp, _ = exported["paper-external-delay", "gauss-seidel"]
    archive = zipfile.ZipFile(ssp)
    assert sorted(archive.namelist()) == ["SystemStructure.ssd"] + sorted(
        f"resources/{m}.fmu" for m in ("AdaptiveController", "DeadZone", "Manipulator", "Reference", "TransportDelay",
                                       "TransportDelay-2"))
    text = archive.read("SystemStructure.ssd").decode()
    for c in sc.components:
        assert f'<ssd:Component name="{c.name}"' in text
    assert "ssv:String" not in text and '<ssv:Parameter name="max_delay1">' in text
    starts = {}
    for member in archive.namelist():
        if member.endswith(".fmu"):
            archive.extract(member, ssp.parent / "unpacked")
            starts[member] = start_values(model_description(ssp.parent / "unpacked" / member))
    assert starts["resources/Manipulator.fmu"]["delay_source"] == "external"
    assert {starts[f"resources/{m}.fmu"]["tau1"] for m in ("TransportDelay", "TransportDelay-2")} == {
        "0.2*(1.1 + sin(t))", "1 - 0.5*cos(t)"}
    assert '<osp:FixedStepAlgorithm baseStepSize="0.0005" />' in text
    assert text.count('type="adcosim.connection-element"') == 1
    assert text.count("<adcosim:ConnectionElement ") == 6  # 2 dead-zones + 4 delays


def test_run_of_the_exported_ssp_equals_the_scenario_bit_for_bit(built_fmus, exported):
    """Gauss-Seidel: the DeadZone and TransportDelay FMUs equal the elements they replace."""
    for name in ("paper-external-delay", "paper-deadzone-fmu"):
        sc, ssp, _ = exported[name, "gauss-seidel"]
        original, again = run(sc), run(load_ssp(ssp, fmus=built_fmus))
        assert again.names == original.names
        np.testing.assert_array_equal(again.values, original.values)


def test_monolithic_reference_runs_the_exported_ssp_like_the_scenario(built_fmus, exported):
    """The TransportDelay and DeadZone FMUs have cores in the monolithic driver: its reference
    of the archive equals the scenario's co-simulation bit for bit."""
    sc, ssp, _ = exported["paper-external-delay", "gauss-seidel"]
    plain = load_ssp(ssp, fmus=built_fmus)
    assert {c.model_identifier for c in plain.components} >= {"TransportDelay", "DeadZone"}
    mono = run_monolithic(plain)
    assert mono.names == run(sc).names
    np.testing.assert_array_equal(mono.values, run(sc).values)


def test_restore_elements_gives_back_the_original_connections(built_fmus, exported):
    sc, ssp, _ = exported["paper-external-delay", "gauss-seidel"]
    plain = load_ssp(ssp, fmus=built_fmus)
    assert len(plain.components) == len(sc.components) + 6
    assert all(not c.elements for c in plain.connections)
    restored = load_ssp(ssp, fmus=built_fmus, restore_elements=True)
    assert [c.name for c in restored.components] == [c.name for c in sc.components]
    assert restored.connections == sc.connections
    assert restored.simulation == sc.simulation and restored.outputs == sc.outputs
    np.testing.assert_array_equal(run(restored).values, run(sc).values)


def test_an_archive_with_the_element_notes_inside_the_components_restores_the_same(built_fmus, exported, tmp_path):
    """Archives written before the notes moved to system level (OMSimulator aborts on
    ``ssd:Annotations`` inside a component) annotate each inserted component: read the same."""
    import xml.etree.ElementTree as ET

    from orchestration.scenario.ssd import ADCOSIM, SSC, SSD, read_ssp

    _, ssp, _ = exported["paper-external-delay", "gauss-seidel"]
    root = ET.fromstring(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))
    system = root.find(f"{{{SSD}}}System")
    holder = system.find(f"{{{SSD}}}Annotations/{{{SSC}}}Annotation[@type='adcosim.connection-element']")
    system.find(f"{{{SSD}}}Annotations").remove(holder)
    components = {c.get("name"): c for c in system.iter(f"{{{SSD}}}Component")}
    notes = list(holder.iter(f"{{{ADCOSIM}}}ConnectionElement"))
    assert len(notes) == 6
    for note in notes:
        component = components[note.attrib.pop("component")]
        annotations = ET.SubElement(component, f"{{{SSD}}}Annotations")
        ET.SubElement(annotations, f"{{{SSC}}}Annotation", type="adcosim.connection-element").append(note)
    old = tmp_path / "old.ssp"
    with zipfile.ZipFile(ssp) as source, zipfile.ZipFile(old, "w") as target:
        for member in source.namelist():
            target.writestr(member, ET.tostring(root) if member == "SystemStructure.ssd" else source.read(member))
    assert read_ssp(old, restore_elements=True)["connection"] == read_ssp(ssp, restore_elements=True)["connection"]


def test_chains_of_elements_export_and_restore_in_order(built_fmus, tmp_path):
    text = (SCENARIO_DIR / "paper-external-delay.toml").read_text()
    old = 'elements = [{type = "deadzone", b_l = -0.5, b_r = 0.5, k_l = 0.5, k_r = 1.5}]'
    assert old in text
    chain = ('elements = [{type = "gain", k = 0.75}, {type = "deadzone", b_l = -0.5, b_r = 0.5, k_l = 0.5, k_r = 1.5}, '
             '{type = "delay", tau = 0.002, max_delay = 0.003, initial = 0.25}]')
    path = tmp_path / "chain.toml"
    path.write_text(text.replace(old, chain, 1))
    sc = load_scenario(path, ["simulation.stop=0.5"], fmus=built_fmus)
    ssp = export_ssp(sc, built_fmus, tmp_path / "chain.ssp")
    lxml, schema = _schema()
    assert schema.validate(lxml.fromstring(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))), schema.error_log
    plain = load_ssp(ssp, fmus=built_fmus)
    assert {"plant_u1_deadzone2", "plant_u1_delay3"} <= {c.name for c in plain.components}
    [into_dz] = [c for c in plain.connections if c.target == "plant_u1_deadzone2.v1"]
    assert [e.type for e in into_dz.elements] == ["gain"]
    expected = run(sc)
    np.testing.assert_array_equal(run(plain).values, expected.values)
    restored = load_ssp(ssp, fmus=built_fmus, restore_elements=True)
    assert restored.connections == sc.connections
    np.testing.assert_array_equal(run(restored).values, expected.values)


def test_gain_is_a_linear_transformation_and_saturation_is_refused(built_fmus, tmp_path):
    text = (SCENARIO_DIR / "paper.toml").read_text()
    old = 'from = "reference.yd1"\nto = "controller.yd1"\n'
    assert old in text
    path = tmp_path / "gain.toml"
    path.write_text(text.replace(old, old + 'elements = [{type = "gain", k = 0.5}]\n', 1))
    sc = load_scenario(path, ["simulation.stop=0.2"], fmus=built_fmus)
    ssp = export_ssp(sc, built_fmus, tmp_path / "gain.ssp")
    assert '<ssc:LinearTransformation factor="0.5" offset="0" />' in zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    back = load_ssp(ssp, fmus=built_fmus)
    [conn] = [c for c in back.connections if c.target == "controller.yd1"]
    assert [(e.type, e.parameter_dict) for e in conn.elements] == [("gain", {"k": 0.5})]
    np.testing.assert_array_equal(run(back).values, run(sc).values)
    path.write_text(text.replace(old, old + 'elements = [{type = "saturation", lower = -1.0, upper = 1.0}]\n', 1))
    with pytest.raises(ScenarioError, match=r"elements\[1\]\].*'saturation' has no SSP equivalent"):
        export_ssp(load_scenario(path, fmus=built_fmus), built_fmus, tmp_path / "sat.ssp")
    assert not (tmp_path / "sat.ssp").exists()


# ---------------------------------------------------------------- bad SSP files

def _rewrite(ssp, target, change):
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(target, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            dst.writestr(name, change(data.decode()).encode() if name == "SystemStructure.ssd" else data)
    return target


def test_bad_ssp_files_give_one_line_errors(built_fmus, exported, tmp_path):
    _, ssp, _ = exported["paper-deadzone-fmu", "gauss-seidel"]
    not_zip = tmp_path / "text.ssp"
    not_zip.write_text("hello")
    no_ssd = tmp_path / "empty.ssp"
    with zipfile.ZipFile(no_ssd, "w") as z:
        z.writestr("resources/x.txt", "x")
    nested = _rewrite(ssp, tmp_path / "nested.ssp", lambda s: s.replace(
        "<ssd:Elements>", '<ssd:Elements><ssd:System name="inner" />', 1))
    connector = _rewrite(ssp, tmp_path / "connector.ssp", lambda s: s.replace(
        'endConnector="yd1"', 'endConnector="nope"', 1))
    offset = _rewrite(ssp, tmp_path / "offset.ssp", lambda s: s.replace(
        'endConnector="yd1" />', 'endConnector="yd1"><ssc:LinearTransformation factor="2" offset="1" /></ssd:Connection>', 1))
    outside = _rewrite(ssp, tmp_path / "outside.ssp", lambda s: s.replace(
        'source="resources/Reference.fmu"', 'source="../Reference.fmu"', 1))
    cases = [(not_zip, "not a zip file"), (no_ssd, "no SystemStructure.ssd"),
             (nested, "nested systems are not supported"), (connector, "unknown connector 'nope'"),
             (offset, "offset"), (outside, "not a file inside the archive")]
    for path, fragment in cases:
        with pytest.raises(ScenarioError) as info:
            load_ssp(path, fmus=built_fmus)
        message = str(info.value)
        assert fragment in message and str(path) in message and "\n" not in message, message
    proc = subprocess.run([sys.executable, "-m", "orchestration", "run", str(connector), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, cwd=tmp_path, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "unknown connector" in proc.stderr and "Traceback" not in proc.stderr


def test_export_command_writes_both_and_refuses_bad_use(built_fmus, tmp_path):
    fmu_dir = next(iter(built_fmus.values())).parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    base = [sys.executable, "-m", "orchestration", "export", "paper-deadzone-fmu", "--fmus", str(fmu_dir), "--stop", "1"]
    proc = subprocess.run(base + ["--ssp", "x.ssp", "--osp", "osp"], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "x.ssp").is_file() and (tmp_path / "osp" / "OspSystemStructure.xml").is_file()
    assert sorted(p.name for p in (tmp_path / "osp").iterdir() if p.name != ".adcosim-files") == [
        "AdaptiveController.fmu", "DeadZone.fmu", "Manipulator.fmu", "OspSystemStructure.xml", "Reference.fmu"]
    for extra, fragment in ((["--ssp", "x.zip"], "must end in .ssp"), ([], "--ssp FILE.ssp and/or --osp DIR"),
                            (["--ssp", "y.ssp", "--set", "plant.m1=-1"], "m1")):
        proc = subprocess.run(base + extra, capture_output=True, text=True, cwd=tmp_path, env=env)
        assert proc.returncode == 2 and fragment in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert not (tmp_path / "y.ssp").exists()


# ---------------------------------------------------------------- libcosim runs the files as they are

def _libcosim_outputs(execution, scenario):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    n = scenario.simulation.n_steps
    refs = {c.name: {v.name: v for v in model_description(c.path).modelVariables} for c in scenario.components}
    names = [k for k in scenario.outputs if refs[k.split(".")[0]][k.split(".")[1]].causality == "output"]
    observer = CosimObserver.create_time_series(buffer_size=n + 2)
    execution.add_observer(observer)
    index = {}
    for key in names:
        inst, var = key.split(".")
        index[key] = (execution.slave_index_from_instance_name(inst), refs[inst][var].valueReference)
        observer.start_time_series(*index[key], CosimVariableType.REAL)
    assert execution.simulate_until(target_time=round(scenario.simulation.stop * 1e9))
    values = np.full((n, len(names)), np.nan)
    for j, key in enumerate(names):
        _, steps, samples = observer.time_series_real_samples(*index[key], from_step=0, sample_count=n + 1)
        steps, samples = np.asarray(steps), np.asarray(samples)
        values[steps[steps < n], j] = samples[steps < n]
    return names, values


@pytest.mark.external
@pytest.mark.parametrize("name", ["paper-external-delay", "paper-deadzone-fmu"])
def test_libcosim_runs_the_exported_ssp_and_osp_like_adcosim_run(built_fmus, exported, name):
    """Jacobi: libcosim and adcosim's master on the same file agree to round-off.

    The residual (about 3e-13 of each signal's range over 2 s) is libcosim passing the step
    h = t(k+1) - t(k) from its nanosecond clock, which varies in the last bit.
    """
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    from orchestration.cosim.pythonfmu_runtime import release_all_pythonfmu_runtimes

    log_output_level(CosimLogLevel.ERROR)
    _, ssp, osp = exported[name, "jacobi"]
    scenario = load_ssp(ssp, fmus=built_fmus)
    ours = run(scenario)
    for execution in (CosimExecution.from_ssp_file(str(ssp)), CosimExecution.from_osp_config_file(str(osp))):
        names, theirs = _libcosim_outputs(execution, scenario)
        mine = np.column_stack([ours[k][: scenario.simulation.n_steps] for k in names])
        assert not np.isnan(theirs).any()
        scale = np.max(np.abs(mine), axis=0)
        assert np.max(np.abs(theirs - mine) / scale) < 1e-11
        np.testing.assert_array_equal(theirs[:3], mine[:3])
        del execution
    release_all_pythonfmu_runtimes()


FOREIGN_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription name="foreign" version="1.0"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
  <ssd:System name="two">
    <ssd:Elements>
      <ssd:Component name="ref" source="resources/Reference.fmu">
        <ssd:Connectors><ssd:Connector name="yd1" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding source="ref.ssv"/></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="dz" source="./resources/DeadZone.fmu">
        <ssd:Connectors>
          <ssd:Connector name="v1" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="u1" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>
            <ssv:Parameter name="b1r"><ssv:Real value="0.25"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="ref" startConnector="yd1" endElement="dz" endConnector="v1">
        <ssc:LinearTransformation factor="3"/>
      </ssd:Connection>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="1">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
      <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.01"/></osp:Algorithm>
    </ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""

FOREIGN_SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="ref" xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssv:Parameters><ssv:Parameter name="omega1"><ssv:Real value="2"/></ssv:Parameter></ssv:Parameters>
</ssv:ParameterSet>
"""


def test_a_hand_written_ssp_from_another_tool_runs(built_fmus, tmp_path):
    """No adcosim annotations: an .ssv binding, an inline binding, a linear transformation."""
    lxml, schema = _schema()
    assert schema.validate(lxml.fromstring(FOREIGN_SSD.encode())), schema.error_log
    path = tmp_path / "foreign.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", FOREIGN_SSD)
        z.writestr("ref.ssv", FOREIGN_SSV)
        z.write(built_fmus["Reference"], "resources/Reference.fmu")
        z.write(built_fmus["DeadZone"], "resources/DeadZone.fmu")
    sc = load_ssp(path, fmus=built_fmus)
    assert [c.name for c in sc.components] == ["ref", "dz"]
    assert sc.component("ref").parameter_dict == {"omega1": 2.0}
    assert sc.component("dz").parameter_dict == {"b1r": 0.25}
    assert (sc.simulation.stop, sc.simulation.step, sc.simulation.master) == (1.0, 0.01, "gauss-seidel")
    result = run(sc)
    t = result.time
    v = 3.0 * np.sin(2.0 * t)
    expected = np.where(v >= 0.25, 1.5 * (v - 0.25), np.where(v <= -0.5, 0.5 * (v + 0.5), 0.0))
    np.testing.assert_allclose(result["dz.u1"], expected, rtol=0, atol=1e-15)
    no_step = tmp_path / "no-step.ssp"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(no_step, "w") as dst:
        for name in src.namelist():
            data = src.read(name)
            dst.writestr(name, data.replace(b'baseStepSize="0.01"', b'') if name.endswith(".ssd") else data)
    with pytest.raises(ScenarioError, match="no communication step.*or --step"):
        load_ssp(no_step, fmus=built_fmus)
    assert load_ssp(no_step, ["simulation.step=0.02"], fmus=built_fmus).simulation.step == 0.02


@pytest.mark.external
def test_libcosim_applies_the_exported_gain_like_adcosim(built_fmus, tmp_path):
    """A gain exported as ssc:LinearTransformation (SSP) and a LinearTransformation function (OSP)."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    from orchestration.cosim.pythonfmu_runtime import release_all_pythonfmu_runtimes

    log_output_level(CosimLogLevel.ERROR)
    text = (SCENARIO_DIR / "paper-deadzone-fmu.toml").read_text()
    old = 'from = "reference.yd1"\nto = "controller.yd1"\n'
    path = tmp_path / "gain.toml"
    path.write_text(text.replace(old, old + 'elements = [{type = "gain", k = 0.5}]\n', 1))
    sc = load_scenario(path, ["simulation.stop=1.0", "simulation.step=0.0005", "simulation.master=jacobi"],
                       fmus=built_fmus)
    ssp = export_ssp(sc, built_fmus, tmp_path / "gain.ssp")
    osp = export_osp(sc, built_fmus, tmp_path / "gain-osp").parent
    scenario = load_ssp(ssp, fmus=built_fmus)
    ours = run(scenario)
    for execution in (CosimExecution.from_ssp_file(str(ssp)), CosimExecution.from_osp_config_file(str(osp))):
        names, theirs = _libcosim_outputs(execution, scenario)
        mine = np.column_stack([ours[k][: scenario.simulation.n_steps] for k in names])
        assert np.max(np.abs(theirs - mine) / np.max(np.abs(mine), axis=0)) < 1e-10
        np.testing.assert_array_equal(theirs[:3], mine[:3])
        del execution
    release_all_pythonfmu_runtimes()
