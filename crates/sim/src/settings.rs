//! Simulation settings.

use nalgebra::SVector;
use ppf::{BarrierPenalty, ConstantPpf, ExponentialPpf, Funnel};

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
    /// Simulated horizon (s). Default 100.
    pub horizon: f64,
    /// Trace row period (s), a multiple of `dt`. Default 0.01.
    pub trace_period: f64,
    /// `max |W_i|` beyond which the run is `Diverged`. Default 1e8.
    pub divergence_limit: f64,
    /// The funnel of the tracking metrics (`max_funnel_ratio`, trace `rho`): the PP-OTCP
    /// `alpha` and `rho` for every suite.
    pub metrics_funnel: Funnel<N>,
    /// The reference funnel of the pre-flight check for loops whose cost has none (quadratic
    /// costs): by default the loose barrier `beta = 10`, `rho_r = rho_0` of SPEC §10. `None`
    /// skips the reference check for such loops.
    pub preflight_reference_funnel: Option<Funnel<N>>,
    /// A second running cost every loop is judged by besides its own (`comparison_cost_integral`
    /// in the metrics), so that controllers with different costs can be ranked on one cost.
    /// `None` by default.
    pub comparison_cost: Option<ComparisonCost<N>>,
}

/// A prescribed-performance running cost `P(e, x_r, t) + Σ r_j mu_j²` used to rank loops whose
/// own costs differ (SPEC §7: every controller is ranked on the PP cost of the `pp` suite).
#[derive(Debug, Clone, PartialEq)]
pub struct ComparisonCost<const N: usize> {
    /// The barrier penalty (error funnel and reference barrier).
    pub penalty: BarrierPenalty<N>,
    /// Diagonal of `R` (one entry per input).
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

impl SimSettings<4> {
    /// SPEC defaults with the PP-OTCP funnel of SPEC §6 (`alpha = [0.2, 0.25, 0.25, 0.25]`,
    /// `rho = (60π/180 − 3π/180) e^{−0.1t} + 3π/180`) and the loose reference barrier.
    ///
    /// # Panics
    /// Never: the constants are valid.
    #[must_use]
    #[allow(clippy::missing_panics_doc)]
    pub fn paper() -> Self {
        Self::paper_funnels().unwrap_or_else(|_| unreachable!("the paper funnels are valid"))
    }

    fn paper_funnels() -> Result<Self> {
        let metrics_funnel =
            Funnel::uniform([0.20, 0.25, 0.25, 0.25], ExponentialPpf::paper().into())?;
        let reference = Funnel::uniform([10.0; 4], ConstantPpf::new(control::PAPER_RHO_0)?.into())?;
        Ok(Self::new(metrics_funnel).with_preflight_reference_funnel(Some(reference)))
    }
}

impl<const N: usize> SimSettings<N> {
    /// Defaults (`dt = 1e-3`, `horizon = 100`, `trace_period = 0.01`, `divergence_limit =
    /// 1e8`) with the given metrics funnel and no fallback reference funnel.
    #[must_use]
    pub fn new(metrics_funnel: Funnel<N>) -> Self {
        Self {
            dt: DEFAULT_DT,
            horizon: 100.0,
            trace_period: 0.01,
            divergence_limit: 1e8,
            metrics_funnel,
            preflight_reference_funnel: None,
            comparison_cost: None,
        }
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
    /// [`crate::Error::InvalidSetting`] for a non-finite or non-positive `dt`, `horizon < 0`,
    /// a trace period that is not a positive multiple of `dt` (to 1e-9 relative), a
    /// non-positive divergence limit, or more than 1e10 steps.
    pub fn validate(&self) -> Result<(u64, u64)> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(invalid("dt", self.dt, "must be finite and > 0 (s)"));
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
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        Ok((steps as u64, every as u64))
    }
}
