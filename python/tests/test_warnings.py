"""The notes of a run (the basis pre-flight's findings) reach Python as warnings, not stderr."""

import warnings

import pytest

import prescribed


def test_the_basis_preflight_notes_are_warnings_not_stderr(capfd):
    with pytest.warns(prescribed.PrescribedWarning) as record:
        r = prescribed.run("pp", set={"run.horizon": 0.5})
    texts = [str(w.message) for w in record if w.category is prescribed.PrescribedWarning]
    found = r.metrics["basis_preflight"]["warnings"]
    assert found, "the pp suite's basis pre-flight has findings"
    # One warning per finding, each naming the run, none printed.
    assert len(texts) == len(found)
    assert all(t == f"pp: basis pre-flight: {w}" for t, w in zip(texts, found))
    assert "basis pre-flight" not in capfd.readouterr().err


def test_the_warnings_can_be_silenced():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", prescribed.PrescribedWarning)
        r = prescribed.run("pp", set={"run.horizon": 0.5})
    assert r.metrics["status"] == "completed"


def test_a_sweep_without_notes_warns_nothing():
    with warnings.catch_warnings():
        warnings.simplefilter("error", prescribed.PrescribedWarning)
        rows = prescribed.sweep("pp", monte_carlo=2, set={"run.horizon": 0.2})
    assert len(rows) == 2
