"""Shared fixtures: the command-line binary the package is compared with."""

import csv
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def xtask() -> pathlib.Path:
    """`target/release/xtask` (what `cargo xtask` runs), built if absent; `PRESCRIBED_XTASK`
    names another binary."""
    given = os.environ.get("PRESCRIBED_XTASK")
    if given:
        return pathlib.Path(given)
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    binary = target / "release" / "xtask"
    if not binary.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "xtask"], cwd=REPO, check=True)
    return binary


def cli(xtask, *args, check=True):
    """Runs the binary; returns the completed process (exit code checked against 0 or 3)."""
    p = subprocess.run([str(xtask), *map(str, args)], capture_output=True, text=True)
    if check and p.returncode not in (0, 3):
        raise AssertionError(f"xtask {' '.join(map(str, args))}: exit {p.returncode}\n{p.stderr}")
    return p


def read_metrics(folder):
    with open(pathlib.Path(folder) / "metrics.json", encoding="utf-8") as f:
        return json.load(f)


def read_trace(folder):
    """trace.csv as {column: float64 array}; an empty field (theta outside the funnel) is NaN."""
    with open(pathlib.Path(folder) / "trace.csv", encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    cols = {h: np.array([float(r[i]) if r[i] != "" else np.nan for r in body]) for i, h in enumerate(header)}
    return header, cols


def without_wall(m):
    """The metrics without the wall time (the one key that differs between two runs)."""
    m = dict(m)
    m.pop("wall_time_s")
    return m


def rows_without_wall(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def pytest_configure(config):
    """The basis pre-flight's findings of every learning run are `PrescribedWarning`s
    (`test_warnings.py` checks them); in the other tests they are expected, not findings."""
    config.addinivalue_line("filterwarnings", "ignore::prescribed.PrescribedWarning")
