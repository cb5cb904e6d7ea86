"""What a failed run tells its user: a failure worded as its cause (an FMU's error, a
non-finite value, a divergence) and, for a diverging loop, advice where the cause is known (a
Jacobi master's delay through an FMU on the torque's path, a shaped PD controller's gains that
fail Routh's test, the overrides given). The facts about models come from the catalog
(:mod:`fmu_src.models`)."""

from __future__ import annotations

import math
import re
from types import SimpleNamespace
from typing import Sequence

from fmu_src.general import GeneralPDParams, Shape, is_hurwitz, pd_polynomial
from fmu_src.models import CATALOG, family_of, shaped_identifier

from ..errors import DivergenceError, SimulationError

__all__ = ["describe_failure"]


_DIVERGED = re.compile(r"non-finite|overflow|\binf\b|\bnan\b|out of range", re.IGNORECASE)


def _describe_failure(exc: SimulationError, cosim, scenario, spec) -> tuple[str, str]:
    """``(status, one-line message)`` of a failed run."""
    detail = " ".join(str(exc.detail).split())
    frame = dict(zip(cosim.columns, cosim._frame.tolist())) if hasattr(cosim, "columns") else {}
    variable, value = getattr(exc, "variable", ""), getattr(exc, "value", None)
    named = re.search(r"variable (\w+)", detail)
    if not variable and named:
        variable = f"{exc.instance}.{named.group(1)}"
        value = frame.get(variable)
    bad = [(name, v) for name, v in frame.items() if not math.isfinite(v)]
    diverged = isinstance(exc, DivergenceError) or bool(bad) or bool(_DIVERGED.search(detail))
    if diverged and not variable:
        if bad:
            variable, value = bad[0]
        elif frame:
            variable, value = max(frame.items(), key=lambda item: abs(item[1]))
    when = "before initialization" if exc.time is None else f"at t = {exc.time:.9g} s"
    what = f"{variable} = {value:.6g}" if variable and value is not None else variable
    if diverged:
        if isinstance(exc, DivergenceError):
            text = f"diverged {when}: {what} (not finite)"
        else:
            cause = detail.split("; FMU log:")[-1].split(" | ")[0].strip()
            text = f"diverged {when} in {exc.instance} ({exc.function})" + (f": {what}" if what else "")
            if cause:
                text += f" ({cause[:200]})"
        hint = _hint(scenario, spec)
        return "diverged", text + (f"; hint: {hint}" if hint else "")
    return "failed", " ".join(str(exc).split())


def describe_failure(exc: SimulationError, cosim, scenario, overrides: Sequence[str] = ()) -> tuple[str, str]:
    """``("diverged" | "failed", one-line reason)`` of a co-simulation that raised ``exc``,
    worded as ``adcosim run`` words it (the studies' rows use it: :mod:`orchestration.studies.parallel`).

    ``overrides``: the ``--set`` values of the run (named in the hint of a diverging loop).
    """
    return _describe_failure(exc, cosim, scenario, SimpleNamespace(overrides=list(overrides)))


def _hint(scenario, spec) -> str:
    """Advice for a diverging loop, where the cause is known."""
    sim = scenario.simulation
    names = {c.name: c.model_identifier for c in scenario.components}
    controller = next((c.name for c in scenario.components if family_of(c.model_identifier) == "controller"
                       or (family_of(c.model_identifier) is None and "Controller" in c.model_identifier)), None)
    plant = next((c.name for c in scenario.components  # the arm, the catalog's plant
                  if c.model_identifier in CATALOG and family_of(c.model_identifier) == "plant"), None)
    fed_by_controller = {c.target.partition(".")[0] for c in scenario.connections
                         if c.source.partition(".")[0] == controller}
    feeding_plant = {c.source.partition(".")[0] for c in scenario.connections
                     if c.target.partition(".")[0] == plant}
    between = sorted((fed_by_controller & feeding_plant) - {controller, plant})
    if sim.master == "jacobi" and between:
        extra = ", ".join(f"{b} ({names[b]})" for b in between)
        return (f"a Jacobi master delays the torque by one step per FMU on its path ({extra}); "
                f"try a smaller step (e.g. --step {sim.step / 2:g}) or --master gauss-seidel")
    unstable = _unstable_pd(scenario)
    if unstable:
        return unstable
    sets = [o for o in spec.overrides if not o.startswith("simulation.")]
    if sets:
        return f"the loop is unstable with {' '.join(sets)}: try milder values or a smaller --step"
    return (f"if it diverges with a smaller step too (e.g. --step {sim.step / 2:g}), the step is not the cause: "
            "the loop itself is unstable (gains, bounds, the plant's parameters)")


def _unstable_pd(scenario) -> str:
    """The hint for a shaped PD controller whose gains fail Routh's test on some channel, or ""."""
    for c in scenario.components:
        shaped = shaped_identifier(c.model_identifier)
        if shaped is None or shaped[0] != "pd" or shaped[3] is not None:
            continue
        m, n = shaped[1], shaped[2]
        try:
            params = GeneralPDParams.from_flat(Shape(m, n), {k: v for k, v in c.parameters if k.startswith("Kp")})
        except (KeyError, TypeError, ValueError):
            return ""
        for i, row in enumerate(params.gains, start=1):
            if not is_hurwitz(pd_polynomial(row)):
                names = ", ".join(f"Kp{i}_{k}" for k in range(n))
                return (f"the PD gains of channel {i} ({names} = {', '.join(f'{g:g}' for g in row)}) fail Routh's "
                        f"test: p^{n} + Kp{i}_{n - 1} p^{n - 1} + ... + Kp{i}_0 is not Hurwitz, so the loop is "
                        "unstable at any step; choose Hurwitz gains (the defaults are)")
    return ""
