//! Receding-horizon nonlinear MPC on the controller's model ([`Nmpc`]): the controller a
//! control engineer would pick instead of a learned one.
//!
//! # The problem solved at every sample
//!
//! At the sample times `t_j = j · step` the controller solves, from the measured state
//! `x(t_j)`, the open-loop problem of [`crate::optimal`] over `[t_j, t_j + T]` (`T` =
//! `horizon`) on its **model** plant:
//!
//! ```text
//! min  Σ_k L_k(x_k, mu_k) + e(t_j + T)ᵀ P_f e(t_j + T),    mu constant on each step
//! ```
//!
//! with `L_k` the running cost of the [`TrackingProblem`] — for the suites the PP cost, the
//! barrier `P(eta, t)` and `muᵀ R mu`, the same cost every suite is judged by — integrated by
//! RK4 sub-steps and the trapezoid rule, and `P_f` the LQR value of the cost's quadratic
//! approximation at `t_j + T` (`Q = diag(k_i / (alpha_i rho_i)²)`, the CARE of the
//! linearisation at the origin), so that a short horizon sees the cost of what follows it.
//! The funnel is a hard constraint through the barrier: a candidate that leaves it has an
//! undefined cost and is rejected by the line search, so every accepted plan keeps the funnel
//! on the model. Only the first control is applied, held over `[t_j, t_j + step)`; the input is
//! `u = mu_j + nu(t)`, `nu` the feedforward of the model.
//!
//! # Solver
//!
//! The iLQR of [`crate::OptimalControl`] (Gauss–Newton on exact cost derivatives, finite
//! differences of the model's `f`, `g`, Armijo line search, Levenberg–Marquardt
//! regularisation), warm-started from the previous plan shifted by one step (its last control
//! repeated), capped at `max_iterations`. With the barrier cost (undefined outside the funnel,
//! infinite at its edge) a first-order PANOC/ALM method would need the funnel rewritten as
//! constraints and a smooth penalty outside; the iLQR reuses the yardstick's own discretisation,
//! so the NMPC and `J*` are the same problem on different horizons.
//!
//! # When the solver fails
//!
//! A sample whose solve fails (the warm start and the LQR rollout both leave the funnel on the
//! model, or the state is already outside it) applies the shifted previous plan's first control
//! while the sample is within that plan (a streak of failures shorter than the horizon),
//! otherwise the LQR law `mu = −R⁻¹ g(x)ᵀ P e` (the last control of a plan held past its
//! horizon would be an open-loop input); each is counted ([`NmpcSummary`]). Never a silent
//! zero input.

use std::time::Instant;

use dynamics::{ControlAffine, Reference};
use nalgebra::{DVector, SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::adaptive::AdaptiveModel;
use crate::controller::{Control, ControlLaw};
use crate::cost::RunningCost;
use crate::error::{invalid, Error, Result};
use crate::initial::{lqr_value, Linearise};
use crate::optimal::{OptimalControl, OptimalSettings, Termination};
use crate::problem::TrackingProblem;

/// Settings of [`Nmpc`], checked by [`NmpcSettings::validate`] (errors name `nmpc.<field>`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NmpcSettings {
    /// Prediction horizon `T` (s), a whole number of steps.
    pub horizon: f64,
    /// Sample period and control interval (s): a new plan every `step`, `mu` held over it.
    pub step: f64,
    /// RK4 sub-steps per interval in the prediction.
    pub substeps: usize,
    /// Convergence of one solve: the predicted decrease of a full iLQR step below
    /// `tolerance · |J|`.
    pub tolerance: f64,
    /// Largest number of iLQR iterations per solve (the real-time cap).
    pub max_iterations: usize,
    /// Relative finite-difference step of the linearisation.
    pub fd_step: f64,
    /// The LQR value of the cost's quadratic approximation at the horizon's end as the end
    /// cost (`false`: no end cost).
    pub terminal_lqr: bool,
}

impl Default for NmpcSettings {
    /// `T = 0.5 s`, `step = 0.025 s` (the horizon and step of an independent CasADi/IPOPT
    /// NMPC of this robot that reached the nominal optimum to 0.1 %), 5 sub-steps (5 ms),
    /// tolerance 1e-6, 10 iterations, finite-difference step 1e-6, LQR end cost. On the paper's
    /// robot these keep the funnel with a plan at every sample over 3 s (the crate's tests);
    /// the 100 s suite `baseline-nmpc` reports the rest.
    fn default() -> Self {
        Self {
            horizon: 0.5,
            step: 0.025,
            substeps: 5,
            tolerance: 1e-6,
            max_iterations: 10,
            fd_step: 1e-6,
            terminal_lqr: true,
        }
    }
}

impl NmpcSettings {
    /// Checks the settings; returns the iLQR settings of one solve.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] named `nmpc.horizon`, `nmpc.step`, `nmpc.substeps`,
    /// `nmpc.tolerance`, `nmpc.max_iterations` or `nmpc.fd_step`, as
    /// [`OptimalSettings::validate`] checks them.
    pub fn validate(&self) -> Result<OptimalSettings> {
        let optimal = OptimalSettings {
            horizon: self.horizon,
            mesh_dt: self.step,
            substeps: self.substeps,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            fd_step: self.fd_step,
        };
        match optimal.validate() {
            Ok(_) => Ok(optimal),
            Err(Error::InvalidSetting {
                name,
                field,
                value,
                reason,
            }) => Err(Error::InvalidSetting {
                // The optimal-control problem's field as the NMPC's own.
                field: field.map(|f| {
                    let key = match f.key {
                        "optimal.horizon" => "nmpc.horizon",
                        "optimal.mesh_dt" => "nmpc.step",
                        "optimal.substeps" => "nmpc.substeps",
                        "optimal.tolerance" => "nmpc.tolerance",
                        "optimal.max_iterations" => "nmpc.max_iterations",
                        "optimal.fd_step" => "nmpc.fd_step",
                        other => other,
                    };
                    crate::Field { key, ..f }
                }),
                name: name
                    .replace("optimal.mesh_dt", "nmpc.step")
                    .replace("optimal.", "nmpc.")
                    .replace("mesh_dt", "step"),
                value,
                // In the NMPC's words: its mesh interval is `step`, and the count of RK4
                // sub-steps is horizon / step × substeps.
                reason: reason
                    .replace("mesh intervals", "steps")
                    .replace("mesh_dt", "step")
                    .replace(
                        "sub-steps over the horizon",
                        "sub-steps over the horizon (horizon / step × substeps)",
                    ),
            }),
            Err(other) => Err(other),
        }
    }
}

/// What a sample applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Applied {
    /// The first control of this sample's plan.
    Plan,
    /// The solve failed: the previous plan shifted to this sample.
    ShiftedPlan,
    /// The solve failed and there was no previous plan: the LQR law at the state.
    Lqr,
}

/// The per-sample record of an [`Nmpc`] run, summarised by [`Nmpc::summary`].
#[derive(Debug, Clone, Default)]
struct NmpcStats {
    solve_times: Vec<f64>,
    iterations: Vec<u32>,
    not_converged: u64,
    failures: u64,
    applied_shifted_plan: u64,
    applied_lqr: u64,
    cold_starts: u64,
}

/// The solve statistics of an [`Nmpc`] run (`metrics.json` key `nmpc`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NmpcSummary {
    /// The settings.
    pub settings: NmpcSettings,
    /// Samples (solves attempted).
    pub samples: u64,
    /// Median wall time of one sample (solve and fallback) (s).
    pub solve_time_median_s: Option<f64>,
    /// 99th percentile of it (s).
    pub solve_time_p99_s: Option<f64>,
    /// Largest (s).
    pub solve_time_max_s: Option<f64>,
    /// Mean iLQR iterations per successful solve.
    pub iterations_mean: Option<f64>,
    /// Largest iterations of one solve.
    pub iterations_max: u32,
    /// Solves stopped by `max_iterations` or a failed line search (their last accepted plan,
    /// which keeps the funnel on the model and costs less than the warm start, is applied).
    pub not_converged: u64,
    /// Solves without a plan (the warm start and the LQR rollout both undefined).
    pub failures: u64,
    /// Samples that applied the shifted previous plan (a failure with a previous plan).
    pub applied_shifted_plan: u64,
    /// Samples that applied the LQR law (a failure without a previous plan).
    pub applied_lqr: u64,
    /// Solves started from the LQR rollout instead of the shifted plan (first sample, or the
    /// shifted plan left the funnel on the model).
    pub cold_starts: u64,
}

/// `q`-quantile (nearest rank) of `v` (sorted here), `None` for an empty `v`.
fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    Some(v[rank - 1])
}

/// The LQR law `mu = −R⁻¹ g(x)ᵀ P e` on a problem's model, as a [`ControlLaw`] (the rollout
/// that seeds a cold solve, and the fallback).
struct LqrLaw<'a, S, R, const N: usize, const M: usize, const D: usize> {
    problem: &'a TrackingProblem<S, R, N, M, D>,
    gain_r_inv: SMatrix<f64, M, M>,
    p: SMatrix<f64, N, N>,
}

impl<S, R, const N: usize, const M: usize, const D: usize> LqrLaw<'_, S, R, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    fn mu(&self, t: f64, x: &SVector<f64, N>) -> SVector<f64, M> {
        let e = x - self.problem.reference().x_r(t);
        -(self.gain_r_inv * self.problem.plant().g(x).transpose() * (self.p * e))
    }
}

impl<S, R, const N: usize, const M: usize, const D: usize> ControlLaw<N, M>
    for LqrLaw<'_, S, R, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.problem.reference().x_r(t)
    }
    fn control(&mut self, t: f64, x: &SVector<f64, N>, _w: &DVector<f64>) -> Result<Control<M>> {
        let nu = self
            .problem
            .feedforward(t, &self.problem.reference().x_r(t))?;
        let mu = self.mu(t, x);
        Ok(Control { u: mu + nu, mu, nu })
    }
    fn cost(&self) -> &RunningCost<N, M> {
        self.problem.cost()
    }
}

/// Receding-horizon NMPC on the model of a [`TrackingProblem`] (module docs).
#[derive(Debug, Clone)]
pub struct Nmpc<S, R, const N: usize, const M: usize, const D: usize> {
    problem: TrackingProblem<S, R, N, M, D>,
    settings: NmpcSettings,
    optimal: OptimalSettings,
    /// Steps per horizon.
    intervals: usize,
    r_inv: SMatrix<f64, M, M>,
    /// The current plan (empty before the first successful solve) and its start time.
    plan: Vec<SVector<f64, M>>,
    plan_time: f64,
    /// The control held until the next sample.
    mu: SVector<f64, M>,
    applied: Applied,
    /// Index of the next sample (`t_j = j · step`).
    next_sample: u64,
    /// Samples taken (the evaluation epoch).
    samples: u64,
    stats: NmpcStats,
}

impl<S, R, const N: usize, const M: usize, const D: usize> Nmpc<S, R, N, M, D>
where
    S: ControlAffine<N, M> + Linearise<N, M>,
    R: Reference<N>,
{
    /// The NMPC of `problem` (its plant is the model predicted with) with `settings`.
    ///
    /// # Errors
    /// As [`NmpcSettings::validate`]; the LQR end cost's CARE ([`lqr_value`]) at `t = 0`
    /// (checked here so that a cost without a stabilising LQR is refused before a run).
    pub fn new(problem: TrackingProblem<S, R, N, M, D>, settings: NmpcSettings) -> Result<Self> {
        let optimal = settings.validate()?;
        let intervals = optimal.validate()?;
        let r_inv = problem
            .cost()
            .r()
            .try_inverse()
            .ok_or_else(|| invalid("controller.r", f64::NAN, "R must be invertible"))?;
        let nmpc = Self {
            problem,
            settings,
            optimal,
            intervals,
            r_inv,
            plan: Vec::new(),
            plan_time: 0.0,
            mu: SVector::zeros(),
            applied: Applied::Lqr,
            next_sample: 0,
            samples: 0,
            stats: NmpcStats::default(),
        };
        nmpc.lqr_p(0.0)?;
        Ok(nmpc)
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &NmpcSettings {
        &self.settings
    }

    /// The tracking problem (model plant, reference, cost).
    #[must_use]
    pub fn problem(&self) -> &TrackingProblem<S, R, N, M, D> {
        &self.problem
    }

    /// The current plan `mu_k` (one per step from [`Nmpc::plan_time`]; empty before the first
    /// successful solve).
    #[must_use]
    pub fn plan(&self) -> &[SVector<f64, M>] {
        &self.plan
    }

    /// The start time of the current plan (s).
    #[must_use]
    pub fn plan_time(&self) -> f64 {
        self.plan_time
    }

    /// What the last sample applied.
    #[must_use]
    pub fn applied(&self) -> Applied {
        self.applied
    }

    /// The LQR value `P` of the cost's quadratic approximation at `t` on the model's
    /// linearisation at the origin.
    ///
    /// # Errors
    /// As [`lqr_value`] and [`Linearise::linearisation_at_origin`].
    pub fn lqr_p(&self, t: f64) -> Result<SMatrix<f64, N, N>> {
        let q = self.problem.cost().quadratic_approximation(t);
        let (a, b) = self.problem.plant().linearisation_at_origin()?;
        lqr_value(&a, &b, &q, self.problem.cost().r())
    }

    /// Solves the horizon problem from `(t, x)` starting at `initial` (one control per step);
    /// `Ok(None)` when the start is undefined on the model (it leaves the funnel).
    fn try_solve(
        &self,
        t: f64,
        x: &SVector<f64, N>,
        terminal: Option<SMatrix<f64, N, N>>,
        initial: &[SVector<f64, M>],
    ) -> Result<Option<crate::optimal::OptimalSolution<N, M>>> {
        let oc = OptimalControl::new_at(&self.problem, self.optimal, t, terminal)?;
        match oc.solve(x, initial) {
            Ok(sol) => Ok(Some(sol)),
            Err(Error::CostUndefined { .. } | Error::NonFinite { .. }) => Ok(None),
            Err(other) => Err(other),
        }
    }

    /// One sample at `(t, x)`: solve, or fall back; latches the control.
    fn sample(&mut self, t: f64, x: &SVector<f64, N>) -> Result<()> {
        let start = Instant::now();
        let k = self.intervals;
        let terminal = if self.settings.terminal_lqr {
            Some(self.lqr_p(t + self.settings.horizon)?)
        } else {
            None
        };
        // The warm start: the previous plan shifted to this sample, its last control repeated.
        // It is a fallback only while this sample is inside the plan (not its last control
        // repeated past its horizon).
        // `own`: how many of the plan's controls are from this sample on.
        let mut own = 0;
        let shifted: Option<Vec<SVector<f64, M>>> = if self.plan.is_empty() {
            None
        } else {
            let j = ((t - self.plan_time) / self.settings.step).round().max(0.0) as usize;
            own = self.plan.len().saturating_sub(j);
            let last = self.plan[self.plan.len() - 1];
            Some(
                (0..k)
                    .map(|i| *self.plan.get(i + j).unwrap_or(&last))
                    .collect(),
            )
        };
        let mut solution = None;
        if let Some(warm) = &shifted {
            solution = self.try_solve(t, x, terminal, warm)?;
        }
        if solution.is_none() {
            self.stats.cold_starts += 1;
            let oc = OptimalControl::new_at(&self.problem, self.optimal, t, terminal)?;
            // The LQR value at this sample (a CARE) only where it is used: a cold start or
            // the fallback.
            let mut lqr = LqrLaw {
                problem: &self.problem,
                gain_r_inv: self.r_inv,
                p: self.lqr_p(t)?,
            };
            if let Ok(cold) = oc.policy_controls(x, &mut lqr) {
                solution = self.try_solve(t, x, terminal, &cold)?;
            }
        }
        match solution {
            Some(sol) => {
                if sol.termination != Termination::Converged {
                    self.stats.not_converged += 1;
                }
                self.stats
                    .iterations
                    .push(u32::try_from(sol.iterations).unwrap_or(u32::MAX));
                self.mu = sol.controls[0];
                self.plan = sol.controls;
                self.plan_time = t;
                self.applied = Applied::Plan;
            }
            None => {
                self.stats.failures += 1;
                match shifted.filter(|_| own > 0) {
                    Some(mut warm) => {
                        self.stats.applied_shifted_plan += 1;
                        self.mu = warm[0];
                        // What is left of the plan: a streak of failures longer than the
                        // horizon ends with the LQR law.
                        warm.truncate(own);
                        self.plan = warm;
                        self.plan_time = t;
                        self.applied = Applied::ShiftedPlan;
                    }
                    None => {
                        self.stats.applied_lqr += 1;
                        let lqr = LqrLaw {
                            problem: &self.problem,
                            gain_r_inv: self.r_inv,
                            p: self.lqr_p(t)?,
                        };
                        self.mu = lqr.mu(t, x);
                        self.applied = Applied::Lqr;
                    }
                }
            }
        }
        if let Some(i0) = self.mu.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "nmpc control".into(),
                index: i0 + 1,
                time: t,
            });
        }
        self.stats.solve_times.push(start.elapsed().as_secs_f64());
        Ok(())
    }

    /// The solve statistics so far.
    #[must_use]
    pub fn summary(&self) -> NmpcSummary {
        let mut times = self.stats.solve_times.clone();
        let it = &self.stats.iterations;
        NmpcSummary {
            settings: self.settings,
            samples: self.samples,
            solve_time_median_s: quantile(&mut times, 0.5),
            solve_time_p99_s: quantile(&mut times, 0.99),
            solve_time_max_s: quantile(&mut times, 1.0),
            iterations_mean: (!it.is_empty())
                .then(|| it.iter().map(|&i| f64::from(i)).sum::<f64>() / it.len() as f64),
            iterations_max: it.iter().copied().max().unwrap_or(0),
            not_converged: self.stats.not_converged,
            failures: self.stats.failures,
            applied_shifted_plan: self.stats.applied_shifted_plan,
            applied_lqr: self.stats.applied_lqr,
            cold_starts: self.stats.cold_starts,
        }
    }
}

impl<S, R, const N: usize, const M: usize, const D: usize> ControlLaw<N, M> for Nmpc<S, R, N, M, D>
where
    S: ControlAffine<N, M> + Linearise<N, M>,
    R: Reference<N>,
{
    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.problem.reference().x_r(t)
    }
    fn control(&mut self, t: f64, _x: &SVector<f64, N>, _w: &DVector<f64>) -> Result<Control<M>> {
        let nu = self
            .problem
            .feedforward(t, &self.problem.reference().x_r(t))?;
        crate::baselines::finite_control(
            Control {
                u: self.mu + nu,
                mu: self.mu,
                nu,
            },
            t,
        )
    }
    /// A new sample when the step's start reaches the next sample time (to 1e-9 of a step).
    fn before_step(&mut self, t: f64, x: &SVector<f64, N>, _w: &DVector<f64>) -> Result<()> {
        let due = self.next_sample as f64 * self.settings.step;
        if t + 1e-9 * self.settings.step >= due {
            self.sample(t, x)?;
            self.samples += 1;
            self.next_sample = ((t / self.settings.step) + 1e-9).floor() as u64 + 1;
        }
        Ok(())
    }
    /// The held control changes only at a sample.
    fn evaluation_epoch(&self) -> Option<u64> {
        Some(self.samples)
    }
    fn cost(&self) -> &RunningCost<N, M> {
        self.problem.cost()
    }
}

impl<S, R, const N: usize, const M: usize, const D: usize> AdaptiveModel<S> for Nmpc<S, R, N, M, D>
where
    S: ControlAffine<N, M> + Linearise<N, M> + Clone,
    R: Reference<N>,
{
    fn model(&self) -> &S {
        self.problem.plant()
    }
    /// The next sample predicts with `model` (and its LQR end cost).
    fn set_model(&mut self, model: S, _w: &DVector<f64>) -> Result<()> {
        self.problem.set_plant(model);
        Ok(())
    }
}
