"""Sweeps: prescribed.sweep against `cargo xtask sweep`, and the same Monte Carlo on a
dask.distributed LocalCluster (real worker processes) giving the same rows."""

import csv
import io

import pytest

import prescribed
from conftest import cli, rows_without_wall

MC = dict(monte_carlo=4, seed=3, set={"run.horizon": 2.0})


def cli_rows(xtask, tmp_path, *args):
    cli(xtask, "sweep", *args, "--out", tmp_path)
    text = (tmp_path / "sweep.csv").read_text()
    return prescribed._rows(text), text


def test_sweep_matches_the_cli(xtask, tmp_path):
    rows = prescribed.sweep("pp", vary={"controller.law.k_c": [5, 10]}, **MC)
    expected, text = cli_rows(
        xtask, tmp_path, "pp", "--vary", "controller.law.k_c=5,10", "--monte-carlo", 4, "--seed", 3,
        "--set", "run.horizon=2.0",
    )
    assert len(rows) == 8
    assert rows_without_wall(rows) == rows_without_wall(expected)
    assert list(rows[0]) == next(csv.reader(io.StringIO(text)))
    assert {r["controller.law.k_c"] for r in rows} == {5, 10}


def test_plan_and_row_give_the_sweep_rows():
    planned = prescribed.plan("pp", **MC)
    rows = [prescribed.row(p, prescribed.run(p["scenario"])) for p in planned]
    assert rows_without_wall(rows) == rows_without_wall(prescribed.sweep("pp", **MC))
    assert [p["name"] for p in planned] == [f"pp-{i:04d}" for i in range(1, 5)]


def test_dask_local_cluster_gives_the_sweep_rows():
    distributed = pytest.importorskip("dask.distributed")
    planned = prescribed.plan("pp", **MC)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        futures = client.map(prescribed.run, [p["scenario"] for p in planned])
        runs = client.gather(futures)
    assert all(isinstance(r, prescribed.Run) for r in runs)
    rows = [prescribed.row(p, r) for p, r in zip(planned, runs)]
    assert rows_without_wall(rows) == rows_without_wall(prescribed.sweep("pp", **MC))
