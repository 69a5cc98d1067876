//! The crossing pre-flight: before a learning run, whether the learning gain, the funnel's
//! rate or the start make a barrier crossing likely on the model, each finding naming the
//! setting to change.
//!
//! Three numbers, each from the controller's model, initial weights `W0` and cost:
//!
//! 1. **Step check** of the paper's gradient law: the RK4 stiffness `dt λ_max(Γ) (k_c c |Y|² +
//!    k_e λ_max(S) + leakage)` (as [`critic::Critic::check_step`]) at sampled points
//!    `eta_s` inside the initial funnel, `Y_s` under `W0`'s policy, `S` estimated by the Gram
//!    matrix of the `P` (buffer capacity) largest rows, divided by the RK4 real-axis bound
//!    2.785. At 1 or more the run stops with a step-size error; above ½ the weights move within
//!    a factor 2 of RK4's stability limit, where a kick of `|Y|` (a point near a barrier) makes
//!    them jump.
//! 2. **Rates.** The slowest decay rate of `W0`'s policy on the linearisation, `σ = −max Re
//!    λ(A − B K(x_r(t_s)))` over the sampled reference points ([`crate::basis_check`]), against
//!    the fastest relative shrink rate of the error funnel, `λ_f = max_{i,t} −d/dt ln(α_i
//!    ρ_i(t))`: with `σ < λ_f` the funnel can close faster than the loop's slowest error mode
//!    decays.
//! 3. **Start.** The linearised closed loop `ė = (A − B K(x_r(t))) e` from `e(0) = x0 −
//!    x_r(0)` (RK4, the gain held over each step) against the funnel: the largest `|e_i(t)| /
//!    (α_i ρ_i(t))` over the horizon. At 1 or more the start crosses the funnel on the
//!    linearised model before learning can help.
//!
//! These are estimates on the linearisation and on sampled points, not proofs: a warning says
//! a crossing is likely and which number to change, its absence is no guarantee.

use critic::Basis;
use dynamics::{ControlAffine, Reference};
use nalgebra::{DMatrix, DVector, SVector};
use serde::{Deserialize, Serialize};

use crate::basis_check::{linear_gain, max_real_part, preflight_samples, BasisPreflightSettings};
use crate::controller::Controller;
use crate::error::{invalid, Error, Result};
use crate::initial::Linearise;

/// A step-check ratio above this is reported ("within a factor 2 of RK4's stability limit").
pub const STEP_RATIO_WARNING: f64 = 0.5;

/// Settings of the crossing pre-flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CrossingPreflightSettings {
    /// The run's integration step (s), > 0.
    pub dt: f64,
    /// The run's horizon (s), >= 0.
    pub horizon: f64,
    /// Sampled points of the step check (each a regressor under `W0`), >= 1.
    pub samples: usize,
    /// Seed of the sampled errors.
    pub seed: u64,
    /// Step (s) of the linearised start's RK4, > 0.
    pub prediction_dt: f64,
}

impl Default for CrossingPreflightSettings {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            horizon: 100.0,
            samples: 400,
            seed: 1,
            prediction_dt: 1e-2,
        }
    }
}

/// The crossing pre-flight's findings ([`crossing_preflight`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossingPreflight {
    /// Largest RK4 stiffness of the paper's law over the samples divided by the bound 2.785
    /// (0 when the law does not move the weights by gradient: `k_c = k_e = leakage = 0`).
    pub step_ratio: f64,
    /// Slowest decay rate (1/s) of `W0`'s policy on the linearisation over the sampled
    /// reference points (negative: a growing mode).
    pub slowest_closed_loop_rate: f64,
    /// Fastest relative shrink rate (1/s) of the error funnel over the horizon (0 without a
    /// funnel).
    pub funnel_rate: f64,
    /// The 1-based error component and time (s) of the fastest shrink.
    pub funnel_rate_at: (usize, f64),
    /// Largest `|e_i(t)| / (α_i ρ_i(t))` of the linearised closed loop from `e(0)` (`None`
    /// without a funnel).
    pub predicted_funnel_ratio: Option<f64>,
    /// The 1-based component and time (s) of that largest ratio.
    pub predicted_at: Option<(usize, f64)>,
    /// One sentence per finding that makes a crossing likely, naming the setting to change
    /// (empty when none).
    pub warnings: Vec<String>,
}

/// Runs the crossing pre-flight (module docs) of `controller` from `x0`: sampled errors
/// uniform in the funnel at `t = 0` (a unit box without a funnel).
///
/// # Errors
/// [`Error::InvalidSetting`] for a non-positive or non-finite `dt` or `prediction_dt`, a
/// negative horizon or no samples; the errors of the linearisation, the critic's step check
/// and the drift at a sample; [`Error::NonFinite`] for a non-finite regressor or predicted
/// error.
pub fn crossing_preflight<S, R, B, const N: usize, const M: usize, const D: usize>(
    controller: &Controller<S, R, B, N, M, D>,
    x0: &SVector<f64, N>,
    settings: &CrossingPreflightSettings,
) -> Result<CrossingPreflight>
where
    S: ControlAffine<N, M> + Linearise<N, M>,
    R: Reference<N>,
    B: Basis<D>,
{
    for (name, v) in [
        ("crossing_preflight.dt", settings.dt),
        ("crossing_preflight.prediction_dt", settings.prediction_dt),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(name, v, "must be finite and > 0 (s)"));
        }
    }
    if !(settings.horizon.is_finite() && settings.horizon >= 0.0) {
        return Err(invalid(
            "crossing_preflight.horizon",
            settings.horizon,
            "must be finite and >= 0 (s)",
        ));
    }
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(invalid("x0", f64::NAN, "must be finite"));
    }
    let problem = controller.problem();
    let funnel = problem.cost().error_funnel();
    let error_box = funnel.map_or_else(|| SVector::<f64, N>::repeat(1.0), |f| f.bounds(0.0));
    let points = preflight_samples::<R, N, D>(
        problem.reference(),
        &error_box,
        &BasisPreflightSettings {
            samples: settings.samples,
            horizon: settings.horizon,
            seed: settings.seed,
        },
    )?;
    let critic = controller.critic();
    let basis = critic.basis();
    let w0 = controller.initial_weights();
    let r_inv = critic
        .r()
        .try_inverse()
        .ok_or_else(|| Error::InvalidSetting {
            name: "r".into(),
            field: Some(crate::Field::key("r")),
            value: f64::NAN,
            reason: "R is not invertible".into(),
        })?;
    let n = basis.len();
    let law = critic.law().settings();

    // 1. The step check at the sampled regressors.
    let mut jac = DMatrix::zeros(n, D);
    let mut y = DVector::zeros(n);
    let mut rows: Vec<(f64, DVector<f64>)> = Vec::with_capacity(points.len());
    let gamma = critic.law().gamma_lambda_max();
    let mut current_max = 0.0_f64;
    let leakage_term = settings.dt * gamma * law.leakage;
    for &(t, eta) in &points {
        let f = problem.drift_checked(&eta, t)?;
        let g = problem.input(&eta);
        let grad = basis.jacobian_tr_mul(&eta, w0, &mut jac);
        let mu = -0.5 * (r_inv * (g.transpose() * grad));
        basis.jacobian_mul(&eta, &(f + g * mu), &mut jac, &mut y);
        let y2 = y.norm_squared();
        if !y2.is_finite() {
            return Err(Error::NonFinite {
                what: "crossing pre-flight regressor".into(),
                index: 0,
                time: t,
            });
        }
        let c = if law.normalise {
            1.0 / ((1.0 + y2) * (1.0 + y2))
        } else {
            1.0
        };
        current_max = current_max.max(settings.dt * gamma * law.k_c * c * y2);
        rows.push((y2, y.clone() * c.sqrt()));
    }
    rows.sort_by(|a, b| b.0.total_cmp(&a.0));
    let p = critic.buffer().capacity().min(rows.len());
    let mut gram = DMatrix::zeros(n, n);
    for (_, r) in rows.iter().take(p) {
        gram.ger(1.0, r, r, 1.0);
    }
    let lambda_s = gram
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(0.0_f64, f64::max);
    let replay_term = settings.dt * gamma * law.k_e * lambda_s;
    let bound = critic::law::RK4_REAL_STABILITY_BOUND;
    let step_ratio = (current_max + replay_term + leakage_term) / bound;

    // 2. Rates: the slowest closed-loop mode against the funnel's shrink rate.
    let (a, b) = problem.plant().linearisation_at_origin()?;
    let gain_at = |t: f64, jac: &mut DMatrix<f64>| {
        let x_r = problem.reference().x_r(t);
        linear_gain::<B, N, M, D>(basis, w0, &r_inv, &b, &x_r, jac)
    };
    let mut slowest = f64::INFINITY;
    for &(t, _) in &points {
        let re = max_real_part(&(a - b * gain_at(t, &mut jac)), t)?;
        slowest = slowest.min(-re);
    }
    let h = settings.prediction_dt;
    let steps = (settings.horizon / h).ceil() as usize;
    let mut funnel_rate = (0.0_f64, (1, 0.0));
    if let Some(f) = funnel {
        for k in 0..steps {
            let t = k as f64 * h;
            let (b0, b1) = (f.bounds(t), f.bounds(t + h));
            for i in 0..N {
                let rate = -(b1[i].ln() - b0[i].ln()) / h;
                if rate > funnel_rate.0 {
                    funnel_rate = (rate, (i + 1, t));
                }
            }
        }
    }

    // 3. The linearised start against the funnel.
    let mut predicted: Option<(f64, (usize, f64))> = None;
    if let Some(f) = funnel {
        let mut e = x0 - problem.reference().x_r(0.0);
        let ratio_at = |e: &SVector<f64, N>, t: f64| {
            let bd = f.bounds(t);
            (0..N)
                .map(|i| (e[i].abs() / bd[i], i + 1))
                .fold((0.0_f64, 1), |m, v| if v.0 > m.0 { v } else { m })
        };
        let (r0, i0) = ratio_at(&e, 0.0);
        predicted = Some((r0, (i0, 0.0)));
        for k in 0..steps {
            let t = k as f64 * h;
            let closed = a - b * gain_at(t + 0.5 * h, &mut jac);
            let k1 = closed * e;
            let k2 = closed * (e + k1 * (0.5 * h));
            let k3 = closed * (e + k2 * (0.5 * h));
            let k4 = closed * (e + k3 * h);
            e += (k1 + 2.0 * k2 + 2.0 * k3 + k4) * (h / 6.0);
            if e.iter().any(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    what: "linearised start of the crossing pre-flight".into(),
                    index: 0,
                    time: t + h,
                });
            }
            let (r, i) = ratio_at(&e, t + h);
            if predicted.is_none_or(|(m, _)| r > m) {
                predicted = Some((r, (i, t + h)));
            }
        }
    }

    let mut warnings = Vec::new();
    if step_ratio >= 1.0 {
        warnings.push(format!(
            "the paper's law at dt = {} s reaches RK4 stiffness {:.3} > {bound:.3} at the sampled points under W0: the run will stop with a step-size error; lower controller.law.k_c (now {}) and controller.law.k_e (now {}) by a factor {:.1} or more, or the step",
            settings.dt,
            step_ratio * bound,
            law.k_c,
            law.k_e,
            step_ratio / STEP_RATIO_WARNING
        ));
    } else if step_ratio > STEP_RATIO_WARNING {
        warnings.push(format!(
            "the paper's law at dt = {} s reaches {:.0} % of RK4's stability limit at the sampled points under W0: a point near a barrier makes the weights jump and the policy cross; lower controller.law.k_c (now {}) and controller.law.k_e (now {}) by a factor {:.1}",
            settings.dt,
            100.0 * step_ratio,
            law.k_c,
            law.k_e,
            step_ratio / STEP_RATIO_WARNING
        ));
    }
    if funnel.is_some() && slowest < funnel_rate.0 {
        warnings.push(format!(
            "the error funnel shrinks at up to {:.3} 1/s (e{} at t = {:.2} s) but the initial policy's slowest closed-loop mode decays at {:.3} 1/s: the funnel can close faster than the error; lower the funnel's rate (controller.cost.rho l) below {:.3} 1/s or raise the feedback of W0 (controller.initial_weights, e.g. lqr q)",
            funnel_rate.0, funnel_rate.1 .0, funnel_rate.1 .1, slowest, slowest
        ));
    }
    if let Some((r, (i, t))) = predicted {
        if r >= 1.0 {
            warnings.push(format!(
                "the initial policy on the linearised model leaves the funnel: |e{i}| reaches {r:.2} x its bound at t = {t:.2} s; start closer to the reference (run.x0), widen the funnel (controller.cost.alpha, rho) or raise the feedback of W0 (controller.initial_weights, e.g. lqr q)"
            ));
        }
    }
    Ok(CrossingPreflight {
        step_ratio,
        slowest_closed_loop_rate: slowest,
        funnel_rate: funnel_rate.0,
        funnel_rate_at: funnel_rate.1,
        predicted_funnel_ratio: predicted.map(|p| p.0),
        predicted_at: predicted.map(|p| p.1),
        warnings,
    })
}
