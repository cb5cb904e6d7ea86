"""Monte Carlo studies: distributions (parsed, never evaluated), seeded sampling, LHS, the
``[montecarlo]`` table, and a short study on the real FMUs."""

import json

import numpy as np
import pytest

from orchestration import cli
from orchestration.errors import ScenarioError
from orchestration.studies.montecarlo import Distribution, draw, montecarlo, montecarlo_study, parse_distribution, read_table
from orchestration.scenario.load import SCENARIO_DIR, load_scenario
from orchestration.studies.engine import read_runs


@pytest.mark.parametrize("text, expected", [
    ("uniform(2.5,3.5)", Distribution("uniform", 2.5, 3.5)),
    (" normal( 0.5 , 5e-2 ) ", Distribution("normal", 0.5, 0.05)),
    ("lognormal(-1,0.1)", Distribution("lognormal", -1.0, 0.1)),
])
def test_distributions_parse(text, expected):
    assert parse_distribution(text) == expected


@pytest.mark.parametrize("text, problem", [
    ("uniform(1)", "not a distribution"),
    ("gamma(1,2)", "not a distribution"),
    ("__import__('os').system('true')", "not a distribution"),
    ("uniform(1, 2*3)", "not a distribution"),
    ("uniform(2,1)", "b > a"),
    ("normal(0,-1)", "sigma > 0"),
    ("lognormal(0,0)", "sigma > 0"),
    ("uniform(1e999,2e999)", "finite"),
])
def test_bad_distributions_name_the_allowed_forms(text, problem):
    with pytest.raises(ScenarioError, match=problem):
        parse_distribution(text, "--vary", "plant.m2")


def test_samples_depend_on_the_seed_only_and_follow_the_distributions():
    vary = {"a": Distribution("uniform", 2.0, 4.0), "b": Distribution("normal", 1.0, 0.1),
            "c": Distribution("lognormal", 0.0, 0.2)}
    first, again, other = draw(vary, 4000, 7), draw(vary, 4000, 7), draw(vary, 4000, 8)
    assert first == again and first != other
    a, b, c = (np.array([s[k] for s in first]) for k in "abc")
    assert a.min() >= 2.0 and a.max() < 4.0 and abs(a.mean() - 3.0) < 0.05
    assert abs(b.mean() - 1.0) < 0.01 and abs(b.std() - 0.1) < 0.01
    assert abs(np.log(c).mean()) < 0.02 and abs(np.log(c).std() - 0.2) < 0.01 and c.min() > 0


def test_latin_hypercube_puts_one_sample_in_each_stratum():
    vary = {"x": Distribution("uniform", 0.0, 1.0), "y": Distribution("uniform", 10.0, 20.0)}
    n = 50
    samples = draw(vary, n, 3, lhs=True)
    x = np.array([s["x"] for s in samples])
    y = np.array([s["y"] for s in samples])
    assert sorted(np.floor(x * n).astype(int)) == list(range(n))
    assert sorted(np.floor((y - 10.0) / 10.0 * n).astype(int)) == list(range(n))
    assert draw(vary, n, 3, lhs=True) == samples and draw(vary, n, 3) != samples


def _scenario_with_table(tmp_path, table):
    text = (SCENARIO_DIR / "paper.toml").read_text() + "\n" + table
    path = tmp_path / "mc.toml"
    path.write_text(text)
    return path


def test_montecarlo_table_is_read_and_does_not_upset_the_scenario(tmp_path):
    path = _scenario_with_table(tmp_path, """
[montecarlo]
samples = 5
seed = 11
lhs = true
controllers = ["adaptive", "pd"]
[montecarlo.vary]
"plant.m2" = "uniform(2.5, 3.5)"
""")
    table = read_table(path)
    assert table["samples"] == 5 and table["vary"]["plant.m2"] == Distribution("uniform", 2.5, 3.5)
    study, settings = montecarlo_study(path, vary=["plant.m1=normal(6, 0.1)"], samples=3)
    assert settings["samples"] == 3 and settings["seed"] == 11 and settings["lhs"] is True
    assert study.columns == ("plant.m2", "plant.m1")
    assert [(c.run, c.controller) for c in study.cases] == [(i, c) for i in range(3) for c in ("adaptive", "pd")]
    assert study.cases[0].params == study.cases[1].params  # every controller on the same sample


def test_montecarlo_table_errors_name_the_key(tmp_path):
    with pytest.raises(ScenarioError, match=r"montecarlo.vary.plant.m2.*not a distribution"):
        read_table(_scenario_with_table(tmp_path, '[montecarlo.vary]\n"plant.m2" = "3.0"\n'))
    with pytest.raises(ScenarioError, match="montecarlo.sample.*unknown key"):
        read_table(_scenario_with_table(tmp_path, "[montecarlo]\nsample = 3\n"))
    with pytest.raises(ScenarioError, match="nothing to vary"):
        montecarlo_study("paper", samples=3)
    with pytest.raises(ScenarioError, match="--samples"):
        montecarlo_study("paper", samples=0, vary=["plant.m2=uniform(2,3)"])


@pytest.mark.fmu
def test_scenario_with_a_montecarlo_table_loads(tmp_path, built_fmus):
    path = _scenario_with_table(tmp_path, '[montecarlo]\nsamples = 2\n')
    assert load_scenario(path, fmus=built_fmus).name == "mc"


VARY = ["plant.m2=uniform(2.5,3.5)", "plant.u1.deadzone.b_r=normal(0.5,0.4)", "plant.tau1_b=uniform(0.1,0.2)"]


@pytest.mark.fmu
def test_montecarlo_is_independent_of_the_worker_count(tmp_path, fmu_dir):
    kw = dict(samples=4, seed=5, vary=VARY, controllers=["adaptive", "pd"], overrides=["simulation.stop=0.3"],
              fmu_dir=fmu_dir, plot=False)
    one = montecarlo("paper", out_dir=tmp_path / "one", workers=1, **kw)
    two = montecarlo("paper", out_dir=tmp_path / "two", workers=2, **kw)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(one.rows) == strip(two.rows) and len(one.rows) == 8
    assert [r["plant.m2"] for r in one.rows[::2]] == [r["plant.m2"] for r in one.rows[1::2]]
    assert not (tmp_path / "one" / "cases").exists()


@pytest.mark.fmu
def test_montecarlo_cli_counts_invalid_samples_and_resumes(tmp_path, fmu_dir, capsys):
    out = tmp_path / "mc"
    args = ["montecarlo", "--samples", "6", "--seed", "2", "--lhs", "--stop", "0.2", "--out", str(out),
            "--fmus", str(fmu_dir), "--workers", "2", "--keep-traces", "--controllers", "adaptive",
            "--vary", "plant.m2=normal(3,2)"]
    assert cli.main(args) == 0
    stdout = capsys.readouterr().out
    header, rows = read_runs(out / "runs.csv")
    assert header[:6] == ["run", "controller", "status", "reason", "fail_time", "plant.m2"]
    invalid = [r for r in rows if r["reason"].startswith("invalid:")]
    assert invalid and all(r["status"] == "failed" and float(r["plant.m2"]) <= 0 for r in invalid)
    assert "component[plant].parameters.m2" in invalid[0]["reason"]
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] == "failed"]
    assert ok and all((out / "cases" / f"run{r['run']}-adaptive" / "results.csv").is_file() for r in ok)
    assert f"6 cases: {len(ok)} ok, {len(failed)} failed" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["adaptive"]["success_rate"] == pytest.approx(len(ok) / 6)
    study = json.loads((out / "study.json").read_text())
    assert study["seed"] == 2 and study["vary"] == {"plant.m2": "normal(3.0, 2.0)"}
    assert {"study_max_e.png", "study_success.png", "study_max_e_vs_plant.m2.png"} <= {p.name for p in out.iterdir()}
    assert cli.main(args + ["--resume"]) == 0
    assert "(6 resumed from runs.csv)" in capsys.readouterr().out
    assert read_runs(out / "runs.csv")[1] == rows


@pytest.mark.fmu
@pytest.mark.parametrize("vary, message", [
    ("plant.m2=uniform(3,2)", "b > a"),
    ("plant.m2", "expected PARAM=DIST"),
])
def test_montecarlo_cli_usage_errors_exit_2(tmp_path, fmu_dir, capsys, vary, message):
    out = tmp_path / "mc"
    assert cli.main(["montecarlo", "--samples", "2", "--out", str(out), "--fmus", str(fmu_dir), "--vary", vary]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and not out.exists()


@pytest.mark.fmu
def test_resume_extends_the_samples_and_refuses_another_seed(tmp_path, fmu_dir):
    kw = dict(vary=["plant.m2=uniform(2.5,3.5)"], overrides=["simulation.stop=0.2"], fmu_dir=fmu_dir, plot=False)
    first = montecarlo("paper", out_dir=tmp_path, samples=2, seed=3, **kw)
    more = montecarlo("paper", out_dir=tmp_path, samples=3, seed=3, resume=True, **kw)
    assert (more.resumed, more.ran) == (2, 1) and more.rows[:2] == first.rows
    with pytest.raises(ScenarioError, match="different study .seed"):
        montecarlo("paper", out_dir=tmp_path, samples=3, seed=4, resume=True, **kw)


@pytest.mark.fmu
def test_montecarlo_figures_follow_format(tmp_path, fmu_dir):
    from orchestration import cli

    out = tmp_path / "mc"
    assert cli.main(["montecarlo", "paper", "--samples", "2", "--vary", "plant.m2=uniform(2.5,3.5)",
                     "--stop", "0.05", "--workers", "1", "--format", "svg", "--fmus", str(fmu_dir),
                     "--out", str(out), "-q"]) == 0
    figures = {p.name for p in out.iterdir() if p.name.startswith("study_")}
    assert figures == {"study_max_e.svg", "study_max_e_vs_plant.m2.svg", "study_success.svg"}
