"""`cargo xtask sweep --emit` + one `xtask run` per file (as a Slurm array would) + `cargo xtask
gather` / prescribed.gather: the same rows as the sweep, missing and failed runs reported, a
folder whose runs.csv does not match its files refused."""

import shutil

import pytest

import prescribed
from conftest import cli, rows_without_wall

SWEEP = ["pp", "--monte-carlo", "3", "--seed", "2", "--set", "run.horizon=1.5",
         "--set", "output.figures=false"]


@pytest.fixture
def emitted(xtask, tmp_path):
    runs = tmp_path / "runs"
    cli(xtask, "sweep", *SWEEP, "--emit", runs)
    for f in sorted(runs.glob("*.toml")):
        cli(xtask, "run", f, "--out", runs / "results")
    return runs


def test_gather_round_trip(xtask, tmp_path, emitted):
    cli(xtask, "sweep", *SWEEP, "--out", tmp_path / "direct")
    direct = prescribed._rows((tmp_path / "direct" / "sweep.csv").read_text())

    p = cli(xtask, "gather", emitted)
    assert p.returncode == 0, p.stderr
    gathered = prescribed._rows((emitted / "sweep" / "sweep.csv").read_text())
    assert rows_without_wall(gathered) == rows_without_wall(direct)
    assert (emitted / "sweep" / "summary.json").exists()
    assert (emitted / "sweep" / "max_funnel_ratio.png").exists()

    s = prescribed.gather(emitted, out=tmp_path / "py")
    assert rows_without_wall(s["rows"]) == rows_without_wall(direct)
    assert s["missing"] == [] and s["failed"] == [] and s["runs"] == 3


def test_gather_reports_missing_runs(xtask, emitted):
    shutil.rmtree(emitted / "results" / "pp-0002")
    p = cli(xtask, "gather", emitted)
    assert p.returncode == 3
    assert "missing: run 2 `pp-0002`" in p.stderr
    s = prescribed.gather(emitted)
    assert s["missing"] == [{"run": 2, "name": "pp-0002"}]
    assert [r["run"] for r in s["rows"]] == [1, 3]


def test_gather_reports_failed_runs(xtask, tmp_path):
    runs = tmp_path / "runs"
    # The paper's gains (k_c = 100, k_e = 10) cross the e4 barrier within a second (SPEC §10).
    cli(xtask, "sweep", "pp", "--vary", "controller.law.k_e=1,10", "--set", "controller.law.k_c=100",
        "--set", "run.horizon=1.5",
        "--set", "output.figures=false", "--emit", runs)
    for f in sorted(runs.glob("*.toml")):
        cli(xtask, "run", f, "--out", runs / "results")
    p = cli(xtask, "gather", runs)
    assert p.returncode == 3
    s = prescribed.gather(runs)
    assert [f["run"] for f in s["failed"]] == [2]
    assert s["failed"][0]["status"] != "completed"


def test_gather_refuses_a_folder_that_does_not_match(xtask, emitted):
    (emitted / "pp-0009.toml").write_text((emitted / "pp-0001.toml").read_text())
    p = cli(xtask, "gather", emitted, check=False)
    assert p.returncode == 1
    assert "runs.csv does not match" in p.stderr
    with pytest.raises(prescribed.Error, match="runs.csv does not match"):
        prescribed.gather(emitted)
    (emitted / "pp-0009.toml").unlink()
    (emitted / "pp-0003.toml").unlink()
    with pytest.raises(prescribed.Error, match="listed but absent"):
        prescribed.gather(emitted)
    assert not (emitted / "sweep").exists()


def test_gather_refuses_a_stale_result(xtask, emitted):
    # The result of another run in the place of run 1 (an earlier --emit with other values).
    shutil.rmtree(emitted / "results" / "pp-0001")
    shutil.copytree(emitted / "results" / "pp-0002", emitted / "results" / "pp-0001")
    with pytest.raises(prescribed.Error, match="is not the result of"):
        prescribed.gather(emitted)


def test_gather_refuses_a_folder_without_runs_csv(tmp_path):
    with pytest.raises(prescribed.Error, match="runs.csv"):
        prescribed.gather(tmp_path)
