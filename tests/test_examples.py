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
