//! One test per error variant (SPEC §9), plus the serde contract of the parameters.

use dynamics::{
    left_inverse, linearise, rk4_reference, ControlAffine, Error, LinearReference, LinearSystem,
    Manipulator, ManipulatorParams, PaperReference,
};
use nalgebra::{Matrix2, Matrix3, Matrix3x2, SMatrix, SVector, Vector2, Vector3};
use serde::de::value::{Error as DeError, MapDeserializer};
use serde::Deserialize;

/// Sets one field of the parameters.
type Setter = fn(&mut ManipulatorParams, f64);

fn invalid_name(e: &Error) -> &str {
    match e {
        Error::InvalidParameter { name, .. } => name,
        other => panic!("expected InvalidParameter, got {other:?}"),
    }
}

#[test]
fn invalid_parameter_for_each_manipulator_field() {
    let cases: [(&str, Setter, f64); 10] = [
        ("p1", |p, v| p.p1 = v, f64::NAN),
        ("p2", |p, v| p.p2 = v, 0.0),
        ("p3", |p, v| p.p3 = v, -0.1),
        ("fd1", |p, v| p.fd1 = v, -1.0),
        ("fd2", |p, v| p.fd2 = v, f64::INFINITY),
        ("fs1", |p, v| p.fs1 = v, -1e-9),
        ("fs2", |p, v| p.fs2 = v, f64::NEG_INFINITY),
        ("p1", |p, v| p.p1 = v, f64::INFINITY),
        ("p2", |p, v| p.p2 = v, -3.0),
        ("p3", |p, v| p.p3 = v, 0.0),
    ];
    for (name, set, value) in cases {
        let mut p = ManipulatorParams::default();
        set(&mut p, value);
        let err = p.validate().expect_err("invalid parameter");
        assert_eq!(invalid_name(&err), name, "{err}");
        assert!(err.to_string().contains(name));
    }
    // Zero friction is allowed.
    let p = ManipulatorParams {
        fd1: 0.0,
        fd2: 0.0,
        fs1: 0.0,
        fs2: 0.0,
        ..ManipulatorParams::default()
    };
    assert!(p.validate().is_ok());
}

#[test]
fn invalid_parameter_for_matrices_and_steps() {
    let mut a = Matrix2::identity();
    a[(0, 1)] = f64::NAN;
    let err = LinearSystem::new(a, Vector2::new(0.0, 1.0)).expect_err("NaN entry");
    assert_eq!(invalid_name(&err), "a[1,2]");
    let err = LinearSystem::new(Matrix2::identity(), Vector2::new(0.0, f64::INFINITY))
        .expect_err("inf entry");
    assert_eq!(invalid_name(&err), "b[2]");
    let err =
        LinearReference::new(Matrix2::identity(), Vector2::new(1.0, f64::NAN)).expect_err("NaN x0");
    assert_eq!(invalid_name(&err), "x0[2]");
    let mut h = Matrix2::identity();
    h[(1, 0)] = f64::NEG_INFINITY;
    let err = LinearReference::new(h, Vector2::zeros()).expect_err("inf H");
    assert_eq!(invalid_name(&err), "h[2,1]");

    let x0 = PaperReference::X0;
    for dt in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        let err = rk4_reference(&PaperReference, &x0, 1.0, dt).expect_err("bad dt");
        assert_eq!(invalid_name(&err), "dt");
    }
    let err = rk4_reference(&PaperReference, &x0, 1e6, 1e-6).expect_err("too many steps");
    assert_eq!(invalid_name(&err), "dt");
    for t_end in [f64::NAN, f64::INFINITY] {
        let err = rk4_reference(&PaperReference, &x0, t_end, 1e-3).expect_err("bad t_end");
        assert_eq!(invalid_name(&err), "t_end");
    }
    let sys = Manipulator::paper();
    for h in [0.0, -1e-5, f64::NAN] {
        let err = linearise(&sys, &SVector::zeros(), &SVector::zeros(), h).expect_err("bad h");
        assert_eq!(invalid_name(&err), "h");
    }
}

#[test]
fn mass_not_positive_definite() {
    // p1 p2 − p2² − p3² = 0.0196 − 0.038416 − 0.058564 < 0.
    let p = ManipulatorParams {
        p1: 0.1,
        ..ManipulatorParams::default()
    };
    match p.validate() {
        Err(Error::MassNotPositiveDefinite { q2, det }) => {
            assert!(q2.abs() < 1e-300);
            assert!((det - (0.0196 - 0.038_416 - 0.058_564)).abs() < 1e-12);
        }
        other => panic!("expected MassNotPositiveDefinite, got {other:?}"),
    }
    // Boundary: det_min = 0 exactly is rejected (singular at q2 = 0).
    let p = ManipulatorParams {
        p1: 2.0,
        p2: 1.0,
        p3: 1.0,
        ..ManipulatorParams::default()
    };
    assert!(matches!(
        p.validate(),
        Err(Error::MassNotPositiveDefinite { .. })
    ));
}

#[test]
fn singular_input_matrix() {
    let x = Vector3::new(1.0, 2.0, 3.0);
    // Exactly rank one, with entries that are not exactly representable ratios.
    let g = Matrix3x2::new(0.1, 0.3, 0.7, 2.1, 1.3, 3.9);
    match left_inverse(&g, &x) {
        Err(Error::SingularInputMatrix { x: xs, rcond }) => {
            assert_eq!(xs, vec![1.0, 2.0, 3.0]);
            assert!(rcond < dynamics::LEFT_INVERSE_RCOND_TOL, "rcond {rcond:e}");
        }
        other => panic!("expected SingularInputMatrix, got {other:?}"),
    }
    // Numerically singular though no entry or pivot is exactly zero: the Cholesky factor of
    // gᵀg exists (pivot² = 1e-14), but rcond(gᵀg) ≈ 2.5e-15 is below the relative tolerance.
    let g_near = Matrix3x2::new(1.0, 1.0, 0.0, 1e-7, 0.0, 0.0);
    match left_inverse(&g_near, &x) {
        Err(Error::SingularInputMatrix { rcond, .. }) => {
            assert!(
                rcond > 0.0 && rcond < dynamics::LEFT_INVERSE_RCOND_TOL,
                "{rcond:e}"
            );
        }
        other => panic!("expected SingularInputMatrix, got {other:?}"),
    }
    // Closer still: the factorisation itself fails.
    let g = Matrix3x2::new(1.0, 1.0, 0.0, 1e-9, 0.0, 0.0);
    assert!(matches!(
        left_inverse(&g, &x),
        Err(Error::SingularInputMatrix { .. })
    ));
    // Zero matrix, and more inputs than states (M > N).
    assert!(matches!(
        left_inverse(&Matrix3x2::zeros(), &x),
        Err(Error::SingularInputMatrix { .. })
    ));
    let wide = SMatrix::<f64, 2, 3>::new(1.0, 0.0, 1.0, 0.0, 1.0, 1.0);
    assert!(matches!(
        left_inverse(&wide, &Vector2::zeros()),
        Err(Error::SingularInputMatrix { .. })
    ));
    // Through the trait's provided g_plus.
    let sys = LinearSystem::new(Matrix3::identity(), g).expect("finite");
    assert!(matches!(
        sys.g_plus(&x),
        Err(Error::SingularInputMatrix { .. })
    ));
}

#[test]
fn non_finite_input_matrix() {
    let x = Vector3::new(1.0, 2.0, 3.0);
    let mut g = Matrix3x2::new(1.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    g[(1, 0)] = f64::NAN;
    match left_inverse(&g, &x) {
        Err(Error::NonFiniteInputMatrix {
            x: xs,
            row,
            col,
            value,
        }) => {
            assert_eq!(xs, vec![1.0, 2.0, 3.0]);
            assert_eq!((row, col), (2, 1));
            assert!(value.is_nan());
        }
        other => panic!("expected NonFiniteInputMatrix, got {other:?}"),
    }
}

fn params_from(entries: &[(&'static str, f64)]) -> Result<ManipulatorParams, DeError> {
    ManipulatorParams::deserialize(MapDeserializer::<_, DeError>::new(entries.iter().copied()))
}

#[test]
fn params_deserialize_strictly() {
    let full = [
        ("p1", 3.4743),
        ("p2", 0.196),
        ("p3", 0.242),
        ("fd1", 5.3),
        ("fd2", 1.1),
        ("fs1", 8.45),
        ("fs2", 2.35),
    ];
    assert_eq!(
        params_from(&full).expect("complete"),
        ManipulatorParams::default()
    );
    let mut unknown = full.to_vec();
    unknown.push(("p4", 1.0));
    let err = params_from(&unknown).expect_err("unknown field");
    assert!(err.to_string().contains("unknown field"), "{err}");
    let err = params_from(&full[..6]).expect_err("missing field");
    assert!(err.to_string().contains("fs2"), "{err}");
}
