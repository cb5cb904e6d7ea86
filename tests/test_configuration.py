"""The configuration path: one owner per fact, no import cycle, measured properties.

Static checks on the source (import graph, function length, function-local imports), the
catalog as the one list of models, the grid and Integer checks, the option an error is
blamed on, ``adcosim info``'s dependencies, and "each expression compiled once per run".
"""

from __future__ import annotations

import ast
import re
import zipfile
from pathlib import Path

import pytest

import fmu_src.deadzone
import fmu_src.expressions
import orchestration.cosim.elements
from fake_fmus import _xml, make_fake_fmus
from fmu_src.grid import GridError, communication_steps
from fmu_src.models import CATALOG, CONTROLLERS, MODELS, PARAMETERS
from orchestration import build, cli
from orchestration.scenario import load as scenario
from orchestration.studies import shared as studies
from orchestration.errors import ScenarioError
from orchestration.cosim.master import ALGORITHMS
from orchestration.scenario.schema import Override

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("fmu_src", "fmu_shell", "plant_fmu", "controller_fmu", "orchestration")
CONFIGURATION_PATH = [
    "orchestration/scenario/schema.py", "orchestration/scenario/load.py", "orchestration/cosim/model_description.py",
    "orchestration/hosts/monolithic.py", "orchestration/hosts/execution.py", "orchestration/cosim/elements.py",
    "orchestration/cosim/graph.py", "orchestration/errors.py", "orchestration/cosim/fmi.py",
    "orchestration/cosim/pythonfmu_runtime.py", "fmu_src/models.py", "fmu_src/grid.py",
    "fmu_src/errors.py", "orchestration/build/shapes.py", "orchestration/build/provide.py", "orchestration/scenario/ssd.py", "orchestration/scenario/ssp.py",
    "orchestration/reporting/plots.py", "orchestration/reporting/provenance.py",
]
"""The modules of the configuration path (TOML -> checked scenario -> FMUs)."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_nodes(path: Path):
    """``(node, [(imported base, names)])`` for every import in ``path``, relative ones resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = _module_name(path).rsplit(".", 1)[0] if path.name != "__init__.py" \
        else _module_name(path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield tree, node, [(a.name, ()) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1]
                                + ([base] if base else []))
            yield tree, node, [(base, tuple(a.name for a in node.names))]


def _imports(path: Path):
    """``(imported project module, function-local?)`` for every import in ``path``."""
    local = None
    for tree, node, imported in _import_nodes(path):
        if local is None:
            local = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                     for n in ast.walk(f) if n is not f}
        for base, names in imported:
            for name in [base] + [f"{base}.{n}" for n in names]:
                if name.split(".")[0] in PACKAGES:
                    yield name, id(node) in local


def _graph(late=False):
    """Module -> the project modules it imports (``late``: function-local imports too)."""
    modules = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    edges = {}
    for name, path in modules.items():
        edges[name] = {m for m, in_function in _imports(path) if m in modules and m != name
                       and (late or not in_function)}
    return edges


def _layer_table():
    """Package -> layer number, read from the table under ``## Layers`` in docs/ARCHITECTURE.md."""
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    section = text.split("\n## Layers\n", 1)[1].split("\n## ", 1)[0]
    layers = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.startswith("|") or cells[0] in ("layer", "---"):
            continue
        assert len(cells) == 2 and cells[0].isdigit(), f"not a row of the layer table: {line}"
        for package in re.findall(r"`([\w.]+)`", cells[1].split("(")[0]):
            layers[package] = int(cells[0])
    return layers


def _unit(module, layers):
    """The longest package of the layer table that is ``module`` or contains it (None: none)."""
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in layers:
            return ".".join(parts[:n])
    return None


def _resolved_imports(path, modules):
    """``(module, line)`` for every project module that ``path`` imports, the name of a module
    imported ``from`` a package resolved to that module (``from ..outputs import folder`` is
    ``orchestration.outputs.folder``, not the package)."""
    name = _module_name(path)
    for _, node, imported in _import_nodes(path):
        found = [f"{base}.{n}" if f"{base}.{n}" in modules else base for base, names in imported
                 for n in (names or (None,))] if isinstance(node, ast.ImportFrom) else [b for b, _ in imported]
        for target in found:
            while target not in modules and "." in target:
                target = target.rsplit(".", 1)[0]
            if target in modules and target != name:
                yield target, node.lineno


def test_every_import_follows_the_layer_table():
    """An import of a package in the same layer or above fails, cycle or not, in a function or
    not; so does a module no row of the table places."""
    layers = _layer_table()
    assert len(layers) >= 10, "the layer table of docs/ARCHITECTURE.md was not found"
    modules = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    unplaced = sorted(m for m in modules if _unit(m, layers) is None)
    assert unplaced == [], "modules in no layer of docs/ARCHITECTURE.md: " + ", ".join(unplaced)
    against = []
    for name, path in sorted(modules.items()):
        unit = _unit(name, layers)
        for target, line in _resolved_imports(path, modules):
            other = _unit(target, layers)
            if other != unit and layers[other] >= layers[unit]:
                against.append(f"{path.relative_to(ROOT)}:{line} imports {target} "
                               f"(layer {layers[other]} {other}; {unit} is layer {layers[unit]})")
    assert against == []


def test_no_import_cycle():
    """Not even through a function-local import: a late import is for start-up time or an
    optional extra, never a way around a circle (imports flow one way)."""
    edges = _graph(late=True)
    state: dict[str, int] = {}

    def visit(node, path):
        state[node] = 1
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt] if nxt in path else [node, nxt]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if not state.get(nxt):
                visit(nxt, path + [nxt])
        state[node] = 2

    for node in sorted(edges):
        if not state.get(node):
            visit(node, [node])
    assert "orchestration.hosts.monolithic" not in _reachable(_graph(), "orchestration.scenario.load")


def _reachable(edges, start):
    seen, todo = set(), [start]
    while todo:
        for nxt in edges[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def test_no_function_local_imports_of_project_modules_on_the_configuration_path():
    found = []
    for rel in CONFIGURATION_PATH:
        for name, in_function in _imports(ROOT / rel):
            if in_function:
                found.append(f"{rel}: {name}")
    assert sorted(found) == []


LATE_IMPORTS = {
    "orchestration/__init__.py": "the package's public names resolve on first use, so "
                                 "'import orchestration' loads no FMU machinery",
    "orchestration/__main__.py: orchestration.cli": "a Ctrl-C while the CLI's modules are imported is one line, "
                                                    "not a traceback",
    "orchestration/cli.py": "each subcommand imports what it runs: 'adcosim --help' and "
                            "'--version' start without fmpy and matplotlib",
    "orchestration/studies/commands.py: orchestration.hosts.libcosim": "libcosimpy is an optional extra",
    "fmu_shell/__init__.py": "the slave base resolves on first use: a command reading design constants "
                             "(fmu_shell.design) loads no pythonfmu",
    "orchestration/build/command.py: orchestration.standalone.fmi3": "FMI 3.0's XML writer (xml.etree) loads "
                                                                     "for a build, not at every start",
    "orchestration/standalone/build.py: orchestration.standalone.fmi3": "FMI 3.0's XML writer loads for an FMI 3.0 "
                                                                        "build only",
    "orchestration/cosim/native_steps.py: orchestration.packaging.bundle": "the step runner is compiled by "
                                                                          "the packaging's compiler, once per "
                                                                          "source: off every run's start-up",
}
"""The function-local imports of project modules outside the configuration path, with why."""


def _project_modules():
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def test_every_function_local_import_of_a_project_module_has_a_reason():
    found = set()
    for path in _project_modules():
        rel = path.relative_to(ROOT).as_posix()
        for name, in_function in _imports(path):
            if in_function and rel not in LATE_IMPORTS and f"{rel}: {name}" not in LATE_IMPORTS \
                    and not any(f"{rel}: {name}".startswith(k + ".") for k in LATE_IMPORTS):
                found.add(f"{rel}: {name}")
    assert sorted(found) == []


LONG_FUNCTIONS = {
}
"""Functions over 80 lines, with why."""


def test_no_function_over_80_lines_anywhere_but_the_listed_ones():
    long = []
    for path in _project_modules():
        rel = path.relative_to(ROOT).as_posix()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                    and node.end_lineno - node.lineno + 1 > 80 and f"{rel} {node.name}" not in LONG_FUNCTIONS:
                long.append(f"{rel}:{node.lineno} {node.name}")
    assert long == []


def test_no_function_over_80_lines_on_the_configuration_path():
    long = []
    for rel in CONFIGURATION_PATH + ["orchestration/cli.py", "orchestration/build/__init__.py"]:
        tree = ast.parse((ROOT / rel).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > 80:
                    long.append(f"{rel}:{node.lineno} {node.name} ({length} lines)")
    assert long == []


def test_the_command_line_is_thin_and_progress_is_drawn_in_one_module():
    """cli.py is argparse over library calls (at most 600 lines); every progress line (a
    carriage return written to a stream) is drawn by orchestration/outputs/progress.py."""
    assert len((ROOT / "orchestration" / "cli.py").read_text(encoding="utf-8").splitlines()) <= 600
    drawn = []
    for path in _project_modules():
        if path.relative_to(ROOT).as_posix() == "orchestration/outputs/progress.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "write" \
                    and any(isinstance(c, ast.Constant) and isinstance(c.value, str) and c.value.startswith("\r")
                            for a in node.args for c in ast.walk(a)):
                drawn.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert drawn == []


def test_the_scenario_loader_asks_the_build_package_for_its_fmus_through_provide():
    """scenario/load.py checks, the build package decides what to build: of the builds it
    imports ``orchestration.build.provide`` (the FMUs, the error types) and the checks of a
    shape, never a builder (``build_*``, ``ensure_*``, ``resolve_*``) nor ``orchestration.standalone``."""
    builds = []
    for _, node, imported in _import_nodes(ROOT / "orchestration" / "scenario" / "load.py"):
        for base, names in imported:
            builder = any(n.startswith(("build", "ensure", "resolve")) for n in names)
            if base.startswith("orchestration.standalone") or base == "orchestration.build" or (
                    base.startswith("orchestration.build.") and base != "orchestration.build.provide" and builder):
                builds.append(f"{node.lineno}: {base} {names}")
    assert builds == []


def test_every_list_of_models_derives_from_the_catalog():
    identifiers = [m.identifier for m in MODELS]
    assert list(scenario.BUILTIN_FMUS) == identifiers
    assert list(build.FMU_SCRIPTS) == identifiers
    assert all(build.FMU_SCRIPTS[m.identifier] == ROOT / m.script for m in MODELS)
    assert all(p.is_file() for p in build.FMU_SCRIPTS.values())
    assert PARAMETERS == {m.identifier: m.parameters for m in MODELS}
    assert scenario.CONTROLLERS == {name: m.identifier for name, m in CONTROLLERS.items()}
    assert studies.CONTROLLER_LABELS == {name: m.label for name, m in CONTROLLERS.items()}
    assert scenario.MASTERS == tuple(ALGORITHMS)
    parser = cli.build_parser()
    run = parser._subparsers._group_actions[0].choices["run"]
    choices = {a.dest: a.choices for a in run._actions if a.choices}
    assert tuple(choices["controller"]) == tuple(CONTROLLERS)
    assert tuple(choices["master"]) == tuple(ALGORITHMS)
    assert all(CATALOG[m.identifier].law is not None for m in CONTROLLERS.values())


def test_model_identifiers_are_named_by_the_catalog_not_by_literals():
    """At most 10 string literals in orchestration/ name a catalog model (docstrings and
    ``__all__`` entries, which are Python names, aside): every list, regex and identifier
    test derives from fmu_src.models (family, element, core, shapes...)."""
    pattern = re.compile(r"(?<![A-Za-z])(" + "|".join(m.identifier for m in MODELS) + r")(?![a-z])")
    found = []
    for path in sorted((ROOT / "orchestration").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        skip = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr)}
        skip |= {id(c) for n in ast.walk(tree) if isinstance(n, ast.Assign)
                 and any(getattr(t, "id", None) == "__all__" for t in n.targets) for c in ast.walk(n.value)}
        found += [f"{path.relative_to(ROOT)}:{n.lineno} {n.value[:40]!r}" for n in ast.walk(tree)
                  if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in skip
                  and pattern.search(n.value)]
    assert len(found) <= 10, found


def test_one_grid_check():
    assert communication_steps(0.0, 1.0, 1e-3) == 1000
    assert communication_steps(1.0, 2.0, 0.1) == 10
    assert communication_steps(0.0, 1.0, 1.0) == 1                # one step is a grid
    # the tolerance is relative to max(1, |stop|): 1e-5 s at stop = 1e4, 1e-9 s at stop = 0.5
    assert communication_steps(0.0, 1e4, (1e4 + 1e-6) / 2) == 2
    assert communication_steps(0.0, 0.5, 0.25 + 3.5e-10) == 2
    assert communication_steps(0.0, 1e-6, 1e-9) == 1000          # 1 ns is allowed
    assert communication_steps(0.0, 1e6, 1e-3) == 10**9          # so are 1e9 steps
    with pytest.raises(GridError, match="at most"):
        communication_steps(0.0, 1e6 + 1e-3, 1e-3)
    for args, name, word in [((0.0, 1.0, 0.0), "step", "> 0"),
                             ((1.0, 1.0, 0.1), "stop", "> start"),
                             ((0.0, 1.0, 1e-300), "step", "1 ns"),
                             ((0.0, 1e9, 1e-3), "stop", "at most"),
                             ((0.0, 1.0, 0.3), "step", "whole multiple"),
                             ((0.0, 0.4, 1.0), "step", "whole multiple"),
                             ((2.0, 3.0, 0.3), "step", "(stop - start) = 1.0 s")]:
        with pytest.raises(GridError) as info:
            communication_steps(*args)
        assert info.value.name == name and word in str(info.value)


@pytest.fixture(scope="module")
def fakes(tmp_path_factory):
    return make_fake_fmus(tmp_path_factory.mktemp("fakes"))


def _fails(overrides, fakes, source, key, *words, controller=None):
    with pytest.raises(ScenarioError) as info:
        scenario.load_scenario("paper", overrides, controller, fmus=fakes)
    message = str(info.value)
    assert message.startswith(f"{source}: [{key}]"), message
    for word in words:
        assert word in message, message


def test_grid_errors_name_the_option_that_moved_the_grid(fakes):
    _fails([Override("simulation.stop=1e9", "--stop")], fakes, "--stop", "simulation.stop",
           "at most")
    _fails([Override("simulation.step=1e-300", "--step")], fakes, "--step", "simulation.step",
           "1 ns")
    # step is the file's, but the stop of --stop made it misfit: blame --stop
    _fails([Override("simulation.stop=0.0005", "--stop")], fakes, "--stop", "simulation.stop",
           "whole multiple")
    _fails(["simulation.step=0.3"], fakes, "--set", "simulation.step", "whole multiple")


def test_cli_passes_stop_and_step_with_their_options():
    args = cli.build_parser().parse_args(["run", "--stop", "1e9", "--step", "0.5",
                                          "--set", "plant.m1=6"])
    sets = cli._simulation_overrides(args)
    assert sets == ["plant.m1=6", "simulation.stop=1000000000.0", "simulation.step=0.5"]
    assert [scenario.origin_of(s) for s in sets] == ["--set", "--stop", "--step"]


def test_integer_parameters_out_of_range_are_refused(fakes):
    scenario.load_scenario("paper", ["controller.n_hidden=10"], "neural", fmus=fakes)
    _fails(["controller.n_hidden=4294967297"], fakes, "--set",
           "component[controller].parameters.n_hidden", "out of range", "2147483647",
           controller="neural")
    _fails(["controller.n_hidden=-2147483649"], fakes, "--set",
           "component[controller].parameters.n_hidden", "out of range", controller="neural")


def test_info_reads_a_missing_dependencies_attribute_as_all_inputs(tmp_path):
    spec = dict(inputs=("a", "b"), outputs={"y": None, "z": ()}, parameters={})
    path = tmp_path / "Odd.fmu"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", _xml("Odd", spec))
    text = cli.describe_fmu(path)
    assert "[depends on: a, b]" in text
    assert "[depends on: no inputs]" in text  # z declares an empty dependency list
    bad = tmp_path / "Bad.fmu"
    bad.write_text("not a zip")
    with pytest.raises(ScenarioError, match="cannot read the model description"):
        cli.describe_fmu(bad)


@pytest.mark.fmu
def test_each_expression_compiled_once_per_run(built_fmus, monkeypatch, tmp_path):
    """Load + co-simulation + monolithic reference: every tau(t) text and every dead-zone
    branch expression compiled once."""
    from orchestration.hosts.execution import run
    from orchestration.hosts.monolithic import run_monolithic

    compiled: list[str] = []
    original = fmu_src.expressions.compile_expression

    def counting(text, variables=("t",)):
        compiled.append(text)
        return original(text, variables)

    monkeypatch.setattr(fmu_src.expressions, "compile_expression", counting)
    monkeypatch.setattr(fmu_src.deadzone, "compile_expression", counting)
    monkeypatch.setattr(orchestration.cosim.elements, "compile_expression", counting)
    source = ROOT / "orchestration" / "scenario" / "builtin" / "paper-external-delay.toml"
    linear = '{type = "deadzone", b_l = -0.5, b_r = 0.5, k_l = 0.5, k_r = 1.5}'
    branched = '{type = "deadzone", b_l = -0.5, b_r = 0.5, k_l = 0.5, k_r = 1.5, g_l = "0.5*(v + 0.5)"}'
    text = source.read_text(encoding="utf-8")
    assert text.count(linear) == 1
    path = tmp_path / "paper-external-delay.toml"
    path.write_text(text.replace(linear, branched), encoding="utf-8")
    loaded = scenario.load_scenario(path, ["simulation.stop=0.05"], fmus=built_fmus)
    run(loaded)
    run_monolithic(loaded)
    texts = [e.parameter_dict["tau"] for c in loaded.connections for e in c.elements
             if e.type == "delay" and isinstance(e.parameter_dict["tau"], str)]
    assert len(texts) == 4
    branches = [e.parameter_dict["g_l"] for c in loaded.connections for e in c.elements
                if e.type == "deadzone" and e.parameter_dict.get("g_l")]
    assert branches == ["0.5*(v + 0.5)"]
    texts += branches
    assert sorted(compiled) == sorted(texts), compiled


def test_report_and_code_cite_only_the_shipped_specification():
    """``MODEL.md`` citations point at ``docs/MODEL.md``, which exists and has the sections."""
    spec = (ROOT / "docs" / "MODEL.md").read_text(encoding="utf-8")
    for section in range(1, 9):
        assert f"\n## {section}. " in spec, section
    for rel in ("orchestration/studies/commands.py", "orchestration/reporting/report.py"):
        text = (ROOT / rel).read_text(encoding="utf-8")
        for line in text.splitlines():
            if "MODEL.md" in line:
                assert "docs/MODEL.md" in line, f"{rel}: {line.strip()}"


def test_code_and_docs_cite_only_files_in_the_repository():
    """Every ``NAME.md`` the product code, the README and docs/ name is a file of the
    repository (the project's conventions are docs/CONVENTIONS.md, not a file elsewhere);
    ``report.md`` is a file adcosim writes, not a citation."""
    shipped = {p.name for p in ROOT.rglob("*.md") if ".git" not in p.parts}
    texts = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")] + [ROOT / "README.md"] \
        + sorted((ROOT / "docs").glob("*.md"))
    missing = sorted({f"{p.relative_to(ROOT)}: {name}" for p in texts
                      for name in re.findall(r"\b([A-Za-z][\w-]*\.md)\b", p.read_text(encoding="utf-8"))
                      if name not in shipped and name != "report.md"})
    assert missing == []


def test_a_loaded_scenario_pickles_and_its_elements_rebuild(fakes):
    import pickle

    loaded = scenario.load_scenario("paper-external-delay", fmus=fakes)
    again = pickle.loads(pickle.dumps(loaded))
    assert again == loaded
    delay = again.connections[-1].build_elements(0.0, 1e-3)[0]
    original = loaded.connections[-1].build_elements(0.0, 1e-3)[0]
    assert [delay(k * 1e-3, float(k)) for k in range(5)] == \
        [original(k * 1e-3, float(k)) for k in range(5)]


def test_one_atomic_writer():
    """Files are replaced atomically by ``orchestration.outputs.results`` (``atomic_write`` and the
    streaming CSV writer), by the FMU build (pythonfmu needs a file name to build into) and by
    the compiler of the step runner (``orchestration.packaging.bundle``: the compiler writes a file)."""
    replacing = sorted(p.relative_to(ROOT).as_posix() for p in _project_modules()
                       if "os.replace(" in p.read_text(encoding="utf-8")
                       or "mkstemp(" in p.read_text(encoding="utf-8"))
    assert replacing == ["orchestration/build/__init__.py", "orchestration/outputs/results.py",
                         "orchestration/packaging/bundle.py"]
