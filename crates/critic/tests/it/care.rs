//! CARE solver: residuals, closed forms, reference values, typed errors.
//!
//! Reference values marked "python-control" were produced with python-control 0.10.2 /
//! scipy 1.17.1 (`pip install control`), by
//! `K, P, E = control.lqr(A, B, Q, R); print(repr(P))` for each case below.

use critic::care::{care_residual, lyapunov, solve_care, spectral_abscissa};
use critic::{care, Error};
use nalgebra::DMatrix;
use proptest::prelude::*;

/// Relative residual target for every solved case (the brief's 1e-10, with margin below it).
const RESIDUAL: f64 = 1e-10;

fn m(rows: usize, cols: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(rows, cols, v)
}

fn f16() -> (DMatrix<f64>, DMatrix<f64>) {
    (
        m(
            3,
            3,
            &[
                -1.01887, 0.90506, -0.00215, 0.82225, -1.07741, -0.17555, 0.0, 0.0, -1.0,
            ],
        ),
        m(3, 1, &[0.0, 0.0, 1.0]),
    )
}

/// SPEC §10: linearisation of the manipulator error dynamics at 0, written by hand (critic
/// must not depend on `dynamics`).
fn manipulator() -> (DMatrix<f64>, DMatrix<f64>) {
    let (p1, p2, p3) = (3.4743, 0.196, 0.242);
    let m0 = m(2, 2, &[p1 + 2.0 * p3, p2 + p3, p2 + p3, p2]);
    let m0i = m0.try_inverse().expect("M0 is invertible");
    let fric = m(2, 2, &[5.3 + 8.45, 0.0, 0.0, 1.1 + 2.35]);
    let mut a = DMatrix::zeros(4, 4);
    a[(0, 2)] = 1.0;
    a[(1, 3)] = 1.0;
    a.view_mut((2, 2), (2, 2)).copy_from(&(-&m0i * fric));
    let mut b = DMatrix::zeros(4, 2);
    b.view_mut((2, 0), (2, 2)).copy_from(&m0i);
    (a, b)
}

/// Checks every property of a stabilising solution and returns P.
fn check_solution(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> DMatrix<f64> {
    let sol = solve_care(a, b, q, r).expect("CARE solvable");
    let p = &sol.p;
    assert!(sol.residual <= RESIDUAL, "residual {}", sol.residual);
    assert!(care_residual(a, b, q, r, p) <= RESIDUAL);
    assert!(
        (p - p.transpose()).norm() <= 1e-14 * p.norm(),
        "P symmetric"
    );
    let min_eig = p.clone().symmetric_eigen().eigenvalues.min();
    assert!(min_eig > 0.0, "P positive definite, min eig {min_eig}");
    let k = r.clone().try_inverse().expect("R invertible") * b.transpose() * p;
    assert!((&k - &sol.k).norm() <= 1e-12 * k.norm().max(1.0));
    let abscissa = spectral_abscissa(&(a - b * &k)).expect("eigenvalues");
    assert!(abscissa < 0.0, "A − BK Hurwitz, abscissa {abscissa}");
    assert!(sol.closed_loop_abscissa < 0.0);
    sol.p
}

fn assert_close(p: &DMatrix<f64>, expected: &DMatrix<f64>, rel: f64) {
    let err = (p - expected).norm() / expected.norm();
    assert!(
        err <= rel,
        "P = {p}, expected {expected}, rel error {err:e}"
    );
}

#[test]
fn double_integrator_closed_form() {
    let a = m(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let b = m(2, 1, &[0.0, 1.0]);
    let p = check_solution(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1));
    let s3 = 3f64.sqrt();
    // Tight: the closed form is exact and the solver is refined by Newton steps.
    assert_close(&p, &m(2, 2, &[s3, 1.0, 1.0, s3]), 1e-13);
}

#[test]
fn f16_matches_python_control() {
    let (a, b) = f16();
    let p = check_solution(&a, &b, &DMatrix::identity(3, 3), &DMatrix::identity(1, 1));
    // python-control 0.10.2 (see the file header).
    let expected = m(
        3,
        3,
        &[
            1.4245217987995495,
            1.1681925556015895,
            -0.13523168046363737,
            1.1681925556015895,
            1.434940240752023,
            -0.1501025621642553,
            -0.13523168046363737,
            -0.1501025621642553,
            0.4329279485730828,
        ],
    );
    // Two independent solvers of a well-conditioned CARE agree to near machine precision;
    // 1e-12 leaves room for the reference's own round-off.
    assert_close(&p, &expected, 1e-12);
}

#[test]
fn tracking_p_ee_matches_spec() {
    let a = m(2, 2, &[0.0, 1.0, -1.0, -1.0]);
    let b = m(2, 1, &[0.0, 1.0]);
    let p = check_solution(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1));
    // SPEC §8 gives 5 decimals.
    assert_close(&p, &m(2, 2, &[1.37841, 0.41421, 0.41421, 0.68179]), 1e-5);
    // Closed form, from the three scalar equations of AᵀP + PA − PBBᵀP + I = 0:
    // (1,1) 1 − 2 p12 − p12² = 0 → p12 = √2 − 1; (2,2) 1 + 2 p12 − 2 p22 − p22² = 0 →
    // p22 = sqrt(2 + 2 p12) − 1 = sqrt(2√2) − 1; (1,2) p11 = p12 + p22 (1 + p12) = p12 + √2 p22.
    let p12 = 2f64.sqrt() - 1.0;
    let p22 = (2.0 * 2f64.sqrt()).sqrt() - 1.0;
    let p11 = p12 + 2f64.sqrt() * p22;
    assert_close(&p, &m(2, 2, &[p11, p12, p12, p22]), 1e-13);
    // python-control 0.10.2, to its own precision.
    assert_close(
        &p,
        &m(
            2,
            2,
            &[
                1.378414230005442,
                0.4142135623730945,
                0.4142135623730945,
                0.6817928305074282,
            ],
        ),
        1e-12,
    );
}

#[test]
fn manipulator_linearisation_matches_python_control() {
    let (a, b) = manipulator();
    let p = check_solution(
        &a,
        &b,
        &(8.0 * DMatrix::identity(4, 4)),
        &DMatrix::identity(2, 2),
    );
    let expected = m(
        4,
        4,
        &[
            41.90369833312065,
            0.3269721282590554,
            11.22042779786559,
            1.250811021387142,
            0.3269721282590554,
            12.943817005992978,
            0.9908900811313762,
            0.5268318410806754,
            11.22042779786559,
            0.9908900811313762,
            4.386051881127766,
            0.550733380032791,
            1.250811021387142,
            0.5268318410806754,
            0.550733380032791,
            0.2273244106989197,
        ],
    );
    assert_close(&p, &expected, 1e-11);
}

#[test]
fn unstable_open_loop_is_stabilised() {
    // a = 2 > 0: the solver must pick the stabilising root, not the other one.
    let a = m(2, 2, &[2.0, 1.0, 0.0, 1.0]);
    let b = m(2, 1, &[0.0, 1.0]);
    check_solution(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1));
}

#[test]
fn lyapunov_solves_its_equation() {
    let a = m(2, 2, &[-1.0, 2.0, 0.0, -3.0]);
    let c = m(2, 2, &[2.0, 0.5, 0.5, 1.0]);
    let x = lyapunov(&a, &c).expect("A Hurwitz");
    let res = a.transpose() * &x + &x * &a + &c;
    assert!(res.norm() <= 1e-14 * c.norm());
    // Singular operator: eigenvalues 1 and −1 sum to zero.
    let bad = m(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    assert!(matches!(
        lyapunov(&bad, &c),
        Err(Error::Decomposition { .. })
    ));
}

proptest! {
    /// Scalar CARE: 2 a p − p² b²/r + q = 0, stabilising root p = (a r + sqrt(a² r² + b² q r)) / b².
    #[test]
    fn scalar_closed_form(a in -5.0f64..5.0, b in 0.1f64..5.0, q in 0.1f64..10.0, r in 0.1f64..10.0) {
        let p = care(&m(1, 1, &[a]), &m(1, 1, &[b]), &m(1, 1, &[q]), &m(1, 1, &[r])).expect("solvable");
        let expected = (a * r + (a * a * r * r + b * b * q * r).sqrt()) / (b * b);
        // Relative error at the level of the conditioning of the quadratic (bounded inputs).
        prop_assert!((p[(0, 0)] - expected).abs() <= 1e-12 * expected.abs().max(1.0), "p {} vs {}", p[(0, 0)], expected);
        prop_assert!(a - b * b / r * p[(0, 0)] < 0.0);
    }
}

// ---- typed errors ----

#[test]
fn non_pd_r_is_rejected() {
    let (a, b) = f16();
    let err =
        care(&a, &b, &DMatrix::identity(3, 3), &m(1, 1, &[-1.0])).expect_err("must be rejected");
    assert!(
        matches!(err, Error::NotPositiveDefinite { ref name, min_eigenvalue } if name == "R" && min_eigenvalue < 0.0),
        "{err}"
    );
    let err =
        care(&a, &b, &DMatrix::identity(3, 3), &m(1, 1, &[0.0])).expect_err("must be rejected");
    assert!(matches!(err, Error::NotPositiveDefinite { .. }), "{err}");
}

#[test]
fn indefinite_q_and_asymmetric_data_are_rejected() {
    let (a, b) = f16();
    let q = m(3, 3, &[1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0]);
    let err = care(&a, &b, &q, &DMatrix::identity(1, 1)).expect_err("must be rejected");
    assert!(
        matches!(err, Error::InvalidSetting { ref name, .. } if name == "Q"),
        "{err}"
    );
    let q = m(3, 3, &[1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let err = care(&a, &b, &q, &DMatrix::identity(1, 1)).expect_err("must be rejected");
    assert!(
        matches!(err, Error::InvalidSetting { ref name, .. } if name == "Q"),
        "{err}"
    );
}

#[test]
fn non_finite_data_is_rejected() {
    let (mut a, b) = f16();
    a[(1, 1)] = f64::NAN;
    let err = care(&a, &b, &DMatrix::identity(3, 3), &DMatrix::identity(1, 1))
        .expect_err("must be rejected");
    assert!(
        matches!(err, Error::InvalidSetting { ref name, .. } if name == "A"),
        "{err}"
    );
}

#[test]
fn dimension_mismatches_are_rejected() {
    let (a, b) = f16();
    let q = DMatrix::identity(3, 3);
    let r = DMatrix::identity(1, 1);
    for (a, b, q, r) in [
        (a.clone(), m(2, 1, &[0.0, 1.0]), q.clone(), r.clone()),
        (a.clone(), b.clone(), DMatrix::identity(2, 2), r.clone()),
        (a.clone(), b.clone(), q.clone(), DMatrix::identity(2, 2)),
        (DMatrix::zeros(3, 2), b.clone(), q.clone(), r.clone()),
        (
            DMatrix::zeros(0, 0),
            DMatrix::zeros(0, 1),
            DMatrix::zeros(0, 0),
            r.clone(),
        ),
    ] {
        let err = care(&a, &b, &q, &r).expect_err("must be rejected");
        assert!(matches!(err, Error::DimensionMismatch { .. }), "{err}");
    }
}

#[test]
fn unstabilisable_pair_is_reported() {
    // Mode at +1 is not reachable from u.
    let a = m(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    let b = m(2, 1, &[0.0, 1.0]);
    let err = care(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1))
        .expect_err("must be rejected");
    assert!(
        matches!(err, Error::NoStabilisingSolution { ref reason } if reason.contains("stabilisable")),
        "{err}"
    );
}

#[test]
fn imaginary_axis_hamiltonian_eigenvalue_is_reported() {
    // Undamped oscillator, Q = 0: the oscillator modes are unobservable on the imaginary axis,
    // so the Hamiltonian has eigenvalues ±i and there is no stabilising solution.
    let a = m(2, 2, &[0.0, 1.0, -1.0, 0.0]);
    let b = m(2, 1, &[0.0, 1.0]);
    let err = care(&a, &b, &DMatrix::zeros(2, 2), &DMatrix::identity(1, 1))
        .expect_err("must be rejected");
    assert!(
        matches!(err, Error::NoStabilisingSolution { ref reason } if reason.contains("imaginary axis")),
        "{err}"
    );
}
