//! The learned controller and the trait it shares with fixed-policy baselines.

use critic::{Basis, BufferDiagnostics, CostUndefined, Critic, EvaluationPoint, LawRule, Problem};
use dynamics::{ControlAffine, Reference};
use nalgebra::{DVector, SMatrix, SVector};
use rand_chacha::rand_core::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::cost::RunningCost;
use crate::error::{Error, Result};
use crate::initial::{lqr_design, project_value, Linearise, LqrProjection};
use crate::problem::{split, ReferenceAt, TrackingProblem};
use crate::settings::{ControllerSettings, InitialWeights, ValidSettings};

/// Span (s) of the reference sampled by the least-squares LQR projection
/// ([`LqrProjection::LeastSquares`]).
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

/// What one evaluation of the controller at `(t, x, w)` gives (one RK4 stage,
/// [`ControlLaw::rates`]); `wdot` goes to the caller's buffer. The plant rate is not here: the
/// simulator integrates its own (true) plant at the input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageRates<const M: usize> {
    /// The input at the point.
    pub control: Control<M>,
    /// The running cost `r(eta, mu, t)` when it was evaluated (always for a learner, whose
    /// undefined cost is an error of [`ControlLaw::rates`]); `None`: not evaluated.
    pub theta: Option<f64>,
    /// `|Y|²` of the current point when the controller computed it (a learner's critic does),
    /// for [`ControlLaw::check_step`]; `None`: not known.
    pub y_norm2: Option<f64>,
}

/// [`ControlLaw::rates`] from the separate methods, in the order the simulator has always
/// called them: [`control`](ControlLaw::control), for a learner
/// [`running_cost`](ControlLaw::running_cost), then
/// [`parameter_rate`](ControlLaw::parameter_rate).
fn separate_rates<C, const N: usize, const M: usize>(
    cl: &mut C,
    t: f64,
    x: &SVector<f64, N>,
    w: &DVector<f64>,
    wdot: &mut DVector<f64>,
) -> Result<StageRates<M>>
where
    C: ControlLaw<N, M> + ?Sized,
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
        theta,
        y_norm2: None,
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

/// A controller the simulator can run against a plant: a reference, a (possibly learning)
/// policy with parameters `w` (integrated by the simulator together with the plant's state),
/// and the running cost it is judged by. The plant is not part of it: [`sim::simulate`] is
/// given the true plant separately, so that a model mismatch is the normal case.
///
/// Implemented by [`Controller`] and the baselines; users can add their own: `reference`,
/// `control` and `cost` are required, everything else has a default for a fixed policy
/// without parameters. All per-step methods take `&mut self` so that implementations can
/// keep workspaces. The cold-path buffer diagnostics are on [`Diagnostics`], reached through
/// [`ControlLaw::diagnostics`].
///
/// [`sim::simulate`]: https://docs.rs/prescribed-sim
pub trait ControlLaw<const N: usize, const M: usize> {
    /// Number of parameters `w`. Provided: 0 (a fixed policy without parameters).
    fn parameter_count(&self) -> usize {
        0
    }
    /// `w(0)`. Provided: zeros of [`parameter_count`](Self::parameter_count).
    fn initial_parameters(&self) -> DVector<f64> {
        DVector::zeros(self.parameter_count())
    }
    /// `x_r(t)`, the reference state at `t` (s).
    fn reference(&self, t: f64) -> SVector<f64, N>;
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
    /// Everything the simulator needs at one RK4 stage or end point `(t, x, w)`: `wdot` into
    /// `wdot` (length [`parameter_count`](Self::parameter_count)) and the rest in
    /// [`StageRates`].
    ///
    /// Provided: [`control`](Self::control), for a learner
    /// [`running_cost`](Self::running_cost) (an undefined cost is
    /// [`Error::CostUndefined`]), then [`parameter_rate`](Self::parameter_rate). Override it to
    /// share the work of one point (as [`Controller`] does: one critic evaluation gives `mu`,
    /// `Theta`, `|Y|²` and `wdot`); an override must give the values and the errors of the
    /// provided version.
    ///
    /// # Errors
    /// The first error of the calls above.
    fn rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> Result<StageRates<M>> {
        separate_rates(self, t, x, w, wdot)
    }
    /// The rate `f(x) + g(x) u` of the controller's own model at `x` when the last
    /// [`rates`](Self::rates) call evaluated the model's `f`, `g` at exactly this `x`, with the
    /// model's [`dynamics::ModelKey`]: a simulator whose true plant has the same key may use
    /// it as the plant's rate (the same bits as the plant's `xdot`). Provided: `None`.
    fn model_rate(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
    ) -> Option<(dynamics::ModelKey, SVector<f64, N>)> {
        let _ = (x, u);
        None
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
    /// Checks that an explicit step of `dt` (s) is stable for the parameter law; `y_norm2` is
    /// `|Y|²` at `(t, x, w)` when already known ([`StageRates::y_norm2`] of the same point).
    /// Provided: always stable.
    ///
    /// # Errors
    /// [`critic::Error::StepTooLarge`] (wrapped) when it is not.
    fn check_step(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        dt: f64,
        y_norm2: Option<f64>,
    ) -> Result<()> {
        let _ = (t, x, w, dt, y_norm2);
        Ok(())
    }
    /// The running cost the controller is judged by (its error funnel, when it has one, is the
    /// funnel of the simulator's metrics and pre-flight).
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
    /// Whether `w` changes (a learner ends its run at a barrier crossing; a fixed policy goes
    /// on). Provided: `false`.
    fn learns(&self) -> bool {
        false
    }
    /// The cold-path diagnostics of the controller's experience buffer, if it has one.
    /// Provided: `None`.
    fn diagnostics(&mut self) -> Option<&mut dyn Diagnostics> {
        None
    }
}

/// The cold-path diagnostics of a learner's experience buffer (the trace's rank columns and
/// the metrics' `buffer` section), reached through [`ControlLaw::diagnostics`].
pub trait Diagnostics {
    /// Buffer summary for the trace at `t` (s) with parameters `w` (cached; see the
    /// implementation).
    fn buffer_status(&mut self, t: f64, w: &DVector<f64>) -> Option<BufferStatus>;
    /// Full buffer diagnostics with parameters `w`.
    ///
    /// # Errors
    /// The critic's.
    fn buffer_diagnostics(&mut self, w: &DVector<f64>) -> Result<BufferDiagnostics>;
    /// Swaps made by the recorder so far.
    fn buffer_swaps(&self) -> usize;
    /// Capacity of the buffer (points).
    fn buffer_capacity(&self) -> usize;
    /// RMS of the Bellman residuals over the stored points at `w`.
    ///
    /// # Errors
    /// The critic's.
    fn hjb_residual_rms(&mut self, w: &DVector<f64>) -> Result<f64>;
    /// The replay reading.
    fn replay(&self) -> critic::Replay;
    /// The recorder.
    fn recorder(&self) -> critic::RecorderKind;
    /// What the policy-iteration rule did ([`Controller::iteration_report`]). Provided:
    /// `None` (a law without that rule).
    fn iteration_report(&self) -> Option<IterationReport> {
        None
    }
}

/// A fixed policy: `inner` with its parameters frozen at `w(0)` (no parameter rate, no
/// recording, no step check, no buffer diagnostics). `Fixed<Controller>` is the critic's
/// policy at fixed weights (the projected LQR `W0` of SPEC §10, or a learning run's final
/// weights), judged by the controller's cost; a barrier crossing does not end its run.
#[derive(Debug, Clone)]
pub struct Fixed<C>(pub C);

impl<C: ControlLaw<N, M>, const N: usize, const M: usize> ControlLaw<N, M> for Fixed<C> {
    fn parameter_count(&self) -> usize {
        self.0.parameter_count()
    }
    fn initial_parameters(&self) -> DVector<f64> {
        self.0.initial_parameters()
    }
    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.0.reference(t)
    }
    fn control(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<Control<M>> {
        self.0.control(t, x, w)
    }
    fn cost(&self) -> &RunningCost<N, M> {
        self.0.cost()
    }
    /// Depends on nothing but `(t, x, w)`.
    fn evaluation_epoch(&self) -> Option<u64> {
        Some(0)
    }
}

/// The prescribed-performance adaptive-critic tracking controller: plant, reference, running
/// cost, basis, buffer and update law, and the weights `W`.
///
/// For a discrete-time loop (hardware): [`Controller::u`] then [`Controller::update`] each
/// period, without heap allocation. For simulation: the [`ControlLaw`] implementation, where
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
    /// Bumped whenever the buffer may have changed ([`ControlLaw::evaluation_epoch`]).
    epoch: u64,
    status: Option<(f64, BufferStatus)>,
    /// The reference part of the last point (RK4's middle stages share their time); dropped
    /// when the model changes.
    reference_memo: Option<ReferenceAt<N, M>>,
    /// The model's `f(x)`, `g(x)` at the state `x` of the last shared rates (when computed
    /// there exactly), for [`ControlLaw::model_rate`]; dropped with the model.
    model_at_x: Option<ModelAtX<N, M>>,
    /// The policy-iteration rule's state ([`LawRule::PolicyIteration`]); `None` for the
    /// paper's law.
    iteration: Option<IterationState<N>>,
    /// How an LQR start is designed on the current model ([`Controller::redesign_start`]);
    /// `None` for a start that is not an LQR design (zero, given).
    start_design: Option<StartDesign<S, R, N, M, D>>,
    /// The least-squares projections of the symmetric unit matrices `E_ii`, `E_ij + E_ji`
    /// (`i < j`, row by row), built at the first redesign: `W0(P)` is linear in `P`.
    start_map: Vec<DVector<f64>>,
}

/// The LQR design of a start on a tracking problem's model: the settings it is checked
/// against, the CARE solution `P` of the model's linearisation (`None`: no LQR start), and
/// the rule that projects `V = eᵀPe` on the basis.
struct StartDesign<S, R, const N: usize, const M: usize, const D: usize> {
    valid: ValidSettings<N, M>,
    value: LqrValueFn<S, R, N, M, D>,
    projection: LqrProjection,
}

/// `P` of [`lqr_design`] on a problem's plant (a function pointer: the plant's
/// [`Linearise`] bound is met where it is built, not where it is called).
type LqrValueFn<S, R, const N: usize, const M: usize, const D: usize> =
    fn(&TrackingProblem<S, R, N, M, D>, &ValidSettings<N, M>) -> Result<Option<SMatrix<f64, N, N>>>;

/// [`LqrValueFn`] for a plant with a linearisation.
fn lqr_value_of<S, R, const N: usize, const M: usize, const D: usize>(
    problem: &TrackingProblem<S, R, N, M, D>,
    valid: &ValidSettings<N, M>,
) -> Result<Option<SMatrix<f64, N, N>>>
where
    S: Linearise<N, M>,
    R: Reference<N>,
{
    Ok(lqr_design(problem.plant(), valid)?.map(|(_, p)| p))
}

#[allow(clippy::trivially_copy_pass_by_ref)]
fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// What the policy-iteration rule has done so far ([`Controller::iteration_report`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct IterationReport {
    /// Rounds run (evaluation, improvement, test).
    pub rounds: usize,
    /// Candidates switched to.
    pub accepted: usize,
    /// Candidates refused because the model rollout from the current state cost more.
    pub refused_cost: usize,
    /// Candidates refused because a rollout crossed or neared the funnel.
    pub refused_funnel: usize,
    /// Candidates refused by the certification from the initial state.
    pub refused_certification: usize,
    /// Candidates refused because their policy, linearised about the reference, decays
    /// slower than `min_decay_rate` (or not at all).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub refused_unstable: usize,
    /// Rounds whose evaluation failed (a sampled point outside a barrier, singular normal
    /// equations, non-finite data).
    pub failed: usize,
    /// Rounds skipped because the candidate equalled the current policy (`min_change`).
    pub unchanged: usize,
    /// Time (s) of the last switch.
    pub last_switch_s: Option<f64>,
    /// Relative Bellman residual (`residual_rms / cost_rms`) of the last evaluation.
    pub last_relative_residual: Option<f64>,
}

/// A state `x` with the model's `f(x)` and `g(x)`.
type ModelAtX<const N: usize, const M: usize> =
    (SVector<f64, N>, SVector<f64, N>, SMatrix<f64, N, M>);

/// The policy-iteration rule's state.
#[derive(Debug, Clone)]
struct IterationState<const N: usize> {
    settings: critic::PolicyIterationSettings,
    /// Index of the next round (`start + k · period`).
    next_round: u64,
    /// The run's initial state (first step), for the certification.
    start: Option<(f64, SVector<f64, N>)>,
    rng: ChaCha8Rng,
    /// The accepted policy (the critic's anchor).
    accepted: DVector<f64>,
    report: IterationReport,
}

/// Outcome of a fixed-policy rollout on the model.
enum Rollout {
    /// Completed: its cost.
    Cost(f64),
    /// Crossed the funnel, neared it beyond the allowed ratio, or became non-finite.
    Lost,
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
    /// The paper's plant, reference and basis with `settings`; an LQR `W0` is projected by
    /// the paper's rule ([`LqrProjection::PaperRule`], SPEC §10), which this basis and
    /// reference are what it is made for.
    ///
    /// # Errors
    /// As [`Controller::new`].
    pub fn paper(settings: &ControllerSettings) -> Result<Self> {
        Controller::with_lqr_projection(
            dynamics::Manipulator::paper(),
            dynamics::PaperReference,
            critic::PolynomialBasis::<8>::paper(),
            settings,
            LqrProjection::PaperRule,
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
    /// `D = 2N` (the critic's input is `eta = [e; x_r]`) is checked at compile time: a basis
    /// of another dimension does not build.
    ///
    /// The critic's value is a function of `eta` alone. With an autonomous reference
    /// (`xdot_r = y(x_r)`, e.g. [`dynamics::PaperReference`], [`dynamics::LinearReference`])
    /// `eta` determines its own future; with one that is not ([`dynamics::SumOfSines`] with two
    /// or more frequencies on a joint), as with the time-varying funnel of the
    /// prescribed-performance cost, the exact value depends on `t` too and the critic learns a
    /// time-independent approximation of it (the HJB residual need not vanish). The transform
    /// and the replayed buffer points use the reference's rate at each point's own time.
    ///
    /// An LQR start ([`InitialWeights::Lqr`], [`InitialWeights::LqrPp`]) is projected on the
    /// basis by least squares ([`LqrProjection::LeastSquares`]);
    /// [`Controller::with_lqr_projection`] chooses another rule.
    ///
    /// ```compile_fail
    /// // A 6-dimensional basis for the 4-state manipulator (eta has 8 components).
    /// let settings = control::ControllerSettings::pp();
    /// let _ = control::Controller::<_, _, _, 4, 2, 6>::new(
    ///     dynamics::Manipulator::paper(),
    ///     dynamics::PaperReference,
    ///     critic::PolynomialBasis::<6>::quadratic().expect("a basis"),
    ///     &settings,
    /// );
    /// ```
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] (a settings vector or `W0` of the wrong length),
    /// [`Error::InvalidSetting`], and the wrapped errors of the critic (law, buffer, CARE) and
    /// of `ppf`.
    pub fn new(plant: S, reference: R, basis: B, settings: &ControllerSettings) -> Result<Self>
    where
        S: Linearise<N, M>,
    {
        Self::with_lqr_projection(
            plant,
            reference,
            basis,
            settings,
            LqrProjection::LeastSquares,
        )
    }

    /// [`Controller::new`] with the rule `projection` for an LQR start's `W0` (the paper's
    /// rule for the paper's basis and reference: [`LqrProjection::PaperRule`]).
    ///
    /// # Errors
    /// As [`Controller::new`]; [`Error::DimensionMismatch`] for
    /// [`LqrProjection::PaperRule`] with an LQR start unless the plant has 4 states and the
    /// basis 23 features.
    pub fn with_lqr_projection(
        plant: S,
        reference: R,
        basis: B,
        settings: &ControllerSettings,
        projection: LqrProjection,
    ) -> Result<Self>
    where
        S: Linearise<N, M>,
    {
        let mut c = Self::build(
            plant,
            reference,
            basis,
            settings,
            |problem, valid, basis| match lqr_design(problem.plant(), valid)? {
                Some((_, p)) => {
                    project_value(basis, problem.reference(), &p, PROJECTION_SPAN, projection)
                }
                None => Ok(DVector::zeros(basis.len())),
            },
        )?;
        if matches!(
            settings.initial_weights,
            InitialWeights::Lqr { .. } | InitialWeights::LqrPp { .. }
        ) {
            c.start_design = Some(StartDesign {
                valid: settings.validate::<N, M>()?,
                value: lqr_value_of::<S, R, N, M, D>,
                projection,
            });
        }
        Ok(c)
    }

    /// [`Controller::new`] for a plant without a linearisation ([`Linearise`]): the initial
    /// weights must be [`InitialWeights::Zero`] or [`InitialWeights::Given`].
    ///
    /// # Errors
    /// As [`Controller::new`]; [`Error::InvalidSetting`] (`initial_weights`) for an LQR start,
    /// which needs the linearisation.
    pub fn with_initial_weights(
        plant: S,
        reference: R,
        basis: B,
        settings: &ControllerSettings,
    ) -> Result<Self> {
        Self::build(plant, reference, basis, settings, |_, _, _| {
            Err(crate::error::invalid(
                "initial_weights",
                f64::NAN,
                "an LQR start needs the plant's linearisation (dynamics: implement \
                 control::Linearise and use Controller::new), or give W0 as zero or given",
            ))
        })
    }

    /// The common part of the constructors; `lqr` computes an LQR `W0`.
    fn build(
        plant: S,
        reference: R,
        basis: B,
        settings: &ControllerSettings,
        lqr: impl FnOnce(
            &TrackingProblem<S, R, N, M, D>,
            &crate::settings::ValidSettings<N, M>,
            &B,
        ) -> Result<DVector<f64>>,
    ) -> Result<Self> {
        const {
            assert!(
                D == 2 * N,
                "the basis dimension D must be 2 N (eta = [e; x_r])"
            )
        };
        let valid = settings.validate::<N, M>()?;
        // The sizes first: the LQR projection below works on eta of dimension D = 2N.
        let problem = TrackingProblem::new(plant, reference, valid.cost().clone())?;
        let w0 = match &settings.initial_weights {
            InitialWeights::Zero => DVector::zeros(basis.len()),
            InitialWeights::Given(w) => DVector::from_column_slice(w),
            InitialWeights::Lqr { .. } | InitialWeights::LqrPp { .. } => {
                lqr(&problem, &valid, &basis)?
            }
        };
        if w0.len() != basis.len() {
            return Err(Error::DimensionMismatch {
                what: "initial weights".into(),
                field: None,
                expected: basis.len(),
                got: w0.len(),
            });
        }
        let n = basis.len();
        let mut critic = Critic::new(basis, settings.law.clone(), settings.buffer, *valid.r())?;
        critic.set_anchor(&w0)?;
        let iteration = match &settings.law.rule {
            LawRule::Paper => None,
            LawRule::PolicyIteration(pi) => Some(IterationState {
                settings: pi.clone(),
                next_round: 0,
                start: None,
                rng: ChaCha8Rng::seed_from_u64(pi.seed),
                accepted: w0.clone(),
                report: IterationReport::default(),
            }),
        };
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
            reference_memo: None,
            model_at_x: None,
            iteration,
            start_design: None,
            start_map: Vec::new(),
        })
    }

    /// What the policy-iteration rule has done so far (`None` for the paper's law).
    pub fn iteration_report(&self) -> Option<IterationReport> {
        self.iteration.as_ref().map(|s| s.report)
    }

    /// The fixed policy `w` on the model from `(t0, x0)` over `duration` (s) with RK4 steps
    /// of `dt`: its running cost's integral, or [`Rollout::Lost`] when a stage crosses a
    /// barrier, a step end's funnel ratio exceeds `max_ratio`, or a value is not finite.
    fn rollout(
        &mut self,
        t0: f64,
        x0: &SVector<f64, N>,
        w: &DVector<f64>,
        duration: f64,
        dt: f64,
        max_ratio: f64,
    ) -> Rollout {
        let steps = (duration / dt).round().max(1.0) as usize;
        let mut x = *x0;
        let mut cost = 0.0;
        let stage = |c: &mut Self, t: f64, x: &SVector<f64, N>| -> Option<(SVector<f64, N>, f64)> {
            let ctl = c.control_with(t, x, w).ok()?;
            let theta = ControlLaw::running_cost(c, t, x, &ctl.mu).ok()?;
            Some((c.problem.plant().xdot(x, &ctl.u), theta))
        };
        for k in 0..steps {
            let t = t0 + k as f64 * dt;
            let Some((k1, c1)) = stage(self, t, &x) else {
                return Rollout::Lost;
            };
            let Some((k2, c2)) = stage(self, t + 0.5 * dt, &(x + k1 * (0.5 * dt))) else {
                return Rollout::Lost;
            };
            let Some((k3, c3)) = stage(self, t + 0.5 * dt, &(x + k2 * (0.5 * dt))) else {
                return Rollout::Lost;
            };
            let Some((k4, c4)) = stage(self, t + dt, &(x + k3 * dt)) else {
                return Rollout::Lost;
            };
            x += (k1 + 2.0 * k2 + 2.0 * k3 + k4) * (dt / 6.0);
            cost += (c1 + 2.0 * c2 + 2.0 * c3 + c4) * (dt / 6.0);
            if !cost.is_finite() || x.iter().any(|v| !v.is_finite()) {
                return Rollout::Lost;
            }
            if let Some(f) = self.problem.cost().error_funnel() {
                let e = x - self.problem.reference().x_r(t + dt);
                let b = f.bounds(t + dt);
                if (0..N).any(|i| e[i].abs() >= max_ratio * b[i]) {
                    return Rollout::Lost;
                }
            }
        }
        Rollout::Cost(cost)
    }

    /// The extrapolated points of one candidate at `(t, x)` with the cost frozen at the
    /// design time `tau`: reference states `x_r(t')` with `t'` uniform in `[t, t +
    /// reference_span]`, errors uniform in `±spread · alpha rho(tau)` (every second point
    /// centred on the current error, clamped inside `0.98 alpha rho(tau)`); every point's time
    /// (the cost's and the drift's) is `tau`.
    fn iteration_points(
        &mut self,
        t: f64,
        tau: f64,
        x: &SVector<f64, N>,
    ) -> Vec<EvaluationPoint<D>> {
        let Some(st) = self.iteration.as_mut() else {
            return Vec::new();
        };
        let s = st.settings.clone();
        let e_now = x - self.problem.reference().x_r(t);
        let b = match self.problem.cost().error_funnel() {
            Some(f) => f.bounds(tau),
            // Without a funnel: a box of twice the current error (at least 1e-3).
            None => e_now.map(|v| 2.0 * v.abs() + 1e-3) / s.spread,
        };
        let mut uniform = || {
            let u = (st.rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            2.0 * u - 1.0
        };
        (0..s.samples)
            .map(|k| {
                let tr = t + s.reference_span * 0.5 * (uniform() + 1.0);
                let e = SVector::<f64, N>::from_fn(|i, _| {
                    if k % 2 == 1 {
                        let c = e_now[i] + 0.5 * s.spread * b[i] * uniform();
                        c.clamp(-0.98 * b[i], 0.98 * b[i])
                    } else {
                        s.spread * b[i] * uniform()
                    }
                });
                EvaluationPoint {
                    eta: crate::problem::stack::<N, D>(&e, &self.problem.reference().x_r(tr)),
                    t: tau,
                }
            })
            .collect()
    }

    /// The slowest decay rate (1/s, `−max Re λ`) of the policy of weights `w`, linearised
    /// about the reference on the controller's model: the closed loop `ẋ = f(x) + g(x) u(t', x)`
    /// differentiated (central differences) at `x = x_r(t')` for eight reference times `t'`
    /// in `[t, t + span)`, the smallest over them. Negative: a mode that grows. `None` when a
    /// control or an eigenvalue is not finite.
    pub fn slowest_decay_rate(&mut self, t: f64, w: &DVector<f64>, span: f64) -> Option<f64> {
        const TIMES: usize = 8;
        let mut slowest = f64::INFINITY;
        for k in 0..TIMES {
            let tr = t + span * k as f64 / TIMES as f64;
            let x_r = self.problem.reference().x_r(tr);
            let mut a = SMatrix::<f64, N, N>::zeros();
            for j in 0..N {
                let h = 1e-6 * (1.0 + x_r[j].abs());
                let mut rate = |sign: f64| -> Option<SVector<f64, N>> {
                    let mut x = x_r;
                    x[j] += sign * h;
                    let u = self.control_with(tr, &x, w).ok()?.u;
                    Some(self.problem.plant().xdot(&x, &u))
                };
                let (plus, minus) = (rate(1.0)?, rate(-1.0)?);
                a.set_column(j, &((plus - minus) / (2.0 * h)));
            }
            let re = crate::basis_check::max_real_part(&a, tr).ok()?;
            slowest = slowest.min(-re);
        }
        slowest.is_finite().then_some(slowest)
    }

    /// One round of the policy-iteration rule at `(t, x)` when one is due: for each design
    /// time, evaluate and improve the accepted policy at extrapolated points; test every
    /// candidate by rollouts on the model; switch the anchor to the best one that passes.
    fn iteration_round(&mut self, t: f64, x: &SVector<f64, N>) {
        let Some(st) = self.iteration.as_mut() else {
            return;
        };
        if st.start.is_none() {
            st.start = Some((t, *x));
        }
        let s = st.settings.clone();
        let due = s.start + st.next_round as f64 * s.period;
        if t < due - 1e-9 * s.period || s.stop.is_some_and(|stop| t > stop + 1e-9) {
            return;
        }
        st.next_round = (((t - s.start) / s.period + 1e-9).floor().max(0.0) as u64) + 1;
        st.report.rounds += 1;
        let accepted = st.accepted.clone();
        let start = st.start;
        let r = *self.critic.r();
        let (dt, ratio) = (s.rollout_dt, s.max_funnel_ratio);
        let bump = |c: &mut Self, f: &dyn Fn(&mut IterationReport)| {
            if let Some(st) = c.iteration.as_mut() {
                f(&mut st.report);
            }
        };
        // The accepted policy's costs, computed once per round: over the window from here,
        // and (certification) from the run's start.
        let mut current_window: Option<Rollout> = None;
        let mut current_start: Option<Rollout> = None;
        let mut best: Option<(f64, DVector<f64>)> = None;
        for j in 0..s.designs {
            let tau = if s.designs > 1 {
                t + s.lookahead * j as f64 / (s.designs - 1) as f64
            } else {
                t
            };
            let points = self.iteration_points(t, tau, x);
            let hist = critic::policy_iteration(
                self.critic.basis(),
                &self.problem,
                &r,
                &points,
                &accepted,
                s.iterations,
                s.ridge,
            );
            let candidate = match hist.ok().and_then(|h| h.last().cloned()) {
                Some(ev) => {
                    let rel = ev.residual_rms / ev.cost_rms.max(f64::MIN_POSITIVE);
                    bump(self, &|r| r.last_relative_residual = Some(rel));
                    ev.weights
                }
                None => {
                    bump(self, &|r| r.failed += 1);
                    continue;
                }
            };
            if (&candidate - &accepted).norm() <= s.min_change * accepted.norm() {
                bump(self, &|r| r.unchanged += 1);
                continue;
            }
            if let Some(rate) = s.min_decay_rate {
                let span = s.reference_span.max(s.period);
                if self
                    .slowest_decay_rate(t, &candidate, span)
                    .is_none_or(|d| d < rate)
                {
                    bump(self, &|r| r.refused_unstable += 1);
                    continue;
                }
            }
            if current_window.is_none() {
                current_window = Some(self.rollout(t, x, &accepted, s.window, dt, 1.0));
            }
            let new = self.rollout(t, x, &candidate, s.window, dt, ratio);
            let window_cost = match (&current_window, new) {
                (_, Rollout::Lost) => {
                    bump(self, &|r| r.refused_funnel += 1);
                    continue;
                }
                (Some(Rollout::Cost(c)), Rollout::Cost(n)) if n >= *c => {
                    bump(self, &|r| r.refused_cost += 1);
                    continue;
                }
                (_, Rollout::Cost(n)) => n,
            };
            let score = match (s.certify_horizon > 0.0, start) {
                (true, Some((t0, x0))) => {
                    let h = s.certify_horizon;
                    let against_start = s.certify_against == critic::CertifyAgainst::Start;
                    if current_start.is_none() {
                        let reference = if against_start {
                            self.w0.clone()
                        } else {
                            accepted.clone()
                        };
                        current_start = Some(self.rollout(t0, &x0, &reference, h, dt, 1.0));
                    }
                    let new = self.rollout(t0, &x0, &candidate, h, dt, ratio);
                    match (&current_start, new) {
                        (Some(Rollout::Cost(c)), Rollout::Cost(n)) if n <= *c => {
                            if against_start {
                                window_cost
                            } else {
                                n
                            }
                        }
                        (Some(Rollout::Lost), Rollout::Cost(n)) => n,
                        _ => {
                            bump(self, &|r| r.refused_certification += 1);
                            continue;
                        }
                    }
                }
                _ => window_cost,
            };
            if best.as_ref().is_none_or(|(b, _)| score < *b) {
                best = Some((score, candidate));
            }
        }
        if let Some((_, candidate)) = best {
            if self.critic.set_anchor(&candidate).is_ok() {
                self.epoch = self.epoch.wrapping_add(1);
                if let Some(st) = self.iteration.as_mut() {
                    st.accepted = candidate;
                    st.report.accepted += 1;
                    st.report.last_switch_s = Some(t);
                }
            }
        }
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

    /// Designs the LQR start again on the current model ([`Controller::set_model`]): `W0`,
    /// the critic's anchor and the policy-iteration rule's accepted policy become the
    /// projected LQR value of the model's linearisation, by the rule and weights the
    /// controller was built with (the certainty-equivalent start on an identified model).
    /// Returns whether `W0` changed. Nothing changes (`Ok(false)`) for a start that is not
    /// an LQR design, or once the rule has switched to a policy of its own. The weights `W`
    /// are the caller's: they follow the new anchor through the law's leakage, or as
    /// [`crate::Identified`] makes them.
    ///
    /// The least-squares projection is linear in `P`: the projections of the `N (N + 1) / 2`
    /// symmetric unit matrices are computed at the first call, and each design after it costs
    /// one CARE and a sum.
    ///
    /// # Errors
    /// As [`crate::initial::lqr_value`] (no stabilising CARE solution on this model) and the
    /// projection; then nothing changes.
    pub fn redesign_start(&mut self) -> Result<bool> {
        let Some(design) = &self.start_design else {
            return Ok(false);
        };
        if self
            .iteration
            .as_ref()
            .is_some_and(|st| st.report.accepted > 0)
        {
            return Ok(false);
        }
        let Some(p) = (design.value)(&self.problem, &design.valid)? else {
            return Ok(false);
        };
        let w0 = match design.projection {
            LqrProjection::LeastSquares => self.projected(&p)?,
            rule => project_value(
                self.critic.basis(),
                self.problem.reference(),
                &p,
                PROJECTION_SPAN,
                rule,
            )?,
        };
        if w0 == self.w0 {
            return Ok(false);
        }
        self.critic.set_anchor(&w0)?;
        if let Some(st) = self.iteration.as_mut() {
            st.accepted.copy_from(&w0);
        }
        self.w0 = w0;
        self.epoch = self.epoch.wrapping_add(1);
        Ok(true)
    }

    /// The least-squares projection of `V = eᵀPe` ([`LqrProjection::LeastSquares`]) as the
    /// sum `Σ_i P_ii W(E_ii) + Σ_{i<j} ½ (P_ij + P_ji) W(E_ij + E_ji)` of the cached unit
    /// projections.
    fn projected(&mut self, p: &SMatrix<f64, N, N>) -> Result<DVector<f64>> {
        if self.start_map.is_empty() {
            let mut map = Vec::with_capacity(N * (N + 1) / 2);
            for i in 0..N {
                for j in i..N {
                    let mut unit = SMatrix::<f64, N, N>::zeros();
                    unit[(i, j)] = 1.0;
                    unit[(j, i)] = 1.0;
                    map.push(project_value(
                        self.critic.basis(),
                        self.problem.reference(),
                        &unit,
                        PROJECTION_SPAN,
                        LqrProjection::LeastSquares,
                    )?);
                }
            }
            self.start_map = map;
        }
        let mut w = DVector::zeros(self.w0.len());
        let mut k = 0;
        for i in 0..N {
            for j in i..N {
                let c = if i == j {
                    p[(i, i)]
                } else {
                    0.5 * (p[(i, j)] + p[(j, i)])
                };
                w.axpy(c, &self.start_map[k], 1.0);
                k += 1;
            }
        }
        Ok(w)
    }

    /// Sets `W` of the discrete-time loop.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a wrong length.
    pub fn set_weights(&mut self, w: &DVector<f64>) -> Result<()> {
        if w.len() != self.w.len() {
            return Err(Error::DimensionMismatch {
                what: "weights".into(),
                field: None,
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
        self.reference_memo = None;
        self.model_at_x = None;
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
        let nu = self.problem.feedforward(t, &x_r)?;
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
        let u = mu + self.problem.feedforward(t, &x_r)?;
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
        self.iteration_round(t, x);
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

    /// [`ControlLaw::rates`] from one point evaluation ([`TrackingProblem::point`]) and one
    /// critic evaluation ([`Critic::wdot`], whose `mu` is the policy's): `u = mu + nu`.
    fn shared_rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> Result<StageRates<M>> {
        check_state(t, x)?;
        let at = match self.reference_memo {
            Some(at) if at.t.to_bits() == t.to_bits() => at,
            _ => {
                let at = self.problem.reference_at(t)?;
                self.reference_memo = Some(at);
                at
            }
        };
        let point = self.problem.point_from(&at, x);
        self.model_at_x = point.model_at_x().map(|(f, g)| (*x, f, g));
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
            theta: Some(ev.theta),
            y_norm2: Some(ev.y_norm2),
        })
    }
}

impl<S, R, B, const N: usize, const M: usize, const D: usize> ControlLaw<N, M>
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

    /// `x_r(t)`, from the last stage's reference when it was at `t` (the simulator samples
    /// the end point it has just evaluated): the same function of `t`, so the same bits.
    fn reference(&self, t: f64) -> SVector<f64, N> {
        match &self.reference_memo {
            Some(at) if at.t.to_bits() == t.to_bits() => at.x_r,
            _ => self.problem.reference().x_r(t),
        }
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
    ) -> Result<StageRates<M>> {
        match self.shared_rates(t, x, w, wdot) {
            Ok(r) => Ok(r),
            Err(_) => separate_rates(self, t, x, w, wdot),
        }
    }

    /// From the last shared rates' `f(x)`, `g(x)`: `f + g u`, the expression of
    /// [`dynamics::ControlAffine::xdot`] for a model with a key.
    fn model_rate(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
    ) -> Option<(dynamics::ModelKey, SVector<f64, N>)> {
        let (xm, f, g) = self.model_at_x.as_ref()?;
        let same = xm
            .iter()
            .zip(x.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            return None;
        }
        let key = self.problem.plant().model_key()?;
        Some((key, f + g * u))
    }

    /// Changes whenever the recorder stores or replaces a point (or an offer fails).
    fn evaluation_epoch(&self) -> Option<u64> {
        Some(self.epoch)
    }

    /// The recorder's offer when due; with the policy-iteration rule, its round when due.
    fn before_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<()> {
        // `eta` (its `x_r(t)`) only at a recording instant.
        if self.record_due(t) {
            let eta = self.problem.eta(t, x);
            self.offer_if_due(t, &eta, Some(w))?;
        }
        self.iteration_round(t, x);
        Ok(())
    }

    /// With `y_norm2` known, the critic's check without re-evaluating the point.
    fn check_step(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        dt: f64,
        y_norm2: Option<f64>,
    ) -> Result<()> {
        let y = match y_norm2 {
            Some(y) => y,
            None => {
                let eta = self.problem.eta(t, x);
                self.critic.evaluate(&self.problem, &eta, t, w)?.y_norm2
            }
        };
        self.critic.check_step(dt, y)?;
        Ok(())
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

    fn diagnostics(&mut self) -> Option<&mut dyn Diagnostics> {
        Some(self)
    }
}

impl<S, R, B, const N: usize, const M: usize, const D: usize> Diagnostics
    for Controller<S, R, B, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
    B: Basis<D>,
{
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
            // The counts alone (singular values and Gram eigenvalues): no singular vectors,
            // null space or names, which the status does not show.
            if let Ok(d) = self.critic.summary(&self.problem, w) {
                self.status = Some((
                    t,
                    BufferStatus {
                        stored: d.stored,
                        rank_b: d.rank_b,
                        rank_bbt: d.rank_bbt,
                        required_rank: self.critic.len(),
                        sigma_min: d.sigma_min,
                    },
                ));
                self.buffer_changed = false;
            }
        }
        self.status.map(|(_, s)| s)
    }

    fn buffer_diagnostics(&mut self, w: &DVector<f64>) -> Result<BufferDiagnostics> {
        Ok(self.critic.diagnostics(&self.problem, w)?)
    }

    fn buffer_swaps(&self) -> usize {
        self.critic.buffer().swaps()
    }

    fn buffer_capacity(&self) -> usize {
        self.critic.buffer().capacity()
    }

    fn hjb_residual_rms(&mut self, w: &DVector<f64>) -> Result<f64> {
        Ok(self.critic.hjb_residual_rms(&self.problem, w)?)
    }

    fn replay(&self) -> critic::Replay {
        self.settings.buffer.replay
    }

    fn recorder(&self) -> critic::RecorderKind {
        self.settings.buffer.recorder
    }

    fn iteration_report(&self) -> Option<IterationReport> {
        Controller::iteration_report(self)
    }
}
