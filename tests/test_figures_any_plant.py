"""Figures and progress for any plant (issue 23, item 7): no text of a shaped plant's figures
overlaps another (the titles' bounding boxes, as drawn), and the shaped controllers' parameters
read as the paper's symbols in legends."""

import pytest

from orchestration.reporting import plots, style

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def three_axes(fmu_dir):
    """A short run of the three coupled axes (shaped FMUs, channels "channel i (plant.yi)")."""
    from orchestration.hosts.execution import build_cosimulation
    from orchestration.scenario.load import load_scenario

    return build_cosimulation(load_scenario("three-axes", overrides=["simulation.stop=0.3"], fmus=fmu_dir)).run()


def _texts(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    found = [(fig._suptitle.get_text(), fig._suptitle.get_window_extent(renderer))] if fig._suptitle else []
    for ax in fig.axes:
        for title in (ax.title, ax._left_title, ax._right_title):
            if title.get_text():
                found.append((title.get_text(), title.get_window_extent(renderer)))
    return found


def test_no_title_of_a_shaped_plants_figures_overlaps_another(three_axes, tmp_path, monkeypatch):
    figures = []
    save = plots.save_figure
    monkeypatch.setattr(plots, "save_figure", lambda fig, path, formats=style.DEFAULT_FORMATS: (
        figures.append((path, fig)), save(fig, path, formats))[1])
    plots.plot_run(three_axes, tmp_path, label="three-axes")
    assert any(str(path).endswith("control") for path, _ in figures)
    for path, fig in figures:
        texts = _texts(fig)
        for i, (a, box_a) in enumerate(texts):
            for b, box_b in texts[i + 1:]:
                assert not box_a.overlaps(box_b), f"{path.name}: {a!r} overlaps {b!r}"


def test_shaped_parameters_read_as_symbols_in_legends():
    assert plots.pretty_label("lambda1_1=2") == r"$\lambda_{1,1}$ = 2"
    assert plots.pretty_label("controller.lambda2_1=5, controller.beta3=0.5") == \
        r"$\lambda_{2,1}$ = 5, $\beta_3$ = 0.5"
    assert plots.pretty_label("Kp1_0=45") == r"$K_{p,10}$ = 45"
    assert plots.pretty_label("Omega2_1=0.1") == r"$\Omega_{2,1}$ = 0.1"
    assert plots.pretty_label("K1_3=5") == r"$K_{1,3}$ = 5"
    assert plots.pretty_label("lambda1=10") == r"$\lambda_1$ = 10"  # the arm's, as before


def test_a_study_bar_is_named_and_a_shorter_line_leaves_no_characters_behind():
    import io

    from orchestration.studies.engine import StudyProgress

    stream = io.StringIO()
    bar = StudyProgress(12, stream=stream, enabled=True, label="λ study")
    bar.failed = 10  # "10 failed" then "0 failed": a shorter line
    bar.draw()
    bar.failed = 0
    bar.draw()
    first, second = stream.getvalue().split("\r")[1:]
    assert first.startswith("λ study [") and second.startswith("λ study [")
    assert len(second) == len(first) and second.endswith(" ")  # padded over the longer line


def test_the_reproduce_report_links_every_figure_no_section_shows(tmp_path):
    from orchestration.studies.commands import _figure_index

    for name in ("comparison/comparison_tracking_error.png", "comparison/adaptive/control.png",
                 "comparison/pd/tracking.png", "lambda/study_success.png", "lambda/run0/weights.png",
                 "lambda/run0/results.csv"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x")
    shown = [("comparison", "", {}, [("tracking", tmp_path / "comparison" / "comparison_tracking_error.png")])]
    title, text, metrics, figures = _figure_index(tmp_path, shown, ("png",))
    for name in ("comparison/adaptive/control.png", "comparison/pd/tracking.png", "lambda/study_success.png",
                 "lambda/run0/weights.png"):
        assert f"]({name})" in text
    assert "comparison_tracking_error" not in text and "results.csv)" not in text


def test_figures_drawn_elsewhere_are_counted_k_of_n(capsys):
    from orchestration.outputs import progress

    try:
        progress.start(enabled=True)
        progress.plan(3)  # three figures on their way from the workers
        progress.figure("a_long_figure_name.png", planned=True)
        progress.unplan()  # one drew nothing
        progress.figure("b.png", planned=True)
        lines = capsys.readouterr().err.split("\r")[1:]
        assert lines[0].startswith("figure   1/3: a_long_figure_name.png")
        assert lines[1].startswith("figure   2/2: b.png") and len(lines[1]) == len(lines[0])  # padded
    finally:
        progress.start()


def test_reproduce_workers_report_their_figures_here(tmp_path, capsys):
    from orchestration.outputs import progress
    from orchestration.studies.commands import _Workers

    metrics = {f"lambda1={k}": {"channels": {"joint1": {"max_abs_e_last": 0.1 * k, "rms_e": 0.1}}} for k in (1, 2)}
    try:
        progress.start(enabled=True)
        with _Workers(2) as pool:
            futures = [pool.submit(plots.plot_sweep_metrics, metrics, tmp_path / f"m{i}") for i in range(2)]
            files = [f.result() for f in futures]
        err = capsys.readouterr().err
        assert all(files) and "figure   2/2: m" in err
    finally:
        progress.start()
