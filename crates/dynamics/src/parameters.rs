//! Plants whose dynamics are linear in a parameter vector (SPEC §11).
//!
//! A mechanical plant `M(q) q̈ + C(q, q̇) q̇ + F(q, q̇) = tau` whose inertia, Coriolis and
//! friction (and gravity) terms are linear in physical parameters `θ ∈ R^P` can be written
//! without accelerations as
//!
//! ```text
//! tau = d/dt [Y_a(x) θ] + Y_b(x) θ,      Y_a θ = M(q) q̇,   Y_b θ = C q̇ − Ṁ q̇ + F(q, q̇)
//! ```
//!
//! (`d/dt (M q̇) = M q̈ + Ṁ q̇`). Integrated over a window `[t − Δ, t]` this is
//! `∫ tau = (Y_a(t) − Y_a(t − Δ)) θ + ∫ Y_b θ`: a linear regression for `θ` that needs the
//! applied torque and the state only, never `q̈`. That is what integral concurrent learning
//! (`control::identification`) identifies on.

use nalgebra::{SMatrix, SVector};

use crate::error::Result;
use crate::manipulator::{Manipulator, ManipulatorParams};

/// A plant linear in `P` physical parameters, with the split regressor of the module docs.
///
/// `N` states, `M` inputs (generalised forces), `P` parameters.
pub trait LinearInParameters<const N: usize, const M: usize, const P: usize>: Sized {
    /// The parameters' names, in the order of [`parameters`](Self::parameters) (for
    /// diagnostics and files).
    fn parameter_names(&self) -> [&'static str; P];

    /// The parameter vector `θ` of this plant.
    fn parameters(&self) -> SVector<f64, P>;

    /// The same kind of plant with parameters `theta`.
    ///
    /// # Errors
    /// When `theta` is not physical (the plant's own validation, naming the parameter).
    fn with_parameters(&self, theta: &SVector<f64, P>) -> Result<Self>;

    /// `Y_a(x)` (`M × P`): `Y_a(x) θ` is the generalised momentum `M(q) q̇`.
    fn regressor_a(&self, x: &SVector<f64, N>) -> SMatrix<f64, M, P>;

    /// `Y_b(x)` (`M × P`): `Y_b(x) θ = C(q, q̇) q̇ − Ṁ(q, q̇) q̇ + F(q, q̇)` (friction and
    /// gravity in `F`).
    fn regressor_b(&self, x: &SVector<f64, N>) -> SMatrix<f64, M, P>;

    /// Maps `theta` into the physical set with relative `margin` (`0 ≤ margin < 1`), in
    /// place, and returns whether it changed anything. After it, [`with_parameters`]
    /// succeeds.
    ///
    /// [`with_parameters`]: Self::with_parameters
    fn project_physical(&self, theta: &mut SVector<f64, P>, margin: f64) -> bool;
}

/// The manipulator's seven parameters, in the order of SPEC §11.
pub const MANIPULATOR_PARAMETER_NAMES: [&str; 7] = ["p1", "p2", "p3", "fd1", "fd2", "fs1", "fs2"];

impl ManipulatorParams {
    /// `θ = (p1, p2, p3, fd1, fd2, fs1, fs2)` (SPEC §11).
    #[must_use]
    pub fn to_vector(&self) -> SVector<f64, 7> {
        SVector::<f64, 7>::from([
            self.p1, self.p2, self.p3, self.fd1, self.fd2, self.fs1, self.fs2,
        ])
    }

    /// The parameters of `θ = (p1, p2, p3, fd1, fd2, fs1, fs2)` (not validated).
    #[must_use]
    pub fn from_vector(theta: &SVector<f64, 7>) -> Self {
        Self {
            p1: theta[0],
            p2: theta[1],
            p3: theta[2],
            fd1: theta[3],
            fd2: theta[4],
            fs1: theta[5],
            fs2: theta[6],
        }
    }
}

impl LinearInParameters<4, 2, 7> for Manipulator {
    fn parameter_names(&self) -> [&'static str; 7] {
        MANIPULATOR_PARAMETER_NAMES
    }

    fn parameters(&self) -> SVector<f64, 7> {
        self.params().to_vector()
    }

    fn with_parameters(&self, theta: &SVector<f64, 7>) -> Result<Self> {
        ManipulatorParams::from_vector(theta).validate()
    }

    /// `Y_a = [[q̇1, q̇2, c2 (2 q̇1 + q̇2), 0, 0, 0, 0], [0, q̇1 + q̇2, c2 q̇1, 0, 0, 0, 0]]`.
    fn regressor_a(&self, x: &SVector<f64, 4>) -> SMatrix<f64, 2, 7> {
        let (c2, qd1, qd2) = (x[1].cos(), x[2], x[3]);
        let mut y = SMatrix::<f64, 2, 7>::zeros();
        y[(0, 0)] = qd1;
        y[(0, 1)] = qd2;
        y[(0, 2)] = c2 * (2.0 * qd1 + qd2);
        y[(1, 1)] = qd1 + qd2;
        y[(1, 2)] = c2 * qd1;
        y
    }

    /// `Y_b = [[0, 0, 0, q̇1, 0, tanh q̇1, 0], [0, 0, s2 q̇1 (q̇1 + q̇2), 0, q̇2, 0, tanh q̇2]]`.
    fn regressor_b(&self, x: &SVector<f64, 4>) -> SMatrix<f64, 2, 7> {
        let (s2, qd1, qd2) = (x[1].sin(), x[2], x[3]);
        let mut y = SMatrix::<f64, 2, 7>::zeros();
        y[(0, 3)] = qd1;
        y[(0, 5)] = qd1.tanh();
        y[(1, 2)] = s2 * qd1 * (qd1 + qd2);
        y[(1, 4)] = qd2;
        y[(1, 6)] = qd2.tanh();
        y
    }

    /// Non-finite entries are replaced by this plant's; `p1, p2, p3 ≥ margin · p_i` of this
    /// plant (a floor, so inertia stays positive); frictions `≥ 0`; then, if
    /// `p1 p2 − p2² − p3² < margin · p1 p2`, `|p3|` is shrunk until equality (the smallest
    /// change of `p3` alone that restores a positive definite `M(q)` for every `q2`).
    fn project_physical(&self, theta: &mut SVector<f64, 7>, margin: f64) -> bool {
        let own = self.parameters();
        let margin = if margin.is_finite() {
            margin.clamp(1e-9, 0.999)
        } else {
            1e-3
        };
        let before = *theta;
        for i in 0..7 {
            if !theta[i].is_finite() {
                theta[i] = own[i];
            }
        }
        for i in 0..3 {
            theta[i] = theta[i].max(margin * own[i]);
        }
        for i in 3..7 {
            theta[i] = theta[i].max(0.0);
        }
        let (p1, p2) = (theta[0], theta[1]);
        if p1 * p2 - p2 * p2 - theta[2] * theta[2] < margin * p1 * p2 {
            // p1 ≤ p2 cannot be repaired through p3: raise p1 to keep m11 - m22 positive.
            if p1 - p2 <= margin * p1 {
                theta[0] = p2 / (1.0 - 2.0 * margin).max(1e-3);
            }
            let (p1, p2) = (theta[0], theta[1]);
            let room = (p1 * p2 - p2 * p2 - margin * p1 * p2).max(0.0);
            theta[2] = theta[2].signum() * room.sqrt() * (1.0 - 1e-12);
        }
        before != *theta
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_makes_any_vector_physical() {
        let arm = Manipulator::paper();
        let cases = [
            [1.0, 2.0, 3.0, -1.0, 0.5, f64::NAN, 1.0],
            [-3.0, -0.1, 5.0, 1.0, 1.0, 1.0, 1.0],
            [0.2, 0.196, 0.242, 5.3, 1.1, 8.45, 2.35],
            [3.4743, 0.196, 0.242, 5.3, 1.1, 8.45, 2.35],
        ];
        for c in cases {
            let mut th = SVector::<f64, 7>::from(c);
            arm.project_physical(&mut th, 1e-3);
            assert!(arm.with_parameters(&th).is_ok(), "{c:?} -> {th:?}");
        }
        let mut nominal = arm.parameters();
        assert!(!arm.project_physical(&mut nominal, 1e-3));
        assert_eq!(nominal, arm.parameters());
    }
}
