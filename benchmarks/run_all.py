"""The benchmark suite: every side-by-side ratio of issue 10 in one table.

Usage::

    python benchmarks/run_all.py [--quick] [--fmus build/fmus] [--repeat N] [--only NAME ...]

Each row times two things *interleaved* (A, B, A, B, ...: the machine is shared and noisy)
and prints the median of A, the median of B and the median of the per-pair ratios A / B,
with the command that reproduces the row and the issue's target where it has one. The rows
reuse the single-purpose scripts beside this one (``bench_cosim.py``, ``bench_fmi_call.py``,
``bench_recorder.py``, ``monolithic_program.py``, ``fmpy_loop.py``, ``monolithic_c/``). ``--quick`` shortens
every run (a smoke run of the suite, ratios less exact). The table is Markdown: the README's
performance table is its output.

The FMUs are built into ``--fmus`` when missing or stale (as ``adcosim run`` does).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

import bench_recorder  # noqa: E402
import fmpy_loop  # noqa: E402
import monolithic_c  # noqa: E402

from orchestration.build import build_fmus  # noqa: E402
from orchestration.hosts.execution import build_cosimulation  # noqa: E402
from orchestration.hosts.monolithic import run_monolithic  # noqa: E402
from orchestration.scenario.load import load_scenario  # noqa: E402


def _timed(f):
    tic = time.perf_counter()
    f()
    return time.perf_counter() - tic


def pairs(a, b, repeat):
    """Medians of ``a()``'s and ``b()``'s wall times [s] and of the pairwise ratio, interleaved."""
    ta, tb = [], []
    for _ in range(repeat):
        ta.append(_timed(a))
        tb.append(_timed(b))
    return statistics.median(ta), statistics.median(tb), statistics.median(x / y for x, y in zip(ta, tb))


def measured_pairs(a, b, repeat):
    """:func:`pairs` for functions that return their own measured time [s] (e.g. a loop alone)."""
    ta, tb = [], []
    for _ in range(repeat):
        ta.append(a())
        tb.append(b())
    return statistics.median(ta), statistics.median(tb), statistics.median(x / y for x, y in zip(ta, tb))


def loop_time(scenario, python_elements=False):
    """Wall time [s] of the master loop alone (``advance``: instantiation and close excluded);
    ``python_elements``: the C step runner calls every connection element as Python."""
    sim = build_cosimulation(scenario)
    if python_elements:
        for c in sim.connections:
            for e in c.elements:
                e.native_form = lambda: None  # this object only: no C form
    try:
        sim.initialize()
        tic = time.perf_counter()
        sim.advance()
        return time.perf_counter() - tic
    finally:
        sim.close()


def _process(cmd):
    """Run ``cmd`` as a process, with Python's bytecode cache on (an installed package has its
    ``.pyc`` files; ``PYTHONDONTWRITEBYTECODE`` would compile every changed module each time)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return lambda: subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL, env=env)


class Suite:
    def __init__(self, fmus, quick, repeat):
        self.fmus_dir = fmus
        self.fmus = build_fmus(fmus)
        self.quick = quick
        self.stop = 5.0 if quick else 20.0
        self.repeat = repeat
        self.tmp = Path(tempfile.mkdtemp(prefix="adcosim-suite-"))
        self.rows = []

    def scenario(self, name="paper", stop=None, step=1e-3, extra=(), controller=None, fmus=None):
        overrides = [f"simulation.stop={stop or self.stop!r}", f"simulation.step={step!r}", *extra]
        return load_scenario(name, overrides, controller=controller, fmus=fmus or self.fmus)

    def standalone_fmus(self):
        """The FMUs with the standalone build of every model that has one (built on first use)."""
        from orchestration.standalone.build import FmuSource, select_fmus

        return select_fmus(FmuSource(self.fmus_dir, standalone=True))

    def row(self, what, command, a, b, unit="s", target=""):
        """One table row; ``a`` is either A's value (then ``b`` is B's) or ``pairs(...)``."""
        ma, mb, ratio = a if isinstance(a, tuple) else (a, b, a / b)
        self.rows.append((what, command, ma, mb, ratio, unit, target))
        print(f"  {what}: {ma:.4g} / {mb:.4g} {unit} = {ratio:.2f} {target}", file=sys.stderr, flush=True)

    # -- the rows --------------------------------------------------------------------------
    def cosim_vs_monolithic(self):
        s = self.scenario()
        self.row(f"co-simulation / in-process monolithic reference (`paper`, {self.stop:g} s)",
                 f"python benchmarks/bench_cosim.py --stop {self.stop:g}",
                 pairs(lambda: build_cosimulation(s).run(), lambda: run_monolithic(s), self.repeat), None,
                 target="<= 2.0 (goal 1.5)")

    def whole_process(self):
        out = self.tmp / "run"
        ours = [sys.executable, "-m", "orchestration", "run", "paper", "--no-plots", "--quiet",
                "--stop", str(self.stop), "--fmus", str(self.fmus_dir), "--out", str(out)]
        theirs = [sys.executable, str(HERE / "monolithic_program.py"), "--stop", str(self.stop),
                  "--out", str(self.tmp / "mono.csv")]
        _process(ours)()  # FMUs built and cached, bytecode written, before timing
        _process(theirs)()
        self.row(f"whole process `adcosim run paper --no-plots` / pure-Python program ({self.stop:g} s)",
                 f"adcosim run paper --no-plots --stop {self.stop:g}` vs `python benchmarks/monolithic_program.py --stop {self.stop:g}",
                 pairs(_process(ours), _process(theirs), self.repeat), None, target="<= 1.5 (goal 1.0)")

    def master_vs_fmpy(self):
        s = self.scenario()
        self.row(f"adcosim master / hand-written fmpy `FMU2Slave` loop (same FMUs, {self.stop:g} s)",
                 f"python benchmarks/fmpy_loop.py --stop {self.stop:g}",
                 pairs(lambda: build_cosimulation(s).run(),
                       lambda: fmpy_loop.simulate(self.fmus, self.stop, 1e-3), self.repeat), None,
                 target="<= 0.6 (goal 0.4)")

    def libcosim(self):
        try:
            from orchestration.hosts.libcosim import run_libcosim
        except ImportError:
            print("  libcosim: libcosimpy not installed, row skipped", file=sys.stderr)
            return
        stop = 2.0 if self.quick else 10.0
        s = self.scenario("paper-deadzone-fmu", stop=stop, step=5e-4, extra=["simulation.master=jacobi"])
        self.row(f"adcosim (Jacobi) / libcosim on the same FMUs (`paper-deadzone-fmu`, {stop:g} s, H = 0.5 ms)",
                 f"python benchmarks/bench_cosim.py --libcosim --stop {stop:g} --step 5e-4",
                 pairs(lambda: build_cosimulation(s).run(), lambda: run_libcosim(s), max(1, self.repeat // 2)), None)

    def gauss_seidel_vs_jacobi(self):
        gs, jac = self.scenario(), self.scenario(extra=["simulation.master=jacobi"])
        self.row(f"Gauss-Seidel / Jacobi (`paper`, {self.stop:g} s)",
                 f"adcosim run paper --no-plots --master jacobi --stop {self.stop:g}",
                 pairs(lambda: build_cosimulation(gs).run(), lambda: build_cosimulation(jac).run(), self.repeat), None)

    def fmi_call(self):
        calls = 20_000 if self.quick else 200_000
        out = subprocess.run([sys.executable, str(HERE / "bench_fmi_call.py"), "--calls", str(calls),
                              "--repeat", "3"], capture_output=True, text=True, cwd=ROOT)
        python = loader = None
        for line in out.stdout.splitlines():
            if line.startswith("Python host"):
                python = [float(x) for x in line.split("us")[0].split()[-1:]] + \
                         [float(line.split("us")[1].split()[-1])]
            if line.startswith("C host, adcosim loader"):
                loader = [float(line.split("us")[0].split()[-1]), float(line.split("us")[1].split()[-1])]
        if python is None or loader is None:
            print(f"  bench_fmi_call failed: {out.stderr.strip()[-300:]}", file=sys.stderr)
            return
        cmd = f"python benchmarks/bench_fmi_call.py --calls {calls}"
        self.row("C host (loader) / Python host (fmpy ctypes), one `fmi2GetReal`", cmd, loader[0], python[0], "µs")
        self.row("C host (loader) / Python host (fmpy ctypes), one `fmi2DoStep`", cmd, loader[1], python[1], "µs")

    def neural_vs_adaptive(self):
        a, n = self.scenario(), self.scenario(controller="neural")
        steps = a.simulation.n_steps
        ma, mn, ratio = pairs(lambda: build_cosimulation(n).run(), lambda: build_cosimulation(a).run(), self.repeat)
        self.row(f"neural / adaptive controller, per step (`paper`, {self.stop:g} s)",
                 f"adcosim run paper --no-plots --controller neural --stop {self.stop:g}",
                 (ma / steps * 1e6, mn / steps * 1e6, ratio), None, "µs/step")

    def run_length(self):
        lengths = (1.0, 10.0) if self.quick else (1.0, 10.0, 100.0)
        scenarios = {stop: self.scenario(stop=stop) for stop in lengths}
        samples = {stop: [] for stop in lengths}
        for _ in range(max(1, self.repeat // 2) if not self.quick else self.repeat):
            for stop, s in scenarios.items():  # interleaved
                samples[stop].append(loop_time(s) / s.simulation.n_steps * 1e6)
        per_step = {stop: statistics.median(v) for stop, v in samples.items()}
        for longer, shorter in zip(lengths[1:], lengths):
            self.row(f"master loop per step, {longer:g} s run / {shorter:g} s run (`paper`)",
                     "python benchmarks/run_all.py --only run_length",
                     per_step[longer], per_step[shorter], "µs/step", "~1.0 (linear in run length)")

    def step_size(self):
        """Per-step cost at H = 0.5, 1, 2 ms: the plant's RK4 substeps are at most 1 ms, so
        H = 2 ms does two (the plant's ``max_step``) and costs more per step; below 1 ms it is flat."""
        steps = (5e-4, 1e-3, 2e-3)
        scenarios = {h: self.scenario(step=h) for h in steps}
        samples = {h: [] for h in steps}
        for _ in range(self.repeat):
            for h, s in scenarios.items():  # interleaved
                samples[h].append(loop_time(s) / s.simulation.n_steps * 1e6)
        per_step = {h: statistics.median(v) for h, v in samples.items()}
        for h, target in ((5e-4, "~1.0"), (2e-3, "> 1 (two RK4 substeps per step)")):
            self.row(f"master loop per step, H = {h * 1e3:g} ms / H = 1 ms (`paper`, {self.stop:g} s)",
                     "python benchmarks/run_all.py --only step_size",
                     per_step[h], per_step[1e-3], "µs/step", target)

    def csv_writer(self):
        result = build_cosimulation(self.scenario()).run()
        t = bench_recorder.writer_times(result, self.repeat)
        self.row(f"CSV text: `numpy.savetxt` %.17g / `results.csv_rows` ({self.stop:g} s result)",
                 "python benchmarks/bench_recorder.py", t["savetxt"], t["csv_rows"], "s", ">= 3 (issue: 3x faster)")

    def memory(self):
        short, long = (10, 100) if self.quick else (20, 200)
        a = bench_recorder.peak_rss_mb(long, str(self.fmus_dir), str(self.tmp / "mem-long"))
        b = bench_recorder.peak_rss_mb(short, str(self.fmus_dir), str(self.tmp / "mem-short"))
        self.row(f"peak RSS, `adcosim run paper --no-plots` {long} s / {short} s",
                 "python benchmarks/bench_recorder.py --memory", a, b, "MB", "~1.0 (memory flat)")

    def standalone(self):
        """The paper loop with standalone FMUs against the Python FMUs and against the monolithic
        C program (``benchmarks/monolithic_c``): the master loop alone (``advance``, recording
        included) against the C program's loop (recording its rows in memory included). The
        dead-zone of ``paper`` is a connection element, evaluated by the C step runner itself
        (``native_form``); in ``paper-deadzone-fmu`` it is the standalone DeadZone FMU."""
        fmus = self.standalone_fmus()
        python, native = self.scenario(), self.scenario(fmus=fmus)
        self.row(f"paper loop, Python FMUs / standalone FMUs (master loop, {self.stop:g} s)",
                 f"adcosim run paper --no-plots --standalone --stop {self.stop:g}",
                 measured_pairs(lambda: loop_time(python), lambda: loop_time(native), self.repeat), None,
                 target=">= 10")
        binary = monolithic_c.build()
        c_loop = lambda: monolithic_c.run(self.stop, 1e-3, binary=binary)[0]  # noqa: E731
        for name in ("paper", "paper-deadzone-fmu"):
            s = self.scenario(name, fmus=fmus)
            self.row(f"`{name}` loop, standalone FMUs / monolithic C program (recording included, {self.stop:g} s)",
                     f"python benchmarks/monolithic_c --stop {self.stop:g}",
                     measured_pairs(lambda: loop_time(s), c_loop, self.repeat), None, target="<= 3")

    def native_elements(self):
        """The loop with standalone FMUs, its connection elements called as Python by the C step
        runner / evaluated by it (their ``native_form``): ``paper`` (two dead-zones) and
        ``paper-external-delay`` (two dead-zones, four delays with ``tau(t)``)."""
        fmus = self.standalone_fmus()
        for name in ("paper", "paper-external-delay"):
            s = self.scenario(name, fmus=fmus)
            self.row(f"`{name}` loop, standalone FMUs: elements called in Python / evaluated in C ({self.stop:g} s)",
                     "python benchmarks/run_all.py --only native_elements",
                     measured_pairs(lambda: loop_time(s, python_elements=True), lambda: loop_time(s), self.repeat),
                     None, target="> 1")

    def montecarlo_standalone(self):
        """A Monte Carlo study of ``paper`` (adaptive controller, the plant's m2 varied) with the
        standalone FMUs on 2 worker processes, as a whole process; the issue's target is 1000
        samples at 20 s under a minute (``--quick``: 100 samples at 5 s)."""
        samples = 100 if self.quick else 1000
        self.standalone_fmus()  # built before timing
        cmd = [sys.executable, "-m", "orchestration", "montecarlo", "paper", "--standalone", "--samples", str(samples),
               "--workers", "2", "--controllers", "adaptive", "--vary", "plant.m2=uniform(2.5,3.5)", "--stop",
               str(self.stop), "--no-plots", "--quiet", "--fmus", str(self.fmus_dir)]
        import resource

        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        wall = _timed(_process([*cmd, "--out", str(self.tmp / f"mc-{samples}")]))
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        command = (f"adcosim montecarlo paper --standalone --samples {samples} --workers 2 --controllers adaptive "
                   f"--vary plant.m2=uniform(2.5,3.5) --stop {self.stop:g}")
        what = f"Monte Carlo of `paper`, {samples} samples at {self.stop:g} s, 2 workers, standalone"
        self.row(f"{what}: wall time / 60 s", command, wall, 60.0, "s", "< 1 (1000 samples at 20 s)")
        # the CPU time of all its processes over 2 cores: what 2 idle cores take, whatever the load
        self.row(f"{what}: CPU time / 2 cores / 60 s", command, cpu / 2, 60.0, "s", "< 1 (1000 samples at 20 s)")

    def montecarlo_vs_c(self):
        """A 400-sample Monte Carlo of ``paper`` (20 s, standalone FMUs, 2 workers) as a whole
        process against 400 runs of the monolithic C program's loop split over 2 cores (the
        machine's limit for these cases); target <= 1.5 (issue 27; ``--quick``: 100 samples at 5 s)."""
        samples = 100 if self.quick else 400
        self.standalone_fmus()  # built before timing
        binary = monolithic_c.build()
        cmd = [sys.executable, "-m", "orchestration", "montecarlo", "paper", "--standalone", "--samples", str(samples),
               "--workers", "2", "--controllers", "adaptive", "--vary", "plant.m2=uniform(2.5,3.5)", "--stop",
               str(self.stop), "--no-plots", "--quiet", "--fmus", str(self.fmus_dir)]
        runs = iter(range(self.repeat))
        study = lambda: _timed(_process([*cmd, "--out", str(self.tmp / f"mc-c-{samples}-{next(runs)}")]))  # noqa: E731
        limit = lambda: samples * statistics.median(monolithic_c.run(self.stop, 1e-3, repeat=5, binary=binary)) / 2  # noqa: E731
        self.row(f"Monte Carlo of `paper`, {samples} samples at {self.stop:g} s, 2 workers, standalone: wall time / "
                 f"({samples} x the monolithic C program's run / 2)",
                 f"adcosim montecarlo paper --standalone --samples {samples} --workers 2 --controllers adaptive "
                 f"--vary plant.m2=uniform(2.5,3.5) --stop {self.stop:g}` vs `python benchmarks/monolithic_c "
                 f"--stop {self.stop:g}", measured_pairs(study, limit, self.repeat), None, "s", "<= 1.5")

    def case_overhead(self):
        """A Monte Carlo case of ``paper`` (standalone FMUs) in a warm worker, as a study runs it
        (:func:`orchestration.studies.parallel.run_case`: its parameters set, the last case's
        co-simulation restarted, initialization, loop, metrics), against its master loop alone
        (``CoSimulation.advance``) in the same runs: the issue's target is at most 1 ms above."""
        from orchestration.cosim.master import CoSimulation
        from orchestration.studies.parallel import CaseSpec, SlavePool, run_case

        fmus = self.standalone_fmus()
        specs = [CaseSpec(k, "adaptive", (), self.scenario(extra=(f"plant.m2={2.5 + k / 50!r}",), fmus=fmus))
                 for k in range(50)]
        advance, loops = CoSimulation.advance, []

        def timed_advance(cosim, *args, **kwargs):
            tic = time.perf_counter()
            try:
                return advance(cosim, *args, **kwargs)
            finally:
                loops.append(time.perf_counter() - tic)

        cases = []
        CoSimulation.advance = timed_advance
        try:
            with SlavePool() as pool:
                run_case(specs[0], pool)  # the instances loaded, the co-simulation built
                for _ in range(self.repeat):
                    for spec in specs[1:]:
                        tic = time.perf_counter()
                        run_case(spec, pool)
                        cases.append(time.perf_counter() - tic)
        finally:
            CoSimulation.advance = advance
        loops = loops[1:]
        case, loop = statistics.median(cases), statistics.median(loops)
        self.row(f"a Monte Carlo case of `paper` at {self.stop:g} s in a warm worker, standalone: the whole case / "
                 f"its master loop (the case {1e3 * (case - loop):.2f} ms above it)",
                 "python benchmarks/run_all.py --only case_overhead", (case, loop, statistics.median(
                     c / l for c, l in zip(cases, loops))), None, "s", "<= 1 ms above")

    def tune_lambda(self):
        """A 200-trial tuning of the paper's λ (``controller.lambda1``, ``lambda2``) on ``paper`` at
        10 s with the standalone FMUs, one worker (the reproducible trials), as a whole process:
        its wall time, and the trials per second (``--quick``: 50 trials at 5 s)."""
        trials, stop = (50, 5.0) if self.quick else (200, 10.0)
        self.standalone_fmus()
        cmd = [sys.executable, "-m", "orchestration", "tune", "paper", "--standalone", "--param",
               "controller.lambda1=2:20", "--param", "controller.lambda2=1:10", "--objective", "rms_e",
               "--trials", str(trials), "--workers", "1", "--stop", str(stop), "--no-plots", "--quiet",
               "--fmus", str(self.fmus_dir)]
        walls = [_timed(_process([*cmd, "--out", str(self.tmp / f"tune-{trials}-{k}")])) for k in range(self.repeat)]
        wall = statistics.median(walls)
        command = (f"adcosim tune paper --standalone --param controller.lambda1=2:20 --param controller.lambda2=1:10 "
                   f"--objective rms_e --trials {trials} --workers 1 --stop {stop:g}")
        self.row(f"tuning of λ on `paper`, {trials} trials at {stop:g} s, standalone, 1 worker: wall time / {trials} "
                 "(seconds per trial)", command, wall, float(trials), "", f"{trials / wall:.1f} trials/s")

    def montecarlo_constant(self):
        """A Monte Carlo study of ``spring`` over a design constant (the plant's stiffness ``k``,
        a Real parameter its F uses) against one over a plain Real parameter (``tau1_max``), 200
        samples each with the standalone FMUs on 2 workers, as whole processes: the constant
        needs no build per sample (the shaped FMUs are built once, before timing; the row
        also checks that no sample built one)."""
        from orchestration.standalone.build import standalone_dir

        samples, stop = (50, 2.0) if self.quick else (200, 5.0)
        shaped = standalone_dir(self.fmus_dir) / "shaped"

        def study(key, dist):
            cmd = [sys.executable, "-m", "orchestration", "montecarlo", "spring", "--standalone", "--samples",
                   str(samples), "--workers", "2", "--vary", f"{key}={dist}", "--stop", repr(stop), "--no-plots",
                   "--quiet", "--fmus", str(self.fmus_dir), "--out", str(self.tmp / f"mc-{key}")]
            return lambda: (shutil.rmtree(self.tmp / f"mc-{key}", ignore_errors=True), _process(cmd)())

        study("plant.k", "uniform(2,6)")()  # the shaped standalone FMUs, built before timing
        built = sorted(shaped.rglob("*.fmu"))
        timed = pairs(study("plant.k", "uniform(2,6)"), study("plant.tau1_max", "uniform(0.1,0.2)"),
                      min(self.repeat, 3))
        assert sorted(shaped.rglob("*.fmu")) == built, "a sample over the design constant built an FMU"
        self.row(f"Monte Carlo of `spring`, {samples} samples at {stop:g} s, 2 workers, standalone: over the design "
                 "constant plant.k / over the Real parameter plant.tau1_max",
                 f"adcosim montecarlo spring --standalone --samples {samples} --workers 2 --stop {stop:g} "
                 "--vary plant.k=uniform(2,6) (B: --vary plant.tau1_max=uniform(0.1,0.2))", timed, None,
                 target="≈ 1 (one build, none per sample)")

    ALL = ("cosim_vs_monolithic", "whole_process", "master_vs_fmpy", "libcosim", "gauss_seidel_vs_jacobi",
           "fmi_call", "neural_vs_adaptive", "run_length", "step_size", "csv_writer", "memory", "standalone",
           "native_elements", "montecarlo_standalone", "montecarlo_constant", "montecarlo_vs_c", "case_overhead",
           "tune_lambda")

    def table(self):
        lines = ["| ratio | command | A | B | A / B | target |", "|---|---|---|---|---|---|"]
        for what, command, a, b, ratio, unit, target in self.rows:
            lines.append(f"| {what} | `{command}` | {a:.4g} {unit} | {b:.4g} {unit} | {ratio:.2f} | {target} |")
        return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (a smoke run)")
    parser.add_argument("--fmus", default=str(ROOT / "build" / "fmus"))
    parser.add_argument("--repeat", type=int, default=None, help="interleaved pairs per row (default 5, quick 3)")
    parser.add_argument("--only", nargs="+", choices=Suite.ALL, help="run these rows only")
    args = parser.parse_args(argv)
    suite = Suite(args.fmus, args.quick, args.repeat or (3 if args.quick else 5))
    print(f"adcosim benchmark suite ({'quick' if args.quick else 'full'}, medians of "
          f"{suite.repeat} interleaved pairs, {os.cpu_count()} cores)", file=sys.stderr)
    for name in args.only or Suite.ALL:
        getattr(suite, name)()
    print(suite.table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
