"""The figures: style applied (colours, symbols, units, legends off the data, log panels), the
new figures (dead-zone, delays, sliding variables, sweeps, Monte Carlo tables), file formats.

Figures are drawn from synthetic results; the drawn :class:`matplotlib.figure.Figure` is
captured at :func:`orchestration.reporting.plots.save_figure` to inspect its axes.
"""

import math

import numpy as np
import pytest

from fmu_src.deadzone import DeadZoneChannel
from fmu_src.delay import PAPER_TAU1, PAPER_TAU2
from orchestration.reporting import plots, style
from orchestration.outputs.results import SimulationResult
from orchestration.scenario.load import CONTROLLERS

MAGIC = {".png": b"\x89PNG", ".svg": b"<?xml", ".pdf": b"%PDF"}


def synthetic(model, scale=1.0, n=2001, stop=10.0, weights=True, sliding=True):
    """A result shaped like a controller run: e, v (with a start-up spike), s, W_hat."""
    t = np.linspace(0.0, stop, n)
    cols = {}
    for i in (1, 2):
        cols[f"controller.e{i}"] = scale * (0.3 * np.exp(-3 * t) + 0.02 * np.sin(t + i))
        cols[f"controller.v{i}"] = 1300.0 * np.exp(-40 * t) * np.cos(200 * t) + 5 * np.sin(t)
        if sliding:
            cols[f"controller.s{i}"] = scale * np.exp(-t) * np.sin(5 * t)
        if weights:
            cols[f"controller.W_hat{i}"] = np.tanh(t) * (50.0 if model == "NeuralController" else 1.0)
        cols[f"plant.q{i}"] = np.sin(t) + cols[f"controller.e{i}"]
        cols[f"reference.yd{i}"] = np.sin(t)
        cols[f"plant.u{i}"] = np.array([DeadZoneChannel()(v) for v in cols[f"controller.v{i}"]])
    names = tuple(cols)
    return SimulationResult(t, names, np.column_stack([cols[n] for n in names]),
                            metadata={"components": {"controller": model, "plant": "Manipulator",
                                                     "reference": "Reference"}})


@pytest.fixture
def captured(monkeypatch):
    """Capture every figure passed to save_figure (it still writes the files)."""
    figures = []
    save = plots.save_figure

    def capture(fig, path, formats=style.DEFAULT_FORMATS):
        figures.append(fig)
        return save(fig, path, formats)

    monkeypatch.setattr(plots, "save_figure", capture)
    return figures


@pytest.fixture
def comparison():
    return {"direct adaptive (A)": synthetic("AdaptiveController"),
            "PD (B)": synthetic("PDController", scale=100.0, weights=False, sliding=False),
            "adaptive neural (C)": synthetic("NeuralController", scale=5.0)}


def line_colors(fig):
    return {line.get_label(): line.get_color() for ax in fig.axes for line in ax.get_lines()
            if not line.get_label().startswith("_")}


def test_every_controller_has_a_colour_and_a_weight_quantity():
    assert set(CONTROLLERS.values()) <= set(style.CONTROLLER_COLORS)
    assert len(set(style.CONTROLLER_COLORS.values())) == len(style.CONTROLLER_COLORS)
    assert style.WEIGHT_QUANTITY["AdaptiveController"] != style.WEIGHT_QUANTITY["NeuralController"]


def test_a_controller_keeps_its_colour_in_every_figure_and_every_order(tmp_path, captured, comparison):
    reordered = dict(reversed(list(comparison.items())))
    plots.plot_errors(comparison, tmp_path / "e")
    plots.plot_controls(reordered, tmp_path / "v")
    plots.plot_weights({"adaptive neural (C)": comparison["adaptive neural (C)"]}, tmp_path / "w")
    plots.plot_sliding(reordered, tmp_path / "s")
    for fig in captured:
        for label, color in line_colors(fig).items():
            model = {"direct adaptive (A)": "AdaptiveController", "PD (B)": "PDController",
                     "adaptive neural (C)": "NeuralController"}[label]
            assert color == style.CONTROLLER_COLORS[model], (label, color)


def test_runs_of_one_controller_get_distinct_colours():
    runs = {f"lambda1={k}": synthetic("AdaptiveController") for k in (10, 5, 2.5)}
    colors = plots.run_colors(runs)
    assert len(set(colors.values())) == 3


def test_errors_linear_beside_log_with_symbols_units_and_legend_off_the_data(tmp_path, captured, comparison):
    written = plots.plot_errors(comparison, tmp_path / "tracking_error")
    assert written == [tmp_path / "tracking_error.png"]
    fig = captured[0]
    axes = fig.axes
    assert len(axes) == 4
    assert [ax.get_yscale() for ax in axes] == ["linear", "log", "linear", "log"]
    assert axes[0].get_ylabel() == "tracking error $e_{1}$ [rad]"
    assert axes[1].get_ylabel() == "tracking error $|e_{1}|$ [rad]"
    assert all(ax.get_legend() is None for ax in axes) and len(fig.legends) == 1
    assert "(metrics' last 5 s shaded)" in axes[1].get_title(loc="left")  # 10 s run: the last 5 s are shaded
    # the small error is resolved on the log panel: its lower y-limit is below A's final error
    assert axes[1].get_ylim()[0] < 0.02


def test_controls_start_up_apart_from_the_rest(tmp_path, captured, comparison):
    plots.plot_controls(comparison, tmp_path / "control")
    fig = captured[0]
    start, rest = fig.axes[0], fig.axes[1]
    assert start.get_xlim()[1] <= style.STARTUP_WINDOW * 1.1
    # the spike sets the start-up panel's scale, not the steady state's
    assert abs(start.get_ylim()[0]) > 500 and max(map(abs, rest.get_ylim())) < 50


def test_scalar_weight_and_weight_norm_are_never_on_one_axis(tmp_path, captured, comparison):
    assert plots.plot_weights({"PD (B)": comparison["PD (B)"]}, tmp_path / "none") == []
    plots.plot_weights(comparison, tmp_path / "weights")
    fig = captured[0]
    assert len(fig.axes) == 4
    for ax in fig.axes:
        labels = {line.get_label() for line in ax.get_lines()}
        assert len(labels) == 1, labels
    assert r"\hat{W}_{1}" in fig.axes[0].get_ylabel() and r"\Vert" not in fig.axes[0].get_ylabel()
    assert r"\Vert\hat{W}_{1}\Vert" in fig.axes[1].get_ylabel()


def test_sweep_legends_use_the_paper_symbols():
    assert plots.pretty_label("lambda1=10, lambda2=5") == r"$\lambda_1$ = 10, $\lambda_2$ = 5"
    assert plots.pretty_label("plant.m2=3") == "plant.$m_2$ = 3"
    assert plots.pretty_label("direct adaptive (A)") == "direct adaptive (A)"
    assert plots.pretty_label("controller.unknown=1") == "controller.unknown=1"


@pytest.mark.parametrize("formats", [("png",), ("svg",), ("pdf",), ("png", "svg", "pdf")])
def test_every_format_is_written_and_is_what_it_says(tmp_path, formats):
    written = plots.plot_errors({"A": synthetic("AdaptiveController")}, tmp_path / "e.png", formats=formats)
    assert [p.suffix for p in written] == [f".{f}" for f in formats]
    for path in written:
        assert path.read_bytes().startswith(MAGIC[path.suffix])
    assert [p.name for p in tmp_path.glob(".*")] == [".adcosim-files"], "temporary files left behind"


def test_vector_formats_are_reproducible(tmp_path):
    result = {"A": synthetic("AdaptiveController", n=201)}
    one = plots.plot_errors(result, tmp_path / "one", formats=("svg", "pdf"))
    two = plots.plot_errors(result, tmp_path / "two", formats=("svg", "pdf"))
    assert [p.read_bytes() for p in one] == [p.read_bytes() for p in two]


def test_unknown_format_is_refused():
    with pytest.raises(ValueError, match="allowed: png, svg, pdf"):
        plots.check_formats(["jpg"])


def test_deadzone_figure_shows_breakpoints_slopes_and_visited_points(tmp_path, captured):
    result = synthetic("AdaptiveController")
    channel = DeadZoneChannel(b_l=-0.5, b_r=0.5, k_l=0.5, k_r=1.5)
    zones = [("controller.v1 → plant.u1", 1, channel, "controller.v1", "plant.u1", "N.m")]
    assert plots.plot_deadzone(result, zones, tmp_path / "deadzone") == [tmp_path / "deadzone.png"]
    zoom, full = captured[0].axes
    vertical = sorted(line.get_xdata()[0] for line in zoom.get_lines() if line.get_linestyle() == ":")
    assert vertical == [-0.5, 0.5]
    text = " ".join(t.get_text() for t in zoom.texts)
    assert "$b_l$ = -0.5" in text and "$k_r$ = 1.5" in text
    visited = [line for line in full.get_lines() if line.get_label().startswith("$(v, u)$")]
    assert visited and len(visited[0].get_xdata()) == len(result.time)
    assert full.get_xlim()[0] <= result["controller.v1"].min()
    assert zoom.get_xlabel() == "controller output $v_{1}$ [N·m]"


def test_delay_figure_draws_the_profiles_on_the_run_grid(tmp_path, captured):
    time = np.linspace(0, 20, 2001)
    plots.plot_delays([("tau1", PAPER_TAU1), ("tau2", PAPER_TAU2)], time, tmp_path / "delays")
    lines = captured[0].axes[0].get_lines()
    assert np.allclose(lines[1].get_ydata(), 1 - 0.5 * np.cos(time))
    assert np.allclose(lines[0].get_ydata(), 0.2 * (1.1 + np.sin(time)))


def test_run_figures_skip_what_the_run_does_not_have(tmp_path):
    pd = synthetic("PDController", weights=False, sliding=False)
    names = {p.stem for p in plots.plot_run(pd, tmp_path, label="PD (B)")}
    assert names == {"tracking_error", "control", "tracking"}


def test_sweep_metrics_figure(tmp_path, captured):
    metrics = {f"lambda1={k:g}": {"channels": {f"joint{i}": {"max_abs_e_last": 0.01 * k * i, "rms_e": 0.02 * k}
                                             for i in (1, 2)}} for k in (10, 5, 2.5)}
    assert plots.plot_sweep_metrics(metrics, tmp_path / "sweep_metrics")
    ax = captured[0].axes[0]
    assert ax.get_yscale() == "log"
    assert [t.get_text() for t in ax.get_xticklabels()] == [r"$\lambda_1$ = 10", r"$\lambda_1$ = 5",
                                                             r"$\lambda_1$ = 2.5"]


def monte_carlo_table():
    """A synthetic runs table shaped like issue 9's runs.csv, with one failed run."""
    rng = np.random.default_rng(1)
    rows = []
    for controller, scale in (("adaptive", 0.02), ("pd", 2.0), ("neural", 0.2)):
        for k in range(12):
            m2 = 3.0 + rng.uniform(-1, 1)
            failed = controller == "pd" and k == 0
            rows.append({"run": k, "controller": controller, "status": "failed" if failed else "ok",
                         "plant.m2": m2,
                         "joint1.max_abs_e_last": math.nan if failed else scale * m2,
                         "joint2.max_abs_e_last": math.nan if failed else 0.1 * scale * m2})
    return rows


@pytest.mark.parametrize("shape", ["rows", "columns", "dataframe"])
def test_monte_carlo_figures_from_a_table(tmp_path, captured, shape):
    rows = monte_carlo_table()
    if shape == "rows":
        table = rows
    elif shape == "columns":
        table = {k: [r[k] for r in rows] for k in rows[0]}
    else:
        pandas = pytest.importorskip("pandas")
        table = pandas.DataFrame(rows)
    assert plots.plot_mc_distribution(table, tmp_path / "distribution")
    assert plots.plot_mc_against(table, "plant.m2", tmp_path / "against_m2")
    assert plots.plot_mc_success(table, tmp_path / "success")
    box, against, success = captured
    assert [t.get_text() for t in box.axes[0].get_xticklabels()] == ["adaptive", "pd", "neural"]
    assert box.axes[0].get_yscale() == "log"
    colors = {line.get_label(): line.get_color() for line in against.axes[0].get_lines()}
    assert colors["adaptive"] == style.CONTROLLER_COLORS["AdaptiveController"]
    assert "pd: failed" in colors
    heights = [bar.get_height() for bar in success.axes[0].patches]
    assert heights == pytest.approx([100.0, 100.0 * 11 / 12, 100.0])


# -- report.md: summary and the paper's claims, decided from the metrics -------------------

def metrics_of(e_last, rms, chattering, v=100.0, window=5.0):
    return {"channels": {f"joint{i}": {"max_abs_e_last": e_last[i - 1], "rms_e": rms[i - 1],
                                       "chattering": chattering[i - 1], "max_abs_v": v, "window_s": window,
                                       "e_unit": "rad", "v_unit": "N.m"} for i in (1, 2)}}


def paper_like():
    return {"AdaptiveController": metrics_of((0.022, 0.002), (0.025, 0.036), (1990, 1680), 1332),
            "PDController": metrics_of((3.96, 0.28), (2.34, 0.15), (92, 13), 205),
            "NeuralController": metrics_of((0.16, 0.034), (0.32, 0.063), (38387, 2129), 1024)}


def test_claims_hold_on_paper_like_metrics_and_fail_when_the_numbers_say_so():
    from orchestration.reporting.report import paper_claims

    lam = [metrics_of((0.02, 0.002), (0.025, 0.036), (0, 0)), metrics_of((0.05, 0.004), (0.046, 0.05), (0, 0))]
    assert [c.holds for c in paper_claims(paper_like(), lam)] == [True, True, True, True]
    worse = paper_like()
    worse["AdaptiveController"] = metrics_of((0.2, 0.002), (0.3, 0.036), (1990, 1680))     # A does not track
    worse["PDController"] = metrics_of((0.1, 0.05), (0.2, 0.1), (92, 13))                 # PD converges
    worse["NeuralController"] = metrics_of((0.16, 0.034), (0.32, 0.063), (1000, 2129))    # A chatters more on joint 1
    assert [c.holds for c in paper_claims(worse, lam[::-1])] == [False, False, False, False]
    missing = paper_like()
    del missing["PDController"]
    claims = paper_claims(missing)
    assert claims[1].holds is None and claims[0].holds is True


def test_claims_of_a_run_shorter_than_the_papers_window_are_too_short_to_judge():
    from orchestration.reporting.report import claims_table, paper_claims

    short = {k: {"channels": {n: {**c, "window_s": 2.0} for n, c in m["channels"].items()}}
             for k, m in paper_like().items()}
    claims = paper_claims(short)
    assert [c.holds for c in claims] == [None, None, None] and all(c.short for c in claims)
    table = claims_table(claims)
    assert "too short to judge" in table and "does not hold" not in table and "window 2 s" in table


def test_report_opens_with_the_summary_and_the_claims(tmp_path):
    from orchestration.reporting.report import paper_claims, write_report

    figure = tmp_path / "comparison" / "f.pdf"
    report = write_report(tmp_path, [("Comparison", "text", {}, [("a PDF figure", figure)])], intro="intro",
                          summary=(paper_like(), {"AdaptiveController": "direct adaptive (A)"}),
                          claims=paper_claims(paper_like())).read_text()
    assert report.index("## Summary") < report.index("paper's claims") < report.index("intro")
    assert "| direct adaptive (A) | 0.022 / 0.002 | 0.025 / 0.036 | 1.99e+03 / 1.68e+03 | 1332 / 1332 |" in report
    assert report.count("**holds**") == 3
    assert "max \\|e_i\\| over the last 5 s" in report            # pipes escaped inside table cells
    assert "[a PDF figure (PDF)](comparison/f.pdf)" in report
    assert "MODEL.md" not in report.replace("docs/MODEL.md", "")


def test_figures_report_progress_on_a_terminal_only(tmp_path, capsys):
    from orchestration.outputs import progress

    result = {"A": synthetic("AdaptiveController", n=201)}
    try:
        progress.start(enabled=True)
        plots.plot_errors(result, tmp_path / "e")
        assert "figure   1: e.png" in capsys.readouterr().err
        progress.start(enabled=False)
        plots.plot_errors(result, tmp_path / "f")
        assert capsys.readouterr().err == "" and progress.elapsed() > 0
    finally:
        progress.start()
