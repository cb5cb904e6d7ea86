"""``--scheduler``: the same study on a real Dask cluster (a scheduler and two worker
processes on 127.0.0.1 only) gives the local results."""

import pytest

from orchestration.montecarlo import montecarlo

pytestmark = pytest.mark.fmu

VARY = ["plant.m2=uniform(2.5,3.5)", "plant.u2.deadzone.k_r=uniform(2,3)"]


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, protocol="tcp", timeout=120) as local:
        assert local.scheduler_address.startswith("tcp://127.0.0.1:")
        yield local


def test_dask_cluster_gives_the_local_results(tmp_path, built_fmus, cluster):
    import os

    fmu_dir = next(iter(built_fmus.values())).parent
    kw = dict(samples=3, seed=4, vary=VARY, controllers=["adaptive", "pd"], overrides=["simulation.stop=0.3"],
              fmu_dir=fmu_dir, plot=False)
    local = montecarlo("paper", out_dir=tmp_path / "local", workers=1, **kw)
    from orchestration import study as study_module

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
    from orchestration.study import read_runs

    fmu_dir = next(iter(built_fmus.values())).parent
    out = tmp_path / "sweep"
    assert cli.main(["sweep", "--set", "controller.lambda1=10,1e6", "--stop", "0.3", "--out", str(out),
                     "--fmus", str(fmu_dir), "--no-plots", "--scheduler", cluster.scheduler_address]) == 0
    assert "2 cases: 1 ok, 0 failed, 1 diverged" in capsys.readouterr().out
    assert [r["status"] for r in read_runs(out / "runs.csv")[1]] == ["ok", "diverged"]
