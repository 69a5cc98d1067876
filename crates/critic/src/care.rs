//! The continuous-time algebraic Riccati equation (CARE) and its stabilising solution
//! (SPEC §10 **\[R7\]**, §8).
//!
//! Given `A` (n × n), `B` (n × m), `Q = Qᵀ ⪰ 0` (n × n) and `R = Rᵀ ≻ 0` (m × m), find the
//! symmetric `P` with
//!
//! ```text
//! Aᵀ P + P A − P B R⁻¹ Bᵀ P + Q = 0,      A − B K Hurwitz,   K = R⁻¹ Bᵀ P.
//! ```
//!
//! `V(x) = xᵀ P x` is then the value of the linear-quadratic regulator `u = −K x`, the known
//! answer of the critic tests (SPEC §8) and the source of the projected initial weights
//! (SPEC §10 **\[R7\]**).
//!
//! # Method
//!
//! 1. **Validation.** Shapes, finiteness, `R` symmetric positive definite (Cholesky, with the
//!    smallest eigenvalue in the error), `Q` symmetric positive semidefinite, `(A, B)`
//!    stabilisable by the PBH test: every eigenvalue `λ` of `A` with `Re λ ≥ 0` must have
//!    `rank [A − λI, B] = n` (over ℂ; computed on the real 2n × 2(n+m) representation).
//! 2. **Matrix sign function** of the Hamiltonian
//!    `H = [[A, −B R⁻¹ Bᵀ], [−Q, −Aᵀ]]` by Newton's iteration with determinant scaling
//!    (Byers 1987): `Z ← ½ (Z / c + c Z⁻¹)`, `c = |det Z|^{1/(2n)}`, scaling switched off
//!    once the iteration is in its quadratic regime. `H` must have no eigenvalue on the
//!    imaginary axis (checked first, reported with the eigenvalue). Since
//!    `H [I; P] = [I; P] (A − B K)`, `[I; P]` spans the stable invariant subspace, on which
//!    `sign(H) = −I`; hence `(sign(H) + I) [I; P] = 0`, i.e. the overdetermined system
//!    `[W₁₂; W₂₂ + I] P = −[W₁₁ + I; W₂₁]`, solved in the least-squares sense (faer QR).
//!    If `[W₁₂; W₂₂ + I]` is rank deficient, the stable subspace is not a graph and there is
//!    no stabilising solution.
//! 3. **Newton (Kleinman) refinement.** With `K = R⁻¹ Bᵀ P`, `A_K = A − B K`, solve the
//!    Lyapunov equation `A_Kᵀ X + X A_K + Q + Kᵀ R K = 0` and set `P ← X`; this is Newton's
//!    method on the Riccati map, quadratically convergent from any stabilising start
//!    (Kleinman 1968). The Lyapunov equation is solved by Kronecker vectorisation,
//!    `(I ⊗ A_Kᵀ + A_Kᵀ ⊗ I) vec X = −vec C`, with a faer LU of the n² × n² matrix; this costs
//!    O(n⁶) and is meant for the small `n` (≤ ~10–20) of this workspace. Steps are taken while
//!    they lower the residual, at most [`MAX_NEWTON_STEPS`].
//! 4. **Acceptance.** `P` finite, symmetric, `A − B K` Hurwitz (faer eigenvalues), relative
//!    residual (see [`care_residual`]) at most [`ACCEPT_RESIDUAL`].

use faer::linalg::solvers::{DenseSolveCore, Solve, SolveLstsq};
use faer::{Mat, MatRef, Side};
use nalgebra::DMatrix;

use crate::error::{Error, Result};

/// Maximum number of Newton (Kleinman) refinement steps after the sign-function solution.
pub const MAX_NEWTON_STEPS: usize = 8;
/// Maximum number of sign-function iterations.
pub const MAX_SIGN_ITERATIONS: usize = 100;
/// A solution is accepted when its relative residual ([`care_residual`]) is at most this.
pub const ACCEPT_RESIDUAL: f64 = 1e-9;

/// The stabilising CARE solution with what it took to get it.
#[derive(Debug, Clone, PartialEq)]
pub struct CareSolution {
    /// The stabilising solution `P` (n × n, symmetric).
    pub p: DMatrix<f64>,
    /// The optimal gain `K = R⁻¹ Bᵀ P` (m × n), `u = −K x`.
    pub k: DMatrix<f64>,
    /// Relative residual of the returned `P` ([`care_residual`]).
    pub residual: f64,
    /// Sign-function iterations used.
    pub sign_iterations: usize,
    /// Newton refinement steps accepted.
    pub newton_steps: usize,
    /// Spectral abscissa `max Re λ(A − B K)` (negative: the closed loop is Hurwitz).
    pub closed_loop_abscissa: f64,
}

/// The stabilising solution `P` of `AᵀP + PA − PBR⁻¹BᵀP + Q = 0` (see the module docs).
///
/// # Errors
/// [`Error::DimensionMismatch`], [`Error::InvalidSetting`] (non-finite or non-symmetric data,
/// `Q` not PSD), [`Error::NotPositiveDefinite`] (`R`), [`Error::NoStabilisingSolution`]
/// (unstabilisable pair, Hamiltonian eigenvalue on the imaginary axis, non-graph stable
/// subspace, non-Hurwitz result), [`Error::NoConvergence`], [`Error::Decomposition`].
pub fn care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    solve_care(a, b, q, r).map(|s| s.p)
}

/// As [`care`], returning the gain, the residual and the iteration counts too.
///
/// # Errors
/// As [`care`].
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<CareSolution> {
    let n = a.nrows();
    check_shapes(a, b, q, r)?;
    for (name, mat) in [("A", a), ("B", b), ("Q", q), ("R", r)] {
        check_finite(name, mat)?;
    }
    check_symmetric("Q", q)?;
    check_symmetric("R", r)?;
    let q_min = min_eigenvalue(q)?;
    if q_min < -1e-12 * q.norm().max(f64::MIN_POSITIVE) {
        return Err(Error::InvalidSetting {
            name: "Q".into(),
            value: q_min,
            reason: "must be positive semidefinite (smallest eigenvalue shown)".into(),
        });
    }
    let r_inv = spd_inverse("R", r)?;
    check_stabilisable(a, b)?;

    // Hamiltonian H = [[A, −G], [−Q, −Aᵀ]], G = B R⁻¹ Bᵀ.
    let g = b * &r_inv * b.transpose();
    let mut h = DMatrix::<f64>::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&(-&g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    check_hamiltonian_spectrum(&h)?;

    let (sign, sign_iterations) = matrix_sign(&h)?;
    // [W12; W22 + I] P = −[W11 + I; W21]
    let mut lhs = Mat::<f64>::zeros(2 * n, n);
    let mut rhs = Mat::<f64>::zeros(2 * n, n);
    for i in 0..2 * n {
        for j in 0..n {
            lhs[(i, j)] = sign[(i, n + j)] + if i == n + j { 1.0 } else { 0.0 };
            rhs[(i, j)] = -(sign[(i, j)] + if i == j { 1.0 } else { 0.0 });
        }
    }
    let sv = lhs.singular_values().map_err(|e| Error::Decomposition {
        what: format!("SVD of the sign-function subspace basis: {e:?}"),
    })?;
    let (smax, smin) = (sv[0], sv[n - 1]);
    if smin.is_nan() || smin <= 1e-10 * smax {
        return Err(Error::NoStabilisingSolution {
            reason: format!(
                "the stable invariant subspace of the Hamiltonian is not a graph \
                 (σ_min/σ_max = {:e} of [W12; W22 + I])",
                smin / smax
            ),
        });
    }
    let qr = lhs.qr();
    qr.solve_lstsq_in_place(rhs.as_mut());
    let mut p = DMatrix::from_fn(n, n, |i, j| 0.5 * (rhs[(i, j)] + rhs[(j, i)]));
    if p.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: "CARE solution from the sign function".into(),
            time: 0.0,
        });
    }

    // Newton (Kleinman) refinement while it lowers the residual.
    let mut residual = care_residual(a, b, q, r, &p);
    let mut newton_steps = 0;
    while newton_steps < MAX_NEWTON_STEPS && residual > 1e-15 {
        let k = &r_inv * b.transpose() * &p;
        let ak = a - b * &k;
        let c = q + k.transpose() * r * &k;
        let Ok(x) = lyapunov(&ak, &c) else { break };
        let x = 0.5 * (&x + x.transpose());
        let res = care_residual(a, b, q, r, &x);
        if res.is_nan() || res >= residual {
            break;
        }
        p = x;
        residual = res;
        newton_steps += 1;
    }

    let k = &r_inv * b.transpose() * &p;
    let ak = a - b * &k;
    let closed_loop_abscissa = spectral_abscissa(&ak)?;
    if closed_loop_abscissa.is_nan() || closed_loop_abscissa >= 0.0 {
        return Err(Error::NoStabilisingSolution {
            reason: format!(
                "the computed solution does not stabilise: max Re λ(A − BK) = {closed_loop_abscissa:e}"
            ),
        });
    }
    if residual.is_nan() || residual > ACCEPT_RESIDUAL {
        return Err(Error::NoConvergence {
            solver: "CARE (sign function + Newton)".into(),
            iterations: sign_iterations + newton_steps,
            residual,
        });
    }
    Ok(CareSolution {
        p,
        k,
        residual,
        sign_iterations,
        newton_steps,
        closed_loop_abscissa,
    })
}

/// Relative CARE residual
/// `‖AᵀP + PA − PBR⁻¹BᵀP + Q‖_F / (‖AᵀP‖_F + ‖PA‖_F + ‖PBR⁻¹BᵀP‖_F + ‖Q‖_F)`
/// (`R⁻¹` by faer LU; infinite if `R` is singular or the sizes disagree).
pub fn care_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> f64 {
    if check_shapes(a, b, q, r).is_err() || p.shape() != a.shape() {
        return f64::INFINITY;
    }
    let r_inv = to_na(to_faer(r).partial_piv_lu().inverse().as_ref());
    let atp = a.transpose() * p;
    let pa = p * a;
    let pgp = p * b * &r_inv * b.transpose() * p;
    let res = &atp + &pa - &pgp + q;
    let scale = atp.norm() + pa.norm() + pgp.norm() + q.norm();
    if scale > 0.0 {
        res.norm() / scale
    } else {
        res.norm()
    }
}

/// Solve the Lyapunov equation `Aᵀ X + X A + C = 0` by Kronecker vectorisation and a faer LU
/// of `I ⊗ Aᵀ + Aᵀ ⊗ I` (n² × n²; O(n⁶), for small n). Unique when no two eigenvalues of `A`
/// sum to zero (e.g. `A` Hurwitz).
///
/// # Errors
/// [`Error::DimensionMismatch`] for non-square or mismatched sizes, [`Error::Decomposition`]
/// when the operator is (numerically) singular.
pub fn lyapunov(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(dim("A (square)", n, a.ncols()));
    }
    if c.shape() != (n, n) {
        return Err(dim(
            "C (n × n)",
            n,
            if c.nrows() == n { c.ncols() } else { c.nrows() },
        ));
    }
    let nn = n * n;
    // vec is column-major: index of X[i, j] is i + n j.
    // (I ⊗ Aᵀ) vec X = vec(Aᵀ X): row (i, j) gets Σ_k A[k, i] X[k, j].
    // (Aᵀ ⊗ I) vec X = vec(X A):  row (i, j) gets Σ_k X[i, k] A[k, j].
    let mut l = Mat::<f64>::zeros(nn, nn);
    for j in 0..n {
        for i in 0..n {
            let row = i + n * j;
            for k in 0..n {
                l[(row, k + n * j)] += a[(k, i)];
                l[(row, i + n * k)] += a[(k, j)];
            }
        }
    }
    let mut rhs = Mat::<f64>::from_fn(nn, 1, |idx, _| -c[(idx % n, idx / n)]);
    let lu = l.full_piv_lu();
    lu.solve_in_place(rhs.as_mut());
    let x = DMatrix::from_fn(n, n, |i, j| rhs[(i + n * j, 0)]);
    let res = a.transpose() * &x + &x * a + c;
    let scale = 2.0 * a.norm() * x.norm() + c.norm();
    if x.iter().any(|v| !v.is_finite()) || res.norm() > 1e-8 * scale.max(f64::MIN_POSITIVE) {
        return Err(Error::Decomposition {
            what: format!(
                "Lyapunov operator I⊗Aᵀ + Aᵀ⊗I is singular (residual {:e})",
                res.norm()
            ),
        });
    }
    Ok(x)
}

/// `max Re λ(A)` by faer's eigenvalue solver.
///
/// # Errors
/// [`Error::Decomposition`] if the eigenvalue iteration fails.
pub fn spectral_abscissa(a: &DMatrix<f64>) -> Result<f64> {
    Ok(eigenvalues(a)?
        .iter()
        .map(|l| l.0)
        .fold(f64::NEG_INFINITY, f64::max))
}

/// Eigenvalues `(re, im)` of a square matrix (faer).
fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<(f64, f64)>> {
    let ev = to_faer(a).eigenvalues().map_err(|e| Error::Decomposition {
        what: format!("eigenvalues: {e:?}"),
    })?;
    Ok(ev.iter().map(|c| (c.re, c.im)).collect())
}

/// Smallest eigenvalue of a symmetric matrix (faer self-adjoint EVD).
pub(crate) fn min_eigenvalue(s: &DMatrix<f64>) -> Result<f64> {
    let ev = to_faer(s)
        .self_adjoint_eigenvalues(Side::Lower)
        .map_err(|e| Error::Decomposition {
            what: format!("symmetric eigenvalues: {e:?}"),
        })?;
    Ok(ev.first().copied().unwrap_or(f64::NAN))
}

/// Inverse of a symmetric positive definite matrix, validated by Cholesky (faer `llt`).
///
/// # Errors
/// [`Error::NotPositiveDefinite`] naming `name`, with its smallest eigenvalue.
pub(crate) fn spd_inverse(name: &str, s: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let fs = to_faer(s);
    let not_pd = |min_eigenvalue| Error::NotPositiveDefinite {
        name: name.into(),
        min_eigenvalue,
    };
    let min = min_eigenvalue(s)?;
    if min.is_nan() || min <= 0.0 {
        return Err(not_pd(min));
    }
    let llt = fs.llt(Side::Lower).map_err(|_| not_pd(min))?;
    Ok(to_na(llt.inverse().as_ref()))
}

fn check_shapes(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<()> {
    let n = a.nrows();
    if n == 0 {
        return Err(dim("A (at least 1 × 1)", 1, 0));
    }
    if a.ncols() != n {
        return Err(dim("A columns (square)", n, a.ncols()));
    }
    if b.nrows() != n {
        return Err(dim("B rows", n, b.nrows()));
    }
    let m = b.ncols();
    if m == 0 {
        return Err(dim("B columns (at least 1)", 1, 0));
    }
    if q.nrows() != n || q.ncols() != n {
        return Err(dim(
            "Q (n × n)",
            n,
            if q.nrows() == n { q.ncols() } else { q.nrows() },
        ));
    }
    if r.nrows() != m || r.ncols() != m {
        return Err(dim(
            "R (m × m)",
            m,
            if r.nrows() == m { r.ncols() } else { r.nrows() },
        ));
    }
    Ok(())
}

fn dim(what: &str, expected: usize, got: usize) -> Error {
    Error::DimensionMismatch {
        what: what.into(),
        expected,
        got,
    }
}

fn check_finite(name: &str, m: &DMatrix<f64>) -> Result<()> {
    match m.iter().find(|v| !v.is_finite()) {
        Some(v) => Err(Error::InvalidSetting {
            name: name.into(),
            value: *v,
            reason: "non-finite entry".into(),
        }),
        None => Ok(()),
    }
}

fn check_symmetric(name: &str, m: &DMatrix<f64>) -> Result<()> {
    let asym = (m - m.transpose()).norm();
    if asym > 1e-12 * m.norm() {
        return Err(Error::InvalidSetting {
            name: name.into(),
            value: asym,
            reason: "must be symmetric (‖M − Mᵀ‖_F shown)".into(),
        });
    }
    Ok(())
}

/// PBH test: every eigenvalue of `A` with `Re λ ≥ 0` must be controllable.
fn check_stabilisable(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<()> {
    let n = a.nrows();
    let m = b.ncols();
    let scale = a.norm() + b.norm();
    for (re, im) in eigenvalues(a)? {
        if re < -1e-10 * scale.max(1.0) {
            continue;
        }
        // Real representation of [A − λI, B] (complex n × (n+m)):
        // [[Mr, −Mi], [Mi, Mr]], rank = 2 rank_ℂ.
        let w = n + m;
        let mut big = Mat::<f64>::zeros(2 * n, 2 * w);
        for i in 0..n {
            for j in 0..w {
                let (mr, mi) = if j < n {
                    (
                        a[(i, j)] - if i == j { re } else { 0.0 },
                        if i == j { -im } else { 0.0 },
                    )
                } else {
                    (b[(i, j - n)], 0.0)
                };
                big[(i, j)] = mr;
                big[(i, w + j)] = -mi;
                big[(n + i, j)] = mi;
                big[(n + i, w + j)] = mr;
            }
        }
        let sv = big.singular_values().map_err(|e| Error::Decomposition {
            what: format!("SVD in the PBH test: {e:?}"),
        })?;
        let smin = sv[2 * n - 1];
        if smin <= 1e-10 * scale.max(f64::MIN_POSITIVE) {
            return Err(Error::NoStabilisingSolution {
                reason: format!(
                    "(A, B) is not stabilisable: the mode λ = {re} {im:+}i (Re λ ≥ 0) is \
                     uncontrollable (σ_min [A − λI, B] = {smin:e})"
                ),
            });
        }
    }
    Ok(())
}

fn check_hamiltonian_spectrum(h: &DMatrix<f64>) -> Result<()> {
    let tol = 1e-9 * h.norm().max(f64::MIN_POSITIVE);
    for (re, im) in eigenvalues(h)? {
        if re.abs() <= tol {
            return Err(Error::NoStabilisingSolution {
                reason: format!(
                    "the Hamiltonian has the eigenvalue {re:e} {im:+e}i on the imaginary axis \
                     (an unobservable mode of (Q, A) on the axis, or an uncontrollable one)"
                ),
            });
        }
    }
    Ok(())
}

/// `sign(H)` by the scaled Newton iteration. Returns the sign and the iteration count.
fn matrix_sign(h: &DMatrix<f64>) -> Result<(DMatrix<f64>, usize)> {
    let dim2 = h.nrows() as f64;
    let mut z = h.clone();
    let mut scaling = true;
    for it in 1..=MAX_SIGN_ITERATIONS {
        let fz = to_faer(&z);
        let lu = fz.partial_piv_lu();
        let u = lu.U();
        let mut logdet = 0.0;
        for i in 0..u.nrows() {
            logdet += u[(i, i)].abs().ln();
        }
        if !logdet.is_finite() {
            return Err(Error::NoStabilisingSolution {
                reason: format!(
                    "sign iteration met a singular matrix at iteration {it} \
                     (an eigenvalue on the imaginary axis)"
                ),
            });
        }
        let zinv = to_na(lu.inverse().as_ref());
        let c = if scaling { (logdet / dim2).exp() } else { 1.0 };
        let next = 0.5 * (&z / c + c * zinv);
        if next.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "matrix sign iteration".into(),
                time: 0.0,
            });
        }
        let change = (&next - &z).norm() / next.norm();
        z = next;
        if change < 1e-2 {
            scaling = false;
        }
        if change < 1e-13 {
            return Ok((z, it));
        }
    }
    let sq = &z * &z;
    let err = (sq - DMatrix::identity(h.nrows(), h.nrows())).norm();
    if err < 1e-8 {
        return Ok((z, MAX_SIGN_ITERATIONS));
    }
    Err(Error::NoConvergence {
        solver: "matrix sign function".into(),
        iterations: MAX_SIGN_ITERATIONS,
        residual: err,
    })
}

/// nalgebra → faer (copy).
pub(crate) fn to_faer(m: &DMatrix<f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

/// faer → nalgebra (copy).
pub(crate) fn to_na(m: MatRef<'_, f64>) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}
