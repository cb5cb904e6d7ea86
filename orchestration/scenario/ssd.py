"""Reading SSP 1.0 archives: a flat ``SystemStructure.ssd`` -> the scenario document.

:func:`read_ssp` turns an SSP archive into the same document a scenario TOML file gives (a
dict with ``description``, ``simulation``, ``component``, ``connection``, ``output``), which
:func:`orchestration.scenario.load.load_scenario` then checks like any scenario: components, typed
connectors, connections, ``ssc:LinearTransformation`` (``offset = 0``: a ``gain`` element),
inline or ``.ssv`` parameter bindings, the default experiment and the OSP step annotation.
The FMUs are extracted to a temporary folder (removed at exit). With ``restore_elements=True``
the FMUs adcosim inserted for connection elements (named in the system's
``adcosim.connection-element`` annotation; older archives annotate each component) become
those elements again. What it cannot represent (nested systems, signal dictionaries,
parameter mappings, system connectors, other transformations, FMUs outside the archive) is
refused with a :class:`~orchestration.errors.ScenarioError` naming the file and the element.

The namespaces and annotation names are shared with the writer, :mod:`orchestration.scenario.ssp`.
"""

from __future__ import annotations

import atexit
import json
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any, Sequence

from ..cosim.archives import check_archive, extract_member, read_member
from ..errors import ScenarioError

__all__ = ["read_ssp", "qname", "SSD_NAMESPACES", "SSD", "SSC", "SSV", "OSP", "ADCOSIM", "OMS", "OSP_CONFIG",
           "ELEMENT_ANNOTATION", "SCENARIO_ANNOTATION", "OSP_ANNOTATION", "OMS_ANNOTATION", "FMU_TYPE"]

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
ADCOSIM = "urn:x-adcosim:ssp-annotations:1"
OSP_CONFIG = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
"""OMSimulator's annotations (its reader matches the prefix ``oms:`` literally)."""
SSD_NAMESPACES = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "osp": OSP, "adcosim": ADCOSIM, "oms": OMS}
for _prefix, _uri in SSD_NAMESPACES.items():
    ET.register_namespace(_prefix, _uri)

ELEMENT_ANNOTATION = "adcosim.connection-element"
SCENARIO_ANNOTATION = "adcosim.scenario"
OSP_ANNOTATION = "com.opensimulationplatform"
OMS_ANNOTATION = "org.openmodelica"
FMU_TYPE = "application/x-fmu-sharedlibrary"


def qname(ns: str, tag: str) -> str:
    """``{namespace}tag``, as :mod:`xml.etree.ElementTree` names elements."""
    return f"{{{ns}}}{tag}"


_q = qname

_EXTRACTED: list[str] = []


@atexit.register
def _remove_extracted() -> None:
    for folder in _EXTRACTED:
        shutil.rmtree(folder, ignore_errors=True)


class _Reader:
    """Reads one SSP archive; every problem is a :class:`ScenarioError` naming the file."""

    def __init__(self, path: Path):
        self.path = path
        self.source = str(path)

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.source, key, problem)

    def open(self) -> tuple[zipfile.ZipFile, ET.Element]:
        if not self.path.is_file():
            raise self.error("", "no such SSP file")
        if not zipfile.is_zipfile(self.path):
            raise self.error("", "not an SSP archive (not a zip file)")
        try:
            archive = zipfile.ZipFile(self.path)
            check_archive(archive, self.source)
            data = read_member(archive, "SystemStructure.ssd", self.source)
        except KeyError:
            raise self.error("", "not an SSP archive: no SystemStructure.ssd at its root") from None
        except (zipfile.BadZipFile, OSError) as exc:
            raise self.error("", f"cannot read the archive: {exc}") from None
        root = self.parse(data, "SystemStructure.ssd")
        if root.tag != _q(SSD, "SystemStructureDescription"):
            raise self.error("SystemStructure.ssd", f"root element is {root.tag!r}, not ssd:SystemStructureDescription")
        if not str(root.get("version", "")).startswith("1."):
            raise self.error("SystemStructure.ssd", f"SSP version {root.get('version')!r} is not supported (1.x)")
        return archive, root

    def parse(self, data: bytes, name: str) -> ET.Element:
        try:
            return ET.fromstring(data)
        except ET.ParseError as exc:
            raise self.error(name, f"not well-formed XML: {exc}") from None

    def number(self, element, attribute: str, key: str, default=None) -> float | None:
        text = element.get(attribute)
        if text is None:
            return default
        try:
            return float(text)
        except ValueError:
            raise self.error(key, f"{attribute}={text!r} is not a number") from None


def _parameter_values(reader: _Reader, archive, binding, key: str) -> dict[str, Any]:
    if binding.find(_q(SSD, "ParameterMapping")) is not None:
        raise reader.error(key, "parameter mappings are not supported")
    source = binding.get("source")
    if source is not None:
        member = _member(reader, archive, source, key)
        pset = reader.parse(read_member(archive, member, reader.source), source)
    else:
        values = binding.find(_q(SSD, "ParameterValues"))
        pset = None if values is None else values.find(_q(SSV, "ParameterSet"))
        if pset is None:
            raise reader.error(key, "a parameter binding needs a source or inline ssv:ParameterSet")
    prefix = binding.get("prefix", "")
    out: dict[str, Any] = {}
    for p in pset.iter(_q(SSV, "Parameter")):
        name = p.get("name", "")
        if prefix and name.startswith(prefix):
            name = name[len(prefix):]
        typed = list(p)
        if len(typed) != 1 or typed[0].tag not in {_q(SSV, t) for t in ("Real", "Integer", "Boolean", "String")}:
            raise reader.error(f"{key}.{name}", "a parameter needs one ssv:Real, Integer, Boolean or String value")
        kind, text = typed[0].tag.rpartition("}")[2], typed[0].get("value", "")
        try:
            out[name] = {"Real": float, "Integer": int, "Boolean": lambda s: s.strip() in ("true", "1"),
                         "String": str}[kind](text)
        except ValueError:
            raise reader.error(f"{key}.{name}", f"{text!r} is not a valid {kind}") from None
    return out


def _member(reader: _Reader, archive, source: str, key: str) -> str:
    name = source[2:] if source.startswith("./") else source
    if "://" in name or name.startswith("/") or ".." in Path(name).parts or name not in archive.namelist():
        raise reader.error(key, f"source {source!r} is not a file inside the archive")
    return name


def _element_notes(system) -> dict[str, dict]:
    """Component name -> the attributes of its ``adcosim:ConnectionElement``: at system level
    (keyed by ``component``, as adcosim writes it) or, in older archives, inside the component."""
    notes = {}
    for note in system.findall(f"{{{SSD}}}Annotations/{{{SSC}}}Annotation[@type='{ELEMENT_ANNOTATION}']/"
                               f"{{{ADCOSIM}}}ConnectionElements/{{{ADCOSIM}}}ConnectionElement"):
        attributes = dict(note.attrib)
        notes[attributes.pop("component", "")] = attributes
    return notes


def _components(reader: _Reader, archive, system, folder: Path) -> dict[str, dict]:
    elements = system.find(_q(SSD, "Elements"))
    notes = _element_notes(system)
    components: dict[str, dict] = {}
    for i, element in enumerate([] if elements is None else list(elements), start=1):
        local = element.tag.rpartition("}")[2]
        name = element.get("name", f"#{i}")
        key = f"System.Elements[{name}]"
        if local == "System":
            raise reader.error(key, "nested systems are not supported (flatten the system)")
        if local != "Component":
            raise reader.error(key, f"ssd:{local} elements are not supported (components only)")
        kind = element.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            raise reader.error(key, f"component type {kind!r} is not supported ({FMU_TYPE} only)")
        member = _member(reader, archive, element.get("source", ""), f"{key}.source")
        fmu = folder / member
        if not fmu.exists():
            fmu.parent.mkdir(parents=True, exist_ok=True)
            extract_member(archive, archive.getinfo(member), fmu, reader.source)
        connectors = {}
        for c in element.iter(_q(SSD, "Connector")):
            connectors[c.get("name")] = c.get("kind")
        parameters: dict[str, Any] = {}
        for j, binding in enumerate(element.iter(_q(SSD, "ParameterBinding")), start=1):
            parameters.update(_parameter_values(reader, archive, binding, f"{key}.ParameterBindings[{j}]"))
        annotation = element.find(f"{{{SSD}}}Annotations/{{{SSC}}}Annotation[@type='{ELEMENT_ANNOTATION}']/"
                                  f"{{{ADCOSIM}}}ConnectionElement")
        components[name] = {"fmu": str(fmu), "parameters": parameters, "connectors": connectors,
                            "element": notes.get(name, None if annotation is None else dict(annotation.attrib))}
    if not components:
        raise reader.error("System.Elements", "the system has no components")
    return components


def _connections(reader: _Reader, system, components: dict) -> list[dict]:
    out = []
    holder = system.find(_q(SSD, "Connections"))
    for i, conn in enumerate([] if holder is None else list(holder), start=1):
        key = f"System.Connections[{i}]"
        ends = []
        for side in ("start", "end"):
            inst, var = conn.get(f"{side}Element"), conn.get(f"{side}Connector")
            if inst is None:
                raise reader.error(key, f"connections to the system's own connectors are not supported "
                                        f"({side}Element missing)")
            if inst not in components:
                raise reader.error(key, f"unknown component {inst!r}; components: {', '.join(components)}")
            if var not in components[inst]["connectors"]:
                raise reader.error(key, f"unknown connector {var!r} of {inst!r}; declared: "
                                        f"{', '.join(map(str, components[inst]['connectors'])) or '(none)'}")
            ends.append(f"{inst}.{var}")
        elements = []
        for child in conn:
            local = child.tag.rpartition("}")[2]
            if child.tag == _q(SSC, "LinearTransformation"):
                factor = reader.number(child, "factor", key, 1.0)
                if reader.number(child, "offset", key, 0.0) != 0.0:
                    raise reader.error(key, "a linear transformation with an offset is not supported (offset = 0 only)")
                elements.append({"type": "gain", "k": factor})
            elif local not in ("Annotations", "ConnectionGeometry"):
                raise reader.error(key, f"ssc:{local} on a connection is not supported "
                                        "(ssc:LinearTransformation only)")
        out.append({"from": ends[0], "to": ends[1], "elements": elements})
    return out


def _restore(reader: _Reader, components: dict, connections: list[dict]) -> tuple[dict, list[dict]]:
    """Turn annotated element FMUs back into connection elements on the connections they sit on.

    Each chain ``source -> FMU -> ... -> FMU -> target`` becomes one connection with the
    elements in order, at the place of its last segment; gains on the segments stay in place.
    """
    replaced = {n: c["element"] for n, c in components.items() if c["element"] is not None}
    into: dict[str, dict] = {}
    for conn in connections:
        inst = conn["to"].partition(".")[0]
        if inst in replaced:
            if inst in into:
                raise reader.error(f"System.Elements[{inst}]", "cannot restore its connection element: "
                                   "it has more than one incoming connection")
            into[inst] = conn
    kept = []
    for conn in connections:
        if conn["to"].partition(".")[0] in replaced:
            continue
        source, elements, seen = conn["from"], list(conn["elements"]), set()
        while (inst := source.partition(".")[0]) in replaced:
            if inst not in into or inst in seen:
                raise reader.error(f"System.Elements[{inst}]", "cannot restore its connection element: "
                                   "no single chain from a component's output runs through it")
            seen.add(inst)
            upstream = into[inst]
            elements = list(upstream["elements"]) + [_element_of(reader, inst, replaced[inst])] + elements
            source = upstream["from"]
        kept.append({"from": source, "to": conn["to"], "elements": elements})
    return {n: c for n, c in components.items() if n not in replaced}, kept


def _element_of(reader: _Reader, name: str, annotation: dict) -> dict:
    try:
        parameters = json.loads(annotation.get("parameters", "{}"))
        if not isinstance(parameters, dict):
            raise ValueError("not a JSON object")
        return {"type": str(annotation["type"]), **parameters}
    except (KeyError, ValueError) as exc:
        raise reader.error(f"System.Elements[{name}]", f"bad {ELEMENT_ANNOTATION} annotation: {exc}") from None


def read_ssp(path, overrides: Sequence[str] = (), restore_elements: bool = False) -> dict:
    """The scenario document of a flat SSP 1.0 archive (see the module docstring).

    Parameters
    ----------
    path : path-like
        The ``.ssp`` file.
    overrides : sequence of str
        The ``--set`` overrides that will be applied (a missing stop or step may come from them).
    restore_elements : bool
        Turn the FMUs adcosim inserted for connection elements back into those elements.

    Returns
    -------
    dict
        ``description``, ``simulation``, ``component`` (FMU paths absolute, in the extraction
        folder), ``connection`` and, when the archive records them, ``output``.

    Raises
    ------
    ScenarioError
        One line naming the file and what it cannot represent.
    """
    reader = _Reader(Path(path))
    archive, root = reader.open()
    with archive:
        systems = root.findall(_q(SSD, "System"))
        if len(systems) != 1:
            raise reader.error("SystemStructure.ssd", "needs exactly one ssd:System")
        system = systems[0]
        folder = Path(tempfile.mkdtemp(prefix="adcosim-ssp-"))
        _EXTRACTED.append(str(folder))
        components = _components(reader, archive, system, folder)
        connections = _connections(reader, system, components)
    simulation: dict[str, Any] = {}
    experiment = root.find(_q(SSD, "DefaultExperiment"))
    if experiment is not None:
        simulation["start"] = reader.number(experiment, "startTime", "DefaultExperiment", 0.0)
        stop = reader.number(experiment, "stopTime", "DefaultExperiment")
        if stop is not None:
            simulation["stop"] = stop
        fixed = experiment.find(f".//{{{OSP}}}FixedStepAlgorithm")
        step = None if fixed is None else reader.number(fixed, "baseStepSize", "DefaultExperiment.FixedStepAlgorithm")
        if step is not None:
            simulation["step"] = step
    scenario_note = system.find(f"{{{SSD}}}Annotations/{{{SSC}}}Annotation[@type='{SCENARIO_ANNOTATION}']/"
                                f"{{{ADCOSIM}}}Scenario")
    outputs: list[str] = []
    if scenario_note is not None:
        if scenario_note.get("master"):
            simulation["master"] = scenario_note.get("master")
        outputs = scenario_note.get("outputs", "").split()
    unconnected = _unconnected_note(reader, scenario_note)
    given = {text.partition("=")[0].strip() for text in overrides}
    for key, what in (("step", "no communication step in the file: give the osp:FixedStepAlgorithm "
                               "baseStepSize annotation of ssd:DefaultExperiment, or --step"),
                      ("stop", "no stop time in the file: give ssd:DefaultExperiment stopTime, or --stop")):
        if key not in simulation and f"simulation.{key}" not in given:
            raise reader.error("DefaultExperiment", what)
    if restore_elements:
        components, connections = _restore(reader, components, connections)
    for c in components.values():
        c.pop("connectors"), c.pop("element")
    document = {"description": system.get("description", ""), "simulation": simulation,
                "component": [{"name": name, "fmu": c["fmu"], "parameters": c["parameters"],
                               **({"unconnected": unconnected[name]} if name in unconnected else {})}
                              for name, c in components.items()],
                "connection": connections}
    if outputs:
        document["output"] = {"variables": outputs}
    return document


def _unconnected_note(reader: _Reader, note) -> dict:
    """The ``unconnected`` attribute of adcosim's scenario annotation: component -> the inputs
    meant to stay at their start values (``{}`` without one)."""
    text = None if note is None else note.get("unconnected")
    if not text:
        return {}
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise reader.error(SCENARIO_ANNOTATION, f"bad unconnected attribute: {exc}") from None
    if not isinstance(value, dict) or not all(isinstance(v, list) and all(isinstance(x, str) for x in v)
                                              for v in value.values()):
        raise reader.error(SCENARIO_ANNOTATION, "unconnected must map component names to lists of input names")
    return value
