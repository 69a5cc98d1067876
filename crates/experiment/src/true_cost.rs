//! The PP cost of the *true* problem for a loop whose model is not the plant (SPEC §15).
//!
//! `comparison_cost_integral` charges `μ = u − ν̂` with `ν̂` the feedforward of the
//! controller's own model at the time: for an identified controller that is the nominal
//! model's feedforward until the estimate moves, then the estimate's. The tracking problem the
//! plant poses has `ν = g⁺(x_r)(y(x_r) − f(x_r))` of the **true** plant; its cost is
//!
//! ```text
//! J_true = ∫ P(e, x_r, t) + (u − ν_true)ᵀ R (u − ν_true) dt,
//! ```
//!
//! the same for every controller of a draw (and equal to `comparison_cost_integral` for one
//! whose model is the truth: the known-model twin). [`TrueCost`] wraps any [`ControlLaw`]
//! without changing what it does, and integrates `J_true` by the trapezoid rule at the
//! same points as the simulator's metrics (each step's end point, whose input is the last
//! evaluation at that time), so a loop costs one feedforward evaluation more per step.

use control::{Around, Control, ControlLaw, StageRates};
use dynamics::{ControlAffine, Reference};
use nalgebra::{DVector, SVector};

/// `inner`, with the PP cost of the true problem integrated alongside ([`TrueCost::integral`]).
pub struct TrueCost<'a, C, S, R, const N: usize, const M: usize> {
    inner: C,
    truth: &'a S,
    reference: R,
    cost: &'a sim::ComparisonCost<N>,
    /// The last evaluation: time, state seen, input.
    last: Option<(f64, SVector<f64, N>, SVector<f64, M>)>,
    /// The last sample `(t, value)` and the trapezoid so far; `None` once undefined.
    sample: Option<(f64, f64)>,
    sum: Option<f64>,
}

impl<'a, C, S, R, const N: usize, const M: usize> TrueCost<'a, C, S, R, N, M>
where
    C: ControlLaw<N, M>,
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    /// Wraps `inner`; the cost is `cost` with `μ = u − ν` of `truth` along `reference` (the
    /// reference `inner` tracks).
    pub fn new(inner: C, truth: &'a S, reference: R, cost: &'a sim::ComparisonCost<N>) -> Self {
        Self {
            inner,
            truth,
            reference,
            cost,
            last: None,
            sample: None,
            sum: Some(0.0),
        }
    }

    /// The wrapped loop.
    pub fn inner(&self) -> &C {
        &self.inner
    }

    /// The wrapped loop, given back.
    pub fn into_inner(self) -> C {
        self.inner
    }

    /// `J_true` up to the last evaluation; `None` where a barrier was crossed, the value was
    /// not finite, or the true plant's `g⁺(x_r)` did not exist.
    #[must_use]
    pub fn integral(&self) -> Option<f64> {
        let sum = self.sum?;
        match (self.sample, self.last) {
            // The run's end point is evaluated after the last step (no `before_step` follows).
            (Some((t0, v0)), Some((t, x, u))) if t > t0 => {
                let v = self.value(t, &x, &u)?;
                Some(sum + 0.5 * (v0 + v) * (t - t0))
            }
            _ => Some(sum),
        }
    }

    /// The running cost of the true problem at `(t, x, u)`.
    fn value(&self, t: f64, x: &SVector<f64, N>, u: &SVector<f64, M>) -> Option<f64> {
        let x_r = self.reference.x_r(t);
        let y = self.reference.rate(t, &x_r);
        let nu = self.truth.g_plus(&x_r).ok()? * (y - self.truth.f(&x_r));
        let mu = u - nu;
        self.cost.evaluate(&(x - x_r), &x_r, mu.as_slice(), t)
    }

    fn accumulate(&mut self, t: f64) {
        let Some((t_last, x, u)) = self.last else {
            return;
        };
        if t_last.to_bits() != t.to_bits() || self.sample.is_some_and(|(t0, _)| t0 >= t) {
            return;
        }
        match (self.value(t, &x, &u), self.sum) {
            (Some(v), Some(sum)) => {
                if let Some((t0, v0)) = self.sample {
                    self.sum = Some(sum + 0.5 * (v0 + v) * (t - t0));
                }
                self.sample = Some((t, v));
            }
            _ => self.sum = None,
        }
    }
}

impl<C, S, R, const N: usize, const M: usize> Around<N, M> for TrueCost<'_, C, S, R, N, M>
where
    C: ControlLaw<N, M>,
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    type Inner = C;

    fn inner(&self) -> &C {
        &self.inner
    }
    fn inner_mut(&mut self) -> &mut C {
        &mut self.inner
    }
    fn control(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
    ) -> control::Result<Control<M>> {
        let c = self.inner.control(t, x, w)?;
        self.last = Some((t, *x, c.u));
        Ok(c)
    }
    fn rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> control::Result<StageRates<M>> {
        let r = self.inner.rates(t, x, w, wdot)?;
        self.last = Some((t, *x, r.control.u));
        Ok(r)
    }
    fn before_step(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
    ) -> control::Result<()> {
        self.accumulate(t);
        self.inner.before_step(t, x, w)
    }
}
