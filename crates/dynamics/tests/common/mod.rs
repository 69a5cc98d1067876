//! Helpers shared by the plant-kind tests: RK4 under a time-varying input, and the integral
//! form of the regressor identity that identification relies on.
// Each test binary uses a subset of these.
#![allow(dead_code)]

use dynamics::{ControlAffine, LinearInParameters};
use nalgebra::SVector;

/// One classical RK4 step of `xdot = f(x) + g(x) u(t)` from `(t, x)` over `h`.
pub fn rk4_step<S, U, const N: usize, const M: usize>(
    sys: &S,
    u: &U,
    t: f64,
    x: &SVector<f64, N>,
    h: f64,
) -> SVector<f64, N>
where
    S: ControlAffine<N, M>,
    U: Fn(f64) -> SVector<f64, M>,
{
    let k1 = sys.xdot(x, &u(t));
    let k2 = sys.xdot(&(x + k1 * (0.5 * h)), &u(t + 0.5 * h));
    let k3 = sys.xdot(&(x + k2 * (0.5 * h)), &u(t + 0.5 * h));
    let k4 = sys.xdot(&(x + k3 * h), &u(t + h));
    x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

/// Integrates `steps` RK4 steps of `h` from `x0` under `u(t)` and returns both sides of the
/// integral identity `∫ u dt = Y_a(T) θ − Y_a(0) θ + ∫ Y_b θ dt` (Simpson per step, with the
/// second-order midpoint `x + (k1 + k2) h/4`, so the quadrature error is `O(h³)` per step)
/// and the final state.
pub fn integral_identity<S, U, const N: usize, const M: usize, const P: usize>(
    sys: &S,
    u: &U,
    x0: &SVector<f64, N>,
    h: f64,
    steps: u32,
) -> (SVector<f64, M>, SVector<f64, M>, SVector<f64, N>)
where
    S: ControlAffine<N, M> + LinearInParameters<N, M, P>,
    U: Fn(f64) -> SVector<f64, M>,
{
    let th = sys.parameters();
    let mut x = *x0;
    let mut int_u = SVector::<f64, M>::zeros();
    let mut int_yb = SVector::<f64, M>::zeros();
    for k in 0..steps {
        let t = f64::from(k) * h;
        let k1 = sys.xdot(&x, &u(t));
        let k2 = sys.xdot(&(x + k1 * (0.5 * h)), &u(t + 0.5 * h));
        let xm = x + (k1 + k2) * (0.25 * h);
        let x1 = rk4_step(sys, u, t, &x, h);
        int_u += (u(t) + u(t + 0.5 * h) * 4.0 + u(t + h)) * (h / 6.0);
        int_yb += (sys.regressor_b(&x) * th
            + sys.regressor_b(&xm) * th * 4.0
            + sys.regressor_b(&x1) * th)
            * (h / 6.0);
        x = x1;
    }
    let rhs = sys.regressor_a(&x) * th - sys.regressor_a(x0) * th + int_yb;
    (int_u, rhs, x)
}
