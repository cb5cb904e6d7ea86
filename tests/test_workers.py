"""One place for worker processes (``orchestration.studies.workers``): every local pool's
workers die with the adcosim process that started them, the figure pool of ``reproduce``
included, and a pool's processes are reached from that module only."""

from __future__ import annotations

import ast
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from test_hostile import _alive, _descendants
from test_reliability import _env, wait_for

ROOT = Path(__file__).resolve().parent.parent

_FIGURE_POOL = """
import os, sys, time
from orchestration.studies.commands import _Workers
workers = _Workers(2).__enter__()
assert workers.submit(os.getpid).result() > 0
print("ready", flush=True)
time.sleep(120)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_the_figure_workers_of_reproduce_die_with_a_killed_parent(tmp_path):
    parent = subprocess.Popen([sys.executable, "-c", _FIGURE_POOL], stdout=subprocess.PIPE, text=True,
                              cwd=tmp_path, env=_env(tmp_path)[0])
    workers = []
    try:
        assert parent.stdout.readline().strip() == "ready"
        workers = _descendants(parent.pid)
        assert len(workers) >= 2
        parent.kill()  # SIGKILL, the parent alone
        parent.wait()
        assert wait_for(lambda: not any(_alive(w) for w in workers), timeout=10), \
            [w for w in workers if _alive(w)]
    finally:
        parent.stdout.close()
        for w in workers + _descendants(parent.pid):
            if _alive(w):
                os.kill(w, signal.SIGKILL)


def test_only_the_workers_module_makes_pools_and_reaches_their_processes():
    found = []
    for path in sorted((ROOT / "orchestration").rglob("*.py")):
        if path.name == "workers.py" and path.parent.name == "studies":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Attribute) and node.attr == "_processes" \
                    or isinstance(node, ast.Name) and node.id == "ProcessPoolExecutor" \
                    or isinstance(node, ast.Constant) and node.value == "_processes":
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert found == []


def test_local_workers_need_no_dask(monkeypatch):
    """Dask is an optional extra (``adcosim[cluster]``): checking ``--workers`` without a
    scheduler or TLS files imports none of it (a sweep without Dask installed failed with an
    internal ModuleNotFoundError)."""
    from orchestration.studies.workers import checked_workers

    monkeypatch.setitem(sys.modules, "dask", None)  # import dask -> ImportError
    monkeypatch.setitem(sys.modules, "distributed", None)
    assert checked_workers(2) == 2
    assert checked_workers(None, tls={"ca-file": None, "cert": None, "key": None}) >= 1


_CASE_ARRAYS = """
import ctypes, resource, sys
import numpy as np
from orchestration.studies.parallel import SlavePool
libc = ctypes.CDLL(None)
libc.mallopt(-1, 128 << 10), libc.mallopt(-3, 128 << 10)  # glibc's initial thresholds, whatever the imports freed
if sys.argv[1] == "pool":
    SlavePool()  # a process that runs cases
buffer = np.ones((20001, 30))  # a 20 s case's recording buffer
for _ in range(53):  # what a case allocates and frees: the columns its metrics read, the screen
    if _ == 3:
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    columns, screen = np.take(buffer, [10, 11, 12, 13], axis=1), np.isfinite(buffer)
    del columns, screen
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(sys.platform != "linux", reason="the heap's thresholds are glibc's (mallopt)")
def test_a_process_running_cases_keeps_the_memory_of_their_arrays():
    """Per case a study's process allocates and frees about a megabyte of arrays; with its
    SlavePool made, the pages stay in the heap instead of being faulted in again by every case
    (from glibc's initial thresholds: the ones it adapts to depend on what the start-up freed)."""
    def faults(mode):
        done = subprocess.run([sys.executable, "-c", _CASE_ARRAYS, mode], capture_output=True, text=True,
                              cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert done.returncode == 0, done.stderr
        return int(done.stdout)

    assert faults("pool") < 1000 < 5000 < faults("plain")  # about 150 against 13 000 for 50 cases
