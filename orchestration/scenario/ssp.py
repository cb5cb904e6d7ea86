"""SSP 1.0 and OSP out and in: a scenario as a system any FMI host can run, and back.

:func:`export_ssp` writes a zipped SSP 1.0 archive: ``SystemStructure.ssd`` (valid against
the SSP 1.0 schema) and the FMUs under ``resources/``. Component names are the scenario's
instance names, parameter values are inline parameter bindings — except String parameters:
the exported FMU carries them as its own start values (:func:`with_string_starts`: adcosim's
FMUs are rebuilt with them), so a tool that ignores String bindings (OMSimulator 3.0 aborts on
them) still runs the scenario's expressions, and no binding says something else; the start
and stop time are the default experiment, and the communication step is the OSP annotation
``osp:FixedStepAlgorithm baseStepSize`` that libcosim reads and OMSimulator's
``oms:SimulationInformation`` (a fixed-step master, ``oms:FixedStepMaster stepSize``) that its
command line needs to open the archive at all. The system's name is made an identifier
(``paper-deadzone-fmu`` -> ``paper_deadzone_fmu``: OMSimulator refuses others). FMI 3.0
components are written with SSP 1.0's types (Float64 as ``ssc:Real``, the integer types as
``ssc:Integer``). :func:`export_osp` writes the same
system as libcosim's ``OspSystemStructure.xml`` beside copies of the FMUs.

SSP has no delay and no dead-zone on connections (only linear, Boolean, integer and
enumeration mappings), so every connection element becomes something the standard has:

- ``deadzone`` -> a ``DeadZone`` FMU instance (channel 1: ``v1 -> u1``);
- ``delay`` -> a ``TransportDelay`` FMU instance (channel 1: ``u1 -> y1``);
- ``gain`` -> ``ssc:LinearTransformation factor = k`` on the connection (OSP: a
  ``LinearTransformation`` function);
- ``saturation`` -> refused (no FMU for it yet: one line, exit 2).

The inserted instances are named ``<target instance>_<target variable>_<type><n>``; the
system's ``adcosim.connection-element`` annotation records, keyed by that name, each one's
element type, parameters and place in the original connection (at system level: OMSimulator
3.0's reader aborts on annotations inside a component), and its ``adcosim.scenario``
annotation the master and the recorded outputs. Other tools ignore both.

:func:`load_ssp` reads a flat SSP system into the same :class:`~orchestration.scenario.load.Scenario`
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

import hashlib
import json
import re
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from fmu_src.models import ELEMENT_MODELS

from ..build import build_with_starts, source_fingerprint
from ..standalone.build import (
    STANDALONE_MODELS, build_kind, build_standalone, generator_fingerprint, resolve_standalone_variant, select_fmus,
)
from ..errors import ScenarioError
from ..cosim.model_description import model_description, start_values
from ..outputs import folder
from ..outputs.results import atomic_write
from .load import load_document, load_scenario
from .schema import Scenario
from .ssd import (
    ADCOSIM, ELEMENT_ANNOTATION, FMU_TYPE, OMS, OMS_ANNOTATION, OSP, OSP_ANNOTATION, OSP_CONFIG,
    SCENARIO_ANNOTATION, SSC, SSD,
    SSD_NAMESPACES, SSV, qname as _q, read_ssp,
)

__all__ = ["export_ssp", "export_osp", "load_ssp", "flat_system", "FlatSystem", "SSD_NAMESPACES"]


_ELEMENT_FMUS = {
    # element type -> (model identifier, input, output, element parameter -> FMU parameter)
    "deadzone": (ELEMENT_MODELS["deadzone"], "v1", "u1",
                 {"b_l": "b1l", "b_r": "b1r", "k_l": "k1l", "k_r": "k1r", "g_l": "g1l", "g_r": "g1r"}),
    "delay": (ELEMENT_MODELS["delay"], "u1", "y1", {"tau": "tau1", "max_delay": "max_delay1", "initial": "initial1"}),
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
    unconnected: dict = field(default_factory=dict)
    """Component -> the inputs it leaves at their start values, meant so (the scenario's
    ``unconnected`` lists, and the inputs of an inserted element FMU that nothing feeds)."""


_SSP_TYPES = {"Float64": "Real", "Float32": "Real",
              **{f"{sign}Int{bits}": "Integer" for sign in ("", "U") for bits in (8, 16, 32, 64)}}
"""FMI 3.0 type -> the SSP 1.0 type element (``ssc:Real``, ...) it is written as; the FMI 2.0
types are SSP's own names."""


def ssp_type(fmi_type: str) -> str | None:
    """The SSP 1.0 connector / parameter type of an FMI 2.0 or 3.0 type (None: a Clock)."""
    if fmi_type == "Clock":
        return None
    return _SSP_TYPES.get(fmi_type, fmi_type)


def _fmi_types(path: Path) -> dict[str, str]:
    return {v.name: ssp_type(v.type) for v in model_description(path).modelVariables}


def _element_component(kind: str, params: dict, name: str, fmus, where: dict) -> FlatComponent:
    identifier, _, _, names = _ELEMENT_FMUS[kind]
    values = []
    for key, value in params.items():
        if kind == "delay" and key == "tau":
            value = value if isinstance(value, str) else repr(float(value))
        elif kind == "delay" and key == "initial":
            value = repr(float(value))
        values.append((names[key], "String" if isinstance(value, str) else "Real",
                       value if isinstance(value, str) else float(value)))
    path = Path(fmus[identifier])
    if getattr(fmus, "standalone", False) and identifier in STANDALONE_MODELS:  # its expressions compiled in
        path = Path(fmus.directory) / f"{identifier}.fmu"
    return FlatComponent(name, path, values, {"type": kind, "parameters": params, **where})


def with_string_starts(path: Path, strings: dict[str, str], fmus) -> Path:
    """The FMU ``path`` with ``strings`` (String parameter -> text) as its own start values.

    For tools that do not apply String parameter bindings (OMSimulator 3.0 aborts on them), the
    exported FMU itself carries the scenario's expressions: ``path`` when its start values are
    already those; for a standalone catalog model its build with the Strings compiled in (and
    as the start values of the ones every value of which is built, ``delay_source``); for an
    adcosim pythonfmu FMU, the FMU rebuilt once from its own slave script with a subclass that
    sets them, into ``<FMU folder>/strings/<fingerprint>/`` (the Python FMUs' folder, else the
    FMU's own). Else (an FMU adcosim did not build) ``path`` itself: its parameter bindings then
    carry the Strings.
    """
    md = model_description(path)
    if all(start_values(md).get(n) == v for n, v in strings.items()):
        return path
    identifier = md.coSimulation.modelIdentifier
    kind = build_kind(path)
    if kind == "standalone" and identifier in STANDALONE_MODELS and getattr(fmus, "directory", None):
        return _standalone_with_strings(identifier, strings, Path(fmus.directory))
    if kind != "python":
        return path
    with zipfile.ZipFile(path) as archive:
        host = json.loads(archive.read("resources/adcosim-host.json"))
        script = archive.read(f"resources/{host['slave_module']}.py").decode()
    script = script.replace(f"{host['package']}.", "")
    python = getattr(fmus, "python", fmus)
    digest = hashlib.sha256((source_fingerprint() + script + repr(sorted(strings.items()))).encode()).hexdigest()[:16]
    base = Path(next(iter(python.values()))).parent if python else path.parent
    target = base / "strings" / digest / f"{identifier}.fmu"
    if not target.is_file():
        variable_step = bool(md.coSimulation.canHandleVariableCommunicationStepSize)
        build_with_starts(script, host["slave_module"].rpartition("_")[0], identifier, target.parent,
                          strings, {"canHandleVariableCommunicationStepSize": variable_step})
    return target


def _standalone_with_strings(identifier: str, strings: dict[str, str], directory: Path) -> Path:
    """The standalone build of the catalog model ``identifier`` whose start values are ``strings``."""
    path = Path(resolve_standalone_variant(identifier, strings, directory))
    if all(start_values(model_description(path)).get(n) == v for n, v in strings.items()):
        return path
    key = f"{generator_fingerprint()}{identifier}{sorted(strings.items())!r}".encode()
    target = directory / "exported" / hashlib.sha256(key).hexdigest()[:16] / f"{identifier}.fmu"
    if not target.is_file():  # every enumerated value built, the scenario's as the start value
        build_standalone(identifier, target.parent, starts=strings)
    return target


def _fixed_strings(component: FlatComponent, fmus) -> FlatComponent:
    """``component`` on an FMU whose own String start values are its String parameters; the
    String bindings such an FMU makes redundant are dropped (see :func:`with_string_starts`)."""
    strings = {n: v for n, kind, v in component.parameters if kind == "String"}
    if not strings:
        return component
    path = with_string_starts(component.path, strings, fmus)
    starts = start_values(model_description(path))
    kept = [(n, kind, v) for n, kind, v in component.parameters if kind != "String" or starts.get(n) != v]
    return FlatComponent(component.name, path, kept, component.element)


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
    components = [_fixed_strings(c, fmus) for c in components]
    sim = scenario.simulation
    return FlatSystem(scenario.name, sim.start, sim.stop, sim.step, sim.master, scenario.outputs,
                      scenario.description, components, connections, _meant_unconnected(scenario, components,
                                                                                        connections))


def _meant_unconnected(scenario: Scenario, components, connections) -> dict:
    """:attr:`FlatSystem.unconnected`: the scenario's lists, and the inputs of the element FMUs
    (a dead-zone FMU's second channel) that no exported connection feeds."""
    meant = {c.name: list(c.unconnected) for c in scenario.components if c.unconnected}
    fed = {target for _, target, _ in connections}
    for c in components:
        if c.element is not None:
            left = [v.name for v in model_description(c.path).modelVariables
                    if v.causality == "input" and f"{c.name}.{v.name}" not in fed]
            if left:
                meant[c.name] = left
    return meant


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


def _sub(parent, ns, tag, **attrib):
    return ET.SubElement(parent, _q(ns, tag), {k: str(v) for k, v in attrib.items()})


def _annotation(parent, kind: str):
    annotations = parent.find(_q(SSD, "Annotations"))  # one Annotations element per parent
    if annotations is None:
        annotations = _sub(parent, SSD, "Annotations")
    return _sub(annotations, SSC, "Annotation", type=kind)


def _omsimulator_annotation(ssd_system, step: float) -> None:
    """OMSimulator's system simulation information: a weakly coupled system (co-simulation) with
    its fixed-step master at ``step`` (s). Its reader takes the system type from the first
    ``ssc:Annotation`` of the system, so this goes first; without it the command line fails
    with ``[NewSystem] internal error``."""
    info = _sub(_sub(_annotation(ssd_system, OMS_ANNOTATION), OMS, "Annotations"), OMS, "SimulationInformation")
    _sub(info, OMS, "FixedStepMaster", description="oms-ma", stepSize=repr(step), relativeTolerance="0.0001")


def _element_annotations(ssd_system, components: list[FlatComponent]) -> None:
    """The ``adcosim.connection-element`` annotation: in its ``adcosim:ConnectionElements``, one
    ``adcosim:ConnectionElement`` per inserted FMU, keyed by its component name. It sits at
    system level because OMSimulator 3.0's reader aborts on ``ssd:Annotations`` inside an
    ``ssd:Component`` (SSP 1.0 allows both)."""
    inserted = [c for c in components if c.element is not None]
    if not inserted:
        return
    holder = _sub(_annotation(ssd_system, ELEMENT_ANNOTATION), ADCOSIM, "ConnectionElements")  # one child only
    for c in inserted:
        _sub(holder, ADCOSIM, "ConnectionElement", component=c.name,
             type=c.element["type"], connection=c.element["connection"], position=c.element["position"],
             source=c.element["source"], target=c.element["target"],
             parameters=json.dumps(c.element["parameters"]))


def ssd_document(system: FlatSystem, resources: dict[Path, str]) -> ET.Element:
    """The ``SystemStructure.ssd`` of ``system`` (FMUs as ``resources/<name>``)."""
    name = re.sub(r"\W", "_", system.name, flags=re.ASCII)  # an identifier: OMSimulator refuses others
    if not name or name[0].isdigit():
        name = f"_{name}"
    root = ET.Element(_q(SSD, "SystemStructureDescription"), {"version": "1.0", "name": name,
                                                              "generationTool": "adcosim"})
    ssd_system = _sub(root, SSD, "System", name=name, description=" ".join(system.description.split()))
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
            if v.causality in ("input", "output") and ssp_type(v.type) is not None:
                connector = _sub(connectors, SSD, "Connector", name=v.name, kind=v.causality)
                typed = _sub(connector, SSC, ssp_type(v.type))
                if v.type == "Enumeration":  # SSP names the enumeration type
                    typed.set("name", v.declaredType.name if v.declaredType is not None else v.name)
        if c.parameters:
            binding = _sub(_sub(comp, SSD, "ParameterBindings"), SSD, "ParameterBinding")
            pset = _sub(_sub(binding, SSD, "ParameterValues"), SSV, "ParameterSet", version="1.0", name=c.name)
            params = _sub(pset, SSV, "Parameters")
            for name, kind, value in c.parameters:
                _sub(_sub(params, SSV, "Parameter", name=name), SSV, kind, value=_value_text(kind, value))
    connections = _sub(ssd_system, SSD, "Connections")
    _omsimulator_annotation(ssd_system, system.step)
    _element_annotations(ssd_system, system.components)
    for source, target, factor in system.connections:
        s_inst, _, s_var = source.partition(".")
        t_inst, _, t_var = target.partition(".")
        conn = _sub(connections, SSD, "Connection", startElement=s_inst, startConnector=s_var,
                    endElement=t_inst, endConnector=t_var)
        if factor is not None:
            _sub(conn, SSC, "LinearTransformation", factor=repr(factor), offset="0")
    note = _sub(_annotation(ssd_system, SCENARIO_ANNOTATION), ADCOSIM, "Scenario", master=system.master,
                outputs=" ".join(system.outputs))
    if system.unconnected:  # adcosim's: so that the archive, read again, warns as the scenario did
        note.set("unconnected", json.dumps(system.unconnected, separators=(",", ":")))
    experiment = _sub(root, SSD, "DefaultExperiment", startTime=repr(system.start), stopTime=repr(system.stop))
    algorithm = _sub(_annotation(experiment, OSP_ANNOTATION), OSP, "Algorithm")
    _sub(algorithm, OSP, "FixedStepAlgorithm", baseStepSize=repr(system.step))
    ET.indent(root)
    return root


def _atomic_zip(target: Path, members: dict[str, bytes | Path]) -> None:
    def fill(stream) -> None:
        with zipfile.ZipFile(stream, "w", zipfile.ZIP_DEFLATED) as archive:
            for name, content in members.items():
                if isinstance(content, Path):
                    archive.write(content, name)
                else:
                    archive.writestr(name, content)

    atomic_write(target, fill)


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
    atomic_write(target, lambda stream: stream.write(data))


def load_ssp(path, overrides: Sequence[str] = (), controller: str | None = None, fmus=None, *,
             restore_elements: bool = False) -> Scenario:
    """Read a flat SSP 1.0 archive as a :class:`Scenario` (see :mod:`orchestration.scenario.ssd`).

    Parameters
    ----------
    path : path-like
        The ``.ssp`` file.
    overrides, controller, fmus
        As for :func:`~orchestration.scenario.load.load_scenario` (``--set`` names the SSP's
        component names).
    restore_elements : bool
        Turn the FMUs adcosim inserted for connection elements back into those elements.

    Raises
    ------
    ScenarioError
        One line naming the file and what it cannot represent.
    """
    document = read_ssp(path, overrides, restore_elements)
    return load_document(document, Path(path), overrides, controller, fmus)



def export_main(args, overrides: Sequence[str]) -> int:
    """``adcosim export``: load the scenario, write ``--ssp`` and/or ``--osp``; the exit code."""
    if not args.ssp and not args.osp:
        raise ScenarioError("adcosim export", "", "give --ssp FILE.ssp and/or --osp DIR")
    if args.ssp and not str(args.ssp).endswith(".ssp"):
        raise ScenarioError("--ssp", str(args.ssp), "the archive's name must end in .ssp")
    for option, target in (("--ssp", args.ssp), ("--osp", args.osp)):
        if target and Path(target).exists() and (Path(target).is_dir() != (option == "--osp")):
            raise ScenarioError(option, str(target), "exists and is a " + ("file" if option == "--osp" else "folder"))
    if args.ssp:  # a file adcosim did not write under the archive's name: refused before anything is built
        folder.check_names(Path(args.ssp).parent, [Path(args.ssp).name], "--ssp")
    fmus = select_fmus(args.fmus, getattr(args, "standalone", False))
    scenario = load_scenario(args.scenario, overrides, fmus=fmus)
    if args.osp:  # and the OSP folder's files, before the archive is written
        names = [*_resources(flat_system(scenario, fmus)).values(), "OspSystemStructure.xml"]
        folder.check_names(args.osp, names, "--osp")
    if args.ssp:
        print(f"wrote {export_ssp(scenario, fmus, args.ssp)}")
    if args.osp:
        print(f"wrote {export_osp(scenario, fmus, args.osp)}")
    return 0
