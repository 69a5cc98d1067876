//! Known-answer runs (SPEC §8): the critic law integrated together with a linear plant, on
//! problems whose value function is the CARE solution. This is the proof that the law learns
//! the right thing, and the engine of the `known-lqr` reproduction suite.
//!
//! # Harness
//!
//! One generic integrator ([`run_known_answer`] dispatches on [`KnownAnswerCase`]): classical
//! RK4 with fixed step `dt` on the augmented state `[eta; W]`. At the start of every step whose
//! time is a recording instant (every `record_period`, 10 ms) the recorder is offered the current
//! point; the step's four stages then see the buffer as updated, constant within the step
//! (SPEC §5). The plant is driven by the critic's own policy `mu(eta; W)` at every stage. Before
//! every step the law's step-size check ([`crate::Critic::check_step`]) is run with the first
//! stage's `|Y|²`.
//!
//! # Cases
//!
//! - [`KnownAnswerCase::F16`]: `A, B` of Vrabie et al. 2009, `Q = I`, `R = 1`, quadratic basis of
//!   6 terms `[x1², x1x2, x1x3, x2², x2x3, x3²]`, `W* = [P11, 2P12, 2P13, P22, 2P23, P33]`.
//!   `A` is Hurwitz, so `W0 = 0` (policy `mu = 0`) is admissible.
//! - [`KnownAnswerCase::Tracking`]: the tracking problem through the auxiliary transform, basis
//!   quadratic in `e` only (`[e1², e1e2, e2²]`), `W* = [P11, 2P12, P22]` of `P_ee`. The
//!   plant's `A` is Hurwitz: `W0 = 0` is admissible.
//! - [`KnownAnswerCase::TrackingFull`]: the same with the full quadratic basis in
//!   `eta = [e; x_r]` (10 terms). `W*` is `P_ee` on the three `e` terms and 0 on the seven others.
//!   What the `x_r` terms do: the reference is a rotation, so `x_r1² + x_r2²` is constant and the
//!   feature combination `x_r1² + x_r2²` has `Y ≡ 0` at every point: it is a structural null
//!   direction of the regressors (rank 9 of 10) and its weight component never moves from its
//!   initial value (`Ẇ ∈ range Γ·span{Y}`, `Γ = I`). Any value `eᵀP_ee e + c (x_r1² + x_r2²)`
//!   solves the HJB equation exactly; from `W0 = 0` the run converges to `c = 0`, i.e. `W*`.
//!   The six other `x_r` terms are excited by the reference and are driven to 0. The recorder
//!   for this case is `SvMaxRank { rank: 9 }` (\[R6\]: `σ_min` is structurally zero).
//!
//! **Excitation.** The state decays to 0 under regulation, so learning relies on the replay
//! buffer, and the replayed law converges at the rate `k_e λ_min(S)` while RK4 caps
//! `dt k_e λ_max(S) ≤ 2.785`: the buffer must be well *conditioned*, not only full rank. A
//! single initial state is not enough for the F-16 (cond(S) ≈ 1e5 … 1e7, see [`Resets`]); the
//! default settings therefore reset the error coordinates every 2 s through the polarisation
//! set of `R^n` (norm 0.8), then let the state decay. An input probing signal
//! ([`Exploration`]) is available too (off by default).
//!
//! `W*` is obtained from the crate's own CARE solver ([`mod@crate::care`]) and projected onto the
//! basis by least squares over generic points ([`crate::projection`]; the projection is exact
//! and full rank there).
//!
//! # What the two readings converge to (measured by the tests, default settings, dt = 1 ms)
//!
//! | case | Reevaluated `rel_error` | Frozen `rel_error` | Frozen `‖W(T) − W_f‖/‖W_f‖` | `‖W_f − W*‖/‖W*‖` |
//! |---|---|---|---|---|
//! | F-16 (40 s; Frozen 150 s) | 1.9e-8 | 0.122 | 5e-8 | 0.122 |
//! | tracking, `e` basis (10 s; Frozen 40 s) | 7e-15 | 0.059 | 2e-14 | 0.059 |
//! | tracking, full basis (30 s) | 5e-13 | 0.062 | 0.015 | 0.072 |
//!
//!
//! - `Reevaluated`: the replayed residuals are HJB residuals under the current policy, with
//!   fixed point the HJB solution over the stored points; on these problems that is `W*`
//!   (relative error ≤ 1e-6 at the end of the default horizon).
//! - `Frozen`: once the state has decayed (`Y → 0`), the current-point term vanishes and the
//!   law reduces to `Ẇ = −Γ k_e (b + S W)`, whose fixed point is `W_f = −S⁻¹ b` (pseudo-inverse
//!   when `S` is singular): the least-squares solution of `Θ_l + Wᵀ Y_l = 0` over the *recorded*
//!   `(Y_l, Θ_l)`. Each recorded pair was formed under the policy of its recording time, so
//!   these are the Bellman (Lyapunov) equations of those OLD policies (e.g. `Aᵀ P + P A + Q = 0`
//!   for the initial policy `mu = 0`), mixed over the stored points. The report computes `W_f`
//!   from the final buffer independently ([`KnownAnswerReport::frozen_fixed_point`]) and its
//!   distance to the final weights and to `W*`. With the full tracking basis the reference
//!   keeps `Y ≠ 0` on the `x_r` terms for ever, so the current-point term never switches off
//!   and Frozen settles at neither `W_f` nor `W*`.

mod cases;

pub use cases::{error_part, f16, tracking, LinearProblem};

use nalgebra::{DVector, SVector};
use serde::{Deserialize, Serialize};

use crate::buffer::{BufferSettings, RecorderKind, Replay};
use crate::care::solve_care;
use crate::error::{Error, Result};
use crate::law::{Critic, LawSettings};
use crate::projection::project_quadratic_exact;
use crate::{Basis, PolynomialBasis};

/// Which known-answer problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KnownAnswerCase {
    /// F-16 short period, quadratic basis of 6 terms.
    F16,
    /// Linear tracking, basis quadratic in `e` only (3 terms).
    Tracking,
    /// Linear tracking, basis quadratic in `eta = [e; x_r]` (10 terms).
    TrackingFull,
}

impl KnownAnswerCase {
    /// All cases, in report order.
    pub const ALL: [KnownAnswerCase; 3] = [
        KnownAnswerCase::F16,
        KnownAnswerCase::Tracking,
        KnownAnswerCase::TrackingFull,
    ];
    /// Snake-case name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            KnownAnswerCase::F16 => "f16",
            KnownAnswerCase::Tracking => "tracking",
            KnownAnswerCase::TrackingFull => "tracking_full",
        }
    }
}

/// Settings of a known-answer run (plain, serde). `None` fields take the case's default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct KnownAnswerSettings {
    /// The update law. Default: the paper's (`k_c = 100`, `k_e = 10`, `Γ = I`).
    pub law: LawSettings,
    /// Buffer slots `P`. Default: 2 N (case dependent) when `None`.
    pub capacity: Option<usize>,
    /// Recorder. Default: `SvMax { eps_new: 0.1 }`, `SvMaxRank { rank: 9, eps_new: 0.1 }` for
    /// `TrackingFull`.
    pub recorder: Option<RecorderKind>,
    /// RK4 step (s). Default 1e-3.
    pub dt: f64,
    /// Horizon (s). Default: per case (see [`KnownAnswerSettings::horizon_for`]).
    pub horizon: Option<f64>,
    /// Recorder offer period (s). SPEC: 0.01.
    pub record_period: f64,
    /// Sampling period of `(t, W)` in the report (s).
    pub sample_period: f64,
    /// Initial state `eta(0)`; `None` gives the case's rich default.
    pub eta0: Option<Vec<f64>>,
    /// Exploration added to the *plant* input only (the behaviour policy), see
    /// [`Exploration`]. Default: off.
    pub exploration: Exploration,
    /// State resets of the error coordinates, see [`Resets`]. Default: every 2 s.
    pub resets: Resets,
}

/// Episodic excitation: at `t = k · period`, `k = 1 … K`, the error coordinates `e = eta[..n]`
/// are reset to `scale · s_k`, where `s_1 … s_K` is the polarisation set `{u_i} ∪ {(u_i +
/// u_j)/√2, i < j}` of the `n` unit vectors (`K = n(n+1)/2`); the reference part of `eta` is left
/// alone. Then the state decays freely.
///
/// Why: the regressors of a quadratic basis are `Y = vec(sym(e ėᵀ))`, so the buffer is well
/// conditioned only if the stored `e_l e_lᵀ` span the symmetric matrices evenly; the
/// polarisation set does exactly that. A single trajectory of a plant that decays to 0 does not:
/// for the F-16 the input reaches `x1, x2` only through the small couplings `−0.00215`,
/// `−0.17555` and the slow mode dominates after ~2 s, so from one initial state the 6 × 6 `S`
/// has `cond ≈ 1e5 … 1e7`, and the replayed law, whose rate is `k_e λ_min(S)` under the RK4
/// bound `dt k_e λ_max(S) ≤ 2.785`, would need ~`5 cond(S)` steps. The law never sees how a
/// point was reached (off-policy): the resets only choose *where* the points are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Resets {
    /// Period (s); 0 disables the resets.
    pub period: f64,
    /// Norm of the reset error states.
    pub scale: f64,
}

impl Default for Resets {
    fn default() -> Self {
        Self {
            period: 2.0,
            scale: 0.8,
        }
    }
}

/// The polarisation set of `R^n` (module docs of [`Resets`]).
fn polarisation(n: usize) -> Vec<Vec<f64>> {
    let mut out = Vec::with_capacity(n * (n + 1) / 2);
    for i in 0..n {
        let mut v = vec![0.0; n];
        v[i] = 1.0;
        out.push(v);
    }
    for i in 0..n {
        for j in i + 1..n {
            let mut v = vec![0.0; n];
            v[i] = std::f64::consts::FRAC_1_SQRT_2;
            v[j] = std::f64::consts::FRAC_1_SQRT_2;
            out.push(v);
        }
    }
    out
}

/// A deterministic probing signal added to every plant input for `t < until`:
/// `amplitude · Σ_k sin(ω_k t + φ_k) / sqrt(K)` with the fixed frequencies
/// [`EXPLORATION_FREQUENCIES`] (rad/s) and phases `φ_k = k` (input `j` shifts them by `j`).
///
/// The law never sees it: `Y` and `Θ` are always formed with the target policy `mu(eta; W)`
/// at the evaluated point (off-policy learning), so exploration only moves *where* the points
/// are. It is what makes the buffer well conditioned on a plant that decays to 0 in a few
/// seconds (the F-16: from a single initial state the 6 × 6 `S` has `cond ≈ 1e7`, and the
/// replayed law, whose convergence rate is `k_e λ_min(S)`, would need hours of simulated time).
/// After `until` the state decays, `Y → 0`, and the replayed term alone acts (the regime in
/// which the Frozen fixed point is `−S⁻¹ b`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Exploration {
    /// Amplitude (input units). 0 disables it.
    pub amplitude: f64,
    /// End time (s).
    pub until: f64,
}

impl Default for Exploration {
    fn default() -> Self {
        Self {
            amplitude: 0.0,
            until: 0.0,
        }
    }
}

/// Frequencies of the probing signal (rad/s).
pub const EXPLORATION_FREQUENCIES: [f64; 5] = [0.7, 1.9, 3.1, 4.3, 6.7];

impl Exploration {
    /// The probing value for input `j` at `t`.
    #[must_use]
    pub fn value(&self, j: usize, t: f64) -> f64 {
        if t >= self.until || self.amplitude <= 0.0 {
            return 0.0;
        }
        let k = EXPLORATION_FREQUENCIES.len() as f64;
        let sum: f64 = EXPLORATION_FREQUENCIES
            .iter()
            .enumerate()
            .map(|(i, w)| (w * t + (i + j) as f64).sin())
            .sum();
        self.amplitude * sum / k.sqrt()
    }
}

impl Default for KnownAnswerSettings {
    fn default() -> Self {
        Self {
            law: LawSettings::default(),
            capacity: None,
            recorder: None,
            dt: 1e-3,
            horizon: None,
            record_period: 0.01,
            sample_period: 0.1,
            eta0: None,
            exploration: Exploration::default(),
            resets: Resets::default(),
        }
    }
}

impl KnownAnswerSettings {
    /// The horizon used for `case`: the explicit one, else 40 s (F-16), 10 s (tracking, `e`
    /// basis), 30 s (tracking, full basis): the Reevaluated runs are at round-off by then.
    #[must_use]
    pub fn horizon_for(&self, case: KnownAnswerCase) -> f64 {
        self.horizon.unwrap_or(match case {
            KnownAnswerCase::F16 => 40.0,
            KnownAnswerCase::TrackingFull => 30.0,
            KnownAnswerCase::Tracking => 10.0,
        })
    }
}

/// The result of a known-answer run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KnownAnswerReport {
    /// The case.
    pub case: KnownAnswerCase,
    /// The reading.
    pub replay: Replay,
    /// Feature names of the basis.
    pub feature_names: Vec<String>,
    /// `P` of the CARE (error part).
    pub p: Vec<Vec<f64>>,
    /// Relative CARE residual of `p`.
    pub care_residual: f64,
    /// The known answer.
    pub w_star: Vec<f64>,
    /// `W(0)`.
    pub initial_weights: Vec<f64>,
    /// `W(T)`.
    pub final_weights: Vec<f64>,
    /// `|W(T) − W*| / |W*|`.
    pub rel_error: f64,
    /// `(t, W(t))` every `sample_period`, including `t = 0` and `t = T`.
    pub samples: Vec<(f64, Vec<f64>)>,
    /// Steps taken, `dt`, horizon.
    pub steps: usize,
    /// RK4 step (s).
    pub dt: f64,
    /// Horizon (s).
    pub horizon: f64,
    /// Largest `dt`-stiffness seen by the step check (≤ 2.785 for a valid run).
    pub max_stiffness: f64,
    /// Stored points, swaps, numerical rank of the buffer matrix in the run's reading.
    pub stored: usize,
    /// Swaps made by the recorder.
    pub swaps: usize,
    /// Numerical rank of `B` (recorded rows for Frozen, current rows for Reevaluated).
    pub rank_b: usize,
    /// Singular values of that buffer matrix, non-increasing.
    pub singular_values: Vec<f64>,
    /// RMS HJB residual over the stored points under `W(T)` (re-evaluated).
    pub hjb_residual_rms: f64,
    /// `|eta(T)|`.
    pub final_state_norm: f64,
    /// The recorded rows `Y_l` of the final buffer (as stored, either reading).
    pub recorded_rows: Vec<Vec<f64>>,
    /// The recorded `Θ_l` of the final buffer.
    pub recorded_thetas: Vec<f64>,
    /// Frozen only: `W_f = −S⁺ b` from the final buffer (minimum-norm when `S` is singular).
    pub frozen_fixed_point: Option<Vec<f64>>,
    /// Frozen only: `|W(T) − W_f| / |W_f|`.
    pub frozen_fixed_point_gap: Option<f64>,
    /// Frozen only: `|W_f − W*| / |W*|`.
    pub frozen_fixed_point_rel_error: Option<f64>,
    /// Frozen only: rank of `S` used for `W_f`.
    pub frozen_s_rank: Option<usize>,
}

/// Runs a known-answer case in the given reading (module docs).
///
/// # Errors
/// Invalid settings ([`Error::InvalidSetting`], as [`Critic::new`]), [`Error::StepTooLarge`]
/// if `dt` violates the RK4 bound (with [`crate::StepCheck::Error`]), [`Error::NonFinite`] on
/// divergence, CARE failures.
pub fn run_known_answer(
    case: KnownAnswerCase,
    replay: Replay,
    settings: &KnownAnswerSettings,
) -> Result<KnownAnswerReport> {
    match case {
        KnownAnswerCase::F16 => {
            let basis = PolynomialBasis::<3>::quadratic()?;
            run(case, f16(), 3, basis, replay, settings, &[1.0, -0.5, 0.8])
        }
        KnownAnswerCase::Tracking => {
            let basis = PolynomialBasis::<4>::quadratic_in(&[0, 1])?;
            run(
                case,
                tracking(),
                2,
                basis,
                replay,
                settings,
                &[1.0, -1.0, 1.0, 0.0],
            )
        }
        KnownAnswerCase::TrackingFull => {
            let basis = PolynomialBasis::<4>::quadratic()?;
            run(
                case,
                tracking(),
                2,
                basis,
                replay,
                settings,
                &[1.0, -1.0, 1.0, 0.0],
            )
        }
    }
}

fn invalid(name: &str, value: f64, reason: &str) -> Error {
    Error::InvalidSetting {
        name: name.into(),
        value,
        reason: reason.into(),
    }
}

fn run<const D: usize, const M: usize>(
    case: KnownAnswerCase,
    problem: LinearProblem<D, M>,
    n_err: usize,
    basis: PolynomialBasis<D>,
    replay: Replay,
    settings: &KnownAnswerSettings,
    default_eta0: &[f64],
) -> Result<KnownAnswerReport> {
    let dt = settings.dt;
    if !dt.is_finite() || dt <= 0.0 {
        return Err(invalid("dt", dt, "must be finite and > 0 (s)"));
    }
    let horizon = settings.horizon_for(case);
    if !horizon.is_finite() || horizon <= 0.0 {
        return Err(invalid("horizon", horizon, "must be finite and > 0 (s)"));
    }
    for (name, v) in [
        ("record_period", settings.record_period),
        ("sample_period", settings.sample_period),
    ] {
        if !v.is_finite() || v < dt {
            return Err(invalid(name, v, "must be finite and >= dt (s)"));
        }
    }
    let eta0: Vec<f64> = settings
        .eta0
        .clone()
        .unwrap_or_else(|| default_eta0.to_vec());
    if eta0.len() != D {
        return Err(Error::DimensionMismatch {
            what: "eta0 (dim eta)".into(),
            expected: D,
            got: eta0.len(),
        });
    }
    let ex = settings.exploration;
    if !ex.amplitude.is_finite() || ex.amplitude < 0.0 || ex.until.is_nan() {
        return Err(invalid(
            "exploration",
            ex.amplitude,
            "amplitude must be finite and >= 0, until not NaN",
        ));
    }
    let rs = settings.resets;
    if !rs.period.is_finite() || rs.period < 0.0 || !rs.scale.is_finite() {
        return Err(invalid(
            "resets",
            rs.period,
            "period must be finite and >= 0, scale finite",
        ));
    }
    let reset_states = polarisation(n_err);
    let reset_every = if rs.period > 0.0 {
        ((rs.period / dt).round() as usize).max(1)
    } else {
        0
    };
    if let Some(v) = eta0.iter().find(|v| !v.is_finite()) {
        return Err(invalid("eta0", *v, "non-finite entry"));
    }

    // Known answer: CARE on the error part, projected exactly onto the basis.
    let (a, b, q, r) = error_part(&problem, n_err);
    let care = solve_care(&a, &b, &q, &r)?;
    let proj = project_quadratic_exact(&basis, &care.p)?;
    let w_star = proj.weights;
    let n = basis.len();
    let feature_names: Vec<String> = (0..n).map(|i| basis.name(i)).collect();

    let recorder = settings.recorder.unwrap_or(match case {
        KnownAnswerCase::TrackingFull => RecorderKind::SvMaxRank {
            rank: n - 1,
            eps_new: 0.1,
        },
        _ => RecorderKind::SvMax { eps_new: 0.1 },
    });
    let buffer = BufferSettings {
        capacity: settings.capacity.unwrap_or(2 * n),
        recorder,
        replay,
        normalise: settings.law.normalise,
        record_period: settings.record_period,
        ..BufferSettings::default()
    };
    let mut critic: Critic<PolynomialBasis<D>, D, M> =
        Critic::new(basis, settings.law.clone(), buffer, problem.r)?;

    let steps = (horizon / dt).round() as usize;
    let record_every = ((settings.record_period / dt).round() as usize).max(1);
    let sample_every = ((settings.sample_period / dt).round() as usize).max(1);

    let mut eta = SVector::<f64, D>::from_column_slice(&eta0);
    let mut w = DVector::<f64>::zeros(n);
    let w0 = w.clone();
    let mut kw = [
        DVector::<f64>::zeros(n),
        DVector::<f64>::zeros(n),
        DVector::<f64>::zeros(n),
        DVector::<f64>::zeros(n),
    ];
    let mut w_stage = DVector::<f64>::zeros(n);
    let mut samples = vec![(0.0, w.as_slice().to_vec())];
    let mut max_stiffness: f64 = 0.0;

    for step in 0..steps {
        let t = step as f64 * dt;
        if reset_every > 0 && step > 0 && step % reset_every == 0 {
            let k = step / reset_every;
            if let Some(state) = reset_states.get(k - 1) {
                for (i, v) in state.iter().enumerate() {
                    eta[i] = rs.scale * v;
                }
            }
        }
        if step % record_every == 0 {
            critic.offer(&problem, t, &eta, &w)?;
        }
        let explore = settings.exploration;
        let xdot = |e: &SVector<f64, D>, mu: &SVector<f64, M>, ts: f64| {
            let u = SVector::<f64, M>::from_fn(|j, _| mu[j] + explore.value(j, ts));
            problem.a * e + problem.b * u
        };
        // Stage 1.
        let ev = critic.wdot(&problem, &eta, t, &w, &mut kw[0])?;
        let rep = critic.check_step(dt, ev.y_norm2)?;
        max_stiffness = max_stiffness.max(rep.stiffness);
        let k1 = xdot(&eta, &ev.mu, t);
        // Stage 2.
        let e2 = eta + 0.5 * dt * k1;
        w_stage.copy_from(&w);
        w_stage.axpy(0.5 * dt, &kw[0], 1.0);
        let ev = critic.wdot(&problem, &e2, t + 0.5 * dt, &w_stage, &mut kw[1])?;
        let k2 = xdot(&e2, &ev.mu, t + 0.5 * dt);
        // Stage 3.
        let e3 = eta + 0.5 * dt * k2;
        w_stage.copy_from(&w);
        w_stage.axpy(0.5 * dt, &kw[1], 1.0);
        let ev = critic.wdot(&problem, &e3, t + 0.5 * dt, &w_stage, &mut kw[2])?;
        let k3 = xdot(&e3, &ev.mu, t + 0.5 * dt);
        // Stage 4.
        let e4 = eta + dt * k3;
        w_stage.copy_from(&w);
        w_stage.axpy(dt, &kw[2], 1.0);
        let ev = critic.wdot(&problem, &e4, t + dt, &w_stage, &mut kw[3])?;
        let k4 = xdot(&e4, &ev.mu, t + dt);
        eta += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        w.axpy(dt / 6.0, &kw[0], 1.0);
        w.axpy(dt / 3.0, &kw[1], 1.0);
        w.axpy(dt / 3.0, &kw[2], 1.0);
        w.axpy(dt / 6.0, &kw[3], 1.0);
        if eta.iter().chain(w.iter()).any(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "state or weights".into(),
                time: t + dt,
            });
        }
        if (step + 1) % sample_every == 0 || step + 1 == steps {
            samples.push(((step + 1) as f64 * dt, w.as_slice().to_vec()));
        }
    }

    let rel_error = (&w - &w_star).norm() / w_star.norm();
    let hjb_residual_rms = critic.hjb_residual_rms(&problem, &w)?;
    let diag = critic.diagnostics(&problem, &w)?;
    let (fp, gap, fp_err, s_rank) = if replay == Replay::Frozen {
        let (wf, rank) = critic.buffer().frozen_fixed_point()?;
        let gap = (&w - &wf).norm() / wf.norm();
        let err = (&wf - &w_star).norm() / w_star.norm();
        (
            Some(wf.as_slice().to_vec()),
            Some(gap),
            Some(err),
            Some(rank),
        )
    } else {
        (None, None, None, None)
    };
    Ok(KnownAnswerReport {
        case,
        replay,
        feature_names,
        p: (0..n_err)
            .map(|i| (0..n_err).map(|j| care.p[(i, j)]).collect())
            .collect(),
        care_residual: care.residual,
        w_star: w_star.as_slice().to_vec(),
        initial_weights: w0.as_slice().to_vec(),
        final_weights: w.as_slice().to_vec(),
        rel_error,
        samples,
        steps,
        dt,
        horizon,
        max_stiffness,
        stored: critic.buffer().stored(),
        swaps: critic.buffer().swaps(),
        rank_b: diag.rank_b,
        singular_values: diag.singular_values,
        hjb_residual_rms,
        final_state_norm: eta.norm(),
        recorded_rows: critic
            .buffer()
            .slots()
            .iter()
            .map(|sl| sl.y.as_slice().to_vec())
            .collect(),
        recorded_thetas: critic.buffer().slots().iter().map(|sl| sl.theta).collect(),
        frozen_fixed_point: fp,
        frozen_fixed_point_gap: gap,
        frozen_fixed_point_rel_error: fp_err,
        frozen_s_rank: s_rank,
    })
}
