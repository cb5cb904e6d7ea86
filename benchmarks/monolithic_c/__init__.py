"""The ``paper`` loop as a monolithic C program (``paper_loop.c``): the physical limit of this
machine for the loop, the B side of the standalone rows of ``benchmarks/run_all.py``.

Compiled with the standalone FMUs' flags (:data:`orchestration.packaging.toolchain.IEEE_FLAGS`),
so that it does the operations of ``benchmarks/monolithic_program.py`` with the same rounding and
reproduces its rows bit for bit (``tests/test_monolithic_c.py``).

Usage::

    python benchmarks/monolithic_c [--stop 20] [--step 1e-3] [--repeat 5] [--out rows.csv]
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

from orchestration.packaging.toolchain import IEEE_FLAGS, compiler_for

SOURCE = Path(__file__).resolve().parent / "paper_loop.c"

_built = {}


def build(out_dir=None) -> Path:
    """Compile ``paper_loop.c`` (once per process unless ``out_dir`` is given); the executable.

    Raises
    ------
    orchestration.packaging.toolchain.ToolchainError
        No C compiler.
    subprocess.CalledProcessError
        The compile failed.
    """
    if out_dir is None and "default" in _built:
        return _built["default"]
    folder = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="adcosim-paper-loop-"))
    folder.mkdir(parents=True, exist_ok=True)
    binary = folder / "paper_loop"
    subprocess.run([*compiler_for("linux64"), *IEEE_FLAGS, "-o", str(binary), str(SOURCE), "-lm"],
                   check=True, capture_output=True, text=True)
    if out_dir is None:
        _built["default"] = binary
    return binary


def run(stop=20.0, step=1e-3, repeat=1, out=None, binary=None) -> list[float]:
    """Run the program; the wall time [s] of each of ``repeat`` runs of the loop (recording
    the rows in memory included; process start and CSV writing excluded). ``out``: write the
    rows of the last run there."""
    binary = binary or build()
    cmd = [str(binary), "--stop", repr(float(stop)), "--step", repr(float(step)), "--repeat", str(repeat)]
    if out is not None:
        cmd += ["--out", str(out)]
    proc = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return [float(line.split("=", 1)[1]) for line in proc.stdout.splitlines() if line.startswith("loop_s=")]


def main(argv=None) -> int:
    import argparse
    import statistics

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop", type=float, default=20.0)
    parser.add_argument("--step", type=float, default=1e-3)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    times = run(args.stop, args.step, args.repeat, args.out)
    steps = round(args.stop / args.step)
    median = statistics.median(times)
    print(f"paper loop in C, {args.stop:g} s: median {median * 1e3:.3f} ms of {len(times)} runs, "
          f"{median / steps * 1e6:.3f} us/step")
    return 0
