"""Build the adcosim FMUs (the catalog, :data:`fmu_src.models.MODELS`) with pythonfmu and validate them with fmpy.

Each FMU carries its slave script and the ``fmu_src`` and ``fmu_shell`` packages in its
``resources/``, and pythonfmu's runtime library in ``binaries/``. An FMU is written
atomically (built under a temporary name in the output directory, then renamed), so a
failed or interrupted build never leaves a half-written ``.fmu`` behind, and then checked
with :func:`fmpy.validation.validate_fmu`; any problem raises :class:`BuildError`.

Building twice gives the same ``modelDescription.xml`` apart from ``guid`` and
``generationDateAndTime``.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

from fmu_src.models import MODELS

from .errors import ScenarioError
from .outputs import folder

__all__ = ["FMU_SCRIPTS", "FMU_OPTIONS", "BuildError", "build_fmu", "build_fmus", "build_script_fmu", "ensure_fmus",
           "source_fingerprint"]

_ROOT = Path(__file__).resolve().parent.parent

FMU_SCRIPTS = {m.identifier: _ROOT / m.script for m in MODELS}
"""Model identifier -> slave script (from the catalog, :data:`fmu_src.models.MODELS`)."""

PROJECT_PACKAGES = (_ROOT / "fmu_src", _ROOT / "fmu_shell")
"""Packages copied into every FMU's ``resources/``."""

BUILD_OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}
"""pythonfmu model options of every FMU (the ``handle-state`` and ``serialize-state`` switches)."""

FMU_OPTIONS = {m.identifier: {"canHandleVariableCommunicationStepSize": False} for m in MODELS if m.fixed_grid}
"""Per-FMU pythonfmu options, from the catalog (:attr:`fmu_src.models.Model.fixed_grid`): the
plant fixes its internal RK4 grid at the first step, so later steps must be multiples of it (it
refuses others); the other FMUs take any step."""


class BuildError(RuntimeError):
    """An FMU could not be built, or the built FMU does not validate.

    Parameters
    ----------
    name : str
        Model identifier.
    problems : list of str
        What went wrong (fmpy's validation messages, or the builder's error).
    """

    def __init__(self, name: str, problems):
        self.name = name
        self.problems = list(problems)
        listing = "\n  ".join(self.problems)
        super().__init__(f"FMU {name!r} failed to build or validate:\n  {listing}")


def build_fmu(name: str, out_dir="build/fmus") -> Path:
    """Build and validate one FMU of the registry.

    Parameters
    ----------
    name : str
        A key of :data:`FMU_SCRIPTS`.
    out_dir : str or pathlib.Path
        Directory for ``<name>.fmu`` (created if missing).

    Returns
    -------
    pathlib.Path
        The FMU file.

    Raises
    ------
    KeyError
        Unknown name.
    BuildError
        pythonfmu failed, or fmpy's validation reported a problem.
    """
    return build_script_fmu(FMU_SCRIPTS[name], name, out_dir, FMU_OPTIONS.get(name, {}))


def build_script_fmu(script, name: str, out_dir, options=None) -> Path:
    """Build and validate the FMU of one slave script: the one build path of every FMU.

    Parameters
    ----------
    script : pathlib.Path
        The slave script (its slave class is the model identifier ``name``).
    name : str
        Model identifier; the FMU is written to ``out_dir/<name>.fmu``.
    out_dir : str or pathlib.Path
        Directory for the FMU (created if missing).
    options : dict, optional
        pythonfmu model options added to :data:`BUILD_OPTIONS`.

    Returns
    -------
    pathlib.Path
        The FMU file, written atomically.

    Raises
    ------
    BuildError
        pythonfmu failed, or fmpy's validation reported a problem.
    """
    from fmpy.validation import validate_fmu
    from pythonfmu import FmuBuilder

    script = Path(script)
    out_dir = Path(out_dir)
    folder.check_own_folder(out_dir, "--fmus", FINGERPRINT_FILE, [f"{n}.fmu" for n in FMU_SCRIPTS])
    target = out_dir / f"{name}.fmu"
    folder.claim(target)  # never over an FMU adcosim did not write
    fd, tmp_name = tempfile.mkstemp(prefix=f".{name}-", suffix=".fmu", dir=out_dir)
    os.close(fd)
    tmp = Path(tmp_name)
    saved_path = list(sys.path)
    saved_module = sys.modules.get(script.stem)
    try:
        try:
            options = {**BUILD_OPTIONS, **(options or {})}
            FmuBuilder.build_FMU(script, dest=tmp, project_files=PROJECT_PACKAGES, **options)
        except Exception as exc:
            raise BuildError(name, [f"pythonfmu: {exc!r}"]) from exc
        finally:
            # the builder puts the script directory on sys.path and imports the script as a
            # top-level module; undo both so a later FMU load imports its own resources
            sys.path[:] = saved_path
            if saved_module is None:
                sys.modules.pop(script.stem, None)
            else:
                sys.modules[script.stem] = saved_module
        try:
            _make_hermetic(tmp, name)
        except ValueError as exc:
            raise BuildError(name, [str(exc)]) from exc
        problems = validate_fmu(str(tmp))
        if problems:
            raise BuildError(name, problems)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
        folder.record(target)
    finally:
        if tmp.exists():
            tmp.unlink()
    return target


def build_fmus(out_dir="build/fmus", names=None, option: str = "--fmus") -> dict[str, Path]:
    """Build and validate the adcosim FMUs.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        Output directory, created if missing; existing FMUs there are replaced.
    names : iterable of str, optional
        Model identifiers to build (default: all of :data:`FMU_SCRIPTS`).
    option : str
        The option that named ``out_dir``, for a refusal (:class:`ScenarioError`: not a
        folder adcosim owns).

    Returns
    -------
    dict
        Model identifier -> path of the built ``.fmu``, in the order built.

    Raises
    ------
    BuildError
        On the first FMU that fails to build or validate.
    """
    names = list(FMU_SCRIPTS) if names is None else list(names)
    unknown = [n for n in names if n not in FMU_SCRIPTS]
    if unknown:
        raise KeyError(f"unknown FMU(s) {unknown}; known: {sorted(FMU_SCRIPTS)}")
    out_dir = Path(out_dir)
    folder.check_own_folder(out_dir, option, FINGERPRINT_FILE, [f"{n}.fmu" for n in FMU_SCRIPTS])
    with folder.FolderLock(out_dir, option, wait=True):
        return _build_locked(out_dir, names)


def _build_locked(out_dir: Path, names) -> dict[str, Path]:
    built = {name: build_fmu(name, out_dir) for name in names}
    if set(names) == set(FMU_SCRIPTS):
        stamp = out_dir / FINGERPRINT_FILE
        folder.claim(stamp)
        stamp.write_text(source_fingerprint() + "\n")
        folder.record(stamp)
    return built


FINGERPRINT_FILE = ".adcosim-source"
"""File in the FMU directory holding the :func:`source_fingerprint` the FMUs were built from."""


def source_fingerprint() -> str:
    """SHA-256 over the sources an FMU carries (core, shell, slave scripts), pythonfmu's version,
    the packaging (this module, the loader's C source) and the Python recorded for C hosts.

    FMUs built from other sources are stale: :func:`ensure_fmus` rebuilds them.
    """
    import hashlib
    import json

    import pythonfmu

    digest = hashlib.sha256(f"pythonfmu {pythonfmu.__version__}\n".encode())
    digest.update(json.dumps(python_for_hosts(), sort_keys=True).encode())
    files = (sorted(FMU_SCRIPTS.values()) + sorted(p for pkg in PROJECT_PACKAGES for p in pkg.glob("*.py"))
             + [Path(__file__).resolve(), LOADER_SOURCE])
    for path in files:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def ensure_fmus(out_dir="build/fmus", build: bool = True, check=None) -> dict[str, Path]:
    """The FMUs in ``out_dir``, built first if any is missing or was built from other sources.

    Builds go only into a folder adcosim owns (new, empty, or made by adcosim:
    :func:`orchestration.outputs.folder.check_own_folder`), never over a file it did not write,
    one build at a time (a second waits for the first, then finds the FMUs built).

    Parameters
    ----------
    build : bool
        False: refuse missing or stale FMUs instead of building them (``adcosim resume``).
    check : callable, optional
        ``check(fmus)`` (model identifier -> path) on freshly built FMUs before they are put
        into ``out_dir``: the FMUs are built in a private temporary folder, so a check that
        refuses (the scenario) leaves ``out_dir`` as it was.

    Returns
    -------
    dict
        Model identifier -> path.

    Raises
    ------
    ScenarioError
        The folder is not adcosim's, or (``build=False``) the FMUs are missing or stale.
    """
    out_dir = Path(out_dir)
    paths = {name: out_dir / f"{name}.fmu" for name in FMU_SCRIPTS}
    fingerprint = source_fingerprint()

    def current() -> bool:
        stamp = out_dir / FINGERPRINT_FILE
        return stamp.is_file() and stamp.read_text().strip() == fingerprint and all(p.is_file() for p in paths.values())

    if current():
        return paths
    if not build:
        raise ScenarioError("--fmus", str(out_dir), "does not hold the FMUs of these sources (missing or stale); "
                            "nothing built (build them with: adcosim build --out DIR)")
    folder.check_own_folder(out_dir, "--fmus", FINGERPRINT_FILE, [f"{n}.fmu" for n in FMU_SCRIPTS])
    with folder.temporary_folder("adcosim-build-") as staging:  # a killed build's: removed by the next
        staged = _build_locked(Path(staging), list(FMU_SCRIPTS))
        if check is not None:
            check(staged)  # a refusal: nothing is put into out_dir
        with folder.FolderLock(out_dir, "--fmus", wait=True):
            if not current():  # else built meanwhile by another process
                _install(Path(staging), out_dir, list(staged.values()) + [Path(staging) / FINGERPRINT_FILE])
    return paths


def fmu_file(name_or_path, fmu_dir="build/fmus") -> Path:
    """An FMU given as a path to an ``.fmu``, or as a model identifier: its FMU in ``fmu_dir``
    (built there if missing)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    candidate = Path(fmu_dir) / f"{name_or_path}.fmu"
    if candidate.is_file():
        return candidate
    if name_or_path not in FMU_SCRIPTS:
        raise ScenarioError(str(name_or_path), "", f"no such FMU file, and not a model identifier ({', '.join(FMU_SCRIPTS)})")
    return ensure_fmus(fmu_dir)[name_or_path]


def _install(staging: Path, out_dir: Path, files) -> None:
    """Copy the built files into ``out_dir``, each atomically and only over adcosim's own, the
    fingerprint last (until it is there, the FMUs count as stale)."""
    for source in files:
        target = out_dir / source.name
        folder.claim(target)
        fd, tmp = tempfile.mkstemp(prefix=f".{source.stem}-", suffix=source.suffix, dir=out_dir)
        try:
            with os.fdopen(fd, "wb") as stream, open(source, "rb") as data:
                shutil.copyfileobj(data, stream)
            os.chmod(tmp, 0o644)
            os.replace(tmp, target)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        folder.record(target)


# -- hermetic packaging and the native loader ----------------------------------------------

BUNDLED_PACKAGES = ("fmu_src", "fmu_shell", "pythonfmu")
"""Top-level packages an FMU carries; inside the FMU they live under its own package name."""

HOST_INFO = "adcosim-host.json"
"""File in an FMU's ``resources/``: the Python it was built for and how its binary starts it
(read by ``adcosim host-env``)."""

LOADER_SOURCE = Path(__file__).resolve().parent / "cosim" / "native" / "loader.c"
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


def find_c_compiler():
    """The system C compiler: ``$CC`` if set, else ``cc`` or ``gcc`` on PATH; None if none."""
    import shlex
    import shutil

    if os.environ.get("CC"):
        words = shlex.split(os.environ["CC"])
        return words if words and shutil.which(words[0]) else None
    for name in ("cc", "gcc"):
        found = shutil.which(name)
        if found:
            return [found]
    return None


def compile_loader(python: dict):
    """Compile the loader (``native/loader.c``) for ``python``; path of the shared library.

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
    cmd = [*compiler, "-O2", "-std=gnu11", "-shared", "-fPIC", "-fvisibility=hidden", "-Wall",
           "-Wl,-z,nodelete", f"-I{work}", "-o", str(out), str(LOADER_SOURCE), "-ldl", "-lpthread"]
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
    cmd = [*compiler, "-O2", "-std=gnu11", "-shared", "-fPIC", "-Wall", "-o", tmp, str(source)]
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


def _make_hermetic(fmu: Path, name: str) -> None:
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
    ``__init__`` importing every bundled module the script needs (see :func:`_make_hermetic`)."""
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
