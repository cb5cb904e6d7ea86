"""What a hostile user finds in the folders, the workers, the checkpoints and the caches (issue 25),
through the real command line in subprocesses: one test per case, each failing before the fix.

A *victim* is a file outside ``--out`` that a planted link points to: it must keep its bytes. A
planted FIFO must not hang a command (every command here has a timeout).
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings

import pytest

from orchestration.outputs.folder import LOCK, MANIFEST
from test_data_safety import snapshot
from test_reliability import _env, lines, start, wait_for

pytestmark = pytest.mark.fmu

TIMEOUT = 60


def adcosim(tmp_path, *args, env=None, timeout=TIMEOUT):
    base, _ = _env(tmp_path)
    try:
        return subprocess.run([sys.executable, "-m", "orchestration", *map(str, args)], env={**base, **(env or {})},
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"adcosim {' '.join(map(str, args))} hung (a FIFO blocked it?)")


def refused_in_one_line(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(lines(proc.stderr)) == 1, proc.stderr
    for needle in needles:
        assert needle in proc.stderr, proc.stderr
    return proc.stderr


def plant(path, kind, victim):
    """A symbolic link to ``victim`` or a FIFO at ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if kind == "link":
        path.symlink_to(victim)
    else:
        os.mkfifo(path)


@pytest.fixture
def victim(tmp_path):
    path = tmp_path / "victim.txt"
    path.write_text("the user's own file\n")
    return path


RUN = ("run", "paper", "--stop", "0.05", "--no-plots")


# -- 1. never through a link, never blocked ------------------------------------------------------

@pytest.mark.parametrize("kind", ["link", "fifo"])
@pytest.mark.parametrize("name", [LOCK, MANIFEST, "results.csv.part", "metrics.json", "run.json", "checkpoint.json",
                                  "tracking_error.png"])
def test_a_link_or_fifo_in_place_of_a_run_file_is_refused_naming_it(tmp_path, fmu_dir, victim, name, kind):
    out = tmp_path / "out"
    plant(out / name, kind, victim)
    proc = adcosim(tmp_path, *RUN, "--out", out, "--fmus", fmu_dir, "--force")  # --force takes over files, not these
    line = refused_in_one_line(proc, str(out / name), "a symbolic link" if kind == "link" else "a FIFO")
    assert "not a regular file" in line
    assert victim.read_text() == "the user's own file\n"
    assert os.path.islink(out / name) if kind == "link" else not os.path.isfile(out / name)


@pytest.mark.parametrize("kind", ["link", "fifo"])
def test_a_link_or_fifo_in_place_of_a_study_table_is_refused(tmp_path, fmu_dir, victim, kind):
    out = tmp_path / "out"
    plant(out / "runs.csv", kind, victim)
    proc = adcosim(tmp_path, "sweep", "--set", "controller.lambda1=10,5", "--stop", "0.05", "--out", out, "--fmus",
                   fmu_dir, "--workers", "1", "--no-plots", "--force")
    refused_in_one_line(proc, str(out / "runs.csv"))
    assert victim.read_text() == "the user's own file\n"


def test_a_linked_case_folder_is_not_written_into_and_a_fifo_in_its_place_is_refused(tmp_path, fmu_dir):
    args = ("montecarlo", "paper", "--samples", "1", "--vary", "plant.m2=uniform(2.5,3.5)", "--controllers", "pd",
            "--keep-traces", "--stop", "0.05", "--fmus", fmu_dir, "--workers", "1", "--no-plots")
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    elsewhere.mkdir()
    out.mkdir()
    (out / "cases").symlink_to(elsewhere, target_is_directory=True)
    refused_in_one_line(adcosim(tmp_path, *args, "--out", out), str(out / "cases"), "a symbolic link")
    assert os.listdir(elsewhere) == []
    fifo = tmp_path / "fifo"
    (fifo / "cases").mkdir(parents=True)
    os.mkfifo(fifo / "cases" / "run0-pd")
    refused_in_one_line(adcosim(tmp_path, *args, "--out", fifo), str(fifo / "cases" / "run0-pd"))


def test_a_fifo_as_the_fmu_log_does_not_hang(tmp_path, fmu_dir):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "fmu.log")
    proc = adcosim(tmp_path, *RUN, "--out", out / "run", "--fmus", fmu_dir, "--fmu-log", out / "fmu.log", "--force")
    refused_in_one_line(proc, str(out / "fmu.log"), "a FIFO")


@pytest.mark.parametrize("kind", ["link", "fifo"])
def test_a_link_or_fifo_as_a_cache_lock_is_refused_and_a_fifo_record_is_set_aside(tmp_path, fmu_dir, victim,
                                                                                   kind):
    cache = tmp_path / "cache"
    env = {"ADCOSIM_CACHE": str(cache)}
    assert adcosim(tmp_path, *RUN, "--out", tmp_path / "a", "--fmus", fmu_dir, env=env).returncode == 0
    lock = sorted(cache.glob("*.lock"))[0]
    record = cache / f"{lock.stem}.json"
    # a FIFO (or a link) as a record: set aside, the FMU extracted again, the run goes on
    record.unlink()
    plant(record, kind, victim)
    proc = adcosim(tmp_path, *RUN, "--out", tmp_path / "b", "--fmus", fmu_dir, env=env)
    assert proc.returncode == 0, proc.stderr
    assert record.is_file() and not record.is_symlink() and victim.read_text() == "the user's own file\n"
    how = json.loads((tmp_path / "b" / "run.json").read_text())
    assert "set aside" in json.dumps(how)
    # a link or FIFO as the entry's lock: refused, naming it
    lock.unlink()
    plant(lock, kind, victim)
    proc = adcosim(tmp_path, *RUN, "--out", tmp_path / "c", "--fmus", fmu_dir, env=env)
    refused_in_one_line(proc, str(lock))
    assert victim.read_text() == "the user's own file\n"


# -- 2. workers die with their parent -------------------------------------------------------------

def _descendants(pid):
    children = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as stream:
                    ppid = int(stream.read().rpartition(")")[2].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as stream:
            return stream.read().rpartition(")")[2].split()[0] != "Z"
    except OSError:
        return False


def test_workers_die_with_a_killed_parent_and_the_study_resumes(tmp_path, fmu_dir):
    out = tmp_path / "out"
    args = ("montecarlo", "paper", "--samples", "40", "--vary", "plant.m2=uniform(2.5,3.5)", "--controllers", "pd",
            "--stop", "3", "--out", out, "--fmus", fmu_dir, "--workers", "2", "--no-plots")
    parent = start(tmp_path, *args)
    workers = []
    try:
        assert wait_for(lambda: (out / "runs.csv").is_file() and (out / "runs.csv").read_text().count("\n") >= 2,
                        timeout=120), parent.communicate()
        workers = _descendants(parent.pid)
        assert workers
        parent.kill()  # SIGKILL, the parent alone
        parent.communicate()
        assert wait_for(lambda: not any(_alive(w) for w in workers), timeout=10), \
            [w for w in workers if _alive(w)]
    finally:
        for w in workers + _descendants(parent.pid):  # none left, unless the test failed
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    proc = adcosim(tmp_path, *args, "--resume", timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "took over the lock" in proc.stderr and "Traceback" not in proc.stderr
    assert (out / "runs.csv").read_text().count("\n") == 41 and not (out / LOCK).exists()


def test_a_lock_held_for_a_dead_holder_is_taken_over_in_one_line(tmp_path, fmu_dir):
    """The lock file names a process that no longer runs, but a descendant it left (an older
    adcosim's worker) still holds the lock: taken over."""
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", "import os, sys, time\n"
                               "from orchestration.outputs.folder import FolderLock\n"
                               f"lock = FolderLock({str(out)!r}).__enter__()\n"
                               "fd = os.dup(lock._fd)\n"  # as a forked worker of an older adcosim held it
                               "if os.fork():\n    os._exit(0)\n"
                               "print(os.getpid(), flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    orphan = int(holder.stdout.readline())
    try:
        holder.wait()
        proc = adcosim(tmp_path, *RUN, "--out", out, "--fmus", fmu_dir)
        assert proc.returncode == 0, proc.stderr
        assert len(lines(proc.stderr)) == 1 and "took over the lock of process" in proc.stderr, proc.stderr
    finally:
        holder.stdout.close()
        os.kill(orphan, signal.SIGKILL)


# -- 3. checkpoints checked as a whole ---------------------------------------------------------------

@pytest.fixture(scope="module")
def interrupted(tmp_path_factory, fmu_dir):
    """A run interrupted (SIGINT) with its checkpoint: the folder, copied by each test."""
    tmp = tmp_path_factory.mktemp("interrupted")
    out = tmp / "out"
    proc = start(tmp, "run", "paper", "--stop", "30", "--checkpoint-every", "0.5", "--out", out, "--fmus", fmu_dir,
                 "--no-plots")
    assert wait_for(lambda: (out / "checkpoint.json").exists()), proc.communicate()
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=120)
    assert proc.returncode == 130
    return out


def _copy(interrupted, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(interrupted, out)
    return out, json.loads((out / "checkpoint.json").read_text())


def _edit_offset(data, out):
    data["writer"]["offset"] -= 3  # inside the last row
    return "writer.offset"


def _edit_rows(data, out):
    data["writer"]["rows"] -= 1
    data["metrics"]["pending"] = data["metrics"]["pending"][:-1] or data["metrics"]["pending"]
    return "writer.rows" if data["metrics"]["pending"] else "metrics.rows"


def _edit_time(data, out):
    data["time"] += 0.25
    return "time"


def _edit_header(data, out):
    text = (out / "results.csv").read_bytes()
    (out / "results.csv").write_bytes(text.replace(b"time,", b"tima,", 1))
    st = (out / "results.csv").stat()
    with open(out / MANIFEST, "a") as stream:  # as if adcosim wrote it (rows of another run)
        stream.write(f"results.csv\t{st.st_size}:{st.st_mtime_ns}\n")
    return "header"


def _edit_state(data, out):
    name = sorted(data["slaves"])[0]
    data["slaves"][name] = "!" * 4000
    return f"slaves.{name}"


def _edit_garbage_state(data, out):
    import base64

    name = sorted(data["slaves"])[0]
    data["slaves"][name] = base64.b64encode(os.urandom(3000)).decode()  # the FMU's own check refuses it
    return f"slaves.{name}"


def _edit_missing_state(data, out):
    del data["slaves"][sorted(data["slaves"])[0]]
    return "slaves"


def _edit_last_time(data, out):
    data["metrics"]["last_time"] = data["metrics"]["last_time"] + 1.0
    return "metrics.last_time"


@pytest.mark.parametrize("edit", [_edit_offset, _edit_rows, _edit_time, _edit_header, _edit_state,
                                  _edit_garbage_state, _edit_missing_state, _edit_last_time],
                         ids=lambda f: f.__name__[6:])
def test_a_checkpoint_whose_fields_disagree_is_refused_naming_the_field_and_nothing_is_cut(
        tmp_path, interrupted, edit):
    out, data = _copy(interrupted, tmp_path)
    key = edit(data, out)
    (out / "checkpoint.json").write_text(json.dumps(data))
    before = snapshot(out)
    line = refused_in_one_line(adcosim(tmp_path, "resume", out), f"[{key}]")
    assert len(line) < 600, line  # a state is summarised, not dumped
    after = snapshot(out)
    after.pop(MANIFEST), before.pop(MANIFEST)  # (the states are the FMUs' to check: adopted by then)
    assert after == before  # not a byte cut, not a file renamed


# -- 4. the checkout is never an output folder -----------------------------------------------------

@pytest.mark.parametrize("marker", ["pyproject", "git"])
def test_a_checkout_is_found_from_its_own_markers(tmp_path, fmu_dir, marker):
    checkout = tmp_path / "checkout"
    (checkout / "docs").mkdir(parents=True)
    if marker == "pyproject":
        (checkout / "pyproject.toml").write_text('[project]\nname = "adcosim"\nversion = "0.1.0"\n')
    else:
        (checkout / ".git").mkdir()
        (checkout / "orchestration").mkdir()
        (checkout / "orchestration" / "cli.py").write_text("")
    for target in (checkout / "docs", checkout / "docs" / "figures"):
        refused_in_one_line(adcosim(tmp_path, *RUN, "--out", target, "--fmus", fmu_dir), "adcosim's own sources")
    if marker == "pyproject":
        refused_in_one_line(adcosim(tmp_path, *RUN, "--out", checkout, "--fmus", fmu_dir), "checkout")
    assert os.listdir(checkout / "docs") == []
    proc = adcosim(tmp_path, *RUN, "--out", checkout / "results" / "a", "--fmus", fmu_dir)
    assert proc.returncode == 0, proc.stderr


# -- 5. nothing left behind ------------------------------------------------------------------------

def test_a_completed_resume_removes_a_killed_runs_temporary_checkpoint(tmp_path, interrupted):
    out, _ = _copy(interrupted, tmp_path)
    leftover = out / ".checkpoint.json.abc123.tmp"
    leftover.write_bytes(b"x" * 100000)
    with open(out / MANIFEST, "a") as stream:  # as the killed run's atomic write recorded it
        stream.write(f"{leftover.name}\t-\n")
    mine = out / ".my-notes.tmp"
    mine.write_text("not adcosim's")
    proc = adcosim(tmp_path, "resume", out, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert not leftover.exists() and mine.read_text() == "not adcosim's"


def test_a_killed_builds_temporary_folders_are_removed_by_the_next_build(tmp_path):
    from orchestration.outputs.folder import TEMPORARY_MARKER

    out = tmp_path / "standalone"
    _, tmp = _env(tmp_path)
    proc = start(tmp_path, "build", "--standalone", "--out", out)
    def leftovers():
        return {where: [p for p in where.glob(pattern) if (p / TEMPORARY_MARKER).exists()]
                for where, pattern in ((out, ".*-*"), (tmp, "adcosim-*"))}

    assert wait_for(lambda: out.is_dir() and all(leftovers().values()), timeout=120), proc.communicate()
    proc.kill()  # while it compiles: its folder in --out and the compiler's in the temporary folder
    proc.communicate()
    assert all(leftovers().values())
    proc = adcosim(tmp_path, "build", "--standalone", "--out", out, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert not any(leftovers().values())


# -- 6. one line, the right name, the same limits ----------------------------------------------------

def test_a_scenarios_own_bad_step_is_blamed_on_its_step_not_on_stop(tmp_path, fmu_dir):
    from orchestration.scenario.load import scenario_path

    scenario = tmp_path / "coarse.toml"
    scenario.write_text(scenario_path("paper").read_text().replace("step = 1e-3", "step = 0.3"))
    line = refused_in_one_line(adcosim(tmp_path, "run", scenario, "--stop", "0.5", "--out", tmp_path / "o",
                                       "--fmus", fmu_dir), f"{scenario}: [simulation.step]")
    assert "--stop" not in line
    # a --stop that is no multiple of the file's own (good) step is still the option's fault
    refused_in_one_line(adcosim(tmp_path, *RUN[:2], "--stop", "0.0015", "--out", tmp_path / "o", "--fmus", fmu_dir),
                        "--stop: [simulation.stop]")


MC = ("montecarlo", "paper", "--samples", "1", "--controllers", "pd", "--stop", "0.05", "--workers", "1",
      "--no-plots")


def test_a_repeated_vary_key_is_refused(tmp_path, fmu_dir):
    proc = adcosim(tmp_path, *MC, "--vary", "plant.m2=uniform(2.5,3.5)", "--vary", "plant.m2=uniform(3,4)",
                   "--out", tmp_path / "o", "--fmus", fmu_dir)
    refused_in_one_line(proc, "--vary", "plant.m2 is varied twice")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("dist", ["lognormal(709, 1)", "uniform(-1e308, 1e308)"])
def test_a_distribution_beyond_the_double_range_is_one_line_without_a_numpy_warning(tmp_path, fmu_dir, dist):
    proc = adcosim(tmp_path, *MC, "--vary", f"plant.m2={dist}", "--out", tmp_path / "o", "--fmus", fmu_dir,
                   env={"PYTHONWARNINGS": "default"})
    line = refused_in_one_line(proc, "[plant.m2]", "beyond the double range")
    assert "Warning" not in line


def _rewrite(source, target, change):
    """``source`` (an FMU) stored member by member into ``target``, then ``change(bytearray, zipinfo of the
    library)`` applied to its bytes."""
    import zipfile

    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_STORED) as out:
        for info in src.infolist():
            out.writestr(info.filename, src.read(info))
    with zipfile.ZipFile(target) as z:
        info = next(i for i in z.infolist() if i.filename.endswith(".so"))
    data = bytearray(target.read_bytes())
    change(data, info)
    target.write_bytes(bytes(data))


def _duplicate(data, info):
    import io
    import zipfile

    stream = io.BytesIO(bytes(data))
    with zipfile.ZipFile(stream, "a") as z, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "Duplicate name": what the test makes
        z.writestr(info.filename, z.read(info.filename))  # the same bytes again: which one is read is a guess
    data[:] = stream.getvalue()


def _bad_crc(data, info):
    data[info.header_offset + 30 + len(info.filename) + len(info.extra) + 1000] ^= 0xFF


def _wrong_sizes(data, info):
    import struct

    at = data.find(b"PK\x01\x02")
    while at >= 0:
        length = struct.unpack("<H", data[at + 28:at + 30])[0]
        if bytes(data[at + 46:at + 46 + length]).decode() == info.filename:
            data[at + 20:at + 28] = struct.pack("<II", info.file_size - 100, info.file_size - 100)
            return
        at = data.find(b"PK\x01\x02", at + 4)
    raise AssertionError("no central directory entry")


@pytest.mark.parametrize("damage", [_duplicate, _bad_crc, _wrong_sizes], ids=lambda f: f.__name__[1:])
def test_a_malformed_fmu_archive_is_one_line_exit_2(tmp_path, fmu_dir, damage):
    from orchestration.scenario.load import scenario_path

    fmu = tmp_path / "Reference.fmu"
    _rewrite(fmu_dir / "Reference.fmu", fmu, damage)
    scenario = tmp_path / "s.toml"
    scenario.write_text(scenario_path("paper").read_text().replace('fmu = "Reference"', f'fmu = "{fmu}"'))
    refused_in_one_line(adcosim(tmp_path, "run", scenario, "--stop", "0.05", "--no-plots", "--out", tmp_path / "o",
                                "--fmus", fmu_dir, env={"ADCOSIM_CACHE": str(tmp_path / "cache")}), str(fmu))


def test_host_env_refuses_an_fmu_whose_library_is_a_script(tmp_path, fmu_dir):
    import zipfile

    fmu = tmp_path / "Reference.fmu"
    with zipfile.ZipFile(fmu_dir / "Reference.fmu") as src, zipfile.ZipFile(fmu, "w") as out:
        for info in src.infolist():
            script = info.filename == "binaries/linux64/Reference.so"
            out.writestr(info.filename, b"#!/bin/sh\necho hello\n" if script else src.read(info))
    refused_in_one_line(adcosim(tmp_path, "host-env", fmu), "binaries/linux64/Reference.so",
                        "not a loadable shared library", "a script")


def test_a_number_beyond_the_double_range_is_refused_alike_by_both_builds(tmp_path, fmu_dir):
    refusals = []
    for build in ((), ("--standalone",)):
        proc = adcosim(tmp_path, "run", "paper-generic", "--set", "plant.B1_2=0.48 + 10**400*cos(y2)", "--stop", "0.05",
                       "--no-plots", "--out", tmp_path / "o", "--fmus", fmu_dir, *build, timeout=300)
        refusals.append(refused_in_one_line(proc, "[component[plant].parameters.B1_2]", "beyond the double range"))
    assert refusals[0] == refusals[1]


@pytest.mark.parametrize("shape", [("--controller", "pd", "--channels", "64", "--order", "8"),
                                   ("--controller", "adaptive", "--channels", "7", "--order", "2"),
                                   ("--plant", "--channels", "64", "--order", "8")])
def test_a_shaped_standalone_build_past_the_limits_is_refused_before_the_work(tmp_path, shape):
    proc = adcosim(tmp_path, "build", *shape, "--standalone", "--out", tmp_path / "shaped", timeout=300)
    refused_in_one_line(proc, "--channels", "refused before building", "at most")
    assert not (tmp_path / "shaped").exists()


# -- 7. a cluster only for its owner ---------------------------------------------------------------

def _certificates(folder):
    """A CA, a certificate of 127.0.0.1 it signed (scheduler, workers, client), and a self-signed
    certificate the cluster does not accept: made with the openssl command line."""
    def openssl(*args):
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
            "-subj", "/CN=adcosim test CA")
    openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "node.key", "-out", "node.csr", "-subj", "/CN=127.0.0.1")
    (folder / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1\n")
    openssl("x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-out",
            "node.pem", "-days", "2", "-extfile", "ext.cnf")
    openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "wrong.key", "-out", "wrong.pem", "-days",
            "2", "-subj", "/CN=127.0.0.1")
    return {name: folder / name for name in ("ca.pem", "node.pem", "node.key", "wrong.pem", "wrong.key")}


@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory):
    """A Dask scheduler and one worker speaking TLS on 127.0.0.1 only, with test-made certificates."""
    pytest.importorskip("distributed")
    if shutil.which("openssl") is None:
        pytest.skip("no openssl command to make the test certificates")
    folder = tmp_path_factory.mktemp("tls")
    files = _certificates(folder)
    tls = ["--tls-ca-file", str(files["ca.pem"]), "--tls-cert", str(files["node.pem"]), "--tls-key",
           str(files["node.key"])]
    dask = [sys.executable, "-m", "dask"]
    common = dict(cwd=folder, stdout=subprocess.DEVNULL, stderr=open(folder / "dask.log", "wb"), start_new_session=True)
    processes = [subprocess.Popen(dask + ["scheduler", "--host", "tls://127.0.0.1", "--port", "0", "--no-dashboard",
                                          "--scheduler-file", str(folder / "scheduler.json"), *tls], **common)]
    try:
        assert wait_for(lambda: (folder / "scheduler.json").exists(), timeout=60), (folder / "dask.log").read_text()
        processes.append(subprocess.Popen(dask + ["worker", "--scheduler-file", str(folder / "scheduler.json"),
                                                  "--nthreads", "1", "--nworkers", "1", "--host", "127.0.0.1",
                                                  "--no-dashboard", *tls], **common))
        address = json.loads((folder / "scheduler.json").read_text())["address"]
        assert address.startswith("tls://127.0.0.1:")
        from distributed import Client
        from distributed.security import Security

        security = Security(tls_ca_file=str(files["ca.pem"]), tls_client_cert=str(files["node.pem"]),
                            tls_client_key=str(files["node.key"]), require_encryption=True)
        with Client(address, security=security, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
        yield address, files
    finally:
        for process in reversed(processes):
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in processes:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


CLUSTER_MC = ("montecarlo", "paper", "--samples", "2", "--vary", "plant.m2=uniform(2.5,3.5)", "--controllers", "pd",
              "--stop", "0.05", "--no-plots")


def test_a_study_runs_on_a_tls_cluster_with_certificate_options_or_daskconfig(tmp_path, fmu_dir, tls_cluster):
    address, files = tls_cluster
    options = ("--tls-ca-file", files["ca.pem"], "--tls-cert", files["node.pem"], "--tls-key", files["node.key"])
    config = {"DASK_DISTRIBUTED__COMM__TLS__CA_FILE": str(files["ca.pem"]),
              "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT": str(files["node.pem"]),
              "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY": str(files["node.key"])}
    for name, extra, env in (("options", options, None), ("config", (), config)):
        out = tmp_path / name
        proc = adcosim(tmp_path, *CLUSTER_MC, "--scheduler", address, *extra, "--out", out, "--fmus", fmu_dir,
                       env=env, timeout=300)
        assert proc.returncode == 0 and "warning" not in proc.stderr, proc.stderr
        rows = (out / "runs.csv").read_text().splitlines()[1:]
        assert len(rows) == 2 and all(",pd,ok," in row for row in rows), rows


def test_a_tls_cluster_refuses_wrong_certificates_in_one_line(tmp_path, fmu_dir, tls_cluster):
    address, files = tls_cluster
    for extra in (("--tls-ca-file", files["wrong.pem"], "--tls-cert", files["wrong.pem"], "--tls-key", files["wrong.key"]),
                  ("--tls-ca-file", files["ca.pem"], "--tls-cert", files["wrong.pem"], "--tls-key", files["wrong.key"])):
        proc = adcosim(tmp_path, *CLUSTER_MC, "--scheduler", address, *extra, "--out", tmp_path / "o", "--fmus",
                       fmu_dir, env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "5s"}, timeout=120)
        refused_in_one_line(proc, "--scheduler", "no TLS connection", "certificates")
        assert not (tmp_path / "o" / "runs.csv").exists()
    refused_in_one_line(adcosim(tmp_path, *CLUSTER_MC, "--scheduler", "tcp://127.0.0.1:1", "--tls-cert",
                                files["node.pem"], "--out", tmp_path / "o", "--fmus", fmu_dir),
                        "--tls-cert", "needs --scheduler tls://")


@pytest.mark.parametrize("address, warned", [
    ("tcp://10.1.2.3:8786", True), ("192.168.0.7:8786", True), ("tcp://cluster.example:8786", True),
    ("tcp://[2001:db8::1]:8786", True), ("tcp://127.0.0.1:8786", False), ("tcp://localhost:8786", False),
    ("tcp://[::1]:8786", False), ("tls://10.1.2.3:8786", False), ("tls://cluster.example:8786", False)])
def test_a_plain_tcp_scheduler_on_a_network_address_is_warned_about(address, warned):
    """The address check itself: nothing is sent to any address."""
    from orchestration.studies.workers import scheduler_exposure

    warning = scheduler_exposure(address)
    assert bool(warning) == warned
    if warned:
        assert "plain TCP" in warning and "tls://" in warning and address in warning and "\n" not in warning
