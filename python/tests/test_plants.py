"""Plants from Python (SPEC §16): a numpy-defined plant runs the library's closed loop and
matches the same plant written in Rust (the built-in kind) to 1e-9 over a full run; a linear
plant; built-in kinds by name; the callbacks' failures are errors naming the callback, the
entry and the time (an exception as itself); the shipped plant scenarios through run, sweep,
plan and Scenario."""

import numpy as np
import pytest

import prescribed
from conftest import cli, read_metrics, read_trace, without_wall

PENDULUM = {"mass": 1.0, "length": 1.0, "damping": 0.1, "g": 9.81}


def pendulum_f(x, theta):
    m, l, b, g = theta
    return np.array([x[1], (-b * x[1] - m * g * l * np.sin(x[0])) / (m * l * l)])


def pendulum_g(x, theta):
    m, l = theta[0], theta[1]
    return np.array([[0.0], [1.0 / (m * l * l)]])


def numpy_pendulum(**changes):
    return prescribed.Plant(pendulum_f, pendulum_g, n=2, m=1, parameters={**PENDULUM, **changes})


def largest_difference(a, b):
    """The largest difference between two runs' traces (every column, NaN where both are)
    and their costs, relative to 1 + |value|."""
    assert list(a.trace) == list(b.trace)
    worst = 0.0
    for k in a.trace:
        x, y = np.asarray(a.trace[k], float), np.asarray(b.trace[k], float)
        assert x.shape == y.shape, k
        both = np.isnan(x) & np.isnan(y)
        d = np.abs(x - y)[~both] / (1.0 + np.abs(y[~both]))
        worst = max(worst, float(d.max(initial=0.0)))
    for k in ("cost_integral", "comparison_cost_integral"):
        x, y = a.metrics[k], b.metrics[k]
        worst = max(worst, abs(x - y) / (1.0 + abs(y)))
    return worst


def test_a_numpy_pendulum_matches_the_built_in_kind_over_a_full_run():
    """The shipped `pendulum` scenario (20 s, learning, then the learning checks) on the
    pendulum written in numpy and on the library's `pendulum` kind: trace and costs agree to
    1e-9 (the only differences are numpy's and Rust's sin and the closed-form g⁺)."""
    ours = prescribed.simulate(numpy_pendulum(), "pendulum")
    built = prescribed.run("pendulum")
    assert ours.status == built.status == "completed"
    assert len(ours.trace["t"]) == len(built.trace["t"]) == 2001
    assert largest_difference(ours, built) < 1e-9
    for k in ("final_policy_check", "initial_policy_check"):
        a, b = ours.metrics[k]["comparison_cost_integral"], built.metrics[k]["comparison_cost_integral"]
        assert abs(a - b) < 1e-9 * (1 + abs(b)), k
    assert np.allclose(ours.metrics["final_weights"], built.metrics["final_weights"], rtol=0, atol=1e-9)
    # The same plant as a built-in kind through simulate is the scenario's own run.
    by_name = prescribed.simulate(prescribed.Plant.builtin("pendulum", **PENDULUM), "pendulum")
    assert largest_difference(by_name, built) == 0.0


def test_one_callable_returning_f_and_g_is_the_same_plant():
    fg = prescribed.Plant(
        fg=lambda x, th: (pendulum_f(x, th), pendulum_g(x, th)), n=2, m=1, parameters=PENDULUM
    )
    a = prescribed.simulate(fg, "pendulum", set={"run.horizon": 2.0})
    b = prescribed.simulate(numpy_pendulum(), "pendulum", set={"run.horizon": 2.0})
    assert largest_difference(a, b) == 0.0


def test_a_numpy_linear_plant_matches_linear_plant_and_the_linear_scenario():
    A = np.array([[0.0, 1.0], [-2.0, -0.5]])
    B = np.array([[0.0], [1.0]])
    mine = prescribed.Plant(lambda x: A @ x, lambda x: B, n=2, m=1)
    linear = prescribed.LinearPlant(A, B)
    assert linear.parameters == {"A.1.1": 0.0, "A.1.2": 1.0, "A.2.1": -2.0, "A.2.2": -0.5, "B.1.1": 0.0, "B.2.1": 1.0}
    built = prescribed.run("linear")
    assert built.status == "completed"
    assert largest_difference(prescribed.simulate(mine, "linear"), built) < 1e-9
    assert largest_difference(prescribed.simulate(linear, "linear"), built) == 0.0


def test_the_model_is_the_controllers_and_the_plant_is_integrated():
    """A heavier true pendulum with the nominal model (numpy) is the run of the scenario
    with `plant.mass` changed and the model pinned to the nominal one (Rust)."""
    heavy = numpy_pendulum(mass=1.3)
    ours = prescribed.simulate(heavy, "pendulum", model=numpy_pendulum(), set={"run.horizon": 5.0})
    nominal = {"kind": "pendulum", **PENDULUM}
    built = prescribed.run(
        "pendulum", set={"run.horizon": 5.0, "plant.mass": 1.3, "model": nominal}
    )
    assert largest_difference(ours, built) < 1e-9
    assert ours.status == built.status
    # With the exact model the same heavy plant keeps its funnel: the model was used.
    exact = prescribed.simulate(heavy, "pendulum", set={"run.horizon": 5.0})
    assert (exact.status, ours.status) == ("completed", "barrier_crossed")


def test_with_parameters_changes_the_plant_and_names_unknown_ones():
    p = numpy_pendulum()
    q = p.with_parameters(mass=2.0)
    assert q.parameters["mass"] == 2.0 and p.parameters["mass"] == 1.0
    f, g = q.evaluate([0.0, 0.0])
    assert g[1, 0] == 0.5
    with pytest.raises(KeyError, match="its parameters: mass, length, damping, g"):
        p.with_parameters(massa=2.0)
    lin = prescribed.LinearPlant([[0.0, 1.0], [-2.0, -0.5]], [0.0, 1.0])
    assert lin.with_parameters({"A.2.1": -3.0}).parameters["A.2.1"] == -3.0
    arm = prescribed.Plant.builtin(
        "planar_arm",
        g=9.81,
        links=[{"length": 1.0, "mass": 1.0, "com": 0.5, "inertia": 0.1, "viscous": 0.5, "coulomb": 0.0}],
    )
    assert (arm.n, arm.m) == (2, 1)
    assert arm.with_parameters({"links.1.mass": 1.5}).parameters["links.1.mass"] == 1.5


# -- errors ----------------------------------------------------------------------------------


def test_constructor_errors_name_the_argument():
    with pytest.raises(TypeError, match="needs n"):
        prescribed.Plant(pendulum_f, pendulum_g)
    with pytest.raises(ValueError, match="m must be >= 1"):
        prescribed.Plant(pendulum_f, pendulum_g, n=2, m=0)
    with pytest.raises(TypeError, match="g must be callable"):
        prescribed.Plant(pendulum_f, 3, n=2, m=1, parameters=PENDULUM)
    with pytest.raises(ValueError, match=r"parameters\['mass'\] must be finite"):
        prescribed.Plant(pendulum_f, pendulum_g, n=2, m=1, parameters={**PENDULUM, "mass": np.nan})
    with pytest.raises(ValueError, match=r"g returned an array of shape \(1, 2\), expected \(2, 1\)"):
        prescribed.Plant(pendulum_f, lambda x, th: np.ones((1, 2)), n=2, m=1, parameters=PENDULUM)
    with pytest.raises(ValueError, match=r"f returned nan at entry 2 \(state x2\)"):
        prescribed.Plant(lambda x: np.array([0.0, np.nan]), lambda x: np.ones(2), n=2, m=1)
    with pytest.raises(ValueError, match="A must be a square"):
        prescribed.LinearPlant(np.ones((2, 3)), np.ones(2))
    with pytest.raises(ValueError, match=r"B\[2, 1\]"):
        prescribed.LinearPlant(np.eye(2), [0.0, np.inf])
    with pytest.raises(prescribed.ScenarioError, match="mass") as e:
        prescribed.Plant.builtin("pendulum", mass=-1.0, length=1.0, damping=0.1, g=9.81)
    assert e.value.key == "plant"
    with pytest.raises(prescribed.ScenarioError, match="unknown plant kind `satellite`") as e:
        prescribed.Plant.builtin("satellite")
    assert e.value.key == "plant.kind"
    with pytest.raises(TypeError, match="plant must be a prescribed.Plant"):
        prescribed.simulate("pendulum", "pendulum")


def test_an_exception_in_a_callback_propagates_as_itself_with_the_time():
    class Broken(Exception):
        pass

    def f(x, theta):
        if x[0] < -0.2:
            raise Broken("no large negative angles")
        return pendulum_f(x, theta)

    plant = prescribed.Plant(f, pendulum_g, n=2, m=1, parameters={**PENDULUM})
    with pytest.raises(Broken, match="no large negative angles") as e:
        prescribed.simulate(plant, "pendulum")
    note = " ".join(getattr(e.value, "__notes__", []))
    assert "f(x, theta) raised at x = [" in note and "the run stopped at t = " in note, note


def test_a_callback_that_turns_nan_mid_run_names_itself_the_entry_and_the_time(tmp_path):
    def g(x, theta):
        out = pendulum_g(x, theta)
        if x[0] < -0.2:
            out[1, 0] = np.nan
        return out

    plant = prescribed.Plant(pendulum_f, g, n=2, m=1, parameters=PENDULUM)
    with pytest.raises(prescribed.Error) as e:
        prescribed.simulate(plant, "pendulum", out=tmp_path)
    text = str(e.value)
    assert "g returned NaN at entry (2, 1) (state x2, input u1)" in text, text
    assert "the run stopped at t = " in text, text
    assert list(tmp_path.iterdir()) == [], "a failed run wrote files"


def test_a_wrong_shape_mid_run_is_an_error_naming_the_callback():
    def f(x):
        return np.zeros(3) if x[1] > 0.5 else np.array([x[1], -x[0] - x[1]])

    plant = prescribed.Plant(f, lambda x: np.array([0.0, 1.0]), n=2, m=1)
    with pytest.raises(prescribed.Error, match=r"f returned an array of shape \(3,\), expected \(2,\)"):
        prescribed.simulate(plant, "linear", set={"run.x0": [0.0, 2.0]})


def test_settings_that_do_not_fit_the_plant_are_named():
    three = prescribed.Plant(lambda x: -x, lambda x: np.ones((3, 1)), n=3, m=1)
    with pytest.raises(prescribed.Error, match="`reference.kind`: a sum of sines .* the plant has 3"):
        prescribed.simulate(three, "pendulum")
    with pytest.raises(prescribed.Error, match="must agree"):
        prescribed.simulate(numpy_pendulum(), "pendulum", model=three)
    with pytest.raises(prescribed.Error, match="4 states and 3 inputs"):
        prescribed.simulate(prescribed.Plant(lambda x: -x, lambda x: np.ones((4, 3)), n=4, m=3), "pendulum")


# -- the shipped plant scenarios through run, sweep, plan and Scenario -------------------------


@pytest.mark.parametrize("name", ["pendulum", "linear", "attitude", "arm3"])
def test_each_shipped_plant_scenario_runs_by_name_and_file_as_the_command_line(name, xtask, tmp_path):
    """By name and by path, bit for bit `cargo xtask run` (a short horizon: the numbers are
    the command line's, the property is the equality)."""
    sets = {"run.horizon": 0.5}
    r = prescribed.run(name, set=sets)
    assert r.status == "completed"
    assert r.name == name
    n = len(r.alpha)
    assert [f"x{i}" for i in range(1, n + 1)] == [c for c in r.trace if c[:1] == "x" and c[1:].isdigit()]
    frame_bounds = r.bounds
    assert len(frame_bounds) == n
    by_path = prescribed.run(str(prescribed_repo() / "scenarios" / f"{name}.toml"), set=sets)
    assert without_wall(by_path.metrics) == without_wall(r.metrics)
    cli(xtask, "run", name, "--set", "run.horizon=0.5", "--set", "output.figures=false", "--out", tmp_path)
    files = prescribed.run(name, set={**sets, "output.figures": False}, out=tmp_path / "py")
    assert without_wall(read_metrics(tmp_path / name)) == without_wall(files.metrics)
    header, cols = read_trace(tmp_path / name)
    assert header == list(r.trace)
    for k in header:
        np.testing.assert_array_equal(cols[k], np.asarray(r.trace[k], float), err_msg=k)
    written = sorted(p.name for p in (tmp_path / "py" / name).iterdir() if not p.name.startswith("."))
    assert written == ["metrics.json", "trace.csv"]


def prescribed_repo():
    import pathlib

    return pathlib.Path(__file__).resolve().parents[2]


def test_plant_scenarios_are_listed_and_load_as_scenarios():
    for name in ("pendulum", "linear", "attitude", "arm3"):
        assert name in prescribed.scenarios()
    s = prescribed.Scenario.load("attitude").replace(**{"run.horizon": 0.4})
    assert s["run.horizon"] == 0.4 and s["plant.kind"] == "attitude"
    assert "kind = \"attitude\"" in s.to_toml()
    assert s.run().status == "completed"
    with pytest.raises(prescribed.ScenarioError) as e:
        prescribed.Scenario.load("pendulum").set("plant.length", -1.0)
    assert e.value.key == "plant"


def test_a_monte_carlo_of_a_plant_scenario_draws_its_parameters_by_name(xtask, tmp_path):
    """`sweep(name, monte_carlo=…)` is `cargo xtask sweep NAME --monte-carlo …` row for row;
    `plan` + `run` + `row` give the same rows."""
    rows = prescribed.sweep("pendulum", monte_carlo=3, seed=5, set={"run.horizon": 0.5})
    assert [r["run"] for r in rows] == [1, 2, 3]
    masses = [r["plant.mass"] for r in rows]
    assert len(set(masses)) == 3 and all(0.8 <= m <= 1.2 for m in masses)
    assert all(r["plant.g"] == 9.81 for r in rows), "g has no spread"
    cli(xtask, "sweep", "pendulum", "--monte-carlo", "3", "--seed", "5", "--set", "run.horizon=0.5", "--out", tmp_path / "s")
    import csv

    with open(tmp_path / "s" / "sweep.csv", encoding="utf-8") as f:
        expected = [{k: prescribed._cell(v) for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)]
    assert [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows] == expected
    planned = prescribed.plan("pendulum", monte_carlo=3, seed=5, set={"run.horizon": 0.5})
    again = [prescribed.row(p, prescribed.run(p["scenario"])) for p in planned]
    assert [{k: v for k, v in r.items() if k != "wall_time_s"} for r in again] == expected
    # linear.toml learns by policy iteration (k_c = k_e = 0 are required): vary its leakage.
    grid = prescribed.sweep("linear", vary={"controller.law.leakage": [10, 20]}, set={"run.horizon": 0.3})
    assert [r["controller.law.leakage"] for r in grid] == [10, 20]


def test_a_monte_carlo_over_a_numpy_plant_is_the_built_in_kinds_row_for_row():
    """`sweep(name, monte_carlo=…, plant=…)` runs the planned draws on the caller's plant (the
    drawn parameters applied by name, the model nominal): on the numpy pendulum the rows are
    the built-in kind's sweep rows (same draws, statuses, costs to 1e-9)."""
    args = dict(monte_carlo=3, seed=5, set={"run.horizon": 0.5})
    seen = []
    ours = prescribed.sweep("pendulum", plant=numpy_pendulum(), progress=lambda f, k: seen.append((f, k)), **args)
    built = prescribed.sweep("pendulum", **args)
    assert seen == [(1 / 3, 1), (2 / 3, 2), (1.0, 3)]
    assert [sorted(r) for r in ours] == [sorted(r) for r in built]
    masses = [r["plant.mass"] for r in ours]
    assert len(set(masses)) == 3 and masses == [r["plant.mass"] for r in built]
    for a, b in zip(ours, built):
        for k, y in b.items():
            x = a[k]
            if k == "wall_time_s":
                continue
            if isinstance(y, float) and isinstance(x, float):
                assert abs(x - y) <= 1e-9 * (1 + abs(y)), (k, x, y)
            else:
                assert x == y, (k, x, y)
    # The drawn plant differs from the nominal one: the costs differ between draws.
    assert len({r["cost_integral"] for r in ours}) == 3
    # A plant without a drawn parameter is refused before any run, naming it.
    linear = prescribed.LinearPlant([[0.0, 1.0], [-2.0, -0.5]], [0.0, 1.0])
    with pytest.raises(ValueError, match=r"draws 'plant\.mass'.*A\.1\.1"):
        prescribed.sweep("pendulum", plant=linear, **args)
    with pytest.raises(TypeError, match="plant must be"):
        prescribed.sweep("pendulum", plant="pendulum", **args)


def test_any_plant_runs_any_plant_scenario_of_its_size():
    """A plant of another kind than the file's (whose [monte_carlo] names the file's
    parameters) and a Scenario object: the file's settings on this plant."""
    s = prescribed.Scenario.load("pendulum").replace(**{"run.horizon": 0.3})
    linear = prescribed.LinearPlant([[0.0, 1.0], [-2.0, -0.5]], [0.0, 1.0])
    r = prescribed.simulate(linear, s)
    assert r.status == "completed" and r.metrics["config"]["plant"]["kind"] == "linear"
    assert r.to_pandas().index.name == "t" and list(r.bounds) == ["bound1", "bound2"]
    a = prescribed.Plant.builtin("attitude", inertia=[1.0, 2.0, 3.0])
    assert (a.n, a.m) == (6, 3)
    assert prescribed.simulate(a, "attitude", set={"run.horizon": 0.2}).status == "completed"
