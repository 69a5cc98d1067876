//! Online identification of a linear-in-parameters plant by integral concurrent learning
//! (Parikh, Kamalapurkar, Dixon 2019; SPEC §11).
//!
//! For a plant `tau = d/dt[Y_a(x) θ] + Y_b(x) θ` ([`dynamics::LinearInParameters`]), a window
//! `[t − Δ, t]` gives, with no acceleration,
//!
//! ```text
//! U_i = ∫ tau dt,    𝒴_i = Y_a(t) − Y_a(t − Δ) + ∫ Y_b dt,    U_i = 𝒴_i θ.
//! ```
//!
//! The integrals are trapezoids over the simulator's (or the hardware loop's) steps, from the
//! applied input and the measured state at both ends of each step. Windows end every
//! `offer_period`; a **history stack** of `stack_size` windows keeps those that maximise
//! `λ_min(Σ 𝒴̃_iᵀ 𝒴̃_i)` (Chowdhary–Johnson's rule, the critic buffer's idea with the
//! eigenvalue of the information matrix in place of `σ_min(B)`), where `𝒴̃ = 𝒴 D` is the
//! regressor of the *relative* parameters `φ = D⁻¹ θ`, `D = diag(|θ_0|)` (a parameter of 0.2
//! and one of 8 weigh alike). The estimate follows
//!
//! ```text
//! φ̇ = Γ Σ_i 𝒴̃_iᵀ (U_i − 𝒴̃_i φ) = Γ (b − S φ),     Γ = γ (S + κ λ_max(S) I)⁻¹,
//! ```
//!
//! Γ constant between changes of the stack (a positive definite gain, so this is the law of
//! SPEC §11): in every direction the stack excites (`λ ≫ κ λ_max`) the error decays as
//! `e^{−γ t}`, in an unexcited one it does not move — an unexciting stack leaves the prior
//! (the model) in place instead of inventing a parameter, and [`StackDiagnostics`] names the
//! unexcited parameters. After each update `θ̂ = D φ` is mapped into the physical set
//! ([`dynamics::LinearInParameters::project_physical`]).

use dynamics::LinearInParameters;
use nalgebra::{DMatrix, SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};

/// Settings of [`IclEstimator`] (plain data; [`IdentificationSettings::validate`] checks them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentificationSettings {
    /// Window length `Δ` (s), a multiple of `offer_period`. Default 0.2 s: long enough that
    /// `Y_a(t) − Y_a(t − Δ)` is large against measurement noise, short enough to fill the
    /// stack within a second.
    pub window: f64,
    /// Time between window ends offered to the stack (s). Default 0.05 s.
    pub offer_period: f64,
    /// Windows kept in the history stack. Default 20 (≥ 7 two-row windows for 7 parameters,
    /// with room to choose).
    pub stack_size: usize,
    /// Convergence rate `γ` (1/s) of the estimate in the excited directions. Default 5/s
    /// (1 % of an initial error in about 1 s once the stack excites every parameter).
    pub rate: f64,
    /// Regularisation `κ` of the gain, relative to `λ_max(S)`. Default 1e-6.
    pub regularisation: f64,
    /// Relative margin of the physical set (SPEC §11: `p1 p2 − p2² − p3² > margin · p1 p2`,
    /// inertias `≥ margin ·` nominal). Default 1e-2.
    pub margin: f64,
    /// How often the controller's model is replaced by the estimate (s). Default 0.01 s.
    pub model_update_period: f64,
    /// The model is replaced only when some parameter moved by more than this fraction since
    /// the last replacement (each replacement rebuilds the critic's cached data of every
    /// stored point). Default 1e-4.
    pub model_tolerance: f64,
    /// Hold the critic's learning (`Ẇ = 0`) until the model is identified: the stack excites
    /// every parameter and the estimate moved by less than `settle_tolerance` (relative, per
    /// parameter, to the larger of its own magnitude and 1e-3 of the largest parameter's, so
    /// that a parameter that is 0 on the plant settles too) over the last `settle_time`. Default true: a critic that learns while its
    /// model is wrong learns the wrong value (measured: under ±20 % plant error it drives
    /// `e2` out of the funnel within 6 s in 3 of 5 draws; held, 5 of 5 keep it).
    pub hold_learning: bool,
    /// With `hold_learning`, also hold the critic's recorder (no point is stored) until the
    /// model is identified. Default false. Measured on the paper's arm at ±50 % plant error
    /// without a funnel guard: with the transient's points in the buffer, 4 of 20 draws drove
    /// `e2` out of the funnel 4–20 s after learning began, and all 4 kept it with the recorder
    /// held; with the guard of `control::guard` the 4 keep it either way, and holding the
    /// recorder then costs learning (nominal PP cost 2.22 instead of 1.22 with `k_e = 1`).
    pub hold_recording: bool,
    /// See `hold_learning`. Default 1e-2.
    pub settle_tolerance: f64,
    /// See `hold_learning` (s). Default 1 s.
    pub settle_time: f64,
    /// Also offer, while the first `window` of the run fills, the windows that start at the
    /// first instant and end at each offer before it (`offer_period`, `2 offer_period`, …):
    /// the stack has data from the first offer on instead of from `window` on. The
    /// eigenvalue rule later swaps these short windows out for full ones where those excite
    /// more. Default false.
    pub ramp_windows: bool,
    /// With `ramp_windows`: the spacing (s) of the ramp windows' ends while the first
    /// `window` fills, finer than `offer_period` (which divides by it); 0 (default): the
    /// ramp windows end at the offers. Fine ramp windows give the stack data early, and
    /// sparse offers afterwards give the eigenvalue rule fewer overlapping windows to choose
    /// from: with measurement noise the rule's choice among many overlapping windows favours
    /// those the noise enlarged.
    pub ramp_period: f64,
    /// Rate (1/s) at which the critic's weights follow the start policy designed on the
    /// current estimate while the learning is held ([`crate::Identified`]): every
    /// replacement of the model during the hold designs the start again on it
    /// ([`crate::AdaptiveModel::redesign_start`], the LQR start of the controller's
    /// settings), and the weights move as `Ẇ = −rate (W − W0(θ̂))` instead of standing
    /// still. 0 (default): the start is the one designed on the prior, and the weights stand
    /// still during the hold. The start of a known-model controller is designed on the
    /// plant itself; without this, an identified one keeps the feedback gain designed for
    /// the prior after its feedforward is right (measured on the paper's arm at ±50 %
    /// plant error: most of the cost above the known-model twin's is paid there). With an
    /// explicit RK4 step `dt`, `rate · dt` must stay below 2.78 (the method's stability
    /// interval on the real axis).
    pub redesign_rate: f64,
    /// With `redesign_rate`: the start is designed again only on an estimate whose largest
    /// standard error ([`IclEstimator::standard_error`], relative to the prior's magnitudes)
    /// is at most this. Default 0.05. Without measurement noise the windows agree and the
    /// error is round-off from the first windows on; with noise the first short windows
    /// leave it large (measured: an LQR start designed on the estimate of the first 30 ms,
    /// frictions near 0, lost the funnel at ±20 % plant error with 1e-3 noise).
    pub redesign_tolerance: f64,
}

impl Default for IdentificationSettings {
    fn default() -> Self {
        Self {
            window: 0.2,
            offer_period: 0.05,
            stack_size: 20,
            rate: 5.0,
            regularisation: 1e-6,
            margin: 1e-2,
            model_update_period: 0.01,
            model_tolerance: 1e-4,
            hold_learning: true,
            hold_recording: false,
            settle_tolerance: 1e-2,
            settle_time: 1.0,
            ramp_windows: false,
            ramp_period: 0.0,
            redesign_rate: 0.0,
            redesign_tolerance: 0.05,
        }
    }
}

/// [`IdentificationSettings`] that passed [`IdentificationSettings::validate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidIdentification {
    settings: IdentificationSettings,
    /// Windows span this many offer periods.
    periods_per_window: usize,
}

impl ValidIdentification {
    /// The checked settings.
    #[must_use]
    pub fn settings(&self) -> &IdentificationSettings {
        &self.settings
    }
}

/// Most windows a stack may keep (each trial swap costs an eigenvalue problem).
pub const MAX_STACK_SIZE: usize = 1000;

impl IdentificationSettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] naming the field (`identification.window`, …).
    pub fn validate(&self) -> Result<ValidIdentification> {
        let positive = [
            ("identification.window", self.window),
            ("identification.offer_period", self.offer_period),
            ("identification.rate", self.rate),
            (
                "identification.model_update_period",
                self.model_update_period,
            ),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, v, "must be finite and > 0"));
            }
        }
        if !(self.model_tolerance.is_finite() && (0.0..1.0).contains(&self.model_tolerance)) {
            return Err(invalid(
                "identification.model_tolerance",
                self.model_tolerance,
                "must be in [0, 1)",
            ));
        }
        if !(self.regularisation.is_finite() && (0.0..1.0).contains(&self.regularisation)) {
            return Err(invalid(
                "identification.regularisation",
                self.regularisation,
                "must be in [0, 1)",
            ));
        }
        if !(self.margin.is_finite() && self.margin > 0.0 && self.margin < 0.5) {
            return Err(invalid(
                "identification.margin",
                self.margin,
                "must be in (0, 0.5)",
            ));
        }
        if !(self.redesign_rate.is_finite() && self.redesign_rate >= 0.0) {
            return Err(invalid(
                "identification.redesign_rate",
                self.redesign_rate,
                "must be finite and >= 0 (1/s; 0: no redesign)",
            ));
        }
        if !(self.redesign_tolerance.is_finite() && self.redesign_tolerance > 0.0) {
            return Err(invalid(
                "identification.redesign_tolerance",
                self.redesign_tolerance,
                "must be finite and > 0",
            ));
        }
        if self.stack_size == 0 || self.stack_size > MAX_STACK_SIZE {
            return Err(invalid(
                "identification.stack_size",
                self.stack_size as f64,
                format!("must be in 1..={MAX_STACK_SIZE}"),
            ));
        }
        let ratio = self.window / self.offer_period;
        let k = ratio.round();
        if !(k >= 1.0 && (ratio - k).abs() < 1e-9 * ratio.max(1.0) && k <= 1e6) {
            return Err(invalid(
                "identification.window",
                self.window,
                format!(
                    "must be a multiple (1 to 1e6) of identification.offer_period = {} s",
                    self.offer_period
                ),
            ));
        }
        if self.ramp_period != 0.0 {
            let ratio = self.offer_period / self.ramp_period;
            let m = ratio.round();
            if !(self.ramp_period.is_finite()
                && self.ramp_period > 0.0
                && m >= 1.0
                && (ratio - m).abs() < 1e-9 * ratio.max(1.0)
                && m <= 1e6)
            {
                return Err(invalid(
                    "identification.ramp_period",
                    self.ramp_period,
                    format!(
                        "must be 0 or divide identification.offer_period = {} s (1 to 1e6 times)",
                        self.offer_period
                    ),
                ));
            }
        }
        Ok(ValidIdentification {
            settings: *self,
            periods_per_window: k as usize,
        })
    }
}

/// One end of an integration step: the regressors at the measured state and the applied input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IclSample<const M: usize, const P: usize> {
    /// `Y_a(x)`.
    pub ya: SMatrix<f64, M, P>,
    /// `Y_b(x)`.
    pub yb: SMatrix<f64, M, P>,
    /// The applied input `tau`.
    pub tau: SVector<f64, M>,
}

impl<const M: usize, const P: usize> IclSample<M, P> {
    /// The sample of `plant`'s regressors at `x` with input `tau`.
    pub fn of<S: LinearInParameters<N, M, P>, const N: usize>(
        plant: &S,
        x: &SVector<f64, N>,
        tau: &SVector<f64, M>,
    ) -> Self {
        Self {
            ya: plant.regressor_a(x),
            yb: plant.regressor_b(x),
            tau: *tau,
        }
    }

    fn is_finite(&self) -> bool {
        self.ya
            .iter()
            .chain(self.yb.iter())
            .chain(self.tau.iter())
            .all(|v| v.is_finite())
    }
}

/// The cumulative integrals at one instant (a window end).
#[derive(Debug, Clone, Copy)]
struct Snapshot<const M: usize, const P: usize> {
    ya: SMatrix<f64, M, P>,
    int_tau: SVector<f64, M>,
    int_yb: SMatrix<f64, M, P>,
}

/// What the stack says about excitation (cold path).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StackDiagnostics {
    /// Windows stored.
    pub stored: usize,
    /// Capacity.
    pub capacity: usize,
    /// Numerical rank of `S = Σ 𝒴̃ᵀ𝒴̃` (eigenvalues above `P · eps · λ_max`).
    pub rank: usize,
    /// Parameters.
    pub required_rank: usize,
    /// `λ_min(S)` of the relative parameters.
    pub min_eig: f64,
    /// `λ_max(S)`.
    pub max_eig: f64,
    /// Directions with `λ < κ λ_max` (not identified: the estimate keeps the prior there),
    /// each as the named combination of relative parameters, largest components first.
    pub unexcited: Vec<String>,
    /// Windows refused as non-finite.
    pub refused_nonfinite: usize,
    /// Swaps made once the stack was full.
    pub swaps: usize,
}

/// The integral concurrent-learning estimator of the module docs, for `M` inputs and `P`
/// parameters. No heap allocation after construction.
#[derive(Debug, Clone)]
pub struct IclEstimator<const M: usize, const P: usize> {
    settings: ValidIdentification,
    names: [&'static str; P],
    scale: SVector<f64, P>,
    phi: SVector<f64, P>,
    theta_initial: SVector<f64, P>,
    // Integration of the current window.
    int_tau: SVector<f64, M>,
    int_yb: SMatrix<f64, M, P>,
    last_t: Option<f64>,
    next_offer: u64,
    /// The next ramp window end (in `ramp_period`s), see [`IdentificationSettings::ramp_period`].
    next_ramp: u64,
    ring: Vec<Snapshot<M, P>>,
    ring_len: usize,
    ring_head: usize,
    // The stack: scaled regressors and targets.
    windows: Vec<(SMatrix<f64, M, P>, SVector<f64, M>)>,
    s: SMatrix<f64, P, P>,
    b: SVector<f64, P>,
    /// `Σ_i |U_i|²` of the stack (for the residual of [`Self::standard_error`]).
    uu: f64,
    min_eig: f64,
    max_eig: f64,
    gain: SMatrix<f64, P, P>,
    swaps: usize,
    refused: usize,
}

/// Symmetric eigenvalues of a small fixed-size matrix, ascending (through nalgebra's dynamic
/// decomposition: its fixed-size one needs type-level bounds a const-generic `P` cannot give;
/// called on stack changes only, never per step).
fn eigenvalues<const P: usize>(s: &SMatrix<f64, P, P>) -> SVector<f64, P> {
    let d = DMatrix::from_column_slice(P, P, s.as_slice());
    let mut e = SVector::<f64, P>::from_column_slice(d.symmetric_eigenvalues().as_slice());
    e.as_mut_slice().sort_by(f64::total_cmp);
    e
}

/// Relative margin of [`may_exceed`]: far above the round-off of a Cholesky factorisation
/// (failure means `λ_min ≤ ≈ P² ε max aᵢᵢ` for the shifted matrix) and of a symmetric
/// eigenvalue solver (`≈ P ε ‖a‖`), both `≈ 1e-14` of the trace for `P = 7`, and far below any
/// difference between trials that matters.
const EXCEED_MARGIN: f64 = 1e-9;

/// `false` only when the smallest eigenvalue of the symmetric positive semi-definite `a` that
/// [`eigenvalues`] would compute cannot be above `bar`: `a − (bar − δ) I` is then not positive
/// definite (its Cholesky factorisation fails), with `δ = EXCEED_MARGIN · trace(a)` larger than
/// the round-off of both computations. `true` when it may be, or when `a` is not finite.
fn may_exceed<const P: usize>(a: &SMatrix<f64, P, P>, bar: f64) -> bool {
    let trace = a.trace();
    if !(trace.is_finite() && trace > 0.0 && bar.is_finite()) {
        return true;
    }
    let shift = bar - EXCEED_MARGIN * trace;
    // In-place lower Cholesky factor of `a − shift I` (column by column).
    let mut l = *a;
    for j in 0..P {
        let mut d = l[(j, j)] - shift;
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in j + 1..P {
            let mut v = l[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / d;
        }
    }
    true
}

impl<const M: usize, const P: usize> IclEstimator<M, P> {
    /// An estimator starting from the parameters of `model` (the prior), with the parameter
    /// names of `model`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] for bad settings or a non-finite prior.
    pub fn new<S: LinearInParameters<N, M, P>, const N: usize>(
        model: &S,
        settings: &IdentificationSettings,
    ) -> Result<Self> {
        let settings = settings.validate()?;
        let theta0 = model.parameters();
        if let Some((i0, v)) = theta0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(invalid(
                format!("model parameter {}", model.parameter_names()[i0]),
                *v,
                "must be finite",
            ));
        }
        // D = diag(|θ0|), 1 where the prior is 0 (a parameter the model lacks).
        let scale = theta0.map(|v| if v.abs() > 0.0 { v.abs() } else { 1.0 });
        let ring_len = settings.periods_per_window + 1;
        let cap = settings.settings.stack_size;
        Ok(Self {
            settings,
            names: model.parameter_names(),
            scale,
            phi: theta0.component_div(&scale),
            theta_initial: theta0,
            int_tau: SVector::zeros(),
            int_yb: SMatrix::zeros(),
            last_t: None,
            next_offer: 0,
            next_ramp: 0,
            ring: Vec::with_capacity(ring_len),
            ring_len,
            ring_head: 0,
            windows: Vec::with_capacity(cap),
            s: SMatrix::zeros(),
            b: SVector::zeros(),
            uu: 0.0,
            min_eig: 0.0,
            max_eig: 0.0,
            gain: SMatrix::zeros(),
            swaps: 0,
            refused: 0,
        })
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &IdentificationSettings {
        &self.settings.settings
    }

    /// The estimate `θ̂`.
    #[must_use]
    pub fn theta(&self) -> SVector<f64, P> {
        self.phi.component_mul(&self.scale)
    }

    /// The prior `θ_0`.
    #[must_use]
    pub fn theta_initial(&self) -> &SVector<f64, P> {
        &self.theta_initial
    }

    /// Parameter names.
    #[must_use]
    pub fn names(&self) -> &[&'static str; P] {
        &self.names
    }

    /// Windows stored.
    #[must_use]
    pub fn stored(&self) -> usize {
        self.windows.len()
    }

    /// `λ_min` of the stack's information matrix (relative parameters).
    #[must_use]
    pub fn min_eig(&self) -> f64 {
        self.min_eig
    }

    /// Whether the stack excites every parameter: `λ_min > κ λ_max` (with `κ` the gain's
    /// regularisation, at least `P · eps`), i.e. no direction keeps its prior.
    #[must_use]
    pub fn excites_all(&self) -> bool {
        let floor = (self.settings.settings.regularisation).max(P as f64 * f64::EPSILON);
        !self.windows.is_empty() && self.min_eig > floor * self.max_eig
    }

    /// Integrates the step `[t0, t1]` from its two end samples (trapezoid), offers a window
    /// when one ends at `t1`, and advances the estimate by `t1 − t0`; `model` maps the
    /// estimate into the physical set. The first call only sets the start. Non-finite samples
    /// are skipped (counted) and restart the window integration.
    pub fn advance<S: LinearInParameters<N, M, P>, const N: usize>(
        &mut self,
        model: &S,
        t0: f64,
        t1: f64,
        start: &IclSample<M, P>,
        end: &IclSample<M, P>,
    ) {
        let period = self.settings.settings.offer_period;
        if !(start.is_finite() && end.is_finite() && t0.is_finite() && t1 > t0) {
            self.refused += 1;
            self.ring.clear();
            self.ring_head = 0;
            self.last_t = None;
            return;
        }
        if self.last_t.is_none() {
            // The first instant: the window integration starts at t0.
            self.int_tau = SVector::zeros();
            self.int_yb = SMatrix::zeros();
            self.ring.clear();
            self.ring_head = 0;
            {
                self.next_offer = ((t0 / period) - 1e-9).ceil().max(0.0) as u64;
            }
            let ramp = self.settings.settings.ramp_period;
            if ramp > 0.0 {
                // The first ramp instant after t0 (a window needs a length).
                self.next_ramp = ((t0 / ramp) + 1e-6).floor().max(0.0) as u64 + 1;
            }
            self.snapshot_if_due(t0, &start.ya);
        }
        let h = t1 - t0;
        self.int_tau += (start.tau + end.tau) * (0.5 * h);
        self.int_yb += (start.yb + end.yb) * (0.5 * h);
        self.last_t = Some(t1);
        self.snapshot_if_due(t1, &end.ya);
        self.ramp_if_due(t1, &end.ya);
        self.update_estimate(model, h);
    }

    /// With a `ramp_period`: while the first `window` fills, offers the window from the first
    /// snapshot to `t` when `t` is a ramp instant between two offers (an offer instant's ramp
    /// window is offered by [`Self::snapshot_if_due`]).
    fn ramp_if_due(&mut self, t: f64, ya: &SMatrix<f64, M, P>) {
        let s = self.settings.settings;
        let r = s.ramp_period;
        if !(s.ramp_windows && r > 0.0) || self.ring.is_empty() || self.ring.len() >= self.ring_len
        {
            return;
        }
        let due = self.next_ramp as f64 * r;
        if t < due - 1e-6 * r {
            return;
        }
        {
            self.next_ramp = ((t + 1e-6 * r) / r).floor() as u64 + 1;
        }
        let offers = t / s.offer_period;
        if (offers - offers.round()).abs() < 1e-6 {
            return;
        }
        let snap = Snapshot {
            ya: *ya,
            int_tau: self.int_tau,
            int_yb: self.int_yb,
        };
        let old = self.ring[0];
        self.offer_between(&old, &snap);
    }

    /// Pushes a snapshot when `t` is (within round-off of) the next offer instant, and offers
    /// the window that ends there.
    fn snapshot_if_due(&mut self, t: f64, ya: &SMatrix<f64, M, P>) {
        let period = self.settings.settings.offer_period;
        let due = self.next_offer as f64 * period;
        if t < due - 1e-6 * period {
            return;
        }
        {
            self.next_offer = ((t + 1e-6 * period) / period).floor() as u64 + 1;
        }
        let snap = Snapshot {
            ya: *ya,
            int_tau: self.int_tau,
            int_yb: self.int_yb,
        };
        if self.ring.len() < self.ring_len {
            self.ring.push(snap);
            if self.ring.len() < self.ring_len {
                if self.settings.settings.ramp_windows && self.ring.len() >= 2 {
                    // A window from the first snapshot to this one (shorter than `window`).
                    let old = self.ring[0];
                    self.offer_between(&old, &snap);
                }
                return;
            }
        } else {
            self.ring[self.ring_head] = snap;
            self.ring_head = (self.ring_head + 1) % self.ring_len;
        }
        // The oldest snapshot is one window ago.
        let old = self.ring[self.ring_head];
        self.offer_between(&old, &snap);
    }

    /// Offers the window between two snapshots.
    fn offer_between(&mut self, old: &Snapshot<M, P>, snap: &Snapshot<M, P>) {
        let y = (snap.ya - old.ya + snap.int_yb - old.int_yb) * SMatrix::from_diagonal(&self.scale);
        let u = snap.int_tau - old.int_tau;
        self.offer(&y, &u);
    }

    /// Offers a (scaled) window to the stack.
    fn offer(&mut self, y: &SMatrix<f64, M, P>, u: &SVector<f64, M>) {
        if !(y.iter().chain(u.iter()).all(|v| v.is_finite())) {
            self.refused += 1;
            return;
        }
        if y.norm() <= 1e-12 {
            return;
        }
        let yty = y.transpose() * y;
        let ytu = y.transpose() * u;
        if self.windows.len() < self.settings.settings.stack_size {
            self.windows.push((*y, *u));
            self.s += yty;
            self.b += ytu;
            self.uu += u.norm_squared();
        } else {
            let mut best: Option<(usize, f64)> = None;
            for (l, (yl, _)) in self.windows.iter().enumerate() {
                let trial = self.s - yl.transpose() * yl + yty;
                let bar = best.map_or(self.min_eig, |(_, v)| v);
                // Most trials cannot beat the bar: a failed Cholesky factorisation says so
                // for a fraction of the eigenvalues' cost, with the same decision.
                if !may_exceed(&trial, bar) {
                    continue;
                }
                let lmin = eigenvalues(&trial)[0];
                if lmin > bar {
                    best = Some((l, lmin));
                }
            }
            let Some((l, _)) = best else { return };
            let (yl, ul) = self.windows[l];
            self.s += yty - yl.transpose() * yl;
            self.b += ytu - yl.transpose() * ul;
            self.uu += u.norm_squared() - ul.norm_squared();
            self.windows[l] = (*y, *u);
            self.swaps += 1;
        }
        self.refresh_gain();
    }

    /// `λ_min` and `Γ = γ (S + κ λ_max I)⁻¹` after a change of the stack.
    fn refresh_gain(&mut self) {
        // Symmetrise against the round-off of the rank-one updates.
        self.s = (self.s + self.s.transpose()) * 0.5;
        let e = eigenvalues(&self.s);
        self.min_eig = e[0].max(0.0);
        let lmax = e[P - 1].max(0.0);
        self.max_eig = lmax;
        let kappa = (self.settings.settings.regularisation * lmax).max(f64::MIN_POSITIVE);
        let reg = self.s + SMatrix::<f64, P, P>::identity() * kappa;
        self.gain = match reg.cholesky() {
            Some(c) => c.inverse() * self.settings.settings.rate,
            None => SMatrix::zeros(),
        };
    }

    /// `φ += h Γ (b − S φ)` (explicit Euler; `h γ < 1` keeps it monotone), then the
    /// projection of `θ̂ = D φ` onto the physical set.
    fn update_estimate<S: LinearInParameters<N, M, P>, const N: usize>(
        &mut self,
        model: &S,
        h: f64,
    ) {
        if self.windows.is_empty() {
            return;
        }
        let rate = self.settings.settings.rate;
        // Steps longer than 1/γ would overshoot: cap the effective step there.
        let h = h.min(0.5 / rate);
        let step = self.gain * (self.b - self.s * self.phi) * h;
        if step.iter().all(|v| v.is_finite()) {
            self.phi += step;
        }
        let mut theta = self.theta();
        if model.project_physical(&mut theta, self.settings.settings.margin) {
            self.phi = theta.component_div(&self.scale);
        }
    }

    /// The largest standard error of the estimate's relative parameters `φ = D⁻¹ θ̂` on the
    /// stack: `max_j sqrt(σ̂² [(S + κ λ_max I)⁻¹]_jj)` with the residual variance `σ̂² =
    /// Σ_i |U_i − 𝒴̃_i φ|² / (M · stored − P)` (the least-squares formula, windows taken as
    /// independent; the residual from `Σ|U|² − 2 bᵀφ + φᵀ S φ`, clamped at 0). `None` while
    /// the stack has no more rows than parameters, or no gain. O(P²), no allocation.
    #[must_use]
    pub fn standard_error(&self) -> Option<f64> {
        let rows = M * self.windows.len();
        if rows <= P || self.gain.iter().all(|v| *v == 0.0) {
            return None;
        }
        let phi = &self.phi;
        let residual = (self.uu - 2.0 * self.b.dot(phi) + (self.s * phi).dot(phi)).max(0.0);
        let var = residual / (rows - P) as f64;
        let rate = self.settings.settings.rate;
        let worst = (0..P)
            .map(|j| (var * self.gain[(j, j)] / rate).max(0.0).sqrt())
            .fold(0.0, f64::max);
        worst.is_finite().then_some(worst)
    }

    /// The stack's excitation diagnostics (eigen-decomposition; cold path).
    #[must_use]
    pub fn diagnostics(&self) -> StackDiagnostics {
        let eig = DMatrix::from_column_slice(P, P, self.s.as_slice()).symmetric_eigen();
        let lmax = eig.eigenvalues.max().max(0.0);
        let tol = P as f64 * f64::EPSILON * lmax;
        let kappa = self.settings.settings.regularisation * lmax;
        let rank = eig.eigenvalues.iter().filter(|&&v| v > tol).count();
        let mut unexcited = Vec::new();
        for (j, &lambda) in eig.eigenvalues.iter().enumerate() {
            if lambda <= kappa.max(tol) || self.windows.is_empty() {
                let v = eig.eigenvectors.column(j);
                let mut idx: Vec<usize> = (0..P).filter(|&i| v[i].abs() >= 0.1).collect();
                idx.sort_by(|&a, &b| v[b].abs().total_cmp(&v[a].abs()));
                let terms: Vec<String> = idx
                    .iter()
                    .map(|&i| format!("{:+.3} {}", v[i], self.names[i]))
                    .collect();
                unexcited.push(format!("lambda {lambda:.3e}: {}", terms.join(" ")));
            }
        }
        StackDiagnostics {
            stored: self.windows.len(),
            capacity: self.settings.settings.stack_size,
            rank: if self.windows.is_empty() { 0 } else { rank },
            required_rank: P,
            min_eig: self.min_eig,
            max_eig: lmax,
            unexcited,
            refused_nonfinite: self.refused,
            swaps: self.swaps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A positive semi-definite 7 × 7 matrix `Σ yᵢᵀ yᵢ` of `windows` 2 × 7 blocks (rank ≤ 2 ×
    /// windows, so singular ones come up), with entries of very different scales.
    fn stack(entries: &[f64], scales: &[f64; 7]) -> SMatrix<f64, 7, 7> {
        let mut s = SMatrix::<f64, 7, 7>::zeros();
        for w in entries.chunks_exact(14) {
            let y = SMatrix::<f64, 2, 7>::from_fn(|r, c| w[r * 7 + c] * scales[c]);
            s += y.transpose() * y;
        }
        s
    }

    proptest! {
        /// The pruning is sound: whenever `may_exceed` says no, the eigenvalue the swap test
        /// computes is not above the bar — for bars at, just above and just below `λ_min`,
        /// and for singular stacks (bar 0, the clamped `min_eig`).
        #[test]
        fn may_exceed_never_drops_a_trial_that_beats_the_bar(
            entries in prop::collection::vec(-1.0f64..1.0, 14..=14 * 6),
            scales in prop::array::uniform7(prop::sample::select(vec![1e-3, 1.0, 1e2])),
            rel in prop::sample::select(vec![-1e-3, -1e-9, -1e-12, 0.0, 1e-12, 1e-9, 1e-6, 1e-3, 1.0]),
        ) {
            let a = stack(&entries, &scales);
            let lmin = eigenvalues(&a)[0];
            let trace = a.trace();
            for bar in [lmin + rel * trace, lmin.max(0.0), 0.0] {
                if !may_exceed(&a, bar) {
                    prop_assert!(lmin <= bar, "dropped: lmin {lmin:e} > bar {bar:e} (trace {trace:e})");
                }
            }
        }
    }

    /// `standard_error` against the least-squares formula computed from the windows
    /// themselves: the residual summed window by window and `(S + κ λ_max I)⁻¹` by an LU
    /// inverse of the explicit sum; `None` with too few rows; 0 for windows that agree.
    #[test]
    fn the_standard_error_is_the_least_squares_formula_of_the_windows() {
        let model = dynamics::Manipulator::paper();
        let settings = IdentificationSettings {
            rate: 7.0,
            ..IdentificationSettings::default()
        };
        let mut est = IclEstimator::<2, 7>::new(&model, &settings).expect("valid");
        let y = |k: usize| {
            SMatrix::<f64, 2, 7>::from_fn(|r, c| ((k * 14 + r * 7 + c) as f64 * 0.731).sin())
        };
        let phi_true = SVector::<f64, 7>::from_fn(|i, _| 1.0 + 0.1 * i as f64);
        for k in 0..3 {
            est.offer(&y(k), &(y(k) * phi_true));
        }
        assert_eq!(est.standard_error(), None, "6 rows, 7 parameters");
        for k in 3..6 {
            est.offer(&y(k), &(y(k) * phi_true));
        }
        est.phi = phi_true;
        // Agreeing windows: round-off of `Σ|U|² − 2 bᵀφ + φᵀSφ` only, far below any tolerance.
        let agree = est.standard_error().expect("12 rows");
        assert!(agree < 1e-3, "agreeing windows: {agree:e}");
        // Disagreeing windows, and an estimate that is not their fit.
        let noise = |k: usize| {
            SVector::<f64, 2>::new((k as f64).cos() * 0.01, (k as f64 * 1.7).sin() * 0.02)
        };
        let mut est = IclEstimator::<2, 7>::new(&model, &settings).expect("valid");
        for k in 0..9 {
            est.offer(&y(k), &(y(k) * phi_true + noise(k)));
        }
        est.phi = phi_true * 1.01;
        let mut residual = 0.0;
        let mut s = SMatrix::<f64, 7, 7>::zeros();
        for k in 0..9 {
            residual += (y(k) * phi_true + noise(k) - y(k) * est.phi).norm_squared();
            s += y(k).transpose() * y(k);
        }
        let lmax = eigenvalues(&s)[6];
        let inv = (s + SMatrix::<f64, 7, 7>::identity() * (1e-6 * lmax))
            .lu()
            .try_inverse()
            .expect("regular");
        let var = residual / (18 - 7) as f64;
        let expect = (0..7)
            .map(|j| (var * inv[(j, j)]).sqrt())
            .fold(0.0, f64::max);
        let got = est.standard_error().expect("18 rows");
        assert!(expect > 1e-3, "the windows disagree: {expect}");
        assert!((got - expect).abs() < 1e-6 * expect, "{got} vs {expect}");
    }

    /// It prunes what is clearly below: a bar a little above `λ_min` (by more than the margin)
    /// is refused without the eigenvalues, a bar clearly below is let through.
    #[test]
    fn may_exceed_refuses_bars_clearly_above_the_smallest_eigenvalue() {
        let d = SVector::<f64, 7>::from_column_slice(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
        let q = SMatrix::<f64, 7, 7>::from_fn(|i, j| ((i * 7 + j) as f64 * 0.37).sin())
            .qr()
            .q();
        let a = q * SMatrix::from_diagonal(&d) * q.transpose();
        let a = (a + a.transpose()) * 0.5;
        assert!(!may_exceed(&a, 1.0 + 1e-6));
        assert!(!may_exceed(&a, 2.0));
        assert!(may_exceed(&a, 1.0 - 1e-6));
        assert!(may_exceed(&a, 0.0));
        assert!(may_exceed(&(a * f64::NAN), 1.0));
    }
}
