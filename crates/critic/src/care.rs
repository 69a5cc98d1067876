//! The continuous-time algebraic Riccati equation (CARE) and its stabilising solution
//! (SPEC §10 **\[R7\]**, §8).
//!
//! Given `A` (n × n), `B` (n × m), `Q = Qᵀ` (n × n, `⪰ 0` for the regulator) and `R = Rᵀ ≻ 0`
//! (m × m), find the symmetric `P` with
//!
//! ```text
//! Aᵀ P + P A − P G P + Q = 0,   G = B R⁻¹ Bᵀ,   A − B K Hurwitz,   K = R⁻¹ Bᵀ P.
//! ```
//!
//! `V(x) = xᵀ P x` is then the value of the linear-quadratic regulator `u = −K x`, the known
//! answer of the critic tests (SPEC §8) and the source of the projected initial weights
//! (SPEC §10 **\[R7\]**).
//!
//! # Method
//!
//! Every step is O(n³) in time and O(n²) in memory; nothing forms an n² × n² operator.
//!
//! 1. **Validation.** Sizes (at most [`MAX_CARE_ORDER`]), finiteness (the first offending entry
//!    is named), symmetry, `R` positive definite (Cholesky, smallest eigenvalue in the error),
//!    `Q` positive semidefinite unless [`CareOptions::require_semidefinite_q`] is off.
//! 2. **Start: the matrix sign function** of the Hamiltonian `H = [[A, −G], [−Q, −Aᵀ]]` by
//!    Newton's iteration `Z ← ½ (Z / c + c Z⁻¹)` with determinant scaling
//!    `c = |det Z|^{1/(2n)}` (Byers 1987), switched off once the iteration is in its quadratic
//!    regime. The iteration runs on the symmetric `W = J Z` (`J = [[0, I], [−I, 0]]`, so that
//!    `W ← ½ (W / c + c J W⁻¹ J)`), symmetrised at every step: this keeps the Hamiltonian
//!    structure that rounding would otherwise erode. Since `H [I; P] = [I; P] (A − B K)`,
//!    `[I; P]` spans the stable invariant subspace, on which `sign(H) = −I`; hence
//!    `(sign(H) + I) [I; P] = 0`: the overdetermined system `[S₁₂; S₂₂ + I] P = −[S₁₁ + I; S₂₁]`,
//!    solved in the least-squares sense (faer QR) and symmetrised.
//! 3. **Newton–Kleinman refinement** in correction form: with `A_K = A − G P` and the residual
//!    `Res(P) = AᵀP + PA − PGP + Q`, solve the Lyapunov equation `A_Kᵀ N + N A_K + Res(P) = 0` and
//!    set `P ← P + N`; then `Res(P + N) = −N G N`, so the step is Newton's method on the Riccati
//!    map, quadratically convergent from a stabilising start (Kleinman 1968), and it repairs
//!    what the sign function lost on ill-conditioned problems. Steps are taken while they lower
//!    the residual, at most [`CareOptions::max_newton_steps`]. The Lyapunov equations are solved
//!    by [`lyapunov`] (its own sign-function iteration, O(n³)).
//! 4. **Acceptance.** `P` finite and symmetric, `A − B K` Hurwitz (faer eigenvalues), relative
//!    residual ([`care_residual`]) at most [`CareOptions::accept_residual`] (or `10 κ₂(R) u`
//!    when that is larger: `G` cannot be formed more accurately). Otherwise the
//!    reason is found and named: an unstable mode the input cannot reach (PBH test, with the
//!    eigenvalue), a Hamiltonian eigenvalue on the imaginary axis (with the value), or the
//!    closed-loop spectral abscissa / residual reached.
//!
//! faer 0.24 has no public (ordered) Schur decomposition, so Laub's Schur method and a
//! Bartels–Stewart Lyapunov step would first need a hand-written QR algorithm and Schur
//! reordering; the sign function uses only faer's LU and QR, and the Newton step makes the
//! result as accurate as a Schur method's on the CAREX benchmark examples (see the tests).

use faer::linalg::solvers::{DenseSolveCore, Solve, SolveLstsq};
use faer::{Mat, MatRef, Scale, Side};
use nalgebra::DMatrix;

use crate::error::{Error, Field, Result};

/// Largest state dimension `n` (and input dimension `m`) [`solve_care`] accepts. The sign
/// iteration holds about six `2n × 2n` matrices of doubles (`≈ 200 n²` bytes: 200 MB at
/// n = 1000) and costs `≈ 20 (2n)³` flops per solve (minutes at n = 1000); larger problems are
/// refused before anything is allocated.
pub const MAX_CARE_ORDER: usize = 1000;
/// Default maximum number of Newton (Kleinman) refinement steps after the sign-function start.
pub const MAX_NEWTON_STEPS: usize = 10;
/// Maximum number of sign-function iterations (the Hamiltonian's and the Lyapunov solver's).
pub const MAX_SIGN_ITERATIONS: usize = 100;
/// Default acceptance: a solution is returned when its relative residual ([`care_residual`]) is
/// at most this.
pub const ACCEPT_RESIDUAL: f64 = 1e-10;
/// Up to this order [`lyapunov`] solves by Kronecker vectorisation (an n² × n² LU: exact for any
/// spectrum, and the cheapest for tiny n); above it, by the sign function.
pub const LYAPUNOV_KRONECKER_MAX: usize = 10;

/// How the returned solution was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CareMethod {
    /// The matrix sign function alone (no Newton step lowered the residual).
    SignFunction,
    /// The matrix sign function, then Newton–Kleinman refinement steps.
    SignFunctionNewtonKleinman,
}

impl CareMethod {
    /// A short name: `sign-function` or `sign-function+newton-kleinman`.
    pub fn name(self) -> &'static str {
        match self {
            CareMethod::SignFunction => "sign-function",
            CareMethod::SignFunctionNewtonKleinman => "sign-function+newton-kleinman",
        }
    }
}

impl std::fmt::Display for CareMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Settings of [`solve_care_with`]. [`Default`] is what [`solve_care`] uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CareOptions {
    /// Largest accepted relative residual ([`care_residual`]); default [`ACCEPT_RESIDUAL`].
    /// The bound applied is `max(accept_residual, 10 κ₂(R) u)` (`u` the unit roundoff): `G =
    /// B R⁻¹ Bᵀ` is known only to that relative accuracy when `R` is nearly singular.
    pub accept_residual: f64,
    /// Maximum number of Newton–Kleinman steps; default [`MAX_NEWTON_STEPS`]; 0 returns the
    /// sign-function solution as it is.
    pub max_newton_steps: usize,
    /// Refuse a `Q` that is not positive semidefinite (the regulator's contract); default
    /// `true`. Off, any symmetric `Q` is accepted (the CARE of H∞ and benchmark problems).
    pub require_semidefinite_q: bool,
}

impl Default for CareOptions {
    fn default() -> Self {
        Self {
            accept_residual: ACCEPT_RESIDUAL,
            max_newton_steps: MAX_NEWTON_STEPS,
            require_semidefinite_q: true,
        }
    }
}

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
    /// How `P` was computed.
    pub method: CareMethod,
}

/// The stabilising solution `P` of `AᵀP + PA − PBR⁻¹BᵀP + Q = 0` (see the module docs).
///
/// # Errors
/// As [`solve_care`].
pub fn care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    solve_care(a, b, q, r).map(|s| s.p)
}

/// As [`care`], returning the gain, the residual, the closed-loop spectral abscissa, the method
/// and the iteration counts too ([`CareOptions::default`]).
///
/// # Errors
/// [`Error::DimensionMismatch`] (also for `n` or `m` above [`MAX_CARE_ORDER`]),
/// [`Error::InvalidSetting`] (non-finite entry, named with its index; non-symmetric data; `Q`
/// not PSD), [`Error::NotPositiveDefinite`] (`R`), [`Error::NoStabilisingSolution`] (an
/// unstable mode the input cannot reach, a Hamiltonian eigenvalue on the imaginary axis, or a
/// result that does not stabilise, each named with its value), [`Error::NoConvergence`] (the
/// residual stayed above the acceptance), [`Error::Decomposition`].
pub fn solve_care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<CareSolution> {
    solve_care_with(a, b, q, r, &CareOptions::default())
}

/// As [`solve_care`] with explicit [`CareOptions`].
///
/// # Errors
/// As [`solve_care`]; [`Error::InvalidSetting`] for an `accept_residual` that is not a positive
/// finite number.
pub fn solve_care_with(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    options: &CareOptions,
) -> Result<CareSolution> {
    if !(options.accept_residual.is_finite() && options.accept_residual > 0.0) {
        return Err(Error::InvalidSetting {
            name: "accept_residual".into(),
            field: Some(Field::key("accept_residual")),
            value: options.accept_residual,
            reason: "must be a positive finite number".into(),
        });
    }
    let n = a.nrows();
    check_shapes(a, b, q, r)?;
    for (name, mat) in [("A", a), ("B", b), ("Q", q), ("R", r)] {
        check_finite(name, mat)?;
    }
    check_symmetric("Q", q)?;
    check_symmetric("R", r)?;
    if options.require_semidefinite_q {
        let q_min = min_eigenvalue(q)?;
        if q_min < -1e-12 * q.norm().max(f64::MIN_POSITIVE) {
            return Err(Error::InvalidSetting {
                name: "Q".into(),
                field: Some(Field::key("Q")),
                value: q_min,
                reason: "must be positive semidefinite (smallest eigenvalue shown)".into(),
            });
        }
    }
    let r_inv = spd_inverse("R", r)?;
    // G = B R⁻¹ Bᵀ carries the rounding of R⁻¹, relative 10 κ(R) u: no residual computed with
    // it can be trusted below that.
    let r_cond = {
        let ev = to_faer(r)
            .self_adjoint_eigenvalues(Side::Lower)
            .map_err(|e| Error::Decomposition {
                what: format!("symmetric eigenvalues of R: {e:?}"),
            })?;
        ev[ev.len() - 1] / ev[0]
    };
    let accept = options.accept_residual.max(5.0 * r_cond * f64::EPSILON);

    let fa = to_faer(a);
    let fb = to_faer(b);
    let fq = Mat::<f64>::from_fn(n, n, |i, j| 0.5 * (q[(i, j)] + q[(j, i)]));
    let bri = &fb * to_faer(&r_inv);
    let g = {
        let g = &bri * fb.transpose();
        Mat::<f64>::from_fn(n, n, |i, j| 0.5 * (g[(i, j)] + g[(j, i)]))
    };

    // Sign-function start. A failure here is diagnosed (its reason named) below.
    let start = sign_start(fa.as_ref(), g.as_ref(), fq.as_ref());
    let (mut p, sign_iterations) = match start {
        Ok(s) => s,
        Err(e) => {
            return Err(diagnose(
                a,
                b,
                fa.as_ref(),
                g.as_ref(),
                fq.as_ref(),
                Some(e),
            ))
        }
    };

    // Newton (Kleinman) refinement while it lowers the residual.
    let mut res_mat = riccati_residual(fa.as_ref(), g.as_ref(), fq.as_ref(), p.as_ref());
    let mut residual = res_mat.1;
    let mut newton_steps = 0;
    while newton_steps < options.max_newton_steps && residual > 4.0 * f64::EPSILON {
        let ak = &fa - &g * &p;
        let Ok(corr) = lyapunov_faer(ak.as_ref(), res_mat.0.as_ref()) else {
            break;
        };
        let next = symmetrised(&(&p + &corr));
        let next_res = riccati_residual(fa.as_ref(), g.as_ref(), fq.as_ref(), next.as_ref());
        if next_res.1.is_nan() || next_res.1 >= residual {
            break;
        }
        p = next;
        res_mat = next_res;
        residual = res_mat.1;
        newton_steps += 1;
    }

    if p.col_iter().any(|c| c.iter().any(|v| !v.is_finite())) {
        let e = Error::NonFinite {
            what: "CARE solution".into(),
            time: 0.0,
        };
        return Err(diagnose(
            a,
            b,
            fa.as_ref(),
            g.as_ref(),
            fq.as_ref(),
            Some(e),
        ));
    }
    let k = to_na(bri.transpose()) * to_na(p.as_ref());
    let p = to_na(p.as_ref());
    let ak = a - b * &k;
    let closed_loop_abscissa = spectral_abscissa(&ak)?;
    if closed_loop_abscissa.is_nan() || closed_loop_abscissa >= 0.0 {
        let e = Error::NoStabilisingSolution {
            reason: format!(
                "the computed solution does not stabilise: max Re λ(A − BK) = \
                 {closed_loop_abscissa:e} (relative residual {residual:e})"
            ),
        };
        return Err(diagnose(
            a,
            b,
            fa.as_ref(),
            g.as_ref(),
            fq.as_ref(),
            Some(e),
        ));
    }
    if residual.is_nan() || residual > accept {
        return Err(Error::NoConvergence {
            solver: format!(
                "CARE (sign function + Newton–Kleinman; residual above the acceptance {accept:e})"
            ),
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
        method: if newton_steps > 0 {
            CareMethod::SignFunctionNewtonKleinman
        } else {
            CareMethod::SignFunction
        },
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
    let r_inv = to_faer(r).partial_piv_lu().inverse();
    let fb = to_faer(b);
    let g = &fb * &r_inv * fb.transpose();
    riccati_residual(
        to_faer(a).as_ref(),
        g.as_ref(),
        to_faer(q).as_ref(),
        to_faer(p).as_ref(),
    )
    .1
}

/// `(AᵀP + PA − PGP + Q, its relative Frobenius norm)` as in [`care_residual`].
fn riccati_residual(
    a: MatRef<'_, f64>,
    g: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    p: MatRef<'_, f64>,
) -> (Mat<f64>, f64) {
    let atp = a.transpose() * p;
    let pa = p * a;
    let pgp = p * g * p;
    let res = symmetrised(&(&atp + &pa - &pgp + q));
    let scale = atp.norm_l2() + pa.norm_l2() + pgp.norm_l2() + q.norm_l2();
    let rel = if scale > 0.0 {
        res.norm_l2() / scale
    } else {
        res.norm_l2()
    };
    (res, if rel.is_nan() { f64::INFINITY } else { rel })
}

fn symmetrised(m: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| 0.5 * (m[(i, j)] + m[(j, i)]))
}

/// The sign-function solution (step 2 of the module docs) and the iteration count.
fn sign_start(
    a: MatRef<'_, f64>,
    g: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
) -> Result<(Mat<f64>, usize)> {
    let n = a.nrows();
    // W = J H = [[−Q, −Aᵀ], [−A, G]] (symmetric).
    let mut w = Mat::<f64>::zeros(2 * n, 2 * n);
    for j in 0..n {
        for i in 0..n {
            w[(i, j)] = -q[(i, j)];
            w[(i, n + j)] = -a[(j, i)];
            w[(n + i, j)] = -a[(i, j)];
            w[(n + i, n + j)] = g[(i, j)];
        }
    }
    let (w, iterations) = sign_iteration_symmetric(w, n)?;
    // S = sign(H) = −J W = [[−W₂₁, −W₂₂], [W₁₁, W₁₂]].
    // [S₁₂; S₂₂ + I] P = −[S₁₁ + I; S₂₁]
    let mut lhs = Mat::<f64>::zeros(2 * n, n);
    let mut rhs = Mat::<f64>::zeros(2 * n, n);
    for j in 0..n {
        for i in 0..n {
            let s11 = -w[(n + i, j)];
            let s12 = -w[(n + i, n + j)];
            let s21 = w[(i, j)];
            let s22 = w[(i, n + j)];
            let id = if i == j { 1.0 } else { 0.0 };
            lhs[(i, j)] = s12;
            lhs[(n + i, j)] = s22 + id;
            rhs[(i, j)] = -(s11 + id);
            rhs[(n + i, j)] = -s21;
        }
    }
    lhs.qr().solve_lstsq_in_place(rhs.as_mut());
    let p = Mat::from_fn(n, n, |i, j| 0.5 * (rhs[(i, j)] + rhs[(j, i)]));
    if p.col_iter().any(|c| c.iter().any(|v| !v.is_finite())) {
        return Err(Error::NoStabilisingSolution {
            reason: "the stable invariant subspace of the Hamiltonian is not a graph \
                     (the least-squares solve for P is not finite)"
                .into(),
        });
    }
    Ok((p, iterations))
}

/// `J W⁻¹ J` for `J = [[0, I], [−I, 0]]`: `[[−X₂₂, X₂₁], [X₁₂, −X₁₁]]` of `X = W⁻¹`.
fn j_conj(x: &Mat<f64>, n: usize) -> Mat<f64> {
    Mat::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => -x[(n + i, n + j)],
        (true, false) => x[(n + i, j - n)],
        (false, true) => x[(i - n, n + j)],
        (false, false) => -x[(i - n, j - n)],
    })
}

/// Scaled Newton iteration for `J sign(H)` on `W = J H` (symmetric), returning it and the
/// iteration count.
fn sign_iteration_symmetric(mut w: Mat<f64>, n: usize) -> Result<(Mat<f64>, usize)> {
    let dim2 = (2 * n) as f64;
    let mut scaling = true;
    let mut converged_at = None;
    let mut previous_change = f64::INFINITY;
    for it in 1..=MAX_SIGN_ITERATIONS {
        let lu = w.partial_piv_lu();
        let logdet = log_abs_det(&lu);
        if !logdet.is_finite() {
            return Err(Error::NoStabilisingSolution {
                reason: format!(
                    "the sign iteration met a singular matrix at iteration {it} \
                     (an eigenvalue of the Hamiltonian on the imaginary axis)"
                ),
            });
        }
        let winv = lu.inverse();
        let c = if scaling { (logdet / dim2).exp() } else { 1.0 };
        let jwj = j_conj(&winv, n);
        let next = Mat::from_fn(2 * n, 2 * n, |i, j| {
            let v = 0.5 * (w[(i, j)] / c + c * jwj[(i, j)]);
            let vt = 0.5 * (w[(j, i)] / c + c * jwj[(j, i)]);
            0.5 * (v + vt)
        });
        if next
            .col_iter()
            .any(|col| col.iter().any(|v| !v.is_finite()))
        {
            return Err(Error::NonFinite {
                what: format!("matrix sign iteration (iteration {it})"),
                time: 0.0,
            });
        }
        let change = (&next - &w).norm_l2() / next.norm_l2();
        w = next;
        if change < 1e-2 {
            scaling = false;
        }
        if let Some(at) = converged_at {
            // One more step after the stopping test: quadratic convergence makes it the last.
            return Ok((w, at + 1));
        }
        // Converged, or stagnating at the rounding floor (no longer decreasing once small):
        // the Newton refinement takes over from there.
        if change < 1e-12 || (change < 1e-6 && change >= previous_change) {
            converged_at = Some(it);
        }
        previous_change = change;
    }
    // J sign(H) squared: (J S)(J S) = J S J S; with S² = I and S J S = ... the check uses S
    // itself: S = −J W, S² = I.
    let s = Mat::from_fn(2 * n, 2 * n, |i, j| {
        if i < n {
            -w[(n + i, j)]
        } else {
            w[(i - n, j)]
        }
    });
    let err = (&s * &s - Mat::<f64>::identity(2 * n, 2 * n)).norm_l2() / dim2.sqrt();
    if err < 1e-8 {
        return Ok((w, MAX_SIGN_ITERATIONS));
    }
    Err(Error::NoConvergence {
        solver: "matrix sign function of the Hamiltonian".into(),
        iterations: MAX_SIGN_ITERATIONS,
        residual: err,
    })
}

fn log_abs_det(lu: &faer::linalg::solvers::PartialPivLu<f64>) -> f64 {
    let u = lu.U();
    let mut logdet = 0.0;
    for i in 0..u.nrows() {
        logdet += u[(i, i)].abs().ln();
    }
    logdet
}

/// Finds and names why there is no stabilising solution; `found` is what the solver met.
fn diagnose(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    fa: MatRef<'_, f64>,
    g: MatRef<'_, f64>,
    q: MatRef<'_, f64>,
    found: Option<Error>,
) -> Error {
    if let Err(e) = check_stabilisable(a, b) {
        return e;
    }
    let n = a.nrows();
    let mut h = Mat::<f64>::zeros(2 * n, 2 * n);
    for j in 0..n {
        for i in 0..n {
            h[(i, j)] = fa[(i, j)];
            h[(i, n + j)] = -g[(i, j)];
            h[(n + i, j)] = -q[(i, j)];
            h[(n + i, n + j)] = -fa[(j, i)];
        }
    }
    let tol = 1e-9 * h.norm_l2().max(f64::MIN_POSITIVE);
    if let Ok(ev) = h.eigenvalues() {
        if let Some(l) = ev
            .iter()
            .filter(|l| l.re.abs() <= tol)
            .min_by(|x, y| x.re.abs().total_cmp(&y.re.abs()))
        {
            return Error::NoStabilisingSolution {
                reason: format!(
                    "the Hamiltonian has the eigenvalue {:e} {:+e}i on the imaginary axis \
                     (|Re λ| ≤ 1e-9 ‖H‖_F = {tol:e}: a mode of A on the axis that Q does not \
                     observe or B does not reach), so no solution stabilises",
                    l.re, l.im
                ),
            };
        }
    }
    found.unwrap_or_else(|| Error::NoStabilisingSolution {
        reason: "no stabilising solution was found".into(),
    })
}

/// Solve the Lyapunov equation `Aᵀ X + X A + C = 0`.
///
/// Up to [`LYAPUNOV_KRONECKER_MAX`] by Kronecker vectorisation and a faer full-pivoting LU of
/// `I ⊗ Aᵀ + Aᵀ ⊗ I` (unique when no two eigenvalues of `A` sum to zero); above it by the sign
/// function (Roberts 1971, with determinant scaling): `A ← ½ (A / c + c A⁻¹)`,
/// `C ← ½ (C / c + c A⁻ᵀ C A⁻¹)` converge to `sign(A)` and `±2X`, O(n³) per step, for `A`
/// Hurwitz (or anti-Hurwitz).
///
/// # Errors
/// [`Error::DimensionMismatch`] for non-square or mismatched sizes, [`Error::Decomposition`]
/// when the operator is (numerically) singular, or (above the Kronecker size) `A` has
/// eigenvalues on both sides of the imaginary axis.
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
    if n == 0 {
        return Ok(DMatrix::zeros(0, 0));
    }
    lyapunov_faer(to_faer(a).as_ref(), to_faer(c).as_ref()).map(|x| to_na(x.as_ref()))
}

fn lyapunov_faer(a: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let n = a.nrows();
    let x = if n <= LYAPUNOV_KRONECKER_MAX {
        lyapunov_kronecker(a, c)
    } else {
        lyapunov_sign(a, c)?
    };
    let res = a.transpose() * &x + &x * a + c;
    let scale = 2.0 * a.norm_l2() * x.norm_l2() + c.norm_l2();
    let finite = x.col_iter().all(|col| col.iter().all(|v| v.is_finite()));
    let res_norm = res.norm_l2();
    if !finite || res_norm.is_nan() || res_norm > 1e-8 * scale.max(f64::MIN_POSITIVE) {
        return Err(Error::Decomposition {
            what: format!(
                "Lyapunov operator X ↦ AᵀX + XA is singular (residual {:e})",
                res.norm_l2()
            ),
        });
    }
    Ok(x)
}

fn lyapunov_kronecker(a: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Mat<f64> {
    let n = a.nrows();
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
    Mat::from_fn(n, n, |i, j| rhs[(i + n * j, 0)])
}

fn lyapunov_sign(a: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let n = a.nrows();
    let singular = |it: usize| Error::Decomposition {
        what: format!(
            "Lyapunov sign iteration met a singular matrix at iteration {it} (an eigenvalue of A \
             on the imaginary axis)"
        ),
    };
    let mut ak = a.to_owned();
    let mut ck = c.to_owned();
    let mut scaling = true;
    let mut last = false;
    let mut previous_change = f64::INFINITY;
    for it in 1..=MAX_SIGN_ITERATIONS {
        let lu = ak.partial_piv_lu();
        let logdet = log_abs_det(&lu);
        if !logdet.is_finite() {
            return Err(singular(it));
        }
        let ainv = lu.inverse();
        let s = if scaling {
            (logdet / n as f64).exp()
        } else {
            1.0
        };
        let next_a = (&ak * Scale(0.5 / s)) + (&ainv * Scale(0.5 * s));
        let t = ainv.transpose() * &ck * &ainv;
        let next_c = symmetrised(&((&ck * Scale(0.5 / s)) + (&t * Scale(0.5 * s))));
        let change = (&next_a - &ak).norm_l2() / next_a.norm_l2();
        ak = next_a;
        ck = next_c;
        if !change.is_finite() {
            return Err(singular(it));
        }
        if change < 1e-2 {
            scaling = false;
        }
        if last {
            break;
        }
        if change < 1e-12 || (change < 1e-6 && change >= previous_change) {
            last = true;
        }
        previous_change = change;
    }
    let id = Mat::<f64>::identity(n, n);
    let tol = 1e-6 * (n as f64).sqrt();
    if (&ak + &id).norm_l2() <= tol {
        Ok(&ck * Scale(0.5))
    } else if (&ak - &id).norm_l2() <= tol {
        Ok(&ck * Scale(-0.5))
    } else {
        Err(Error::Decomposition {
            what: format!(
                "Lyapunov equation of order {n} > {LYAPUNOV_KRONECKER_MAX} with A neither \
                 Hurwitz nor anti-Hurwitz (the sign-function solver needs one of the two)"
            ),
        })
    }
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
    if n > MAX_CARE_ORDER {
        return Err(dim(
            "A order (at most MAX_CARE_ORDER: the solver's memory grows as (2n)² doubles)",
            MAX_CARE_ORDER,
            n,
        ));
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
    if m > MAX_CARE_ORDER {
        return Err(dim("B columns (at most MAX_CARE_ORDER)", MAX_CARE_ORDER, m));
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

fn check_finite(name: &'static str, m: &DMatrix<f64>) -> Result<()> {
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            let v = m[(i, j)];
            if !v.is_finite() {
                return Err(Error::InvalidSetting {
                    name: name.into(),
                    field: Some(Field::key(name)),
                    value: v,
                    reason: format!("non-finite entry at row {i}, column {j} (0-based)"),
                });
            }
        }
    }
    Ok(())
}

fn check_symmetric(name: &'static str, m: &DMatrix<f64>) -> Result<()> {
    let asym = (m - m.transpose()).norm();
    if asym > 1e-12 * m.norm() {
        return Err(Error::InvalidSetting {
            name: name.into(),
            field: Some(Field::key(name)),
            value: asym,
            reason: "must be symmetric (‖M − Mᵀ‖_F shown)".into(),
        });
    }
    Ok(())
}

/// PBH test: every eigenvalue of `A` with `Re λ ≥ 0` must be controllable. The left
/// eigenvectors `w` of `A` (eigenvectors of `Aᵀ`) pick the candidates (`|wᵀB| ≤ 1e-6 |w| ‖B‖`),
/// and `σ_min [A − λI, B] ≤ 1e-10 (‖A‖ + ‖B‖)` confirms them (at most 8, the least
/// controllable first), so the test stays O(n³).
fn check_stabilisable(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<()> {
    let n = a.nrows();
    let m = b.ncols();
    let scale = a.norm() + b.norm();
    let fa_t = to_faer(&a.transpose());
    let Ok(eig) = fa_t.eigen() else {
        return Ok(());
    };
    let (u, s) = (eig.U(), eig.S().column_vector());
    let b_norm = b.norm().max(f64::MIN_POSITIVE);
    let mut candidates = Vec::new();
    for k in 0..n {
        let lambda = s[k];
        if lambda.re < -1e-10 * scale.max(1.0) {
            continue;
        }
        let mut wb2 = 0.0;
        let mut w2 = 0.0;
        for i in 0..n {
            w2 += u[(i, k)].norm_sqr();
        }
        for j in 0..m {
            let mut acc = faer::c64::new(0.0, 0.0);
            for i in 0..n {
                acc += u[(i, k)] * b[(i, j)];
            }
            wb2 += acc.norm_sqr();
        }
        let ratio = (wb2 / w2.max(f64::MIN_POSITIVE)).sqrt() / b_norm;
        if ratio.is_nan() || ratio <= 1e-6 {
            candidates.push((ratio, lambda.re, lambda.im));
        }
    }
    candidates.sort_by(|x, y| x.0.total_cmp(&y.0));
    for &(_, re, im) in candidates.iter().take(8) {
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

/// nalgebra → faer (copy).
pub(crate) fn to_faer(m: &DMatrix<f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

/// faer → nalgebra (copy).
pub(crate) fn to_na(m: MatRef<'_, f64>) -> DMatrix<f64> {
    DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}
