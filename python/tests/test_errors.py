"""Bad input from Python is a typed exception with a clear message, never a crash."""

import math
import pickle

import numpy as np
import pytest

import prescribed

F16_A = [[-1.01887, 0.90506, -0.00215], [0.82225, -1.07741, -0.17555], [0.0, 0.0, -1.0]]
F16_B = [[0.0], [0.0], [1.0]]


def test_unknown_key_names_the_key():
    with pytest.raises(prescribed.ScenarioError) as e:
        prescribed.run("pp", set={"controller.law.k_cc": 5})
    assert e.value.key == "controller.law.k_cc"
    assert "unknown key" in str(e.value)


def test_wrong_type_names_key_and_line():
    text = 'name = "x"\n[controller]\nr = "one"\n'
    with pytest.raises(prescribed.ScenarioError) as e:
        prescribed.run(text)
    assert e.value.key is not None
    assert isinstance(e.value.line, int) and e.value.line >= 1


def test_syntax_error_has_a_line():
    with pytest.raises(prescribed.ScenarioError) as e:
        prescribed.run('name = "x"\n[controller\n')
    assert e.value.line == 2
    assert e.value.key is None


def test_value_rejected_by_a_constructor():
    # alpha must be positive: the control crate's own check, reported under its section.
    with pytest.raises(prescribed.ScenarioError) as e:
        prescribed.run("pp", set={"controller.cost.alpha.1": -0.2})
    assert e.value.key.startswith("controller")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, np.float64("nan")])
def test_non_finite_set_value(bad):
    with pytest.raises(prescribed.ScenarioError) as e:
        prescribed.run("pp", set={"controller.law.k_c": bad})
    assert e.value.key == "controller.law.k_c"
    assert "finite" in str(e.value)


def test_non_finite_inside_a_list():
    with pytest.raises(prescribed.ScenarioError) as e:
        prescribed.run("pp", set={"run.x0": [0.4, math.nan, 0.0, 0.0]})
    assert e.value.key == "run.x0.2"


@pytest.mark.parametrize("bad", [["controller.law.k_c", 5], "controller.law.k_c=5", 3])
def test_set_must_be_a_dict(bad):
    with pytest.raises(TypeError, match="set must be a dict"):
        prescribed.run("pp", set=bad)


def test_unsupported_value_type():
    with pytest.raises(TypeError, match="controller.law.k_c"):
        prescribed.run("pp", set={"controller.law.k_c": object()})


def test_unknown_scenario():
    with pytest.raises(prescribed.ScenarioError, match="not an embedded scenario"):
        prescribed.run("no-such-scenario")


def test_scenario_of_wrong_type():
    with pytest.raises(TypeError):
        prescribed.run(42)


def test_set_strings_are_taken_as_the_cli_takes_them():
    r = prescribed.run("pp", set={"run.horizon": 0.2, "controller.buffer.replay": "frozen"})
    assert r.metrics["replay"] == "frozen"
    # A string that the command line would read as a number stays a string, and is refused.
    with pytest.raises(prescribed.ScenarioError) as e:
        prescribed.run("pp", set={"run.horizon": "5"})
    assert e.value.key == "run.horizon"


def test_bad_vary():
    with pytest.raises(prescribed.Error):
        prescribed.sweep("pp", vary=["controller.law.k_c=1:2:0"])
    with pytest.raises(prescribed.ScenarioError):
        prescribed.sweep("pp", vary={"controller.law.k_c": [1.0, math.nan]})
    with pytest.raises(prescribed.Error, match="monte_carlo|monte-carlo"):
        prescribed.sweep("pp", monte_carlo=0)


@pytest.mark.parametrize(
    "A,B,Q,R,match",
    [
        (np.eye(3)[:2], F16_B, np.eye(3), 1.0, "dimension|shape|expected"),
        (F16_A, F16_B, np.eye(2), 1.0, "dimension|shape|expected"),
        (F16_A, [0.0, 0.0, 1.0], np.eye(3), 1.0, "dimension|shape|expected|2-D"),
        (F16_A, F16_B, np.eye(3), [[1.0, 0.0]], "dimension|shape|expected"),
        (np.zeros((2, 2, 2)), F16_B, np.eye(3), 1.0, "2-D"),
        (F16_A, F16_B, np.full((3, 3), np.nan), 1.0, "finite|NaN"),
        (F16_A, F16_B, np.eye(3), -1.0, "positive definite"),
        (F16_A, F16_B, -np.eye(3), 1.0, "semidefinite"),
        ([["a"]], F16_B, np.eye(3), 1.0, "real matrix"),
        (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((0, 0)), 1.0, "empty"),
    ],
)
def test_care_bad_input(A, B, Q, R, match):
    with pytest.raises(prescribed.Error, match=match):
        prescribed.care(A, B, Q, R)


def test_care_unstabilisable():
    # An unstable mode the input cannot reach.
    with pytest.raises(prescribed.Error, match="stabilis"):
        prescribed.care([[1.0, 0.0], [0.0, -1.0]], [[0.0], [1.0]], np.eye(2), 1.0)


def test_errors_pickle_with_their_attributes():
    try:
        prescribed.run("pp", set={"controller.law.k_cc": 5})
    except prescribed.ScenarioError as e:
        back = pickle.loads(pickle.dumps(e))
        assert (type(back), str(back), back.key, back.line) == (type(e), str(e), e.key, e.line)
    assert issubclass(prescribed.ScenarioError, prescribed.Error)
