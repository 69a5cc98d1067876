//! Rigid-body attitude: 3-2-1 Euler angles and body rates under body torques (SPEC §16).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::named::{check_count, check_signs, NamedParameters};
use crate::parameters::LinearInParameters;
use crate::pendulum::clamp_margin;
use crate::system::ControlAffine;

/// The attitude plant's parameters by name, in the order of
/// [`AttitudeParams::parameter_values`](NamedParameters::parameter_values) and of its
/// regression vector `θ = (Jxx, Jyy, Jzz, Jxy, Jxz, Jyz)`.
pub const ATTITUDE_PARAMETER_NAMES: [&str; 6] = [
    "inertia.1",
    "inertia.2",
    "inertia.3",
    "products.1",
    "products.2",
    "products.3",
];

/// A rigid body's inertia tensor about its centre of mass, in body axes (kg·m²).
///
/// The tensor is `J = [[Jx, Jxy, Jxz], [Jxy, Jy, Jyz], [Jxz, Jyz, Jz]]` with
/// `inertia = [Jx, Jy, Jz]` and `products = [Jxy, Jxz, Jyz]` its off-diagonal entries as they
/// stand in the tensor (so `Jxy = −∫ x y dm`; 0 in principal axes, the default in files).
/// `Default` gives `inertia = [1, 1.5, 2]`, no products.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeParams {
    /// Moments of inertia `[Jx, Jy, Jz]` about the body axes (kg·m²), positive.
    pub inertia: [f64; 3],
    /// Off-diagonal tensor entries `[Jxy, Jxz, Jyz]` (kg·m²).
    #[serde(default)]
    pub products: [f64; 3],
}

impl Default for AttitudeParams {
    /// `inertia = [1, 1.5, 2] kg·m²`, `products = [0, 0, 0]`.
    fn default() -> Self {
        Self {
            inertia: [1.0, 1.5, 2.0],
            products: [0.0; 3],
        }
    }
}

/// The tensor of `θ = (Jxx, Jyy, Jzz, Jxy, Jxz, Jyz)`.
fn tensor(t: &[f64; 6]) -> Matrix3<f64> {
    Matrix3::new(t[0], t[3], t[4], t[3], t[1], t[5], t[4], t[5], t[2])
}

/// Principal moments, ascending.
fn principal(j: &Matrix3<f64>) -> [f64; 3] {
    let mut l: [f64; 3] = j.symmetric_eigenvalues().into();
    l.sort_by(f64::total_cmp);
    l
}

impl AttitudeParams {
    /// `θ = (Jxx, Jyy, Jzz, Jxy, Jxz, Jyz)`.
    fn to_array(self) -> [f64; 6] {
        let (i, p) = (self.inertia, self.products);
        [i[0], i[1], i[2], p[0], p[1], p[2]]
    }

    /// Checks the parameters and returns the validated body.
    ///
    /// Requirements: every entry finite; `Jx, Jy, Jz > 0` and each at most the sum of the
    /// other two (true of the diagonal of any body's tensor in any axes:
    /// `Jy + Jz − Jx = 2 ∫ x² dm`); the tensor positive definite with its principal moments
    /// obeying the same triangle inequalities (those of a mass distribution; equality is a
    /// flat body), to a relative `1e-12` of the trace for round-off.
    ///
    /// # Errors
    /// - [`Error::InvalidParameter`] naming the entry (`inertia.K`, `products.K`, `K` from 1);
    /// - [`Error::InertiaNotPhysical`] with the principal moments when the products make
    ///   the tensor unphysical.
    pub fn validate(&self) -> Result<Attitude> {
        let t = self.to_array();
        let checks: Vec<(String, f64, bool)> = (0..3)
            .map(|k| (ATTITUDE_PARAMETER_NAMES[k].to_string(), t[k], true))
            .collect();
        check_signs(&checks)?;
        for (k, name) in ATTITUDE_PARAMETER_NAMES.iter().enumerate().skip(3) {
            if !t[k].is_finite() {
                return Err(Error::InvalidParameter {
                    name: (*name).into(),
                    value: t[k],
                    reason: "must be finite",
                });
            }
        }
        let trace = t[0] + t[1] + t[2];
        let slack = 1e-12 * trace;
        for k in 0..3 {
            if t[k] > t[(k + 1) % 3] + t[(k + 2) % 3] + slack {
                return Err(Error::InvalidParameter {
                    name: ATTITUDE_PARAMETER_NAMES[k].into(),
                    value: t[k],
                    reason: "a moment of inertia cannot exceed the sum of the other two (triangle inequality)",
                });
            }
        }
        let j = tensor(&t);
        let l = principal(&j);
        if !(l[0] > 0.0 && l[0].is_finite()) {
            return Err(Error::InertiaNotPhysical {
                principal: l,
                reason: "the tensor is not positive definite",
            });
        }
        if l[2] > l[0] + l[1] + slack {
            return Err(Error::InertiaNotPhysical {
                principal: l,
                reason: "the largest principal moment exceeds the sum of the other two (triangle inequality)",
            });
        }
        let Some(j_inv) = j.try_inverse() else {
            return Err(Error::InertiaNotPhysical {
                principal: l,
                reason: "the tensor is not invertible",
            });
        };
        Ok(Attitude {
            params: *self,
            j,
            j_inv,
        })
    }
}

impl NamedParameters for AttitudeParams {
    /// [`ATTITUDE_PARAMETER_NAMES`]: `inertia.1 … inertia.3` (`Jx, Jy, Jz`),
    /// `products.1 … products.3` (`Jxy, Jxz, Jyz`).
    fn parameter_names(&self) -> Vec<String> {
        ATTITUDE_PARAMETER_NAMES
            .iter()
            .map(|s| (*s).into())
            .collect()
    }

    fn parameter_values(&self) -> Vec<f64> {
        self.to_array().to_vec()
    }

    /// Not validated (call [`AttitudeParams::validate`]).
    fn with_parameter_values(&self, values: &[f64]) -> Result<Self> {
        check_count(values, 6)?;
        Ok(Self {
            inertia: [values[0], values[1], values[2]],
            products: [values[3], values[4], values[5]],
        })
    }
}

/// The validated rigid body `J ω̇ + ω × (J ω) = τ` with 3-2-1 Euler angles.
///
/// State `x = [φ, θ, ψ, ω_x, ω_y, ω_z]`: roll, pitch, yaw (rad) of the body-to-reference
/// rotation `R = R_z(ψ) R_y(θ) R_x(φ)`, and the body rates (rad/s); input `u = τ` the body
/// torque (N·m). The angles' rates are `[φ̇, θ̇, ψ̇] = W(φ, θ) ω` with
///
/// ```text
/// W = [[1, sin φ tan θ, cos φ tan θ], [0, cos φ, −sin φ], [0, sin φ / cos θ, cos φ / cos θ]]
/// ```
///
/// singular at `θ = ±π/2` (gimbal lock: there `f` is not finite, and the simulator reports it
/// as a divergence). As a [`ControlAffine<6, 3>`] system `f(x) = [W ω; −J⁻¹(ω × J ω)]`,
/// `g(x) = [0; J⁻¹]`, `g⁺(x) = [0, J]` in closed form; `f(0) = 0`.
///
/// Linear in the six tensor entries ([`ATTITUDE_PARAMETER_NAMES`]): `Y_a θ = J ω` (the body
/// angular momentum), `Y_b θ = ω × J ω` (`J` is constant in body axes, so `d/dt(J ω) = J ω̇`);
/// all six are identifiable from rates that excite every axis. The state is not `[q; q̇]`
/// (the angles' rates are not the body rates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    params: AttitudeParams,
    j: Matrix3<f64>,
    j_inv: Matrix3<f64>,
}

impl Default for Attitude {
    /// The [`AttitudeParams::default`] body.
    fn default() -> Self {
        Self {
            params: AttitudeParams::default(),
            j: Matrix3::from_diagonal(&Vector3::new(1.0, 1.5, 2.0)),
            j_inv: Matrix3::from_diagonal(&Vector3::new(1.0, 1.0 / 1.5, 0.5)),
        }
    }
}

/// `S(v)`, `S(v) w = v × w`.
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)
}

impl Attitude {
    /// The (validated) parameters.
    #[must_use]
    pub fn params(&self) -> &AttitudeParams {
        &self.params
    }

    /// The inertia tensor `J` (kg·m²).
    #[must_use]
    pub fn inertia_tensor(&self) -> &Matrix3<f64> {
        &self.j
    }

    /// Its principal moments, ascending (kg·m²).
    #[must_use]
    pub fn principal_moments(&self) -> [f64; 3] {
        principal(&self.j)
    }

    /// `W(φ, θ)`, the map from body rates to 3-2-1 Euler angle rates (angles in rad).
    #[must_use]
    pub fn euler_rate_matrix(roll: f64, pitch: f64) -> Matrix3<f64> {
        let (s, c) = roll.sin_cos();
        let (t, cp) = (pitch.tan(), pitch.cos());
        Matrix3::new(1.0, s * t, c * t, 0.0, c, -s, 0.0, s / cp, c / cp)
    }

    /// The rotation `R = R_z(ψ) R_y(θ) R_x(φ)` from body to reference axes (angles in rad).
    #[must_use]
    pub fn rotation(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
        *nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw).matrix()
    }

    /// Gyroscopic torque `ω × (J ω)` (N·m), `ω` in rad/s.
    #[must_use]
    pub fn gyroscopic(&self, omega: &Vector3<f64>) -> Vector3<f64> {
        omega.cross(&(self.j * omega))
    }

    /// The skew-symmetric Coriolis factorisation `C(ω) = −S(J ω)` (kg·m²/s):
    /// `C ω = ω × J ω`, and with `Ṁ = J̇ = 0`, `Ṁ − 2C = 2 S(J ω)` is skew-symmetric.
    #[must_use]
    pub fn coriolis(&self, omega: &Vector3<f64>) -> Matrix3<f64> {
        -skew(&(self.j * omega))
    }

    /// Kinetic energy `½ ωᵀ J ω` (J); its rate under the torque `τ` is `ωᵀ τ`.
    #[must_use]
    pub fn kinetic_energy(&self, omega: &Vector3<f64>) -> f64 {
        0.5 * omega.dot(&(self.j * omega))
    }
}

impl ControlAffine<6, 3> for Attitude {
    /// `f(x) = [W(φ, θ) ω; −J⁻¹(ω × J ω)]`; `f(0) = 0`.
    fn f(&self, x: &SVector<f64, 6>) -> SVector<f64, 6> {
        let omega = Vector3::new(x[3], x[4], x[5]);
        let rates = Self::euler_rate_matrix(x[0], x[1]) * omega;
        let wdot = -(self.j_inv * self.gyroscopic(&omega));
        SVector::<f64, 6>::new(rates[0], rates[1], rates[2], wdot[0], wdot[1], wdot[2])
    }

    /// `g(x) = [0; J⁻¹]`.
    fn g(&self, _x: &SVector<f64, 6>) -> SMatrix<f64, 6, 3> {
        let mut g = SMatrix::<f64, 6, 3>::zeros();
        g.fixed_view_mut::<3, 3>(3, 0).copy_from(&self.j_inv);
        g
    }

    /// Closed form `g⁺(x) = [0, J]`; never fails.
    fn g_plus(&self, _x: &SVector<f64, 6>) -> Result<SMatrix<f64, 3, 6>> {
        let mut gp = SMatrix::<f64, 3, 6>::zeros();
        gp.fixed_view_mut::<3, 3>(0, 3).copy_from(&self.j);
        Ok(gp)
    }
}

impl LinearInParameters<6, 3, 6> for Attitude {
    /// [`ATTITUDE_PARAMETER_NAMES`].
    fn parameter_names(&self) -> [&'static str; 6] {
        ATTITUDE_PARAMETER_NAMES
    }

    /// `θ = (Jxx, Jyy, Jzz, Jxy, Jxz, Jyz)`.
    fn parameters(&self) -> SVector<f64, 6> {
        SVector::<f64, 6>::from(self.params.to_array())
    }

    /// The body with the tensor of `theta`.
    ///
    /// # Errors
    /// As [`AttitudeParams::validate`].
    fn with_parameters(&self, theta: &SVector<f64, 6>) -> Result<Self> {
        self.params
            .with_parameter_values(theta.as_slice())?
            .validate()
    }

    /// `Y_a = [[ω_x, 0, 0, ω_y, ω_z, 0], [0, ω_y, 0, ω_x, 0, ω_z], [0, 0, ω_z, 0, ω_x, ω_y]]`
    /// (`Y_a θ = J ω`).
    fn regressor_a(&self, x: &SVector<f64, 6>) -> SMatrix<f64, 3, 6> {
        let (a, b, c) = (x[3], x[4], x[5]);
        SMatrix::<f64, 3, 6>::from_row_slice(&[
            a, 0.0, 0.0, b, c, 0.0, //
            0.0, b, 0.0, a, 0.0, c, //
            0.0, 0.0, c, 0.0, a, b,
        ])
    }

    /// `Y_b = S(ω) Y_a` (`Y_b θ = ω × J ω`).
    fn regressor_b(&self, x: &SVector<f64, 6>) -> SMatrix<f64, 3, 6> {
        skew(&Vector3::new(x[3], x[4], x[5])) * self.regressor_a(x)
    }

    /// Non-finite entries are replaced by this body's and the moments floored at `margin ·`
    /// this body's; then, if needed, the tensor is moved the least distance toward an
    /// isotropic body, `J_t = (1 − t) J + t m I` with `m = max(tr J / 3, the floors)` (the
    /// physical set is convex and `m I` inside it; the diagonal stays above the floors), that
    /// gives every principal moment `λ ≥ margin · m` and `2 λ ≤ tr − margin · m` (the
    /// triangle inequalities with room).
    fn project_physical(&self, theta: &mut SVector<f64, 6>, margin: f64) -> bool {
        let margin = clamp_margin(margin);
        let own = self.parameters();
        let before = *theta;
        for i in 0..6 {
            if !theta[i].is_finite() {
                theta[i] = own[i];
            }
        }
        let mut m: f64 = 0.0;
        for i in 0..3 {
            theta[i] = theta[i].max(margin * own[i]);
            m = m.max(margin * own[i]);
        }
        let j = tensor(&(*theta).into());
        let trace = j.trace();
        let m = m.max(trace / 3.0);
        // Each condition is linear in t: λ(t) = (1 − t) λ + t m, tr(t) = (1 − t) tr + 3 t m.
        let mut t: f64 = 0.0;
        for lambda in principal(&j) {
            if lambda < margin * m {
                t = t.max((margin * m - lambda) / (m - lambda));
            }
            let d = 2.0 * lambda - trace;
            if d > -margin * m {
                t = t.max((d + margin * m) / (d + m));
            }
        }
        if t > 0.0 {
            let t = (t * (1.0 + 1e-9)).min(1.0);
            for i in 0..3 {
                theta[i] = (1.0 - t) * theta[i] + t * m;
            }
            for i in 3..6 {
                theta[i] *= 1.0 - t;
            }
        }
        before != *theta
    }
}
