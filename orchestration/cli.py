"""The ``adcosim`` command line: build FMUs, co-simulate, compare, sweep, reproduce, inspect.

Every subcommand is a thin wrapper over a plain library function (:mod:`orchestration.studies.commands`,
:mod:`orchestration.build`). Exit codes: 0 success, 1 simulation or build failure, 2 usage or
input error. User mistakes get a one-line message naming the file, key and allowed values,
never a traceback.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from fmu_src.errors import ParameterError
from fmu_src.models import CONTROLLERS, ELEMENT_MODELS, MODELS

from .build import BuildError, fmu_file
from .errors import ScenarioError, SimulationError
from .cosim.master import ALGORITHMS
from .cosim.model_description import describe_fmu
from .build.command import DEFAULT_FMU_DIR
from .scenario.schema import simulation_overrides
from .build.shapes import KINDS
from .outputs import progress

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2
_PYTHON_ONLY = ", ".join(m.identifier for m in MODELS if m.python_only)


def _scenario_arguments(p, sets_help="override a parameter, e.g. plant.m1=6 (repeatable)"):
    p.add_argument("scenario", nargs="?", default="paper",
                   help="built-in scenario name (see 'adcosim scenarios') or a TOML file (default: paper)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="INSTANCE.PARAM=VALUE", help=sets_help)
    p.add_argument("--stop", type=float, help="stop time [s]")
    p.add_argument("--step", type=float, help="communication step H [s]")
    p.add_argument("--master", choices=tuple(ALGORITHMS), help="coupling algorithm")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR",
                   help=f"directory of the built FMUs, built there if missing or stale (default: {DEFAULT_FMU_DIR})")
    p.add_argument("--no-plots", dest="plot", action="store_false", help="write results and metrics only")
    _standalone_argument(p)
    return p


def _standalone_argument(p):
    p.add_argument("--standalone", action="store_true",
                   help="use the standalone (C, no Python) build of every model that has one, built on first use "
                        "beside --fmus (DIR/../standalone), shaped FMUs and String parameters compiled in; "
                        f"{_PYTHON_ONLY} stays Python-only")


def _fmu_source(args):
    """``--fmus`` with the build ``--standalone`` chose (what the commands take as ``fmu_dir``)."""
    from .standalone.build import FmuSource

    return FmuSource(args.fmus, getattr(args, "standalone", False))


def _shape_arguments(p):
    what = p.add_mutually_exclusive_group()
    what.add_argument("--controller", choices=tuple(k for k in KINDS if k not in ("plant", "reference")),
                      help="a controller of the given shape")
    what.add_argument("--plant", action="store_true", help="a delayed plant of the class, B, F, D, tau as expressions")
    what.add_argument("--reference", action="store_true", help="a sinusoidal reference with N derivatives")
    p.add_argument("--channels", type=int, metavar="M", help="number of channels m (with a shape)")
    p.add_argument("--order", type=int, metavar="N", help="order n >= 2 (with a shape)")
    p.add_argument("--regressor", action="append", default=[], metavar="EXPR[;EXPR...]",
                   help="controller A: the regressor of one channel (repeat once per channel, in order); "
                        "expressions of y1.., y1_d1.. up to derivative N-2, separated by ';' (default: 1)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="with a shape or --model: the start value of any of its parameters (repeatable), a number for a Real, "
                        "an expression for a String (B1_1, F1, D1, tau1, Phi1, rho1_2 ...); with --standalone the "
                        "expressions given are the ones compiled in, e.g. --set 'F1=-k*y1_del'")
    p.add_argument("--parameter", dest="parameters", action="append", default=[], metavar="NAME=VALUE",
                   help="with --plant or --controller adaptive: a design constant, a Real parameter of the FMU "
                        "(start VALUE) that its expressions may use by name; change it without a rebuild "
                        "(--set plant.k=8, --vary, SSP, fmusim --start-value k 8), e.g. --parameter k=4")


def _simulation_overrides(args):
    """The ``--set`` overrides, then ``--stop``/``--step``/``--master`` (each blamed on its option)."""
    return simulation_overrides(args.sets, **{key: getattr(args, key, None) for key in ("stop", "step", "master")})


PLATFORM_HELP = ("with --standalone: the binaries to build, comma-separated: linux64, win64 (FMI 2.0 names) or "
                 "FMI 3.0's x86_64-linux, x86_64-windows, aarch64-linux (ARM Linux: FMI 3.0 only); win64 needs "
                 "MinGW-w64, aarch64-linux gcc-aarch64-linux-gnu; default linux64")  # build --platform's help


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``adcosim`` (exposed for tests and documentation)."""
    parser = argparse.ArgumentParser(
        prog="adcosim",
        description="Co-simulate the direct adaptive controller of Li, Chen, Fu, Sun for the class of uncertain "
                    "MIMO plants with time-varying state delays and dead-zone inputs (m channels of order n: "
                    "the paper's 2-DOF manipulator, or your own plant as expressions, docs/OWN_PLANT.md) through "
                    "FMI 2.0/3.0 co-simulation (pythonfmu or standalone C FMUs, fmpy master).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    _build_command(sub)

    p = sub.add_parser("run", help="co-simulate one scenario",
                       description="Co-simulate a scenario; write results.csv, metrics.json and figures.")
    _scenario_arguments(p)
    p.add_argument("--controller", choices=tuple(CONTROLLERS), help="swap the scenario's controller")
    p.add_argument("--host", choices=("adcosim", "libcosim"), default="adcosim",
                   help="who co-simulates: adcosim's master (default) or libcosim's fixed-step master "
                        "(scenarios without connection elements, e.g. paper-deadzone-fmu; needs the 'hosts' extra)")
    p.add_argument("--out", metavar="DIR", help="output directory (default: results/run-<scenario>[-<controller>])")
    p.add_argument("--output-interval", type=int, default=1, metavar="N",
                   help="record every N-th communication point (default 1: every point; the last is always recorded)")
    p.add_argument("--checkpoint-every", type=float, metavar="SECONDS",
                   help="write a checkpoint of the whole co-simulation into --out every SECONDS of simulated time "
                        "(continue an interrupted or killed run with 'adcosim resume DIR')")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("compare", help="run the scenario's controller against the others and overlay them",
                       description="Run the scenario with each controller; per-run results, overlaid figures and a "
                                   "metrics table. The arm's controller is compared with the three of the paper "
                                   "(adaptive, pd, neural); a shaped controller (fmu = {shape = ...}, or a shaped FMU "
                                   "by path) with controller A and the PD controller of the same m channels and order "
                                   "n (built where needed; the neural baseline exists for the arm only).")
    _scenario_arguments(p)
    p.add_argument("--controllers", metavar="LIST", help=f"comma-separated (default: what the scenario's controller "
                   f"can be: {','.join(CONTROLLERS)} for the arm's, adaptive,pd for a shaped one)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    _study_arguments(p, resume=False)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("sweep", help="run a parameter sweep",
                       description="Sweep parameters: a --set value with commas is a sweep axis "
                                   "(e.g. --set controller.lambda1=10,5,2.5 --set controller.lambda2=5,2.5,1.25, "
                                   "the paper's λ cases). Axes are zipped, or crossed with --grid.")
    _scenario_arguments(p, sets_help="a fixed override, or a sweep axis KEY=V1,V2,... (repeatable)")
    p.add_argument("--controller", choices=tuple(CONTROLLERS), help="swap the scenario's controller")
    p.add_argument("--grid", action="store_true", help="Cartesian product of the axes instead of zipping them")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    _study_arguments(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("reproduce", help="the paper's study: comparison, λ study, delay cross-check, report.md",
                       description="Build the FMUs if needed, run the controller comparison, the λ study and the "
                                   "internal/interface delay cross-check, write every figure and report.md.")
    p.add_argument("--out", default="results/paper", metavar="DIR", help="output directory (default: results/paper)")
    p.add_argument("--stop", type=float, help="shorter stop time [s] for a quick look (paper: 20)")
    p.add_argument("--no-crosscheck", dest="crosscheck", action="store_false",
                   help="skip the internal/interface delay cross-check")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR", help=f"FMU directory (default: {DEFAULT_FMU_DIR})")
    p.add_argument("--workers", type=int, metavar="N", help="processes for the figures and cross-checks, beside "
                   "this one's simulations (default: one per core; 1: all in this process)")
    _standalone_argument(p)
    p.set_defaults(func=cmd_reproduce)
    _inspection_commands(sub)
    _export_command(sub)
    _add_montecarlo_parser(sub)
    _add_tune_parser(sub)
    _output_options(parser, sub)
    return parser


def _build_command(sub) -> None:
    """``build``: the FMUs, or one FMU of a shape."""
    p = sub.add_parser("build", help="build and validate the adcosim FMUs, or one FMU of a given shape",
                       description=f"Build {', '.join(m.identifier for m in MODELS)} with pythonfmu and "
                                   "validate them with fmpy. With --controller, --plant or --reference: build one FMU for M "
                                   "channels of order N instead (docs/OWN_PLANT.md); with --model one catalog FMU with its own "
                                   f"--set start values (e.g. {ELEMENT_MODELS['deadzone']}'s branches), into build/custom[-standalone] by default.")
    p.add_argument("--model", metavar="IDENTIFIER", help=f"one catalog FMU (e.g. {ELEMENT_MODELS['deadzone']}) with the --set start values")
    p.add_argument("--out", metavar="DIR", help=f"output directory (default: {DEFAULT_FMU_DIR}; with --standalone: build/standalone)")
    p.add_argument("--standalone", action="store_true",
                   help="build standalone FMUs instead: C generated from the same models, compiled into a library "
                        f"that needs only the C library, sources inside ({', '.join(m.identifier for m in MODELS if not m.python_only)}; {_PYTHON_ONLY} "
                        "stays Python-only)")
    p.add_argument("--platform", default="linux64", metavar="PLATFORM[,PLATFORM...]", help=PLATFORM_HELP)
    p.add_argument("--fmi", default="2", metavar="2|3",
                   help="with --standalone: the FMI version, 2 (FMI 2.0, default) or 3 (FMI 3.0 co-simulation, "
                        "binaries/x86_64-linux, x86_64-windows, aarch64-linux), from the same generated C")
    _shape_arguments(p)
    p.set_defaults(func=cmd_build)


def _inspection_commands(sub) -> None:
    """``info``, ``scenarios`` and ``host-env``."""
    p = sub.add_parser("info", help="describe an FMU: variables, parameters, capabilities",
                       description="Print an FMU's variables (causality, type, unit, start, description), its "
                                   "parameters and its co-simulation capabilities.")
    p.add_argument("fmu", help=f"path to an .fmu, or a model identifier in --fmus (e.g. {CONTROLLERS['adaptive'].identifier})")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR", help=f"FMU directory (default: {DEFAULT_FMU_DIR})")
    p.set_defaults(func=cmd_info)

    sub.add_parser("scenarios", help="list the built-in scenarios").set_defaults(func=cmd_scenarios)

    p = sub.add_parser("resume", help="continue a run from its checkpoint", description="Continue a run started with "
                       "--checkpoint-every after an interrupt, a crash or kill -9; results.csv ends up equal to an "
                       "uninterrupted run's.")
    p.add_argument("dir", help="the run's --out folder (holds checkpoint.json)")
    p.add_argument("--no-plots", dest="plot", action="store_false", default=None,
                   help="draw no figures (default: those the run was started with)")
    p.set_defaults(func=cmd_resume)

    p = sub.add_parser("host-env", help="what a non-Python FMI host needs to run an FMU, checked here",
                       description="Print what a C host (Simulink, Dymola, FMI Library, libcosim) needs to run the FMU: "
                                   "nothing, or the exact environment lines; checks the Python version, libpython and "
                                   "glibc on this machine. Exit 0 if it can run, 1 if not.")
    p.add_argument("fmu", help=f"path to an .fmu built by adcosim, or a model identifier in --fmus (e.g. {MODELS[0].identifier})")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR", help=f"FMU directory (default: {DEFAULT_FMU_DIR})")
    p.set_defaults(func=cmd_host_env)


def _export_command(sub) -> None:
    """``export``: SSP 1.0 and OSP."""
    p = sub.add_parser("export", help="write a scenario as an SSP 1.0 archive and/or an OSP system structure",
                       description="Export a scenario for other FMI tools: every connection element becomes an FMU "
                                   f"({', '.join(ELEMENT_MODELS.values())}) or an ssc:LinearTransformation (gain); libcosim runs "
                                   "both outputs as they are. 'adcosim run FILE.ssp' runs the archive again.")
    p.add_argument("scenario", help="built-in scenario name or a TOML file")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="INSTANCE.PARAM=VALUE",
                   help="override a parameter, e.g. plant.m1=6 (repeatable)")
    p.add_argument("--stop", type=float, help="stop time [s]")
    p.add_argument("--step", type=float, help="communication step H [s]")
    p.add_argument("--master", choices=tuple(ALGORITHMS), help="coupling algorithm recorded for adcosim")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR",
                   help=f"directory of the built FMUs, built there if missing or stale (default: {DEFAULT_FMU_DIR})")
    p.add_argument("--ssp", metavar="FILE.ssp", help="write an SSP 1.0 archive")
    p.add_argument("--osp", metavar="DIR", help="write OspSystemStructure.xml and the FMUs into DIR")
    _standalone_argument(p)
    p.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    from .scenario.ssp import export_main

    return export_main(args, _simulation_overrides(args))


def _format_list(text: str) -> list[str]:
    from .reporting.style import FORMATS

    formats = [f.strip().lower() for f in text.split(",") if f.strip()]
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise argparse.ArgumentTypeError(f"unknown format {','.join(unknown) or text!r}; allowed: {', '.join(FORMATS)}")
    return formats


def _output_options(parser, sub) -> None:
    """``--version`` and, on the main parser and every subcommand, ``--quiet``, ``--verbose``,
    ``--fmu-log``; ``--format`` on the commands that draw."""
    from .reporting.provenance import VersionAction

    parser.add_argument("--version", action=VersionAction)
    for p, default in [(parser, None)] + [(p, argparse.SUPPRESS) for p in sub.choices.values()]:
        group = p.add_argument_group("output")
        loud = group.add_mutually_exclusive_group()
        loud.add_argument("--quiet", "-q", action="store_true", default=default or False,
                          help="print errors only (no progress, no metrics)")
        loud.add_argument("--verbose", "-v", action="store_true", default=default or False,
                          help="also print every FMU log message (stderr) and every file written")
        group.add_argument("--fmu-log", metavar="FILE", default=default,
                           help="write every FMU log message (time, instance, status, category, message) "
                                "to FILE, tab-separated")
    for name in ("run", "compare", "sweep", "reproduce", "montecarlo", "export", "build", "resume", "tune"):
        sub.choices[name].add_argument(
            "--force", action="store_true",
            help="replace files adcosim did not write under the names it writes (default: refuse, naming them)")
    for name in ("run", "compare", "sweep", "reproduce", "resume", "montecarlo", "tune"):
        sub.choices[name].add_argument(
            "--format", dest="formats", action="extend", type=_format_list, metavar="png|svg|pdf",
            help="figure format(s): repeat or separate by commas, e.g. --format png,pdf (default: "
                 + ("those the run was started with)" if name == "resume" else "png)"))


def _plot(args):
    """What the studies' ``plot`` argument gets: False, or the figure formats."""
    if not getattr(args, "plot", True):
        return False
    return tuple(dict.fromkeys(args.formats)) if getattr(args, "formats", None) else True


def _study_arguments(p, resume=True):
    p.add_argument("--workers", type=int, metavar="N",
                   help="cases run in N worker processes, each loading the FMUs once (default: the number of cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the cases on a Dask distributed cluster, e.g. tcp://host:8786 (extra 'cluster'; "
                        "workers with --nthreads 1, FMU files at the same path on every worker)")
    for option, what in (("--tls-ca-file", "the CA certificate that signed the cluster's certificates"),
                         ("--tls-cert", "this client's certificate"), ("--tls-key", "this client's private key")):
        p.add_argument(option, metavar="FILE", help=f"with --scheduler tls://...: {what} (PEM; default: Dask's "
                                                    "distributed.comm.tls settings)")
    if resume:
        p.add_argument("--resume", action="store_true",
                       help="keep the cases already in OUT/runs.csv and run only the missing ones")
        p.add_argument("--diverge-above", type=float, default=None, metavar="RAD",
                       help="a case whose |e| exceeds this bound counts as diverged (default 10 rad)")


def _study_parser(sub, name, unit, help_text, description):
    """A study's subparser with the scenario arguments, its ``--set`` fixed for every *unit* (case, trial)."""
    p = sub.add_parser(name, help=help_text, description=description)
    return _scenario_arguments(p, sets_help=f"a fixed override for every {unit}, e.g. simulation.stop=10 (repeatable)")


def _add_montecarlo_parser(sub):
    p = _study_parser(sub, "montecarlo", "case", "Monte Carlo robustness study over uncertain parameters",
                      "Draw the varied parameters (--vary PARAM=DIST: uniform(a,b), normal(mu,sigma), lognormal(mu,"
                      "sigma); Latin hypercube with --lhs), run every controller on the same samples, write runs.csv, "
                      "summary.json and figures. Options may also come from a [montecarlo] table in the scenario file.")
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
    """``--workers``, checked with ``--scheduler`` and ``--tls-*`` before anything runs."""
    from .studies.workers import checked_workers

    tls = {name: getattr(args, f"tls_{name.replace('-', '_')}", None) for name in ("ca-file", "cert", "key")}
    return checked_workers(args.workers, getattr(args, "scheduler", None), tls)


def _command(args):
    return ["adcosim", *getattr(args, "argv", sys.argv[1:])]


def cmd_montecarlo(args) -> int:
    from .studies.montecarlo import montecarlo, summary_lines

    controllers = None if args.controllers is None else [c.strip() for c in args.controllers.split(",") if c.strip()]
    outcome = montecarlo(args.scenario, out_dir=args.out, samples=args.samples, seed=args.seed, vary=args.vary,
                         lhs=args.lhs, controllers=controllers, overrides=_simulation_overrides(args),
                         fmu_dir=_fmu_source(args), workers=_workers(args), scheduler=args.scheduler, resume=args.resume,
                         keep_traces=args.keep_traces, plot=_plot(args), command=_command(args), progress=True,
                         diverge_above=args.diverge_above)
    for line in summary_lines(outcome):
        print(line)
    print(f"{outcome.line()}; {progress.wall_time_text()}; wrote {args.out}")
    return EXIT_OK


def _add_tune_parser(sub):
    from .studies.tune_spec import AGGREGATES, METRICS, SAMPLERS

    p = _study_parser(sub, "tune", "trial", "tune parameters with Optuna over co-simulations (extra 'tune')",
                      "Search parameter values that minimise a metric (at the worst channel) with Optuna (TPE by "
                      "default, CMA-ES, NSGA-II for two objectives); optionally robust over Monte Carlo plants "
                      "(--vary, --samples, --aggregate). Writes trials.csv, best.toml, summary.json, report.md, figures.")
    p.add_argument("--param", dest="params", action="append", default=[], metavar="INSTANCE.NAME=LOW:HIGH[:log]",
                   help="a searched parameter and its range (whole numbers for an Integer parameter), repeatable")
    p.add_argument("--objective", dest="objectives", action="append", default=[], metavar="METRIC",
                   help=f"metric to minimise, at the worst channel: {', '.join(METRICS)}; twice: a Pareto front")
    p.add_argument("--constraint", dest="constraints", action="append", default=[], metavar="METRIC<=VALUE",
                   help="a bound on a metric (worst channel, aggregated as the objective), repeatable")
    p.add_argument("--trials", type=int, default=50, metavar="N", help="trials to finish (default 50)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the sampler and the plants (default 0)")
    p.add_argument("--sampler", choices=SAMPLERS, help="Optuna sampler (default tpe; nsga2 for two objectives)")
    p.add_argument("--vary", action="append", default=[], metavar="PARAM=DIST",
                   help="an uncertain parameter, as in montecarlo: every trial runs on the same --samples plants")
    p.add_argument("--samples", type=int, metavar="K", help="Monte Carlo plants per trial (with --vary)")
    p.add_argument("--aggregate", choices=AGGREGATES, default="worst",
                   help="how a trial's plants make one value (default worst)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    _study_arguments(p)
    p.set_defaults(func=cmd_tune)


def cmd_tune(args) -> int:
    try:
        from .studies.tune import tune
    except ImportError as exc:
        raise ScenarioError("tune", "optuna", f"needs Optuna: pip install 'adcosim[tune]' ({exc})") from None

    outcome = tune(args.scenario, out_dir=args.out, params=args.params, objectives=args.objectives,
                   constraints=args.constraints, vary=args.vary, samples=args.samples, aggregate=args.aggregate,
                   sampler=args.sampler, seed=args.seed, trials=args.trials, overrides=_simulation_overrides(args),
                   fmu_dir=_fmu_source(args), workers=_workers(args), scheduler=args.scheduler, resume=args.resume,
                   plot=_plot(args), command=_command(args), progress=True,
                   diverge_above=10.0 if args.diverge_above is None else args.diverge_above)
    print("\n".join(outcome.lines()))
    if outcome.summary["best"] is None:
        print(f"no trial finished; {progress.wall_time_text()}; wrote {args.out}")
        return EXIT_FAILURE
    print(f"{progress.wall_time_text()}; wrote {args.out} (best.toml, trials.csv, report.md)")
    return EXIT_OK


# -- subcommands: each a plain function of the parsed arguments, returning an exit code ----

def cmd_build(args) -> int:
    from .build.command import build

    kind = args.controller or ("plant" if args.plant else "reference" if args.reference else None)
    built = build(kind=kind, channels=args.channels, order=args.order, regressor=args.regressor,
                  parameters=args.parameters, sets=args.sets, standalone=args.standalone, platform=args.platform,
                  fmi=args.fmi, out=args.out, model=args.model)
    for name, path in built.items():
        print(f"{name}: {path}")
    return EXIT_OK


def _run_out(args):
    """``adcosim run``'s folder: ``--out`` as given, else the default (:func:`orchestration.scenario.load.default_run_folder`)."""
    from .scenario.load import default_run_folder

    return args.out if args.out is not None else default_run_folder(args.scenario, args.controller)


def cmd_run(args) -> int:
    from .studies.commands import run_one
    from .studies.runner import check_run_options
    from .studies.shared import figure_formats

    out = _run_out(args)
    check_run_options(args.output_interval, args.checkpoint_every)
    every = args.checkpoint_every
    if args.host == "adcosim":
        from .studies.runner import RunSpec, report_outcome, run_streamed

        scenario = args.scenario
        if Path(scenario).suffix == ".toml" or Path(scenario).is_file():
            scenario = str(Path(scenario).resolve())
        spec = RunSpec(scenario=scenario, controller=args.controller, overrides=_simulation_overrides(args),
                       fmu_dir=str(Path(args.fmus).resolve()), standalone=args.standalone,
                       output_interval=args.output_interval,
                       checkpoint_every=every, plot=list(figure_formats(_plot(args))))
        outcome = run_streamed(spec, out, progress=progress.ProgressBar()(spec.scenario if args.controller is None
                                                                  else f"{spec.scenario} / {args.controller}"))
        return report_outcome(outcome, out, args.command, getattr(args, "verbose", False))
    if args.output_interval != 1 or every is not None:
        raise ScenarioError("--host", args.host, "--output-interval and --checkpoint-every need --host adcosim")
    run = run_one(args.scenario, controller=args.controller, overrides=_simulation_overrides(args), out_dir=out,
                  fmu_dir=_fmu_source(args), plot=_plot(args), progress=progress.ProgressBar(), host=args.host)
    run.print_summary(out, getattr(args, "verbose", False))
    return EXIT_OK


def cmd_compare(args) -> int:
    from .studies.commands import compare, compare_controllers

    controllers = compare_controllers(args.scenario, args.controllers)
    runs, _ = compare(args.scenario, out_dir=args.out, controllers=controllers, overrides=_simulation_overrides(args),
                      fmu_dir=_fmu_source(args), plot=_plot(args), progress=progress.ProgressBar(), workers=_workers(args),
                      scheduler=args.scheduler, command=_command(args), study_progress=True)
    runs.print_summary(args.out, getattr(args, "verbose", False))
    return EXIT_OK if runs else EXIT_FAILURE


def cmd_sweep(args) -> int:
    from .studies.commands import sweep

    runs, _ = sweep(args.scenario, settings=_simulation_overrides(args), out_dir=args.out, controller=args.controller,
                    grid=args.grid, fmu_dir=_fmu_source(args), plot=_plot(args), progress=progress.ProgressBar(), workers=_workers(args),
                    scheduler=args.scheduler, resume=args.resume, command=_command(args), study_progress=True,
                    diverge_above=10.0 if args.diverge_above is None else args.diverge_above)
    runs.print_summary(args.out, getattr(args, "verbose", False))
    return EXIT_OK


def cmd_reproduce(args) -> int:
    from .studies.commands import reproduce

    report = reproduce(args.out, stop=args.stop, fmu_dir=_fmu_source(args), crosscheck=args.crosscheck, progress=progress.ProgressBar(),
                       plot=_plot(args), workers=args.workers, study_progress=True)
    print(f"report: {report}; {progress.wall_time_text()}")
    return EXIT_OK


def cmd_info(args) -> int:
    print(describe_fmu(fmu_file(args.fmu, args.fmus)))
    return EXIT_OK


def cmd_resume(args) -> int:
    from .studies.shared import figure_formats
    from .studies.runner import report_outcome, resume

    plot = [] if args.plot is False else list(figure_formats(tuple(dict.fromkeys(args.formats)))) \
        if args.formats else None  # None: the formats the run was started with
    outcome = resume(args.dir, progress=progress.ProgressBar()(f"resume {args.dir}"), plot=plot)
    return report_outcome(outcome, args.dir, args.command, getattr(args, "verbose", False))


def cmd_scenarios(args) -> int:
    from .scenario.load import scenario_descriptions

    for name, description in scenario_descriptions().items():
        print(f"{name:<22} {description}")
    return EXIT_OK


_VALUE_OPTIONS = ("--stop", "--step", "--checkpoint-every", "--output-interval")
_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.IGNORECASE)


def _join_negative_values(argv):
    """``--step -1e-3`` -> ``--step=-1e-3``: argparse would take ``-1e-3`` for an option."""
    out = []
    for token in argv:
        if out and out[-1] in _VALUE_OPTIONS and _NUMBER.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


def cmd_host_env(args) -> int:
    from .packaging.hostenv import main_host_env

    return main_host_env(fmu_file(args.fmu, args.fmus))


def main(argv=None) -> int:
    """Entry point of the ``adcosim`` command; returns the exit code."""
    from .studies.signals import install_signal_handlers, received_signal, restore_signal_handlers

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(_join_negative_values(argv))
    args.argv = argv
    previous = install_signal_handlers()
    progress.start(enabled=sys.stderr.isatty() and not getattr(args, "quiet", False))
    try:
        with _output_folder(args), _fmu_log_sinks(args), progress.quiet(getattr(args, "quiet", False)), _scenario_messages(args):
            return args.func(args)
    except KeyboardInterrupt:
        return _interrupted(args, previous)
    except (ScenarioError, ParameterError) as exc:
        if received_signal():
            return _interrupted(args, previous)
        print(f"adcosim {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except (SimulationError, BuildError, OSError) as exc:
        if received_signal():
            return _interrupted(args, previous)
        print(f"adcosim {args.command}: failed: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FAILURE
    except Exception as exc:  # a bug, not the user's: one line all the same, the traceback on request
        if received_signal():
            return _interrupted(args, previous)
        if os.environ.get("ADCOSIM_TRACEBACK"):
            raise
        print(f"adcosim {args.command}: failed: internal error {type(exc).__name__}: {_one_line(exc)[:300]} "
              "(set ADCOSIM_TRACEBACK=1 to see where)", file=sys.stderr)
        return EXIT_FAILURE
    finally:
        restore_signal_handlers(previous)


def _interrupted(args, previous: dict) -> int:
    """Report an interrupt in one line; its exit code (:func:`orchestration.studies.signals.honour_interrupt`)."""
    from .studies.signals import honour_interrupt

    print(f"adcosim {args.command}: interrupted", file=sys.stderr)
    return honour_interrupt(previous)


_FOLDERS = {"run": ("out", "--out"), "compare": ("out", "--out"), "sweep": ("out", "--out"),
            "montecarlo": ("out", "--out"), "reproduce": ("out", "--out"), "resume": ("dir", "DIR"),
            "export": ("osp", "--osp"), "tune": ("out", "--out")}
"""Per command, the folder it writes into (locked for the whole command) and its option
(``build`` locks its folder itself, as every FMU build does: :func:`orchestration.build.ensure_fmus`)."""


def _output_folder(args):
    """The command's output folder (:data:`_FOLDERS`), locked for its whole run, ``--force`` in effect."""
    from .studies.shared import locked_output_folder

    attribute, option = _FOLDERS.get(args.command, (None, None))
    path = None if attribute is None else getattr(args, attribute, None)
    if args.command == "run" and path is None:
        path = _run_out(args)
    return locked_output_folder(path, option, getattr(args, "force", False))


def _fmu_log_sinks(args):
    from .cosim.fmu_log import fmu_log_sinks

    return fmu_log_sinks(getattr(args, "fmu_log", None), getattr(args, "verbose", False))


def _scenario_messages(args):
    from .scenario.wiring import messages_on_stderr

    return messages_on_stderr(f"adcosim {args.command}", getattr(args, "quiet", False), getattr(args, "verbose", False))


if __name__ == "__main__":
    sys.exit(main())
