"""The Scenario object, numpy values in `set`, arguments checked by name, and every
reproduction suite runnable by name."""

import pickle
import tempfile
import os

import numpy as np
import pytest

import prescribed
from conftest import without_wall

SHORT = {"run.horizon": 0.5}


def same(a, b):
    assert without_wall(a.metrics) == without_wall(b.metrics)
    assert list(a.trace) == list(b.trace)
    assert all(np.array_equal(a.trace[k], b.trace[k], equal_nan=True) for k in a.trace)


def test_scenario_load_replace_set_to_toml_and_run():
    base = prescribed.Scenario.load("pp")
    assert base.name == "pp"
    s = base.replace(**SHORT)
    assert base["run.horizon"] == 100.0, "replace leaves the original as it was"
    assert s["run.horizon"] == 0.5
    assert s.set("controller.law.k_c", 5) is s
    assert s["controller.law.k_c"] == 5.0
    assert s.overrides == {"run.horizon": 0.5, "controller.law.k_c": 5}
    plain = prescribed.run("pp", set={"run.horizon": 0.5, "controller.law.k_c": 5})
    same(s.run(), plain)
    same(prescribed.run(s), plain)
    # The TOML text holds the overrides and runs to the same result.
    text = s.to_toml()
    assert "k_c = 5" in text
    back = prescribed.Scenario.load(text)
    assert back["controller.law.k_c"] == 5.0 and back["run.horizon"] == 0.5
    assert without_wall(prescribed.run(text).metrics)["final_weights"] == plain.metrics["final_weights"]
    # set= on top of a Scenario's own overrides.
    same(prescribed.run(base, set=SHORT), prescribed.run("pp", set=SHORT))
    assert pickle.loads(pickle.dumps(s)) == s
    assert s.to_dict()["controller"]["law"]["k_c"] == 5.0


def test_scenario_refuses_a_bad_key_when_it_is_set():
    s = prescribed.Scenario.load("pp")
    with pytest.raises(prescribed.ScenarioError) as e:
        s.replace({"controller.law.k_cc": 5})
    assert e.value.key == "controller.law.k_cc"
    with pytest.raises(prescribed.ScenarioError) as e:
        s.set("run.horizon", -1.0)
    assert e.value.key == "run.horizon"
    assert s["run.horizon"] == 100.0, "a refused set changes nothing"
    with pytest.raises(KeyError):
        s["controller.law.nothing"]


def test_sweep_and_plan_take_a_scenario():
    s = prescribed.Scenario.load("pp", set={"run.horizon": 0.2})
    rows = prescribed.sweep(s, monte_carlo=2, seed=4)
    plain = prescribed.sweep("pp", monte_carlo=2, seed=4, set={"run.horizon": 0.2})
    strip = lambda rs: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rs]
    assert strip(rows) == strip(plain)
    assert [p["scenario"] for p in prescribed.plan(s, monte_carlo=2, seed=4)] == [
        p["scenario"] for p in prescribed.plan("pp", monte_carlo=2, seed=4, set={"run.horizon": 0.2})
    ]


@pytest.mark.parametrize(
    "numpy_value, plain_value, key",
    [
        (np.float64(5.0), 5.0, "controller.law.k_c"),
        (np.float32(5.0), 5.0, "controller.law.k_c"),
        (np.array(5.0), 5.0, "controller.law.k_c"),
        (np.int64(300), 300, "controller.buffer.capacity"),
        (np.array([0.4, -0.3, 0.0, 0.0]), [0.4, -0.3, 0.0, 0.0], "run.x0"),
        ([np.float64(0.4), np.float64(-0.3), 0, 0], [0.4, -0.3, 0, 0], "run.x0"),
    ],
)
def test_numpy_values_in_set_are_their_numbers(numpy_value, plain_value, key):
    sets = {"run.horizon": 0.2}
    a = prescribed.run("pp", set={**sets, key: numpy_value})
    b = prescribed.run("pp", set={**sets, key: plain_value})
    same(a, b)


def test_a_complex_numpy_value_is_refused_by_name():
    with pytest.raises(TypeError, match="controller.law.k_c"):
        prescribed.run("pp", set={"controller.law.k_c": np.complex128(5)})


@pytest.mark.parametrize(
    "kwargs, error, name",
    [
        ({"seed": -1}, ValueError, "seed"),
        ({"seed": 2**70}, ValueError, "seed"),
        ({"monte_carlo": -1}, ValueError, "monte_carlo"),
        ({"monte_carlo": 2**70}, ValueError, "monte_carlo"),
        ({"monte_carlo": 2.5}, TypeError, "monte_carlo"),
        ({"seed": "1"}, TypeError, "seed"),
    ],
)
def test_bad_counts_name_their_argument(kwargs, error, name):
    for call in (prescribed.sweep, prescribed.plan):
        with pytest.raises(error, match=name) as e:
            call("pp", **kwargs)
        assert not isinstance(e.value, OverflowError)


def test_numpy_integers_are_counts():
    a = prescribed.plan("pp", monte_carlo=np.int64(2), seed=np.uint64(3))
    b = prescribed.plan("pp", monte_carlo=2, seed=3)
    assert [p["scenario"] for p in a] == [p["scenario"] for p in b]


def test_every_suite_is_known_by_name():
    names = prescribed.suites()
    # Scenarios that are controllers of the robustness study only, not suites of their own.
    study_only = {"robustness-pp", "pp-learned-robust", "nmpc-identified"}
    # The plant scenarios of SPEC §16 (run by name, not suites of the paper's report).
    plants = {"pendulum", "linear", "attitude", "arm3"}
    assert set(prescribed.scenarios()) - study_only - plants <= set(names)
    for name in {"baseline-lqr", "baseline-ctpd", "baseline-feedforward", "known-lqr", "robustness"}:
        assert name in names
    for name in sorted(set(names) - set(prescribed.scenarios())):
        # A suite that is code: recognised by name (it refuses `set`, not as an unknown file).
        with pytest.raises(prescribed.Error, match="reproduction suite"):
            prescribed.run(name, set={"run.horizon": 1.0})


def test_baseline_lqr_runs_by_name_and_leaves_nothing_behind(tmp_path):
    left = lambda: {f for f in os.listdir(tempfile.gettempdir()) if f.startswith(f"prescribed-suite-{os.getpid()}-")}
    before = left()
    r = prescribed.run("baseline-lqr")
    assert r.name == "baseline-lqr" and r.status == "completed"
    # The fixed projected-LQR policy of the pp suite's settings (README: fixed LQR 1.297).
    assert abs(r.metrics["cost_integral"] - 1.297) < 5e-4, r.metrics["cost_integral"]
    assert len(r.trace["t"]) == 10_001 and "w23" in r.trace
    assert len(r.alpha) == 4
    assert left() == before, "the temporary folder is removed"
    # With out=, the files of `cargo xtask reproduce --suite baseline-lqr`.
    w = prescribed.run("baseline-ctpd", out=tmp_path)
    assert w.status == "completed"
    assert (tmp_path / "baseline-ctpd" / "metrics.json").is_file()
    assert (tmp_path / "baseline-ctpd" / "trace.csv").is_file()
