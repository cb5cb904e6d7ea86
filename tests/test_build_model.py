"""``adcosim build --model IDENTIFIER --set NAME=VALUE``: one catalog FMU with its own start
values (issue 23, item 1, the dead-zone's branch expressions).

The FMUs are real (pythonfmu, the standalone C for FMI 2.0 and 3.0) and run through fmpy with
inputs; the standalone ones in a fresh process, bit for bit against the Python one, which is
checked against the dead-zone core with the same branches.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from fmu_src.deadzone import DeadZone as DeadZoneCore

pytestmark = pytest.mark.fmu

BRANCHES = {"g1r": "(v-0.5)*(1.2+0.3*sin(v))", "g2l": "1.5*(v+2.5) - 0.1*(v+2.5)**2", "b1l": "-0.4"}
SETS = [arg for name, value in BRANCHES.items() for arg in ("--set", f"{name}={value}")]

SIMULATE = """
import json, sys
import numpy as np
from fmpy import simulate_fmu
t = np.linspace(0.0, 1.0, 101)
signal = np.array(list(zip(t, 3.0 * np.sin(7.0 * t), -3.5 * np.cos(5.0 * t))),
                  dtype=[("time", float), ("v1", float), ("v2", float)])
result = simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=0.01, input=signal,
                      output=["v1", "v2", "u1", "u2"])
json.dump({name: result[name].tolist() for name in ("v1", "v2", "u1", "u2")}, sys.stdout)
"""
"""fmpy over one second of sinusoidal commands through both channels' branches (run in a fresh process)."""


def cli(*args):
    return subprocess.run([sys.executable, "-m", "orchestration.cli", *args], capture_output=True, text=True)


def simulate(path):
    """The recorded ``v1 v2 u1 u2`` of ``path`` in a fresh Python process (float lists are exact in JSON)."""
    done = subprocess.run([sys.executable, "-c", SIMULATE, str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return {name: np.array(values) for name, values in json.loads(done.stdout).items()}


def built(tmp_path, name, *args):
    done = cli("build", "--model", "DeadZone", *SETS, *args, "--out", str(tmp_path / name))
    assert done.returncode == 0, done.stderr
    return tmp_path / name / "DeadZone.fmu"


def test_deadzone_with_own_branches_python_and_standalone_bit_for_bit(tmp_path):
    from fmpy import read_model_description

    python = built(tmp_path, "python")
    starts = {v.name: v.start for v in read_model_description(str(python)).modelVariables}
    assert starts["g1r"] == BRANCHES["g1r"] and starts["g2l"] == BRANCHES["g2l"] and float(starts["b1l"]) == -0.4
    reference = simulate(python)
    core = DeadZoneCore.from_flat({**BRANCHES, "b1l": -0.4}).validate()
    expected = np.array([core(v1, v2) for v1, v2 in zip(reference["v1"], reference["v2"])])
    assert np.array_equal(np.column_stack([reference["u1"], reference["u2"]]), expected)
    plain = DeadZoneCore()
    assert not np.allclose(expected, [plain(v1, v2) for v1, v2 in zip(reference["v1"], reference["v2"])])
    assert (reference["v1"] > 0.5).any() and (reference["v2"] < -2.5).any()  # both branches are exercised

    from orchestration.packaging.toolchain import ToolchainError, compiler_for

    try:
        compiler_for("linux64")
    except ToolchainError as exc:
        pytest.skip(f"no C compiler: {exc}")
    for fmi in ("2", "3"):
        standalone = built(tmp_path, f"c{fmi}", "--standalone", "--fmi", fmi)
        got = simulate(standalone)
        for name in ("u1", "u2"):
            assert np.array_equal(got[name], reference[name]), (fmi, name)


@pytest.mark.parametrize("args, message", [
    (["--set", "g9l=v"], "--set: [g9l] is not a parameter of DeadZone; allowed: b1l, b1r, k1l, k1r, b2l, b2r,"),
    (["--set", "g1r=v**"], "--set: parameter 'g1r' = 'v**' is out of range: allowed an expression of v"),
    (["--set", "g1r=w-0.5"], "parameter 'g1r' = 'w-0.5'"),
    (["--set", "b1r=abc"], "--set: [b1r] a Real parameter of DeadZone, allowed a finite number, got 'abc'"),
    (["--set", "g1r=v", "--set", "g1r=v"], "[g1r] is given more than once"),
    (["--set", "g1r"], "'g1r' must be NAME=VALUE"),
    (["--plant", "--channels", "1", "--order", "2"], "--model: [DeadZone] builds a catalog FMU: without --controller"),
])
def test_model_refusals_are_one_line_and_write_nothing(tmp_path, capsys, args, message):
    from orchestration import cli as adcosim

    code = adcosim.main(["build", "--model", "DeadZone", *args, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x").exists()


def test_model_refuses_unknown_models_and_the_catalog_folder(tmp_path, capsys):
    from orchestration import cli as adcosim
    from orchestration.build import FINGERPRINT_FILE

    assert adcosim.main(["build", "--model", "Deadzone", "--out", str(tmp_path / "x")]) == 2
    assert "--model: [Deadzone] allowed: Manipulator, DeadZone," in capsys.readouterr().err
    assert adcosim.main(["build", "--model", "NeuralController", "--standalone", "--out", str(tmp_path / "x")]) == 2
    assert "has no standalone build (its law stays Python-only); allowed: Manipulator," in capsys.readouterr().err
    catalog = tmp_path / "fmus"
    catalog.mkdir()
    (catalog / FINGERPRINT_FILE).write_text("x")
    assert adcosim.main(["build", "--model", "DeadZone", "--set", "g1r=v-0.5", "--out", str(catalog)]) == 2
    assert "holds the catalog's FMUs" in capsys.readouterr().err
    assert sorted(p.name for p in catalog.iterdir()) == [FINGERPRINT_FILE] and not (tmp_path / "x").exists()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    for standalone in ([], ["--standalone"]):
        assert adcosim.main(["build", "--model", "DeadZone", *standalone, "--out", str(foreign)]) == 2
        assert "--out: [" in capsys.readouterr().err
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]


def test_the_pages_commands_run(tmp_path):
    """docs/OWN_PLANT.md's dead-zone section: each command it shows, run as written."""
    import re
    from pathlib import Path

    from orchestration.packaging.toolchain import ToolchainError, compiler_for

    try:
        compiler_for("linux64")
    except ToolchainError as exc:
        pytest.skip(f"the section builds a standalone FMU: {exc}")
    page = (Path(__file__).resolve().parent.parent / "docs" / "OWN_PLANT.md").read_text(encoding="utf-8")
    section = page[page.index("## Your own dead-zone branches"):]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    commands = [line for line in block.splitlines() if line.strip() and not line.startswith("#")]
    assert len(commands) == 3 and all(c.startswith("adcosim ") for c in commands)
    prelude = f'adcosim() {{ "{sys.executable}" -m orchestration.cli "$@"; }}; '
    for command in commands:
        done = subprocess.run(["bash", "-c", prelude + command], cwd=tmp_path, capture_output=True, text=True,
                              env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)})
        assert done.returncode == 0, (command, done.stderr)
    assert "g1r" in done.stdout and "(v-0.5)*(1.2+0.3*sin(v))" in done.stdout and "fixed to" in done.stdout
    assert (tmp_path / "build" / "dz" / "DeadZone.fmu").is_file()
