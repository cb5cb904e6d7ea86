"""What a tuning searches, checked before anything runs: ``adcosim tune``'s options as a :class:`TuneSpec`.

Every mistake is a :class:`~orchestration.errors.ScenarioError` naming the option (exit 2), found
before a case runs or a file is written: a ``--param`` that is not ``INSTANCE.NAME=LOW:HIGH[:log]``,
an unknown component or parameter, a String (expression) or Boolean parameter, an inverted or
empty range, a log range that does not stay above 0, a whole-number parameter with a fractional
bound, a bound the model refuses (each bound is loaded as the scenario with that value); an
unknown ``--objective`` metric; a ``--constraint`` that is not ``METRIC<=VALUE``; a sampler that
cannot do what was asked (CMA-ES: one objective, no constraints, two parameters or more).
Parsing is by regular expressions: nothing the user typed is evaluated.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Sequence

from ..cosim.model_description import INTEGER_RANGES, model_description, start_values, variables
from ..errors import ScenarioError
from ..scenario.load import Scenario, load_scenario
from ..scenario.schema import Override
from .montecarlo import _NUMBER, draw, parse_vary
from .parallel import METRIC_NAMES

__all__ = ["Param", "Constraint", "TuneSpec", "parse_param", "parse_constraint", "check_metric", "tune_spec",
           "METRICS", "AGGREGATES", "SAMPLERS", "MAX_TRIALS"]

METRICS = METRIC_NAMES
"""The metrics a tuning minimises or bounds: per channel in ``metrics.json``, taken at the worst channel."""
AGGREGATES = ("worst", "mean", "p90")
"""How a robust trial's K samples make one value: the largest, the mean, the 90th percentile."""
SAMPLERS = ("tpe", "cmaes", "nsga2", "random")
"""Optuna's samplers by ``--sampler`` name (default: tpe for one objective, nsga2 for two)."""
MAX_TRIALS = 1_000_000

_PARAM = re.compile(rf"^\s*([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+)\s*=\s*({_NUMBER})\s*:\s*({_NUMBER})\s*(?::\s*(\w+)\s*)?$")
_CONSTRAINT = re.compile(rf"^\s*([A-Za-z_]\w*)\s*<=\s*({_NUMBER})\s*$")
_FLOATS = ("Real", "Float64", "Float32")


@dataclass(frozen=True)
class Param:
    """One searched parameter: ``key`` as in ``--set``, its range ``[low, high]``, log scale, whole numbers."""

    key: str
    low: float
    high: float
    log: bool = False
    integer: bool = False

    def distribution(self):
        """The Optuna distribution of the parameter."""
        from optuna.distributions import FloatDistribution, IntDistribution

        if self.integer:
            return IntDistribution(int(self.low), int(self.high), log=self.log)
        return FloatDistribution(float(self.low), float(self.high), log=self.log)

    def text(self, value) -> str:
        """The value as an override writes it (``repr``: exact)."""
        return repr(int(value)) if self.integer else repr(float(value))

    def contains(self, value) -> bool:
        return value is not None and not isinstance(value, (str, bool)) and self.low <= value <= self.high


@dataclass(frozen=True)
class Constraint:
    """``METRIC<=VALUE``: the trial's (aggregated, worst-channel) metric must not exceed ``bound``."""

    metric: str
    bound: float

    @property
    def name(self) -> str:
        return f"{self.metric}<={self.bound!r}"


@dataclass
class TuneSpec:
    """A checked tuning: what is searched, what is minimised, on which plants, by which sampler."""

    scenario: str
    fixed: tuple[str, ...]
    params: tuple[Param, ...]
    objectives: tuple[str, ...]
    constraints: tuple[Constraint, ...] = ()
    samples: tuple[tuple[tuple[str, str], ...], ...] = ((),)
    """Per Monte Carlo plant, its overrides ``(key, value text)``; ``((),)``: the nominal plant only."""
    aggregate: str = "worst"
    sampler: str = "tpe"
    seed: int = 0
    trials: int = 50
    diverge_above: float = 10.0
    vary: dict[str, str] = field(default_factory=dict)
    start: dict[str, float | int | None] = field(default_factory=dict)
    """The scenario's own value of each parameter (None where it is not known: an element's)."""
    base: Scenario | None = None
    fmus: dict = field(default_factory=dict)
    """Model identifier -> ``.fmu`` path: the FMUs every case loads its scenario with."""

    @property
    def robust(self) -> bool:
        return bool(self.vary)

    def definition(self) -> dict:
        """The facts that make a tuning the same tuning (``tune.json``; ``--resume`` compares them)."""
        return {"kind": "tune", "scenario": str(self.scenario), "fixed": [str(s) for s in self.fixed],
                "params": [{"key": p.key, "low": p.low, "high": p.high, "log": p.log, "integer": p.integer}
                           for p in self.params],
                "objectives": list(self.objectives), "constraints": [c.name for c in self.constraints],
                "vary": dict(self.vary), "samples": len(self.samples) if self.robust else 0,
                "aggregate": self.aggregate, "sampler": self.sampler, "seed": self.seed,
                "diverge_above": self.diverge_above, "trials": self.trials}


def parse_param(text: str) -> tuple[str, float, float, bool]:
    """``controller.lambda1=1:20[:log]`` -> ``(key, low, high, log)``; checks the range.

    Raises
    ------
    ScenarioError
        Not of that form, a non-finite bound, ``LOW >= HIGH``, a log range with ``LOW <= 0``.
    """
    match = _PARAM.match(str(text))
    if not match or (match.group(4) or "log") != "log":
        raise ScenarioError("--param", str(text), "expected INSTANCE.NAME=LOW:HIGH or INSTANCE.NAME=LOW:HIGH:log "
                            "with numbers, e.g. controller.lambda1=1:20")
    key, low, high, log = match.group(1), float(match.group(2)), float(match.group(3)), bool(match.group(4))
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ScenarioError("--param", key, "the bounds must be finite numbers")
    if not low < high:
        raise ScenarioError("--param", key, f"empty or inverted range {low!r}:{high!r}: needs LOW < HIGH")
    if log and not low > 0:
        raise ScenarioError("--param", key, f"a log range needs LOW > 0, got {low!r}")
    if key.partition(".")[0] == "simulation":
        raise ScenarioError("--param", key, "tunes a component's parameter (INSTANCE.NAME), not the simulation grid")
    return key, low, high, log


def check_metric(name: str, option: str) -> str:
    """``name`` if it is one of :data:`METRICS`, else a usage error naming ``option``."""
    if name not in METRICS:
        raise ScenarioError(option, str(name), f"unknown metric; allowed: {', '.join(METRICS)}")
    return name


def parse_constraint(text: str) -> Constraint:
    """``chattering<=5000`` -> :class:`Constraint` (the metric checked)."""
    match = _CONSTRAINT.match(str(text))
    if not match:
        raise ScenarioError("--constraint", str(text), f"expected METRIC<=VALUE, e.g. max_abs_v<=2000; metrics: "
                            f"{', '.join(METRICS)}")
    bound = float(match.group(2))
    if not math.isfinite(bound):
        raise ScenarioError("--constraint", str(text), "the bound must be a finite number")
    return Constraint(check_metric(match.group(1), "--constraint"), bound)


def _component(base: Scenario, key: str):
    instance = key.partition(".")[0]
    for comp in base.components:
        if comp.name == instance:
            return comp
    names = ", ".join(c.name for c in base.components)
    raise ScenarioError("--param", key, f"unknown component {instance!r}; components: {names}")


def _typed(base: Scenario, key: str, low: float, high: float, log: bool) -> tuple[Param, object]:
    """The :class:`Param` of ``key`` with its FMI type (Real or Integer), and its start value."""
    comp = _component(base, key)
    name = key.partition(".")[2]
    if "." in name:  # a connection element's parameter (plant.u1.deadzone.b_r): a real number
        target, _, kind = name.rpartition(".")[0].rpartition(".")
        found = [f"{c.target} ({', '.join(e.type for e in c.elements)})" for c in base.connections if c.elements]
        if not any(c.target == f"{comp.name}.{target}" and any(e.type == kind for e in c.elements)
                   for c in base.connections):
            raise ScenarioError("--param", key, f"no {kind!r} element on a connection into {comp.name}.{target}; "
                                f"connections with elements: {', '.join(found) or 'none'}")
        return Param(key, low, high, log), None
    declared = variables(model_description(comp.path), "parameter")
    current = comp.parameter_dict.get(name, start_values(model_description(comp.path)).get(name))
    var = declared.get(name)
    if isinstance(current, str) or (var is not None and var.type == "String"):
        raise ScenarioError("--param", key, "is a String parameter (an expression): it has no range to search; "
                            "tune a number it uses instead")
    if var is None:
        numbers = [n for n, v in declared.items() if v.type in _FLOATS or v.type in INTEGER_RANGES]
        raise ScenarioError("--param", key, f"unknown parameter of {comp.model_identifier}; numeric parameters: "
                            f"{', '.join(numbers)}")
    if var.type in INTEGER_RANGES:
        if not (float(low).is_integer() and float(high).is_integer()):
            raise ScenarioError("--param", key, f"is an {var.type} parameter: LOW and HIGH must be whole numbers")
        return Param(key, int(low), int(high), log, integer=True), current
    if var.type not in _FLOATS:
        raise ScenarioError("--param", key, f"is a {var.type} parameter: only Real and Integer parameters are tuned")
    return Param(key, low, high, log), current


def _check_bounds(spec: TuneSpec, fmus) -> None:
    """Each bound of each parameter, alone, must give a scenario that loads (the model's own range checks)."""
    for param in spec.params:
        for value in (param.low, param.high):
            load_scenario(spec.scenario, overrides=[*spec.fixed, Override(f"{param.key}={param.text(value)}", "--param")],
                          fmus=fmus)


def _sampler_name(sampler: str | None, objectives, constraints, params) -> str:
    name = sampler or ("nsga2" if len(objectives) > 1 else "tpe")
    if name not in SAMPLERS:
        raise ScenarioError("--sampler", str(name), f"unknown; allowed: {', '.join(SAMPLERS)}")
    if name == "cmaes" and (len(objectives) > 1 or constraints or len(params) < 2):
        raise ScenarioError("--sampler", "cmaes", "CMA-ES takes one --objective, no --constraint and at least two "
                            "--param (use tpe or nsga2 otherwise)")
    return name


def _counts(trials, seed, samples, vary) -> tuple[int, int, int]:
    if isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= MAX_TRIALS:
        raise ScenarioError("--trials", str(trials), f"must be a whole number in [1, {MAX_TRIALS}]")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError("--seed", str(seed), "must be a whole number >= 0")
    if vary and samples is None:
        raise ScenarioError("--samples", "", "--vary needs --samples K (the Monte Carlo plants of every trial)")
    if samples is not None and not vary:
        raise ScenarioError("--samples", str(samples), "needs --vary PARAM=DIST (what differs between the plants)")
    if samples is not None and not 1 <= samples <= 100_000:
        raise ScenarioError("--samples", str(samples), "must be a whole number in [1, 100000]")
    return trials, seed, samples or 0


def tune_spec(name_or_path, *, params: Sequence[str], objectives: Sequence[str], constraints: Sequence[str] = (),
              vary: Sequence[str] = (), samples: int | None = None, aggregate: str = "worst",
              sampler: str | None = None, seed: int = 0, trials: int = 50, overrides: Sequence[str] = (),
              fmus=None, diverge_above: float = 10.0) -> TuneSpec:
    """Check every option of a tuning and load its scenario (see the module docstring); run nothing.

    ``fmus``: model identifier -> ``.fmu`` path (the FMUs the cases run). The Monte Carlo plants
    (``vary``, ``samples``) are drawn here from ``seed`` (:func:`orchestration.studies.montecarlo.draw`).
    """
    if not params:
        raise ScenarioError("--param", "", "nothing to tune: give --param INSTANCE.NAME=LOW:HIGH")
    if not objectives or len(objectives) > 2 or len(set(objectives)) != len(objectives):
        raise ScenarioError("--objective", ",".join(objectives), "give one --objective, or two different ones "
                            f"(a Pareto front); metrics: {', '.join(METRICS)}")
    objectives = tuple(check_metric(m, "--objective") for m in objectives)
    bounds = [parse_constraint(c) for c in constraints]
    if aggregate not in AGGREGATES:
        raise ScenarioError("--aggregate", str(aggregate), f"allowed: {', '.join(AGGREGATES)}")
    parsed = [parse_param(p) for p in params]
    keys = [p[0] for p in parsed]
    if len(set(keys)) != len(keys):
        raise ScenarioError("--param", next(k for k in keys if keys.count(k) > 1), "is given twice")
    trials, seed, samples = _counts(trials, seed, samples, vary)
    name = _sampler_name(sampler, objectives, bounds, parsed)
    distributions = parse_vary(vary)
    clash = [k for k in distributions if k in keys]
    if clash:
        raise ScenarioError("--vary", clash[0], "is also a --param: a parameter is either searched or uncertain")
    base = load_scenario(name_or_path, overrides=list(overrides), fmus=fmus)
    typed = [_typed(base, *p) for p in parsed]
    plants = draw(distributions, samples, seed) if distributions else [{}]
    spec = TuneSpec(str(name_or_path), tuple(overrides), tuple(t[0] for t in typed), objectives, tuple(bounds),
                    tuple(tuple((k, repr(v)) for k, v in plant.items()) for plant in plants), aggregate, name, seed,
                    trials, float(diverge_above), {k: str(d) for k, d in distributions.items()},
                    {t[0].key: t[1] for t in typed}, base, fmus)
    _check_bounds(spec, fmus)
    return spec
