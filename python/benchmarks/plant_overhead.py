"""Wall time of a 100 s run of the shipped `pendulum` scenario (dt 1 ms, learning, then the
two learning checks: three simulations of 100 000 steps) on the pendulum written in numpy
(`prescribed.Plant`, as f and g, and as one fg) and on the library's own `pendulum` kind, with
the number of Python calls per step and the cost of one call.

    python python/benchmarks/plant_overhead.py [--horizon 100] [--repeat 3]
"""

import argparse
import time

import numpy as np

import prescribed

PENDULUM = {"mass": 1.0, "length": 1.0, "damping": 0.1, "g": 9.81}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--horizon", type=float, default=100.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    calls = {"f": 0, "g": 0, "fg": 0}

    def f(x, theta):
        calls["f"] += 1
        m, l, b, g = theta
        return np.array([x[1], (-b * x[1] - m * g * l * np.sin(x[0])) / (m * l * l)])

    def g(x, theta):
        calls["g"] += 1
        return np.array([[0.0], [1.0 / (theta[0] * theta[1] ** 2)]])

    def fg(x, theta):
        calls["fg"] += 1
        m, l, b, gr = theta
        j = m * l * l
        return np.array([x[1], (-b * x[1] - m * gr * l * np.sin(x[0])) / j]), np.array([[0.0], [1.0 / j]])

    sets = {"run.horizon": args.horizon}
    steps = round(args.horizon / 1e-3)
    plants = {
        "built-in pendulum kind": prescribed.Plant.builtin("pendulum", **PENDULUM),
        "numpy f, g": prescribed.Plant(f, g, n=2, m=1, parameters=PENDULUM),
        "numpy fg": prescribed.Plant(fg=fg, n=2, m=1, parameters=PENDULUM),
    }
    for name, plant in plants.items():
        best = float("inf")
        for _ in range(args.repeat):
            for k in calls:
                calls[k] = 0
            start = time.perf_counter()
            r = prescribed.simulate(plant, "pendulum", set=sets)
            best = min(best, time.perf_counter() - start)
        assert r.status == "completed", r.status
        made = calls["f"] + calls["fg"]
        per_step = made / (3 * steps)
        print(
            f"{name:24s} {best:7.2f} s per {args.horizon:g} s run (best of {args.repeat})"
            + (f", {per_step:.2f} evaluations per step (3 simulations)" if made else "")
        )
    x = np.array([0.3, 0.1])
    theta = np.array(list(PENDULUM.values()))
    n = 100_000
    start = time.perf_counter()
    for _ in range(n):
        fg(x, theta)
    print(f"one fg call from Python: {1e6 * (time.perf_counter() - start) / n:.2f} µs")


if __name__ == "__main__":
    main()
