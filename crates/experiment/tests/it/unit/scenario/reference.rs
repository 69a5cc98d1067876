use dynamics::{PaperReference, Reference};
use experiment::scenario::reference::*;

#[test]
fn sinusoid_generator_matches_its_closed_form() {
    let r = ReferenceSpec::Sinusoids {
        amplitude: vec![0.5, 1.0],
        omega: vec![2.0, 1.0],
        phase: vec![std::f64::consts::FRAC_PI_2; 2],
    }
    .build()
    .expect("valid");
    let x0 = r.x_r(0.0);
    let x = dynamics::rk4_reference(&r, &x0, 3.0, 1e-3).expect("integrates");
    assert!((x - r.x_r(3.0)).norm() < 1e-9);
    // This instance is the paper's reference.
    let p = PaperReference;
    assert!((r.x_r(1.3) - p.x_r(1.3)).norm() < 1e-12);
}

#[test]
fn bad_shapes_name_the_key() {
    let e = ReferenceSpec::Sinusoids {
        amplitude: vec![0.5],
        omega: vec![2.0, 1.0],
        phase: vec![0.0, 0.0],
    }
    .build()
    .expect_err("one amplitude");
    assert!(matches!(e, Ok((ref k, _)) if k == "amplitude"));
    let e = ReferenceSpec::Linear {
        h: vec![vec![0.0; 4]; 4],
        x0: vec![f64::NAN, 0.0, 0.0, 0.0],
    }
    .build()
    .expect_err("NaN");
    assert!(matches!(e, Err(dynamics::Error::InvalidParameter { .. })));
}
