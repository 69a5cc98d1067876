//! The three SV-max swap-search routes (see the `buffer` module docs for the maths).

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::evd::{self_adjoint_evd, self_adjoint_evd_scratch, ComputeEigenvectors};
use faer::{Mat, Par};
use nalgebra::{DMatrix, DVector};

use super::{Slot, SwapSearch, SwapSearchReport};
use crate::{Error, Result};

/// Preallocated storage of the swap search (no allocation in the `Gram` and `RankOne` routes).
pub(crate) struct SearchWorkspace {
    n: usize,
    p: usize,
    /// `Bᵀ` (N × P): column l = row l of `B`.
    bt: DMatrix<f64>,
    /// Number of valid columns of `bt`.
    rows: usize,
    /// `G = BᵀB` (N × N).
    g: DMatrix<f64>,
    /// faer input of the symmetric eigenvalue problem (N × N).
    a: Mat<f64>,
    /// Eigenvectors (N × N), `RankOne` route.
    u: Mat<f64>,
    /// Eigenvalues (ascending).
    s: Diag<f64>,
    mem: MemBuffer,
    lam: Vec<f64>,
    z: Vec<f64>,
    /// `z_l` of every trial (N × P, column l), `RankOne` route.
    zs: Vec<f64>,
    /// The bisection of every trial, `RankOne` route.
    trials: Vec<Bisection>,
}

/// Bisection steps every `RankOne` trial gets before the trials that cannot win are dropped.
const TRIAL_ROUND: usize = 12;

impl Clone for SearchWorkspace {
    fn clone(&self) -> Self {
        // Scratch only: a fresh workspace of the same size is an exact clone for every use.
        let mut w = Self::new(self.n, self.p);
        w.bt.copy_from(&self.bt);
        w.rows = self.rows;
        w
    }
}

impl std::fmt::Debug for SearchWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SearchWorkspace")
            .field("n", &self.n)
            .field("p", &self.p)
            .field("rows", &self.rows)
            .finish_non_exhaustive()
    }
}

fn decomposition(what: &str) -> Error {
    Error::Decomposition { what: what.into() }
}

impl SearchWorkspace {
    pub(crate) fn new(n: usize, p: usize) -> Self {
        let req = StackReq::any_of(&[
            self_adjoint_evd_scratch::<f64>(
                n,
                ComputeEigenvectors::No,
                Par::Seq,
                Default::default(),
            ),
            self_adjoint_evd_scratch::<f64>(
                n,
                ComputeEigenvectors::Yes,
                Par::Seq,
                Default::default(),
            ),
        ]);
        Self {
            n,
            p,
            bt: DMatrix::zeros(n, p),
            rows: 0,
            g: DMatrix::zeros(n, n),
            a: Mat::zeros(n, n),
            u: Mat::zeros(n, n),
            s: Diag::zeros(n),
            mem: MemBuffer::new(req),
            lam: vec![0.0; n],
            z: vec![0.0; n],
            zs: vec![0.0; n * p],
            trials: vec![
                Bisection {
                    lo: 0.0,
                    hi: 0.0,
                    width: 0.0,
                    steps: 0,
                    done: true,
                };
                p
            ],
        }
    }

    /// Loads `B` from the recorded slots, or from `current_rows` (stored × N) when given.
    pub(crate) fn load_rows<const D: usize>(
        &mut self,
        slots: &[Slot<D>],
        current_rows: Option<&DMatrix<f64>>,
    ) {
        self.rows = slots.len().min(self.p);
        for (l, slot) in slots.iter().enumerate().take(self.rows) {
            match current_rows {
                Some(r) => self.bt.column_mut(l).tr_copy_from(&r.row(l)),
                None => self.bt.column_mut(l).copy_from(&slot.y),
            }
        }
    }

    /// Criterion `σ_k` of the current `B` and the best trial swap with candidate `c`.
    pub(crate) fn search(
        &mut self,
        route: SwapSearch,
        c: &DVector<f64>,
        k: usize,
    ) -> Result<SwapSearchReport> {
        match route {
            SwapSearch::Plain => self.search_plain(c, k),
            SwapSearch::Gram => self.search_gram(c, k),
            SwapSearch::RankOne => self.search_rank_one(c, k),
        }
    }

    /// `G = BᵀB` and the Gram-route noise floor `sqrt(max(P, N) eps ‖B‖_F²)`.
    fn form_gram(&mut self) -> f64 {
        self.g.fill(0.0);
        for l in 0..self.rows {
            let col = self.bt.column(l);
            self.g.ger(1.0, &col, &col, 1.0);
        }
        let trace = self.g.trace();
        ((self.rows.max(self.n) as f64) * f64::EPSILON * trace.max(0.0)).sqrt()
    }

    /// Eigenvalues (ascending) of `self.a` into `self.lam`, eigenvectors into `self.u` if asked.
    fn eig(&mut self, vectors: bool) -> Result<()> {
        let u = if vectors { Some(self.u.as_mut()) } else { None };
        self_adjoint_evd(
            self.a.as_ref(),
            self.s.as_mut(),
            u,
            Par::Seq,
            MemStack::new(&mut self.mem),
            Default::default(),
        )
        .map_err(|e| {
            decomposition(&format!(
                "self-adjoint eigenvalues of the Gram matrix: {e:?}"
            ))
        })?;
        let col = self.s.column_vector();
        for i in 0..self.n {
            self.lam[i] = col[i];
        }
        Ok(())
    }

    /// `σ_k` from ascending Gram eigenvalues.
    fn sigma_from_lam(&self, k: usize) -> f64 {
        self.lam[self.n - k].max(0.0).sqrt()
    }

    fn search_gram(&mut self, c: &DVector<f64>, k: usize) -> Result<SwapSearchReport> {
        let n = self.n;
        let floor = self.form_gram();
        for j in 0..n {
            for i in 0..n {
                self.a[(i, j)] = self.g[(i, j)];
            }
        }
        self.eig(false)?;
        let current = self.sigma_from_lam(k);
        let mut best = f64::NEG_INFINITY;
        let mut best_slot = 0;
        for l in 0..self.rows {
            for j in 0..n {
                let ylj = self.bt[(j, l)];
                let cj = c[j];
                for i in 0..n {
                    self.a[(i, j)] = self.g[(i, j)] - self.bt[(i, l)] * ylj + c[i] * cj;
                }
            }
            self.eig(false)?;
            let v = self.sigma_from_lam(k);
            if v > best {
                best = v;
                best_slot = l;
            }
        }
        Ok(SwapSearchReport {
            current,
            best,
            best_slot,
            floor,
            accepted: false,
        })
    }

    fn search_rank_one(&mut self, c: &DVector<f64>, k: usize) -> Result<SwapSearchReport> {
        let n = self.n;
        let floor = self.form_gram();
        // H = G + c cᵀ = Q Λ Qᵀ, once.
        for j in 0..n {
            let cj = c[j];
            for i in 0..n {
                self.a[(i, j)] = self.g[(i, j)] + c[i] * cj;
            }
        }
        self.eig(true)?;
        let idx = n - k;
        // Current: G = H − c cᵀ.
        for i in 0..n {
            let mut acc = 0.0;
            for j in 0..n {
                acc += self.u[(j, i)] * c[j];
            }
            self.z[i] = acc;
        }
        let current = downdated_eigenvalue(&self.lam, &self.z, idx)
            .max(0.0)
            .sqrt();
        let (best, best_slot) = self.rank_one_trials(idx);
        Ok(SwapSearchReport {
            current,
            best,
            best_slot,
            floor,
            accepted: false,
        })
    }

    /// `z_l = Qᵀ y_l` of trial `l` into column `l` of `self.zs`.
    fn trial_z(&mut self, l: usize) {
        let n = self.n;
        for i in 0..n {
            let mut acc = 0.0;
            for j in 0..n {
                acc += self.u[(j, i)] * self.bt[(j, l)];
            }
            self.zs[l * n + i] = acc;
        }
    }

    /// The best trial of the `RankOne` route: `(σ, slot)` maximising `σ = sqrt(max(μ_l, 0))`,
    /// `μ_l` the `idx`-th eigenvalue of `Λ − z_l z_lᵀ`, lowest slot among equal values — the
    /// values and the choice of [`SearchWorkspace::rank_one_trials_reference`], bit for bit,
    /// with less bisection: every trial's bisection is run [`TRIAL_ROUND`] steps, then a trial
    /// whose bracket's top maps below the largest bracket bottom cannot be (or tie) the best
    /// (its final value lies in its bracket) and is dropped; the others are bisected to the end.
    fn rank_one_trials(&mut self, idx: usize) -> (f64, usize) {
        let n = self.n;
        let sigma = |mu: f64| mu.max(0.0).sqrt();
        let mut floor = f64::NEG_INFINITY;
        for l in 0..self.rows {
            self.trial_z(l);
            let z = &self.zs[l * n..(l + 1) * n];
            let mut b = Bisection::new(&self.lam, z, idx);
            for _ in 0..TRIAL_ROUND {
                if !b.step(&self.lam, z, idx) {
                    break;
                }
            }
            floor = floor.max(sigma(b.bracket().0));
            self.trials[l] = b;
        }
        let mut best = f64::NEG_INFINITY;
        let mut best_slot = 0;
        for l in 0..self.rows {
            if sigma(self.trials[l].bracket().1) < floor {
                continue;
            }
            let z = &self.zs[l * n..(l + 1) * n];
            let b = &mut self.trials[l];
            while b.step(&self.lam, z, idx) {}
            let v = sigma(b.value());
            if v > best {
                best = v;
                best_slot = l;
            }
        }
        (best, best_slot)
    }

    /// [`SearchWorkspace::rank_one_trials`] the straightforward way: every trial bisected to
    /// the end (the reference of the tests).
    #[cfg(test)]
    fn rank_one_trials_reference(&mut self, idx: usize) -> (f64, usize) {
        let n = self.n;
        let mut best = f64::NEG_INFINITY;
        let mut best_slot = 0;
        for l in 0..self.rows {
            self.trial_z(l);
            let v = downdated_eigenvalue(&self.lam, &self.zs[l * n..(l + 1) * n], idx)
                .max(0.0)
                .sqrt();
            if v > best {
                best = v;
                best_slot = l;
            }
        }
        (best, best_slot)
    }

    fn search_plain(&mut self, c: &DVector<f64>, k: usize) -> Result<SwapSearchReport> {
        let n = self.n;
        let rows = self.rows;
        let bt = &self.bt;
        let mut b = Mat::from_fn(rows, n, |l, i| bt[(i, l)]);
        let sv = |m: &Mat<f64>| -> Result<(f64, f64)> {
            let s = m
                .singular_values()
                .map_err(|e| decomposition(&format!("SVD of a trial buffer matrix: {e:?}")))?;
            let smax = s.first().copied().unwrap_or(0.0);
            Ok((s.get(k - 1).copied().unwrap_or(0.0), smax))
        };
        let (current, smax) = sv(&b)?;
        let floor = (rows.max(n) as f64) * f64::EPSILON * smax;
        let mut best = f64::NEG_INFINITY;
        let mut best_slot = 0;
        for l in 0..rows {
            for i in 0..n {
                b[(l, i)] = c[i];
            }
            let (v, _) = sv(&b)?;
            for i in 0..n {
                b[(l, i)] = self.bt[(i, l)];
            }
            if v > best {
                best = v;
                best_slot = l;
            }
        }
        Ok(SwapSearchReport {
            current,
            best,
            best_slot,
            floor,
            accepted: false,
        })
    }
}

/// The `j`-th smallest (0-based) eigenvalue of `diag(lam) − z zᵀ`, `lam` ascending.
///
/// Interlacing gives the bracket `[lam[j−1], lam[j]]` (`[lam[0] − zᵀz, lam[0]]` for `j = 0`);
/// the number of eigenvalues below `x` is `#{lam_i < x} + [f(x) < 0]` with the secular function
/// `f(x) = 1 − Σ z_i² / (lam_i − x)` (Haynsworth inertia additivity on the bordered matrix
/// `[[diag(lam) − x, z], [zᵀ, 1]]`). Bisection on that count, to a width of `eps · ‖H‖`.
pub(crate) fn downdated_eigenvalue(lam: &[f64], z: &[f64], j: usize) -> f64 {
    let mut b = Bisection::new(lam, z, j);
    while b.step(lam, z, j) {}
    b.value()
}

/// The state of [`downdated_eigenvalue`]'s bisection, so that it can be advanced in rounds:
/// the same steps in the same order give the same value, however they are interleaved.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Bisection {
    lo: f64,
    hi: f64,
    width: f64,
    steps: u32,
    done: bool,
}

impl Bisection {
    /// The interlacing bracket and the stopping width (see [`downdated_eigenvalue`]).
    pub(crate) fn new(lam: &[f64], z: &[f64], j: usize) -> Self {
        let zz: f64 = z.iter().map(|v| v * v).sum();
        let mut hi = lam[j];
        let mut lo = if j == 0 { lam[0] - zz } else { lam[j - 1] };
        if lo > hi {
            // Unsorted by round-off: widen to a valid bracket.
            std::mem::swap(&mut lo, &mut hi);
            lo -= zz;
        }
        // Stop at the bracket's last bit, or at a width of eps·‖H‖ (the accuracy of `lam`
        // itself; this also avoids bisecting down to subnormals when the eigenvalue is ~0).
        let scale = lam.iter().fold(zz, |m, l| m.max(l.abs()));
        Self {
            lo,
            hi,
            width: f64::EPSILON * scale,
            steps: 0,
            done: false,
        }
    }

    /// One bisection step; `false` (and nothing changed) once the bisection has ended.
    pub(crate) fn step(&mut self, lam: &[f64], z: &[f64], j: usize) -> bool {
        if self.done || self.steps >= 256 {
            self.done = true;
            return false;
        }
        let (lo, hi) = (self.lo, self.hi);
        let mid = 0.5 * (lo + hi);
        if !(mid > lo && mid < hi) || hi - lo <= self.width {
            self.done = true;
            return false;
        }
        if count_below(lam, z, mid) > j {
            self.hi = mid;
        } else {
            self.lo = mid;
        }
        self.steps += 1;
        true
    }

    /// The bracket: the final value lies in it at every stage.
    pub(crate) fn bracket(&self) -> (f64, f64) {
        (self.lo, self.hi)
    }

    /// The value (midpoint of the bracket; final once [`Bisection::step`] returned `false`).
    pub(crate) fn value(&self) -> f64 {
        0.5 * (self.lo + self.hi)
    }
}

/// `#{eigenvalues of diag(lam) − z zᵀ below x}` (see [`downdated_eigenvalue`]).
fn count_below(lam: &[f64], z: &[f64], x: f64) -> usize {
    let mut count = 0;
    let mut f = 1.0;
    for (&l, &zi) in lam.iter().zip(z) {
        if l < x {
            count += 1;
        }
        let mut d = l - x;
        if d.abs() < f64::MIN_POSITIVE {
            d = -f64::MIN_POSITIVE;
        }
        f -= zi * zi / d;
    }
    if f < 0.0 {
        count += 1;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seq(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                ((s >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
            })
            .collect()
    }

    /// The dropped-trial bisection gives the full bisection's best value and slot, bit for bit:
    /// random buffers, rank-deficient ones (many trials tie at σ = 0, the lowest slot wins),
    /// and buffers with repeated rows (exact ties between trials).
    #[test]
    fn rank_one_trials_equal_the_full_bisection() {
        let (n, p) = (9, 12);
        let mut cases = 0;
        for seed in 0..40u64 {
            let mut w = SearchWorkspace::new(n, p);
            let rank = match seed % 4 {
                0 => n,
                1 => 4,
                _ => 7,
            };
            let basis = DMatrix::from_vec(n, rank, seq(n * rank, seed + 1));
            for l in 0..p {
                let src = if seed % 3 == 0 && l % 4 == 1 {
                    l - 1
                } else {
                    l
                };
                let coef = DVector::from_vec(seq(rank, 100 + seed * 31 + src as u64));
                w.bt.column_mut(l).copy_from(&(&basis * coef));
            }
            w.rows = p;
            let c = DVector::from_vec(seq(n, 999 + seed));
            for k in [n, rank.min(n), 2] {
                w.search_rank_one(&c, k).expect("search");
                let idx = n - k;
                let fast = w.rank_one_trials(idx);
                let reference = w.rank_one_trials_reference(idx);
                assert_eq!(fast.1, reference.1, "seed {seed}, k {k}: slot");
                assert_eq!(
                    fast.0.to_bits(),
                    reference.0.to_bits(),
                    "seed {seed}, k {k}"
                );
                cases += 1;
            }
        }
        assert_eq!(cases, 120);
    }
}
