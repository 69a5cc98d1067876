//! The metrics of SPEC §7 (`metrics.json`), with exactly its definitions.
//!
//! A *sample* is the initial point and every step's end point (not only trace rows): maxima,
//! settling, RMS and integrals (trapezoid rule) use every sample. With `T` the last sample's
//! time and `W(T)` its weights:
//!
//! - `convergence_time_s`: first sample time `t` after which `|W(s) − W(T)| < 0.01 |W(T) − W(0)|`
//!   for every later sample `s` (itself included); `null` if the threshold is 0 (no change)
//!   or the loop does not learn. `convergence_time_paper_s`: the same with `0.01 |W(T)|`.
//! - `wdot_norm_last_1s`: mean of `|Ẇ|` over the samples with `t >= T − 1` (`Ẇ` at each step's
//!   start point, after the recorder's offer, and at `T`).
//! - `max_funnel_ratio[i]`: `max |e_i| / (alpha_i rho_i(t))` (metrics funnel);
//!   `max_funnel_ratio_after_10s` over `t >= 10` (`null` if the run ended before 10 s);
//!   `first_violation_time_s`: first sample with some ratio `>= 1`, or the RK4 stage where a
//!   learner crossed the error barrier (that stage counts in `max_funnel_ratio` too).
//! - `settling_time_s[thr]`: first sample time after which `|e| < thr` for every later
//!   sample (`|e|` the Euclidean norm of the full error); `null` if the last sample is not below.
//! - `rms_error_last_20s`: `sqrt(mean |e|²)` over the samples with `t >= T − 20`.
//! - `control_energy = ∫ uᵀu dt`, `feedback_energy = ∫ μᵀμ dt` (`μ = u − ν`), `cost_integral = ∫ Theta dt` (`null` once Theta is undefined).

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::outcome::Status;

/// Thresholds of `settling_time_s`.
pub const SETTLING_THRESHOLDS: [f64; 2] = [1e-2, 1e-3];

/// Slack (s) on the window boundaries `T − 1`, `T − 20`, `10` (sample times are `k · dt`).
const WINDOW_SLACK: f64 = 1e-9;

/// The windows and thresholds of the metrics (SPEC §7). The defaults are the paper's suites'
/// values; the `metrics.json` key names (`max_funnel_ratio_after_10s`, `rms_error_last_20s`)
/// are a file contract and keep their names whatever the windows are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricsSettings {
    /// `max_funnel_ratio_after_10s` is taken over `t >=` this (s). Default 10.
    pub funnel_ratio_after: f64,
    /// `rms_error_last_20s` is taken over the last this many seconds. Default 20.
    pub rms_window: f64,
    /// `converged` needs `convergence_time_s <` this fraction of the horizon. Default 0.8.
    pub converged_horizon_fraction: f64,
    /// `converged` needs `wdot_norm_last_1s <` this. Default 1e-4.
    pub converged_wdot: f64,
    /// `converged` needs `hjb_residual_rms <` this. Default 1e-3.
    pub converged_hjb: f64,
}

impl Default for MetricsSettings {
    fn default() -> Self {
        Self {
            funnel_ratio_after: 10.0,
            rms_window: 20.0,
            converged_horizon_fraction: 0.8,
            converged_wdot: 1e-4,
            converged_hjb: 1e-3,
        }
    }
}

impl MetricsSettings {
    /// Checks every value finite, the windows `>= 0` and the thresholds `> 0`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] naming the field (`metrics.<field>`).
    pub fn validate(&self) -> crate::Result<()> {
        for (name, v, positive) in [
            ("metrics.funnel_ratio_after", self.funnel_ratio_after, false),
            ("metrics.rms_window", self.rms_window, false),
            (
                "metrics.converged_horizon_fraction",
                self.converged_horizon_fraction,
                true,
            ),
            ("metrics.converged_wdot", self.converged_wdot, true),
            ("metrics.converged_hjb", self.converged_hjb, true),
        ] {
            let ok = v.is_finite() && if positive { v > 0.0 } else { v >= 0.0 };
            if !ok {
                return Err(crate::error::invalid(
                    name,
                    v,
                    if positive {
                        "must be finite and > 0"
                    } else {
                        "must be finite and >= 0 (s)"
                    },
                ));
            }
        }
        Ok(())
    }
}

/// `settling_time_s` = `{"1e-2": t | null, "1e-3": t | null}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct SettlingTimes {
    /// Threshold `|e| < 1e-2`.
    #[serde(rename = "1e-2")]
    #[serde(deserialize_with = "Option::deserialize")]
    pub below_1e_2: Option<f64>,
    /// Threshold `|e| < 1e-3`.
    #[serde(rename = "1e-3")]
    #[serde(deserialize_with = "Option::deserialize")]
    pub below_1e_3: Option<f64>,
}

/// `failure.kind` of `metrics.json`: what ended the run early. Serialised as the strings of
/// [`FailureKind::as_str`]; an unknown string is refused on reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// `error_barrier`: a tracking error reached its funnel (crossed, or at the start).
    ErrorBarrier,
    /// `reference_barrier`: the reference reached its barrier (crossed, or at the start).
    ReferenceBarrier,
    /// `diverged`: a state, weight or input became non-finite or too large.
    Diverged,
    /// `step_too_large`: the critic law is too stiff for the step.
    StepTooLarge,
    /// `control_undefined`: the control law is undefined (outside its own funnel).
    ControlUndefined,
}

impl FailureKind {
    /// Every kind, in the order of the enum.
    pub const ALL: [FailureKind; 5] = [
        FailureKind::ErrorBarrier,
        FailureKind::ReferenceBarrier,
        FailureKind::Diverged,
        FailureKind::StepTooLarge,
        FailureKind::ControlUndefined,
    ];

    /// The string written to `metrics.json` (its serde form).
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            FailureKind::ErrorBarrier => "error_barrier",
            FailureKind::ReferenceBarrier => "reference_barrier",
            FailureKind::Diverged => "diverged",
            FailureKind::StepTooLarge => "step_too_large",
            FailureKind::ControlUndefined => "control_undefined",
        }
    }
}

/// `integrator` of `metrics.json`: the integration scheme ([`crate::simulate`] has one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// `rk4`: fixed-step classical Runge–Kutta of order 4 on `[x; W]` (SPEC §5).
    Rk4,
}

impl Integrator {
    /// Every integrator.
    pub const ALL: [Integrator; 1] = [Integrator::Rk4];

    /// The string written to `metrics.json` (its serde form).
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Integrator::Rk4 => "rk4",
        }
    }
}

/// `recorder` of `metrics.json`: the buffer's recording rule by kind, without its parameters
/// (those are in the run's `config`). Not [`critic::RecorderKind`], whose serde form carries
/// the parameters (`{"sv_max": {"eps_new": 0.1}}`); `From<&critic::RecorderKind>` maps one to
/// the other. Serialised as the strings of [`Recorder::as_str`]; an unknown string is refused
/// on reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Recorder {
    /// `svmax`: [`critic::RecorderKind::SvMax`].
    #[serde(rename = "svmax")]
    SvMax,
    /// `svmax-rank`: [`critic::RecorderKind::SvMaxRank`].
    #[serde(rename = "svmax-rank")]
    SvMaxRank,
    /// `schedule`: [`critic::RecorderKind::Schedule`].
    #[serde(rename = "schedule")]
    Schedule,
}

impl Recorder {
    /// Every recorder, in the order of the enum.
    pub const ALL: [Recorder; 3] = [Recorder::SvMax, Recorder::SvMaxRank, Recorder::Schedule];

    /// The string written to `metrics.json` (its serde form).
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Recorder::SvMax => "svmax",
            Recorder::SvMaxRank => "svmax-rank",
            Recorder::Schedule => "schedule",
        }
    }
}

impl From<&critic::RecorderKind> for Recorder {
    fn from(r: &critic::RecorderKind) -> Self {
        match r {
            critic::RecorderKind::SvMax { .. } => Recorder::SvMax,
            critic::RecorderKind::SvMaxRank { .. } => Recorder::SvMaxRank,
            critic::RecorderKind::Schedule { .. } => Recorder::Schedule,
        }
    }
}

macro_rules! display_as_str {
    ($($t:ty),*) => {$(
        impl fmt::Display for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }
    )*};
}
display_as_str!(FailureKind, Integrator, Recorder);

/// `failure` of `metrics.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// `error_barrier`, `reference_barrier`, `diverged`, `step_too_large`, `control_undefined`.
    pub kind: FailureKind,
    /// Time (s).
    pub time_s: f64,
    /// 1-based component (`e_i` → `i` for `error_barrier`, `x_ri` → `i` for
    /// `reference_barrier`, `W_i` / `x_i` for `diverged`); `null` where none applies.
    #[serde(deserialize_with = "Option::deserialize")]
    pub index: Option<usize>,
    /// Offending value (`null` if not finite).
    #[serde(deserialize_with = "Option::deserialize")]
    pub value: Option<f64>,
    /// The bound it reached (`null` where none applies).
    #[serde(deserialize_with = "Option::deserialize")]
    pub bound: Option<f64>,
    /// Human-readable statement.
    pub message: String,
}

/// `buffer` of `metrics.json` (final diagnostics, plus two over the run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BufferMetrics {
    /// Capacity `P`.
    pub size: usize,
    /// Stored points at the end.
    pub stored: usize,
    /// Numerical rank of `B` at the end.
    pub rank_b: usize,
    /// Numerical rank of `B Bᵀ` at the end (as the critic defines it).
    pub rank_bbt: usize,
    /// Rank the method requires (Assumption 3: the number of features).
    pub required_rank: usize,
    /// `σ_min(B)` at the end.
    pub sigma_min: f64,
    /// `σ_max(B)` at the end.
    pub sigma_max: f64,
    /// The rank tolerance used (`max(P, N) · eps · σ_max` unless set).
    pub rank_tolerance: f64,
    /// Dimension of the numerical null space at the end.
    pub null_space_dim: usize,
    /// Swaps made by the recorder.
    pub swaps: usize,
    /// First trace time at which `rank_bbt >= required_rank`, if ever.
    #[serde(deserialize_with = "Option::deserialize")]
    pub full_rank_time_s: Option<f64>,
    /// Largest `rank_bbt` seen at the trace instants.
    pub max_rank_bbt: usize,
}

/// The final-policy check of a learning run (SPEC §12, `metrics.json` key
/// `final_policy_check`): the run's final weights applied as a fixed policy (no learning) from
/// the same `x0` over the same horizon. A fixed policy does not stop at a funnel violation, so
/// `status` is `completed` unless the loop diverged or became undefined.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinalPolicyCheck {
    /// `status` of the fixed-policy run (as [`Metrics::status`]).
    pub status: Status,
    /// First sample with a funnel ratio `>= 1`, or `None`.
    #[serde(deserialize_with = "Option::deserialize")]
    pub first_violation_time_s: Option<f64>,
    /// `max_t |e_i| / (alpha_i rho_i(t))` per component.
    pub max_funnel_ratio: Vec<f64>,
    /// `∫ Θ dt` of the ranking cost (`None` past a barrier, as for every run).
    #[serde(deserialize_with = "Option::deserialize")]
    pub comparison_cost_integral: Option<f64>,
}

impl FinalPolicyCheck {
    /// The check's keys from the metrics of the fixed-policy run.
    #[must_use]
    pub fn of(m: &Metrics) -> Self {
        Self {
            status: m.status,
            first_violation_time_s: m.first_violation_time_s,
            max_funnel_ratio: m.max_funnel_ratio.clone(),
            comparison_cost_integral: m.comparison_cost_integral,
        }
    }

    /// Whether the fixed policy kept the funnel over the whole horizon: completed, no
    /// violation.
    #[must_use]
    pub fn keeps_funnel(&self) -> bool {
        self.status.is_completed()
            && self.first_violation_time_s.is_none()
            && self.max_funnel_ratio.iter().all(|r| *r < 1.0)
    }
}

/// The metrics of one run; field names are the `metrics.json` keys (the xtask adds `suite`,
/// `config`, `deviations`, `preflight`, `wall_time_s`).
///
/// Reading it back requires every key, also those whose value may be `null` (as in every
/// struct of this module): `first_violation_time_s: null` means "no violation", an absent key
/// "not measured", and the two must not be confused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// `completed`, `diverged`, `barrier_crossed`, `infeasible`, `step_too_large`,
    /// `control_undefined`.
    pub status: Status,
    /// What ended the run early.
    #[serde(deserialize_with = "Option::deserialize")]
    pub failure: Option<Failure>,
    /// Time (s) the run ended (the horizon when completed, the failure time otherwise).
    pub t_end_s: f64,
    /// Steps taken.
    pub steps: u64,
    /// Step (s).
    pub dt: f64,
    /// `rk4`.
    pub integrator: Integrator,
    /// `frozen` / `reevaluated` (the serde form of [`critic::Replay`]), `null` without a
    /// buffer.
    #[serde(deserialize_with = "Option::deserialize")]
    pub replay: Option<critic::Replay>,
    /// `svmax` / `svmax-rank` / `schedule`, `null` without a buffer.
    #[serde(deserialize_with = "Option::deserialize")]
    pub recorder: Option<Recorder>,
    /// `W(T)`.
    pub final_weights: Vec<f64>,
    /// `W(0)`.
    pub initial_weights: Vec<f64>,
    /// `|W(T) − W(0)|`.
    pub weight_change_norm: f64,
    /// See the module docs.
    #[serde(deserialize_with = "Option::deserialize")]
    pub convergence_time_s: Option<f64>,
    /// See the module docs.
    #[serde(deserialize_with = "Option::deserialize")]
    pub convergence_time_paper_s: Option<f64>,
    /// See the module docs.
    #[serde(deserialize_with = "Option::deserialize")]
    pub wdot_norm_last_1s: Option<f64>,
    /// RMS of `Theta_l + Wᵀ Y_l` over the stored points with the final `W`.
    #[serde(deserialize_with = "Option::deserialize")]
    pub hjb_residual_rms: Option<f64>,
    /// Completed, `convergence_time_s < 0.8 T`, `wdot_norm_last_1s < 1e-4`,
    /// `hjb_residual_rms < 1e-3` (the defaults of [`MetricsSettings`]).
    pub converged: bool,
    /// `max_t |e_i| / (alpha_i rho_i(t))`, N numbers (metrics funnel).
    pub max_funnel_ratio: Vec<f64>,
    /// The same over `t >= 10 s`.
    #[serde(deserialize_with = "Option::deserialize")]
    pub max_funnel_ratio_after_10s: Option<Vec<f64>>,
    /// First sample with a ratio `>= 1`.
    #[serde(deserialize_with = "Option::deserialize")]
    pub first_violation_time_s: Option<f64>,
    /// See the module docs.
    pub settling_time_s: SettlingTimes,
    /// See the module docs.
    pub rms_error_last_20s: f64,
    /// `∫ uᵀu dt`.
    pub control_energy: f64,
    /// `∫ μᵀμ dt`, `μ = u − ν`: the feedback effort beyond the feedforward `ν` (which dominates
    /// `control_energy` for every controller of the reproduction).
    pub feedback_energy: f64,
    /// `∫ Theta dt` of the loop's own running cost; `null` when undefined somewhere.
    #[serde(deserialize_with = "Option::deserialize")]
    pub cost_integral: Option<f64>,
    /// `∫ Θ_cmp dt` of the settings' comparison cost (the PP cost of the `pp` suite in the
    /// reproduction), trapezoid on every step; `null` when no comparison cost is set or it is
    /// undefined somewhere on the run (a barrier crossed).
    #[serde(deserialize_with = "Option::deserialize")]
    pub comparison_cost_integral: Option<f64>,
    /// Time (s) during which some input was clipped by [`crate::SimSettings::input_limit`]:
    /// the trapezoid of the indicator "some `|u_i| > limit_i`" over the step end points (so
    /// within half a step per switch). Absent from `metrics.json` without a limit (not
    /// measured), 0 with a limit that never acts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saturated_time_s: Option<f64>,
    /// Buffer diagnostics, `null` without a buffer.
    #[serde(deserialize_with = "Option::deserialize")]
    pub buffer: Option<BufferMetrics>,
}

/// Weight and tracking metrics computed from the samples ([`MetricsRecorder::finish`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SampleMetrics {
    /// Last sample time `T` (s).
    pub t_end: f64,
    /// `W(0)`.
    pub initial_weights: Vec<f64>,
    /// `W(T)`.
    pub final_weights: Vec<f64>,
    /// `|W(T) − W(0)|`.
    pub weight_change_norm: f64,
    /// See the module docs.
    pub convergence_time: Option<f64>,
    /// See the module docs.
    pub convergence_time_paper: Option<f64>,
    /// See the module docs.
    pub wdot_norm_last_1s: Option<f64>,
    /// See the module docs.
    pub max_funnel_ratio: Vec<f64>,
    /// See the module docs.
    pub max_funnel_ratio_after_10s: Option<Vec<f64>>,
    /// See the module docs.
    pub first_violation_time: Option<f64>,
    /// See the module docs.
    pub settling: SettlingTimes,
    /// See the module docs.
    pub rms_error_last_20s: f64,
    /// See the module docs.
    pub control_energy: f64,
    /// `∫ μᵀμ dt` (trapezoid over the samples given to [`MetricsRecorder::push_feedback`]).
    pub feedback_energy: f64,
    /// See the module docs.
    pub cost_integral: Option<f64>,
}

/// Accumulates the samples of a run (every step end point) and computes the SPEC §7 metrics.
#[derive(Debug, Clone, Default)]
pub struct MetricsRecorder {
    t: Vec<f64>,
    e_norm2: Vec<f64>,
    w: Vec<f64>,
    n_w: usize,
    max_ratio: Vec<f64>,
    max_ratio_after: Option<Vec<f64>>,
    first_violation: Option<f64>,
    settle: [Option<f64>; 2],
    energy: f64,
    feedback: f64,
    last_feedback: Option<(f64, f64)>,
    cost: Option<f64>,
    last: Option<(f64, f64, Option<f64>)>,
    wdot: Vec<(f64, f64)>,
    windows: MetricsSettings,
}

impl MetricsRecorder {
    /// A recorder for `n_w` parameters; `capacity` samples are reserved.
    #[must_use]
    pub fn new(n_w: usize, capacity: usize) -> Self {
        Self {
            t: Vec::with_capacity(capacity),
            e_norm2: Vec::with_capacity(capacity),
            w: Vec::with_capacity(capacity.saturating_mul(n_w)),
            n_w,
            cost: Some(0.0),
            wdot: Vec::with_capacity(capacity),
            ..Self::default()
        }
    }

    /// [`MetricsRecorder::new`] with the windows of `settings` (`new` uses the defaults).
    #[must_use]
    pub fn with_settings(n_w: usize, capacity: usize, settings: &MetricsSettings) -> Self {
        Self {
            windows: *settings,
            ..Self::new(n_w, capacity)
        }
    }

    /// Number of samples so far.
    #[must_use]
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether no sample was pushed.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Adds a sample: time, error `e`, funnel ratios `|e_i| / bound_i`, input `u`, running
    /// cost (`None` if undefined) and weights `w` (length `n_w`). Times must increase.
    pub fn push(
        &mut self,
        t: f64,
        e: &[f64],
        ratios: &[f64],
        u: &[f64],
        theta: Option<f64>,
        w: &[f64],
    ) {
        let e2: f64 = e.iter().map(|v| v * v).sum();
        let uu: f64 = u.iter().map(|v| v * v).sum();
        self.push_crossing(t, ratios);
        let e_norm = e2.sqrt();
        for (s, thr) in self.settle.iter_mut().zip(SETTLING_THRESHOLDS) {
            if e_norm < thr {
                if s.is_none() {
                    *s = Some(t);
                }
            } else {
                *s = None;
            }
        }
        if let Some((t0, uu0, th0)) = self.last {
            let h = t - t0;
            self.energy += 0.5 * (uu0 + uu) * h;
            self.cost = match (self.cost, th0, theta) {
                (Some(c), Some(a), Some(b)) => Some(c + 0.5 * (a + b) * h),
                _ => None,
            };
        } else if theta.is_none() {
            self.cost = None;
        }
        self.last = Some((t, uu, theta));
        self.t.push(t);
        self.e_norm2.push(e2);
        self.w.extend_from_slice(&w[..self.n_w.min(w.len())]);
    }

    /// Records a crossing of the error funnel between samples (at an RK4 stage, time `t`,
    /// funnel ratios `ratios`): it counts in `max_funnel_ratio` (and the after-10 s window)
    /// and `first_violation_time_s`, although no sample is taken there (the state at a stage
    /// is not a point of the trajectory).
    pub fn push_crossing(&mut self, t: f64, ratios: &[f64]) {
        if self.max_ratio.is_empty() {
            self.max_ratio = vec![0.0; ratios.len()];
        }
        for (m, r) in self.max_ratio.iter_mut().zip(ratios) {
            *m = m.max(*r);
        }
        if t >= self.windows.funnel_ratio_after - WINDOW_SLACK {
            let after = self
                .max_ratio_after
                .get_or_insert_with(|| vec![0.0; ratios.len()]);
            for (m, r) in after.iter_mut().zip(ratios) {
                *m = m.max(*r);
            }
        }
        if self.first_violation.is_none() && ratios.iter().any(|r| *r >= 1.0) {
            self.first_violation = Some(t);
        }
    }

    /// Time of the last sample.
    #[must_use]
    pub fn last_time(&self) -> Option<f64> {
        self.t.last().copied()
    }

    /// Adds the feedback input `μ = u − ν` at time `t` (for `feedback_energy`).
    pub fn push_feedback(&mut self, t: f64, mu: &[f64]) {
        let mm: f64 = mu.iter().map(|v| v * v).sum();
        if let Some((t0, m0)) = self.last_feedback {
            self.feedback += 0.5 * (m0 + mm) * (t - t0);
        }
        self.last_feedback = Some((t, mm));
    }

    /// Adds `|Ẇ|` at time `t` (each step's start point, and the end point).
    pub fn push_wdot(&mut self, t: f64, norm: f64) {
        self.wdot.push((t, norm));
    }

    fn w_at(&self, k: usize) -> &[f64] {
        &self.w[k * self.n_w..(k + 1) * self.n_w]
    }

    fn dist(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt()
    }

    /// First sample time after which `|W(t) − W(T)| < thr` for every later sample.
    fn convergence(&self, thr: f64) -> Option<f64> {
        let n = self.t.len();
        if n == 0 || thr <= 0.0 || !thr.is_finite() {
            return None;
        }
        let w_end = self.w_at(n - 1);
        let mut k = n;
        while k > 0 && Self::dist(self.w_at(k - 1), w_end) < thr {
            k -= 1;
        }
        (k < n).then(|| self.t[k])
    }

    /// Computes the metrics; `learns` = whether the weights are learned (the weight metrics
    /// are `None` otherwise).
    #[must_use]
    pub fn finish(&self, learns: bool) -> SampleMetrics {
        let n = self.t.len();
        let t_end = self.t.last().copied().unwrap_or(0.0);
        let (w0, w_end) = if n == 0 || self.n_w == 0 {
            (Vec::new(), Vec::new())
        } else {
            (self.w_at(0).to_vec(), self.w_at(n - 1).to_vec())
        };
        let change = Self::dist(&w0, &w_end);
        let w_end_norm = w_end.iter().map(|v| v * v).sum::<f64>().sqrt();
        let (conv, conv_paper, wdot) = if learns && self.n_w > 0 {
            let last: Vec<f64> = self
                .wdot
                .iter()
                .filter(|(t, _)| *t >= t_end - 1.0 - WINDOW_SLACK)
                .map(|(_, v)| *v)
                .collect();
            let mean = (!last.is_empty()).then(|| last.iter().sum::<f64>() / last.len() as f64);
            (
                self.convergence(0.01 * change),
                self.convergence(0.01 * w_end_norm),
                mean,
            )
        } else {
            (None, None, None)
        };
        let window: Vec<f64> = self
            .t
            .iter()
            .zip(&self.e_norm2)
            .filter(|(t, _)| **t >= t_end - self.windows.rms_window - WINDOW_SLACK)
            .map(|(_, e2)| *e2)
            .collect();
        let rms = if window.is_empty() {
            0.0
        } else {
            (window.iter().sum::<f64>() / window.len() as f64).sqrt()
        };
        SampleMetrics {
            t_end,
            initial_weights: w0,
            final_weights: w_end,
            weight_change_norm: change,
            convergence_time: conv,
            convergence_time_paper: conv_paper,
            wdot_norm_last_1s: wdot,
            max_funnel_ratio: self.max_ratio.clone(),
            max_funnel_ratio_after_10s: self.max_ratio_after.clone(),
            first_violation_time: self.first_violation,
            settling: SettlingTimes {
                below_1e_2: self.settle[0],
                below_1e_3: self.settle[1],
            },
            rms_error_last_20s: rms,
            control_energy: self.energy,
            feedback_energy: self.feedback,
            cost_integral: if n == 0 { None } else { self.cost },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The serde form of `value` as a JSON string literal, and `value` read back from it.
    fn round_trip<T: Serialize + for<'de> Deserialize<'de>>(value: &T) -> (String, T) {
        let json = serde_json::to_string(value).expect("serialises");
        let back: T = serde_json::from_str(&json).expect("reads back");
        (json, back)
    }

    /// The error of reading `"{text}"` as a `T`.
    fn refused<T: for<'de> Deserialize<'de> + fmt::Debug>(text: &str) -> String {
        serde_json::from_str::<T>(&format!("\"{text}\""))
            .expect_err("an unknown value is refused")
            .to_string()
    }

    /// `table` lists every variant (`all`, in order) with its string: each is written as that
    /// JSON string, displays as it, and reads back as itself.
    fn check_table<T>(table: &[(T, &str)], all: &[T])
    where
        T: Serialize + for<'de> Deserialize<'de> + fmt::Display + fmt::Debug + PartialEq + Copy,
    {
        assert_eq!(table.iter().map(|(v, _)| *v).collect::<Vec<_>>(), all);
        for (v, s) in table {
            assert_eq!(round_trip(v), (format!("\"{s}\""), *v));
            assert_eq!(v.to_string(), *s);
        }
    }

    /// Every enum of `metrics.json` is written as the string it was written as when the fields
    /// were `String`s (metrics.json stays byte-identical), and reads back as itself.
    #[test]
    fn every_variant_is_written_as_todays_string() {
        check_table(
            &[
                (Status::Completed, "completed"),
                (Status::Diverged, "diverged"),
                (Status::BarrierCrossed, "barrier_crossed"),
                (Status::StepTooLarge, "step_too_large"),
                (Status::ControlUndefined, "control_undefined"),
                (Status::Infeasible, "infeasible"),
            ],
            &Status::ALL,
        );
        check_table(
            &[
                (FailureKind::ErrorBarrier, "error_barrier"),
                (FailureKind::ReferenceBarrier, "reference_barrier"),
                (FailureKind::Diverged, "diverged"),
                (FailureKind::StepTooLarge, "step_too_large"),
                (FailureKind::ControlUndefined, "control_undefined"),
            ],
            &FailureKind::ALL,
        );
        check_table(&[(Integrator::Rk4, "rk4")], &Integrator::ALL);
        check_table(
            &[
                (Recorder::SvMax, "svmax"),
                (Recorder::SvMaxRank, "svmax-rank"),
                (Recorder::Schedule, "schedule"),
            ],
            &Recorder::ALL,
        );
        for (kind, v) in [
            (
                critic::RecorderKind::SvMax { eps_new: 0.1 },
                Recorder::SvMax,
            ),
            (
                critic::RecorderKind::SvMaxRank {
                    rank: 17,
                    eps_new: 0.1,
                },
                Recorder::SvMaxRank,
            ),
            (
                critic::RecorderKind::Schedule { period: 0.1 },
                Recorder::Schedule,
            ),
        ] {
            assert_eq!(Recorder::from(&kind), v);
        }
        // `replay` is critic's own enum, whose serde form is the string written before.
        for (v, s) in [
            (critic::Replay::Frozen, "frozen"),
            (critic::Replay::Reevaluated, "reevaluated"),
        ] {
            assert_eq!(round_trip(&v), (format!("\"{s}\""), v));
            assert_eq!(v.as_str(), s);
        }
    }

    /// Reading back (experiment's `gather`, the report) refuses a value that is none of the
    /// enum's, with a message that names it.
    #[test]
    fn an_unknown_string_is_refused_by_name() {
        for e in [
            refused::<Status>("finished"),
            refused::<FailureKind>("finished"),
            refused::<Integrator>("finished"),
            refused::<Recorder>("finished"),
            refused::<critic::Replay>("finished"),
        ] {
            assert!(e.contains("unknown variant `finished`"), "{e}");
        }
        // A near miss (the recorder's other spelling) is not accepted either.
        let e = refused::<Recorder>("svmax_rank");
        assert!(
            e.contains("`svmax_rank`") && e.contains("`svmax-rank`"),
            "{e}"
        );
    }

    /// A whole `Metrics` object reads back from its JSON unchanged (the enums included).
    #[test]
    fn metrics_read_back_from_their_json() {
        let m = Metrics {
            status: Status::BarrierCrossed,
            failure: Some(Failure {
                kind: FailureKind::ErrorBarrier,
                time_s: 0.52,
                index: Some(4),
                value: Some(0.1),
                bound: Some(0.1),
                message: "crossed".into(),
            }),
            t_end_s: 0.52,
            steps: 520,
            dt: 1e-3,
            integrator: Integrator::Rk4,
            replay: Some(critic::Replay::Frozen),
            recorder: Some(Recorder::SvMaxRank),
            final_weights: vec![1.0],
            initial_weights: vec![0.0],
            weight_change_norm: 1.0,
            convergence_time_s: None,
            convergence_time_paper_s: None,
            wdot_norm_last_1s: None,
            hjb_residual_rms: None,
            converged: false,
            max_funnel_ratio: vec![1.0],
            max_funnel_ratio_after_10s: None,
            first_violation_time_s: Some(0.52),
            settling_time_s: SettlingTimes::default(),
            rms_error_last_20s: 0.1,
            control_energy: 1.0,
            feedback_energy: 0.5,
            cost_integral: None,
            comparison_cost_integral: None,
            saturated_time_s: Some(0.25),
            buffer: None,
        };
        let json = serde_json::to_value(&m).expect("serialises");
        assert_eq!(json["status"], "barrier_crossed");
        assert_eq!(json["failure"]["kind"], "error_barrier");
        assert_eq!(
            (&json["integrator"], &json["replay"], &json["recorder"]),
            (
                &serde_json::json!("rk4"),
                &serde_json::json!("frozen"),
                &serde_json::json!("svmax-rank")
            )
        );
        let back: Metrics = serde_json::from_value(json).expect("reads back");
        assert_eq!(back, m);
    }
}
