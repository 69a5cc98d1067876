//! The concurrent-learning critic update law (SPEC §4, §5; paper eqs. `approximation LIP
//! Lyapunov equation` … `approximation u`, numbered (22)–(25) in the order of the source) and the
//! [`Critic`] that owns basis, law, experience buffer and workspace.
//!
//! # The law
//!
//! Value approximation `V(eta) ≈ Wᵀ Phi(eta)` (paper (20)). At an evaluation point `(eta, t)`
//! with the current weights `W`:
//!
//! ```text
//! mu  = −½ R⁻¹ G(eta)ᵀ ∇Phi(eta)ᵀ W                    policy, paper (25) "approximation u"
//! Y   = ∇Phi(eta) (F(eta) + G(eta) mu)                  regressor (N)
//! Θ   = r(eta, mu, t)                                   running cost (mu, not u)
//! Θ~  = Θ + Wᵀ Y                                        Bellman (HJB) residual, paper (23)
//! Ẇ   = −Γ k_c Y Θ~ − Σ_{l=1..P} Γ k_e Y_l Θ~_l          paper (24) "w update law"
//! ```
//!
//! **\[R5\] Two readings of the replayed sum**, chosen by [`Replay`] in the buffer settings:
//! - `Frozen`: slot `l` keeps `(Y_l, Θ_l)` as recorded; `Θ~_l = Θ_l + Wᵀ Y_l` with the current
//!   `W` only. The sum is `k_e (b + S W)`, `S = Σ w_l Y_l Y_lᵀ`, `b = Σ w_l Y_l Θ_l`, kept
//!   incrementally by the buffer: one `N × N` gemv per evaluation. Its fixed point (once `Y → 0`
//!   along the trajectory) is `W_f = −S⁻¹ b`, the least-squares solution of the *Bellman
//!   equations of the recorded policies* `Θ_l + Wᵀ Y_l = 0` — the values of the old policies
//!   at the recorded points, not the optimal value
//!   ([`crate::ExperienceBuffer::frozen_fixed_point`]; `sim::known_answer` measures it).
//! - `Reevaluated` (Kamalapurkar et al. 2016): `Y_l`, `Θ_l` are recomputed at `(eta_l, t_l)`
//!   under the current policy at every evaluation (cost at the recording time `t_l`). Then
//!   `Y_l Θ~_l` is the gradient of `½ Θ~_l²` (next paragraph) and the fixed point is the
//!   least-squares HJB solution over the stored points.
//!
//! *Why `Y Θ~` is a gradient.* `Θ~(W) = r(eta, mu, t) + Wᵀ∇Phi (F + G mu)` is the Hamiltonian
//! at `mu = mu(W)`, which minimises it over `mu`; by the envelope theorem `∂Θ~/∂mu = 0` there,
//! so `dΘ~/dW = ∇Phi (F + G mu) = Y` exactly, and `Y Θ~ = ∇_W (½ Θ~²)`.
//!
//! # Evaluating the stored points (`Reevaluated`)
//!
//! For a stored slot `l`, everything but the policy is independent of `W`: with
//! `J_l = ∇Phi(eta_l)`, `F_l = F(eta_l, t_l)`, `G_l = G(eta_l, t_l)` the critic keeps, from the
//! moment the slot is written ([`Critic::offer`]),
//!
//! ```text
//! c_l = J_l F_l  (N),    A_l = J_l G_l  (N × M),    q_l = r(eta_l, 0, t_l)
//! ```
//!
//! and each evaluation under the current `W` is then
//!
//! ```text
//! mu_l = −½ R⁻¹ A_lᵀ W,   Y_l = c_l + A_l mu_l,   Θ_l = q_l + mu_lᵀ R mu_l,   Θ~_l = Θ_l + Wᵀ Y_l
//! ```
//!
//! — the formulas above with `J_l (F_l + G_l mu_l)` regrouped: `O(N M)` per slot, no call to
//! the basis or the problem. The split `Θ = q + muᵀ R mu` is the form the policy (25) is
//! derived from; it is checked at every insertion against the problem's own running cost
//! ([`Error::CostNotSeparable`]). Consequently the `problem` passed to [`Critic::wdot`],
//! [`Critic::hjb_residual_rms`], [`Critic::current_rows`] and [`Critic::diagnostics`] is used for
//! the *current* point only; the stored points are evaluated with the problem they were
//! offered with ([`Critic::refresh_slot_cache`] rebuilds the cache from another one). The
//! results equal a full re-evaluation to round-off (tested against the reference
//! implementation kept in the crate). `Frozen` is unchanged (`k_e (b + S W)`).
//!
//! At the current point the Jacobian enters only through `∇Phiᵀ W` and `∇Phi etadot`, which the
//! basis computes without the dense `N × D` matrix, from its non-zeros evaluated once per point
//! ([`Basis::prepare`], [`Basis::prepared_tr_mul`], [`Basis::prepared_mul`]; equal to
//! [`Basis::jacobian_tr_mul`], [`Basis::jacobian_mul`] to round-off).
//!
//! **Normalisation** (Vamvoudakis–Lewis 2010, optional): each `Y Θ~` term is divided by
//! `(1 + YᵀY)²` (the buffer applies the same weights `w_l` to `S`, `b`).
//!
//! # The step-size check
//!
//! The simulator integrates `[x; W]` with explicit classical RK4 (SPEC §5). Linearise the law in
//! `W` at fixed policy: with `dΘ~/dW = Y` (above),
//!
//! ```text
//! ∂Ẇ/∂W = −Γ (k_c c Y Yᵀ + k_e S) + O(Θ~),      c = 1 or 1/(1 + YᵀY)²,
//! ```
//!
//! where the `O(Θ~)` term (`(∂Y/∂W) Θ~`) vanishes at the fixed point, and for `Frozen` the
//! replay part is exact. `Γ ≻ 0` and the bracket `⪰ 0`, so the Jacobian is similar to
//! `−Γ^{½}(…)Γ^{½}`: its eigenvalues are real and `≤ 0`, with
//!
//! ```text
//! |λ|_max ≤ λ_max(Γ) (k_c c |Y|² + k_e λ_max(S)).
//! ```
//!
//! RK4 applied to `ẇ = λ w`, `λ < 0`, is stable iff `dt |λ| ≤` [`RK4_REAL_STABILITY_BOUND`]
//! `≈ 2.785293563405282` (the real root of `|1 + z + z²/2 + z³/6 + z⁴/24| = 1`). The check
//! therefore compares `stiffness = dt λ_max(Γ) (k_c c |Y|² + k_e λ_max(S))` with that bound. It is
//! a *sufficient* condition for the linearised law (never a false "fine"), conservative by at
//! most a factor 2 (`λ_max(A + B) ≥ max(λ_max A, λ_max B)`), and by `cond(Γ)` for a non-scalar
//! `Γ`. `λ_max(S)` is refreshed whenever an offer changes the buffer ([`Critic::offer`]) by a
//! warm-started power iteration, so the check itself is O(1). In `Frozen` `S` changes only
//! then; in `Reevaluated` `S` is formed with the current rows under the `W` of that offer (its
//! drift with `W` between changes is not followed). What happens when it fails is set by
//! [`StepCheck`].

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::buffer::{BufferSettings, ExperienceBuffer, OfferOutcome, Replay, Slot};
use crate::error::{Error, Field, Result};
use crate::kernels::{self, Simd};
use crate::{Basis, BufferDiagnostics, BufferSummary, Problem};

/// Real-axis stability bound of classical RK4: `|R(−x)| = 1` at `x = 2.785293563405282`,
/// `R(z) = 1 + z + z²/2 + z³/6 + z⁴/24`.
pub const RK4_REAL_STABILITY_BOUND: f64 = 2.785_293_563_405_282;

/// The gain matrix `Γ` (N × N, symmetric positive definite).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GammaSpec {
    /// `Γ = scale · I` (scale > 0). Paper: scale 1.
    Identity {
        /// Positive scale.
        scale: f64,
    },
    /// `Γ = diag(d)`, every `d_i > 0`, length N.
    Diagonal(Vec<f64>),
    /// A full symmetric positive definite `Γ`, N rows of N entries.
    Full(Vec<Vec<f64>>),
}

impl Default for GammaSpec {
    fn default() -> Self {
        GammaSpec::Identity { scale: 1.0 }
    }
}

/// What [`Critic::check_step`] does when `dt` is outside the RK4 stability interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepCheck {
    /// Return [`Error::StepTooLarge`] (default): a blow-up is explained before it happens.
    #[default]
    Error,
    /// Return `Ok` with [`StepVerdict::Exceeded`]; the caller reports it (e.g. as a warning in
    /// the run's metrics) and goes on.
    Warn,
    /// Do not compute anything; always [`StepVerdict::Unchecked`].
    Off,
}

/// Settings of the update law (plain, serde). Checked once by [`LawSettings::validate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LawSettings {
    /// Gain of the current-point term, `k_c >= 0` (1/s per unit cost²). Paper: 100.
    pub k_c: f64,
    /// Gain of the replayed term, `k_e >= 0`. Paper: 10.
    pub k_e: f64,
    /// `Γ`. Paper: `I`.
    pub gamma: GammaSpec,
    /// Vamvoudakis–Lewis normalisation `1/(1 + YᵀY)²`. Paper: off. Must agree with
    /// [`BufferSettings::normalise`] (checked by [`Critic::new`]).
    pub normalise: bool,
    /// Step-size check behaviour.
    pub step_check: StepCheck,
    /// Leakage `σ >= 0` (1/s) towards the anchor weights `W_a` (σ-modification, Ioannou and
    /// Kokotović): the law gains the term `−Γ σ (W − W_a)`, so every direction the buffer does
    /// not determine (a null direction, or one whose replay rate `k_e σ_i²` is negligible)
    /// relaxes to `W_a` at rate `σ` instead of drifting, and the fixed point is the minimiser of
    /// `½ Σ k_e Θ~_l² + ½ σ |W − W_a|²` (in the `Reevaluated` reading without the current
    /// point). `W_a` = the initial weights when a [`crate::Critic`] is built by a controller
    /// ([`Critic::set_anchor`]); 0 otherwise. Paper: 0 (no such term).
    pub leakage: f64,
    /// Which learning rule moves the weights. Paper: [`LawRule::Paper`].
    pub rule: LawRule,
}

/// The learning rule: the paper's gradient law, or policy iteration with evaluated switches.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LawRule {
    /// The paper's law (24) with the leakage term: `Ẇ = −Γ k_c Y Θ~ − Σ Γ k_e Y_l Θ~_l − Γ σ (W
    /// − W_a)`.
    #[default]
    Paper,
    /// Off-policy policy iteration ([`crate::iteration`]): at rounds every `period` the
    /// controller evaluates the current policy by least squares of its Bellman equation at
    /// extrapolated points, improves it, and sets the candidate as the anchor `W_a` only when
    /// a rollout on the model shows a lower cost and a kept funnel. The weights then follow
    /// the anchor through the leakage term alone, `Ẇ = −Γ σ (W − W_a)` (`σ` = the leakage:
    /// the switching rate, 1/s). Requires `k_c = k_e = 0` and `leakage > 0`.
    PolicyIteration(crate::iteration::PolicyIterationSettings),
}

impl Default for LawSettings {
    /// The paper's law: `k_c = 100`, `k_e = 10`, `Γ = I`, no normalisation, step check on.
    fn default() -> Self {
        Self {
            k_c: 100.0,
            k_e: 10.0,
            gamma: GammaSpec::default(),
            normalise: false,
            step_check: StepCheck::Error,
            leakage: 0.0,
            rule: LawRule::Paper,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Gamma {
    Scalar(f64),
    Diagonal(DVector<f64>),
    Full(DMatrix<f64>),
}

/// [`LawSettings`] checked against a basis size `N` (construct with [`LawSettings::validate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ValidLaw {
    settings: LawSettings,
    n: usize,
    gamma: Gamma,
    gamma_lambda_max: f64,
}

impl ValidLaw {
    /// The checked settings.
    #[must_use]
    pub fn settings(&self) -> &LawSettings {
        &self.settings
    }
    /// `N`.
    #[must_use]
    pub fn n_features(&self) -> usize {
        self.n
    }
    /// `λ_max(Γ)`.
    #[must_use]
    pub fn gamma_lambda_max(&self) -> f64 {
        self.gamma_lambda_max
    }
    /// `Γ` as a dense matrix (cold path).
    #[must_use]
    pub fn gamma_matrix(&self) -> DMatrix<f64> {
        match &self.gamma {
            Gamma::Scalar(c) => DMatrix::identity(self.n, self.n) * *c,
            Gamma::Diagonal(d) => DMatrix::from_diagonal(d),
            Gamma::Full(g) => g.clone(),
        }
    }
    /// `v ← Γ v` (no allocation; `tmp` of length N is scratch for a full `Γ`).
    fn apply_gamma(&self, v: &mut DVector<f64>, tmp: &mut DVector<f64>) {
        match &self.gamma {
            Gamma::Scalar(c) => {
                if (c - 1.0).abs() > 0.0 {
                    v.as_mut_slice().iter_mut().for_each(|x| *x *= *c);
                }
            }
            Gamma::Diagonal(d) => v.component_mul_assign(d),
            Gamma::Full(g) => {
                tmp.gemv(1.0, g, v, 0.0);
                v.copy_from(tmp);
            }
        }
    }
    /// Normalisation factor `1` or `1/(1 + y2)²`.
    fn weight(&self, y_norm2: f64) -> f64 {
        if self.settings.normalise {
            let d = 1.0 + y_norm2;
            1.0 / (d * d)
        } else {
            1.0
        }
    }
}

fn invalid(name: &'static str, value: f64, reason: &str) -> Error {
    Error::InvalidSetting {
        name: name.into(),
        field: Some(Field::key(name)),
        value,
        reason: reason.into(),
    }
}

impl LawSettings {
    /// Checks the settings for a basis of `n_features` features.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a negative or non-finite `k_c`, `k_e`, a non-finite or
    /// non-positive `Γ` scale/diagonal entry, a non-finite or non-symmetric full `Γ`, or
    /// `n_features = 0`; [`Error::DimensionMismatch`] if `Γ` is not N × N (or length N);
    /// [`Error::NotPositiveDefinite`] if a full `Γ` is not positive definite.
    pub fn validate(&self, n_features: usize) -> Result<ValidLaw> {
        let n = n_features;
        if n == 0 {
            return Err(invalid("n_features", 0.0, "the basis has no features"));
        }
        for (name, k) in [
            ("k_c", self.k_c),
            ("k_e", self.k_e),
            ("leakage", self.leakage),
        ] {
            if !k.is_finite() || k < 0.0 {
                return Err(invalid(name, k, "must be finite and >= 0"));
            }
        }
        if let LawRule::PolicyIteration(pi) = &self.rule {
            pi.validate()?;
            if self.k_c != 0.0 || self.k_e != 0.0 {
                let (name, value) = if self.k_c != 0.0 {
                    ("k_c", self.k_c)
                } else {
                    ("k_e", self.k_e)
                };
                return Err(invalid(
                    name,
                    value,
                    "the policy-iteration rule moves the weights by the leakage towards the accepted policy only: k_c and k_e must be 0",
                ));
            }
            if self.leakage <= 0.0 {
                return Err(invalid(
                    "leakage",
                    self.leakage,
                    "the policy-iteration rule needs leakage > 0 (the rate, 1/s, at which the weights follow an accepted policy)",
                ));
            }
        }
        let (gamma, gamma_lambda_max) = match &self.gamma {
            GammaSpec::Identity { scale } => {
                if !scale.is_finite() || *scale <= 0.0 {
                    return Err(invalid("gamma.scale", *scale, "must be finite and > 0"));
                }
                (Gamma::Scalar(*scale), *scale)
            }
            GammaSpec::Diagonal(d) => {
                if d.len() != n {
                    return Err(Error::DimensionMismatch {
                        what: "gamma diagonal (basis size N)".into(),
                        expected: n,
                        got: d.len(),
                    });
                }
                if let Some(v) = d.iter().find(|v| !v.is_finite() || **v <= 0.0) {
                    return Err(invalid(
                        "gamma.diagonal",
                        *v,
                        "every entry must be finite and > 0",
                    ));
                }
                let max = d.iter().copied().fold(0.0, f64::max);
                (Gamma::Diagonal(DVector::from_column_slice(d)), max)
            }
            GammaSpec::Full(rows) => {
                if rows.len() != n {
                    return Err(Error::DimensionMismatch {
                        what: "gamma rows (basis size N)".into(),
                        expected: n,
                        got: rows.len(),
                    });
                }
                if let Some(r) = rows.iter().find(|r| r.len() != n) {
                    return Err(Error::DimensionMismatch {
                        what: "gamma row length (basis size N)".into(),
                        expected: n,
                        got: r.len(),
                    });
                }
                let g = DMatrix::from_fn(n, n, |i, j| rows[i][j]);
                if let Some(v) = g.iter().find(|v| !v.is_finite()) {
                    return Err(invalid("gamma", *v, "non-finite entry"));
                }
                let asym = (&g - g.transpose()).norm();
                if asym > 1e-12 * g.norm() {
                    return Err(invalid(
                        "gamma",
                        asym,
                        "must be symmetric (‖Γ − Γᵀ‖_F shown)",
                    ));
                }
                // Validated by Cholesky; the error carries the smallest eigenvalue.
                crate::care::spd_inverse("Gamma", &g)?;
                let max = max_eigenvalue_sym(&g)?;
                (Gamma::Full(g), max)
            }
        };
        Ok(ValidLaw {
            settings: self.clone(),
            n,
            gamma,
            gamma_lambda_max,
        })
    }
}

fn max_eigenvalue_sym(s: &DMatrix<f64>) -> Result<f64> {
    let neg = -s;
    Ok(-crate::care::min_eigenvalue(&neg)?)
}

/// What one evaluation point gives (the regressor `Y` stays in the workspace,
/// [`Critic::regressor`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation<const M: usize> {
    /// Policy `mu = −½ R⁻¹ Gᵀ ∇Phiᵀ W`.
    pub mu: SVector<f64, M>,
    /// Running cost `Θ = r(eta, mu, t)`.
    pub theta: f64,
    /// Bellman residual `Θ~ = Θ + Wᵀ Y`.
    pub residual: f64,
    /// `|Y|²`.
    pub y_norm2: f64,
}

/// Outcome of [`Critic::check_step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepVerdict {
    /// `stiffness <= bound`.
    Within,
    /// `stiffness > bound` and [`StepCheck::Warn`] is set.
    Exceeded,
    /// [`StepCheck::Off`]: not computed.
    Unchecked,
}

/// The step-size check's numbers (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// Step (s).
    pub dt: f64,
    /// `dt λ_max(Γ) k_c c |Y|²` (0 when unchecked).
    pub current: f64,
    /// `dt λ_max(Γ) k_e λ_max(S)` (0 when unchecked).
    pub replay: f64,
    /// `current + replay`.
    pub stiffness: f64,
    /// [`RK4_REAL_STABILITY_BOUND`].
    pub bound: f64,
    /// The verdict.
    pub verdict: StepVerdict,
}

/// Preallocated per-step storage of a [`Critic`]; nothing on the per-step path allocates.
#[derive(Debug, Clone)]
pub struct Workspace {
    /// `∇Phi` (N × D).
    jac: DMatrix<f64>,
    /// Regressor of the last [`Critic::evaluate`] (N).
    y: DVector<f64>,
    /// Regressor of a replayed slot (N).
    y_l: DVector<f64>,
    /// Offer candidate (N).
    cand: DVector<f64>,
    /// Scratch (N).
    tmp: DVector<f64>,
    /// `rows[k]`: k × N, the current rows of the first k slots (Reevaluated offers).
    rows: Vec<DMatrix<f64>>,
    /// P × N copy of the current rows after an offer (power iteration).
    rows_full: DMatrix<f64>,
    /// Slot weights under the current rows (P).
    row_weights: DVector<f64>,
    /// Power-iteration vectors (N, N) and scratch (P).
    pow_v: DVector<f64>,
    pow_u: DVector<f64>,
    pow_s: DVector<f64>,
}

impl Workspace {
    /// Storage for `n` features, `d = dim eta`, `p` buffer slots.
    #[must_use]
    pub fn new(n: usize, d: usize, p: usize) -> Self {
        Self {
            jac: DMatrix::zeros(n, d),
            y: DVector::zeros(n),
            y_l: DVector::zeros(n),
            cand: DVector::zeros(n),
            tmp: DVector::zeros(n),
            rows: (0..=p).map(|k| DMatrix::zeros(k, n)).collect(),
            rows_full: DMatrix::zeros(p, n),
            row_weights: DVector::zeros(p),
            pow_v: DVector::from_element(n, 1.0 / (n.max(1) as f64).sqrt()),
            pow_u: DVector::zeros(n),
            pow_s: DVector::zeros(p),
        }
    }
}

/// The critic: basis, validated law, experience buffer, `R⁻¹` and workspace.
///
/// The problem's running cost must use the same `R` as the critic (`r(eta, mu, t) = … +
/// muᵀ R mu`); the critic does not see the cost's internals, but checks the split at every
/// insertion in the `Reevaluated` reading. The stored points are evaluated with the problem
/// they were offered with (module docs, *Evaluating the stored points*).
#[derive(Debug, Clone)]
pub struct Critic<B: Basis<D>, const D: usize, const M: usize> {
    basis: B,
    law: ValidLaw,
    buffer: ExperienceBuffer<D>,
    r: SMatrix<f64, M, M>,
    r_inv: SMatrix<f64, M, M>,
    replay_lambda_max: f64,
    ws: Workspace,
    cache: SlotCache,
    frozen: FrozenReplay,
    simd: Simd,
    /// Anchor `W_a` of the leakage term.
    anchor: DVector<f64>,
}

/// The `Frozen` replay term `k_e (b + S W)` in the form the per-step kernel reads: `−k_e S`
/// column-major with padded columns ([`kernels::padded`] rows) and `−k_e b`, rewritten from the
/// buffer's `S`, `b` whenever the buffer changes.
#[derive(Debug, Clone)]
struct FrozenReplay {
    ld: usize,
    s: Vec<f64>,
    b: Vec<f64>,
    /// Padded accumulator (ld).
    acc: Vec<f64>,
}

impl FrozenReplay {
    fn new(n: usize) -> Self {
        let ld = kernels::padded(n);
        Self {
            ld,
            s: vec![0.0; ld * n],
            b: vec![0.0; n],
            acc: vec![0.0; ld],
        }
    }

    fn load(&mut self, k_e: f64, s: &DMatrix<f64>, b: &DVector<f64>) {
        let neg = -k_e;
        for (j, col) in s.column_iter().enumerate() {
            for (dst, &v) in self.s[j * self.ld..].iter_mut().zip(col.iter()) {
                *dst = neg * v;
            }
        }
        for (dst, &v) in self.b.iter_mut().zip(b.iter()) {
            // nalgebra's axpy(−k_e, b, 1): `(−k_e) · b_i · 1 + 1 · out_i`.
            *dst = neg * v;
        }
    }

    /// `out ← out + (−k_e) (S w + b)`: the accumulator starts at `out + (−k_e) b` and takes
    /// the columns of `(−k_e) S` by fused multiply–adds (nalgebra's `gemv`, then `axpy`, to
    /// round-off: the crate's tests compare [`Critic::wdot`] with [`Critic::wdot_reference`]).
    fn add_to(&mut self, simd: Simd, w: &DVector<f64>, out: &mut DVector<f64>) {
        let n = out.len();
        for ((a, &o), &b) in self.acc[..n].iter_mut().zip(out.as_slice()).zip(&self.b) {
            *a = o + b;
        }
        kernels::gemv_acc(simd, &self.s, self.ld, w.as_slice(), &mut self.acc);
        out.as_mut_slice().copy_from_slice(&self.acc[..n]);
    }
}

/// Relative part of the cost-separability check at insertion ([`Error::CostNotSeparable`]):
/// `|r(eta, mu, t) − (q + muᵀRmu)| <= rel (|q| + muᵀRmu) + abs`.
pub const SEPARABILITY_RELATIVE_TOLERANCE: f64 = 1e-10;

/// Absolute part of the cost-separability check ([`SEPARABILITY_RELATIVE_TOLERANCE`]).
pub const SEPARABILITY_ABSOLUTE_TOLERANCE: f64 = 1e-14;

/// The `W`-independent data of the stored points (`Reevaluated` reading, module docs), one
/// entry per buffer slot plus one staging entry (index `P`) for the offered candidate:
/// `c_l = ∇Phi(eta_l) F(eta_l, t_l)` (N), `A_l = ∇Phi(eta_l) G(eta_l, t_l)` (N × M),
/// `q_l = r(eta_l, 0, t_l)`.
///
/// Layout: the block `C = [c_0 | A_0 | c_1 | A_1 | …]` (`N × (P+1)(M+1)`), slot `l` in columns
/// `l(M+1) .. l(M+1)+M`, so the stored slots `0..k` are the first `k(M+1)` columns and the
/// replay sum is two matrix–vector products over them (`Cᵀ W`, then `C κ`). `C` is kept twice,
/// padded for the kernels ([`kernels`]): column-major (`cm`, column stride `ld_cm`), read by `C κ`
/// with rows as SIMD lanes, and row-major (`rm`, row stride `ld_rm`), read by `Cᵀ W` with
/// columns as lanes. Both equal nalgebra's `gemv`/`gemv_tr` on the plain block to round-off.
/// Allocated once.
#[derive(Debug, Clone)]
struct SlotCache {
    m: usize,
    n: usize,
    ld_cm: usize,
    ld_rm: usize,
    cm: Vec<f64>,
    rm: Vec<f64>,
    q: Vec<f64>,
    /// `Cᵀ W` over the stored columns: `[c_lᵀW, (A_lᵀW)ᵀ]` per slot (padded length).
    z: Vec<f64>,
    /// Coefficients of the replay sum per column: `[κ_l, κ_l mu_lᵀ]`, `κ_l = −k_e w_l Θ~_l`.
    coef: Vec<f64>,
    /// Scratch (N).
    y: DVector<f64>,
    /// Padded accumulator of `C κ` (`ld_cm`).
    acc: Vec<f64>,
    simd: Simd,
}

/// Policy, cost and residual of a cached slot under the `W` of the last projection.
#[derive(Debug, Clone, Copy)]
struct SlotEval<const M: usize> {
    mu: SVector<f64, M>,
    residual: f64,
}

impl SlotCache {
    fn new(n: usize, m: usize, p: usize, simd: Simd) -> Self {
        let cols = (p + 1) * (m + 1);
        let (ld_cm, ld_rm) = (kernels::padded(n), kernels::padded(cols));
        Self {
            m,
            n,
            ld_cm,
            ld_rm,
            cm: vec![0.0; ld_cm * cols],
            rm: vec![0.0; n * ld_rm],
            q: vec![0.0; p + 1],
            z: vec![0.0; ld_rm],
            coef: vec![0.0; cols],
            y: DVector::zeros(n),
            acc: vec![0.0; ld_cm],
            simd,
        }
    }

    /// Column `c` of the block (N).
    fn column(&self, c: usize) -> &[f64] {
        &self.cm[c * self.ld_cm..c * self.ld_cm + self.n]
    }

    /// Writes column `c` of the block (both copies).
    fn set_column(&mut self, c: usize, v: &DVector<f64>) {
        let (ld_cm, ld_rm) = (self.ld_cm, self.ld_rm);
        for (i, &x) in v.iter().enumerate() {
            self.cm[c * ld_cm + i] = x;
            self.rm[i * ld_rm + c] = x;
        }
    }

    /// Swaps columns `a` and `b` of the block (both copies).
    fn swap_columns(&mut self, a: usize, b: usize) {
        let (ld_cm, ld_rm) = (self.ld_cm, self.ld_rm);
        for i in 0..self.n {
            self.cm.swap(a * ld_cm + i, b * ld_cm + i);
            self.rm.swap(i * ld_rm + a, i * ld_rm + b);
        }
    }

    /// Index of the staging entry.
    fn staging(&self) -> usize {
        self.q.len() - 1
    }

    /// Width of one entry (`M + 1` columns).
    fn width(&self) -> usize {
        self.m + 1
    }

    /// Copies the staging entry into slot `l`.
    fn commit(&mut self, l: usize) {
        let wd = self.width();
        let st = self.staging();
        for j in 0..wd {
            self.swap_columns(l * wd + j, st * wd + j);
        }
        self.q[l] = self.q[st];
    }

    /// Writes `c`, `A`, `q` of the point `(eta, t)` into entry `l` (`jac`: scratch for a basis
    /// without sparse products). Returns `q`.
    #[allow(clippy::too_many_arguments)]
    fn build<B, P, const D: usize, const M: usize>(
        &mut self,
        l: usize,
        basis: &B,
        problem: &P,
        eta: &SVector<f64, D>,
        t: f64,
        jac: &mut DMatrix<f64>,
    ) -> Result<f64>
    where
        B: Basis<D>,
        P: Problem<D, M>,
    {
        let wd = self.width();
        let f = problem.drift(eta, t);
        let g = problem.input_matrix(eta, t);
        basis.prepare(eta, jac);
        let mut y = std::mem::take(&mut self.y);
        basis.prepared_mul(jac, &f, &mut y);
        self.set_column(l * wd, &y);
        let mut finite = y.iter().all(|v| v.is_finite());
        for j in 0..M {
            let gj: SVector<f64, D> = g.column(j).into_owned();
            basis.prepared_mul(jac, &gj, &mut y);
            self.set_column(l * wd + 1 + j, &y);
            finite &= y.iter().all(|v| v.is_finite());
        }
        self.y = y;
        let q = problem.state_cost(eta, t)?;
        self.q[l] = q;
        let finite = finite && q.is_finite();
        if finite {
            Ok(q)
        } else {
            Err(nonfinite("stored-point data (J F, J G, state cost)", t))
        }
    }

    /// `z = blockᵀ W` over the first `k` slots.
    fn project(&mut self, k: usize, w: &DVector<f64>) {
        let cols = k * self.width();
        kernels::gemv_tr_rows(
            self.simd,
            &self.rm,
            self.ld_rm,
            cols,
            w.as_slice(),
            &mut self.z,
        );
    }

    /// `z` of slot `l`'s columns alone, the same numbers [`SlotCache::project`] gives them
    /// ([`kernels::column_dot`]: a lane of the kernel's operations).
    fn project_slot(&mut self, l: usize, w: &DVector<f64>) {
        let wd = self.width();
        for c in l * wd..(l + 1) * wd {
            self.z[c] = kernels::column_dot(self.simd, self.column(c), w.as_slice());
        }
    }

    /// `mu_l = −½ R⁻¹ A_lᵀ W`, `Θ~_l = q_l + mu_lᵀ R mu_l + c_lᵀ W + (A_lᵀ W)ᵀ mu_l` from the
    /// last [`SlotCache::project`] (`t` = the slot's time, for errors only). `O(M²)`.
    ///
    /// With that `mu_l`, `mu_lᵀ R mu_l = −½ (A_lᵀ W)ᵀ mu_l` (R symmetric): the running cost is
    /// `Θ_l = q_l − ½ a` with `a = (A_lᵀ W)ᵀ mu_l`, one dot product instead of `R mu_l` and a
    /// second one, equal to round-off (`Critic::wdot_reference` evaluates `muᵀ R mu`). A value
    /// that is not finite shows in the residual, which alone is tested in the common case; the
    /// error then names the first quantity that is not.
    fn eval<const M: usize>(
        &self,
        l: usize,
        r_inv: &SMatrix<f64, M, M>,
        t: f64,
    ) -> Result<SlotEval<M>> {
        let base = l * self.width();
        let wc = self.z[base];
        let aw = SVector::<f64, M>::from_fn(|j, _| self.z[base + 1 + j]);
        let mu: SVector<f64, M> = -0.5 * (r_inv * aw);
        let a = aw.dot(&mu);
        let theta = self.q[l] - 0.5 * a;
        let residual = theta + (wc + a);
        if !residual.is_finite() {
            return Err(if mu.iter().any(|v| !v.is_finite()) {
                nonfinite("policy mu", t)
            } else if !theta.is_finite() {
                nonfinite("running cost Theta", t)
            } else {
                nonfinite("Bellman residual", t)
            });
        }
        Ok(SlotEval { mu, residual })
    }

    /// `Y_l = c_l + A_l mu` into `y`; returns `|Y_l|²` (error if not finite).
    fn regressor<const M: usize>(
        &self,
        l: usize,
        mu: &SVector<f64, M>,
        t: f64,
        y: &mut DVector<f64>,
    ) -> Result<f64> {
        let base = l * self.width();
        y.as_mut_slice().copy_from_slice(self.column(base));
        for j in 0..M {
            // nalgebra's `axpy(mu_j, A_j, 1)`: `mu_j · a_i · 1 + 1 · y_i` (exact factors 1).
            let mj = mu[j];
            for (yi, &a) in y.iter_mut().zip(self.column(base + 1 + j)) {
                *yi += mj * a;
            }
        }
        let y_norm2 = y.norm_squared();
        if y_norm2.is_finite() {
            Ok(y_norm2)
        } else {
            Err(nonfinite("regressor Y", t))
        }
    }

    /// `out += Σ_l −k_e w_l Y_l Θ~_l` over the stored `slots` under `w` (module docs): `Bᵀ W`,
    /// `O(M²)` per slot, `B z`. `Y_l` is formed only for the normalisation weight.
    #[allow(clippy::too_many_arguments)]
    fn replay_sum<const D: usize, const M: usize>(
        &mut self,
        slots: &[Slot<D>],
        w: &DVector<f64>,
        r_inv: &SMatrix<f64, M, M>,
        k_e: f64,
        law: &ValidLaw,
        out: &mut DVector<f64>,
    ) -> Result<()> {
        let k = slots.len();
        if k == 0 {
            return Ok(());
        }
        self.project(k, w);
        let wd = self.width();
        for (l, slot) in slots.iter().enumerate() {
            let ev = self.eval(l, r_inv, slot.t)?;
            let weight = if law.settings.normalise {
                let mut y = std::mem::take(&mut self.y);
                let y_norm2 = self.regressor(l, &ev.mu, slot.t, &mut y);
                self.y = y;
                law.weight(y_norm2?)
            } else {
                1.0
            };
            let kappa = -k_e * weight * ev.residual;
            self.coef[l * wd] = kappa;
            for j in 0..M {
                self.coef[l * wd + 1 + j] = kappa * ev.mu[j];
            }
        }
        let cols = k * wd;
        let n = out.len();
        self.acc[..n].copy_from_slice(out.as_slice());
        kernels::gemv_acc(
            self.simd,
            &self.cm,
            self.ld_cm,
            &self.coef[..cols],
            &mut self.acc,
        );
        out.as_mut_slice().copy_from_slice(&self.acc[..n]);
        Ok(())
    }
}

/// The rows `Y_l` of `slots` under `w` from the cache (`Reevaluated`) into `ws.rows[k]`
/// (`k = slots.len()`) with their weights; returns the sum of squared residuals.
#[allow(clippy::too_many_arguments)]
fn cached_rows_into<const D: usize, const M: usize>(
    cache: &mut SlotCache,
    law: &ValidLaw,
    r_inv: &SMatrix<f64, M, M>,
    slots: &[Slot<D>],
    w: &DVector<f64>,
    ws: &mut Workspace,
) -> Result<f64> {
    let k = slots.len();
    cache.project(k, w);
    let mut ss = 0.0;
    for (l, slot) in slots.iter().enumerate() {
        let ev = cache.eval(l, r_inv, slot.t)?;
        let y_norm2 = cache.regressor(l, &ev.mu, slot.t, &mut ws.y_l)?;
        ws.rows[k].row_mut(l).tr_copy_from(&ws.y_l);
        ws.row_weights[l] = law.weight(y_norm2);
        ss += ev.residual * ev.residual;
    }
    Ok(ss)
}

/// What [`ExperienceBuffer::offer_lazy`] asks of the critic in the `Reevaluated` reading:
/// rows from the slot cache under `w` (the last slot's alone for the novelty test), and, before
/// the candidate is stored, its cached data staged and the cost split checked.
struct CachedRows<'a, B, P, const D: usize, const M: usize> {
    basis: &'a B,
    law: &'a ValidLaw,
    r: &'a SMatrix<f64, M, M>,
    r_inv: &'a SMatrix<f64, M, M>,
    problem: &'a P,
    cache: &'a mut SlotCache,
    ws: &'a mut Workspace,
    w: &'a DVector<f64>,
    t: f64,
    eta: &'a SVector<f64, D>,
    ev: &'a Evaluation<M>,
    /// `Some(k)` once `ws.rows[k]` holds the current rows of the first `k` slots.
    rows_of: Option<usize>,
}

impl<B, P, const D: usize, const M: usize> crate::buffer::RowSource<D>
    for CachedRows<'_, B, P, D, M>
where
    B: Basis<D>,
    P: Problem<D, M>,
{
    fn distance2(&mut self, slots: &[Slot<D>], l: usize, y: &DVector<f64>) -> Result<f64> {
        // The same numbers as row l of `cached_rows_into`: z of slot l's columns by the same
        // dot products, then its policy and regressor.
        self.cache.project_slot(l, self.w);
        let t_l = slots[l].t;
        let ev = self.cache.eval(l, self.r_inv, t_l)?;
        self.cache.regressor(l, &ev.mu, t_l, &mut self.ws.y_l)?;
        let row = &self.ws.y_l;
        Ok(crate::buffer::novelty_distance2(y, |i| row[i]))
    }

    fn rows(&mut self, slots: &[Slot<D>]) -> Result<&DMatrix<f64>> {
        let k = slots.len();
        cached_rows_into(self.cache, self.law, self.r_inv, slots, self.w, self.ws)?;
        self.rows_of = Some(k);
        Ok(&self.ws.rows[k])
    }

    fn before_store(&mut self) -> Result<()> {
        let st = self.cache.staging();
        let q = self.cache.build(
            st,
            self.basis,
            self.problem,
            self.eta,
            self.t,
            &mut self.ws.jac,
        )?;
        check_separable(self.r, self.t, q, self.ev)
    }
}

/// Evaluates `mu`, `Y` (into `y`), `Θ`, `Θ~` at one point, with the basis' (sparse) Jacobian
/// evaluated once ([`Basis::prepare`] into the scratch `jac`) for both products
/// [`Basis::prepared_tr_mul`], [`Basis::prepared_mul`].
#[allow(clippy::too_many_arguments)]
fn eval_point<B, P, const D: usize, const M: usize>(
    basis: &B,
    r_inv: &SMatrix<f64, M, M>,
    problem: &P,
    eta: &SVector<f64, D>,
    t: f64,
    w: &DVector<f64>,
    jac: &mut DMatrix<f64>,
    y: &mut DVector<f64>,
) -> Result<Evaluation<M>>
where
    B: Basis<D>,
    P: Problem<D, M>,
{
    basis.prepare(eta, jac);
    let grad = basis.prepared_tr_mul(jac, w);
    let g = problem.input_matrix(eta, t);
    let mu: SVector<f64, M> = -0.5 * (r_inv * (g.transpose() * grad));
    if mu.iter().any(|v| !v.is_finite()) {
        return Err(nonfinite("policy mu", t));
    }
    let etadot = problem.drift(eta, t) + g * mu;
    basis.prepared_mul(jac, &etadot, y);
    finish_eval(problem, eta, t, w, y, mu)
}

/// [`eval_point`] the straightforward way (dense Jacobian; the reference implementation).
#[allow(clippy::too_many_arguments)]
fn eval_point_reference<B, P, const D: usize, const M: usize>(
    basis: &B,
    r_inv: &SMatrix<f64, M, M>,
    problem: &P,
    eta: &SVector<f64, D>,
    t: f64,
    w: &DVector<f64>,
    jac: &mut DMatrix<f64>,
    y: &mut DVector<f64>,
) -> Result<Evaluation<M>>
where
    B: Basis<D>,
    P: Problem<D, M>,
{
    basis.jacobian(eta, jac);
    let mut grad = SVector::<f64, D>::zeros();
    for d in 0..D {
        grad[d] = jac.column(d).dot(w);
    }
    let g = problem.input_matrix(eta, t);
    let mu: SVector<f64, M> = -0.5 * (r_inv * (g.transpose() * grad));
    if mu.iter().any(|v| !v.is_finite()) {
        return Err(nonfinite("policy mu", t));
    }
    let etadot = problem.drift(eta, t) + g * mu;
    y.gemv(1.0, jac, &etadot, 0.0);
    finish_eval(problem, eta, t, w, y, mu)
}

/// `|Y|²`, `Θ = r(eta, mu, t)`, `Θ~` once `mu` and `Y` are known.
fn finish_eval<P, const D: usize, const M: usize>(
    problem: &P,
    eta: &SVector<f64, D>,
    t: f64,
    w: &DVector<f64>,
    y: &DVector<f64>,
    mu: SVector<f64, M>,
) -> Result<Evaluation<M>>
where
    P: Problem<D, M>,
{
    let y_norm2 = y.norm_squared();
    if !y_norm2.is_finite() {
        return Err(nonfinite("regressor Y", t));
    }
    let theta = problem.running_cost(eta, &mu, t)?;
    if !theta.is_finite() {
        return Err(nonfinite("running cost Theta", t));
    }
    let residual = theta + w.dot(y);
    if !residual.is_finite() {
        return Err(nonfinite("Bellman residual", t));
    }
    Ok(Evaluation {
        mu,
        theta,
        residual,
        y_norm2,
    })
}

/// [`Error::CostNotSeparable`] unless `ev.theta = r(eta, mu, t)` equals `q + muᵀ R mu`
/// (tolerances [`SEPARABILITY_RELATIVE_TOLERANCE`], [`SEPARABILITY_ABSOLUTE_TOLERANCE`]).
fn check_separable<const M: usize>(
    r: &SMatrix<f64, M, M>,
    time: f64,
    q: f64,
    ev: &Evaluation<M>,
) -> Result<()> {
    let mu_r_mu = ev.mu.dot(&(r * ev.mu));
    let expected = q + mu_r_mu;
    let tol = SEPARABILITY_RELATIVE_TOLERANCE * (q.abs() + mu_r_mu.abs())
        + SEPARABILITY_ABSOLUTE_TOLERANCE;
    if (ev.theta - expected).abs() <= tol {
        Ok(())
    } else {
        Err(Error::CostNotSeparable {
            time,
            expected,
            got: ev.theta,
        })
    }
}

fn nonfinite(what: &str, time: f64) -> Error {
    Error::NonFinite {
        what: what.into(),
        time,
    }
}

impl<B: Basis<D>, const D: usize, const M: usize> Critic<B, D, M> {
    /// A critic for `basis` with the update law `law`, a buffer with `buffer` settings and the
    /// control weight `R` (`M × M`, symmetric positive definite).
    ///
    /// # Errors
    /// As [`LawSettings::validate`] and [`BufferSettings::validate`];
    /// [`Error::InvalidSetting`] if `R` is non-finite or not symmetric, or if
    /// `law.normalise != buffer.normalise`; [`Error::NotPositiveDefinite`] for `R`;
    /// [`Error::DimensionMismatch`] if `D = 0` or `M = 0`.
    pub fn new(
        basis: B,
        law: LawSettings,
        buffer: BufferSettings,
        r: SMatrix<f64, M, M>,
    ) -> Result<Self> {
        if D == 0 || M == 0 {
            return Err(Error::DimensionMismatch {
                what: "dim eta D and inputs M (at least 1)".into(),
                expected: 1,
                got: D.min(M),
            });
        }
        let n = basis.len();
        let law = law.validate(n)?;
        if law.settings.normalise != buffer.normalise {
            return Err(invalid(
                "normalise",
                f64::from(u8::from(law.settings.normalise)),
                "the law and the buffer settings must agree on normalisation \
                 (the buffer weights S and b with it)",
            ));
        }
        let buffer = ExperienceBuffer::new(&buffer, n)?;
        let rd = DMatrix::from_fn(M, M, |i, j| r[(i, j)]);
        if let Some(v) = rd.iter().find(|v| !v.is_finite()) {
            return Err(invalid("R", *v, "non-finite entry"));
        }
        let asym = (&rd - rd.transpose()).norm();
        if asym > 1e-12 * rd.norm() {
            return Err(invalid("R", asym, "must be symmetric (‖R − Rᵀ‖_F shown)"));
        }
        let r_inv_d = crate::care::spd_inverse("R", &rd)?;
        let r_inv = SMatrix::<f64, M, M>::from_fn(|i, j| r_inv_d[(i, j)]);
        let p = buffer.capacity();
        let k_e = law.settings.k_e;
        let simd = Simd::detect();
        Ok(Self {
            basis,
            law,
            r,
            r_inv,
            replay_lambda_max: 0.0,
            ws: Workspace::new(n, D, p),
            cache: SlotCache::new(n, M, p, simd),
            frozen: {
                let mut f = FrozenReplay::new(n);
                f.load(k_e, buffer.s(), buffer.b());
                f
            },
            simd,
            buffer,
            anchor: DVector::zeros(n),
        })
    }

    /// Sets the anchor weights `W_a` of the leakage term ([`LawSettings::leakage`]).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `anchor` is not of length N; [`Error::InvalidSetting`]
    /// for a non-finite entry.
    pub fn set_anchor(&mut self, anchor: &DVector<f64>) -> Result<()> {
        self.check_len("leakage anchor W_a", anchor.len())?;
        if let Some(v) = anchor.iter().find(|v| !v.is_finite()) {
            return Err(invalid("leakage anchor", *v, "must be finite"));
        }
        self.anchor.copy_from(anchor);
        Ok(())
    }

    /// The anchor weights `W_a` of the leakage term.
    #[must_use]
    pub fn anchor(&self) -> &DVector<f64> {
        &self.anchor
    }

    fn check_len(&self, what: &str, got: usize) -> Result<()> {
        let n = self.law.n;
        if got == n {
            Ok(())
        } else {
            Err(Error::DimensionMismatch {
                what: format!("{what} (basis size N)"),
                expected: n,
                got,
            })
        }
    }

    /// The policy `mu = −½ R⁻¹ Gᵀ ∇Phi(eta)ᵀ W` (paper (25)) for a given `G = G(eta)`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `w` is not of length N; [`Error::NonFinite`] if `mu` is
    /// not finite (with `time = NaN`: this function is not told the time).
    pub fn policy(
        &mut self,
        eta: &SVector<f64, D>,
        g: &SMatrix<f64, D, M>,
        w: &DVector<f64>,
    ) -> Result<SVector<f64, M>> {
        self.check_len("weights W", w.len())?;
        let grad = self.basis.jacobian_tr_mul(eta, w, &mut self.ws.jac);
        let mu = -0.5 * (self.r_inv * (g.transpose() * grad));
        if mu.iter().any(|v| !v.is_finite()) {
            return Err(nonfinite("policy mu", f64::NAN));
        }
        Ok(mu)
    }

    /// `mu`, `Θ`, `Θ~`, `|Y|²` at `(eta, t)` under `w`; `Y` is kept ([`Critic::regressor`]).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a wrong `w` length; [`Error::CostUndefined`] with the
    /// problem's data; [`Error::NonFinite`] naming the quantity and `t`.
    pub fn evaluate<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        eta: &SVector<f64, D>,
        t: f64,
        w: &DVector<f64>,
    ) -> Result<Evaluation<M>> {
        self.check_len("weights W", w.len())?;
        eval_point(
            &self.basis,
            &self.r_inv,
            problem,
            eta,
            t,
            w,
            &mut self.ws.jac,
            &mut self.ws.y,
        )
    }

    /// The regressor `Y` of the last [`Critic::evaluate`] / [`Critic::wdot`].
    #[must_use]
    pub fn regressor(&self) -> &DVector<f64> {
        &self.ws.y
    }

    /// `Ẇ` of paper (24) at `(eta, t)` under `w`, into `out` (length N), in the buffer's reading
    /// (\[R5\]). No allocation. Returns the current point's [`Evaluation`].
    ///
    /// # Errors
    /// As [`Critic::evaluate`], for the current point and (Reevaluated) every stored point;
    /// [`Error::DimensionMismatch`] if `out` is not of length N; [`Error::NonFinite`] if `Ẇ`
    /// is not finite.
    pub fn wdot<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        eta: &SVector<f64, D>,
        t: f64,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> Result<Evaluation<M>> {
        self.check_len("W_dot output", out.len())?;
        let ev = self.evaluate(problem, eta, t, w)?;
        let s = &self.law.settings;
        let (k_c, k_e) = (s.k_c, s.k_e);
        let c = -k_c * self.law.weight(ev.y_norm2) * ev.residual;
        for (o, &y) in out.as_mut_slice().iter_mut().zip(self.ws.y.as_slice()) {
            *o = c * y;
        }
        if k_e > 0.0 {
            match self.buffer.replay() {
                Replay::Frozen => self.frozen.add_to(self.simd, w, out),
                Replay::Reevaluated => self.cache.replay_sum(
                    self.buffer.slots(),
                    w,
                    &self.r_inv,
                    k_e,
                    &self.law,
                    out,
                )?,
            }
        }
        let sigma = self.law.settings.leakage;
        if sigma > 0.0 {
            out.axpy(-sigma, w, 1.0);
            out.axpy(sigma, &self.anchor, 1.0);
        }
        self.law.apply_gamma(out, &mut self.ws.tmp);
        if !out.as_slice().iter().fold(true, |ok, v| ok & v.is_finite()) {
            return Err(nonfinite("W_dot", t));
        }
        Ok(ev)
    }

    /// [`Critic::wdot`] computed the straightforward way: dense Jacobian at the current point
    /// and, in `Reevaluated`, a full re-evaluation (Jacobian, `F`, `G`, running cost) of every
    /// stored point under `problem`. The reference implementation the tests compare
    /// [`Critic::wdot`] against (agreement to round-off); not for the hot path.
    ///
    /// # Errors
    /// As [`Critic::wdot`].
    #[doc(hidden)]
    pub fn wdot_reference<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        eta: &SVector<f64, D>,
        t: f64,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> Result<Evaluation<M>> {
        self.check_len("W_dot output", out.len())?;
        self.check_len("weights W", w.len())?;
        let ev = eval_point_reference(
            &self.basis,
            &self.r_inv,
            problem,
            eta,
            t,
            w,
            &mut self.ws.jac,
            &mut self.ws.y,
        )?;
        let s = &self.law.settings;
        let (k_c, k_e) = (s.k_c, s.k_e);
        out.copy_from(&self.ws.y);
        *out *= -k_c * self.law.weight(ev.y_norm2) * ev.residual;
        if k_e > 0.0 {
            match self.buffer.replay() {
                Replay::Frozen => {
                    out.gemv(-k_e, self.buffer.s(), w, 1.0);
                    out.axpy(-k_e, self.buffer.b(), 1.0);
                }
                Replay::Reevaluated => {
                    for slot in self.buffer.slots() {
                        let evl = eval_point_reference(
                            &self.basis,
                            &self.r_inv,
                            problem,
                            &slot.eta,
                            slot.t,
                            w,
                            &mut self.ws.jac,
                            &mut self.ws.y_l,
                        )?;
                        let c = -k_e * self.law.weight(evl.y_norm2) * evl.residual;
                        out.axpy(c, &self.ws.y_l, 1.0);
                    }
                }
            }
        }
        let sigma = self.law.settings.leakage;
        if sigma > 0.0 {
            out.axpy(-sigma, w, 1.0);
            out.axpy(sigma, &self.anchor, 1.0);
        }
        self.law.apply_gamma(out, &mut self.ws.tmp);
        if out.iter().any(|v| !v.is_finite()) {
            return Err(nonfinite("W_dot", t));
        }
        Ok(ev)
    }

    /// Recomputes the rows `Y_l` of the stored slots under `w` into `ws.rows[stored]`, with
    /// their weights; returns the sum of squared residuals.
    fn current_rows_into<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        w: &DVector<f64>,
    ) -> Result<f64> {
        let k = self.buffer.stored();
        let reevaluated = self.buffer.replay() == Replay::Reevaluated;
        if reevaluated {
            return cached_rows_into(
                &mut self.cache,
                &self.law,
                &self.r_inv,
                self.buffer.slots(),
                w,
                &mut self.ws,
            );
        }
        let mut ss = 0.0;
        for (l, slot) in self.buffer.slots().iter().enumerate() {
            let (residual, y_norm2) = {
                let ev = eval_point(
                    &self.basis,
                    &self.r_inv,
                    problem,
                    &slot.eta,
                    slot.t,
                    w,
                    &mut self.ws.jac,
                    &mut self.ws.y_l,
                )?;
                (ev.residual, ev.y_norm2)
            };
            self.ws.rows[k].row_mut(l).tr_copy_from(&self.ws.y_l);
            self.ws.row_weights[l] = self.law.weight(y_norm2);
            ss += residual * residual;
        }
        Ok(ss)
    }

    /// [`Critic::current_rows`] computed the straightforward way (every stored point fully
    /// re-evaluated under `problem`, dense Jacobian); the reference implementation for the
    /// tests. Returns the rows and the sum of the squared residuals.
    ///
    /// # Errors
    /// As [`Critic::current_rows`].
    #[doc(hidden)]
    pub fn current_rows_reference<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        w: &DVector<f64>,
    ) -> Result<(&DMatrix<f64>, f64)> {
        self.check_len("weights W", w.len())?;
        let k = self.buffer.stored();
        let mut ss = 0.0;
        for (l, slot) in self.buffer.slots().iter().enumerate() {
            let ev = eval_point_reference(
                &self.basis,
                &self.r_inv,
                problem,
                &slot.eta,
                slot.t,
                w,
                &mut self.ws.jac,
                &mut self.ws.y_l,
            )?;
            self.ws.rows[k].row_mut(l).tr_copy_from(&self.ws.y_l);
            self.ws.row_weights[l] = self.law.weight(ev.y_norm2);
            ss += ev.residual * ev.residual;
        }
        Ok((&self.ws.rows[k], ss))
    }

    /// Rebuilds the cached data of every stored point (`Reevaluated` reading; module docs)
    /// from `problem`, and checks the cost split at each with the policy under `w`. Needed
    /// only if the problem passed to [`Critic::wdot`] is no longer the one the points were
    /// offered with (e.g. a changed running cost); a no-op in `Frozen`.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a wrong `w` length; [`Error::CostUndefined`],
    /// [`Error::NonFinite`] or [`Error::CostNotSeparable`] at a stored point (the cache is
    /// then partly rebuilt: call again with a valid problem before using the critic).
    pub fn refresh_slot_cache<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        w: &DVector<f64>,
    ) -> Result<()> {
        self.check_len("weights W", w.len())?;
        if self.buffer.replay() != Replay::Reevaluated {
            return Ok(());
        }
        for l in 0..self.buffer.stored() {
            let (eta, t) = {
                let slot = &self.buffer.slots()[l];
                (slot.eta, slot.t)
            };
            let ev = eval_point(
                &self.basis,
                &self.r_inv,
                problem,
                &eta,
                t,
                w,
                &mut self.ws.jac,
                &mut self.ws.y_l,
            )?;
            let q = self
                .cache
                .build(l, &self.basis, problem, &eta, t, &mut self.ws.jac)?;
            check_separable(&self.r, t, q, &ev)?;
        }
        Ok(())
    }

    /// Offers the point `(t, eta)` to the recorder (between integration steps): computes the
    /// candidate's `Y`, `Θ` under `w`; in `Reevaluated` the current rows are computed under `w`
    /// from the cached slot data only as the recorder needs them
    /// ([`ExperienceBuffer::offer_lazy`]: the last slot's row for the novelty test, all rows for
    /// a swap search, none for a schedule), and the candidate's `W`-independent data (`c`, `A`,
    /// `q`, module docs) only when it is stored. When the buffer changed, refreshes `λ_max(S)`
    /// for [`Critic::check_step`]. Outcomes, buffer and cache equal [`Critic::offer_reference`]
    /// bit for bit (tests).
    ///
    /// # Errors
    /// As [`Critic::evaluate`] and [`ExperienceBuffer::offer`]; in `Reevaluated`, for a
    /// candidate about to be stored, [`Error::CostNotSeparable`] if the problem's running cost
    /// there is not `r(eta, 0, t) + muᵀ R mu` with the critic's `R`, and [`Error::NonFinite`] if
    /// its cached data are not finite. On any error nothing is stored.
    pub fn offer<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        t: f64,
        eta: &SVector<f64, D>,
        w: &DVector<f64>,
    ) -> Result<OfferOutcome> {
        self.check_len("weights W", w.len())?;
        let ev = eval_point(
            &self.basis,
            &self.r_inv,
            problem,
            eta,
            t,
            w,
            &mut self.ws.jac,
            &mut self.ws.cand,
        )?;
        let k = self.buffer.stored();
        let outcome = match self.buffer.replay() {
            Replay::Frozen => self.buffer.offer(t, eta, &self.ws.cand, ev.theta, None)?,
            Replay::Reevaluated => {
                // The rows, the candidate's cached data and the cost-split check only when the
                // recorder needs them (RowSource); staged before the buffer changes, so that an
                // error leaves buffer and cache consistent.
                let cand = std::mem::take(&mut self.ws.cand);
                let mut src = CachedRows {
                    basis: &self.basis,
                    law: &self.law,
                    r: &self.r,
                    r_inv: &self.r_inv,
                    problem,
                    cache: &mut self.cache,
                    ws: &mut self.ws,
                    w,
                    t,
                    eta,
                    ev: &ev,
                    rows_of: None,
                };
                let outcome = self.buffer.offer_lazy(t, eta, &cand, ev.theta, &mut src);
                let rows_of = src.rows_of;
                self.ws.cand = cand;
                let outcome = outcome?;
                if let OfferOutcome::Appended(l) | OfferOutcome::Swapped { slot: l } = outcome {
                    self.cache.commit(l);
                    // The power iteration below reads the rows of the slots before the change.
                    if rows_of != Some(k) {
                        cached_rows_into(
                            &mut self.cache,
                            &self.law,
                            &self.r_inv,
                            &self.buffer.slots()[..k],
                            w,
                            &mut self.ws,
                        )?;
                    }
                }
                outcome
            }
        };
        if matches!(
            outcome,
            OfferOutcome::Appended(_) | OfferOutcome::Swapped { .. }
        ) {
            if self.buffer.replay() == Replay::Frozen {
                self.frozen
                    .load(self.law.settings.k_e, self.buffer.s(), self.buffer.b());
            }
            self.refresh_replay_lambda(outcome, k, ev.y_norm2);
        }
        Ok(outcome)
    }

    /// [`Critic::offer`] the straightforward way: the candidate's cached data staged and the
    /// stored rows recomputed at every offer, `λ_max(S)` refreshed after every offer. The
    /// reference the tests compare [`Critic::offer`] against (same outcomes, same buffer and
    /// cache, bit for bit; `λ_max(S)` to the power iteration's tolerance).
    ///
    /// # Errors
    /// As [`Critic::offer`], and [`Error::CostNotSeparable`] also for a candidate that is not
    /// stored.
    #[doc(hidden)]
    pub fn offer_reference<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        t: f64,
        eta: &SVector<f64, D>,
        w: &DVector<f64>,
    ) -> Result<OfferOutcome> {
        self.check_len("weights W", w.len())?;
        let ev = eval_point(
            &self.basis,
            &self.r_inv,
            problem,
            eta,
            t,
            w,
            &mut self.ws.jac,
            &mut self.ws.cand,
        )?;
        let k = self.buffer.stored();
        let outcome = match self.buffer.replay() {
            Replay::Frozen => self.buffer.offer(t, eta, &self.ws.cand, ev.theta, None)?,
            Replay::Reevaluated => {
                // Stage the candidate's W-independent data (and check the cost split) before
                // the buffer changes, so that an error leaves buffer and cache consistent.
                let st = self.cache.staging();
                let q = self
                    .cache
                    .build(st, &self.basis, problem, eta, t, &mut self.ws.jac)?;
                check_separable(&self.r, t, q, &ev)?;
                self.current_rows_into(problem, w)?;
                let outcome =
                    self.buffer
                        .offer(t, eta, &self.ws.cand, ev.theta, Some(&self.ws.rows[k]))?;
                if let OfferOutcome::Appended(l) | OfferOutcome::Swapped { slot: l } = outcome {
                    self.cache.commit(l);
                }
                outcome
            }
        };
        if self.buffer.replay() == Replay::Frozen
            && matches!(
                outcome,
                OfferOutcome::Appended(_) | OfferOutcome::Swapped { .. }
            )
        {
            self.frozen
                .load(self.law.settings.k_e, self.buffer.s(), self.buffer.b());
        }
        self.refresh_replay_lambda(outcome, k, ev.y_norm2);
        Ok(outcome)
    }

    /// Updates the cached `λ_max(S)` after an offer (power iteration, warm-started).
    fn refresh_replay_lambda(&mut self, outcome: OfferOutcome, k_before: usize, cand_norm2: f64) {
        let stored = self.buffer.stored();
        match self.buffer.replay() {
            Replay::Frozen => {
                let s = self.buffer.s();
                self.replay_lambda_max = power_lambda_max(
                    |v, u| u.gemv(1.0, s, v, 0.0),
                    &mut self.ws.pow_v,
                    &mut self.ws.pow_u,
                );
            }
            Replay::Reevaluated => {
                let ws = &mut self.ws;
                ws.rows_full
                    .rows_mut(0, k_before)
                    .copy_from(&ws.rows[k_before]);
                let changed = match outcome {
                    OfferOutcome::Appended(l) => Some(l),
                    OfferOutcome::Swapped { slot } => Some(slot),
                    _ => None,
                };
                if let Some(l) = changed {
                    ws.rows_full.row_mut(l).tr_copy_from(&ws.cand);
                    ws.row_weights[l] = self.law.weight(cand_norm2);
                }
                let rows = ws.rows_full.rows(0, stored);
                let weights = ws.row_weights.rows(0, stored);
                let s = &mut ws.pow_s;
                self.replay_lambda_max = power_lambda_max(
                    |v, u| {
                        let mut sv = s.rows_mut(0, stored);
                        sv.gemv(1.0, &rows, v, 0.0);
                        sv.component_mul_assign(&weights);
                        u.gemv_tr(1.0, &rows, &sv, 0.0);
                    },
                    &mut ws.pow_v,
                    &mut ws.pow_u,
                );
            }
        }
    }

    /// The cached `λ_max(S)` of the replayed term (refreshed at each offer).
    #[must_use]
    pub fn replay_lambda_max(&self) -> f64 {
        self.replay_lambda_max
    }

    /// Checks `dt` against the RK4 stability bound for the current point's `|Y|² = y_norm2`
    /// (module docs: `stiffness = dt λ_max(Γ) (k_c c |Y|² + k_e λ_max(S))`).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] if `dt` is not finite and > 0 or `y_norm2` is negative or not
    /// finite; [`Error::StepTooLarge`] if the bound is exceeded and [`StepCheck::Error`] is set.
    pub fn check_step(&self, dt: f64, y_norm2: f64) -> Result<StepReport> {
        if !dt.is_finite() || dt <= 0.0 {
            return Err(invalid("dt", dt, "must be finite and > 0 (s)"));
        }
        if !y_norm2.is_finite() || y_norm2 < 0.0 {
            return Err(invalid("y_norm2", y_norm2, "must be finite and >= 0"));
        }
        let s = &self.law.settings;
        let bound = RK4_REAL_STABILITY_BOUND;
        if s.step_check == StepCheck::Off {
            return Ok(StepReport {
                dt,
                current: 0.0,
                replay: 0.0,
                stiffness: 0.0,
                bound,
                verdict: StepVerdict::Unchecked,
            });
        }
        let g = self.law.gamma_lambda_max;
        let current = dt * g * s.k_c * self.law.weight(y_norm2) * y_norm2;
        let mut replay = dt * g * s.k_e * self.replay_lambda_max;
        if s.leakage > 0.0 {
            replay += dt * g * s.leakage;
        }
        let stiffness = current + replay;
        let verdict = if stiffness <= bound {
            StepVerdict::Within
        } else if s.step_check == StepCheck::Warn {
            StepVerdict::Exceeded
        } else {
            return Err(Error::StepTooLarge {
                dt,
                stiffness,
                bound,
            });
        };
        Ok(StepReport {
            dt,
            current,
            replay,
            stiffness,
            bound,
            verdict,
        })
    }

    /// RMS of `Θ~_l = Θ_l + wᵀ Y_l` over the stored points, with `Y_l`, `Θ_l` re-evaluated
    /// under `w` at `(eta_l, t_l)`, in either reading (SPEC §7 `hjb_residual_rms`).
    ///
    /// # Errors
    /// [`Error::EmptyBuffer`] if nothing is stored; as [`Critic::evaluate`] otherwise.
    pub fn hjb_residual_rms<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        w: &DVector<f64>,
    ) -> Result<f64> {
        self.check_len("weights W", w.len())?;
        let k = self.buffer.stored();
        if k == 0 {
            return Err(Error::EmptyBuffer {
                what: "hjb_residual_rms".into(),
            });
        }
        let ss = self.current_rows_into(problem, w)?;
        Ok((ss / k as f64).sqrt())
    }

    /// The rows `Y_l` of the stored slots recomputed under `w` (`stored × N`; cold path,
    /// returns a reference into the workspace).
    ///
    /// # Errors
    /// As [`Critic::evaluate`].
    pub fn current_rows<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        w: &DVector<f64>,
    ) -> Result<&DMatrix<f64>> {
        self.check_len("weights W", w.len())?;
        self.current_rows_into(problem, w)?;
        Ok(&self.ws.rows[self.buffer.stored()])
    }

    /// Buffer diagnostics in the critic's reading: recorded rows (`Frozen`) or rows recomputed
    /// under `w` (`Reevaluated`). Cold path.
    ///
    /// # Errors
    /// As [`Critic::evaluate`] and [`ExperienceBuffer::diagnostics`].
    pub fn diagnostics<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        w: &DVector<f64>,
    ) -> Result<BufferDiagnostics> {
        match self.buffer.replay() {
            Replay::Frozen => self.buffer.diagnostics(&self.basis, None),
            Replay::Reevaluated => {
                self.current_rows(problem, w)?;
                let k = self.buffer.stored();
                self.buffer.diagnostics(&self.basis, Some(&self.ws.rows[k]))
            }
        }
    }

    /// [`Critic::diagnostics`]' counts alone ([`ExperienceBuffer::summary`]: stored, ranks,
    /// extreme singular values; no vectors, no null space, no names), in the critic's reading.
    ///
    /// # Errors
    /// As [`Critic::diagnostics`].
    pub fn summary<P: Problem<D, M>>(
        &mut self,
        problem: &P,
        w: &DVector<f64>,
    ) -> Result<BufferSummary> {
        match self.buffer.replay() {
            Replay::Frozen => self.buffer.summary(None),
            Replay::Reevaluated => {
                self.current_rows(problem, w)?;
                let k = self.buffer.stored();
                self.buffer.summary(Some(&self.ws.rows[k]))
            }
        }
    }

    /// The basis.
    #[must_use]
    pub fn basis(&self) -> &B {
        &self.basis
    }
    /// The experience buffer.
    #[must_use]
    pub fn buffer(&self) -> &ExperienceBuffer<D> {
        &self.buffer
    }
    /// The validated law.
    #[must_use]
    pub fn law(&self) -> &ValidLaw {
        &self.law
    }
    /// The control weight `R`.
    #[must_use]
    pub fn r(&self) -> &SMatrix<f64, M, M> {
        &self.r
    }
    /// The replay reading.
    #[must_use]
    pub fn replay(&self) -> Replay {
        self.buffer.replay()
    }
    /// Number of features `N`.
    #[must_use]
    pub fn len(&self) -> usize {
        self.law.n
    }
    /// Whether the basis is empty (never: `new` refuses it).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.law.n == 0
    }
}

/// Largest eigenvalue of a symmetric PSD operator by warm-started power iteration:
/// returns the Rayleigh quotient plus the residual norm `|Sv − ρv|` (a safe side estimate),
/// 0 for the zero operator. `v` keeps the last iterate (warm start for the next call).
fn power_lambda_max<F>(mut apply: F, v: &mut DVector<f64>, u: &mut DVector<f64>) -> f64
where
    F: FnMut(&DVector<f64>, &mut DVector<f64>),
{
    let n = v.len();
    if n == 0 {
        return 0.0;
    }
    let norm = v.norm();
    if !norm.is_finite() || norm <= 0.0 {
        v.fill(1.0 / (n as f64).sqrt());
    } else {
        *v /= norm;
    }
    for it in 0..1000 {
        apply(v, u);
        let rho = v.dot(u);
        let un = u.norm();
        if !un.is_finite() || un <= 0.0 {
            // S v = 0: restart once from the uniform vector, else S = 0 on what we can see.
            if it == 0 {
                v.fill(1.0 / (n as f64).sqrt());
                continue;
            }
            return 0.0;
        }
        // residual |u − ρ v|: bounds |λ − ρ| for the symmetric S. Called only when the buffer
        // changed, so the iteration can afford to converge to it (not just ρ to 1e-10), and
        // up to 1000 iterations (a small gap between the top eigenvalues converges slowly).
        let res2 = (u.norm_squared() - rho * rho).max(0.0);
        let converged = res2 <= 1e-16 * rho * rho;
        v.copy_from(u);
        *v /= un;
        if converged {
            return rho + res2.sqrt();
        }
    }
    apply(v, u);
    let rho = v.dot(u);
    let res2 = (u.norm_squared() - rho * rho).max(0.0);
    rho + res2.sqrt()
}
