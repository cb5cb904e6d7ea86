"""docs/OWN_PLANT.md's drop-in, end to end: every command it shows, run as it is written.

The section "Drop it into another tool, end to end" is read from the page: its files (a fenced
block after ``<!-- file: NAME -->``) are written and its ``bash`` blocks run line by line in a
fresh folder, ``adcosim`` being this checkout's command line and ``$H`` the other tools' folder
(``tests/conftest.py``: ``FMI_HOSTS``). The commands of other tools run where that folder is,
and are skipped (listed in the skip reason) where it is not. FMUs are real: the standalone C,
run by fmusim, OMSimulator and adcosim.
"""

import csv
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import FMI_HOSTS

pytestmark = pytest.mark.fmu

ROOT = Path(__file__).resolve().parent.parent
SECTION = "## Drop it into another tool, end to end"


def walkthrough():
    """``[("file", name, text) | ("run", command)]`` of the section, in order."""
    text = (ROOT / "docs" / "OWN_PLANT.md").read_text(encoding="utf-8")
    section = text[text.index(SECTION):]
    section = section[:section.index("\n## ", 1)]
    steps = []
    for match in re.finditer(r"(<!-- file: (\S+) -->\n)?```(\w+)\n(.*?)```", section, re.S):
        name, kind, body = match.group(2), match.group(3), match.group(4)
        if name:
            steps.append(("file", name, body))
        elif kind == "bash":
            for command in body.replace("\\\n", " ").splitlines():
                if command.strip() and not command.lstrip().startswith("#"):
                    steps.append(("run", command.strip()))
    return steps


def test_the_page_shows_the_drop_in():
    steps = walkthrough()
    commands = [s[1] for s in steps if s[0] == "run"]
    assert sum(c.startswith("adcosim build --standalone") for c in commands) == 3
    assert any("--parameter k=4" in c and "--set 'F1=-k*y1_del - c*y1_d1_del'" in c for c in commands)
    assert any("fmusim" in c and "--start-value k 8" in c for c in commands)
    assert any("OMSimulator loop.lua" in c for c in commands)
    assert any(c.startswith("adcosim montecarlo") and "plant.k=" in c for c in commands)
    assert {s[1] for s in steps if s[0] == "file"} == {"loop.lua", "mine/loop.toml"}


def test_every_command_of_the_walkthrough_runs(fmu_dir, tmp_path):
    from orchestration.packaging.toolchain import ToolchainError, compiler_for

    try:
        compiler_for("linux64")
    except ToolchainError as exc:
        pytest.skip(f"the walkthrough builds standalone FMUs: {exc}")
    hosts = Path(FMI_HOSTS).resolve()
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "fmus").symlink_to(fmu_dir)  # the session's Python FMUs, where --fmus looks
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    prelude = f'adcosim() {{ "{sys.executable}" -m orchestration.cli "$@"; }}; H="{hosts}"; '
    skipped = []
    for step in walkthrough():
        if step[0] == "file":
            (tmp_path / step[1]).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / step[1]).write_text(step[2])
            continue
        command = step[1]
        if command.startswith("H="):
            continue  # $H is the tests' folder of the other tools
        if "$H/" in command and not (hosts / "fmusim").is_file():
            skipped.append(command.split()[0])
            continue
        done = subprocess.run(["bash", "-c", prelude + command], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=600)
        assert done.returncode == 0, f"{command}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
        assert "error" not in done.stderr.lower(), f"{command}\n{done.stderr[-2000:]}"
    summary = (tmp_path / "results" / "mine-k" / "runs.csv").read_text()
    rows = list(csv.DictReader(summary.splitlines()))
    assert len(rows) == 20 and {r["status"] for r in rows} == {"ok"} and len({r["plant.k"] for r in rows}) == 20
    compared = list(csv.DictReader(open(tmp_path / "results" / "mine-compare" / "runs.csv")))
    assert [r["controller"] for r in compared] == ["adaptive", "pd"] and {r["status"] for r in compared} == {"ok"}
    if skipped:
        pytest.skip(f"no FMI hosts at {hosts} (set ADCOSIM_FMI_HOSTS): skipped {', '.join(skipped)}")
    plant = list(csv.reader(open(tmp_path / "plant.csv")))
    assert plant[0][:2] == ["time", "y1"] and float(plant[-1][0]) == 2.0
    oms = list(csv.reader(open(tmp_path / "oms.csv")))
    error = oms[0].index("m.root.controller.e1")
    assert max(abs(float(r[error])) for r in oms[1:] if float(r[0]) > 5) < 5e-3  # the loop tracks
