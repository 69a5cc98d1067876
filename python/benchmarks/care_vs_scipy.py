"""prescribed.care against scipy.linalg.solve_continuous_are, in the same process and on the
same matrices: a seeded random stabilisable system (A = G/sqrt(n) + I/2 with G standard normal,
about half the open-loop eigenvalues unstable; B n x n/4 standard normal; Q = I, R = I) and the
CAREX examples 3.1 (vehicles, n = 199), 4.2 (heat flow, n = 200) and 4.3 (springs, n = 200)
rebuilt here from their definitions.

Usage: python python/benchmarks/care_vs_scipy.py [--sizes 60 100 200] [--repeat 3]

Prints a Markdown table: n, the best-of-repeat wall time of each solver, their ratio, the
relative residual of each solution (the solver-independent definition below) and the relative
difference of the two solutions. Each solver runs with what it is given: SciPy with its BLAS
threads, prescribed single-threaded (faer without rayon).
"""

import argparse
import time

import numpy as np
import scipy.linalg as sl

import prescribed


def residual(A, B, Q, R, P):
    G = B @ np.linalg.solve(R, B.T)
    atp, pa, pgp = A.T @ P, P @ A, P @ G @ P
    return np.linalg.norm(atp + pa - pgp + Q) / (
        np.linalg.norm(atp) + np.linalg.norm(pa) + np.linalg.norm(pgp) + np.linalg.norm(Q)
    )


def random_system(n, seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n) + 0.5 * np.eye(n)
    B = rng.standard_normal((n, max(n // 4, 2)))
    return A, B, np.eye(n), np.eye(B.shape[1])


def best_of(f, repeat):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


def row(name, A, B, Q, R, repeat):
    ts, X = best_of(lambda: sl.solve_continuous_are(A, B, Q, R), repeat)
    tp, (P, _) = best_of(lambda: prescribed.care(A, B, Q, R), repeat)
    diff = np.linalg.norm(P - X) / np.linalg.norm(X)
    return (
        f"| {name} | {A.shape[0]} | {tp:.3f} | {ts:.3f} | {tp / ts:.2f} | "
        f"{residual(A, B, Q, R, P):.1e} | {residual(A, B, Q, R, X):.1e} | {diff:.1e} |"
    )


def vehicles(l):
    n = 2 * l - 1
    A, B, C = np.zeros((n, n)), np.zeros((n, l)), np.zeros((l - 1, n))
    for i in range(1, n + 1):
        if i % 2 == 1:
            A[i - 1, i - 1] = -1.0
            B[i - 1, (i + 1) // 2 - 1] = 1.0
        else:
            A[i - 1, i - 2], A[i - 1, i] = 1.0, -1.0
            C[i // 2 - 1, i - 1] = 1.0
    return A, B, 10.0 * C.T @ C, np.eye(l)


def hat(i, n, lo, hi):
    h1 = n + 1.0
    b1, b2 = max((i - 1) / h1, lo), min((i + 1) / h1, hi)
    if b1 >= b2:
        return 0.0
    v = b2 - b1
    t = min(b2, i / h1)
    if b1 < t:
        v += h1 * (t * t - b1 * b1) / 2 + i * (b1 - t)
    t = max(b1, i / h1)
    if t < b2:
        v -= h1 * (b2 * b2 - t * t) / 2 + i * (t - b2)
    return v


def heat(n, a=0.01):
    h1 = n + 1.0
    K = a * h1 * (np.diag(-2.0 * np.ones(n)) + np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1))
    M = (np.diag(4.0 * np.ones(n)) + np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1)) / (6 * h1)
    b = np.array([[hat(i, n, 0.2, 0.3)] for i in range(1, n + 1)])
    c = np.array([[hat(i, n, 0.2, 0.3) for i in range(1, n + 1)]])
    return np.linalg.solve(M, K), np.linalg.solve(M, b), c.T @ c, np.eye(1)


def springs(l, mu=4.0, delta=4.0, kappa=1.0):
    n = 2 * l
    A = np.zeros((n, n))
    A[:l, l:] = np.eye(l)
    A[l:, l:] = -delta / mu * np.eye(l)
    t = kappa / mu
    A[l, 0], A[l, 1], A[n - 1, l - 2], A[n - 1, l - 1] = -t, t, t, -t
    for i in range(2, l):
        A[l + i - 1, i - 1], A[l + i - 1, i], A[l + i - 1, i - 2] = -2 * t, t, t
    B = np.zeros((n, 2))
    B[l, 0], B[n - 1, 1] = 1 / mu, -1 / mu
    return A, B, np.eye(n), np.eye(2)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[60, 100, 200])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print("| system | n | prescribed [s] | SciPy [s] | ratio | residual (ours) | residual (SciPy) | ‖P − X‖/‖X‖ |")
    print("|---|---|---|---|---|---|---|---|")
    for n in args.sizes:
        print(row("random", *random_system(n, seed=n), args.repeat), flush=True)
    print(row("CAREX 3.1 (l = 100)", *vehicles(100), args.repeat), flush=True)
    print(row("CAREX 4.2 (n = 200)", *heat(200), args.repeat), flush=True)
    print(row("CAREX 4.3 (l = 100)", *springs(100), args.repeat), flush=True)


if __name__ == "__main__":
    main()
