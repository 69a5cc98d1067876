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
