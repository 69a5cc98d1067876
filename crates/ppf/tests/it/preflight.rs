//! The pre-flight feasibility check on the paper's experiment (SPEC \[R2\]).
//!
//! With the paper's PPF as the reference barrier's PPF (`rho_r = rho`, `beta = 10`), the
//! paper's reference leaves the barrier: `x_r3 = −sin 2t` first, at `t ≈ 30.566 s`. With the
//! loose constant barrier `rho_r = rho_0` (SPEC default) it never does.

use nalgebra::Vector4;
use ppf::{
    check_samples, check_signal, AnyPpf, ConstantPpf, ExponentialPpf, Feasibility, Funnel, Ppf,
};

/// The paper's reference `x_r(t) = [0.5 cos 2t, cos t, −sin 2t, −sin t]` (closed form).
fn reference(t: f64) -> Vector4<f64> {
    Vector4::new(0.5 * (2.0 * t).cos(), t.cos(), -(2.0 * t).sin(), -t.sin())
}

/// `t*` where `sin(2t) = 10 rho(t)` near 30.57 s, by Newton on the closed forms: the
/// independent check of the grid + bisection answer.
fn crossing_by_newton() -> f64 {
    let rho = ExponentialPpf::paper();
    let f = |t: f64| (2.0 * t).sin().abs() - 10.0 * rho.value(t);
    let df = |t: f64| 2.0 * (2.0 * t).cos() * (2.0 * t).sin().signum() - 10.0 * rho.derivative(t);
    let mut t = 30.57;
    for _ in 0..50 {
        t -= f(t) / df(t);
    }
    t
}

#[test]
fn paper_reference_barrier_is_infeasible_at_30_566_s() -> ppf::Result<()> {
    let funnel = Funnel::uniform([10.0; 4], AnyPpf::from(ExponentialPpf::paper()))?;
    let result = check_signal(&funnel, reference, 0.0, 100.0, 1e-3)?;
    let Feasibility::Infeasible { index, time, ratio } = result else {
        panic!("the paper-literal reference barrier must be infeasible, got {result:?}");
    };
    println!("pre-flight (paper, rho_r = rho): index {index}, t = {time:.9} s, ratio {ratio}");
    assert_eq!(index, 3);
    assert!((time - 30.566).abs() <= 1e-3, "t = {time}");
    assert!(ratio >= 1.0 && ratio - 1.0 <= 1e-8, "ratio = {ratio}");
    // Refinement: agrees with Newton on the closed forms to far better than 1e-6 s.
    let t_newton = crossing_by_newton();
    assert!(
        (time - t_newton).abs() <= 1e-8,
        "bisection {time} vs newton {t_newton}"
    );
    Ok(())
}

#[test]
fn paper_reference_fails_on_recorded_samples_too() -> ppf::Result<()> {
    let funnel = Funnel::uniform([10.0; 4], ExponentialPpf::paper())?;
    let times: Vec<f64> = (0..=100_000).map(|k| f64::from(k) * 1e-3).collect();
    let samples: Vec<_> = times.iter().map(|&t| reference(t)).collect();
    match check_samples(&funnel, &times, &samples)? {
        Feasibility::Infeasible { index, time, ratio } => {
            assert_eq!(index, 3);
            // The first sample on or past the bound: within one sample period after it.
            let t_star = crossing_by_newton();
            assert!(time >= t_star && time - t_star <= 1e-3 + 1e-9, "t = {time}");
            assert!(ratio >= 1.0);
        }
        other => panic!("expected infeasible, got {other:?}"),
    }
    Ok(())
}

#[test]
fn loose_constant_reference_barrier_is_feasible() -> ppf::Result<()> {
    let rho_0 = ExponentialPpf::paper().rho_0();
    let funnel = Funnel::uniform([10.0; 4], ConstantPpf::new(rho_0)?)?;
    match check_signal(&funnel, reference, 0.0, 100.0, 1e-3)? {
        Feasibility::Feasible {
            min_margin,
            index,
            time,
        } => {
            // max |x_ri| = 1 (components 2, 3, 4), bound 10 rho_0 = 10.47: margin 1 − 1/10.47.
            let expected = 1.0 - 1.0 / (10.0 * rho_0);
            assert!(
                (min_margin - expected).abs() <= 1e-6,
                "{min_margin} vs {expected}"
            );
            assert!((2..=4).contains(&index), "index {index} at {time}");
        }
        other => panic!("expected feasible, got {other:?}"),
    }
    Ok(())
}

#[test]
fn paper_initial_error_is_inside_the_error_funnel() -> ppf::Result<()> {
    // x0 = [0.4, 1.1, 0, 0], x_r(0) = [0.5, 1, 0, 0], alpha = [0.20, 0.25, 0.25, 0.25].
    let funnel = Funnel::uniform([0.20, 0.25, 0.25, 0.25], ExponentialPpf::paper())?;
    let e0 = Vector4::new(0.4, 1.1, 0.0, 0.0) - reference(0.0);
    funnel.check(&e0, 0.0)?;
    let ratios = funnel.ratios(&e0, 0.0);
    // |e1| / (0.2 · 60π/180) = 0.1 / 0.20944 = 0.477.
    assert!((ratios[0] - 0.1 / (0.2 * 60f64.to_radians())).abs() <= 1e-12);
    Ok(())
}
