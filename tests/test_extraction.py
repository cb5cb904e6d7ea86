"""The extraction cache: one extraction per FMU content, shared, never deleted while in use."""

import subprocess
import sys
import textwrap
import time

import pytest

from orchestration.cosim import extraction
from orchestration.cosim.execution import build_cosimulation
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
    assert list(cache.iterdir()) == []


def test_an_unwritable_cache_falls_back_to_a_private_extraction(tmp_path, monkeypatch, built_fmus):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("ADCOSIM_CACHE", str(blocker / "cache"))
    e = extraction.acquire(built_fmus["Reference"])
    directory = e.directory
    assert not e.cached and (tmp_path / directory).is_dir()
    e.release()
    assert not (tmp_path / directory).exists()
