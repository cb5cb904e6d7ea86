"""A small mutation pass: change one operator or constant at a time, run the tests, report survivors.

mutmut needs its own project layout and copies the tree; this script mutates the files in
place (restoring them afterwards, also on Ctrl-C), one mutant at a time, and runs the fast
tests that cover each file (no FMU build)::

    python tools/mutation.py [--per-file 30] [--seed 1] [--out docs/mutation-survivors.txt]

Operators: comparison (< <= > >= == != swapped with their neighbour), arithmetic (+ -, * /),
boolean (and/or), ``not`` dropped, numeric constants (0 <-> 1, c -> c + 1), True <-> False.
A mutant is *killed* when the tests fail (or time out), *survived* when they pass.
"""

from __future__ import annotations

import argparse
import ast
import random
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORE_TESTS = ["tests/test_core.py", "tests/test_slaves.py", "tests/test_elements.py"]
TARGETS = {
    "orchestration/cosim/elements.py": ["tests/test_elements.py", "tests/test_master.py",
                                  "tests/test_scenario.py"],
    "orchestration/cosim/master.py": ["tests/test_master.py"],
    "fmu_src/grid.py": ["tests/test_configuration.py", "tests/test_scenario.py"],
    "fmu_src/errors.py": CORE_TESTS + ["tests/test_scenario.py"],
    **{f"fmu_src/{name}.py": CORE_TESTS for name in (
        "delay", "deadzone", "expressions", "plant", "controllers", "reference", "integrate",
        "models")},
}
_SWAP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt,
         ast.Eq: ast.NotEq, ast.NotEq: ast.Eq, ast.Add: ast.Sub, ast.Sub: ast.Add,
         ast.Mult: ast.Div, ast.Div: ast.Mult, ast.And: ast.Or, ast.Or: ast.And}


def mutations(tree: ast.AST):
    """``(node, field, replacement, description)`` of every single-point mutation."""
    for node in ast.walk(tree):
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.Compare):
            for i, op in enumerate(node.ops):
                if type(op) in _SWAP:
                    yield node, ("ops", i), _SWAP[type(op)](), f"{line}: {type(op).__name__} -> {_SWAP[type(op)].__name__}"
        elif isinstance(node, (ast.BinOp, ast.AugAssign)) and type(node.op) in _SWAP:
            yield node, ("op", None), _SWAP[type(node.op)](), f"{line}: {type(node.op).__name__} -> {_SWAP[type(node.op)].__name__}"
        elif isinstance(node, ast.BoolOp) and type(node.op) in _SWAP:
            yield node, ("op", None), _SWAP[type(node.op)](), f"{line}: {type(node.op).__name__} -> {_SWAP[type(node.op)].__name__}"
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            yield node, ("not", None), None, f"{line}: not dropped"
        elif isinstance(node, ast.Constant) and type(node.value) in (int, float, bool):
            value = node.value
            new = (not value) if isinstance(value, bool) else (1 if value == 0 else 0) \
                if value in (0, 1) else value + 1
            yield node, ("value", None), new, f"{line}: {value!r} -> {new!r}"


def apply(source: str, index: int) -> tuple[str, str]:
    tree = ast.parse(source)
    parents = {id(c): p for p in ast.walk(tree) for c in ast.iter_child_nodes(p)}
    node, (field, i), new, what = list(mutations(tree))[index]
    if field == "ops":
        node.ops[i] = new
    elif field == "not":
        parent = parents[id(node)]
        for name, value in ast.iter_fields(parent):
            if value is node:
                setattr(parent, name, node.operand)
            elif isinstance(value, list):
                parent.__dict__[name] = [node.operand if v is node else v for v in value]
    elif field == "op":
        node.op = new
    else:
        node.value = new
    return ast.unparse(tree), what


def docstring_lines(source: str) -> set[int]:
    lines = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef)) and node.body and \
                isinstance(node.body[0], ast.Expr) and isinstance(node.body[0].value, ast.Constant):
            lines.update(range(node.body[0].lineno, node.body[0].end_lineno + 1))
    return lines


def run_tests(tests, timeout: float) -> bool:
    """True if the tests pass."""
    try:
        proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                               "-m", "not fmu and not slow and not external", *tests],
                              cwd=ROOT, capture_output=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return False
    return proc.returncode == 0


def recheck(listing: Path, timeout: float) -> int:
    """Rerun the listed survivors against the current tests; print those that still survive."""
    still = 0
    for entry in listing.read_text(encoding="utf-8").split("\n"):
        if not entry.strip():
            continue
        rel, _, what = entry.partition(":")
        path = ROOT / rel
        original = path.read_text(encoding="utf-8")
        found = [i for i, m in enumerate(mutations(ast.parse(original))) if m[3] == what]
        if not found:
            print(f"GONE     {entry} (the code changed)")
            continue
        try:
            path.write_text(apply(original, found[0])[0], encoding="utf-8")
            survived = run_tests(TARGETS[rel], timeout)
        finally:
            path.write_text(original, encoding="utf-8")
        still += survived
        print(f"{'SURVIVED' if survived else 'KILLED  '} {entry}", flush=True)
    print(f"{still} still survive")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-file", type=int, default=30, help="mutants sampled per file")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--timeout", type=float, default=120.0)
    parser.add_argument("--files", nargs="*", default=list(TARGETS))
    parser.add_argument("--out", default="docs/mutation-survivors.txt")
    parser.add_argument("--recheck", metavar="FILE",
                        help="rerun only the survivors listed in FILE (lines 'file:line: change')")
    args = parser.parse_args(argv)
    if args.recheck:
        return recheck(Path(args.recheck), args.timeout)
    rng = random.Random(args.seed)
    report, totals = [], {"killed": 0, "survived": 0}
    for rel in args.files:
        path = ROOT / rel
        original = path.read_text(encoding="utf-8")
        skip = docstring_lines(original)
        candidates = [i for i, (node, _, _, _) in enumerate(mutations(ast.parse(original)))
                      if getattr(node, "lineno", 0) not in skip]
        chosen = sorted(rng.sample(candidates, min(args.per_file, len(candidates))))
        killed = 0
        tic = time.perf_counter()
        try:
            for index in chosen:
                mutated, what = apply(original, index)
                path.write_text(mutated, encoding="utf-8")
                if run_tests(TARGETS[rel], args.timeout):
                    report.append(f"{rel}:{what}")
                    print(f"SURVIVED {rel}:{what}", flush=True)
                else:
                    killed += 1
        finally:
            path.write_text(original, encoding="utf-8")
        totals["killed"] += killed
        totals["survived"] += len(chosen) - killed
        print(f"{rel}: {killed}/{len(chosen)} killed of {len(candidates)} possible "
              f"({time.perf_counter() - tic:.0f} s)", flush=True)
    Path(ROOT / args.out).write_text("\n".join(report) + "\n", encoding="utf-8")
    print(f"total: {totals['killed']} killed, {totals['survived']} survived", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
