//! Off-policy policy iteration on extrapolated points: policy evaluation by least squares of
//! the Bellman equation at points chosen by the caller (not along the trajectory), then
//! improvement (Kleinman 1968; Jiang and Jiang 2012; Bellman-error extrapolation of
//! Kamalapurkar, Walters and Dixon 2016).
//!
//! # Evaluation
//!
//! For a policy given by weights `W_π`, `mu_π(eta) = −½ R⁻¹ G(eta)ᵀ ∇Phi(eta)ᵀ W_π`, its value
//! `V_π = Wᵀ Phi` satisfies, at every point `(eta_k, t_k)`, the Bellman (Lyapunov) equation
//!
//! ```text
//! Θ_k + Wᵀ Y_k = 0,   Y_k = ∇Phi(eta_k) (F_k + G_k mu_π(eta_k)),   Θ_k = r(eta_k, mu_π(eta_k), t_k)
//! ```
//!
//! which is linear in `W`. [`evaluate_policy`] solves it in the least-squares sense over the
//! points, with an optional ridge towards `W_π` for the directions the points do not
//! determine:
//!
//! ```text
//! (Σ Y_k Y_kᵀ + λ s I) W = −Σ Y_k Θ_k + λ s W_π,     s = tr(Σ Y_k Y_kᵀ) / N
//! ```
//!
//! (`λ` is relative, dimensionless). Unlike the paper's gradient law, the result does not
//! depend on gains or on how long the trajectory excited a direction: only on the points. On
//! a linear-quadratic problem with a quadratic basis and a stabilising `W_π` it is the
//! solution of the closed loop's Lyapunov equation, exactly (tests).
//!
//! # Improvement
//!
//! The evaluated `W` defines the next policy `mu = −½ R⁻¹ Gᵀ ∇Phiᵀ W`. [`policy_iteration`]
//! alternates both; on a linear-quadratic problem from a stabilising start this is
//! Kleinman's iteration and converges (quadratically) to the stabilising CARE solution.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use crate::error::{Error, Field, Result};
use crate::{Basis, Problem};

/// A point at which the Bellman equation is imposed: `eta` and its time (s; the running
/// cost's and the drift's time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvaluationPoint<const D: usize> {
    /// The point.
    pub eta: SVector<f64, D>,
    /// Its time (s).
    pub t: f64,
}

/// The result of one [`evaluate_policy`].
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyEvaluation {
    /// The value weights `W` of the evaluated policy.
    pub weights: DVector<f64>,
    /// RMS over the points of `Θ_k + Wᵀ Y_k` at the solution (0 when the policy's value is in
    /// the span of the basis).
    pub residual_rms: f64,
    /// RMS over the points of `Θ_k` (the scale of the residual).
    pub cost_rms: f64,
    /// Numerical rank of `Σ Y_k Y_kᵀ` (tolerance `N · eps · λ_max`).
    pub rank: usize,
}

/// The Bellman rows `(Y_k, Θ_k)` of the policy `w_pi` at `points` into `ys` (N × K) and
/// `thetas` (K).
fn bellman_rows<B, P, const D: usize, const M: usize>(
    basis: &B,
    problem: &P,
    r_inv: &SMatrix<f64, M, M>,
    points: &[EvaluationPoint<D>],
    w_pi: &DVector<f64>,
) -> Result<(DMatrix<f64>, DVector<f64>)>
where
    B: Basis<D>,
    P: Problem<D, M>,
{
    let n = basis.len();
    let mut jac = DMatrix::zeros(n, D);
    let mut ys = DMatrix::zeros(n, points.len());
    let mut thetas = DVector::zeros(points.len());
    let mut y = DVector::zeros(n);
    for (k, p) in points.iter().enumerate() {
        if !p.t.is_finite() || p.eta.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: format!("evaluation point {}", k + 1),
                time: p.t,
            });
        }
        basis.prepare(&p.eta, &mut jac);
        let grad = basis.prepared_tr_mul(&jac, w_pi);
        let g = problem.input_matrix(&p.eta, p.t);
        let mu = -0.5 * (r_inv * (g.transpose() * grad));
        let etadot = problem.drift(&p.eta, p.t) + g * mu;
        basis.prepared_mul(&jac, &etadot, &mut y);
        let theta = problem
            .running_cost(&p.eta, &mu, p.t)
            .map_err(Error::from)?;
        if !theta.is_finite() || y.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: format!("Bellman row of evaluation point {}", k + 1),
                time: p.t,
            });
        }
        ys.set_column(k, &y);
        thetas[k] = theta;
    }
    Ok((ys, thetas))
}

/// Evaluates the policy of `w_pi` by least squares of its Bellman equation at `points`
/// (module docs), with the relative ridge `ridge >= 0` towards `w_pi`.
///
/// # Errors
/// [`Error::DimensionMismatch`] if `w_pi` is not of length N; [`Error::InvalidSetting`] for a
/// negative or non-finite `ridge`, fewer points than features without a ridge, or an `R` that
/// is not symmetric positive definite; [`Error::CostUndefined`] when a point lies outside a
/// barrier; [`Error::NonFinite`] for a non-finite point or row; [`Error::Decomposition`] when
/// the normal equations are singular (the points do not determine `W`; give a ridge).
pub fn evaluate_policy<B, P, const D: usize, const M: usize>(
    basis: &B,
    problem: &P,
    r: &SMatrix<f64, M, M>,
    points: &[EvaluationPoint<D>],
    w_pi: &DVector<f64>,
    ridge: f64,
) -> Result<PolicyEvaluation>
where
    B: Basis<D>,
    P: Problem<D, M>,
{
    let n = basis.len();
    if w_pi.len() != n {
        return Err(Error::DimensionMismatch {
            what: "policy weights W_pi".into(),
            expected: n,
            got: w_pi.len(),
        });
    }
    if !ridge.is_finite() || ridge < 0.0 {
        return Err(Error::InvalidSetting {
            name: "ridge".into(),
            field: Some(Field::key("ridge")),
            value: ridge,
            reason: "must be finite and >= 0".into(),
        });
    }
    if points.is_empty() || (ridge == 0.0 && points.len() < n) {
        return Err(Error::InvalidSetting {
            name: "evaluation points".into(),
            field: None,
            value: points.len() as f64,
            reason: format!("at least N = {n} points are needed without a ridge"),
        });
    }
    let rd = DMatrix::from_fn(M, M, |i, j| r[(i, j)]);
    let r_inv_d = crate::care::spd_inverse("R", &rd)?;
    let r_inv = SMatrix::<f64, M, M>::from_fn(|i, j| r_inv_d[(i, j)]);
    let (ys, thetas) = bellman_rows(basis, problem, &r_inv, points, w_pi)?;
    let gram = &ys * ys.transpose();
    let eig = gram.clone().symmetric_eigenvalues();
    let lmax = eig.iter().copied().fold(0.0_f64, f64::max);
    let tol = n as f64 * f64::EPSILON * lmax;
    let rank = eig.iter().filter(|v| **v > tol).count();
    let s = gram.trace() / n as f64;
    let mut a = gram;
    let mut rhs = -(&ys * &thetas);
    if ridge > 0.0 {
        for i in 0..n {
            a[(i, i)] += ridge * s;
        }
        rhs += w_pi * (ridge * s);
    }
    let chol = a.cholesky().ok_or_else(|| Error::Decomposition {
        what: format!(
            "policy evaluation: the normal equations are singular (rank {rank} of {n} from {} points); give a ridge",
            points.len()
        ),
    })?;
    let w = chol.solve(&rhs);
    if w.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: "evaluated weights".into(),
            time: f64::NAN,
        });
    }
    let res = ys.transpose() * &w + &thetas;
    let k = points.len() as f64;
    Ok(PolicyEvaluation {
        residual_rms: (res.norm_squared() / k).sqrt(),
        cost_rms: (thetas.norm_squared() / k).sqrt(),
        weights: w,
        rank,
    })
}

/// `iterations` steps of policy iteration from `w0` at the fixed `points`: each evaluates the
/// current policy ([`evaluate_policy`]) and takes its value's greedy policy as the next. Returns
/// every evaluation in order (the last one's weights are the result).
///
/// # Errors
/// As [`evaluate_policy`]; [`Error::InvalidSetting`] for `iterations = 0`.
pub fn policy_iteration<B, P, const D: usize, const M: usize>(
    basis: &B,
    problem: &P,
    r: &SMatrix<f64, M, M>,
    points: &[EvaluationPoint<D>],
    w0: &DVector<f64>,
    iterations: usize,
    ridge: f64,
) -> Result<Vec<PolicyEvaluation>>
where
    B: Basis<D>,
    P: Problem<D, M>,
{
    if iterations == 0 {
        return Err(Error::InvalidSetting {
            name: "iterations".into(),
            field: Some(Field::key("iterations")),
            value: 0.0,
            reason: "at least one evaluation is needed".into(),
        });
    }
    let mut out: Vec<PolicyEvaluation> = Vec::with_capacity(iterations);
    let mut w = w0.clone();
    for _ in 0..iterations {
        let ev = evaluate_policy(basis, problem, r, points, &w, ridge)?;
        w.copy_from(&ev.weights);
        out.push(ev);
    }
    Ok(out)
}

/// The bound of the policy-iteration rule's certification
/// ([`PolicyIterationSettings::certify_horizon`]): the candidate as a fixed policy from the
/// run's initial state must cost no more than this policy does there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CertifyAgainst {
    /// The policy accepted so far: each switch is no worse from the start than the last one
    /// (the candidates of a round are ranked by this cost). With a cost that changes in time
    /// (a shrinking funnel) a policy suited to the later, tighter funnel costs more from the
    /// start than the one suited to the beginning, so the first switch is mostly the only one.
    #[default]
    Accepted,
    /// The run's initial policy (`W0`): every accepted policy stays no worse from the start
    /// than `W0` (no regression), and later rounds may move to policies that suit the later
    /// part of the run; the candidates of a round are ranked by their window cost from the
    /// current state.
    Start,
}

/// Settings of the policy-iteration learning law ([`crate::LawRule::PolicyIteration`]): when a
/// policy is evaluated, at which points, and what a new policy must show before it is switched
/// to. The critic crate provides the evaluation ([`evaluate_policy`]); sampling the points and
/// the acceptance rollouts need the plant model and the funnel, which the controller has.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyIterationSettings {
    /// Time (s) between two rounds (evaluation, improvement, acceptance test), > 0.
    pub period: f64,
    /// Time (s) of the first round, >= 0.
    pub start: f64,
    /// Rounds stop after this time (s); `None`: never.
    pub stop: Option<f64>,
    /// Extrapolated points per evaluation (>= 1): `eta = [e; x_r(t')]` with `t'` uniform in
    /// `[t, t + reference_span]` and `e` uniform in `±spread · alpha rho(tau)`, half of them
    /// centred on the current error (Kamalapurkar et al. 2016: points around the current
    /// state and around the reference), all with the cost of the design time `tau`.
    pub samples: usize,
    /// Candidates per round (>= 1): one policy iteration for each design time `tau_j = t +
    /// lookahead · j / (designs − 1)`, `j = 0 … designs − 1` (`tau = t` for one), the cost
    /// frozen at `tau_j`. The best candidate that passes the tests is switched to.
    pub designs: usize,
    /// Evaluations (policy-iteration steps) per round, >= 1.
    pub iterations: usize,
    /// Relative ridge of [`evaluate_policy`] towards the evaluated policy's weights, >= 0.
    pub ridge: f64,
    /// Half-width of the sampled errors as a fraction of the funnel `alpha rho(t_k)`, in (0, 1).
    pub spread: f64,
    /// Span (s) of the reference states the points are sampled at, ahead of the current time,
    /// at least 0.
    pub reference_span: f64,
    /// Span (s) of the design times ahead of the current time, >= 0 (0: the cost frozen at
    /// the current time).
    pub lookahead: f64,
    /// Length (s) of the acceptance rollout on the model from the current state, > 0: the
    /// candidate is switched to only if it costs less than the current policy over it and
    /// keeps its funnel ratio below `max_funnel_ratio`.
    pub window: f64,
    /// When > 0: the candidate must also cost no more than the current policy as a fixed
    /// policy on the model from the run's initial state over `[0, certify_horizon]` (s), with
    /// the funnel kept below `max_funnel_ratio`: every policy switched to is certified on the
    /// model to be no worse than the start from where the run began.
    pub certify_horizon: f64,
    /// What the certification compares a candidate with ([`CertifyAgainst`]; default the
    /// accepted policy).
    pub certify_against: CertifyAgainst,
    /// Largest funnel ratio `max_i |e_i| / (alpha_i rho_i)` an acceptance rollout may reach,
    /// in (0, 1].
    pub max_funnel_ratio: f64,
    /// A candidate whose weights differ from the current ones by less than this fraction of
    /// their norm is not tested (the iteration has converged), >= 0.
    pub min_change: f64,
    /// Step (s) of the acceptance rollouts' RK4, > 0.
    pub rollout_dt: f64,
    /// Seed of the sampled points.
    pub seed: u64,
    /// When set: a candidate is refused (counted as unstable) when its policy, linearised on
    /// the model about the reference at any of eight reference times in `[t, t +
    /// max(reference_span, period)]`, has a mode that decays slower than this rate (1/s;
    /// `0`: a mode that does not decay). A policy that is slowly unstable about the
    /// reference can pass both rollouts (a nonlinear term holds its error from `x0` and over
    /// the window) and then settle on a static offset in the run. `None` (default): no test.
    pub min_decay_rate: Option<f64>,
}

impl Default for PolicyIterationSettings {
    fn default() -> Self {
        Self {
            period: 0.5,
            start: 0.0,
            stop: None,
            samples: 200,
            designs: 1,
            reference_span: 0.0,
            iterations: 3,
            ridge: 1e-6,
            spread: 0.5,
            lookahead: 0.0,
            window: 2.0,
            certify_horizon: 0.0,
            certify_against: CertifyAgainst::Accepted,
            max_funnel_ratio: 0.9,
            min_change: 1e-6,
            rollout_dt: 1e-3,
            seed: 1,
            min_decay_rate: None,
        }
    }
}

impl PolicyIterationSettings {
    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming the field (`law.rule.policy_iteration.<field>`).
    pub fn validate(&self) -> Result<()> {
        // The field's key in full, as the message names it.
        macro_rules! key {
            ($name:literal) => {
                concat!("law.rule.policy_iteration.", $name)
            };
        }
        let bad = |name: &'static str, value: f64, reason: &str| {
            Err(Error::InvalidSetting {
                name: name.into(),
                field: Some(Field::key(name)),
                value,
                reason: reason.into(),
            })
        };
        let positive = [
            (key!("period"), self.period),
            (key!("window"), self.window),
            (key!("rollout_dt"), self.rollout_dt),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v, "must be finite and > 0");
            }
        }
        let nonneg = [
            (key!("start"), self.start),
            (key!("ridge"), self.ridge),
            (key!("lookahead"), self.lookahead),
            (key!("reference_span"), self.reference_span),
            (key!("certify_horizon"), self.certify_horizon),
            (key!("min_change"), self.min_change),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v, "must be finite and >= 0");
            }
        }
        if let Some(r) = self.min_decay_rate {
            if !r.is_finite() {
                return bad(key!("min_decay_rate"), r, "must be finite (1/s)");
            }
        }
        if let Some(s) = self.stop {
            if !(s.is_finite() && s >= self.start) {
                return bad(key!("stop"), s, "must be finite and >= start");
            }
        }
        if !(self.spread > 0.0 && self.spread < 1.0) {
            return bad(key!("spread"), self.spread, "must be in (0, 1)");
        }
        if !(self.max_funnel_ratio > 0.0 && self.max_funnel_ratio <= 1.0) {
            return bad(
                key!("max_funnel_ratio"),
                self.max_funnel_ratio,
                "must be in (0, 1]",
            );
        }
        if self.samples == 0 {
            return bad(key!("samples"), 0.0, "must be >= 1");
        }
        if self.designs == 0 {
            return bad(key!("designs"), 0.0, "must be >= 1");
        }
        if self.iterations == 0 {
            return bad(key!("iterations"), 0.0, "must be >= 1");
        }
        if self.rollout_dt > self.window {
            return bad(
                key!("rollout_dt"),
                self.rollout_dt,
                "must not exceed the window",
            );
        }
        Ok(())
    }
}
