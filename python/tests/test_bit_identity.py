"""prescribed.run against `cargo xtask run`: trace arrays equal, metrics equal except the wall
time, for each kind of closed loop (learned, identified, model-free PPC)."""

import numpy as np
import pytest

import prescribed
from conftest import cli, read_metrics, read_trace, without_wall

CASES = [
    # (scenario, sets): short horizons keep CI quick; each is a different loop type.
    ("pp", {"run.horizon": 10.0, "output.figures": False}),
    ("pp-robust", {"run.horizon": 3.0, "output.figures": False}),
    ("baseline-ppc", {"run.horizon": 3.0, "output.figures": False}),
    ("otcp", {"run.horizon": 2.0, "controller.law.k_c": 5, "output.figures": False}),
]


def set_args(sets):
    out = []
    for k, v in sets.items():
        text = {True: "true", False: "false"}.get(v, v) if isinstance(v, bool) else repr(v)
        out += ["--set", f"{k}={text}"]
    return out


@pytest.mark.parametrize("scenario,sets", CASES, ids=[c[0] for c in CASES])
def test_run_is_bit_identical_to_the_cli(xtask, tmp_path, scenario, sets):
    cli(xtask, "run", scenario, "--out", tmp_path, *set_args(sets))
    folder = tmp_path / scenario
    header, cols = read_trace(folder)

    r = prescribed.run(scenario, set=sets)
    assert list(r.trace) == header
    for h in header:
        assert r.trace[h].shape == cols[h].shape, h
        assert np.array_equal(r.trace[h].astype(np.float64), cols[h], equal_nan=True), h
    assert without_wall(r.metrics) == without_wall(read_metrics(folder))
    assert r.metrics["wall_time_s"] > 0


def test_out_writes_the_cli_files(xtask, tmp_path):
    sets = {"run.horizon": 2.0, "output.figures": False}
    cli(xtask, "run", "pp", "--out", tmp_path / "cli", *set_args(sets))
    r = prescribed.run("pp", set=sets, out=tmp_path / "py")
    a, b = tmp_path / "cli" / "pp", tmp_path / "py" / "pp"
    assert (a / "trace.csv").read_bytes() == (b / "trace.csv").read_bytes()
    assert without_wall(read_metrics(a)) == without_wall(read_metrics(b))
    assert without_wall(r.metrics) == without_wall(read_metrics(b))
    assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())


def test_scenario_as_path_and_as_text(tmp_path):
    from conftest import REPO

    path = REPO / "scenarios" / "pp.toml"
    sets = {"run.horizon": 1.0}
    by_name = prescribed.run("pp", set=sets)
    by_path = prescribed.run(path, set=sets)
    by_text = prescribed.run(path.read_text(), set=sets)
    for other in (by_path, by_text):
        assert without_wall(other.metrics) == without_wall(by_name.metrics)
        assert all(np.array_equal(other.trace[k], by_name.trace[k], equal_nan=True) for k in by_name.trace)


def test_run_without_out_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    prescribed.run("pp", set={"run.horizon": 0.5})
    assert list(tmp_path.iterdir()) == []


def test_to_pandas_and_pickle():
    import pickle

    pd = pytest.importorskip("pandas")
    r = prescribed.run("pp", set={"run.horizon": 0.5})
    df = r.to_pandas()
    assert isinstance(df, pd.DataFrame)
    # Indexed by t, the trace's other columns, then the bounds alpha_i rho_i.
    assert df.index.name == "t"
    assert np.array_equal(df.index.to_numpy(), r.trace["t"])
    assert list(df.columns) == [c for c in r.trace if c != "t"] + ["bound1", "bound2", "bound3", "bound4"]
    assert len(df) == len(r.trace["t"]) == 51
    assert df["buffer_rank"].dtype == np.int64
    back = pickle.loads(pickle.dumps(r))
    assert back.metrics == r.metrics
    assert back.alpha == r.alpha and back.notes == r.notes
    assert all(np.array_equal(back.trace[k], r.trace[k], equal_nan=True) for k in r.trace)


def test_gil_is_released_during_a_run():
    """While a run computes in another thread, this thread keeps executing Python."""
    import threading

    done = threading.Event()
    t = threading.Thread(target=lambda: (prescribed.run("pp", set={"run.horizon": 5.0}), done.set()))
    ticks = 0
    t.start()
    while not done.is_set() and t.is_alive():
        ticks += 1
    t.join()
    assert done.is_set()
    # With the GIL held for the whole run this loop would get only the interpreter's switch
    # interval slices (at most a few hundred iterations); released, it spins freely.
    assert ticks > 100_000, ticks


def test_the_bounds_are_what_the_funnel_ratio_is_measured_by():
    """bound_i = alpha_i rho_i(t): |e_i| / bound_i over the trace (every 10 ms) reaches the
    metrics' max_funnel_ratio (over every 1 ms step) from below, and alpha is the cost's."""
    pytest.importorskip("pandas")
    for name in ("pp", "otcp"):
        r = prescribed.run(name, set={"run.horizon": 5.0})
        df = r.to_pandas()
        measured = r.metrics["max_funnel_ratio"]
        for i in range(1, 5):
            ratio = (df[f"e{i}"].abs() / df[f"bound{i}"]).max()
            assert ratio <= measured[i - 1] * (1 + 1e-12)
            assert ratio >= 0.98 * measured[i - 1], (name, i, ratio, measured[i - 1])
    pp = prescribed.run("pp", set={"run.horizon": 0.1})
    assert pp.alpha == pp.metrics["config"]["controller"]["cost"]["alpha"]
