"""``--set`` on connection elements: ``plant.u1.deadzone.b_r=0.6``, ``plant.u1.delay[2].tau=...``."""

import pytest

from orchestration.errors import ScenarioError
from orchestration.scenario.overrides import apply_element_override
from orchestration.scenario.load import SCENARIO_DIR, load_scenario
from orchestration.studies.commands import sweep

pytestmark = pytest.mark.fmu


def _elements(scenario, target):
    return [e.parameter_dict for c in scenario.connections if c.target == target for e in c.elements]


def test_deadzone_parameter_is_set(built_fmus):
    s = load_scenario("paper", overrides=["plant.u1.deadzone.b_r=0.6", "plant.u2.deadzone.k_l=1.25"], fmus=built_fmus)
    assert _elements(s, "plant.u1")[0]["b_r"] == 0.6
    assert _elements(s, "plant.u2")[0]["k_l"] == 1.25
    assert _elements(s, "plant.u1")[0]["b_l"] == -0.5  # the others as in the file


def test_delay_expression_is_set(built_fmus):
    s = load_scenario("paper-external-delay", overrides=['plant.q1_del.delay.tau="0.2+0.1*sin(t)"'], fmus=built_fmus)
    assert _elements(s, "plant.q1_del")[0]["tau"] == "0.2+0.1*sin(t)"


def test_range_errors_name_the_element_key(built_fmus):
    with pytest.raises(ScenarioError, match=r"--set.*connection\[11\]\.elements\[1\]\.b_r.*out of range"):
        load_scenario("paper", overrides=["plant.u1.deadzone.b_r=-1"], fmus=built_fmus)
    with pytest.raises(ScenarioError, match=r"elements\[1\]\.tau.*outside"):
        load_scenario("paper-external-delay", overrides=['plant.q1_del.delay.tau="0.2+0.5*sin(t)"',
                                                         "simulation.stop=5"], fmus=built_fmus)


@pytest.mark.parametrize("text, message", [
    ("plant.u9.deadzone.b_r=1", "no connection into plant.u9; connections with elements: plant.u1 (deadzone), plant.u2 (deadzone)"),
    ("plant.u1.delay.tau=0.1", "has no 'delay' element; its elements: deadzone"),
    ("plant.u1.deadzone[2].b_r=1", "has 1 'deadzone' element(s): deadzone[1]"),
    ("plant.u1.deadzone.type=delay", "cannot be overridden"),
    ("plant.u1.deadzone..b_r=1", "expected INSTANCE.INPUT.TYPE"),
])
def test_errors_name_what_exists(built_fmus, text, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper", overrides=[text], fmus=built_fmus)
    assert message in str(info.value)


def test_unknown_element_parameter_lists_the_allowed(built_fmus):
    with pytest.raises(ScenarioError, match="unknown parameter of element 'deadzone'; allowed: b_l, b_r"):
        load_scenario("paper", overrides=["plant.u1.deadzone.zz=1"], fmus=built_fmus)


def test_two_elements_of_one_type_on_one_connection(tmp_path, built_fmus):
    text = (SCENARIO_DIR / "paper.toml").read_text().replace(
        'elements = [{type = "deadzone", b_l = -0.5, b_r = 0.5, k_l = 0.5, k_r = 1.5}]',
        'elements = [{type = "delay", tau = 0.01, max_delay = 0.1}, '
        '{type = "deadzone", b_l = -0.5, b_r = 0.5, k_l = 0.5, k_r = 1.5}, '
        '{type = "delay", tau = 0.02, max_delay = 0.1}]')
    path = tmp_path / "two.toml"
    path.write_text(text)
    s = load_scenario(path, overrides=["plant.u1.delay[2].tau=0.05", "plant.u1.delay[1].tau=0.03",
                                       "plant.u1.deadzone.b_r=0.7"], fmus=built_fmus)
    delays = [e for e in _elements(s, "plant.u1") if "tau" in e]
    assert [d["tau"] for d in delays] == [0.03, 0.05]
    with pytest.raises(ScenarioError, match=r"has 2 'delay' elements; say which: delay\[1\], delay\[2\]"):
        load_scenario(path, overrides=["plant.u1.delay.tau=0.05"], fmus=built_fmus)


def test_plain_overrides_are_left_to_the_scenario():
    raw = {"connection": []}
    assert apply_element_override(raw, "plant.m2=3") is None
    assert apply_element_override(raw, "simulation.stop=3") is None


def test_sweep_over_an_element_parameter(tmp_path, built_fmus):
    fmu_dir = next(iter(built_fmus.values())).parent
    runs, _ = sweep("paper", settings=["plant.u1.deadzone.b_r=0.4,0.8", "simulation.stop=0.3"], out_dir=tmp_path,
                    fmu_dir=fmu_dir, plot=False)
    rows = runs.study.rows
    assert [r["plant.u1.deadzone.b_r"] for r in rows] == ["0.4", "0.8"]
    assert rows[0]["joint1.rms_e"] != rows[1]["joint1.rms_e"]
