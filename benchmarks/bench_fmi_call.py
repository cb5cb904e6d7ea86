"""Benchmark: per-call cost of ``fmi2GetReal`` and ``fmi2DoStep`` from a C host and from Python.

The same FMU (Reference: its ``do_step`` does no work, so both numbers are the cost of
crossing into the FMU's Python code) is called

- from Python through fmpy's ctypes functions (the raw ``fmi2GetReal`` / ``fmi2DoStep``
  with preallocated arrays, as ``orchestration/cosim/fmi.py`` does);
- from a plain C host (``tests/c_host.c bench``, compiled here) in ``env -i``, through the
  FMU's binary (adcosim's loader: one Python thread state kept per host thread);
- from the same C host through pythonfmu's runtime alone, as a C host had to run it before
  the loader (``LD_PRELOAD`` of libpython and ``PYTHONHOME``; a thread state is created and
  destroyed on every call).

Usage::

    python benchmarks/bench_fmi_call.py [--calls 200000] [--repeat 3]

Prints the best of ``--repeat`` runs per call in microseconds and the ratios to Python.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

from fmpy import extract
from fmpy.fmi2 import FMU2Slave

from orchestration import build
from orchestration.packaging import bundle, toolchain
from orchestration.cosim.model_description import model_description

ROOT = Path(__file__).resolve().parent.parent


def python_host(path: Path, vr: int, calls: int) -> tuple[float, float]:
    """(getReal, doStep) seconds per call from Python through fmpy's ctypes functions."""
    md = model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier="Reference",
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    get, step, c = fmu.fmi2GetReal, fmu.fmi2DoStep, fmu.component
    vrs, values = (ctypes.c_uint * 1)(vr), (ctypes.c_double * 1)()
    t0 = time.perf_counter()
    for _ in range(calls):
        get(c, vrs, 1, values)
    t1 = time.perf_counter()
    h = 1e-3
    for i in range(calls):
        step(c, i * h, h, 1)
    t2 = time.perf_counter()
    fmu.terminate()
    fmu.freeInstance()
    return (t1 - t0) / calls, (t2 - t1) / calls


def c_host_run(exe: Path, spec: str, vr: int, calls: int, extra_env=()) -> tuple[float, float]:
    proc = subprocess.run(["env", "-i", "PATH=/usr/bin:/bin", *extra_env, str(exe), "bench", spec, str(vr),
                           str(calls)], capture_output=True, text=True, timeout=600, check=True)
    fields = dict(item.split("=") for item in proc.stdout.split())
    return float(fields["getreal_ns"]) * 1e-9, float(fields["dostep_ns"]) * 1e-9


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=200_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)

    compiler = toolchain.find_c_compiler()
    if compiler is None:
        print("bench_fmi_call: needs a C compiler (cc or gcc)", file=sys.stderr)
        return 1
    work = Path(tempfile.mkdtemp(prefix="adcosim-bench-call-"))
    try:
        path = build.build_fmu("Reference", work)
        info = json.loads(zipfile.ZipFile(path).read(f"resources/{bundle.HOST_INFO}"))
        if not info["loader"]:
            print("bench_fmi_call: the FMU was built without the loader", file=sys.stderr)
            return 1
        exe = work / "c_host"
        subprocess.run([*compiler, "-O2", "-o", str(exe), str(ROOT / "tests" / "c_host.c"), "-ldl"], check=True)
        md = model_description(path)
        vr = next(v.valueReference for v in md.modelVariables if v.name == "yd1")
        loader_dir = Path(extract(str(path)))
        plain_dir = Path(extract(str(path)))  # pythonfmu's runtime as the binary, no loader
        shutil.copy(plain_dir / "binaries/linux64" / f"Reference{bundle.RUNTIME_SUFFIX}",
                    plain_dir / "binaries/linux64/Reference.so")
        plain_env = (f"LD_PRELOAD={info['libpython']}", f"PYTHONHOME={info['home']}")

        rows = {"Python host (fmpy ctypes)": [], "C host, adcosim loader": [],
                "C host, pythonfmu runtime (LD_PRELOAD)": []}
        for _ in range(args.repeat):
            rows["Python host (fmpy ctypes)"].append(python_host(path, vr, args.calls))
            rows["C host, adcosim loader"].append(
                c_host_run(exe, f"Reference:{loader_dir}:{md.guid}", vr, args.calls))
            rows["C host, pythonfmu runtime (LD_PRELOAD)"].append(
                c_host_run(exe, f"Reference:{plain_dir}:{md.guid}", vr, args.calls, plain_env))
        best = {k: (min(g for g, _ in v), min(s for _, s in v)) for k, v in rows.items()}
        base_get, base_step = best["Python host (fmpy ctypes)"]
        print(f"per call, best of {args.repeat} x {args.calls} calls (Reference FMU, Python "
              f"{info['python_version']})")
        print(f"{'host':<42}{'fmi2GetReal':>14}{'ratio':>8}{'fmi2DoStep':>14}{'ratio':>8}")
        for name, (g, s) in best.items():
            print(f"{name:<42}{g * 1e6:>11.2f} us{g / base_get:>8.2f}{s * 1e6:>11.2f} us{s / base_step:>8.2f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
