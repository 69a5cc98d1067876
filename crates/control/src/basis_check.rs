//! The basis pre-flight (SPEC §12): before a learning run, what the basis and the initial
//! weights can and cannot do on this problem.
//!
//! From `S` sample points `eta_s = [e_s; x_r(t_s)]`, `t_s` spread over the horizon and `e_s`
//! seeded uniform inside a box the caller gives (the initial funnel):
//!
//! 1. **Identifiability.** The Bellman regressors under the initial policy
//!    `mu0 = −½ R⁻¹ Gᵀ ∇Phiᵀ W0`, `Y_s = ∇Phi(eta_s) (F(eta_s) + G(eta_s) mu0)`, stacked into
//!    an `S × N` matrix; its numerical rank (tolerance `max(S, N) · eps · σ_max`, SPEC §4) is
//!    the number of weight directions any buffer of such points can determine, and its null
//!    space (named by features, reduced row-echelon form) the directions it cannot: weights
//!    along them change no Bellman residual. Exact relations of the reference (for the
//!    paper's `x_r2² + x_r4² = 1`, `4x_r1² + x_r3² = 1`) make the paper's basis lose six.
//! 2. **Representability.** The relative least-squares residual
//!    `|Phi W − v| / |v|` of the LQR value `v_s = e_sᵀ P e_s` projected on the basis over the
//!    same samples (`P`: the design of an LQR start, [`crate::initial::lqr_design`]; for
//!    other starts the LQR of the running cost's quadratic approximation at `t = 0`). A basis
//!    that cannot hold the linearised value cannot hold the value near the reference either.
//! 3. **Admissibility** of `W0`'s policy on the linearisation: with `(A, B)` the plant's
//!    linearisation at the origin and `K(x_r) = −∂mu0/∂e` at `e = 0` (`G = [B; 0]`), every
//!    `A − B K(x_r(t_s))` must be Hurwitz. This is a frozen-reference test: necessary for a
//!    stabilising start near the reference, not a proof for the time-varying loop. `W0 = 0`
//!    fails it (`K = 0`, `A` has eigenvalues at 0).

use critic::Basis;
use dynamics::{ControlAffine, Reference};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use rand_chacha::rand_core::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::controller::Controller;
use crate::error::{Error, Result};
use crate::initial::{lqr_design, lqr_value, Linearise};
use crate::problem::stack;

/// A relative LQR-value residual above this is reported as a warning ("not representable").
pub const REPRESENTABILITY_TOLERANCE: f64 = 1e-6;

/// Finite-difference step (units of `e`) of the policy gain `K(x_r)`; exact for bases
/// quadratic in `e` (the gradient is then linear in `e`).
pub const GAIN_STEP: f64 = 1e-6;

/// Settings of the basis pre-flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BasisPreflightSettings {
    /// Number of sample points `S` (each gives one regressor row).
    pub samples: usize,
    /// Sampled times are `t_s` uniform on `[0, horizon]` (s).
    pub horizon: f64,
    /// Seed of the sampled errors.
    pub seed: u64,
}

impl Default for BasisPreflightSettings {
    fn default() -> Self {
        Self {
            samples: 400,
            horizon: 100.0,
            seed: 1,
        }
    }
}

/// The basis pre-flight's findings (`metrics.json` key `basis_preflight`, SPEC §12).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BasisPreflight {
    /// Number of sample points.
    pub samples: usize,
    /// Numerical rank of the stacked regressors under the initial policy.
    pub rank: usize,
    /// The rank the method requires: the number of features N.
    pub required_rank: usize,
    /// The null directions, each as a combination of named features (reduced row-echelon
    /// form, so that each direction names few terms).
    pub null_space: Vec<String>,
    /// `|Phi W − v| / |v|` of the LQR value's least-squares projection over the samples.
    pub lqr_value_residual: f64,
    /// Whether `W0`'s policy is stabilising on the linearisation at every sampled reference
    /// point.
    pub admissible: bool,
    /// Largest real part of the eigenvalues of `A − B K(x_r)` over the samples (1/s).
    pub max_closed_loop_real_part: f64,
    /// One sentence per finding that limits learning (empty when none).
    pub warnings: Vec<String>,
    /// Whether the learning gain, the funnel's rate or the start make a crossing likely
    /// ([`crate::crossing_preflight`], which needs the run's `x0` and step; its warnings are
    /// also in `warnings`); `None` when not computed.
    #[serde(default)]
    pub crossing: Option<crate::crossing::CrossingPreflight>,
}

/// The pre-flight's sample points `(t_s, eta_s)`: `t_s = horizon · s / (S − 1)`, `e_s`
/// uniform in `[−error_box_i, error_box_i]` from a ChaCha8 stream seeded by `settings.seed`.
/// Deterministic.
///
/// # Errors
/// [`Error::InvalidSetting`] for fewer than one sample, a non-finite or negative horizon or
/// error box.
pub fn preflight_samples<R: Reference<N>, const N: usize, const D: usize>(
    reference: &R,
    error_box: &SVector<f64, N>,
    settings: &BasisPreflightSettings,
) -> Result<Vec<(f64, SVector<f64, D>)>> {
    let invalid = |name: &'static str, value: f64, reason: &str| Error::InvalidSetting {
        name: name.into(),
        field: Some(crate::Field::key(name)),
        value,
        reason: reason.into(),
    };
    if settings.samples == 0 {
        return Err(invalid("basis_preflight.samples", 0.0, "must be >= 1"));
    }
    if !(settings.horizon.is_finite() && settings.horizon >= 0.0) {
        return Err(invalid(
            "basis_preflight.horizon",
            settings.horizon,
            "must be finite and >= 0 (s)",
        ));
    }
    if let Some(b) = error_box.iter().find(|b| !(b.is_finite() && **b >= 0.0)) {
        return Err(invalid(
            "basis_preflight.error_box",
            *b,
            "must be finite and >= 0",
        ));
    }
    crate::problem::check_eta_dim::<N, D>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let mut uniform = || {
        // 53 random bits in [0, 1), mapped to [-1, 1).
        let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        2.0 * u - 1.0
    };
    Ok((0..settings.samples)
        .map(|s| {
            let t = if settings.samples > 1 {
                settings.horizon * s as f64 / (settings.samples - 1) as f64
            } else {
                0.0
            };
            let e = SVector::<f64, N>::from_fn(|i, _| error_box[i] * uniform());
            (t, stack::<N, D>(&e, &reference.x_r(t)))
        })
        .collect())
}

/// Runs the basis pre-flight of `controller` (its basis, initial weights, plant model,
/// reference and cost) with `e_s` uniform in `[−error_box_i, error_box_i]`.
///
/// # Errors
/// [`Error::InvalidSetting`] for fewer than one sample, a non-finite or negative horizon or
/// error box; [`Error::Dynamics`] when the feedforward is undefined at a sample; the critic's
/// errors of the rank and least-squares computations; [`Error::NonFinite`] for a non-finite
/// regressor.
pub fn basis_preflight<S, R, B, const N: usize, const M: usize, const D: usize>(
    controller: &Controller<S, R, B, N, M, D>,
    error_box: &SVector<f64, N>,
    settings: &BasisPreflightSettings,
) -> Result<BasisPreflight>
where
    S: ControlAffine<N, M> + Linearise<N, M>,
    R: Reference<N>,
    B: Basis<D>,
{
    let problem = controller.problem();
    let points = preflight_samples::<R, N, D>(problem.reference(), error_box, settings)?;
    let basis = controller.critic().basis();
    let w0 = controller.initial_weights();
    let r_inv = controller
        .critic()
        .r()
        .try_inverse()
        .ok_or_else(|| Error::InvalidSetting {
            name: "r".into(),
            field: Some(crate::Field::key("r")),
            value: f64::NAN,
            reason: "R is not invertible".into(),
        })?;
    let n = basis.len();
    let names: Vec<String> = (0..n).map(|i| basis.name(i)).collect();

    let mut jac = DMatrix::zeros(n, D);
    let mut y = DVector::zeros(n);
    let mut rows = DMatrix::zeros(settings.samples, n);
    let mut etas = Vec::with_capacity(settings.samples);
    let mut times = Vec::with_capacity(settings.samples);
    for (s, &(t, eta)) in points.iter().enumerate() {
        let f = problem.drift_checked(&eta, t)?;
        let g = problem.input(&eta);
        let grad = basis.jacobian_tr_mul(&eta, w0, &mut jac);
        let mu = -0.5 * (r_inv * (g.transpose() * grad));
        basis.jacobian_mul(&eta, &(f + g * mu), &mut jac, &mut y);
        if let Some(i0) = y.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "basis pre-flight regressor".into(),
                index: i0 + 1,
                time: t,
            });
        }
        rows.row_mut(s).copy_from(&y.transpose());
        etas.push(eta);
        times.push(t);
    }
    let diag = critic::regressor_diagnostics(&rows, &names)?;

    // Representability of the LQR value.
    let valid = controller.settings().validate::<N, M>()?;
    let (a, b) = problem.plant().linearisation_at_origin()?;
    let p = match lqr_design(problem.plant(), &valid)? {
        Some((_, p)) => p,
        None => lqr_value(
            &a,
            &b,
            &valid.cost().quadratic_approximation(0.0),
            valid.r(),
        )?,
    };
    let pd = DMatrix::from_column_slice(N, N, p.as_slice());
    let proj = critic::projection::project_quadratic_detailed(basis, &pd, &etas)?;
    let residual = if proj.value_rms > 0.0 {
        proj.residual_rms / proj.value_rms
    } else {
        0.0
    };

    // Admissibility on the linearisation: K(x_r) by central differences of mu0 in e.
    let mut worst = (f64::NEG_INFINITY, 0.0);
    for (eta, &t) in etas.iter().zip(&times) {
        let x_r: SVector<f64, N> = eta.fixed_rows::<N>(N).into_owned();
        let k = linear_gain::<B, N, M, D>(basis, w0, &r_inv, &b, &x_r, &mut jac);
        let re = max_real_part(&(a - b * k), t)?;
        if re > worst.0 {
            worst = (re, t);
        }
    }
    let admissible = worst.0 < 0.0;

    let mut warnings = Vec::new();
    if diag.rank_b < n {
        warnings.push(format!(
            "identifiable rank {} of {n}: the regressors under the initial policy leave {} weight direction(s) that no buffer of such points can determine ({})",
            diag.rank_b,
            n - diag.rank_b,
            diag.null_space_sparse
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join("; ")
        ));
    }
    if residual > REPRESENTABILITY_TOLERANCE {
        warnings.push(format!(
            "the LQR value e^T P e is not in the span of the basis: relative least-squares residual {residual:.3e} over the samples"
        ));
    }
    if !admissible {
        warnings.push(format!(
            "the initial policy is not stabilising on the linearisation: A - B K(x_r) has an eigenvalue with real part {:.3e} 1/s at the reference point of t = {:.3} s",
            worst.0, worst.1
        ));
    }
    Ok(BasisPreflight {
        samples: settings.samples,
        rank: diag.rank_b,
        required_rank: n,
        null_space: diag
            .null_space_sparse
            .iter()
            .map(ToString::to_string)
            .collect(),
        lqr_value_residual: residual,
        admissible,
        max_closed_loop_real_part: worst.0,
        warnings,
        crossing: None,
    })
}

/// The gain `K(x_r) = −∂mu/∂e` at `e = 0` of the policy of `w` on the linearisation
/// (`G = [B; 0]`, `mu = −½ R⁻¹ Gᵀ ∇Phiᵀ w`), by central differences of step [`GAIN_STEP`] at
/// `eta = [0; x_r]`; exact for bases quadratic in `e`.
pub(crate) fn linear_gain<B: Basis<D>, const N: usize, const M: usize, const D: usize>(
    basis: &B,
    w: &DVector<f64>,
    r_inv: &SMatrix<f64, M, M>,
    b: &SMatrix<f64, N, M>,
    x_r: &SVector<f64, N>,
    jac: &mut DMatrix<f64>,
) -> SMatrix<f64, M, N> {
    let mut g_lin = SMatrix::<f64, D, M>::zeros();
    g_lin.fixed_view_mut::<N, M>(0, 0).copy_from(b);
    let mut k = SMatrix::<f64, M, N>::zeros();
    for j in 0..N {
        let mut plus = SVector::<f64, D>::zeros();
        plus.fixed_rows_mut::<N>(N).copy_from(x_r);
        let mut minus = plus;
        plus[j] = GAIN_STEP;
        minus[j] = -GAIN_STEP;
        let mut mu = |at: &SVector<f64, D>| {
            -0.5 * (r_inv * (g_lin.transpose() * basis.jacobian_tr_mul(at, w, jac)))
        };
        let d = (mu(&plus) - mu(&minus)) / (2.0 * GAIN_STEP);
        k.set_column(j, &(-d));
    }
    k
}

/// The largest real part of the eigenvalues of `closed` (the closed loop of the initial policy
/// at the reference point of time `t`, s).
///
/// # Errors
/// [`Error::NonFinite`] (naming `t`) when it is not finite.
pub(crate) fn max_real_part<const N: usize>(closed: &SMatrix<f64, N, N>, t: f64) -> Result<f64> {
    let re = DMatrix::from_column_slice(N, N, closed.as_slice())
        .complex_eigenvalues()
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max);
    if re.is_finite() {
        Ok(re)
    } else {
        Err(Error::NonFinite {
            what: "closed-loop eigenvalue of the initial policy".into(),
            index: 0,
            time: t,
        })
    }
}
