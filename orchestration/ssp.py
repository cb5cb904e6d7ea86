"""SSP 1.0 and OSP out and in: a scenario as a system any FMI host can run, and back.

:func:`export_ssp` writes a zipped SSP 1.0 archive: ``SystemStructure.ssd`` (valid against
the SSP 1.0 schema) and the FMUs under ``resources/``. Component names are the scenario's
instance names, parameter values are inline parameter bindings, the start and stop time are
the default experiment, and the communication step is the OSP annotation
``osp:FixedStepAlgorithm baseStepSize`` that libcosim reads. :func:`export_osp` writes the same
system as libcosim's ``OspSystemStructure.xml`` beside copies of the FMUs.

SSP has no delay and no dead-zone on connections (only linear, Boolean, integer and
enumeration mappings), so every connection element becomes something the standard has:

- ``deadzone`` -> a ``DeadZone`` FMU instance (channel 1: ``v1 -> u1``);
- ``delay`` -> a ``TransportDelay`` FMU instance (channel 1: ``u1 -> y1``);
- ``gain`` -> ``ssc:LinearTransformation factor = k`` on the connection (OSP: a
  ``LinearTransformation`` function);
- ``saturation`` -> refused (no FMU for it yet: one line, exit 2).

The inserted instances are named ``<target instance>_<target variable>_<type><n>`` and carry
an ``adcosim.connection-element`` annotation (the element's type, parameters, and its place in
the original connection); the system carries an ``adcosim.scenario`` annotation (master,
recorded outputs, description). Other tools ignore both.

:func:`load_ssp` reads a flat SSP system into the same :class:`~orchestration.scenario.Scenario`
as a TOML file: components, typed connectors, connections, ``ssc:LinearTransformation``
(``offset = 0``: a ``gain`` element), inline or ``.ssv`` parameter bindings, the default
experiment and the OSP step annotation. By default it runs what the file says (the inserted
FMUs stay FMUs, so adcosim and libcosim run the same system); ``restore_elements=True`` turns
the annotated FMUs back into the connection elements they replaced. What it cannot represent
(nested systems, signal dictionaries, parameter mappings, system connectors, other
transformations, FMUs outside the archive) is refused with one line naming the file and the
element.
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

from .errors import ScenarioError
from .fmi import model_description
from .scenario import Scenario, load_scenario

__all__ = ["export_ssp", "export_osp", "load_ssp", "flat_system", "FlatSystem", "SSD_NAMESPACES"]

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
ADCOSIM = "urn:x-adcosim:ssp-annotations:1"
OSP_CONFIG = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
SSD_NAMESPACES = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "osp": OSP, "adcosim": ADCOSIM}
for _prefix, _uri in SSD_NAMESPACES.items():
    ET.register_namespace(_prefix, _uri)

ELEMENT_ANNOTATION = "adcosim.connection-element"
SCENARIO_ANNOTATION = "adcosim.scenario"
OSP_ANNOTATION = "com.opensimulationplatform"
FMU_TYPE = "application/x-fmu-sharedlibrary"

_ELEMENT_FMUS = {
    # element type -> (model identifier, input, output, element parameter -> FMU parameter)
    "deadzone": ("DeadZone", "v1", "u1",
                 {"b_l": "b1l", "b_r": "b1r", "k_l": "k1l", "k_r": "k1r", "g_l": "g1l", "g_r": "g1r"}),
    "delay": ("TransportDelay", "u1", "y1", {"tau": "tau1", "max_delay": "max_delay1", "initial": "initial1"}),
}


# -- the flat system both formats write ---------------------------------------------------

@dataclass
class FlatComponent:
    """One FMU instance of the exported system."""

    name: str
    path: Path
    parameters: list[tuple[str, str, Any]] = field(default_factory=list)  # (name, FMI type, value)
    element: dict | None = None  # the connection element it replaces


@dataclass
class FlatSystem:
    """A scenario with its connection elements replaced by FMUs and linear transformations."""

    name: str
    start: float
    stop: float
    step: float
    master: str
    outputs: tuple[str, ...]
    description: str
    components: list[FlatComponent]
    connections: list[tuple[str, str, float | None]]  # (source, target, gain factor)


def _fmi_types(path: Path) -> dict[str, str]:
    return {v.name: v.type for v in model_description(path).modelVariables}


def _element_component(kind: str, params: dict, name: str, fmus, where: dict) -> FlatComponent:
    identifier, _, _, names = _ELEMENT_FMUS[kind]
    path = Path(fmus[identifier])
    values = []
    for key, value in params.items():
        if kind == "delay" and key == "tau":
            value = value if isinstance(value, str) else repr(float(value))
        elif kind == "delay" and key == "initial":
            value = repr(float(value))
        values.append((names[key], "String" if isinstance(value, str) else "Real",
                       value if isinstance(value, str) else float(value)))
    return FlatComponent(name, path, values, {"type": kind, "parameters": params, **where})


def flat_system(scenario: Scenario, fmus) -> FlatSystem:
    """Replace every connection element of ``scenario`` by FMUs or linear transformations.

    Parameters
    ----------
    scenario : Scenario
    fmus : mapping
        Model identifier -> ``.fmu`` path; needs ``DeadZone`` and ``TransportDelay`` when the
        scenario has such elements.

    Raises
    ------
    ScenarioError
        For an element SSP cannot represent (saturation, two gains in a row).
    """
    components = []
    for c in scenario.components:
        types = _fmi_types(c.path)
        components.append(FlatComponent(c.name, Path(c.path), [(n, types[n], v) for n, v in c.parameters]))
    taken = {c.name for c in components}
    connections = []
    for i, conn in enumerate(scenario.connections, start=1):
        source, factor = conn.source, None
        target_inst, _, target_var = conn.target.partition(".")
        for j, element in enumerate(conn.elements, start=1):
            key = f"connection[{i}].elements[{j}]"
            params = element.parameter_dict
            if element.type == "gain":
                if factor is not None:
                    raise ScenarioError(scenario.source, key, "two gains in a row cannot be one SSP linear "
                                        "transformation without changing the rounding; merge them into one gain")
                factor = float(params["k"])
                continue
            if element.type not in _ELEMENT_FMUS:
                raise ScenarioError(scenario.source, key, f"element {element.type!r} has no SSP equivalent "
                                    f"(exported: {', '.join(sorted([*_ELEMENT_FMUS, 'gain']))}); remove it to export")
            name = base = f"{target_inst}_{target_var}_{element.type}{j}"
            n = 2
            while name in taken:
                name, n = f"{base}_{n}", n + 1
            taken.add(name)
            identifier, fmu_in, fmu_out, _ = _ELEMENT_FMUS[element.type]
            if identifier not in fmus:
                raise ScenarioError(scenario.source, key, f"the {identifier} FMU is not built (adcosim build)")
            components.append(_element_component(element.type, params, name, fmus,
                                                 {"connection": i, "position": j, "source": conn.source,
                                                  "target": conn.target}))
            connections.append((source, f"{name}.{fmu_in}", factor))
            source, factor = f"{name}.{fmu_out}", None
        connections.append((source, conn.target, factor))
    sim = scenario.simulation
    return FlatSystem(scenario.name, sim.start, sim.stop, sim.step, sim.master, scenario.outputs,
                      scenario.description, components, connections)


def _resources(system: FlatSystem) -> dict[Path, str]:
    """FMU file -> its name in the archive (``<identifier>.fmu``, made unique)."""
    names: dict[Path, str] = {}
    used: set[str] = set()
    for c in system.components:
        path = c.path.resolve()
        if path in names:
            continue
        name, n = path.name, 2
        while name in used:
            name, n = f"{path.stem}-{n}{path.suffix}", n + 1
        used.add(name)
        names[path] = name
    return names


def _value_text(kind: str, value) -> str:
    if kind == "Real":
        return repr(float(value))
    if kind == "Boolean":
        return "true" if value else "false"
    return str(int(value)) if kind == "Integer" else str(value)


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _sub(parent, ns, tag, **attrib):
    return ET.SubElement(parent, _q(ns, tag), {k: str(v) for k, v in attrib.items()})


def _annotation(parent, kind: str):
    annotations = _sub(parent, SSD, "Annotations")
    return _sub(annotations, SSC, "Annotation", type=kind)


def ssd_document(system: FlatSystem, resources: dict[Path, str]) -> ET.Element:
    """The ``SystemStructure.ssd`` of ``system`` (FMUs as ``resources/<name>``)."""
    root = ET.Element(_q(SSD, "SystemStructureDescription"), {"version": "1.0", "name": system.name,
                                                              "generationTool": "adcosim"})
    ssd_system = _sub(root, SSD, "System", name=system.name, description=" ".join(system.description.split()))
    elements = _sub(ssd_system, SSD, "Elements")
    used = {}
    for source, target, _ in system.connections:
        for ref, kind in ((source, "output"), (target, "input")):
            inst, _, var = ref.partition(".")
            used.setdefault(inst, {})[var] = kind
    for c in system.components:
        comp = _sub(elements, SSD, "Component", name=c.name, type=FMU_TYPE,
                    source=f"resources/{resources[c.path.resolve()]}")
        md = model_description(c.path)
        connectors = _sub(comp, SSD, "Connectors")
        for v in md.modelVariables:
            if v.causality in ("input", "output"):
                connector = _sub(connectors, SSD, "Connector", name=v.name, kind=v.causality)
                _sub(connector, SSC, v.type)
        if c.parameters:
            binding = _sub(_sub(comp, SSD, "ParameterBindings"), SSD, "ParameterBinding")
            pset = _sub(_sub(binding, SSD, "ParameterValues"), SSV, "ParameterSet", version="1.0", name=c.name)
            params = _sub(pset, SSV, "Parameters")
            for name, kind, value in c.parameters:
                _sub(_sub(params, SSV, "Parameter", name=name), SSV, kind, value=_value_text(kind, value))
        if c.element is not None:
            _sub(_annotation(comp, ELEMENT_ANNOTATION), ADCOSIM, "ConnectionElement",
                 type=c.element["type"], connection=c.element["connection"], position=c.element["position"],
                 source=c.element["source"], target=c.element["target"],
                 parameters=json.dumps(c.element["parameters"]))
    connections = _sub(ssd_system, SSD, "Connections")
    for source, target, factor in system.connections:
        s_inst, _, s_var = source.partition(".")
        t_inst, _, t_var = target.partition(".")
        conn = _sub(connections, SSD, "Connection", startElement=s_inst, startConnector=s_var,
                    endElement=t_inst, endConnector=t_var)
        if factor is not None:
            _sub(conn, SSC, "LinearTransformation", factor=repr(factor), offset="0")
    _sub(_annotation(ssd_system, SCENARIO_ANNOTATION), ADCOSIM, "Scenario", master=system.master,
         outputs=" ".join(system.outputs))
    experiment = _sub(root, SSD, "DefaultExperiment", startTime=repr(system.start), stopTime=repr(system.stop))
    algorithm = _sub(_annotation(experiment, OSP_ANNOTATION), OSP, "Algorithm")
    _sub(algorithm, OSP, "FixedStepAlgorithm", baseStepSize=repr(system.step))
    ET.indent(root)
    return root


def _atomic_zip(target: Path, members: dict[str, bytes | Path]) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
            for name, content in members.items():
                if isinstance(content, Path):
                    archive.write(content, name)
                else:
                    archive.writestr(name, content)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def export_ssp(scenario: Scenario, fmus, target) -> Path:
    """Write ``scenario`` as a zipped SSP 1.0 archive at ``target`` (atomically); returns the path."""
    system = flat_system(scenario, fmus)
    resources = _resources(system)
    document = ET.tostring(ssd_document(system, resources), encoding="utf-8", xml_declaration=True)
    members: dict[str, bytes | Path] = {"SystemStructure.ssd": document}
    members.update({f"resources/{name}": path for path, name in resources.items()})
    target = Path(target)
    _atomic_zip(target, members)
    return target


def osp_document(system: FlatSystem, resources: dict[Path, str]) -> ET.Element:
    """libcosim's ``OspSystemStructure.xml`` of ``system`` (FMUs beside it)."""
    def sub(parent, tag, text=None, **attrib):
        element = ET.SubElement(parent, tag, {k: str(v) for k, v in attrib.items()})
        if text is not None:
            element.text = text
        return element

    # plain tags under a default namespace declared once on the root
    root = ET.Element("OspSystemStructure", {"xmlns": OSP_CONFIG, "version": "0.1"})
    sub(root, "StartTime", repr(system.start))
    sub(root, "BaseStepSize", repr(system.step))
    sub(root, "Algorithm", "fixedStep")
    simulators = sub(root, "Simulators")
    for c in system.components:
        simulator = sub(simulators, "Simulator", name=c.name, source=resources[c.path.resolve()])
        if c.parameters:
            initial = sub(simulator, "InitialValues")
            for name, kind, value in c.parameters:
                sub(sub(initial, "InitialValue", variable=name), kind, value=_value_text(kind, value))
    gains = [(f"gain{n}", conn) for n, conn in enumerate((c for c in system.connections if c[2] is not None), start=1)]
    if gains:
        functions = sub(root, "Functions")
        for name, (_, _, factor) in gains:
            sub(functions, "LinearTransformation", name=name, factor=repr(factor), offset="0")
    connections = sub(root, "Connections")
    for source, target, factor in system.connections:
        if factor is None:
            connection = sub(connections, "VariableConnection")
            for ref in (source, target):
                inst, _, var = ref.partition(".")
                sub(connection, "Variable", simulator=inst, name=var)
    for name, (source, target, _) in gains:
        for ref, signal in ((source, "in"), (target, "out")):
            inst, _, var = ref.partition(".")
            connection = sub(connections, "SignalConnection")
            sub(connection, "Variable", simulator=inst, name=var)
            sub(connection, "Signal", function=name, name=signal)
    ET.indent(root)
    return root


def export_osp(scenario: Scenario, fmus, directory) -> Path:
    """Write ``OspSystemStructure.xml`` and the FMUs into ``directory``; returns the XML's path."""
    system = flat_system(scenario, fmus)
    resources = _resources(system)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for path, name in resources.items():
        _atomic_write(directory / name, path.read_bytes())
    target = directory / "OspSystemStructure.xml"
    _atomic_write(target, ET.tostring(osp_document(system, resources), encoding="utf-8", xml_declaration=True))
    return target


def _atomic_write(target: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


# -- reading ------------------------------------------------------------------------------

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
            data = archive.read("SystemStructure.ssd")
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
        pset = reader.parse(archive.read(member), source)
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


def _components(reader: _Reader, archive, system, folder: Path) -> dict[str, dict]:
    elements = system.find(_q(SSD, "Elements"))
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
            fmu.write_bytes(archive.read(member))
        connectors = {}
        for c in element.iter(_q(SSD, "Connector")):
            connectors[c.get("name")] = c.get("kind")
        parameters: dict[str, Any] = {}
        for j, binding in enumerate(element.iter(_q(SSD, "ParameterBinding")), start=1):
            parameters.update(_parameter_values(reader, archive, binding, f"{key}.ParameterBindings[{j}]"))
        annotation = element.find(f"{{{SSD}}}Annotations/{{{SSC}}}Annotation[@type='{ELEMENT_ANNOTATION}']/"
                                  f"{{{ADCOSIM}}}ConnectionElement")
        components[name] = {"fmu": str(fmu), "parameters": parameters, "connectors": connectors,
                            "element": None if annotation is None else dict(annotation.attrib)}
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


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"


def _toml(description, simulation, components, connections, outputs) -> str:
    lines = [f"description = {_toml_value(description)}", "[simulation]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in simulation.items()]
    for name, c in components.items():
        lines += ["[[component]]", f"name = {_toml_value(name)}", f"fmu = {_toml_value(c['fmu'])}"]
        if c["parameters"]:
            lines.append("[component.parameters]")
            lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in c["parameters"].items()]
    for conn in connections:
        lines += ["[[connection]]", f"from = {_toml_value(conn['from'])}", f"to = {_toml_value(conn['to'])}",
                  f"elements = {_toml_value(conn['elements'])}"]
    if outputs:
        lines += ["[output]", f"variables = {_toml_value(outputs)}"]
    return "\n".join(lines) + "\n"


def load_ssp(path, overrides: Sequence[str] = (), controller: str | None = None, fmus=None, *,
             restore_elements: bool = False) -> Scenario:
    """Read a flat SSP 1.0 archive as a :class:`Scenario` (see the module docstring).

    Parameters
    ----------
    path : path-like
        The ``.ssp`` file.
    overrides, controller, fmus
        As for :func:`~orchestration.scenario.load_scenario` (``--set`` names the SSP's
        component names).
    restore_elements : bool
        Turn the FMUs adcosim inserted for connection elements back into those elements.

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
    toml = folder / f"{reader.path.stem}.toml"
    toml.write_text(_toml(system.get("description", ""), simulation, components, connections, outputs))
    try:
        scenario = load_scenario(toml, overrides, controller, fmus)
    except ScenarioError as exc:
        source = "--set" if exc.source == "--set" else reader.source
        raise ScenarioError(source, exc.key, exc.problem) from None
    return replace(scenario, name=reader.path.stem, source=reader.source)


def export_main(args, overrides: Sequence[str]) -> int:
    """``adcosim export``: load the scenario, write ``--ssp`` and/or ``--osp``; the exit code."""
    from .build import ensure_fmus

    if not args.ssp and not args.osp:
        raise ScenarioError("adcosim export", "", "give --ssp FILE.ssp and/or --osp DIR")
    if args.ssp and not str(args.ssp).endswith(".ssp"):
        raise ScenarioError("--ssp", str(args.ssp), "the archive's name must end in .ssp")
    for option, target in (("--ssp", args.ssp), ("--osp", args.osp)):
        if target and Path(target).exists() and (Path(target).is_dir() != (option == "--osp")):
            raise ScenarioError(option, str(target), "exists and is a " + ("file" if option == "--osp" else "folder"))
    fmus = ensure_fmus(args.fmus)
    scenario = load_scenario(args.scenario, overrides, fmus=fmus)
    system_fmus = {**fmus}
    if args.ssp:
        print(f"wrote {export_ssp(scenario, system_fmus, args.ssp)}")
    if args.osp:
        print(f"wrote {export_osp(scenario, system_fmus, args.osp)}")
    return 0
