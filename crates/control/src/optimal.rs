//! The optimum of a tracking problem's running cost by iterative LQR (SPEC §15, "the
//! yardstick").
//!
//! # The discretised problem
//!
//! Over `[0, T]` the control is `u(t) = mu_k + nu(t)` on the mesh interval `[t_k, t_{k+1})`,
//! `t_k = k dt_mesh`, `K = T / dt_mesh` intervals: `mu` is piecewise constant, the feedforward
//! `nu(t) = g⁺(x_r)(y(x_r) − f(x_r))` of the [`TrackingProblem`] is evaluated wherever the
//! integrator needs it (as the simulator does). Each interval is integrated by `s` classical RK4
//! sub-steps of `h = dt_mesh / s` on the plant `xdot = f(x) + g(x) u`; its cost is the
//! trapezoid rule on the sub-step end points,
//!
//! ```text
//! L_k(x_k, mu_k) = h Σ_{j=0..s} c_j r(x_{k,j}, mu_k, t_k + j h),  c_0 = c_s = 1/2, else 1,
//! J(mu_0 … mu_{K−1}) = Σ_k L_k,
//! ```
//!
//! `r = P(eta, t) + muᵀ R mu` (or `eᵀQe + muᵀ R mu`), the problem's [`RunningCost`]. With
//! `h` the simulator's step this is the simulator's own quadrature (trapezoid on every step's
//! end point) of its own integrator, so the control replayed there ([`OptimalReplay`]) costs
//! the same up to the rounding of the mesh-point samples.
//!
//! # The method (Li & Todorov 2004; Tassa, Erez, Todorov 2012)
//!
//! Each iteration linearises the interval map `x_{k+1} = Φ_k(x_k, mu_k)` by central finite
//! differences of the plant's own `f`, `g` (any [`ControlAffine`] plant, no derivative code
//! needed), giving the sensitivities `S_j = ∂x_{k,j}/∂(x_k, mu_k)` of every sub-step state.
//! The cost's derivatives are then exact in `r` and Gauss–Newton in the dynamics:
//! `∇L_k = Σ h c_j S_jᵀ ∇_x r_j + (0, 2 R mu_k dt_mesh)`, `∇²L_k ≈ Σ h c_j S_jᵀ ∇²_x r_j S_j +
//! diag(0, 2 R dt_mesh)`; the barrier's Hessian is closed-form and positive
//! (`∂²/∂e_i² (−k_i ln(1 − e_i²/b_i²)) = 2 k_i (b_i² + e_i²) / (b_i² − e_i²)²`), so every block
//! is positive semi-definite. The backward pass (Riccati recursion of the local LQ problem,
//! regularised `V_xx + λ I` as Tassa et al.) gives the feed-forward steps `k_k` and gains `K_k`;
//! the forward pass `mu_k ← mu_k + α k_k + K_k (x̂_k − x_k)` is accepted when the actual decrease
//! is at least `1e-4` of the predicted one. A candidate that leaves the funnel has an undefined
//! (infinite) cost and is rejected like any other: the line search halves `α`, and when no
//! `α` is accepted `λ` grows. So `J` decreases strictly at every accepted iteration.
//!
//! The first-order terms are those of the discretised `J` (the finite differences are central,
//! error `O(ε²)`), so a fixed point is a stationary point of the discretised problem: the
//! adjoint gradient `∂J/∂mu_k = ∂L_k/∂mu + B_kᵀ λ_{k+1}`, `λ_k = ∂L_k/∂x + A_kᵀ λ_{k+1}` vanishes
//! there ([`OptimalSolution::gradient_norm`]). Convergence: the predicted decrease of a full
//! step is below `tolerance · |J|`.

use dynamics::{ControlAffine, Reference};
use nalgebra::{Cholesky, DVector, SMatrix, SVector};

use crate::controller::{Control, ControlLaw};
use crate::cost::{RunningCost, StateCost};
use crate::error::{invalid, Error, Result};
use crate::problem::TrackingProblem;

/// Settings of the iLQR solver ([`OptimalControl`]), checked by [`OptimalSettings::validate`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OptimalSettings {
    /// The optimisation horizon `T_opt` (s), a whole number of mesh intervals.
    pub horizon: f64,
    /// The control mesh `dt_mesh` (s): `mu` is constant on each interval.
    pub mesh_dt: f64,
    /// RK4 sub-steps per mesh interval (the integration step is `mesh_dt / substeps`).
    pub substeps: usize,
    /// Convergence: the predicted decrease of a full step below `tolerance · |J|`.
    pub tolerance: f64,
    /// Largest number of iterations (backward and forward passes).
    pub max_iterations: usize,
    /// Relative step of the central finite differences (`ε_i = fd_step · max(1, |z_i|)`).
    pub fd_step: f64,
}

impl Default for OptimalSettings {
    /// `T_opt = 20 s`, `dt_mesh = 0.02 s`, 20 sub-steps (the simulator's 1e-3 s),
    /// tolerance 1e-10, 200 iterations, finite-difference step 1e-6.
    fn default() -> Self {
        Self {
            horizon: 20.0,
            mesh_dt: 0.02,
            substeps: 20,
            tolerance: 1e-10,
            max_iterations: 200,
            fd_step: 1e-6,
        }
    }
}

/// Largest number of RK4 sub-steps over the horizon [`OptimalSettings::validate`] accepts.
pub const MAX_SUBSTEPS_TOTAL: f64 = 1e8;

impl OptimalSettings {
    /// Checks the settings; returns the number of mesh intervals `K`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a non-finite or non-positive `horizon` or `mesh_dt`, a
    /// horizon that is not a whole number of mesh intervals (to 1e-9 relative), `substeps` or
    /// `max_iterations` of 0, a tolerance or finite-difference step outside `(0, 1)`, or more
    /// than [`MAX_SUBSTEPS_TOTAL`] sub-steps.
    pub fn validate(&self) -> Result<usize> {
        if !(self.horizon.is_finite() && self.horizon > 0.0) {
            return Err(invalid(
                "optimal.horizon",
                self.horizon,
                "must be finite and > 0 (s)",
            ));
        }
        if !(self.mesh_dt.is_finite() && self.mesh_dt > 0.0) {
            return Err(invalid(
                "optimal.mesh_dt",
                self.mesh_dt,
                "must be finite and > 0 (s)",
            ));
        }
        let ratio = self.horizon / self.mesh_dt;
        let k = ratio.round();
        if !(k >= 1.0 && (ratio - k).abs() <= 1e-9 * ratio) {
            return Err(invalid(
                "optimal.horizon",
                self.horizon,
                format!(
                    "must be a whole number of mesh intervals (mesh_dt = {} s gives {ratio})",
                    self.mesh_dt
                ),
            ));
        }
        if self.substeps == 0 {
            return Err(invalid("optimal.substeps", 0.0, "must be >= 1"));
        }
        if k * self.substeps as f64 > MAX_SUBSTEPS_TOTAL {
            return Err(invalid(
                "optimal.substeps",
                self.substeps as f64,
                format!("more than {MAX_SUBSTEPS_TOTAL:e} RK4 sub-steps over the horizon"),
            ));
        }
        if self.max_iterations == 0 {
            return Err(invalid("optimal.max_iterations", 0.0, "must be >= 1"));
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(invalid(
                "optimal.tolerance",
                self.tolerance,
                "must be in (0, 1) (relative)",
            ));
        }
        if !(self.fd_step > 0.0 && self.fd_step < 1.0) {
            return Err(invalid(
                "optimal.fd_step",
                self.fd_step,
                "must be in (0, 1) (relative)",
            ));
        }
        Ok(k as usize)
    }
}

/// Why [`OptimalControl::solve`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The predicted decrease of a full step fell below `tolerance · |J|`.
    Converged,
    /// `max_iterations` reached first.
    MaxIterations,
    /// No step size was accepted even with the largest regularisation (the predicted decrease
    /// is then round-off or the local model is wrong): the last accepted iterate is returned.
    LineSearchFailed,
}

/// The result of [`OptimalControl::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct OptimalSolution<const N: usize, const M: usize> {
    /// `J` of the discretised problem at the returned controls.
    pub cost: f64,
    /// Mesh times `t_k = k dt_mesh`, `k = 0 … K` (s).
    pub times: Vec<f64>,
    /// `mu_k`, constant on `[t_k, t_{k+1})` (K).
    pub controls: Vec<SVector<f64, M>>,
    /// `x(t_k)` (K + 1), the last one `x(T_opt)`.
    pub states: Vec<SVector<f64, N>>,
    /// The time-varying feedback gains `K_k` of the last backward pass (K): `mu = mu_k +
    /// K_k (x − x_k)` is the local optimal feedback around the solution.
    pub gains: Vec<SMatrix<f64, M, N>>,
    /// Accepted iterations.
    pub iterations: usize,
    /// `J` after each accepted iteration, the first entry the initial guess's (strictly
    /// decreasing).
    pub cost_history: Vec<f64>,
    /// Why the solver stopped.
    pub termination: Termination,
    /// The predicted decrease of a full step at the returned controls.
    pub expected_decrease: f64,
    /// `sqrt(Σ_k |∂J/∂mu_k|² / dt_mesh)` at the returned controls (the L² norm of the
    /// functional gradient, independent of the mesh), from the adjoint of the last backward
    /// pass.
    pub gradient_norm: f64,
    /// The same at the initial guess.
    pub initial_gradient_norm: f64,
    /// The regularisation `λ` of the last backward pass.
    pub regularisation: f64,
}

impl<const N: usize, const M: usize> OptimalSolution<N, M> {
    /// Whether the solver met its tolerance.
    #[must_use]
    pub fn converged(&self) -> bool {
        self.termination == Termination::Converged
    }
}

/// A rollout: the mesh states and the cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout<const N: usize, const M: usize> {
    /// `x(t_k)` (K + 1).
    pub states: Vec<SVector<f64, N>>,
    /// The controls applied (K).
    pub controls: Vec<SVector<f64, M>>,
    /// `J` of the discretised problem.
    pub cost: f64,
}

/// The local model of one interval: `x_{k+1} ≈ A δx + B δmu`, cost gradient and Gauss–Newton
/// Hessian.
#[derive(Debug, Clone, Copy)]
struct Local<const N: usize, const M: usize> {
    a: SMatrix<f64, N, N>,
    b: SMatrix<f64, N, M>,
    lx: SVector<f64, N>,
    lu: SVector<f64, M>,
    lxx: SMatrix<f64, N, N>,
    luu: SMatrix<f64, M, M>,
    lux: SMatrix<f64, M, N>,
}

/// The result of one backward pass.
struct Backward<const N: usize, const M: usize> {
    kff: Vec<SVector<f64, M>>,
    gains: Vec<SMatrix<f64, M, N>>,
    /// `Σ kᵀ Q_u` and `Σ kᵀ Q_uu k`: the predicted change `α d1 + α² d2 / 2`.
    d1: f64,
    d2: f64,
}

/// Regularisation schedule of Tassa et al. 2012.
const LAMBDA_MIN: f64 = 1e-8;
const LAMBDA_MAX: f64 = 1e10;
const LAMBDA_FACTOR: f64 = 1.6;
/// Armijo fraction of the predicted decrease a step must achieve.
const ARMIJO: f64 = 1e-4;
/// Step sizes tried by the line search: `1, 1/2, …, 2^-12`.
const LINE_SEARCH_STEPS: i32 = 13;

/// The iLQR solver for a [`TrackingProblem`] from a given start (module docs).
///
/// The reference and the feedforward are evaluated once, at every time the integrator uses
/// (the mesh is fixed), and shared by every rollout.
#[derive(Debug, Clone)]
pub struct OptimalControl<'p, S, R, const N: usize, const M: usize, const D: usize> {
    problem: &'p TrackingProblem<S, R, N, M, D>,
    settings: OptimalSettings,
    intervals: usize,
    /// `x_r` and `nu` at the half sub-step times `t0 + i h / 2`, `i = 0 … 2 K s`.
    x_r: Vec<SVector<f64, N>>,
    nu: Vec<SVector<f64, M>>,
    /// Start time of the horizon (s): interval `k` is `[t0 + k dt_mesh, t0 + (k + 1) dt_mesh)`.
    t0: f64,
    /// Terminal weight `P_f` of the end cost `e(t0 + T)ᵀ P_f e(t0 + T)` (`None`: no end cost).
    terminal: Option<SMatrix<f64, N, N>>,
}

impl<'p, S, R, const N: usize, const M: usize, const D: usize> OptimalControl<'p, S, R, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    /// Builds the solver: checks the settings and evaluates the reference and the
    /// feedforward on the integration grid.
    ///
    /// # Errors
    /// As [`OptimalSettings::validate`]; the problem's error where the feedforward is
    /// undefined; [`Error::NonFinite`] (`what = "reference"` or `"feedforward"`, the time) for
    /// a non-finite value on the grid.
    pub fn new(
        problem: &'p TrackingProblem<S, R, N, M, D>,
        settings: OptimalSettings,
    ) -> Result<Self> {
        Self::new_at(problem, settings, 0.0, None)
    }

    /// The solver of the problem over `[t0, t0 + T]` (a receding horizon starts at the current
    /// time) with the end cost `e(t0 + T)ᵀ P_f e(t0 + T)` when `terminal = Some(P_f)` (e.g. an
    /// LQR value, so that a short horizon sees what follows it). `J` then includes the end
    /// cost, and so do its gradient and the backward pass (`V_x = 2 P_f e`, `V_xx = 2 P_f` at
    /// the end).
    ///
    /// # Errors
    /// As [`OptimalControl::new`]; [`Error::InvalidSetting`] for a negative or non-finite
    /// `t0` (`optimal.t0`) or a non-finite or non-symmetric `P_f` (`optimal.terminal`).
    pub fn new_at(
        problem: &'p TrackingProblem<S, R, N, M, D>,
        settings: OptimalSettings,
        t0: f64,
        terminal: Option<SMatrix<f64, N, N>>,
    ) -> Result<Self> {
        if !(t0.is_finite() && t0 >= 0.0) {
            return Err(invalid("optimal.t0", t0, "must be finite and >= 0 (s)"));
        }
        if let Some(p) = &terminal {
            if let Some(v) = p.iter().find(|v| !v.is_finite()) {
                return Err(invalid("optimal.terminal", *v, "must be finite"));
            }
            let asym = (p - p.transpose()).abs().max();
            if asym > 1e-9 * p.abs().max().max(1.0) {
                return Err(invalid(
                    "optimal.terminal",
                    asym,
                    "must be symmetric (largest |P - Pᵀ| entry given)",
                ));
            }
        }
        let intervals = settings.validate()?;
        let points = 2 * intervals * settings.substeps + 1;
        let half = settings.mesh_dt / (2 * settings.substeps) as f64;
        let mut x_r = Vec::with_capacity(points);
        let mut nu = Vec::with_capacity(points);
        for i in 0..points {
            let t = t0 + i as f64 * half;
            let xr = problem.reference().x_r(t);
            if let Some(i0) = xr.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    what: "reference".into(),
                    index: i0 + 1,
                    time: t,
                });
            }
            let n = problem.feedforward(t, &xr)?;
            if let Some(i0) = n.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    what: "feedforward".into(),
                    index: i0 + 1,
                    time: t,
                });
            }
            x_r.push(xr);
            nu.push(n);
        }
        Ok(Self {
            problem,
            settings,
            intervals,
            x_r,
            nu,
            t0,
            terminal,
        })
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &OptimalSettings {
        &self.settings
    }

    /// The number of mesh intervals `K`.
    #[must_use]
    pub fn intervals(&self) -> usize {
        self.intervals
    }

    /// The mesh times `t_k`, `k = 0 … K` (s).
    #[must_use]
    pub fn times(&self) -> Vec<f64> {
        (0..=self.intervals)
            .map(|k| self.t0 + k as f64 * self.settings.mesh_dt)
            .collect()
    }

    fn h(&self) -> f64 {
        self.settings.mesh_dt / self.settings.substeps as f64
    }

    /// Time of the half sub-step index `i`.
    fn time(&self, i: usize) -> f64 {
        self.t0 + i as f64 * self.h() * 0.5
    }

    /// The end cost at the last mesh state and its gradient and Hessian in `x` (zero without
    /// a terminal weight).
    fn terminal_terms(
        &self,
        x_end: &SVector<f64, N>,
    ) -> (f64, SVector<f64, N>, SMatrix<f64, N, N>) {
        match &self.terminal {
            None => (0.0, SVector::zeros(), SMatrix::zeros()),
            Some(p) => {
                let e = x_end - self.x_r[self.x_r.len() - 1];
                let pe = p * e;
                (e.dot(&pe), pe * 2.0, p * 2.0)
            }
        }
    }

    fn rhs(&self, x: &SVector<f64, N>, mu: &SVector<f64, M>, i: usize) -> SVector<f64, N> {
        self.problem.plant().xdot(x, &(mu + self.nu[i]))
    }

    /// One RK4 sub-step from the sub-step `g` (global index) at `x`.
    fn substep(&self, x: &SVector<f64, N>, mu: &SVector<f64, M>, g: usize) -> SVector<f64, N> {
        let h = self.h();
        let i = 2 * g;
        let k1 = self.rhs(x, mu, i);
        let k2 = self.rhs(&(x + k1 * (0.5 * h)), mu, i + 1);
        let k3 = self.rhs(&(x + k2 * (0.5 * h)), mu, i + 1);
        let k4 = self.rhs(&(x + k3 * h), mu, i + 2);
        x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
    }

    /// The running cost at the sub-step point `g` (global index).
    fn cost_at(&self, x: &SVector<f64, N>, mu: &SVector<f64, M>, g: usize) -> Result<f64> {
        let i = 2 * g;
        let xr = &self.x_r[i];
        Ok(self
            .problem
            .cost()
            .evaluate(&(x - xr), xr, mu, self.time(i))?)
    }

    fn check_state(&self, x: &SVector<f64, N>, g: usize) -> Result<()> {
        match x.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(i0) => Err(Error::NonFinite {
                what: "state".into(),
                index: i0 + 1,
                time: self.time(2 * g),
            }),
        }
    }

    /// Integrates interval `k` from `x` with `mu`; returns `(x_{k+1}, L_k)`.
    fn interval(
        &self,
        k: usize,
        x: &SVector<f64, N>,
        mu: &SVector<f64, M>,
    ) -> Result<(SVector<f64, N>, f64)> {
        let s = self.settings.substeps;
        let h = self.h();
        let g0 = k * s;
        let mut xj = *x;
        let mut cost = 0.5 * h * self.cost_at(&xj, mu, g0)?;
        for j in 0..s {
            xj = self.substep(&xj, mu, g0 + j);
            self.check_state(&xj, g0 + j + 1)?;
            let c = self.cost_at(&xj, mu, g0 + j + 1)?;
            cost += if j + 1 == s { 0.5 * h * c } else { h * c };
        }
        Ok((xj, cost))
    }

    fn check_controls(&self, controls: &[SVector<f64, M>]) -> Result<()> {
        if controls.len() != self.intervals {
            return Err(Error::DimensionMismatch {
                what: "optimal controls (one per mesh interval)".into(),
                field: None,
                expected: self.intervals,
                got: controls.len(),
            });
        }
        for (k, mu) in controls.iter().enumerate() {
            if let Some(i0) = mu.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    what: "control".into(),
                    index: i0 + 1,
                    time: self.t0 + k as f64 * self.settings.mesh_dt,
                });
            }
        }
        Ok(())
    }

    /// The rollout of `controls` (K, piecewise constant) from `x0`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] unless there is one control per interval;
    /// [`Error::NonFinite`] for a non-finite control or state; [`Error::CostUndefined`] where
    /// the trajectory leaves the funnel (at a sub-step end point).
    pub fn rollout(
        &self,
        x0: &SVector<f64, N>,
        controls: &[SVector<f64, M>],
    ) -> Result<Rollout<N, M>> {
        self.check_controls(controls)?;
        self.check_state(x0, 0)?;
        let mut states = Vec::with_capacity(self.intervals + 1);
        states.push(*x0);
        let mut cost = 0.0;
        for (k, mu) in controls.iter().enumerate() {
            let (next, l) = self.interval(k, &states[k], mu)?;
            cost += l;
            states.push(next);
        }
        cost += self.terminal_terms(&states[self.intervals]).0;
        Ok(Rollout {
            states,
            controls: controls.to_vec(),
            cost,
        })
    }

    /// `J` of `controls` from `x0` ([`OptimalControl::rollout`]'s cost).
    ///
    /// # Errors
    /// As [`OptimalControl::rollout`].
    pub fn cost(&self, x0: &SVector<f64, N>, controls: &[SVector<f64, M>]) -> Result<f64> {
        Ok(self.rollout(x0, controls)?.cost)
    }

    /// The sample-and-hold rollout of a policy: `mu_k = policy(t_k, x_k).mu` held over each
    /// interval, the initial guess [`OptimalControl::solve`] needs (a stabilising policy keeps
    /// the funnel where zero control would not). Parameters of the policy: its
    /// [`ControlLaw::initial_parameters`], frozen; [`ControlLaw::before_step`] is called at
    /// each mesh point before the control (so an [`OptimalReplay`] of a coarser solution
    /// resamples it: a warm start).
    ///
    /// # Errors
    /// The policy's; as [`OptimalControl::rollout`].
    pub fn policy_controls<C: ControlLaw<N, M>>(
        &self,
        x0: &SVector<f64, N>,
        policy: &mut C,
    ) -> Result<Vec<SVector<f64, M>>> {
        let w = policy.initial_parameters();
        let mut x = *x0;
        self.check_state(&x, 0)?;
        let mut controls = Vec::with_capacity(self.intervals);
        for k in 0..self.intervals {
            let t = self.t0 + k as f64 * self.settings.mesh_dt;
            policy.before_step(t, &x, &w)?;
            let mu = policy.control(t, &x, &w)?.mu;
            controls.push(mu);
            self.check_controls_one(k, &mu)?;
            x = self.interval(k, &x, &mu)?.0;
        }
        Ok(controls)
    }

    fn check_controls_one(&self, k: usize, mu: &SVector<f64, M>) -> Result<()> {
        match mu.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(i0) => Err(Error::NonFinite {
                what: "control".into(),
                index: i0 + 1,
                time: self.t0 + k as f64 * self.settings.mesh_dt,
            }),
        }
    }

    /// The local model of interval `k` at `(x, mu)` (module docs).
    fn local(&self, k: usize, x: &SVector<f64, N>, mu: &SVector<f64, M>) -> Result<Local<N, M>> {
        let s = self.settings.substeps;
        let h = self.h();
        let g0 = k * s;
        // Nominal sub-step states.
        let mut nominal = Vec::with_capacity(s + 1);
        nominal.push(*x);
        for j in 0..s {
            let next = self.substep(&nominal[j], mu, g0 + j);
            self.check_state(&next, g0 + j + 1)?;
            nominal.push(next);
        }
        // Sensitivities S_j = [Sx_j, Su_j] by central differences.
        let mut sx = vec![SMatrix::<f64, N, N>::zeros(); s + 1];
        let mut su = vec![SMatrix::<f64, N, M>::zeros(); s + 1];
        sx[0] = SMatrix::identity();
        let mut plus = vec![SVector::<f64, N>::zeros(); s + 1];
        for p in 0..N + M {
            let z = if p < N { x[p] } else { mu[p - N] };
            let eps = self.settings.fd_step * z.abs().max(1.0);
            for (sign, store) in [(1.0, true), (-1.0, false)] {
                let mut xp = *x;
                let mut mp = *mu;
                if p < N {
                    xp[p] += sign * eps;
                } else {
                    mp[p - N] += sign * eps;
                }
                let mut xj = xp;
                for j in 0..s {
                    xj = self.substep(&xj, &mp, g0 + j);
                    self.check_state(&xj, g0 + j + 1)?;
                    if store {
                        plus[j + 1] = xj;
                    } else {
                        let col = (plus[j + 1] - xj) / (2.0 * eps);
                        if p < N {
                            sx[j + 1].set_column(p, &col);
                        } else {
                            su[j + 1].set_column(p - N, &col);
                        }
                    }
                }
            }
        }
        let cost = self.problem.cost();
        let mut lx = SVector::<f64, N>::zeros();
        let mut lu = SVector::<f64, M>::zeros();
        let mut lxx = SMatrix::<f64, N, N>::zeros();
        let mut luu = SMatrix::<f64, M, M>::zeros();
        let mut lux = SMatrix::<f64, M, N>::zeros();
        for j in 0..=s {
            let w = if j == 0 || j == s { 0.5 * h } else { h };
            let i = 2 * (g0 + j);
            let xr = &self.x_r[i];
            let (gr, hr) = state_derivatives(cost, &(nominal[j] - xr), self.time(i))?;
            lx += sx[j].transpose() * gr * w;
            lu += su[j].transpose() * gr * w;
            let hsx = hr * sx[j];
            let hsu = hr * su[j];
            lxx += sx[j].transpose() * hsx * w;
            luu += su[j].transpose() * hsu * w;
            lux += su[j].transpose() * hsx * w;
        }
        let dt = self.settings.mesh_dt;
        let r2 = cost.r() * 2.0;
        lu += r2 * mu * dt;
        luu += r2 * dt;
        Ok(Local {
            a: sx[s],
            b: su[s],
            lx,
            lu,
            lxx: symmetrise(&lxx),
            luu: symmetrise(&luu),
            lux,
        })
    }

    /// The local models along a trajectory.
    fn locals(&self, roll: &Rollout<N, M>) -> Result<Vec<Local<N, M>>> {
        (0..self.intervals)
            .map(|k| self.local(k, &roll.states[k], &roll.controls[k]))
            .collect()
    }

    /// `J` and its gradient `∂J/∂mu_k` (K) at `controls` from `x0`, by the adjoint of the
    /// local models (exact for the discretised problem up to the finite differences of the
    /// dynamics, `O(fd_step²)`).
    ///
    /// # Errors
    /// As [`OptimalControl::rollout`].
    pub fn gradient(
        &self,
        x0: &SVector<f64, N>,
        controls: &[SVector<f64, M>],
    ) -> Result<(f64, Vec<SVector<f64, M>>)> {
        let roll = self.rollout(x0, controls)?;
        let locals = self.locals(&roll)?;
        let end = self.terminal_terms(&roll.states[self.intervals]).1;
        Ok((roll.cost, adjoint_gradient(&locals, end)))
    }

    /// The backward pass with regularisation `lambda`; `None` when a `Q_uu` is not positive
    /// definite.
    fn backward(
        &self,
        locals: &[Local<N, M>],
        x_end: &SVector<f64, N>,
        lambda: f64,
    ) -> Option<Backward<N, M>> {
        let k_total = locals.len();
        let (_, mut vx, mut vxx) = self.terminal_terms(x_end);
        let mut kff = vec![SVector::<f64, M>::zeros(); k_total];
        let mut gains = vec![SMatrix::<f64, M, N>::zeros(); k_total];
        let (mut d1, mut d2) = (0.0, 0.0);
        for k in (0..k_total).rev() {
            let l = &locals[k];
            let qx = l.lx + l.a.transpose() * vx;
            let qu = l.lu + l.b.transpose() * vx;
            let qxx = l.lxx + l.a.transpose() * vxx * l.a;
            let quu = symmetrise(&(l.luu + l.b.transpose() * vxx * l.b));
            let qux = l.lux + l.b.transpose() * vxx * l.a;
            // Tassa et al.: the gains from the model with V_xx + λ I (a trust region in the
            // state), the value update from the unregularised blocks.
            let (quu_reg, qux_reg) = if lambda > 0.0 {
                let btb = l.b.transpose() * l.b;
                (quu + btb * lambda, qux + l.b.transpose() * l.a * lambda)
            } else {
                (quu, qux)
            };
            let chol = Cholesky::new(symmetrise(&quu_reg))?;
            let kk = -chol.solve(&qu);
            let gk = -chol.solve(&qux_reg);
            if !(kk.iter().all(|v| v.is_finite()) && gk.iter().all(|v| v.is_finite())) {
                return None;
            }
            d1 += kk.dot(&qu);
            d2 += (kk.transpose() * quu * kk)[0];
            vx = qx + gk.transpose() * quu * kk + gk.transpose() * qu + qux.transpose() * kk;
            vxx = symmetrise(
                &(qxx + gk.transpose() * quu * gk + gk.transpose() * qux + qux.transpose() * gk),
            );
            kff[k] = kk;
            gains[k] = gk;
        }
        Some(Backward { kff, gains, d1, d2 })
    }

    /// The forward pass of step `alpha` around `roll`; `Err` where the candidate is undefined.
    fn forward(
        &self,
        roll: &Rollout<N, M>,
        bw: &Backward<N, M>,
        alpha: f64,
    ) -> Result<Rollout<N, M>> {
        let mut states = Vec::with_capacity(self.intervals + 1);
        let mut controls = Vec::with_capacity(self.intervals);
        states.push(roll.states[0]);
        let mut cost = 0.0;
        for k in 0..self.intervals {
            let dx = states[k] - roll.states[k];
            let mu = roll.controls[k] + bw.kff[k] * alpha + bw.gains[k] * dx;
            self.check_controls_one(k, &mu)?;
            let (next, l) = self.interval(k, &states[k], &mu)?;
            cost += l;
            controls.push(mu);
            states.push(next);
        }
        cost += self.terminal_terms(&states[self.intervals]).0;
        if !cost.is_finite() {
            return Err(Error::NonFinite {
                what: "cost".into(),
                index: 0,
                time: self.t0 + self.settings.horizon,
            });
        }
        Ok(Rollout {
            states,
            controls,
            cost,
        })
    }

    fn gradient_norm(&self, locals: &[Local<N, M>], x_end: &SVector<f64, N>) -> f64 {
        let g = adjoint_gradient(locals, self.terminal_terms(x_end).1);
        (g.iter().map(|v| v.norm_squared()).sum::<f64>() / self.settings.mesh_dt).sqrt()
    }

    /// Minimises `J` from `x0`, starting at `initial` (K controls, e.g.
    /// [`OptimalControl::policy_controls`] of a stabilising policy).
    ///
    /// # Errors
    /// As [`OptimalControl::rollout`] for the initial guess (it must keep the funnel: the cost
    /// is undefined outside it); [`Error::NonFinite`] for a non-finite sensitivity.
    pub fn solve(
        &self,
        x0: &SVector<f64, N>,
        initial: &[SVector<f64, M>],
    ) -> Result<OptimalSolution<N, M>> {
        let mut roll = self.rollout(x0, initial)?;
        let mut history = vec![roll.cost];
        let mut locals = self.locals(&roll)?;
        let initial_gradient_norm = self.gradient_norm(&locals, &roll.states[self.intervals]);
        let mut lambda = 0.0_f64;
        let mut factor = 1.0_f64;
        let mut iterations = 0;
        let mut last_gains = vec![SMatrix::<f64, M, N>::zeros(); self.intervals];
        let mut expected = f64::INFINITY;
        let termination = loop {
            // Backward pass, regularised until every Q_uu is positive definite.
            let bw = loop {
                if let Some(bw) = self.backward(&locals, &roll.states[self.intervals], lambda) {
                    break Some(bw);
                }
                factor = (factor * LAMBDA_FACTOR).max(LAMBDA_FACTOR);
                lambda = (lambda * factor).max(LAMBDA_MIN);
                if lambda > LAMBDA_MAX {
                    break None;
                }
            };
            let Some(bw) = bw else {
                break Termination::LineSearchFailed;
            };
            last_gains.clone_from(&bw.gains);
            expected = -(bw.d1 + 0.5 * bw.d2);
            if expected < self.settings.tolerance * roll.cost.abs().max(f64::MIN_POSITIVE) {
                break Termination::Converged;
            }
            if iterations >= self.settings.max_iterations {
                break Termination::MaxIterations;
            }
            // Line search: the first alpha whose decrease is at least ARMIJO of the prediction.
            let mut accepted = None;
            for i in 0..LINE_SEARCH_STEPS {
                let alpha = 0.5_f64.powi(i);
                let predicted = -(alpha * bw.d1 + 0.5 * alpha * alpha * bw.d2);
                match self.forward(&roll, &bw, alpha) {
                    Ok(cand)
                        if cand.cost < roll.cost && roll.cost - cand.cost >= ARMIJO * predicted =>
                    {
                        accepted = Some(cand);
                        break;
                    }
                    // A rejected candidate: a higher cost, or undefined (left the funnel).
                    Ok(_) | Err(Error::CostUndefined { .. } | Error::NonFinite { .. }) => {}
                    Err(other) => return Err(other),
                }
            }
            match accepted {
                Some(cand) => {
                    roll = cand;
                    history.push(roll.cost);
                    iterations += 1;
                    locals = self.locals(&roll)?;
                    factor = (factor / LAMBDA_FACTOR).min(1.0 / LAMBDA_FACTOR);
                    lambda = if lambda * factor > LAMBDA_MIN {
                        lambda * factor
                    } else {
                        0.0
                    };
                }
                None => {
                    factor = (factor * LAMBDA_FACTOR).max(LAMBDA_FACTOR);
                    lambda = (lambda * factor).max(LAMBDA_MIN).max(lambda * 10.0);
                    if lambda > LAMBDA_MAX {
                        break Termination::LineSearchFailed;
                    }
                }
            }
        };
        let gradient_norm = self.gradient_norm(&locals, &roll.states[self.intervals]);
        Ok(OptimalSolution {
            cost: roll.cost,
            times: self.times(),
            controls: roll.controls,
            states: roll.states,
            gains: last_gains,
            iterations,
            cost_history: history,
            termination,
            expected_decrease: expected,
            gradient_norm,
            initial_gradient_norm,
            regularisation: lambda,
        })
    }
}

/// `∂J/∂mu_k` from the local models: `λ_K` = the end cost's gradient (0 without one), `g_k =
/// l_u + Bᵀ λ_{k+1}`, `λ_k = l_x + Aᵀ λ_{k+1}`.
fn adjoint_gradient<const N: usize, const M: usize>(
    locals: &[Local<N, M>],
    end: SVector<f64, N>,
) -> Vec<SVector<f64, M>> {
    let mut lam = end;
    let mut g = vec![SVector::<f64, M>::zeros(); locals.len()];
    for (k, l) in locals.iter().enumerate().rev() {
        g[k] = l.lu + l.b.transpose() * lam;
        lam = l.lx + l.a.transpose() * lam;
    }
    g
}

fn symmetrise<const K: usize>(m: &SMatrix<f64, K, K>) -> SMatrix<f64, K, K> {
    (m + m.transpose()) * 0.5
}

/// Gradient and Hessian of the state part of a running cost in `e` at time `t`: `(2 Q e, 2 Q)`
/// for a quadratic cost; for the barrier penalty `Σ −k_i ln(1 − e_i² / b_i²)`, `b_i = alpha_i
/// rho_i(t)`, the gradient `2 k_i e_i / (b_i² − e_i²)` and the diagonal Hessian `2 k_i (b_i² +
/// e_i²) / (b_i² − e_i²)²` (the reference term does not depend on `e`).
///
/// # Errors
/// [`Error::CostUndefined`] when `e` is on or outside the funnel.
pub fn state_derivatives<const N: usize, const M: usize>(
    cost: &RunningCost<N, M>,
    e: &SVector<f64, N>,
    t: f64,
) -> Result<(SVector<f64, N>, SMatrix<f64, N, N>)> {
    match cost.state() {
        StateCost::Quadratic(q) => Ok((q * e * 2.0, q * 2.0)),
        StateCost::Prescribed(p) => {
            let funnel = p.error_funnel();
            let mut grad = SVector::<f64, N>::zeros();
            let mut hess = SMatrix::<f64, N, N>::zeros();
            for i in 0..N {
                let b = funnel.bound(i, t);
                let (b2, e2) = (b * b, e[i] * e[i]);
                let gap = b2 - e2;
                if !(gap > 0.0 && e[i].is_finite()) {
                    return Err(Error::CostUndefined {
                        index: i + 1,
                        time: t,
                        value: e[i],
                        bound: b,
                    });
                }
                let k = p.k()[i];
                grad[i] = 2.0 * k * e[i] / gap;
                hess[(i, i)] = 2.0 * k * (b2 + e2) / (gap * gap);
            }
            Ok((grad, hess))
        }
    }
}

/// A ControlLaw that replays an open-loop solution on `[0, T_opt)` and then hands over to a
/// tail policy (SPEC §15: the optimum over `[0, T_opt]` plus the fixed policy's cost to the
/// horizon).
///
/// On `[t_k, t_{k+1})` the input is `mu_k + nu(t)`: the interval is latched at the start of
/// each integration step ([`ControlLaw::before_step`]), so that all four RK4 stages of a step
/// that starts in interval `k` use `mu_k` (exactly the solver's discretisation when the
/// simulator's step divides `dt_mesh`), and the end-point sample of a step uses the interval
/// of its start. From the first step that starts at or after `T_opt`, the tail policy's input
/// (its parameters are the simulator's, i.e. the tail's initial parameters).
#[derive(Debug, Clone)]
pub struct OptimalReplay<S, R, C, const N: usize, const M: usize, const D: usize> {
    problem: TrackingProblem<S, R, N, M, D>,
    controls: Vec<SVector<f64, M>>,
    mesh_dt: f64,
    tail: C,
    interval: usize,
}

impl<S, R, C, const N: usize, const M: usize, const D: usize> OptimalReplay<S, R, C, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
    C: ControlLaw<N, M>,
{
    /// The replay of `controls` (on the mesh `mesh_dt`, from `t = 0`), then `tail`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a non-positive `mesh_dt`; [`Error::NonFinite`] for a
    /// non-finite control.
    pub fn new(
        problem: TrackingProblem<S, R, N, M, D>,
        controls: Vec<SVector<f64, M>>,
        mesh_dt: f64,
        tail: C,
    ) -> Result<Self> {
        if !(mesh_dt.is_finite() && mesh_dt > 0.0) {
            return Err(invalid(
                "optimal.mesh_dt",
                mesh_dt,
                "must be finite and > 0 (s)",
            ));
        }
        for (k, mu) in controls.iter().enumerate() {
            if let Some(i0) = mu.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    what: "control".into(),
                    index: i0 + 1,
                    time: k as f64 * mesh_dt,
                });
            }
        }
        Ok(Self {
            problem,
            controls,
            mesh_dt,
            tail,
            interval: 0,
        })
    }

    /// The end of the open-loop part, `K dt_mesh` (s).
    #[must_use]
    pub fn switch_time(&self) -> f64 {
        self.controls.len() as f64 * self.mesh_dt
    }
}

impl<S, R, C, const N: usize, const M: usize, const D: usize> ControlLaw<N, M>
    for OptimalReplay<S, R, C, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
    C: ControlLaw<N, M>,
{
    fn parameter_count(&self) -> usize {
        self.tail.parameter_count()
    }
    fn initial_parameters(&self) -> DVector<f64> {
        self.tail.initial_parameters()
    }
    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.problem.reference().x_r(t)
    }
    fn control(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<Control<M>> {
        match self.controls.get(self.interval) {
            Some(mu) => {
                let x_r = self.problem.reference().x_r(t);
                let nu = self.problem.feedforward(t, &x_r)?;
                Ok(Control {
                    u: mu + nu,
                    mu: *mu,
                    nu,
                })
            }
            None => self.tail.control(t, x, w),
        }
    }
    fn before_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<()> {
        // The interval containing the step's start; a start within 1e-9 of a mesh point
        // belongs to the interval that begins there.
        let k = ((t / self.mesh_dt) + 1e-9).floor().max(0.0);
        self.interval = if k.is_finite() {
            k as usize
        } else {
            usize::MAX
        };
        if self.interval >= self.controls.len() {
            self.tail.before_step(t, x, w)?;
        }
        Ok(())
    }
    fn evaluation_epoch(&self) -> Option<u64> {
        if self.interval < self.controls.len() {
            Some(self.interval as u64)
        } else {
            self.tail
                .evaluation_epoch()
                .map(|e| e.wrapping_add(self.controls.len() as u64))
        }
    }
    fn cost(&self) -> &RunningCost<N, M> {
        self.problem.cost()
    }
}
