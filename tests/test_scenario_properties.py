"""Property: random edits of a valid scenario give a ScenarioError or a valid scenario.

The edits replace, delete or add values anywhere in the parsed TOML of the built-in scenarios
(and in ``--set`` overrides), with values of every TOML type, hostile numbers and texts
included; the loader must answer with its own error, never another exception.
"""

from __future__ import annotations

import copy
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fake_fmus import make_fake_fmus
from orchestration.scenario import load as scenario
from orchestration.errors import ScenarioError
from orchestration.scenario.schema import Scenario

NAMES = scenario.list_scenarios()
RAW = {name: tomllib.loads(scenario.scenario_path(name).read_text()) for name in NAMES}

numbers = st.one_of(
    st.integers(min_value=-2**70, max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, 1e9, 1e12, 10**400, 0.0005, 2**31, -0.0]),
)
texts = st.one_of(
    st.text(max_size=20),
    st.sampled_from(["sin(t, t)", "min()", "max(t)", "-" * 991 + "1", "1" + "0" * 400,
                     "__import__('os')", "t.real", "plant.q1", "controller.v1", "delay",
                     "deadzone", "gain", "saturation", "Manipulator", "jacobi", "x.fmu",
                     "0.1*(1 + sin(t))", "log(t)", "1/t", "v**0.5"]),
)
leaves = st.one_of(numbers, texts, st.booleans())
values = st.recursive(leaves, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(texts, inner, max_size=3)), max_leaves=6)


def _paths(node, prefix=()):
    """Every (container path, key) in a parsed TOML document."""
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for key, value in items:
        yield prefix, key
        if isinstance(value, (dict, list)):
            yield from _paths(value, prefix + (key,))


def _at(node, path):
    for key in path:
        node = node[key]
    return node


@st.composite
def edited(draw):
    name = draw(st.sampled_from(NAMES))
    raw = copy.deepcopy(RAW[name])
    for _ in range(draw(st.integers(min_value=1, max_value=3))):
        paths = list(_paths(raw))
        path, key = draw(st.sampled_from(paths))
        container = _at(raw, path)
        action = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
        if action == "delete":
            del container[key]
        elif action == "add" and isinstance(container, dict):
            container[draw(texts)] = draw(values)
        elif action == "add":
            container.append(draw(values))
        else:
            container[key] = draw(values)
    overrides = draw(st.lists(st.one_of(
        st.builds(lambda k, v: f"{k}={v}", st.sampled_from(
            ["simulation.stop", "simulation.step", "simulation.start", "simulation.master",
             "plant.tau1_a", "plant.m1", "controller.lambda1", "plant.delay_source",
             "reference.A1", "plant.nothing", "nobody.x"]), texts),
        texts), max_size=2))
    return name, raw, overrides


@pytest.fixture(scope="module")
def fakes(tmp_path_factory):
    return make_fake_fmus(tmp_path_factory.mktemp("fakes"))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=edited(), controller=st.sampled_from([None, "adaptive", "pd", "neural"]))
def test_random_edits_give_a_scenario_error_or_a_valid_scenario(fakes, case, controller):
    name, raw, overrides = case
    original = scenario._read
    scenario._read = lambda path: copy.deepcopy(raw)
    try:
        loaded = scenario.load_scenario(name, overrides, controller, fmus=fakes)
    except ScenarioError as exc:
        assert str(exc) and "\n" not in str(exc).strip()
        return
    finally:
        scenario._read = original
    assert isinstance(loaded, Scenario)
    assert loaded.simulation.n_steps >= 1
    assert set(loaded.order) == {c.name for c in loaded.components}
