"""Type stubs of the native module ``prescribed._native`` (Rust, PyO3). The documented API is
``prescribed`` itself; these are its building blocks."""

from typing import Any, Callable, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import numpy.typing as npt

def run(
    scenario: str,
    set: Optional[Mapping[str, Any]] = None,
    out: Optional[str] = None,
    progress: Optional[Callable[[float, float], Any]] = None,
) -> Tuple[str, List[str], List[npt.NDArray[np.float64]], List[str], List[float]]:
    """(metrics JSON text, trace.csv column names, columns, notes, the funnel's alpha)."""

def load(scenario: str, set: Optional[Mapping[str, Any]] = None) -> Tuple[str, str, str]:
    """(name, TOML text with the overrides applied, the scenario as JSON text)."""

def suites() -> List[str]: ...

def sweep(
    scenario: str,
    vary: Sequence[str],
    monte_carlo: Optional[int] = None,
    seed: int = 1,
    set: Optional[Mapping[str, Any]] = None,
    progress: Optional[Callable[[float, float], Any]] = None,
) -> Tuple[str, List[str]]:
    """(the sweep.csv text, notes)."""

def plan(
    scenario: str,
    vary: Sequence[str],
    monte_carlo: Optional[int] = None,
    seed: int = 1,
    set: Optional[Mapping[str, Any]] = None,
) -> List[Tuple[int, int, str, List[Tuple[str, str]], List[Tuple[str, float]], str]]:
    """(run, seed, name, varied, drawn, scenario text) per run."""

def row(
    run: int,
    seed: int,
    varied: Sequence[Tuple[str, str]],
    drawn: Sequence[Tuple[str, float]],
    metrics: str,
) -> str:
    """sweep.csv text: header and the run's row."""

def gather(dir: str, results: Optional[str] = None, out: Optional[str] = None) -> str:
    """The folder written."""

def scenarios() -> List[str]: ...
def care(
    a: npt.NDArray[np.float64],
    b: npt.NDArray[np.float64],
    q: npt.NDArray[np.float64],
    r: npt.NDArray[np.float64],
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.complex128]]:
    """(P, K, eigenvalues of A - BK)."""

def simulate(
    scenario: str,
    plant: Tuple[Any, ...],
    model: Optional[Tuple[Any, ...]] = None,
    set: Optional[Mapping[str, Any]] = None,
    out: Optional[str] = None,
    progress: Optional[Callable[[float, float], Any]] = None,
) -> Tuple[str, List[str], List[npt.NDArray[np.float64]], List[str], List[float]]:
    """As run: a plant scenario's settings on ("kind", table) or ("callbacks", f, g, n, m,
    options) (options: theta, names, regressor, lower, upper, linearisation, step)."""

def plant_info(table: Mapping[str, Any]) -> Tuple[str, int, int, List[str], List[float]]:
    """(kind, states, inputs, parameter names, parameter values) of a built-in kind's table."""

def identifiable_counts(n: int, m: int) -> List[int]:
    """The parameter counts online identification is compiled for at n states, m inputs."""
