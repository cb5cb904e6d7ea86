"""``adcosim tune``: Optuna's search over co-simulations on the real FMUs (short runs, few trials).

Bad input is refused before anything is written; the best scenario re-runs to its objective bit
for bit; the same seed gives the same trials; an interrupt keeps the finished trials and
``--resume`` runs only the rest; two objectives give a Pareto front; a robust trial's value is
the aggregate over the same Monte Carlo plants; diverging trials are failed with their reason.
"""

import csv
import json
import shutil

import numpy as np
import pytest

optuna = pytest.importorskip("optuna")

from orchestration import cli  # noqa: E402
from orchestration.errors import ScenarioError  # noqa: E402
from orchestration.scenario.load import SCENARIO_DIR, load_scenario  # noqa: E402
from orchestration.studies import tune as tune_module  # noqa: E402
from orchestration.studies.montecarlo import draw, parse_vary  # noqa: E402
from orchestration.studies.casepool import run_case_as_run  # noqa: E402
from orchestration.studies.parallel import CaseSpec  # noqa: E402
from orchestration.studies.tune import tune  # noqa: E402
from orchestration.studies.tune_report import pareto_front  # noqa: E402

pytestmark = pytest.mark.fmu

_LAMBDA = ["--stop", "0.5", "--param", "controller.lambda1=5:15", "--objective", "rms_e", "--workers", "1"]


def _rows(path):
    with open(path, newline="", encoding="utf-8") as stream:
        return list(csv.DictReader(stream))


def _worst(metrics_json, metric):
    return max(channel[metric] for channel in json.loads(metrics_json.read_text())["channels"].values())


@pytest.mark.parametrize("args, problem", [
    (["--param", "controller.lambda1=20:1"], "inverted range"),
    (["--param", "controller.lambda1=3:3"], "empty or inverted range"),
    (["--param", "controller.nope=1:2"], "unknown parameter of AdaptiveController"),
    (["--param", "ctl.lambda1=1:2"], "unknown component 'ctl'"),
    (["--param", "plant.u9.deadzone.b_r=0.1:0.5"], "--param: [plant.u9.deadzone.b_r] no 'deadzone' element"),
    (["--param", "plant.dynamics_form=1:2"], "String parameter"),
    (["--param", "controller.lambda1=0:2:log"], "log range needs LOW > 0"),
    (["--param", "controller.lambda1=1:2:cubic"], "expected INSTANCE.NAME=LOW:HIGH"),
    (["--param", "controller.lambda1=__import__('os'):2"], "expected INSTANCE.NAME=LOW:HIGH"),
    (["--param", "controller.lambda1=-5:2"], "out of range: allowed lambda1 > 0"),
    (["--objective", "nope"], "unknown metric; allowed: max_abs_e_last, rms_e"),
    (["--constraint", "max_abs_v<2000"], "expected METRIC<=VALUE"),
    (["--constraint", "speed<=1"], "unknown metric"),
    (["--vary", "plant.m2=uniform(2.5,3.5)"], "--vary needs --samples"),
    (["--trials", "0"], "--trials"),
    (["--sampler", "cmaes"], "CMA-ES takes one --objective"),
])
def test_bad_input_exits_2_in_one_line_before_anything_is_written(tmp_path, fmu_dir, capsys, args, problem):
    out = tmp_path / "out"
    code = cli.main(["tune", "--fmus", str(fmu_dir), "--out", str(out), "--param", "controller.lambda2=1:6",
                     "--objective", "rms_e", "--trials", "2", "--stop", "0.1", *args])
    err = capsys.readouterr().err
    assert code == 2 and problem in err and err.count("\n") == 1 and err.startswith("adcosim tune: error:")
    assert not out.exists()


def test_best_toml_reruns_to_the_objective_bit_for_bit_and_the_seed_fixes_the_trials(tmp_path, fmu_dir, capsys):
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert cli.main(["tune", "--fmus", str(fmu_dir), "--out", str(out), *_LAMBDA, "--trials", "5",
                         "--seed", "3", *(["--no-plots"] if name == "b" else [])]) == 0
        runs.append([{k: v for k, v in row.items() if k != "wall_s"} for row in _rows(out / "trials.csv")])
    assert runs[0] == runs[1] and len(runs[0]) == 5
    assert runs[0][0]["controller.lambda1"] == "10.0"  # the scenario's own value is the first trial
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    best = summary["best"]
    assert best["objectives"]["rms_e"] == min(float(r["rms_e"]) for r in runs[0] if r["status"] == "ok")
    assert best["objectives"]["rms_e"] <= summary["start"]["objectives"]["rms_e"]
    assert cli.main(["run", str(tmp_path / "a" / "best.toml"), "--fmus", str(fmu_dir), "--out",
                     str(tmp_path / "rerun"), "--no-plots"]) == 0
    assert _worst(tmp_path / "rerun" / "metrics.json", "rms_e") == best["objectives"]["rms_e"]
    report = (tmp_path / "a" / "report.md").read_text()
    assert "tune_history.png" in report and "best/tracking_error.png" in report and "start/control.png" in report
    assert (tmp_path / "a" / "best" / "tracking_error.png").is_file()
    other = tmp_path / "c"
    assert cli.main(["tune", "--fmus", str(fmu_dir), "--out", str(other), *_LAMBDA, "--trials", "3",
                     "--seed", "4", "--no-plots"]) == 0
    assert [r["controller.lambda1"] for r in _rows(other / "trials.csv")][1:] != \
        [r["controller.lambda1"] for r in runs[0][1:3]]


def test_an_interrupt_keeps_the_finished_trials_and_resume_runs_only_the_rest(tmp_path, fmu_dir, monkeypatch):
    out = tmp_path / "t"
    options = dict(params=["controller.lambda1=5:15"], objectives=["rms_e"], overrides=["simulation.stop=0.3"],
                   fmu_dir=fmu_dir, plot=False, seed=1)
    real, evaluated = tune_module.score, []

    def interrupting(spec, outcomes):
        if outcomes[0].run >= 0:  # a trial (the start's runs are negative)
            evaluated.append(outcomes[0].params)
            if len(evaluated) == 3:
                raise KeyboardInterrupt
        return real(spec, outcomes)

    monkeypatch.setattr(tune_module, "score", interrupting)
    with pytest.raises(KeyboardInterrupt):
        tune(out_dir=out, trials=5, **options)
    rows = _rows(out / "trials.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "interrupted"]
    # a trial a kill left running (asked, never told) is not counted either
    journal = tune_module._Journal(out / tune_module.JOURNAL)
    optuna.load_study(study_name="adcosim-tune", storage=optuna.storages.JournalStorage(journal)).ask()
    journal.close()
    outcome = tune(out_dir=out, trials=5, resume=True, **options)
    assert outcome.ran == 3 and len(evaluated) == 6
    again = _rows(out / "trials.csv")
    assert again[:2] == rows[:2]
    assert [r["status"] for r in again].count("ok") == 5 and len(again) == 7
    with pytest.raises(ScenarioError, match="holds a different tuning"):
        tune(out_dir=out, trials=6, resume=True, **{**options, "seed": 2})


def test_two_objectives_give_a_pareto_front(tmp_path, fmu_dir):
    out = tmp_path / "p"
    outcome = tune(out_dir=out, params=["controller.lambda1=5:15", "controller.K1_1=2:20:log"],
                   objectives=["rms_e", "max_abs_v"], overrides=["simulation.stop=0.3"], fmu_dir=fmu_dir,
                   trials=6, seed=0)
    front = outcome.summary["pareto"]
    assert outcome.summary["sampler"] == "nsga2" and front
    points = [(float(r["rms_e"]), float(r["max_abs_v"])) for r in outcome.rows if r["status"] == "ok"]
    for item in front:
        a = (item["objectives"]["rms_e"], item["objectives"]["max_abs_v"])
        assert not any(b[0] <= a[0] and b[1] <= a[1] and b != a for b in points)
    assert len(front) == sum(1 for p in points if not any(q[0] <= p[0] and q[1] <= p[1] and q != p for q in points))
    assert (out / "tune_pareto.png").is_file() and "## Pareto front" in (out / "report.md").read_text()


def test_pareto_front_keeps_the_non_dominated():
    class T:
        def __init__(self, *values):
            self.values = values

    trials = [T(1, 5), T(2, 2), T(3, 3), T(5, 1), T(2, 2.5)]
    assert [t.values for t in pareto_front(trials)] == [(1, 5), (2, 2), (5, 1)]


def test_a_robust_trial_is_the_aggregate_over_the_same_plants(tmp_path, fmu_dir):
    out = tmp_path / "r"
    vary = ["plant.m2=uniform(2.5,3.5)"]
    outcome = tune(out_dir=out, params=["controller.lambda1=5:15"], objectives=["max_abs_e_last"],
                   overrides=["simulation.stop=0.3"], vary=vary, samples=3, aggregate="mean", fmu_dir=fmu_dir,
                   trials=2, seed=5, plot=False)
    plants = draw(parse_vary(vary), 3, 5)
    for row in outcome.rows:
        values = []
        for plant in plants:
            scenario = load_scenario("paper", overrides=["simulation.stop=0.3",
                                                         f"controller.lambda1={row['controller.lambda1']}",
                                                         f"plant.m2={plant['plant.m2']!r}"], fmus=fmu_dir)
            case = run_case_as_run(CaseSpec(0, "adaptive", (), scenario))
            values.append(max(v for k, v in case.metrics.items() if k.endswith(".max_abs_e_last")))
        assert float(row["max_abs_e_last"]) == float(np.mean(values))
    assert outcome.summary["samples"] == 3 and outcome.summary["aggregate"] == "mean"


def test_diverging_trials_are_failed_with_their_reason_not_a_crash(tmp_path, fmu_dir, capsys):
    out = tmp_path / "d"
    code = cli.main(["tune", "--fmus", str(fmu_dir), "--out", str(out), "--stop", "0.2", "--param",
                     "controller.lambda2=40:60", "--objective", "rms_e", "--trials", "2", "--workers", "1",
                     "--no-plots"])
    assert code == 1 and "no trial finished" in capsys.readouterr().out
    rows = _rows(out / "trials.csv")
    assert [r["status"] for r in rows] == ["diverged", "diverged"] and all("diverged" in r["reason"] for r in rows)
    assert not (out / "best.toml").exists()


def test_integer_parameters_take_whole_numbers_and_constraints_mark_feasibility(tmp_path, fmu_dir):
    text = (SCENARIO_DIR / "paper.toml").read_text().replace('fmu = "AdaptiveController"', 'fmu = "NeuralController"')
    scenario = tmp_path / "neural.toml"
    scenario.write_text(text)
    with pytest.raises(ScenarioError, match="Integer parameter: LOW and HIGH must be whole numbers"):
        tune(scenario, out_dir=tmp_path / "n0", params=["controller.n_hidden=2.5:6"], objectives=["rms_e"],
             fmu_dir=fmu_dir)
    outcome = tune(scenario, out_dir=tmp_path / "n", params=["controller.n_hidden=2:6"], objectives=["rms_e"],
                   constraints=["max_abs_v<=1e-9"], overrides=["simulation.stop=0.1"], fmu_dir=fmu_dir, trials=3,
                   plot=False)
    assert all(r["controller.n_hidden"].isdigit() and 2 <= int(r["controller.n_hidden"]) <= 6 for r in outcome.rows)
    assert {r["feasible"] for r in outcome.rows if r["status"] == "ok"} == {"false"}
    assert outcome.summary["best"]["feasible"] is False
    assert "n_hidden = " in (tmp_path / "n" / "best.toml").read_text()


def test_standalone_cmaes_on_workers_and_a_shaped_plant(tmp_path, fmu_dir):
    fmus = tmp_path / "fmus"
    shutil.copytree(fmu_dir, fmus)  # the standalone builds go beside it
    out = tmp_path / "s"
    assert cli.main(["tune", "three-axes", "--fmus", str(fmus), "--standalone", "--out", str(out), "--stop", "0.3",
                     "--param", "controller.lambda1_1=5:15", "--param", "controller.K1_1=2:20:log",
                     "--objective", "rms_e", "--sampler", "cmaes", "--trials", "4", "--workers", "2",
                     "--no-plots"]) == 0
    rows = _rows(out / "trials.csv")
    assert [r["status"] for r in rows] == ["ok"] * 4
    assert cli.main(["run", str(out / "best.toml"), "--fmus", str(fmus), "--standalone", "--out", str(tmp_path / "re"),
                     "--no-plots"]) == 0
    best = json.loads((out / "summary.json").read_text())["best"]
    assert _worst(tmp_path / "re" / "metrics.json", "rms_e") == best["objectives"]["rms_e"]


def test_a_case_derived_from_the_base_scenario_equals_the_loaded_one(fmu_dir):
    from orchestration.scenario.load import with_parameters

    base = load_scenario("paper", overrides=["simulation.stop=2"], fmus=fmu_dir)
    for overrides in (["plant.m2=3.1"], ["plant.tau1_b=0.2", "controller.lambda1=7.5"], ["controller.K1_1=12"]):
        assert with_parameters(base, overrides) == load_scenario("paper", overrides=["simulation.stop=2", *overrides],
                                                                 fmus=fmu_dir)
    for other in (["plant.u1.deadzone.b_r=0.6"], ["simulation.stop=3"], ['plant.dynamics_form="generic"'], ["x.y=1"]):
        assert with_parameters(base, other) is None  # loaded instead
    with pytest.raises(ScenarioError, match=r"tau1_b\] 0.5 is out of range"):
        with_parameters(base, ["plant.tau1_b=0.5"])
    with pytest.raises(ScenarioError, match="unknown parameter of Manipulator"):
        with_parameters(base, ["plant.nope=1"])


def test_the_progress_line_counts_trials_and_shows_the_best_so_far():
    import io

    from orchestration.studies.tune import TuneProgress

    stream = io.StringIO()
    line = TuneProgress(4, stream=stream, enabled=True)
    line.trial("ok", "rms_e = 0.031")
    line.trial("diverged", "rms_e = 0.031")
    assert line.text().startswith("tune [") and "2/4 trials, 0 failed, 1 diverged" in line.text()
    assert stream.getvalue().endswith("best rms_e = 0.031")


def test_a_scenario_with_an_fmu_by_path_tunes_and_reruns(tmp_path, fmu_dir):
    shutil.copy(fmu_dir / "Manipulator.fmu", tmp_path / "MyArm.fmu")
    scenario = tmp_path / "own.toml"
    scenario.write_text((SCENARIO_DIR / "paper.toml").read_text().replace('fmu = "Manipulator"', 'fmu = "MyArm.fmu"'))
    out = tmp_path / "o"
    outcome = tune(scenario, out_dir=out, params=["plant.m1=1.5:3"], objectives=["max_abs_e_last"],
                   overrides=["simulation.stop=0.3"], fmu_dir=fmu_dir, trials=2, plot=False)
    assert str(tmp_path / "MyArm.fmu") in (out / "best.toml").read_text()
    assert cli.main(["run", str(out / "best.toml"), "--fmus", str(fmu_dir), "--out", str(tmp_path / "re"),
                     "--no-plots"]) == 0
    assert _worst(tmp_path / "re" / "metrics.json", "max_abs_e_last") == \
        outcome.summary["best"]["objectives"]["max_abs_e_last"]


def test_a_journal_cut_mid_line_by_a_kill_opens_without_its_last_line(tmp_path):
    path = tmp_path / tune_module.JOURNAL
    journal = tune_module._Journal(path)
    journal.append_logs([{"op_code": 0, "a": 1}, {"op_code": 1, "b": [2.5, 3]}])
    journal.stream.write('{"op_code": 4, "tru')  # a kill mid-line: the journal is never closed
    journal.stream.flush()
    again = tune_module._Journal(path)
    assert again.read_logs(0) == [{"op_code": 0, "a": 1}, {"op_code": 1, "b": [2.5, 3]}]
    assert again.read_logs(1) == [{"op_code": 1, "b": [2.5, 3]}]
    again.append_logs([{"op_code": 2}])
    again.close()
    assert path.read_text(encoding="utf-8").splitlines()[-1] == '{"op_code":2}'
