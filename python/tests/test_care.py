"""care / lqr against python-control on the F-16 short-period model (SPEC §8)."""

import numpy as np
import pytest

import prescribed

control = pytest.importorskip("control")

A = np.array([[-1.01887, 0.90506, -0.00215], [0.82225, -1.07741, -0.17555], [0.0, 0.0, -1.0]])
B = np.array([[0.0], [0.0], [1.0]])
Q = np.eye(3)
R = np.array([[1.0]])


def residual(P):
    return A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T) @ P + Q


def test_care_matches_python_control():
    P, K = prescribed.care(A, B, Q, R)
    X, L, G = control.care(A, B, Q, R)
    # Both solvers are backward stable on this well-conditioned problem: agreement to a few
    # ulps of |P| ~ 1, with room for the different algorithms (sign function vs Schur).
    np.testing.assert_allclose(P, X, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(K, G, rtol=1e-10, atol=1e-12)
    assert np.abs(residual(P)).max() < 1e-12
    np.testing.assert_allclose(P, P.T, rtol=0, atol=1e-15)


def test_lqr_matches_python_control():
    K, P, E = prescribed.lqr(A, B, Q, R)
    Kc, Pc, Ec = control.lqr(A, B, Q, R)
    np.testing.assert_allclose(K, Kc, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(P, Pc, rtol=1e-10, atol=1e-12)
    key = lambda z: (round(z.real, 9), round(z.imag, 9))
    np.testing.assert_allclose(sorted(E, key=key), sorted(np.asarray(Ec, dtype=complex), key=key), rtol=1e-9, atol=1e-12)
    assert E.dtype == np.complex128 and np.all(E.real < 0)


def test_scalar_r_and_lists():
    K, P, E = prescribed.lqr(A.tolist(), B.tolist(), Q.tolist(), 1.0)
    Kc, _, _ = control.lqr(A, B, Q, R)
    np.testing.assert_allclose(K, Kc, rtol=1e-10, atol=1e-12)


def test_tracking_known_answer():
    # SPEC §8: the regulation part of the tracking problem, A = [[0,1],[-1,-1]], B = [0,1]^T,
    # Q = I, R = 1, has P = [[1.37841, 0.41421], [0.41421, 0.68179]] (5 digits).
    P, _ = prescribed.care([[0.0, 1.0], [-1.0, -1.0]], [[0.0], [1.0]], np.eye(2), 1.0)
    np.testing.assert_allclose(P, [[1.37841, 0.41421], [0.41421, 0.68179]], atol=5e-6)


def _random_stabilisable(n, seed):
    # Half the open-loop eigenvalues unstable, n/4 inputs: well conditioned (|P| ~ 1e3-1e4),
    # so two backward-stable solvers agree to ~1e-12.
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n) + 0.5 * np.eye(n)
    B = rng.standard_normal((n, n // 4))
    return A, B, np.eye(n), np.eye(n // 4)


@pytest.mark.parametrize("n", [80, 100])
def test_care_agrees_with_scipy_on_random_systems(n):
    sl = pytest.importorskip("scipy.linalg")
    A, B, Q, R = _random_stabilisable(n, seed=n)
    X = sl.solve_continuous_are(A, B, Q, R)
    s = prescribed.solve_care(A, B, Q, R)
    P = s["P"]
    assert np.linalg.norm(P - X) <= 1e-8 * np.linalg.norm(X)
    assert s["residual"] <= 1e-10
    assert s["closed_loop_abscissa"] < 0 and np.all(s["E"].real < 0)
    assert s["method"].startswith("sign-function")


@pytest.mark.parametrize("which", ["A", "B", "Q", "R"])
def test_complex_input_is_refused_by_name(which):
    args = {"A": A, "B": B, "Q": Q, "R": R}
    args[which] = np.asarray(args[which], dtype=complex)
    args[which].flat[0] += 1e-3j
    with pytest.raises(prescribed.Error, match=rf"^{which} is complex"):
        prescribed.care(args["A"], args["B"], args["Q"], args["R"])
    with pytest.raises(prescribed.Error, match=rf"^{which} is complex"):
        prescribed.lqr(args["A"], args["B"], args["Q"], args["R"])


def test_complex_dtype_with_zero_imaginary_part_is_refused_too():
    with pytest.raises(prescribed.Error, match="A is complex.*pass .real"):
        prescribed.care(A.astype(complex), B, Q, R)
