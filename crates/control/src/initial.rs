//! Initial critic weights, SPEC §10 \[R7\]: the projected LQR value.
//!
//! Linearise the error dynamics at `x = x_r = 0` (`A = ∂f/∂x(0)`, `B = g(0)`), solve the CARE
//! `AᵀP + PA − PBR⁻¹BᵀP + Q = 0` for the stabilising `P` ([`critic::care()`]), and project
//! `V = eᵀPe` on the basis by the rule the builder of the controller chose
//! ([`LqrProjection`]): by default least squares over sampled points near the reference
//! ([`critic::project_quadratic`]), the general method for any basis and reference; for the
//! paper's basis on the paper's reference, the closed rule of SPEC §10 it names
//! ([`critic::paper_projection`]: `W1 = 2P11, W2 = 2P22, W3..W6 = 2P13, 2P14, 2P23, 2P24,
//! W17 = W19 = 2P33, W21 = W23 = 2P44`, using `x_r2² + x_r4² = 1` on the reference), which
//! [`crate::ManipulatorController::paper`] and the paper's suites choose.
//!
//! # The LQR start designed for the PP cost ([`InitialWeights::LqrPp`])
//!
//! SPEC §10's start uses `Q = 8 I`, a weight unrelated to the cost being minimised. The
//! prescribed-performance state cost is `q(e, t) = Σ_i −k_i ln(1 − e_i² / b_i(t)²) + h(x_r, t)`
//! with the funnel bound `b_i(t) = alpha_i rho_i(t)`. At `e = 0` it is smooth with
//! `∂q/∂e = 0` and `½ ∂²q/∂e_i∂e_j = δ_ij k_i / b_i(t)²` (from `−ln(1 − s) = s + s²/2 + …`,
//! `s = e_i² / b_i²`), so
//!
//! ```text
//! q(e, t) = h(x_r, t) + eᵀ Q(t) e + O(|e|⁴),   Q(t) = diag(k_i / (alpha_i rho_i(t))²).
//! ```
//!
//! The `e`-free term `h` changes no policy. The LQR of the linearisation at the origin with
//! this `Q(t_d)` and the cost's own `R` is therefore the optimal policy of the PP problem to
//! second order in `e`, near `x = x_r = 0`, with the funnel frozen at `t_d`. At `t_d = 0`
//! (the start, where the error is largest) the paper's PPF gives `Q = diag(22.8, 4.38, 14.6,
//! 14.6)`; as `rho` shrinks `Q` grows like `1 / rho(t)²` (at `rho_inf`: 400 times larger), so a
//! later `t_d` gives a stiffer policy.

use critic::Basis;
use dynamics::{ControlAffine, LinearSystem, Manipulator, Reference};
use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use crate::error::{Error, Result};
use crate::settings::{InitialWeights, ValidSettings};

/// Finite-difference step of the default linearisation (units of `x` and `u`).
pub const LINEARISE_STEP: f64 = 1e-5;

/// A plant whose linearisation at the origin (`x = 0`, `u = 0`) is known, for the LQR initial
/// weights. The provided method is the central difference of [`dynamics::linearise`]; plants
/// with an analytic linearisation override it (`impl Linearise<N, M> for MyPlant {}` takes
/// the default).
pub trait Linearise<const N: usize, const M: usize>: ControlAffine<N, M> {
    /// `(A, B) = (∂xdot/∂x, ∂xdot/∂u)` at `x = 0`, `u = 0`.
    ///
    /// # Errors
    /// [`Error::Dynamics`] from the finite difference.
    fn linearisation_at_origin(&self) -> Result<(SMatrix<f64, N, N>, SMatrix<f64, N, M>)>
    where
        Self: Sized,
    {
        Ok(dynamics::linearise(
            self,
            &SVector::zeros(),
            &SVector::zeros(),
            LINEARISE_STEP,
        )?)
    }
}

impl Linearise<4, 2> for Manipulator {
    /// The analytic `A = [[0, I], [0, −M0⁻¹(F_d + diag(f_s))]]`, `B = [0; M0⁻¹]`.
    fn linearisation_at_origin(&self) -> Result<(SMatrix<f64, 4, 4>, SMatrix<f64, 4, 2>)> {
        Ok(self.linearisation_at_rest())
    }
}

impl<const N: usize, const M: usize> Linearise<N, M> for LinearSystem<N, M> {
    fn linearisation_at_origin(&self) -> Result<(SMatrix<f64, N, N>, SMatrix<f64, N, M>)> {
        Ok((*self.a(), *self.b()))
    }
}

/// How the LQR value `V = eᵀPe` is projected on the basis to give `W0` (SPEC §10 \[R7\]),
/// chosen by whoever builds the controller ([`crate::Controller::with_lqr_projection`];
/// [`crate::Controller::new`] takes the default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LqrProjection {
    /// The general method, for any basis and reference: the minimum-norm least-squares fit
    /// of `V` over [`projection_samples`] near the reference ([`critic::project_quadratic`]).
    #[default]
    LeastSquares,
    /// The paper's closed rule ([`critic::paper_projection`], SPEC §10): `W1 = 2P11`,
    /// `W2 = 2P22`, `W3..W6 = 2P13, 2P14, 2P23, 2P24`, `W17 = W19 = 2P33`, `W21 = W23 = 2P44`,
    /// all others 0. It reads the weights as the paper's 23 features in the paper's order
    /// ([`critic::PolynomialBasis::paper`]) and uses `x_r2² + x_r4² = 1`, which holds on the
    /// paper's reference ([`dynamics::PaperReference`]): with that basis and reference it is
    /// exact on the reference for the representable part of `V`, and gives the same values
    /// there as least squares with other weights (the basis is rank deficient on the
    /// reference; module docs of [`critic::projection`]). Only 4 states and 23 features are
    /// accepted; that the features are the paper's is the caller's choice, not checked.
    PaperRule,
}

/// Number of sample points of the least-squares projection.
pub const PROJECTION_SAMPLES: usize = 2000;
/// Amplitude of the sampled errors of the least-squares projection (units of `e`).
pub const PROJECTION_ERROR_SCALE: f64 = 0.1;

/// Sample points `eta = [e; x_r(t)]` of the least-squares projection: `t` uniform on
/// `[0, span]`, `e` from a Halton sequence on `[−s, s]^N` (`s` = [`PROJECTION_ERROR_SCALE`]).
/// Deterministic.
pub fn projection_samples<const N: usize, const D: usize, R: Reference<N>>(
    reference: &R,
    span: f64,
) -> Vec<SVector<f64, D>> {
    const PRIMES: [u32; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];
    let halton = |mut k: u32, base: u32| {
        let (mut f, mut r) = (1.0, 0.0);
        while k > 0 {
            f /= f64::from(base);
            r += f * f64::from(k % base);
            k /= base;
        }
        r
    };
    (0..PROJECTION_SAMPLES)
        .map(|k| {
            let t = span * k as f64 / (PROJECTION_SAMPLES - 1) as f64;
            let x_r = reference.x_r(t);
            let mut e = SVector::<f64, N>::zeros();
            for i0 in 0..N {
                let base = PRIMES[i0 % PRIMES.len()];
                let u = halton(k as u32 + 1, base);
                e[i0] = PROJECTION_ERROR_SCALE * (2.0 * u - 1.0);
            }
            crate::problem::stack::<N, D>(&e, &x_r)
        })
        .collect()
}

/// The stabilising CARE solution `P` of the linearisation `(a, b)` with weights `q`, `r`.
///
/// # Errors
/// [`Error::Critic`] from the CARE solver (no stabilising solution, ...).
pub fn lqr_value<const N: usize, const M: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, M>,
    q: &SMatrix<f64, N, N>,
    r: &SMatrix<f64, M, M>,
) -> Result<SMatrix<f64, N, N>> {
    let to_d = |m: &[f64], rows: usize, cols: usize| DMatrix::from_column_slice(rows, cols, m);
    let p = critic::care(
        &to_d(a.as_slice(), N, N),
        &to_d(b.as_slice(), N, M),
        &to_d(q.as_slice(), N, N),
        &to_d(r.as_slice(), M, M),
    )?;
    if p.nrows() != N || p.ncols() != N {
        return Err(Error::DimensionMismatch {
            what: "CARE solution".into(),
            field: None,
            expected: N,
            got: p.nrows(),
        });
    }
    Ok(SMatrix::<f64, N, N>::from_fn(|i, j| p[(i, j)]))
}

/// The weights `Q_ii = k_i / (alpha_i rho_i(t))^2` of the LQR-PP start are finite, positive and
/// within 1e12 of each other: a zero `k_i` leaves a mode unweighted (the Hamiltonian then has an
/// eigenvalue on the imaginary axis), a tiny `alpha_i` overflows `Q_ii`, and weights 1e300 apart
/// have no numerically stabilising CARE solution (found by xtask's generated bad inputs).
fn check_pp_weights<const N: usize>(q: &SMatrix<f64, N, N>) -> Result<()> {
    let name = |i: usize| {
        let i = i + 1;
        format!("initial_weights.lqr_pp: Q[{i}] = k[{i}] / (alpha[{i}] rho[{i}](t))^2")
    };
    let reason = "the PP cost's quadratic approximation must give finite, positive LQR weights within 1e12 of each other (choose k, alpha and rho accordingly, or use the `lqr` start)";
    if let Some(i) = (0..N).find(|&i| !q[(i, i)].is_finite()) {
        return Err(crate::error::invalid(name(i), q[(i, i)], reason));
    }
    let largest = (0..N).map(|i| q[(i, i)]).fold(0.0, f64::max);
    if let Some(i) = (0..N).find(|&i| !(q[(i, i)] > 0.0 && q[(i, i)] >= 1e-12 * largest)) {
        return Err(crate::error::invalid(name(i), q[(i, i)], reason));
    }
    Ok(())
}

/// The LQR design behind an initial policy: `(Q, P)` with `P` the stabilising CARE solution
/// of the plant's linearisation at the origin with state weight `Q` and the cost's `R`.
/// `Q = diag(q)` for [`InitialWeights::Lqr`]; for [`InitialWeights::LqrPp`] the quadratic
/// approximation of the running cost at `e = 0`, `t = design_time`
/// ([`crate::RunningCost::quadratic_approximation`]). `None` for the other starts.
///
/// # Errors
/// As [`lqr_value`] and [`Linearise::linearisation_at_origin`].
pub fn lqr_design<S: Linearise<N, M>, const N: usize, const M: usize>(
    plant: &S,
    valid: &ValidSettings<N, M>,
) -> Result<Option<(SMatrix<f64, N, N>, SMatrix<f64, N, N>)>> {
    let q = match &valid.settings().initial_weights {
        InitialWeights::Lqr { q } => {
            SMatrix::<f64, N, N>::from_diagonal(&SVector::from_column_slice(q))
        }
        InitialWeights::LqrPp { design_time } => {
            let q = valid.cost().quadratic_approximation(*design_time);
            check_pp_weights(&q)?;
            q
        }
        InitialWeights::Zero | InitialWeights::Given(_) => return Ok(None),
    };
    let (a, b) = plant.linearisation_at_origin()?;
    let p = lqr_value(&a, &b, &q, valid.r())?;
    Ok(Some((q, p)))
}

/// Projects `V = eᵀ P e` on `basis` by `rule`: least squares over [`projection_samples`]
/// (reference on `[0, span]` s), or the paper's closed rule.
///
/// # Errors
/// [`Error::Critic`] from the least-squares projection; [`Error::DimensionMismatch`] for
/// [`LqrProjection::PaperRule`] unless `N = 4` and the basis has the paper's 23 features.
pub fn project_value<B: Basis<D>, R: Reference<N>, const N: usize, const D: usize>(
    basis: &B,
    reference: &R,
    p: &SMatrix<f64, N, N>,
    span: f64,
    rule: LqrProjection,
) -> Result<DVector<f64>> {
    match rule {
        LqrProjection::PaperRule => {
            let mismatch = |what: &str, expected, got| Error::DimensionMismatch {
                what: format!("{what} of the paper's projection rule (LqrProjection::PaperRule)"),
                field: None,
                expected,
                got,
            };
            if N != 4 {
                return Err(mismatch("states", 4, N));
            }
            if basis.len() != critic::projection::PAPER_N {
                return Err(mismatch(
                    "basis features",
                    critic::projection::PAPER_N,
                    basis.len(),
                ));
            }
            let p4 = SMatrix::<f64, 4, 4>::from_fn(|i, j| p[(i, j)]);
            Ok(critic::paper_projection(&p4))
        }
        LqrProjection::LeastSquares => {
            let samples = projection_samples::<N, D, R>(reference, span);
            let pd = DMatrix::from_column_slice(N, N, p.as_slice());
            Ok(critic::project_quadratic(basis, &pd, &samples)?)
        }
    }
}
