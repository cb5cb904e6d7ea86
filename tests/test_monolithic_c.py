"""The monolithic C program of the benchmark (``benchmarks/monolithic_c``) computes the rows of
the pure-Python program (``benchmarks/monolithic_program.py``) bit for bit over the 20 s
``paper`` loop: compiled with the standalone toolchain's flags, C does the same operations with
the same rounding as the Python core. (Without ``-fno-builtin-pow`` the rows differ from
t = 2.619 s; with ``-march=haswell`` and no ``-ffp-contract=off`` from the first step.)
No timing here: ``benchmarks/run_all.py`` measures."""

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

import monolithic_c  # noqa: E402
import monolithic_program  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")

STOP = 20.0


def test_the_c_program_reproduces_the_python_program_bit_for_bit(tmp_path):
    out = tmp_path / "rows.csv"
    times = monolithic_c.run(STOP, 1e-3, repeat=1, out=out, binary=monolithic_c.build(tmp_path))
    assert len(times) == 1 and times[0] > 0.0
    with open(out) as f:
        assert tuple(f.readline().strip().split(",")) == monolithic_program.COLUMNS
    c_rows = np.loadtxt(out, delimiter=",", skiprows=1)
    python_rows = np.array(monolithic_program.simulate(STOP, 1e-3))
    assert c_rows.shape == python_rows.shape == (20001, 17)
    differing = np.nonzero((c_rows != python_rows).any(axis=1))[0]
    assert differing.size == 0, f"first differing row at t = {c_rows[differing[0], 0]!r} s"
