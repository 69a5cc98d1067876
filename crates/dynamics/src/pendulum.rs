//! The damped pendulum `m l² θ̈ = u − b θ̇ − m g l sin θ` (SPEC §16).

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::named::{check_count, check_signs, NamedParameters};
use crate::parameters::LinearInParameters;
use crate::system::ControlAffine;

/// The pendulum's physical parameters by name, in the order of
/// [`PendulumParams::parameter_values`](NamedParameters::parameter_values).
pub const PENDULUM_PARAMETER_NAMES: [&str; 4] = ["mass", "length", "damping", "g"];

/// The names of the pendulum's regression parameters `θ = (m l², b, m g l)`
/// ([`LinearInParameters`]).
pub const PENDULUM_REGRESSION_NAMES: [&str; 3] = ["inertia", "damping", "gravity_torque"];

/// Physical parameters of the pendulum (a point mass `mass` at distance `length` from the
/// pivot, viscous `damping` at the pivot, gravity `g`).
///
/// `Default` gives a 1 kg, 1 m pendulum with damping 0.1 N·m·s/rad under `g = 9.81 m/s²`.
/// Validate into a [`Pendulum`] with [`validate`](Self::validate) before use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PendulumParams {
    /// Mass `m` (kg), positive.
    pub mass: f64,
    /// Distance `l` from the pivot to the mass (m), positive.
    pub length: f64,
    /// Viscous damping `b` at the pivot (N·m·s/rad), non-negative.
    pub damping: f64,
    /// Gravitational acceleration `g` (m/s²), non-negative (0: no gravity).
    pub g: f64,
}

impl Default for PendulumParams {
    /// `mass = 1 kg`, `length = 1 m`, `damping = 0.1 N·m·s/rad`, `g = 9.81 m/s²`.
    fn default() -> Self {
        Self {
            mass: 1.0,
            length: 1.0,
            damping: 0.1,
            g: 9.81,
        }
    }
}

impl PendulumParams {
    /// Checks the parameters and returns the validated pendulum.
    ///
    /// Requirements: every entry finite; `mass, length > 0`; `damping, g ≥ 0`; and the
    /// inertia `m l²` and gravity torque `m g l` finite, the inertia positive (no overflow or
    /// underflow).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the first offending parameter and its value.
    pub fn validate(&self) -> Result<Pendulum> {
        check_signs(&[
            ("mass".into(), self.mass, true),
            ("length".into(), self.length, true),
            ("damping".into(), self.damping, false),
            ("g".into(), self.g, false),
        ])?;
        let inertia = self.mass * self.length * self.length;
        if !(inertia.is_finite() && inertia > 0.0) {
            return Err(Error::InvalidParameter {
                name: "mass".into(),
                value: self.mass,
                reason: "the inertia m l² is not a finite positive number with this length",
            });
        }
        if !(self.mass * self.g * self.length).is_finite() {
            return Err(Error::InvalidParameter {
                name: "g".into(),
                value: self.g,
                reason: "the gravity torque m g l overflows with this mass and length",
            });
        }
        Ok(Pendulum { params: *self })
    }
}

impl NamedParameters for PendulumParams {
    /// [`PENDULUM_PARAMETER_NAMES`]: `mass`, `length`, `damping`, `g`.
    fn parameter_names(&self) -> Vec<String> {
        PENDULUM_PARAMETER_NAMES
            .iter()
            .map(|s| (*s).into())
            .collect()
    }

    fn parameter_values(&self) -> Vec<f64> {
        vec![self.mass, self.length, self.damping, self.g]
    }

    /// Not validated (call [`PendulumParams::validate`]).
    fn with_parameter_values(&self, values: &[f64]) -> Result<Self> {
        check_count(values, 4)?;
        Ok(Self {
            mass: values[0],
            length: values[1],
            damping: values[2],
            g: values[3],
        })
    }
}

/// The validated pendulum `m l² θ̈ = u − b θ̇ − m g l sin θ`.
///
/// State `x = [θ, θ̇]` (rad, rad/s), `θ = 0` hanging down (so `f(0) = 0`); input `u` the
/// torque at the pivot (N·m). As a [`ControlAffine<2, 1>`] system
/// `f(x) = [θ̇; −(b θ̇ + m g l sin θ) / (m l²)]`, `g(x) = [0; 1 / (m l²)]`, and
/// `g⁺(x) = [0, m l²]` in closed form.
///
/// Linear in `θ = (m l², b, m g l)` ([`PENDULUM_REGRESSION_NAMES`]): `Y_a = [θ̇, 0, 0]`,
/// `Y_b = [0, θ̇, sin θ]`. All three are identifiable from a trajectory that moves (the
/// columns `θ̇`, `∫θ̇` and `∫ sin θ` are independent unless the pendulum rests).
///
/// Built only through [`PendulumParams::validate`], so no method re-checks. Non-finite states
/// propagate as NaN through the outputs (no panic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pendulum {
    params: PendulumParams,
}

impl Default for Pendulum {
    /// The [`PendulumParams::default`] pendulum.
    fn default() -> Self {
        Self {
            params: PendulumParams::default(),
        }
    }
}

impl Pendulum {
    /// The (validated) parameters.
    #[must_use]
    pub fn params(&self) -> &PendulumParams {
        &self.params
    }

    /// The inertia about the pivot `m l²` (kg·m²), positive.
    #[must_use]
    pub fn inertia(&self) -> f64 {
        self.params.mass * self.params.length * self.params.length
    }

    /// The gravity torque amplitude `m g l` (N·m).
    #[must_use]
    pub fn gravity_torque(&self) -> f64 {
        self.params.mass * self.params.g * self.params.length
    }

    /// Total energy `½ m l² θ̇² + m g l (1 − cos θ)` (J), zero hanging at rest.
    #[must_use]
    pub fn energy(&self, x: &SVector<f64, 2>) -> f64 {
        0.5 * self.inertia() * x[1] * x[1] + self.gravity_torque() * (1.0 - x[0].cos())
    }

    /// Rate of [`energy`](Self::energy) (W) under the torque `u` (N·m): `θ̇ u − b θ̇²`.
    #[must_use]
    pub fn energy_rate(&self, x: &SVector<f64, 2>, u: f64) -> f64 {
        x[1] * u - self.params.damping * x[1] * x[1]
    }

    /// Linearisation at rest (`x = 0`, `u = 0`): `A = [[0, 1], [−g/l, −b/(m l²)]]` (1/s²,
    /// 1/s), `B = [0; 1/(m l²)]` (1/(kg·m²)).
    #[must_use]
    pub fn linearisation_at_rest(&self) -> (SMatrix<f64, 2, 2>, SMatrix<f64, 2, 1>) {
        let j = self.inertia();
        let a = SMatrix::<f64, 2, 2>::new(
            0.0,
            1.0,
            -self.gravity_torque() / j,
            -self.params.damping / j,
        );
        (a, SMatrix::<f64, 2, 1>::new(0.0, 1.0 / j))
    }
}

impl ControlAffine<2, 1> for Pendulum {
    /// `f(x) = [θ̇; −(b θ̇ + m g l sin θ) / (m l²)]`; `f(0) = 0`.
    fn f(&self, x: &SVector<f64, 2>) -> SVector<f64, 2> {
        let rhs = -self.params.damping * x[1] - self.gravity_torque() * x[0].sin();
        SVector::<f64, 2>::new(x[1], rhs / self.inertia())
    }

    /// `g(x) = [0; 1 / (m l²)]`.
    fn g(&self, _x: &SVector<f64, 2>) -> SMatrix<f64, 2, 1> {
        SMatrix::<f64, 2, 1>::new(0.0, 1.0 / self.inertia())
    }

    /// Closed form `g⁺(x) = [0, m l²]`; never fails.
    fn g_plus(&self, _x: &SVector<f64, 2>) -> Result<SMatrix<f64, 1, 2>> {
        Ok(SMatrix::<f64, 1, 2>::new(0.0, self.inertia()))
    }
}

impl LinearInParameters<2, 1, 3> for Pendulum {
    /// [`PENDULUM_REGRESSION_NAMES`]: `inertia` (`m l²`, kg·m²), `damping` (`b`,
    /// N·m·s/rad), `gravity_torque` (`m g l`, N·m).
    fn parameter_names(&self) -> [&'static str; 3] {
        PENDULUM_REGRESSION_NAMES
    }

    /// `θ = (m l², b, m g l)`.
    fn parameters(&self) -> SVector<f64, 3> {
        SVector::<f64, 3>::new(self.inertia(), self.params.damping, self.gravity_torque())
    }

    /// The pendulum of this length with `m l² = θ1`, `b = θ2`, `m g l = θ3`: `mass = θ1 / l²`,
    /// `g = θ3 l / θ1` (the dynamics depend on `θ` only, so the length is kept).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the regression parameter (`inertia` ≤ 0,
    /// `damping` < 0, `gravity_torque` < 0, or non-finite), or the realisation's validation.
    fn with_parameters(&self, theta: &SVector<f64, 3>) -> Result<Self> {
        check_signs(&[
            ("inertia".into(), theta[0], true),
            ("damping".into(), theta[1], false),
            ("gravity_torque".into(), theta[2], false),
        ])?;
        let l = self.params.length;
        PendulumParams {
            mass: theta[0] / (l * l),
            length: l,
            damping: theta[1],
            g: theta[2] * l / theta[0],
        }
        .validate()
    }

    /// `Y_a = [θ̇, 0, 0]`: `Y_a θ = m l² θ̇`.
    fn regressor_a(&self, x: &SVector<f64, 2>) -> SMatrix<f64, 1, 3> {
        SMatrix::<f64, 1, 3>::new(x[1], 0.0, 0.0)
    }

    /// `Y_b = [0, θ̇, sin θ]`: `Y_b θ = b θ̇ + m g l sin θ` (`Ṁ = 0`, no Coriolis term).
    fn regressor_b(&self, x: &SVector<f64, 2>) -> SMatrix<f64, 1, 3> {
        SMatrix::<f64, 1, 3>::new(0.0, x[1], x[0].sin())
    }

    /// Non-finite entries are replaced by this pendulum's; the inertia is floored at
    /// `margin ·` this pendulum's, damping and gravity torque at 0.
    fn project_physical(&self, theta: &mut SVector<f64, 3>, margin: f64) -> bool {
        let own = self.parameters();
        let margin = clamp_margin(margin);
        let before = *theta;
        for i in 0..3 {
            if !theta[i].is_finite() {
                theta[i] = own[i];
            }
        }
        theta[0] = theta[0].max(margin * own[0]);
        theta[1] = theta[1].max(0.0);
        theta[2] = theta[2].max(0.0);
        before != *theta
    }
}

/// The projection margin of [`LinearInParameters::project_physical`] clamped to
/// `[1e-9, 0.999]` (`1e-3` when not finite), as the manipulator does.
pub(crate) fn clamp_margin(margin: f64) -> f64 {
    if margin.is_finite() {
        margin.clamp(1e-9, 0.999)
    } else {
        1e-3
    }
}
