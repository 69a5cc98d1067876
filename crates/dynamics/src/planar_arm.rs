//! A planar arm of `n` revolute links in a vertical plane (horizontal when `g = 0`) (SPEC §16).
//!
//! # Model
//!
//! Link `k` (1-based) has length `l_k`, mass `m_k`, its centre of mass at signed distance
//! `c_k` from joint `k` along the link, inertia `I_k` about the centre of mass, viscous
//! friction `fv_k` and Coulomb friction `fc_k` at joint `k`. Joint angles `q_k` are relative
//! (`q_k` is link `k`'s angle to link `k − 1`, `q_1` to the downward vertical), so the
//! absolute angles are `φ_k = q_1 + … + q_k` and `q = 0` hangs straight down (`f(0) = 0`).
//! With the lumped parameters
//!
//! ```text
//! a_k = I_k + m_k c_k² + l_k² Σ_{i>k} m_i        (lumped_inertia, kg·m²)
//! b_k = m_k c_k + l_k Σ_{i>k} m_i                (lumped_moment, kg·m)
//! ```
//!
//! the energies are
//!
//! ```text
//! T = ½ φ̇ᵀ M_φ(φ) φ̇,   M_φ[j][j] = a_j,   M_φ[j][k] = h_jk cos(φ_k − φ_j),   h_jk = l_min(j,k) b_max(j,k)
//! V = g Σ_k b_k (1 − cos φ_k)
//! ```
//!
//! and with `φ = L q` (`L` lower triangular of ones; forces transform by `Lᵀ`):
//!
//! ```text
//! M(q) = Lᵀ M_φ L,   C(q, q̇) = Lᵀ C_φ L,   C_φ[j][k] = −h_jk sin(φ_k − φ_j) φ̇_k  (C_φ[j][j] = 0)
//! G(q) = Lᵀ [g b_k sin φ_k]_k,   F(q̇) = [fv_k q̇_k + fc_k tanh q̇_k]_k
//! M(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) = tau
//! ```
//!
//! `C_φ` is the Christoffel factorisation of `M_φ` (so `Ṁ − 2C` is skew-symmetric); the
//! Coulomb term is smoothed by `tanh` of the rate in rad/s, as the paper's arm
//! ([`crate::Manipulator`]) does, so the plant stays smooth.
//!
//! `M_φ(φ) = Re(E* H E)` with `E = diag(e^{iφ_k})` and `H = [h_jk]` (`h_jj = a_j`): `M(q)` is
//! positive definite for every `q` exactly when `H` is. Every physical arm has it (each link
//! with `I_k + m_k c_k² > 0`), and it is the physical set of the lumped parameters
//! ([`LinearInParameters`]).
//!
//! # The paper's arm
//!
//! Two links with `g = 0` are the paper's manipulator ([`PlanarArm::to_manipulator`]):
//!
//! ```text
//! p1 = a_1 + a_2 = I_1 + m_1 c_1² + m_2 l_1² + I_2 + m_2 c_2²
//! p2 = a_2 = I_2 + m_2 c_2²
//! p3 = l_1 b_2 = m_2 l_1 c_2
//! fd_k = viscous_k,   fs_k = coulomb_k
//! ```
//!
//! # Linear in parameters
//!
//! `θ = (a_1, b_1, fv_1, fc_1, a_2, b_2, fv_2, fc_2, …)` (`4 n` entries, names
//! `links.K.lumped_inertia`, `links.K.lumped_moment`, `links.K.viscous`, `links.K.coulomb`).
//! These are the base parameters: the dynamics depend on the masses, centres and inertias
//! only through `a_k` and `b_k`, so nothing finer is identifiable. All `4 n` are identifiable
//! from an exciting trajectory when `g > 0`; when `g = 0`, `b_1` enters nowhere (its
//! regressor column is zero) and stays at its prior.

use nalgebra::{Cholesky, SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::manipulator::{Manipulator, ManipulatorParams};
use crate::named::{check_count, check_signs, NamedParameters};
use crate::parameters::LinearInParameters;
use crate::pendulum::clamp_margin;
use crate::system::ControlAffine;

/// Most links a [`PlanarArm`] has (its regression parameters have static names up to here).
pub const MAX_LINKS: usize = 8;

/// Regression parameters per link, in the order of [`LinearInParameters::parameters`].
pub const PLANAR_ARM_LINK_REGRESSION_NAMES: [&str; 4] =
    ["lumped_inertia", "lumped_moment", "viscous", "coulomb"];

/// The physical parameters of a link, in the order of a link's block in
/// [`PlanarArmParams::parameter_names`](NamedParameters::parameter_names).
pub const PLANAR_ARM_LINK_PARAMETER_NAMES: [&str; 6] =
    ["length", "mass", "com", "inertia", "viscous", "coulomb"];

macro_rules! regression_names {
    ($($k:literal),*) => {
        [$([
            concat!("links.", $k, ".lumped_inertia"),
            concat!("links.", $k, ".lumped_moment"),
            concat!("links.", $k, ".viscous"),
            concat!("links.", $k, ".coulomb"),
        ]),*]
    };
}

/// `links.K.<name>` for every link `K ≤ MAX_LINKS` and regression parameter.
const REGRESSION_NAMES: [[&str; 4]; MAX_LINKS] = regression_names!(1, 2, 3, 4, 5, 6, 7, 8);

/// One link of a [`PlanarArm`] (SI units). The friction coefficients default to 0 in files.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Link {
    /// Length `l` from this joint to the next (m), positive.
    pub length: f64,
    /// Mass `m` (kg), positive.
    pub mass: f64,
    /// Signed distance `c` from this joint to the link's centre of mass along the link (m);
    /// negative behind the joint (a counterweight).
    pub com: f64,
    /// Moment of inertia `I` about the centre of mass, normal to the plane (kg·m²),
    /// non-negative (0: a point mass).
    pub inertia: f64,
    /// Viscous friction `fv` at this joint (N·m·s/rad), non-negative.
    #[serde(default)]
    pub viscous: f64,
    /// Coulomb friction amplitude `fc` at this joint, `fc tanh(q̇)` (N·m), non-negative.
    #[serde(default)]
    pub coulomb: f64,
}

impl Link {
    /// A uniform rod of `length` (m) and `mass` (kg): `com = length / 2`,
    /// `inertia = mass · length² / 12`, no friction.
    #[must_use]
    pub fn rod(length: f64, mass: f64) -> Self {
        Self {
            length,
            mass,
            com: 0.5 * length,
            inertia: mass * length * length / 12.0,
            viscous: 0.0,
            coulomb: 0.0,
        }
    }
}

/// Physical parameters of a planar arm: gravity and the links from the base out.
///
/// `Default` gives three uniform rods of 0.5 m and 1 kg with viscous friction 0.1 N·m·s/rad
/// under `g = 9.81 m/s²`. Validate into a [`PlanarArm`] of the matching size with
/// [`validate`](Self::validate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanarArmParams {
    /// Gravitational acceleration in the arm's plane (m/s²), non-negative; 0 for a
    /// horizontal arm.
    pub g: f64,
    /// The links, base first (at least one, at most [`MAX_LINKS`]).
    pub links: Vec<Link>,
}

impl Default for PlanarArmParams {
    /// Three rods [`Link::rod`]`(0.5, 1.0)` with `viscous = 0.1`, `g = 9.81`.
    fn default() -> Self {
        let link = Link {
            viscous: 0.1,
            ..Link::rod(0.5, 1.0)
        };
        Self {
            g: 9.81,
            links: vec![link; 3],
        }
    }
}

impl PlanarArmParams {
    /// Checks the parameters and returns the validated arm of `M` links and `N = 2 M` states
    /// (checked at compile time, with `1 ≤ M ≤ MAX_LINKS`).
    ///
    /// Requirements: `links` has `M` entries; every value finite; `g ≥ 0`; per link
    /// `length, mass > 0`, `inertia, viscous, coulomb ≥ 0`, and `inertia + mass · com² > 0`
    /// (some inertia about the joint); the lumped parameters finite.
    ///
    /// # Errors
    /// - [`Error::ParameterCount`] (`links`) for another number of links;
    /// - [`Error::InvalidParameter`] naming the first offending parameter (`g`,
    ///   `links.K.mass`, …, `K` from 1) and its value;
    /// - [`Error::ArmInertiaNotPositiveDefinite`] if round-off defeats positive definiteness.
    pub fn validate<const N: usize, const M: usize>(&self) -> Result<PlanarArm<N, M>> {
        let () = PlanarArm::<N, M>::SHAPE;
        if self.links.len() != M {
            return Err(Error::ParameterCount {
                what: "links".into(),
                expected: M,
                got: self.links.len(),
            });
        }
        check_signs(&[("g".into(), self.g, false)])?;
        for (i0, link) in self.links.iter().enumerate() {
            let k = i0 + 1;
            check_signs(&[
                (format!("links.{k}.length"), link.length, true),
                (format!("links.{k}.mass"), link.mass, true),
            ])?;
            if !link.com.is_finite() {
                return Err(Error::InvalidParameter {
                    name: format!("links.{k}.com"),
                    value: link.com,
                    reason: "must be finite",
                });
            }
            check_signs(&[
                (format!("links.{k}.inertia"), link.inertia, false),
                (format!("links.{k}.viscous"), link.viscous, false),
                (format!("links.{k}.coulomb"), link.coulomb, false),
            ])?;
            let about_joint = link.inertia + link.mass * link.com * link.com;
            if !(about_joint.is_finite() && about_joint > 0.0) {
                return Err(Error::InvalidParameter {
                    name: format!("links.{k}.inertia"),
                    value: link.inertia,
                    reason: "the link needs a finite positive inertia about its joint (inertia + mass · com²)",
                });
            }
        }
        let mut lengths = [0.0; M];
        let mut base = [[0.0; 4]; M];
        let mut distal = 0.0;
        for i0 in (0..M).rev() {
            let link = &self.links[i0];
            lengths[i0] = link.length;
            let a =
                link.inertia + link.mass * link.com * link.com + link.length * link.length * distal;
            let b = link.mass * link.com + link.length * distal;
            for (name, v) in [("lumped_inertia", a), ("lumped_moment", b)] {
                if !v.is_finite() {
                    return Err(Error::InvalidParameter {
                        name: format!("links.{}.mass", i0 + 1),
                        value: link.mass,
                        reason: if name == "lumped_inertia" {
                            "the lumped inertia of the link and those beyond it overflows"
                        } else {
                            "the lumped moment of the link and those beyond it overflows"
                        },
                    });
                }
            }
            base[i0] = [a, b, link.viscous, link.coulomb];
            distal += link.mass;
        }
        PlanarArm::from_base(lengths, self.g, base)
    }
}

impl NamedParameters for PlanarArmParams {
    /// `g`, then per link `links.K.length`, `links.K.mass`, `links.K.com`,
    /// `links.K.inertia`, `links.K.viscous`, `links.K.coulomb` (`K` from 1).
    fn parameter_names(&self) -> Vec<String> {
        let mut names = vec!["g".to_string()];
        for k in 1..=self.links.len() {
            for n in PLANAR_ARM_LINK_PARAMETER_NAMES {
                names.push(format!("links.{k}.{n}"));
            }
        }
        names
    }

    fn parameter_values(&self) -> Vec<f64> {
        let mut values = vec![self.g];
        for l in &self.links {
            values.extend([l.length, l.mass, l.com, l.inertia, l.viscous, l.coulomb]);
        }
        values
    }

    /// Same number of links; not validated (call [`PlanarArmParams::validate`]).
    fn with_parameter_values(&self, values: &[f64]) -> Result<Self> {
        check_count(values, 1 + 6 * self.links.len())?;
        Ok(Self {
            g: values[0],
            links: values[1..]
                .chunks_exact(6)
                .map(|v| Link {
                    length: v[0],
                    mass: v[1],
                    com: v[2],
                    inertia: v[3],
                    viscous: v[4],
                    coulomb: v[5],
                })
                .collect(),
        })
    }
}

/// The validated planar arm of `M` links, `N = 2 M` states (module docs for the model).
///
/// State `x = [q; q̇]` (rad, rad/s), input `u = tau` the joint torques (N·m). As a
/// [`ControlAffine<N, M>`] system `f(x) = [q̇; M(q)⁻¹(−C(q, q̇) q̇ − G(q) − F(q̇))]`,
/// `g(x) = [0; M(q)⁻¹]`, and `g⁺(x) = [0, M(q)]` in closed form. It holds the link lengths,
/// `g` and the lumped parameters (all the dynamics depend on). [`LinearInParameters`] is
/// implemented for 1 to [`MAX_LINKS`] links (`P = 4 M`).
///
/// Built only through [`PlanarArmParams::validate`] or
/// [`LinearInParameters::with_parameters`], so `M(q)` is positive definite for every `q` and
/// no method re-checks. Non-finite states propagate as NaN through the outputs (no panic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarArm<const N: usize, const M: usize> {
    lengths: [f64; M],
    g: f64,
    /// Per link `[a_k, b_k, fv_k, fc_k]`.
    base: [[f64; 4]; M],
}

/// `Lᵀ v`: suffix sums, `(Lᵀ v)_i = Σ_{k ≥ i} v_k`.
fn lt_times<const M: usize>(v: &SVector<f64, M>) -> SVector<f64, M> {
    let mut out = *v;
    for i in (0..M.saturating_sub(1)).rev() {
        out[i] += out[i + 1];
    }
    out
}

/// `L v`: prefix sums, `(L v)_k = Σ_{i ≤ k} v_i`.
fn l_times<const M: usize>(v: &SVector<f64, M>) -> SVector<f64, M> {
    let mut out = *v;
    for k in 1..M {
        out[k] += out[k - 1];
    }
    out
}

/// `Lᵀ A L` for a matrix in absolute angles.
fn congruence<const M: usize>(a: &SMatrix<f64, M, M>) -> SMatrix<f64, M, M> {
    let l = SMatrix::<f64, M, M>::from_fn(|i, j| if j <= i { 1.0 } else { 0.0 });
    l.transpose() * a * l
}

impl<const N: usize, const M: usize> PlanarArm<N, M> {
    /// The compile-time shape check: `N = 2 M`, `1 ≤ M ≤ MAX_LINKS`.
    const SHAPE: () = assert!(
        N == 2 * M && M >= 1 && M <= MAX_LINKS,
        "PlanarArm<N, M> needs N = 2 M states and 1 ≤ M ≤ MAX_LINKS links"
    );

    /// The arm with these lengths, gravity and lumped parameters, after checking that `H`
    /// is positive definite.
    fn from_base(lengths: [f64; M], g: f64, base: [[f64; 4]; M]) -> Result<Self> {
        let () = Self::SHAPE;
        let arm = Self { lengths, g, base };
        let h = arm.coupling();
        // Cholesky by hand, to name the link whose pivot fails.
        let mut l = SMatrix::<f64, M, M>::zeros();
        for j in 0..M {
            let mut d = h[(j, j)];
            for k in 0..j {
                d -= l[(j, k)] * l[(j, k)];
            }
            if !(d.is_finite() && d > 0.0) {
                return Err(Error::ArmInertiaNotPositiveDefinite {
                    link: j + 1,
                    pivot: d,
                });
            }
            let d = d.sqrt();
            l[(j, j)] = d;
            for i in (j + 1)..M {
                let mut v = h[(i, j)];
                for k in 0..j {
                    v -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = v / d;
            }
        }
        Ok(arm)
    }

    /// The link lengths (m), base first.
    #[must_use]
    pub fn lengths(&self) -> &[f64; M] {
        &self.lengths
    }

    /// Gravitational acceleration `g` (m/s²) (named apart from the input matrix
    /// [`ControlAffine::g`]).
    #[must_use]
    pub fn gravity_acceleration(&self) -> f64 {
        self.g
    }

    /// Lumped inertia `a_k` of link `k0 + 1` (kg·m², module docs). Panics if `k0 ≥ M`.
    #[must_use]
    pub fn lumped_inertia(&self, k0: usize) -> f64 {
        self.base[k0][0]
    }

    /// Lumped moment `b_k` of link `k0 + 1` (kg·m, module docs). Panics if `k0 ≥ M`.
    #[must_use]
    pub fn lumped_moment(&self, k0: usize) -> f64 {
        self.base[k0][1]
    }

    /// The coupling matrix `H`, `h_jj = a_j`, `h_jk = l_min(j,k) b_max(j,k)` (kg·m²): `M(q)` is
    /// positive definite for every `q` exactly when `H` is.
    #[must_use]
    pub fn coupling(&self) -> SMatrix<f64, M, M> {
        SMatrix::<f64, M, M>::from_fn(|j, k| match j.cmp(&k) {
            std::cmp::Ordering::Equal => self.base[j][0],
            std::cmp::Ordering::Less => self.lengths[j] * self.base[k][1],
            std::cmp::Ordering::Greater => self.lengths[k] * self.base[j][1],
        })
    }

    /// Absolute link angles `φ = L q` (rad).
    fn absolute(q: &SVector<f64, M>) -> SVector<f64, M> {
        l_times(q)
    }

    /// The inertia matrix in absolute angles, `M_φ(φ)` (kg·m²).
    fn mass_matrix_abs(&self, phi: &SVector<f64, M>) -> SMatrix<f64, M, M> {
        let h = self.coupling();
        SMatrix::<f64, M, M>::from_fn(|j, k| h[(j, k)] * (phi[k] - phi[j]).cos())
    }

    /// Inertia matrix `M(q) = Lᵀ M_φ(L q) L` (kg·m²), `q` in rad.
    #[must_use]
    pub fn mass_matrix(&self, q: &SVector<f64, M>) -> SMatrix<f64, M, M> {
        congruence(&self.mass_matrix_abs(&Self::absolute(q)))
    }

    /// Its time derivative `Ṁ(q, q̇)` (kg·m²/s) in closed form:
    /// `Ṁ_φ[j][k] = −h_jk sin(φ_k − φ_j)(φ̇_k − φ̇_j)`, `Ṁ = Lᵀ Ṁ_φ L`.
    #[must_use]
    pub fn mass_matrix_rate(
        &self,
        q: &SVector<f64, M>,
        qd: &SVector<f64, M>,
    ) -> SMatrix<f64, M, M> {
        let (phi, w) = (Self::absolute(q), Self::absolute(qd));
        let h = self.coupling();
        congruence(&SMatrix::<f64, M, M>::from_fn(|j, k| {
            -h[(j, k)] * (phi[k] - phi[j]).sin() * (w[k] - w[j])
        }))
    }

    /// Centrifugal and Coriolis matrix `C(q, q̇) = Lᵀ C_φ L` (kg·m²/s), the Christoffel
    /// factorisation: `C_φ[j][k] = −h_jk sin(φ_k − φ_j) φ̇_k` off the diagonal, 0 on it.
    /// `Ṁ − 2C` is skew-symmetric.
    #[must_use]
    pub fn coriolis(&self, q: &SVector<f64, M>, qd: &SVector<f64, M>) -> SMatrix<f64, M, M> {
        let (phi, w) = (Self::absolute(q), Self::absolute(qd));
        let h = self.coupling();
        congruence(&SMatrix::<f64, M, M>::from_fn(|j, k| {
            if j == k {
                0.0
            } else {
                -h[(j, k)] * (phi[k] - phi[j]).sin() * w[k]
            }
        }))
    }

    /// Gravity torque `G(q) = ∂V/∂q = Lᵀ [g b_k sin φ_k]` (N·m).
    #[must_use]
    pub fn gravity(&self, q: &SVector<f64, M>) -> SVector<f64, M> {
        let phi = Self::absolute(q);
        lt_times(&SVector::<f64, M>::from_fn(|k, _| {
            self.g * self.base[k][1] * phi[k].sin()
        }))
    }

    /// Friction torque `F(q̇) = [fv_k q̇_k + fc_k tanh q̇_k]` (N·m), `q̇` in rad/s.
    #[must_use]
    pub fn friction(&self, qd: &SVector<f64, M>) -> SVector<f64, M> {
        SVector::<f64, M>::from_fn(|k, _| self.base[k][2] * qd[k] + self.base[k][3] * qd[k].tanh())
    }

    /// Inverse dynamics `tau = M q̈ + C q̇ + G + F` (N·m).
    #[must_use]
    pub fn inverse_dynamics(
        &self,
        q: &SVector<f64, M>,
        qd: &SVector<f64, M>,
        qdd: &SVector<f64, M>,
    ) -> SVector<f64, M> {
        self.mass_matrix(q) * qdd + self.coriolis(q, qd) * qd + self.gravity(q) + self.friction(qd)
    }

    /// Kinetic energy `½ q̇ᵀ M(q) q̇` (J).
    #[must_use]
    pub fn kinetic_energy(&self, q: &SVector<f64, M>, qd: &SVector<f64, M>) -> f64 {
        0.5 * qd.dot(&(self.mass_matrix(q) * qd))
    }

    /// Potential energy `V = g Σ b_k (1 − cos φ_k)` (J), zero hanging straight down.
    #[must_use]
    pub fn potential_energy(&self, q: &SVector<f64, M>) -> f64 {
        let phi = Self::absolute(q);
        (0..M)
            .map(|k| self.g * self.base[k][1] * (1.0 - phi[k].cos()))
            .sum()
    }

    /// Rate of `T + V` (W) under the torque `tau` (N·m): `q̇ᵀ (tau − F(q̇))` (`Ṁ − 2C` skew).
    #[must_use]
    pub fn energy_rate(&self, qd: &SVector<f64, M>, tau: &SVector<f64, M>) -> f64 {
        qd.dot(&(tau - self.friction(qd)))
    }

    /// Splits `x = [q; q̇]`.
    fn split(x: &SVector<f64, N>) -> (SVector<f64, M>, SVector<f64, M>) {
        (
            x.fixed_rows::<M>(0).into_owned(),
            x.fixed_rows::<M>(M).into_owned(),
        )
    }

    /// `M(q)⁻¹` (1/(kg·m²)); NaN where the factorisation fails (a non-finite state).
    fn mass_matrix_inverse(&self, q: &SVector<f64, M>) -> SMatrix<f64, M, M> {
        Cholesky::new(self.mass_matrix(q))
            .map_or_else(|| SMatrix::from_element(f64::NAN), |c| c.inverse())
    }

    /// The per-link regression parameters, `[a, b, fv, fc]` per link.
    fn theta(&self) -> impl Iterator<Item = f64> + '_ {
        self.base.iter().flatten().copied()
    }

    /// `Y_a` (M × 4M) in the order of [`LinearInParameters::parameters`].
    fn regressor_a_of<const P: usize>(&self, x: &SVector<f64, N>) -> SMatrix<f64, M, P> {
        let (q, qd) = Self::split(x);
        let (phi, w) = (Self::absolute(&q), Self::absolute(&qd));
        let mut y = SMatrix::<f64, M, P>::zeros();
        for k in 0..M {
            // a_k: (M_φ φ̇)_k gains φ̇_k.
            let mut col = SVector::<f64, M>::zeros();
            col[k] = w[k];
            y.set_column(4 * k, &lt_times(&col));
            // b_k: h_jk = l_j b_k for j < k, in row j and (symmetric) row k.
            let mut col = SVector::<f64, M>::zeros();
            for j in 0..k {
                let c = self.lengths[j] * (phi[k] - phi[j]).cos();
                col[j] += c * w[k];
                col[k] += c * w[j];
            }
            y.set_column(4 * k + 1, &lt_times(&col));
        }
        y
    }

    /// `Y_b` (M × 4M): `(C − Ṁ) q̇ + G + F`, with `((C_φ − Ṁ_φ) φ̇)_j =
    /// −Σ_{k≠j} h_jk sin(φ_k − φ_j) φ̇_j φ̇_k`.
    fn regressor_b_of<const P: usize>(&self, x: &SVector<f64, N>) -> SMatrix<f64, M, P> {
        let (q, qd) = Self::split(x);
        let (phi, w) = (Self::absolute(&q), Self::absolute(&qd));
        let mut y = SMatrix::<f64, M, P>::zeros();
        for k in 0..M {
            let mut col = SVector::<f64, M>::zeros();
            for j in 0..k {
                let s = self.lengths[j] * (phi[k] - phi[j]).sin() * w[j] * w[k];
                col[j] -= s;
                col[k] += s;
            }
            col[k] += self.g * phi[k].sin();
            y.set_column(4 * k + 1, &lt_times(&col));
            y[(k, 4 * k + 2)] = qd[k];
            y[(k, 4 * k + 3)] = qd[k].tanh();
        }
        y
    }

    /// The arm of these lengths and `g` with lumped parameters `theta`.
    fn with_base<const P: usize>(&self, theta: &SVector<f64, P>) -> Result<Self> {
        let mut base = [[0.0; 4]; M];
        for (k, b) in base.iter_mut().enumerate() {
            let name =
                |i: usize| format!("links.{}.{}", k + 1, PLANAR_ARM_LINK_REGRESSION_NAMES[i]);
            check_signs(&[(name(0), theta[4 * k], true)])?;
            if !theta[4 * k + 1].is_finite() {
                return Err(Error::InvalidParameter {
                    name: name(1),
                    value: theta[4 * k + 1],
                    reason: "must be finite",
                });
            }
            check_signs(&[
                (name(2), theta[4 * k + 2], false),
                (name(3), theta[4 * k + 3], false),
            ])?;
            *b = [
                theta[4 * k],
                theta[4 * k + 1],
                theta[4 * k + 2],
                theta[4 * k + 3],
            ];
        }
        Self::from_base(self.lengths, self.g, base)
    }

    /// See [`LinearInParameters::project_physical`]: non-finite entries are replaced by this
    /// arm's; `a_k ≥ margin ·` this arm's, frictions `≥ 0`; then, if the normalised coupling
    /// `D⁻¹ H D⁻¹` (`D = diag(√a_k)`, unit diagonal) has `λ_min < margin`, every coupling
    /// moment `b_2 … b_M` is scaled by the one factor that brings `λ_min` to `margin` (the
    /// off-diagonal part scales linearly with them; `b_1` is not in `H`).
    fn project<const P: usize>(&self, theta: &mut SVector<f64, P>, margin: f64) -> bool {
        let margin = clamp_margin(margin);
        let own: Vec<f64> = self.theta().collect();
        let before = *theta;
        for i in 0..P {
            if !theta[i].is_finite() {
                theta[i] = own[i];
            }
        }
        for k in 0..M {
            theta[4 * k] = theta[4 * k].max(margin * own[4 * k]);
            theta[4 * k + 2] = theta[4 * k + 2].max(0.0);
            theta[4 * k + 3] = theta[4 * k + 3].max(0.0);
        }
        let trial = Self {
            lengths: self.lengths,
            g: self.g,
            base: std::array::from_fn(|k| std::array::from_fn(|i| theta[4 * k + i])),
        };
        let h = trial.coupling();
        let d = SVector::<f64, M>::from_fn(|k, _| 1.0 / h[(k, k)].sqrt());
        let normalised = SMatrix::<f64, M, M>::from_fn(|i, j| h[(i, j)] * d[i] * d[j]);
        let lambda = nalgebra::DMatrix::from_column_slice(M, M, normalised.as_slice())
            .symmetric_eigenvalues()
            .min();
        if lambda.is_finite() && lambda < margin {
            let t = (1.0 - margin) / (1.0 - lambda) * (1.0 - 1e-12);
            for k in 1..M {
                theta[4 * k + 1] *= t;
            }
        }
        before != *theta
    }
}

impl PlanarArm<4, 2> {
    /// The paper's manipulator with the same dynamics (module docs for the map
    /// `p1 = a_1 + a_2`, `p2 = a_2`, `p3 = l_1 b_2`, `fd = viscous`, `fs = coulomb`).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`g`) when `g ≠ 0` (the paper's arm has no gravity term),
    /// and [`ManipulatorParams::validate`]'s errors (it needs `p3 = l_1 b_2 > 0`: link 2's
    /// centre of mass ahead of joint 2).
    pub fn to_manipulator(&self) -> Result<Manipulator> {
        if self.g > 0.0 {
            return Err(Error::InvalidParameter {
                name: "g".into(),
                value: self.g,
                reason: "the paper's manipulator has no gravity: it is the arm with g = 0",
            });
        }
        let [a1, _, fd1, fs1] = self.base[0];
        let [a2, b2, fd2, fs2] = self.base[1];
        ManipulatorParams {
            p1: a1 + a2,
            p2: a2,
            p3: self.lengths[0] * b2,
            fd1,
            fd2,
            fs1,
            fs2,
        }
        .validate()
    }
}

impl<const N: usize, const M: usize> ControlAffine<N, M> for PlanarArm<N, M> {
    /// `f(x) = [q̇; M(q)⁻¹(−C(q, q̇) q̇ − G(q) − F(q̇))]`; `f(0) = 0`.
    fn f(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        let (q, qd) = Self::split(x);
        let rhs = -(self.coriolis(&q, &qd) * qd) - self.gravity(&q) - self.friction(&qd);
        let qdd = Cholesky::new(self.mass_matrix(&q))
            .map_or_else(|| SVector::from_element(f64::NAN), |c| c.solve(&rhs));
        let mut out = SVector::<f64, N>::zeros();
        out.fixed_rows_mut::<M>(0).copy_from(&qd);
        out.fixed_rows_mut::<M>(M).copy_from(&qdd);
        out
    }

    /// `g(x) = [0; M(q)⁻¹]`.
    fn g(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, M> {
        let (q, _) = Self::split(x);
        let mut g = SMatrix::<f64, N, M>::zeros();
        g.fixed_view_mut::<M, M>(M, 0)
            .copy_from(&self.mass_matrix_inverse(&q));
        g
    }

    /// Closed form `g⁺(x) = [0, M(q)]`; never fails.
    fn g_plus(&self, x: &SVector<f64, N>) -> Result<SMatrix<f64, M, N>> {
        let (q, _) = Self::split(x);
        let mut gp = SMatrix::<f64, M, N>::zeros();
        gp.fixed_view_mut::<M, M>(0, M)
            .copy_from(&self.mass_matrix(&q));
        Ok(gp)
    }
}

macro_rules! linear_in_parameters {
    ($(($n:literal, $m:literal, $p:literal)),*) => {$(
        impl LinearInParameters<$n, $m, $p> for PlanarArm<$n, $m> {
            /// `links.K.lumped_inertia`, `links.K.lumped_moment`, `links.K.viscous`,
            /// `links.K.coulomb` for `K = 1 … M`.
            fn parameter_names(&self) -> [&'static str; $p] {
                std::array::from_fn(|i| REGRESSION_NAMES[i / 4][i % 4])
            }

            /// `θ = (a_1, b_1, fv_1, fc_1, a_2, …)`.
            fn parameters(&self) -> SVector<f64, $p> {
                SVector::<f64, $p>::from_iterator(self.theta())
            }

            /// The arm of these lengths and `g` with these lumped parameters.
            ///
            /// # Errors
            /// [`Error::InvalidParameter`] naming the entry (`links.K.lumped_inertia` ≤ 0,
            /// a friction < 0, non-finite), [`Error::ArmInertiaNotPositiveDefinite`] when
            /// `H` is not positive definite.
            fn with_parameters(&self, theta: &SVector<f64, $p>) -> Result<Self> {
                self.with_base(theta)
            }

            fn regressor_a(&self, x: &SVector<f64, $n>) -> SMatrix<f64, $m, $p> {
                self.regressor_a_of(x)
            }

            fn regressor_b(&self, x: &SVector<f64, $n>) -> SMatrix<f64, $m, $p> {
                self.regressor_b_of(x)
            }

            fn project_physical(&self, theta: &mut SVector<f64, $p>, margin: f64) -> bool {
                self.project(theta, margin)
            }
        }
    )*};
}

linear_in_parameters!(
    (2, 1, 4),
    (4, 2, 8),
    (6, 3, 12),
    (8, 4, 16),
    (10, 5, 20),
    (12, 6, 24),
    (14, 7, 28),
    (16, 8, 32)
);
