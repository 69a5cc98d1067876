//! `SumOfSines`: the closed form at chosen times against hand-computed values, the rate against
//! a central finite difference of `x_r(t)`, RK4 of the rate against the closed form, and the
//! constructor's errors (joint, term and value named; no panic).

use dynamics::{rk4_reference, Error, Reference, Sine, SumOfSines};
use nalgebra::{SVector, Vector4};
use proptest::prelude::*;

/// Two joints, two frequencies each.
fn two_by_two() -> SumOfSines<4> {
    SumOfSines::new(vec![
        vec![Sine::new(0.5, 1.0, 0.0), Sine::new(0.2, 3.0, 0.4)],
        vec![Sine::new(0.8, 0.5, 1.0), Sine::new(-0.1, 2.2, 0.0)],
    ])
    .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn closed_form_at_chosen_times() {
    let r = two_by_two();
    // t = 0: q = [0.2 sin 0.4, 0.8 sin 1], q̇ = [0.5 + 0.6 cos 0.4, 0.4 cos 1 − 0.22].
    let x0 = r.x_r(0.0);
    let want0 = Vector4::new(
        0.2 * 0.4_f64.sin(),
        0.8 * 1.0_f64.sin(),
        0.5 + 0.6 * 0.4_f64.cos(),
        0.4 * 1.0_f64.cos() - 0.22,
    );
    assert!((x0 - want0).amax() < 1e-15, "{x0:?} vs {want0:?}");
    // t = π/2: sin t = 1, cos t = 0; 3t + 0.4 = 3π/2 + 0.4.
    let t = std::f64::consts::FRAC_PI_2;
    let x = r.x_r(t);
    let a = 1.5 * std::f64::consts::PI + 0.4;
    assert!((x[0] - (0.5 + 0.2 * a.sin())).abs() < 1e-15);
    assert!((x[2] - (0.5 * t.cos() + 0.6 * a.cos())).abs() < 1e-15);
    let rate = r.rate(t, &x);
    assert!(
        (rate[2] - (-0.5 - 1.8 * a.sin())).abs() < 1e-14,
        "{}",
        rate[2]
    );
}

proptest! {
    /// `rate(t, x_r(t))` is `d x_r / dt`: central difference with h = 1e-5 (truncation
    /// `h² |x'''| / 6 ≈ 1e-10 · 30`, round-off `eps / h ≈ 2e-11`).
    #[test]
    fn rate_is_the_derivative_of_x_r(t in -20.0f64..20.0) {
        let r = two_by_two();
        let h = 1e-5;
        let fd = (r.x_r(t + h) - r.x_r(t - h)) / (2.0 * h);
        let rate = r.rate(t, &r.x_r(t));
        prop_assert!((fd - rate).amax() < 1e-8, "{:?} vs {:?}", fd, rate);
    }
}

#[test]
fn rk4_of_the_rate_reproduces_the_closed_form() -> Result<(), Error> {
    let r = two_by_two();
    let x = rk4_reference(&r, &r.x_r(0.0), 5.0, 1e-3)?;
    assert!((x - r.x_r(5.0)).amax() < 1e-10, "{:?}", x - r.x_r(5.0));
    Ok(())
}

fn err_of(joints: Vec<Vec<Sine>>) -> (String, f64) {
    match SumOfSines::<4>::new(joints) {
        Err(Error::InvalidParameter { name, value, .. }) => (name, value),
        other => panic!("expected InvalidParameter, got {other:?}"),
    }
}

#[test]
fn constructor_errors_name_the_joint_term_and_value() {
    let ok = vec![Sine::new(1.0, 1.0, 0.0)];
    let (name, value) = err_of(vec![ok.clone(), vec![]]);
    assert_eq!((name.as_str(), value), ("joint 2 terms", 0.0));
    let (name, value) = err_of(vec![ok.clone()]);
    assert_eq!((name.as_str(), value), ("joints", 1.0));
    let (name, value) = err_of(vec![
        ok.clone(),
        vec![Sine::new(1.0, 1.0, 0.0), Sine::new(1.0, -2.0, 0.0)],
    ]);
    assert_eq!((name.as_str(), value), ("joint 2 term 2 frequency", -2.0));
    let (name, value) = err_of(vec![vec![Sine::new(f64::NAN, 1.0, 0.0)], ok.clone()]);
    assert_eq!(name, "joint 1 term 1 amplitude");
    assert!(value.is_nan());
    let (name, _) = err_of(vec![ok.clone(), vec![Sine::new(1.0, f64::NAN, 0.0)]]);
    assert_eq!(name, "joint 2 term 1 frequency");
    let (name, value) = err_of(vec![ok.clone(), vec![Sine::new(1.0, 1.0, f64::INFINITY)]]);
    assert_eq!(
        (name.as_str(), value),
        ("joint 2 term 1 phase", f64::INFINITY)
    );
    match SumOfSines::<3>::new(vec![ok]) {
        Err(Error::InvalidParameter { name, value, .. }) => {
            assert_eq!((name.as_str(), value), ("N", 3.0));
        }
        other => panic!("expected InvalidParameter, got {other:?}"),
    }
    // A zero frequency is a constant offset, accepted.
    let c = SumOfSines::<2>::new(vec![vec![Sine::new(2.0, 0.0, 0.5)]])
        .unwrap_or_else(|e| panic!("{e}"));
    let x: SVector<f64, 2> = c.x_r(3.0);
    assert!((x[0] - 2.0 * 0.5_f64.sin()).abs() < 1e-15 && x[1].abs() < 1e-300);
}
