"""``--scheduler``: the same study on a real Dask cluster (a scheduler and two worker
processes on 127.0.0.1 only) gives the local results."""

import pytest

from orchestration.studies.montecarlo import montecarlo

pytestmark = pytest.mark.fmu

VARY = ["plant.m2=uniform(2.5,3.5)", "plant.u2.deadzone.k_r=uniform(2,3)"]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A real Dask scheduler and two single-thread worker processes on 127.0.0.1, started
    with Dask's own command line (as a user starts a cluster), stopped at the end."""
    import json
    import signal
    import subprocess
    import sys
    import time

    folder = tmp_path_factory.mktemp("dask")
    address_file = folder / "scheduler.json"
    dask = [sys.executable, "-m", "dask"]
    common = dict(cwd=folder, stdout=subprocess.DEVNULL, stderr=open(folder / "dask.log", "wb"),
                  start_new_session=True)
    processes = [subprocess.Popen(dask + ["scheduler", "--host", "127.0.0.1", "--port", "0",
                                          "--no-dashboard", "--scheduler-file", str(address_file)], **common)]
    try:
        deadline = time.monotonic() + 60
        while not address_file.exists():
            assert time.monotonic() < deadline and processes[0].poll() is None, (folder / "dask.log").read_text()
            time.sleep(0.1)
        processes += [subprocess.Popen(dask + ["worker", "--scheduler-file", str(address_file), "--nthreads", "1",
                                               "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard"], **common)
                      for _ in range(2)]
        address = json.loads(address_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=60)

        class Cluster:
            scheduler_address = address

        yield Cluster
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


def test_dask_cluster_gives_the_local_results(tmp_path, built_fmus, cluster):
    import os

    fmu_dir = next(iter(built_fmus.values())).parent
    kw = dict(samples=3, seed=4, vary=VARY, controllers=["adaptive", "pd"], overrides=["simulation.stop=0.3"],
              fmu_dir=fmu_dir, plot=False)
    local = montecarlo("paper", out_dir=tmp_path / "local", workers=1, **kw)
    from orchestration.studies import montecarlo as study_module  # where montecarlo() finds run_study

    workers = []
    original = study_module.run_study

    def spy(*args, **kwargs):
        return original(*args, on_outcome=lambda o: workers.append(o.worker), **kwargs)

    study_module.run_study = spy
    try:
        remote = montecarlo("paper", out_dir=tmp_path / "dask", scheduler=cluster.scheduler_address, **kw)
    finally:
        study_module.run_study = original
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(remote.rows) == strip(local.rows) and remote.counts["ok"] == 6
    pids = {w.rsplit(":", 1)[1] for w in workers}
    assert len(workers) == 6 and str(os.getpid()) not in pids and len(pids) == 2


def test_sweep_cli_on_the_cluster(tmp_path, built_fmus, cluster, capsys):
    from orchestration import cli
    from orchestration.studies.engine import read_runs

    fmu_dir = next(iter(built_fmus.values())).parent
    out = tmp_path / "sweep"
    assert cli.main(["sweep", "--set", "controller.lambda1=10,1e6", "--stop", "0.3", "--out", str(out),
                     "--fmus", str(fmu_dir), "--no-plots", "--scheduler", cluster.scheduler_address]) == 0
    assert "2 cases: 1 ok, 0 failed, 1 diverged" in capsys.readouterr().out
    assert [r["status"] for r in read_runs(out / "runs.csv")[1]] == ["ok", "diverged"]
