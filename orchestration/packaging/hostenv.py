"""``adcosim host-env FMU``: what a non-Python FMI host needs to run an adcosim FMU.

An adcosim FMU needs a Python interpreter in the host process (pythonfmu 0.7's runtime calls
into it). A Python host (fmpy, PyFMI, libcosimpy) has one and needs nothing. For a C host
(Simulink, Dymola, FMI Library tools, libcosim) the FMU's Linux binary is adcosim's loader
(``orchestration/packaging/loader.c``): it starts the Python recorded at build time in
``resources/adcosim-host.json`` unless ``ADCOSIM_LIBPYTHON`` / ``ADCOSIM_PYTHONHOME`` name
another. This module checks, on the machine it runs on, what that start needs: the Python
version, the shared libpython, its standard library, and the glibc / libstdc++ symbol
versions the FMU's binaries require (read from the binaries themselves). It prints either
"nothing to set" or the exact lines to set.
"""

from __future__ import annotations

import ctypes.util
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from .bundle import HOST_INFO, RUNTIME_SUFFIX, glibc_required
from ..cosim.model_description import model_description
from ..standalone.build import build_kind

__all__ = ["HostCheck", "check_host", "main_host_env"]


class HostEnvError(ValueError):
    """The file is not an adcosim FMU with host information (bad user input)."""


@dataclass
class HostCheck:
    """The outcome of :func:`check_host`.

    Attributes
    ----------
    lines : list of str
        Report lines, one per check (``ok`` / ``MISSING`` / ``TOO OLD``).
    settings : list of str
        Lines a C host's environment needs (``export NAME=value``); empty: nothing to set.
    runnable : bool
        False when a check failed that no setting fixes.
    """

    lines: list = field(default_factory=list)
    settings: list = field(default_factory=list)
    runnable: bool = True


def _read(path: Path):
    if not Path(path).is_file():  # a device (/dev/zero) or a FIFO would be read forever
        raise HostEnvError(f"{path}: not a regular file (an .fmu file is needed)")
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            if f"resources/{HOST_INFO}" not in names:
                raise HostEnvError(f"{path}: no resources/{HOST_INFO}: not an FMU built by this adcosim "
                                   "(rebuild it with `adcosim build`)")
            info = json.loads(z.read(f"resources/{HOST_INFO}"))
            binaries = {n: z.read(n) for n in names if n.startswith("binaries/linux64/") and n.endswith(".so")}
    except (zipfile.BadZipFile, OSError) as exc:
        raise HostEnvError(f"{path}: not a readable FMU (zip) file: {exc}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise HostEnvError(f"{path}: resources/{HOST_INFO} is not valid JSON: {exc}") from exc
    return info, binaries


_ELF_MACHINES = {62: "x86-64", 183: "AArch64", 3: "x86 (32-bit)", 40: "ARM (32-bit)"}


def elf_problem(data: bytes) -> str | None:
    """Why ``data`` is not a shared library a 64-bit x86 Linux host loads (what ``linux64``
    means in FMI), or None: the ELF header's magic, class, byte order, type and machine."""
    if data[:4] != b"\x7fELF":
        start = data[:2]
        kind = "a script" if start == b"#!" else "not an ELF file"
        return f"{kind} (starts with {data[:8]!r})"
    if len(data) < 20 or data[4] != 2 or data[5] != 1:
        return "not a 64-bit little-endian ELF file"
    kind, machine = int.from_bytes(data[16:18], "little"), int.from_bytes(data[18:20], "little")
    if kind != 3:
        return f"an ELF {'executable' if kind == 2 else f'file of type {kind}'}, not a shared library"
    if machine != 62:
        return f"a shared library for {_ELF_MACHINES.get(machine, f'machine {machine}')}, not x86-64"
    return None


def check_binaries(path, binaries: dict, name: str) -> None:
    """Refuse an FMU whose Linux library ``binaries/linux64/<name>.so`` is missing, or any of whose
    ``binaries/linux64/*.so`` is not a loadable x86-64 shared library (:func:`elf_problem`).

    Raises
    ------
    HostEnvError
    """
    own = f"binaries/linux64/{name}.so"
    if own not in binaries and f"binaries/x86_64-linux/{name}.so" not in binaries:  # FMI 2.0, FMI 3.0
        raise HostEnvError(f"{path}: no {own}: the FMU has no Linux library for a host to load")
    for member, data in sorted(binaries.items()):
        problem = elf_problem(data)
        if problem:
            raise HostEnvError(f"{path}: {member} is not a loadable shared library for linux64: {problem}")
    if os.uname().machine not in ("x86_64", "amd64"):
        raise HostEnvError(f"{path}: its linux64 libraries are x86-64; this machine is {os.uname().machine}")


def _python_of(version: str):
    """(libpython, home) of this Python or a ``python<version>`` on PATH, if of that version with a shared
    libpython; else None."""
    this = f"{sys.version_info.major}.{sys.version_info.minor}"
    exe = sys.executable if this == version and sys.executable else shutil.which(f"python{version}")
    if exe is None:
        return None
    code = ("import sys, sysconfig, os; d = sysconfig.get_config_var('LIBDIR') or ''; "
            "n = sysconfig.get_config_var('INSTSONAME') or ''; p = os.path.join(d, n); "
            "print(p if n and os.path.isfile(p) else ''); print(sys.base_prefix)")
    try:
        out = subprocess.run([exe, "-c", code], capture_output=True, text=True, timeout=30).stdout.splitlines()
    except (OSError, subprocess.TimeoutExpired):
        return None
    return (out[0], out[1]) if len(out) == 2 and out[0] else None


_LOAD = ("import ctypes, sys\n"
         "lib = ctypes.CDLL(sys.argv[1])\n"
         "lib.Py_GetVersion.restype = ctypes.c_char_p\n"
         "print(lib.Py_GetVersion().decode().split()[0])\n")


def _loads(libpython: str) -> tuple[str | None, str]:
    """Load ``libpython`` in a child process, as a C host would: ``(its Python version, "")``,
    or ``(None, why it does not load)``. Nothing is initialized (``Py_GetVersion`` only)."""
    try:
        proc = subprocess.run([sys.executable, "-c", _LOAD, libpython], capture_output=True, text=True,
                              timeout=60)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return None, str(exc)
    if proc.returncode != 0:
        lines = (proc.stderr or "").strip().splitlines()
        return None, lines[-1].removeprefix("OSError: ") if lines else f"exit code {proc.returncode}"
    return proc.stdout.strip(), ""


def _minor(version: str) -> str:
    return ".".join(version.split(".")[:2])


def _glibc_version():
    try:
        text = os.confstr("CS_GNU_LIBC_VERSION") or ""
    except (ValueError, OSError):
        return None
    m = re.search(r"(\d+)\.(\d+)", text)
    return (int(m.group(1)), int(m.group(2))) if m else None


def _glibcxx_required(data: bytes):
    versions = [tuple(map(int, v.split(b"."))) for v in re.findall(rb"GLIBCXX_(\d+(?:\.\d+)+)", data)]
    return max(versions) if versions else None


def _glibcxx_available():
    name = ctypes.util.find_library("stdc++")
    if not name:
        return None
    for d in ("/usr/lib/x86_64-linux-gnu", "/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib", "/lib64", "/lib"):
        p = Path(d) / name
        if p.is_file():
            return _glibcxx_required(p.read_bytes())
    return None


def _dotted(v):
    return ".".join(map(str, v))


def check_host(path, environ=None) -> HostCheck:
    """Check this machine as a C host of the FMU at ``path``.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.fmu``.
    environ : mapping, optional
        The host's environment (default ``os.environ``): ``ADCOSIM_LIBPYTHON`` and
        ``ADCOSIM_PYTHONHOME`` there override the recorded Python.

    Raises
    ------
    HostEnvError
        Not an adcosim FMU with host information.
    """
    environ = os.environ if environ is None else environ
    path = Path(path)
    info, binaries = _read(path)
    result = HostCheck()
    name, version = info["model"], info["python_version"]
    check_binaries(path, binaries, name)
    loader = bool(info.get("loader"))
    result.lines.append(f"FMU {name} (adcosim build {info['fingerprint']}), Linux binary: "
                        + ("adcosim loader in front of pythonfmu's runtime" if loader else
                           "pythonfmu's runtime (built without a C compiler)"))
    result.lines.append("Python hosts (fmpy, PyFMI, libcosimpy): nothing to set; the FMU runs in the host's "
                        "interpreter (Python >= 3.8)")
    if sys.platform != "linux":
        result.lines.append("this check covers Linux C hosts; on Windows pythonfmu's binary links python3.dll: "
                            "put the folder of a Python 3 installation's python3.dll on PATH")
        return result

    libpython = environ.get("ADCOSIM_LIBPYTHON") or info["libpython"]
    home = environ.get("ADCOSIM_PYTHONHOME") or info["home"]
    source = "ADCOSIM_LIBPYTHON" if environ.get("ADCOSIM_LIBPYTHON") else "recorded at build"
    lib_ok, lib_line = _library_line(libpython, version)
    home_ok = _home_ok(home, version)
    stdlib = Path(home or "/nonexistent") / "lib" / f"python{version}"
    result.lines.append(f"Python {version} library ({source}): {libpython or 'none'}  {lib_line}")
    result.lines.append(f"Python {version} home: {home}  "
                        + ("ok (standard library found)" if home_ok else f"MISSING ({stdlib} has no os.py or lib-dynload)"))
    if not (lib_ok and home_ok):
        _settings_for(result, version, loader, home if home_ok else None)
    elif not loader:
        result.settings += [f"export LD_PRELOAD={libpython}", f"export PYTHONHOME={home}"]

    need_glibc = max(filter(None, (glibc_required(d) for d in binaries.values())), default=None)
    have_glibc = _glibc_version()
    if need_glibc:
        ok = have_glibc is not None and have_glibc >= need_glibc
        result.runnable &= ok
        result.lines.append(f"glibc {_dotted(have_glibc) if have_glibc else 'unknown'}, the binaries need >= "
                            f"{_dotted(need_glibc)}  " + ("ok" if ok else "TOO OLD"))
    runtime = binaries.get(f"binaries/linux64/{name}{RUNTIME_SUFFIX}") or binaries.get(f"binaries/linux64/{name}.so")
    need_cxx = _glibcxx_required(runtime) if runtime else None
    if need_cxx:
        have_cxx = _glibcxx_available()
        ok = have_cxx is not None and have_cxx >= need_cxx
        result.runnable &= ok
        result.lines.append(f"libstdc++ GLIBCXX_{_dotted(have_cxx) if have_cxx else '(not found)'}, pythonfmu's "
                            f"runtime needs GLIBCXX_{_dotted(need_cxx)}  " + ("ok" if ok else "TOO OLD"))
    return result


def _library_line(libpython: str, version: str) -> tuple[bool, str]:
    """Whether ``libpython`` loads and is Python ``version``, and the report's verdict."""
    if not libpython or not Path(libpython).is_file():
        return False, "MISSING"
    loaded, problem = _loads(libpython)
    if loaded is None:
        return False, f"DOES NOT LOAD ({problem})"
    if _minor(loaded) != version:
        return False, (f"VERSIONS DIFFER: it is Python {loaded}, the FMU was built for Python {version} "
                       f"(its loader checks lib/python{version} under the home)")
    return True, f"ok (loads: Python {loaded})"


def _home_ok(home, version: str) -> bool:
    stdlib = Path(home or "/nonexistent") / "lib" / f"python{version}"
    return (stdlib / "os.py").is_file() and (stdlib / "lib-dynload").is_dir()


def _settings_for(result: HostCheck, version: str, loader: bool, home_set: str | None) -> None:
    """The lines that name a Python ``version`` found on this machine (loaded first), without
    the home line when ``home_set`` is already that Python's home."""
    other = _python_of(version)
    if other is not None:
        loaded, problem = _loads(other[0])
        if loaded is None or _minor(loaded) != version:
            result.lines.append(f"python{version} on PATH names {other[0]}, which "
                                + (f"does not load ({problem})" if loaded is None else f"is Python {loaded}"))
            other = None
    if other is None:
        result.runnable = False
        result.lines.append(f"no python{version} with a shared libpython that loads: install Python {version} "
                            "(with --enable-shared) and set the lines below to it")
        other = (f"<path of libpython{version}.so.1.0>", "<that Python's sys.base_prefix>")
    lib, prefix = other
    if loader:
        result.settings.append(f"export ADCOSIM_LIBPYTHON={lib}")
        if home_set is None or Path(home_set).resolve() != Path(prefix).resolve():
            result.settings.append(f"export ADCOSIM_PYTHONHOME={prefix}")
    else:
        result.settings += [f"export LD_PRELOAD={lib}", f"export PYTHONHOME={prefix}"]


def _check_standalone(fmu) -> None:
    """:func:`check_binaries` of a standalone FMU (its model identifier from its description)."""
    try:
        name = model_description(fmu).coSimulation.modelIdentifier
        with zipfile.ZipFile(fmu) as z:
            binaries = {n: z.read(n) for n in z.namelist()
                        if n.startswith(("binaries/linux64/", "binaries/x86_64-linux/")) and n.endswith(".so")}
    except (zipfile.BadZipFile, OSError, ValueError, AttributeError) as exc:
        raise HostEnvError(f"{fmu}: not a readable FMU: {' '.join(str(exc).split())[:200]}") from None
    check_binaries(fmu, binaries, name)


def main_host_env(fmu) -> int:
    """CLI entry: print the report and what to set; 0 if the host can run the FMU, else 1."""
    if build_kind(fmu) == "standalone":
        try:
            _check_standalone(fmu)
        except HostEnvError as exc:
            print(f"adcosim host-env: error: {exc}", file=sys.stderr)
            return 2
        print(f"{fmu}: a standalone FMU (C, no Python): its binaries need only the C library "
              "(libc, libm); sources/ has the C to compile it for another platform")
        print("A C host needs: nothing to set")
        return 0
    try:
        check = check_host(fmu)
    except HostEnvError as exc:
        print(f"adcosim host-env: error: {exc}", file=sys.stderr)
        return 2
    for line in check.lines:
        print(line)
    if check.settings:
        print("A C host needs, in its environment:")
        for line in check.settings:
            print(f"  {line}")
    elif check.runnable:
        print("A C host needs: nothing to set (the FMU finds its Python by itself)")
    if not check.runnable:
        print("This machine cannot run the FMU in a C host as it is (see above).")
    return 0 if check.runnable else 1
