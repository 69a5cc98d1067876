//! The generic left inverse, linear systems and finite-difference linearisation.

use dynamics::{left_inverse, linearise, ControlAffine, LinearSystem, LEFT_INVERSE_RCOND_TOL};
use nalgebra::{Matrix2, Matrix3, Matrix3x2, SMatrix, SVector, Vector2, Vector3};
use proptest::prelude::*;

#[test]
fn left_inverse_known_answer() {
    // g = [I; 0] has g⁺ = [I, 0]; g = [[2, 0], [0, 1], [0, 1]] has g⁺ = [[1/2, 0, 0], [0, 1/2, 1/2]].
    let x = Vector3::zeros();
    let g = Matrix3x2::new(1.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let gp = left_inverse(&g, &x).expect("full rank");
    assert!((gp - g.transpose()).amax() < 1e-15);
    let g = Matrix3x2::new(2.0, 0.0, 0.0, 1.0, 0.0, 1.0);
    let gp = left_inverse(&g, &x).expect("full rank");
    let expected = SMatrix::<f64, 2, 3>::new(0.5, 0.0, 0.0, 0.0, 0.5, 0.5);
    assert!((gp - expected).amax() < 1e-15);
}

#[test]
fn left_inverse_is_scale_invariant() {
    // The conditioning test is relative: tiny and huge but well-conditioned g are accepted.
    let x = Vector3::zeros();
    let g = Matrix3x2::new(2.0, 1.0, 0.0, 1.0, 1.0, 3.0);
    let gp = left_inverse(&g, &x).expect("full rank");
    for s in [1e-200, 1e-20, 1e20, 1e200] {
        let gps = left_inverse(&(g * s), &x).expect("scaled g is as well conditioned as g");
        assert!((gps * s - gp).amax() < 1e-14 * gp.amax(), "scale {s}");
    }
}

#[test]
fn left_inverse_accepts_moderately_conditioned_g() {
    // cond(g) = 1e5 ⇒ rcond(gᵀg) ≈ 1e-10 > LEFT_INVERSE_RCOND_TOL: still invertible.
    let x = Vector3::zeros();
    let g = Matrix3x2::new(1.0, 0.0, 0.0, 1e-5, 0.0, 0.0);
    let gp = left_inverse(&g, &x).expect("cond 1e5 is accepted");
    assert!((gp * g - Matrix2::identity()).amax() < 1e-10);
    const { assert!(LEFT_INVERSE_RCOND_TOL < 1e-10) };
}

#[test]
fn trait_default_g_plus_uses_left_inverse() {
    let a = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -1.0, -2.0, -3.0);
    let b = Matrix3x2::new(0.0, 0.0, 1.0, 0.0, 0.0, 1.0);
    let sys = LinearSystem::new(a, b).expect("finite");
    let x = Vector3::new(0.1, -0.2, 0.3);
    let gp = sys.g_plus(&x).expect("full rank");
    assert!((gp * b - Matrix2::identity()).amax() < 1e-15);
    assert_eq!(*sys.a(), a);
    assert_eq!(*sys.b(), b);
    let u = Vector2::new(1.0, -1.0);
    assert!((sys.xdot(&x, &u) - (a * x + b * u)).amax() < 1e-15);
}

#[test]
fn f16_short_period_model_of_section_8() {
    // SPEC §8 (Vrabie et al. 2009): the central difference of a linear system is exact up to
    // round-off, whatever h.
    let a = Matrix3::new(
        -1.01887, 0.90506, -0.00215, //
        0.82225, -1.07741, -0.17555, //
        0.0, 0.0, -1.0,
    );
    let b = SVector::<f64, 3>::new(0.0, 0.0, 1.0);
    let sys = LinearSystem::new(a, b).expect("finite");
    let (a_fd, b_fd) = linearise(
        &sys,
        &Vector3::new(0.3, -0.1, 2.0),
        &SVector::<f64, 1>::new(0.5),
        1e-3,
    )
    .expect("h > 0");
    assert!((a_fd - a).amax() < 1e-12);
    assert!((b_fd - b).amax() < 1e-12);
}

proptest! {
    /// linearise recovers (A, B) of an arbitrary bounded linear system.
    #[test]
    fn linearise_recovers_linear_system(
        a in proptest::array::uniform16(-10.0..10.0_f64),
        b in proptest::array::uniform8(-10.0..10.0_f64),
        x in proptest::array::uniform4(-10.0..10.0_f64),
        u in proptest::array::uniform2(-10.0..10.0_f64),
    ) {
        let a = SMatrix::<f64, 4, 4>::from_column_slice(&a);
        let b = SMatrix::<f64, 4, 2>::from_column_slice(&b);
        let sys = LinearSystem::new(a, b).expect("finite");
        let (a_fd, b_fd) = linearise(
            &sys,
            &SVector::<f64, 4>::from_column_slice(&x),
            &SVector::<f64, 2>::from_column_slice(&u),
            1e-4,
        )
        .expect("h > 0");
        // Round-off of (xdot(+h) − xdot(−h)) / 2h: eps · |xdot| / h ≈ 1e-16 · 1e3 / 1e-4.
        prop_assert!((a_fd - a).amax() < 1e-8);
        prop_assert!((b_fd - b).amax() < 1e-8);
    }

    /// g⁺ g = I for full-rank g built as Q diag(s) with bounded singular values s ∈ [0.1, 10].
    #[test]
    fn left_inverse_is_left_inverse(
        theta in -3.0..3.0_f64,
        phi in -3.0..3.0_f64,
        s1 in 0.1..10.0_f64,
        s2 in 0.1..10.0_f64,
    ) {
        // Two orthonormal columns in R³.
        let c1 = Vector3::new(theta.cos() * phi.cos(), theta.sin() * phi.cos(), phi.sin());
        let c2 = Vector3::new(-theta.sin(), theta.cos(), 0.0);
        let g = Matrix3x2::from_columns(&[c1 * s1, c2 * s2]);
        let gp = left_inverse(&g, &Vector3::zeros()).expect("full rank");
        prop_assert!((gp * g - Matrix2::identity()).amax() < 1e-12);
    }
}

#[test]
fn linear_system_parameters_by_name() {
    use dynamics::{Error, NamedParameters};
    let a = Matrix2::new(0.0, 1.0, -2.0, -3.0);
    let b = SMatrix::<f64, 2, 1>::new(0.0, 1.0);
    let sys = LinearSystem::new(a, b).expect("finite");
    assert_eq!(
        sys.parameter_names(),
        ["A.1.1", "A.1.2", "A.2.1", "A.2.2", "B.1.1", "B.2.1"]
    );
    assert_eq!(sys.parameter_values(), [0.0, 1.0, -2.0, -3.0, 0.0, 1.0]);
    assert_eq!(
        sys.with_parameter_values(&sys.parameter_values())
            .expect("finite"),
        sys
    );
    let stiffer = sys.with_parameter("A.2.1", -5.0).expect("known");
    assert_eq!(stiffer.a()[(1, 0)].to_bits(), (-5.0_f64).to_bits());
    assert_eq!(
        stiffer.parameter("A.2.1").map(f64::to_bits),
        Some((-5.0_f64).to_bits())
    );
    match sys.with_parameter("B.2.1", f64::NAN) {
        Err(Error::InvalidParameter { name, .. }) => assert_eq!(name, "B.2.1"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        sys.with_parameter("A.3.1", 1.0),
        Err(Error::UnknownParameter { .. })
    ));
    assert!(matches!(
        sys.with_parameter_values(&[1.0; 4]),
        Err(Error::ParameterCount {
            expected: 6,
            got: 4,
            ..
        })
    ));
}
