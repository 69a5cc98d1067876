//! Fixed-policy baselines (SPEC §7): what a control engineer would compare against.
//!
//! - [`FeedforwardOnly`]: `u = nu` (the paper's policy at `W0 = 0`);
//! - [`crate::Fixed`]`<`[`crate::Controller`]`>`: the policy of fixed weights (the projected
//!   LQR `W0` of SPEC §10), no learning;
//! - [`ComputedTorquePd`]: `tau = M(q)(q̈_r − K_d ė_q − K_p e_q) + (C(q, q̇) + F_d) q̇ + F_s(q̇)`;
//! - [`crate::LowComplexityPpc`] (module `ppc`): model-free prescribed performance control
//!   (SPEC §11).
//!
//! Each is judged by a [`RunningCost`] (for the reproduction: the `pp` suite's PP cost), with
//! `mu = u − nu`. None learns, so a funnel violation does not end its run.

use dynamics::{ControlAffine, Manipulator, Reference};
use nalgebra::{DVector, Matrix2, SVector, Vector2};

use crate::controller::{Control, ControlLaw};
use crate::cost::RunningCost;
use crate::error::{Error, Result};
use crate::problem::TrackingProblem;

pub(crate) fn finite_control<const M: usize>(c: Control<M>, t: f64) -> Result<Control<M>> {
    match c.u.iter().position(|v| !v.is_finite()) {
        None => Ok(c),
        Some(i0) => Err(Error::NonFinite {
            what: "control".into(),
            index: i0 + 1,
            time: t,
        }),
    }
}

/// `u = nu(x_r)`: exact inverse dynamics of the reference, no feedback, no parameters.
#[derive(Debug, Clone)]
pub struct FeedforwardOnly<S, R, const N: usize, const M: usize, const D: usize> {
    problem: TrackingProblem<S, R, N, M, D>,
}

impl<S, R, const N: usize, const M: usize, const D: usize> FeedforwardOnly<S, R, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    /// Builds the baseline, judged by `cost`.
    ///
    /// # Errors
    /// As [`TrackingProblem::new`].
    pub fn new(plant: S, reference: R, cost: RunningCost<N, M>) -> Result<Self> {
        Ok(Self {
            problem: TrackingProblem::new(plant, reference, cost)?,
        })
    }
}

impl<S, R, const N: usize, const M: usize, const D: usize> ControlLaw<N, M>
    for FeedforwardOnly<S, R, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    fn parameter_count(&self) -> usize {
        0
    }
    fn initial_parameters(&self) -> DVector<f64> {
        DVector::zeros(0)
    }
    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.problem.reference().x_r(t)
    }
    fn control(&mut self, t: f64, _x: &SVector<f64, N>, _w: &DVector<f64>) -> Result<Control<M>> {
        let nu = self
            .problem
            .feedforward(t, &self.problem.reference().x_r(t))?;
        finite_control(
            Control {
                u: nu,
                mu: SVector::zeros(),
                nu,
            },
            t,
        )
    }
    fn cost(&self) -> &RunningCost<N, M> {
        self.problem.cost()
    }
    fn learns(&self) -> bool {
        false
    }
    /// No state besides `(t, x, w)`: the end-point rates are always reusable.
    fn evaluation_epoch(&self) -> Option<u64> {
        Some(0)
    }
}

/// Computed torque with PD feedback on the manipulator:
/// `tau = M(q)(q̈_r − K_d ė_q − K_p e_q) + (C(q, q̇) + F_d) q̇ + F_s(q̇)`, `e_q = q − q_r`.
/// With the exact model the closed-loop error obeys `ë_q + K_d ė_q + K_p e_q = 0`.
#[derive(Debug, Clone)]
pub struct ComputedTorquePd<R> {
    problem: TrackingProblem<Manipulator, R, 4, 2, 8>,
    kp: Matrix2<f64>,
    kd: Matrix2<f64>,
}

impl<R: Reference<4>> ComputedTorquePd<R> {
    /// The SPEC §7 gains `K_p = 25 I`, `K_d = 10 I` (critically damped, `ω = 5 rad/s`).
    ///
    /// # Errors
    /// As [`TrackingProblem::new`].
    pub fn new(plant: Manipulator, reference: R, cost: RunningCost<4, 2>) -> Result<Self> {
        Self::with_gains(
            plant,
            reference,
            cost,
            Matrix2::identity() * 25.0,
            Matrix2::identity() * 10.0,
        )
    }

    /// Any gains (1/s², 1/s).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for non-finite gains; as [`TrackingProblem::new`].
    pub fn with_gains(
        plant: Manipulator,
        reference: R,
        cost: RunningCost<4, 2>,
        kp: Matrix2<f64>,
        kd: Matrix2<f64>,
    ) -> Result<Self> {
        if let Some(v) = kp.iter().chain(kd.iter()).find(|v| !v.is_finite()) {
            return Err(crate::error::invalid("kp/kd", *v, "gains must be finite"));
        }
        Ok(Self {
            problem: TrackingProblem::new(plant, reference, cost)?,
            kp,
            kd,
        })
    }
}

impl<R: Reference<4>> ComputedTorquePd<R> {
    /// The tracking problem (model plant, reference, cost).
    pub fn problem(&self) -> &TrackingProblem<Manipulator, R, 4, 2, 8> {
        &self.problem
    }

    /// The tracking problem, mutably (e.g. to replace the model).
    pub fn problem_mut(&mut self) -> &mut TrackingProblem<Manipulator, R, 4, 2, 8> {
        &mut self.problem
    }
}

impl<R: Reference<4>> ControlLaw<4, 2> for ComputedTorquePd<R> {
    fn parameter_count(&self) -> usize {
        0
    }
    fn initial_parameters(&self) -> DVector<f64> {
        DVector::zeros(0)
    }
    fn reference(&self, t: f64) -> SVector<f64, 4> {
        self.problem.reference().x_r(t)
    }
    fn control(&mut self, t: f64, x: &SVector<f64, 4>, _w: &DVector<f64>) -> Result<Control<2>> {
        let plant = self.problem.plant();
        let x_r = self.problem.reference().x_r(t);
        let y = self.problem.reference().rate(t, &x_r);
        let q = Vector2::new(x[0], x[1]);
        let qd = Vector2::new(x[2], x[3]);
        let e_q = q - Vector2::new(x_r[0], x_r[1]);
        let ed_q = qd - Vector2::new(x_r[2], x_r[3]);
        let qdd_r = Vector2::new(y[2], y[3]);
        let v = qdd_r - self.kd * ed_q - self.kp * e_q;
        let tau = plant.mass_matrix(q[1]) * v
            + (plant.coriolis(&q, &qd) + plant.viscous_friction()) * qd
            + plant.static_friction(&qd);
        let nu = self.problem.feedforward(t, &x_r)?;
        finite_control(
            Control {
                u: tau,
                mu: tau - nu,
                nu,
            },
            t,
        )
    }
    fn cost(&self) -> &RunningCost<4, 2> {
        self.problem.cost()
    }
    fn learns(&self) -> bool {
        false
    }
    /// No state besides `(t, x, w)`: the end-point rates are always reusable.
    fn evaluation_epoch(&self) -> Option<u64> {
        Some(0)
    }
}
