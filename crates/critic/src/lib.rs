//! The learning core (SPEC §4, §8, §10): bases with exact Jacobians, the rank-checked
//! experience buffer, the concurrent-learning update law, the CARE and LQR initial weights.
//!
//! The crate knows nothing of robots or funnels: it sees evaluation points only through
//! [`Problem`]. Dimensions: `D` = dim eta (const generic), `M` = inputs (const generic), `N` =
//! number of features (run time, chosen by the basis). Units are the problem's: `eta` in the
//! units of the state, `t` in seconds, the value `V` and the running cost in cost units (per
//! second for the cost rate). Per-step storage is preallocated in [`Workspace`]; the hot path
//! never allocates.

#![deny(clippy::float_cmp)]

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

pub mod basis;
pub mod buffer;
pub mod care;
pub mod error;
pub mod iteration;
mod kernels;
pub mod law;
pub mod projection;
pub use basis::PolynomialBasis;
pub use buffer::{
    regressor_diagnostics, BufferDiagnostics, BufferSettings, BufferSummary, ExperienceBuffer,
    NullDirection, OfferOutcome, RecorderKind, Replay, RowSource, SkipReason, Slot, SwapSearch,
    ValidBufferSettings,
};
pub use care::{care, solve_care, solve_care_with, CareMethod, CareOptions, CareSolution};
pub use error::{Error, Field, Result};
pub use iteration::{
    evaluate_policy, policy_iteration, CertifyAgainst, EvaluationPoint, PolicyEvaluation,
    PolicyIterationSettings,
};
pub use law::{
    Critic, Evaluation, GammaSpec, LawRule, LawSettings, StepCheck, StepReport, StepVerdict,
    ValidLaw, Workspace,
};
pub use projection::{paper_projection, project_quadratic, Projection};

/// Why a running cost could not be evaluated (a barrier crossed): data of the first offending
/// component, 1-based.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostUndefined {
    /// 1-based component index (the problem's own numbering, e.g. e3 → 3; reference → n + i).
    pub index: usize,
    /// Time in seconds.
    pub time: f64,
    /// Signed value of the component.
    pub value: f64,
    /// The bound it reached.
    pub bound: f64,
}

/// What the critic needs of a regulation problem `etadot = F(eta) + G(eta) mu`.
pub trait Problem<const D: usize, const M: usize> {
    /// Drift `F(eta)` at time `t` (s).
    fn drift(&self, eta: &SVector<f64, D>, t: f64) -> SVector<f64, D>;
    /// Input matrix `G(eta)` (D × M).
    fn input_matrix(&self, eta: &SVector<f64, D>, t: f64) -> SMatrix<f64, D, M>;
    /// Running cost `r(eta, mu, t)` (state penalty + `mu^T R mu`).
    fn running_cost(
        &self,
        eta: &SVector<f64, D>,
        mu: &SVector<f64, M>,
        t: f64,
    ) -> std::result::Result<f64, CostUndefined>;
    /// The state part `q(eta, t) = r(eta, 0, t)` of the running cost. The critic assumes
    /// `r(eta, mu, t) = q(eta, t) + muᵀ R mu` with its own `R` (the policy of paper (25) is
    /// derived from that form) and, in the `Reevaluated` reading, caches `q` of every stored
    /// point; it checks the split at every insertion ([`Error::CostNotSeparable`]).
    ///
    /// Provided: `running_cost(eta, 0, t)`. Override it only when `q` is cheaper to evaluate
    /// directly.
    ///
    /// # Errors
    /// As [`Problem::running_cost`].
    fn state_cost(&self, eta: &SVector<f64, D>, t: f64) -> std::result::Result<f64, CostUndefined> {
        self.running_cost(eta, &SVector::<f64, M>::zeros(), t)
    }
}

/// A value-function basis: `N` features and their exact Jacobian.
pub trait Basis<const D: usize> {
    /// Number of features `N`.
    fn len(&self) -> usize;
    /// Whether the basis has no features.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Human-readable name of feature `i` (0-based), e.g. `"eta1^2*eta5^2"`.
    fn name(&self, i: usize) -> String;
    /// `Phi(eta)` into `phi` (length N).
    fn eval(&self, eta: &SVector<f64, D>, phi: &mut DVector<f64>);
    /// `dPhi/deta` into `jac` (N × D), every entry written.
    fn jacobian(&self, eta: &SVector<f64, D>, jac: &mut DMatrix<f64>);
    /// `y = ∇Phi(eta) v` (length N; the regressor `Y` for `v = etadot`).
    ///
    /// Provided: forms the dense Jacobian in the scratch `jac` (N × D, resized if needed) and
    /// multiplies. A basis with a sparse Jacobian overrides it to skip the dense matrix
    /// ([`PolynomialBasis`] does; it leaves `jac` untouched). `y` is resized to N if needed
    /// (this allocates; hot-path callers pass storage of the right size).
    fn jacobian_mul(
        &self,
        eta: &SVector<f64, D>,
        v: &SVector<f64, D>,
        jac: &mut DMatrix<f64>,
        y: &mut DVector<f64>,
    ) {
        self.jacobian(eta, jac);
        if y.len() != jac.nrows() {
            *y = DVector::zeros(jac.nrows());
        }
        y.gemv(1.0, jac, v, 0.0);
    }
    /// `∇Phi(eta)ᵀ w` (length D; the value gradient `∂V/∂eta` for `V = wᵀ Phi`). `w` has length
    /// N.
    ///
    /// Provided: forms the dense Jacobian in the scratch `jac` (as [`Basis::jacobian_mul`]).
    fn jacobian_tr_mul(
        &self,
        eta: &SVector<f64, D>,
        w: &DVector<f64>,
        jac: &mut DMatrix<f64>,
    ) -> SVector<f64, D> {
        self.jacobian(eta, jac);
        let mut grad = SVector::<f64, D>::zeros();
        for d in 0..D {
            grad[d] = jac.column(d).dot(w);
        }
        grad
    }
    /// Evaluates the Jacobian at `eta` once into the scratch `jac` for several products at
    /// that point ([`Basis::prepared_mul`], [`Basis::prepared_tr_mul`]); `jac` is then in the
    /// basis' own layout (opaque to the caller) and is resized to N × D if needed (allocates).
    ///
    /// Provided: the dense Jacobian ([`Basis::jacobian`]). A basis with a sparse Jacobian
    /// stores only its non-zeros ([`PolynomialBasis`] does).
    fn prepare(&self, eta: &SVector<f64, D>, jac: &mut DMatrix<f64>) {
        self.jacobian(eta, jac);
    }
    /// `y = ∇Phi v` from a `jac` written by [`Basis::prepare`]; equal to round-off to
    /// [`Basis::jacobian_mul`] at the prepared point (the provided one bit for bit). `y` is resized to N if needed.
    ///
    /// Provided: the dense product (as the provided [`Basis::jacobian_mul`]).
    fn prepared_mul(&self, jac: &DMatrix<f64>, v: &SVector<f64, D>, y: &mut DVector<f64>) {
        if y.len() != jac.nrows() {
            *y = DVector::zeros(jac.nrows());
        }
        y.gemv(1.0, jac, v, 0.0);
    }
    /// `∇Phiᵀ w` from a `jac` written by [`Basis::prepare`]; equal to round-off to
    /// [`Basis::jacobian_tr_mul`] at the prepared point (the provided one bit for bit).
    ///
    /// Provided: the dense product (as the provided [`Basis::jacobian_tr_mul`]).
    fn prepared_tr_mul(&self, jac: &DMatrix<f64>, w: &DVector<f64>) -> SVector<f64, D> {
        let mut grad = SVector::<f64, D>::zeros();
        for d in 0..D {
            grad[d] = jac.column(d).dot(w);
        }
        grad
    }
}

// To be implemented (signatures are the contract; `Error`/`Result` are the crate's thiserror enum):
//
// basis.rs:  pub struct PolynomialBasis<const D: usize> { exponents: Vec<[u8; D]> or Vec<Vec<u32>>, scale: Vec<f64>, names }
//   PolynomialBasis::new(exponents: Vec<[u32; D]>, scales: Vec<f64>) -> Result<Self>
//   PolynomialBasis::<8>::paper() (SPEC §4 order, 1/2 factor and the 2's); impl Basis<D>
//   PolynomialBasis::quadratic() (all x_i x_j, i <= j, the §8 W* ordering [x1², x1x2, ..., x2², ...])
//
// buffer.rs: pub enum Replay { Frozen, Reevaluated } (serde, snake_case)
//   pub enum RecorderKind { SvMax { eps_new: f64 }, SvMaxRank { rank: usize, eps_new: f64 }, Schedule { period: f64 } } (serde)
//   pub struct BufferSettings { capacity: usize, recorder: RecorderKind, replay: Replay, rank_tolerance: Option<f64> } -> validate
//   pub struct ExperienceBuffer<const D: usize> { .. }  slots store (eta_l, t_l, Y_l, Theta_l);
//     Frozen keeps S = sum Y Y^T, b = sum Y Theta (with normalisation weights when the law normalises)
//   offer(&mut self, t, eta, y: &DVector, theta: f64, current_rows: Option<&DMatrix>) -> Result<OfferOutcome>
//     OfferOutcome { Appended(slot), Swapped { slot }, Kept (swap did not improve), Skipped(SkipReason) }
//   stored(), capacity(), slots(), swaps(), refused_nonfinite(), diagnostics(&self, basis names) -> BufferDiagnostics
//   pub struct BufferDiagnostics { stored, rank_b, rank_bbt, required_rank, sigma_min, sigma_max,
//     condition, rank_tolerance, null_space: Vec<NullDirection> }   NullDirection { terms: Vec<(f64, String)> , Display }
//   plain SVD swap search kept as `offer_plain` / oracle; fast one via Gram matrix eigenvalues (faer)
//
// law.rs: pub struct LawSettings { k_c, k_e, gamma: GammaSpec (Identity{scale} | Diagonal(Vec) | Full(Vec<Vec>)), normalise: bool }
//   pub struct Critic<B: Basis<D>, const D: usize, const M: usize> { basis, law, buffer, r_inv, workspace }
//     Critic::new(basis, law: LawSettings, buffer: BufferSettings, r: SMatrix<f64, M, M>) -> Result<Self>
//     policy(&mut self, eta, g: &SMatrix<D, M>, w: &DVector) -> SVector<f64, M>   // -1/2 R^-1 G^T dPhi^T W
//     evaluate(&mut self, problem, eta, t, w) -> Result<Evaluation { mu, theta, residual, y_norm2 }> (Y kept in workspace)
//     wdot(&mut self, problem, eta, t, w, out: &mut DVector) -> Result<()>     // both readings
//     offer(&mut self, problem, t, eta, w) -> Result<OfferOutcome>            // recorder, between steps
//     check_step(&self, dt, y_norm2) -> Result<()>   // StepTooLarge { dt, stiffness, bound: 2.785 }
//     hjb_residual_rms(&mut self, problem, w) -> Result<f64>
//
// care.rs: pub fn care(a: &DMatrix, b: &DMatrix, q: &DMatrix, r: &DMatrix) -> Result<DMatrix>  (stabilising P)
// projection.rs: pub fn project_quadratic<B: Basis<D>>(basis, p: &DMatrix (n×n, on e = eta[..n]), samples: &[SVector<f64, D>]) -> Result<DVector>
//   pub fn paper_projection(p: &SMatrix<f64, 4, 4>) -> DVector<f64>   // SPEC §10 rule, 23 weights
