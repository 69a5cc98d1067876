//! Projection of a quadratic value `eᵀ P e` onto a value basis: the initial weights
//! `W0` of SPEC §10 **\[R7\]**.
//!
//! # General method: least squares over sample points
//!
//! Given sample points `eta_1 … eta_S` (the caller's choice: points of the reference manifold
//! for a tracking problem), find `W` minimising `Σ_s (Wᵀ Phi(eta_s) − e_sᵀ P e_s)²`, with
//! `e_s = eta_s[..n]` (the error part, `n = dim P`). With `A` the `S × N` matrix of rows
//! `Phi(eta_s)ᵀ` and `v` the values, the solution is `W = A⁺ v`.
//!
//! **Rank deficiency is the normal case, so the minimum-norm solution is returned with its
//! rank.** The paper's basis has exact linear relations on the reference manifold (e.g.
//! `η1² = η1²η6² + η1²η8²` when `x_r2² + x_r4² = 1`), so `A` is structurally rank deficient
//! there (SPEC §4) and "error if rank-deficient" would reject the very case the projection
//! exists for. Every weight vector in `A⁺v + null(A)` gives the same values at the samples; the
//! minimum-norm one is unique and deterministic. The numerical rank uses the tolerance of the
//! buffer diagnostics (SPEC §4): singular values `σ_i > max(S, N) · eps · σ_max` count. The
//! rank, singular values and the RMS fit residual are reported in [`Projection`]; a caller who
//! needs a full-rank fit checks `rank == n_features`.
//!
//! # The paper's named rule ([`paper_projection`])
//!
//! For the paper's basis (SPEC §4, 1-based indices, all features multiplied by ½:
//! `φ1 = ½η1²`, `φ2 = ½η2²`, `φ3..φ6 = η1η3, η1η4, η2η3, η2η4`, `φ7 = ½η1²η2²`, then
//! `φ(8 + 4(i−1) + (j−5)) = ½ηi²ηj²` for `i = 1..4`, `j = 5..8`):
//!
//! ```text
//! eᵀPe = P11 e1² + P22 e2² + 2P13 e1e3 + 2P14 e1e4 + 2P23 e2e3 + 2P24 e2e4
//!      + P33 e3² + P44 e4² + [2P12 e1e2 + 2P34 e3e4  — not in the span, dropped]
//! ```
//!
//! so `W1 = 2P11`, `W2 = 2P22`, `W3..W6 = 2P13, 2P14, 2P23, 2P24`. The basis has no `e3²`,
//! `e4²`; on the reference `x_r2² + x_r4² = η6² + η8² = 1`, hence
//! `P33 e3² = P33 η3²(η6² + η8²) = 2P33 (φ17 + φ19)` with `φ17 = ½η3²η6²`, `φ19 = ½η3²η8²`:
//! `W17 = W19 = 2P33`, and likewise `W21 = W23 = 2P44` (`φ21 = ½η4²η6²`, `φ23 = ½η4²η8²`).
//! All other weights are 0. This rule is exact on the manifold for the representable part
//! (`P12 = P34 = 0`); the least-squares projection then gives the same values at every manifold
//! point (tested), though not the same weights: it is the minimum-norm member of the same
//! affine family.

use faer::Mat;
use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use crate::care::to_faer;
use crate::error::{Error, Result};
use crate::Basis;

/// Number of weights of the paper's basis.
pub const PAPER_N: usize = 23;

/// A least-squares projection with its numerical rank.
#[derive(Debug, Clone, PartialEq)]
pub struct Projection {
    /// The minimum-norm least-squares weights (length N).
    pub weights: DVector<f64>,
    /// Numerical rank of the `S × N` sample matrix.
    pub rank: usize,
    /// `N`.
    pub n_features: usize,
    /// Singular values of the sample matrix, non-increasing.
    pub singular_values: Vec<f64>,
    /// The rank tolerance used, `max(S, N) · eps · σ_max`.
    pub tolerance: f64,
    /// RMS of `Wᵀ Phi(eta_s) − v_s` over the samples.
    pub residual_rms: f64,
    /// RMS of the target values `v_s` (to read `residual_rms` relatively).
    pub value_rms: f64,
}

/// Minimum-norm least-squares projection of `V(eta) = eᵀ P e`, `e = eta[..n]`, `n = dim P`,
/// onto `basis` over `samples` (weights only; see [`project_quadratic_detailed`]).
///
/// # Errors
/// As [`project_quadratic_detailed`].
pub fn project_quadratic<B: Basis<D>, const D: usize>(
    basis: &B,
    p: &DMatrix<f64>,
    samples: &[SVector<f64, D>],
) -> Result<DVector<f64>> {
    project_quadratic_detailed(basis, p, samples).map(|pr| pr.weights)
}

/// Minimum-norm least-squares projection of `eᵀ P e` with rank and residual (module docs).
///
/// # Errors
/// [`Error::DimensionMismatch`] if `P` is not square or larger than `D`;
/// [`Error::InvalidSetting`] if `P` has a non-finite entry, `samples` is empty or has a
/// non-finite point, or the basis is empty or vanishes at every sample;
/// [`Error::Decomposition`] if the SVD fails.
pub fn project_quadratic_detailed<B: Basis<D>, const D: usize>(
    basis: &B,
    p: &DMatrix<f64>,
    samples: &[SVector<f64, D>],
) -> Result<Projection> {
    let n = p.nrows();
    if p.ncols() != n {
        return Err(Error::DimensionMismatch {
            what: "P (square)".into(),
            expected: n,
            got: p.ncols(),
        });
    }
    if n == 0 || n > D {
        return Err(Error::DimensionMismatch {
            what: format!("P size (1 ..= dim eta = {D})"),
            expected: D,
            got: n,
        });
    }
    if let Some(v) = p.iter().find(|v| !v.is_finite()) {
        return Err(Error::InvalidSetting {
            name: "P".into(),
            field: None,
            value: *v,
            reason: "non-finite entry".into(),
        });
    }
    let values: Vec<f64> = samples
        .iter()
        .map(|eta| {
            let e = eta.rows(0, n);
            (e.transpose() * p * e)[(0, 0)]
        })
        .collect();
    project_values(basis, samples, &values)
}

/// Minimum-norm least-squares fit `Wᵀ Phi(eta_s) ≈ values[s]` (any target value).
///
/// # Errors
/// [`Error::DimensionMismatch`] if `values` and `samples` differ in length;
/// [`Error::InvalidSetting`] for empty or non-finite samples/values, an empty basis, or a basis
/// that vanishes at every sample; [`Error::Decomposition`] if the SVD fails.
pub fn project_values<B: Basis<D>, const D: usize>(
    basis: &B,
    samples: &[SVector<f64, D>],
    values: &[f64],
) -> Result<Projection> {
    let nf = basis.len();
    let s = samples.len();
    if nf == 0 {
        return Err(Error::InvalidSetting {
            name: "basis".into(),
            field: None,
            value: 0.0,
            reason: "the basis has no features".into(),
        });
    }
    if s == 0 {
        return Err(Error::InvalidSetting {
            name: "samples".into(),
            field: None,
            value: 0.0,
            reason: "at least one sample point is needed".into(),
        });
    }
    if values.len() != s {
        return Err(Error::DimensionMismatch {
            what: "values (one per sample)".into(),
            expected: s,
            got: values.len(),
        });
    }
    let mut a = DMatrix::<f64>::zeros(s, nf);
    let mut phi = DVector::<f64>::zeros(nf);
    for (k, eta) in samples.iter().enumerate() {
        if let Some(v) = eta
            .iter()
            .chain(std::iter::once(&values[k]))
            .find(|v| !v.is_finite())
        {
            return Err(Error::InvalidSetting {
                name: format!("samples[{k}]"),
                field: None,
                value: *v,
                reason: "non-finite sample point or value".into(),
            });
        }
        basis.eval(eta, &mut phi);
        a.row_mut(k).tr_copy_from(&phi);
    }
    let fa = to_faer(&a);
    let svd = fa.thin_svd().map_err(|e| Error::Decomposition {
        what: format!("SVD of the projection sample matrix: {e:?}"),
    })?;
    let sv: Vec<f64> = (0..s.min(nf)).map(|i| svd.S().column_vector()[i]).collect();
    let smax = sv.first().copied().unwrap_or(0.0);
    if smax.is_nan() || smax <= 0.0 {
        return Err(Error::InvalidSetting {
            name: "samples".into(),
            field: None,
            value: smax,
            reason: "the basis vanishes at every sample point".into(),
        });
    }
    let tolerance = (s.max(nf) as f64) * f64::EPSILON * smax;
    let rank = sv.iter().filter(|&&x| x > tolerance).count();
    // W = V Σ⁺ Uᵀ v over the retained singular triplets.
    let u = svd.U();
    let v = svd.V();
    let mut coef = Mat::<f64>::zeros(rank, 1);
    for i in 0..rank {
        let mut dot = 0.0;
        for (k, val) in values.iter().enumerate() {
            dot += u[(k, i)] * val;
        }
        coef[(i, 0)] = dot / sv[i];
    }
    let weights = DVector::from_fn(nf, |j, _| (0..rank).map(|i| v[(j, i)] * coef[(i, 0)]).sum());
    let fitted = &a * &weights;
    let residual_rms = (fitted
        .iter()
        .zip(values)
        .map(|(f, v)| (f - v).powi(2))
        .sum::<f64>()
        / s as f64)
        .sqrt();
    let value_rms = (values.iter().map(|v| v * v).sum::<f64>() / s as f64).sqrt();
    Ok(Projection {
        weights,
        rank,
        n_features: nf,
        singular_values: sv,
        tolerance,
        residual_rms,
        value_rms,
    })
}

/// `count` deterministic generic points of `[−1, 1]^D` (a low-discrepancy golden-ratio
/// sequence, the same on every machine): no polynomial relation of low degree holds on them,
/// so a projection over them is full rank when the basis is linearly independent as functions.
#[must_use]
pub fn generic_points<const D: usize>(count: usize) -> Vec<SVector<f64, D>> {
    (0..count)
        .map(|k| {
            SVector::<f64, D>::from_fn(|i, _| {
                let f =
                    ((k * (2 * i + 3)) as f64 * 0.618_033_988_749_894_9 + 0.1 * i as f64).fract();
                2.0 * f - 1.0
            })
        })
        .collect()
}

/// Relative fit residual below which [`project_quadratic_exact`] calls a projection exact.
pub const EXACT_PROJECTION_TOLERANCE: f64 = 1e-10;

/// The weights `W*` with `W*ᵀ Phi(eta) = eᵀ P e` for every `eta` (`e = eta[..n]`,
/// `n = dim P`): the least-squares projection ([`project_quadratic_detailed`]) over
/// `4 · len(basis)` [`generic_points`] of the whole space (not of a reference manifold), which
/// is exact and unique exactly when the basis expresses `eᵀ P e` and its features are linearly
/// independent. This is the known answer of a linear-quadratic problem (SPEC §8).
///
/// # Errors
/// As [`project_quadratic_detailed`]; [`Error::NotRepresentable`] when the fit is not of full
/// rank (the weights are not unique) or its RMS residual exceeds
/// [`EXACT_PROJECTION_TOLERANCE`] times the RMS value (the basis cannot express `eᵀ P e`).
pub fn project_quadratic_exact<B: Basis<D>, const D: usize>(
    basis: &B,
    p: &DMatrix<f64>,
) -> Result<Projection> {
    let proj = project_quadratic_detailed(basis, p, &generic_points::<D>(4 * basis.len()))?;
    if proj.rank != proj.n_features
        || proj.residual_rms.is_nan()
        || proj.residual_rms > EXACT_PROJECTION_TOLERANCE * proj.value_rms
    {
        return Err(Error::NotRepresentable {
            rank: proj.rank,
            features: proj.n_features,
            residual_rms: proj.residual_rms,
            value_rms: proj.value_rms,
        });
    }
    Ok(proj)
}

/// The named projection rule of SPEC §10 for the paper's basis (module docs): 23 weights,
/// `W1 = 2P11`, `W2 = 2P22`, `W3..W6 = 2P13, 2P14, 2P23, 2P24`, `W17 = W19 = 2P33`,
/// `W21 = W23 = 2P44` (1-based), all others 0. Only the symmetric part of `P` is used
/// (`P13` means `(P13 + P31)/2`, etc.).
#[must_use]
pub fn paper_projection(p: &SMatrix<f64, 4, 4>) -> DVector<f64> {
    let s = |i: usize, j: usize| 0.5 * (p[(i - 1, j - 1)] + p[(j - 1, i - 1)]);
    let mut w = DVector::zeros(PAPER_N);
    // 1-based weight index → value.
    let mut set = |k: usize, v: f64| w[k - 1] = v;
    set(1, 2.0 * s(1, 1));
    set(2, 2.0 * s(2, 2));
    set(3, 2.0 * s(1, 3));
    set(4, 2.0 * s(1, 4));
    set(5, 2.0 * s(2, 3));
    set(6, 2.0 * s(2, 4));
    set(17, 2.0 * s(3, 3));
    set(19, 2.0 * s(3, 3));
    set(21, 2.0 * s(4, 4));
    set(23, 2.0 * s(4, 4));
    w
}
