"""The class's assumption on the delays, checked on the run's grid: dτ_k/dt ≤ τ̄ < 1.

The paper's class (docs/MODEL.md §8) delays block x_k by τ_k(t) with dτ_k/dt ≤ τ̄ < 1, and
controller A's robustifying term divides by 1 − τ̄ (``tau_bar``). A delay that grows faster
than the controller assumes voids its guarantee, and one that grows at rate 1 or more delivers
values out of order. So, at load time, every delay of the class in the loop is sampled on the
run's grid t_k = start + k·H and its rate (τ(t_(k+1)) − τ(t_k))/H compared with τ̄ of the loop's
adaptive controller (with no such controller: with 1):

- the delays of a plant of the class: a shaped plant's ``tau{k}`` expressions, the arm's
  internal τ₁, τ₂ (``delay_source = "internal"``);
- ``delay`` elements on connections into a plant's delayed-state inputs (``…_del``: the class's
  delays applied outside the plant). Delays elsewhere in a loop (e.g. on the commands) are not
  the class's τ_k and are not checked.

A violation is one line naming the parameter (or the connection), the expression, the time
and the rate. The rates of a grid are cached (a study loads its scenario once per case).
"""

from __future__ import annotations

import math
import re
from functools import lru_cache
from typing import Callable, Sequence

import numpy as np

from fmu_src.delay import within_bound
from fmu_src.expressions import Expression, ExpressionError
from fmu_src.models import CATALOG, parameters_of, shaped_identifier

from ..cosim.model_description import core_parameters

__all__ = ["RATE_SLACK", "delay_rates", "check_delay_rates"]

RATE_SLACK = 1e-9
"""Relative slack of the rate comparison: a difference quotient carries round-off of about
eps·τ/H (2e-13 at H = 1 ms), not a faster delay."""


def delay_rates(tau: Callable[[float], float], start: float, step: float, n_steps: int) -> tuple[float, float]:
    """``(largest rate, time)`` of ``tau`` on the grid ``start + k·step``, k = 0..n_steps: the
    largest difference quotient and the start of the step where it occurs [s]."""
    grid = start + np.arange(n_steps + 1) * step
    return _largest_rate(np.fromiter(map(tau, grid.tolist()), float, len(grid)), grid, step)


def _largest_rate(values: np.ndarray, grid: np.ndarray, step: float) -> tuple[float, float]:
    if len(values) < 2:
        return 0.0, float(grid[0])
    rates = np.diff(values) / step
    k = int(np.argmax(rates))
    return float(rates[k]), float(grid[k])


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _constants_of(text: str, values: dict) -> tuple:
    """The design constants (Real parameters of ``values``) the expression ``text`` names, as
    sorted (name, value) pairs: the part of the component's parameters its delay depends on."""
    return tuple(sorted((n, float(values[n])) for n in set(_NAME.findall(text))
                        if n != "t" and isinstance(values.get(n), float)))


@lru_cache(maxsize=256)
def _expression_profile(text: str, constants: tuple, start: float, step: float,
                        n_steps: int) -> tuple[float, float, float, float]:
    """``(largest rate, its time, largest value, its time)`` of the delay ``text`` on the grid;
    NaNs when it cannot be evaluated there (the plant refuses it when it initializes)."""
    try:
        expression = Expression(text, ("t",), constants=dict(constants))
        grid = start + np.arange(n_steps + 1) * step
        values = np.fromiter((expression.at((float(t),)) for t in grid), float, len(grid))
    except (ExpressionError, ArithmeticError, ValueError):
        return math.nan, start, math.nan, start
    rate, time = _largest_rate(values, grid, step)
    k = int(np.argmax(values))
    return rate, time, float(values[k]), float(grid[k])


def _expression_rates(text: str, start: float, step: float, n_steps: int, values=None) -> tuple[float, float]:
    return _expression_profile(text, _constants_of(text, values or {}), start, step, n_steps)[:2]


@lru_cache(maxsize=256)
def _profile_rates(profile, start: float, step: float, n_steps: int) -> tuple[float, float]:
    """:func:`delay_rates` of a :class:`fmu_src.delay.DelayProfile` (a frozen dataclass: the key
    is τ's own parameters, so a study varying the plant's other parameters samples it once)."""
    return delay_rates(profile, start, step, n_steps)


def _kind(identifier: str) -> str | None:
    """What the delay check needs of a model (from the catalog): ``"adaptive"`` (controller A,
    the catalog's or shaped), ``"arm"`` (the catalog's plant), ``"shaped plant"``, else None."""
    model, shaped = CATALOG.get(identifier), shaped_identifier(identifier)
    if (model is not None and model.controller == "adaptive") or (shaped is not None and shaped[0] == "adaptive"):
        return "adaptive"
    if model is not None and model.family == "plant":
        return "arm"
    return "shaped plant" if shaped is not None and shaped[0] == "plant" else None


def _tau_bar(components) -> tuple[float, str] | None:
    """``(τ̄, where)`` of the loop's adaptive controller (``tau_bar``), None without one."""
    for c in components:
        values = core_parameters(c)
        if "tau_bar" in values and _kind(c.model_identifier) == "adaptive":
            return float(values["tau_bar"]), f"component[{c.name}].parameters.tau_bar"
    return None


def _class_delays(components, connections, grid) -> list[tuple[str, str, tuple[float, float]]]:
    """``(key, expression text, (rate, time))`` of every delay of the class in the loop."""
    found = []
    for c in components:
        values = core_parameters(c)
        if _kind(c.model_identifier) == "shaped plant" and values.get("delay_source") != "external":
            k = 1
            while f"tau{k}_max" in values:
                text = values.get(f"tau{k}")
                if isinstance(text, str):
                    found.append((f"component[{c.name}].parameters.tau{k}", text,
                                  _expression_rates(text, *grid, values)))
                k += 1
        elif _kind(c.model_identifier) == "arm" and values.get("delay_source", "internal") == "internal":
            plant = parameters_of(c.model_identifier, values)
            for k in (1, 2):
                text = ", ".join(f"{n} = {v:g}" for n, v in sorted(values.items())
                                 if n.startswith(f"tau{k}_") and isinstance(v, float))
                found.append((f"component[{c.name}].parameters.tau{k}_b", text,
                              _profile_rates(getattr(plant, f"tau{k}"), *grid)))
    for j, conn in enumerate(connections, start=1):
        if not conn.target.endswith("_del"):
            continue
        for e, element in zip(conn.elements, conn.build_elements(grid[0], grid[1])):
            if e.type == "delay":
                text = e.parameter_dict.get("tau")
                rates = _expression_rates(text, *grid) if isinstance(text, str) else (0.0, grid[0])
                found.append((f"connection {conn.source} -> {conn.target} (delay tau)", str(text), rates))
    return found


def check_delay_rates(components: Sequence, connections: Sequence, start: float, step: float, n_steps: int,
                      error: Callable[[str, str], Exception]) -> None:
    """Raise ``error(key, problem)`` for the first delay of the class whose rate on the grid
    exceeds τ̄ of the loop's adaptive controller (or reaches 1 without one)."""
    grid = (float(start), float(step), int(n_steps))
    inputs = _inputs_key(components, connections, grid)
    if inputs is not None and inputs in _PASSED:
        return
    _check_delay_bounds(components, grid, error)
    bound = _tau_bar(components)
    for key, text, (rate, time) in _class_delays(components, connections, grid):
        if bound is not None and rate > bound[0] * (1 + RATE_SLACK):
            raise error(key, f"{text!r} grows at dτ/dt = {rate:.6g} at t = {time:.6g} s on the run's grid, above "
                        f"tau_bar = {bound[0]:g} ({bound[1]}): the class needs dτ_k/dt ≤ τ̄ < 1")
        if rate >= 1.0:
            raise error(key, f"{text!r} grows at dτ/dt = {rate:.6g} at t = {time:.6g} s on the run's grid: "
                        "the class needs dτ_k/dt ≤ τ̄ < 1")
    if inputs is not None:
        if len(_PASSED) >= 4096:
            _PASSED.clear()
        _PASSED.add(inputs)


_PASSED: set = set()
"""The inputs (:func:`_inputs_key`) of the loops whose check passed: a study's cases that vary
other parameters than the delays' are checked once."""


def _inputs_key(components: Sequence, connections: Sequence, grid: tuple):
    """Everything the checks read, hashable; None where a value is not.

    Per component its model identifier (what kind of delay it has) and the parameters a delay
    can depend on: ``delay_source``, every ``tau…`` (the arm's ``tau{k}_a`` …, a shaped plant's
    ``tau{k}`` expressions and bounds, the controller's ``tau_bar``) and the constants those
    expressions name; the connections (their delay elements) and the grid as they are."""
    parts = []
    for c in components:
        values = core_parameters(c)
        names = {n for n in values if n.startswith("tau") or n == "delay_source"}
        names |= {m for n in tuple(names) if isinstance(values[n], str) for m in _NAME.findall(values[n])}
        parts.append((c.model_identifier, tuple(sorted((n, values[n]) for n in names if n in values))))
    key = (grid, tuple(parts), tuple(connections))
    try:
        hash(key)
    except TypeError:
        return None
    return key


def _check_delay_bounds(components: Sequence, grid: tuple, error: Callable[[str, str], Exception]) -> None:
    """Raise ``error(key, problem)`` for a delay ``tau{k}`` of a plant of the class that exceeds
    its bound ``tau{k}_max`` somewhere on the run's grid (up to the plant's few ulps of slack),
    naming both values: the plant would refuse it only when the run gets there."""
    for c in components:
        values = core_parameters(c)
        if not c.model_identifier.startswith("DelayedPlant_m") or values.get("delay_source") == "external":
            continue
        k = 1
        while f"tau{k}_max" in values:
            text, high = values.get(f"tau{k}"), values[f"tau{k}_max"]
            if isinstance(text, str) and isinstance(high, float):
                peak, when = _expression_profile(text, _constants_of(text, values), *grid)[2:]
                if not within_bound(peak, high) and peak > high:
                    raise error(f"component[{c.name}].parameters.tau{k}_max",
                                f"{high!r} is below the largest delay tau{k} = {text!r} on the run's grid: "
                                f"{peak!r} at t = {when:.6g} s; allowed tau{k}_max >= {peak!r}")
            k += 1
