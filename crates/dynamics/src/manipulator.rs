//! The Euler–Lagrange 2-DoF planar manipulator of the paper's §5 (SPEC §3, \[R3\]).

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::system::{ControlAffine, ModelKey};

/// Physical parameters of the 2-DoF manipulator (SPEC §3).
///
/// `Default` gives the paper's values. Validate into a [`Manipulator`] with
/// [`validate`](Self::validate) before use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManipulatorParams {
    /// Inertia parameter `p1` in `m11 = p1 + 2 p3 cos q2` (kg·m²). Paper: 3.4743.
    pub p1: f64,
    /// Inertia parameter `p2` in `m12 = p2 + p3 cos q2`, `m22 = p2` (kg·m²). Paper: 0.196.
    pub p2: f64,
    /// Inertia coupling parameter `p3` (kg·m²). Paper: 0.242.
    pub p3: f64,
    /// Viscous friction coefficient of joint 1, `F_d = diag(fd1, fd2)` (N·m·s/rad). Paper: 5.3.
    pub fd1: f64,
    /// Viscous friction coefficient of joint 2 (N·m·s/rad). Paper: 1.1.
    pub fd2: f64,
    /// Static friction amplitude of joint 1, `F_s1 = fs1 tanh(q̇1)` (N·m). Paper: 8.45.
    pub fs1: f64,
    /// Static friction amplitude of joint 2, `F_s2 = fs2 tanh(q̇2)` (N·m). Paper: 2.35.
    pub fs2: f64,
}

impl Default for ManipulatorParams {
    /// The paper's values (SPEC §3).
    fn default() -> Self {
        Self {
            p1: 3.4743,
            p2: 0.196,
            p3: 0.242,
            fd1: 5.3,
            fd2: 1.1,
            fs1: 8.45,
            fs2: 2.35,
        }
    }
}

impl ManipulatorParams {
    /// Checks the parameters and returns the validated model.
    ///
    /// Requirements: every entry finite; `p1, p2, p3 > 0`; `fd1, fd2, fs1, fs2 ≥ 0`; and
    /// `p1 p2 − p2² − p3² > 0`. The last one is `min over q2 of det M(q2)` (attained at
    /// `q2 = 0`, `cos² q2 = 1`); together with `m22 = p2 > 0` it makes `M(q)` symmetric positive
    /// definite for every `q2`.
    ///
    /// # Errors
    /// - [`Error::InvalidParameter`] naming the first offending field;
    /// - [`Error::MassNotPositiveDefinite`] with `q2 = 0` and the determinant there when
    ///   `p1 p2 − p2² − p3² ≤ 0`.
    pub fn validate(&self) -> Result<Manipulator> {
        let fields = [
            ("p1", self.p1, true),
            ("p2", self.p2, true),
            ("p3", self.p3, true),
            ("fd1", self.fd1, false),
            ("fd2", self.fd2, false),
            ("fs1", self.fs1, false),
            ("fs2", self.fs2, false),
        ];
        for (name, value, strictly_positive) in fields {
            let reason = if !value.is_finite() {
                Some("must be finite")
            } else if strictly_positive && value <= 0.0 {
                Some("inertia parameter must be positive")
            } else if !strictly_positive && value < 0.0 {
                Some("friction coefficient must be non-negative")
            } else {
                None
            };
            if let Some(reason) = reason {
                return Err(Error::InvalidParameter {
                    name: name.into(),
                    value,
                    reason,
                });
            }
        }
        let det_min = self.p1 * self.p2 - self.p2 * self.p2 - self.p3 * self.p3;
        if !(det_min > 0.0 && det_min.is_finite()) {
            return Err(Error::MassNotPositiveDefinite {
                q2: 0.0,
                det: det_min,
            });
        }
        Ok(Manipulator { params: *self })
    }
}

/// The validated 2-DoF manipulator `M(q) q̈ + C(q, q̇) q̇ + F_d q̇ + F_s(q̇) = tau`.
///
/// State `x = [q1, q2, q̇1, q̇2]` (rad, rad, rad/s, rad/s); input `u = tau` (N·m). As a
/// [`ControlAffine<4, 2>`] system, `f(x) = [q̇; M⁻¹(−(C + F_d) q̇ − F_s(q̇))]` (\[R3\]),
/// `g(x) = [0; M⁻¹]`, and `g⁺(x) = [0, M(q)]` in closed form.
///
/// Built only through [`ManipulatorParams::validate`] or [`Manipulator::paper`], so `M(q)` is
/// positive definite for every `q2` and no method re-checks. Non-finite states propagate as
/// NaN through the outputs (no panic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Manipulator {
    params: ManipulatorParams,
}

impl Default for Manipulator {
    /// The paper's manipulator, [`Manipulator::paper`].
    fn default() -> Self {
        Self::paper()
    }
}

impl Manipulator {
    /// The paper's manipulator (the [`ManipulatorParams::default`] values, which are valid).
    #[must_use]
    pub fn paper() -> Self {
        Self {
            params: ManipulatorParams::default(),
        }
    }

    /// The (validated) parameters.
    #[must_use]
    pub fn params(&self) -> &ManipulatorParams {
        &self.params
    }

    /// Inertia matrix `M(q)` (kg·m²); depends on `q2` (rad) only.
    /// `m11 = p1 + 2 p3 cos q2`, `m12 = m21 = p2 + p3 cos q2`, `m22 = p2`.
    #[must_use]
    pub fn mass_matrix(&self, q2: f64) -> Matrix2<f64> {
        let p = &self.params;
        let c2 = q2.cos();
        let m12 = p.p2 + p.p3 * c2;
        Matrix2::new(p.p1 + 2.0 * p.p3 * c2, m12, m12, p.p2)
    }

    /// `det M(q2) = p1 p2 − p2² − p3² cos² q2` (kg²·m⁴), positive for every `q2` (rad).
    #[must_use]
    pub fn mass_matrix_det(&self, q2: f64) -> f64 {
        let p = &self.params;
        let c2 = q2.cos();
        p.p1 * p.p2 - p.p2 * p.p2 - p.p3 * p.p3 * c2 * c2
    }

    /// Closed-form inverse `M(q2)⁻¹ = adj(M) / det M` (1/(kg·m²)), `q2` in rad.
    #[must_use]
    pub fn mass_matrix_inverse(&self, q2: f64) -> Matrix2<f64> {
        let m = self.mass_matrix(q2);
        let det = self.mass_matrix_det(q2);
        Matrix2::new(m[(1, 1)], -m[(0, 1)], -m[(1, 0)], m[(0, 0)]) / det
    }

    /// Centrifugal and Coriolis matrix `C(q, q̇)` (kg·m²/s), `q` in rad, `q̇` in rad/s:
    /// `c11 = −p3 sin q2 q̇2`, `c12 = −p3 sin q2 (q̇1 + q̇2)`, `c21 = p3 sin q2 q̇1`, `c22 = 0`.
    /// With this factorisation `Ṁ − 2C` is skew-symmetric.
    #[must_use]
    pub fn coriolis(&self, q: &Vector2<f64>, qd: &Vector2<f64>) -> Matrix2<f64> {
        let h = self.params.p3 * q[1].sin();
        Matrix2::new(-h * qd[1], -h * (qd[0] + qd[1]), h * qd[0], 0.0)
    }

    /// Viscous friction matrix `F_d = diag(fd1, fd2)` (N·m·s/rad).
    #[must_use]
    pub fn viscous_friction(&self) -> Matrix2<f64> {
        Matrix2::new(self.params.fd1, 0.0, 0.0, self.params.fd2)
    }

    /// Static friction torque `F_s(q̇) = [fs1 tanh q̇1, fs2 tanh q̇2]` (N·m), `q̇` in rad/s
    /// (the paper's `tanh` takes the rate's numerical value in rad/s).
    #[must_use]
    pub fn static_friction(&self, qd: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.params.fs1 * qd[0].tanh(),
            self.params.fs2 * qd[1].tanh(),
        )
    }

    /// Inverse dynamics `tau = M(q) q̈ + C(q, q̇) q̇ + F_d q̇ + F_s(q̇)` (N·m), for `q` (rad),
    /// `q̇` (rad/s), `q̈` (rad/s²).
    #[must_use]
    pub fn inverse_dynamics(
        &self,
        q: &Vector2<f64>,
        qd: &Vector2<f64>,
        qdd: &Vector2<f64>,
    ) -> Vector2<f64> {
        self.mass_matrix(q[1]) * qdd
            + (self.coriolis(q, qd) + self.viscous_friction()) * qd
            + self.static_friction(qd)
    }

    /// Kinetic energy `½ q̇ᵀ M(q) q̇` (J), `q` in rad, `q̇` in rad/s. Without input its rate is
    /// `−q̇ᵀ F_d q̇ − q̇ᵀ F_s(q̇) ≤ 0` (see [`Manipulator::energy_rate`]).
    #[must_use]
    pub fn kinetic_energy(&self, q: &Vector2<f64>, qd: &Vector2<f64>) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix(q[1]) * qd))
    }

    /// Rate of the kinetic energy (W) under the torque `tau` (N·m):
    /// `dE/dt = q̇ᵀ tau − q̇ᵀ F_d q̇ − q̇ᵀ F_s(q̇)` (the `½ q̇ᵀ(Ṁ − 2C) q̇` term vanishes by
    /// skew-symmetry).
    #[must_use]
    pub fn energy_rate(&self, qd: &Vector2<f64>, tau: &Vector2<f64>) -> f64 {
        qd.dot(tau) - qd.dot(&(self.viscous_friction() * qd)) - qd.dot(&self.static_friction(qd))
    }

    /// Analytic linearisation at rest, `x = 0`, `u = 0` (SPEC §10 \[R7\]):
    /// `A = [[0, I], [0, −M0⁻¹(F_d + diag(fs1, fs2))]]`, `B = [0; M0⁻¹]`, with `M0 = M(q2 = 0)`
    /// and `tanh′(0) = 1`; the Coriolis term is quadratic in `q̇` and drops out.
    /// Units: `A` in 1/s blocks, `B` in 1/(kg·m²).
    #[must_use]
    pub fn linearisation_at_rest(&self) -> (SMatrix<f64, 4, 4>, SMatrix<f64, 4, 2>) {
        let p = &self.params;
        let m0_inv = self.mass_matrix_inverse(0.0);
        let damping = Matrix2::new(p.fd1 + p.fs1, 0.0, 0.0, p.fd2 + p.fs2);
        let mut a = SMatrix::<f64, 4, 4>::zeros();
        a.fixed_view_mut::<2, 2>(0, 2)
            .copy_from(&Matrix2::identity());
        a.fixed_view_mut::<2, 2>(2, 2)
            .copy_from(&(-(m0_inv * damping)));
        let mut b = SMatrix::<f64, 4, 2>::zeros();
        b.fixed_view_mut::<2, 2>(2, 0).copy_from(&m0_inv);
        (a, b)
    }
}

/// Splits `x = [q1, q2, q̇1, q̇2]` into `(q, q̇)`.
fn split(x: &SVector<f64, 4>) -> (Vector2<f64>, Vector2<f64>) {
    (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]))
}

impl Manipulator {
    /// `f(x)` and `M(q)⁻¹` from one evaluation of `sin q2`, `cos q2` and one inverse: the
    /// expressions of [`Manipulator::coriolis`], [`Manipulator::mass_matrix_inverse`] and
    /// [`Manipulator::static_friction`], so the same bits as `f` and `g` separately.
    #[inline]
    fn drift_and_inverse(&self, x: &SVector<f64, 4>) -> (SVector<f64, 4>, Matrix2<f64>) {
        let (q, qd) = split(x);
        let m_inv = self.mass_matrix_inverse(q[1]);
        let rhs =
            -(self.coriolis(&q, &qd) + self.viscous_friction()) * qd - self.static_friction(&qd);
        let qdd = m_inv * rhs;
        (SVector::<f64, 4>::new(qd[0], qd[1], qdd[0], qdd[1]), m_inv)
    }
}

impl ControlAffine<4, 2> for Manipulator {
    /// `f(x) = [q̇; M⁻¹(−(C + F_d) q̇ − F_s(q̇))]` (\[R3\]: `F_s` inside `M⁻¹`); `f(0) = 0`.
    fn f(&self, x: &SVector<f64, 4>) -> SVector<f64, 4> {
        self.drift_and_inverse(x).0
    }

    /// `f` and `g` with `M(q)⁻¹` (and its `cos q2`) computed once: bit-identical to the two.
    fn f_and_g(&self, x: &SVector<f64, 4>) -> (SVector<f64, 4>, SMatrix<f64, 4, 2>) {
        let (f, m_inv) = self.drift_and_inverse(x);
        let mut g = SMatrix::<f64, 4, 2>::zeros();
        g.fixed_view_mut::<2, 2>(2, 0).copy_from(&m_inv);
        (f, g)
    }

    /// The kind `manipulator` with `p1, p2, p3, fd1, fd2, fs1, fs2`.
    fn model_key(&self) -> Option<ModelKey> {
        let p = &self.params;
        ModelKey::new(
            "manipulator",
            &[p.p1, p.p2, p.p3, p.fd1, p.fd2, p.fs1, p.fs2],
        )
    }

    /// `f(x) + g(x) u` from [`ControlAffine::f_and_g`]: bit-identical to the provided version.
    fn xdot(&self, x: &SVector<f64, 4>, u: &SVector<f64, 2>) -> SVector<f64, 4> {
        let (f, g) = self.f_and_g(x);
        f + g * u
    }

    /// `g(x) = [0₂ₓ₂; M(q)⁻¹]`.
    fn g(&self, x: &SVector<f64, 4>) -> SMatrix<f64, 4, 2> {
        let mut g = SMatrix::<f64, 4, 2>::zeros();
        g.fixed_view_mut::<2, 2>(2, 0)
            .copy_from(&self.mass_matrix_inverse(x[1]));
        g
    }

    /// Closed form `g⁺(x) = [0₂ₓ₂, M(q)]` (\[R1\]); never fails for a validated model.
    fn g_plus(&self, x: &SVector<f64, 4>) -> Result<SMatrix<f64, 2, 4>> {
        let mut gp = SMatrix::<f64, 2, 4>::zeros();
        gp.fixed_view_mut::<2, 2>(0, 2)
            .copy_from(&self.mass_matrix(x[1]));
        Ok(gp)
    }
}
