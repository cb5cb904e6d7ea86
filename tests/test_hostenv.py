"""``adcosim host-env FMU``: what a C host needs, checked on this machine."""

import subprocess

import pytest
from fmpy import extract

from orchestration.packaging import hostenv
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
    # the recorded home is this Python's: only the library is asked for
    assert [s.split("=", 1)[0] for s in check.settings] == ["export ADCOSIM_LIBPYTHON"]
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


def test_a_library_that_does_not_load_is_not_recommended(built_fmus, tmp_path, monkeypatch, capsys):
    """An empty file where the libpython should be: before, "set these two lines" and exit 0."""
    empty = tmp_path / "libpython3.11.so.1.0"
    empty.write_bytes(b"")
    monkeypatch.setenv("ADCOSIM_LIBPYTHON", str(empty))
    version = hostenv.check_host(built_fmus["Reference"]).lines[2]
    assert "DOES NOT LOAD" in version and "file too short" in version
    monkeypatch.setattr(hostenv, "_python_of", lambda v: (str(empty), "/usr"))
    assert main(["host-env", str(built_fmus["Reference"])]) == 1
    out = capsys.readouterr().out
    assert "does not load" in out and "cannot run the FMU" in out


def test_a_library_of_another_version_is_said_to_differ(built_fmus, tmp_path, monkeypatch):
    from orchestration.packaging.toolchain import find_c_compiler

    source = tmp_path / "fake.c"
    source.write_text('const char *Py_GetVersion(void) { return "3.9.2 (fake)"; }\n')
    fake = tmp_path / "libpython3.9.so.1.0"
    subprocess.run([*find_c_compiler(), "-shared", "-fPIC", "-o", str(fake), str(source)], check=True)
    monkeypatch.setenv("ADCOSIM_LIBPYTHON", str(fake))
    check = hostenv.check_host(built_fmus["Reference"])
    assert any("VERSIONS DIFFER: it is Python 3.9.2" in line for line in check.lines), check.lines
    assert [s.split("=", 1)[0] for s in check.settings] == ["export ADCOSIM_LIBPYTHON"]  # the home is set


def test_host_env_takes_a_model_identifier(fmu_dir, capsys):
    assert main(["host-env", "Manipulator", "--fmus", str(fmu_dir)]) == 0
    assert "FMU Manipulator" in capsys.readouterr().out
    assert main(["host-env", "Nope", "--fmus", str(fmu_dir)]) == 2
