"""OMSimulator 3.0's command line runs every built-in scenario as ``adcosim export`` writes it.

For each built-in scenario, the SSP archive of the Python FMUs and the one of the standalone
build (``--standalone``, run with every Python hidden) are validated against the SSP 1.0
schemas and run by ``OMSimulator FILE.ssp --stopTime=1``; its plant outputs are adcosim's own
run of the scenario to 1e-8 relative (its CSV has 12 digits).

Two scenarios, ``chain3`` and ``paper-generic``, amplify round-off by about ten per 3 ms once
their controllers chatter (adcosim itself, with ``y1_0`` moved by one ulp, differs by 1e-11
at 0.067 s and by 1e-4 at 0.12 s). OMSimulator sums its clock and passes ``h = t(k+1) - t(k)``,
which differs from H in the last bit from the ninth step on; an FMU that re-based its step
counter on such a step would carry that into its communication times, and these two would hold
only to 0.05 s. adcosim's FMUs take a step within 1e-12 relative of their step as that step
(``fmu_shell.slave.SAME_STEP_TOLERANCE``, the C runtime's ``ADC_SAME_STEP``), so every scenario
is compared over the whole second; a run with the FMUs' default Strings (what OMSimulator ran
before the exported FMUs carried the scenario's) is off by far more from the first steps.
"""

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestration.hosts.execution import run
from orchestration.cosim.model_description import model_description
from orchestration.scenario.load import SCENARIO_DIR, load_scenario
from orchestration.scenario.ssp import export_ssp
from orchestration.standalone.build import FINGERPRINT_FILE, FmuSource, build_kind, generator_fingerprint, select_fmus
from tests import hidden_python
from tests.test_other_masters import at_times, read_omsimulator_csv

pytestmark = [pytest.mark.fmu, pytest.mark.external]

SCENARIOS = sorted(path.stem for path in SCENARIO_DIR.glob("*.toml"))
STOP = 1.0

SSP_SCHEMAS = Path(__file__).resolve().parents[2] / "shared" / "tools" / "ssp-schema-1.0.1"


@pytest.fixture(scope="module")
def selections(fmu_dir, standalone_fmus, tmp_path_factory):
    """``{False: Python selection, True: standalone selection}``, both on the session's builds:
    a ``build/fmus`` of links to the Python FMUs beside a ``build/standalone`` of links to the
    standalone ones (stamped current, so nothing is rebuilt)."""
    root = tmp_path_factory.mktemp("oms-exports") / "build"
    for name, source in (("fmus", Path(fmu_dir)), ("standalone", Path(next(iter(standalone_fmus.values()))).parent)):
        (root / name).mkdir(parents=True)
        for path in source.glob("*.fmu"):
            (root / name / path.name).symlink_to(path)
    stamp = Path(fmu_dir) / ".adcosim-source"
    (root / "fmus" / stamp.name).write_text(stamp.read_text())
    (root / "standalone" / FINGERPRINT_FILE).write_text(generator_fingerprint() + "\n")
    return {False: select_fmus(str(root / "fmus")), True: select_fmus(FmuSource(root / "fmus", standalone=True))}


def _schemas():
    etree = pytest.importorskip("lxml.etree")
    if not SSP_SCHEMAS.is_dir():
        pytest.skip(f"no SSP 1.0 schemas at {SSP_SCHEMAS}")
    return etree, {kind: etree.XMLSchema(etree.parse(str(SSP_SCHEMAS / f"SystemStructure{kind}.xsd")))
                   for kind in ("Description", "ParameterValues")}


def check_archive_is_valid_ssp(archive: Path) -> str:
    """Every ``.ssd`` and ``.ssv`` of ``archive`` validates against SSP 1.0.1's schemas; the SSD's text."""
    etree, schemas = _schemas()
    with zipfile.ZipFile(archive) as z:
        for member in z.namelist():
            kind = {".ssd": "Description", ".ssv": "ParameterValues"}.get(Path(member).suffix)
            if kind:
                schema = schemas[kind]
                assert schema.validate(etree.fromstring(z.read(member))), f"{member}: {schema.error_log}"
        return z.read("SystemStructure.ssd").decode()


def _omsimulator(omsimulator, archive: Path, folder: Path, standalone: bool) -> Path:
    """OMSimulator's command line on ``archive`` to 1 s (with every Python hidden for the
    standalone build); its result CSV."""
    out = folder / "oms.csv"
    command = [str(omsimulator[0]), str(archive), f"--stopTime={STOP!r}", f"--resultFile={out}",
               f"--tempDir={folder}"]
    if standalone:
        proc = hidden_python.run_without_python(command, cwd=folder, env={
            "LD_LIBRARY_PATH": omsimulator[1]["LD_LIBRARY_PATH"]})
    else:
        proc = subprocess.run(command, cwd=folder, capture_output=True, text=True, timeout=300)
    said = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "error:" not in said and "info:    0 errors" in said, said[-3000:]
    return out


@pytest.mark.parametrize("name", SCENARIOS)
def test_omsimulator_runs_the_export_of_every_builtin_scenario_to_adcosims_plant_outputs(
        name, omsimulator, selections, tmp_path):
    for standalone, fmus in selections.items():
        if standalone and hidden_python.unavailable():
            pytest.skip(f"the Python build passed; the standalone one needs the no-Python harness: "
                        f"{hidden_python.unavailable()}")
        folder = tmp_path / ("standalone" if standalone else "python")
        folder.mkdir()
        scenario = load_scenario(name, [f"simulation.stop={STOP!r}"], fmus=fmus)
        archive = export_ssp(scenario, fmus, folder / f"{name}.ssp")
        ssd = check_archive_is_valid_ssp(archive)
        assert "ssv:String" not in ssd and "<ssd:Annotations>" not in ssd.split("<ssd:Connections>")[0]
        if standalone:
            with zipfile.ZipFile(archive) as z:
                kinds = {build_kind(z.extract(m, folder / "unpacked")) for m in z.namelist() if m.endswith(".fmu")}
            assert kinds == {"standalone"}, name
        time, theirs = read_omsimulator_csv(_omsimulator(omsimulator, archive, folder, standalone))
        ours = run(scenario)
        assert len(np.unique(time)) == len(ours.time) and time[-1] == STOP
        plant = next(c for c in scenario.components if c.name == "plant")
        for v in model_description(plant.path).modelVariables:
            if v.causality == "output":
                expected = ours[f"plant.{v.name}"]
                build = "standalone" if standalone else "Python"
                np.testing.assert_allclose(at_times(time, theirs[f"plant.{v.name}"], ours.time), expected,
                                           rtol=1e-8, atol=1e-8 * np.max(np.abs(expected)),
                                           err_msg=f"{name} ({build}) plant.{v.name}")
