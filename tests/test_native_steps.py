"""The step runner in C (``orchestration/cosim/native/steps.c``) against the master loop's Python body:
the same schedule on the same FMUs gives the same rows bit for bit, the same errors, the same
stops. The Python body is the reference: a plan of ``None`` makes ``advance`` run it."""

import dataclasses

import numpy as np
import pytest

from orchestration.errors import ElementError, SimulationError
from orchestration.cosim.execution import build_cosimulation
from orchestration.cosim.native_steps import library, unavailable_reason
from orchestration.scenario.load import load_scenario

pytestmark = [pytest.mark.fmu,
              pytest.mark.skipif(library() is None, reason=f"no step runner: {unavailable_reason()}")]


@pytest.fixture(scope="module")
def fmus(built_fmus):
    return built_fmus


def _sim(fmus, name, overrides=(), python=False, **kwargs):
    sim = build_cosimulation(load_scenario(name, list(overrides), fmus=fmus), **kwargs)
    sim.initialize()
    assert sim._native is not None
    if python:
        sim._native = None  # the Python body
    return sim


def _both(fmus, name, overrides=(), **kwargs):
    out = []
    for python in (False, True):
        with _sim(fmus, name, overrides, python=python, **kwargs) as sim:
            out.append(sim.run())
    return out


@pytest.mark.parametrize("name, overrides", [
    ("paper", ["simulation.stop=1.0"]),
    ("paper", ["simulation.stop=1.0", "simulation.master=jacobi"]),
    ("paper-external-delay", ["simulation.stop=1.0"]),
    ("paper-deadzone-fmu", ["simulation.stop=1.0"]),
    ("three-axes", ["simulation.stop=0.5", "simulation.master=jacobi"]),
])
def test_the_runner_gives_the_python_body_rows_bit_for_bit(fmus, name, overrides):
    native, python = _both(fmus, name, overrides)
    assert native.values.shape == python.values.shape and native.values.shape[0] > 400
    assert native.values.tobytes() == python.values.tobytes()
    assert native.time.tobytes() == python.time.tobytes()


def test_every_nth_row_and_a_full_buffer_flushed_mid_run(fmus):
    rows = {}
    for python in (False, True):
        sim = build_cosimulation(load_scenario("paper", ["simulation.stop=0.7"], fmus=fmus), output_interval=3)
        chunks = []
        sim.stream_to(lambda t, v: chunks.append((t.copy(), v.copy())), chunk_rows=17)
        sim.initialize()
        if python:
            sim._native = None
        with sim:
            sim.advance(k_end=350)  # stop in the middle, then go on: the state carries over
            assert sim.k == 350
            sim.advance()
            sim.finish()
            sim.flush()
        rows[python] = (np.concatenate([t for t, _ in chunks]), np.concatenate([v for _, v in chunks]))
    assert len(rows[True][0]) == 700 // 3 + 2
    assert rows[False][0].tobytes() == rows[True][0].tobytes()
    assert rows[False][1].tobytes() == rows[True][1].tobytes()


def test_progress_and_the_stop_flag(fmus):
    seen = {}
    for python in (False, True):
        sim = _sim(fmus, "paper", ["simulation.stop=1.0"], python=python)
        calls = []

        def progress(k, n, sim=sim, calls=calls):
            calls.append((k, n))
            if k >= 500:
                sim.stop_flag[0] = True

        with sim:
            sim.advance(progress=progress)
            seen[python] = (calls, sim.k, sim.rows_recorded)
    assert seen[False] == seen[True]
    assert seen[False][1] == 500 and seen[False][0][0] == (10, 1000)


class Boom:
    """An element that fails at t >= 0.1 s."""

    def reset(self):
        pass

    def __call__(self, t, value):
        if t >= 0.1:
            raise ElementError("boom on controller.v1 -> plant.u1")
        return value


class Infinite(Boom):
    def __call__(self, t, value):
        return float("inf") if t >= 0.2 else value


@pytest.mark.parametrize("element, fragment", [(Boom, "boom on"), (Infinite, "fmi2DoStep")])
def test_an_element_error_or_a_refused_step_stops_both_alike(fmus, element, fragment):
    outcome = {}
    for python in (False, True):
        sim = build_cosimulation(load_scenario("paper", ["simulation.stop=1.0"], fmus=fmus))
        sim.connections = [dataclasses.replace(c, elements=c.elements + (element(),))
                           if c.target == "plant.u1" else c for c in sim.connections]
        sim.initialize()
        if python:
            sim._native = None
        with sim:
            with pytest.raises(SimulationError) as info:
                sim.advance()
            outcome[python] = (str(info.value), sim.k, sim.rows_recorded)
    assert outcome[False] == outcome[True]
    assert fragment in outcome[False][0]
