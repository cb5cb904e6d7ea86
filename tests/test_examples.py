"""The examples in ``examples/`` run end to end (short stop time), in a fresh process."""

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

pytestmark = pytest.mark.fmu


def test_api_end_to_end(tmp_path, fmu_dir):
    pytest.importorskip("pandas")
    out = tmp_path / "example"
    proc = subprocess.run([sys.executable, str(EXAMPLES / "api_end_to_end.py"), "--stop", "0.5", "--out", out,
                           "--fmus", fmu_dir], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "lambda1 = 10:" in proc.stdout and "lambda1 = 2.5:" in proc.stdout
    assert "501 rows" in proc.stdout                       # 0.5 s at H = 1 ms, read as a DataFrame
    png = out / "lambda_tracking_error.png"
    assert png.read_bytes().startswith(b"\x89PNG")
    header = (out / "results.csv").read_text().splitlines()[0]
    assert header.startswith("time,") and "controller.e1" in header


def test_every_example_is_tested():
    tested = {"api_end_to_end.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


def test_the_readme_snippet_runs_from_any_folder(tmp_path, fmu_dir):
    """The README's Python API snippet, as a new user runs it: in a folder of their own, the
    FMUs found (here: already built) in ./build/fmus as the CLI finds them, no fmus= given."""
    pytest.importorskip("pandas")
    readme = (EXAMPLES.parent / "README.md").read_text(encoding="utf-8")
    start = readme.index("```python\n", readme.index("## Python API")) + len("```python\n")
    snippet = readme[start:readme.index("```", start)]
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "fmus").symlink_to(fmu_dir, target_is_directory=True)
    env = {**__import__("os").environ, "PYTHONPATH": str(EXAMPLES.parent)}
    proc = subprocess.run([sys.executable, "-c", snippet], capture_output=True, text=True, timeout=600,
                          cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "rms_e" in proc.stdout and (tmp_path / "out" / "tracking_error.png").is_file()


def test_to_pandas_without_pandas_names_the_extra(monkeypatch):
    import numpy as np

    from orchestration.outputs.results import SimulationResult

    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"pip install 'adcosim\[pandas\]'"):
        SimulationResult(np.zeros(1), ("a.x",), np.zeros((1, 1))).to_pandas()
