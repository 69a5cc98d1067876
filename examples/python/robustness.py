"""Funnel-keeping fraction against plant error, for the learned PP controller with and without
online identification: a small Monte Carlo sweep run in parallel, plotted with matplotlib.

    pip install ./python matplotlib
    python examples/python/robustness.py [--draws 8] [--horizon 20] [--out robustness.png]

Each level L scales the scenario files' [monte_carlo] spreads (0.2 for each of the seven plant
parameters) by L / 0.2, so that every parameter of the true plant is drawn uniformly in
[(1 - L) θ, (1 + L) θ]; the controller keeps the nominal model. The runs are planned by
prescribed.plan and run by a ThreadPoolExecutor: prescribed.run releases the GIL, so the threads
use every core. A run keeps the funnel when it completes with no sample outside
|e_i| < alpha_i rho_i(t).

Measured (8 draws, 20 s, seed 1; 80 runs, 63 s wall on a loaded 2-core machine): pp keeps the
funnel in 8, 5, 1, 0, 0 of 8 at L = 0, 5, 10, 20, 30 %, pp-robust in 8 of 8 at every level. The
100-s study of docs/SCENARIOS.md has pp at 2 and 0 of 100 at 5 and 10 %: there the median draw
loses the funnel at 27.6 s and 16.3 s, after this example's horizon.
"""

import argparse
import os
import time
import warnings
from concurrent.futures import ThreadPoolExecutor

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import prescribed  # noqa: E402

LEVELS = [0.0, 0.05, 0.1, 0.2, 0.3]
CONTROLLERS = {"pp": "pp (learned, nominal model)", "pp-robust": "pp-robust (identified model)"}

# Every run warns once with its checks' notes (much the same basis pre-flight findings for
# every draw); the example collects them from Run.notes and prints a count per check instead.
warnings.simplefilter("ignore", prescribed.PrescribedWarning)
NOTES = {}  # (scenario, check) -> runs whose notes name it


def kept_fraction(pool, scenario, level, draws, horizon, seed):
    planned = prescribed.plan(
        scenario,
        monte_carlo=draws,
        seed=seed,
        set={"run.horizon": horizon, "monte_carlo.scale": level / 0.2, "output.figures": False},
    )
    runs = list(pool.map(lambda p: prescribed.run(p["scenario"]), planned))
    for r in runs:
        # Each note reads "<run>: <check>: <finding>".
        checks = {n[len(r.name) + 2 :].split(":")[0] for n in r.notes if n.startswith(f"{r.name}: ")}
        for check in checks:
            NOTES[scenario, check] = NOTES.get((scenario, check), 0) + 1
    rows = [prescribed.row(p, r) for p, r in zip(planned, runs)]
    return sum(r["keeps_funnel"] for r in rows) / len(rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=8, help="plant draws per level")
    ap.add_argument("--horizon", type=float, default=20.0, help="simulated time per run (s)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="robustness.png", help="the PNG to write")
    args = ap.parse_args()

    started = time.perf_counter()
    results = {}
    with ThreadPoolExecutor(max_workers=os.cpu_count()) as pool:
        for name in CONTROLLERS:
            results[name] = [
                kept_fraction(pool, name, level, args.draws, args.horizon, args.seed)
                for level in LEVELS
            ]
            print(name, " ".join(f"L={l:.2f}: {k:.2f}" for l, k in zip(LEVELS, results[name])))
    wall = time.perf_counter() - started

    fig, ax = plt.subplots(figsize=(8, 5), dpi=120)
    for name, label in CONTROLLERS.items():
        ax.plot([100 * l for l in LEVELS], results[name], marker="o", label=label)
    ax.set_xlabel("plant parameter error L [%] (each parameter uniform in [(1 - L)θ, (1 + L)θ])")
    ax.set_ylabel("fraction of runs that keep the funnel [-]")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(
        f"Funnel keeping under plant error: {args.draws} draws per level, "
        f"{args.horizon:g} s per run, seed {args.seed}"
    )
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out} ({2 * len(LEVELS) * args.draws} runs, {wall:.1f} s wall)")
    for (scenario, check), runs in NOTES.items():
        print(f"{scenario}: notes of the {check} in {runs} runs (Run.notes has their texts)")


if __name__ == "__main__":
    main()
