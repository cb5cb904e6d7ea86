"""Benchmark: ``adcosim reproduce`` as a whole process, old way (A) against new way (B).

Each pair runs A then B (then B then A in the next pair, and so on: the machine is shared
and noisy, so neither side always runs first), every run a fresh process writing into its
own empty folder with the FMUs already built (``--fmus``: the build is not timed). Prints
every pair, the median wall time of each side and the median of the per-pair ratios B / A
(issue 10, item 4: target <= 0.60).

The sides:

- **A** (``--baseline PATH``): a checkout of the commit to compare against, e.g. main's,
  made with ``git -C <repo> worktree add --detach /tmp/base <commit>`` or
  ``git -C <repo> archive <commit> | tar -x -C /tmp/base``; it runs with
  ``PYTHONPATH=PATH`` (same interpreter and packages). Without ``--baseline``, A is this
  checkout with ``--workers 1`` (everything in one process, in order: the drawing as it
  was, each figure once).
- **B**: this checkout (``PYTHONPATH`` = the folder above this script), default workers
  (one per core: the figures and cross-checks in worker processes).

Usage::

    python benchmarks/bench_reproduce.py --fmus build/fmus [--baseline /tmp/base] [--pairs 3]
        [--stop 20] [--no-crosscheck]

``--check`` also compares the two output folders of the last pair: the same files, PNGs
byte for byte, ``report.md`` equal once wall times are masked.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _command(out: Path, args, workers: int | None) -> list[str]:
    cmd = [sys.executable, "-m", "orchestration", "reproduce", "--out", str(out), "--fmus", str(args.fmus), "-q"]
    if args.stop is not None:
        cmd += ["--stop", repr(args.stop)]
    if args.no_crosscheck:
        cmd.append("--no-crosscheck")
    if workers is not None:
        cmd += ["--workers", str(workers)]
    return cmd


def _run(side: str, out: Path, args) -> float:
    env = dict(os.environ)
    if side == "A" and args.baseline:
        env["PYTHONPATH"] = str(Path(args.baseline).resolve())
        cmd = _command(out, args, None)
    else:
        env["PYTHONPATH"] = str(ROOT)
        cmd = _command(out, args, 1 if side == "A" else None)
    tic = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=tempfile.gettempdir(), capture_output=True, text=True)
    wall = time.perf_counter() - tic
    if proc.returncode != 0:
        raise SystemExit(f"side {side} failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stderr}")
    return wall


_WALL = re.compile(r"\| [0-9.]+ \|$|Wall time: .*$|[0-9.]+ s, adcosim [0-9.]+ s", re.M)


def _compare_outputs(a: Path, b: Path) -> list[str]:
    """Differences between two reproduce folders (figures byte for byte, the report with its
    wall times masked; CSV and JSON files are not compared: they hold times and dates)."""
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    problems = []
    if files_a != files_b:
        problems.append(f"file sets differ: only A {sorted(set(files_a) - set(files_b))}, "
                        f"only B {sorted(set(files_b) - set(files_a))}")
    for rel in set(files_a) & set(files_b):
        if rel.suffix in (".png", ".svg", ".pdf") and (a / rel).read_bytes() != (b / rel).read_bytes():
            problems.append(f"figure differs: {rel}")
    report_a, report_b = (_WALL.sub("", (d / "report.md").read_text()) for d in (a, b))
    if report_a != report_b:
        problems.append("report.md differs beyond wall times")
    return problems


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fmus", required=True, help="folder of built FMUs (not rebuilt, not timed)")
    p.add_argument("--baseline", help="checkout of the old commit (A runs with PYTHONPATH=it)")
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--stop", type=float, default=None, help="shorter stop time [s] (default: the paper's 20 s)")
    p.add_argument("--no-crosscheck", action="store_true")
    p.add_argument("--check", action="store_true", help="compare the outputs of the last pair")
    args = p.parse_args(argv)
    walls = {"A": [], "B": []}
    ratios = []
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as tmp:
        for k in range(args.pairs):
            order = ("A", "B") if k % 2 == 0 else ("B", "A")
            pair = {}
            for side in order:
                out = Path(tmp) / f"{side}{k}"
                pair[side] = _run(side, out, args)
                walls[side].append(pair[side])
            ratios.append(pair["B"] / pair["A"])
            print(f"pair {k + 1}: A {pair['A']:6.2f} s  B {pair['B']:6.2f} s  B/A {ratios[-1]:.3f}", flush=True)
        if args.check:
            last = args.pairs - 1
            problems = _compare_outputs(Path(tmp) / f"A{last}", Path(tmp) / f"B{last}")
            print("outputs: " + ("identical (figures byte for byte, report up to wall times)" if not problems
                                 else "DIFFER\n  " + "\n  ".join(problems)))
    a_label = f"baseline {args.baseline}" if args.baseline else "this checkout, --workers 1"
    print(f"\nA ({a_label}): median {statistics.median(walls['A']):.2f} s")
    print(f"B (this checkout, default workers): median {statistics.median(walls['B']):.2f} s")
    print(f"median B/A over {args.pairs} pairs: {statistics.median(ratios):.3f}  (target <= 0.60)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
