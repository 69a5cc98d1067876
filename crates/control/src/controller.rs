//! The learned controller and the trait it shares with fixed-policy baselines.

use critic::{Basis, BufferDiagnostics, CostUndefined, Critic, Problem};
use dynamics::{ControlAffine, Reference};
use nalgebra::{DVector, SVector};

use crate::cost::RunningCost;
use crate::error::{Error, Result};
use crate::initial::{lqr_design, project_value, Linearise};
use crate::problem::{split, TrackingProblem};
use crate::settings::{ControllerSettings, InitialWeights};

/// Span (s) of the reference sampled by the least-squares LQR projection (non-paper bases).
pub const PROJECTION_SPAN: f64 = 20.0;

/// Buffer diagnostics are recomputed at most this often (s) in the `Reevaluated` reading,
/// whose regressors depend on `W`; otherwise only when the buffer changed.
pub const DIAGNOSTICS_PERIOD: f64 = 0.1;

/// The input at one point: `u = mu + nu`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Control<const M: usize> {
    /// Plant input `u` (M).
    pub u: SVector<f64, M>,
    /// Learned (or feedback) part `mu = u − nu`, the input the running cost sees.
    pub mu: SVector<f64, M>,
    /// Feedforward `nu(x_r)`.
    pub nu: SVector<f64, M>,
}

/// What one evaluation of the closed loop's right-hand side gives at `(t, x, w)` (one RK4
/// stage, [`ClosedLoop::rates`]); `wdot` goes to the caller's buffer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageRates<const N: usize, const M: usize> {
    /// The input at the point.
    pub control: Control<M>,
    /// The plant rate `xdot = f(x) + g(x) u`.
    pub xdot: SVector<f64, N>,
    /// The running cost `r(eta, mu, t)` when it was evaluated (always for a learner, whose
    /// undefined cost is an error of [`ClosedLoop::rates`]); `None`: not evaluated.
    pub theta: Option<f64>,
    /// `|Y|²` of the current point when the loop computed it (a learner's critic does), for
    /// [`ClosedLoop::check_step_with`]; `None`: not known.
    pub y_norm2: Option<f64>,
    /// `x_r(t)` when the loop computed it; `None`: not computed.
    pub reference: Option<SVector<f64, N>>,
}

/// [`ClosedLoop::rates`] from the separate methods, in the order the simulator has always
/// called them: [`control`](ClosedLoop::control), for a learner
/// [`running_cost`](ClosedLoop::running_cost), [`parameter_rate`](ClosedLoop::parameter_rate),
/// [`plant_rate`](ClosedLoop::plant_rate).
fn separate_rates<C, const N: usize, const M: usize>(
    cl: &mut C,
    t: f64,
    x: &SVector<f64, N>,
    w: &DVector<f64>,
    wdot: &mut DVector<f64>,
) -> Result<StageRates<N, M>>
where
    C: ClosedLoop<N, M> + ?Sized,
{
    let control = cl.control(t, x, w)?;
    let theta = if cl.learns() {
        Some(cl.running_cost(t, x, &control.mu)?)
    } else {
        None
    };
    cl.parameter_rate(t, x, w, wdot)?;
    Ok(StageRates {
        control,
        xdot: cl.plant_rate(x, &control.u),
        theta,
        y_norm2: None,
        reference: None,
    })
}

/// `Err(NonFinite)` for a non-finite time (`what = "time"`) or state component.
fn check_state<const N: usize>(t: f64, x: &SVector<f64, N>) -> Result<()> {
    if !t.is_finite() {
        return Err(Error::NonFinite {
            what: "time".into(),
            index: 0,
            time: t,
        });
    }
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i0) => Err(Error::NonFinite {
            what: "state".into(),
            index: i0 + 1,
            time: t,
        }),
    }
}

/// A cheap summary of the experience buffer for the trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BufferStatus {
    /// Stored points.
    pub stored: usize,
    /// Numerical rank of `B`.
    pub rank_b: usize,
    /// Numerical rank of `BᵀB` / `B Bᵀ` as the critic reports it.
    pub rank_bbt: usize,
    /// The rank the method requires (the number of features).
    pub required_rank: usize,
    /// Smallest singular value of `B` (0 while empty).
    pub sigma_min: f64,
}

/// A closed loop the simulator can integrate: the plant, the reference, a (possibly learning)
/// policy with parameters `w` (integrated by the simulator together with `x`), and the running
/// cost it is judged by. Implemented by [`Controller`] and the baselines; users can add their
/// own. All per-step methods take `&mut self` so that implementations can keep workspaces.
pub trait ClosedLoop<const N: usize, const M: usize> {
    /// Number of parameters `w` (0 for a fixed policy without parameters).
    fn parameter_count(&self) -> usize;
    /// `w(0)`.
    fn initial_parameters(&self) -> DVector<f64>;
    /// `x_r(t)`.
    fn reference(&self, t: f64) -> SVector<f64, N>;
    /// `xdot = f(x) + g(x) u`.
    fn plant_rate(&self, x: &SVector<f64, N>, u: &SVector<f64, M>) -> SVector<f64, N>;
    /// The input at `(t, x)` with parameters `w`.
    ///
    /// # Errors
    /// Implementation-defined (e.g. the feedforward is undefined).
    fn control(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<Control<M>>;
    /// `wdot` into `out` (length [`parameter_count`](Self::parameter_count)); zero by default.
    ///
    /// # Errors
    /// Implementation-defined; a learner reports [`critic::Error::CostUndefined`] when the
    /// cost is undefined at the point.
    fn parameter_rate(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> Result<()> {
        let _ = (t, x, w);
        out.fill(0.0);
        Ok(())
    }
    /// The whole right-hand side at `(t, x, w)`: `wdot` into `wdot` (length
    /// [`parameter_count`](Self::parameter_count)) and the rest in [`StageRates`]. This is what
    /// the simulator calls at every RK4 stage and end point.
    ///
    /// Provided: [`control`](Self::control), for a learner
    /// [`running_cost`](Self::running_cost) (an undefined cost is
    /// [`Error::CostUndefined`]), [`parameter_rate`](Self::parameter_rate) and
    /// [`plant_rate`](Self::plant_rate), in that order. Override it to share the work of one
    /// point (as [`Controller`] does: one critic evaluation gives `mu`, `Theta`, `|Y|²` and
    /// `wdot`); an override must give the values and the errors of the provided version.
    ///
    /// # Errors
    /// The first error of the calls above.
    fn rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> Result<StageRates<N, M>> {
        separate_rates(self, t, x, w, wdot)
    }
    /// A token of the state, other than `(t, x, w)`, that [`rates`](Self::rates) depends on
    /// (e.g. the experience buffer): it must change whenever that state changes. The simulator
    /// reuses the rates of a step's end point as the next step's first stage (same `t`, `x`,
    /// `w`) only if the token is `Some` and unchanged across [`before_step`](Self::before_step)
    /// and everything between. Provided: `None` (unknown: never reused).
    fn evaluation_epoch(&self) -> Option<u64> {
        None
    }
    /// Called at the start of every step, before its stages (the recorder's offer, when due).
    ///
    /// # Errors
    /// Implementation-defined.
    fn before_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<()> {
        let _ = (t, x, w);
        Ok(())
    }
    /// Checks that an explicit step of `dt` (s) is stable for the parameter law.
    ///
    /// # Errors
    /// [`critic::Error::StepTooLarge`] (wrapped) when it is not.
    fn check_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>, dt: f64) -> Result<()> {
        let _ = (t, x, w, dt);
        Ok(())
    }
    /// [`check_step`](Self::check_step) when `|Y|²` at `(t, x, w)` may already be known (from
    /// [`StageRates::y_norm2`] of the same point). Provided: ignores `y_norm2` and calls
    /// `check_step`.
    ///
    /// # Errors
    /// As [`check_step`](Self::check_step).
    fn check_step_with(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        dt: f64,
        y_norm2: Option<f64>,
    ) -> Result<()> {
        let _ = y_norm2;
        self.check_step(t, x, w, dt)
    }
    /// The running cost the loop is judged by.
    fn cost(&self) -> &RunningCost<N, M>;
    /// `r(eta, mu, t)` at `x`, with `eta = [x − x_r(t); x_r(t)]`.
    ///
    /// # Errors
    /// [`CostUndefined`] when a barrier is crossed.
    fn running_cost(
        &self,
        t: f64,
        x: &SVector<f64, N>,
        mu: &SVector<f64, M>,
    ) -> std::result::Result<f64, CostUndefined> {
        let x_r = self.reference(t);
        self.cost().evaluate(&(x - x_r), &x_r, mu, t)
    }
    /// Whether `w` changes (a learner ends its run at a barrier crossing; a fixed policy goes on).
    fn learns(&self) -> bool;
    /// Buffer summary for the trace (cached; see the implementation). `None` without a buffer.
    fn buffer_status(&mut self, t: f64, w: &DVector<f64>) -> Option<BufferStatus> {
        let _ = (t, w);
        None
    }
    /// Full buffer diagnostics with parameters `w`. `None` without a buffer.
    fn buffer_diagnostics(&mut self, w: &DVector<f64>) -> Option<Result<BufferDiagnostics>> {
        let _ = w;
        None
    }
    /// Swaps made by the recorder so far. `None` without a buffer.
    fn buffer_swaps(&self) -> Option<usize> {
        None
    }
    /// Capacity of the buffer. `None` without a buffer.
    fn buffer_capacity(&self) -> Option<usize> {
        None
    }
    /// RMS of the Bellman residuals over the stored points at `w`. `None` without a buffer.
    fn hjb_residual_rms(&mut self, w: &DVector<f64>) -> Option<Result<f64>> {
        let _ = w;
        None
    }
    /// The replay reading, if the loop learns from a buffer.
    fn replay(&self) -> Option<critic::Replay> {
        None
    }
    /// The recorder, if the loop learns from a buffer.
    fn recorder(&self) -> Option<critic::RecorderKind> {
        None
    }
}

/// The cold-path methods of [`ClosedLoop`] (`learns` and the buffer's diagnostics) of a
/// wrapper that only forwards them to its field `$inner`.
macro_rules! forward_diagnostics {
    ($inner:ident) => {
        fn learns(&self) -> bool {
            self.$inner.learns()
        }

        fn buffer_status(
            &mut self,
            t: f64,
            w: &nalgebra::DVector<f64>,
        ) -> Option<$crate::controller::BufferStatus> {
            self.$inner.buffer_status(t, w)
        }

        fn buffer_diagnostics(
            &mut self,
            w: &nalgebra::DVector<f64>,
        ) -> Option<$crate::error::Result<critic::BufferDiagnostics>> {
            self.$inner.buffer_diagnostics(w)
        }

        fn buffer_swaps(&self) -> Option<usize> {
            self.$inner.buffer_swaps()
        }

        fn buffer_capacity(&self) -> Option<usize> {
            self.$inner.buffer_capacity()
        }

        fn hjb_residual_rms(
            &mut self,
            w: &nalgebra::DVector<f64>,
        ) -> Option<$crate::error::Result<f64>> {
            self.$inner.hjb_residual_rms(w)
        }

        fn replay(&self) -> Option<critic::Replay> {
            self.$inner.replay()
        }

        fn recorder(&self) -> Option<critic::RecorderKind> {
            self.$inner.recorder()
        }
    };
}
pub(crate) use forward_diagnostics;

/// The prescribed-performance adaptive-critic tracking controller: plant, reference, running
/// cost, basis, buffer and update law, and the weights `W`.
///
/// For a discrete-time loop (hardware): [`Controller::u`] then [`Controller::update`] each
/// period, without heap allocation. For simulation: the [`ClosedLoop`] implementation, where
/// the simulator owns `W`.
pub struct Controller<S, R, B, const N: usize, const M: usize, const D: usize>
where
    B: Basis<D>,
{
    problem: TrackingProblem<S, R, N, M, D>,
    critic: Critic<B, D, M>,
    settings: ControllerSettings,
    w: DVector<f64>,
    w0: DVector<f64>,
    wdot: DVector<f64>,
    /// Index `k` of the next recording instant `k * record_period`.
    next_record: u64,
    buffer_changed: bool,
    /// Bumped whenever the buffer may have changed ([`ClosedLoop::evaluation_epoch`]).
    epoch: u64,
    status: Option<(f64, BufferStatus)>,
}

/// The paper's manipulator controller (4 states, 2 inputs, the paper's basis).
pub type ManipulatorController = Controller<
    dynamics::Manipulator,
    dynamics::PaperReference,
    critic::PolynomialBasis<8>,
    4,
    2,
    8,
>;

impl ManipulatorController {
    /// The paper's plant, reference and basis with `settings`.
    ///
    /// # Errors
    /// As [`Controller::new`].
    pub fn paper(settings: &ControllerSettings) -> Result<Self> {
        Controller::new(
            dynamics::Manipulator::paper(),
            dynamics::PaperReference,
            critic::PolynomialBasis::<8>::paper(),
            settings,
        )
    }
}

impl<S, R, B, const N: usize, const M: usize, const D: usize> Controller<S, R, B, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
    B: Basis<D>,
{
    /// Validates `settings` against the sizes and builds the controller; computes `W0`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] (`D != 2N`, a settings vector or `W0` of the wrong
    /// length), [`Error::InvalidSetting`], and the wrapped errors of the critic (law, buffer,
    /// CARE) and of `ppf`.
    pub fn new(plant: S, reference: R, basis: B, settings: &ControllerSettings) -> Result<Self>
    where
        S: Linearise<N, M>,
    {
        let valid = settings.validate::<N, M>()?;
        let w0 = match &settings.initial_weights {
            InitialWeights::Zero => DVector::zeros(basis.len()),
            InitialWeights::Given(w) => DVector::from_column_slice(w),
            InitialWeights::Lqr { .. } | InitialWeights::LqrPp { .. } => {
                match lqr_design(&plant, &valid)? {
                    Some((_, p)) => project_value(&basis, &reference, &p, PROJECTION_SPAN)?,
                    None => DVector::zeros(basis.len()),
                }
            }
        };
        if w0.len() != basis.len() {
            return Err(Error::DimensionMismatch {
                what: "initial weights".into(),
                expected: basis.len(),
                got: w0.len(),
            });
        }
        let problem = TrackingProblem::new(plant, reference, valid.cost().clone())?;
        let n = basis.len();
        let mut critic = Critic::new(basis, settings.law.clone(), settings.buffer, *valid.r())?;
        critic.set_anchor(&w0)?;
        Ok(Self {
            problem,
            critic,
            settings: settings.clone(),
            w: w0.clone(),
            w0,
            wdot: DVector::zeros(n),
            next_record: 0,
            buffer_changed: true,
            epoch: 0,
            status: None,
        })
    }

    /// The tracking problem (plant, reference, cost).
    pub fn problem(&self) -> &TrackingProblem<S, R, N, M, D> {
        &self.problem
    }

    /// The critic (basis, law, buffer).
    pub fn critic(&self) -> &Critic<B, D, M> {
        &self.critic
    }

    /// The settings it was built with.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// Current weights `W` of the discrete-time loop.
    pub fn weights(&self) -> &DVector<f64> {
        &self.w
    }

    /// `W0`.
    pub fn initial_weights(&self) -> &DVector<f64> {
        &self.w0
    }

    /// Sets `W` of the discrete-time loop.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a wrong length.
    pub fn set_weights(&mut self, w: &DVector<f64>) -> Result<()> {
        if w.len() != self.w.len() {
            return Err(Error::DimensionMismatch {
                what: "weights".into(),
                expected: self.w.len(),
                got: w.len(),
            });
        }
        self.w.copy_from(w);
        Ok(())
    }

    /// Replaces the plant model the controller designs with (feedforward `nu`, the critic's
    /// `F` and `G`): the critic's cached data of the stored points are rebuilt with it under
    /// the weights `w`, and the loop's evaluation epoch changes.
    ///
    /// # Errors
    /// As [`Critic::refresh_slot_cache`] (then the previous model is kept, its cache rebuilt).
    pub fn set_model(&mut self, plant: S, w: &DVector<f64>) -> Result<()>
    where
        S: Clone,
    {
        let old = self.problem.plant().clone();
        self.problem.set_plant(plant);
        self.epoch = self.epoch.wrapping_add(1);
        if let Err(e) = self.critic.refresh_slot_cache(&self.problem, w) {
            self.problem.set_plant(old);
            self.critic.refresh_slot_cache(&self.problem, w)?;
            return Err(e.into());
        }
        Ok(())
    }

    /// The input `u = mu + nu` at `(t, x)` with weights `w`.
    ///
    /// # Errors
    /// [`Error::Dynamics`] if the feedforward is undefined; [`Error::NonFinite`] for a
    /// non-finite input.
    pub fn control_with(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
    ) -> Result<Control<M>> {
        check_state(t, x)?;
        let eta = self.problem.eta(t, x);
        let g = self.problem.input(&eta);
        let mu = self.critic.policy(&eta, &g, w)?;
        let (_, x_r) = split::<N, D>(&eta);
        let nu = self.problem.feedforward(&x_r)?;
        let u = mu + nu;
        if let Some(i0) = u.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "control".into(),
                index: i0 + 1,
                time: t,
            });
        }
        Ok(Control { u, mu, nu })
    }

    /// The input `u(t, x)` of the discrete-time loop (current `W`). No heap allocation.
    ///
    /// # Errors
    /// As [`Controller::control_with`].
    pub fn u(&mut self, t: f64, x: &SVector<f64, N>) -> Result<SVector<f64, M>> {
        check_state(t, x)?;
        let eta = self.problem.eta(t, x);
        let g = self.problem.input(&eta);
        let mu = self.critic.policy(&eta, &g, &self.w)?;
        let (_, x_r) = split::<N, D>(&eta);
        let u = mu + self.problem.feedforward(&x_r)?;
        match u.iter().position(|v| !v.is_finite()) {
            Some(i0) => Err(Error::NonFinite {
                what: "control".into(),
                index: i0 + 1,
                time: t,
            }),
            None => Ok(u),
        }
    }

    /// One explicit (Euler) learning step of the discrete-time loop: the recorder's offer
    /// when a recording instant is due, then `W += dt · Ẇ(t, x, W)`. No heap allocation.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a non-finite or non-positive `dt`; the critic's errors
    /// (cost undefined, non-finite data); [`Error::NonFinite`] if `W` would become non-finite
    /// (then `W` is left unchanged).
    pub fn update(&mut self, t: f64, x: &SVector<f64, N>, dt: f64) -> Result<()> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(crate::error::invalid(
                "dt",
                dt,
                "must be finite and > 0 (s)",
            ));
        }
        check_state(t, x)?;
        let eta = self.problem.eta(t, x);
        self.offer_if_due(t, &eta, None)?;
        self.critic
            .wdot(&self.problem, &eta, t, &self.w, &mut self.wdot)?;
        if let Some(i0) = self
            .wdot
            .iter()
            .zip(self.w.iter())
            .position(|(d, w)| !(w + dt * d).is_finite())
        {
            return Err(Error::NonFinite {
                what: "weights".into(),
                index: i0 + 1,
                time: t,
            });
        }
        self.w.axpy(dt, &self.wdot, 1.0);
        Ok(())
    }

    /// Whether `t` is (at or past) the next recording instant.
    fn record_due(&self, t: f64) -> bool {
        let period = self.settings.buffer.record_period;
        #[allow(clippy::cast_precision_loss)]
        let next = self.next_record as f64 * period;
        t >= next - 1e-6 * period && t >= self.settings.buffer.record_start - 1e-6 * period
    }

    /// Offers `eta` to the recorder if a recording instant is due (weights `w`, or the
    /// controller's own when `None`).
    fn offer_if_due(
        &mut self,
        t: f64,
        eta: &SVector<f64, D>,
        w: Option<&DVector<f64>>,
    ) -> Result<()> {
        if !self.record_due(t) {
            return Ok(());
        }
        let period = self.settings.buffer.record_period;
        // Next instant strictly after t (robust to a caller whose t skips instants).
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let k = ((t + 1e-6 * period) / period).floor().max(0.0) as u64;
        self.next_record = k + 1;
        let w = w.unwrap_or(&self.w);
        let outcome = match self.critic.offer(&self.problem, t, eta, w) {
            Ok(o) => o,
            Err(e) => {
                // Conservatively: a failed offer may have left the buffer changed.
                self.epoch = self.epoch.wrapping_add(1);
                return Err(e.into());
            }
        };
        if matches!(
            outcome,
            critic::OfferOutcome::Appended(_) | critic::OfferOutcome::Swapped { .. }
        ) {
            self.buffer_changed = true;
            self.epoch = self.epoch.wrapping_add(1);
        }
        Ok(())
    }

    /// [`ClosedLoop::rates`] from one point evaluation ([`TrackingProblem::point`]) and one
    /// critic evaluation ([`Critic::wdot`], whose `mu` is the policy's): `u = mu + nu`.
    fn shared_rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> Result<StageRates<N, M>> {
        check_state(t, x)?;
        let point = self.problem.point(t, x)?;
        let ev = self.critic.wdot(&point, point.eta(), t, w, wdot)?;
        let nu = *point.nu();
        let u = ev.mu + nu;
        if let Some(i0) = u.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "control".into(),
                index: i0 + 1,
                time: t,
            });
        }
        Ok(StageRates {
            control: Control { u, mu: ev.mu, nu },
            xdot: point.plant_rate(&u),
            theta: Some(ev.theta),
            y_norm2: Some(ev.y_norm2),
            reference: Some(*point.x_r()),
        })
    }
}

impl<S, R, B, const N: usize, const M: usize, const D: usize> ClosedLoop<N, M>
    for Controller<S, R, B, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
    B: Basis<D>,
{
    fn parameter_count(&self) -> usize {
        self.w0.len()
    }

    fn initial_parameters(&self) -> DVector<f64> {
        self.w0.clone()
    }

    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.problem.reference().x_r(t)
    }

    fn plant_rate(&self, x: &SVector<f64, N>, u: &SVector<f64, M>) -> SVector<f64, N> {
        self.problem.plant().xdot(x, u)
    }

    fn control(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<Control<M>> {
        self.control_with(t, x, w)
    }

    fn parameter_rate(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> Result<()> {
        let eta = self.problem.eta(t, x);
        self.critic.wdot(&self.problem, &eta, t, w, out)?;
        Ok(())
    }

    /// One point evaluation and one critic evaluation (the separate methods would evaluate
    /// the policy twice and `x_r`, `f(x_r)`, `g⁺(x_r)`, `g` several times); bit-identical to
    /// them. Where that fails, the separate methods are run, so that the error is theirs.
    fn rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> Result<StageRates<N, M>> {
        match self.shared_rates(t, x, w, wdot) {
            Ok(r) => Ok(r),
            Err(_) => separate_rates(self, t, x, w, wdot),
        }
    }

    /// Changes whenever the recorder stores or replaces a point (or an offer fails).
    fn evaluation_epoch(&self) -> Option<u64> {
        Some(self.epoch)
    }

    fn before_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<()> {
        let eta = self.problem.eta(t, x);
        self.offer_if_due(t, &eta, Some(w))
    }

    fn check_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>, dt: f64) -> Result<()> {
        let eta = self.problem.eta(t, x);
        let ev = self.critic.evaluate(&self.problem, &eta, t, w)?;
        self.critic.check_step(dt, ev.y_norm2)?;
        Ok(())
    }

    /// With `y_norm2` known, the critic's check without re-evaluating the point.
    fn check_step_with(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        dt: f64,
        y_norm2: Option<f64>,
    ) -> Result<()> {
        match y_norm2 {
            Some(y) => {
                self.critic.check_step(dt, y)?;
                Ok(())
            }
            None => self.check_step(t, x, w, dt),
        }
    }

    fn cost(&self) -> &RunningCost<N, M> {
        self.problem.cost()
    }

    fn running_cost(
        &self,
        t: f64,
        x: &SVector<f64, N>,
        mu: &SVector<f64, M>,
    ) -> std::result::Result<f64, CostUndefined> {
        let eta = self.problem.eta(t, x);
        self.problem.running_cost(&eta, mu, t)
    }

    fn learns(&self) -> bool {
        true
    }

    /// Recomputed when the buffer changed since the last call, and in the `Reevaluated`
    /// reading (rows depend on `W`) at most every [`DIAGNOSTICS_PERIOD`]; otherwise cached.
    fn buffer_status(&mut self, t: f64, w: &DVector<f64>) -> Option<BufferStatus> {
        let reevaluated = matches!(self.settings.buffer.replay, critic::Replay::Reevaluated);
        let stale = match &self.status {
            None => true,
            Some((t_last, _)) => {
                self.buffer_changed || (reevaluated && t - t_last >= DIAGNOSTICS_PERIOD - 1e-9)
            }
        };
        if stale {
            if let Some(Ok(d)) = self.buffer_diagnostics(w) {
                self.status = Some((
                    t,
                    BufferStatus {
                        stored: d.stored,
                        rank_b: d.rank_b,
                        rank_bbt: d.rank_bbt,
                        required_rank: d.required_rank,
                        sigma_min: d.sigma_min,
                    },
                ));
                self.buffer_changed = false;
            }
        }
        self.status.map(|(_, s)| s)
    }

    fn buffer_diagnostics(&mut self, w: &DVector<f64>) -> Option<Result<BufferDiagnostics>> {
        Some(
            self.critic
                .diagnostics(&self.problem, w)
                .map_err(Error::from),
        )
    }

    fn buffer_swaps(&self) -> Option<usize> {
        Some(self.critic.buffer().swaps())
    }

    fn buffer_capacity(&self) -> Option<usize> {
        Some(self.critic.buffer().capacity())
    }

    fn hjb_residual_rms(&mut self, w: &DVector<f64>) -> Option<Result<f64>> {
        Some(
            self.critic
                .hjb_residual_rms(&self.problem, w)
                .map_err(Error::from),
        )
    }

    fn replay(&self) -> Option<critic::Replay> {
        Some(self.settings.buffer.replay)
    }

    fn recorder(&self) -> Option<critic::RecorderKind> {
        Some(self.settings.buffer.recorder)
    }
}
