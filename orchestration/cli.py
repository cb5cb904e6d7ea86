"""The ``adcosim`` command line: build FMUs, co-simulate, compare, sweep, reproduce, inspect.

Every subcommand is a thin wrapper over a plain library function (:mod:`orchestration.studies`,
:mod:`orchestration.build`). Exit codes: 0 success, 1 simulation or build failure, 2 usage or
input error. User mistakes get a one-line message naming the file, key and allowed values,
never a traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fmu_src.errors import ParameterError

from .build import BuildError
from .errors import ScenarioError, SimulationError

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2
DEFAULT_FMU_DIR = "build/fmus"


class ProgressBar:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, stream=None, width=30):
        self.stream = stream or sys.stderr
        self.width = width
        self.enabled = self.stream.isatty()

    def __call__(self, label):
        """A progress callback ``(k, n)`` for the run called ``label`` (None when disabled)."""
        if not self.enabled:
            return None
        start = time.perf_counter()

        def update(k, n):
            frac = k / n if n else 1.0
            filled = int(round(frac * self.width))
            bar = "#" * filled + "." * (self.width - filled)
            end = "\n" if k >= n else ""
            self.stream.write(f"\r{label[:40]:<40} [{bar}] {frac:4.0%} {time.perf_counter() - start:5.1f} s{end}")
            self.stream.flush()

        return update


def _scenario_arguments(p, sets_help="override a parameter, e.g. plant.m1=6 (repeatable)"):
    p.add_argument("scenario", nargs="?", default="paper",
                   help="built-in scenario name (see 'adcosim scenarios') or a TOML file (default: paper)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="INSTANCE.PARAM=VALUE",
                   help=sets_help)
    p.add_argument("--stop", type=float, help="stop time [s]")
    p.add_argument("--step", type=float, help="communication step H [s]")
    p.add_argument("--master", choices=("gauss-seidel", "jacobi"), help="coupling algorithm")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR",
                   help=f"directory of the built FMUs, built there if missing or stale (default: {DEFAULT_FMU_DIR})")
    p.add_argument("--no-plots", dest="plot", action="store_false", help="write results and metrics only")


def _simulation_overrides(args):
    sets = list(args.sets)
    for key in ("stop", "step", "master"):
        value = getattr(args, key, None)
        if value is not None:
            sets.append(f"simulation.{key}={value!r}" if isinstance(value, float) else f"simulation.{key}={value}")
    return sets


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``adcosim`` (exposed for tests and documentation)."""
    parser = argparse.ArgumentParser(
        prog="adcosim",
        description="Co-simulate a direct adaptive controller on a delayed, dead-zoned 2-DOF manipulator "
                    "through FMI 2.0 (pythonfmu FMUs, fmpy master).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("build", help="build and validate the six FMUs",
                       description="Build Manipulator, AdaptiveController, PDController, NeuralController, "
                                   "Reference and DeadZone with pythonfmu and validate them with fmpy.")
    p.add_argument("--out", default=DEFAULT_FMU_DIR, metavar="DIR", help=f"output directory (default: {DEFAULT_FMU_DIR})")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("run", help="co-simulate one scenario",
                       description="Co-simulate a scenario; write results.csv, metrics.json and figures.")
    _scenario_arguments(p)
    p.add_argument("--controller", choices=("adaptive", "pd", "neural"), help="swap the scenario's controller")
    p.add_argument("--host", choices=("adcosim", "libcosim"), default="adcosim",
                   help="who co-simulates: adcosim's master (default) or libcosim's fixed-step master "
                        "(scenarios without connection elements, e.g. paper-deadzone-fmu; needs the 'hosts' extra)")
    p.add_argument("--out", metavar="DIR", help="output directory (default: results/<scenario>[-<controller>])")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("compare", help="run the three controllers and overlay them",
                       description="Run the scenario with each controller; per-run results, overlaid figures "
                                   "and a metrics table.")
    _scenario_arguments(p)
    p.add_argument("--controllers", default="adaptive,pd,neural", help="comma-separated (default: adaptive,pd,neural)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    _study_arguments(p, resume=False)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("sweep", help="run a parameter sweep",
                       description="Sweep parameters: a --set value with commas is a sweep axis "
                                   "(e.g. --set controller.lambda1=10,5,2.5 --set controller.lambda2=5,2.5,1.25, "
                                   "the paper's λ cases). Axes are zipped, or crossed with --grid.")
    _scenario_arguments(p, sets_help="a fixed override, or a sweep axis KEY=V1,V2,... (repeatable)")
    p.add_argument("--controller", choices=("adaptive", "pd", "neural"), help="swap the scenario's controller")
    p.add_argument("--grid", action="store_true", help="Cartesian product of the axes instead of zipping them")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    _study_arguments(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("reproduce", help="the paper's study: comparison, λ study, delay cross-check, report.md",
                       description="Build the FMUs if needed, run the controller comparison, the λ study and "
                                   "the internal/interface delay cross-check, write every figure and report.md.")
    p.add_argument("--out", default="results/paper", metavar="DIR", help="output directory (default: results/paper)")
    p.add_argument("--stop", type=float, help="shorter stop time [s] for a quick look (paper: 20)")
    p.add_argument("--no-crosscheck", dest="crosscheck", action="store_false",
                   help="skip the internal/interface delay cross-check")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR", help=f"FMU directory (default: {DEFAULT_FMU_DIR})")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("info", help="describe an FMU: variables, parameters, capabilities",
                       description="Print an FMU's variables (causality, type, unit, start, description), "
                                   "its parameters and its co-simulation capabilities.")
    p.add_argument("fmu", help="path to an .fmu, or a model identifier in --fmus (e.g. AdaptiveController)")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR", help=f"FMU directory (default: {DEFAULT_FMU_DIR})")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=cmd_scenarios)

    _add_montecarlo_parser(sub)
    return parser


# -- studies at scale: sweep/compare options and the montecarlo subcommand -------------------

def _study_arguments(p, resume=True):
    p.add_argument("--workers", type=int, metavar="N",
                   help="cases run in N worker processes, each loading the FMUs once (default: the number of cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the cases on a Dask distributed cluster, e.g. tcp://host:8786 (extra 'cluster'; "
                        "workers with --nthreads 1, FMU files at the same path on every worker)")
    if resume:
        p.add_argument("--resume", action="store_true",
                       help="keep the cases already in OUT/runs.csv and run only the missing ones")
        p.add_argument("--diverge-above", type=float, default=None, metavar="RAD",
                       help="a case whose |e| exceeds this bound counts as diverged (default 10 rad)")


def _add_montecarlo_parser(sub):
    p = sub.add_parser("montecarlo", help="Monte Carlo robustness study over uncertain parameters",
                       description="Draw the varied parameters (--vary PARAM=DIST: uniform(a,b), normal(mu,sigma), "
                                   "lognormal(mu,sigma); Latin hypercube with --lhs), run every controller on the "
                                   "same samples, write runs.csv, summary.json and figures. Options may also come "
                                   "from a [montecarlo] table in the scenario file.")
    _scenario_arguments(p, sets_help="a fixed override for every case, e.g. simulation.stop=10 (repeatable)")
    p.add_argument("--samples", type=int, metavar="N", help="number of samples")
    p.add_argument("--seed", type=int, metavar="S", help="seed of the random draws (default 0)")
    p.add_argument("--vary", action="append", default=[], metavar="PARAM=DIST",
                   help="a varied parameter as in --set and its distribution, e.g. plant.m2=uniform(2.5,3.5)")
    p.add_argument("--lhs", action="store_true", default=None, help="Latin-hypercube sampling")
    p.add_argument("--controllers", metavar="LIST",
                   help="comma-separated controllers run on every sample (default: the scenario's)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--keep-traces", action="store_true", help="also write each case's results.csv and metrics.json")
    _study_arguments(p)
    p.set_defaults(func=cmd_montecarlo)


def _workers(args):
    from .parallel import default_workers

    return default_workers() if args.workers is None else args.workers


def _command(args):
    return ["adcosim", *getattr(args, "argv", sys.argv[1:])]


def cmd_montecarlo(args) -> int:
    from .montecarlo import montecarlo

    controllers = None
    if args.controllers is not None:
        controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    outcome = montecarlo(args.scenario, out_dir=args.out, samples=args.samples, seed=args.seed, vary=args.vary,
                         lhs=args.lhs, controllers=controllers, overrides=_simulation_overrides(args),
                         fmu_dir=args.fmus, workers=_workers(args), scheduler=args.scheduler, resume=args.resume,
                         keep_traces=args.keep_traces, plot=args.plot, command=_command(args), progress=True,
                         diverge_above=args.diverge_above)
    for controller, s in outcome.summary.items():
        e = s["metrics"].get("joint1.max_abs_e_last", {})
        median = f", median max|e1| = {e['median']:.4f} rad, p95 = {e['p95']:.4f} rad" if e else ""
        print(f"{controller or 'scenario':<10} {s['ok']}/{s['cases']} ok, {s['failed']} failed, "
              f"{s['diverged']} diverged{median}")
    print(f"{outcome.line()}; wrote {args.out}")
    return EXIT_OK


# -- subcommands: each a plain function of the parsed arguments, returning an exit code ----

def cmd_build(args) -> int:
    from .build import build_fmus

    for name, path in build_fmus(args.out).items():
        print(f"{name}: {path}")
    return EXIT_OK


def _print_metrics(label, metrics):
    for joint, m in metrics.get("joints", {}).items():
        print(f"{label:<28} {joint}: RMS e = {m['rms_e']:.4f} rad, max |e| (last 5 s) = {m['max_abs_e_last']:.4f} rad, "
              f"max |v| = {m['max_abs_v']:.1f} N.m")


def cmd_run(args) -> int:
    from .scenario import scenario_path
    from .studies import run_one

    out = args.out
    if out is None:
        out = Path("results") / (Path(scenario_path(args.scenario)).stem + (f"-{args.controller}" if args.controller else ""))
    run = run_one(args.scenario, controller=args.controller, overrides=_simulation_overrides(args), out_dir=out,
                  fmu_dir=args.fmus, plot=args.plot, progress=ProgressBar(), host=args.host)
    _print_metrics(run.label, run.result.metrics())
    print(f"wall time {run.result.wall_time:.2f} s; wrote {len(run.files)} files to {out}")
    return EXIT_OK


def cmd_compare(args) -> int:
    from .studies import CONTROLLER_LABELS, compare

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    unknown = [c for c in controllers if c not in CONTROLLER_LABELS]
    if unknown or not controllers:
        raise ScenarioError("--controllers", "", f"unknown controller(s) {unknown}; allowed: {', '.join(CONTROLLER_LABELS)}")
    runs, _ = compare(args.scenario, out_dir=args.out, controllers=controllers, overrides=_simulation_overrides(args),
                      fmu_dir=args.fmus, plot=args.plot, progress=ProgressBar(), workers=_workers(args),
                      scheduler=args.scheduler, command=_command(args), study_progress=True)
    for label, run in runs.items():
        _print_metrics(label, run.result.metrics())
    for label, reason in runs.failures.items():
        print(f"{label:<28} FAILED: {reason}")
    print(f"{runs.study.line()}; wrote {args.out}")
    return EXIT_OK if runs else EXIT_FAILURE


def cmd_sweep(args) -> int:
    from .studies import sweep

    runs, _ = sweep(args.scenario, settings=_simulation_overrides(args), out_dir=args.out, controller=args.controller,
                    grid=args.grid, fmu_dir=args.fmus, plot=args.plot, progress=ProgressBar(), workers=_workers(args),
                    scheduler=args.scheduler, resume=args.resume, command=_command(args), study_progress=True,
                    diverge_above=10.0 if args.diverge_above is None else args.diverge_above)
    for label, run in runs.items():
        _print_metrics(label, run.result.metrics())
    for label, reason in runs.failures.items():
        print(f"{label:<28} FAILED: {reason}")
    print(f"{runs.study.line()}; wrote {args.out}")
    return EXIT_OK


def cmd_reproduce(args) -> int:
    from .studies import reproduce

    report = reproduce(args.out, stop=args.stop, fmu_dir=args.fmus, crosscheck=args.crosscheck, progress=ProgressBar())
    print(f"report: {report}")
    return EXIT_OK


def describe_fmu(path) -> str:
    """A human-readable description of an FMU: capabilities and a table of variables."""
    from fmpy import read_model_description

    md = read_model_description(str(path), validate=False)
    lines = [f"{md.modelName}  (FMI {md.fmiVersion}, {md.generationTool})"]
    if md.description:
        lines.append(md.description)
    cs = md.coSimulation
    if cs is not None:
        caps = ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate", "canSerializeFMUstate",
                "canBeInstantiatedOnlyOncePerProcess", "needsExecutionTool")
        lines.append("co-simulation: " + ", ".join(f"{c}={getattr(cs, c, None)}" for c in caps))
    if md.defaultExperiment is not None:
        de = md.defaultExperiment
        lines.append(f"default experiment: start={de.startTime} stop={de.stopTime} step={de.stepSize}")
    deps = {u.variable.name: [d.name for d in (u.dependencies or [])] for u in md.outputs}
    for causality in ("input", "output", "parameter"):
        rows = [v for v in md.modelVariables if v.causality == causality]
        if not rows:
            continue
        lines.append(f"\n{causality}s:")
        for v in rows:
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
            start = "" if v.start is None else f"= {v.start}"
            extra = ""
            if causality == "output":
                extra = f"  [depends on: {', '.join(deps.get(v.name, [])) or 'no inputs'}]"
            lines.append(f"  {v.name:<14} {v.type:<8} {unit:<9} {start:<22} {v.description or ''}{extra}")
    return "\n".join(lines)


def cmd_info(args) -> int:
    path = Path(args.fmu)
    if not path.is_file():
        candidate = Path(args.fmus) / f"{args.fmu}.fmu"
        if not candidate.is_file():
            from .build import FMU_SCRIPTS, ensure_fmus

            if args.fmu not in FMU_SCRIPTS:
                raise ScenarioError(args.fmu, "", f"no such FMU file, and not a model identifier ({', '.join(FMU_SCRIPTS)})")
            candidate = ensure_fmus(args.fmus)[args.fmu]
        path = candidate
    print(describe_fmu(path))
    return EXIT_OK


def cmd_scenarios(args) -> int:
    from .scenario import list_scenarios, scenario_path
    import tomllib

    for name in list_scenarios():
        with open(scenario_path(name), "rb") as stream:
            description = " ".join(str(tomllib.load(stream).get("description", "")).split())
        print(f"{name:<22} {description}")
    return EXIT_OK


def main(argv=None) -> int:
    """Entry point of the ``adcosim`` command; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return args.func(args)
    except (ScenarioError, ParameterError) as exc:
        print(f"adcosim {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (SimulationError, BuildError) as exc:
        print(f"adcosim {args.command}: failed: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except OSError as exc:
        print(f"adcosim {args.command}: failed: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print(f"adcosim {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
