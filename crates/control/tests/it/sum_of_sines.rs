//! The tracking transform with a reference that is not autonomous (`dynamics::SumOfSines`):
//! the `x_r` block of `F(eta, t)` is `d x_r / dt` (a central difference of the closed form),
//! and the feedforward keeps `e ≡ 0` invariant (RK4 of `F` with `mu = 0` from `e(0) = 0`) on a
//! linear double integrator and on a pendulum.

use control::{split, stack, RunningCost, TrackingProblem};
use critic::Problem;
use dynamics::{ControlAffine, LinearSystem, Reference, Sine, SumOfSines};
use nalgebra::{Matrix1, Matrix2, SMatrix, SVector, Vector2};

/// `q̈ = −(g/l) sin q − b q̇ + u / (m l²)`, `x = [q, q̇]`.
#[derive(Debug, Clone, Copy)]
struct Pendulum;

impl ControlAffine<2, 1> for Pendulum {
    fn f(&self, x: &SVector<f64, 2>) -> SVector<f64, 2> {
        Vector2::new(x[1], -9.81 * x[0].sin() - 0.2 * x[1])
    }
    fn g(&self, _x: &SVector<f64, 2>) -> SMatrix<f64, 2, 1> {
        SMatrix::<f64, 2, 1>::new(0.0, 1.0 / 0.5)
    }
}

/// One joint, two frequencies.
fn reference() -> SumOfSines<2> {
    SumOfSines::new(vec![vec![
        Sine::new(0.4, 1.0, 0.0),
        Sine::new(0.15, 2.7, 0.3),
    ]])
    .unwrap_or_else(|e| panic!("{e}"))
}

fn cost() -> RunningCost<2, 1> {
    RunningCost::quadratic(Matrix2::identity(), Matrix1::new(1.0)).unwrap_or_else(|e| panic!("{e}"))
}

fn check<S: ControlAffine<2, 1> + Clone>(plant: S, name: &str) {
    let r = reference();
    let p = TrackingProblem::<_, _, 2, 1, 4>::new(plant, r.clone(), cost())
        .unwrap_or_else(|e| panic!("{e}"));
    // x_r block of F(eta, t) against a central difference of x_r(t), at a few times and errors.
    let h = 1e-5;
    for k in 0..40 {
        let t = 0.37 * f64::from(k);
        let eta: SVector<f64, 4> = stack(&Vector2::new(0.1, -0.2), &r.x_r(t));
        let f = p.drift(&eta, t);
        let fd = (r.x_r(t + h) - r.x_r(t - h)) / (2.0 * h);
        let (_, xr_dot) = split::<2, 4>(&f);
        assert!((xr_dot - fd).amax() < 1e-8, "{name}, t = {t}");
    }
    // e ≡ 0 is invariant under mu = 0: RK4 of etadot = F(eta, t) from e(0) = 0 for 5 s.
    let dt = 1e-3;
    let mut eta: SVector<f64, 4> = stack(&Vector2::zeros(), &r.x_r(0.0));
    let mut max_e: f64 = 0.0;
    for i in 0..5000 {
        let t = f64::from(i) * dt;
        let k1 = p.drift(&eta, t);
        let k2 = p.drift(&(eta + k1 * (0.5 * dt)), t + 0.5 * dt);
        let k3 = p.drift(&(eta + k2 * (0.5 * dt)), t + 0.5 * dt);
        let k4 = p.drift(&(eta + k3 * dt), t + dt);
        eta += (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0);
        let (e, _) = split::<2, 4>(&eta);
        max_e = max_e.max(e.amax());
    }
    // Round-off only: ~eps |F| ≈ 1e-15 per step, 5000 steps (a feedforward with the wrong
    // rate would drift e by O(|q̈_r|) t² ≈ 1).
    assert!(max_e < 1e-10, "{name}: max |e| = {max_e:e}");
    // The x_r block follows the closed form (RK4 truncation only).
    let (_, xr) = split::<2, 4>(&eta);
    assert!((xr - r.x_r(5.0)).amax() < 1e-9, "{name}");
}

#[test]
fn transform_with_a_sum_of_sines_on_a_double_integrator() {
    let plant = LinearSystem::<2, 1>::new(
        Matrix2::new(0.0, 1.0, 0.0, 0.0),
        SMatrix::<f64, 2, 1>::new(0.0, 1.0),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    check(plant, "double integrator");
}

#[test]
fn transform_with_a_sum_of_sines_on_a_pendulum() {
    check(Pendulum, "pendulum");
}

#[test]
fn the_feedforward_uses_the_time() {
    // Two times with (nearly) the same x_r need different feedforwards: the rate is not a
    // function of x_r. nu(t, x_r) = m l² (q̈_r(t) + (g/l) sin q_r + b q̇_r).
    let r = reference();
    let p = TrackingProblem::<_, _, 2, 1, 4>::new(Pendulum, r.clone(), cost())
        .unwrap_or_else(|e| panic!("{e}"));
    for k in 0..20 {
        let t = 0.5 * f64::from(k);
        let xr = r.x_r(t);
        let nu = p.feedforward(t, &xr).unwrap_or_else(|e| panic!("{e}"));
        let qdd = r.rate(t, &xr)[1];
        let want = 0.5 * (qdd + 9.81 * xr[0].sin() + 0.2 * xr[1]);
        assert!((nu[0] - want).abs() < 1e-12, "t = {t}");
    }
}
