//! Simulation settings.

use nalgebra::SVector;
use ppf::{BarrierPenalty, Funnel};

use crate::error::{invalid, Result};

/// Default step (s), SPEC §5.
pub const DEFAULT_DT: f64 = 1e-3;
/// The finer step offered by SPEC §5 (s).
pub const FINE_DT: f64 = 5e-4;

/// Settings of [`crate::simulate`].
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings<const N: usize> {
    /// Fixed RK4 step (s). Default 1e-3; 5e-4 offered.
    pub dt: f64,
    /// Start time `t0` (s): the steps are at `t0 + i dt` and the run ends at `t0 + horizon`.
    /// Default 0. A later `t0` continues a run in time (the same controller, whose recorder
    /// schedule and reference go on from `t0`, started from a new state: a segment of a run
    /// with state resets, as `crate::known_answer` does). The metrics' times are absolute.
    pub t0: f64,
    /// Simulated horizon (s), the length of the run from `t0`. Default 100.
    pub horizon: f64,
    /// Trace row period (s), a multiple of `dt`. Default 0.01.
    pub trace_period: f64,
    /// Whether the run keeps its trace ([`crate::Run::trace`], one row per `trace_period`)
    /// and samples the buffer status at the trace instants. Default `true`. A Monte Carlo
    /// study that reads only the metrics sets it to `false` ([`SimSettings::without_trace`]):
    /// the trace is then empty, the buffer status is not sampled during the run, and the two
    /// metrics that come from those samples say so: `buffer.full_rank_time_s` is `None` and
    /// `buffer.max_rank_bbt` is the end point's `rank_bbt` alone. Every other metric is
    /// bit-identical to the traced run's (tested): the metrics are sampled at every step,
    /// whatever this says.
    pub record_trace: bool,
    /// `max |W_i|` beyond which the run is `Diverged`. Default 1e8.
    pub divergence_limit: f64,
    /// The funnel of the tracking metrics (`max_funnel_ratio`, trace `rho`) and of the
    /// pre-flight for a controller whose cost has none (a quadratic cost). A controller whose
    /// cost has an error funnel (prescribed performance) is measured by that funnel, the one
    /// it is designed for, and this one is unused: the funnel has one source of truth.
    /// [`crate::simulate`] refuses a run that has neither.
    pub metrics_funnel: Option<Funnel<N>>,
    /// The reference funnel of the pre-flight check for loops whose cost has none (quadratic
    /// costs): by default the loose barrier `beta = 10`, `rho_r = rho_0` of SPEC §10. `None`
    /// skips the reference check for such loops.
    pub preflight_reference_funnel: Option<Funnel<N>>,
    /// A second running cost every loop is judged by besides its own (`comparison_cost_integral`
    /// in the metrics), so that controllers with different costs can be ranked on one cost.
    /// `None` by default.
    pub comparison_cost: Option<ComparisonCost<N>>,
    /// Measurement noise: what the controller sees is `x + n` (module docs of
    /// [`MeasurementNoise`]); the true state drives the plant, the metrics and the funnel.
    /// `None` by default.
    pub measurement_noise: Option<MeasurementNoise<N>>,
    /// The windows and thresholds of the metrics (the paper's suites' values by default).
    pub metrics: crate::metrics::MetricsSettings,
    /// Actuator limits, one per input (the input's units, N·m for a torque): the true plant
    /// is driven by `u_i` clipped to `[−limit_i, limit_i]`. The controller is not told: its
    /// input, cost, learning and an identifier inside it use the commanded input; the trace's
    /// `u`, `control_energy` and the metric `saturated_time_s` (the time some input was
    /// clipped) are the applied input's. `f64::INFINITY` leaves an input unlimited. `None`
    /// (the default) applies the commanded input as it is and reports no `saturated_time_s`.
    /// [`crate::simulate`] checks one entry per input, each positive and not NaN.
    pub input_limit: Option<Vec<f64>>,
    /// Whether the run ends at the first sample outside the metrics funnel (some `|e_i| ≥
    /// alpha_i rho_i(t)`, the sample that sets `first_violation_time_s`), as
    /// [`crate::Outcome::BarrierCrossed`] at that sample's time, component and value, for
    /// every loop. A learner's run already ends where its cost crosses the barrier; this ends
    /// a fixed policy's too, whose run otherwise goes on. For studies that judge a run by
    /// whether it kept the funnel (SPEC §17): `first_violation_time_s` is the same, the
    /// metrics after it (`max_funnel_ratio`, energies) are not taken. Default `false`.
    pub stop_at_first_violation: bool,
}

/// Seeded Gaussian measurement noise held over each integration step (SPEC §11).
///
/// Before each step a sample `n ~ N(0, diag(σ²))` is drawn from a ChaCha8 stream seeded by
/// `seed` and held over the step (a sensor read once per control period); everything the
/// controller computes (its input, learning, cost, recorder, an identifier inside it) sees
/// `x + n`, while the true plant is integrated at `x` and the metrics and funnel use `x`. At
/// `t = 0`, before the first step, `n = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasurementNoise<const N: usize> {
    sigma: SVector<f64, N>,
    seed: u64,
}

impl<const N: usize> MeasurementNoise<N> {
    /// Standard deviations `sigma` (one per state, in the state's units) from the stream
    /// seeded by `seed`; `None` when every `sigma_i` is 0 (no noise).
    ///
    /// # Errors
    /// [`crate::Error::DimensionMismatch`] unless `sigma` has `N` entries;
    /// [`crate::Error::InvalidSetting`] (`measurement_noise[i]`, 1-based) for a negative or
    /// non-finite `sigma_i`.
    pub fn new(sigma: &[f64], seed: u64) -> Result<Option<Self>> {
        if sigma.len() != N {
            return Err(crate::Error::DimensionMismatch {
                what: "measurement_noise (one standard deviation per state)".into(),
                expected: N,
                got: sigma.len(),
            });
        }
        if let Some((i0, v)) = sigma
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
        {
            return Err(invalid(
                crate::Field::entry("measurement_noise", i0 + 1),
                *v,
                "must be finite and >= 0 (state units)",
            ));
        }
        Ok(sigma.iter().any(|v| *v > 0.0).then(|| Self {
            sigma: SVector::from_column_slice(sigma),
            seed,
        }))
    }

    /// The standard deviations (state units).
    #[must_use]
    pub fn sigma(&self) -> &SVector<f64, N> {
        &self.sigma
    }

    /// The seed of the stream.
    #[must_use]
    pub fn seed(&self) -> u64 {
        self.seed
    }
}

/// A prescribed-performance running cost `P(e, x_r, t) + Σ r_j mu_j²` used to rank loops whose
/// own costs differ (SPEC §7: every controller is ranked on the PP cost of the `pp` suite).
#[derive(Debug, Clone, PartialEq)]
pub struct ComparisonCost<const N: usize> {
    /// The barrier penalty (error funnel and reference barrier).
    pub penalty: BarrierPenalty<N>,
    /// Diagonal of `R`: one entry (finite, `>= 0`) per input; [`crate::simulate`] refuses
    /// another length ([`crate::Error::DimensionMismatch`]) instead of truncating.
    pub r: Vec<f64>,
}

impl<const N: usize> ComparisonCost<N> {
    /// The cost at a point, or `None` where a barrier is crossed (the cost is undefined there).
    #[must_use]
    pub fn evaluate(
        &self,
        e: &SVector<f64, N>,
        x_r: &SVector<f64, N>,
        mu: &[f64],
        t: f64,
    ) -> Option<f64> {
        let p = self.penalty.value(e, x_r, t).ok()?;
        let q: f64 = self.r.iter().zip(mu).map(|(r, m)| r * m * m).sum();
        let v = p + q;
        v.is_finite().then_some(v)
    }
}

impl<const N: usize> Default for SimSettings<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> SimSettings<N> {
    /// Defaults for any plant (`dt = 1e-3`, `horizon = 100`, `trace_period = 0.01`,
    /// `divergence_limit = 1e8`), no fallback metrics or reference funnel (a controller with a
    /// prescribed-performance cost brings its own), no comparison cost, no measurement noise.
    #[must_use]
    pub fn new() -> Self {
        Self {
            dt: DEFAULT_DT,
            t0: 0.0,
            horizon: 100.0,
            trace_period: 0.01,
            record_trace: true,
            divergence_limit: 1e8,
            metrics_funnel: None,
            preflight_reference_funnel: None,
            comparison_cost: None,
            measurement_noise: None,
            metrics: crate::metrics::MetricsSettings::default(),
            input_limit: None,
            stop_at_first_violation: false,
        }
    }

    /// Sets the horizon (s), checked by [`simulate`](crate::simulate).
    #[must_use]
    pub fn with_horizon(mut self, horizon: f64) -> Self {
        self.horizon = horizon;
        self
    }

    /// Keeps no trace and samples no buffer status during the run
    /// ([`SimSettings::record_trace`]): for studies that read only the metrics.
    #[must_use]
    pub fn without_trace(mut self) -> Self {
        self.record_trace = false;
        self
    }

    /// Ends the run at its first sample outside the metrics funnel
    /// ([`SimSettings::stop_at_first_violation`]).
    #[must_use]
    pub fn stopping_at_first_violation(mut self) -> Self {
        self.stop_at_first_violation = true;
        self
    }

    /// Sets the start time `t0` (s) ([`SimSettings::t0`]), checked by
    /// [`simulate`](crate::simulate).
    #[must_use]
    pub fn with_start_time(mut self, t0: f64) -> Self {
        self.t0 = t0;
        self
    }

    /// Sets the fallback metrics funnel ([`SimSettings::metrics_funnel`]).
    #[must_use]
    pub fn with_metrics_funnel(mut self, f: Option<Funnel<N>>) -> Self {
        self.metrics_funnel = f;
        self
    }

    /// Sets the measurement noise ([`MeasurementNoise::new`]).
    ///
    /// # Errors
    /// As [`MeasurementNoise::new`].
    pub fn with_measurement_noise(mut self, sigma: &[f64], seed: u64) -> Result<Self> {
        self.measurement_noise = MeasurementNoise::new(sigma, seed)?;
        Ok(self)
    }

    /// Sets the actuator limits ([`SimSettings::input_limit`]), checked by
    /// [`simulate`](crate::simulate).
    #[must_use]
    pub fn with_input_limit(mut self, limit: Option<Vec<f64>>) -> Self {
        self.input_limit = limit;
        self
    }

    /// The actuator limits checked for `m` inputs ([`SimSettings::input_limit`]).
    ///
    /// # Errors
    /// [`crate::Error::DimensionMismatch`] unless there is one limit per input;
    /// [`crate::Error::InvalidSetting`] (`input_limit[i]`, 1-based) for a limit that is not
    /// positive or is NaN.
    pub fn validate_input_limit(&self, m: usize) -> Result<Option<&[f64]>> {
        let Some(limit) = &self.input_limit else {
            return Ok(None);
        };
        if limit.len() != m {
            return Err(crate::Error::DimensionMismatch {
                what: "input_limit (one limit per input)".into(),
                expected: m,
                got: limit.len(),
            });
        }
        if let Some((i0, v)) = limit
            .iter()
            .enumerate()
            .find(|(_, v)| v.is_nan() || **v <= 0.0)
        {
            return Err(invalid(
                crate::Field::entry("input_limit", i0 + 1),
                *v,
                "must be > 0 (the input's units; inf for no limit)",
            ));
        }
        Ok(Some(limit))
    }

    /// Sets the fallback reference funnel of the pre-flight check.
    #[must_use]
    pub fn with_preflight_reference_funnel(mut self, f: Option<Funnel<N>>) -> Self {
        self.preflight_reference_funnel = f;
        self
    }

    /// Checks the settings; returns `(steps, trace_every)`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] for a non-finite or non-positive `dt`, a non-finite
    /// `t0`, `horizon < 0`,
    /// a trace period that is not a positive multiple of `dt` (to 1e-9 relative), a
    /// non-positive divergence limit, a negative or non-finite comparison weight
    /// `comparison_cost.r[i]`, or more than 1e10 steps.
    pub fn validate(&self) -> Result<(u64, u64)> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(invalid("dt", self.dt, "must be finite and > 0 (s)"));
        }
        if !self.t0.is_finite() {
            return Err(invalid("t0", self.t0, "must be finite (s)"));
        }
        if !(self.horizon.is_finite() && self.horizon >= 0.0) {
            return Err(invalid(
                "horizon",
                self.horizon,
                "must be finite and >= 0 (s)",
            ));
        }
        if !(self.divergence_limit.is_finite() && self.divergence_limit > 0.0) {
            return Err(invalid(
                "divergence_limit",
                self.divergence_limit,
                "must be finite and > 0",
            ));
        }
        if let Some(cc) = &self.comparison_cost {
            if let Some((i0, v)) =
                cc.r.iter()
                    .enumerate()
                    .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
            {
                return Err(invalid(
                    crate::Field::entry("comparison_cost.r", i0 + 1),
                    *v,
                    "must be finite and >= 0",
                ));
            }
        }
        self.metrics.validate()?;
        let steps = (self.horizon / self.dt - 1e-9).ceil().max(0.0);
        if steps > 1e10 {
            return Err(invalid(
                "dt",
                self.dt,
                "more than 1e10 steps over the horizon",
            ));
        }
        let ratio = self.trace_period / self.dt;
        let every = ratio.round();
        if !(self.trace_period.is_finite()
            && every >= 1.0
            && (ratio - every).abs() <= 1e-9 * ratio.max(1.0))
        {
            return Err(invalid(
                "trace_period",
                self.trace_period,
                "must be a positive multiple of dt",
            ));
        }
        Ok((steps as u64, every as u64))
    }
}
