"""An FMU state round trip of the standalone FMUs (get, size, serialize, deserialize, set, free),
this checkout's build against a baseline checkout's (issue 22: what the state checks cost).

Both builds are made by their own checkout's generator (``PYTHONPATH=PATH``, same interpreter)
and timed by one C driver (``benchmarks/fmu_state/state_loop.c``, compiled here) after 200 steps
of 1 ms, interleaved in pairs; the table gives the medians and the median of the ratios::

    python benchmarks/bench_fmu_state.py --baseline /tmp/base [--pairs 5] [--rounds 2000] [--callgrind]

``--callgrind`` adds the instructions per round trip of each build (valgrind's callgrind, a run of
``--rounds`` round trips less a run of none, divided): exact counts, unlike wall time on a busy
machine.
"""

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODELS = ("Manipulator", "TransportDelay", "AdaptiveController", "Reference")


def _build(checkout, out):
    """The standalone FMUs of ``checkout`` in ``out`` (a subprocess with its PYTHONPATH)."""
    code = f"from orchestration.standalone.build import build_standalone\nfor n in {MODELS!r}:\n" \
           f"    build_standalone(n, {str(out)!r})\n"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=checkout, env=dict(os.environ, PYTHONPATH=str(checkout)))
    libs = {}
    for name in MODELS:
        with zipfile.ZipFile(out / f"{name}.fmu") as z:
            z.extractall(out / name)
            guid = z.read("modelDescription.xml").decode().split('guid="', 1)[1].split('"', 1)[0]
        libs[name] = (out / name / "binaries" / "linux64" / f"{name}.so", guid)
    return libs


def _round_trip(driver, lib, guid, rounds):
    out = subprocess.run([str(driver), str(lib), guid, str(rounds)], capture_output=True, text=True, check=True)
    size, seconds = out.stdout.split()
    return int(size), float(seconds)


def _instructions(driver, lib, guid, rounds):
    """Instructions per round trip under callgrind (the loop's, the set-up subtracted)."""
    def total(n):
        out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", str(driver), str(lib),
                              guid, str(n)], capture_output=True, text=True, check=True)
        return int(re.search(r"refs:\s*([\d,]+)", out.stderr).group(1).replace(",", ""))
    return (total(rounds) - total(0)) / rounds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", required=True, help="a checkout of the commit to compare against")
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=2000)
    parser.add_argument("--callgrind", action="store_true", help="also count instructions (valgrind)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        driver = tmp / "state_loop"
        here = ROOT / "benchmarks" / "fmu_state"
        subprocess.run(["cc", "-O2", "-I", str(ROOT / "orchestration" / "standalone" / "c"), "-o", str(driver),
                        str(here / "state_loop.c"), "-ldl"], check=True)
        new, old = _build(ROOT, tmp / "new"), _build(Path(args.baseline).resolve(), tmp / "old")
        counted = " instructions, this | baseline | this / baseline |" if args.callgrind else ""
        print("| model | state bytes (this / baseline) | round trip, this | baseline | this / baseline |" + counted)
        print("|---|---|---|---|---|" + ("---|---|---|" if args.callgrind else ""))
        for name in MODELS:
            a, b = [], []
            for _ in range(args.pairs):
                size_a, ta = _round_trip(driver, *new[name], args.rounds)
                size_b, tb = _round_trip(driver, *old[name], args.rounds)
                a.append(ta)
                b.append(tb)
            ratio = statistics.median(x / y for x, y in zip(a, b))
            row = f"| {name} | {size_a} / {size_b} | {statistics.median(a) * 1e6:.2f} µs | " \
                  f"{statistics.median(b) * 1e6:.2f} µs | {ratio:.2f} |"
            if args.callgrind:
                ia, ib = (_instructions(driver, *build[name], min(args.rounds, 1000)) for build in (new, old))
                row += f" {ia:.0f} | {ib:.0f} | {ia / ib:.3f} |"
            print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
