"""Optimal tracking control with prescribed performance, learned online by an off-policy
adaptive critic: the Python face of the Rust workspace ``prescribed``.

A *scenario* is one TOML file that describes a whole closed-loop run (true plant and model,
reference, funnel and cost, basis, critic, initial weights, step, horizon; ``docs/SCENARIOS.md``
in the repository). The functions here run the same code as the command line: ``run("pp")``
gives bit for bit the ``metrics.json`` and ``trace.csv`` of ``cargo xtask run pp``.

Units: time in seconds (s), joint angles in rad, joint rates in rad/s, torques in N·m; costs
and funnel ratios are dimensionless.

    >>> import prescribed
    >>> r = prescribed.run("pp", set={"run.horizon": 5.0})
    >>> r.metrics["status"]
    'completed'
    >>> r.trace["e1"][:3]          # tracking error of joint 1 (rad), every 10 ms

Every computation releases the GIL, so a ``concurrent.futures.ThreadPoolExecutor`` over runs
uses every core; runs are picklable in (a scenario name or text) and out (:class:`Run`), so
``dask.distributed.Client.map(prescribed.run, scenarios)`` works.
"""

from __future__ import annotations

import csv as _csv
import io as _io
import json as _json
import operator as _operator
import os as _os
import warnings as _warnings
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as _np

from . import _native
from ._errors import Error, ScenarioError
from ._plants import BUILTIN_KINDS, LinearPlant, Plant

__all__ = [
    "BUILTIN_KINDS",
    "Error",
    "LinearPlant",
    "Plant",
    "PrescribedWarning",
    "Run",
    "Scenario",
    "ScenarioError",
    "care",
    "gather",
    "lqr",
    "plan",
    "row",
    "run",
    "scenarios",
    "simulate",
    "solve_care",
    "suites",
    "sweep",
]

__version__ = "0.1.0"



class PrescribedWarning(UserWarning):
    """The notes of a run that are results, not errors: the basis pre-flight's findings (a
    rank short of the basis, an LQR value outside its span, …) and the learning checks' (a
    final policy that loses the funnel), which ``cargo xtask run`` prints on stderr. A call
    gives at most one warning, a short list of them; the full texts are in
    :attr:`Run.notes` (and ``metrics["basis_preflight"]["warnings"]``). Silence them with
    ``warnings.simplefilter("ignore", prescribed.PrescribedWarning)``."""


#: The length at which a note is cut in the warning (the full text is in ``Run.notes``).
_NOTE_CHARS = 160


def _short(note: str, what: str = "") -> str:
    first = " ".join(note.split())
    if what and first.startswith(f"{what}: "):
        first = first[len(what) + 2 :]
    return first if len(first) <= _NOTE_CHARS else first[: _NOTE_CHARS - 1].rstrip() + "…"


def _label(source: str) -> str:
    """A scenario argument as a warning names it (TOML text by its first line)."""
    first = source.strip().splitlines()[0] if source.strip() else source
    return first if len(first) <= 60 and "\n" not in source else "a scenario text"


def _warn(what: str, notes: Sequence[str], stacklevel: int = 3) -> None:
    """One warning for all the notes of a call (none without notes)."""
    if not notes:
        return
    count = f"{len(notes)} note" + ("s" if len(notes) > 1 else "")
    lines = [f"{what}: {count} of the run's checks (full text: Run.notes):"]
    lines += [f"  - {_short(n, what)}" for n in notes]
    _warnings.warn("\n".join(lines), PrescribedWarning, stacklevel=stacklevel)


# Trace columns that count things (stored in int64 arrays); every other column is float64.
_COUNT_COLUMNS = ("buffer_stored", "buffer_rank")

#: A scenario: an embedded name, a path to a .toml file, or the TOML text.
ScenarioLike = Union[str, "_os.PathLike[str]"]
#: A folder.
PathLike = Union[str, "_os.PathLike[str]"]
#: A value of ``set``: what ``--set KEY=VALUE`` takes.
SetValue = Union[bool, int, float, str, Sequence[Any], Mapping[str, Any]]
#: The values of one ``vary`` key: a list, or a ``"START:STOP:COUNT"`` string.
VaryValues = Union[str, Sequence[Union[bool, int, float, str]]]


class Run:
    """The result of one closed-loop run (:func:`run`, :func:`simulate`).

    Attributes:
        metrics: the ``metrics.json`` object of SPEC §7 as a dict (``status``, ``t_end_s`` [s],
            ``max_funnel_ratio`` [-], ``cost_integral`` [-], ``final_weights``, ``config``,
            ``deviations``, ``wall_time_s`` [s], …); ``None`` where a metric does not apply.
        trace: the columns of ``trace.csv`` (one row per 10 ms) as 1-D numpy arrays keyed by
            the file's header: ``t`` [s], ``x1 … xn`` (the state; for the paper's arm q1, q2
            [rad], q̇1, q̇2 [rad/s]), ``xr1 … xrn`` (the reference), ``e1 … en`` (the tracking
            error), ``rho1 … rhon`` (the funnel's ρ_i(t)), ``u1 … um`` (the input; the arm's
            [N·m]), ``theta`` (the running cost; NaN where the
            file has an empty field: undefined outside the funnel), ``w1 … wN`` (critic
            weights), ``buffer_stored``, ``buffer_rank`` (int64), ``sigma_min``.
        alpha: the funnel's ``alpha_i`` (the bound on ``|e_i|`` is ``alpha_i rho_i(t)``, the
            one ``max_funnel_ratio`` is measured by); empty for a run without a trace.
        notes: the full texts of the run's notes (the pre-flight's and the learning checks'
            findings), which the call summarised in one :class:`PrescribedWarning`.
    """

    __slots__ = ("metrics", "trace", "alpha", "notes")

    def __init__(
        self,
        metrics: Dict[str, Any],
        trace: Dict[str, _np.ndarray],
        alpha: Sequence[float] = (),
        notes: Sequence[str] = (),
    ):
        self.metrics = metrics
        self.trace = trace
        self.alpha = [float(a) for a in alpha]
        self.notes = list(notes)

    @property
    def name(self) -> str:
        """The scenario's name (``suite`` of the metrics)."""
        return self.metrics["suite"]

    @property
    def status(self) -> str:
        """``completed``, ``barrier_crossed``, ``diverged``, ``infeasible``, ``step_too_large``
        or ``control_undefined``."""
        return self.metrics["status"]

    @property
    def bounds(self) -> Dict[str, _np.ndarray]:
        """The funnel's bounds ``bound_i = alpha_i rho_i(t)`` on ``|e_i|`` at the trace's
        times, keyed ``bound1 …`` (what ``max_funnel_ratio`` divides ``|e_i|`` by)."""
        return {
            f"bound{i}": a * self.trace[f"rho{i}"]
            for i, a in enumerate(self.alpha, start=1)
            if f"rho{i}" in self.trace
        }

    def to_pandas(self):
        """The trace as a ``pandas.DataFrame`` indexed by ``t`` [s]: one column per
        ``trace.csv`` column, then the bounds ``bound1 …`` (``alpha_i rho_i(t)``, see
        :attr:`bounds`). Needs pandas (``pip install pandas``)."""
        try:
            import pandas
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("Run.to_pandas() needs pandas: pip install pandas") from e
        frame = pandas.DataFrame({**self.trace, **self.bounds})
        return frame.set_index("t") if "t" in frame else frame

    def __repr__(self) -> str:
        m = self.metrics
        return (
            f"Run({m.get('suite')!r}, status={m.get('status')!r}, t_end_s={m.get('t_end_s')}, "
            f"rows={len(self.trace.get('t', ()))})"
        )


def _plain(key: str, v: Any) -> Any:
    """A value of ``set`` with numpy's types made Python's: a numpy scalar or 0-d array is its
    number, an n-d array its nested list (what ``--set`` takes)."""
    if isinstance(v, _np.ndarray):
        if v.dtype.kind not in "biuf":
            raise TypeError(
                f"set: `{key}`: a numpy array must hold real numbers or bools, not {v.dtype}"
            )
        return v.item() if v.ndim == 0 else v.tolist()
    if isinstance(v, _np.generic):
        if not isinstance(v, (_np.bool_, _np.integer, _np.floating)):
            raise TypeError(f"set: `{key}`: a numpy value must be real, not {type(v).__name__}")
        return v.item()
    if isinstance(v, Mapping):
        return {k: _plain(f"{key}.{k}", x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(f"{key}.{i}", x) for i, x in enumerate(v, start=1)]
    return v


def _whole(name: str, value: Any, lo: int, hi: int) -> int:
    """An integer argument, refused with its name when it is not one or out of range."""
    if isinstance(value, bool) or not hasattr(type(value), "__index__"):
        raise TypeError(f"{name} must be a whole number, not {type(value).__name__} ({value!r})")
    i = _operator.index(value)
    if not lo <= i <= hi:
        raise ValueError(f"{name} must be in {lo}..={hi}, got {i}")
    return i


_U64 = 2**64 - 1


def _check_progress(progress: Any) -> Any:
    if progress is not None and not callable(progress):
        raise TypeError(
            f"progress must be a callable progress(fraction, value), not {type(progress).__name__}"
        )
    return progress


def _check_set(set: Optional[Mapping[str, SetValue]]) -> Optional[Dict[str, Any]]:
    if set is not None and not isinstance(set, Mapping):
        raise TypeError(
            "set must be a dict of dotted keys to values, e.g. {'controller.law.k_c': 5}, "
            f"not {type(set).__name__}"
        )
    return None if set is None else {k: _plain(str(k), v) for k, v in set.items()}


def _scenario_arg(scenario: ScenarioLike) -> str:
    if isinstance(scenario, _os.PathLike):
        return _os.fspath(scenario)
    if not isinstance(scenario, str):
        raise TypeError(
            "scenario must be an embedded name ('pp'), a path, TOML text or a Scenario, "
            f"not {type(scenario).__name__}"
        )
    return scenario


def _source(
    scenario: Union[ScenarioLike, "Scenario"], set: Optional[Mapping[str, SetValue]]
) -> Tuple[str, Optional[Dict[str, Any]]]:
    """The native arguments of a scenario and ``set``: a :class:`Scenario`'s own overrides
    come first, ``set``'s after them."""
    extra = _check_set(set)
    if isinstance(scenario, Scenario):
        merged = dict(scenario._sets)
        for k, v in (extra or {}).items():
            merged.pop(k, None)
            merged[k] = v
        return scenario._source, (merged or None)
    return _scenario_arg(scenario), extra


class Scenario:
    """A scenario as a value: read and checked once, changed by dotted keys, written back as
    TOML, run by :func:`run`, :func:`sweep` and :func:`plan` (or :meth:`run`).

        >>> s = prescribed.Scenario.load("pp").replace(**{"run.horizon": 20.0})
        >>> s.set("controller.law.k_c", 5)["controller.law.k_c"]
        5.0
        >>> r = s.run()

    Every change is checked at once (a bad key or value raises :class:`ScenarioError` naming
    it). Values are those of ``set`` (numbers, bools, strings, lists, dicts; numpy scalars and
    arrays too).
    """

    __slots__ = ("_source", "_sets", "_name", "_text", "_json")

    def __init__(self, scenario: ScenarioLike, set: Optional[Mapping[str, SetValue]] = None):
        self._source = _scenario_arg(scenario)
        self._sets: Dict[str, Any] = _check_set(set) or {}
        self._check()

    def _check(self) -> None:
        self._name, self._text, self._json = _native.load(self._source, self._sets or None)

    @classmethod
    def load(cls, scenario: ScenarioLike, set: Optional[Mapping[str, SetValue]] = None) -> "Scenario":
        """The scenario ``scenario`` names: an embedded name (:func:`scenarios`), a path to a
        ``.toml`` file or TOML text, with ``set``'s overrides applied.

        Raises:
            ScenarioError: it cannot be read, or it (or an override) is invalid.
        """
        return cls(scenario, set)

    @property
    def name(self) -> str:
        """The run's name (its output folder, ``suite`` of the metrics)."""
        return self._name

    @property
    def overrides(self) -> Dict[str, Any]:
        """The dotted keys set on the loaded scenario, in order."""
        return dict(self._sets)

    def replace(self, settings: Optional[Mapping[str, SetValue]] = None, /, **kw: SetValue) -> "Scenario":
        """A new scenario with these keys set (``replace({"run.horizon": 20.0})`` or
        ``replace(**{"run.horizon": 20.0})``); this one is unchanged."""
        new = Scenario.__new__(Scenario)
        new._source = self._source
        merged = dict(self._sets)
        for k, v in (_check_set({**(settings or {}), **kw}) or {}).items():
            merged.pop(k, None)
            merged[k] = v
        new._sets = merged
        new._check()
        return new

    def set(self, key: str, value: SetValue) -> "Scenario":
        """Sets one dotted key in place (checked at once) and returns this scenario."""
        changed = self.replace({key: value})
        self._sets, self._name, self._text, self._json = (
            changed._sets,
            changed._name,
            changed._text,
            changed._json,
        )
        return self

    def to_toml(self) -> str:
        """The scenario file's text with the overrides applied (each listed in its
        ``[deviations]``): ``prescribed.run(text)`` and ``cargo xtask run FILE`` run it."""
        return self._text

    def to_dict(self) -> Dict[str, Any]:
        """The whole scenario, every default filled in, as nested dicts."""
        return _json.loads(self._json)

    def __getitem__(self, key: str) -> Any:
        """The value at a dotted key (array elements 1-based: ``"run.x0.1"``)."""
        v: Any = self.to_dict()
        for part in key.split("."):
            if isinstance(v, dict) and part in v:
                v = v[part]
            elif isinstance(v, list) and part.isdigit() and 1 <= int(part) <= len(v):
                v = v[int(part) - 1]
            else:
                raise KeyError(key)
        return v

    def run(self, out: Optional[PathLike] = None, progress: Optional[Any] = None) -> "Run":
        """:func:`run` of this scenario."""
        return run(self, out=out, progress=progress)

    def __reduce__(self):
        return (Scenario, (self._source, self._sets or None))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Scenario) and self._text == other._text

    def __hash__(self) -> int:
        return hash(self._text)

    def __repr__(self) -> str:
        sets = f", {len(self._sets)} overrides" if self._sets else ""
        return f"Scenario({self._name!r}{sets})"


def _run_of(source: str, metrics: str, header, columns, notes, alpha) -> Run:
    """A :class:`Run` from what ``_native.run`` and ``_native.simulate`` return, its notes
    given as one warning."""
    m = _json.loads(metrics)
    _warn(str(m.get("suite", source)), notes, stacklevel=4)
    trace = {
        name: (col.astype(_np.int64) if name in _COUNT_COLUMNS else col)
        for name, col in zip(header, columns)
    }
    return Run(m, trace, alpha, notes)


def run(
    scenario: Union[ScenarioLike, Scenario],
    set: Optional[Mapping[str, SetValue]] = None,
    out: Optional[PathLike] = None,
    progress: Optional[Any] = None,
) -> Run:
    """Run one scenario; the same computation as ``cargo xtask run SCENARIO --set KEY=VALUE…``.

    Args:
        scenario: an embedded name (see :func:`scenarios`: ``"pp"``, ``"otcp"``,
            ``"pp-robust"``, …, and the plant scenarios ``"pendulum"``, ``"linear"``,
            ``"attitude"``, ``"arm3"`` of SPEC §16, whose ``[plant]`` names a ``kind``), a
            path to a ``.toml`` file, the TOML text itself (any
            string with a line break or ``=``), a :class:`Scenario`, or the name of a
            reproduction suite that is no scenario file (:func:`suites`:
            ``"baseline-lqr"``, ``"baseline-ctpd"``, ``"baseline-feedforward"``,
            ``"baseline-optimal"``, ``"known-lqr"``, ``"robustness"``), run as ``cargo
            xtask reproduce --suite NAME`` runs it (no ``set``).
        set: overrides, a dict of dotted keys to values, as ``--set`` takes them:
            ``{"controller.law.k_c": 5, "run.horizon": 20.0}`` (``run.horizon`` and
            ``run.dt`` in s; array elements 1-based: ``"controller.cost.alpha.1": 0.15``).
            Values are numbers, bools, strings, lists or dicts, numpy scalars and arrays;
            NaN and infinities are refused.
        out: when given, the run's files (``metrics.json``, ``trace.csv``, and
            ``identification.csv`` for an identified run) are written to ``out/<name>/`` exactly
            as ``cargo xtask run --out OUT`` writes them, without figures (the package draws
            none: ``cargo xtask run`` does); without it nothing is written.
        progress: a callable ``progress(fraction, t)``, called on the calling thread as the
            simulated time ``t`` [s] advances (``fraction`` = ``t`` / horizon, in [0, 1]; a
            last call with 1.0 when the run is done). An exception it raises stops the run
            and propagates (nothing is written).
    Returns:
        a :class:`Run` with ``metrics`` (the ``metrics.json`` dict) and ``trace`` (numpy arrays
        keyed by ``trace.csv``'s columns). A run that loses its funnel or diverges is a
        result (``status`` says how it ended), not an exception.

    Raises:
        ScenarioError: the scenario or an override is invalid (``.key``, ``.line`` say where).
        Error: I/O errors, a folder in use, a hard failure of the simulation.
        TypeError: ``set`` is not a dict, or a value of an unsupported type.
        KeyboardInterrupt: Ctrl-C: the run stops within a few milliseconds of computation
            and nothing is written (``out`` untouched). Every run of the process that is
            computing at that moment (in other threads too) stops with it.

    Warns:
        PrescribedWarning: one warning listing the run's notes (the basis pre-flight's and
        the learning checks' findings; full texts in :attr:`Run.notes`), instead of
        printing them.

    The GIL is released while the run computes (on a thread of its own; the calling thread
    waits for it, watching for Ctrl-C).
    """
    source, sets = _source(scenario, set)
    out_arg = None if out is None else _os.fspath(out)
    metrics, header, columns, notes, alpha = _native.run(
        source, sets, out_arg, _check_progress(progress)
    )
    return _run_of(source, metrics, header, columns, notes, alpha)


def simulate(
    plant: Plant,
    scenario: Union[ScenarioLike, Scenario],
    model: Optional[Plant] = None,
    set: Optional[Mapping[str, SetValue]] = None,
    out: Optional[PathLike] = None,
    progress: Optional[Any] = None,
) -> Run:
    """Run a plant scenario's settings on ``plant``: the closed loop of the library's plain
    route (the controller designed on ``model``, its start the CARE solution of the model's
    linearisation at the origin, the funnel, the critic learning online; then the learning
    checks), integrated on ``plant``. The same :class:`Run` as :func:`run`.

        >>> pendulum = prescribed.Plant(f, g, n=2, m=1, parameters={...})
        >>> r = prescribed.simulate(pendulum, "pendulum", set={"run.horizon": 10.0})

    Args:
        plant: the true plant: a :class:`Plant` of numpy callables, :meth:`Plant.builtin`, or
            a :class:`LinearPlant`.
        scenario: a plant scenario (a file whose ``[plant]`` has a ``kind``: the embedded
            ``"pendulum"``, ``"linear"``, ``"attitude"``, ``"arm3"``, a path, TOML text, or a
            :class:`Scenario`): its reference, basis, ``[controller]``, ``[policy]``,
            ``[run]`` and ``[guard]`` are used, sized to the plant; its ``[plant]`` and
            ``[model]`` are replaced, its ``[monte_carlo]`` is not used.
        model: the plant the controller is designed on (default: ``plant``, the model is
            exact); of the same sizes.
        set, out, progress: as for :func:`run` (``out`` writes ``metrics.json`` and
            ``trace.csv``, and for built-in kinds the figures the file asks for).

    Returns:
        a :class:`Run`. A run whose plant's callables fail is not a result: see Raises.

    Raises:
        Exception: the exception a callable raised (the first), as itself, with a note naming
            the callable, the state and the time the run stopped at.
        Error: a callable returned a wrong shape or a non-finite entry (the message names
            it, the entry, the state and the time); the settings do not fit the plant's sizes
            (the key is named); plant and model differ in size.
        ScenarioError: the scenario or an override is invalid.
        KeyboardInterrupt: Ctrl-C (also while callables run), within a few milliseconds of
            computation; nothing is written.

    Identification (``[identification]``) identifies the model online: a plant kind that is
    linear in its parameters, or a :class:`Plant` of callables given with ``regressor=``
    (the identified model is its ``f``, ``g`` at the estimate). The funnel guard
    (``[guard]``) needs ``x = [q; q̇]`` with ``n = 2m``. The arm's own files (``"pp"``,
    ``"pp-robust"``, …) run on any 4-state, 2-input plant as well.
    """
    if not isinstance(plant, Plant):
        raise TypeError(
            "plant must be a prescribed.Plant (Plant(f, g, n, m), Plant.builtin(kind, ...), "
            f"LinearPlant(A, B)), not {type(plant).__name__}"
        )
    if model is not None and not isinstance(model, Plant):
        raise TypeError(f"model must be a prescribed.Plant or None, not {type(model).__name__}")
    if model is not None and (model.n, model.m) != (plant.n, plant.m):
        raise Error(
            f"model has n = {model.n}, m = {model.m}, the plant n = {plant.n}, m = {plant.m}: "
            "they must agree"
        )
    source, sets = _source(scenario, set)
    out_arg = None if out is None else _os.fspath(out)
    metrics, header, columns, notes, alpha = _native.simulate(
        source,
        plant._native(),
        None if model is None else model._native(),
        sets,
        out_arg,
        _check_progress(progress),
    )
    return _run_of(source, metrics, header, columns, notes, alpha)


def _vary_specs(vary: Optional[Union[Mapping[str, VaryValues], Sequence[str]]]) -> List[str]:
    if vary is None:
        return []
    if isinstance(vary, str):
        return [vary]
    if not isinstance(vary, Mapping):
        specs = list(vary)
        if not all(isinstance(s, str) for s in specs):
            raise TypeError("vary must be a dict {key: values} or a list of 'KEY=SPEC' strings")
        return specs
    specs = []
    for key, values in vary.items():
        if isinstance(values, str):
            specs.append(f"{key}={values}")
            continue
        texts = []
        for v in values:
            if isinstance(v, bool):
                texts.append("true" if v else "false")
            elif isinstance(v, (int, _np.integer)):
                texts.append(str(int(v)))
            elif isinstance(v, (float, _np.floating)):
                if not _np.isfinite(v):
                    raise ScenarioError(f"vary: `{key}`: {v} is not a finite number", key, None)
                texts.append(repr(float(v)))
            elif isinstance(v, str) and not any(c in v for c in ",:="):
                texts.append(v)
            else:
                raise TypeError(
                    f"vary: `{key}`: values must be numbers, bools or strings without , : =, "
                    f"not {v!r}"
                )
        if not texts:
            raise ScenarioError(f"vary: `{key}` has no values", key, None)
        if len(texts) == 1:
            # One value: `KEY=V` (a single value is a list of one, never a START:STOP:COUNT).
            specs.append(f"{key}={texts[0]}")
        else:
            specs.append(f"{key}={','.join(texts)}")
    return specs


def _cell(text: str) -> Any:
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _rows(csv_text: str) -> List[Dict[str, Any]]:
    reader = _csv.DictReader(_io.StringIO(csv_text))
    return [{k: _cell(v) for k, v in r.items()} for r in reader]


def sweep(
    scenario: Union[ScenarioLike, Scenario],
    vary: Optional[Union[Mapping[str, VaryValues], Sequence[str]]] = None,
    monte_carlo: Optional[int] = None,
    seed: int = 1,
    set: Optional[Mapping[str, SetValue]] = None,
    progress: Optional[Any] = None,
    plant: Optional[Plant] = None,
) -> List[Dict[str, Any]]:
    """Run a sweep in memory; the rows of ``sweep.csv`` of ``cargo xtask sweep`` (nothing is
    written).

    Args:
        scenario: as for :func:`run`.
        vary: the grid, a dict of dotted keys to a list of values
            (``{"controller.law.k_c": [5, 10]}``) or to a ``"START:STOP:COUNT"`` string
            (``{"controller.law.k_c": "2:20:10"}``), or a list of ``--vary`` strings
            (``["controller.law.k_c=2:20:10"]``); the last key changes fastest.
        monte_carlo: draws per grid point from the scenario's ``[monte_carlo]`` spreads (the
            true plant's parameters and ``x0``; the model stays nominal).
        seed: seed of the draws (run i has its own stream derived from ``seed`` and i).
        set: fixed overrides for every run, as for :func:`run`.
        progress: a callable ``progress(fraction, runs_done)``, called on the calling thread
            as runs finish; an exception it raises stops the sweep and propagates.
        plant: your own plant (a :class:`Plant` of numpy callables, or any :class:`Plant`)
            instead of the scenario's ``[plant]``: every run is :func:`simulate` of the
            planned run's scenario (the same runs, seeds and draws as without ``plant``) on
            ``plant`` with the drawn ``plant.NAME`` values applied by name
            (:meth:`Plant.with_parameters`), the controller designed on ``plant`` itself
            (the model stays nominal, as the file's sweep keeps its ``[model]``). A drawn
            name that ``plant`` does not have is a ``ValueError`` before any run. Runs one
            after the other on the calling thread (the callables need the GIL).

    Returns:
        one dict per run, keyed by ``sweep.csv``'s columns: ``run``, ``seed``, the varied keys,
        the drawn values, ``status``, ``keeps_funnel`` (bool), ``t_end_s`` [s],
        ``first_violation_time_s`` [s], ``max_funnel_ratio`` [-], ``max_funnel_index``,
        ``settling_1e-2_s`` [s], ``settling_1e-3_s`` [s], ``cost_integral``,
        ``comparison_cost_integral``, ``wall_time_s`` [s]; ``None`` where the file has an
        empty field.

    Raises:
        ScenarioError, Error: as :func:`run`. ValueError, TypeError: ``monte_carlo`` or
            ``seed`` is not a whole number >= 0 (the message names it).
        KeyboardInterrupt: Ctrl-C stops every run of the sweep within milliseconds.

    Warns:
        PrescribedWarning: one warning listing the runs' notes (each text once).

    Runs go in parallel on rayon's pool (``RAYON_NUM_THREADS``), with the GIL released.
    """
    if plant is not None:
        return _sweep_plant(plant, scenario, vary, monte_carlo, seed, set, progress)
    source, sets = _source(scenario, set)
    mc = None if monte_carlo is None else _whole("monte_carlo", monte_carlo, 0, _U64)
    text, notes = _native.sweep(
        source,
        _vary_specs(vary),
        mc,
        _whole("seed", seed, 0, _U64),
        sets,
        _check_progress(progress),
    )
    _warn(f"sweep of {_label(source)}", notes)
    return _rows(text)


def _sweep_plant(
    plant: Plant,
    scenario: Union[ScenarioLike, Scenario],
    vary: Optional[Union[Mapping[str, VaryValues], Sequence[str]]],
    monte_carlo: Optional[int],
    seed: int,
    set: Optional[Mapping[str, SetValue]],
    progress: Optional[Any],
) -> List[Dict[str, Any]]:
    """:func:`sweep` on the caller's plant: the planned runs, each simulated on the plant with
    its drawn ``plant.*`` values, the controller designed on the plant as given."""
    if not isinstance(plant, Plant):
        raise TypeError(
            "plant must be a prescribed.Plant (Plant(f, g, n, m), Plant.builtin(kind, ...), "
            f"LinearPlant(A, B)) or None, not {type(plant).__name__}"
        )
    check = _check_progress(progress)
    planned = plan(scenario, vary=vary, monte_carlo=monte_carlo, seed=seed, set=set)
    # Every drawn plant parameter must be one of the plant's, checked before any run.
    names = plant.parameters
    draws = []
    for entry in planned:
        changes = {}
        for key, value in entry["drawn"]:
            if not key.startswith("plant."):
                continue  # x0 and other draws are in the run's scenario text
            name = key[len("plant.") :]
            if name not in names:
                raise ValueError(
                    f"run {entry['run']}: the scenario's [monte_carlo] draws {key!r}, which this "
                    f"{plant.kind} plant does not have; its parameters: " + ", ".join(names)
                )
            changes[name] = float(value)
        draws.append(changes)
    rows: List[Dict[str, Any]] = []
    notes: List[str] = []
    for k, (entry, changes) in enumerate(zip(planned, draws), start=1):
        truth = plant.with_parameters(changes) if changes else plant
        with _warnings.catch_warnings():
            _warnings.simplefilter("ignore", PrescribedWarning)
            result = simulate(truth, entry["scenario"], model=plant)
        notes += [n for n in result.notes if n not in notes]
        rows.append(row(entry, result))
        if check is not None:
            check(k / len(planned), k)
    _warn(f"sweep of {_label(_source(scenario, None)[0])}", notes)
    return rows


def plan(
    scenario: Union[ScenarioLike, Scenario],
    vary: Optional[Union[Mapping[str, VaryValues], Sequence[str]]] = None,
    monte_carlo: Optional[int] = None,
    seed: int = 1,
    set: Optional[Mapping[str, SetValue]] = None,
) -> List[Dict[str, Any]]:
    """The runs of a sweep, checked but not run (what ``cargo xtask sweep --emit`` writes), for
    an engine of your own: ``client.map(prescribed.run, [p["scenario"] for p in plan(...)])``.

    Arguments as for :func:`sweep`. Each entry has ``run`` (1-based), ``seed``, ``name``,
    ``varied`` (list of ``(key, value text)``), ``drawn`` (list of ``(name, value)``) and
    ``scenario`` (the run's complete TOML text, which :func:`run` takes). :func:`row` turns an
    entry and its :class:`Run` into the run's ``sweep.csv`` row.
    """
    source, sets = _source(scenario, set)
    mc = None if monte_carlo is None else _whole("monte_carlo", monte_carlo, 0, _U64)
    planned = _native.plan(source, _vary_specs(vary), mc, _whole("seed", seed, 0, _U64), sets)
    return [
        {"run": r, "seed": s, "name": n, "varied": v, "drawn": d, "scenario": t}
        for (r, s, n, v, d, t) in planned
    ]


def row(entry: Mapping[str, Any], result: Run) -> Dict[str, Any]:
    """The ``sweep.csv`` row of a planned run (an entry of :func:`plan`) and its :class:`Run`,
    computed as ``cargo xtask sweep`` and ``cargo xtask gather`` compute it."""
    text = _native.row(
        int(entry["run"]),
        int(entry["seed"]),
        [tuple(kv) for kv in entry["varied"]],
        [tuple(kv) for kv in entry["drawn"]],
        _json.dumps(result.metrics),
    )
    return _rows(text)[0]


def gather(
    dir: PathLike,
    results: Optional[PathLike] = None,
    out: Optional[PathLike] = None,
) -> Dict[str, Any]:
    """``cargo xtask gather DIR``: read the finished runs of a ``cargo xtask sweep … --emit DIR``
    folder back into ``sweep.csv``, ``summary.json`` and ``SUMMARY.md`` (no figures: ``cargo
    xtask gather`` draws them).

    Args:
        dir: the ``--emit`` folder (its ``runs.csv`` and scenario files).
        results: where the runs wrote their folders (``xtask run FILE --out RESULTS``);
            default ``DIR/results``.
        out: the folder to write; default ``DIR/sweep``.

    Returns:
        ``summary.json`` as a dict, with ``missing`` (runs without a ``metrics.json``),
        ``failed`` (runs that did not complete), ``rows`` (the rows of ``sweep.csv``, as
        :func:`sweep` gives them) and ``out`` (the folder written).

    Raises:
        Error: a folder whose ``runs.csv`` does not match its files, a result that is not the
            run of its file, I/O errors; nothing is written then.
    """
    folder = _native.gather(
        _os.fspath(dir),
        None if results is None else _os.fspath(results),
        None if out is None else _os.fspath(out),
    )
    with open(_os.path.join(folder, "summary.json"), encoding="utf-8") as f:
        summary = _json.load(f)
    with open(_os.path.join(folder, "sweep.csv"), encoding="utf-8") as f:
        summary["rows"] = _rows(f.read())
    summary["out"] = folder
    return summary


def scenarios() -> List[str]:
    """The names of the embedded scenarios: the reproduction suites that are scenario files,
    then the plant scenarios (``pendulum``, ``linear``, ``attitude``, ``arm3``)."""
    return list(_native.scenarios())


def suites() -> List[str]:
    """The names of every reproduction suite (``cargo xtask reproduce --suite NAME``), in
    report order: the embedded scenarios among them and those that are code
    (``baseline-lqr``, ``baseline-ctpd``, …); :func:`run` runs each by name."""
    return list(_native.suites())


def _matrix(name: str, m: Any) -> _np.ndarray:
    try:
        raw = _np.asarray(m)
    except (TypeError, ValueError) as e:
        raise Error(f"{name} must be a real matrix: {e}") from e
    if _np.iscomplexobj(raw):
        bad = _np.flatnonzero(_np.imag(raw) != 0)
        where = (
            f"entry {tuple(int(i) for i in _np.unravel_index(bad[0], raw.shape))} = {raw.flat[bad[0]]!r}"
            if bad.size
            else "every imaginary part is 0, pass .real"
        )
        raise Error(
            f"{name} is complex (dtype {raw.dtype}; {where}): the CARE solver takes real "
            "matrices only, and dropping the imaginary part would solve another equation"
        )
    try:
        a = _np.asarray(raw, dtype=_np.float64)
    except (TypeError, ValueError) as e:
        raise Error(f"{name} must be a real matrix: {e}") from e
    if a.ndim == 0:
        a = a.reshape(1, 1)
    if a.ndim != 2:
        raise Error(f"{name} must be a 2-D matrix, got an array of shape {a.shape}")
    return a


def _solve(A: Any, B: Any, Q: Any, R: Any) -> Dict[str, Any]:
    P, K, E, residual, abscissa, method, sign_its, newton = _native.care(
        _matrix("A", A), _matrix("B", B), _matrix("Q", Q), _matrix("R", R)
    )
    return {
        "P": P,
        "K": K,
        "E": E,
        "residual": residual,
        "closed_loop_abscissa": abscissa,
        "method": method,
        "sign_iterations": sign_its,
        "newton_steps": newton,
    }


def solve_care(A: Any, B: Any, Q: Any, R: Any) -> Dict[str, Any]:
    """:func:`care` with the solver's report.

    Returns:
        a dict: ``P``, ``K`` (as :func:`care`), ``E`` (eigenvalues of ``A − BK``),
        ``residual`` (relative, ``‖AᵀP + PA − PBR⁻¹BᵀP + Q‖_F / (‖AᵀP‖_F + ‖PA‖_F +
        ‖PBR⁻¹BᵀP‖_F + ‖Q‖_F)``, at most 1e-10 for a returned solution),
        ``closed_loop_abscissa`` (``max Re E`` < 0), ``method`` (``"sign-function"`` or
        ``"sign-function+newton-kleinman"``), ``sign_iterations`` and ``newton_steps``.

    Raises:
        Error: as :func:`care`.
    """
    return _solve(A, B, Q, R)


def care(A: Any, B: Any, Q: Any, R: Any) -> Tuple[_np.ndarray, _np.ndarray]:
    """The stabilising solution of the continuous algebraic Riccati equation
    ``AᵀP + PA − PBR⁻¹BᵀP + Q = 0`` and its gain.

    Args:
        A: n×n state matrix. B: n×m input matrix. Q: n×n symmetric positive semidefinite state
            weight. R: m×m symmetric positive definite input weight (a scalar for m = 1).
            Anything ``numpy.asarray`` takes, real (a complex array is refused, not truncated);
            n and m at most 1000.

    Returns:
        ``(P, K)``: P (n×n, symmetric), K = R⁻¹BᵀP (m×n), so that ``u = −Kx`` is optimal for
        ``∫ xᵀQx + uᵀRu dt``.

    Raises:
        Error: wrong shapes or sizes above 1000, complex, non-finite (the entry is named) or
            non-symmetric data, R not positive definite, Q not positive semidefinite, no
            stabilising solution (the reason named: an unstable mode the input cannot reach, a
            Hamiltonian eigenvalue on the imaginary axis, with its value).

    The solver is ``critic``'s (matrix sign function of the Hamiltonian, then Newton–Kleinman
    refinement; O(n³)), checked by its residual and the closed loop's eigenvalues (see
    :func:`solve_care` for the report); the GIL is released while it computes.
    """
    s = _solve(A, B, Q, R)
    return s["P"], s["K"]


def lqr(A: Any, B: Any, Q: Any, R: Any) -> Tuple[_np.ndarray, _np.ndarray, _np.ndarray]:
    """The linear quadratic regulator, in python-control's order: ``(K, P, E)``.

    Arguments as for :func:`care`. Returns K (m×n, ``u = −Kx``), P (n×n, the CARE solution) and
    E (the n closed-loop eigenvalues of ``A − BK``, complex, in rad/s).
    """
    s = _solve(A, B, Q, R)
    return s["K"], s["P"], s["E"]
