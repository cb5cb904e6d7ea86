"""Building standalone FMUs: the generated model part, the FMI layer written once, a compiled
library per platform, the sources, and a model description derived from the Python FMU's.

A standalone FMU is the second build of a model whose first build is the pythonfmu FMU: the
same slave class gives both (:mod:`orchestration.standalone.generate` traces it into C, and its
``to_xml`` gives the model description, with the same variables, value references, units,
start values, descriptions and model structure). The description then says what differs:
``needsExecutionTool="false"``, the ``<SourceFiles>`` of ``sources/``, and on each String
parameter that the build fixed its value.

The FMU is assembled in a temporary folder and written into place atomically at the end,
so a failed build (a model that cannot be generated, no compiler, a platform not supported)
leaves nothing half-written.
"""

import functools
import hashlib
import json
import shutil
import zipfile
from pathlib import Path

from fmu_src.models import CATALOG, MODELS

from ..build import BUILD_OPTIONS, FINGERPRINT_FILE, FMU_OPTIONS, _ROOT, ensure_fmus
from ..errors import ScenarioError
from ..outputs import folder
from ..outputs.results import atomic_write, atomic_write_text
from ..packaging.toolchain import (LIBRARY_SUFFIX, TOOLCHAIN_SOURCE, check_fmi_platforms, compile_shared_library,
                                   compiler_for)
from .generate import TraceError, generate_model, load_slave_class

__all__ = ["STANDALONE_MODELS", "DEFAULT_OUT", "build_standalone", "build_standalone_fmus", "StandaloneError",
           "RUNTIME_SOURCES", "with_strings", "resolve_standalone_variant", "ensure_standalone", "select_fmus", "FmuSource", "standalone_dir", "build_kind"]

C_DIR = Path(__file__).resolve().parent / "c"
CORE_SOURCES = ("adcosim_runtime.c", "adcosim_model.h", "adcosim_line.h")
"""The C written once that every build has: the instance core and its interface."""

RUNTIME_SOURCES = (*CORE_SOURCES, "fmi2_layer.c", "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
"""The C written once of an FMI 2.0 build: the core, the FMI 2.0 layer and the FMI 2.0 headers
(an FMI 3.0 build has the FMI 3.0 layer and headers instead: :mod:`orchestration.standalone.fmi3`)."""

COMPILED = ("model.c", "adcosim_runtime.c", "fmi2_layer.c")
"""The translation units of an FMI 2.0 build: exactly the ``.c`` files of its ``sources/``."""

STANDALONE_MODELS = tuple(m.identifier for m in MODELS if m.python_only is None)
"""Catalog models with a standalone build (the catalog's ``python_only`` says why a model has
none: the neural baseline's initial weights come from Python's random generator seeded by
Integer parameters, and its sigmoids branch per hidden node, 2^20 ways through one output
evaluation for the tracer)."""

DEFAULT_OUT = "build/standalone"
"""Where ``adcosim build --standalone`` writes, beside ``build/fmus``."""

GENERATOR_FILES = tuple(Path(__file__).resolve().parent / name
                        for name in ("trace.py", "emit.py", "generate.py", "build.py")) + (TOOLCHAIN_SOURCE,)
"""The generator's files (the toolchain among them: its flags decide the binaries), fingerprinted."""


class StandaloneError(ScenarioError):
    """A model that has no standalone build, or whose Python cannot be generated as C."""

    def __init__(self, what, problem):
        super().__init__(what, "", problem)


def _model_description(slave, identifier, options, strings, sources, platforms):
    from xml.etree.ElementTree import SubElement, indent  # a build's: not loaded by every command

    root = slave.to_xml(options)
    root.set("generationTool", "adcosim standalone C (generated from the Python model)")
    root.set("description", root.get("description", "") + "; standalone C build (no Python needed)")
    cs = root.find("CoSimulation")
    cs.set("needsExecutionTool", "false")
    cs.set("canBeInstantiatedOnlyOncePerProcess", "false")
    cs.set("canNotUseMemoryManagementFunctions", "true")
    for key in ("canGetAndSetFMUstate", "canSerializeFMUstate"):
        cs.set(key, "true")
    files = SubElement(cs, "SourceFiles")
    for name in sources:
        if name.endswith(".c"):
            SubElement(files, "File", name=name)
    variables = root.find("ModelVariables")
    for element in variables:
        if element.find("String") is not None and element.get("causality") == "parameter":
            name = element.get("name")
            values = sorted({v[name] for v in strings})
            shown = " or ".join(repr(v) for v in values)
            element.set("description", element.get("description", "")
                        + f" [standalone build: fixed to {shown}; another value is refused at initialization,"
                          " build again to change it]")
    indent(root)
    return root


def with_strings(slave_cls, strings):
    """``slave_cls`` with ``strings`` (String parameter name -> text) as its start values: the
    values a standalone build fixes (the class keeps its name: the model identifier)."""
    fixed = dict(strings or {})
    if not fixed:
        return slave_cls

    def __init__(self, **kwargs):
        slave_cls.__init__(self, **kwargs)
        for name, text in fixed.items():
            self._store[self.vr_of(name)] = text

    return type(slave_cls.__name__, (slave_cls,), {"__init__": __init__, "__module__": slave_cls.__module__})


ENUMERATED_STRINGS = {m.identifier: m.string_variants for m in MODELS if m.string_variants}
"""String parameters whose every allowed value is built (variants), per model."""


@functools.lru_cache(maxsize=None)
def _probe(identifier):
    """A slave of the catalog model ``identifier`` with its start values, read only (once per
    process: a study resolves its variant per case)."""
    return load_slave_class(CATALOG[identifier].script, identifier)(instance_name="adcosim-standalone")


def resolve_standalone_variant(identifier, strings, fmu_dir):
    """The standalone FMU of a catalog model with its String parameters fixed to ``strings``:
    the plain build of :func:`ensure_standalone` when they are its own (or enumerated),
    else one built once into ``fmu_dir/variants/<fingerprint>/``."""
    fixed = {k: v for k, v in strings.items() if k not in ENUMERATED_STRINGS.get(identifier, ())}
    plain = Path(fmu_dir) / f"{identifier}.fmu"
    probe = _probe(identifier)
    if all(probe._store[probe.vr_of(k)] == v for k, v in fixed.items()):
        return plain
    slave_cls = load_slave_class(CATALOG[identifier].script, identifier)
    key = json.dumps(sorted(fixed.items()))
    digest = hashlib.sha256((generator_fingerprint() + identifier + key).encode()).hexdigest()[:16]
    path = Path(fmu_dir) / "variants" / digest / f"{identifier}.fmu"
    if not path.is_file():
        build_standalone(identifier, path.parent, slave_cls=with_strings(slave_cls, fixed))
    return path


def build_standalone(identifier, out_dir=DEFAULT_OUT, platforms=("linux64",), slave_cls=None, name=None,
                     options=None, fmi_version="2.0", starts=None):
    """Build the standalone FMU of ``identifier`` into ``out_dir``; its path.

    Parameters
    ----------
    identifier : str
        A model of :data:`STANDALONE_MODELS`, or any identifier with ``slave_cls`` (a shaped FMU).
    out_dir : path-like
        Output folder (created).
    platforms : sequence of str
        Of :data:`orchestration.packaging.toolchain.PLATFORMS`.
    slave_cls : type, optional
        The slave class (default: the catalog's slave script).
    name : str, optional
        File name of the FMU without ``.fmu`` (default ``identifier``).
    options : dict, optional
        Model-description options (default: those of the catalog model's Python FMU).
    fmi_version : {"2.0", "3.0"}
        The FMI version of the one FMI layer's build (:mod:`orchestration.standalone.fmi3`).
    starts : dict, optional
        A catalog model's start values (parameter -> float or text; Strings compiled in).

    Raises
    ------
    StandaloneError
        The model has no standalone build or cannot be generated.
    orchestration.packaging.toolchain.ToolchainError
        No compiler, or a platform not supported.
    """
    check_fmi_platforms(platforms, fmi_version)  # FMI 2.0 has no ARM folder
    for platform in platforms:
        compiler_for(platform)  # no compiler: refuse before anything is generated or written
    if slave_cls is None:
        if identifier not in STANDALONE_MODELS:
            model = CATALOG.get(identifier)
            why = model.python_only if model is not None and model.python_only else "it has no standalone build yet"
            raise StandaloneError(identifier, f"{identifier} is not available as a standalone FMU ({why}); "
                                  f"standalone models: {', '.join(STANDALONE_MODELS)}")
        slave_cls = with_strings(load_slave_class(CATALOG[identifier].script, identifier), starts)
    try:
        generated = generate_model(slave_cls, identifier)
    except (TraceError, ArithmeticError, ValueError) as exc:  # e.g. a constant log(-1) in an expression
        raise StandaloneError(identifier, f"cannot generate C for {identifier}: {exc}") from None
    probe = slave_cls(instance_name="adcosim-standalone")
    options = dict(BUILD_OPTIONS, **(FMU_OPTIONS.get(identifier, {}) if options is None else options))
    sources = ["model.c", "adcosim_config.h", *(RUNTIME_SOURCES if fmi_version == "2.0" else CORE_SOURCES)]
    root = _model_description(probe, identifier, options, generated.variants, sources, platforms)
    guid = "{" + hashlib.sha256(generated.source.encode() + identifier.encode()).hexdigest()[:32] + "}"
    root.set("guid", guid)
    fmi3 = _fmi3_build(fmi_version, root, identifier)  # FMI 3.0: its description, sources, exports
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{name or identifier}.fmu"
    with folder.temporary_folder(f".{identifier}-", out_dir) as tmp:  # a killed build's: removed by the next
        tree = Path(tmp) / "fmu"
        src = tree / "sources"
        src.mkdir(parents=True)
        (src / "model.c").write_text(generated.source + f'\nconst char *const ADC_GUID = "{guid}";\n')
        (src / "adcosim_config.h").write_text(generated.config)
        compiled, folders, exported = _write_layer(tree, src, root, fmi3, platforms)
        _compile(Path(tmp), tree, [src / f for f in compiled], src, identifier, folders, exported)
        files = sorted(path for path in tree.rglob("*") if path.is_file())

        def fill(stream):
            with zipfile.ZipFile(stream, "w", zipfile.ZIP_DEFLATED) as z:
                for path in files:
                    z.write(path, path.relative_to(tree).as_posix())

        atomic_write(target, fill)
    return target


def _write_layer(tree, src, root, fmi3, platforms):
    """The C written once and the model description of the build's FMI version into the FMU's
    folder ``tree``; ``(translation units, binaries/ folder per platform, exported prefix)``."""
    from xml.etree.ElementTree import tostring

    if fmi3 is not None:
        for file in CORE_SOURCES:
            shutil.copyfile(C_DIR / file, src / file)
        return fmi3.write(tree, src, platforms)
    for file in RUNTIME_SOURCES:
        shutil.copyfile(C_DIR / file, src / file)
    shutil.copyfile(C_DIR / "LICENSE-fmi-headers.txt", src / "LICENSE-fmi-headers.txt")
    (tree / "modelDescription.xml").write_bytes(b'<?xml version="1.0" encoding="UTF-8"?>\n'
                                                + tostring(root, encoding="utf-8"))
    return COMPILED, dict(zip(platforms, platforms)), "fmi2"


def _compile(work, tree, sources, src, identifier, folders, exported):
    """Compile each platform's library outside the FMU's tree (``work/lib``: the writer's
    bookkeeping stays there) and move it into ``binaries/<folder>/``."""
    for platform, name in folders.items():
        library = work / "lib" / platform / f"{identifier}{LIBRARY_SUFFIX[platform]}"
        built = compile_shared_library(sources, [src], library, platform, exported=exported)
        target = tree / "binaries" / name / built.name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(built, target)


def build_standalone_fmus(out_dir=DEFAULT_OUT, names=None, platforms=("linux64",), fmi_version="2.0"):
    """Build the standalone FMUs (default: all of :data:`STANDALONE_MODELS`) for FMI
    ``fmi_version`` ("2.0" or "3.0"); ``{name: path}``. Only into a folder adcosim owns (new,
    empty, or made by adcosim: :func:`orchestration.outputs.folder.check_own_folder`), as the
    Python FMUs' build."""
    for platform in platforms:
        compiler_for(platform)
    names = names or STANDALONE_MODELS
    folder.check_own_folder(out_dir, "--out", FINGERPRINT_FILE, [f"{name}.fmu" for name in names])
    return {name: build_standalone(name, out_dir, platforms, fmi_version=fmi_version) for name in names}


def _fmi3_build(fmi_version, root, identifier):
    """The FMI 3.0 part of a build (:class:`orchestration.standalone.fmi3.Fmi3Build`), None for FMI 2.0."""
    if fmi_version == "2.0":
        return None
    from .fmi3 import Fmi3Build  # its XML writer: loaded by a build, not by every command

    return Fmi3Build(fmi_version, root, identifier)


def standalone_dir(fmu_dir):
    """The standalone builds that go with the Python FMUs in ``fmu_dir``: ``standalone/`` beside
    it (``build/fmus`` -> ``build/standalone``)."""
    return Path(fmu_dir).resolve().parent / "standalone"


def ensure_standalone(out_dir=DEFAULT_OUT):
    """The standalone FMUs in ``out_dir``, built first if any is missing or the generator, the
    C layer or the core changed since; ``{model identifier: path}``."""
    out_dir = Path(out_dir)
    stamp = out_dir / FINGERPRINT_FILE
    fingerprint = generator_fingerprint()
    paths = {name: out_dir / f"{name}.fmu" for name in STANDALONE_MODELS}
    if stamp.is_file() and stamp.read_text().strip() == fingerprint and all(p.is_file() for p in paths.values()):
        return paths
    built = build_standalone_fmus(out_dir)
    atomic_write_text(stamp, fingerprint + "\n")
    return built


class FmuSource(str):
    """An FMU folder (what ``--fmus`` names) that also says which build of the models to use.

    A ``str`` (every command passes its ``fmu_dir`` down unchanged), with ``standalone``:
    :func:`select_fmus` then takes the standalone build of every model that has one.
    """

    def __new__(cls, path, standalone=False):
        self = super().__new__(cls, str(path))
        self.standalone = bool(standalone)
        return self


def select_fmus(fmu_dir="build/fmus", standalone=None, *, build: bool = True, check=None):
    """The FMU of every built-in model: the Python FMUs of ``fmu_dir`` (built if needed) and,
    with ``standalone`` (default: ``fmu_dir.standalone`` of a :class:`FmuSource`), the
    standalone build of every model that has one (built on first use into
    :func:`standalone_dir`). The one place where a command chooses its FMUs. ``build`` and
    ``check``: as :func:`orchestration.build.ensure_fmus` (refuse instead of building; check
    fresh builds before they are put in place)."""
    if standalone is None:
        standalone = getattr(fmu_dir, "standalone", False)
    fmus = ensure_fmus(str(fmu_dir), build=build, check=check)
    if not standalone:
        return fmus
    directory = standalone_dir(fmu_dir)
    built = ensure_standalone(directory)
    selection = FmuSelection({**fmus, **{k: v for k, v in built.items() if k not in PYTHON_ELEMENTS}})
    selection.python, selection.directory = fmus, directory
    return selection


PYTHON_ELEMENTS = tuple(m.identifier for m in MODELS if not m.standalone_in_selection)
"""Standalone models a standalone selection does not put in place of the Python FMU: a
``TransportDelay`` is mostly an exported connection element, whose ``tau`` expression the
standalone build would fix (a component ``fmu = "TransportDelay"`` gets a build with its
expressions, :func:`resolve_standalone_variant`)."""


class FmuSelection(dict):
    """``{model identifier: .fmu}`` of a standalone selection: the scenario loader then also
    builds the shaped FMUs (``fmu = {shape = ...}``) and catalog FMUs with other String values
    standalone, with their expressions. ``python``: the Python FMUs; ``directory``: the
    standalone builds' folder."""

    standalone = True
    python = {}
    directory = None


def build_kind(path):
    """``"standalone"`` for an FMU this module built, ``"python"`` for a pythonfmu FMU, else None."""
    try:
        with zipfile.ZipFile(path) as z:
            head = z.read("modelDescription.xml")[:2000]
    except (OSError, KeyError, zipfile.BadZipFile):
        return None
    if b'generationTool="adcosim standalone' in head:
        return "standalone"
    return "python" if b'generationTool="PythonFMU' in head else None


def generator_fingerprint():
    """SHA-256 over the generator, the C written once and the core: a standalone build is
    current while this is unchanged."""
    digest = hashlib.sha256()
    files = list(GENERATOR_FILES) + sorted(C_DIR.iterdir())
    for package in ("fmu_src", "fmu_shell", "plant_fmu", "controller_fmu"):
        files += sorted((_ROOT / package).rglob("*.py"))
    for path in files:
        digest.update(path.as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]
