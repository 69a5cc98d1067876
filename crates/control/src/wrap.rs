//! Composition around a closed loop ([`Around`]): a wrapper (the funnel guard, online
//! identification, an observer of the applied input) names its inner [`ControlLaw`] and
//! overrides only the methods it changes; every other method is the inner loop's, through the
//! one blanket implementation of [`ControlLaw`] written here.

use nalgebra::{DVector, SVector};

use crate::controller::{Control, ControlLaw, Diagnostics, StageRates};
use crate::cost::RunningCost;
use crate::error::Result;
use critic::CostUndefined;

/// A loop composed around an inner [`ControlLaw`]: each method is provided as the inner
/// loop's, and a wrapper overrides the ones it changes (its [`ControlLaw`] is the blanket
/// implementation, which calls these).
///
/// ```
/// use control::{Around, Control, ControlLaw};
/// use nalgebra::{DVector, SVector};
///
/// /// `inner`, counting its input evaluations.
/// struct Counted<C> {
///     inner: C,
///     calls: usize,
/// }
///
/// impl<C: ControlLaw<N, M>, const N: usize, const M: usize> Around<N, M> for Counted<C> {
///     type Inner = C;
///     fn inner(&self) -> &C {
///         &self.inner
///     }
///     fn inner_mut(&mut self) -> &mut C {
///         &mut self.inner
///     }
///     fn control(
///         &mut self,
///         t: f64,
///         x: &SVector<f64, N>,
///         w: &DVector<f64>,
///     ) -> control::Result<Control<M>> {
///         self.calls += 1;
///         self.inner.control(t, x, w)
///     }
/// }
///
/// fn count<L: ControlLaw<4, 2>>(l: &mut L) -> usize {
///     l.parameter_count()
/// }
/// let c = control::ManipulatorController::paper(&control::ControllerSettings::pp())?;
/// let n = c.parameter_count();
/// let mut counted = Counted { inner: c, calls: 0 };
/// assert_eq!(count(&mut counted), n);
/// # Ok::<(), control::Error>(())
/// ```
pub trait Around<const N: usize, const M: usize> {
    /// The wrapped loop.
    type Inner: ControlLaw<N, M>;
    /// The wrapped loop.
    fn inner(&self) -> &Self::Inner;
    /// The wrapped loop, mutably.
    fn inner_mut(&mut self) -> &mut Self::Inner;

    /// As [`ControlLaw::parameter_count`]; provided: the inner loop's.
    fn parameter_count(&self) -> usize {
        self.inner().parameter_count()
    }
    /// As [`ControlLaw::initial_parameters`]; provided: the inner loop's.
    fn initial_parameters(&self) -> DVector<f64> {
        self.inner().initial_parameters()
    }
    /// As [`ControlLaw::reference`]; provided: the inner loop's.
    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.inner().reference(t)
    }
    /// As [`ControlLaw::control`]; provided: the inner loop's.
    ///
    /// # Errors
    /// The inner loop's.
    fn control(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<Control<M>> {
        self.inner_mut().control(t, x, w)
    }
    /// As [`ControlLaw::parameter_rate`]; provided: the inner loop's.
    ///
    /// # Errors
    /// The inner loop's.
    fn parameter_rate(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> Result<()> {
        self.inner_mut().parameter_rate(t, x, w, out)
    }
    /// As [`ControlLaw::rates`]; provided: the inner loop's.
    ///
    /// # Errors
    /// The inner loop's.
    fn rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> Result<StageRates<M>> {
        self.inner_mut().rates(t, x, w, wdot)
    }
    /// As [`ControlLaw::model_rate`]; provided: the inner loop's (a wrapper that changes the
    /// input passes the applied input on, so the model's `f + g u` stays the plant's rate).
    fn model_rate(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
    ) -> Option<(dynamics::ModelKey, SVector<f64, N>)> {
        self.inner().model_rate(x, u)
    }
    /// As [`ControlLaw::evaluation_epoch`]; provided: the inner loop's.
    fn evaluation_epoch(&self) -> Option<u64> {
        self.inner().evaluation_epoch()
    }
    /// As [`ControlLaw::before_step`]; provided: the inner loop's.
    ///
    /// # Errors
    /// The inner loop's.
    fn before_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<()> {
        self.inner_mut().before_step(t, x, w)
    }
    /// As [`ControlLaw::check_step`]; provided: the inner loop's.
    ///
    /// # Errors
    /// The inner loop's.
    fn check_step(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        dt: f64,
        y_norm2: Option<f64>,
    ) -> Result<()> {
        self.inner_mut().check_step(t, x, w, dt, y_norm2)
    }
    /// As [`ControlLaw::cost`]; provided: the inner loop's.
    fn cost(&self) -> &RunningCost<N, M> {
        self.inner().cost()
    }
    /// As [`ControlLaw::running_cost`]; provided: the inner loop's.
    ///
    /// # Errors
    /// The inner loop's.
    fn running_cost(
        &self,
        t: f64,
        x: &SVector<f64, N>,
        mu: &SVector<f64, M>,
    ) -> std::result::Result<f64, CostUndefined> {
        self.inner().running_cost(t, x, mu)
    }
    /// As [`ControlLaw::learns`]; provided: the inner loop's.
    fn learns(&self) -> bool {
        self.inner().learns()
    }
    /// As [`ControlLaw::diagnostics`]; provided: the inner loop's.
    fn diagnostics(&mut self) -> Option<&mut dyn Diagnostics> {
        self.inner_mut().diagnostics()
    }
}

impl<T: Around<N, M>, const N: usize, const M: usize> ControlLaw<N, M> for T {
    fn parameter_count(&self) -> usize {
        Around::parameter_count(self)
    }
    fn initial_parameters(&self) -> DVector<f64> {
        Around::initial_parameters(self)
    }
    fn reference(&self, t: f64) -> SVector<f64, N> {
        Around::reference(self, t)
    }
    fn control(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<Control<M>> {
        Around::control(self, t, x, w)
    }
    fn parameter_rate(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> Result<()> {
        Around::parameter_rate(self, t, x, w, out)
    }
    fn rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> Result<StageRates<M>> {
        Around::rates(self, t, x, w, wdot)
    }
    fn model_rate(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
    ) -> Option<(dynamics::ModelKey, SVector<f64, N>)> {
        Around::model_rate(self, x, u)
    }
    fn evaluation_epoch(&self) -> Option<u64> {
        Around::evaluation_epoch(self)
    }
    fn before_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<()> {
        Around::before_step(self, t, x, w)
    }
    fn check_step(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        dt: f64,
        y_norm2: Option<f64>,
    ) -> Result<()> {
        Around::check_step(self, t, x, w, dt, y_norm2)
    }
    fn cost(&self) -> &RunningCost<N, M> {
        Around::cost(self)
    }
    fn running_cost(
        &self,
        t: f64,
        x: &SVector<f64, N>,
        mu: &SVector<f64, M>,
    ) -> std::result::Result<f64, CostUndefined> {
        Around::running_cost(self, t, x, mu)
    }
    fn learns(&self) -> bool {
        Around::learns(self)
    }
    fn diagnostics(&mut self) -> Option<&mut dyn Diagnostics> {
        Around::diagnostics(self)
    }
}
