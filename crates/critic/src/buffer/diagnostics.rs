//! Rank, conditioning and null space of the buffer matrix `B` (SPEC §4, §7 `buffer`).
//!
//! Tolerances (stated in every report):
//! - rank of `B`: singular values `> tau_B`, `tau_B = max(rows, N) · eps · σ_max(B)` unless
//!   [`super::BufferSettings::rank_tolerance`] is set (`rows` = stored points, = P when full);
//! - rank of `BᵀB` (N × N, the matrix of Assumption 3 up to transposition): eigenvalues
//!   `> tau_G = max(tau_B², max(rows, N) · eps · λ_max(BᵀB))`, i.e. the square of the `B`
//!   tolerance raised to the round-off level of a symmetric eigen-solver on the Gram matrix. So
//!   `rank_bbt <= rank_b`; they differ exactly when some `σ` lies in
//!   `(tau_B, sqrt(max(rows, N) eps) σ_max]`, where the Gram matrix cannot see it.

use std::fmt;

use faer::Mat;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// Coefficients below this (in absolute value) are left out of a direction's display terms.
pub const DISPLAY_THRESHOLD: f64 = 1e-3;

/// One direction of the numerical null space of `B`, in weight space (a unit vector `v` with
/// `B v ≈ 0`: weights along `v` do not change any stored Bellman residual).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NullDirection {
    /// Its singular value (0 for the `N − rows` directions missing when `rows < N`).
    pub singular_value: f64,
    /// All N coefficients (unit norm, sign fixed so that the largest is positive).
    pub coefficients: Vec<f64>,
    /// `(coefficient, feature name)`, largest `|coefficient|` first, those `< 1e-3` omitted.
    pub terms: Vec<(f64, String)>,
}

impl NullDirection {
    fn new(singular_value: f64, mut coefficients: Vec<f64>, names: &[String]) -> Self {
        let norm = coefficients.iter().map(|c| c * c).sum::<f64>().sqrt();
        if norm > 0.0 {
            coefficients.iter_mut().for_each(|c| *c /= norm);
        }
        let imax = (0..coefficients.len()).fold(0, |m, i| {
            if coefficients[i].abs() > coefficients[m].abs() {
                i
            } else {
                m
            }
        });
        if coefficients.get(imax).is_some_and(|&c| c < 0.0) {
            coefficients.iter_mut().for_each(|c| *c = -*c);
        }
        let mut order: Vec<usize> = (0..coefficients.len())
            .filter(|&i| coefficients[i].abs() >= DISPLAY_THRESHOLD)
            .collect();
        order.sort_by(|&a, &b| {
            coefficients[b]
                .abs()
                .total_cmp(&coefficients[a].abs())
                .then(a.cmp(&b))
        });
        let terms = order
            .into_iter()
            .map(|i| (coefficients[i], names[i].clone()))
            .collect();
        Self {
            singular_value,
            coefficients,
            terms,
        }
    }
}

impl fmt::Display for NullDirection {
    /// `0.97*[eta1^2*eta5^2] - 0.24*[eta1^2*eta7^2]` (3 significant digits by default; the
    /// formatter's precision if given).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let prec = f.precision().unwrap_or(3);
        if self.terms.is_empty() {
            return write!(f, "0");
        }
        for (k, (c, name)) in self.terms.iter().enumerate() {
            let sign = if *c < 0.0 { "-" } else { "+" };
            if k == 0 {
                if *c < 0.0 {
                    write!(f, "-")?;
                }
            } else {
                write!(f, " {sign} ")?;
            }
            write!(f, "{:.prec$}*[{name}]", c.abs())?;
        }
        Ok(())
    }
}

/// The buffer's state (SPEC §7 `buffer` keys where they overlap). Serialises without NaN or
/// infinity (`condition` is `null` when `σ_min = 0`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BufferDiagnostics {
    /// `P`.
    pub size: usize,
    /// Stored points.
    pub stored: usize,
    /// `N`.
    pub n_features: usize,
    /// Numerical rank of `B` (σ > `rank_tolerance`).
    pub rank_b: usize,
    /// Numerical rank of `BᵀB` (eigenvalues > `rank_tolerance_bbt`).
    pub rank_bbt: usize,
    /// Rank required by Assumption 3: N.
    pub required_rank: usize,
    /// `σ_N(B)` (0 if fewer than N rows).
    pub sigma_min: f64,
    /// `σ_1(B)` (0 if empty).
    pub sigma_max: f64,
    /// `σ_max / σ_min`; `None` if `σ_min = 0`.
    pub condition: Option<f64>,
    /// Tolerance on singular values of `B` used for `rank_b` (absolute).
    pub rank_tolerance: f64,
    /// Tolerance on eigenvalues of `BᵀB` used for `rank_bbt` (absolute).
    pub rank_tolerance_bbt: f64,
    /// All `min(rows, N)` singular values, descending.
    pub singular_values: Vec<f64>,
    /// `N − rank_b`.
    pub null_space_dim: usize,
    /// Orthonormal basis of the numerical null space (right singular vectors of `B` with
    /// `σ <= rank_tolerance`, then the `N − rows` missing ones), smallest σ last.
    pub null_space: Vec<NullDirection>,
    /// The same subspace in reduced row-echelon form (complete pivoting), each vector
    /// normalised: sparse, readable combinations (not orthogonal to each other).
    pub null_space_sparse: Vec<NullDirection>,
    /// Swaps made so far.
    pub swaps: usize,
    /// Offers refused for non-finite data.
    pub refused_nonfinite: usize,
}

/// The cheap part of [`BufferDiagnostics`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BufferSummary {
    /// Stored points.
    pub stored: usize,
    /// Numerical rank of `B`.
    pub rank_b: usize,
    /// `σ_N(B)` (0 if fewer than N rows).
    pub sigma_min: f64,
    /// `σ_1(B)`.
    pub sigma_max: f64,
    /// Numerical rank of `BᵀB` (its eigenvalues, with [`BufferDiagnostics::rank_bbt`]'s
    /// tolerance).
    pub rank_bbt: usize,
}

fn to_faer(rows: &DMatrix<f64>) -> Mat<f64> {
    Mat::from_fn(rows.nrows(), rows.ncols(), |i, j| rows[(i, j)])
}

fn svd_failed<E: fmt::Debug>(e: E) -> Error {
    Error::Decomposition {
        what: format!("SVD of the buffer matrix B: {e:?}"),
    }
}

fn tolerance_b(rows: usize, n: usize, sigma_max: f64, configured: Option<f64>) -> f64 {
    configured.unwrap_or((rows.max(n) as f64) * f64::EPSILON * sigma_max)
}

pub(crate) fn summarise(rows: &DMatrix<f64>, configured: Option<f64>) -> Result<BufferSummary> {
    let (m, n) = rows.shape();
    let s = if m == 0 {
        Vec::new()
    } else {
        to_faer(rows).singular_values().map_err(svd_failed)?
    };
    let sigma_max = s.first().copied().unwrap_or(0.0);
    let tol = tolerance_b(m, n, sigma_max, configured);
    Ok(BufferSummary {
        stored: m,
        rank_b: s.iter().filter(|&&v| v > tol).count(),
        sigma_min: if m >= n { s[n - 1] } else { 0.0 },
        sigma_max,
        rank_bbt: gram_rank(rows, tol)?.0,
    })
}

/// Numerical rank of `BᵀB` and its tolerance (eigenvalues above
/// `max(tol_b², max(rows, N) ε λ_max)`), `tol_b` the rank tolerance of `B`.
fn gram_rank(rows: &DMatrix<f64>, tol_b: f64) -> Result<(usize, f64)> {
    let (m, n) = rows.shape();
    let g = rows.transpose() * rows;
    let lam = to_faer(&g)
        .self_adjoint_eigenvalues(faer::Side::Lower)
        .map_err(|e| Error::Decomposition {
            what: format!("eigenvalues of BᵀB: {e:?}"),
        })?;
    let lam_max = lam.last().copied().unwrap_or(0.0).max(0.0);
    let tol_g = (tol_b * tol_b).max((m.max(n) as f64) * f64::EPSILON * lam_max);
    Ok((lam.iter().filter(|&&x| x > tol_g).count(), tol_g))
}

pub(crate) fn diagnose(
    rows: &DMatrix<f64>,
    capacity: usize,
    names: &[String],
    configured: Option<f64>,
    swaps: usize,
    refused_nonfinite: usize,
) -> Result<BufferDiagnostics> {
    let (m, n) = rows.shape();
    let (s, v): (Vec<f64>, Mat<f64>) = if m == 0 {
        (Vec::new(), Mat::identity(n, n))
    } else {
        let svd = to_faer(rows).svd().map_err(svd_failed)?;
        let d = svd.S().column_vector();
        let s = (0..m.min(n)).map(|i| d[i]).collect();
        (s, svd.V().to_owned())
    };
    let sigma_max = s.first().copied().unwrap_or(0.0);
    let tol_b = tolerance_b(m, n, sigma_max, configured);
    let rank_b = s.iter().filter(|&&x| x > tol_b).count();
    let sigma_min = if m >= n { s[n - 1] } else { 0.0 };
    let condition = (sigma_min > 0.0).then(|| sigma_max / sigma_min);

    let (rank_bbt, tol_g) = gram_rank(rows, tol_b)?;

    let null_space: Vec<NullDirection> = (rank_b..n)
        .map(|j| {
            let coeffs = (0..n).map(|i| v[(i, j)]).collect();
            NullDirection::new(s.get(j).copied().unwrap_or(0.0), coeffs, names)
        })
        .collect();
    let null_space_sparse = sparse_basis(&null_space, names);

    Ok(BufferDiagnostics {
        size: capacity,
        stored: m,
        n_features: n,
        rank_b,
        rank_bbt,
        required_rank: n,
        sigma_min,
        sigma_max,
        condition,
        rank_tolerance: tol_b,
        rank_tolerance_bbt: tol_g,
        singular_values: s,
        null_space_dim: n - rank_b,
        null_space,
        null_space_sparse,
        swaps,
        refused_nonfinite,
    })
}

/// Reduced row-echelon form of the null-space basis (rows = directions), complete pivoting;
/// entries below `1e-12` of the pivot are cleaned to zero.
fn sparse_basis(null_space: &[NullDirection], names: &[String]) -> Vec<NullDirection> {
    let k = null_space.len();
    if k == 0 {
        return Vec::new();
    }
    let n = null_space[0].coefficients.len();
    let mut z: Vec<Vec<f64>> = null_space.iter().map(|d| d.coefficients.clone()).collect();
    let mut used_cols = vec![false; n];
    for r in 0..k {
        // Pivot: largest |entry| among rows r.. and unused columns.
        let mut best = (r, 0, -1.0);
        for (rr, row) in z.iter().enumerate().skip(r) {
            for (c, &x) in row.iter().enumerate() {
                if !used_cols[c] && x.abs() > best.2 {
                    best = (rr, c, x.abs());
                }
            }
        }
        let (pr, pc, pv) = best;
        if pv <= 0.0 {
            break;
        }
        z.swap(r, pr);
        used_cols[pc] = true;
        let piv = z[r][pc];
        z[r].iter_mut().for_each(|x| *x /= piv);
        let pivot_row = z[r].clone();
        for (rr, row) in z.iter_mut().enumerate() {
            if rr != r {
                let f = row[pc];
                row.iter_mut()
                    .zip(&pivot_row)
                    .for_each(|(x, p)| *x -= f * p);
            }
        }
    }
    z.into_iter()
        .map(|mut row| {
            let m = row.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
            row.iter_mut().for_each(|x| {
                if x.abs() < 1e-12 * m {
                    *x = 0.0;
                }
            });
            NullDirection::new(0.0, row, names)
        })
        .collect()
}
