"""The notes of a run (the basis pre-flight's and the learning checks' findings) reach Python
as one warning per call, not on stderr; their full texts are in `Run.notes`."""

import warnings

import pytest

import prescribed


def test_a_learning_run_gives_one_warning_listing_its_notes(capfd):
    with pytest.warns(prescribed.PrescribedWarning) as record:
        r = prescribed.run("pp", set={"run.horizon": 0.5})
    texts = [str(w.message) for w in record if w.category is prescribed.PrescribedWarning]
    found = r.metrics["basis_preflight"]["warnings"]
    assert found, "the pp suite's basis pre-flight has findings"
    assert len(texts) == 1, texts
    # The full texts, each naming the run.
    assert r.notes[: len(found)] == [f"pp: basis pre-flight: {w}" for w in found]
    # The warning: a header naming the run and the count, then one short line per note.
    lines = texts[0].splitlines()
    assert lines[0].startswith(f"pp: {len(r.notes)} note")
    assert len(lines) == 1 + len(r.notes)
    assert all(len(line) <= 4 + 160 for line in lines[1:])
    assert "basis pre-flight" not in capfd.readouterr().err


def test_the_warnings_can_be_silenced():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", prescribed.PrescribedWarning)
        r = prescribed.run("pp", set={"run.horizon": 0.5})
    assert r.metrics["status"] == "completed"


def test_a_sweep_warns_once():
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always", prescribed.PrescribedWarning)
        rows = prescribed.sweep("pp", monte_carlo=3, set={"run.horizon": 0.5})
    assert len(rows) == 3
    assert len([w for w in record if w.category is prescribed.PrescribedWarning]) <= 1


def test_a_sweep_without_notes_warns_nothing():
    with warnings.catch_warnings():
        warnings.simplefilter("error", prescribed.PrescribedWarning)
        rows = prescribed.sweep("pp", monte_carlo=2, set={"run.horizon": 0.2})
    assert len(rows) == 2


def test_a_simulation_of_a_numpy_plant_gives_one_warning_for_all_its_notes():
    """simulate (a plant of callables on the pp suite's settings, whose pre-flight has
    findings) warns as run does: once, listing every note."""
    from test_identify import numpy_arm

    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always", prescribed.PrescribedWarning)
        r = prescribed.simulate(numpy_arm(), "pp", set={"run.horizon": 0.5})
    texts = [str(w.message) for w in record if w.category is prescribed.PrescribedWarning]
    assert r.notes, "the pp settings' basis pre-flight has findings"
    assert len(texts) == 1, texts
    assert len(texts[0].splitlines()) == 1 + len(r.notes)
