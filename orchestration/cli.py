"""The ``adcosim`` command line: build FMUs, co-simulate, compare, sweep, reproduce, inspect.

Every subcommand is a thin wrapper over a plain library function (:mod:`orchestration.studies.commands`,
:mod:`orchestration.build`). Exit codes: 0 success, 1 simulation or build failure, 2 usage or
input error. User mistakes get a one-line message naming the file, key and allowed values,
never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import sys
import time
import zipfile
from pathlib import Path

from fmu_src.errors import ParameterError
from fmu_src.models import CONTROLLERS, MODELS

from .build import BuildError
from .errors import ScenarioError, SimulationError
from .cosim.master import ALGORITHMS
from .cosim.model_description import feedthrough_of, model_description, variables
from .scenario.schema import Override
from .scenario.shapes import KINDS

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2
DEFAULT_FMU_DIR = "build/fmus"


class ProgressBar:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    quiet = False
    """Set by ``--quiet``: no bar at all."""

    def __init__(self, stream=None, width=30):
        self.stream = stream or sys.stderr
        self.width = width
        self.enabled = self.stream.isatty() and not self.quiet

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
    p.add_argument("--master", choices=tuple(ALGORITHMS), help="coupling algorithm")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR",
                   help=f"directory of the built FMUs, built there if missing or stale (default: {DEFAULT_FMU_DIR})")
    p.add_argument("--no-plots", dest="plot", action="store_false", help="write results and metrics only")
    _standalone_argument(p)


def _standalone_argument(p):
    p.add_argument("--standalone", action="store_true",
                   help="use the standalone (C, no Python) build of every model that has one, built on first use "
                        "beside --fmus (DIR/../standalone), shaped FMUs and String parameters compiled in; "
                        "NeuralController stays Python-only")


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
                   help="with a shape: the start value of any of its parameters (repeatable), a number for a Real, "
                        "an expression for a String (B1_1, F1, D1, tau1, Phi1, rho1_2 ...); with --standalone the "
                        "expressions given are the ones compiled in, e.g. --set 'F1=-k*y1_del'")
    p.add_argument("--parameter", dest="parameters", action="append", default=[], metavar="NAME=VALUE",
                   help="with --plant or --controller adaptive: a design constant, a Real parameter of the FMU "
                        "(start VALUE) that its expressions may use by name; change it without a rebuild "
                        "(--set plant.k=8, --vary, SSP, fmusim --start-value k 8), e.g. --parameter k=4")


def _simulation_overrides(args):
    """The ``--set`` overrides, then ``--stop``/``--step``/``--master`` (each blamed on its option)."""
    sets = list(args.sets)
    for key in ("stop", "step", "master"):
        value = getattr(args, key, None)
        if value is not None:
            text = f"simulation.{key}={value!r}" if isinstance(value, float) else f"simulation.{key}={value}"
            sets.append(Override(text, f"--{key}"))
    return sets


PLATFORM_HELP = ("with --standalone: the binaries to build, comma-separated: linux64, win64 (FMI 2.0 names) or "
                 "FMI 3.0's x86_64-linux, x86_64-windows, aarch64-linux (ARM Linux: FMI 3.0 only); win64 needs "
                 "MinGW-w64, aarch64-linux gcc-aarch64-linux-gnu; default linux64")
"""``build --platform``'s help."""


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
                       description="Run the scenario with each controller; per-run results, overlaid figures "
                                   "and a metrics table. The arm's controller is compared with the three of the "
                                   "paper (adaptive, pd, neural); a shaped controller (fmu = {shape = ...}, or a "
                                   "shaped FMU by path) with controller A and the PD controller of the same m "
                                   "channels and order n (built where needed; the neural baseline exists for the "
                                   "arm only).")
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
                       description="Build the FMUs if needed, run the controller comparison, the λ study and "
                                   "the internal/interface delay cross-check, write every figure and report.md.")
    p.add_argument("--out", default="results/paper", metavar="DIR", help="output directory (default: results/paper)")
    p.add_argument("--stop", type=float, help="shorter stop time [s] for a quick look (paper: 20)")
    p.add_argument("--no-crosscheck", dest="crosscheck", action="store_false",
                   help="skip the internal/interface delay cross-check")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR", help=f"FMU directory (default: {DEFAULT_FMU_DIR})")
    p.add_argument("--workers", type=int, metavar="N", help="processes for the figures and cross-checks, "
                   "beside this one's simulations (default: one per core; 1: all in this process)")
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
                                   "validate them with fmpy. With --controller, --plant or --reference: "
                                   "build one FMU for M channels of order N instead (docs/OWN_PLANT.md).")
    p.add_argument("--out", default=None, metavar="DIR",
                   help=f"output directory (default: {DEFAULT_FMU_DIR}; with --standalone: build/standalone)")
    p.add_argument("--standalone", action="store_true",
                   help="build standalone FMUs instead: C generated from the same models, compiled into a library "
                        "that needs only the C library, sources inside (Reference, AdaptiveController, PDController, "
                        "Manipulator, DeadZone, TransportDelay; NeuralController stays Python-only)")
    p.add_argument("--platform", default="linux64", metavar="PLATFORM[,PLATFORM...]", help=PLATFORM_HELP)
    p.add_argument("--fmi", default="2", metavar="2|3",
                   help="with --standalone: the FMI version, 2 (FMI 2.0, default) or 3 (FMI 3.0 co-simulation, "
                        "binaries/x86_64-linux, x86_64-windows, aarch64-linux), from the same generated C")
    _shape_arguments(p)
    p.set_defaults(func=cmd_build)


def _inspection_commands(sub) -> None:
    """``info``, ``scenarios`` and ``host-env``."""
    p = sub.add_parser("info", help="describe an FMU: variables, parameters, capabilities",
                       description="Print an FMU's variables (causality, type, unit, start, description), "
                                   "its parameters and its co-simulation capabilities.")
    p.add_argument("fmu", help="path to an .fmu, or a model identifier in --fmus (e.g. AdaptiveController)")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR", help=f"FMU directory (default: {DEFAULT_FMU_DIR})")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("resume", help="continue a run from its checkpoint",
                       description="Continue a run started with --checkpoint-every after an interrupt, a crash or "
                                   "kill -9; results.csv ends up equal to an uninterrupted run's.")
    p.add_argument("dir", help="the run's --out folder (holds checkpoint.json)")
    p.add_argument("--no-plots", dest="plot", action="store_false", default=None,
                   help="draw no figures (default: those the run was started with)")
    p.set_defaults(func=cmd_resume)

    p = sub.add_parser("host-env", help="what a non-Python FMI host needs to run an FMU, checked here",
                       description="Print what a C host (Simulink, Dymola, FMI Library, libcosim) needs to run "
                                   "the FMU: nothing, or the exact environment lines; checks the Python version, "
                                   "libpython and glibc on this machine. Exit 0 if it can run, 1 if not.")
    p.add_argument("fmu", help="path to an .fmu built by adcosim, or a model identifier in --fmus (e.g. Manipulator)")
    p.add_argument("--fmus", default=DEFAULT_FMU_DIR, metavar="DIR", help=f"FMU directory (default: {DEFAULT_FMU_DIR})")
    p.set_defaults(func=cmd_host_env)



def _export_command(sub) -> None:
    """``export``: SSP 1.0 and OSP."""
    p = sub.add_parser("export", help="write a scenario as an SSP 1.0 archive and/or an OSP system structure",
                       description="Export a scenario for other FMI tools: every connection element becomes an FMU "
                                   "(DeadZone, TransportDelay) or an ssc:LinearTransformation (gain); libcosim runs "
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
    from .reporting.provenance import version_string

    parser.add_argument("--version", action="version", version=version_string())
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


def _print_files(args, files) -> None:
    if getattr(args, "verbose", False):
        for path in files:
            print(f"  {path}")


# -- studies at scale: sweep/compare options and the montecarlo subcommand -------------------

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


_SCHEDULER = re.compile(r"^([a-z][a-z0-9+]*://)?[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$")


def _workers(args):
    """``--workers`` (default: one per core), checked with ``--scheduler`` before anything runs."""
    from .studies.workers import default_workers

    scheduler = getattr(args, "scheduler", None)
    if scheduler is not None and not _SCHEDULER.match(scheduler):
        raise ScenarioError("--scheduler", scheduler, "is not a scheduler address (e.g. tcp://host:8786)")
    if args.workers is not None and args.workers < 1:
        raise ScenarioError("--workers", str(args.workers), "must be >= 1")
    _cluster_tls(args, scheduler)
    return default_workers() if args.workers is None else args.workers


def _cluster_tls(args, scheduler) -> None:
    """``--tls-ca-file``, ``--tls-cert``, ``--tls-key``: readable files, only with a ``tls://``
    scheduler; set as Dask's TLS settings for the client (:func:`orchestration.studies.workers.use_tls_files`)."""
    from .studies.workers import connect, use_tls_files

    files = {name: getattr(args, f"tls_{name.replace('-', '_')}", None) for name in ("ca-file", "cert", "key")}
    for name, value in files.items():
        if value is None:
            continue
        if not (scheduler or "").startswith("tls://"):
            raise ScenarioError(f"--tls-{name}", value, "needs --scheduler tls://HOST:PORT")
        if not os.path.isfile(value) or not os.access(value, os.R_OK):
            raise ScenarioError(f"--tls-{name}", value, "is not a readable file (a PEM certificate or key)")
    use_tls_files(files["ca-file"], files["cert"], files["key"])
    if scheduler is not None:  # reached (and its certificates accepted) before anything is written
        connect(scheduler)


def _command(args):
    return ["adcosim", *getattr(args, "argv", sys.argv[1:])]


def cmd_montecarlo(args) -> int:
    from .studies.montecarlo import montecarlo

    controllers = None
    if args.controllers is not None:
        controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    outcome = montecarlo(args.scenario, out_dir=args.out, samples=args.samples, seed=args.seed, vary=args.vary,
                         lhs=args.lhs, controllers=controllers, overrides=_simulation_overrides(args),
                         fmu_dir=_fmu_source(args), workers=_workers(args), scheduler=args.scheduler, resume=args.resume,
                         keep_traces=args.keep_traces, plot=_plot(args), command=_command(args), progress=True,
                         diverge_above=args.diverge_above)
    for controller, s in outcome.summary.items():
        column = next((k for k in s["metrics"] if k.endswith(".max_abs_e_last")), None)
        e = s["metrics"].get(column, {})
        unit = f" {e['unit']}" if e.get("unit") else ""
        median = (f", median max|e| of {column.rpartition('.')[0]} = {e['median']:.4f}{unit}, "
                  f"p95 = {e['p95']:.4f}{unit}") if e else ""
        print(f"{controller or 'scenario':<10} {s['ok']}/{s['cases']} ok, {s['failed']} failed, "
              f"{s['diverged']} diverged{median}")
    print(f"{outcome.line()}; {_wall_time()}; wrote {args.out}")
    return EXIT_OK


# -- tuning: the tune subcommand (orchestration.studies.tune) ----------------------------------

def _add_tune_parser(sub):
    from .studies.tune_spec import AGGREGATES, METRICS, SAMPLERS

    p = sub.add_parser("tune", help="tune parameters with Optuna over co-simulations (extra 'tune')",
                       description="Search parameter values that minimise a metric (at the worst channel) with "
                                   "Optuna (TPE by default, CMA-ES, NSGA-II for two objectives); optionally robust "
                                   "over Monte Carlo plants (--vary, --samples, --aggregate). Writes trials.csv, "
                                   "best.toml, summary.json, report.md and figures.")
    _scenario_arguments(p, sets_help="a fixed override for every trial, e.g. simulation.stop=10 (repeatable)")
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
        from .studies.tune_report import change_text
    except ImportError as exc:
        raise ScenarioError("tune", "optuna", f"needs Optuna: pip install 'adcosim[tune]' ({exc})") from None

    outcome = tune(args.scenario, out_dir=args.out, params=args.params, objectives=args.objectives,
                   constraints=args.constraints, vary=args.vary, samples=args.samples, aggregate=args.aggregate,
                   sampler=args.sampler, seed=args.seed, trials=args.trials, overrides=_simulation_overrides(args),
                   fmu_dir=_fmu_source(args), workers=_workers(args), scheduler=args.scheduler, resume=args.resume,
                   plot=_plot(args), command=_command(args), progress=True,
                   diverge_above=10.0 if args.diverge_above is None else args.diverge_above)
    best, start, counts = outcome.summary["best"], outcome.summary["start"], outcome.summary["counts"]
    print(f"{len(outcome.rows)} trials: {counts['ok']} ok, {counts['failed']} failed, {counts['diverged']} diverged, "
          f"{counts['interrupted']} interrupted ({outcome.ran} run now)")
    if best is None:
        print(f"no trial finished; {_wall_time()}; wrote {args.out}")
        return EXIT_FAILURE
    for metric, value in best["objectives"].items():
        was = (start["objectives"] or {}).get(metric)
        gain = best["improvement"].get(metric)
        change = f" (start {was:.6g}, {change_text(gain)})" if was is not None and gain is not None else ""
        print(f"best trial {best['number']}: {metric} = {value:.6g}{change}")
    print("  " + ", ".join(f"{k} = {v!r}" for k, v in best["params"].items()))
    print(f"{_wall_time()}; wrote {args.out} (best.toml, trials.csv, report.md)")
    return EXIT_OK


# -- subcommands: each a plain function of the parsed arguments, returning an exit code ----

def cmd_build(args) -> int:
    from .build import build_fmus

    kind = args.controller or ("plant" if args.plant else "reference" if args.reference else None)
    if kind is not None:
        return _build_shaped(kind, args)
    for option in ("channels", "order"):
        if getattr(args, option) is not None:
            raise ScenarioError(f"--{option}", "", "needs --controller, --plant or --reference")
    for option in ("regressor", "sets", "parameters"):
        if getattr(args, option):
            flag = {"sets": "--set", "parameters": "--parameter"}.get(option, f"--{option}")
            raise ScenarioError(flag, "", "needs --controller, --plant or --reference (a shaped FMU)"
                                if option != "regressor" else "needs --controller adaptive")
    if args.standalone:
        from .standalone.build import DEFAULT_OUT, build_standalone_fmus
        from .standalone.toolchain import parse_platforms

        fmi_version = _fmi_version(args)
        platforms = parse_platforms(args.platform, fmi_version=fmi_version)
        for name, path in build_standalone_fmus(args.out or DEFAULT_OUT, platforms=platforms,
                                                fmi_version=fmi_version).items():
            print(f"{name}: {path}")
        return EXIT_OK
    if args.platform != "linux64":
        raise ScenarioError("--platform", args.platform, "needs --standalone (the Python FMUs carry linux64 only)")
    _fmi_version(args)
    for name, path in build_fmus(args.out or DEFAULT_FMU_DIR, option="--out").items():
        print(f"{name}: {path}")
    return EXIT_OK


def _fmi_version(args) -> str:
    """``--fmi`` of ``build`` as "2.0" or "3.0"; FMI 3.0 only with ``--standalone``."""
    from .standalone.fmi3 import parse_fmi_version

    version = parse_fmi_version(args.fmi)
    if version != "2.0" and not args.standalone:
        raise ScenarioError("--fmi", args.fmi, "needs --standalone (the Python FMUs are FMI 2.0)")
    return version


def _build_shaped(kind, args) -> int:
    from .scenario.shapes import ShapeError, build_shaped_fmu, check_standalone_size

    for option in ("channels", "order"):
        if getattr(args, option) is None:
            raise ScenarioError(f"--{option}", "", "required with --controller, --plant or --reference")
    try:
        spec = _shape_spec(kind, args)
        if args.standalone:
            check_standalone_size(spec)  # estimated, before any work
    except ShapeError as exc:
        option, _, name = exc.key.partition(".")
        problem = str(exc).split(": ", 1)[-1]
        raise ScenarioError("--parameter" if option == "parameters" else f"--{option}", name, problem) from None
    if args.standalone:
        from .scenario.shapes import build_standalone_shaped
        from .standalone.build import DEFAULT_OUT
        from .standalone.toolchain import parse_platforms

        fmi_version = _fmi_version(args)
        path = build_standalone_shaped(spec, args.out or DEFAULT_OUT,
                                       platforms=parse_platforms(args.platform, fmi_version=fmi_version),
                                       fmi_version=fmi_version)
    else:
        if args.platform != "linux64":
            raise ScenarioError("--platform", args.platform, "needs --standalone (the Python FMUs carry linux64 only)")
        _fmi_version(args)
        path = build_shaped_fmu(spec, args.out or DEFAULT_FMU_DIR)
    print(f"{spec.model_identifier}: {path}")
    return EXIT_OK


def _shape_spec(kind, args):
    """The :class:`~orchestration.scenario.shapes.ShapeSpec` of ``build`` with a shape:
    ``--regressor``, the design constants of ``--parameter`` and the start values of ``--set``."""
    from .scenario.shapes import ShapeError, ShapeSpec, parse_assignments, typed_starts

    constants = []
    for name, text in parse_assignments(args.parameters, "--parameter"):
        try:
            constants.append((name, float(text)))
        except ValueError:
            raise ShapeError(f"parameters.{name}", f"must be a finite number, got {text!r}") from None
    spec = ShapeSpec(kind, args.channels, args.order, tuple(args.regressor), tuple(constants)).validate()
    sets = parse_assignments(args.sets, "--set")
    repeated = sorted({name for name, _ in sets if [n for n, _ in sets].count(name) > 1})
    if repeated:
        raise ShapeError("set", f"{repeated[0]} is given more than once")
    if sets:
        spec = ShapeSpec(kind, args.channels, args.order, spec.regressor, spec.parameters,
                         typed_starts(spec, sets)).validate()
    return spec


def _wall_time(simulation: float | None = None) -> str:
    """``wall time 3.21 s`` of the whole command so far (figures included), with the
    simulation's own share when given; ends the figures' progress line."""
    from .outputs import progress

    progress.done()
    share = f" (simulation {simulation:.2f} s)" if simulation is not None else ""
    return f"wall time {progress.elapsed():.2f} s{share}"


def _print_metrics(label, metrics):
    """One line per channel, with the units the model descriptions declare (none where none is)."""
    from .outputs import progress

    progress.done()
    for name, m in metrics.get("channels", {}).items():
        e = f" {m['e_unit']}" if m.get("e_unit") else ""
        v = f" {m['v_unit']}" if m.get("v_unit") else ""
        print(f"{label:<28} {name}: RMS e = {m['rms_e']:.4f}{e}, max |e| (last {m['window_s']:g} s) = "
              f"{m['max_abs_e_last']:.4f}{e}, max |v| = {m['max_abs_v']:.1f}{v}")


def _finish_streamed(args, outcome, out) -> int:
    """Print the outcome of a streamed run; its exit code."""
    from .studies.runner import received_signal

    command = args.command
    _print_files(args, outcome.files)
    if outcome.status in ("completed", "terminated"):
        _print_metrics(outcome.label, outcome.metrics)
        if outcome.status == "terminated":  # an FMU ended the simulation, as fmusim ends it
            print(f"{outcome.label}: {outcome.message}")
        print(f"{_wall_time(outcome.wall_time)}; wrote {len(outcome.files)} files to {out}")
        return EXIT_OK
    if outcome.status == "interrupted":
        print(f"adcosim {command}: {outcome.message}", file=sys.stderr)
        return 128 + (received_signal() or 2)
    last = outcome.metrics.get("time")
    kept = f"results up to t = {last:.9g} s kept in {out}" if last is not None else f"no rows recorded (see {out})"
    print(f"adcosim {command}: {outcome.message}; {kept}", file=sys.stderr)
    return EXIT_FAILURE


def _run_out(args):
    """``adcosim run``'s folder: ``--out`` as given, else ``results/run-<scenario>[-<controller>]``."""
    from .scenario.load import scenario_path

    if args.out is not None:
        return args.out
    return Path("results") / ("run-" + Path(scenario_path(args.scenario)).stem
                              + (f"-{args.controller}" if args.controller else ""))


def cmd_run(args) -> int:
    from .studies.commands import run_one
    from .studies.export import figure_formats

    out = _run_out(args)
    if not 1 <= args.output_interval <= 10**9:
        raise ScenarioError("--output-interval", str(args.output_interval), "must be a whole number in [1, 1e9]")
    every = args.checkpoint_every
    if every is not None and not (every > 0 and every < float("inf")):
        raise ScenarioError("--checkpoint-every", repr(every), "must be a finite number of seconds > 0")
    if args.host == "adcosim":
        from .studies.runner import RunSpec, run_streamed

        scenario = args.scenario
        if Path(scenario).suffix == ".toml" or Path(scenario).is_file():
            scenario = str(Path(scenario).resolve())
        spec = RunSpec(scenario=scenario, controller=args.controller, overrides=_simulation_overrides(args),
                       fmu_dir=str(Path(args.fmus).resolve()), standalone=args.standalone,
                       output_interval=args.output_interval,
                       checkpoint_every=every, plot=list(figure_formats(_plot(args))))
        outcome = run_streamed(spec, out, progress=ProgressBar()(spec.scenario if args.controller is None
                                                                  else f"{spec.scenario} / {args.controller}"))
        return _finish_streamed(args, outcome, out)
    if args.output_interval != 1 or every is not None:
        raise ScenarioError("--host", args.host, "--output-interval and --checkpoint-every need --host adcosim")
    run = run_one(args.scenario, controller=args.controller, overrides=_simulation_overrides(args), out_dir=out,
                  fmu_dir=_fmu_source(args), plot=_plot(args), progress=ProgressBar(), host=args.host)
    _print_metrics(run.label, run.result.metrics())
    _print_files(args, run.files)
    print(f"{_wall_time(run.result.wall_time)}; wrote {len(run.files)} files to {out}")
    return EXIT_OK


def cmd_compare(args) -> int:
    from .studies.commands import compare
    from .studies.export import CONTROLLER_LABELS

    from .scenario.load import controllers_for

    controllers = (list(controllers_for(args.scenario)) if args.controllers is None
                   else [c.strip() for c in args.controllers.split(",") if c.strip()])
    unknown = [c for c in controllers if c not in CONTROLLER_LABELS]
    if unknown or not controllers:
        raise ScenarioError("--controllers", "", f"unknown controller(s) {unknown}; allowed: {', '.join(CONTROLLER_LABELS)}")
    runs, _ = compare(args.scenario, out_dir=args.out, controllers=controllers, overrides=_simulation_overrides(args),
                      fmu_dir=_fmu_source(args), plot=_plot(args), progress=ProgressBar(), workers=_workers(args),
                      scheduler=args.scheduler, command=_command(args), study_progress=True)
    _print_study(args, runs)
    return EXIT_OK if runs else EXIT_FAILURE


def _print_study(args, runs) -> None:
    """The summary of a compare or a sweep: metrics per finished run, failures, the study line."""
    for label, run in runs.items():
        _print_metrics(label, run.result.metrics())
        _print_files(args, run.files)
    for label, reason in runs.failures.items():
        print(f"{label:<28} FAILED: {reason}")
    print(f"{runs.study.line()}; {_wall_time()}; wrote {args.out}")


def cmd_sweep(args) -> int:
    from .studies.commands import sweep

    runs, _ = sweep(args.scenario, settings=_simulation_overrides(args), out_dir=args.out, controller=args.controller,
                    grid=args.grid, fmu_dir=_fmu_source(args), plot=_plot(args), progress=ProgressBar(), workers=_workers(args),
                    scheduler=args.scheduler, resume=args.resume, command=_command(args), study_progress=True,
                    diverge_above=10.0 if args.diverge_above is None else args.diverge_above)
    _print_study(args, runs)
    return EXIT_OK


def cmd_reproduce(args) -> int:
    from .studies.commands import reproduce

    report = reproduce(args.out, stop=args.stop, fmu_dir=_fmu_source(args), crosscheck=args.crosscheck, progress=ProgressBar(),
                       plot=_plot(args), workers=args.workers, study_progress=True)
    print(f"report: {report}; {_wall_time()}")
    return EXIT_OK


def describe_fmu(path) -> str:
    """A human-readable description of an FMU: capabilities and a table of variables.

    Raises
    ------
    ScenarioError
        If ``path`` is not an FMU whose model description can be read.
    """
    try:
        md = model_description(path)
    except ScenarioError:
        raise
    except Exception as exc:  # fmpy raises zipfile, KeyError, XML and attribute errors alike
        if isinstance(exc, zipfile.BadZipFile):
            problem = "not an FMU: not a zip file"
        elif isinstance(exc, KeyError) and "modelDescription.xml" in str(exc):
            problem = "not an FMU: no modelDescription.xml in the zip"
        else:
            problem = f"not a valid FMU: {type(exc).__name__}: {exc}"
        raise ScenarioError(str(path), "", f"cannot read the model description: {problem}") from None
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
    deps = feedthrough_of(md)
    for causality in ("input", "output", "parameter"):
        rows = variables(md, causality).values()
        if not rows:
            continue
        lines.append(f"\n{causality}s:")
        for v in rows:
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
            start = "" if v.start is None else f"= {v.start}"
            extra = ""
            if causality == "output":
                extra = f"  [depends on: {', '.join(deps.get(v.name, ())) or 'no inputs'}]"
            lines.append(f"  {v.name:<14} {v.type:<8} {unit:<9} {start:<22} {v.description or ''}{extra}")
    return "\n".join(lines)


def _fmu_path(args) -> Path:
    """``args.fmu``: a path to an .fmu, or a model identifier in ``args.fmus`` (built if missing)."""
    path = Path(args.fmu)
    if not path.is_file():
        candidate = Path(args.fmus) / f"{args.fmu}.fmu"
        if not candidate.is_file():
            from .build import FMU_SCRIPTS, ensure_fmus

            if args.fmu not in FMU_SCRIPTS:
                raise ScenarioError(args.fmu, "", f"no such FMU file, and not a model identifier ({', '.join(FMU_SCRIPTS)})")
            candidate = ensure_fmus(args.fmus)[args.fmu]
        path = candidate
    return path


def cmd_info(args) -> int:
    print(describe_fmu(_fmu_path(args)))
    return EXIT_OK


def cmd_resume(args) -> int:
    from .studies.runner import resume

    from .studies.export import figure_formats

    plot = None  # the formats the run was started with
    if args.plot is False:
        plot = []
    elif args.formats:
        plot = list(figure_formats(tuple(dict.fromkeys(args.formats))))
    outcome = resume(args.dir, progress=ProgressBar()(f"resume {args.dir}"), plot=plot)
    return _finish_streamed(args, outcome, args.dir)


def cmd_scenarios(args) -> int:
    from .scenario.load import list_scenarios, scenario_path
    import tomllib

    for name in list_scenarios():
        with open(scenario_path(name), "rb") as stream:
            description = " ".join(str(tomllib.load(stream).get("description", "")).split())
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
    from .hostenv import main_host_env

    return main_host_env(_fmu_path(args))


def main(argv=None) -> int:
    """Entry point of the ``adcosim`` command; returns the exit code."""
    from .studies.runner import install_signal_handlers, received_signal, restore_signal_handlers

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(_join_negative_values(argv))
    args.argv = argv
    previous = install_signal_handlers()
    from .outputs import progress

    progress.start(enabled=sys.stderr.isatty() and not getattr(args, "quiet", False))
    try:
        with _output_folder(args), _fmu_log_sinks(args), _quiet(args), _scenario_messages(args):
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
    """Report an interrupt in one line; its exit code (128 + the signal). From here to the
    process's end (worker pools shutting down, interpreter finalization) a further SIGINT or
    SIGTERM is ignored: the interrupt is being honoured, and Python's finalization would
    otherwise leave the signal's default action (death by the signal, not this exit code)."""
    import signal

    from .studies.runner import received_signal

    print(f"adcosim {args.command}: interrupted", file=sys.stderr)
    for sig in previous:
        previous[sig] = signal.SIG_IGN
    return 128 + (received_signal() or 2)


_FOLDERS = {"run": ("out", "--out"), "compare": ("out", "--out"), "sweep": ("out", "--out"),
            "montecarlo": ("out", "--out"), "reproduce": ("out", "--out"), "resume": ("dir", "DIR"),
            "export": ("osp", "--osp"), "tune": ("out", "--out")}
"""Per command, the folder it writes into (locked for the whole command) and its option
(``build`` locks its folder itself, as every FMU build does: :func:`orchestration.build.ensure_fmus`)."""


@contextlib.contextmanager
def _output_folder(args):
    """The command's output folder locked for its whole run (one writer per folder), and
    ``--force`` in effect (:mod:`orchestration.outputs.folder`)."""
    from .outputs import folder
    from .studies.export import check_output_dir

    attribute, option = _FOLDERS.get(args.command, (None, None))
    path = None if attribute is None else getattr(args, attribute, None)
    if args.command == "run" and path is None:
        path = _run_out(args)
    if path is None or not str(path).strip():  # refused by the command, before anything is written
        yield
        return
    previous = folder.set_force(getattr(args, "force", False))
    try:
        check_output_dir(path, option)
        with folder.FolderLock(path, option):
            yield
    finally:
        folder.set_force(previous)


class _FmuLogSink:
    """Receives every FMU log message (see :func:`orchestration.cosim.fmi.set_log_sink`): writes it to
    the ``--fmu-log`` file and, with ``--verbose``, to stderr.

    The file is opened at the first message (a refused command writes none) and claimed as
    adcosim's in its folder's record (:func:`orchestration.outputs.folder.claim`): it replaces
    only a log adcosim wrote, or any file under ``--force``.
    """

    HEADER = "time\tinstance\tstatus\tcategory\tmessage\n"

    def __init__(self, path=None, echo=None):
        self.path, self.echo = path, echo
        self.stream = None

    def _file(self):
        if self.stream is None and self.path:
            from .outputs import folder

            folder.claim(self.path)
            try:
                self.stream = os.fdopen(folder.open_file(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666), "w",
                                        encoding="utf-8")
            except OSError as exc:
                raise ScenarioError("--fmu-log", str(self.path), f"cannot be written: {exc.strerror}") from None
            self.stream.write(self.HEADER)
        return self.stream

    def __call__(self, time, instance, status, category, message) -> None:
        when = "" if time is None else repr(time)
        flat = " ".join(message.split())
        stream = self._file()
        if stream is not None:
            stream.write(f"{when}\t{instance}\t{status}\t{category}\t{flat}\n")
            stream.flush()
        if self.echo is not None:
            self.echo.write(f"FMU {instance} t={when or '-'} {status} [{category}]: {flat}\n")

    def close(self, ran: bool) -> None:
        """Close the file; a command that ran (``ran``) with no message still leaves the header."""
        from .outputs import folder

        if ran:
            self._file()
        if self.stream is not None:
            self.stream.close()
            self.stream = None
            folder.record(self.path)


@contextlib.contextmanager
def _fmu_log_sinks(args):
    """The FMU log sink of ``--fmu-log``/``--verbose`` for the command; ``--fmu-log`` is checked
    first (a folder, or a file adcosim did not write without ``--force``: refused)."""
    path, verbose = getattr(args, "fmu_log", None), getattr(args, "verbose", False)
    if not path and not verbose:
        yield
        return
    from .cosim import fmi
    from .outputs import folder

    if path:
        target = Path(path)
        if target.is_dir() or not target.parent.is_dir():
            raise ScenarioError("--fmu-log", str(path), "cannot be written (give a file in an existing folder)")
        folder.check_names(target.parent, [target.name], "--fmu-log")
    sink = _FmuLogSink(path or None, sys.stderr if verbose else None)
    previous = fmi.set_log_sink(sink)
    ran = False
    try:
        yield
        ran = True
    finally:
        fmi.set_log_sink(previous)
        sink.close(ran)


@contextlib.contextmanager
def _scenario_messages(args):
    """Scenario loading's messages (:mod:`orchestration.scenario.wiring`) on stderr, one line each:
    warnings (unconnected inputs) unless ``--quiet``; with ``--verbose`` also what by-name
    connections connected."""
    import logging

    from .scenario.wiring import LOG

    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_PrefixFormatter(f"adcosim {args.command}"))
    level = logging.ERROR if getattr(args, "quiet", False) else \
        logging.INFO if getattr(args, "verbose", False) else logging.WARNING
    old_level, old_propagate = LOG.level, LOG.propagate
    LOG.addHandler(handler)
    LOG.setLevel(level)
    LOG.propagate = False
    try:
        yield
    finally:
        LOG.removeHandler(handler)
        LOG.setLevel(old_level)
        LOG.propagate = old_propagate


class _PrefixFormatter:
    """``adcosim run: warning: <message>`` (``adcosim run: <message>`` below WARNING)."""

    def __init__(self, prefix: str):
        self.prefix = prefix

    def format(self, record) -> str:
        kind = "warning: " if record.levelno >= 30 else ""
        return f"{self.prefix}: {kind}{record.getMessage()}"


@contextlib.contextmanager
def _quiet(args):
    if not getattr(args, "quiet", False):
        yield
        return
    ProgressBar.quiet = True
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        ProgressBar.quiet = False


if __name__ == "__main__":
    sys.exit(main())
