"""Your own plant, end to end, with plants the docs do not show (issue 18).

One channel of order three (m = 1, n = 3) and four coupled axes of order two (m = 4, n = 2),
wired by name, run through the command line: every output has one entry, panel or column
per channel, named after the plant's outputs and without units (the shaped FMUs declare none);
A against PD in one command; unconnected inputs warned about; the default PD gains Hurwitz.
"""

import json
import logging
import subprocess
import sys

import pytest

from fmu_src.general import MAX_ORDER, default_pd_gains, is_hurwitz, pd_polynomial
from orchestration.errors import ScenarioError
from orchestration.outputs.channels import ARM_CHANNELS
from orchestration.scenario.load import load_scenario
from orchestration.scenario.ssd import read_ssp
from orchestration.scenario.ssp import export_ssp
from orchestration.scenario.wiring import ONCE
from orchestration.studies.failures import _unstable_pd

pytestmark = pytest.mark.fmu


def own_plant(m: int, n: int, *, wiring=True, extra="", plant_params=""):
    """A scenario of m coupled channels of order n: shaped reference, controller A, plant,
    a dead-zone per channel; the reference and the measured state wired by name."""
    ys = [f"y{i}" for i in range(1, m + 1)]
    coupling = " + ".join(f"0.1*cos({y}_del)" for y in ys)
    lines = ['description = "own plant"', "[simulation]", "stop = 1.0", "step = 1e-3",
             "[[component]]", 'name = "reference"', f'fmu = {{shape = "reference", channels = {m}, order = {n}}}',
             "[[component]]", 'name = "controller"',
             f'fmu = {{shape = "adaptive", channels = {m}, order = {n}, regressor = {json.dumps(["1"] * m)}}}',
             "[component.parameters]", *[f"beta{i} = 0.5" for i in range(1, m + 1)],
             "[[component]]", 'name = "plant"', f'fmu = {{shape = "plant", channels = {m}, order = {n}}}',
             'unconnected = ["*_del"]', "[component.parameters]",
             *[f'B{i}_{i} = "1.5 + 0.1*sin({ys[i - 1]})"' for i in range(1, m + 1)],
             *[f'F{i} = "-0.2*({coupling})"' for i in range(1, m + 1)],
             'tau1 = "0.05*(1 + sin(t))"', "tau1_max = 0.1", plant_params]
    if wiring:
        lines += ["[[connection]]", 'from = "reference"', 'to = "controller"',
                  "[[connection]]", 'from = "plant"', 'to = "controller"']
    for i in range(1, m + 1):
        lines += ["[[connection]]", f'from = "controller.v{i}"', f'to = "plant.u{i}"',
                  'elements = [{type = "deadzone", b_l = -0.3, b_r = 0.3, k_l = 1.0, k_r = 1.0}]']
    return "\n".join(lines + [extra]) + "\n"


def cli(*args):
    return subprocess.run([sys.executable, "-m", "orchestration.cli", *args], capture_output=True, text=True)


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_one_channel_of_order_three_end_to_end(fmu_dir, tmp_path):
    """m = 1, n = 3: one channel everywhere — the summary, metrics.json, every figure; the
    metrics window is half of a 1 s run; A against PD on the command line."""
    path = write(tmp_path, "one.toml", own_plant(1, 3))
    done = cli("run", str(path), "--fmus", str(fmu_dir), "--out", str(tmp_path / "run"), "--verbose")
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stdout.splitlines() if "RMS e" in line]
    assert len(lines) == 1 and " y1: " in lines[0] and "(last 0.5 s)" in lines[0]
    assert " rad" not in lines[0] and "N.m" not in lines[0] and "joint" not in done.stdout
    assert "connected 4 input(s)" in done.stderr and "connected 3 input(s)" in done.stderr  # yd1..yd1_d3; y1..y1_d2
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert list(metrics["channels"]) == ["y1"]
    assert metrics["channels"]["y1"]["window_s"] == 0.5 and metrics["channels"]["y1"]["e_unit"] == ""
    figures = {p.stem for p in (tmp_path / "run").glob("*.png")}
    assert {"tracking_error", "control", "weights", "sliding", "tracking", "deadzone"} <= figures

    done = cli("compare", str(path), "--fmus", str(fmu_dir), "--workers", "1",  # a shaped controller: A and PD
               "--out", str(tmp_path / "cmp"), "--no-plots")
    assert done.returncode == 0, done.stderr
    header = (tmp_path / "cmp" / "runs.csv").read_text().splitlines()[0].split(",")
    assert "y1.max_abs_e_last" in header and not any(h.startswith("joint") for h in header)
    rows = (tmp_path / "cmp" / "runs.csv").read_text().splitlines()[1:]
    assert [r.split(",")[1:3] for r in rows] == [["adaptive", "ok"], ["pd", "ok"]]  # PD's default gains: Hurwitz
    summary = json.loads((tmp_path / "cmp" / "summary.json").read_text())
    assert summary["pd"]["metrics"]["y1.rms_e"]["unit"] == ""


def test_four_channels_in_every_output(fmu_dir, tmp_path):
    """m = 4, n = 2: four channels in the metrics, the summary and the figures (four rows)."""
    from orchestration.reporting import plots

    path = write(tmp_path, "four.toml", own_plant(4, 2))
    scenario = load_scenario(path, ["simulation.stop=0.4"], fmus=fmu_dir)
    assert [c.name for c in scenario.channels] == ["y1", "y2", "y3", "y4"]
    assert len(scenario.connections) == 4 * 3 + 4 * 2 + 4  # yd, yd_d1, yd_d2; y, y_d1; the commands
    from orchestration.hosts.execution import run

    result = run(scenario)
    metrics = result.metrics()
    assert list(metrics["channels"]) == ["y1", "y2", "y3", "y4"]
    drawn = []
    save = plots.save_figure
    plots.save_figure = lambda fig, p, formats=("png",): drawn.append(fig) or save(fig, p, formats)
    try:
        plots.plot_errors({"A": result}, tmp_path / "e")
        plots.plot_weights({"A": result}, tmp_path / "w")
        plots.plot_tracking(result, tmp_path / "t")
    finally:
        plots.save_figure = save
    assert [len(fig.axes) for fig in drawn] == [8, 4, 4]
    assert drawn[0].axes[6].get_title(loc="left") == "channel 4 (plant.y4)"
    assert drawn[0].axes[0].get_ylabel() == "tracking error $e_{1}$"  # no unit declared, none printed


def test_wiring_by_name_keeps_explicit_connections_and_exports_expanded(built_fmus, fmu_dir, tmp_path):
    explicit = '[[connection]]\nfrom = "plant.y1_d1"\nto = "controller.y1"\n'  # a deliberate cross-wiring
    path = write(tmp_path, "x.toml", own_plant(2, 2, extra=explicit))
    scenario = load_scenario(path, fmus=fmu_dir)
    feeds = {c.target: c.source for c in scenario.connections}
    assert feeds["controller.y1"] == "plant.y1_d1" and feeds["controller.y2"] == "plant.y2"
    assert feeds["controller.yd2_d2"] == "reference.yd2_d2"
    archive = export_ssp(scenario, built_fmus, tmp_path / "x.ssp")
    document = read_ssp(archive)
    into_controller = {(c["from"], c["to"]) for c in document["connection"] if c["to"].startswith("controller.")}
    assert into_controller == {(c.source, c.target) for c in scenario.connections if c.target.startswith("controller.")}
    assert len(into_controller) == 2 * 3 + 2 * 2  # the by-name connections, expanded


@pytest.mark.parametrize("extra, key", [
    ('[[connection]]\nfrom = "plant"\nto = "controller"\nelements = [{type = "deadzone"}]\n', "connection[4].elements"),
    ('[[connection]]\nfrom = "plant"\nto = "controller.y1"\n', "connection[4]"),
    ('[[connection]]\nfrom = "plant"\nto = "reference"\n', "connection[4]"),
    ('[[connection]]\nfrom = "ghost"\nto = "controller"\n', "connection[4].from"),
])
def test_bad_wiring_by_name_is_one_line_naming_the_key(fmu_dir, tmp_path, extra, key):
    path = write(tmp_path, "bad.toml", own_plant(1, 2, wiring=False).replace(
        "[[connection]]", '[[connection]]\nfrom = "reference"\nto = "controller"\n[[connection]]\nfrom = "plant"\n'
        'to = "controller"\n[[connection]]', 1) + extra)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, fmus=fmu_dir)
    assert info.value.key == key, str(info.value)


def test_unconnected_inputs_are_warned_about_unless_meant(fmu_dir, tmp_path, caplog):
    ONCE.seen.clear()
    path = write(tmp_path, "forgot.toml", own_plant(2, 2, wiring=False).replace(
        "[[connection]]", '[[connection]]\nfrom = "reference"\nto = "controller"\n[[connection]]', 1))
    with caplog.at_level(logging.WARNING, logger="adcosim.scenario"):
        load_scenario(path, fmus=fmu_dir)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "controller.y1, controller.y2, controller.y1_d1, controller.y2_d1" in warnings[0]
    assert "plant.y1_del" not in warnings[0]  # listed under the plant's unconnected = ["*_del"]
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="adcosim.scenario"):
        load_scenario(write(tmp_path, "full.toml", own_plant(2, 2)), fmus=fmu_dir)
    assert not [r for r in caplog.records if r.levelno == logging.WARNING]


def test_default_pd_gains_are_hurwitz_for_every_order():
    for n in range(2, MAX_ORDER + 1):
        assert is_hurwitz(pd_polynomial(default_pd_gains(n))), n
    assert default_pd_gains(2) == (45.0, 10.0)  # the built-in scenarios keep their numbers
    assert not is_hurwitz(pd_polynomial((45.0, 10.0, 1.0)))  # the old default for n = 3: p³ + p² + 10p + 45


def test_the_hint_of_a_diverging_pd_names_gains_that_fail_routh(fmu_dir, tmp_path):
    path = write(tmp_path, "pd.toml", own_plant(1, 3))
    old = load_scenario(path, ["controller.Kp1_0=45", "controller.Kp1_1=10", "controller.Kp1_2=1"],
                        controller="pd", fmus=fmu_dir)
    assert "channel 1" in _unstable_pd(old) and "Routh" in _unstable_pd(old)
    assert _unstable_pd(load_scenario(path, controller="pd", fmus=fmu_dir)) == ""


def test_the_arms_channels_are_found_from_its_model_descriptions(fmu_dir):
    assert load_scenario("paper", fmus=fmu_dir).channels == ARM_CHANNELS


def test_delay_bounds_take_round_off_and_rates_are_checked_on_the_grid(fmu_dir, tmp_path):
    """τ(0) one ulp above τ_max is round-off, not a longer delay; dτ/dt above the controller's
    τ̄ is refused in one line naming the parameter, the time and the rate, for a plant of the
    class and for delay elements feeding a plant's delayed-state inputs."""
    path = write(tmp_path, "tau.toml", own_plant(1, 2))
    ok = ["plant.tau1=0.1 + 0.05*cos(2*t)", "plant.tau1_max=0.15"]
    assert 0.1 + 0.05 * 1.0 > 0.15  # 0.15000000000000002
    load_scenario(path, ok, fmus=fmu_dir)
    fast = ["plant.tau1=0.5 - 0.35*cos(2*t)", "plant.tau1_max=0.85"]  # rate up to 0.7 > tau_bar = 0.6
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, fast, fmus=fmu_dir)
    assert info.value.key == "component[plant].parameters.tau1"
    assert "dτ/dt = 0.7" in str(info.value) and "t = 0.785" in str(info.value) and "tau_bar = 0.6" in str(info.value)
    load_scenario(path, fast + ["controller.tau_bar=0.75"], fmus=fmu_dir)
    from orchestration.scenario.load import SCENARIO_DIR

    text = (SCENARIO_DIR / "paper-external-delay.toml").read_text().replace(
        'tau = "1 - 0.5*cos(t)", max_delay = 1.5}', 'tau = "1 - 0.9*cos(t)", max_delay = 1.9}')
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, "external.toml", text), ["simulation.stop=2"], fmus=fmu_dir)
    assert "(delay tau)" in info.value.key and "dτ/dt = 0.9" in str(info.value)
    # the arm's internal τ2 = a + b sin(ω t + φ): its rate b·ω, whatever the plant's other parameters
    for m2 in ("3", "3.2"):
        with pytest.raises(ScenarioError) as info:
            load_scenario("paper", ["plant.tau2_omega=1.6", f"plant.m2={m2}", "simulation.stop=5"], fmus=fmu_dir)
        assert info.value.key == "component[plant].parameters.tau2_b" and "dτ/dt = 0.8" in str(info.value)
    load_scenario("paper", ["plant.tau2_omega=1.1", "plant.m2=3.2", "simulation.stop=5"], fmus=fmu_dir)


def test_a_case_is_checked_again_when_what_its_delays_depend_on_changes(fmu_dir, tmp_path, monkeypatch):
    """A study's cases skip the delay check the base passed only while the delays' inputs are
    the same: another m2 is not checked again, another τ2, τ̄ or τ expression is."""
    from orchestration.scenario import assumptions
    from orchestration.scenario.load import with_parameters

    calls = []
    class_delays = assumptions._class_delays
    monkeypatch.setattr(assumptions, "_class_delays", lambda *a: calls.append(1) or class_delays(*a))
    base = load_scenario("paper", ["simulation.stop=5", "plant.tau2_omega=1.1"], fmus=fmu_dir)
    checked = len(calls)
    for m2 in ("3.1", "3.3"):
        assert with_parameters(base, [f"plant.m2={m2}"]) is not None
    assert len(calls) == checked  # the same delays as the base's: not sampled again
    for bad in (["plant.tau2_omega=1.6"], ["plant.m2=3.4", "plant.tau2_omega=1.6"], ["controller.tau_bar=0.1"]):
        with pytest.raises(ScenarioError) as info:
            with_parameters(base, bad)
        assert "dτ/dt" in str(info.value), bad
    path = write(tmp_path, "tau.toml", own_plant(1, 2))  # a shaped plant's τ expression, loaded (checked) anew
    load_scenario(path, ["plant.tau1_max=0.85"], fmus=fmu_dir)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, ["plant.tau1=0.5 - 0.35*cos(2*t)", "plant.tau1_max=0.85"], fmus=fmu_dir)
    assert "dτ/dt = 0.7" in str(info.value)
