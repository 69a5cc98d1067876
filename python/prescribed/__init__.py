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
import os as _os
import warnings as _warnings
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as _np

from . import _native
from ._errors import Error, ScenarioError

__all__ = [
    "Error",
    "PrescribedWarning",
    "Run",
    "ScenarioError",
    "care",
    "gather",
    "lqr",
    "plan",
    "row",
    "run",
    "scenarios",
    "solve_care",
    "sweep",
]

__version__ = "0.1.0"



class PrescribedWarning(UserWarning):
    """A note of a run that is a result, not an error: the basis pre-flight's findings (a rank
    short of the basis, an LQR value outside its span, …), which ``cargo xtask run`` prints on
    stderr. Each is also in the run's metrics (``metrics["basis_preflight"]["warnings"]``);
    silence them with ``warnings.simplefilter("ignore", prescribed.PrescribedWarning)``."""


def _warn(notes: Sequence[str]) -> None:
    for note in notes:
        _warnings.warn(note, PrescribedWarning, stacklevel=3)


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
    """The result of one closed-loop run (:func:`run`).

    Attributes:
        metrics: the ``metrics.json`` object of SPEC §7 as a dict (``status``, ``t_end_s`` [s],
            ``max_funnel_ratio`` [-], ``cost_integral`` [-], ``final_weights``, ``config``,
            ``deviations``, ``wall_time_s`` [s], …); ``None`` where a metric does not apply.
        trace: the columns of ``trace.csv`` (one row per 10 ms) as 1-D numpy arrays keyed by
            the file's header: ``t`` [s], ``x1 … x4`` (q1, q2 [rad], q̇1, q̇2 [rad/s]),
            ``xr1 … xr4`` (the reference), ``e1 … e4`` (the tracking error), ``rho1 … rho4``
            (the funnel's ρ_i(t)), ``u1, u2`` [N·m], ``theta`` (the running cost; NaN where the
            file has an empty field: undefined outside the funnel), ``w1 … wN`` (critic
            weights), ``buffer_stored``, ``buffer_rank`` (int64), ``sigma_min``.
    """

    __slots__ = ("metrics", "trace")

    def __init__(self, metrics: Dict[str, Any], trace: Dict[str, _np.ndarray]):
        self.metrics = metrics
        self.trace = trace

    @property
    def name(self) -> str:
        """The scenario's name (``suite`` of the metrics)."""
        return self.metrics["suite"]

    @property
    def status(self) -> str:
        """``completed``, ``barrier_crossed``, ``diverged``, ``infeasible``, ``step_too_large``
        or ``control_undefined``."""
        return self.metrics["status"]

    def to_pandas(self):
        """The trace as a ``pandas.DataFrame`` (one column per ``trace.csv`` column; needs
        pandas: ``pip install pandas``)."""
        try:
            import pandas
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("Run.to_pandas() needs pandas: pip install pandas") from e
        return pandas.DataFrame(self.trace)

    def __repr__(self) -> str:
        m = self.metrics
        return (
            f"Run({m.get('suite')!r}, status={m.get('status')!r}, t_end_s={m.get('t_end_s')}, "
            f"rows={len(self.trace.get('t', ()))})"
        )


def _check_set(set: Optional[Mapping[str, SetValue]]) -> Optional[Mapping[str, SetValue]]:
    if set is not None and not isinstance(set, Mapping):
        raise TypeError(
            "set must be a dict of dotted keys to values, e.g. {'controller.law.k_c': 5}, "
            f"not {type(set).__name__}"
        )
    return None if set is None else dict(set)


def _scenario_arg(scenario: ScenarioLike) -> str:
    if isinstance(scenario, _os.PathLike):
        return _os.fspath(scenario)
    if not isinstance(scenario, str):
        raise TypeError(
            "scenario must be an embedded name ('pp'), a path or TOML text, "
            f"not {type(scenario).__name__}"
        )
    return scenario


def run(
    scenario: ScenarioLike,
    set: Optional[Mapping[str, SetValue]] = None,
    out: Optional[PathLike] = None,
) -> Run:
    """Run one scenario; the same computation as ``cargo xtask run SCENARIO --set KEY=VALUE…``.

    Args:
        scenario: an embedded name (see :func:`scenarios`: ``"pp"``, ``"otcp"``,
            ``"pp-robust"``, …), a path to a ``.toml`` file, or the TOML text itself (any
            string with a line break or ``=``).
        set: overrides, a dict of dotted keys to values, as ``--set`` takes them:
            ``{"controller.law.k_c": 5, "run.horizon": 20.0}`` (``run.horizon`` and
            ``run.dt`` in s; array elements 1-based: ``"controller.cost.alpha.1": 0.15``).
            Values are numbers, bools, strings, lists or dicts; NaN and infinities are refused.
        out: when given, the run's files (``metrics.json``, ``trace.csv``, and
            ``identification.csv`` for an identified run) are written to ``out/<name>/`` exactly
            as ``cargo xtask run --out OUT`` writes them, without figures (the package draws
            none: ``cargo xtask run`` does); without it nothing is written.

    Returns:
        a :class:`Run` with ``metrics`` (the ``metrics.json`` dict) and ``trace`` (numpy arrays
        keyed by ``trace.csv``'s columns). A run that loses its funnel or diverges is a
        result (``status`` says how it ended), not an exception.

    Raises:
        ScenarioError: the scenario or an override is invalid (``.key``, ``.line`` say where).
        Error: I/O errors, a folder in use, a hard failure of the simulation.
        TypeError: ``set`` is not a dict, or a value of an unsupported type.

    Warns:
        PrescribedWarning: once per note of the run (the basis pre-flight's findings), instead
        of printing them.

    The GIL is released while the run computes.
    """
    set = _check_set(set)
    out_arg = None if out is None else _os.fspath(out)
    metrics, header, columns, notes = _native.run(_scenario_arg(scenario), set, out_arg)
    _warn(notes)
    trace = {
        name: (col.astype(_np.int64) if name in _COUNT_COLUMNS else col)
        for name, col in zip(header, columns)
    }
    return Run(_json.loads(metrics), trace)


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
    scenario: ScenarioLike,
    vary: Optional[Union[Mapping[str, VaryValues], Sequence[str]]] = None,
    monte_carlo: Optional[int] = None,
    seed: int = 1,
    set: Optional[Mapping[str, SetValue]] = None,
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

    Returns:
        one dict per run, keyed by ``sweep.csv``'s columns: ``run``, ``seed``, the varied keys,
        the drawn values, ``status``, ``keeps_funnel`` (bool), ``t_end_s`` [s],
        ``first_violation_time_s`` [s], ``max_funnel_ratio`` [-], ``max_funnel_index``,
        ``settling_1e-2_s`` [s], ``settling_1e-3_s`` [s], ``cost_integral``,
        ``comparison_cost_integral``, ``wall_time_s`` [s]; ``None`` where the file has an
        empty field.

    Runs go in parallel on rayon's pool (``RAYON_NUM_THREADS``), with the GIL released.
    """
    text, notes = _native.sweep(
        _scenario_arg(scenario), _vary_specs(vary), monte_carlo, seed, _check_set(set)
    )
    _warn(notes)
    return _rows(text)


def plan(
    scenario: ScenarioLike,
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
    planned = _native.plan(
        _scenario_arg(scenario), _vary_specs(vary), monte_carlo, seed, _check_set(set)
    )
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
    """The names of the embedded scenarios (the reproduction suites that are scenario files)."""
    return list(_native.scenarios())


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
