"""FMI 3.0 co-simulation FMUs in adcosim's master, beside FMI 2.0 ones.

The FMI 3.0 Reference FMUs (``../shared/tools/fmi-hosts/reference-fmus/3.0``) give fmusim's
numbers on the same communication grid; a scenario mixes FMI 2.0 and 3.0 components, connected
by type (Real = Float64, Integer = Int32); the FMU state calls work as for FMI 2.0.
"""

import numpy as np
import pytest

from orchestration.cli import describe_fmu
from orchestration.hosts.execution import build_cosimulation, run
from orchestration.cosim.fmi import Fmu3Slave, FmuSlave
from orchestration.errors import ScenarioError
from orchestration.scenario.load import load_scenario

from test_fmi_types import GRIDS, _fmusim, _scenario, _single

pytestmark = pytest.mark.fmu

MODELS = ("BouncingBall", "Dahlquist", "Feedthrough", "Stair", "VanDerPol")


def _fmu(hosts, version, model):
    return hosts / "reference-fmus" / version / f"{model}.fmu"


@pytest.mark.external
@pytest.mark.parametrize("model", MODELS)
def test_fmi3_reference_fmus_equal_fmusim(model, fmi_hosts, tmp_path):
    fmu = _fmu(fmi_hosts, "3.0", model)
    stop, step = GRIDS[model]
    scenario = load_scenario(_single(tmp_path, fmu, stop, step))
    ours = run(scenario)
    theirs = _fmusim(fmi_hosts, fmu, stop, step, tmp_path / "fmusim.csv")
    np.testing.assert_allclose(ours.time, theirs["time"], rtol=0, atol=1e-12)
    compared = [n for n in theirs if n != "time" and theirs[n].dtype.kind in "fi" and f"m.{n}" in ours]
    assert compared, theirs.keys()
    for name in compared:
        np.testing.assert_allclose(ours[f"m.{name}"], theirs[name], rtol=1e-15, atol=1e-15, err_msg=name)


def test_an_fmi3_fmu_gets_an_fmi3_slave_and_info_reads_it(fmi_hosts):
    assert type(FmuSlave(_fmu(fmi_hosts, "3.0", "VanDerPol"), "v")) is Fmu3Slave
    assert type(FmuSlave(_fmu(fmi_hosts, "2.0", "VanDerPol"), "v")) is FmuSlave
    text = describe_fmu(_fmu(fmi_hosts, "3.0", "Feedthrough"))
    assert "(FMI 3.0" in text and "Int8_input" in text and "Float32" in text


def test_a_scenario_mixes_fmi2_and_fmi3_components(fmi_hosts, tmp_path):
    text = f"""
[simulation]
stop = 3.0
step = 0.5
[[component]]
name = "stair"
fmu = "{_fmu(fmi_hosts, "2.0", "Stair")}"
[[component]]
name = "vdp"
fmu = "{_fmu(fmi_hosts, "3.0", "VanDerPol")}"
[component.parameters]
mu = 1.5
[[component]]
name = "ft"
fmu = "{_fmu(fmi_hosts, "3.0", "Feedthrough")}"
[[component]]
name = "ft2"
fmu = "{_fmu(fmi_hosts, "2.0", "Feedthrough")}"
[[connection]]
from = "stair.counter"
to = "ft.Int32_input"
[[connection]]
from = "vdp.x0"
to = "ft.Float64_continuous_input"
[[connection]]
from = "ft.Float64_continuous_output"
to = "ft2.Float64_continuous_input"
[[connection]]
from = "ft.Boolean_output"
to = "ft2.Boolean_input"
[[connection]]
from = "ft.String_output"
to = "ft2.String_input"
"""
    result = run(load_scenario(_scenario(tmp_path / "mixed.toml", text)))
    np.testing.assert_array_equal(result["ft.Int32_output"], result["stair.counter"])
    np.testing.assert_array_equal(result["ft2.Float64_continuous_output"], result["vdp.x0"])
    alone = run(load_scenario(_single(tmp_path, _fmu(fmi_hosts, "3.0", "VanDerPol"), 3.0, 0.5)))
    assert np.max(np.abs(result["vdp.x0"] - alone["m.x0"])) > 1e-3  # mu = 1.5 was set
    bad = text + '[[connection]]\nfrom = "ft.Int8_output"\nto = "ft2.Int32_input"\n'
    with pytest.raises(ScenarioError, match="type mismatch: ft.Int8_output is Int8, ft2.Int32_input is Integer"):
        load_scenario(_scenario(tmp_path / "bad.toml", bad))
    binary = text + '[[connection]]\nfrom = "ft.Binary_output"\nto = "ft.Binary_input"\n'
    with pytest.raises(ScenarioError, match="Binary, which is not connected"):
        load_scenario(_scenario(tmp_path / "binary.toml", binary))


def test_fmi3_state_get_set_and_serialize(fmi_hosts, tmp_path):
    cosim = build_cosimulation(load_scenario(_single(tmp_path, _fmu(fmi_hosts, "3.0", "VanDerPol"), 4.0, 0.1)))
    with cosim:
        cosim.advance(10)
        saved = cosim.save_state()
        slave = cosim.slave("m")
        data = slave.serialize_state(saved.slave_states["m"])
        cosim.advance(40)
        cosim.finish()
        first = cosim.result()["m.x0"].copy()
        cosim.restore_state(saved)
        cosim.advance(40)
        cosim.finish()
        np.testing.assert_array_equal(cosim.result()["m.x0"], first)
        slave.set_state(slave.deserialize_state(data))
        assert slave.get_real(["x0"]) == [first[10]]
        saved.free()


def test_ssp_export_and_import_carry_fmi2_and_fmi3_components(fmi_hosts, tmp_path):
    import zipfile

    from orchestration.scenario.ssp import export_ssp, load_ssp
    from test_ssp import _schema

    text = f"""
[simulation]
stop = 2.0
step = 0.1
[[component]]
name = "stair"
fmu = "{_fmu(fmi_hosts, "2.0", "Stair")}"
[[component]]
name = "ft"
fmu = "{_fmu(fmi_hosts, "3.0", "Feedthrough")}"
[component.parameters]
Float64_fixed_parameter = 2.5
[[component]]
name = "vdp"
fmu = "{_fmu(fmi_hosts, "2.0", "VanDerPol")}"
[[connection]]
from = "stair.counter"
to = "ft.Int32_input"
[[connection]]
from = "vdp.x0"
to = "ft.Float64_continuous_input"
"""
    scenario = load_scenario(_scenario(tmp_path / "mixed.toml", text))
    archive = export_ssp(scenario, {}, tmp_path / "mixed.ssp")
    lxml, schema = _schema()
    document = lxml.fromstring(zipfile.ZipFile(archive).read("SystemStructure.ssd"))
    assert schema.validate(document), schema.error_log
    back = load_ssp(archive)
    assert [c.model_identifier for c in back.components] == ["Stair", "Feedthrough", "VanDerPol"]
    assert dict(back.components[1].parameters) == {"Float64_fixed_parameter": 2.5}
    ours, theirs = run(scenario), run(back)
    assert ours.names == theirs.names
    np.testing.assert_array_equal(ours.values, theirs.values)


def test_a_warm_started_study_slave_runs_fmi3_fmus(fmi_hosts, tmp_path):
    """The study workers' pool (a subclass of FmuSlave) resets and reinitializes FMI 3.0 FMUs too."""
    from orchestration.studies.parallel import ReusableSlave, SlavePool

    scenario = load_scenario(_single(tmp_path, _fmu(fmi_hosts, "3.0", "VanDerPol"), 2.0, 0.1))
    pool = SlavePool()
    first = build_cosimulation(scenario, slave_factory=pool).run()
    second = build_cosimulation(scenario, slave_factory=pool).run()
    [slave] = pool._slaves.values()
    assert isinstance(slave, ReusableSlave) and isinstance(slave, Fmu3Slave) and slave.warm_starts == 1
    np.testing.assert_array_equal(first.values, second.values)
    pool.close()


def test_an_fmi3_error_names_the_fmus_own_message(fmi_hosts):
    """FMI 3.0's logger gets no instance name: the messages reach the instance by its environment."""
    from ctypes import c_double, c_uint

    from orchestration.errors import SimulationError

    slave = FmuSlave(_fmu(fmi_hosts, "3.0", "Feedthrough"), "ft3")
    slave.initialize(0.0, 1.0)
    try:
        with pytest.raises(SimulationError, match="ft3: fmi3SetFloat64 .* status Error; FMU log: .*9999"):
            slave._call("fmi3SetFloat64", 0.0, slave._component, (c_uint * 1)(9999), 1, (c_double * 1)(2.0), 1)
    finally:
        slave.close()
