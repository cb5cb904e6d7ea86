"""Standalone FMUs in other tools' hosts, with no Python on the machine and on Windows.

Three harnesses, each proven here on a tiny standalone FMU of the tests' own
(``tests/tiny_fmu.c``, built through :mod:`orchestration.packaging.toolchain`), whose numbers a
few lines of Python reproduce bit for bit:

- **no Python** (``tests/hidden_python.py``): the host runs under ``env -i`` in a mount namespace
  where every Python installation is covered by an empty tmpfs or file. A pythonfmu FMU fails
  there (the positive control); a standalone FMU runs.
- **Windows**: ``tests/c_host.c`` cross-compiled with MinGW-w64 loads ``binaries/win64/<id>.dll``
  with ``LoadLibraryA`` under Wine (a private ``WINEPREFIX``). MinGW's libm is not glibc's: the
  results of ``sin``/``exp``/``tanh`` differ in the last bit for some inputs, so outputs through
  them agree to round-off and everything else bit for bit.
- **other tools**: the FMU Compliance Checker and fmusim from ``../shared/tools/fmi-hosts``.

Each test skips, with its reason, where its tool is missing.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

import hidden_python
from orchestration.packaging import toolchain

HERE = Path(__file__).resolve().parent
FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"

TINY_GUID = "{6c0e3d2a-16b0-4e6f-9a1b-7d1e2f3a4b5c}"
TINY_ID = "TinyOscillator"
STEP, STOP = 1e-3, 20.0

needs_no_python_harness = pytest.mark.skipif(hidden_python.unavailable() is not None,
                                             reason=f"no-Python harness: {hidden_python.unavailable()}")
needs_mingw = pytest.mark.skipif(shutil.which(toolchain.MINGW) is None,
                                 reason="no MinGW-w64 cross-compiler (Debian: gcc-mingw-w64-x86-64)")
needs_wine = pytest.mark.skipif(shutil.which("wine") is None, reason="no wine (Debian: wine64)")


def _host_tool(fmi_hosts, name):
    """A program of the shared FMI hosts (the ``fmi_hosts`` fixture's folder); skips without it."""
    path = fmi_hosts / name
    if not os.access(path, os.X_OK):
        pytest.skip(f"{name} not found in {fmi_hosts} (the shared FMI hosts)")
    return path


# -- the tiny standalone FMU and its Python twin ---------------------------------------------

TINY_DESCRIPTION = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{TINY_ID}" guid="{TINY_GUID}"
  description="A damped oscillator (the standalone hosts' test FMU)" generationTool="adcosim tests"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{TINY_ID}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true"
    canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false">
    <SourceFiles><File name="tiny_fmu.c"/></SourceFiles>
  </CoSimulation>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="1" causality="output" variability="continuous" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="2" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="k" valueReference="4" causality="parameter" variability="fixed" initial="exact"><Real start="2"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies=""/><Unknown index="3" dependencies=""/><Unknown index="4" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="4" dependencies=""/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


@pytest.fixture(scope="session")
def tiny_fmu(tmp_path_factory):
    """``(fmu file, extracted folder)`` of the tiny FMU: linux64 always, win64 where MinGW is."""
    root = tmp_path_factory.mktemp("tiny")
    folder = root / TINY_ID
    toolchain.compile_shared_library([HERE / "tiny_fmu.c"], [FMI_HEADERS],
                                     folder / "binaries" / "linux64" / f"{TINY_ID}.so")
    if shutil.which(toolchain.MINGW):
        toolchain.compile_shared_library([HERE / "tiny_fmu.c"], [FMI_HEADERS],
                                         folder / "binaries" / "win64" / f"{TINY_ID}.dll", "win64")
    (folder / "sources").mkdir()
    shutil.copy(HERE / "tiny_fmu.c", folder / "sources" / "tiny_fmu.c")
    (folder / "modelDescription.xml").write_text(TINY_DESCRIPTION)
    fmu = root / f"{TINY_ID}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(folder).as_posix())
    return fmu, folder


def tiny_twin(stop=STOP, step=STEP, coupled=True):
    """The tiny FMU's numbers in Python: rows ``(t, a.x, a.v, a.y, b.y)`` of two instances
    coupled as :data:`COUPLED_WIRING` says (``a.u <- b.x``, ``b.u <- a.v``), or, with
    ``coupled=False``, rows ``(t, x, v, y)`` of one instance with ``u = 0``."""
    def output(s):
        return math.sin(s["x"]) * math.exp(-0.1 * s["t"]) + math.tanh(s["v"])

    def do_step(s, t, h):
        dt = h / 10
        for _ in range(10):
            acc = -s["k"] * s["x"] - 0.3 * s["v"] + s["u"]
            s["x"] = s["x"] + dt * s["v"]
            s["v"] = s["v"] + dt * acc
        s["t"] = t + h

    fmus = [{"u": 0.0, "x": 1.0, "v": 0.0, "k": 2.0, "t": 0.0} for _ in range(2 if coupled else 1)]
    rows, n = [], round(stop / step)
    for k in range(n + 1):
        t = k * step
        if coupled:
            fmus[0]["u"] = fmus[1]["x"]
            fmus[1]["u"] = fmus[0]["v"]
            rows.append((t, fmus[0]["x"], fmus[0]["v"], output(fmus[0]), output(fmus[1])))
        else:
            rows.append((t, fmus[0]["x"], fmus[0]["v"], output(fmus[0])))
        if k == n:
            break
        for s in fmus:
            do_step(s, t, step)
    return np.array(rows)


COUPLED_WIRING = "0 0 1 1\n1 0 0 2\nrecord 0 1 a.x\nrecord 0 2 a.v\nrecord 0 3 a.y\nrecord 1 3 b.y\n"
"""``tests/c_host.c`` wiring of two tiny instances: a.u <- b.x, b.u <- a.v; four columns."""


def _loop_args(tmp_path, folder, out, stop=STOP):
    wiring = tmp_path / "wiring.txt"
    wiring.write_text(COUPLED_WIRING)
    spec = f"{TINY_ID}:{folder}:{TINY_GUID}"
    return ["loop", repr(STEP), repr(stop), str(out), str(wiring), f"a={spec}", f"b={spec}"]


# -- the hosts -----------------------------------------------------------------------------

@pytest.fixture(scope="session")
def win_host(tmp_path_factory):
    """``tests/c_host.c`` cross-compiled for Windows (``c_host.exe``; needs only Windows DLLs)."""
    if shutil.which(toolchain.MINGW) is None:
        pytest.skip("no MinGW-w64 cross-compiler (Debian: gcc-mingw-w64-x86-64)")
    exe = tmp_path_factory.mktemp("win_host") / "c_host.exe"
    subprocess.run([*toolchain.compiler_for("win64"), *toolchain.IEEE_FLAGS, "-static-libgcc",
                    "-D__USE_MINGW_ANSI_STDIO=1", "-o", str(exe), str(HERE / "c_host.c")],
                   check=True, capture_output=True, text=True)
    assert {d.lower() for d in toolchain.linked_libraries(exe, "win64")} <= {"kernel32.dll", "msvcrt.dll"}
    return exe


@pytest.fixture(scope="session")
def wine(tmp_path_factory):
    """``run(args, hidden=False)``: run a Windows program under Wine in a private prefix (made
    once, ~5 s), optionally inside the no-Python harness; the completed process."""
    if shutil.which("wine") is None:
        pytest.skip("no wine (Debian: wine64)")
    env = {"WINEPREFIX": str(tmp_path_factory.mktemp("wineprefix")), "WINEDEBUG": "-all"}

    def run(args, hidden=False, timeout=300):
        if hidden:
            return hidden_python.run_without_python(["wine", *map(str, args)], env=env, timeout=timeout)
        return subprocess.run(["env", "-i", f"PATH={hidden_python.BARE_PATH}", *(f"{k}={v}" for k, v in env.items()),
                               "wine", *map(str, args)], capture_output=True, text=True, timeout=timeout)

    run([shutil.which("true") or "/bin/true"])  # creates the prefix (a Unix path: wine just reports it)
    yield run
    subprocess.run(["wineserver", "-k"], env={**os.environ, **env}, capture_output=True)


# -- the harness itself ----------------------------------------------------------------------

@needs_no_python_harness
def test_the_harness_hides_every_python():
    import sys
    import sysconfig

    folders, files = hidden_python.python_installations()
    assert hidden_python.is_hidden(sys.executable) and hidden_python.is_hidden(os.__file__)
    library = Path(sysconfig.get_config_var("LIBDIR") or "/nonexistent") / (sysconfig.get_config_var("INSTSONAME") or "-")
    assert not library.exists() or hidden_python.is_hidden(library)
    names = " ".join(("python", "python3", *(Path(f).name for f in files if "/bin/" in f)))
    script = (f"for p in {names}; do command -v $p && exit 11; done; "
              + "".join(f"[ -z \"$(ls -A '{f}')\" ] || exit 12; " for f in folders)
              + "".join(f"[ -s '{f}' ] && exit 13; " for f in files)
              + "[ -z \"$(env | grep -v '^PATH=\\|^PWD=\\|^SHLVL=\\|^_=')\" ] || exit 14; echo hidden")
    proc = hidden_python.run_without_python(["sh", "-c", script])
    assert proc.returncode == 0 and proc.stdout.strip() == "hidden", (proc.returncode, proc.stdout, proc.stderr)


@needs_no_python_harness
@pytest.mark.fmu
def test_a_pythonfmu_fmu_fails_where_python_is_hidden(c_host, tmp_path):
    """The positive control: the harness really takes Python away from a C host."""
    from fmpy import extract

    from orchestration.build import build_fmu
    from orchestration.cosim.model_description import model_description

    path = build_fmu("Reference", tmp_path)
    spec = f"reference=Reference:{extract(str(path))}:{model_description(path).guid}"
    seen = subprocess.run(["env", "-i", f"PATH={hidden_python.BARE_PATH}", str(c_host), "instantiate", spec],
                          capture_output=True, text=True, timeout=120)
    assert seen.returncode == 0 and "instantiated" in seen.stdout, seen.stderr
    hidden = hidden_python.run_without_python([c_host, "instantiate", spec], timeout=120)
    assert hidden.returncode != 0 and "instantiated" not in hidden.stdout
    assert "libpython" in hidden.stderr.lower() or "python" in hidden.stderr.lower(), hidden.stderr


# -- the tiny FMU in every host ----------------------------------------------------------------

def test_tiny_fmu_is_standalone(tiny_fmu):
    _, folder = tiny_fmu
    so = folder / "binaries" / "linux64" / f"{TINY_ID}.so"
    assert set(toolchain.linked_libraries(so, "linux64")) <= {"libc.so.6", "libm.so.6"}
    assert all(name.startswith("fmi2") for name in toolchain.exported_symbols(so, "linux64"))


@needs_no_python_harness
def test_bare_c_host_without_python_gives_the_python_numbers(c_host, tiny_fmu, tmp_path):
    _, folder = tiny_fmu
    out = tmp_path / "linux.csv"
    proc = hidden_python.run_without_python([c_host, *_loop_args(tmp_path, folder, out)])
    assert proc.returncode == 0, proc.stderr
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(rows, tiny_twin())
    assert np.ptp(rows[:, 1]) > 0.5  # it oscillated


@needs_mingw
@needs_wine
def test_windows_dll_under_wine_gives_the_linux_numbers(c_host, win_host, wine, tiny_fmu, tmp_path):
    """The DLL and the host cross-compiled with MinGW, run under Wine (with Python hidden where
    the harness can run): the arithmetic is bit for bit that of Linux; outputs through
    sin/exp/tanh differ by MinGW's libm, at most a few units in the last place."""
    _, folder = tiny_fmu
    linux, windows = tmp_path / "linux.csv", tmp_path / "windows.csv"
    subprocess.run([c_host, *_loop_args(tmp_path, folder, linux)], check=True, capture_output=True, timeout=300)
    proc = wine([win_host, *_loop_args(tmp_path, folder, windows)], hidden=hidden_python.unavailable() is None)
    assert proc.returncode == 0, proc.stderr
    a = np.loadtxt(linux, delimiter=",", skiprows=1)
    b = np.loadtxt(windows, delimiter=",", skiprows=1)
    assert a.shape == b.shape == (round(STOP / STEP) + 1, 5)
    np.testing.assert_array_equal(b[:, :3], a[:, :3])   # time, x, v: + and * only
    for j in (3, 4):  # y = sin(x) exp(-0.1 t) + tanh(v): terms of order 1, a few ulp of 1 (2.8e-16 measured)
        assert np.max(np.abs(b[:, j] - a[:, j])) <= 4 * np.finfo(float).eps, j
    assert (b[:, 3] != a[:, 3]).any(), "MinGW's libm agreed everywhere: update this test's docstring"


@needs_no_python_harness
def test_fmucheck_without_python_finds_no_error(fmi_hosts, tiny_fmu, tmp_path):
    checker = _host_tool(fmi_hosts, "fmuCheck.linux64")
    fmu, _ = tiny_fmu
    out, log = tmp_path / "out.csv", tmp_path / "log.txt"
    proc = hidden_python.run_without_python([checker, "-h", "1e-3", "-s", "2", "-o", out, "-e", log, fmu],
                                            cwd=tmp_path)
    text = log.read_text() + proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "0 Error(s)" in text and "0 Warning(s)" in text, text
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert abs(rows["x"][-1] - tiny_twin(2.0, 1e-3, coupled=False)[-1, 1]) < 1e-12


@needs_no_python_harness
def test_fmusim_without_python_gives_the_python_numbers(fmi_hosts, tiny_fmu, tmp_path):
    fmusim = _host_tool(fmi_hosts, "fmusim")
    fmu, _ = tiny_fmu
    out = tmp_path / "fmusim.csv"
    proc = hidden_python.run_without_python([fmusim, "--interface-type", "cs", "--stop-time", "2",
                                             "--output-interval", "1e-3", "--output-file", out, fmu], cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = np.genfromtxt(out, delimiter=",", names=True)
    twin = tiny_twin(2.0, 1e-3, coupled=False)
    assert len(rows) == len(twin)
    # fmusim's clock is not start + k*H (its times differ from k*H in the last bit in about 10 %
    # of the rows) and its CSV has 16 digits: the state agrees to round-off (3e-15 measured)
    for name, j in (("x", 1), ("v", 2), ("y", 3)):
        np.testing.assert_allclose(rows[name], twin[:, j], rtol=0, atol=1e-13, err_msg=name)


# -- adcosim's standalone FMUs in the hosts ------------------------------------------------------

LOOP_STOP = 20.0
CALM = 3.0
"""Up to this time [s] the Windows and Linux builds of the paper loop agree to round-off; later the
switching law amplifies MinGW's last-bit libm differences (see the Wine test)."""


@pytest.fixture(scope="session")
def paper_loop(standalone_fmus, tmp_path_factory):
    """The closed loop of ``paper-deadzone-fmu`` (reference -> controller -> dead-zone FMU ->
    plant, Gauss-Seidel) with the standalone FMUs, 20 s, as ``tests/c_host.c`` runs it:
    ``(host arguments with "OUT" for the CSV, the scenario)``."""
    from fmpy import extract

    from orchestration.cosim.model_description import model_description
    from orchestration.scenario.load import load_scenario

    scenario = load_scenario("paper-deadzone-fmu", [f"simulation.stop={LOOP_STOP}", "simulation.master=gauss-seidel"],
                             fmus=standalone_fmus)
    components = [c.name for c in scenario.components]
    mds = {c.name: model_description(c.path) for c in scenario.components}
    vr = {n: {v.name: v.valueReference for v in md.modelVariables} for n, md in mds.items()}
    index = {n: i for i, n in enumerate(components)}
    lines = [f"{index[d]} {vr[d][i]} {index[s]} {vr[s][o]}"
             for s, o, d, i in ((*c.source.split("."), *c.target.split(".")) for c in scenario.connections)]
    lines += [f"record {index[n.split('.')[0]]} {vr[n.split('.')[0]][n.split('.', 1)[1]]} {n}" for n in scenario.outputs]
    wiring = tmp_path_factory.mktemp("paper_loop") / "wiring.txt"
    wiring.write_text("\n".join(lines) + "\n")
    specs = [f"{c.name}={mds[c.name].coSimulation.modelIdentifier}:{extract(str(c.path))}:{mds[c.name].guid}"
             for c in scenario.components]
    return ["loop", repr(scenario.simulation.step), repr(LOOP_STOP), "OUT", str(wiring), *specs], scenario


def _table(result, scenario):
    return np.column_stack([result.time, *(result[name] for name in scenario.outputs)])


@pytest.fixture(scope="session")
def adcosim_rows(paper_loop):
    """adcosim's numbers for the loop: the monolithic reference (the Python cores in-process),
    which equals the co-simulation with the Python FMUs bit for bit."""
    from orchestration.hosts.monolithic import run_monolithic

    _, scenario = paper_loop
    return _table(run_monolithic(scenario), scenario)


def _run_loop(host, paper_loop, out, runner):
    args, scenario = paper_loop
    proc = runner([host, *(str(out) if a == "OUT" else a for a in args)])
    assert proc.returncode == 0, proc.stderr[-2000:]
    header = out.read_text().split("\n", 1)[0].split(",")
    assert header == ["time", *scenario.outputs]
    return np.loadtxt(out, delimiter=",", skiprows=1)


@needs_no_python_harness
def test_fmucheck_without_python_passes_every_standalone_fmu(fmi_hosts, standalone_fmus, tmp_path):
    """0 errors on every FMU; the one warning left is the fixed-step FMUs' (the plant fixes its
    RK4 grid at the first step, the transport delay its sampling grid), which say so
    (canHandleVariableCommunicationStepSize="false"), as their Python FMUs do."""
    from orchestration.build import FMU_OPTIONS

    fixed_step = {name for name, options in FMU_OPTIONS.items()
                  if options.get("canHandleVariableCommunicationStepSize") is False}
    checker = _host_tool(fmi_hosts, "fmuCheck.linux64")
    for name, fmu in standalone_fmus.items():
        log = tmp_path / f"{name}.log"
        proc = hidden_python.run_without_python([checker, "-h", "1e-3", "-s", "2", "-o", tmp_path / f"{name}.csv",
                                                 "-e", log, fmu], cwd=tmp_path)
        text = log.read_text()
        assert proc.returncode == 0 and "\t0 Error(s)" in text, (name, text[-2000:])
        warnings = {line.strip() for line in text.splitlines() if "[WARNING]" in line}
        allowed = {"[WARNING][FMUCHK] FMU does not support variable communication stepsize. Stepsize may not be "
                   "altered to reach stopTime exactly."} if name in fixed_step else set()
        assert warnings <= allowed, (name, warnings)


@needs_no_python_harness
def test_paper_loop_in_a_bare_c_host_without_python_gives_adcosims_numbers(c_host, paper_loop, adcosim_rows, tmp_path):
    rows = _run_loop(c_host, paper_loop, tmp_path / "loop.csv", hidden_python.run_without_python)
    assert rows.shape == adcosim_rows.shape == (round(LOOP_STOP / 1e-3) + 1, adcosim_rows.shape[1])
    differing = np.nonzero((rows != adcosim_rows).any(axis=1))[0]
    assert differing.size == 0, f"first differing row at t = {rows[differing[0], 0]!r} s"


@needs_mingw
@needs_wine
def test_paper_loop_with_windows_dlls_under_wine_gives_the_linux_numbers(c_host, win_host, wine, paper_loop,
                                                                        adcosim_rows, tmp_path):
    """The win64 DLLs and the host under Wine (Python hidden where the harness can run). MinGW's
    libm differs from glibc's in the last bit for some inputs (the reference's sin at t = 0.144 s
    is the first), so: the communication times bit for bit; up to CALM the states agree to
    2.2e-16 and the switching outputs to 1e-11; over 20 s the sliding-mode chattering amplifies
    the last bit (measured: q1 5.1e-8 rad, q2 5.6e-7 rad, qd2 8.3e-4 rad/s, v2 0.24 N.m at a
    switching instant) while the tracking metrics agree to 1e-6 relative."""
    _, scenario = paper_loop
    rows = _run_loop(win_host, paper_loop, tmp_path / "wine.csv",
                     lambda cmd: wine(cmd, hidden=hidden_python.unavailable() is None))
    linux = adcosim_rows
    assert rows.shape == linux.shape
    np.testing.assert_array_equal(rows[:, 0], linux[:, 0])
    column = {name: j for j, name in enumerate(["time", *scenario.outputs])}
    calm = linux[:, 0] <= CALM
    for name, j in column.items():
        scale = 2.3e-16 if name.startswith(("plant.q", "controller.e", "controller.W_hat", "reference.")) else 1e-11
        assert np.max(np.abs(rows[calm, j] - linux[calm, j])) <= scale, name
    for name in ("plant.q1", "plant.q2"):
        j = column[name]
        assert np.max(np.abs(rows[:, j] - linux[:, j])) <= 2e-6, name
    for name in ("controller.e1", "controller.e2"):
        j = column[name]
        rms = [float(np.sqrt(np.mean(table[:, j] ** 2))) for table in (rows, linux)]
        assert abs(rms[0] - rms[1]) <= 1e-6 * rms[1], (name, rms)
    assert (rows != linux).any(), "Wine agreed bit for bit: MinGW's libm now matches glibc's; tighten this test"


@needs_no_python_harness
def test_fmusim_without_python_reproduces_the_loop_fmu_by_fmu(fmi_hosts, standalone_fmus, paper_loop, adcosim_rows, tmp_path):
    """fmusim runs one FMU on recorded inputs: the plant fed adcosim's torques gives its angles."""
    fmusim = _host_tool(fmi_hosts, "fmusim")
    _, scenario = paper_loop
    column = {name: j for j, name in enumerate(["time", *scenario.outputs])}
    stop = 2.0
    rows = adcosim_rows[adcosim_rows[:, 0] <= stop]
    inputs = tmp_path / "torques.csv"
    np.savetxt(inputs, rows[:, [0, column["plant.u1"], column["plant.u2"]]], delimiter=",", fmt="%.17g",
               header='"time","u1","u2"', comments="")
    out = tmp_path / "plant.csv"
    proc = hidden_python.run_without_python(
        [fmusim, "--interface-type", "cs", "--stop-time", repr(stop), "--output-interval", "1e-3",
         "--input-file", inputs, "--output-file", out, standalone_fmus["Manipulator"]], cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    plant = np.genfromtxt(out, delimiter=",", names=True)
    assert len(plant) == len(rows)
    for name in ("q1", "q2"):
        np.testing.assert_allclose(plant[name], rows[:, column[f"plant.{name}"]], rtol=0, atol=1e-12, err_msg=name)


SOURCES_RECIPE = ("-shared", "-fPIC", "-O2", "-ffp-contract=off", "-fno-fast-math", "-fno-builtin")
"""What the README tells a user on another platform (macOS: ``-dynamiclib`` for ``-shared``) to
compile an FMU's ``sources/`` with: the sources are complete, and these flags keep IEEE semantics."""


def test_sources_compile_on_their_own_to_the_same_numbers(c_host, paper_loop, adcosim_rows, tmp_path):
    """The controller's library rebuilt from its ``sources/`` alone with the README's recipe."""
    from orchestration.packaging.toolchain import find_c_compiler

    args, scenario = paper_loop
    spec = next(a for a in args if a.startswith("controller="))
    identifier, folder, _ = spec.split("=", 1)[1].split(":")
    copy = tmp_path / "controller"
    shutil.copytree(folder, copy)
    shutil.rmtree(copy / "binaries")
    library = copy / "binaries" / "linux64" / f"{identifier}.so"
    library.parent.mkdir(parents=True)
    sources = sorted(str(p) for p in (copy / "sources").glob("*.c"))
    subprocess.run([*find_c_compiler(), *SOURCES_RECIPE, f"-I{copy / 'sources'}", "-o", str(library), *sources, "-lm"],
                   check=True, capture_output=True, timeout=600)
    moved = (paper_loop[0][:args.index(spec)] + [spec.replace(folder, str(copy))]
             + paper_loop[0][args.index(spec) + 1:], scenario)
    rows = _run_loop(c_host, moved, tmp_path / "loop.csv",
                     lambda cmd: subprocess.run(cmd, capture_output=True, text=True, timeout=300))
    differing = np.nonzero((rows != adcosim_rows).any(axis=1))[0]
    assert differing.size == 0, f"first differing row at t = {rows[differing[0], 0]!r} s"


OMS_LOOP = """oms_setTempDirectory("{tmp}")
oms_newModel("m")
oms_addSystem("m.root", oms_system_wc)
{submodels}
{connections}
oms_setResultFile("m", "{out}")
oms_setStopTime("m", {stop!r})
oms_setFixedStepSize("m.root", {step!r})
oms_setLoggingInterval("m", {step!r})
oms_instantiate("m")
oms_initialize("m")
oms_simulate("m")
oms_terminate("m")
oms_delete("m")
"""
"""The loop as an OMSimulator Lua script: its command line runs it with no Python."""


@needs_no_python_harness
def test_omsimulator_without_python_runs_the_paper_loop_to_adcosims_numbers(fmi_hosts, paper_loop, adcosim_rows, tmp_path):
    """OMSimulator's command line (a Lua script, no Python) on the standalone FMUs. It adds the
    step to its clock (the stop time given is the summed one, so that every step is a whole one
    and the rows fall on adcosim's points), solves the loop through the dead-zone as an algebraic loop each step (its CSV holds
    a row before and one after; the last is the step's result) and writes 12 digits: q and the
    weights agree to 1e-10 up to CALM (5e-12 measured), then the chattering amplifies round-off
    as in the Wine test (q to 2e-6; 4.6e-7 measured over 20 s). 5 s of the loop (20 s take 8 s)."""
    oms = fmi_hosts / "omsimulator"
    _host_tool(fmi_hosts, "omsimulator/bin/OMSimulator")
    _, scenario = paper_loop
    step = scenario.simulation.step
    stop = 5.0
    summed = 0.0
    for _ in range(round(stop / step)):
        summed += step
    submodels = "\n".join(f'oms_addSubModel("m.root.{c.name}", "{c.path}")' for c in scenario.components)
    connections = "\n".join(f'oms_addConnection("m.root.{c.source}", "m.root.{c.target}")' for c in scenario.connections)
    out = tmp_path / "oms.csv"
    script = tmp_path / "loop.lua"
    (tmp_path / "tmp").mkdir()
    script.write_text(OMS_LOOP.format(tmp=tmp_path / "tmp", submodels=submodels, connections=connections, out=out,
                                      stop=summed, step=step))
    proc = hidden_python.run_without_python([oms / "bin" / "OMSimulator", script], cwd=tmp_path,
                                            env={"LD_LIBRARY_PATH": str(oms / "lib" / "x86_64-linux-gnu")})
    assert proc.returncode == 0 and "error:" not in proc.stdout, proc.stdout[-3000:]
    table = np.genfromtxt(out, delimiter=",", names=True)
    rows = table[np.r_[np.diff(table["time"]) > 0, True]]  # the last row of each communication point
    expected = adcosim_rows[adcosim_rows[:, 0] <= stop]
    assert len(rows) == len(expected)
    column = {name: j for j, name in enumerate(["time", *scenario.outputs])}
    calm = expected[:, 0] <= CALM
    for name in ("plant.q1", "plant.q2", "controller.W_hat1", "controller.W_hat2"):
        ours = expected[:, column[name]]
        theirs = rows["mroot" + name.replace(".", "")]
        assert np.max(np.abs(theirs[calm] - ours[calm])) <= 1e-10, name
        if name.startswith("plant"):
            assert np.max(np.abs(theirs - ours)) <= 2e-6, name


def test_every_standalone_binary_needs_only_system_libraries_and_exports_fmi2_only(standalone_fmus, tmp_path):
    """Each platform's library of each standalone FMU: the C library and libm (linux64) or
    Windows system DLLs (win64) only; exported: the FMI 2.0 functions of co-simulation (the
    common ones and the CS ones, not Model Exchange's) and nothing else."""
    from fmpy import extract

    from tests.test_c_host import FMI2_FUNCTIONS

    model_exchange = {"fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
                      "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives",
                      "fmi2GetEventIndicators", "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates"}
    co_simulation = sorted(set(FMI2_FUNCTIONS) - model_exchange)

    allowed = {"linux64": {"libc.so.6", "libm.so.6"}, "win64": {"kernel32.dll", "msvcrt.dll"}}
    suffix = {"linux64": ".so", "win64": ".dll"}
    platforms = ("linux64", "win64") if shutil.which(toolchain.MINGW) else ("linux64",)
    for name, fmu in standalone_fmus.items():
        folder = Path(extract(str(fmu), str(tmp_path / name)))
        for platform in platforms:
            library = folder / "binaries" / platform / f"{name}{suffix[platform]}"
            needed = {n.lower() for n in toolchain.linked_libraries(library, platform)}
            assert needed and needed <= allowed[platform], (name, platform, needed)
            assert sorted(toolchain.exported_symbols(library, platform)) == co_simulation, (name, platform)


@pytest.mark.external
@pytest.mark.fmu
def test_libcosim_runs_the_standalone_fmus_to_the_python_fmus_numbers(built_fmus, standalone_fmus):
    """libcosim (its own FMI library, Jacobi) on the standalone FMUs and on the Python FMUs: the
    same numbers bit for bit (both builds see libcosim's clock alike)."""
    pytest.importorskip("libcosimpy", reason="install the test extra: pip install '.[test]'")
    from orchestration.hosts.libcosim import run_libcosim
    from orchestration.scenario.load import load_scenario
    from orchestration.standalone.build import build_kind

    sets = ["simulation.stop=1.0", "simulation.step=0.0005", "simulation.master=jacobi"]
    python = run_libcosim(load_scenario("paper-deadzone-fmu", sets, fmus=built_fmus))
    scenario = load_scenario("paper-deadzone-fmu", sets, fmus={**built_fmus, **standalone_fmus})
    assert {build_kind(c.path) for c in scenario.components} == {"standalone"}
    standalone = run_libcosim(scenario)
    assert python.names == standalone.names and len(python.time) == 2001
    for name in python.names:
        np.testing.assert_array_equal(standalone[name], python[name], err_msg=name)
    assert np.ptp(standalone["plant.q1"]) > 0.01
