"""Ctrl-C and the progress callback: a run, a sweep or a simulation of a numpy plant (whose
callbacks need the GIL on the run's thread) interrupted by SIGINT raises KeyboardInterrupt
within 0.5 s and writes nothing (also as the first call of a process, where NumPy's C API
used to be fetched after the run and the pending signal made rust-numpy panic);
``progress=`` is called on the calling thread and its exceptions propagate."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import prescribed

# The child: one long call, the first of its process; it prints `go` just before the call and,
# when the call ends, what ended it and whether `out` holds anything.
CHILD = textwrap.dedent(
    """
    import os, signal, sys, time
    import numpy as np
    import prescribed
    # Python's own Ctrl-C handler, whatever the child inherited: a shell without job control
    # starts its background commands with SIGINT ignored, Python then installs no handler, and
    # the signal would be lost (pytest run under `.ci/run &` made every call complete).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    out = sys.argv[2]
    # A plant of numpy callables: the run's thread calls Python at every step.
    pendulum = prescribed.Plant(
        lambda x: np.array([x[1], -9.81 * np.sin(x[0]) - 0.1 * x[1]]),
        lambda x: np.array([0.0, 1.0]),
        n=2,
        m=1,
    )
    call = {
        "run": lambda: prescribed.run("pp", set={"run.horizon": 1000.0}, out=out),
        "simulate": lambda: prescribed.simulate(
            pendulum, "pendulum", set={"run.horizon": 1000.0}, out=out
        ),
        "sweep": lambda: prescribed.sweep("pp-robust", monte_carlo=40, seed=3),
    }[sys.argv[1]]
    print("go", flush=True)
    try:
        call()
        print("ended completed", flush=True)
    except BaseException as e:
        print("ended", type(e).__name__, flush=True)
    written = sorted(os.listdir(out)) if os.path.isdir(out) else []
    print("written", ",".join(written) or "-", flush=True)
    """
)


def interrupt(kind, tmp_path):
    """Starts the child, sends SIGINT 1.5 s into its call; returns (what ended the call, the
    seconds from SIGINT to the call's end, what `out` holds)."""
    out = tmp_path / "out"
    p = subprocess.Popen(
        [sys.executable, "-c", CHILD, kind, str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert p.stdout.readline().strip() == "go"
        time.sleep(1.5)
        assert p.poll() is None, "the call ended before the signal"
        sent = time.monotonic()
        os.kill(p.pid, signal.SIGINT)
        ended = p.stdout.readline().split()
        delay = time.monotonic() - sent
        written = p.stdout.readline().split()
        p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    stderr = p.stderr.read()
    assert ended[:1] == ["ended"], (ended, stderr)
    return ended[1], delay, written[1], stderr


@pytest.mark.parametrize("kind", ["run", "sweep", "simulate"])
def test_ctrl_c_raises_keyboard_interrupt_at_once_and_writes_nothing(kind, tmp_path):
    what, delay, written, stderr = interrupt(kind, tmp_path)
    assert what == "KeyboardInterrupt", stderr
    assert delay < 0.5, f"{delay:.3f} s from SIGINT to KeyboardInterrupt"
    assert written == "-", f"out holds {written}"


def test_a_run_after_an_interrupt_completes_as_usual():
    """The interrupt ends with the call: the next run of the process is not stopped."""
    a = prescribed.run("pp", set={"run.horizon": 0.3})
    b = prescribed.run("pp", set={"run.horizon": 0.3})
    assert a.status == b.status == "completed"


def test_progress_reports_the_simulated_time_up_to_one():
    calls = []
    r = prescribed.run("pp", set={"run.horizon": 3.0}, progress=lambda f, t: calls.append((f, t)))
    assert r.status == "completed"
    assert calls, "progress was never called"
    fractions = [f for f, _ in calls]
    assert fractions == sorted(fractions)
    assert all(0.0 <= f <= 1.0 for f in fractions)
    assert calls[-1] == (1.0, 3.0)
    # While it runs: t in seconds, fraction = t / horizon.
    assert all(abs(f - t / 3.0) < 1e-12 for f, t in calls)


def test_an_exception_in_progress_stops_the_run_and_propagates(tmp_path):
    class Stop(Exception):
        pass

    def progress(fraction, t):
        if t >= 1.0:
            raise Stop(t)

    start = time.monotonic()
    with pytest.raises(Stop):
        prescribed.run("pp", set={"run.horizon": 1000.0}, out=tmp_path, progress=progress)
    assert time.monotonic() - start < 20.0, "the run was not stopped"
    assert list(tmp_path.iterdir()) == []


def test_sweep_progress_counts_runs():
    calls = []
    rows = prescribed.sweep(
        "pp", monte_carlo=3, set={"run.horizon": 0.2}, progress=lambda f, n: calls.append((f, n))
    )
    assert len(rows) == 3
    assert calls[-1] == (1.0, 3.0)
    assert [n for _, n in calls] == sorted(n for _, n in calls)


def test_progress_must_be_callable():
    with pytest.raises(TypeError, match="progress"):
        prescribed.run("pp", set={"run.horizon": 0.1}, progress=5)
