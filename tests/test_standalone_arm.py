"""Standalone FMUs for ARM Linux (``--fmi 3 --platform aarch64-linux``), run for real.

Every standalone model is built for FMI 3.0 on ``x86_64-linux`` and ``aarch64-linux`` (Debian's
``gcc-aarch64-linux-gnu``, the same IEEE flags: ``-ffp-contract=off`` keeps GCC from fusing
``a*b + c`` into AArch64's ``fmadd``). ``tests/fmi3_host.c``, a bare FMI 3.0 host, is compiled
natively and cross-compiled the same way; the ARM host runs under ``qemu-aarch64`` (Debian's
``qemu-user``) with the ARM C library (``-L /usr/aarch64-linux-gnu``). Both drive their
platform's library of each model with the same inputs for 2000 steps of 1 ms and print every
output's bits: they must be identical (glibc's libm on both sides computes the same
functions). An FMI 2.0 ARM build is refused: FMI 2.0 has no ARM platform folder.
"""

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from orchestration.errors import ScenarioError
from orchestration.packaging.toolchain import AARCH64_GCC, IEEE_FLAGS, exported_symbols, find_c_compiler, \
    linked_libraries, parse_platforms
from orchestration.standalone.build import STANDALONE_MODELS, build_standalone_fmus

pytestmark = pytest.mark.fmu

SYSROOT = Path("/usr/aarch64-linux-gnu")
"""The ARM C library Debian's cross toolchain installs (qemu-aarch64 -L)."""

STEPS, H = 2000, 1e-3
HOST = Path(__file__).resolve().parent / "fmi3_host.c"

needs_arm = pytest.mark.skipif(
    shutil.which(AARCH64_GCC) is None or shutil.which("qemu-aarch64") is None or not SYSROOT.is_dir(),
    reason="no AArch64 cross toolchain or qemu-aarch64 (Debian: gcc-aarch64-linux-gnu, qemu-user)")


@pytest.fixture(scope="module")
def arm_build(tmp_path_factory):
    """``(FMUs, x86_64 host, aarch64 host)``: every standalone model for FMI 3.0 on both platforms."""
    folder = tmp_path_factory.mktemp("arm")
    fmus = build_standalone_fmus(folder / "fmus", platforms=("linux64", "aarch64-linux"), fmi_version="3.0")
    hosts = {}
    for name, compiler in (("x86_64", find_c_compiler()), ("aarch64", [shutil.which(AARCH64_GCC)])):
        hosts[name] = folder / f"host-{name}"
        subprocess.run([*compiler, *IEEE_FLAGS, "-o", str(hosts[name]), str(HOST), "-ldl"], check=True, timeout=120)
    return fmus, hosts["x86_64"], hosts["aarch64"]


def _drive(command: list, fmu: Path, folder: Path, tuple_: str) -> str:
    md = read_model_description(str(fmu))
    identifier = md.coSimulation.modelIdentifier
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    vrs = {kind: ",".join(str(v.valueReference) for v in md.modelVariables
                          if v.causality == kind and v.type == "Float64") or "-" for kind in ("input", "output")}
    proc = subprocess.run([*command, str(folder / "binaries" / tuple_ / f"{identifier}.so"),
                           str(folder / "resources") + "/", md.instantiationToken, str(STEPS), repr(H),
                           vrs["input"], vrs["output"]], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


@needs_arm
@pytest.mark.parametrize("name", STANDALONE_MODELS)
def test_the_arm_build_under_qemu_gives_the_x86_64_outputs_bit_for_bit(name, arm_build, tmp_path):
    fmus, x86_host, arm_host = arm_build
    with zipfile.ZipFile(fmus[name]) as z:
        names = set(z.namelist())
    assert {f"binaries/x86_64-linux/{name}.so", f"binaries/aarch64-linux/{name}.so"} <= names
    ours = _drive([str(x86_host)], fmus[name], tmp_path / "x86", "x86_64-linux")
    arm = _drive(["qemu-aarch64", "-L", str(SYSROOT), str(arm_host)], fmus[name], tmp_path / "arm", "aarch64-linux")
    assert len(ours.splitlines()) == STEPS and len(ours.split()) > 2 * STEPS  # some outputs on every line
    differing = [(a, b) for a, b in zip(ours.splitlines(), arm.splitlines()) if a != b]
    assert not differing and ours == arm, f"first differing step: {differing[:1]}"
    library = tmp_path / "arm" / "binaries" / "aarch64-linux" / f"{name}.so"
    assert set(linked_libraries(library, "aarch64-linux")) <= {"libc.so.6", "libm.so.6"}
    assert all(s.startswith("fmi3") for s in exported_symbols(library, "aarch64-linux"))


@pytest.mark.parametrize("text, fmi, fragment", [
    ("aarch64-linux", "2.0", "FMI 2.0 defines no binaries/ folder for ARM"),
    ("linux64,aarch64-linux", "2.0", "FMI 2.0 defines no binaries/ folder for ARM"),
    ("arm64", "3.0", "unknown platform 'arm64'; allowed: linux64, win64, x86_64-linux, x86_64-windows, aarch64-linux"),
])
def test_an_arm_platform_with_fmi2_or_an_unknown_name_is_refused_naming_why(text, fmi, fragment):
    with pytest.raises(ScenarioError, match=fragment):
        parse_platforms(text, fmi_version=fmi)


def test_fmi3_tuples_name_the_build_platforms():
    assert parse_platforms("x86_64-linux,aarch64-linux,linux64", fmi_version="3.0") == ("linux64", "aarch64-linux")
    assert parse_platforms("x86_64-windows,linux64") == ("win64", "linux64")
