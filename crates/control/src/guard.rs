//! A funnel guard: feedback that acts only near the boundary of the error funnel
//! ([`FunnelGuarded`]).
//!
//! For a mechanical plant `x = [q; q̇]` (`N = 2M`) whose input enters as `g(x) = [0; B(x)]`,
//! with the cost's funnel `|e_i| < α_i ρ_i(t)` and `z_i = e_i / (α_i ρ_i(t))`, the guard adds
//! the input that produces, on the controller's model, the acceleration
//!
//! ```text
//! a_j = −k (ρ_{M+j}(t) / ρ_{M+j}(0)) [ s(z_j) + s(z_{M+j}) ],   j = 1..M,
//! s(z) = sign(z) · max(0, ln((1+|z|)/(1−|z|)) − ln((1+z0)/(1−z0))),
//! u_guard = g⁺(x) [0; a]
//! ```
//!
//! — the transformed error of prescribed performance control (Bechlioulis–Rovithakis), dead
//! below `|z| = z0`, so that **inside `z0` of every bound the guard is exactly zero** and the
//! controller is the unguarded one. Near a bound `s` grows without limit, so a bounded model
//! error cannot push the error across it. The gain shrinks with `ρ` so that the loop's
//! stiffness `k s′(z) / (α ρ(0))` does not grow as the funnel narrows (explicit RK4 stays
//! inside its stability interval for `|z| ≲ 0.97` with `dt = 1 ms` and the defaults). The
//! position term `s(z_j)` turns a position error near its bound into an acceleration toward
//! the reference. The cost sees `mu = u − nu`, guard included.

use dynamics::ControlAffine;
use nalgebra::{DVector, SVector};
use serde::{Deserialize, Serialize};

use crate::adaptive::AdaptiveModel;
use crate::controller::{Control, ControlLaw, StageRates};
use crate::cost::RunningCost;
use crate::error::{invalid, Error, Result};
use crate::wrap::Around;

/// Settings of [`FunnelGuarded`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuardSettings {
    /// Dead zone `z0` (fraction of each bound) below which the guard is zero. Default 0.6
    /// (the working `pp` configuration stays below 0.5 on the nominal plant, so the guard
    /// never acts there).
    pub threshold: f64,
    /// Gain `k` (rad/s² per unit of transformed error, at `t = 0`). Default 20.
    pub gain: f64,
}

impl Default for GuardSettings {
    fn default() -> Self {
        Self {
            threshold: 0.6,
            gain: 20.0,
        }
    }
}

impl GuardSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] naming `guard.threshold` or `guard.gain`.
    pub fn validate(&self) -> Result<Self> {
        if !(self.threshold.is_finite() && self.threshold > 0.0 && self.threshold < 1.0) {
            return Err(invalid(
                "guard.threshold",
                self.threshold,
                "must be in (0, 1)",
            ));
        }
        if !(self.gain.is_finite() && self.gain >= 0.0) {
            return Err(invalid(
                "guard.gain",
                self.gain,
                "must be finite and >= 0 (rad/s^2)",
            ));
        }
        Ok(*self)
    }
}

/// `s(z)` of the module docs (finite for every finite `z`: `|z|` is capped just below 1).
#[must_use]
pub fn guard_shape(z: f64, z0: f64) -> f64 {
    let a = z.abs().min(1.0 - 1e-12);
    let t = |v: f64| ((1.0 + v) / (1.0 - v)).ln();
    z.signum() * (t(a) - t(z0)).max(0.0)
}

/// A closed loop `C` (model `S`) with the funnel guard of the module docs on its input.
#[derive(Debug, Clone)]
pub struct FunnelGuarded<C, S> {
    inner: C,
    settings: GuardSettings,
    _model: std::marker::PhantomData<S>,
}

impl<C, S> FunnelGuarded<C, S> {
    /// Wraps `inner`, whose model `S` must be a plant with the state `[q; q̇]` (`N = 2M`)
    /// unless the guard's gain is 0 (a guard that never acts).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] naming the plant when `N != 2M` and the gain is not 0; as
    /// [`GuardSettings::validate`].
    pub fn new<const N: usize, const M: usize>(inner: C, settings: &GuardSettings) -> Result<Self>
    where
        C: ControlLaw<N, M>,
        S: ControlAffine<N, M>,
    {
        // A guard of gain 0 acts on nothing (a loop type that is guarded only where asked).
        if N != 2 * M && settings.gain > 0.0 {
            return Err(Error::DimensionMismatch {
                field: None,
                what: format!(
                    "the states of the funnel guard's plant `{}` (the guard acts on q̈ through the inputs: it needs the state [q; q̇] with one input per q, N = 2 M, and this plant has M = {M} inputs and N = {N} states)",
                    std::any::type_name::<S>()
                ),
                expected: 2 * M,
                got: N,
            });
        }
        Ok(Self {
            inner,
            settings: settings.validate()?,
            _model: std::marker::PhantomData,
        })
    }

    /// The wrapped loop.
    pub fn inner(&self) -> &C {
        &self.inner
    }
}

impl<C, S> FunnelGuarded<C, S> {
    /// The guard input at `(t, x)` for a loop with cost `cost` and model `model`; zero when
    /// the cost has no funnel or every `|z_i| < z0`.
    ///
    /// # Errors
    /// The model's `g⁺(x)` does not exist where the guard acts.
    fn guard<const N: usize, const M: usize>(
        &self,
        cost: &RunningCost<N, M>,
        model: &S,
        t: f64,
        x: &SVector<f64, N>,
        x_r: &SVector<f64, N>,
    ) -> Result<SVector<f64, M>>
    where
        S: ControlAffine<N, M>,
    {
        let Some(funnel) = cost.error_funnel() else {
            return Ok(SVector::zeros());
        };
        if self.settings.gain <= 0.0 {
            return Ok(SVector::zeros());
        }
        let e = x - x_r;
        let z = funnel.ratios(&e, t).component_mul(&e.map(f64::signum));
        let z0 = self.settings.threshold;
        if z.iter().all(|v| v.abs() < z0) {
            return Ok(SVector::zeros());
        }
        let mut accel = SVector::<f64, N>::zeros();
        for j in 0..M {
            let scale =
                ppf::Ppf::value(funnel.ppf(M + j), t) / ppf::Ppf::value(funnel.ppf(M + j), 0.0);
            accel[M + j] =
                -self.settings.gain * scale * (guard_shape(z[j], z0) + guard_shape(z[M + j], z0));
        }
        Ok(model.g_plus(x)? * accel)
    }
}

impl<C, S, const N: usize, const M: usize> Around<N, M> for FunnelGuarded<C, S>
where
    C: ControlLaw<N, M> + AdaptiveModel<S>,
    S: ControlAffine<N, M>,
{
    type Inner = C;

    fn inner(&self) -> &C {
        &self.inner
    }

    fn inner_mut(&mut self) -> &mut C {
        &mut self.inner
    }

    fn control(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<Control<M>> {
        let mut c = self.inner.control(t, x, w)?;
        let x_r = self.inner.reference(t);
        let g = self.guard(self.inner.cost(), self.inner.model(), t, x, &x_r)?;
        c.u += g;
        c.mu += g;
        Ok(c)
    }

    /// The inner rates with the guard added to the input.
    fn rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> Result<StageRates<M>> {
        let mut r = self.inner.rates(t, x, w, wdot)?;
        let x_r = self.inner.reference(t);
        let g = self.guard(self.inner.cost(), self.inner.model(), t, x, &x_r)?;
        // `theta` stays the critic's (its own policy's cost, what it learns from); the
        // simulator's comparison cost sees the applied `mu`, guard included.
        if g.iter().any(|v| v.abs() > 0.0) {
            r.control.u += g;
            r.control.mu += g;
        }
        Ok(r)
    }
}

impl<C, S> AdaptiveModel<S> for FunnelGuarded<C, S>
where
    C: AdaptiveModel<S>,
{
    fn model(&self) -> &S {
        self.inner.model()
    }

    fn set_model(&mut self, model: S, w: &DVector<f64>) -> Result<()> {
        self.inner.set_model(model, w)
    }

    fn redesign_start(&mut self) -> Result<bool> {
        self.inner.redesign_start()
    }

    fn start_parameters(&self) -> Option<&DVector<f64>> {
        self.inner.start_parameters()
    }
}
