//! The straightforward reference of [`crate::simulate`]: the whole run — stepping, noise,
//! recording, outcomes, metrics — as one function, the way it was written before the
//! [`crate::Simulation`] core and its observers. Kept so that tests can check that the core
//! with the default observers gives the same runs (not for use).

use control::{ControlLaw, StageRates};
use dynamics::ControlAffine;
use nalgebra::{DVector, SVector};
use ppf::Funnel;

use crate::error::{Error, Result};
use crate::metrics::{BufferMetrics, Integrator, Metrics, MetricsRecorder, Recorder};
use crate::outcome::Outcome;
use crate::run::{failure_of, metrics_funnel_for, preflight_for, Observer, Run};
use crate::settings::SimSettings;
use crate::simulation::{
    applied, axpy_into, check_divergence, classify, end_point, epoch, EndPoint, Loop, Sensor, Stop,
};
use crate::trace::TraceRow;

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
    /// too when `trace_row`.
    fn sample<C: ControlLaw<N, M>, const M: usize>(
        &mut self,
        cl: &mut C,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        end: &EndPoint<N, M>,
        trace_row: bool,
    ) {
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
    }
}

/// [`crate::simulate`] as one function (the reference the tests compare it with).
///
/// # Errors
/// As [`crate::simulate`].
#[doc(hidden)]
pub fn simulate_reference<P, C, O, const N: usize, const M: usize>(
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
        // The straightforward path: the true plant's own `xdot` at every stage.
        plant_key: None,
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
        rec.sample(lp.cl, t0, &x, &w, &end0, settings.record_trace);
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
                    rec.sample(
                        lp.cl,
                        t1,
                        &x,
                        &w,
                        &end,
                        settings.record_trace && (i + 1) % trace_every == 0,
                    );
                    pending = end.stage;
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
