//! Model mismatch: a closed loop whose controller is designed on a *model* plant while the
//! simulator integrates a different *true* plant.
//!
//! [`Mismatched`] wraps any [`ClosedLoop`] (the controller and everything it knows: model,
//! reference, cost, critic) and replaces only [`ClosedLoop::plant_rate`] by the true plant's
//! `xdot = f_true(x) + g_true(x) u`. The controller's feedforward `nu`, its policy, its
//! learning law and its running cost keep using the model, exactly as on hardware, where the
//! controller never sees the true parameters. With `true == model` the wrapped loop is the
//! unwrapped one, step for step.
//!
//! **Measurement noise** ([`Mismatched::with_measurement_noise`], SPEC §11): before each
//! integration step a seeded Gaussian sample `n ~ N(0, diag(σ²))` is drawn and held over the
//! step (a sensor read once per control period); everything the controller computes — its
//! input, learning, cost, recorder, and an identifier inside it — sees `x + n`, while the
//! true plant is integrated at `x` and the simulator's metrics and funnel use the true state.

use critic::CostUndefined;
use dynamics::ControlAffine;
use nalgebra::{DVector, SVector};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::controller::{ClosedLoop, Control, StageRates};
use crate::cost::RunningCost;
use crate::error::{invalid, Result};

/// Seeded Gaussian measurement noise held over each step (module docs).
#[derive(Debug, Clone)]
struct Noise {
    sigma: Vec<f64>,
    rng: ChaCha8Rng,
    current: Vec<f64>,
}

/// A closed loop `inner` whose plant is integrated as `true_plant` (see the module docs).
#[derive(Debug, Clone)]
pub struct Mismatched<C, P> {
    inner: C,
    true_plant: P,
    noise: Option<Noise>,
}

impl<C, P> Mismatched<C, P> {
    /// Wraps `inner` so that the simulated plant is `true_plant`.
    pub fn new(inner: C, true_plant: P) -> Self {
        Self {
            inner,
            true_plant,
            noise: None,
        }
    }

    /// Adds measurement noise of standard deviations `sigma` (one per state, in the state's
    /// units; all zero: none) from the stream seeded by `seed`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] for a negative or non-finite `sigma_i`.
    pub fn with_measurement_noise(mut self, sigma: &[f64], seed: u64) -> Result<Self> {
        if let Some((i0, v)) = sigma
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
        {
            return Err(invalid(
                format!("run.measurement_noise[{}]", i0 + 1),
                *v,
                "must be finite and >= 0 (state units)",
            ));
        }
        self.noise = sigma.iter().any(|v| *v > 0.0).then(|| Noise {
            sigma: sigma.to_vec(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            current: vec![0.0; sigma.len()],
        });
        Ok(self)
    }

    /// Whether measurement noise is on.
    pub fn has_noise(&self) -> bool {
        self.noise.is_some()
    }

    /// `x` as the controller measures it (`x + n` with the current noise sample).
    fn seen<const N: usize>(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        match &self.noise {
            None => *x,
            Some(n) => {
                SVector::<f64, N>::from_fn(|i, _| x[i] + n.current.get(i).copied().unwrap_or(0.0))
            }
        }
    }

    /// The wrapped loop (controller and model).
    pub fn inner(&self) -> &C {
        &self.inner
    }

    /// The wrapped loop, mutably.
    pub fn inner_mut(&mut self) -> &mut C {
        &mut self.inner
    }

    /// The true plant.
    pub fn true_plant(&self) -> &P {
        &self.true_plant
    }

    /// Unwraps into `(inner, true_plant)`.
    pub fn into_parts(self) -> (C, P) {
        (self.inner, self.true_plant)
    }
}

impl<C, P, const N: usize, const M: usize> ClosedLoop<N, M> for Mismatched<C, P>
where
    C: ClosedLoop<N, M>,
    P: ControlAffine<N, M>,
{
    fn parameter_count(&self) -> usize {
        self.inner.parameter_count()
    }

    fn initial_parameters(&self) -> DVector<f64> {
        self.inner.initial_parameters()
    }

    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.inner.reference(t)
    }

    /// The true plant's `xdot`: the only method not delegated to the controller.
    fn plant_rate(&self, x: &SVector<f64, N>, u: &SVector<f64, M>) -> SVector<f64, N> {
        self.true_plant.xdot(x, u)
    }

    fn control(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<Control<M>> {
        let xs = self.seen(x);
        self.inner.control(t, &xs, w)
    }

    fn parameter_rate(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> Result<()> {
        let xs = self.seen(x);
        self.inner.parameter_rate(t, &xs, w, out)
    }

    /// The inner loop's (fused) rates with the plant rate replaced by the true plant's at the
    /// same input: `u`, `theta`, `|Y|²` and `wdot` depend only on the controller.
    fn rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> Result<StageRates<N, M>> {
        let xs = self.seen(x);
        let mut r = self.inner.rates(t, &xs, w, wdot)?;
        r.xdot = self.true_plant.xdot(x, &r.control.u);
        Ok(r)
    }

    /// With noise the measured state changes at every step: nothing is reusable.
    fn evaluation_epoch(&self) -> Option<u64> {
        if self.noise.is_some() {
            None
        } else {
            self.inner.evaluation_epoch()
        }
    }

    /// Draws the step's noise sample, then the inner loop's preparation at the measured state.
    fn before_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<()> {
        if let Some(n) = &mut self.noise {
            for (c, s) in n.current.iter_mut().zip(&n.sigma) {
                let z: f64 = StandardNormal.sample(&mut n.rng);
                *c = s * z;
            }
        }
        let xs = self.seen(x);
        self.inner.before_step(t, &xs, w)
    }

    fn check_step_with(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        dt: f64,
        y_norm2: Option<f64>,
    ) -> Result<()> {
        let xs = self.seen(x);
        self.inner.check_step_with(t, &xs, w, dt, y_norm2)
    }

    fn check_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>, dt: f64) -> Result<()> {
        let xs = self.seen(x);
        self.inner.check_step(t, &xs, w, dt)
    }

    fn cost(&self) -> &RunningCost<N, M> {
        self.inner.cost()
    }

    fn running_cost(
        &self,
        t: f64,
        x: &SVector<f64, N>,
        mu: &SVector<f64, M>,
    ) -> std::result::Result<f64, CostUndefined> {
        self.inner.running_cost(t, &self.seen(x), mu)
    }

    crate::controller::forward_diagnostics!(inner);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ControllerSettings, ManipulatorController};
    use dynamics::{Manipulator, ManipulatorParams};

    #[test]
    fn only_the_plant_rate_changes() {
        let settings = ControllerSettings::pp();
        let mut plain = ManipulatorController::paper(&settings).expect("pp is valid");
        let model = ManipulatorController::paper(&settings).expect("pp is valid");
        let heavier = ManipulatorParams {
            p1: 1.2 * ManipulatorParams::default().p1,
            ..ManipulatorParams::default()
        }
        .validate()
        .expect("valid");
        let mut same = Mismatched::new(
            ManipulatorController::paper(&settings).expect("pp is valid"),
            Manipulator::paper(),
        );
        let mut off = Mismatched::new(model, heavier);
        let x = SVector::<f64, 4>::new(0.3, 0.9, -0.8, -0.45); // inside the funnel at t = 0.5
        let w = plain.initial_parameters();
        let u = plain.control(0.5, &x, &w).expect("defined").u;
        assert_eq!(
            same.control(0.5, &x, &w).expect("defined"),
            plain.control(0.5, &x, &w).expect("defined")
        );
        assert_eq!(same.plant_rate(&x, &u), plain.plant_rate(&x, &u));
        assert_eq!(off.control(0.5, &x, &w).expect("defined").u, u);
        assert_eq!(off.plant_rate(&x, &u), heavier.xdot(&x, &u));
        assert_ne!(off.plant_rate(&x, &u), plain.plant_rate(&x, &u));
        // The fused rates agree with the separate calls, with the true plant's xdot.
        let mut wdot = DVector::zeros(w.len());
        let mut wdot_plain = DVector::zeros(w.len());
        let r = off.rates(0.5, &x, &w, &mut wdot).expect("defined");
        let rp = plain.rates(0.5, &x, &w, &mut wdot_plain).expect("defined");
        assert_eq!(r.xdot, heavier.xdot(&x, &u));
        assert_eq!(r.control, rp.control);
        assert_eq!(wdot, wdot_plain);
        let rs = same.rates(0.5, &x, &w, &mut wdot).expect("defined");
        assert_eq!(rs, rp);
        assert_eq!(off.parameter_count(), plain.parameter_count());
    }
}
