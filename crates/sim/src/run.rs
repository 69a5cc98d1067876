//! Fixed-step classical RK4 on `[x; W]` (SPEC §5), with recording, outcomes and metrics.

use control::{Control, ControlLaw, Preflight, StageRates};
use dynamics::ControlAffine;
use nalgebra::{DVector, SVector};
use ppf::Funnel;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};
use crate::metrics::{
    BufferMetrics, Failure, FailureKind, Integrator, Metrics, MetricsRecorder, Recorder,
};
use crate::outcome::Outcome;
use crate::settings::{MeasurementNoise, SimSettings};
use crate::trace::TraceRow;

/// What the caller of [`simulate`] is told while the run goes on (the cold path). Every method
/// has a no-op default; `()` observes nothing, and a closure `FnMut(f64)` is a progress
/// callback.
pub trait Observer {
    /// Called with the simulated time (s) about once per simulated second.
    fn progress(&mut self, t: f64) {
        let _ = t;
    }
}

impl Observer for () {}

impl<F: FnMut(f64)> Observer for F {
    fn progress(&mut self, t: f64) {
        self(t);
    }
}

/// The controller's view of the state: the true state plus the measurement noise sample held
/// over the current step ([`MeasurementNoise`]).
struct Sensor<const N: usize> {
    noise: Option<(SVector<f64, N>, ChaCha8Rng)>,
    current: SVector<f64, N>,
}

impl<const N: usize> Sensor<N> {
    fn new(noise: Option<&MeasurementNoise<N>>) -> Self {
        Self {
            noise: noise.map(|n| (*n.sigma(), ChaCha8Rng::seed_from_u64(n.seed()))),
            current: SVector::zeros(),
        }
    }

    fn noisy(&self) -> bool {
        self.noise.is_some()
    }

    /// Draws the step's sample.
    fn draw(&mut self) {
        if let Some((sigma, rng)) = &mut self.noise {
            for (c, s) in self.current.iter_mut().zip(sigma.iter()) {
                let z: f64 = StandardNormal.sample(rng);
                *c = s * z;
            }
        }
    }

    /// `x` as the controller measures it.
    fn seen(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        if self.noise.is_some() {
            SVector::<f64, N>::from_fn(|i, _| x[i] + self.current[i])
        } else {
            *x
        }
    }
}

/// The loop's evaluation epoch, `None` (nothing reusable) under measurement noise: the
/// measured state changes at every step.
fn epoch<C: ControlLaw<N, M>, const N: usize, const M: usize>(
    cl: &C,
    sensor: &Sensor<N>,
) -> Option<u64> {
    if sensor.noisy() {
        None
    } else {
        cl.evaluation_epoch()
    }
}

/// The result of [`simulate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// How the run ended.
    pub outcome: Outcome,
    /// One row per trace period, up to the last finite step.
    pub trace: Vec<TraceRow>,
    /// The SPEC §7 metrics.
    pub metrics: Metrics,
    /// The pre-flight check of SPEC \[R2\] (run before the simulation).
    pub preflight: Option<Preflight>,
    /// `(states, inputs, parameters)` of the loop: the columns of the trace, known also when
    /// it has no row.
    pub sizes: (usize, usize, usize),
    /// The true state `x` at `metrics.t_end_s`'s last finite step (`x0` when no step was
    /// taken), with `metrics.final_weights` what a continuation of the run starts from.
    pub final_state: Vec<f64>,
}

impl Run {
    /// `trace.csv` of this run (SPEC §7), with the contract's header also for an empty trace.
    ///
    /// # Errors
    /// As [`crate::trace_csv_sized`].
    pub fn trace_csv(&self) -> Result<String> {
        let (n, m, p) = self.sizes;
        crate::trace::trace_csv_sized(&self.trace, n, m, p)
    }

    /// Writes [`Run::trace_csv`] to `path` atomically.
    ///
    /// # Errors
    /// As [`Run::trace_csv`] and [`crate::write_bytes_atomic`].
    pub fn write_trace_csv(&self, path: impl AsRef<std::path::Path>) -> Result<()> {
        crate::io::write_bytes_atomic(path, self.trace_csv()?.as_bytes())
    }
}

/// Why integration stopped early (an [`Outcome`] other than `Completed`).
enum Stop {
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
fn cost_stop(index: usize, time: f64, value: f64, bound: f64) -> Stop {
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
fn classify(err: control::Error, t: f64) -> Stop {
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

fn first_non_finite(v: &[f64]) -> Option<(usize, f64)> {
    v.iter()
        .position(|x| !x.is_finite())
        .map(|i0| (i0 + 1, v[i0]))
}

/// `Diverged` if `x` or `w` is non-finite or `max |w_i| > limit`.
fn check_divergence<const N: usize>(
    t: f64,
    x: &SVector<f64, N>,
    w: &DVector<f64>,
    limit: f64,
) -> std::result::Result<(), Stop> {
    // The common case in one branch-free pass (vectorisable); the first offender is looked for
    // only when there is one.
    let fine = x.iter().fold(true, |ok, v| ok & v.is_finite())
        & w.iter()
            .fold(true, |ok, v| ok & v.is_finite() & (v.abs() <= limit));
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
struct Loop<'a, P, C, const N: usize> {
    plant: &'a P,
    cl: &'a mut C,
    sensor: Sensor<N>,
    /// The actuator limits, one per input ([`SimSettings::input_limit`], checked).
    limit: Option<&'a [f64]>,
}

/// `u` clipped to the actuator limits `limit` (`[−limit_i, limit_i]`), and whether an entry
/// was clipped. A NaN entry passes through (the divergence checks report it).
fn applied<const M: usize>(u: &SVector<f64, M>, limit: Option<&[f64]>) -> (SVector<f64, M>, bool) {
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

impl<P, C, const N: usize> Loop<'_, P, C, N> {
    /// Evaluates one RK4 stage at `(t, x, w)`: `wdot` into `wdot`, the controller's rates
    /// ([`ControlLaw::rates`]: input, for a learning loop the running cost, whose being
    /// undefined — a barrier crossed — ends the run) and the true plant's `xdot` at the
    /// applied input (the commanded one within the actuator limits).
    fn stage<const M: usize>(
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
        let xdot = self.plant.xdot(x, &applied(&r.control.u, self.limit).0);
        Ok((r, xdot))
    }
}

/// `out = a + h * k` without allocation.
fn axpy_into(out: &mut DVector<f64>, a: &DVector<f64>, h: f64, k: &DVector<f64>) {
    out.copy_from(a);
    out.axpy(h, k, 1.0);
}

/// State of the integration shared by the step loop and the end-point recording.
struct Recording<'a, const N: usize> {
    settings: &'a SimSettings<N>,
    /// The funnel of the metrics and the trace (the controller's, else the settings').
    funnel: Funnel<N>,
    metrics: MetricsRecorder,
    trace: Vec<TraceRow>,
    full_rank_time: Option<f64>,
    max_rank_bbt: usize,
    /// Trapezoid of the comparison cost: last `(t, value)` and the running sum (`None` once
    /// the cost was undefined at a sample).
    comparison_last: Option<(f64, f64)>,
    comparison_sum: Option<f64>,
    /// The actuator limits (checked), and the last sample's `(t, clipped)` with the
    /// trapezoid of the clipped indicator so far.
    limit: Option<&'a [f64]>,
    saturated_last: Option<(f64, bool)>,
    saturated_time: f64,
}

impl<const N: usize> Recording<'_, N> {
    /// Records the sample at `(t, x, w)`; `end` is the end-point evaluation there; a trace row
    /// too when `trace_row`. Returns the sample's first component outside the funnel as
    /// `(index (1-based), e_i, bound)`, when there is one.
    fn sample<C: ControlLaw<N, M>, const M: usize>(
        &mut self,
        cl: &mut C,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        end: &EndPoint<N, M>,
        trace_row: bool,
    ) -> Option<(usize, f64, f64)> {
        let (ctrl, theta) = (&end.control, end.theta);
        let (u, clipped) = applied(&ctrl.u, self.limit);
        if self.limit.is_some() {
            if let Some((t0, was)) = self.saturated_last {
                self.saturated_time +=
                    0.5 * (f64::from(u8::from(was)) + f64::from(u8::from(clipped))) * (t - t0);
            }
            self.saturated_last = Some((t, clipped));
        }
        let x_r = cl.reference(t);
        let e = x - x_r;
        let ratios = self.funnel.ratios(&e, t);
        let outside = ratios
            .iter()
            .position(|r| *r >= 1.0)
            .map(|i0| (i0 + 1, e[i0], self.funnel.bound(i0, t)));
        if let Some(cc) = &self.settings.comparison_cost {
            match (
                cc.evaluate(&e, &x_r, ctrl.mu.as_slice(), t),
                self.comparison_sum,
            ) {
                (Some(v), Some(sum)) => {
                    if let Some((t0, v0)) = self.comparison_last {
                        self.comparison_sum = Some(sum + 0.5 * (v0 + v) * (t - t0));
                    }
                    self.comparison_last = Some((t, v));
                }
                _ => self.comparison_sum = None,
            }
        }
        self.metrics.push(
            t,
            e.as_slice(),
            ratios.as_slice(),
            u.as_slice(),
            theta,
            w.as_slice(),
        );
        self.metrics.push_feedback(t, ctrl.mu.as_slice());
        if trace_row {
            let status = cl.diagnostics().and_then(|d| d.buffer_status(t, w));
            if let Some(s) = status {
                self.max_rank_bbt = self.max_rank_bbt.max(s.rank_bbt);
                if self.full_rank_time.is_none()
                    && s.required_rank > 0
                    && s.rank_bbt >= s.required_rank
                {
                    self.full_rank_time = Some(t);
                }
            }
            let f = &self.funnel;
            let rho: Vec<f64> = (0..N).map(|i0| ppf::Ppf::value(f.ppf(i0), t)).collect();
            self.trace.push(TraceRow {
                t,
                x: x.iter().copied().collect(),
                xr: x_r.iter().copied().collect(),
                e: e.iter().copied().collect(),
                rho,
                u: u.iter().copied().collect(),
                theta,
                w: w.iter().copied().collect(),
                buffer_stored: status.map_or(0, |s| s.stored),
                buffer_rank: status.map_or(0, |s| s.rank_b),
                sigma_min: status.map_or(0.0, |s| {
                    if s.sigma_min.is_finite() {
                        s.sigma_min
                    } else {
                        0.0
                    }
                }),
            });
        }
        outside
    }
}

/// The end-point evaluation at `(t, x, w)`.
struct EndPoint<const N: usize, const M: usize> {
    control: Control<M>,
    /// The running cost (`None` where undefined for a fixed policy).
    theta: Option<f64>,
    /// `Some` when `wdot` (in the caller's buffer) and these rates are those of the next
    /// step's first stage, valid while the loop's evaluation epoch is this one.
    stage: Option<(u64, StageRates<M>, SVector<f64, N>)>,
}

/// The end-point evaluation: input and running cost at `(t, x, w)`. For a learning loop an
/// undefined cost ends the run; for a fixed policy it is recorded as `None`.
///
/// It is computed as a full stage ([`ClosedLoop::rates`], `wdot` into `wdot`) so that the next
/// step can start from it. Where the rates fail, the input and cost are evaluated on their own,
/// exactly as before this reuse existed (a failure of `wdot` there is the next stage's
/// business, not the end point's).
fn end_point<P, C, const N: usize, const M: usize>(
    lp: &mut Loop<'_, P, C, N>,
    t: f64,
    x: &SVector<f64, N>,
    w: &DVector<f64>,
    wdot: &mut DVector<f64>,
) -> std::result::Result<EndPoint<N, M>, Stop>
where
    P: ControlAffine<N, M>,
    C: ControlLaw<N, M>,
{
    let xs = lp.sensor.seen(x);
    let (ctrl, theta, stage) = match lp.cl.rates(t, &xs, w, wdot) {
        Ok(r) => {
            let xdot = lp.plant.xdot(x, &applied(&r.control.u, lp.limit).0);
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

/// The funnel a run of `cl` is measured by: the controller's own error funnel when its cost
/// has one (prescribed performance), otherwise [`SimSettings::metrics_funnel`].
///
/// # Errors
/// [`Error::InvalidSetting`] (`metrics_funnel`) when neither has one.
pub fn metrics_funnel_for<'a, C: ControlLaw<N, M>, const N: usize, const M: usize>(
    cl: &'a C,
    settings: &'a SimSettings<N>,
) -> Result<&'a Funnel<N>> {
    cl.cost()
        .error_funnel()
        .or(settings.metrics_funnel.as_ref())
        .ok_or_else(|| {
            crate::error::invalid(
                "metrics_funnel",
                f64::NAN,
                "the controller's cost has no error funnel (a quadratic cost): give the funnel \
                 the run is measured by in SimSettings::metrics_funnel",
            )
        })
}

/// Runs the pre-flight check of SPEC \[R2\] for `cl` from `x0`: the loop's own funnels when its
/// cost has them (prescribed performance), otherwise the settings' metrics funnel and fallback
/// reference funnel.
///
/// # Errors
/// [`Error::Control`] from [`control::preflight`]; as [`metrics_funnel_for`].
pub fn preflight_for<C: ControlLaw<N, M>, const N: usize, const M: usize>(
    cl: &C,
    x0: &SVector<f64, N>,
    settings: &SimSettings<N>,
) -> Result<Preflight> {
    let cost = cl.cost();
    let ef = metrics_funnel_for(cl, settings)?;
    let rf = if cost.error_funnel().is_some() {
        cost.reference_funnel()
    } else {
        settings.preflight_reference_funnel.as_ref()
    };
    Ok(control::preflight_from(
        |t| cl.reference(t),
        settings.t0,
        x0,
        ef,
        rf,
        settings.horizon,
    )?)
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// `failure` of the metrics for an outcome (`None` when completed); `n` = number of states
/// (to split the cost's index into error and reference barriers).
#[must_use]
pub fn failure_of(outcome: &Outcome, n: usize, divergence_limit: f64) -> Option<Failure> {
    match outcome {
        Outcome::Completed => None,
        Outcome::Diverged {
            time,
            what,
            index,
            value,
        } => Some(Failure {
            kind: FailureKind::Diverged,
            time_s: *time,
            index: (*index > 0).then_some(*index),
            value: finite(*value),
            bound: (value.is_finite() && what == "weights").then_some(divergence_limit),
            message: if value.is_finite() {
                format!("|{what}[{index}]| = {:e} exceeds the divergence limit {divergence_limit:e} at t = {time:.4} s", value.abs())
            } else {
                format!("non-finite {what} (component {index}) at t = {time:.4} s")
            },
        }),
        Outcome::BarrierCrossed {
            time,
            index,
            value,
            bound,
        }
        | Outcome::Infeasible {
            time,
            index,
            value,
            bound,
        } => {
            let start = matches!(outcome, Outcome::Infeasible { .. });
            let (kind, i, name) = if *index > n {
                (FailureKind::ReferenceBarrier, index - n, format!("xr{}", index - n))
            } else {
                (FailureKind::ErrorBarrier, *index, format!("e{index}"))
            };
            Some(Failure {
                kind,
                time_s: *time,
                index: Some(i),
                value: finite(*value),
                bound: finite(*bound),
                message: format!(
                    "{} barrier of {name} {} at t = {time:.4} s: |{name}| = {} >= bound {}",
                    if *index > n { "reference" } else { "tracking-error" },
                    if start { "violated at the start" } else { "crossed" },
                    value.abs(),
                    bound
                ),
            })
        }
        Outcome::ControlUndefined {
            time,
            what,
            index,
            value,
            bound,
        } => Some(Failure {
            kind: FailureKind::ControlUndefined,
            time_s: *time,
            index: Some(*index),
            value: finite(*value),
            bound: finite(*bound),
            message: format!(
                "control law undefined at t = {time:.4} s: {what} {index} = {value} is outside its funnel ±{bound}"
            ),
        }),
        Outcome::StepTooLarge {
            time,
            dt,
            stiffness,
            bound,
        } => Some(Failure {
            kind: FailureKind::StepTooLarge,
            time_s: *time,
            index: None,
            value: finite(*stiffness),
            bound: finite(*bound),
            message: format!(
                "dt = {dt} s is too large for the critic law at t = {time:.4} s: dt * stiffness = {stiffness} > {bound}"
            ),
        }),
    }
}

/// Integrates the true plant `plant` under the controller `cl` from `x0` with fixed-step
/// classical RK4 on `[x; W]` (SPEC §5). The controller keeps its own model (for its
/// feedforward, its critic and its cost): a model mismatch is simply a `plant` that differs
/// from it. With [`SimSettings::measurement_noise`] the controller sees the measured state,
/// the plant and the metrics the true one.
///
/// 1. before each step at `t_i = t0 + i · dt` ([`SimSettings::t0`], default 0), the
///    measurement noise sample of the step is drawn, then the controller's
///    [`ControlLaw::before_step`] (the recorder
///    is offered the current point when a recording instant is due; the four stages then use
///    the buffer as updated, held constant within the step), and, for a learning loop, its
///    step-size check ([`Outcome::StepTooLarge`] before the step is taken; it is given `|Y|²`
///    of the first stage, [`ControlLaw::check_step`], and takes precedence over an error
///    of that stage);
/// 2. four stages ([`ControlLaw::rates`] and the plant's `xdot = f(x) + g(x) u`); at each, a non-finite or too large state/weight
///    ends the run as [`Outcome::Diverged`], a control law that is undefined there
///    ([`control::Error::ControlUndefined`]) as [`Outcome::ControlUndefined`], and for a
///    learning loop an undefined running cost as [`Outcome::BarrierCrossed`];
/// 3. the end point is checked the same way, then sampled for the metrics (every step) and,
///    every `trace_period`, for the trace.
///
/// The end point is evaluated as a whole stage, and the next step starts from it instead of
/// evaluating the same `(t, x, w)` again when the loop's
/// [`evaluation_epoch`](ControlLaw::evaluation_epoch) is unchanged across `before_step` (it
/// changes when the recorder changes the buffer): the results are the same either way.
///
/// A fixed policy (not [`ControlLaw::learns`]) crossing the barrier goes on: the violation is
/// in the metrics and `cost_integral` is `None`. Nothing non-finite is ever recorded.
/// `observer` is told the progress ([`Observer`]; `()` for none).
///
/// With [`SimSettings::input_limit`] the plant is driven, at every stage, by the commanded
/// input clipped to the limits; the trace, `control_energy` and `saturated_time_s` record the
/// applied input, everything the controller computes the commanded one.
///
/// # Errors
/// [`Error::InvalidSetting`] for bad settings (also a run without a funnel to measure it by,
/// [`metrics_funnel_for`], and an `input_limit` entry that is not positive),
/// [`Error::DimensionMismatch`] for a loop whose
/// `initial_parameters` disagree with `parameter_count`, a comparison cost whose `r` has
/// not one entry per input (`M`) or an `input_limit` of another length, and hard
/// (non-numerical) errors of
/// the loop. Numerical events are [`Outcome`]s, not errors.
pub fn simulate<P, C, O, const N: usize, const M: usize>(
    plant: &P,
    cl: &mut C,
    x0: &SVector<f64, N>,
    settings: &SimSettings<N>,
    mut observer: O,
) -> Result<Run>
where
    P: ControlAffine<N, M>,
    C: ControlLaw<N, M>,
    O: Observer,
{
    let (n_steps, trace_every) = settings.validate()?;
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
    let dt = settings.dt;
    let t0 = settings.t0;
    let limit = settings.divergence_limit;
    let preflight = preflight_for(cl, x0, settings)?;
    let funnel = metrics_funnel_for(cl, settings)?.clone();
    let p = cl.parameter_count();
    let mut w = cl.initial_parameters();
    if w.len() != p {
        return Err(Error::DimensionMismatch {
            what: "initial parameters".into(),
            expected: p,
            got: w.len(),
        });
    }
    let learns = cl.learns();
    let mut x = *x0;
    let (mut k1w, mut k2w, mut k3w, mut k4w, mut ws) = (
        DVector::zeros(p),
        DVector::zeros(p),
        DVector::zeros(p),
        DVector::zeros(p),
        DVector::zeros(p),
    );
    let capacity = (n_steps as usize).saturating_add(2);
    let mut rec = Recording {
        settings,
        funnel,
        metrics: MetricsRecorder::with_settings(p, capacity, &settings.metrics),
        trace: if settings.record_trace {
            Vec::with_capacity(capacity / trace_every.max(1) as usize + 2)
        } else {
            Vec::new()
        },
        full_rank_time: None,
        max_rank_bbt: 0,
        comparison_last: None,
        comparison_sum: settings.comparison_cost.as_ref().map(|_| 0.0),
        limit: input_limit,
        saturated_last: None,
        saturated_time: 0.0,
    };
    let mut steps: u64 = 0;
    let mut t_end = t0;
    let mut pending: Option<(u64, StageRates<M>, SVector<f64, N>)> = None;
    let mut lp = Loop {
        plant,
        cl,
        sensor: Sensor::new(settings.measurement_noise.as_ref()),
        limit: input_limit,
    };

    // The initial point: a learning loop whose cost is undefined here cannot start.
    let outcome = 'run: {
        if let Err(Stop::Outcome(o)) = check_divergence(t0, &x, &w, limit) {
            break 'run o;
        }
        let end0 = match end_point(&mut lp, t0, &x, &w, &mut k1w) {
            Ok(v) => v,
            Err(Stop::Outcome(Outcome::BarrierCrossed {
                time,
                index,
                value,
                bound,
            })) => {
                break 'run Outcome::Infeasible {
                    time,
                    index,
                    value,
                    bound,
                }
            }
            Err(Stop::Outcome(o)) => break 'run o,
            Err(Stop::Hard(e)) => return Err(e),
        };
        let outside = rec.sample(lp.cl, t0, &x, &w, &end0, settings.record_trace);
        if let (true, Some((index, value, bound))) = (settings.stop_at_first_violation, outside) {
            break 'run Outcome::BarrierCrossed {
                time: t0,
                index,
                value,
                bound,
            };
        }
        // The last end point's rates (wdot in k1w), the next step's first stage while the
        // loop's evaluation epoch is unchanged.
        pending = end0.stage;
        let mut next_progress = t0 + 1.0;
        for i in 0..n_steps {
            // With t0 = 0 (the default) these are i dt and (i + 1) dt bit for bit.
            let t = t0 + i as f64 * dt;
            let t1 = t0 + (i + 1) as f64 * dt;
            if i % crate::interrupt::CHECK_EVERY == 0 && crate::interrupt::requested() {
                return Err(Error::Interrupted { time: t });
            }
            // The step is dt exactly; t1 = (i + 1) dt differs from t + dt by at most an ulp.
            let h = dt;
            let reusable = pending.take();
            let step = (|| -> std::result::Result<(SVector<f64, N>, EndPoint<N, M>), Stop> {
                lp.sensor.draw();
                let xs = lp.sensor.seen(&x);
                lp.cl.before_step(t, &xs, &w).map_err(|e| classify(e, t))?;
                // Stage 1 at (t, x, w) is the last end point's evaluation when nothing it
                // depends on changed (the recorder may have changed the buffer).
                let (r1, k1x) = match reusable {
                    Some((k, r, xdot)) if epoch(&*lp.cl, &lp.sensor) == Some(k) => (r, xdot),
                    _ => match lp.stage(t, &x, &w, &mut k1w, limit) {
                        Ok(r) => r,
                        Err(stop) => {
                            // The step-size check is reported first.
                            if learns {
                                lp.cl
                                    .check_step(t, &xs, &w, h, None)
                                    .map_err(|e| classify(e, t))?;
                            }
                            return Err(stop);
                        }
                    },
                };
                if learns {
                    lp.cl
                        .check_step(t, &xs, &w, h, r1.y_norm2)
                        .map_err(|e| classify(e, t))?;
                }
                rec.metrics.push_wdot(t, k1w.norm());
                axpy_into(&mut ws, &w, 0.5 * h, &k1w);
                let k2x = lp
                    .stage(t + 0.5 * h, &(x + k1x * (0.5 * h)), &ws, &mut k2w, limit)?
                    .1;
                axpy_into(&mut ws, &w, 0.5 * h, &k2w);
                let k3x = lp
                    .stage(t + 0.5 * h, &(x + k2x * (0.5 * h)), &ws, &mut k3w, limit)?
                    .1;
                axpy_into(&mut ws, &w, h, &k3w);
                let k4x = lp.stage(t1, &(x + k3x * h), &ws, &mut k4w, limit)?.1;
                let x_new = x + (k1x + (k2x + k3x) * 2.0 + k4x) * (h / 6.0);
                // ws = w + h/6 (k1 + 2 k2 + 2 k3 + k4)
                ws.copy_from(&w);
                ws.axpy(h / 6.0, &k1w, 1.0);
                ws.axpy(h / 3.0, &k2w, 1.0);
                ws.axpy(h / 3.0, &k3w, 1.0);
                ws.axpy(h / 6.0, &k4w, 1.0);
                check_divergence(t1, &x_new, &ws, limit)?;
                // k1w is free now: the end point's wdot goes there.
                let end = end_point(&mut lp, t1, &x_new, &ws, &mut k1w)?;
                Ok((x_new, end))
            })();
            match step {
                Ok((x_new, end)) => {
                    x = x_new;
                    w.copy_from(&ws);
                    steps += 1;
                    t_end = t1;
                    let outside = rec.sample(
                        lp.cl,
                        t1,
                        &x,
                        &w,
                        &end,
                        settings.record_trace && (i + 1) % trace_every == 0,
                    );
                    pending = end.stage;
                    if let (true, Some((index, value, bound))) =
                        (settings.stop_at_first_violation, outside)
                    {
                        break 'run Outcome::BarrierCrossed {
                            time: t1,
                            index,
                            value,
                            bound,
                        };
                    }
                    if t1 + 1e-9 >= next_progress {
                        observer.progress(t1);
                        next_progress = t1.floor() + 1.0;
                    }
                }
                Err(Stop::Outcome(o)) => break 'run o,
                Err(Stop::Hard(e)) => return Err(e),
            }
        }
        Outcome::Completed
    };
    // Every event has a finite time (the last step's end when its own is unknown).
    let outcome = outcome.at_finite_time(t_end);
    if let Some(time) = outcome.time() {
        t_end = time;
    }
    // |Ẇ| at the last sample (for wdot_norm_last_1s), when the run ended on a finite point:
    // the last end point's, already in k1w, unless it has to be evaluated.
    if learns && p > 0 && !rec.metrics.is_empty() && outcome.is_completed() {
        let t_last = rec.metrics.last_time().unwrap_or(t_end);
        let have = match pending {
            Some((k, _, _)) if epoch(&*lp.cl, &lp.sensor) == Some(k) => true,
            _ => lp
                .cl
                .parameter_rate(t_last, &lp.sensor.seen(&x), &w, &mut k1w)
                .is_ok(),
        };
        if have && k1w.iter().all(|v| v.is_finite()) {
            rec.metrics.push_wdot(t_last, k1w.norm());
        }
    }
    // A crossing of the error funnel at a stage counts in the funnel metrics (issue 12: a
    // crossed run reported a ratio below 1 and no violation).
    if let Outcome::BarrierCrossed {
        time,
        index,
        value,
        bound,
    } = outcome
    {
        if (1..=N).contains(&index) && time.is_finite() {
            let ratio = (value.abs() / bound).max(1.0);
            let mut ratios = [0.0; N];
            ratios[index - 1] = if ratio.is_finite() { ratio } else { 1.0 };
            rec.metrics.push_crossing(time, &ratios);
        }
    }
    let sm = rec.metrics.finish(learns);
    let cl = lp.cl;
    let (replay, recorder) = match cl.diagnostics() {
        Some(d) => (Some(d.replay()), Some(d.recorder())),
        None => (None, None),
    };
    let hjb = match cl.diagnostics().map(|d| d.hjb_residual_rms(&w)) {
        Some(Ok(v)) if v.is_finite() => Some(v),
        _ => None,
    };
    let diagnostics = cl.diagnostics().map(|d| {
        (
            d.buffer_diagnostics(&w),
            d.buffer_capacity(),
            d.buffer_swaps(),
        )
    });
    let buffer = match diagnostics {
        Some((Ok(d), capacity, swaps)) => Some(BufferMetrics {
            size: capacity,
            stored: d.stored,
            rank_b: d.rank_b,
            rank_bbt: d.rank_bbt,
            required_rank: d.required_rank,
            sigma_min: if d.sigma_min.is_finite() {
                d.sigma_min
            } else {
                0.0
            },
            sigma_max: if d.sigma_max.is_finite() {
                d.sigma_max
            } else {
                0.0
            },
            rank_tolerance: d.rank_tolerance,
            null_space_dim: d.null_space_dim,
            swaps,
            full_rank_time_s: rec.full_rank_time,
            max_rank_bbt: rec.max_rank_bbt.max(d.rank_bbt),
        }),
        _ => None,
    };
    let horizon = n_steps as f64 * dt;
    let converged = outcome.is_completed()
        && sm
            .convergence_time
            .is_some_and(|t| t - t0 < settings.metrics.converged_horizon_fraction * horizon)
        && sm
            .wdot_norm_last_1s
            .is_some_and(|v| v < settings.metrics.converged_wdot)
        && hjb.is_some_and(|v| v < settings.metrics.converged_hjb);
    let metrics = Metrics {
        status: outcome.status(),
        failure: failure_of(&outcome, N, limit),
        t_end_s: t_end,
        steps,
        dt,
        integrator: Integrator::Rk4,
        replay,
        recorder: recorder.as_ref().map(Recorder::from),
        final_weights: if sm.final_weights.is_empty() {
            w.iter().copied().collect()
        } else {
            sm.final_weights.clone()
        },
        initial_weights: if sm.initial_weights.is_empty() {
            cl.initial_parameters().iter().copied().collect()
        } else {
            sm.initial_weights.clone()
        },
        weight_change_norm: sm.weight_change_norm,
        convergence_time_s: sm.convergence_time,
        convergence_time_paper_s: sm.convergence_time_paper,
        wdot_norm_last_1s: sm.wdot_norm_last_1s,
        hjb_residual_rms: hjb,
        converged,
        max_funnel_ratio: sm.max_funnel_ratio,
        max_funnel_ratio_after_10s: sm.max_funnel_ratio_after_10s,
        first_violation_time_s: sm.first_violation_time,
        settling_time_s: sm.settling,
        rms_error_last_20s: sm.rms_error_last_20s,
        control_energy: sm.control_energy,
        feedback_energy: sm.feedback_energy,
        cost_integral: sm.cost_integral,
        comparison_cost_integral: rec.comparison_sum,
        saturated_time_s: rec.limit.map(|_| rec.saturated_time),
        buffer,
    };
    Ok(Run {
        outcome,
        trace: rec.trace,
        metrics,
        preflight: Some(preflight),
        sizes: (N, M, p),
        final_state: x.iter().copied().collect(),
    })
}
