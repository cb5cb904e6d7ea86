"""The standalone FMUs' toolchain (orchestration.packaging.toolchain): flags that keep IEEE
semantics, libraries that need only the C library, one-line errors, atomic output."""

from __future__ import annotations

import ctypes
import os
import random
import shutil
import subprocess
from pathlib import Path

import fmpy
import pytest

from orchestration.outputs.folder import MANIFEST

from orchestration.errors import ScenarioError
from orchestration.packaging import toolchain
from orchestration.packaging.toolchain import (PLATFORMS, ToolchainError, compile_command, compile_shared_library,
                                                exported_symbols, linked_libraries, parse_platforms)

FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"
"""The FMI 2.0 headers (fmpy ships them)."""

needs_cc = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
needs_mingw = pytest.mark.skipif(shutil.which(toolchain.MINGW) is None,
                                 reason="no MinGW-w64 (Debian: gcc-mingw-w64-x86-64)")

TINY = r"""
#include <math.h>
#include "fmi2Functions.h"
static double twice(double x) { return 2.0 * x; }
double not_exported(double x) { return twice(x); }
FMI2_Export const char *fmi2GetVersion(void) { return "2.0"; }
FMI2_Export double fmi2TestPowSquare(double x) { return pow(x, 2.0); }
FMI2_Export double fmi2TestSinCos(double x) { return sin(x) + cos(x); }
FMI2_Export double fmi2TestMulAdd(double a, double b, double c) { return a * b + c; }
"""


def _tiny(tmp_path, text=TINY, name="tiny.c") -> Path:
    source = tmp_path / name
    source.write_text(text)
    return source


def test_flags_keep_ieee_semantics():
    flags = toolchain.IEEE_FLAGS
    for flag in ("-ffp-contract=off", "-fno-fast-math", "-fexcess-precision=standard", "-fno-builtin-pow",
                 "-fno-builtin-sin", "-fno-builtin-tanh"):
        assert flag in flags
    assert not any(f.startswith(("-march", "-Ofast", "-ffast-math", "-funsafe")) for f in flags)


@needs_cc
def test_linux_command_exports_fmi2_only_and_links_libm(tmp_path):
    command = compile_command([tmp_path / "a.c"], [FMI_HEADERS], tmp_path / "a.so", "linux64", ["X=1"],
                              tmp_path / "exports.map")
    assert {"-shared", "-fPIC", "-fvisibility=hidden", "-Wl,--no-undefined", "-DX=1", "-O2"} <= set(command)
    assert f"-Wl,--version-script={tmp_path / 'exports.map'}" in command
    assert command[-1] == "-lm"


@needs_cc
def test_linux_library_needs_libc_and_libm_only(tmp_path):
    out = compile_shared_library([_tiny(tmp_path)], [FMI_HEADERS], tmp_path / "bin" / "tiny.so")
    assert set(linked_libraries(out, "linux64")) <= {"libc.so.6", "libm.so.6"}
    assert sorted(exported_symbols(out, "linux64")) == ["fmi2GetVersion", "fmi2TestMulAdd", "fmi2TestPowSquare",
                                                        "fmi2TestSinCos"]
    dyn = subprocess.run(["readelf", "--dyn-syms", "-W", str(out)], capture_output=True, text=True).stdout
    assert " Py" not in dyn and "_Py" not in dyn
    assert sorted(set(os.listdir(out.parent)) - {MANIFEST}) == ["tiny.so"]  # no temporary left


@needs_cc
def test_libm_calls_are_those_cpython_makes(tmp_path):
    """GCC folds pow(x, 2.0) into x*x unless told not to; CPython's x ** 2 calls libm's pow,
    which differs from x*x in the last bit for about 0.1 % of inputs."""
    lib = ctypes.CDLL(str(compile_shared_library([_tiny(tmp_path)], [FMI_HEADERS], tmp_path / "tiny.so")))
    for name in ("fmi2TestPowSquare", "fmi2TestSinCos"):
        getattr(lib, name).restype = ctypes.c_double
        getattr(lib, name).argtypes = [ctypes.c_double]
    rng = random.Random(16)
    xs = [rng.uniform(-10.0, 10.0) for _ in range(20000)]
    differing = [x for x in xs if x ** 2 != x * x]
    assert differing, "no input where pow(x, 2) and x*x differ: the test would prove nothing"
    assert [lib.fmi2TestPowSquare(x) for x in differing] == [x ** 2 for x in differing]
    import math
    assert all(lib.fmi2TestSinCos(x) == math.sin(x) + math.cos(x) for x in xs[:2000])


@needs_cc
def test_undefined_python_symbol_fails_the_link(tmp_path):
    source = _tiny(tmp_path, '#include "fmi2Functions.h"\nextern int Py_IsInitialized(void);\n'
                   'FMI2_Export int fmi2Test(void) { return Py_IsInitialized(); }\n', "py.c")
    with pytest.raises(ToolchainError, match="py.c failed .*Py_IsInitialized") as info:
        compile_shared_library([source], [FMI_HEADERS], tmp_path / "py.so")
    assert "\n" not in str(info.value)
    assert not (tmp_path / "py.so").exists()


@needs_cc
def test_compile_error_is_one_line_and_leaves_the_old_library(tmp_path):
    out = compile_shared_library([_tiny(tmp_path)], [FMI_HEADERS], tmp_path / "bin" / "tiny.so")
    before = out.read_bytes()
    broken = _tiny(tmp_path, "int fmi2Broken(void) { return ; }\nint x = ;\n", "broken.c")
    with pytest.raises(ToolchainError) as info:
        compile_shared_library([broken], [FMI_HEADERS], out)
    message = str(info.value)
    assert "\n" not in message and "broken.c" in message and "error" in message
    assert isinstance(info.value, ScenarioError)  # the CLI's user error: one line, exit 2
    assert out.read_bytes() == before
    assert sorted(set(os.listdir(out.parent)) - {MANIFEST}) == ["tiny.so"]


@needs_cc
def test_extra_library_is_refused(tmp_path):
    """A library that needs more than libc/libm is refused before it is moved into place."""
    lib = tmp_path / "extra.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-Wl,--no-as-needed", "-o", str(lib), str(_tiny(tmp_path)),
                    f"-I{FMI_HEADERS}", "-lm", "-lz"], check=True, capture_output=True)
    assert "libz.so.1" in linked_libraries(lib, "linux64")
    with pytest.raises(ToolchainError, match="links libz.so.1"):
        toolchain._check_library(lib, "linux64")


def test_missing_compiler_names_the_package(tmp_path, monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(ToolchainError, match=r"^cc: no C compiler .*apt-get install gcc\)$"):
        compile_shared_library([_tiny(tmp_path)], [], tmp_path / "tiny.so")
    with pytest.raises(ToolchainError, match=r"^x86_64-w64-mingw32-gcc: not found on PATH.*gcc-mingw-w64-x86-64"):
        compile_shared_library([_tiny(tmp_path)], [], tmp_path / "tiny.dll", "win64")
    assert sorted(os.listdir(tmp_path)) == ["tiny.c"]


def test_platform_names(tmp_path):
    assert PLATFORMS == ("linux64", "win64", "aarch64-linux")
    assert parse_platforms("linux64, win64,linux64") == ("linux64", "win64")
    with pytest.raises(ToolchainError, match=r"^--platform: unknown platform 'darwin64'; allowed: linux64, win64, "
                                             r"x86_64-linux, x86_64-windows, aarch64-linux"):
        parse_platforms("linux64,darwin64")
    with pytest.raises(ToolchainError, match="none given"):
        parse_platforms(" , ")
    with pytest.raises(ToolchainError, match="unknown platform 'win32'"):
        compile_shared_library([_tiny(tmp_path)], [], tmp_path / "x.dll", "win32")
    with pytest.raises(ToolchainError, match="no such C source file"):
        compile_shared_library([tmp_path / "missing.c"], [], tmp_path / "x.so")
    with pytest.raises(ToolchainError, match="not a preprocessor definition"):
        toolchain._define("A B")


@needs_mingw
def test_win64_dll_needs_system_dlls_only(tmp_path):
    out = compile_shared_library([_tiny(tmp_path)], [FMI_HEADERS], tmp_path / "tiny.dll", "win64")
    needed = linked_libraries(out, "win64")
    assert needed and {name.lower() for name in needed} <= {"kernel32.dll", "msvcrt.dll"}
    assert sorted(exported_symbols(out, "win64")) == ["fmi2GetVersion", "fmi2TestMulAdd", "fmi2TestPowSquare",
                                                      "fmi2TestSinCos"]


@needs_mingw
def test_win64_dll_without_dllexport_is_refused(tmp_path):
    """Without FMI2_Export MinGW exports every global function; the check refuses the extra ones."""
    source = _tiny(tmp_path, "double fmi2Twice(double x) { return 2 * x; }\ndouble helper(double x) { return x; }\n",
                   "plain.c")
    with pytest.raises(ToolchainError, match="exports helper"):
        compile_shared_library([source], [], tmp_path / "plain.dll", "win64")
    assert not (tmp_path / "plain.dll").exists()


def _adcosim(args, env=None, cwd=None):
    import sys

    root = Path(__file__).resolve().parent.parent
    env = {**os.environ, "PYTHONPATH": str(root), **(env or {})}
    return subprocess.run([sys.executable, "-m", "orchestration", *args], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=600)


def test_cli_build_refuses_a_platform_it_cannot_build_in_one_line(tmp_path):
    """``adcosim build --standalone --platform``: an unknown platform, or win64 without MinGW,
    is one line naming the fix, exit 2, nothing written."""
    out = tmp_path / "out"
    unknown = _adcosim(["build", "--standalone", "--platform", "linux64,darwin64", "--out", str(out)])
    assert unknown.returncode == 2
    assert unknown.stderr.strip() == ("adcosim build: error: --platform: unknown platform 'darwin64'; "
                                      "allowed: linux64, win64, x86_64-linux, x86_64-windows, aarch64-linux "
                                      "(comma-separated)")
    bin_dir = tmp_path / "bin"  # a PATH with the C compiler but without MinGW
    bin_dir.mkdir()
    for tool in ("cc", "gcc", "readelf", "as", "ld"):
        if shutil.which(tool):
            os.symlink(shutil.which(tool), bin_dir / tool)
    no_mingw = _adcosim(["build", "--standalone", "--platform", "linux64,win64", "--out", str(out)],
                        env={"PATH": str(bin_dir)})
    assert no_mingw.returncode == 2, no_mingw.stderr
    lines = no_mingw.stderr.strip().splitlines()
    assert len(lines) == 1 and "x86_64-w64-mingw32-gcc: not found on PATH" in lines[0]
    assert "apt-get install gcc-mingw-w64-x86-64" in lines[0]
    assert not out.exists() or not any(out.rglob("*.fmu"))
