"""Provenance: the resolved scenario re-runs to the same results bit for bit, run.json says what
produced a result, --version, --fmu-log, --quiet, --verbose and --format on the command line."""

import hashlib
import json
import math
import subprocess
import sys
import tomllib

import pytest

from orchestration.reporting import provenance
from orchestration.build import FINGERPRINT_FILE, installed_version
from orchestration.studies.commands import run_one


def adcosim(*args):
    return subprocess.run([sys.executable, "-m", "orchestration", *map(str, args)],
                          capture_output=True, text=True, timeout=600)


# -- the TOML writer, without FMUs ----------------------------------------------------------

@pytest.mark.parametrize("text", ['plain', 'quote " and backslash \\ ', "new\nline\ttab\r", "unicode τ₁ ‖Ŵ‖",
                                  "control \x01\x1f\x7f", "", "0.2 + 0.1*sin(t)"])
def test_strings_round_trip_through_tomllib(text):
    assert tomllib.loads(f"x = {provenance._value(text)}")["x"] == text


@pytest.mark.parametrize("number", [0.0, -0.0, 1e-3, 5e-4, 0.1 + 0.2, 1e300, -2.5e-310, 20.0, math.pi, 7, -3, True])
def test_numbers_round_trip_exactly(number):
    back = tomllib.loads(f"x = {provenance._value(number)}")["x"]
    assert back == number and type(back) is type(number)
    if isinstance(number, float):
        assert math.copysign(1.0, back) == math.copysign(1.0, number)


def test_inline_tables_and_keys_round_trip():
    value = [{"type": "delay", "tau": "0.01 + 0.005*sin(2*t)", "max_delay": 0.02}, {"type": "gain", "k": 2}]
    assert tomllib.loads(f"e = {provenance._value(value)}")["e"] == value
    assert tomllib.loads(f"{provenance._key('a b')} = 1") == {"a b": 1}


# -- the resolved scenario re-runs bit for bit ----------------------------------------------

@pytest.mark.fmu
@pytest.mark.parametrize("scenario, controller, sets", [
    ("paper", None, ["plant.m2=3.5", "controller.lambda1=7.5"]),
    ("paper", "neural", []),
    ("paper-external-delay", None, []),
    ("paper-deadzone-fmu", None, ["deadzone.b1r=0.75"]),
])
def test_resolved_scenario_reruns_to_the_same_results(tmp_path, fmu_dir, scenario, controller, sets):
    first = tmp_path / "first"
    args = ["run", scenario, "--stop", "0.4", "--out", first, "--fmus", fmu_dir, "--no-plots"]
    args += ["--controller", controller] if controller else []
    for s in sets:
        args += ["--set", s]
    proc = adcosim(*args)
    assert proc.returncode == 0, proc.stderr
    resolved = first / "scenario.toml"
    text = resolved.read_text()
    for s in sets:
        key, _, value = s.partition("=")
        assert f"{key.partition('.')[2]} = {value}" in text
    again = adcosim("run", resolved, "--out", tmp_path / "again", "--fmus", fmu_dir, "--no-plots")
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "again" / "results.csv").read_bytes() == (first / "results.csv").read_bytes()
    # and the re-run's own resolved scenario is the same scenario
    def body(path):
        return [line for line in path.read_text().splitlines() if not line.startswith("#")]
    assert body(tmp_path / "again" / "scenario.toml") == body(resolved)


@pytest.mark.fmu
def test_run_json_records_command_overrides_parameters_versions_fmus_times_host(tmp_path, fmu_dir):
    out = tmp_path / "run"
    run_one("paper", controller="pd", overrides=["controller.Kp1=120", "simulation.stop=0.2"], out_dir=out,
            fmu_dir=fmu_dir, plot=False)
    record = json.loads((out / "run.json").read_text())
    assert record["overrides"] == ["controller.Kp1=120", "simulation.stop=0.2"]
    assert record["parameters"]["controller"]["Kp1"] == 120.0
    assert record["parameters"]["plant"]["m2"] > 0          # defaults from the model description too
    assert record["simulation"]["stop"] == 0.2
    for name in ("python", "adcosim", "fmpy", "pythonfmu", "numpy"):
        assert record["versions"][name], name
    for name, fmu in record["fmus"].items():
        data = open(fmu["fmu"], "rb").read()
        assert fmu["sha256"] == hashlib.sha256(data).hexdigest()
        assert fmu["source_fingerprint"] == (fmu_dir / FINGERPRINT_FILE).read_text().strip()
    assert record["start_utc"] <= record["end_utc"] and record["wall_time_s"] > 0
    assert record["host"] and record["command"]
    from orchestration.cosim.native_steps import unavailable_reason

    reason = unavailable_reason()
    assert record["master_loop"] == ("C step runner" if reason is None else f"Python body: {reason}")
    assert (out / "scenario.toml").is_file()


# -- command-line options -------------------------------------------------------------------

def test_version():
    proc = adcosim("--version")
    assert proc.returncode == 0
    assert proc.stdout.startswith("adcosim 0.") and "fmpy" in proc.stdout and "pythonfmu" in proc.stdout


@pytest.mark.fmu
def test_fmu_log_records_every_message_with_time_instance_and_category(tmp_path, fmu_dir):
    log = tmp_path / "fmu.log"
    proc = adcosim("run", "--controller", "pd", "--set", "controller.Kp1=1e6", "--set", "controller.Kd1=1e5",
                   "--stop", "2", "--out", tmp_path / "out", "--fmus", fmu_dir, "--fmu-log", log)
    assert proc.returncode == 1, proc.stderr
    lines = log.read_text().splitlines()
    assert lines[0] == "time\tinstance\tstatus\tcategory\tmessage"
    rows = [line.split("\t") for line in lines[1:]]
    failing = [r for r in rows if r[2] in ("Error", "Discard")]  # the controller's -inf output, the first
    assert failing, lines
    time, instance, status, category, message = failing[0]
    assert 0 < float(time) < 2 and category and message
    # the time is the step an FMU refused, as the error message says
    assert f"at t = {float(time):g}" in proc.stderr or f"t = {time}" in proc.stderr or time in proc.stderr
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert record["master_loop"] == "Python body: the FMU log tracks each step's time"


@pytest.mark.fmu
def test_fmu_log_replaces_only_a_log_adcosim_wrote(tmp_path, fmu_dir):
    """``--fmu-log FILE`` over a user's file is refused, the file untouched (``--force`` takes it
    over); a refused command writes no log; adcosim's own log is replaced by the next run."""
    mine, log = tmp_path / "notes.txt", tmp_path / "fmu.log"
    mine.write_text("my notes\n")
    run = ("run", "--stop", "0.05", "--no-plots", "--fmus", fmu_dir)
    proc = adcosim(*run, "--out", tmp_path / "a", "--fmu-log", mine)
    assert proc.returncode == 2 and "--fmu-log" in proc.stderr and "adcosim did not write" in proc.stderr, proc.stderr
    assert mine.read_text() == "my notes\n" and not (tmp_path / "a").exists()
    proc = adcosim(*run, "--out", tmp_path / "b", "--fmu-log", log, "--set", "plant.m2=-1")
    assert proc.returncode == 2 and not log.exists(), proc.stderr
    for out in ("c", "d"):  # written, then replaced: it is adcosim's
        proc = adcosim(*run, "--out", tmp_path / out, "--fmu-log", log)
        assert proc.returncode == 0, proc.stderr
        assert log.read_text().startswith("time\tinstance\tstatus\tcategory\tmessage\n")
    proc = adcosim(*run, "--out", tmp_path / "e", "--fmu-log", mine, "--force")
    assert proc.returncode == 0 and mine.read_text().startswith("time\t"), proc.stderr


@pytest.mark.fmu
def test_quiet_prints_nothing_and_verbose_lists_files(tmp_path, fmu_dir):
    quiet = adcosim("run", "--stop", "0.2", "--out", tmp_path / "q", "--fmus", fmu_dir, "--no-plots", "--quiet")
    assert quiet.returncode == 0 and quiet.stdout == "" and quiet.stderr == ""
    verbose = adcosim("--verbose", "run", "--stop", "0.2", "--out", tmp_path / "v", "--fmus", fmu_dir, "--no-plots")
    assert verbose.returncode == 0, verbose.stderr
    assert str(tmp_path / "v" / "run.json") in verbose.stdout
    both = adcosim("run", "--quiet", "--verbose")
    assert both.returncode == 2 and "not allowed with" in both.stderr


@pytest.mark.fmu
def test_format_selects_the_figure_files(tmp_path, fmu_dir):
    out = tmp_path / "out"
    proc = adcosim("run", "--stop", "0.3", "--out", out, "--fmus", fmu_dir, "--format", "svg,pdf", "--format", "svg")
    assert proc.returncode == 0, proc.stderr
    suffixes = {p.suffix for p in out.iterdir() if p.stem == "tracking_error"}
    assert suffixes == {".svg", ".pdf"}
    assert not list(out.glob("*.png"))
    assert {p.stem for p in out.glob("*.svg")} >= {"tracking_error", "control", "weights", "sliding", "tracking",
                                                   "deadzone", "delays"}
    bad = adcosim("run", "--stop", "0.3", "--out", tmp_path / "bad", "--fmus", fmu_dir, "--format", "jpg")
    assert bad.returncode == 2 and "allowed: png, svg, pdf" in bad.stderr and not (tmp_path / "bad").exists()


@pytest.mark.fmu
def test_compare_records_when_each_run_ran_and_the_study(tmp_path, fmu_dir):
    from orchestration.studies.commands import compare

    out = tmp_path / "cmp"
    compare("paper", out_dir=out, controllers=("adaptive", "pd"), overrides=["simulation.stop=0.2"],
            fmu_dir=fmu_dir, plot=False)
    study = json.loads((out / "run.json").read_text())
    runs = [json.loads((out / c / "run.json").read_text()) for c in ("adaptive", "pd")]
    assert study["study"] == "compare" and study["overrides"] == ["simulation.stop=0.2"]
    assert study["start_utc"] <= runs[0]["start_utc"] <= runs[0]["end_utc"] <= runs[1]["start_utc"]
    assert runs[1]["end_utc"] <= study["end_utc"]
    assert tomllib.loads((out / "pd" / "scenario.toml").read_text())["component"][1]["fmu"] == "PDController"


def test_versions_are_the_installed_distributions(tmp_path, monkeypatch):
    """Read from the dist-info folder names, as importlib.metadata reads them (which it no
    longer imports at start-up); an unusual layout falls back to importlib.metadata."""
    from importlib import metadata

    recorded = provenance.versions()
    for name in provenance.PACKAGES:
        try:
            expected = metadata.version(name)
        except metadata.PackageNotFoundError:
            expected = None
        assert recorded[name] == expected, name
    fake = tmp_path / "site"
    (fake / "Made_Up-2.5.1.dist-info").mkdir(parents=True)
    monkeypatch.syspath_prepend(str(fake))
    assert installed_version("made-up") == "2.5.1"
    assert installed_version("made") is None
