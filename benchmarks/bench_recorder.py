"""The recorder and the CSV writer: cost per step, writer speed, peak memory against run length.

Usage::

    python benchmarks/bench_recorder.py [--fmus build/fmus] [--stop 20] [--repeat 5] [--memory]
    PYTHONPATH=/path/to/other/checkout python benchmarks/bench_recorder.py --only-memory-loop

Prints side-by-side ratios:

- the master loop with rows kept in memory (one memmove per step into a preallocated array)
  against the same loop streaming its rows in chunks (to a null sink, and to the CSV writer,
  formatting included); ``--only-memory-loop`` runs the in-memory loop alone with the APIs of
  any version (to compare before and after a change from two checkouts);
- the CSV text of a 20 s result: ``numpy.savetxt`` (the former writer) against
  :func:`orchestration.outputs.results.csv_rows`;
- with ``--memory``: peak RSS of ``adcosim run paper --no-plots`` at 20 s and 200 s (the
  command's own process, ``ru_maxrss``).
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import subprocess
import sys
import tempfile
import time


def loop_times(scenario, repeat, mode, tmp):
    from orchestration.hosts.execution import build_cosimulation

    times = []
    for i in range(repeat):
        sim = build_cosimulation(scenario)
        writer = None
        if mode == "null":
            sim.stream_to(lambda t, v: None)
        elif mode == "csv":
            from orchestration.outputs.results import CsvStreamWriter

            writer = CsvStreamWriter(os.path.join(tmp, f"r{i}.csv"), sim.record)
            sim.stream_to(writer)
        with sim:
            sim.initialize()
            tic = time.perf_counter()
            sim.advance()
            sim.finish()
            if mode != "memory":
                sim.flush()
            if writer is not None:
                writer.finalize()
            times.append(time.perf_counter() - tic)
    return statistics.median(times), sim.n_steps


def writer_times(result, repeat):
    import numpy as np

    from orchestration.outputs.results import csv_rows

    def savetxt():
        out = io.StringIO()
        np.savetxt(out, np.column_stack((result.time, result.values)), delimiter=",", fmt="%.17g")
        return out.getvalue()

    def blocks():
        return "".join(csv_rows(result.time[i:i + 4096], result.values[i:i + 4096])
                       for i in range(0, len(result.time), 4096))

    def parsed(text):
        return np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2)

    assert np.array_equal(parsed(savetxt()), parsed(blocks())), "the writer must round-trip every double"
    out = {}
    for name, f in (("savetxt", savetxt), ("csv_rows", blocks)):
        samples = []
        for _ in range(repeat):
            tic = time.perf_counter()
            f()
            samples.append(time.perf_counter() - tic)
        out[name] = statistics.median(samples)
    return out


def peak_rss_mb(stop, fmus, out):
    code = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    cmd = [sys.executable, "-c", code, sys.executable, "-m", "orchestration", "run", "paper", "--stop", str(stop),
           "--no-plots", "--fmus", fmus, "--out", out]
    return int(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout) / 1024


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", default="build/fmus")
    parser.add_argument("--stop", type=float, default=20.0)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--memory", action="store_true", help="also measure peak RSS at 20 s and 200 s")
    parser.add_argument("--only-memory-loop", action="store_true",
                        help="time only the in-memory loop (works on older checkouts too)")
    args = parser.parse_args(argv)

    from orchestration.studies.shared import load

    scenario = load("paper", overrides=[f"simulation.stop={args.stop!r}"], fmu_dir=args.fmus)
    with tempfile.TemporaryDirectory() as tmp:
        if args.only_memory_loop:
            t, n = loop_times(scenario, args.repeat, "memory", tmp)
            print(f"in-memory loop: {t:.3f} s ({t / n * 1e6:.2f} us/step)   command: {' '.join(sys.argv)}")
            return
        samples = {"memory": [], "null": [], "csv": []}
        for _ in range(args.repeat):  # interleaved: the machine's load drifts
            for mode in samples:
                t, n = loop_times(scenario, 1, mode, tmp)
                samples[mode].append(t)
        rows = {mode: (statistics.median(v), n) for mode, v in samples.items()}
        base, n = rows["memory"]
        print(f"master loop, paper, {args.stop:g} s at H = 1 ms ({n} steps), median of {args.repeat}:")
        print(f"  {'recording':<34} {'s':>7} {'us/step':>8} {'ratio':>6}")
        labels = {"memory": "in memory (memmove per step)", "null": "streamed, null sink",
                  "csv": "streamed to results.csv (CSV incl.)"}
        for mode, (t, _) in rows.items():
            print(f"  {labels[mode]:<34} {t:7.3f} {t / n * 1e6:8.2f} {t / base:6.2f}")

        from orchestration.hosts.execution import run

        result = run(scenario)
        w = writer_times(result, args.repeat)
        print(f"CSV text of {len(result.time)} rows x {len(result.names) + 1} columns (every double round-trips):")
        print(f"  numpy.savetxt %.17g {w['savetxt']:.3f} s, csv_rows {w['csv_rows']:.3f} s, "
              f"speed-up {w['savetxt'] / w['csv_rows']:.2f}x")
        if args.memory:
            peaks = {s: peak_rss_mb(s, args.fmus, os.path.join(tmp, f"m{s}")) for s in (20, 200)}
            print(f"peak RSS of 'adcosim run paper --no-plots': 20 s {peaks[20]:.0f} MB, 200 s {peaks[200]:.0f} MB, "
                  f"ratio {peaks[200] / peaks[20]:.2f}")


if __name__ == "__main__":
    main()
