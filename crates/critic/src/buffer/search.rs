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
    /// `z_l ⊙ z_l` of the [`TRIAL_LANES`] trials of a lockstep group, lane-interleaved
    /// (`z2g[i · TRIAL_LANES + lane]`), `RankOne` route.
    z2g: Vec<f64>,
    /// The `RankOne` trials still in the race (capacity P).
    race: Vec<usize>,
    /// Run-time SIMD selection of the lockstep bisection.
    arch: pulp::Arch,
    /// `RankOne` route, `σ_N` criterion: the eigenvector of the smallest eigenvalue of `H` at
    /// the last search that computed the eigendecomposition (the probe of
    /// [`SearchWorkspace::bounded`]); `None` before the first one.
    probe: Option<Vec<f64>>,
}

/// The `σ_N` search skips the eigendecomposition when the Rayleigh bound on every trial is at
/// most this fraction of the acceptance floor ([`SearchWorkspace::bounded`]).
pub(crate) const BOUND_FRACTION: f64 = 0.5;

/// Bisection steps every `RankOne` trial gets before the trials that cannot win are dropped.
const TRIAL_ROUND: usize = 12;

/// Trials bisected together in lockstep, one per SIMD lane ([`Lockstep`]).
const TRIAL_LANES: usize = 4;

impl Clone for SearchWorkspace {
    fn clone(&self) -> Self {
        // Scratch only: a fresh workspace of the same size is an exact clone for every use.
        let mut w = Self::new(self.n, self.p);
        w.bt.copy_from(&self.bt);
        w.rows = self.rows;
        w.probe.clone_from(&self.probe);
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
            z2g: vec![0.0; n * TRIAL_LANES],
            race: Vec::with_capacity(p),
            arch: pulp::Arch::new(),
            probe: None,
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
            bounded: false,
        })
    }

    /// The `RankOne` route: [`SearchWorkspace::bounded`] first for the `σ_N` criterion, the
    /// eigendecomposition and the trials when the bound does not decide.
    fn search_rank_one(&mut self, c: &DVector<f64>, k: usize) -> Result<SwapSearchReport> {
        if k == self.n {
            if let Some(report) = self.bounded(c) {
                return Ok(report);
            }
        }
        self.search_rank_one_full(c, k)
    }

    /// Decides "no swap" without an eigenvalue when a Rayleigh quotient proves it: for any
    /// vector `v` and every trial `G' = H − y_l y_lᵀ` (`H = G + c cᵀ`),
    /// `λ_min(G') ≤ vᵀG'v / vᵀv ≤ ρ = (‖B v‖² + (cᵀv)²) / vᵀv`, so no trial's `σ_N` exceeds
    /// `sqrt(ρ)`. When `sqrt(ρ) ≤ BOUND_FRACTION · floor` no trial can pass the acceptance test
    /// (`best > current + floor + …`, `current ≥ 0`): the offer is kept, and the report's
    /// `current` and `best` are the upper bounds `‖B v‖ / ‖v‖` and `sqrt(ρ)` (`bounded`).
    /// `v` is the last eigendecomposition's eigenvector of the smallest eigenvalue of `H`: where
    /// `σ_N(B)` is structurally zero (rows confined to a subspace, as on the paper's reference
    /// manifold) it stays a null direction from offer to offer, and `ρ` is round-off.
    ///
    /// The decision is the exact-arithmetic one. The eigenvalue route's computed trial values
    /// carry an absolute error of a few `eps ‖H‖` in `σ²`; `floor² = max(P, N) eps ‖B‖_F²`
    /// and the factor 2 of `BOUND_FRACTION` leave that route no room to accept a swap here
    /// unless its error were about `18 eps ‖B‖_F²` or more. `O(P N)`, against the
    /// eigendecomposition's `O(N³)` and the trials' `O(P N²)`.
    fn bounded(&self, c: &DVector<f64>) -> Option<SwapSearchReport> {
        let v = self.probe.as_ref()?;
        let (n, rows) = (self.n, self.rows);
        let mut bv2 = 0.0;
        for l in 0..rows {
            let col = self.bt.column(l);
            let mut dot = 0.0;
            for i in 0..n {
                dot += col[i] * v[i];
            }
            bv2 += dot * dot;
        }
        let mut cv = 0.0;
        let mut vv = 0.0;
        for i in 0..n {
            cv += c[i] * v[i];
            vv += v[i] * v[i];
        }
        let floor = self.floor();
        let rho = (bv2 + cv * cv) / vv;
        let best = rho.sqrt();
        // A NaN (no finite bound) compares false: the full search decides.
        (best <= BOUND_FRACTION * floor).then(|| SwapSearchReport {
            current: (bv2 / vv).sqrt(),
            best,
            best_slot: 0,
            floor,
            accepted: false,
            bounded: true,
        })
    }

    /// The Gram-route noise floor `sqrt(max(P, N) eps ‖B‖_F²)` from the rows, `‖B‖_F²`
    /// summed as the trace of [`SearchWorkspace::form_gram`]'s `G` (feature by feature, rows
    /// in order): the same value.
    fn floor(&self) -> f64 {
        let mut trace = 0.0;
        for i in 0..self.n {
            let mut gii = 0.0;
            for l in 0..self.rows {
                let y = self.bt[(i, l)];
                gii += y * y;
            }
            trace += gii;
        }
        ((self.rows.max(self.n) as f64) * f64::EPSILON * trace.max(0.0)).sqrt()
    }

    /// The `RankOne` route without the bound: one eigendecomposition of `H`, then every
    /// trial (the reference of [`SearchWorkspace::bounded`]'s tests).
    fn search_rank_one_full(&mut self, c: &DVector<f64>, k: usize) -> Result<SwapSearchReport> {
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
        let probe = self.probe.get_or_insert_with(|| vec![0.0; n]);
        for (i, p) in probe.iter_mut().enumerate() {
            *p = self.u[(i, 0)];
        }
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
            bounded: false,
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
    /// The bisections run [`TRIAL_LANES`] trials at a time in SIMD lockstep ([`Lockstep`]),
    /// each taking exactly its own steps.
    fn rank_one_trials(&mut self, idx: usize) -> (f64, usize) {
        let n = self.n;
        let sigma = |mu: f64| mu.max(0.0).sqrt();
        for l in 0..self.rows {
            self.trial_z(l);
            self.trials[l] = Bisection::new(&self.lam, &self.zs[l * n..(l + 1) * n], idx);
        }
        // The trials still in the race (taken out of the workspace while it is borrowed).
        let mut race = std::mem::take(&mut self.race);
        race.clear();
        race.extend(0..self.rows);
        self.bisect_groups(&race, idx, TRIAL_ROUND);
        let floor = race
            .iter()
            .map(|&l| sigma(self.trials[l].bracket().0))
            .fold(f64::NEG_INFINITY, f64::max);
        // Dropped: a bracket top below the floor (a NaN top is kept, as one by one).
        race.retain(|&l| {
            sigma(self.trials[l].bracket().1).partial_cmp(&floor) != Some(std::cmp::Ordering::Less)
        });
        self.bisect_groups(&race, idx, usize::MAX);
        let mut best = f64::NEG_INFINITY;
        let mut best_slot = 0;
        for &l in &race {
            let v = sigma(self.trials[l].value());
            if v > best {
                best = v;
                best_slot = l;
            }
        }
        self.race = race;
        (best, best_slot)
    }

    /// Advances the bisections of `trials` by up to `steps` steps each (to the end with
    /// `usize::MAX`), [`TRIAL_LANES`] of them at a time in lockstep.
    fn bisect_groups(&mut self, trials: &[usize], idx: usize, steps: usize) {
        let n = self.n;
        for group in trials.chunks(TRIAL_LANES) {
            let mut lanes = [Bisection::finished(); TRIAL_LANES];
            for (lane, &l) in group.iter().enumerate() {
                lanes[lane] = self.trials[l];
                for i in 0..n {
                    let z = self.zs[l * n + i];
                    self.z2g[i * TRIAL_LANES + lane] = z * z;
                }
            }
            for lane in group.len()..TRIAL_LANES {
                for i in 0..n {
                    self.z2g[i * TRIAL_LANES + lane] = 0.0;
                }
            }
            self.arch.dispatch(Lockstep {
                lam: &self.lam,
                z2: &self.z2g,
                j: idx,
                steps,
                lanes: &mut lanes,
            });
            for (lane, &l) in group.iter().enumerate() {
                self.trials[l] = lanes[lane];
            }
        }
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
            bounded: false,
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
        match self.next_mid() {
            Some(mid) => {
                self.take(mid, count_below(lam, z, mid), j);
                true
            }
            None => false,
        }
    }

    /// A bisection that has ended (the padding lanes of a lockstep group).
    const fn finished() -> Self {
        Self {
            lo: 0.0,
            hi: 0.0,
            width: 0.0,
            steps: 0,
            done: true,
        }
    }

    /// The midpoint of the next step, or `None` (and the bisection marked ended) when the
    /// bisection has ended: the first half of [`Bisection::step`].
    #[inline(always)]
    fn next_mid(&mut self) -> Option<f64> {
        if self.done || self.steps >= 256 {
            self.done = true;
            return None;
        }
        let (lo, hi) = (self.lo, self.hi);
        let mid = 0.5 * (lo + hi);
        if !(mid > lo && mid < hi) || hi - lo <= self.width {
            self.done = true;
            return None;
        }
        Some(mid)
    }

    /// The second half of [`Bisection::step`]: `below` eigenvalues lie below `mid`.
    #[inline(always)]
    fn take(&mut self, mid: f64, below: usize, j: usize) {
        if below > j {
            self.hi = mid;
        } else {
            self.lo = mid;
        }
        self.steps += 1;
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

/// [`TRIAL_LANES`] bisections advanced in lockstep by up to `steps` steps each: every lane
/// takes exactly the steps [`Bisection::step`] would (the same midpoints, and counts from
/// [`count_below_lanes`], which computes [`count_below`]'s operations in its order), so the
/// states are bit-identical to stepping the trials one by one. Compiled for the widest SIMD
/// the CPU has (`pulp` dispatch), the lanes of the count are one vector.
struct Lockstep<'a> {
    lam: &'a [f64],
    /// Lane-interleaved `z_i²` (`z2[i · TRIAL_LANES + lane]`).
    z2: &'a [f64],
    j: usize,
    steps: usize,
    lanes: &'a mut [Bisection; TRIAL_LANES],
}

impl pulp::WithSimd for Lockstep<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        for _ in 0..self.steps {
            let mut x = [0.0; TRIAL_LANES];
            let mut live = [false; TRIAL_LANES];
            for (k, b) in self.lanes.iter_mut().enumerate() {
                if let Some(mid) = b.next_mid() {
                    x[k] = mid;
                    live[k] = true;
                }
            }
            if !live.contains(&true) {
                return;
            }
            let below = if S::F64_LANES == TRIAL_LANES {
                count_below_vector(simd, self.lam, self.z2, &x)
            } else {
                count_below_lanes(self.lam, self.z2, &x)
            };
            for (k, b) in self.lanes.iter_mut().enumerate() {
                if live[k] {
                    b.take(x[k], below[k], self.j);
                }
            }
        }
    }
}

/// [`count_below_lanes`] with the lanes as one SIMD vector (`S::F64_LANES == TRIAL_LANES`,
/// AVX2 here): the same IEEE operations per lane (a comparison that is false for NaN, `|d|` by
/// clearing the sign, a select, a subtraction and a division), hence the same bits.
#[inline(always)]
fn count_below_vector<S: pulp::Simd>(
    simd: S,
    lam: &[f64],
    z2: &[f64],
    x: &[f64; TRIAL_LANES],
) -> [usize; TRIAL_LANES] {
    let (z2v, _) = S::as_simd_f64s(z2);
    let xv = simd.partial_load_f64s(x);
    let tiny = simd.splat_f64s(f64::MIN_POSITIVE);
    let neg_tiny = simd.splat_f64s(-f64::MIN_POSITIVE);
    let mut f = simd.splat_f64s(1.0);
    let (one, zero) = (simd.splat_u64s(1), simd.splat_u64s(0));
    let mut count = zero;
    for (&l, &zz) in lam.iter().zip(z2v) {
        let lv = simd.splat_f64s(l);
        count = simd.add_u64s(
            count,
            simd.select_u64s(simd.less_than_f64s(lv, xv), one, zero),
        );
        let d = simd.sub_f64s(lv, xv);
        let small = simd.less_than_f64s(simd.abs_f64s(d), tiny);
        let d = simd.select_f64s(small, neg_tiny, d);
        f = simd.sub_f64s(f, simd.div_f64s(zz, d));
    }
    let negative = simd.less_than_f64s(f, simd.splat_f64s(0.0));
    count = simd.add_u64s(count, simd.select_u64s(negative, one, zero));
    let mut out = [0_u64; TRIAL_LANES];
    simd.partial_store_u64s(&mut out, count);
    out.map(|c| c as usize)
}

/// [`count_below`] at [`TRIAL_LANES`] points `x`, lane `k` with `z_i² = z2[i · TRIAL_LANES +
/// k]`: per lane the same operations in the same order (`z_i · z_i` is formed before, exactly
/// as [`count_below`] forms it), written lane-innermost so that the lanes vectorise.
#[inline(always)]
fn count_below_lanes(lam: &[f64], z2: &[f64], x: &[f64; TRIAL_LANES]) -> [usize; TRIAL_LANES] {
    let mut count = [0_usize; TRIAL_LANES];
    let mut f = [1.0_f64; TRIAL_LANES];
    for (&l, zz) in lam.iter().zip(z2.chunks_exact(TRIAL_LANES)) {
        for k in 0..TRIAL_LANES {
            count[k] += usize::from(l < x[k]);
            let d = l - x[k];
            let d = if d.abs() < f64::MIN_POSITIVE {
                -f64::MIN_POSITIVE
            } else {
                d
            };
            f[k] -= zz[k] / d;
        }
    }
    for k in 0..TRIAL_LANES {
        count[k] += usize::from(f[k] < 0.0);
    }
    count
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

    /// Both lockstep counts (the SIMD vector one at the CPU's width, and the plain lanes of
    /// CPUs without it) equal the scalar count lane by lane, also at the eigenvalues themselves
    /// (`d = 0`, the `MIN_POSITIVE` guard), at NaN and outside the spectrum.
    #[test]
    fn lockstep_counts_equal_the_scalar_count() {
        struct Vector<'a>(&'a [f64], &'a [f64], [f64; TRIAL_LANES]);
        impl pulp::WithSimd for Vector<'_> {
            type Output = [usize; TRIAL_LANES];
            fn with_simd<S: pulp::Simd>(self, simd: S) -> Self::Output {
                if S::F64_LANES == TRIAL_LANES {
                    count_below_vector(simd, self.0, self.1, &self.2)
                } else {
                    count_below_lanes(self.0, self.1, &self.2)
                }
            }
        }
        let n = 23;
        let arch = pulp::Arch::new();
        for seed in 0..200u64 {
            let mut lam = seq(n, seed);
            lam.sort_by(f64::total_cmp);
            let zs: Vec<Vec<f64>> = (0..TRIAL_LANES as u64)
                .map(|k| seq(n, 1000 + seed * 7 + k))
                .collect();
            let mut z2 = vec![0.0; n * TRIAL_LANES];
            for (k, z) in zs.iter().enumerate() {
                for i in 0..n {
                    z2[i * TRIAL_LANES + k] = z[i] * z[i];
                }
            }
            let r = seq(TRIAL_LANES, 5000 + seed);
            let x: [f64; TRIAL_LANES] = std::array::from_fn(|k| match (seed % 5, k) {
                (0, 1) => lam[3],
                (1, 2) => f64::NAN,
                (2, 3) => 10.0,
                _ => r[k],
            });
            let scalar: [usize; TRIAL_LANES] =
                std::array::from_fn(|k| count_below(&lam, &zs[k], x[k]));
            assert_eq!(count_below_lanes(&lam, &z2, &x), scalar, "seed {seed}");
            assert_eq!(arch.dispatch(Vector(&lam, &z2, x)), scalar, "seed {seed}");
        }
    }

    /// The dropped-trial bisection gives the full bisection's best value and slot, bit for bit:
    /// random buffers, rank-deficient ones (many trials tie at σ = 0, the lowest slot wins),
    /// and buffers with repeated rows (exact ties between trials).
    #[test]
    fn rank_one_trials_equal_the_full_bisection() {
        let n = 9;
        let mut cases = 0;
        // 12 trials: three full lockstep groups; 7: a group with padding lanes.
        for (seed, p) in (0..80u64).map(|s| (s % 40, if s < 40 { 12 } else { 7 })) {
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
        assert_eq!(cases, 240);
    }

    /// Loads `p` rows `basis · coef` (coefficients from `seq`) into `w`.
    fn load_span(w: &mut SearchWorkspace, basis: &DMatrix<f64>, p: usize, seed: u64) {
        for l in 0..p {
            let coef = DVector::from_vec(seq(basis.ncols(), seed * 1000 + l as u64));
            w.bt.column_mut(l).copy_from(&(basis * coef));
        }
        w.rows = p;
    }

    /// The Rayleigh bound decides only where the full search keeps, and it decides the
    /// structurally zero `σ_N` of rows confined to a subspace (the paper's buffers: rank 17
    /// of 23). Over offers whose rows move within the subspace (re-evaluated rows), the full
    /// search on the same rows keeps every time with values below half the floor, and the
    /// bound decides after the first offer.
    #[test]
    fn the_bound_decides_structurally_zero_criteria_as_the_full_search() {
        let (n, p, rank) = (23, 25, 17);
        let mut w = SearchWorkspace::new(n, p);
        let basis = DMatrix::from_vec(n, rank, seq(n * rank, 7));
        let mut decided = 0;
        for offer in 0..60u64 {
            load_span(&mut w, &basis, p, offer + 1);
            let c = &basis * DVector::from_vec(seq(rank, 500 + offer));
            let fast = w.search_rank_one(&c, n).expect("search");
            let full = w.clone().search_rank_one_full(&c, n).expect("search");
            let keeps = |r: &SwapSearchReport| {
                r.best <= r.current + r.floor + super::super::SWAP_RELATIVE_MARGIN * r.current
            };
            assert!(keeps(&full), "offer {offer}: {full:?}");
            assert!(keeps(&fast), "offer {offer}: {fast:?}");
            if fast.bounded {
                decided += 1;
                assert!(fast.best <= BOUND_FRACTION * fast.floor, "{fast:?}");
                assert_eq!(fast.floor.to_bits(), full.floor.to_bits(), "the same floor");
                // The full search's values are round-off here, well below the floor.
                assert!(full.best <= BOUND_FRACTION * full.floor, "{full:?}");
            } else {
                assert_eq!(fast, full, "offer {offer}: not bounded, so the full search");
            }
        }
        assert!(decided >= 59, "the bound decided {decided} of 60 offers");
    }

    /// Where a trial can win (rows spanning N − 1 dimensions, a candidate with a component
    /// outside them: the trial matrices have full rank), the bound does not decide and the
    /// search swaps as the full one does, value for value.
    #[test]
    fn the_bound_leaves_winnable_offers_to_the_full_search() {
        let (n, p) = (9, 12);
        let mut w = SearchWorkspace::new(n, p);
        let basis = DMatrix::from_vec(n, n - 1, seq(n * (n - 1), 3));
        let mut swaps = 0;
        for offer in 0..40u64 {
            load_span(&mut w, &basis, p, offer + 1);
            // Every other candidate inside the span (nothing to win), the others outside.
            let inside = &basis * DVector::from_vec(seq(n - 1, 900 + offer));
            let c = if offer % 2 == 0 {
                inside
            } else {
                inside + DVector::from_vec(seq(n, 700 + offer))
            };
            let fast = w.search_rank_one(&c, n).expect("search");
            let full = w.clone().search_rank_one_full(&c, n).expect("search");
            let accept = |r: &SwapSearchReport| {
                r.best > r.current + r.floor + super::super::SWAP_RELATIVE_MARGIN * r.current
            };
            assert_eq!(accept(&fast), accept(&full), "offer {offer}");
            if accept(&full) {
                swaps += 1;
                assert!(!fast.bounded);
                assert_eq!(fast, full, "offer {offer}");
            }
        }
        assert!(swaps >= 15, "{swaps} winnable offers of 20");
    }
}
