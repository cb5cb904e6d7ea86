"""Benchmark: co-simulation of ``paper`` (20 s, H = 1 ms) against the monolithic reference.

Both run in the same process, alternately, ``--repeat`` times; the best wall time of each
is reported, with their ratio (target <= 1.5) and the largest difference between the two
results (the Gauss-Seidel co-simulation should equal the reference to round-off).

Usage::

    python benchmarks/bench_cosim.py [--fmu-dir build/fmus] [--stop 20] [--repeat 3]
                                     [--scenario paper] [--profile] [--libcosim]

Builds the FMUs into a temporary directory when ``--fmu-dir`` holds none.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import tempfile
import time

from orchestration.hosts.execution import build_cosimulation
from orchestration.hosts.monolithic import run_monolithic
from orchestration.scenario.load import DEFAULT_FMU_DIR, find_fmus, load_scenario


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR))
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--stop", type=float, default=20.0, help="stop time [s]")
    parser.add_argument("--step", type=float, default=1e-3, help="communication step [s]")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--profile", action="store_true", help="cProfile one co-simulation")
    parser.add_argument("--libcosim", action="store_true",
                        help="also time libcosim on paper-deadzone-fmu (Jacobi) against our Jacobi master")
    args = parser.parse_args(argv)

    fmus = find_fmus(args.fmu_dir)
    if len(fmus) < 6:
        from orchestration.build import build_fmus

        fmus = build_fmus(tempfile.mkdtemp(prefix="adcosim-bench-"))
    overrides = [f"simulation.stop={args.stop!r}", f"simulation.step={args.step!r}"]
    scenario = load_scenario(args.scenario, overrides, fmus=fmus)

    (cosim_wall, cosim), (mono_wall, mono) = _alternate(
        args.repeat, lambda: build_cosimulation(scenario).run(), lambda: run_monolithic(scenario))
    diff = max(cosim.max_abs_difference(mono).values())
    report = {
        "scenario": scenario.name,
        "stop_s": args.stop,
        "step_s": args.step,
        "cosim_wall_s": cosim_wall,
        "monolithic_wall_s": mono_wall,
        "ratio": cosim_wall / mono_wall,
        "max_abs_difference": diff,
        "targets": {"ratio<=1.5": cosim_wall / mono_wall <= 1.5,
                    "cosim_wall<2s": cosim_wall < 2.0},
    }
    if args.libcosim:
        report["libcosim"] = _libcosim_side_by_side(fmus, overrides, args.repeat)
    print(json.dumps(report, indent=2))
    if args.profile:
        sim = build_cosimulation(scenario)
        sim.initialize()
        profiler = cProfile.Profile()
        profiler.runcall(sim.advance)
        sim.close()
        pstats.Stats(profiler, stream=sys.stderr).sort_stats("tottime").print_stats(20)
    return 0


def _libcosim_side_by_side(fmus, overrides, repeat):
    """Best wall times of libcosim and of our Jacobi master on the same FMUs and scenario."""
    from orchestration.hosts.libcosim import run_libcosim

    scenario = load_scenario("paper-deadzone-fmu", overrides + ["simulation.master=jacobi"], fmus=fmus)
    (ours, mine), (theirs, other) = _alternate(repeat, lambda: build_cosimulation(scenario).run(),
                                               lambda: run_libcosim(scenario))
    diff = max(abs(other[n] - mine[n]).max() for n in ("plant.q1", "plant.q2"))  # both t_0 .. t_N
    return {"adcosim_jacobi_wall_s": ours, "libcosim_wall_s": theirs,
            "libcosim_over_adcosim": theirs / ours, "max_abs_dq": float(diff)}


def _alternate(repeat, *runs):
    """Call each of ``runs`` in turn, ``repeat`` times over: per run, (best wall time [s], its
    last result)."""
    best, last = [float("inf")] * len(runs), [None] * len(runs)
    for _ in range(repeat):
        for i, run in enumerate(runs):
            tic = time.perf_counter()
            last[i] = run()
            best[i] = min(best[i], time.perf_counter() - tic)
    return list(zip(best, last))


if __name__ == "__main__":
    sys.exit(main())
