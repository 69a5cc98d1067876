//! A closed loop whose controller's model is identified online ([`Identified`]).
//!
//! The controller (learned or fixed) designs with a model plant. [`Identified`] feeds it,
//! every `model_update_period`, the plant built from the estimate `θ̂` of an
//! [`IclEstimator`]: the feedforward `nu`, `f`, `g` and, for the learned controller, the
//! critic's `F` and `G` (its cached data of stored points are rebuilt). The estimator sees
//! what hardware would give it: the input applied at both ends of every integration step and
//! the state the controller was given there (with measurement noise, if the simulator adds
//! it through `sim::SimSettings::measurement_noise`); it never sees the true parameters, which are passed
//! only to report the relative error.

use dynamics::{ControlAffine, LinearInParameters};
use nalgebra::{DVector, SVector};
use serde::{Deserialize, Serialize};

use crate::controller::{ControlLaw, StageRates};
use crate::error::Result;
use crate::identification::{IclEstimator, IclSample, IdentificationSettings, StackDiagnostics};
use crate::wrap::Around;

/// A loop whose plant model can be replaced while it runs.
pub trait AdaptiveModel<S> {
    /// The model it designs with now.
    fn model(&self) -> &S;
    /// Replaces the model; `w` are the loop's current parameters (for caches built under them).
    ///
    /// # Errors
    /// When the loop cannot rebuild what depends on the model (then the old model stays).
    fn set_model(&mut self, model: S, w: &DVector<f64>) -> Result<()>;

    /// Designs the loop's start policy again on its current model (see
    /// [`crate::Controller::redesign_start`]) and returns whether it changed. Default: a loop
    /// without a designed start changes nothing.
    ///
    /// # Errors
    /// When the design fails on this model (then the old start stays).
    fn redesign_start(&mut self) -> Result<bool> {
        Ok(false)
    }

    /// The start policy's parameters `W0` (as [`crate::ControlLaw::initial_parameters`], but
    /// after any [`AdaptiveModel::redesign_start`]); `None` for a loop without one.
    fn start_parameters(&self) -> Option<&DVector<f64>> {
        None
    }
}

/// One row of `identification.csv` (SPEC §11).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdentificationRow {
    /// Time (s).
    pub t: f64,
    /// The estimate `θ̂`.
    pub theta: Vec<f64>,
    /// `max_i |θ̂_i − θ_i| / |θ_i|` against the true parameters (`None` when unknown).
    pub rel_error: Option<f64>,
    /// `λ_min` of the stack's information matrix (relative parameters).
    pub stack_min_eig: f64,
    /// Windows stored.
    pub stack_stored: usize,
}

/// The identification summary of a run (`metrics.json` `identification`, SPEC §11).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentificationSummary {
    /// Times the controller's model was replaced by the estimate.
    pub model_updates: u64,
    /// Times the start policy was designed again on a new model
    /// ([`IdentificationSettings::redesign_rate`]; 0 without it; 0 when read from a file
    /// written before the setting existed).
    #[serde(default)]
    pub start_redesigns: u64,
    /// When the critic's learning hold was released (s; `None`: never, or no hold).
    pub learning_since_s: Option<f64>,
    /// Parameter names.
    pub names: Vec<String>,
    /// The true parameters (`None` when unknown).
    pub theta_true: Option<Vec<f64>>,
    /// The prior (the nominal model).
    pub theta_initial: Vec<f64>,
    /// The final estimate.
    pub theta_final: Vec<f64>,
    /// `max_i |θ̂_i − θ_i| / |θ_i|` at the end.
    pub rel_error_final: Option<f64>,
    /// First time after which the relative error stays below 1 % (`None`: never).
    pub time_to_1pct_s: Option<f64>,
    /// `λ_min` of the stack at the end.
    pub stack_min_eig: f64,
    /// Windows stored at the end.
    pub stack_stored: usize,
    /// The stack's excitation diagnostics at the end.
    pub stack: StackDiagnostics,
}

/// `max_i |a_i − b_i| / |b_i|` (absolute where `b_i = 0`).
fn max_rel_error<const P: usize>(a: &SVector<f64, P>, b: &SVector<f64, P>) -> f64 {
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| {
            let d = (x - y).abs();
            if y.abs() > 0.0 {
                d / y.abs()
            } else {
                d
            }
        })
        .fold(0.0, f64::max)
}

/// Below this share of the largest parameter, the settle test of the learning hold measures a
/// parameter's motion against `SETTLE_FLOOR · max_j |b_j|` instead of its own magnitude.
const SETTLE_FLOOR: f64 = 1e-3;

/// The settle test's change from `b` to `a`: `max_i |a_i − b_i| / max(|b_i|, SETTLE_FLOOR ·
/// max_j |b_j|)` (absolute when every `b_j = 0`). A parameter whose true value is 0 (a
/// friction the plant does not have) is estimated near 0, where its own magnitude would make
/// any motion of round-off size "large" and hold the learning for ever; measured against the
/// scale of the whole parameter vector it settles as the others do.
fn settle_change<const P: usize>(a: &SVector<f64, P>, b: &SVector<f64, P>) -> f64 {
    let floor = SETTLE_FLOOR * b.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| {
            let d = (x - y).abs();
            let scale = y.abs().max(floor);
            if scale > 0.0 {
                d / scale
            } else {
                d
            }
        })
        .fold(0.0, f64::max)
}

/// What the last evaluation of the inner loop saw and applied.
#[derive(Debug, Clone, Copy)]
struct Seen<const N: usize, const M: usize> {
    t: f64,
    x: SVector<f64, N>,
    u: SVector<f64, M>,
}

/// A closed loop `C` (model `S`) whose model is identified online (module docs). `P`
/// parameters.
#[derive(Debug, Clone)]
pub struct Identified<C, S, const N: usize, const M: usize, const P: usize> {
    inner: C,
    template: S,
    estimator: IclEstimator<M, P>,
    theta_true: Option<SVector<f64, P>>,
    /// Bumped when the model changes (part of the evaluation epoch).
    version: u64,
    /// Start redesigns ([`IdentificationSettings::redesign_rate`]).
    redesigns: u64,
    next_model_update: u64,
    model_theta: SVector<f64, P>,
    step_t: Option<f64>,
    awaiting_start: bool,
    start: Option<Seen<N, M>>,
    last: Option<Seen<N, M>>,
    next_row: u64,
    row_period: f64,
    history: Vec<IdentificationRow>,
    below_1pct_since: Option<f64>,
    /// Estimates every `settle_time / SETTLE_SLOTS` (the learning hold's memory).
    settle_ring: [Option<SVector<f64, P>>; SETTLE_SLOTS + 1],
    settle_head: usize,
    next_settle: u64,
    /// When the learning hold was released (`None`: still held, or no hold).
    learning_since: Option<f64>,
    /// The plant's actuator limits: the estimator integrates the commanded input clipped to
    /// them (what the plant receives), `None` the commanded input as it is.
    input_limit: Option<SVector<f64, M>>,
}

/// Snapshots of the estimate over the settle time of the learning hold.
const SETTLE_SLOTS: usize = 10;

impl<C, S, const N: usize, const M: usize, const P: usize> Identified<C, S, N, M, P>
where
    C: ControlLaw<N, M> + AdaptiveModel<S>,
    S: LinearInParameters<N, M, P> + ControlAffine<N, M> + Clone,
{
    /// Wraps `inner`; the estimator starts from `inner`'s model. `theta_true` (simulation
    /// only) is used for the reported error, never by the loop. `row_period` (s) spaces the
    /// history rows (`identification.csv`), `horizon` (s) sizes their storage.
    ///
    /// # Errors
    /// As [`IclEstimator::new`]; [`crate::Error::InvalidSetting`] for a bad `row_period`.
    pub fn new(
        inner: C,
        settings: &IdentificationSettings,
        theta_true: Option<SVector<f64, P>>,
        row_period: f64,
        horizon: f64,
    ) -> Result<Self> {
        if !(row_period.is_finite() && row_period > 0.0) {
            return Err(crate::error::invalid(
                "identification row period",
                row_period,
                "must be finite and > 0 (s)",
            ));
        }
        let template = inner.model().clone();
        let estimator = IclEstimator::new(&template, settings)?;
        let rows = if horizon.is_finite() && horizon > 0.0 {
            let n = ((horizon / row_period).ceil() as usize).saturating_add(2);
            n.min(10_000_000)
        } else {
            0
        };
        Ok(Self {
            model_theta: template.parameters(),
            inner,
            template,
            estimator,
            theta_true,
            version: 0,
            redesigns: 0,
            next_model_update: 0,
            step_t: None,
            awaiting_start: false,
            start: None,
            last: None,
            next_row: 0,
            row_period,
            history: Vec::with_capacity(rows),
            below_1pct_since: None,
            settle_ring: [None; SETTLE_SLOTS + 1],
            settle_head: 0,
            next_settle: 0,
            learning_since: if settings.hold_learning {
                None
            } else {
                Some(0.0)
            },
            input_limit: None,
        })
    }

    /// Sets the plant's actuator limits (one per input, as `sim::SimSettings::input_limit`):
    /// the estimator then integrates the input the plant receives, the commanded one clipped
    /// to `[−limit_i, limit_i]`, not the commanded one (which the plant never saw while it
    /// saturated). `None`: no limit.
    ///
    /// # Errors
    /// [`crate::Error::DimensionMismatch`] for a length other than `M`,
    /// [`crate::Error::InvalidSetting`] (`input_limit[i]`, 1-based) for an entry that is not
    /// finite and > 0.
    pub fn with_input_limit(mut self, limit: Option<&[f64]>) -> Result<Self> {
        self.input_limit = match limit {
            None => None,
            Some(l) => {
                crate::error::check_len(
                    (
                        crate::Field::key("input_limit"),
                        "input_limit (one limit per input)",
                    ),
                    M,
                    l.len(),
                )?;
                if let Some(i) = l.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
                    return Err(crate::error::invalid(
                        crate::Field::entry("input_limit", i + 1),
                        l[i],
                        "must be finite and > 0",
                    ));
                }
                Some(SVector::from_column_slice(l))
            }
        };
        Ok(self)
    }

    /// `u` as the plant receives it: clipped to the actuator limits (a NaN passes through).
    fn applied(&self, u: SVector<f64, M>) -> SVector<f64, M> {
        match &self.input_limit {
            None => u,
            Some(l) => u.zip_map(l, |v, l| if v.abs() > l { l.copysign(v) } else { v }),
        }
    }

    /// The wrapped loop.
    pub fn inner(&self) -> &C {
        &self.inner
    }

    /// The estimator.
    pub fn estimator(&self) -> &IclEstimator<M, P> {
        &self.estimator
    }

    /// The history rows recorded so far.
    pub fn history(&self) -> &[IdentificationRow] {
        &self.history
    }

    /// The summary for `metrics.json`.
    #[must_use]
    pub fn summary(&self) -> IdentificationSummary {
        let theta = self.estimator.theta();
        let rel = self.theta_true.map(|tt| max_rel_error(&theta, &tt));
        IdentificationSummary {
            model_updates: self.version,
            start_redesigns: self.redesigns,
            learning_since_s: self
                .learning_since
                .filter(|_| self.estimator.settings().hold_learning),
            names: self
                .estimator
                .names()
                .iter()
                .map(|s| (*s).to_string())
                .collect(),
            theta_true: self.theta_true.map(|v| v.iter().copied().collect()),
            theta_initial: self.estimator.theta_initial().iter().copied().collect(),
            theta_final: theta.iter().copied().collect(),
            rel_error_final: rel,
            time_to_1pct_s: self.below_1pct_since,
            stack_min_eig: self.estimator.min_eig(),
            stack_stored: self.estimator.stored(),
            stack: self.estimator.diagnostics(),
        }
    }

    /// Whether the critic may learn (the hold of
    /// [`IdentificationSettings::hold_learning`] released).
    #[must_use]
    pub fn learning(&self) -> bool {
        self.learning_since.is_some()
    }

    /// When the learning hold was released (s).
    #[must_use]
    pub fn learning_since(&self) -> Option<f64> {
        self.learning_since
    }

    /// Releases the learning hold once the stack excites every parameter and the estimate
    /// has moved by less than the settle tolerance over the settle time.
    fn update_hold(&mut self, t: f64) {
        if self.learning_since.is_some() {
            return;
        }
        let s = self.estimator.settings();
        let period = s.settle_time / SETTLE_SLOTS as f64;
        let due = self.next_settle as f64 * period;
        if t < due - 1e-6 * period {
            return;
        }
        {
            self.next_settle = ((t + 1e-6 * period) / period).floor() as u64 + 1;
        }
        let theta = self.estimator.theta();
        self.settle_ring[self.settle_head] = Some(theta);
        self.settle_head = (self.settle_head + 1) % (SETTLE_SLOTS + 1);
        // The oldest entry is one settle time ago.
        let settled = self.settle_ring[self.settle_head]
            .is_some_and(|old| settle_change(&theta, &old) < s.settle_tolerance);
        if settled && self.estimator.excites_all() {
            self.learning_since = Some(t);
        }
    }

    /// The weights' rate while the learning is held: 0, or with a `redesign_rate` `r`,
    /// `−r (W − W0)` towards the start designed on the current model.
    fn held_rate(&self, w: &DVector<f64>, out: &mut DVector<f64>) {
        let rate = self.estimator.settings().redesign_rate;
        match self.inner.start_parameters() {
            Some(w0) if rate > 0.0 && w0.len() == w.len() && out.len() == w.len() => {
                for ((o, wi), si) in out.iter_mut().zip(w.iter()).zip(w0.iter()) {
                    *o = -rate * (wi - si);
                }
            }
            _ => out.fill(0.0),
        }
    }

    fn sample(&self, s: &Seen<N, M>) -> IclSample<M, P> {
        IclSample::of(&self.template, &s.x, &s.u)
    }

    fn record_row(&mut self, t: f64) {
        let due = self.next_row as f64 * self.row_period;
        if t < due - 1e-6 * self.row_period {
            return;
        }
        {
            self.next_row = ((t + 1e-6 * self.row_period) / self.row_period).floor() as u64 + 1;
        }
        let theta = self.estimator.theta();
        let rel = self.theta_true.map(|tt| max_rel_error(&theta, &tt));
        match rel {
            Some(r) if r < 0.01 => {
                if self.below_1pct_since.is_none() {
                    self.below_1pct_since = Some(t);
                }
            }
            _ => self.below_1pct_since = None,
        }
        if self.history.len() < self.history.capacity() {
            self.history.push(IdentificationRow {
                t,
                theta: theta.iter().copied().collect(),
                rel_error: rel,
                stack_min_eig: self.estimator.min_eig(),
                stack_stored: self.estimator.stored(),
            });
        }
    }
}

impl<C, S, const N: usize, const M: usize, const P: usize> Around<N, M>
    for Identified<C, S, N, M, P>
where
    C: ControlLaw<N, M> + AdaptiveModel<S>,
    S: LinearInParameters<N, M, P> + ControlAffine<N, M> + Clone,
{
    type Inner = C;

    fn inner(&self) -> &C {
        &self.inner
    }

    fn inner_mut(&mut self) -> &mut C {
        &mut self.inner
    }

    fn parameter_rate(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> Result<()> {
        self.inner.parameter_rate(t, x, w, out)?;
        if !self.learning() {
            self.held_rate(w, out);
        }
        Ok(())
    }

    /// The inner loop's rates; the input and state at the step's two ends go to the
    /// estimator (the first evaluation at the step's start time, and the last one before the
    /// next step: the end point).
    fn rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> Result<StageRates<M>> {
        let r = self.inner.rates(t, x, w, wdot)?;
        if !self.learning() {
            self.held_rate(w, wdot);
        }
        let seen = Seen {
            t,
            x: *x,
            u: self.applied(r.control.u),
        };
        if self.awaiting_start {
            self.awaiting_start = false;
            if self.step_t.is_some_and(|s| s.to_bits() == t.to_bits()) {
                self.start = Some(seen);
            }
        }
        self.last = Some(seen);
        Ok(r)
    }

    fn evaluation_epoch(&self) -> Option<u64> {
        self.inner
            .evaluation_epoch()
            .map(|e| e.wrapping_add(self.version.wrapping_mul(1 << 32)))
    }

    /// Integrates the step that just ended into the estimator, updates the model when due,
    /// then lets the inner loop prepare the next step (the recorder sees the new model).
    fn before_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<()> {
        // The end of the previous step: the last evaluation if it was at (t, x), else now.
        let end = match self.last {
            Some(s) if s.t.to_bits() == t.to_bits() && s.x == *x => s,
            _ => {
                let u = self.inner.control(t, x, w)?.u;
                Seen {
                    t,
                    x: *x,
                    u: self.applied(u),
                }
            }
        };
        if let (Some(t0), Some(start)) = (self.step_t, self.start) {
            let (a, b) = (self.sample(&start), self.sample(&end));
            self.estimator.advance(&self.template, t0, t, &a, &b);
        }
        let period = self.estimator.settings().model_update_period;
        let due = self.next_model_update as f64 * period;
        if t >= due - 1e-6 * period {
            {
                self.next_model_update = ((t + 1e-6 * period) / period).floor() as u64 + 1;
            }
            let theta = self.estimator.theta();
            let tol = self.estimator.settings().model_tolerance;
            if max_rel_error(&theta, &self.model_theta) > tol {
                if let Ok(model) = self.template.with_parameters(&theta) {
                    if self.inner.set_model(model, w).is_ok() {
                        self.model_theta = theta;
                        self.version = self.version.wrapping_add(1);
                        // A start that fails to design on this model stays as it was.
                        // Only on an estimate the data pins down (standard error within
                        // `redesign_tolerance`), and a start that fails to design on this
                        // model stays as it was.
                        let s = self.estimator.settings();
                        if s.redesign_rate > 0.0
                            && !self.learning()
                            && self
                                .estimator
                                .standard_error()
                                .is_some_and(|e| e <= s.redesign_tolerance)
                            && self.inner.redesign_start().unwrap_or(false)
                        {
                            self.redesigns += 1;
                        }
                    }
                }
            }
        }
        let held = !self.learning();
        self.update_hold(t);
        if held && self.learning() {
            // The end point's rates were computed with the hold on: not reusable.
            self.version = self.version.wrapping_add(1);
        }
        self.record_row(t);
        // While learning is held, so is the recorder (hold_recording): points recorded under
        // the wrong model come from a region the identified loop never revisits.
        if self.learning() || !self.estimator.settings().hold_recording {
            self.inner.before_step(t, x, w)?;
        }
        // The next step starts from the end point unless the first stage re-evaluates it.
        self.step_t = Some(t);
        self.start = Some(end);
        self.awaiting_start = true;
        Ok(())
    }
}

impl<S, R, B, const N: usize, const M: usize, const D: usize> AdaptiveModel<S>
    for crate::Controller<S, R, B, N, M, D>
where
    S: ControlAffine<N, M> + Clone,
    R: dynamics::Reference<N>,
    B: critic::Basis<D>,
{
    fn model(&self) -> &S {
        self.problem().plant()
    }

    fn set_model(&mut self, model: S, w: &DVector<f64>) -> Result<()> {
        crate::Controller::set_model(self, model, w)
    }

    fn redesign_start(&mut self) -> Result<bool> {
        crate::Controller::redesign_start(self)
    }

    fn start_parameters(&self) -> Option<&DVector<f64>> {
        Some(self.initial_weights())
    }
}

impl<C: AdaptiveModel<S>, S> AdaptiveModel<S> for crate::Fixed<C> {
    fn model(&self) -> &S {
        self.0.model()
    }

    fn set_model(&mut self, model: S, w: &DVector<f64>) -> Result<()> {
        self.0.set_model(model, w)
    }

    /// A fixed policy keeps its start: it is never redesigned.
    fn redesign_start(&mut self) -> Result<bool> {
        Ok(false)
    }
}

impl<R: dynamics::Reference<4>> AdaptiveModel<dynamics::Manipulator>
    for crate::ComputedTorquePd<R>
{
    fn model(&self) -> &dynamics::Manipulator {
        self.problem().plant()
    }

    fn set_model(&mut self, model: dynamics::Manipulator, _w: &DVector<f64>) -> Result<()> {
        self.problem_mut().set_plant(model);
        Ok(())
    }
}

impl<C, S, const N: usize, const M: usize, const P: usize> AdaptiveModel<S>
    for Identified<C, S, N, M, P>
where
    C: ControlLaw<N, M> + AdaptiveModel<S>,
    S: LinearInParameters<N, M, P> + ControlAffine<N, M> + Clone,
{
    fn model(&self) -> &S {
        self.inner.model()
    }

    fn set_model(&mut self, model: S, w: &DVector<f64>) -> Result<()> {
        self.inner.set_model(model, w)
    }

    fn redesign_start(&mut self) -> Result<bool> {
        self.inner.redesign_start()
    }

    fn start_parameters(&self) -> Option<&DVector<f64>> {
        self.inner.start_parameters()
    }
}

#[cfg(test)]
mod tests {
    use super::{max_rel_error, settle_change, SETTLE_FLOOR};
    use nalgebra::SVector;

    #[test]
    fn a_parameter_near_zero_settles_against_the_vector_scale() {
        // The arm's masses near 1 and a Coulomb friction estimated at 1e-9 that moves by
        // 1e-8: relative to itself that is a change of 10, against the vector's scale 1e-5.
        let old = SVector::<f64, 3>::new(1.0, 0.5, 1e-9);
        let new = SVector::<f64, 3>::new(1.0, 0.5, 1.1e-8);
        assert!(max_rel_error(&new, &old) > 9.0);
        let c = settle_change(&new, &old);
        assert!((c - 1e-8 / SETTLE_FLOOR).abs() < 1e-18, "{c:e}");
        // Parameters above the floor are measured against themselves, as before.
        let moved = SVector::<f64, 3>::new(1.02, 0.5, 1e-9);
        assert!((settle_change(&moved, &old) - 0.02).abs() < 1e-12);
        assert!((settle_change(&moved, &old) - max_rel_error(&moved, &old)).abs() < 1e-12);
        // An all-zero vector: the absolute change, the largest entry's (the mass 1.0).
        let zero = SVector::<f64, 3>::zeros();
        assert!((settle_change(&new, &zero) - 1.0).abs() < 1e-15);
    }
}
