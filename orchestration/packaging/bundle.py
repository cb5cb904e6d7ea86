"""Packaging the Python FMUs: hermetic bundles and their native loader.

An FMU carries its own copy of ``fmu_src``, ``fmu_shell`` and ``pythonfmu`` under a package
named after its source fingerprint (:func:`bundle_package`, :func:`rewrite_imports`,
:func:`make_hermetic`), and a small C loader (``loader.c``, compiled by
:func:`compile_loader` for the Python found by :func:`python_for_hosts`) that starts pythonfmu's
runtime in that Python; it also compiles the master's step runner (:func:`compile_step_runner`),
both with the compiler and flags of :mod:`orchestration.packaging.toolchain`. See
docs/ARCHITECTURE.md, "Packaging and runtime of the FMUs".
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

from .toolchain import NATIVE_FLAGS, find_c_compiler

__all__ = ["BUNDLE_SOURCE", "BUNDLED_PACKAGES", "HOST_INFO", "LOADER_SOURCE", "RUNTIME_SUFFIX", "bundle_package", "rewrite_imports",
           "python_for_hosts", "compile_loader", "compile_step_runner", "glibc_required",
           "make_hermetic"]


BUNDLED_PACKAGES = ("fmu_src", "fmu_shell", "pythonfmu")
"""Top-level packages an FMU carries; inside the FMU they live under its own package name."""

HOST_INFO = "adcosim-host.json"
"""File in an FMU's ``resources/``: the Python it was built for and how its binary starts it
(read by ``adcosim host-env``)."""

BUNDLE_SOURCE = Path(__file__).resolve()
"""This module: part of every Python FMU's source fingerprint (it decides what an FMU carries)."""

LOADER_SOURCE = Path(__file__).resolve().parent / "loader.c"
"""The FMUs' Linux binary: a small C loader that starts pythonfmu's runtime in the Python the FMU was built for."""
RUNTIME_SUFFIX = ".pythonfmu.so"
"""pythonfmu's runtime library sits next to the loader as ``<id>.pythonfmu.so``."""

_loader_cache: dict = {}


def bundle_package(fingerprint: str) -> str:
    """Name of the package an FMU's bundled code lives in: ``_adcosim_<fingerprint>``."""
    return f"_adcosim_{fingerprint}"


def rewrite_imports(source: str, package: str, names=BUNDLED_PACKAGES, filename="<source>") -> str:
    """Move absolute imports of the bundled packages under ``package``.

    ``from fmu_src.x import y`` becomes ``from <package>.fmu_src.x import y`` and
    ``import fmu_src.x as m`` becomes ``import <package>.fmu_src.x as m``; relative imports
    are left alone. A plain ``import fmu_src`` (which binds the top-level name) is refused.

    Raises
    ------
    ValueError
        On a plain ``import`` of a bundled package.
    """
    import ast
    import re

    tree = ast.parse(source, filename)
    line_start = [0]
    for line in source.splitlines(keepends=True):
        line_start.append(line_start[-1] + len(line))

    def offset(lineno, col):
        # ast columns are UTF-8 byte offsets
        line = source[line_start[lineno - 1]:line_start[lineno]]
        return line_start[lineno - 1] + len(line.encode("utf-8")[:col].decode("utf-8"))

    edits = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module.split(".")[0] in names:
            pass
        elif isinstance(node, ast.Import) and any(a.name.split(".")[0] in names for a in node.names):
            plain = [a.name for a in node.names if a.name.split(".")[0] in names and a.asname is None]
            if plain:
                raise ValueError(f"{filename}:{node.lineno}: 'import {plain[0]}' binds a bundled package's "
                                 f"top-level name; write 'from {plain[0]} import ...' or 'import ... as ...'")
        else:
            continue
        start, end = offset(node.lineno, node.col_offset), offset(node.end_lineno, node.end_col_offset)
        segment = source[start:end]
        if isinstance(node, ast.ImportFrom):
            top = node.module.split(".")[0]
            new = re.sub(r"^(from\s+(?:\\\s*)?)" + re.escape(top) + r"\b", lambda m: f"{m.group(1)}{package}.{top}",
                         segment, count=1)
        else:
            # only the dotted names before "as", not the aliases
            new = re.sub(r"(?<![\w.])(" + "|".join(re.escape(n) for n in names) + r")((?:\.\w+)*\s+as\b)",
                         lambda m: f"{package}.{m.group(1)}{m.group(2)}", segment)
        edits.append((start, end, new))
    for start, end, new in sorted(edits, reverse=True):
        source = source[:start] + new + source[end:]
    return source


def _c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8, every byte outside printable ASCII escaped)."""
    out = []
    for byte in text.encode("utf-8"):
        ch = chr(byte)
        if ch in '"\\' or not 32 <= byte < 127:
            out.append(f"\\{byte:03o}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def python_for_hosts() -> dict:
    """The Python this build records for C hosts: version, libpython and home.

    ``libpython`` is the shared library this interpreter runs on (its ``INSTSONAME``, as
    mapped in this process or found in ``LIBDIR`` or the multiarch library directory), or
    None when there is no shared libpython.
    ``home`` is ``sys.base_prefix`` (a venv's base Python: the FMU carries what it imports
    beyond the standard library).
    """
    import sysconfig

    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    found = None
    if ".so" in soname:  # not "libpython3.x.a"; a static interpreter's distribution may ship the .so
        try:
            with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
                mapped = {line.split(None, 5)[5].strip() for line in maps if len(line.split(None, 5)) == 6}
            found = next((p for p in sorted(mapped) if os.path.basename(p) == soname), None)
        except OSError:
            pass
        if found is None:
            dirs = [sysconfig.get_config_var("LIBDIR") or ""]
            multiarch = sysconfig.get_config_var("MULTIARCH")
            if multiarch:
                dirs += [f"/usr/lib/{multiarch}", f"/lib/{multiarch}"]
            found = next((str(Path(d) / soname) for d in dirs if d and (Path(d) / soname).is_file()), None)
    return {"python_version": version, "libpython": found, "soname": soname or None, "home": sys.base_prefix}


def compile_loader(python: dict):
    """Compile the loader (``loader.c``) for ``python``; path of the shared library.

    Compiled once per process and Python; None (with the reason) if no compiler is found,
    the Python has no shared libpython, or the compiler fails.

    Returns
    -------
    tuple
        ``(path or None, reason or None)``.
    """
    import hashlib
    import subprocess

    if sys.platform != "linux":
        return None, f"the native loader is built on Linux only (this is {sys.platform})"
    if not python["libpython"]:
        return None, (f"this Python has no shared libpython ({python['soname'] or 'Py_ENABLE_SHARED=0'}); "
                      "C hosts need one")
    compiler = find_c_compiler()
    if compiler is None:
        return None, "no C compiler (cc or gcc on PATH, or $CC)"
    config = (f"#define ADCOSIM_LIBPYTHON_DEFAULT {_c_string(python['libpython'])}\n"
              f"#define ADCOSIM_PYTHONHOME_DEFAULT {_c_string(python['home'])}\n"
              f"#define ADCOSIM_PYTHON_VERSION {_c_string(python['python_version'])}\n")
    key = hashlib.sha256((" ".join(compiler) + config).encode() + LOADER_SOURCE.read_bytes()).hexdigest()[:16]
    if key in _loader_cache:
        return _loader_cache[key], None
    import atexit
    import shutil

    work = Path(tempfile.mkdtemp(prefix="adcosim-loader-"))
    atexit.register(shutil.rmtree, work, True)
    (work / "adcosim_loader_config.h").write_text(config)
    out = work / "loader.so"
    cmd = [*compiler, *NATIVE_FLAGS, "-fvisibility=hidden", "-Wl,-z,nodelete", f"-I{work}", "-o", str(out), str(LOADER_SOURCE), "-ldl", "-lpthread"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return None, f"the C compiler failed to run ({exc})"
    if proc.returncode != 0 or not out.is_file():
        first = (proc.stderr.strip().splitlines() or ["no output"])[0]
        return None, f"the C compiler failed on {LOADER_SOURCE.name}: {first}"
    _loader_cache[key] = out
    return out, None


def compile_step_runner(source: Path, target: Path) -> str | None:
    """Compile the master's step runner (``native/steps.c``) to ``target``, atomically.

    It is loaded into the running Python (:mod:`orchestration.cosim.native_steps`), whose C-API
    functions it calls; nothing is linked. Returns None, or the reason it could not be built
    (then the master's Python body runs).
    """
    import subprocess

    compiler = find_c_compiler()
    if compiler is None:
        return "no C compiler (cc or gcc on PATH, or $CC)"
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".steps-", suffix=".so", dir=target.parent)
    os.close(fd)
    cmd = [*compiler, *NATIVE_FLAGS, "-o", tmp, str(source)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if proc.returncode != 0:
            return f"the C compiler failed on {source.name}: " + \
                (proc.stderr.strip().splitlines() or ["no output"])[0]
        os.replace(tmp, target)
        return None
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"the C compiler failed to run ({exc})"
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def glibc_required(data: bytes):
    """The highest ``GLIBC_x.y`` symbol version named in a Linux binary, as ``(x, y)``, or None."""
    import re

    versions = [tuple(map(int, m)) for m in re.findall(rb"GLIBC_(\d+)\.(\d+)", data)]
    return max(versions) if versions else None


_warned = set()


def make_hermetic(fmu: Path, name: str) -> None:
    """Repackage pythonfmu's FMU in place: own package names, own slave module, the loader.

    - The bundled ``fmu_src``, ``fmu_shell`` and ``pythonfmu`` move under
      ``resources/_adcosim_<fp>/`` and every absolute import of them is rewritten; the slave
      script becomes ``<script>_<fp>.py`` (named in ``slavemodule.txt``). ``<fp>`` hashes the
      model identifier and everything in ``resources/``, so FMUs of other models or builds
      never share a module, whatever the host imported before. The package's ``__init__``
      imports at once every bundled module the slave script reaches (:func:`_import_closure`),
      so nothing is imported later from an extraction directory the host may have removed.
    - On Linux, ``binaries/linux64/<id>.so`` becomes the native loader and pythonfmu's runtime
      moves to ``<id>.pythonfmu.so`` (plain pythonfmu binary, with a warning, when no loader
      can be compiled).
    - ``resources/adcosim-host.json`` records the Python and what the binary needs.
    """
    import hashlib
    import json
    import zipfile

    with zipfile.ZipFile(fmu) as z:
        entries = [(info, z.read(info)) for info in z.infolist() if not info.is_dir()]
    files = {info.filename: data for info, data in entries}
    module = files["resources/slavemodule.txt"].decode().strip()
    digest = hashlib.sha256(f"{name}\n".encode())
    for path in sorted(files):
        if path.startswith("resources/"):
            digest.update(path.encode() + b"\0" + files[path] + b"\0")
    fingerprint = digest.hexdigest()[:16]
    package = bundle_package(fingerprint)
    slave_module = f"{module}_{fingerprint}"

    out = _rehome_resources(files, name, module, package, slave_module, fingerprint)
    python = python_for_hosts()
    runtime_name = f"binaries/linux64/{name}.so"
    loader = None
    if runtime_name in out:
        loader, reason = compile_loader(python)
        if loader is None and reason not in _warned:
            _warned.add(reason)
            print(f"adcosim build: warning: {reason}: the FMUs keep pythonfmu's Linux binary, which a C host "
                  "loads only with LD_PRELOAD=<libpython> and PYTHONHOME=<its prefix>", file=sys.stderr)
    if loader is not None:
        out[f"binaries/linux64/{name}{RUNTIME_SUFFIX}"] = out[runtime_name]
        out[runtime_name] = loader.read_bytes()
    info = {
        "model": name,
        "fingerprint": fingerprint,
        "package": package,
        "slave_module": slave_module,
        "python_version": python["python_version"],
        "libpython": python["libpython"],
        "home": python["home"],
        "loader": loader is not None,
    }
    out[f"resources/{HOST_INFO}"] = (json.dumps(info, indent=2) + "\n").encode()

    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(out):
            zi = zipfile.ZipInfo(path, date_time=(2020, 1, 1, 0, 0, 0))
            zi.compress_type = zipfile.ZIP_DEFLATED
            zi.external_attr = (0o755 if path.startswith("binaries/") else 0o644) << 16
            z.writestr(zi, out[path])


def _import_closure(sources: dict, script: str, bundled: set) -> set:
    """The bundled modules (dotted, e.g. ``fmu_src.plant``) the slave ``script`` imports, at any
    depth, counting imports inside functions too: what its FMU imports eagerly at load.

    ``sources`` maps the FMU's member paths (``resources/fmu_src/plant.py``) to their bytes.
    A module of the bundle that nothing reaches stays in the zip (its sources travel along)
    but is not imported.
    """
    import ast

    def module_path(dotted):
        for candidate in (f"resources/{dotted.replace('.', '/')}.py",
                          f"resources/{dotted.replace('.', '/')}/__init__.py"):
            if candidate in sources:
                return candidate
        return None

    def imported(path, dotted):
        package = dotted if path.endswith("__init__.py") else dotted.rpartition(".")[0]
        for node in ast.walk(ast.parse(sources[path].decode("utf-8"), filename=path)):
            if isinstance(node, ast.Import):
                yield from (alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parent = package.split(".")
                    parent = parent[:len(parent) - (node.level - 1)]
                    base = ".".join(parent + ([base] if base else []))
                yield base
                yield from (f"{base}.{alias.name}" for alias in node.names)

    seen: set = set()
    todo = [(script, "")]
    while todo:
        path, dotted = todo.pop()
        for name in imported(path, dotted):
            parts = name.split(".")
            for i in range(1, len(parts) + 1):  # a module imports its packages' __init__ first
                prefix = ".".join(parts[:i])
                if prefix in bundled and prefix not in seen and module_path(prefix):
                    seen.add(prefix)
                    todo.append((module_path(prefix), prefix))
    return seen


def _rehome_resources(files: dict, name: str, module: str, package: str, slave_module: str,
                      fingerprint: str) -> dict:
    """The FMU's members with the bundled packages moved under ``resources/<package>/``, their
    imports rewritten, the slave script renamed ``<slave_module>.py`` and the package's
    ``__init__`` importing every bundled module the script needs (see :func:`make_hermetic`)."""
    out = {}
    bundled_modules = []
    for path, data in files.items():
        parts = path.split("/")
        if parts[0] != "resources" or len(parts) < 2:
            out[path] = data
            continue
        if parts[1] in BUNDLED_PACKAGES and len(parts) > 2:
            if "__pycache__" in parts:
                continue
            new_path = "/".join(["resources", package] + parts[1:])
            if path.endswith(".py"):
                data = rewrite_imports(data.decode("utf-8"), package, filename=path).encode("utf-8")
                if parts[1] != "pythonfmu":  # pythonfmu's __init__ imports what the runtime needs
                    dotted = ".".join(parts[1:])[:-3]
                    bundled_modules.append(dotted.removesuffix(".__init__"))
            out[new_path] = data
        elif path == f"resources/{module}.py":
            out[f"resources/{slave_module}.py"] = rewrite_imports(data.decode("utf-8"), package,
                                                                  filename=path).encode("utf-8")
        elif path == "resources/slavemodule.txt":
            out[path] = slave_module.encode()
        else:
            out[path] = data
    sources = {path: data for path, data in files.items() if path.endswith(".py")}
    needed = _import_closure(sources, f"resources/{module}.py", set(bundled_modules))
    imports = "".join(f"_import_module(__name__ + {m!r})\n" for m in ["." + x for x in sorted(needed)]
                      + [".pythonfmu"])
    out[f"resources/{package}/__init__.py"] = (
        f'"""The code FMU {name} carries (adcosim build {fingerprint}); see docs/ARCHITECTURE.md."""\n\n'
        "from importlib import import_module as _import_module\n\n" + imports).encode()
    return out
