"""Each FMU runs exactly the code it carries (docs/ARCHITECTURE.md, "Hermetic FMUs").

The bundled ``fmu_src``, ``fmu_shell`` and ``pythonfmu`` live under a package named after
the FMU's build fingerprint, and the slave module carries it too, so neither what the host
imported before nor other adcosim FMUs (other models, other builds) in the same process
change what an FMU runs. A "changed build" here is the Reference FMU built from a copy of
the sources whose ``fmu_src/reference.py`` adds 0.25 rad to ``yd1``.
"""

import json
import math
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, simulate_fmu
from fmpy.fmi2 import FMU2Slave

from orchestration import build
from orchestration.packaging import bundle
from orchestration.cosim.model_description import model_description

pytestmark = pytest.mark.fmu

SHIFT = 0.25


@pytest.fixture(scope="module")
def changed_reference(tmp_path_factory):
    """The Reference FMU built from sources whose reference adds SHIFT to yd1."""
    root = tmp_path_factory.mktemp("changed")
    packages = []
    for pkg in build.PROJECT_PACKAGES:
        shutil.copytree(pkg, root / "src" / pkg.name, ignore=shutil.ignore_patterns("__pycache__"))
        packages.append(root / "src" / pkg.name)
    reference = root / "src" / "fmu_src" / "reference.py"
    text = reference.read_text()
    old = "        return y1, y2, yd1, yd2, ydd1, ydd2\n"
    assert text.count(old) == 1
    reference.write_text(text.replace(old, f"        return y1 + {SHIFT}, y2, yd1, yd2, ydd1, ydd2\n"))
    saved = build.PROJECT_PACKAGES
    build.PROJECT_PACKAGES = tuple(packages)
    try:
        return build.build_fmu("Reference", root / "fmus")
    finally:
        build.PROJECT_PACKAGES = saved


def host_info(path):
    return json.loads(zipfile.ZipFile(path).read(f"resources/{bundle.HOST_INFO}"))


def yd1(path, stop=0.01):
    result = simulate_fmu(str(path), stop_time=stop, step_size=1e-3, output=["yd1"])
    return result["time"], result["yd1"]


def test_changed_build_runs_its_own_code_after_the_core_was_imported(changed_reference):
    import fmu_src.reference  # the installed core, imported first

    assert fmu_src.reference.Reference().outputs(0.0)[0] == 0.0
    t, y = yd1(changed_reference)
    assert all(v == math.sin(x) + SHIFT for x, v in zip(t, y))


def test_two_builds_side_by_side_each_run_their_own(built_fmus, changed_reference):
    original, changed = host_info(built_fmus["Reference"]), host_info(changed_reference)
    assert original["package"] != changed["package"]
    # both instantiated at once in this process, stepped in turn
    instances = []
    for k, path in enumerate((built_fmus["Reference"], changed_reference)):
        md = model_description(path)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier="Reference",
                        instanceName=f"ref{k}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        vr = next(v.valueReference for v in md.modelVariables if v.name == "yd1")
        instances.append((fmu, vr))
    try:
        for k in range(10):
            t = k * 1e-3
            (y_original,), (y_changed,) = (fmu.getReal([vr]) for fmu, vr in instances)
            assert y_original == math.sin(t) and y_changed == math.sin(t) + SHIFT
            for fmu, _ in instances:
                fmu.doStep(t, 1e-3)
    finally:
        for fmu, _ in instances:
            fmu.terminate()
            fmu.freeInstance()
    _, y_again = yd1(built_fmus["Reference"])  # and afterwards, alone: not shadowed either
    assert y_again[-1] == math.sin(0.01)


def test_fmus_of_two_builds_in_one_c_host(built_fmus, changed_reference, c_host, tmp_path):
    specs = []
    for k, path in enumerate((built_fmus["Reference"], changed_reference)):
        md = model_description(path)
        specs.append(f"ref{k}=Reference:{extract(str(path))}:{md.guid}")
    vr = {v.name: v.valueReference for v in model_description(changed_reference).modelVariables}["yd1"]
    wiring = tmp_path / "wiring.txt"
    wiring.write_text(f"record 0 {vr} original\nrecord 1 {vr} changed\n")
    out = tmp_path / "out.csv"
    proc = subprocess.run(["env", "-i", "PATH=/usr/bin:/bin", str(c_host), "loop", "0.001", "0.01", str(out),
                           str(wiring), *specs], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    rows = [list(map(float, line.split(","))) for line in out.read_text().splitlines()[1:]]
    assert len(rows) == 11
    for t, original, changed in rows:
        assert original == math.sin(t) and changed == math.sin(t) + SHIFT


def test_simulate_two_different_fmus_in_one_fresh_process(built_fmus):
    # a fresh interpreter that never imported adcosim: Reference's modules must not stand in
    # for Manipulator's (pythonfmu's plain layout fails with "No module named 'fmu_src.plant'")
    script = textwrap.dedent(f"""
        import sys
        from fmpy import simulate_fmu
        r = simulate_fmu({str(built_fmus["Reference"])!r}, stop_time=0.01, step_size=1e-3)
        m = simulate_fmu({str(built_fmus["Manipulator"])!r}, stop_time=0.01, step_size=1e-3)
        assert not any(name.split(".")[0] in ("fmu_src", "fmu_shell") for name in sys.modules), "shared names"
        print(len(r), len(m), r["yd1"][-1], m["q1"][-1])
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    n_ref, n_man, y, q = proc.stdout.split()
    assert (n_ref, n_man) == ("11", "11") and float(y) == math.sin(0.01) and math.isfinite(float(q))


def test_a_plain_fmpy_process_frees_nothing_twice_at_exit(built_fmus):
    """pythonfmu 0.7's runtime resets its interpreter state from a library destructor at exit,
    after the C++ static destructors freed it: a use after free that aborted a plain fmpy
    process now and then ("corrupted double-linked list"). The FMU's loader resets it when
    the last instance is freed; valgrind sees every such read, aborted or not."""
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed")
    script = (f"from fmpy import simulate_fmu\n"
              f"simulate_fmu({str(built_fmus['Reference'])!r}, stop_time=0.002, step_size=1e-3)\n")
    proc = subprocess.run(["valgrind", "-q", sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "free'd" not in proc.stderr and "finalizePythonInterpreter" not in proc.stderr, proc.stderr[-3000:]


def test_the_fmu_runs_its_bundled_modules_not_the_hosts(built_fmus):
    # what makes tests/test_cosim.py's bit-for-bit check compare two copies of the core
    import fmu_src.plant

    info = host_info(built_fmus["Manipulator"])
    simulate_fmu(str(built_fmus["Manipulator"]), stop_time=0.002, step_size=1e-3)
    bundled = sys.modules[f"{info['package']}.fmu_src.plant"]
    assert Path(bundled.__file__).resolve() != Path(fmu_src.plant.__file__).resolve()
    assert bundled.ManipulatorPlant is not fmu_src.plant.ManipulatorPlant


def test_imports_are_rewritten_under_the_bundle_package():
    source = textwrap.dedent("""\
        import os
        from fmu_src.plant import X
        from .units import Y
        import fmu_shell.law as law, json
        from pythonfmu import Fmi2Slave
        text = "from fmu_src import untouched"
    """)
    out = bundle.rewrite_imports(source, "_adcosim_abc")
    assert out.splitlines() == [
        "import os",
        "from _adcosim_abc.fmu_src.plant import X",
        "from .units import Y",
        "import _adcosim_abc.fmu_shell.law as law, json",
        "from _adcosim_abc.pythonfmu import Fmi2Slave",
        'text = "from fmu_src import untouched"',
    ]
    with pytest.raises(ValueError, match="binds a bundled package"):
        bundle.rewrite_imports("import fmu_src\n", "_adcosim_abc")
