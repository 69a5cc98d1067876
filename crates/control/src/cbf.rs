//! A control-barrier-function safety filter on the error funnel ([`CbfFiltered`]): a fixed
//! nominal policy (for the suites the LQR-PP policy of `baseline-lqr-pp`) made to keep
//! `|e_i| < alpha_i rho_i(t)` by the smallest change of its input.
//!
//! # The barrier and its relative degree
//!
//! For a plant in second-order form (`N = 2M`: positions `x_1..x_M`, then their velocities,
//! `ẋ_i = x_{i+M}` for `i ≤ M`, as the paper's robot) each error has the barrier
//!
//! ```text
//! h_i(t, e) = b_i(t)² − e_i²,   b_i = alpha_i rho_i(t),
//! ḣ_i = 2 b_i ḃ_i − 2 e_i ė_i,
//! ```
//!
//! A velocity error (`i > M`) has relative degree one: `ė_i = f_i(x) + g_i(x) u − y_i(x_r)`
//! holds `u`, and the condition is the first-order CBF `ḣ_i + γ_v h_i ≥ 0`. A position error
//! (`i ≤ M`) has relative degree two (`ė_i = e_{i+M}`): the high-order CBF (Xiao & Belta 2019)
//! with `ψ_1 = ḣ_i + γ_1 h_i`, `ψ_1̇ + γ_2 ψ_1 ≥ 0`, i.e.
//!
//! ```text
//! ḧ_i + (γ_1 + γ_2) ḣ_i + γ_1 γ_2 h_i ≥ 0,
//! ḧ_i = 2 ḃ_i² + 2 b_i b̈_i − 2 ė_i² − 2 e_i (f_{i+M}(x) + g_{i+M}(x) u − y_{i+M}(x_r)),
//! ```
//!
//! (an exponential CBF with the poles `−γ_1, −γ_2`). Each condition is affine in `u`:
//! `a_iᵀ u ≤ c_i`. `ρ̈` is the central difference of the PPF's exact `ρ̇` (step 1e-5 s).
//!
//! # The QP
//!
//! `u* = argmin (u − u_nom)ᵀ R (u − u_nom)` subject to every `a_iᵀ u ≤ c_i`, with `R` the cost's
//! input weight (the smallest change in the cost's own metric), on Clarabel (interior point).
//! When `u_nom` satisfies every condition it is the solution and no QP is solved. A condition
//! with `a_i = 0` (at `e_i = 0`) that fails cannot be helped by the input and is dropped
//! (counted). When the QP is infeasible (conditions of one joint's position and velocity
//! conflict), the relaxed QP with a slack per condition, `min (u − u_nom)ᵀ R (u − u_nom) +
//! w Σ s_i²`, `a_iᵀ u − s_i ≤ c_i`, `s ≥ 0`, is solved and applied (counted); if Clarabel fails
//! on both, the nominal input is applied (counted). The model's `f`, `g` are the controller's
//! (never the true plant's).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use dynamics::{ControlAffine, Reference};
use nalgebra::{DVector, SMatrix, SVector};
use ppf::Ppf;
use serde::{Deserialize, Serialize};

use crate::adaptive::AdaptiveModel;
use crate::controller::{Control, ControlLaw};
use crate::cost::RunningCost;
use crate::error::{invalid, Error, Result};
use crate::problem::TrackingProblem;

/// Settings of [`CbfFiltered`], checked by [`CbfSettings::validate`] (errors name
/// `cbf.<field>`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CbfSettings {
    /// `γ_1` of the position errors' high-order CBF (1/s).
    pub gamma1: f64,
    /// `γ_2` of the position errors' high-order CBF (1/s).
    pub gamma2: f64,
    /// `γ_v` of the velocity errors' first-order CBF (1/s).
    pub gamma_velocity: f64,
    /// Weight `w` of the squared slacks of the relaxed QP (relative to `R`).
    pub slack_weight: f64,
}

impl Default for CbfSettings {
    /// `γ_1 = γ_2 = 5/s`, `γ_v = 10/s` (poles well above the funnel's decay `l = 0.1/s` and
    /// below the RK4 step's `1/dt`), slack weight 1e6. With them the filter keeps the funnel
    /// that the feedforward alone leaves on the paper's robot (the crate's tests).
    fn default() -> Self {
        Self {
            gamma1: 5.0,
            gamma2: 5.0,
            gamma_velocity: 10.0,
            slack_weight: 1e6,
        }
    }
}

impl CbfSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] (`cbf.gamma1`, `cbf.gamma2`, `cbf.gamma_velocity`,
    /// `cbf.slack_weight`) for a value that is not finite and > 0.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("cbf.gamma1", self.gamma1),
            ("cbf.gamma2", self.gamma2),
            ("cbf.gamma_velocity", self.gamma_velocity),
            ("cbf.slack_weight", self.slack_weight),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, v, "must be finite and > 0"));
            }
        }
        Ok(())
    }
}

/// The filter's statistics (`metrics.json` key `cbf`), taken at the start of every integration
/// step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CbfSummary {
    /// Steps sampled.
    pub steps: u64,
    /// Steps where the filter changed the nominal input (`|u − u_nom| > 1e-9 (1 + |u_nom|)`).
    pub interventions: u64,
    /// `interventions / steps`.
    pub intervention_fraction: f64,
    /// Largest `|u − u_nom|` (N m).
    pub max_correction: f64,
    /// Mean `|u − u_nom|` over the steps that intervened (N m).
    pub mean_correction: f64,
    /// QPs solved (at every evaluation, RK4 stages included).
    pub qp_solves: u64,
    /// Of them infeasible: the relaxed QP was applied.
    pub infeasible: u64,
    /// Clarabel failed on both QPs: the nominal input was applied.
    pub applied_nominal: u64,
    /// Conditions dropped because the input cannot act on them (`a_i = 0`, failing).
    pub uncontrollable_conditions: u64,
    /// Smallest HOCBF margin seen at a step start: `min_i` of `ψ_1 = ḣ_i + γ_1 h_i` (position
    /// errors) and `h_i` (all), relative to `b_i²` (`< 0`: a condition's set was left).
    pub min_margin: f64,
}

/// One affine condition `aᵀ u ≤ c`.
#[derive(Debug, Clone, Copy)]
struct Condition<const M: usize> {
    a: SVector<f64, M>,
    c: f64,
}

/// What one filter evaluation gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filtered<const M: usize> {
    /// The applied input.
    pub u: SVector<f64, M>,
    /// The nominal input.
    pub u_nominal: SVector<f64, M>,
    /// A QP was solved (`u_nom` violated a condition).
    pub solved_qp: bool,
    /// The hard QP was infeasible and the relaxed one was applied.
    pub relaxed: bool,
    /// Clarabel failed on both: `u = u_nom`.
    pub nominal_applied: bool,
    /// Failing conditions the input cannot act on.
    pub uncontrollable: u32,
}

/// A nominal policy behind the CBF-QP safety filter of the error funnel (module docs). The
/// filter's model, reference and funnel are `problem`'s.
#[derive(Debug, Clone)]
pub struct CbfFiltered<C, S, R, const N: usize, const M: usize, const D: usize> {
    nominal: C,
    problem: TrackingProblem<S, R, N, M, D>,
    settings: CbfSettings,
    summary: CbfSummary,
    correction_sum: f64,
    pending: bool,
}

/// Step of the central difference of `ρ̇` (s).
const RHO_DDOT_STEP: f64 = 1e-5;

/// Clarabel settings: silent, its default tolerances (1e-8).
fn qp_settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    }
}

/// Solves `min ½ zᵀ P z + qᵀ z` s.t. `A z ≤ b` (rows) on Clarabel; `None` unless solved.
fn clarabel_qp(p: &[Vec<f64>], q: &[f64], a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    let pm = CscMatrix::from(p.iter());
    let am = CscMatrix::from(a.iter());
    let cones = [SupportedConeT::NonnegativeConeT(b.len())];
    let mut solver = DefaultSolver::new(&pm, q, &am, b, &cones, qp_settings()).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = solver.solution.x.clone();
            x.iter().all(|v| v.is_finite()).then_some(x)
        }
        _ => None,
    }
}

/// `argmin (u − u0)ᵀ R (u − u0)` s.t. `a_iᵀ u ≤ c_i` (the filter's QP, `conditions` = `(a_i,
/// c_i)`) on Clarabel: `(u, relaxed)`, `relaxed` when the hard problem was infeasible and the
/// slack-relaxed one (module docs, weight `slack_weight`) was solved instead; `None` when
/// Clarabel fails on both.
#[must_use]
pub fn min_correction<const M: usize>(
    r: &SMatrix<f64, M, M>,
    u0: &SVector<f64, M>,
    conditions: &[(SVector<f64, M>, f64)],
    slack_weight: f64,
) -> Option<(SVector<f64, M>, bool)> {
    let conditions: Vec<Condition<M>> = conditions
        .iter()
        .map(|(a, c)| Condition { a: *a, c: *c })
        .collect();
    project(r, u0, &conditions, slack_weight)
}

fn project<const M: usize>(
    r: &SMatrix<f64, M, M>,
    u0: &SVector<f64, M>,
    conditions: &[Condition<M>],
    slack_weight: f64,
) -> Option<(SVector<f64, M>, bool)> {
    // ½ zᵀ (2R) z − (2 R u0)ᵀ z.
    let p: Vec<Vec<f64>> = (0..M)
        .map(|i| (0..M).map(|j| 2.0 * r[(i, j)]).collect())
        .collect();
    let ru0 = r * u0 * 2.0;
    let q: Vec<f64> = (0..M).map(|i| -ru0[i]).collect();
    let a: Vec<Vec<f64>> = conditions
        .iter()
        .map(|c| c.a.iter().copied().collect())
        .collect();
    let b: Vec<f64> = conditions.iter().map(|c| c.c).collect();
    if let Some(z) = clarabel_qp(&p, &q, &a, &b) {
        return Some((SVector::from_column_slice(&z), false));
    }
    // Relaxed: z = [u; s], a_iᵀ u − s_i ≤ c_i, −s_i ≤ 0.
    let k = conditions.len();
    let scale = r.diagonal().max();
    let pr: Vec<Vec<f64>> = (0..M + k)
        .map(|i| {
            (0..M + k)
                .map(|j| match (i < M, j < M) {
                    (true, true) => 2.0 * r[(i, j)],
                    (false, false) if i == j => 2.0 * slack_weight * scale,
                    _ => 0.0,
                })
                .collect()
        })
        .collect();
    let mut qr = q.clone();
    qr.extend(std::iter::repeat_n(0.0, k));
    let mut ar = Vec::with_capacity(2 * k);
    let mut br = Vec::with_capacity(2 * k);
    for (i, c) in conditions.iter().enumerate() {
        let mut row: Vec<f64> = c.a.iter().copied().collect();
        row.extend((0..k).map(|j| if j == i { -1.0 } else { 0.0 }));
        ar.push(row);
        br.push(c.c);
    }
    for i in 0..k {
        let mut row = vec![0.0; M + k];
        row[M + i] = -1.0;
        ar.push(row);
        br.push(0.0);
    }
    clarabel_qp(&pr, &qr, &ar, &br).map(|z| (SVector::from_column_slice(&z[..M]), true))
}

impl<C, S, R, const N: usize, const M: usize, const D: usize> CbfFiltered<C, S, R, N, M, D>
where
    C: ControlLaw<N, M>,
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    /// `nominal` behind the filter of `problem`'s error funnel.
    ///
    /// # Errors
    /// As [`CbfSettings::validate`]; [`Error::DimensionMismatch`] unless `N = 2M` (positions,
    /// then velocities); [`Error::InvalidSetting`] (`controller.cost`) when the cost has no
    /// error funnel.
    pub fn new(
        nominal: C,
        problem: TrackingProblem<S, R, N, M, D>,
        settings: CbfSettings,
    ) -> Result<Self> {
        settings.validate()?;
        if N != 2 * M {
            return Err(Error::DimensionMismatch {
                what: "CBF filter state (positions then velocities: N = 2M)".into(),
                field: None,
                expected: 2 * M,
                got: N,
            });
        }
        if problem.cost().error_funnel().is_none() {
            return Err(invalid(
                "controller.cost",
                f64::NAN,
                "the CBF filter needs the error funnel of a prescribed-performance cost",
            ));
        }
        Ok(Self {
            nominal,
            problem,
            settings,
            summary: CbfSummary {
                min_margin: f64::INFINITY,
                ..CbfSummary::default()
            },
            correction_sum: 0.0,
            pending: false,
        })
    }

    /// The nominal policy.
    pub fn nominal(&self) -> &C {
        &self.nominal
    }

    /// The nominal policy, mutably (its [`ControlLaw::control`] takes `&mut self`).
    pub fn nominal_mut(&mut self) -> &mut C {
        &mut self.nominal
    }

    /// The tracking problem of the filter (model, reference, funnel).
    pub fn problem(&self) -> &TrackingProblem<S, R, N, M, D> {
        &self.problem
    }

    /// The statistics so far.
    #[must_use]
    pub fn summary(&self) -> CbfSummary {
        let mut s = self.summary.clone();
        s.intervention_fraction = if s.steps > 0 {
            s.interventions as f64 / s.steps as f64
        } else {
            0.0
        };
        s.mean_correction = if s.interventions > 0 {
            self.correction_sum / s.interventions as f64
        } else {
            0.0
        };
        if !s.min_margin.is_finite() {
            s.min_margin = 0.0;
        }
        s
    }

    /// The barrier values at `(t, x)`: per error `(h_i, ψ_1)` (`ψ_1 = ḣ_i + γ_1 h_i` for a
    /// position error, `h_i` for a velocity error), both divided by `b_i²`.
    #[must_use]
    pub fn margins(&self, t: f64, x: &SVector<f64, N>) -> SVector<f64, N> {
        let Some(funnel) = self.problem.cost().error_funnel() else {
            return SVector::zeros();
        };
        let x_r = self.problem.reference().x_r(t);
        let e = x - x_r;
        SVector::from_fn(|i, _| {
            let b = funnel.bound(i, t);
            let bd = funnel.alpha()[i] * funnel.ppf(i).derivative(t);
            let h = b * b - e[i] * e[i];
            let m = if i < M {
                let hd = 2.0 * b * bd - 2.0 * e[i] * e[i + M];
                (hd + self.settings.gamma1 * h).min(h)
            } else {
                h
            };
            m / (b * b)
        })
    }

    /// The conditions `(a_i, c_i)` of `a_iᵀ u ≤ c_i` at `(t, x)` on the model, one per error
    /// (module docs).
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite condition (the model at `x`).
    pub fn conditions(&self, t: f64, x: &SVector<f64, N>) -> Result<Vec<(SVector<f64, M>, f64)>> {
        Ok(self
            .condition_array(t, x)?
            .iter()
            .map(|k| (k.a, k.c))
            .collect())
    }

    /// [`CbfFiltered::conditions`] in a fixed-size array (the step's path allocates nothing).
    fn condition_array(&self, t: f64, x: &SVector<f64, N>) -> Result<[Condition<M>; N]> {
        let funnel = self
            .problem
            .cost()
            .error_funnel()
            .ok_or_else(|| invalid("controller.cost", f64::NAN, "no error funnel"))?;
        let plant = self.problem.plant();
        let reference = self.problem.reference();
        let x_r = reference.x_r(t);
        let y = reference.rate(t, &x_r);
        let e = x - x_r;
        let f = plant.f(x);
        let g = plant.g(x);
        let (g1, g2, gv) = (
            self.settings.gamma1,
            self.settings.gamma2,
            self.settings.gamma_velocity,
        );
        let mut out = [Condition {
            a: SVector::zeros(),
            c: 0.0,
        }; N];
        for i in 0..N {
            let alpha = funnel.alpha()[i];
            let ppf = funnel.ppf(i);
            let b = funnel.bound(i, t);
            let bd = alpha * ppf.derivative(t);
            let h = b * b - e[i] * e[i];
            let (a, c) = if i < M {
                // Position error: ė_i = e_{i+M}, ë_i = f_{i+M} + g_{i+M} u − y_{i+M}.
                let bdd = alpha
                    * (ppf.derivative(t + RHO_DDOT_STEP) - ppf.derivative(t - RHO_DDOT_STEP))
                    / (2.0 * RHO_DDOT_STEP);
                let ed = e[i + M];
                let hd = 2.0 * b * bd - 2.0 * e[i] * ed;
                // ḧ = c0 − 2 e_i g_{i+M} u.
                let c0 = 2.0 * bd * bd + 2.0 * b * bdd
                    - 2.0 * ed * ed
                    - 2.0 * e[i] * (f[i + M] - y[i + M]);
                let a: SVector<f64, M> = g.row(i + M).transpose() * (2.0 * e[i]);
                (a, c0 + (g1 + g2) * hd + g1 * g2 * h)
            } else {
                // Velocity error: ḣ = 2 b ḃ − 2 e_i (f_i + g_i u − y_i).
                let a: SVector<f64, M> = g.row(i).transpose() * (2.0 * e[i]);
                (a, 2.0 * b * bd - 2.0 * e[i] * (f[i] - y[i]) + gv * h)
            };
            if !(c.is_finite() && a.iter().all(|v| v.is_finite())) {
                return Err(Error::NonFinite {
                    what: "CBF condition".into(),
                    index: i + 1,
                    time: t,
                });
            }
            out[i] = Condition { a, c };
        }
        Ok(out)
    }

    /// The filter at `(t, x)` for the nominal input `u_nom`.
    ///
    /// # Errors
    /// As [`CbfFiltered::conditions`].
    pub fn filter(
        &self,
        t: f64,
        x: &SVector<f64, N>,
        u_nom: &SVector<f64, M>,
    ) -> Result<Filtered<M>> {
        // The conditions the input acts on, in the first `kept` entries (no allocation
        // unless a QP is solved).
        let mut conditions = self.condition_array(t, x)?;
        let mut kept = 0;
        let mut uncontrollable = 0u32;
        for i in 0..N {
            let Condition { a, c } = conditions[i];
            if a.norm() <= 1e-12 * (1.0 + c.abs()) {
                if c < 0.0 {
                    uncontrollable += 1;
                }
                continue;
            }
            conditions[kept] = Condition { a, c };
            kept += 1;
        }
        let conditions = &conditions[..kept];
        let violated = conditions.iter().any(|k| k.a.dot(u_nom) > k.c);
        if !violated {
            return Ok(Filtered {
                u: *u_nom,
                u_nominal: *u_nom,
                solved_qp: false,
                relaxed: false,
                nominal_applied: false,
                uncontrollable,
            });
        }
        let r = self.problem.cost().r();
        Ok(
            match project(r, u_nom, conditions, self.settings.slack_weight) {
                Some((u, relaxed)) => Filtered {
                    u,
                    u_nominal: *u_nom,
                    solved_qp: true,
                    relaxed,
                    nominal_applied: false,
                    uncontrollable,
                },
                None => Filtered {
                    u: *u_nom,
                    u_nominal: *u_nom,
                    solved_qp: true,
                    relaxed: false,
                    nominal_applied: true,
                    uncontrollable,
                },
            },
        )
    }
}

impl<C, S, R, const N: usize, const M: usize, const D: usize> ControlLaw<N, M>
    for CbfFiltered<C, S, R, N, M, D>
where
    C: ControlLaw<N, M>,
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    fn parameter_count(&self) -> usize {
        self.nominal.parameter_count()
    }
    fn initial_parameters(&self) -> DVector<f64> {
        self.nominal.initial_parameters()
    }
    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.problem.reference().x_r(t)
    }
    fn control(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<Control<M>> {
        let nominal = self.nominal.control(t, x, w)?;
        let out = self.filter(t, x, &nominal.u)?;
        if out.solved_qp {
            self.summary.qp_solves += 1;
            self.summary.infeasible += u64::from(out.relaxed);
            self.summary.applied_nominal += u64::from(out.nominal_applied);
        }
        if self.pending {
            self.pending = false;
            let s = &mut self.summary;
            s.steps += 1;
            s.uncontrollable_conditions += u64::from(out.uncontrollable);
            let d = (out.u - out.u_nominal).norm();
            if d > 1e-9 * (1.0 + out.u_nominal.norm()) {
                s.interventions += 1;
                self.correction_sum += d;
                s.max_correction = s.max_correction.max(d);
            }
            let m = self.margins(t, x).min();
            self.summary.min_margin = self.summary.min_margin.min(m);
        }
        crate::baselines::finite_control(
            Control {
                u: out.u,
                mu: out.u - nominal.nu,
                nu: nominal.nu,
            },
            t,
        )
    }
    fn before_step(&mut self, t: f64, x: &SVector<f64, N>, w: &DVector<f64>) -> Result<()> {
        self.pending = true;
        self.nominal.before_step(t, x, w)
    }
    /// Never reuse a step's end point as the next step's first stage: the step-start sample
    /// of the statistics is taken there.
    fn evaluation_epoch(&self) -> Option<u64> {
        None
    }
    fn cost(&self) -> &RunningCost<N, M> {
        self.problem.cost()
    }
}

impl<C, S, R, const N: usize, const M: usize, const D: usize> AdaptiveModel<S>
    for CbfFiltered<C, S, R, N, M, D>
where
    C: AdaptiveModel<S>,
    S: ControlAffine<N, M> + Clone,
    R: Reference<N>,
{
    fn model(&self) -> &S {
        self.problem.plant()
    }
    /// The filter and the nominal policy both take `model`.
    fn set_model(&mut self, model: S, w: &DVector<f64>) -> Result<()> {
        self.nominal.set_model(model.clone(), w)?;
        self.problem.set_plant(model);
        Ok(())
    }
}
