//! A scalar closed loop with closed-form solutions, for the integrator and outcome tests.
#![allow(dead_code, missing_docs)]

use control::{Control, ControlLaw, RunningCost};
use dynamics::ControlAffine;
use nalgebra::{DVector, Matrix1, SMatrix, SVector, Vector1};

/// Plant `xdot = a x + b x² + u`, input `u = k x + c + slope`, reference `x_r = slope · t`,
/// one parameter with `wdot = cos(t) w` (or `w` when `w_exp`).
pub struct Scalar {
    pub a: f64,
    pub b: f64,
    pub k: f64,
    pub c: f64,
    pub slope: f64,
    pub learns: bool,
    pub w_exp: bool,
    pub w0: f64,
    pub cost: RunningCost<1, 1>,
}

impl Scalar {
    pub fn decay() -> Self {
        Self {
            a: 0.0,
            b: 0.0,
            k: -1.0,
            c: 0.0,
            slope: 0.0,
            learns: true,
            w_exp: false,
            w0: 1.0,
            cost: quadratic(),
        }
    }
}

pub fn quadratic() -> RunningCost<1, 1> {
    RunningCost::quadratic(Matrix1::new(1.0), Matrix1::new(1.0)).unwrap_or_else(|e| panic!("{e}"))
}

/// Error funnel `|e| < alpha · 1`, reference barrier `|x_r| < beta · 1`.
pub fn barrier(alpha: f64, beta: f64) -> RunningCost<1, 1> {
    let rho = ppf::AnyPpf::from(ppf::ConstantPpf::new(1.0).unwrap_or_else(|e| panic!("{e}")));
    let ef = ppf::Funnel::uniform([alpha], rho).unwrap_or_else(|e| panic!("{e}"));
    let rf = ppf::Funnel::uniform([beta], rho).unwrap_or_else(|e| panic!("{e}"));
    let p = ppf::BarrierPenalty::new(ef, [1.0])
        .and_then(|p| p.with_reference(rf, [0.01]))
        .unwrap_or_else(|e| panic!("{e}"));
    RunningCost::prescribed(p, Matrix1::new(1.0)).unwrap_or_else(|e| panic!("{e}"))
}

pub fn funnel(alpha: f64) -> ppf::Funnel<1> {
    let rho = ppf::AnyPpf::from(ppf::ConstantPpf::new(1.0).unwrap_or_else(|e| panic!("{e}")));
    ppf::Funnel::uniform([alpha], rho).unwrap_or_else(|e| panic!("{e}"))
}

/// The plant of [`Scalar`]: `xdot = a x + b x² + u`.
#[derive(Debug, Clone, Copy)]
pub struct ScalarPlant {
    pub a: f64,
    pub b: f64,
}

impl ControlAffine<1, 1> for ScalarPlant {
    fn f(&self, x: &SVector<f64, 1>) -> SVector<f64, 1> {
        Vector1::new(self.a * x[0] + self.b * x[0] * x[0])
    }
    fn g(&self, _x: &SVector<f64, 1>) -> SMatrix<f64, 1, 1> {
        Matrix1::new(1.0)
    }
}

impl Scalar {
    /// The plant this loop is simulated on.
    pub fn plant(&self) -> ScalarPlant {
        ScalarPlant {
            a: self.a,
            b: self.b,
        }
    }
}

impl ControlLaw<1, 1> for Scalar {
    fn parameter_count(&self) -> usize {
        1
    }
    fn initial_parameters(&self) -> DVector<f64> {
        DVector::from_element(1, self.w0)
    }
    fn reference(&self, t: f64) -> SVector<f64, 1> {
        Vector1::new(self.slope * t)
    }
    fn control(
        &mut self,
        _t: f64,
        x: &SVector<f64, 1>,
        _w: &DVector<f64>,
    ) -> control::Result<Control<1>> {
        let nu = Vector1::new(self.slope);
        let mu = Vector1::new(self.k * x[0] + self.c);
        Ok(Control { u: mu + nu, mu, nu })
    }
    fn parameter_rate(
        &mut self,
        t: f64,
        _x: &SVector<f64, 1>,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> control::Result<()> {
        out[0] = if self.w_exp { w[0] } else { t.cos() * w[0] };
        Ok(())
    }
    fn cost(&self) -> &RunningCost<1, 1> {
        &self.cost
    }
    fn learns(&self) -> bool {
        self.learns
    }
}
