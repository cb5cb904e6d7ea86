"""Property tests of the command line (hypothesis): random commands, options and states of the
output folder never give a traceback, end with a known exit code, and never delete or change a
file adcosim did not write (principle 15). Bounded: short runs, no figures, one worker."""

import contextlib
import io
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestration.cli import main

pytestmark = pytest.mark.fmu

VALUES = {
    "--stop": ["0.02", "-1", "nan", "1e400", "x"],
    "--step": ["0.001", "0", "-1e-3", "1e-12"],
    "--master": ["jacobi", "newton"],
    "--controller": ["pd", "bogus"],
    "--set": ["plant.m1=6", "plant.zz=1", "controller.lambda1=abc", "controller.lambda1=10,5"],
    "--output-interval": ["1", "0", "99999999999999999999"],
    "--checkpoint-every": ["0.005", "-1", "x"],
    "--workers": ["1", "0", "-3"],
    "--scheduler": ["garbage", "tcp://127.0.0.1:1"],
    "--samples": ["1", "0", "1000000000000"],
    "--vary": ["plant.m2=uniform(2.5,3.5)", "plant.m2=beta(1)", "nope"],
    "--controllers": ["pd", "adaptive,bogus"],
    "--format": ["png", "gif"],
}
COMMANDS = {
    "run": ["--stop", "--step", "--master", "--controller", "--set", "--output-interval", "--checkpoint-every",
            "--force", "--format"],
    "sweep": ["--stop", "--set", "--workers", "--scheduler", "--resume", "--force"],
    "compare": ["--stop", "--controllers", "--workers", "--force"],
    "montecarlo": ["--stop", "--samples", "--vary", "--workers", "--resume", "--controllers", "--force"],
    "resume": ["--format"],
    "export": ["--stop", "--set", "--force"],
}
FOREIGN = {"results.csv": "mine", "metrics.json": "{}", "runs.csv": "a,b\n1,2\n", "tracking.png": "not a png",
           "checkpoint.json": "{]", "scenario.toml": "x = 1", "summary.json": "[]"}
NOTES = "notes.txt"


@st.composite
def invocations(draw):
    command = draw(st.sampled_from(sorted(COMMANDS)))
    options = draw(st.lists(st.sampled_from(COMMANDS[command]), max_size=3, unique=True))
    args = []
    for option in options:
        args.append(option)
        if option in VALUES:  # the first value is a valid one: drawn half of the time
            args.append(draw(st.one_of(st.just(VALUES[option][0]), st.sampled_from(VALUES[option]))))
    state = draw(st.sampled_from(["foreign", "absent", "empty", "foreign", "a file", "an earlier run"]))
    return command, args, state


@pytest.fixture(scope="module")
def earlier_run(fmu_dir, tmp_path_factory):
    """A folder adcosim wrote (a short checkpointed run, interrupted by nothing)."""
    out = tmp_path_factory.mktemp("earlier") / "out"
    assert main(["run", "paper", "--stop", "0.02", "--no-plots", "--out", str(out), "--fmus", str(fmu_dir), "-q"]) == 0
    return out


def _prepare(folder: Path, state: str, earlier: Path) -> dict[str, str]:
    """Lay out the folder; the files adcosim did not write, with their content."""
    if state == "a file":
        folder.write_text("a file, not a folder")
        return {}
    if state == "absent":
        return {}
    if state == "an earlier run":
        shutil.copytree(earlier, folder, copy_function=shutil.copy2)  # times kept: still adcosim's
    else:
        folder.mkdir()
    theirs = {NOTES: "my notes"}
    if state == "foreign":
        theirs.update(FOREIGN)
    for name, text in theirs.items():
        (folder / name).write_text(text)
    return theirs


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(invocations())
def test_random_commands_never_trace_back_nor_touch_foreign_files(fmu_dir, earlier_run, invocation):
    command, args, state = invocation
    root = Path(tempfile.mkdtemp(prefix="adcosim-cli-prop-"))
    try:
        out = root / "out"
        theirs = _prepare(out, state, earlier_run)
        if command == "resume":
            argv = ["resume", str(out), *args]
        elif command == "export":
            argv = ["export", "paper", "--osp", str(out), "--fmus", str(fmu_dir), *args]
        else:
            argv = [command, "paper", *args, "--out", str(out), "--fmus", str(fmu_dir), "--no-plots"]
            if command != "run" and "--workers" not in args:
                argv += ["--workers", "1"]
            if "--stop" not in args:
                argv += ["--stop", "0.02"]
        stderr = io.StringIO()
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse's own usage errors
                code = exc.code
        text = stderr.getvalue()
        assert "Traceback" not in text and "internal error" not in text, (argv, text)
        assert code in (0, 1, 2), (argv, code, text)
        if code == 2:
            assert text.strip(), argv
        force = "--force" in argv
        for name, content in theirs.items():
            if force and name != NOTES:
                continue  # --force: adcosim may replace them
            assert (out / name).is_file() and (out / name).read_text() == content, (argv, name, text)
        if state == "a file":
            assert out.read_text() == "a file, not a folder"
    finally:
        shutil.rmtree(root, ignore_errors=True)
