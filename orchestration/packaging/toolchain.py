"""The C compilers and their flags, for every build: the Python FMUs' loader and the master's
step runner (:func:`find_c_compiler`, :data:`NATIVE_FLAGS`), and the standalone FMUs, whose C
sources this module compiles into the shared library of one platform.

For a standalone FMU: ``linux64`` with the system C
compiler (``$CC``, else ``cc`` or ``gcc``: :func:`find_c_compiler`), ``win64``
with MinGW-w64 (``x86_64-w64-mingw32-gcc``, Debian's ``gcc-mingw-w64-x86-64``), ``aarch64-linux``
(ARM Linux, 64-bit: FMI 3.0 only, FMI 2.0 has no folder for it) with Debian's
``gcc-aarch64-linux-gnu``. ``--platform`` also takes FMI 3.0's tuples (``x86_64-linux``,
``x86_64-windows``, ``aarch64-linux``: :data:`FMI3_TUPLES`).

The flags keep IEEE semantics, so that the C code does the operations of the Python core in
the same order with the same rounding (:data:`IEEE_FLAGS`):

- ``-O2 -fno-fast-math``: no reassociation, no reciprocal tricks, signed zeros and NaNs kept.
- ``-ffp-contract=off``: ``a*b + c`` is never fused into one rounding (an FMA) on targets
  that have FMA (AArch64, x86-64 with ``-march`` above the baseline); Python rounds twice.
- ``-fexcess-precision=standard``: on a target that evaluates in x87 extended precision
  (32-bit x86, if a user compiles ``sources/`` there) every assignment and cast rounds to
  double, as C99 requires; on x86-64 (SSE2) it changes nothing.
- ``-fno-builtin-<f>`` for the libm functions that are not correctly rounded
  (:data:`LIBM_CALLS`): CPython calls libm for ``math.sin`` and for ``x ** y``, so the C code
  must call the same functions at run time. Left as builtins, GCC folds ``pow(x, 2.0)`` into
  ``x * x`` (which differs from glibc's ``pow`` in the last bit for about 0.08 % of inputs),
  evaluates calls on constants at compile time with MPFR, and merges ``sin(x)``/``cos(x)``
  into ``sincos``. ``sqrt``, ``fabs``, ``floor``, ``ceil`` and ``fmod`` stay builtins: they are
  exact or correctly rounded, so an inline instruction gives the bits of libm.
- ``-fno-math-errno``: ``sqrt`` becomes the one instruction, without the call that only sets
  ``errno`` for a negative argument; no value changes (nothing in an FMU reads ``errno``).

No ``-march``: the binary runs on every x86-64 (every ARMv8-A for aarch64-linux, where
``-ffp-contract=off`` matters most: GCC fuses ``a*b + c`` into ``fmadd`` there by default).
The result links only the C library and libm
(``-Wl,--no-undefined``: a missing symbol, e.g. a ``Py*`` one, fails the link) and exports only
the ``fmi2*`` functions (a linker version script on Linux, ``dllexport`` of the FMI headers on
Windows); :func:`compile_shared_library` checks both on the result before it moves it into
place. The ELF builds (Linux) add ``-fno-plt``: libm is called through the GOT, without the PLT
stub's extra jump at each of a step's ~30 libm calls (an ELF option, so not in
:data:`IEEE_FLAGS`, which MinGW shares; it changes no value).
"""

from __future__ import annotations

import os
import platform as _platform
import re
import shutil
import subprocess
import sys
from pathlib import Path

from ..errors import ScenarioError
from ..outputs import folder
from ..outputs.results import atomic_write

__all__ = ["PLATFORMS", "FMI3_TUPLES", "FMI2_PLATFORMS", "LIBRARY_SUFFIX", "AARCH64_GCC", "check_fmi_platforms",
           "IEEE_FLAGS", "LIBM_CALLS", "ToolchainError", "compile_shared_library", "compiler_for",
           "compile_command", "parse_platforms", "linked_libraries", "exported_symbols"]

PLATFORMS = ("linux64", "win64", "aarch64-linux")
"""The build platforms: FMI 2.0's folder names ``linux64``, ``win64`` and ARM Linux (64-bit),
for which only FMI 3.0 has a ``binaries/`` folder (``aarch64-linux``)."""

FMI3_TUPLES = {"x86_64-linux": "linux64", "x86_64-windows": "win64", "aarch64-linux": "aarch64-linux"}
"""FMI 3.0's platform tuples (its ``binaries/`` folders), also accepted by ``--platform``: the
build platform of each."""

FMI2_PLATFORMS = ("linux64", "win64")
"""The build platforms FMI 2.0 defines a ``binaries/`` folder for (it has none for ARM)."""

LIBRARY_SUFFIX = {"linux64": ".so", "win64": ".dll", "aarch64-linux": ".so"}
"""The shared library's file name suffix per build platform."""

AARCH64_GCC = "aarch64-linux-gnu-gcc"
"""The ARM Linux (AArch64) cross-compiler (Debian package ``gcc-aarch64-linux-gnu``)."""

LIBM_CALLS = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh", "acosh",
              "atanh", "exp", "exp2", "expm1", "log", "log2", "log10", "log1p", "pow", "cbrt", "hypot", "sincos")
"""libm functions the compiler must call at run time rather than fold or rewrite (see the module docstring)."""

IEEE_FLAGS = ("-O2", "-fno-fast-math", "-ffp-contract=off", "-fexcess-precision=standard", "-fno-math-errno",
              *(f"-fno-builtin-{name}" for name in LIBM_CALLS))
"""Code-generation flags of every standalone build (both platforms, and the monolithic C benchmark)."""

EXPORTED = "fmi2"
"""Prefix of the only symbols a standalone FMU's library exports."""

MINGW = "x86_64-w64-mingw32-gcc"
"""The win64 cross-compiler (Debian package ``gcc-mingw-w64-x86-64``)."""

_ELF_FLAGS = ("-shared", "-fPIC", "-fvisibility=hidden", "-fno-plt", "-static-libgcc", "-Wl,--no-undefined", "-Wl,--as-needed")

_PLATFORM_FLAGS = {
    "linux64": _ELF_FLAGS,
    "aarch64-linux": _ELF_FLAGS,
    # C99 printf family from MinGW's own static library, not msvcrt's; libgcc linked in
    "win64": ("-shared", "-static-libgcc", "-D__USE_MINGW_ANSI_STDIO=1", "-Wl,--no-undefined"),
}

ALLOWED_LIBRARIES = {
    "linux64": re.compile(r"(libc\.so\.6|libm\.so\.6|libc\.musl-x86_64\.so\.1|libc\.so)$"),
    "aarch64-linux": re.compile(r"(libc\.so\.6|libm\.so\.6|libc\.musl-aarch64\.so\.1|libc\.so)$"),
    # Windows system DLLs only: the C runtime (msvcrt or the universal CRT) and the kernel
    "win64": re.compile(r"(kernel32|msvcrt|ucrtbase|api-ms-win-[a-z0-9-]+)\.dll$", re.IGNORECASE),
}
"""Per platform, the libraries a standalone FMU's binary may need (every host has them)."""

_INSPECTORS = {"linux64": ("readelf", "binutils"), "aarch64-linux": ("readelf", "binutils"),
               "win64": ("x86_64-w64-mingw32-objdump", "binutils-mingw-w64-x86-64")}
"""Per platform, the binutils tool that reads a library's imports and exports, and its Debian package."""

_TIMEOUT = 300  # s: the largest generated model (the adaptive controller, ~0.8 MB of C) compiles in seconds


class ToolchainError(ScenarioError):
    """A standalone FMU's library cannot be built: no compiler, a platform not supported, a
    compile error, or a result that links more than the C library.

    A user error (the CLI prints one line and exits 2), naming what failed and how to fix it.

    Parameters
    ----------
    what : str
        The compiler, platform option or source file concerned.
    problem : str
        What is wrong and what to do about it.
    """

    def __init__(self, what: str, problem: str):
        super().__init__(what, "", problem)


def parse_platforms(text: str, option: str = "--platform", fmi_version: str = "2.0") -> tuple[str, ...]:
    """The build platforms of a comma-separated list such as ``"linux64,win64"`` or
    ``"x86_64-linux,aarch64-linux"`` (FMI 2.0 names and FMI 3.0 tuples, :data:`FMI3_TUPLES`),
    in order, each once.

    Raises
    ------
    ToolchainError
        An empty list, an unknown name, or an ARM platform for FMI 2.0 (which defines none).
    """
    names = [name.strip() for name in str(text).split(",") if name.strip()]
    unknown = [name for name in names if name not in PLATFORMS and name not in FMI3_TUPLES]
    if unknown or not names:
        shown = ", ".join(repr(name) for name in unknown) or "none given"
        raise ToolchainError(option, f"unknown platform {shown}; allowed: {', '.join(ALLOWED_NAMES)} (comma-separated)")
    platforms = tuple(dict.fromkeys(FMI3_TUPLES.get(name, name) for name in names))
    check_fmi_platforms(platforms, fmi_version, option)
    return platforms


ALLOWED_NAMES = ("linux64", "win64", *FMI3_TUPLES)
"""What ``--platform`` accepts."""


def check_fmi_platforms(platforms, fmi_version: str, option: str = "--platform") -> None:
    """Refuse a build platform the FMI version has no ``binaries/`` folder for: FMI 2.0 defines
    ``linux64``, ``win64`` (and 32-bit, Darwin), nothing for ARM.

    Raises
    ------
    ToolchainError
        Naming the platform and why.
    """
    if fmi_version == "2.0":
        arm = [p for p in platforms if p not in FMI2_PLATFORMS]
        if arm:
            raise ToolchainError(option, f"{', '.join(arm)}: FMI 2.0 defines no binaries/ folder for ARM "
                                 "(only win32, win64, linux32, linux64, darwin32, darwin64); build it as FMI 3.0 "
                                 "(--fmi 3), whose aarch64-linux folder hosts find")


TOOLCHAIN_SOURCE = Path(__file__).resolve()
"""This module: part of the Python FMUs' fingerprint (it compiles their loader) and of the standalone
generator's."""

NATIVE_FLAGS = ("-O2", "-std=gnu11", "-shared", "-fPIC", "-Wall")
"""The flags of the libraries loaded into this machine's processes (the loader, the step runner)."""


def find_c_compiler():
    """The system C compiler: ``$CC`` if set, else ``cc`` or ``gcc`` on PATH; None if none."""
    import shlex

    if os.environ.get("CC"):
        words = shlex.split(os.environ["CC"])
        return words if words and shutil.which(words[0]) else None
    for name in ("cc", "gcc"):
        found = shutil.which(name)
        if found:
            return [found]
    return None


def compiler_for(platform: str) -> list[str]:
    """The compiler command (a list of words) that builds ``platform`` on this machine.

    Raises
    ------
    ToolchainError
        The platform is not supported, cannot be built on this machine, or its compiler is missing.
    """
    _check_platform(platform)
    if platform == "linux64":
        if sys.platform != "linux" or _platform.machine().lower() not in ("x86_64", "amd64"):
            raise ToolchainError(platform, f"linux64 libraries are built on x86-64 Linux (this is {sys.platform} "
                                 f"{_platform.machine()}); compile the FMU's sources/ with your own C compiler")
        compiler = find_c_compiler()
        if compiler is None:
            raise ToolchainError("cc", "no C compiler (cc or gcc on PATH, or $CC); install one "
                                 "(Debian: apt-get install gcc)")
        return compiler
    if platform == "aarch64-linux":
        found = shutil.which(AARCH64_GCC)
        if found is None:
            raise ToolchainError(AARCH64_GCC, "not found on PATH: aarch64-linux libraries need the AArch64 "
                                 "cross-compiler (Debian: apt-get install gcc-aarch64-linux-gnu)")
        return [found]
    found = shutil.which(MINGW)
    if found is None:
        raise ToolchainError(MINGW, "not found on PATH: win64 libraries need the MinGW-w64 cross-compiler "
                             "(Debian: apt-get install gcc-mingw-w64-x86-64)")
    return [found]


def compile_command(sources, include_dirs, output, platform: str = "linux64", defines=(),
                    export_script=None) -> list[str]:
    """The compiler command line of :func:`compile_shared_library` (nothing is run).

    Parameters
    ----------
    sources : sequence of path-like
        C files.
    include_dirs : sequence of path-like
        Folders for ``-I``.
    output : path-like
        The library to write.
    platform : str
        One of :data:`PLATFORMS`.
    defines : sequence of str
        ``"NAME"`` or ``"NAME=VALUE"`` for ``-D``.
    export_script : path-like, optional
        The linker version script that exports only :data:`EXPORTED` (linux64).
    """
    command = [*compiler_for(platform), *IEEE_FLAGS, *_PLATFORM_FLAGS[platform]]
    command += [f"-I{Path(d)}" for d in include_dirs]
    command += [f"-D{_define(d)}" for d in defines]
    if platform != "win64" and export_script is not None:
        command.append(f"-Wl,--version-script={export_script}")
    command += ["-o", str(output), *(str(Path(s)) for s in sources), "-lm"]
    return command


def compile_shared_library(sources, include_dirs, output, platform: str = "linux64", defines=(),
                           exported: str = EXPORTED) -> Path:
    """Compile C sources into one platform's FMU library, atomically.

    The library is built in a temporary folder, checked (it needs only the libraries of
    :data:`ALLOWED_LIBRARIES` and exports only ``fmi2*`` functions) and then written to
    ``output`` by :func:`orchestration.outputs.results.atomic_write`: a failure leaves nothing
    behind and an existing ``output`` untouched.

    Parameters
    ----------
    sources : sequence of path-like
        The C files.
    include_dirs : sequence of path-like
        Folders searched for headers (``-I``).
    output : path-like
        The library to write, e.g. ``.../binaries/linux64/Manipulator.so``; its folder is created.
    platform : str
        One of :data:`PLATFORMS`.
    defines : sequence of str
        Preprocessor definitions, ``"NAME"`` or ``"NAME=VALUE"``.
    exported : str
        The prefix of the only exported functions (``"fmi3"`` for an FMI 3.0 build).

    Returns
    -------
    pathlib.Path
        ``output``.

    Raises
    ------
    ToolchainError
        Unsupported platform, missing compiler, a source that does not exist or does not
        compile, or a result that needs another library or exports other symbols.
    """
    _check_platform(platform)
    sources = [Path(s) for s in sources]
    if not sources:
        raise ToolchainError(str(output), "no C source files to compile")
    for source in sources:
        if not source.is_file():
            raise ToolchainError(str(source), "no such C source file")
    output = Path(output)
    with folder.temporary_folder(f"adcosim-{output.name}-") as work:  # a killed build's: removed by the next
        script = work / "exports.map"
        script.write_text(f"{{\n  global: {exported}*;\n  local: *;\n}};\n")
        tmp = work / output.name
        command = compile_command(sources, include_dirs, tmp, platform, defines, script)
        _run_compiler(command, sources)
        _check_library(tmp, platform, exported)
        data = tmp.read_bytes()
        atomic_write(output, lambda stream: stream.write(data))
    return output


def linked_libraries(path, platform: str) -> list[str]:
    """The libraries a built library needs: the ELF ``NEEDED`` entries (linux64, ``readelf -d``)
    or the PE import DLL names (win64, ``x86_64-w64-mingw32-objdump -p``).

    Raises
    ------
    ToolchainError
        The binutils tool for the platform is missing.
    """
    text = _inspect(path, platform, ("-d",) if platform != "win64" else ("-p",))
    pattern = r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]" if platform != "win64" else r"DLL Name:\s*(\S+)"
    return re.findall(pattern, text)


def exported_symbols(path, platform: str) -> list[str]:
    """The functions and data a built library exports (defined dynamic symbols / the PE export table).

    Raises
    ------
    ToolchainError
        The binutils tool for the platform is missing.
    """
    if platform != "win64":  # ELF
        text = _inspect(path, platform, ("--dyn-syms", "-W"))
        names = []
        for line in text.splitlines():
            words = line.split()
            # Num: Value Size Type Bind Vis Ndx Name
            if len(words) >= 8 and words[0].rstrip(":").isdigit() and words[6] != "UND" \
                    and words[4] in ("GLOBAL", "WEAK") and words[3] != "FILE":
                names.append(words[7].split("@")[0])
        return names
    text = _inspect(path, platform, ("-p",))
    table = text.split("[Ordinal/Name Pointer] Table", 1)
    if len(table) < 2:
        return []
    names = []
    for line in table[1].splitlines()[1:]:
        match = re.match(r"\s*\[\s*\d+\]\s+(?:\+base\[\s*\d+\]\s+\w+\s+)?(\S+)\s*$", line)
        if not match:
            break
        names.append(match.group(1))
    return names


def _check_platform(platform: str) -> None:
    if platform not in PLATFORMS:
        raise ToolchainError("--platform", f"unknown platform {platform!r}; allowed: {', '.join(PLATFORMS)}")


def _define(define) -> str:
    text = str(define)
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(=.*)?", text, re.DOTALL) or "\n" in text:
        raise ToolchainError("defines", f"{text!r} is not a preprocessor definition NAME or NAME=VALUE")
    return text


def _run_compiler(command: list[str], sources: list[Path]) -> None:
    """Run the compiler; a failure becomes one line with the compiler's first error."""
    try:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=_TIMEOUT)
    except subprocess.TimeoutExpired:
        raise ToolchainError(command[0], f"the C compiler took more than {_TIMEOUT} s") from None
    except OSError as exc:
        raise ToolchainError(command[0], f"the C compiler failed to run: {exc.strerror or exc}") from None
    if proc.returncode != 0:
        lines = [line.strip() for line in (proc.stderr or proc.stdout).strip().splitlines()]
        causes = [line for line in lines if re.search(r"error:|undefined reference|cannot find", line)
                  and not line.startswith("collect2")]
        first = (causes or lines or ["no output"])[0]
        names = ", ".join(s.name for s in sources)
        raise ToolchainError(os.path.basename(command[0]), f"compiling {names} failed (exit {proc.returncode}): {first}")


def _check_library(path: Path, platform: str, exported: str = EXPORTED) -> None:
    """Refuse a built library that needs more than the platform's system libraries or exports
    more than ``fmi2*``; a missing binutils tool skips the check (the compiler then had none
    to link with either, so it is not GNU's)."""
    if shutil.which(_INSPECTORS[platform][0]) is None:
        return
    needed = linked_libraries(path, platform)
    exports = exported_symbols(path, platform)
    extra = [name for name in needed if not ALLOWED_LIBRARIES[platform].match(name)]
    if extra:
        raise ToolchainError(path.name, f"links {', '.join(extra)}: a standalone FMU may need only the "
                             "C library and libm (remove the dependency from the sources)")
    foreign = [name for name in exports if not name.startswith(exported)]
    if foreign:
        raise ToolchainError(path.name, f"exports {', '.join(foreign[:5])}: only {exported}* functions may be "
                             "exported (declare the others static, or the fmi2 functions with FMI2_Export)")


def _inspect(path, platform: str, args) -> str:
    tool, package = _INSPECTORS[platform]
    found = shutil.which(tool)
    if found is None:
        raise ToolchainError(tool, f"not found on PATH (Debian: apt-get install {package})")
    proc = subprocess.run([found, *args, str(path)], capture_output=True, text=True, timeout=60)
    if proc.returncode != 0:
        raise ToolchainError(str(path), f"{tool} cannot read it: {(proc.stderr.strip().splitlines() or [''])[0]}")
    return proc.stdout
