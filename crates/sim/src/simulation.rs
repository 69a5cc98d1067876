//! The stepping core of [`crate::simulate`]: fixed-step classical RK4 on `[x; W]` (SPEC §5),
//! the recorder's offers between steps, the measurement noise and the outcomes, and nothing
//! else. What a run records — metrics, trace, progress — are [`StepObserver`]s the core calls
//! with each sample, so a run pays only for the observers it is given (`()` records nothing).
//!
//! ```text
//! let mut sim = Simulation::new(&plant, &mut cl, &x0, &settings)?;
//! let outcome = sim.run(&mut observers)?;   // or: while sim.step(&mut observers)?.is_none() {}
//! ```
//!
//! [`crate::simulate`] is this core with the default observers ([`crate::observe`]).

use control::{Control, ControlLaw, StageRates};
use dynamics::ControlAffine;
use nalgebra::{DVector, SVector};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};
use crate::outcome::Outcome;
use crate::settings::{MeasurementNoise, SimSettings};

/// The controller's view of the state: the true state plus the measurement noise sample held
/// over the current step ([`MeasurementNoise`]).
pub(crate) struct Sensor<const N: usize> {
    noise: Option<(SVector<f64, N>, ChaCha8Rng)>,
    current: SVector<f64, N>,
}

impl<const N: usize> Sensor<N> {
    pub(crate) fn new(noise: Option<&MeasurementNoise<N>>) -> Self {
        Self {
            noise: noise.map(|n| (*n.sigma(), ChaCha8Rng::seed_from_u64(n.seed()))),
            current: SVector::zeros(),
        }
    }

    pub(crate) fn noisy(&self) -> bool {
        self.noise.is_some()
    }

    /// Draws the step's sample.
    pub(crate) fn draw(&mut self) {
        if let Some((sigma, rng)) = &mut self.noise {
            for (c, s) in self.current.iter_mut().zip(sigma.iter()) {
                let z: f64 = StandardNormal.sample(rng);
                *c = s * z;
            }
        }
    }

    /// `x` as the controller measures it.
    pub(crate) fn seen(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        if self.noise.is_some() {
            SVector::<f64, N>::from_fn(|i, _| x[i] + self.current[i])
        } else {
            *x
        }
    }
}

/// The loop's evaluation epoch, `None` (nothing reusable) under measurement noise: the
/// measured state changes at every step.
pub(crate) fn epoch<C: ControlLaw<N, M> + ?Sized, const N: usize, const M: usize>(
    cl: &C,
    sensor: &Sensor<N>,
) -> Option<u64> {
    if sensor.noisy() {
        None
    } else {
        cl.evaluation_epoch()
    }
}

/// Why integration stopped early (an [`Outcome`] other than `Completed`).
pub(crate) enum Stop {
    Outcome(Outcome),
    Hard(Error),
}

impl From<Error> for Stop {
    fn from(e: Error) -> Self {
        Stop::Hard(e)
    }
}

/// An undefined running cost: a barrier crossing, or (no finite bound) an overflow of the
/// cost, which is a divergence.
pub(crate) fn cost_stop(index: usize, time: f64, value: f64, bound: f64) -> Stop {
    if bound.is_finite() {
        Stop::Outcome(Outcome::BarrierCrossed {
            time,
            index,
            value,
            bound,
        })
    } else {
        Stop::Outcome(Outcome::Diverged {
            time,
            what: "running cost".into(),
            index,
            value,
        })
    }
}

/// Maps an error of the closed loop at time `t` to an outcome where it is a numerical event;
/// an event whose own time is not finite is placed at `t`.
pub(crate) fn classify(err: control::Error, t: f64) -> Stop {
    match classify_event(err, t) {
        Stop::Outcome(o) => Stop::Outcome(o.at_finite_time(t)),
        hard @ Stop::Hard(_) => hard,
    }
}

fn classify_event(err: control::Error, t: f64) -> Stop {
    use control::Error as C;
    match err {
        C::CostUndefined {
            index,
            time,
            value,
            bound,
        }
        | C::Critic(critic::Error::CostUndefined {
            index,
            time,
            value,
            bound,
        }) => cost_stop(index, time, value, bound),
        C::Critic(critic::Error::StepTooLarge {
            dt,
            stiffness,
            bound,
        }) => Stop::Outcome(Outcome::StepTooLarge {
            time: t,
            dt,
            stiffness,
            bound,
        }),
        C::Critic(critic::Error::NonFinite { what, time }) => Stop::Outcome(Outcome::Diverged {
            time,
            what,
            index: 0,
            value: f64::NAN,
        }),
        C::ControlUndefined {
            what,
            index,
            time,
            value,
            bound,
        } => Stop::Outcome(Outcome::ControlUndefined {
            time,
            what,
            index,
            value,
            bound,
        }),
        C::NonFinite { what, index, time } => Stop::Outcome(Outcome::Diverged {
            time,
            what,
            index,
            value: f64::NAN,
        }),
        other => Stop::Hard(Error::Control(other)),
    }
}

pub(crate) fn first_non_finite(v: &[f64]) -> Option<(usize, f64)> {
    v.iter()
        .position(|x| !x.is_finite())
        .map(|i0| (i0 + 1, v[i0]))
}

/// `Diverged` if `x` or `w` is non-finite or `max |w_i| > limit`.
pub(crate) fn check_divergence<const N: usize>(
    t: f64,
    x: &SVector<f64, N>,
    w: &DVector<f64>,
    limit: f64,
) -> std::result::Result<(), Stop> {
    // The common case in one branch-free pass of one comparison per entry (vectorisable):
    // `|v| <= f64::MAX` holds exactly for a finite `v` (false for NaN and ±∞), and with the
    // validated finite `limit` `|v| <= limit` implies it. The first offender is looked for only
    // when there is one.
    let within = |v: &[f64], bound: f64| v.iter().fold(true, |ok, v| ok & (v.abs() <= bound));
    let fine = within(x.as_slice(), f64::MAX)
        & if limit.is_finite() {
            within(w.as_slice(), limit)
        } else {
            within(w.as_slice(), f64::MAX) & (limit > 0.0)
        };
    if fine {
        return Ok(());
    }
    if let Some((index, value)) = first_non_finite(x.as_slice()) {
        return Err(Stop::Outcome(Outcome::Diverged {
            time: t,
            what: "state".into(),
            index,
            value,
        }));
    }
    if let Some((index, value)) = first_non_finite(w.as_slice()) {
        return Err(Stop::Outcome(Outcome::Diverged {
            time: t,
            what: "weights".into(),
            index,
            value,
        }));
    }
    if let Some((i0, v)) = w.iter().enumerate().find(|(_, v)| v.abs() > limit) {
        return Err(Stop::Outcome(Outcome::Diverged {
            time: t,
            what: "weights".into(),
            index: i0 + 1,
            value: *v,
        }));
    }
    Ok(())
}

/// The plant, the controller and the sensor between them: one RK4 stage at `(t, x, w)` is
/// the controller's rates at the measured state and the true plant's `xdot` at the true state.
pub(crate) struct Loop<'a, P, C: ?Sized, const N: usize> {
    pub(crate) plant: &'a P,
    pub(crate) cl: &'a mut C,
    pub(crate) sensor: Sensor<N>,
    /// The actuator limits, one per input ([`SimSettings::input_limit`], checked).
    pub(crate) limit: Option<&'a [f64]>,
    /// The true plant's [`ControlAffine::model_key`]: when the controller's model has the same
    /// key, its `f`, `g` at the stage's state are the plant's ([`ControlLaw::model_rate`]).
    pub(crate) plant_key: Option<dynamics::ModelKey>,
}

impl<P, C: ?Sized, const N: usize> Loop<'_, P, C, N> {
    /// The true plant's rate at `(x, u)`: the controller model's, when it has the plant's key
    /// and evaluated `f`, `g` at `x` in the last rates (the same bits), else the plant's `xdot`.
    pub(crate) fn plant_rate<const M: usize>(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
    ) -> SVector<f64, N>
    where
        P: ControlAffine<N, M>,
        C: ControlLaw<N, M>,
    {
        if let Some(key) = &self.plant_key {
            if let Some((k, xdot)) = self.cl.model_rate(x, u) {
                if k == *key {
                    return xdot;
                }
            }
        }
        self.plant.xdot(x, u)
    }
}

/// `u` clipped to the actuator limits `limit` (`[−limit_i, limit_i]`), and whether an entry
/// was clipped. A NaN entry passes through (the divergence checks report it).
pub(crate) fn applied<const M: usize>(
    u: &SVector<f64, M>,
    limit: Option<&[f64]>,
) -> (SVector<f64, M>, bool) {
    let mut out = *u;
    let mut clipped = false;
    if let Some(limit) = limit {
        for (v, l) in out.iter_mut().zip(limit) {
            if v.abs() > *l {
                *v = l.copysign(*v);
                clipped = true;
            }
        }
    }
    (out, clipped)
}

impl<P, C: ?Sized, const N: usize> Loop<'_, P, C, N> {
    /// Evaluates one RK4 stage at `(t, x, w)`: `wdot` into `wdot`, the controller's rates
    /// ([`ControlLaw::rates`]: input, for a learning loop the running cost, whose being
    /// undefined — a barrier crossed — ends the run) and the true plant's `xdot` at the
    /// applied input (the commanded one within the actuator limits).
    pub(crate) fn stage<const M: usize>(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
        limit: f64,
    ) -> std::result::Result<(StageRates<M>, SVector<f64, N>), Stop>
    where
        P: ControlAffine<N, M>,
        C: ControlLaw<N, M>,
    {
        check_divergence(t, x, w, limit)?;
        let r = self
            .cl
            .rates(t, &self.sensor.seen(x), w, wdot)
            .map_err(|e| classify(e, t))?;
        let xdot = self.plant_rate(x, &applied(&r.control.u, self.limit).0);
        Ok((r, xdot))
    }
}

/// `out = a + h * k` without allocation.
pub(crate) fn axpy_into(out: &mut DVector<f64>, a: &DVector<f64>, h: f64, k: &DVector<f64>) {
    out.copy_from(a);
    out.axpy(h, k, 1.0);
}

/// The end-point evaluation at `(t, x, w)`.
pub(crate) struct EndPoint<const N: usize, const M: usize> {
    pub(crate) control: Control<M>,
    /// The running cost (`None` where undefined for a fixed policy).
    pub(crate) theta: Option<f64>,
    /// `Some` when `wdot` (in the caller's buffer) and these rates are those of the next
    /// step's first stage, valid while the loop's evaluation epoch is this one.
    pub(crate) stage: Option<(u64, StageRates<M>, SVector<f64, N>)>,
}

/// The end-point evaluation: input and running cost at `(t, x, w)`. For a learning loop an
/// undefined cost ends the run; for a fixed policy it is recorded as `None`.
///
/// It is computed as a full stage ([`ClosedLoop::rates`], `wdot` into `wdot`) so that the next
/// step can start from it. Where the rates fail, the input and cost are evaluated on their own,
/// exactly as before this reuse existed (a failure of `wdot` there is the next stage's
/// business, not the end point's).
pub(crate) fn end_point<P, C, const N: usize, const M: usize>(
    lp: &mut Loop<'_, P, C, N>,
    t: f64,
    x: &SVector<f64, N>,
    w: &DVector<f64>,
    wdot: &mut DVector<f64>,
) -> std::result::Result<EndPoint<N, M>, Stop>
where
    P: ControlAffine<N, M>,
    C: ControlLaw<N, M> + ?Sized,
{
    let xs = lp.sensor.seen(x);
    let (ctrl, theta, stage) = match lp.cl.rates(t, &xs, w, wdot) {
        Ok(r) => {
            let xdot = lp.plant_rate(x, &applied(&r.control.u, lp.limit).0);
            (
                r.control,
                r.theta,
                epoch(&*lp.cl, &lp.sensor).map(|k| (k, r, xdot)),
            )
        }
        Err(_) => (
            lp.cl.control(t, &xs, w).map_err(|e| classify(e, t))?,
            None,
            None,
        ),
    };
    if let Some((index, value)) = first_non_finite(ctrl.u.as_slice()) {
        return Err(Stop::Outcome(Outcome::Diverged {
            time: t,
            what: "control".into(),
            index,
            value,
        }));
    }
    let theta = match theta {
        Some(v) => Some(v),
        None => match lp.cl.running_cost(t, &xs, &ctrl.mu) {
            Ok(v) => Some(v),
            Err(c) if lp.cl.learns() || !c.bound.is_finite() => {
                return Err(cost_stop(c.index, c.time, c.value, c.bound))
            }
            Err(_) => None,
        },
    };
    Ok(EndPoint {
        control: ctrl,
        theta,
        stage,
    })
}

/// One sample of the run: the initial point (`step` 0) and the end point of every step taken
/// (`step` = the number of steps taken so far), as the core evaluated it.
#[derive(Debug, Clone, Copy)]
pub struct Sample<'s, const N: usize, const M: usize> {
    /// Steps taken when this sample was taken.
    pub step: u64,
    /// Time (s).
    pub t: f64,
    /// The true state.
    pub x: &'s SVector<f64, N>,
    /// The parameters.
    pub w: &'s DVector<f64>,
    /// The commanded input and its parts (feedback `mu`).
    pub control: &'s Control<M>,
    /// The applied input (the commanded one within [`SimSettings::input_limit`]).
    pub applied: SVector<f64, M>,
    /// Whether an entry of the commanded input was clipped.
    pub clipped: bool,
    /// The running cost (`None` where undefined for a fixed policy).
    pub theta: Option<f64>,
}

/// What a run records, called by the [`Simulation`] core. Every method has a no-op default;
/// `()` observes nothing; a pair, a triple and `&mut` of observers are observers (called in
/// order).
pub trait StepObserver<C: ?Sized, const N: usize, const M: usize> {
    /// A sample: the initial point, then the end point of every step.
    fn sample(&mut self, cl: &mut C, s: &Sample<'_, N, M>) {
        let _ = (cl, s);
    }
    /// `Ẇ` of the first stage of the step starting at `t` (a learning loop's parameters).
    fn first_stage(&mut self, t: f64, wdot: &DVector<f64>) {
        let _ = (t, wdot);
    }
}

impl<C: ?Sized, const N: usize, const M: usize> StepObserver<C, N, M> for () {}

impl<C: ?Sized, T: StepObserver<C, N, M> + ?Sized, const N: usize, const M: usize>
    StepObserver<C, N, M> for &mut T
{
    fn sample(&mut self, cl: &mut C, s: &Sample<'_, N, M>) {
        (**self).sample(cl, s);
    }
    fn first_stage(&mut self, t: f64, wdot: &DVector<f64>) {
        (**self).first_stage(t, wdot);
    }
}

impl<C: ?Sized, A, B, const N: usize, const M: usize> StepObserver<C, N, M> for (A, B)
where
    A: StepObserver<C, N, M>,
    B: StepObserver<C, N, M>,
{
    fn sample(&mut self, cl: &mut C, s: &Sample<'_, N, M>) {
        self.0.sample(cl, s);
        self.1.sample(cl, s);
    }
    fn first_stage(&mut self, t: f64, wdot: &DVector<f64>) {
        self.0.first_stage(t, wdot);
        self.1.first_stage(t, wdot);
    }
}

impl<C: ?Sized, A, B, D, const N: usize, const M: usize> StepObserver<C, N, M> for (A, B, D)
where
    A: StepObserver<C, N, M>,
    B: StepObserver<C, N, M>,
    D: StepObserver<C, N, M>,
{
    fn sample(&mut self, cl: &mut C, s: &Sample<'_, N, M>) {
        self.0.sample(cl, s);
        self.1.sample(cl, s);
        self.2.sample(cl, s);
    }
    fn first_stage(&mut self, t: f64, wdot: &DVector<f64>) {
        self.0.first_stage(t, wdot);
        self.1.first_stage(t, wdot);
        self.2.first_stage(t, wdot);
    }
}

/// Where the core is.
enum Phase {
    /// The initial point is not evaluated yet.
    New,
    /// Stepping.
    Running,
    /// The run ended with this outcome (its time finite).
    Ended(Outcome),
}

/// The stepping core: fixed-step classical RK4 of the true plant and the controller's
/// parameters, as documented at [`crate::simulate`] (which is this core with the default
/// observers). [`Simulation::step`] takes one step (the first call evaluates the initial point
/// first), [`Simulation::run`] steps to the end. Allocation-free per step.
pub struct Simulation<'a, P, C: ?Sized, const N: usize, const M: usize> {
    lp: Loop<'a, P, C, N>,
    n_steps: u64,
    dt: f64,
    t0: f64,
    limit: f64,
    learns: bool,
    x: SVector<f64, N>,
    w: DVector<f64>,
    k1w: DVector<f64>,
    k2w: DVector<f64>,
    k3w: DVector<f64>,
    k4w: DVector<f64>,
    ws: DVector<f64>,
    /// The last end point's rates (`wdot` in `k1w`), the next step's first stage while the
    /// loop's evaluation epoch is unchanged.
    pending: Option<(u64, StageRates<M>, SVector<f64, N>)>,
    steps: u64,
    t_end: f64,
    phase: Phase,
    /// The metrics funnel when the run ends at its first sample outside it
    /// ([`SimSettings::stop_at_first_violation`]).
    stop_funnel: Option<ppf::Funnel<N>>,
}

impl<'a, P, C: ?Sized, const N: usize, const M: usize> Simulation<'a, P, C, N, M>
where
    P: ControlAffine<N, M>,
    C: ControlLaw<N, M>,
{
    /// The core for `plant` under `cl` from `x0` with `settings` (their integration, noise,
    /// input limit and divergence parts; the recording parts are the observers' business).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for bad settings ([`SimSettings::validate`], an
    /// `input_limit` entry that is not positive), [`Error::Interrupted`] when an interrupt is
    /// pending, [`Error::DimensionMismatch`] for a comparison cost whose `r` has not one entry
    /// per input, an `input_limit` of another length, or `initial_parameters` that disagree
    /// with `parameter_count`.
    pub fn new(
        plant: &'a P,
        cl: &'a mut C,
        x0: &SVector<f64, N>,
        settings: &'a SimSettings<N>,
    ) -> Result<Self> {
        let (n_steps, _) = settings.validate()?;
        if crate::interrupt::requested() {
            return Err(Error::Interrupted { time: settings.t0 });
        }
        if let Some(cc) = &settings.comparison_cost {
            if cc.r.len() != M {
                return Err(Error::DimensionMismatch {
                    what: "comparison_cost.r (one input weight per input)".into(),
                    expected: M,
                    got: cc.r.len(),
                });
            }
        }
        let input_limit = settings.validate_input_limit(M)?;
        let stop_funnel = if settings.stop_at_first_violation {
            Some(crate::run::metrics_funnel_for(cl, settings)?.clone())
        } else {
            None
        };
        let p = cl.parameter_count();
        let w = cl.initial_parameters();
        if w.len() != p {
            return Err(Error::DimensionMismatch {
                what: "initial parameters".into(),
                expected: p,
                got: w.len(),
            });
        }
        Ok(Self {
            learns: cl.learns(),
            lp: Loop {
                plant,
                cl,
                sensor: Sensor::new(settings.measurement_noise.as_ref()),
                limit: input_limit,
                plant_key: plant.model_key(),
            },
            n_steps,
            dt: settings.dt,
            t0: settings.t0,
            limit: settings.divergence_limit,
            x: *x0,
            w,
            k1w: DVector::zeros(p),
            k2w: DVector::zeros(p),
            k3w: DVector::zeros(p),
            k4w: DVector::zeros(p),
            ws: DVector::zeros(p),
            pending: None,
            steps: 0,
            t_end: settings.t0,
            phase: Phase::New,
            stop_funnel,
        })
    }

    /// The controller.
    pub fn controller(&mut self) -> &mut C {
        self.lp.cl
    }

    /// The true state (of the last finite step; `x0` before the first).
    #[must_use]
    pub fn state(&self) -> &SVector<f64, N> {
        &self.x
    }

    /// The parameters (of the last finite step).
    #[must_use]
    pub fn weights(&self) -> &DVector<f64> {
        &self.w
    }

    /// Steps taken.
    #[must_use]
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Steps of the whole horizon.
    #[must_use]
    pub fn step_count(&self) -> u64 {
        self.n_steps
    }

    /// The time of the last finite step (`t0` before the first); once ended, the outcome's
    /// time.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.t_end
    }

    /// The outcome once the run has ended.
    #[must_use]
    pub fn outcome(&self) -> Option<&Outcome> {
        match &self.phase {
            Phase::Ended(o) => Some(o),
            _ => None,
        }
    }

    /// Ends the run with `o` (placed at a finite time).
    fn end(&mut self, o: Outcome) -> Outcome {
        let o = o.at_finite_time(self.t_end);
        if let Some(time) = o.time() {
            self.t_end = time;
        }
        self.phase = Phase::Ended(o.clone());
        o
    }

    /// Samples the end point `end` at `(t, x, w)` for the observers; with
    /// [`SimSettings::stop_at_first_violation`], the sample's first component outside the
    /// metrics funnel as the run's end ([`Outcome::BarrierCrossed`] at `t`, `e_i` → `i`).
    fn sample<O: StepObserver<C, N, M>>(
        &mut self,
        obs: &mut O,
        t: f64,
        end: &EndPoint<N, M>,
    ) -> Option<Outcome> {
        let (applied, clipped) = applied(&end.control.u, self.lp.limit);
        let s = Sample {
            step: self.steps,
            t,
            x: &self.x,
            w: &self.w,
            control: &end.control,
            applied,
            clipped,
            theta: end.theta,
        };
        obs.sample(self.lp.cl, &s);
        let funnel = self.stop_funnel.as_ref()?;
        let e = self.x - self.lp.cl.reference(t);
        let ratios = funnel.ratios(&e, t);
        ratios
            .iter()
            .position(|r| *r >= 1.0)
            .map(|i0| Outcome::BarrierCrossed {
                time: t,
                index: i0 + 1,
                value: e[i0],
                bound: funnel.bound(i0, t),
            })
    }

    /// The initial point: a learning loop whose cost is undefined there cannot start
    /// ([`Outcome::Infeasible`]).
    fn start<O: StepObserver<C, N, M>>(&mut self, obs: &mut O) -> Result<Option<Outcome>> {
        let t0 = self.t0;
        self.phase = Phase::Running;
        if let Err(Stop::Outcome(o)) = check_divergence(t0, &self.x, &self.w, self.limit) {
            return Ok(Some(self.end(o)));
        }
        let end0 = match end_point(&mut self.lp, t0, &self.x, &self.w, &mut self.k1w) {
            Ok(v) => v,
            Err(Stop::Outcome(Outcome::BarrierCrossed {
                time,
                index,
                value,
                bound,
            })) => {
                return Ok(Some(self.end(Outcome::Infeasible {
                    time,
                    index,
                    value,
                    bound,
                })))
            }
            Err(Stop::Outcome(o)) => return Ok(Some(self.end(o))),
            Err(Stop::Hard(e)) => return Err(e),
        };
        if let Some(o) = self.sample(obs, t0, &end0) {
            return Ok(Some(self.end(o)));
        }
        self.pending = end0.stage;
        Ok(None)
    }

    /// Takes one step (the first call evaluates and samples the initial point first) and
    /// samples its end point. `Some(outcome)` once the run has ended: at an event, or
    /// [`Outcome::Completed`] after the last step of the horizon (and at every call after).
    ///
    /// # Errors
    /// Hard (non-numerical) errors of the loop; [`Error::Interrupted`] when an interrupt was
    /// requested (checked every [`crate::interrupt::CHECK_EVERY`] steps).
    pub fn step<O: StepObserver<C, N, M>>(&mut self, obs: &mut O) -> Result<Option<Outcome>> {
        match &self.phase {
            Phase::Ended(o) => return Ok(Some(o.clone())),
            Phase::New => {
                if let Some(o) = self.start(obs)? {
                    return Ok(Some(o));
                }
            }
            Phase::Running => {}
        }
        let i = self.steps;
        if i >= self.n_steps {
            return Ok(Some(self.end(Outcome::Completed)));
        }
        let (t0, dt) = (self.t0, self.dt);
        // With t0 = 0 (the default) these are i dt and (i + 1) dt bit for bit.
        let t = t0 + i as f64 * dt;
        let t1 = t0 + (i + 1) as f64 * dt;
        if i.is_multiple_of(crate::interrupt::CHECK_EVERY) && crate::interrupt::requested() {
            return Err(Error::Interrupted { time: t });
        }
        match self.advance(obs, t, t1) {
            Ok((x_new, end)) => {
                self.x = x_new;
                self.w.copy_from(&self.ws);
                self.steps += 1;
                self.t_end = t1;
                if let Some(o) = self.sample(obs, t1, &end) {
                    return Ok(Some(self.end(o)));
                }
                self.pending = end.stage;
                if self.steps >= self.n_steps {
                    return Ok(Some(self.end(Outcome::Completed)));
                }
                Ok(None)
            }
            Err(Stop::Outcome(o)) => Ok(Some(self.end(o))),
            Err(Stop::Hard(e)) => Err(e),
        }
    }

    /// Steps to the end of the horizon or the first event; returns the outcome (its time
    /// finite).
    ///
    /// # Errors
    /// As [`Simulation::step`].
    pub fn run<O: StepObserver<C, N, M>>(&mut self, obs: &mut O) -> Result<Outcome> {
        loop {
            if let Some(o) = self.step(obs)? {
                return Ok(o);
            }
        }
    }

    /// `Ẇ` at the last sample `(t_last, x, w)` for a completed run: the last end point's,
    /// when it is still valid, else evaluated (`None` when that fails or is not finite).
    pub fn last_wdot(&mut self, t_last: f64) -> Option<&DVector<f64>> {
        let have = match self.pending {
            Some((k, _, _)) if epoch(&*self.lp.cl, &self.lp.sensor) == Some(k) => true,
            _ => self
                .lp
                .cl
                .parameter_rate(
                    t_last,
                    &self.lp.sensor.seen(&self.x),
                    &self.w,
                    &mut self.k1w,
                )
                .is_ok(),
        };
        (have && self.k1w.iter().all(|v| v.is_finite())).then_some(&self.k1w)
    }

    /// One RK4 step from `(t, x, w)` to `t1`: the new state (the weights in `ws`) and the end
    /// point's evaluation.
    fn advance<O: StepObserver<C, N, M>>(
        &mut self,
        obs: &mut O,
        t: f64,
        t1: f64,
    ) -> std::result::Result<(SVector<f64, N>, EndPoint<N, M>), Stop> {
        // The step is dt exactly; t1 = (i + 1) dt differs from t + dt by at most an ulp.
        let h = self.dt;
        let (learns, limit) = (self.learns, self.limit);
        let reusable = self.pending.take();
        let Self {
            lp,
            x,
            w,
            k1w,
            k2w,
            k3w,
            k4w,
            ws,
            ..
        } = self;
        let x = *x;
        lp.sensor.draw();
        let xs = lp.sensor.seen(&x);
        lp.cl.before_step(t, &xs, w).map_err(|e| classify(e, t))?;
        // Stage 1 at (t, x, w) is the last end point's evaluation when nothing it depends on
        // changed (the recorder may have changed the buffer).
        let (r1, k1x) = match reusable {
            Some((k, r, xdot)) if epoch(&*lp.cl, &lp.sensor) == Some(k) => (r, xdot),
            _ => match lp.stage(t, &x, w, k1w, limit) {
                Ok(r) => r,
                Err(stop) => {
                    // The step-size check is reported first.
                    if learns {
                        lp.cl
                            .check_step(t, &xs, w, h, None)
                            .map_err(|e| classify(e, t))?;
                    }
                    return Err(stop);
                }
            },
        };
        if learns {
            lp.cl
                .check_step(t, &xs, w, h, r1.y_norm2)
                .map_err(|e| classify(e, t))?;
        }
        obs.first_stage(t, k1w);
        axpy_into(ws, w, 0.5 * h, k1w);
        let k2x = lp
            .stage(t + 0.5 * h, &(x + k1x * (0.5 * h)), ws, k2w, limit)?
            .1;
        axpy_into(ws, w, 0.5 * h, k2w);
        let k3x = lp
            .stage(t + 0.5 * h, &(x + k2x * (0.5 * h)), ws, k3w, limit)?
            .1;
        axpy_into(ws, w, h, k3w);
        let k4x = lp.stage(t1, &(x + k3x * h), ws, k4w, limit)?.1;
        let x_new = x + (k1x + (k2x + k3x) * 2.0 + k4x) * (h / 6.0);
        // ws = w + h/6 (k1 + 2 k2 + 2 k3 + k4)
        ws.copy_from(w);
        ws.axpy(h / 6.0, k1w, 1.0);
        ws.axpy(h / 3.0, k2w, 1.0);
        ws.axpy(h / 3.0, k3w, 1.0);
        ws.axpy(h / 6.0, k4w, 1.0);
        check_divergence(t1, &x_new, ws, limit)?;
        // k1w is free now: the end point's wdot goes there.
        let end = end_point(lp, t1, &x_new, ws, k1w)?;
        Ok((x_new, end))
    }
}

impl<C: ?Sized, T: StepObserver<C, N, M>, const N: usize, const M: usize> StepObserver<C, N, M>
    for Option<T>
{
    fn sample(&mut self, cl: &mut C, s: &Sample<'_, N, M>) {
        if let Some(o) = self {
            o.sample(cl, s);
        }
    }
    fn first_stage(&mut self, t: f64, wdot: &DVector<f64>) {
        if let Some(o) = self {
            o.first_stage(t, wdot);
        }
    }
}
