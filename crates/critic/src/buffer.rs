//! The experience buffer with its rank check (SPEC §4, \[R5\], \[R6\]; Chowdhary–Johnson 2011).
//!
//! # What is stored
//!
//! `P` slots ([`BufferSettings::capacity`]). Every slot keeps the point `(eta_l, t_l)`, its
//! regressor `Y_l = ∇Phi(eta_l) etadot_l` and its running cost `Theta_l` *as recorded*, plus
//! its weight `w_l` (1, or `1/(1 + Y_lᵀY_l)²` when the law normalises). `B = [Y_1, …, Y_P]ᵀ`
//! (P × N).
//!
//! The two readings of the replayed term (\[R5\], [`Replay`]):
//! - [`Replay::Frozen`]: `(Y_l, Theta_l)` are used as recorded. The buffer keeps
//!   `S = Σ w_l Y_l Y_lᵀ` ([`ExperienceBuffer::s`]) and `b = Σ w_l Y_l Theta_l`
//!   ([`ExperienceBuffer::b`]) up to date by rank-one updates/downdates on every append or swap,
//!   so the replay term `Σ w_l Y_l (Theta_l + Wᵀ Y_l) = b + S W` costs one matrix–vector
//!   product. Round-off drift is bounded by a full recomputation every
//!   [`BufferSettings::recompute_every`] modifications, or on demand
//!   ([`ExperienceBuffer::recompute_sums`]).
//! - [`Replay::Reevaluated`]: the law recomputes `Y_l`, `Theta_l` at `(eta_l, t_l)` under the
//!   current policy. `S` and `b` are still kept, but they are sums of the *recorded* rows and
//!   mean nothing to that law. For the SV-max test the law passes the recomputed rows
//!   (`stored × N`, row `l` = slot `l`) as `current_rows` to [`ExperienceBuffer::offer`]; then
//!   `B` is formed from them (and `Y_last` of the novelty test is the recomputed row of the last
//!   stored slot). Without `current_rows` the recorded rows are used.
//!
//! # Recorders ([`RecorderKind`])
//!
//! Every recorder first refuses non-finite data (an error, counted in
//! [`ExperienceBuffer::refused_nonfinite`], nothing stored) and skips `|Y| <= 1e-8`.
//! - `SvMax { eps_new }` (the paper's): skip if `|Y − Y_last| < eps_new |Y|`; append while not
//!   full; when full, try each of the P swaps "slot l ← candidate" and keep the one maximising
//!   `σ_min(B) = σ_N(B)` if it beats the current value (see *Acceptance* below). With `P < N`,
//!   `σ_N(B) = 0` always and no swap ever happens: use `SvMaxRank`.
//! - `SvMaxRank { rank: r, eps_new }` (\[R6\]): the same with the r-th largest singular value.
//! - `Schedule { period: Δ }`: stores the points offered at `t = 0, Δ, 2Δ, …` until full and
//!   never replaces them. **Rule:** an offer at `t` is taken iff `k = round(t/Δ) >= k_next` and
//!   `|t − kΔ| <= ½ min(record_period, Δ)`; then `k_next = k + 1`. Offers arrive every
//!   `record_period` (10 ms), so exactly the offer nearest to each instant `kΔ` is taken, for any
//!   round-off in `t`. An instant whose offer was skipped (`|Y| <= 1e-8`) is lost, not taken
//!   later. With `BufferSettings::sliding`, a full buffer takes each scheduled point in place
//!   of the oldest one (slots in turn): a sliding window of the last `P` points.
//!
//! # The swap search ([`SwapSearch`]) and \[R6\]
//!
//! The criterion is `σ_k(B')` with `k = N` (SvMax) or `k = r` (SvMaxRank), over the P trial
//! matrices `B'` (row l replaced by the candidate `c`). Three equivalent computations:
//! - `Plain`: P SVDs of the `P × N` trial matrices (faer). The test oracle.
//! - `Gram`: with `G = BᵀB`, the trial Gram matrix is `G' = G − y_l y_lᵀ + c cᵀ` and
//!   `σ_k(B') = sqrt(λ_{N−k+1}(G'))` (ascending, 1-based): P symmetric `N × N` eigenvalue
//!   problems, no vectors.
//! - `RankOne` (default): `H = G + c cᵀ` is the same for every trial, and `G' = H − y_l y_lᵀ`
//!   is a rank-one *downdate* of it. One eigendecomposition `H = QΛQᵀ` per offer; then for each
//!   `l`, with `z = Qᵀ y_l`, the eigenvalues `μ` of `Λ − z zᵀ` interlace (`λ_{j−1} <= μ_j <= λ_j`)
//!   and the number of them below `x` is `#{λ_i < x} + [f(x) < 0]`, `f(x) = 1 − Σ z_i²/(λ_i − x)`
//!   (Haynsworth inertia of the bordered matrix `[[Λ − x, z], [zᵀ, 1]]`). Bisection on this count
//!   inside the interlacing bracket gives the one eigenvalue needed in `O(N)` per step, so a
//!   trial costs `O(N²)` (forming `z`) instead of `O(N³)`. Like LAPACK's `dstebz`, bisection on
//!   an inertia count is backward stable: the eigenvalue is exact for a matrix within
//!   `O(eps ‖H‖)`, the same accuracy as the `Gram` route.
//!   For the `σ_N` criterion (`SvMax`) the route first tries a Rayleigh bound: with `v` the
//!   last eigendecomposition's eigenvector of the smallest eigenvalue of `H`, every trial has
//!   `λ_min(G') ≤ (‖B v‖² + (cᵀv)²)/vᵀv`; when the square root of that is at most half the
//!   acceptance floor, no trial can be accepted and the offer is kept without any eigenvalue
//!   (`O(P N)`; [`SwapSearchReport::bounded`]). Where `σ_N(B)` is structurally zero (the
//!   paper's buffers, rank 17 of 23: see below) `v` stays a null direction and every offer is
//!   decided so. The `Gram` and `Plain` routes never take the bound.
//!
//! **Precision (\[R6\]).** Eigenvalues of a Gram matrix carry an absolute error
//! `~ max(P, N) eps λ_max = max(P, N) eps σ_max²`, so a singular value obtained as `sqrt(λ)` is
//! only known to `~ sqrt(max(P, N) eps) σ_max ≈ 7e-8 σ_max` (N = 23, P = 25) when it is small;
//! the SVD knows it to `max(P, N) eps σ_max`. On the paper's experiment `σ_min(B)` is structurally
//! zero (rank 17 < 23, see the tests) and every value compared is round-off.
//!
//! **Acceptance.** A swap is made only if the best trial beats the current value by more than
//! the noise of the route used: `best > current + floor + 1e-9 current`, with
//! `floor = max(P, N) eps σ_max(B)` (Plain) or `floor = sqrt(max(P, N) eps ‖B‖_F²)` (Gram,
//! RankOne; `‖B‖_F >= σ_max`, so this bound is conservative and the same for both routes). Ties
//! and round-off therefore never cause a swap; a criterion that is structurally zero (σ_min at
//! rank < N) never swaps in the Gram routes. Among equal best trials the lowest slot wins. The
//! routes make the same decisions whenever the criterion values are separated by more than the
//! floor (tested).
//!
//! # The paper's experiment and Assumption 3
//!
//! For the paper's basis ([`crate::PolynomialBasis::paper`]) and points on the paper's
//! reference manifold (`4x_r1² + x_r3² = 1`, `x_r2² + x_r4² = 1`, i.e. `eta5..8 = x_r`), with
//! any error `e` and error rate, the regressors `Y = ∇Phi(eta) etadot` span exactly **17**
//! dimensions (test `buffer_rank.rs`: σ_17 ≈ 8.5e-3, σ_18 ≈ 2e-16 with σ_max ≈ 1.5). So
//! `rank(BBᵀ) = 23`, the paper's Assumption 3, is never reached on the paper's experiment,
//! however the buffer is filled. Since `Y·W = d/dt (Wᵀ Phi)` along the motion, a null direction
//! is a combination of features that is constant along every admissible motion on the manifold.
//! The six, found by the diagnostics (`null_space_sparse`) and matching the hand derivation,
//! are (in the features' own scaling, `Phi_k = ½ monomial`):
//!
//! ```text
//! i = 1, 2:  4·[ηi²η5²] + [ηi²η7²] − [ηi²]      (½ηi²(4η5² + η7² − 1))
//! i = 1, 2:    [ηi²η6²] + [ηi²η8²] − [ηi²]      (½ηi²(η6² + η8² − 1))
//! i = 3, 4:  4·[ηi²η5²] + [ηi²η7²] − [ηi²η6²] − [ηi²η8²]   (½ηi²(4η5² + η7² − η6² − η8²))
//! ```
//!
//! They vanish on the manifold and stem from `d/dt(4x_r1² + x_r3²) = 0` and
//! `d/dt(x_r2² + x_r4²) = 0` along the reference (for i = 3, 4 only their difference appears,
//! because η3², η4² are not in the basis). Consequences:
//! - weights along these six directions are not identifiable from the Bellman residual. Every
//!   regressor, current or stored, is orthogonal to them, so with `Gamma = I` the law never
//!   moves `W` along them: those components keep their initial values exactly;
//! - they are also harmless on the reference: each combination vanishes on the manifold, and so
//!   does its gradient with respect to `e` (e.g. `∂/∂η1 ½η1²(4η5² + η7² − 1) = 0` there), so
//!   neither `V` nor the policy `mu = −½R⁻¹Gᵀ∇Phiᵀ W` (G acts on the `e` part) depends on them;
//! - the σ_min(B) that SV-max maximises is round-off (\[R6\]). With the acceptance margin SV-max
//!   then never swaps (0 swaps in the test); the rank-aware `SvMaxRank { rank: 17 }` is the
//!   meaningful recorder, and `rank_b = 17 < required_rank = 23` is a diagnostic to report, not
//!   a failure.

use nalgebra::{DMatrix, DVector, SVector};
use serde::{Deserialize, Serialize};

use crate::{Basis, Error, Field, Result};

mod diagnostics;
mod search;

pub use diagnostics::{BufferDiagnostics, BufferSummary, NullDirection};
use search::SearchWorkspace;

/// Rank, singular values and named null space of any stack of regressor rows (`S × N`, one
/// row `Yᵀ` per point), with the buffer's tolerance `max(S, N) · eps · σ_max` (SPEC §4): the
/// same report as [`ExperienceBuffer::diagnostics`], for rows the caller assembled (e.g. the
/// basis pre-flight's samples under the initial policy). `size` is the number of rows, `swaps`
/// and `refused_nonfinite` are 0.
///
/// # Errors
/// [`Error::DimensionMismatch`] if `names` does not have one name per column;
/// [`Error::InvalidSetting`] for a non-finite entry; [`Error::Decomposition`] if the SVD fails.
pub fn regressor_diagnostics(rows: &DMatrix<f64>, names: &[String]) -> Result<BufferDiagnostics> {
    if names.len() != rows.ncols() {
        return Err(Error::DimensionMismatch {
            what: "feature names (one per regressor column)".into(),
            expected: rows.ncols(),
            got: names.len(),
        });
    }
    if let Some(v) = rows.iter().find(|v| !v.is_finite()) {
        return Err(Error::InvalidSetting {
            name: "regressor rows".into(),
            field: None,
            value: *v,
            reason: "non-finite entry".into(),
        });
    }
    diagnostics::diagnose(rows, rows.nrows(), names, None, 0, 0)
}

/// Regressors with `|Y| <=` this are skipped by every recorder (SPEC §4).
pub const MIN_REGRESSOR_NORM: f64 = 1e-8;

/// Relative part of the swap acceptance margin (see the module docs).
pub const SWAP_RELATIVE_MARGIN: f64 = 1e-9;

/// Which reading of the replayed term the law uses (\[R5\]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Replay {
    /// `(Y_l, Theta_l)` used as recorded (the paper read literally, off-policy).
    #[default]
    Frozen,
    /// `(eta_l, t_l)` re-evaluated under the current policy (Kamalapurkar et al. 2016).
    Reevaluated,
}

impl Replay {
    /// The reading's name as settings and `metrics.json` write it (its serde form):
    /// `frozen`, `reevaluated`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Replay::Frozen => "frozen",
            Replay::Reevaluated => "reevaluated",
        }
    }
}

/// The recording rule (SPEC §4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecorderKind {
    /// Chowdhary–Johnson singular-value maximisation of `σ_min(B)`; `eps_new ∈ (0, 1)` is the
    /// novelty threshold (`|Y − Y_last| < eps_new |Y|` → skip).
    SvMax {
        /// Novelty threshold, dimensionless, in (0, 1). Paper: 0.1.
        eps_new: f64,
    },
    /// \[R6\]: maximise the `rank`-th largest singular value instead (`1 <= rank <= min(P, N)`).
    SvMaxRank {
        /// Which singular value (1-based, largest first). Paper's experiment: 17.
        rank: usize,
        /// Novelty threshold, dimensionless, in (0, 1).
        eps_new: f64,
    },
    /// Deterministic: the points offered at `t = 0, Δ, 2Δ, …` until full, never replaced.
    Schedule {
        /// `Δ` in seconds, > 0. SPEC: 0.1 s.
        period: f64,
    },
}

impl Default for RecorderKind {
    fn default() -> Self {
        RecorderKind::SvMax { eps_new: 0.1 }
    }
}

/// How the SV-max swap search computes the trial singular values (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SwapSearch {
    /// One eigendecomposition per offer, then a rank-one-downdate bisection per trial.
    #[default]
    RankOne,
    /// One `N × N` symmetric eigenvalue problem per trial.
    Gram,
    /// One `P × N` SVD per trial (oracle).
    Plain,
}

/// Buffer settings (plain, serde). Checked once by [`BufferSettings::validate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BufferSettings {
    /// Number of slots `P` (>= 1). Paper: 25.
    pub capacity: usize,
    /// Recording rule.
    pub recorder: RecorderKind,
    /// Reading of the replayed term.
    pub replay: Replay,
    /// Absolute tolerance on singular values of `B` for the numerical rank; `None` gives
    /// `max(rows, N) · eps · σ_max(B)`.
    pub rank_tolerance: Option<f64>,
    /// Whether the law normalises (`w_l = 1/(1 + Y_lᵀY_l)²` in `S`, `b`); else `w_l = 1`.
    pub normalise: bool,
    /// Swap-search computation.
    pub search: SwapSearch,
    /// Interval between offers from the caller, in seconds (> 0); sets the `Schedule`
    /// acceptance window. SPEC: 0.01 s.
    pub record_period: f64,
    /// Recompute `S` and `b` from the slots after this many incremental modifications
    /// (0 = never automatically).
    pub recompute_every: usize,
    /// Time (s, >= 0) of the first offer: a caller that offers every `record_period` starts
    /// at this time (the controller does), so that the buffer holds points from `t >=
    /// record_start` only (e.g. after the transient, where a basis represents the value).
    /// Default 0 (the paper: from the start).
    pub record_start: f64,
    /// `Schedule` only: once the buffer is full, each scheduled point replaces the oldest
    /// stored one (slots in turn, counted as swaps), so that the buffer is a sliding window of
    /// the last `P` scheduled points (`P Δ` seconds) and forgets the transient; otherwise a
    /// full schedule skips every offer. Ignored by the SV-max recorders. Default false (SPEC
    /// §4's schedule: never replaced).
    pub sliding: bool,
}

impl Default for BufferSettings {
    fn default() -> Self {
        Self {
            capacity: 25,
            recorder: RecorderKind::default(),
            replay: Replay::default(),
            rank_tolerance: None,
            normalise: false,
            search: SwapSearch::default(),
            record_period: 0.01,
            recompute_every: 100,
            record_start: 0.0,
            sliding: false,
        }
    }
}

/// [`BufferSettings`] checked against a basis size `N`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidBufferSettings {
    settings: BufferSettings,
    n_features: usize,
}

impl ValidBufferSettings {
    /// The checked settings.
    #[must_use]
    pub fn settings(&self) -> &BufferSettings {
        &self.settings
    }
    /// `N`.
    #[must_use]
    pub fn n_features(&self) -> usize {
        self.n_features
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

fn check_eps_new(eps_new: f64) -> Result<()> {
    if eps_new.is_finite() && eps_new > 0.0 && eps_new < 1.0 {
        Ok(())
    } else {
        Err(invalid(
            "eps_new",
            eps_new,
            "must lie in the open interval (0, 1)",
        ))
    }
}

impl BufferSettings {
    /// Checks every setting for a basis of `n_features` features.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for `capacity = 0`, `n_features = 0`, `eps_new ∉ (0, 1)`,
    /// `period <= 0` or non-finite, `rank = 0` or `rank > min(P, N)`, a negative or non-finite
    /// `rank_tolerance`, a non-positive or non-finite `record_period`.
    pub fn validate(&self, n_features: usize) -> Result<ValidBufferSettings> {
        if self.capacity == 0 {
            return Err(invalid(
                "capacity",
                0.0,
                "the buffer needs at least one slot",
            ));
        }
        if n_features == 0 {
            return Err(invalid("n_features", 0.0, "the basis has no features"));
        }
        match self.recorder {
            RecorderKind::SvMax { eps_new } => check_eps_new(eps_new)?,
            RecorderKind::SvMaxRank { rank, eps_new } => {
                check_eps_new(eps_new)?;
                let max = self.capacity.min(n_features);
                if rank == 0 || rank > max {
                    return Err(invalid(
                        "rank",
                        rank as f64,
                        &format!("must be in 1..=min(capacity, N) = 1..={max}"),
                    ));
                }
            }
            RecorderKind::Schedule { period } => {
                if !(period.is_finite() && period > 0.0) {
                    return Err(invalid("period", period, "must be finite and > 0 (s)"));
                }
            }
        }
        if let Some(tol) = self.rank_tolerance {
            if !(tol.is_finite() && tol >= 0.0) {
                return Err(invalid("rank_tolerance", tol, "must be finite and >= 0"));
            }
        }
        if !(self.record_period.is_finite() && self.record_period > 0.0) {
            return Err(invalid(
                "record_period",
                self.record_period,
                "must be finite and > 0 (s)",
            ));
        }
        Ok(ValidBufferSettings {
            settings: *self,
            n_features,
        })
    }
}

/// Why an offer was not stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkipReason {
    /// `|Y| <= 1e-8`.
    SmallRegressor,
    /// `|Y − Y_last| < eps_new |Y|` (SV-max recorders).
    NotNovel,
    /// `t` is not (within the window) an unused multiple of the schedule period.
    OffSchedule,
    /// The schedule's buffer is full; it never replaces.
    Full,
}

/// What an offer did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OfferOutcome {
    /// Stored in the given (0-based) slot, which was empty.
    Appended(usize),
    /// Replaced the given (0-based) slot (SV-max improvement).
    Swapped {
        /// 0-based slot index.
        slot: usize,
    },
    /// The buffer was full and no swap improved the criterion beyond the tolerance.
    Kept,
    /// Not considered.
    Skipped(SkipReason),
}

/// Where an offer in the `Reevaluated` reading gets the current rows of the stored slots, and
/// what it does before storing: asked only when needed ([`ExperienceBuffer::offer_lazy`]), so
/// that an offer that is skipped (full schedule, candidate not novel) costs nothing beyond its
/// own checks.
pub trait RowSource<const D: usize> {
    /// `|Y − Y_l|²` for the current row `Y_l` of stored slot `l`, summed over the features in
    /// order (as [`novelty_distance2`]).
    ///
    /// # Errors
    /// Implementation-defined (e.g. a non-finite policy at the slot).
    fn distance2(&mut self, slots: &[Slot<D>], l: usize, y: &DVector<f64>) -> Result<f64>;
    /// The current rows of all stored slots (`slots.len() × N`, row l = slot l).
    ///
    /// # Errors
    /// Implementation-defined.
    fn rows(&mut self, slots: &[Slot<D>]) -> Result<&DMatrix<f64>>;
    /// Called once before the candidate is stored (appended or swapped in); an error stores
    /// nothing.
    ///
    /// # Errors
    /// Implementation-defined.
    fn before_store(&mut self) -> Result<()>;
}

/// `Σ_i (y_i − row(i))²` in feature order: the novelty test's distance (`|Y − Y_last|²`).
pub fn novelty_distance2(y: &DVector<f64>, row: impl Fn(usize) -> f64) -> f64 {
    let mut d2 = 0.0;
    for (i, &yi) in y.iter().enumerate() {
        let yl = row(i);
        d2 += (yi - yl) * (yi - yl);
    }
    d2
}

/// The rows given up front (the recorded rows when `None`), nothing to do before storing: the
/// plain [`ExperienceBuffer::offer`].
struct GivenRows<'a>(Option<&'a DMatrix<f64>>);

impl<const D: usize> RowSource<D> for GivenRows<'_> {
    fn distance2(&mut self, slots: &[Slot<D>], l: usize, y: &DVector<f64>) -> Result<f64> {
        Ok(match self.0 {
            Some(r) => novelty_distance2(y, |i| r[(l, i)]),
            None => novelty_distance2(y, |i| slots[l].y[i]),
        })
    }
    fn rows(&mut self, slots: &[Slot<D>]) -> Result<&DMatrix<f64>> {
        self.0.ok_or_else(|| Error::DimensionMismatch {
            what: "current_rows (recorded rows are used instead)".into(),
            expected: slots.len(),
            got: 0,
        })
    }
    fn before_store(&mut self) -> Result<()> {
        Ok(())
    }
}

/// The criterion values of the last swap search (for logs and tests).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SwapSearchReport {
    /// `σ_k(B)` before the offer.
    pub current: f64,
    /// Best `σ_k(B')` over the trials.
    pub best: f64,
    /// 0-based slot of the best trial.
    pub best_slot: usize,
    /// The route's noise floor used in the acceptance test.
    pub floor: f64,
    /// Whether the swap was made.
    pub accepted: bool,
    /// Whether a Rayleigh bound decided that no trial can pass (the `RankOne` route's `σ_N`
    /// criterion, see the module docs): then `current` and `best` are upper bounds of the
    /// two values, `best_slot` is 0, and no eigenvalue was computed.
    #[serde(default)]
    pub bounded: bool,
}

/// One stored point.
#[derive(Debug, Clone, PartialEq)]
pub struct Slot<const D: usize> {
    /// `eta_l`.
    pub eta: SVector<f64, D>,
    /// Recording time `t_l` (s).
    pub t: f64,
    /// Regressor `Y_l` as recorded (length N).
    pub y: DVector<f64>,
    /// Running cost `Theta_l` as recorded.
    pub theta: f64,
    /// Weight `w_l` in `S` and `b` (1, or `1/(1 + Y_lᵀY_l)²` when normalising).
    pub weight: f64,
}

/// The experience buffer (see the module docs). All storage is allocated at construction; an
/// offer with the `RankOne` or `Gram` search does not allocate.
#[derive(Debug, Clone)]
pub struct ExperienceBuffer<const D: usize> {
    settings: ValidBufferSettings,
    slots: Vec<Slot<D>>,
    stored: usize,
    last: Option<usize>,
    swaps: usize,
    refused_nonfinite: usize,
    schedule_next: i64,
    s: DMatrix<f64>,
    b: DVector<f64>,
    modifications: usize,
    last_search: Option<SwapSearchReport>,
    work: SearchWorkspace,
}

/// The first non-finite part of an offer, named.
fn nonfinite_offer<const D: usize>(
    t: f64,
    eta: &SVector<f64, D>,
    y: &DVector<f64>,
    theta: f64,
) -> Option<&'static str> {
    if !t.is_finite() {
        Some("offered time")
    } else if !eta.iter().all(|v| v.is_finite()) {
        Some("offered eta")
    } else if !y.iter().all(|v| v.is_finite()) {
        Some("offered regressor Y")
    } else if !theta.is_finite() {
        Some("offered Theta")
    } else {
        None
    }
}

impl<const D: usize> ExperienceBuffer<D> {
    /// A buffer for a basis of `n_features` features.
    ///
    /// # Errors
    /// As [`BufferSettings::validate`].
    pub fn new(settings: &BufferSettings, n_features: usize) -> Result<Self> {
        Ok(Self::from_valid(settings.validate(n_features)?))
    }

    /// A buffer from checked settings.
    #[must_use]
    pub fn from_valid(settings: ValidBufferSettings) -> Self {
        let n = settings.n_features;
        let p = settings.settings.capacity;
        let slot = Slot {
            eta: SVector::zeros(),
            t: 0.0,
            y: DVector::zeros(n),
            theta: 0.0,
            weight: 1.0,
        };
        Self {
            settings,
            slots: vec![slot; p],
            stored: 0,
            last: None,
            swaps: 0,
            refused_nonfinite: 0,
            schedule_next: 0,
            s: DMatrix::zeros(n, n),
            b: DVector::zeros(n),
            modifications: 0,
            last_search: None,
            work: SearchWorkspace::new(n, p),
        }
    }

    /// Offers a candidate `(t, eta, Y, Theta)` with the configured search. `current_rows`: in
    /// `Reevaluated` mode, the regressors of the stored slots recomputed with the current `W`
    /// (`stored() × N`, row l = slot l), used to form `B` for the SV-max test and `Y_last`
    /// for the novelty test; ignored in `Frozen` mode.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if `y` is not of length N or `current_rows` is not
    /// `stored × N`; [`Error::NonFinite`] (counted, nothing stored) if `t`, `eta`, `y`, `theta`
    /// or `current_rows` has a non-finite entry; [`Error::Decomposition`] if faer fails.
    pub fn offer(
        &mut self,
        t: f64,
        eta: &SVector<f64, D>,
        y: &DVector<f64>,
        theta: f64,
        current_rows: Option<&DMatrix<f64>>,
    ) -> Result<OfferOutcome> {
        let search = self.settings.settings.search;
        self.offer_with(search, t, eta, y, theta, current_rows)
    }

    /// [`ExperienceBuffer::offer`] with the `Plain` search (the oracle).
    ///
    /// # Errors
    /// As [`ExperienceBuffer::offer`].
    pub fn offer_plain(
        &mut self,
        t: f64,
        eta: &SVector<f64, D>,
        y: &DVector<f64>,
        theta: f64,
        current_rows: Option<&DMatrix<f64>>,
    ) -> Result<OfferOutcome> {
        self.offer_with(SwapSearch::Plain, t, eta, y, theta, current_rows)
    }

    /// [`ExperienceBuffer::offer`] with an explicit search route.
    ///
    /// # Errors
    /// As [`ExperienceBuffer::offer`].
    pub fn offer_with(
        &mut self,
        search: SwapSearch,
        t: f64,
        eta: &SVector<f64, D>,
        y: &DVector<f64>,
        theta: f64,
        current_rows: Option<&DMatrix<f64>>,
    ) -> Result<OfferOutcome> {
        let n = self.settings.n_features;
        self.check_offered_len(y)?;
        let rows = match (self.settings.settings.replay, current_rows) {
            (Replay::Reevaluated, Some(r)) => {
                if r.nrows() != self.stored {
                    return Err(Error::DimensionMismatch {
                        what: "current_rows rows (stored slots)".into(),
                        expected: self.stored,
                        got: r.nrows(),
                    });
                }
                if r.ncols() != n {
                    return Err(Error::DimensionMismatch {
                        what: "current_rows columns (basis size N)".into(),
                        expected: n,
                        got: r.ncols(),
                    });
                }
                Some(r)
            }
            _ => None,
        };
        let nonfinite = nonfinite_offer(t, eta, y, theta).or_else(|| {
            rows.is_some_and(|r| !r.iter().all(|v| v.is_finite()))
                .then_some("current_rows")
        });
        if let Some(what) = nonfinite {
            self.refused_nonfinite += 1;
            return Err(Error::NonFinite {
                what: what.into(),
                time: t,
            });
        }
        self.offer_core(
            search,
            t,
            eta,
            y,
            theta,
            rows.is_some(),
            &mut GivenRows(rows),
        )
    }

    /// [`ExperienceBuffer::offer`] in the `Reevaluated` reading with the current rows asked of
    /// `src` only when the recorder needs them (the novelty test: the last stored slot's row;
    /// a swap search: all rows), and `src.before_store()` called before the candidate is
    /// stored. Decisions and results equal [`ExperienceBuffer::offer`] given the same rows;
    /// an offer that is skipped asks for no rows. In `Frozen` the recorded rows are used and
    /// `src` is asked only `before_store`.
    ///
    /// # Errors
    /// As [`ExperienceBuffer::offer`]; [`Error::NonFinite`] (counted) if the rows `src` gives
    /// are not finite; the errors of `src`.
    pub fn offer_lazy(
        &mut self,
        t: f64,
        eta: &SVector<f64, D>,
        y: &DVector<f64>,
        theta: f64,
        src: &mut dyn RowSource<D>,
    ) -> Result<OfferOutcome> {
        self.check_offered_len(y)?;
        if let Some(what) = nonfinite_offer(t, eta, y, theta) {
            self.refused_nonfinite += 1;
            return Err(Error::NonFinite {
                what: what.into(),
                time: t,
            });
        }
        let search = self.settings.settings.search;
        let reevaluated = self.settings.settings.replay == Replay::Reevaluated;
        self.offer_core(search, t, eta, y, theta, reevaluated, src)
    }

    /// The recorder's decision and the store, after the input checks; `current` says whether
    /// `src` gives the current rows (else the recorded rows are used).
    #[allow(clippy::too_many_arguments)]
    fn offer_core(
        &mut self,
        search: SwapSearch,
        t: f64,
        eta: &SVector<f64, D>,
        y: &DVector<f64>,
        theta: f64,
        current: bool,
        src: &mut dyn RowSource<D>,
    ) -> Result<OfferOutcome> {
        let n = self.settings.n_features;
        let y_norm = y.norm();
        if y_norm <= MIN_REGRESSOR_NORM {
            return Ok(OfferOutcome::Skipped(SkipReason::SmallRegressor));
        }
        let p = self.settings.settings.capacity;
        match self.settings.settings.recorder {
            RecorderKind::Schedule { period } => {
                let full = self.stored >= p;
                if full && !self.settings.settings.sliding {
                    return Ok(OfferOutcome::Skipped(SkipReason::Full));
                }
                let window = 0.5 * self.settings.settings.record_period.min(period);
                let kf = (t / period).round();
                // |t| / period beyond i64 range is off any reachable schedule.
                if kf.abs() >= 9.0e15 {
                    return Ok(OfferOutcome::Skipped(SkipReason::OffSchedule));
                }
                let k = kf as i64;
                if k < self.schedule_next || (t - kf * period).abs() > window {
                    return Ok(OfferOutcome::Skipped(SkipReason::OffSchedule));
                }
                src.before_store()?;
                self.schedule_next = k + 1;
                if full {
                    // Slots were filled in time order and are replaced in turn: slot
                    // `swaps mod P` holds the oldest point.
                    let slot = self.swaps % p;
                    self.replace(slot, t, eta, y, theta);
                    Ok(OfferOutcome::Swapped { slot })
                } else {
                    Ok(OfferOutcome::Appended(self.append(t, eta, y, theta)))
                }
            }
            RecorderKind::SvMax { eps_new } | RecorderKind::SvMaxRank { eps_new, .. } => {
                if let Some(l) = self.last {
                    let d2 = if current {
                        src.distance2(&self.slots[..self.stored], l, y)?
                    } else {
                        novelty_distance2(y, |i| self.slots[l].y[i])
                    };
                    if d2.sqrt() < eps_new * y_norm {
                        return Ok(OfferOutcome::Skipped(SkipReason::NotNovel));
                    }
                }
                if self.stored < p {
                    src.before_store()?;
                    return Ok(OfferOutcome::Appended(self.append(t, eta, y, theta)));
                }
                let k = match self.settings.settings.recorder {
                    RecorderKind::SvMaxRank { rank, .. } => rank,
                    _ => n,
                };
                let rows = if current {
                    let r = src.rows(&self.slots[..self.stored])?;
                    if !r.iter().all(|v| v.is_finite()) {
                        self.refused_nonfinite += 1;
                        return Err(Error::NonFinite {
                            what: "current_rows".into(),
                            time: t,
                        });
                    }
                    Some(r)
                } else {
                    None
                };
                self.work.load_rows(&self.slots[..self.stored], rows);
                let report = self.work.search(search, y, k)?;
                let margin = report.floor + SWAP_RELATIVE_MARGIN * report.current;
                let accepted = report.best > report.current + margin;
                self.last_search = Some(SwapSearchReport { accepted, ..report });
                if accepted {
                    src.before_store()?;
                    self.replace(report.best_slot, t, eta, y, theta);
                    Ok(OfferOutcome::Swapped {
                        slot: report.best_slot,
                    })
                } else {
                    Ok(OfferOutcome::Kept)
                }
            }
        }
    }

    fn check_offered_len(&self, y: &DVector<f64>) -> Result<()> {
        let n = self.settings.n_features;
        if y.len() == n {
            Ok(())
        } else {
            Err(Error::DimensionMismatch {
                what: "offered regressor Y (basis size N)".into(),
                expected: n,
                got: y.len(),
            })
        }
    }

    fn weight_of(&self, y: &DVector<f64>) -> f64 {
        if self.settings.settings.normalise {
            let d = 1.0 + y.norm_squared();
            1.0 / (d * d)
        } else {
            1.0
        }
    }

    fn write_slot(
        &mut self,
        l: usize,
        t: f64,
        eta: &SVector<f64, D>,
        y: &DVector<f64>,
        theta: f64,
    ) {
        let w = self.weight_of(y);
        let slot = &mut self.slots[l];
        slot.eta.copy_from(eta);
        slot.t = t;
        slot.y.copy_from(y);
        slot.theta = theta;
        slot.weight = w;
        self.s.ger(w, &slot.y, &slot.y, 1.0);
        self.b.axpy(w * theta, &slot.y, 1.0);
        self.last = Some(l);
    }

    fn append(&mut self, t: f64, eta: &SVector<f64, D>, y: &DVector<f64>, theta: f64) -> usize {
        let l = self.stored;
        self.write_slot(l, t, eta, y, theta);
        self.stored += 1;
        self.note_modification();
        l
    }

    fn replace(&mut self, l: usize, t: f64, eta: &SVector<f64, D>, y: &DVector<f64>, theta: f64) {
        {
            let old = &self.slots[l];
            self.s.ger(-old.weight, &old.y, &old.y, 1.0);
            self.b.axpy(-old.weight * old.theta, &old.y, 1.0);
        }
        self.write_slot(l, t, eta, y, theta);
        self.swaps += 1;
        self.note_modification();
    }

    fn note_modification(&mut self) {
        self.modifications += 1;
        let every = self.settings.settings.recompute_every;
        if every > 0 && self.modifications >= every {
            self.recompute_sums();
        }
    }

    /// Recomputes `S` and `b` from the stored slots (bounds the drift of the incremental
    /// updates).
    pub fn recompute_sums(&mut self) {
        self.s.fill(0.0);
        self.b.fill(0.0);
        for slot in &self.slots[..self.stored] {
            self.s.ger(slot.weight, &slot.y, &slot.y, 1.0);
            self.b.axpy(slot.weight * slot.theta, &slot.y, 1.0);
        }
        self.modifications = 0;
    }

    /// `S = Σ w_l Y_l Y_lᵀ` over the stored slots (N × N), recorded rows.
    #[must_use]
    pub fn s(&self) -> &DMatrix<f64> {
        &self.s
    }

    /// `b = Σ w_l Y_l Theta_l` over the stored slots (N), recorded rows.
    #[must_use]
    pub fn b(&self) -> &DVector<f64> {
        &self.b
    }

    /// The fixed point `W_f = −S⁺ b` of the `Frozen` replayed law `Ẇ = −Γ k_e (b + S W)`
    /// (the law once the current-point term has vanished), and the rank of `S` used: the
    /// minimum-norm least-squares solution of the recorded Bellman equations
    /// `Θ_l + Wᵀ Y_l = 0` (module docs of [`crate::law`]). `S⁺` from the symmetric
    /// eigen-decomposition with the rank tolerance `N · eps · λ_max(S)`.
    ///
    /// # Errors
    /// [`Error::Decomposition`] if the eigen-decomposition fails.
    pub fn frozen_fixed_point(&self) -> Result<(DVector<f64>, usize)> {
        let (s, b) = (&self.s, &self.b);
        let n = s.nrows();
        let evd = crate::care::to_faer(s)
            .self_adjoint_eigen(faer::Side::Lower)
            .map_err(|e| Error::Decomposition {
                what: format!("eigen-decomposition of S: {e:?}"),
            })?;
        let u = crate::care::to_na(evd.U());
        let lam: Vec<f64> = (0..n).map(|i| evd.S().column_vector()[i]).collect();
        let lmax = lam.iter().copied().fold(0.0, f64::max);
        let tol = n as f64 * f64::EPSILON * lmax;
        let mut x = DVector::zeros(n);
        let mut rank = 0;
        for (i, &l) in lam.iter().enumerate() {
            if l > tol {
                rank += 1;
                let ui = u.column(i);
                x -= ui * (ui.dot(b) / l);
            }
        }
        Ok((x, rank))
    }

    /// The stored slots (`stored()` of them, slot l at index l).
    #[must_use]
    pub fn slots(&self) -> &[Slot<D>] {
        &self.slots[..self.stored]
    }

    /// Number of stored points.
    #[must_use]
    pub fn stored(&self) -> usize {
        self.stored
    }

    /// `P`.
    #[must_use]
    pub fn capacity(&self) -> usize {
        self.settings.settings.capacity
    }

    /// Whether all `P` slots are used.
    #[must_use]
    pub fn is_full(&self) -> bool {
        self.stored >= self.capacity()
    }

    /// `N`.
    #[must_use]
    pub fn n_features(&self) -> usize {
        self.settings.n_features
    }

    /// Number of swaps made so far.
    #[must_use]
    pub fn swaps(&self) -> usize {
        self.swaps
    }

    /// Number of offers refused because of non-finite data.
    #[must_use]
    pub fn refused_nonfinite(&self) -> usize {
        self.refused_nonfinite
    }

    /// The replay reading.
    #[must_use]
    pub fn replay(&self) -> Replay {
        self.settings.settings.replay
    }

    /// The checked settings.
    #[must_use]
    pub fn settings(&self) -> &ValidBufferSettings {
        &self.settings
    }

    /// The criterion values of the last swap search, if any.
    #[must_use]
    pub fn last_search(&self) -> Option<&SwapSearchReport> {
        self.last_search.as_ref()
    }

    /// The matrix `B` (stored × N) of recorded rows (allocates; cold path).
    #[must_use]
    pub fn rows(&self) -> DMatrix<f64> {
        let n = self.n_features();
        DMatrix::from_fn(self.stored, n, |l, i| self.slots[l].y[i])
    }

    fn rows_for(&self, current_rows: Option<&DMatrix<f64>>) -> Result<DMatrix<f64>> {
        match (self.replay(), current_rows) {
            (Replay::Reevaluated, Some(r)) => {
                if r.nrows() != self.stored || r.ncols() != self.n_features() {
                    return Err(Error::DimensionMismatch {
                        what: "current_rows (stored × N)".into(),
                        expected: self.stored * self.n_features(),
                        got: r.nrows() * r.ncols(),
                    });
                }
                Ok(r.clone())
            }
            _ => Ok(self.rows()),
        }
    }

    /// Full diagnostics with the basis' feature names (cold path: one SVD and one symmetric
    /// eigenvalue problem). `current_rows` as in [`ExperienceBuffer::offer`].
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] if the basis size is not N or `current_rows` has the wrong
    /// shape; [`Error::Decomposition`] if faer fails.
    pub fn diagnostics<B: Basis<D>>(
        &self,
        basis: &B,
        current_rows: Option<&DMatrix<f64>>,
    ) -> Result<BufferDiagnostics> {
        let names: Vec<String> = (0..basis.len()).map(|i| basis.name(i)).collect();
        self.diagnostics_named(&names, current_rows)
    }

    /// [`ExperienceBuffer::diagnostics`] with the feature names given directly.
    ///
    /// # Errors
    /// As [`ExperienceBuffer::diagnostics`].
    pub fn diagnostics_named(
        &self,
        names: &[String],
        current_rows: Option<&DMatrix<f64>>,
    ) -> Result<BufferDiagnostics> {
        if names.len() != self.n_features() {
            return Err(Error::DimensionMismatch {
                what: "feature names (basis size N)".into(),
                expected: self.n_features(),
                got: names.len(),
            });
        }
        let rows = self.rows_for(current_rows)?;
        diagnostics::diagnose(
            &rows,
            self.capacity(),
            names,
            self.settings.settings.rank_tolerance,
            self.swaps,
            self.refused_nonfinite,
        )
    }

    /// Stored count, ranks of `B` and `BᵀB`, `σ_min`, `σ_max` only (singular values and Gram
    /// eigenvalues, no vectors, no names): for per-sample traces. The ranks are those of
    /// [`ExperienceBuffer::diagnostics`] (the same tolerances; the singular values from a
    /// decomposition without vectors, equal to round-off).
    ///
    /// # Errors
    /// As [`ExperienceBuffer::diagnostics`].
    pub fn summary(&self, current_rows: Option<&DMatrix<f64>>) -> Result<BufferSummary> {
        let rows = self.rows_for(current_rows)?;
        diagnostics::summarise(&rows, self.settings.settings.rank_tolerance)
    }
}
