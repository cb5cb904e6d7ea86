"""The extraction cache: one extraction per FMU content, shared, never deleted while in use."""

import subprocess
import sys
import textwrap
import time

import pytest

from orchestration.cosim import extraction
from orchestration.hosts.execution import build_cosimulation
from orchestration.scenario.load import load_scenario

pytestmark = pytest.mark.fmu


@pytest.fixture
def cache(tmp_path, monkeypatch):
    root = tmp_path / "cache"
    monkeypatch.setenv("ADCOSIM_CACHE", str(root))
    return root


def test_one_extraction_per_fmu_content_shared_and_compiled(cache, built_fmus):
    a = extraction.acquire(built_fmus["Reference"])
    b = extraction.acquire(built_fmus["Reference"])
    try:
        assert a.directory == b.directory == str(cache / extraction.fmu_digest(built_fmus["Reference"]))
        assert a.cached and (cache / a.directory / "modelDescription.xml").is_file()
        assert list((cache / a.directory / "resources").rglob("*.pyc"))  # compiled once, here
    finally:
        a.release()
        b.release()
    assert (cache / a.directory).is_dir()  # kept for the next run


def test_runs_reuse_the_cache_and_results_do_not_change(cache, built_fmus):
    scenario = load_scenario("paper", ["simulation.stop=0.05"], fmus=built_fmus)
    first = build_cosimulation(scenario).run()
    entries = sorted(p.name for p in cache.iterdir())
    second = build_cosimulation(scenario).run()
    assert sorted(p.name for p in cache.iterdir()) == entries
    assert len([e for e in entries if e.endswith(".lock")]) == 3  # reference, controller, plant
    assert (first.values == second.values).all()


def test_prune_keeps_entries_in_use_by_another_process(cache, built_fmus, tmp_path):
    held, free = built_fmus["Reference"], built_fmus["DeadZone"]
    extraction.acquire(free).release()
    ready = tmp_path / "ready"
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        from orchestration.cosim import extraction
        e = extraction.acquire({str(held)!r})
        open({str(ready)!r}, "w").close()
        sys.stdin.read()
        e.release()
    """)], stdin=subprocess.PIPE, text=True)
    try:
        for _ in range(600):
            if ready.exists():
                break
            holder.poll()
            assert holder.returncode is None
            time.sleep(0.05)
        deleted = extraction.prune(cache, keep=0)
        assert deleted == [extraction.fmu_digest(free)]  # the one in use stays
        assert (cache / extraction.fmu_digest(held)).is_dir()
    finally:
        holder.communicate("", timeout=60)
    assert extraction.prune(cache, keep=0) == [extraction.fmu_digest(held)]  # released: pruned
    assert [p.name for p in cache.iterdir()] in ([], [".adcosim-files"])


def test_an_unwritable_cache_falls_back_to_a_private_extraction(tmp_path, monkeypatch, built_fmus):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("ADCOSIM_CACHE", str(blocker / "cache"))
    e = extraction.acquire(built_fmus["Reference"])
    directory = e.directory
    assert not e.cached and (tmp_path / directory).is_dir()
    e.release()
    assert not (tmp_path / directory).exists()


# -- trust: an entry is used only if it is what the FMU holds, owned by you, writable by no one else


def _entry(cache, fmu):
    use = extraction.acquire(fmu)
    use.release()
    return cache / extraction.fmu_digest(fmu)


def _slave_script(entry):
    name = (entry / "resources" / "slavemodule.txt").read_text().strip()
    return entry / "resources" / f"{name}.py"


def test_code_appended_to_a_cached_entry_never_runs(cache, built_fmus, tmp_path):
    """A real run in a fresh process: the tampered entry is set aside and extracted again, the
    appended code does not run, and run.json says so."""
    import json
    import os

    fmus = built_fmus["Reference"].parent
    for fmu in built_fmus.values():
        _entry(cache, fmu)
    entry = cache / extraction.fmu_digest(built_fmus["Reference"])
    marker = tmp_path / "pwned"
    script = _slave_script(entry)
    os.chmod(script, 0o644)
    with open(script, "a") as stream:
        stream.write(f"\nopen({str(marker)!r}, 'w').write('ran')\n")
    out = tmp_path / "out"
    env = {**os.environ, "ADCOSIM_CACHE": str(cache), "PYTHONPATH": os.getcwd()}
    done = subprocess.run([sys.executable, "-m", "orchestration", "run", "paper", "--stop", "0.02", "--no-plots",
                           "--fmus", str(fmus), "--out", str(out), "-q"], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert not marker.exists()
    assert "open(" not in _slave_script(entry).read_text()  # a fresh extraction in its place
    record = json.loads((out / "run.json").read_text())["fmus"]
    assert record["reference"]["extraction"]["how"].startswith("extracted again into the cache: its files differ")
    assert record["controller"]["extraction"]["how"] == "cache entry, verified"
    assert [p.name for p in cache.glob(f".{entry.name}-bad-*")]  # set aside, pruned later


@pytest.mark.parametrize("damage", ["remove slavemodule.txt", "add a module", "drop the record", "replace by a link"])
def test_a_damaged_entry_is_extracted_again(cache, built_fmus, damage):
    import os
    import shutil

    fmu = built_fmus["Reference"]
    entry = _entry(cache, fmu)
    if damage == "remove slavemodule.txt":
        os.unlink(entry / "resources" / "slavemodule.txt")
    elif damage == "add a module":
        (entry / "resources" / "sitecustomize.py").write_text("import os\n")
    elif damage == "drop the record":
        os.unlink(cache / f"{entry.name}.json")
    else:
        elsewhere = cache.parent / "elsewhere"
        shutil.copytree(entry, elsewhere)
        extraction._remove_tree(entry)
        entry.symlink_to(elsewhere)
    assert extraction.verify(entry, entry.name) is not None
    use = extraction.acquire(fmu)
    try:
        assert use.cached and use.how.startswith("extracted again into the cache")
        assert (entry / "resources" / "slavemodule.txt").is_file() and not entry.is_symlink()
        assert not (entry / "resources" / "sitecustomize.py").exists()
        assert extraction.verify(entry, entry.name) is None
    finally:
        use.release()


def test_a_copied_cache_is_verified_by_content_and_used(cache, built_fmus, tmp_path, monkeypatch):
    import shutil

    entry = _entry(cache, built_fmus["Reference"])
    copy = tmp_path / "copy"
    shutil.copytree(cache, copy)  # new inodes and times, same content
    monkeypatch.setenv("ADCOSIM_CACHE", str(copy))
    use = extraction.acquire(built_fmus["Reference"])
    use.release()
    assert use.how == "cache entry, verified" and use.directory == str(copy / entry.name)
    assert not list(copy.glob(".*-bad-*"))


@pytest.mark.skipif(not hasattr(__import__("os"), "geteuid") or __import__("os").geteuid() != 0,
                    reason="changing a file's owner to another user needs root")
def test_an_entry_of_another_user_is_never_used(cache, built_fmus):
    import os

    entry = _entry(cache, built_fmus["Reference"])
    for folder, dirs, files in os.walk(entry):
        for name in [folder] + [os.path.join(folder, f) for f in files]:
            os.lchown(name, 12345, 12345)
    use = extraction.acquire(built_fmus["Reference"])
    try:
        assert not use.cached and use.how == f"private extraction: the cache entry {entry} is owned by user 12345, not by you"
        assert (entry / "modelDescription.xml").stat().st_uid == 12345  # left alone
    finally:
        use.release()


def test_a_cache_folder_writable_by_others_is_not_used(cache, built_fmus):
    import os

    _entry(cache, built_fmus["Reference"])
    os.chmod(cache, 0o777)
    use = extraction.acquire(built_fmus["Reference"])
    use.release()
    assert not use.cached and use.how.startswith("private extraction: the cache folder") and "writable by others" in use.how
