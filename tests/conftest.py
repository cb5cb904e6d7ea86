"""Shared fixtures.

``built_fmus`` builds the six FMUs once per test session (into a session temporary
directory) and returns ``{model identifier: path of the .fmu}``; tests that use it are FMU
tests and should carry the ``fmu`` marker.

Property tests (hypothesis) draw new examples on every developer run, so they keep finding
what they can find; under CI (``CI`` set) they run derandomized, so a landing never depends on
the draw.
"""

import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

_CACHE = None
if "ADCOSIM_CACHE" not in os.environ:  # the FMU extraction cache: the tests' own, not the user's
    import tempfile

    _CACHE = tempfile.mkdtemp(prefix="adcosim-test-cache-")
    os.environ["ADCOSIM_CACHE"] = _CACHE


def pytest_sessionfinish(session, exitstatus):
    if _CACHE is not None:
        import shutil

        shutil.rmtree(_CACHE, ignore_errors=True)


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    """Build all FMUs once per session; ``{name: pathlib.Path}``."""
    from orchestration.build import build_fmus

    return build_fmus(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="session")
def fmu_dir(built_fmus):
    """The folder of the session's built FMUs (what ``--fmus`` takes)."""
    return next(iter(built_fmus.values())).parent


@pytest.fixture(scope="session")
def c_host(tmp_path_factory):
    """``tests/c_host.c`` compiled with the system C compiler: a plain FMI 2.0 host."""
    import subprocess
    from pathlib import Path

    from orchestration.packaging.toolchain import find_c_compiler

    compiler = find_c_compiler()
    assert compiler is not None, "these tests need the system C compiler (cc or gcc)"
    exe = tmp_path_factory.mktemp("c_host") / "c_host"
    source = Path(__file__).resolve().parent / "c_host.c"
    subprocess.run([*compiler, "-O2", "-o", str(exe), str(source), "-ldl"], check=True)
    return exe


FMI_HOSTS = os.environ.get("ADCOSIM_FMI_HOSTS") or os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "tools", "fmi-hosts")
"""Other tools' FMI hosts and the Reference FMUs (fmusim, fmuCheck, OMSimulator): the
project's shared tools beside the checkout, or ``$ADCOSIM_FMI_HOSTS``; a user's clone has none."""


@pytest.fixture(scope="session")
def fmi_hosts():
    """The folder of the other tools' FMI hosts (``pathlib.Path``); skips where it is absent."""
    from pathlib import Path

    folder = Path(FMI_HOSTS).resolve()
    if not (folder / "fmusim").is_file():
        pytest.skip(f"no FMI hosts at {folder} (fmusim, OMSimulator, the Reference FMUs; "
                    "set ADCOSIM_FMI_HOSTS)")
    return folder


@pytest.fixture(scope="session")
def omsimulator(fmi_hosts):
    """``(command line, environment for its Python API)`` of the shared OMSimulator; skips
    where it is absent."""
    root = fmi_hosts / "omsimulator"
    lib = root / "lib" / "x86_64-linux-gnu"
    if not (root / "bin" / "OMSimulator").is_file() or not (lib / "OMSimulator").is_dir():
        pytest.skip(f"no OMSimulator in {root}")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(lib), os.environ.get("PYTHONPATH", "")]),
               LD_LIBRARY_PATH=str(lib))
    return root / "bin" / "OMSimulator", env


@pytest.fixture(scope="session")
def fmi3_fmus(tmp_path_factory):
    """The standalone FMI 3.0 FMUs, built once per session; ``{name: path}`` (skip: no C compiler)."""
    from orchestration.standalone.build import build_standalone_fmus
    from orchestration.packaging.toolchain import ToolchainError, compiler_for

    try:
        compiler_for("linux64")
    except ToolchainError as exc:
        pytest.skip(f"standalone FMUs need a C compiler: {exc}")
    return build_standalone_fmus(tmp_path_factory.mktemp("standalone3"), fmi_version="3.0")


@pytest.fixture(scope="session")
def standalone_fmus(tmp_path_factory):
    """The standalone FMUs of every model that has one, built once per session: linux64, and
    win64 where MinGW-w64 is (the Windows tests need it); ``{model identifier: path}``."""
    import shutil

    from orchestration.standalone.build import build_standalone_fmus
    from orchestration.packaging.toolchain import MINGW, ToolchainError, compiler_for

    try:
        compiler_for("linux64")
    except ToolchainError as exc:
        pytest.skip(f"standalone FMUs need a C compiler: {exc}")
    platforms = ("linux64", "win64") if shutil.which(MINGW) else ("linux64",)
    return build_standalone_fmus(tmp_path_factory.mktemp("standalone"), platforms=platforms)
