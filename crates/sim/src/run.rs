//! [`simulate`]: the [`Simulation`] core with the default observers, and the run's metrics.

use control::{ControlLaw, Preflight};
use dynamics::ControlAffine;
use nalgebra::SVector;
use ppf::Funnel;

use crate::error::Result;
use crate::metrics::{BufferMetrics, Failure, FailureKind, Integrator, Metrics, Recorder};
use crate::observe::{MetricsObserver, Progress, TraceObserver};
use crate::outcome::Outcome;
use crate::settings::SimSettings;
use crate::simulation::Simulation;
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

/// The funnel a run of `cl` is measured by: the controller's own error funnel when its cost
/// has one (prescribed performance), otherwise [`SimSettings::metrics_funnel`].
///
/// # Errors
/// [`crate::Error::InvalidSetting`] (`metrics_funnel`) when neither has one.
pub fn metrics_funnel_for<'a, C: ControlLaw<N, M> + ?Sized, const N: usize, const M: usize>(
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
/// [`crate::Error::Control`] from [`control::preflight`]; as [`metrics_funnel_for`].
pub fn preflight_for<C: ControlLaw<N, M> + ?Sized, const N: usize, const M: usize>(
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
/// It is the stepping core [`Simulation`] with the default observers
/// ([`crate::observe`]: the metrics, the trace when [`SimSettings::record_trace`], the
/// progress) and the end-of-run metrics; a caller who records less can step the core with
/// observers of its own.
///
/// # Errors
/// [`crate::Error::InvalidSetting`] for bad settings (also a run without a funnel to measure it by,
/// [`metrics_funnel_for`], and an `input_limit` entry that is not positive),
/// [`crate::Error::DimensionMismatch`] for a loop whose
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
    simulate_dyn(plant, cl, x0, settings, DynObserver(&mut observer))
}

/// [`Observer`] behind a pointer, so that [`simulate_dyn`] is one function per plant and size.
struct DynObserver<'a>(&'a mut dyn Observer);

impl Observer for DynObserver<'_> {
    fn progress(&mut self, t: f64) {
        self.0.progress(t);
    }
}

/// [`simulate`] with the control law and the observer behind pointers, so that its loop is
/// compiled once per plant type and size instead of once per control law and observer type.
/// `experiment`'s study and plant sizes close 56 kinds of loop around about ten plant types:
/// generic, sim's functions were 11 % of that crate's LLVM IR, and 3 % behind the pointer
/// (`cargo llvm-lines`, docs/PERFORMANCE.md, issue 25). The law's methods are called through
/// its vtable, a few calls per RK4 stage against the microseconds of the stage itself; the
/// arithmetic, and so every result, is the same to the bit.
fn simulate_dyn<P, const N: usize, const M: usize>(
    plant: &P,
    cl: &mut dyn ControlLaw<N, M>,
    x0: &SVector<f64, N>,
    settings: &SimSettings<N>,
    observer: DynObserver<'_>,
) -> Result<Run>
where
    P: ControlAffine<N, M>,
{
    let mut sim = Simulation::new(plant, cl, x0, settings)?;
    let (dt, t0, limit) = (settings.dt, settings.t0, settings.divergence_limit);
    let n_steps = sim.step_count();
    let preflight = preflight_for(&*sim.controller(), x0, settings)?;
    let funnel = metrics_funnel_for(&*sim.controller(), settings)?.clone();
    let learns = sim.controller().learns();
    let p = sim.weights().len();
    let trace = if settings.record_trace {
        Some(TraceObserver::new(settings, funnel.clone())?)
    } else {
        None
    };
    let mut obs = (
        MetricsObserver::new(settings, funnel, p, M)?,
        trace,
        Progress::new(observer, t0),
    );
    let outcome = sim.run(&mut obs)?;
    let (mut mo, trace, _) = obs;
    let t_end = sim.time();
    let steps = sim.steps();
    // |Ẇ| at the last sample (for wdot_norm_last_1s), when the run ended on a finite point.
    if learns && p > 0 && !mo.metrics.is_empty() && outcome.is_completed() {
        let t_last = mo.metrics.last_time().unwrap_or(t_end);
        if let Some(wd) = sim.last_wdot(t_last) {
            mo.metrics.push_wdot(t_last, wd.norm());
        }
    }
    // A crossing of the error funnel at a stage counts in the funnel metrics (a crossed run
    // has a ratio of at least 1 and a violation).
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
            mo.metrics.push_crossing(time, &ratios);
        }
    }
    let sm = mo.metrics.finish(learns);
    let w = sim.weights().clone();
    let x = *sim.state();
    let (full_rank_time, max_rank_bbt, trace) = match trace {
        Some(tr) => (tr.full_rank_time, tr.max_rank_bbt, tr.trace),
        None => (None, 0, Vec::new()),
    };
    let cl = sim.controller();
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
            full_rank_time_s: full_rank_time,
            max_rank_bbt: max_rank_bbt.max(d.rank_bbt),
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
        comparison_cost_integral: mo.comparison_cost_integral(),
        saturated_time_s: mo.saturated_time(),
        buffer,
    };
    Ok(Run {
        outcome,
        trace,
        metrics,
        preflight: Some(preflight),
        sizes: (N, M, p),
        final_state: x.iter().copied().collect(),
    })
}
