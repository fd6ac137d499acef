"""Sweeps on a Dask LocalCluster: the table pandas reads, a failed run recorded while the
others finish, a restart that skips the finished runs, and the results of a run equal to
those of ``lambdamuscle run --set`` of the same values."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from lambdamuscle.sweep import SweepError, parse_grid, run_sweep
from lambdamuscle.sweep.task import POINT_FILE, completed_row, run_point

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "examples" / "antagonist.toml"
#: the antagonist pair made tiny: 4 cells, two steps
TINY = ["mesh.parameters.nx=4", "analysis.t_end=0.2", "analysis.dt_min=0.1"]


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    with Client(cluster) as c:
        yield c
    cluster.close()


def test_two_points_on_two_workers_table_reads_with_pandas(tmp_path):
    axes = parse_grid(["muscles[1].parameters.c=100,124"])
    res = run_sweep(MODEL, axes, tmp_path / "sw", overrides=TINY, workers=2,
                    progress=False)
    assert res.ran == 2 and res.failed == 0 and res.skipped == 0
    df = pd.read_csv(tmp_path / "sw" / "sweep.csv")
    assert list(df["run"]) == [0, 1]
    assert list(df["status"]) == ["ok", "ok"]
    assert list(df["muscles[1].parameters.c"]) == [100, 124]
    assert list(df["folder"]) == ["run-0000_c=100", "run-0001_c=124"]
    assert (df["wall_s"] > 0).all() and list(df["time_s"]) == pytest.approx([0.2, 0.2])
    # the CPU time of the run's own thread: positive, and never above its wall time
    assert ((df["cpu_s"] > 0) & (df["cpu_s"] <= df["wall_s"] * 1.01)).all()
    assert res.warm_up and all(w["error"] == "" and w["cpu_s"] > 0 for w in res.warm_up)
    assert len({w["pid"] for w in res.warm_up}) == 2  # each of the 2 workers made ready
    # each row's probes are the last row of that run's own results.csv
    for _, r in df.iterrows():
        own = pd.read_csv(tmp_path / "sw" / r["folder"] / "results.csv").iloc[-1]
        assert r["junction_ux_m"] == pytest.approx(own["junction_ux_m"], rel=1e-10)
    # a stiffer antagonist reflex (larger c) pulls the junction further
    assert df["junction_ux_m"].iloc[1] > df["junction_ux_m"].iloc[0] > 0


def test_failed_runs_recorded_and_the_others_finish(tmp_path, client):
    # a value the model rejects, a Newton failure (one iteration allowed, no cut-back), fine
    axes = parse_grid(["analysis.newton.max_iterations=20,1,'many'"])
    res = run_sweep(MODEL, axes, tmp_path, overrides=TINY, client=client, progress=False)
    df = pd.read_csv(tmp_path / "sweep.csv")
    assert list(df["status"]) == ["ok", "failed", "failed"] and res.failed == 2
    assert "failed at the minimum step size" in df["error"][1]
    assert "analysis.newton.max_iterations" in df["error"][2] and "many" in df["error"][2]
    assert pd.isna(df["error"][0])
    assert (tmp_path / df["folder"][1] / "failure.txt").is_file()


def test_restart_skips_finished_runs_and_reruns_the_rest(tmp_path, client):
    axes = parse_grid(["muscles[1].parameters.c=100,124", "analysis.newton.max_iterations=20,1"])
    first = run_sweep(MODEL, axes, tmp_path, overrides=TINY, client=client, progress=False)
    assert (first.ran, first.skipped, first.failed) == (4, 0, 2)
    before = pd.read_csv(tmp_path / "sweep.csv")
    stamps = {f: (tmp_path / f / "results.csv").stat().st_mtime_ns for f in before["folder"]}
    again = run_sweep(MODEL, axes, tmp_path, overrides=TINY, client=client, progress=False)
    assert (again.ran, again.skipped, again.failed) == (2, 2, 2)
    after = pd.read_csv(tmp_path / "sweep.csv")
    timed = ["wall_s", "cpu_s"]
    pd.testing.assert_frame_equal(before.drop(columns=timed), after.drop(columns=timed))
    for f, ok in zip(before["folder"], before["status"] == "ok", strict=True):
        same = (tmp_path / f / "results.csv").stat().st_mtime_ns == stamps[f]
        assert same == ok  # finished runs untouched, failed ones run again
    # a finished folder whose recorded overrides differ is not taken as done
    ok_folder = tmp_path / before["folder"][0]
    assert completed_row(ok_folder, list(TINY)) is None
    rec = json.loads((ok_folder / POINT_FILE).read_text())
    assert completed_row(ok_folder, rec["overrides"]) is not None
    (ok_folder / "summary.json").write_text(json.dumps({"status": "interrupted"}))
    assert completed_row(ok_folder, rec["overrides"]) is None


def test_run_point_equals_a_run_with_set(tmp_path):
    from lambdamuscle.modelfile import load_model, run_model

    over = [*TINY, "muscles[1].parameters.c=124"]
    row = run_point(str(MODEL), over, str(tmp_path / "a"), 7, {})
    assert row["status"] == "ok" and row["run"] == 7
    run_model(load_model(MODEL, over), out=tmp_path / "b", progress=False)
    a = pd.read_csv(tmp_path / "a" / "results.csv")
    b = pd.read_csv(tmp_path / "b" / "results.csv")
    pd.testing.assert_frame_equal(a, b)


def test_a_sweep_folder_in_use_and_a_missing_model_are_errors(tmp_path):
    from lambdamuscle.io.run_folder import RunFolder

    axes = parse_grid(["analysis.dt=0.1"])
    with pytest.raises(SweepError, match="no such file"):
        run_sweep(tmp_path / "none.toml", axes, tmp_path / "x", progress=False)
    held = RunFolder(tmp_path / "busy")
    held.acquire("test")
    try:
        with pytest.raises(SweepError, match="in use by another run"):
            run_sweep(MODEL, axes, tmp_path / "busy", progress=False)
    finally:
        held.release()


def test_warm_up_reports_a_model_that_cannot_be_built(tmp_path):
    from lambdamuscle.sweep.task import warm_up

    ok = warm_up(str(MODEL), TINY)
    assert ok["error"] == "" and ok["wall_s"] >= ok["cpu_s"] * 0.99 > 0
    bad = warm_up(str(MODEL), [*TINY, "analysis.newton.max_iterations='many'"])
    assert "max_iterations" in bad["error"]  # never raises: the runs report it too


def test_the_local_cluster_returns_before_its_workers_and_they_warm_while_starting():
    import dask
    import distributed  # noqa: F401  (its defaults in dask.config before the set below)

    from lambdamuscle.sweep import preload
    from lambdamuscle.sweep.engine import local_cluster, local_config

    with dask.config.set(local_config()):
        client, cluster = local_cluster(2, (str(MODEL), TINY))
        try:
            joined_at_return = len(client.scheduler_info()["workers"])
            client.wait_for_workers(2, timeout=240)
            recs = list(client.run(preload.record).values())
        finally:
            client.close()
            cluster.close()
    # the workers import DOLFINx (>= 1 s of CPU) after the call returned
    assert joined_at_return < 2
    assert len(recs) == 2 and len({r["pid"] for r in recs}) == 2
    for r in recs:
        assert r["error"] == "" and r["model"] is True
        assert r["cpu_s"] > 0 and r["cpu_before_s"] > 0
        assert r["process_cpu_s"] >= r["cpu_before_s"] + 0.9 * r["cpu_s"]
        assert r["ready"] >= r["process_started"]


def test_the_preload_records_a_bad_warm_up_spec(monkeypatch):
    from lambdamuscle.sweep import preload

    monkeypatch.setenv(preload.ENV, "[not json")
    preload.dask_setup(None)
    rec = preload.record()
    assert preload.ENV in rec["error"] and "allowed: JSON" in rec["error"]
    monkeypatch.setenv(preload.ENV, json.dumps([str(MODEL), TINY]))
    preload.dask_setup(None)
    rec = preload.record()
    assert rec["error"] == "" and rec["model"] is True and rec["pid"] == __import__("os").getpid()
