"""Benchmark: studies at scale — worker processes, warm starts, a Dask cluster.

Three measurements on ``--cases`` cases of ``paper`` (``--stop`` s each, ``plant.m2`` varied),
each repeated ``--repeat`` times (best wall time kept), ratios side by side:

1. ``--workers 2`` against ``--workers 1`` (the whole :func:`orchestration.studies.parallel.execute`,
   worker start included), target >= 1.8x on 2 cores;
2. the cost per case beyond its master loop: validation of the case in the parent
   (:func:`load_scenario`) plus, in the worker, slaves from the pool, ``fmi2Reset``,
   parameters and initialization (``setup_s``), against the loop (``loop_s``); target <= 10 %.
   For contrast, the same for a cold case (new ``FmuSlave`` s: extract, load, instantiate);
3. a Dask ``LocalCluster`` with 2 single-thread worker processes on 127.0.0.1 against
   ``--workers 2`` (cluster start not counted: a cluster outlives a study), target within 15 %.

Usage::

    python benchmarks/bench_study.py [--fmu-dir build/fmus] [--cases 6] [--stop 5] [--repeat 2] [--no-dask]

The machine may be shared: compare the ratios, not the absolute times.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time

from orchestration.build import ensure_fmus
from orchestration.hosts.execution import build_cosimulation
from orchestration.studies.parallel import CaseSpec, execute
from orchestration.scenario.load import load_scenario


def _specs(fmus, cases, stop):
    tic = time.perf_counter()
    specs = []
    for k in range(cases):
        m2 = 2.5 + k / max(1, cases - 1)
        scenario = load_scenario("paper", overrides=[f"simulation.stop={stop!r}", f"plant.m2={m2!r}"], fmus=fmus)
        specs.append(CaseSpec(k, "adaptive", (("plant.m2", repr(m2)),), scenario))
    return specs, (time.perf_counter() - tic) / cases


def _timed(specs, **kw):
    tic = time.perf_counter()
    outcomes = list(execute(specs, **kw))
    wall = time.perf_counter() - tic
    assert all(o.status == "ok" for o in outcomes), [o.reason for o in outcomes]
    return wall, outcomes


def _best(repeat, specs, **kw):
    runs = [_timed(specs, **kw) for _ in range(repeat)]
    return min(runs, key=lambda r: r[0])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu-dir", default=None, help="FMU directory (default: build into a temporary one)")
    parser.add_argument("--cases", type=int, default=6)
    parser.add_argument("--stop", type=float, default=5.0)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--no-dask", dest="dask", action="store_false")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON too")
    args = parser.parse_args(argv)

    fmus = ensure_fmus(args.fmu_dir or tempfile.mkdtemp(prefix="adcosim-bench-fmus-"))
    specs, validate_s = _specs(fmus, args.cases, args.stop)
    out = {"cases": args.cases, "stop_s": args.stop}

    import contextlib

    cluster = None
    with contextlib.ExitStack() as stack:
        if args.dask:
            from distributed import LocalCluster

            tic = time.perf_counter()
            cluster = stack.enter_context(LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                       host="127.0.0.1", dashboard_address=None, protocol="tcp"))
            out["dask_cluster_start_s"] = time.perf_counter() - tic
            _timed(specs[:2], scheduler=cluster.scheduler_address)  # workers import and load the FMUs once
        # interleaved, so that the modes see the same load of a shared machine
        walls: dict[str, list] = {"w1": [], "w2": [], "dask": []}
        kept = {}
        for _ in range(args.repeat):
            for mode, kw in (("w1", dict(workers=1)), ("w2", dict(workers=2)),
                             ("dask", dict(scheduler=cluster.scheduler_address) if cluster else None)):
                if kw is None:
                    continue
                wall, outs = _timed(specs, **kw)
                walls[mode].append(wall)
                if wall == min(walls[mode]):
                    kept[mode] = outs
    one, two = min(walls["w1"]), min(walls["w2"])
    outcomes, parallel = kept["w1"], kept["w2"]
    ratios = [a / b for a, b in zip(walls["w1"], walls["w2"])]
    loops = {n: statistics.median(o.timings["loop_s"] for o in outs) for n, outs in ((1, outcomes), (2, parallel))}
    busy = sum(o.timings["total_s"] for o in parallel) / (2 * two)
    out.update(workers1_s=one, workers2_s=two, speedup=one / two, speedup_per_round=ratios,
               loop_workers1_s=loops[1], loop_workers2_s=loops[2], workers2_busy=busy)
    print(f"{args.cases} cases of {args.stop:g} s: --workers 1 {one:.2f} s, --workers 2 {two:.2f} s (best of "
          f"{args.repeat}), speed-up {one / two:.2f}x (target >= 1.8x); per round: "
          + ", ".join(f"{r:.2f}x" for r in ratios))
    print(f"  median loop per case: {loops[1]:.3f} s alone, {loops[2]:.3f} s each with 2 workers "
          f"(x{loops[2] / loops[1]:.2f}: > 1 when other jobs hold the cores); "
          f"the 2 workers were busy {busy:.0%} of the wall time (cases / (2 x wall))")
    if cluster is not None:
        dask = min(walls["dask"])
        out.update(dask_s=dask, dask_over_workers2=dask / two,
                   dask_over_workers2_per_round=[a / b for a, b in zip(walls["dask"], walls["w2"])])
        print(f"Dask LocalCluster (2 workers x 1 thread, 127.0.0.1): {dask:.2f} s vs --workers 2 {two:.2f} s, "
              f"ratio {dask / two:.2f} (target <= 1.15); per round: "
              + ", ".join(f"{r:.2f}" for r in out["dask_over_workers2_per_round"])
              + f"; cluster start {out['dask_cluster_start_s']:.1f} s not counted")

    loop = statistics.median(o.timings["loop_s"] for o in outcomes)
    warm = [o.timings["setup_s"] for o in outcomes[1:]]
    setup = statistics.median(warm) if warm else float("nan")
    cold_setups = []
    for spec in specs[:2]:
        tic = time.perf_counter()
        cosim = build_cosimulation(spec.scenario)
        cosim.initialize()
        cold_setups.append(time.perf_counter() - tic)
        cosim.close()
    cold = statistics.median(cold_setups)
    per_case = validate_s + setup
    out.update(loop_s=loop, warm_setup_s=setup, validate_s=validate_s, cold_setup_s=cold,
               overhead_ratio=per_case / loop, cold_overhead_ratio=(validate_s + cold) / loop)
    print(f"per case: loop {loop:.3f} s; beyond it: validation {validate_s * 1e3:.1f} ms + warm set-up "
          f"(pool, fmi2Reset, parameters, init) {setup * 1e3:.1f} ms = {per_case / loop:.1%} of the loop "
          f"(target <= 10 %); a cold set-up (extract, load, instantiate) would cost {cold * 1e3:.1f} ms "
          f"= {(validate_s + cold) / loop:.1%}")

    if args.json:
        print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
