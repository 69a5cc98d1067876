//! The default observers of a run ([`crate::simulate`] is the [`crate::Simulation`] core with
//! these): the SPEC §7 metrics sampled at every step ([`MetricsObserver`]), the trace every
//! `trace_period` with the buffer diagnostics of its rows ([`TraceObserver`]), and the
//! caller's progress callback about once per simulated second ([`Progress`]).

use control::ControlLaw;
use nalgebra::DVector;
use ppf::Funnel;

use crate::metrics::MetricsRecorder;
use crate::run::Observer;
use crate::settings::SimSettings;
use crate::simulation::{Sample, StepObserver};
use crate::trace::TraceRow;

/// The SPEC §7 metrics of a run, sampled at every step: errors, funnel ratios, inputs,
/// running cost, weights and `|Ẇ|` ([`MetricsRecorder`]), the trapezoid of the comparison
/// cost ([`SimSettings::comparison_cost`]) and the time spent at the actuator limits.
#[derive(Debug, Clone)]
pub struct MetricsObserver<'a, const N: usize> {
    settings: &'a SimSettings<N>,
    funnel: Funnel<N>,
    /// The samples.
    pub metrics: MetricsRecorder,
    /// Trapezoid of the comparison cost: last `(t, value)` and the running sum (`None` once
    /// the cost was undefined at a sample).
    comparison_last: Option<(f64, f64)>,
    comparison_sum: Option<f64>,
    /// Whether there are actuator limits, and the last sample's `(t, clipped)` with the
    /// trapezoid of the clipped indicator so far.
    limited: bool,
    saturated_last: Option<(f64, bool)>,
    saturated_time: f64,
}

impl<'a, const N: usize> MetricsObserver<'a, N> {
    /// Metrics of a run with `p` parameters and `settings`, measured by `funnel`
    /// ([`crate::metrics_funnel_for`]); room for the samples of the whole horizon.
    ///
    /// # Errors
    /// As [`SimSettings::validate`] and [`SimSettings::validate_input_limit`] (for `m`
    /// inputs).
    pub fn new(
        settings: &'a SimSettings<N>,
        funnel: Funnel<N>,
        p: usize,
        m: usize,
    ) -> crate::Result<Self> {
        let (n_steps, _) = settings.validate()?;
        let limited = settings.validate_input_limit(m)?.is_some();
        let capacity = (n_steps as usize).saturating_add(2);
        Ok(Self {
            settings,
            funnel,
            metrics: MetricsRecorder::with_settings(p, capacity, &settings.metrics),
            comparison_last: None,
            comparison_sum: settings.comparison_cost.as_ref().map(|_| 0.0),
            limited,
            saturated_last: None,
            saturated_time: 0.0,
        })
    }

    /// The integral of the comparison cost (trapezoid over the samples), `None` without one or
    /// once it was undefined at a sample.
    #[must_use]
    pub fn comparison_cost_integral(&self) -> Option<f64> {
        self.comparison_sum
    }

    /// Time spent with an input at its limit (trapezoid of the indicator), `None` without
    /// limits.
    #[must_use]
    pub fn saturated_time(&self) -> Option<f64> {
        self.limited.then_some(self.saturated_time)
    }
}

impl<C: ControlLaw<N, M> + ?Sized, const N: usize, const M: usize> StepObserver<C, N, M>
    for MetricsObserver<'_, N>
{
    fn sample(&mut self, cl: &mut C, s: &Sample<'_, N, M>) {
        let (t, ctrl) = (s.t, s.control);
        if self.limited {
            if let Some((t0, was)) = self.saturated_last {
                self.saturated_time +=
                    0.5 * (f64::from(u8::from(was)) + f64::from(u8::from(s.clipped))) * (t - t0);
            }
            self.saturated_last = Some((t, s.clipped));
        }
        let x_r = cl.reference(t);
        let e = s.x - x_r;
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
            s.applied.as_slice(),
            s.theta,
            s.w.as_slice(),
        );
        self.metrics.push_feedback(t, ctrl.mu.as_slice());
    }

    fn first_stage(&mut self, t: f64, wdot: &DVector<f64>) {
        self.metrics.push_wdot(t, wdot.norm());
    }
}

/// The trace of a run (SPEC §7 `trace.csv`): a row at the initial point and every
/// `trace_every` steps, with the buffer status of a learning loop at each row (its first
/// full-rank time and largest `rank(B Bᵀ)` kept for the metrics).
#[derive(Debug, Clone)]
pub struct TraceObserver<const N: usize> {
    funnel: Funnel<N>,
    trace_every: u64,
    /// The rows.
    pub trace: Vec<TraceRow>,
    /// The first row's time at which the buffer had full rank.
    pub full_rank_time: Option<f64>,
    /// The largest `rank(B Bᵀ)` at a row.
    pub max_rank_bbt: usize,
}

impl<const N: usize> TraceObserver<N> {
    /// The trace of a run with `settings` ([`SimSettings::trace_period`]), `funnel` giving
    /// its `rho` columns; room for its rows.
    ///
    /// # Errors
    /// As [`SimSettings::validate`].
    pub fn new(settings: &SimSettings<N>, funnel: Funnel<N>) -> crate::Result<Self> {
        let (n_steps, trace_every) = settings.validate()?;
        let capacity = (n_steps as usize).saturating_add(2);
        Ok(Self {
            funnel,
            trace_every: trace_every.max(1),
            trace: Vec::with_capacity(capacity / trace_every.max(1) as usize + 2),
            full_rank_time: None,
            max_rank_bbt: 0,
        })
    }
}

impl<C: ControlLaw<N, M> + ?Sized, const N: usize, const M: usize> StepObserver<C, N, M>
    for TraceObserver<N>
{
    fn sample(&mut self, cl: &mut C, s: &Sample<'_, N, M>) {
        if !s.step.is_multiple_of(self.trace_every) {
            return;
        }
        let (t, w) = (s.t, s.w);
        let x_r = cl.reference(t);
        let e = s.x - x_r;
        let status = cl.diagnostics().and_then(|d| d.buffer_status(t, w));
        if let Some(st) = status {
            self.max_rank_bbt = self.max_rank_bbt.max(st.rank_bbt);
            if self.full_rank_time.is_none()
                && st.required_rank > 0
                && st.rank_bbt >= st.required_rank
            {
                self.full_rank_time = Some(t);
            }
        }
        let f = &self.funnel;
        let rho: Vec<f64> = (0..N).map(|i0| ppf::Ppf::value(f.ppf(i0), t)).collect();
        self.trace.push(TraceRow {
            t,
            x: s.x.iter().copied().collect(),
            xr: x_r.iter().copied().collect(),
            e: e.iter().copied().collect(),
            rho,
            u: s.applied.iter().copied().collect(),
            theta: s.theta,
            w: w.iter().copied().collect(),
            buffer_stored: status.map_or(0, |st| st.stored),
            buffer_rank: status.map_or(0, |st| st.rank_b),
            sigma_min: status.map_or(0.0, |st| {
                if st.sigma_min.is_finite() {
                    st.sigma_min
                } else {
                    0.0
                }
            }),
        });
    }
}

/// The caller's [`Observer`] told the simulated time after the first sample at or past each
/// whole second from `t0 + 1`.
#[derive(Debug, Clone)]
pub struct Progress<O> {
    observer: O,
    next: f64,
}

impl<O: Observer> Progress<O> {
    /// Progress of a run starting at `t0`.
    pub fn new(observer: O, t0: f64) -> Self {
        Self {
            observer,
            next: t0 + 1.0,
        }
    }
}

impl<C: ?Sized, O: Observer, const N: usize, const M: usize> StepObserver<C, N, M> for Progress<O> {
    fn sample(&mut self, _cl: &mut C, s: &Sample<'_, N, M>) {
        if s.step > 0 && s.t + 1e-9 >= self.next {
            self.observer.progress(s.t);
            self.next = s.t.floor() + 1.0;
        }
    }
}
