//! References (SPEC §3 [R4], §8): closed forms against their generators.

use dynamics::{rk4_reference, LinearReference, PaperReference, Reference};
use nalgebra::{Matrix2, Matrix4, SVector, Vector2};
use proptest::prelude::*;

/// The paper's oscillator as a matrix: y(x_r) = H x_r.
fn paper_h() -> Matrix4<f64> {
    Matrix4::new(
        0.0, 0.0, 1.0, 0.0, //
        0.0, 0.0, 0.0, 1.0, //
        -4.0, 0.0, 0.0, 0.0, //
        0.0, -1.0, 0.0, 0.0,
    )
}

#[test]
fn paper_reference_starts_at_x0() {
    assert!((PaperReference.x_r(0.0) - PaperReference::X0).amax() < 1e-300);
    assert!((PaperReference::X0 - SVector::<f64, 4>::new(0.5, 1.0, 0.0, 0.0)).amax() < 1e-300);
}

#[test]
fn rk4_generator_matches_closed_form_over_the_paper_horizon() {
    // 100 s at dt = 1e-3: RK4 global error ≈ T ω⁵ dt⁴ / 120 ≈ 3e-11 for ω = 2 rad/s.
    let x = rk4_reference(&PaperReference, &PaperReference::X0, 100.0, 1e-3).expect("valid dt");
    let err = (x - PaperReference.x_r(100.0)).amax();
    assert!(err < 1e-9, "error at 100 s: {err:e}");
}

#[test]
fn rk4_reference_zero_horizon_returns_x0() {
    let x0 = SVector::<f64, 4>::new(0.1, 0.2, 0.3, 0.4);
    let x = rk4_reference(&PaperReference, &x0, 0.0, 1e-3).expect("valid dt");
    assert_eq!(x, x0);
}

#[test]
fn linear_reference_of_section_8() {
    // SPEC §8 tracking problem: H = [[0, 1], [−1, 0]], x_r(t) = [cos t, −sin t] from [1, 0].
    let r = LinearReference::new(Matrix2::new(0.0, 1.0, -1.0, 0.0), Vector2::new(1.0, 0.0))
        .expect("finite");
    for t in [0.0, 0.5, 3.0, 10.0, 100.0] {
        let expected = Vector2::new(f64::cos(t), -f64::sin(t));
        assert!(
            (r.x_r(t) - expected).amax() < 1e-10,
            "t = {t}: {}",
            r.x_r(t)
        );
    }
    assert!((r.y(&Vector2::new(2.0, 3.0)) - Vector2::new(3.0, -2.0)).amax() < 1e-300);
    assert_eq!(*r.h(), Matrix2::new(0.0, 1.0, -1.0, 0.0));
    assert_eq!(*r.x0(), Vector2::new(1.0, 0.0));
}

proptest! {
    /// [R4]: the closed form solves the generator: d/dt x_r(t) (central difference) = y(x_r(t)).
    #[test]
    fn closed_form_derivative_is_generator(t in 0.0..100.0_f64) {
        let h = 1e-5;
        let fd = (PaperReference.x_r(t + h) - PaperReference.x_r(t - h)) / (2.0 * h);
        let y = PaperReference.y(&PaperReference.x_r(t));
        prop_assert!((fd - y).amax() < 1e-8, "FD {fd}, y {y}");
    }

    /// [R4]: integrating the generator by RK4 gives the closed form, forwards and backwards.
    #[test]
    fn rk4_generator_matches_closed_form(t in -20.0..20.0_f64) {
        let x = rk4_reference(&PaperReference, &PaperReference::X0, t, 1e-3).expect("valid dt");
        prop_assert!((x - PaperReference.x_r(t)).amax() < 1e-10);
    }

    /// The paper's reference is the linear reference expm(H t) X0 of its own generator.
    #[test]
    fn paper_reference_is_linear_reference(t in 0.0..100.0_f64) {
        let lin = LinearReference::new(paper_h(), PaperReference::X0).expect("finite");
        let diff = (lin.x_r(t) - PaperReference.x_r(t)).amax();
        prop_assert!(diff < 1e-9, "t = {t}: {diff:e}");
        let x = PaperReference.x_r(t);
        prop_assert!((lin.y(&x) - PaperReference.y(&x)).amax() < 1e-300);
    }

    /// expm(H t) x0 matches the RK4 integration of y = H x_r for a damped, non-normal H.
    #[test]
    fn linear_reference_matches_rk4(t in 0.0..10.0_f64, x1 in -2.0..2.0_f64, x2 in -2.0..2.0_f64) {
        let h = Matrix2::new(-0.3, 2.0, -1.5, -0.1);
        let r = LinearReference::new(h, Vector2::new(x1, x2)).expect("finite");
        let x = rk4_reference(&r, &Vector2::new(x1, x2), t, 1e-3).expect("valid dt");
        prop_assert!((x - r.x_r(t)).amax() < 1e-10);
    }
}
