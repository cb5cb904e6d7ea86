"""The FMI 3.0 build of a standalone FMU: the model description and build description of
FMI 3.0, written from the FMI 2.0 model description of the same build.

A standalone FMU's FMI version is a build option: for FMI 3.0 the library is compiled from the
same generated ``model.c`` and instance core (``c/adcosim_runtime.c``) with ``c/fmi3_layer.c``
instead of ``c/fmi2_layer.c`` (the thin FMI 3.0 layer over the core), and its model description
is this module's translation of the FMI 2.0 one, so both say the same about every variable:
name, value reference (plus 1: ``time`` is 0), causality, variability, initial, start,
unit, description; ``Real`` becomes ``Float64``, ``Integer`` ``Int32``; the model structure's
indices become value references (``<Output>``, ``<InitialUnknown>``). The source files move
from ``<SourceFiles>`` to ``sources/buildDescription.xml``.
"""

from xml.etree.ElementTree import Element, SubElement, indent, tostring

from ..errors import ScenarioError

__all__ = ["FMI_VERSIONS", "PLATFORM_FOLDERS", "FMI3_SOURCES", "fmi3_model_description", "build_description",
           "parse_fmi_version"]

FMI_VERSIONS = ("2", "3")
"""Values of ``--fmi`` (FMI 2.0 and FMI 3.0 co-simulation)."""

PLATFORM_FOLDERS = {"2.0": {"linux64": "linux64", "win64": "win64"},
                    "3.0": {"linux64": "x86_64-linux", "win64": "x86_64-windows", "aarch64-linux": "aarch64-linux"}}
"""``binaries/`` folder of each build platform, per FMI version."""

FMI3_SOURCES = ("fmi3_layer.c", "fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h",
                "LICENSE-fmi3-headers.txt")
"""What an FMI 3.0 build adds to ``sources/`` (the layer's FMI 3.0 entry points, the headers)."""

COMPILED = ("model.c", "adcosim_runtime.c", "fmi3_layer.c")
"""The translation units of an FMI 3.0 build: exactly the ``.c`` files of its ``sources/``
(the generated model part, the instance core, the FMI 3.0 layer; no C file includes another)."""

VR_OFFSET = 1
"""FMI 3.0 value reference of the FMI 2.0 value reference 0 (``time`` is 0)."""

_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
_CS_KEPT = ("modelIdentifier", "needsExecutionTool", "canBeInstantiatedOnlyOncePerProcess",
            "canHandleVariableCommunicationStepSize", "maxOutputDerivativeOrder")
_CS_RENAMED = {"canGetAndSetFMUstate": "canGetAndSetFMUState", "canSerializeFMUstate": "canSerializeFMUState"}
_ROOT_KEPT = ("modelName", "description", "author", "version", "copyright", "license", "generationTool",
              "generationDateAndTime", "variableNamingConvention")


class Fmi3Error(ValueError):
    """An FMI 2.0 model description with something FMI 3.0 translation does not cover."""


def parse_fmi_version(text):
    """``"2.0"`` or ``"3.0"`` from ``--fmi 2|3`` (also ``2.0``/``3.0``).

    Raises
    ------
    orchestration.errors.ScenarioError
        Another value.
    """
    value = str(text).strip()
    if value in ("2", "2.0"):
        return "2.0"
    if value in ("3", "3.0"):
        return "3.0"
    raise ScenarioError("--fmi", value, "unknown FMI version; allowed: 2 (FMI 2.0) or 3 (FMI 3.0)")


def fmi3_model_description(root2):
    """The FMI 3.0 ``fmiModelDescription`` element of an FMI 2.0 one (co-simulation).

    Parameters
    ----------
    root2 : xml.etree.ElementTree.Element
        An FMI 2.0 model description (``fmiVersion="2.0"``, a ``<CoSimulation>``).

    Returns
    -------
    xml.etree.ElementTree.Element
        The FMI 3.0 model description: ``instantiationToken`` = the 2.0 ``guid``, no event mode,
        no early return, the same variables as Float64/Int32/Boolean/String elements (value
        reference ``k`` becomes ``k + 1``), the model structure by value reference, and the
        independent variable ``time`` FMI 3.0 requires, at value reference 0.
    """
    root = Element("fmiModelDescription", fmiVersion="3.0")
    for key in _ROOT_KEPT:
        if root2.get(key) is not None:
            root.set(key, root2.get(key))
    root.set("instantiationToken", root2.get("guid"))
    _cosimulation(root2.find("CoSimulation"), SubElement(root, "CoSimulation"))
    units = root2.find("UnitDefinitions")
    if units is not None:
        root.append(units)
    _type_definitions(root2.find("TypeDefinitions"), root)
    categories = root2.find("LogCategories")
    if categories is not None:
        out = SubElement(root, "LogCategories")
        for category in categories:
            attrib = dict(category.attrib)
            if "description" in attrib:
                attrib["description"] = attrib["description"].replace("fmi2", "fmi3")
            SubElement(out, "Category", attrib)
    experiment = root2.find("DefaultExperiment")
    if experiment is not None:
        root.append(experiment)
    vr_of_index = _variables(root2.find("ModelVariables"), SubElement(root, "ModelVariables"))
    _model_structure(root2.find("ModelStructure"), SubElement(root, "ModelStructure"), vr_of_index)
    indent(root)
    return root


def _cosimulation(cs2, cs):
    """The ``<CoSimulation>`` attributes: kept, renamed, and no event mode or early return."""
    for key in _CS_KEPT:
        if cs2.get(key) is not None:
            cs.set(key, cs2.get(key))
    for old, new in _CS_RENAMED.items():
        if cs2.get(old) is not None:
            cs.set(new, cs2.get(old))
    cs.set("providesIntermediateUpdate", "false")
    cs.set("mightReturnEarlyFromDoStep", "false")
    cs.set("canReturnEarlyAfterIntermediateUpdate", "false")
    cs.set("hasEventMode", "false")


def _type_definitions(types, root):
    """FMI 2.0 ``<SimpleType>`` definitions as FMI 3.0 ``<...Type>`` elements."""
    if types is None:
        return
    out = SubElement(root, "TypeDefinitions")
    for simple in types:
        (typed,) = list(simple)
        element = SubElement(out, _TYPES[typed.tag] + "Type", name=simple.get("name"), **dict(typed.attrib))
        if simple.get("description") is not None:
            element.set("description", simple.get("description"))


def _variables(scalars2, variables):
    """The variables in FMI 3.0 form, after the independent ``time``; ``{2.0 index: value reference}``.

    ``time`` is value reference 0, as in the Reference FMUs (OMSimulator 3.0 reads a dependency
    on value reference 0 as one on time), and the FMI 2.0 value reference ``k`` is ``k + 1``
    (the layer's ``ADC3_OFFSET``)."""
    scalars = list(scalars2)
    if sorted(int(s.get("valueReference")) for s in scalars) != list(range(len(scalars))):
        raise Fmi3Error("value references are not 0..n-1: no place for the independent variable")
    SubElement(variables, "Float64", name="time", valueReference="0", causality="independent",
               variability="continuous", description="simulation time (s)")
    vr_of_index = {}
    for index, scalar in enumerate(scalars, start=1):
        (typed,) = list(scalar)
        if typed.tag not in _TYPES:
            raise Fmi3Error(f"variable {scalar.get('name')}: type {typed.tag} has no FMI 3.0 translation here")
        vr_of_index[index] = str(int(scalar.get("valueReference")) + VR_OFFSET)
        typed_attrib = dict(typed.attrib)
        start = typed_attrib.pop("start", None)
        if "derivative" in typed_attrib:
            raise Fmi3Error(f"variable {scalar.get('name')}: a derivative attribute (model exchange)")
        element = SubElement(variables, _TYPES[typed.tag],
                             {**dict(scalar.attrib), "valueReference": vr_of_index[index], **typed_attrib})
        if start is not None:
            if typed.tag == "String":
                SubElement(element, "Start", value=start)
            else:
                element.set("start", start)
    return vr_of_index


def _model_structure(structure2, structure, vr_of_index):
    """``<Output>`` and ``<InitialUnknown>`` by value reference (FMI 2.0 lists them by index)."""
    for group, tag in (("Outputs", "Output"), ("InitialUnknowns", "InitialUnknown")):
        block = structure2.find(group) if structure2 is not None else None
        for unknown in (block if block is not None else ()):
            element = SubElement(structure, tag, valueReference=vr_of_index[int(unknown.get("index"))])
            if unknown.get("dependencies") is not None:
                deps = unknown.get("dependencies").split()
                element.set("dependencies", " ".join(vr_of_index[int(i)] for i in deps))
                if unknown.get("dependenciesKind") is not None:
                    element.set("dependenciesKind", unknown.get("dependenciesKind"))


def build_description(model_identifier, defines=()):
    """``sources/buildDescription.xml`` of an FMI 3.0 standalone FMU (bytes): one C99 build
    configuration of :data:`COMPILED` with ``sources/`` as include directory."""
    root = Element("fmiBuildDescription", fmiVersion="3.0")
    config = SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier,
                        description="compile with IEEE semantics (no fast-math, -ffp-contract=off) for the numbers "
                                    "of the Python model")
    files = SubElement(config, "SourceFileSet", language="C99")
    for name in COMPILED:
        SubElement(files, "SourceFile", name=name)
    for name, value in defines:
        SubElement(files, "PreprocessorDefinition", name=name, value=str(value))
    SubElement(files, "IncludeDirectory", name=".")
    SubElement(config, "Library", name="m", external="true", description="the C math library")
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8")


def description_bytes(root):
    """An element as the bytes of an XML file."""
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8")


class Fmi3Build:
    """The FMI 3.0 part of one standalone build (used by
    :func:`orchestration.standalone.build.build_standalone`): the FMI 3.0 model description of
    the build's FMI 2.0 one, written into the FMU with ``sources/buildDescription.xml`` and
    the FMI 3.0 sources.

    Parameters
    ----------
    fmi_version : str
        ``"3.0"``.
    root : xml.etree.ElementTree.Element
        The build's FMI 2.0 model description (with its ``guid``).
    identifier : str
        The model identifier.
    """

    def __init__(self, fmi_version, root, identifier):
        if fmi_version != "3.0":
            raise ValueError(f"fmi_version must be '2.0' or '3.0', not {fmi_version!r}")
        self.root = fmi3_model_description(root)
        self.identifier = identifier

    def write(self, tree, src, platforms):
        """Write the FMI 3.0 files into the FMU folder ``tree`` (sources in ``src``); the C files
        to compile, the ``binaries/`` folder of each platform and the exported prefix."""
        import shutil
        from pathlib import Path

        c_dir = Path(__file__).resolve().parent / "c"
        for name in FMI3_SOURCES:
            shutil.copyfile(c_dir / name, Path(src) / name)
        (Path(tree) / "modelDescription.xml").write_bytes(description_bytes(self.root))
        (Path(src) / "buildDescription.xml").write_bytes(build_description(self.identifier))
        folders = {platform: PLATFORM_FOLDERS["3.0"][platform] for platform in platforms}
        return list(COMPILED), folders, "fmi3"
