"""``adcosim host-env FMU``: what a C host needs, checked on this machine."""

import subprocess

import pytest
from fmpy import extract

from orchestration import hostenv
from orchestration.cli import main
from orchestration.cosim.model_description import model_description

pytestmark = pytest.mark.fmu


def test_recorded_python_needs_nothing(built_fmus, capsys):
    assert main(["host-env", str(built_fmus["AdaptiveController"])]) == 0
    out = capsys.readouterr().out
    assert "nothing to set" in out and "glibc" in out and "Python 3." in out


def test_printed_lines_make_a_broken_host_run(built_fmus, c_host):
    path = built_fmus["Reference"]
    check = hostenv.check_host(path, environ={"ADCOSIM_LIBPYTHON": "/nonexistent/libpython.so"})
    assert check.runnable and any("MISSING" in line for line in check.lines)
    assert [s.split("=", 1)[0] for s in check.settings] == ["export ADCOSIM_LIBPYTHON", "export ADCOSIM_PYTHONHOME"]
    md = model_description(path)
    spec = f"r=Reference:{extract(str(path))}:{md.guid}"
    settings = [s.removeprefix("export ") for s in check.settings]
    bare = ["env", "-i", "PATH=/usr/bin:/bin", "ADCOSIM_LIBPYTHON=/nonexistent/libpython.so"]
    broken = subprocess.run([*bare, str(c_host), "instantiate", spec], capture_output=True, text=True, timeout=60)
    fixed = subprocess.run([*bare, *settings, str(c_host), "instantiate", spec], capture_output=True, text=True,
                           timeout=60)
    assert broken.returncode == 1 and fixed.returncode == 0, fixed.stderr


def test_too_old_glibc_is_reported(built_fmus, monkeypatch, capsys):
    monkeypatch.setattr(hostenv, "_glibc_version", lambda: (2, 17))
    assert main(["host-env", str(built_fmus["Reference"])]) == 1
    assert "TOO OLD" in capsys.readouterr().out


def test_not_an_fmu_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "x.fmu"
    bad.write_text("not a zip")
    assert main(["host-env", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "x.fmu" in err and "Traceback" not in err
