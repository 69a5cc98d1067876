//! The pre-flight check of SPEC \[R2\]: is the problem feasible before a run starts?
//!
//! 1. The reference stays inside its own barrier, `|x_ri(t)| < beta_i rho_ri(t)`, over the
//!    whole horizon (sampled every `dt`, the first crossing refined by bisection).
//! 2. The initial error is inside the error funnel, `|e_i(0)| < alpha_i rho_i(0)`.
//!
//! The paper-literal PP-OTCP (`rho_r = rho`, `beta = 10`) fails check 1 at `t ≈ 30.566 s`,
//! index 3: `beta rho_inf = 0.524 < 1` while `|x_r3| = |sin 2t|` reaches 1.

use nalgebra::SVector;
use ppf::{check_signal, Feasibility, Funnel};
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};

/// Grid step (s) of the reference check (the reference's time scale is 0.5 s).
pub const PREFLIGHT_DT: f64 = 1e-3;

/// Which pre-flight check failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PreflightKind {
    /// The reference leaves its barrier `|x_ri| < beta_i rho_ri(t)`.
    ReferenceBarrier,
    /// The initial error is outside the error funnel.
    InitialError,
}

/// The first failure found (1-based index).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreflightFailure {
    /// Which check.
    pub kind: PreflightKind,
    /// 1-based component (`x_ri` → `i` for the reference check, `e_i` → `i`).
    pub index: usize,
    /// Time of the crossing (s): refined to < 1e-6 s for the reference, 0 for `e(0)`.
    pub time_s: f64,
    /// `|signal_i| / bound_i` at that time (>= 1).
    pub ratio: f64,
    /// Human-readable statement.
    pub message: String,
}

/// Result of the pre-flight check; part of every run's output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preflight {
    /// Both checks pass.
    pub feasible: bool,
    /// The first failure (the initial-error check is reported first, then the reference).
    pub failure: Option<PreflightFailure>,
    /// `1 − max_t max_i |x_ri(t)| / (beta_i rho_ri(t))` over the horizon, when the reference
    /// is feasible (`None` otherwise or without a reference barrier).
    pub reference_min_margin: Option<f64>,
    /// Where the reference margin is smallest: 1-based index and time (s).
    pub reference_min_margin_at: Option<(usize, f64)>,
    /// `|e_i(0)| / (alpha_i rho_i(0))` (N numbers).
    pub initial_error_ratio: Vec<f64>,
    /// Horizon checked (s).
    pub horizon_s: f64,
}

/// Runs both checks for the reference `x_r(t)` (e.g. `|t| reference.x_r(t)`): the reference against `reference_funnel` (skipped when `None`) on
/// `[0, horizon]`, and `e(0) = x0 − x_r(0)` against `error_funnel`.
///
/// # Errors
/// [`crate::Error::InvalidSetting`] for a non-finite or negative horizon; [`crate::Error::Ppf`]
/// for a non-finite reference or faulty PPF.
pub fn preflight<const N: usize, F: Fn(f64) -> SVector<f64, N>>(
    x_r: F,
    x0: &SVector<f64, N>,
    error_funnel: &Funnel<N>,
    reference_funnel: Option<&Funnel<N>>,
    horizon: f64,
) -> Result<Preflight> {
    preflight_from(x_r, 0.0, x0, error_funnel, reference_funnel, horizon)
}

/// [`preflight`] of a run that starts at `t0` (s) from `x0`: the reference on
/// `[t0, t0 + horizon]` and `e(t0) = x0 − x_r(t0)` against the error funnel at `t0`.
///
/// # Errors
/// As [`preflight`]; [`crate::Error::InvalidSetting`] for a non-finite `t0`.
pub fn preflight_from<const N: usize, F: Fn(f64) -> SVector<f64, N>>(
    x_r: F,
    t0: f64,
    x0: &SVector<f64, N>,
    error_funnel: &Funnel<N>,
    reference_funnel: Option<&Funnel<N>>,
    horizon: f64,
) -> Result<Preflight> {
    if !(horizon.is_finite() && horizon >= 0.0) {
        return Err(invalid("horizon", horizon, "must be finite and >= 0 (s)"));
    }
    if !t0.is_finite() {
        return Err(invalid("t0", t0, "must be finite (s)"));
    }
    let e0 = x0 - x_r(t0);
    let ratios = error_funnel.ratios(&e0, t0);
    let mut failure = None;
    if let Some((i0, &ratio)) = ratios
        .iter()
        .enumerate()
        .find(|(_, r)| !r.is_finite() || **r >= 1.0)
    {
        failure = Some(PreflightFailure {
            kind: PreflightKind::InitialError,
            index: i0 + 1,
            time_s: t0,
            ratio,
            message: format!(
                "initial error outside the funnel: |e{}({t0})| = {} >= alpha rho({t0}) = {}",
                i0 + 1,
                e0[i0].abs(),
                error_funnel.bound(i0, t0)
            ),
        });
    }
    let mut reference_min_margin = None;
    let mut reference_min_margin_at = None;
    if let Some(rf) = reference_funnel {
        match check_signal(rf, &x_r, t0, t0 + horizon, PREFLIGHT_DT)? {
            Feasibility::Feasible {
                min_margin,
                index,
                time,
            } => {
                reference_min_margin = Some(min_margin);
                reference_min_margin_at = Some((index, time));
            }
            Feasibility::Infeasible { index, time, ratio } => {
                if failure.is_none() {
                    let i0 = index.saturating_sub(1);
                    failure = Some(PreflightFailure {
                        kind: PreflightKind::ReferenceBarrier,
                        index,
                        time_s: time,
                        ratio,
                        message: format!(
                            "the reference leaves its barrier at t = {time:.6} s: \
                             |xr{index}| reaches beta rho_r(t) = {:.6} (the cost is undefined \
                             from then on, whatever the controller does)",
                            rf.bound(i0, time)
                        ),
                    });
                }
            }
        }
    }
    Ok(Preflight {
        feasible: failure.is_none(),
        failure,
        reference_min_margin,
        reference_min_margin_at,
        initial_error_ratio: ratios.iter().copied().collect(),
        horizon_s: horizon,
    })
}
