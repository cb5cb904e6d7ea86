"""Monte Carlo robustness studies: draw uncertain parameters, run every controller on each draw.

``adcosim montecarlo SCENARIO --samples N --seed S --vary PARAM=DIST ... [--lhs]
[--controllers adaptive,pd,neural]``, or the same in the scenario file::

    [montecarlo]
    samples = 200
    seed = 1
    lhs = true                                 # Latin-hypercube sampling (default false)
    controllers = ["adaptive", "pd", "neural"]  # default: the scenario's controller
    diverge_above = 10.0                       # rad, |e| bound of a "diverged" case
    [montecarlo.vary]
    "plant.m2" = "uniform(2.5, 3.5)"
    "plant.u1.deadzone.b_r" = "normal(0.5, 0.05)"

Options given on the command line replace the table's (``--vary`` per parameter).

Distributions (:func:`parse_distribution`, parsed by a regular expression, never evaluated):
``uniform(a, b)`` on ``[a, b)``; ``normal(mu, sigma)``; ``lognormal(mu, sigma)``, i.e.
``exp(N(mu, sigma))``. Sampling (:func:`draw`) is done once, in the calling process, from
``numpy.random.default_rng(seed)``: a matrix ``U`` of uniforms, one column per parameter in
the order given, mapped through each distribution's inverse CDF. With ``lhs`` each column is
stratified: sample ``i`` of ``N`` falls in ``[(p_i)/N, (p_i + 1)/N)`` for a random
permutation ``p``. The samples therefore depend only on the seed, the sample count, the
order of the parameters and ``lhs`` — not on the worker count. Every controller runs on the
same samples (``run`` = sample number). A sample outside a parameter's allowed range is a
``failed`` row ("invalid: ..."), not the end of the study.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from statistics import NormalDist
from typing import Sequence

import numpy as np

from ..errors import ScenarioError
from ..scenario.load import CONTROLLERS, scenario_path
from .engine import PlannedCase, Study, run_study, study_fmus

__all__ = ["Distribution", "parse_distribution", "parse_vary", "draw", "read_table", "montecarlo_study",
           "montecarlo", "DISTRIBUTIONS"]

DISTRIBUTIONS = ("uniform(a, b)", "normal(mu, sigma)", "lognormal(mu, sigma)")
_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_DIST = re.compile(rf"^\s*(uniform|normal|lognormal)\s*\(\s*({_NUMBER})\s*,\s*({_NUMBER})\s*\)\s*$")
_STANDARD = NormalDist()


@dataclass(frozen=True)
class Distribution:
    """A parameter distribution: ``kind`` in uniform/normal/lognormal and its two numbers."""

    kind: str
    a: float
    b: float

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Inverse CDF at the probabilities ``u`` in (0, 1)."""
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u
        z = np.array([_STANDARD.inv_cdf(float(p)) for p in np.clip(u, 1e-15, 1 - 1e-15)])
        return self.a + self.b * z if self.kind == "normal" else np.exp(self.a + self.b * z)

    def __str__(self) -> str:
        return f"{self.kind}({self.a!r}, {self.b!r})"


def parse_distribution(text: str, where: str = "--vary", key: str = "") -> Distribution:
    """Parse ``uniform(a,b)``, ``normal(mu,sigma)`` or ``lognormal(mu,sigma)`` (no eval).

    Raises
    ------
    ScenarioError
        Not one of the forms, ``b <= a`` for uniform, ``sigma <= 0``, or non-finite numbers.
    """
    match = _DIST.match(str(text))
    if not match:
        raise ScenarioError(where, key or str(text), f"{text!r} is not a distribution; allowed: "
                            f"{', '.join(DISTRIBUTIONS)} with numbers")
    kind, a, b = match.group(1), float(match.group(2)), float(match.group(3))
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ScenarioError(where, key or str(text), "the numbers must be finite")
    if kind == "uniform" and not b > a:
        raise ScenarioError(where, key or str(text), f"uniform(a, b) needs b > a, got {text!r}")
    if kind != "uniform" and not b > 0:
        raise ScenarioError(where, key or str(text), f"{kind}(mu, sigma) needs sigma > 0, got {text!r}")
    dist = Distribution(kind, a, b)
    with np.errstate(all="ignore"):  # no numpy warning: the refusal says it
        extremes = dist.ppf(np.array([1e-15, 1 - 1e-15]))
    if not np.all(np.isfinite(extremes)):
        raise ScenarioError(where, key or str(text), f"{text.strip()} draws values beyond the double range "
                            f"(about {np.finfo(float).max:.3g} in magnitude): give smaller numbers")
    return dist


def parse_vary(texts: Sequence[str], where: str = "--vary") -> dict[str, Distribution]:
    """``["plant.m2=uniform(2.5,3.5)", ...]`` -> ``{"plant.m2": Distribution}`` (order kept)."""
    out: dict[str, Distribution] = {}
    for text in texts:
        key, sep, dist = str(text).partition("=")
        key = key.strip()
        if not sep or "." not in key or not key:
            raise ScenarioError(where, str(text), "expected PARAM=DIST, e.g. plant.m2=uniform(2.5,3.5)")
        if key in out:
            raise ScenarioError(where, str(text), f"{key} is varied twice: give each parameter once")
        out[key] = parse_distribution(dist, where, key)
    return out


MAX_SAMPLES = 10_000_000
"""Most samples of one study (its ``runs.csv`` holds a row per sample and controller)."""


def draw(vary: dict[str, Distribution], samples: int, seed: int, lhs: bool = False) -> list[dict[str, float]]:
    """The samples: ``samples`` dicts ``{param: value}`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    n, p = samples, len(vary)
    if lhs:
        u = np.empty((n, p))
        for j in range(p):
            u[:, j] = (rng.permutation(n) + rng.random(n)) / n
    else:
        u = rng.random((n, p))
    columns = [dist.ppf(u[:, j]) for j, dist in enumerate(vary.values())]
    return [{key: float(columns[j][i]) for j, key in enumerate(vary)} for i in range(n)]


_TABLE_KEYS = ("samples", "seed", "lhs", "controllers", "vary", "diverge_above")


def read_table(name_or_path) -> dict:
    """The ``[montecarlo]`` table of a scenario file, checked (empty dict if there is none)."""
    path = scenario_path(name_or_path)
    with open(path, "rb") as stream:
        try:
            raw = tomllib.load(stream)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(str(path), "", f"not valid TOML: {exc}") from None
        except RecursionError:
            raise ScenarioError(str(path), "", "not valid TOML: nested too deeply") from None
    table = raw.get("montecarlo", {})
    if not isinstance(table, dict):
        raise ScenarioError(str(path), "montecarlo", "must be a table")
    for key in table:
        if key not in _TABLE_KEYS:
            raise ScenarioError(str(path), f"montecarlo.{key}", f"unknown key; allowed: {', '.join(_TABLE_KEYS)}")
    out = dict(table)
    vary = table.get("vary", {})
    if not isinstance(vary, dict) or not all(isinstance(v, str) for v in vary.values()):
        raise ScenarioError(str(path), "montecarlo.vary", 'must be a table of "PARAM" = "DIST" strings')
    out["vary"] = {k: parse_distribution(v, str(path), f"montecarlo.vary.{k}") for k, v in vary.items()}
    if "controllers" in table:
        cs = table["controllers"]
        if not isinstance(cs, list) or not all(c in CONTROLLERS for c in cs) or not cs:
            raise ScenarioError(str(path), "montecarlo.controllers", f"must be a list of {', '.join(CONTROLLERS)}")
    for key, kind in (("samples", int), ("seed", int), ("lhs", bool), ("diverge_above", (int, float))):
        if key in table and (not isinstance(table[key], kind) or (kind is int and isinstance(table[key], bool))):
            raise ScenarioError(str(path), f"montecarlo.{key}", f"must be {'a whole number' if kind is int else kind}")
    return out


def montecarlo_study(name_or_path, *, samples=None, seed=None, vary: Sequence[str] = (), lhs=None,
                     controllers: Sequence[str] | None = None, overrides: Sequence[str] = ()):
    """The :class:`orchestration.studies.engine.Study` of a Monte Carlo run (no FMU runs yet).

    Returns
    -------
    (Study, dict)
        The study and its settings (``samples``, ``seed``, ``lhs``, ``vary``, ``controllers``,
        ``diverge_above``).
    """

    table = read_table(name_or_path)
    distributions = dict(table.get("vary", {}))
    distributions.update(parse_vary(vary))
    if not distributions:
        raise ScenarioError("--vary", "", "nothing to vary: give --vary PARAM=DIST or a [montecarlo.vary] table")
    samples = table.get("samples") if samples is None else samples
    if samples is None or isinstance(samples, bool) or not isinstance(samples, (int, float)) \
            or not 1 <= samples <= MAX_SAMPLES or int(samples) != samples:
        raise ScenarioError("--samples", str(samples), f"must be a whole number in [1, {MAX_SAMPLES}]")
    samples = int(samples)
    seed = table.get("seed", 0) if seed is None else seed
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ScenarioError("--seed", str(seed), "must be a whole number >= 0")
    lhs = bool(table.get("lhs", False)) if lhs is None else bool(lhs)
    controllers = list(table.get("controllers", [])) if controllers is None else list(controllers)
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise ScenarioError("--controllers", ",".join(unknown), f"unknown; allowed: {', '.join(CONTROLLERS)}")
    draws = draw(distributions, samples, int(seed), lhs)
    plan = [PlannedCase(i, c, tuple((k, repr(v)) for k, v in values.items()))
            for i, values in enumerate(draws) for c in (controllers or [None])]
    settings = {"samples": samples, "seed": int(seed), "lhs": lhs,
                "vary": {k: str(d) for k, d in distributions.items()}, "controllers": controllers,
                "diverge_above": float(table.get("diverge_above", 10.0))}
    study = Study(str(name_or_path), tuple(overrides), plan, tuple(distributions), kind="montecarlo",
                  strict=False, definition=settings)
    return study, settings


def montecarlo(name_or_path="paper", *, out_dir, samples=None, seed=None, vary: Sequence[str] = (), lhs=None,
               controllers: Sequence[str] | None = None, overrides: Sequence[str] = (), fmu_dir="build/fmus",
               workers: int | None = 1, scheduler: str | None = None, resume=False, keep_traces=False,
               plot=True, command: Sequence[str] | None = None, progress=False, diverge_above=None):
    """Run a Monte Carlo study and write its table, summary and figures (:mod:`orchestration.studies.engine`).

    Returns
    -------
    orchestration.studies.engine.StudyOutcome
    """

    study, settings = montecarlo_study(name_or_path, samples=samples, seed=seed, vary=vary, lhs=lhs,
                                       controllers=controllers, overrides=overrides)
    bound = settings["diverge_above"] if diverge_above is None else float(diverge_above)
    return run_study(study, out_dir=out_dir, fmus=study_fmus(study, fmu_dir), workers=workers, scheduler=scheduler,
                     resume=resume, keep_traces=keep_traces, plot=plot, command=command, progress=progress,
                     diverge_above=bound)


def summary_lines(outcome) -> list[str]:
    """What ``adcosim montecarlo`` prints per controller: its cases' counts and the median and
    95th percentile of max |e| (last window) of its first channel."""
    lines = []
    for controller, s in outcome.summary.items():
        column = next((k for k in s["metrics"] if k.endswith(".max_abs_e_last")), None)
        e = s["metrics"].get(column, {})
        unit = f" {e['unit']}" if e.get("unit") else ""
        median = (f", median max|e| of {column.rpartition('.')[0]} = {e['median']:.4f}{unit}, "
                  f"p95 = {e['p95']:.4f}{unit}") if e else ""
        lines.append(f"{controller or 'scenario':<10} {s['ok']}/{s['cases']} ok, {s['failed']} failed, "
                     f"{s['diverged']} diverged{median}")
    return lines
