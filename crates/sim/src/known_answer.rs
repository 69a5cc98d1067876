//! Known answers (SPEC §8) for your own linear system and basis: the learned controller
//! ([`control::Controller`], the real tracking transform) integrated by [`crate::simulate`] on
//! a linear-quadratic problem whose value is known, `V(eta) = eᵀ P e` with `P` the stabilising
//! CARE solution, so that `W* = ` that value on your basis and the learned `W(T)` can be
//! compared with it. This is the proof that the critic learns the right thing on your problem,
//! and the engine of the `known-lqr` reproduction suite (`experiment::known`, whose three
//! cases are three calls of [`run_known_answer`]).
//!
//! ```text
//! problem  LinearQuadratic: xdot = A x + B u, reference xdot_r = H x_r (or x_r ≡ 0),
//!          cost eᵀ Q_e e + muᵀ R mu (Q_e, R diagonal), e = x − x_r
//! answer   P = CARE(A, B, Q_e, R);  W* = the exact projection of eᵀ P e on the basis
//! run      Controller(plant, reference, quadratic cost, basis, W0) under sim::simulate,
//!          in segments between the resets of e; W, buffer and recorder carried across
//! report   W*, W(T), rel_error = |W(T) − W*| / |W*|, samples, buffer, HJB residual
//! ```
//!
//! # The problem
//!
//! [`LinearQuadratic::regulation`] is tracking of the zero reference (`x_r ≡ 0`: `eta = [e; 0]`,
//! a basis quadratic in the error coordinates, `PolynomialBasis::quadratic_in(&[0, …, N−1])`);
//! [`LinearQuadratic::tracking`] tracks a linear reference `xdot_r = H x_r`. The value of the
//! tracking problem is `eᵀ P e` only when the feedforward keeps the plant on the reference
//! exactly (`(H − A) x_r ∈ range B` along the reference), which the constructor checks. The
//! basis is yours; `W*` is the least-squares projection of `eᵀ P e` over generic points
//! ([`critic::projection::project_quadratic_exact`]), refused
//! ([`critic::Error::NotRepresentable`]) when the basis cannot express it exactly and
//! uniquely.
//!
//! # W0 must be admissible
//!
//! The law is an HJB solver: its fixed points are the weights whose Hamiltonian vanishes at
//! the stored points under their own policy, and for a linear-quadratic problem those are
//! *every* solution of the Riccati equation the basis can express, not only the stabilising
//! one. Started from an inadmissible `W0` (a policy `mu = −½ R⁻¹ Bᵀ ∇(W0ᵀΦ)` that does not
//! stabilise the plant), the law can converge to a non-stabilising root: on `xdot = x + u`,
//! `Q = R = 1`, the roots are `P = 1 ± √2`, and from `W0 = 0` the law converges to
//! `1 − √2` (tested in `tests/known_answer.rs`). That is correct behaviour of the solver, not a
//! failure of the learning: give a `W0` whose policy stabilises the plant, and the run
//! converges to the stabilising `W*`. [`LinearQuadratic::admissible_weights`] gives one: the
//! value of a stabilising gain `mu = −K e` on the basis (with `K = 0` when `A` is Hurwitz, the
//! value of the open loop). `W0 = 0` has an admissible policy when `A` is Hurwitz, but it is the
//! value 0, far from any value: on a strongly coupled plant the first updates, along one
//! regressor direction, can leave the admissible set (tested too), so prefer a value.
//!
//! # Resets (excitation) on the simulator's loop
//!
//! The state decays to 0 under regulation, so learning relies on the replay buffer, whose
//! replayed law converges at the rate `k_e λ_min(S)` while RK4 caps `dt k_e λ_max(S) ≤ 2.785`:
//! the buffer must be well *conditioned*, not only full rank. A single trajectory of a plant
//! that decays to 0 does not give that (for the F-16, `cond(S) ≈ 1e5 … 1e7`), so the error
//! coordinates are reset every [`Resets::period`] through the polarisation set ([`Resets`]).
//!
//! The simulator has no state jumps; a run with resets is a sequence of [`crate::simulate`]
//! calls (*segments*), one between two resets, with the same controller: segment `k` starts at
//! [`SimSettings::t0`](crate::SimSettings::t0) ` = s_k dt` (the reset's step `s_k`), so the
//! time goes on — the reference `x_r(t)` continues and the controller's recorder schedule (its
//! next recording instant is an absolute time) offers the reset point first, exactly as one
//! continuous loop would — from the state `x = x_r(t0) + e_reset`, and from the weights the
//! previous segment ended with. The experience buffer lives in the controller and persists.
//! Between resets the loop is `simulate`'s, stage for stage.
//!
//! An input probing signal ([`Exploration`], off by default) is added to the plant input
//! only; the critic's regressors are formed with its own policy at every point (off-policy
//! learning), so it moves where the points are, not what is learned.
//!
//! # What the two readings converge to (measured, the suite's settings, dt = 1 ms)
//!
//! The three built-in cases of `experiment::known` (SPEC §8; its tests check these): the F-16
//! short period (regulation, 6 features), linear tracking with a basis in `e` (3 features),
//! and the same with the full quadratic basis in `eta = [e; x_r]` (10 features). Measured on
//! this loop; critic's former loop of its own gave the same values at the digits shown, with
//! the same points stored and the same swaps. The F-16 (`x_r ≡ 0`) agrees with it to
//! round-off (`W(t)` to 2e-12). For tracking, this loop integrates the plant state `x` with
//! `x_r(t)` in closed form where the former one integrated `[e; x_r]` together: two consistent
//! RK4 discretisations of the same closed loop, whose intermediate stages differ by `O(dt²)`,
//! so `W(t)` differs during the transient by their truncation error (1e-8 at dt = 1 ms, about
//! 20 times less at dt/2), and the converged values do not.
//!
//! | case | Reevaluated `rel_error` | Frozen `rel_error` | Frozen `‖W(T) − W_f‖/‖W_f‖` | `‖W_f − W*‖/‖W*‖` |
//! |---|---|---|---|---|
//! | F-16 (40 s; Frozen 150 s) | 1.9e-8 | 0.122 | 5e-8 | 0.122 |
//! | tracking, `e` basis (10 s; Frozen 40 s) | 7e-15 | 0.059 | 2e-14 | 0.059 |
//! | tracking, full basis (30 s) | 5e-13 | 0.062 | 0.015 | 0.072 |
//!
//! - `Reevaluated`: the replayed residuals are HJB residuals under the current policy, with
//!   fixed point the HJB solution over the stored points; on these problems that is `W*`
//!   (relative error ≤ 1e-6 at the end of the default horizon).
//! - `Frozen`: once the state has decayed (`Y → 0`), the current-point term vanishes and the
//!   law reduces to `Ẇ = −Γ k_e (b + S W)`, whose fixed point is `W_f = −S⁺ b`
//!   ([`critic::ExperienceBuffer::frozen_fixed_point`]): the least-squares solution of
//!   `Θ_l + Wᵀ Y_l = 0` over the *recorded* `(Y_l, Θ_l)`, the Bellman (Lyapunov) equations of
//!   the OLD policies of the recording times, mixed over the stored points. The report gives
//!   `W_f` and its distance to the final weights and to `W*`. With the full tracking basis the
//!   reference keeps `Y ≠ 0` on the `x_r` terms for ever, so the current-point term never
//!   switches off and Frozen settles at neither `W_f` nor `W*`.

use control::{
    Control, ControlLaw, Controller, ControllerSettings, CostSettings, Diagnostics, InitialWeights,
    RunningCost, StageRates,
};
use critic::{Basis, BufferSettings, CostUndefined, LawSettings, RecorderKind, Replay};
use dynamics::{LinearReference, LinearSystem};
use nalgebra::{Const, DMatrix, DVector, DimMin, SMatrix, SVector};
use ppf::{ConstantPpf, Funnel};
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Error, Result};
use crate::run::{failure_of, simulate};
use crate::settings::SimSettings;

/// A linear-quadratic tracking problem with a known value: plant `xdot = A x + B u`, reference
/// `xdot_r = H x_r` (or `x_r ≡ 0`), running cost `eᵀ Q_e e + muᵀ R mu` with `Q_e = diag(q)`,
/// `R = diag(r)` (the controller's quadratic cost, [`CostSettings::Quadratic`]). Its value is
/// `V(eta) = eᵀ P e`, `P` the stabilising solution of the CARE of `(A, B, Q_e, R)`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearQuadratic<const N: usize, const M: usize> {
    plant: LinearSystem<N, M>,
    reference: LinearReference<N>,
    q: Vec<f64>,
    r: Vec<f64>,
}

impl<const N: usize, const M: usize> LinearQuadratic<N, M>
where
    Const<N>: DimMin<Const<N>, Output = Const<N>>,
{
    /// Regulation: tracking of the zero reference `x_r ≡ 0` (`eta = [e; 0]`).
    ///
    /// # Errors
    /// As [`LinearQuadratic::tracking`].
    pub fn regulation(plant: LinearSystem<N, M>, q: Vec<f64>, r: Vec<f64>) -> Result<Self> {
        let zero = LinearReference::new(SMatrix::zeros(), SVector::zeros())?;
        Self::tracking(plant, zero, q, r)
    }

    /// Tracking of `reference` (`xdot_r = H x_r`, `x_r(0)` given), `q` the diagonal of `Q_e`
    /// (N entries, each finite and `>= 0`), `r` the diagonal of `R` (M entries, each finite
    /// and `> 0`).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for `q` or `r` of the wrong length;
    /// [`Error::InvalidSetting`] (`q[i]`, `r[j]`, 1-based) for an entry out of its domain, and
    /// (`reference`) when the reference leaves the range of `B` (`(I − B B⁺)(H − A) x_r ≠ 0`
    /// along it): then no feedforward keeps the plant on it and the value is not `eᵀ P e`;
    /// [`Error::Dynamics`] when `B` has no left inverse.
    pub fn tracking(
        plant: LinearSystem<N, M>,
        reference: LinearReference<N>,
        q: Vec<f64>,
        r: Vec<f64>,
    ) -> Result<Self> {
        check_diagonal("q (diagonal of Q_e)", "q", &q, N, false)?;
        check_diagonal("r (diagonal of R)", "r", &r, M, true)?;
        // The reference stays in the Krylov space of x_r(0) under H: check (I − B B⁺)(H − A)
        // on its basis H^j x_r(0), j < N.
        let (a, b, h) = (plant.a(), plant.b(), reference.h());
        let b_plus = dynamics::left_inverse(b, &SVector::zeros())?;
        let mut k = *reference.x0();
        let scale = 1.0 + (h - a).norm();
        for _ in 0..N {
            let d = (h - a) * k;
            let miss = (d - b * (b_plus * d)).norm();
            if miss > 1e-10 * scale * k.norm().max(f64::MIN_POSITIVE) {
                return Err(invalid(
                    "reference",
                    miss,
                    "the reference leaves the range of B ((H − A) x_r is not in range B): no \
                     feedforward keeps the plant on it, so the value is not eᵀPe",
                ));
            }
            k = h * k;
        }
        Ok(Self {
            plant,
            reference,
            q,
            r,
        })
    }

    /// The plant.
    #[must_use]
    pub fn plant(&self) -> &LinearSystem<N, M> {
        &self.plant
    }

    /// The reference.
    #[must_use]
    pub fn reference(&self) -> &LinearReference<N> {
        &self.reference
    }

    /// The stabilising CARE solution of `(A, B, Q_e, R)` ([`critic::solve_care`]).
    ///
    /// # Errors
    /// The CARE's ([`critic::Error`]: e.g. an unstabilisable pair).
    pub fn care(&self) -> Result<critic::CareSolution> {
        let a = DMatrix::from_column_slice(N, N, self.plant.a().as_slice());
        let b = DMatrix::from_column_slice(N, M, self.plant.b().as_slice());
        let q = DMatrix::from_diagonal(&DVector::from_column_slice(&self.q));
        let r = DMatrix::from_diagonal(&DVector::from_column_slice(&self.r));
        Ok(critic::solve_care(&a, &b, &q, &r)?)
    }

    /// The known answer on `basis`: `W*` with `W*ᵀ Φ(eta) = eᵀ P e` for every `eta`, and the
    /// CARE solution it comes from.
    ///
    /// # Errors
    /// As [`LinearQuadratic::care`]; [`critic::Error::NotRepresentable`] when the basis cannot
    /// express `eᵀ P e` exactly and uniquely.
    pub fn w_star<B: Basis<D>, const D: usize>(
        &self,
        basis: &B,
    ) -> Result<(DVector<f64>, critic::CareSolution)> {
        let care = self.care()?;
        let proj = critic::projection::project_quadratic_exact(basis, &care.p)?;
        Ok((proj.weights, care))
    }

    /// The value `eᵀ P_K e` of the linear policy `mu = −K e` (`K` M × N), from the Lyapunov
    /// equation `(A − BK)ᵀ P_K + P_K (A − BK) + Q_e + Kᵀ R K = 0`: the policy evaluation step
    /// of Kleinman's iteration.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] (`gain`, with the spectral abscissa of `A − BK`) when the
    /// policy does not stabilise the plant (not admissible: its value is not finite); the
    /// Lyapunov solver's errors.
    pub fn policy_value(&self, k: &SMatrix<f64, M, N>) -> Result<DMatrix<f64>> {
        let ak = self.plant.a() - self.plant.b() * k;
        let ak = DMatrix::from_column_slice(N, N, ak.as_slice());
        let abscissa = critic::care::spectral_abscissa(&ak)?;
        if abscissa.is_nan() || abscissa >= 0.0 {
            return Err(invalid(
                "gain",
                abscissa,
                "A − B K is not Hurwitz (spectral abscissa shown): the policy mu = −K e is not \
                 admissible",
            ));
        }
        let r = SMatrix::<f64, M, M>::from_diagonal(&SVector::from_column_slice(&self.r));
        let q = SMatrix::<f64, N, N>::from_diagonal(&SVector::from_column_slice(&self.q));
        let c = q + k.transpose() * r * k;
        Ok(critic::care::lyapunov(
            &ak,
            &DMatrix::from_column_slice(N, N, c.as_slice()),
        )?)
    }

    /// An admissible `W0` for `basis`: the value of the stabilising policy `mu = −K e`
    /// ([`LinearQuadratic::policy_value`]) projected exactly onto the basis. With `K = 0` on a
    /// plant whose `A` is Hurwitz, the value of the open loop.
    ///
    /// # Errors
    /// As [`LinearQuadratic::policy_value`]; [`critic::Error::NotRepresentable`] when the
    /// basis cannot express it.
    pub fn admissible_weights<B: Basis<D>, const D: usize>(
        &self,
        basis: &B,
        k: &SMatrix<f64, M, N>,
    ) -> Result<Vec<f64>> {
        let p = self.policy_value(k)?;
        let proj = critic::projection::project_quadratic_exact(basis, &p)?;
        Ok(proj.weights.as_slice().to_vec())
    }

    /// The controller's settings for this problem: the quadratic cost, `law`, `buffer`, `W0`.
    fn controller_settings(
        &self,
        law: &LawSettings,
        buffer: BufferSettings,
        w0: Vec<f64>,
    ) -> ControllerSettings {
        ControllerSettings {
            cost: CostSettings::Quadratic { q: self.q.clone() },
            r: self.r.clone(),
            law: law.clone(),
            buffer,
            initial_weights: InitialWeights::Given(w0),
        }
    }
}

fn check_diagonal(
    what: &str,
    name: &'static str,
    v: &[f64],
    n: usize,
    positive: bool,
) -> Result<()> {
    if v.len() != n {
        return Err(Error::DimensionMismatch {
            what: what.into(),
            expected: n,
            got: v.len(),
        });
    }
    if let Some((i0, x)) = v
        .iter()
        .enumerate()
        .find(|(_, x)| !(x.is_finite() && (**x > 0.0 || (!positive && **x >= 0.0))))
    {
        return Err(invalid(
            crate::Field::entry(name, i0 + 1),
            *x,
            if positive {
                "must be finite and > 0"
            } else {
                "must be finite and >= 0"
            },
        ));
    }
    Ok(())
}

/// Episodic excitation: at `t = k · period`, `k = 1 … K`, the error coordinates `e` are reset
/// to `scale · s_k`, where `s_1 … s_K` is the polarisation set `{u_i} ∪ {(u_i + u_j)/√2, i < j}`
/// of the `n` unit vectors (`K = n(n+1)/2`); the reference goes on. Then the state decays
/// freely (module docs: each reset starts a new segment of [`crate::simulate`]).
///
/// Why: the regressors of a quadratic basis are `Y = vec(sym(e ėᵀ))`, so the buffer is well
/// conditioned only if the stored `e_l e_lᵀ` span the symmetric matrices evenly; the
/// polarisation set does exactly that. A single trajectory of a plant that decays to 0 does not:
/// for the F-16 the input reaches `x1, x2` only through the small couplings `−0.00215`,
/// `−0.17555` and the slow mode dominates after ~2 s, so from one initial state the 6 × 6 `S`
/// has `cond ≈ 1e5 … 1e7`, and the replayed law, whose rate is `k_e λ_min(S)` under the RK4
/// bound `dt k_e λ_max(S) ≤ 2.785`, would need ~`5 cond(S)` steps. The law never sees how a
/// point was reached (off-policy): the resets only choose *where* the points are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Resets {
    /// Period (s); 0 disables the resets.
    pub period: f64,
    /// Norm of the reset error states (units of `e`).
    pub scale: f64,
}

impl Default for Resets {
    /// Every 2 s, norm 0.8.
    fn default() -> Self {
        Self {
            period: 2.0,
            scale: 0.8,
        }
    }
}

/// The polarisation set of `R^n` ([`Resets`]).
fn polarisation(n: usize) -> Vec<Vec<f64>> {
    let mut out = Vec::with_capacity(n * (n + 1) / 2);
    for i in 0..n {
        let mut v = vec![0.0; n];
        v[i] = 1.0;
        out.push(v);
    }
    for i in 0..n {
        for j in i + 1..n {
            let mut v = vec![0.0; n];
            v[i] = std::f64::consts::FRAC_1_SQRT_2;
            v[j] = std::f64::consts::FRAC_1_SQRT_2;
            out.push(v);
        }
    }
    out
}

/// A deterministic probing signal added to every plant input for `t < until`:
/// `amplitude · Σ_k sin(ω_k t + φ_k) / sqrt(K)` with the fixed frequencies
/// [`EXPLORATION_FREQUENCIES`] (rad/s) and phases `φ_k = k` (input `j` shifts them by `j`).
///
/// The law never sees it: `Y` and `Θ` are always formed with the target policy `mu(eta; W)`
/// at the evaluated point (off-policy learning), and the running cost with `mu`, so
/// exploration only moves *where* the points are. After `until` the state decays, `Y → 0`, and
/// the replayed term alone acts (the regime in which the Frozen fixed point is `−S⁺ b`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Exploration {
    /// Amplitude (input units). 0 (the default) disables it.
    pub amplitude: f64,
    /// End time (s).
    pub until: f64,
}

/// Frequencies of the probing signal (rad/s).
pub const EXPLORATION_FREQUENCIES: [f64; 5] = [0.7, 1.9, 3.1, 4.3, 6.7];

impl Exploration {
    /// The probing value for input `j` (0-based) at `t` (s).
    #[must_use]
    pub fn value(&self, j: usize, t: f64) -> f64 {
        if t >= self.until || self.amplitude <= 0.0 {
            return 0.0;
        }
        let k = EXPLORATION_FREQUENCIES.len() as f64;
        let sum: f64 = EXPLORATION_FREQUENCIES
            .iter()
            .enumerate()
            .map(|(i, w)| (w * t + (i + j) as f64).sin())
            .sum();
        self.amplitude * sum / k.sqrt()
    }
}

/// Settings of a known-answer run (plain, serde).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KnownAnswerSettings {
    /// The update law. Default: the paper's (`k_c = 100`, `k_e = 10`, `Γ = I`).
    pub law: LawSettings,
    /// The replay reading of the buffer. Default `Reevaluated` (the one that reaches `W*`).
    pub replay: Replay,
    /// Buffer slots `P`; `None` (the default): twice the number of features.
    pub capacity: Option<usize>,
    /// The recorder. Default SV-max, `eps_new = 0.1`; on a reference that keeps a quadratic
    /// form of `x_r` constant, a basis with that form has a structural null direction: use
    /// `SvMaxRank` with the rank the basis can reach (\[R6\]).
    pub recorder: RecorderKind,
    /// Recorder offer period (s). Default 0.01 (SPEC).
    pub record_period: f64,
    /// `W0`, one weight per basis feature; `None`: zero. It must be admissible (module docs).
    pub initial_weights: Option<Vec<f64>>,
    /// The initial error `e(0) = x(0) − x_r(0)` (N, units of the state); `None`: all ones.
    pub e0: Option<Vec<f64>>,
    /// RK4 step (s). Default 1e-3.
    pub dt: f64,
    /// Horizon (s). Default 40.
    pub horizon: f64,
    /// Sampling period of `(t, W)` in the report (s), rounded to a multiple of `dt`; each
    /// segment is sampled from its start. Default 0.1.
    pub sample_period: f64,
    /// State resets of the error coordinates ([`Resets`]). Default: every 2 s.
    pub resets: Resets,
    /// Probing of the plant input ([`Exploration`]). Default: off.
    pub exploration: Exploration,
}

impl Default for KnownAnswerSettings {
    fn default() -> Self {
        Self {
            law: LawSettings::default(),
            replay: Replay::Reevaluated,
            capacity: None,
            recorder: RecorderKind::SvMax { eps_new: 0.1 },
            record_period: 0.01,
            initial_weights: None,
            e0: None,
            dt: 1e-3,
            horizon: 40.0,
            sample_period: 0.1,
            resets: Resets::default(),
            exploration: Exploration::default(),
        }
    }
}

/// The result of a known-answer run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KnownAnswerReport {
    /// The replay reading.
    pub replay: Replay,
    /// Feature names of the basis.
    pub feature_names: Vec<String>,
    /// `P` of the CARE (N × N, rows).
    pub p: Vec<Vec<f64>>,
    /// Relative CARE residual of `p`.
    pub care_residual: f64,
    /// The known answer `W*`.
    pub w_star: Vec<f64>,
    /// `W(0)`.
    pub initial_weights: Vec<f64>,
    /// `W(T)`.
    pub final_weights: Vec<f64>,
    /// `|W(T) − W*| / |W*|`.
    pub rel_error: f64,
    /// `(t, W(t))` every `sample_period` of each segment, including `t = 0` and `t = T`.
    pub samples: Vec<(f64, Vec<f64>)>,
    /// RK4 steps taken (all segments).
    pub steps: u64,
    /// RK4 step (s).
    pub dt: f64,
    /// Horizon (s).
    pub horizon: f64,
    /// Resets made (segments − 1).
    pub resets: usize,
    /// Largest `dt`-stiffness seen by the step check (≤ 2.785 for a valid run).
    pub max_stiffness: f64,
    /// Stored points of the final buffer.
    pub stored: usize,
    /// Swaps made by the recorder.
    pub swaps: usize,
    /// Numerical rank of `B` (recorded rows for Frozen, current rows for Reevaluated).
    pub rank_b: usize,
    /// Singular values of that buffer matrix, non-increasing.
    pub singular_values: Vec<f64>,
    /// RMS HJB residual over the stored points under `W(T)` (re-evaluated).
    pub hjb_residual_rms: f64,
    /// `|eta(T)|`, `eta = [e; x_r]`.
    pub final_state_norm: f64,
    /// The recorded rows `Y_l` of the final buffer (as stored, either reading).
    pub recorded_rows: Vec<Vec<f64>>,
    /// The recorded `Θ_l` of the final buffer.
    pub recorded_thetas: Vec<f64>,
    /// Frozen only: `W_f = −S⁺ b` from the final buffer (minimum-norm when `S` is singular).
    pub frozen_fixed_point: Option<Vec<f64>>,
    /// Frozen only: `|W(T) − W_f| / |W_f|`.
    pub frozen_fixed_point_gap: Option<f64>,
    /// Frozen only: `|W_f − W*| / |W*|`.
    pub frozen_fixed_point_rel_error: Option<f64>,
    /// Frozen only: rank of `S` used for `W_f`.
    pub frozen_s_rank: Option<usize>,
}

/// The controller a segment runs: the learned controller started from the weights the previous
/// segment ended with, its plant input probed ([`Exploration`]), the step check's stiffness
/// recorded. Everything else is the controller's own.
struct Segment<'a, B, const N: usize, const M: usize, const D: usize>
where
    B: Basis<D>,
{
    inner: &'a mut Controller<LinearSystem<N, M>, LinearReference<N>, B, N, M, D>,
    start: DVector<f64>,
    probe: Exploration,
    max_stiffness: f64,
}

impl<B, const N: usize, const M: usize, const D: usize> Segment<'_, B, N, M, D>
where
    B: Basis<D>,
{
    fn probed(&self, t: f64, mut c: Control<M>) -> Control<M> {
        for j in 0..M {
            c.u[j] += self.probe.value(j, t);
        }
        c
    }
}

impl<B, const N: usize, const M: usize, const D: usize> ControlLaw<N, M> for Segment<'_, B, N, M, D>
where
    B: Basis<D>,
    Const<N>: DimMin<Const<N>, Output = Const<N>>,
{
    fn parameter_count(&self) -> usize {
        self.inner.parameter_count()
    }
    fn initial_parameters(&self) -> DVector<f64> {
        self.start.clone()
    }
    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.inner.reference(t)
    }
    fn control(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
    ) -> control::Result<Control<M>> {
        let c = self.inner.control(t, x, w)?;
        Ok(self.probed(t, c))
    }
    fn parameter_rate(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> control::Result<()> {
        self.inner.parameter_rate(t, x, w, out)
    }
    fn rates(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        wdot: &mut DVector<f64>,
    ) -> control::Result<StageRates<M>> {
        let mut r = self.inner.rates(t, x, w, wdot)?;
        r.control = self.probed(t, r.control);
        Ok(r)
    }
    fn evaluation_epoch(&self) -> Option<u64> {
        self.inner.evaluation_epoch()
    }
    fn before_step(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
    ) -> control::Result<()> {
        self.inner.before_step(t, x, w)
    }
    fn check_step(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
        dt: f64,
        y_norm2: Option<f64>,
    ) -> control::Result<()> {
        self.inner.check_step(t, x, w, dt, y_norm2)?;
        if let Some(report) = y_norm2.and_then(|y| self.inner.critic().check_step(dt, y).ok()) {
            self.max_stiffness = self.max_stiffness.max(report.stiffness);
        }
        Ok(())
    }
    fn cost(&self) -> &RunningCost<N, M> {
        self.inner.cost()
    }
    fn running_cost(
        &self,
        t: f64,
        x: &SVector<f64, N>,
        mu: &SVector<f64, M>,
    ) -> std::result::Result<f64, CostUndefined> {
        self.inner.running_cost(t, x, mu)
    }
    fn learns(&self) -> bool {
        self.inner.learns()
    }
    fn diagnostics(&mut self) -> Option<&mut dyn Diagnostics> {
        self.inner.diagnostics()
    }
}

/// The settings checked, in steps.
struct Checked {
    steps: u64,
    sample_every: u64,
    /// 0: no resets.
    reset_every: u64,
    e0: Vec<f64>,
    w0: Vec<f64>,
}

fn check_settings<const N: usize>(s: &KnownAnswerSettings, features: usize) -> Result<Checked> {
    let dt = s.dt;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(invalid("dt", dt, "must be finite and > 0 (s)"));
    }
    if !(s.horizon.is_finite() && s.horizon > 0.0) {
        return Err(invalid("horizon", s.horizon, "must be finite and > 0 (s)"));
    }
    for (name, v) in [
        ("record_period", s.record_period),
        ("sample_period", s.sample_period),
    ] {
        if !(v.is_finite() && v >= dt) {
            return Err(invalid(name, v, "must be finite and >= dt (s)"));
        }
    }
    let rs = s.resets;
    if !(rs.period.is_finite() && rs.period >= 0.0) {
        return Err(invalid(
            "resets.period",
            rs.period,
            "must be finite and >= 0 (s)",
        ));
    }
    if !rs.scale.is_finite() {
        return Err(invalid("resets.scale", rs.scale, "must be finite"));
    }
    let ex = s.exploration;
    if !(ex.amplitude.is_finite() && ex.amplitude >= 0.0) {
        return Err(invalid(
            "exploration.amplitude",
            ex.amplitude,
            "must be finite and >= 0",
        ));
    }
    if ex.until.is_nan() {
        return Err(invalid("exploration.until", ex.until, "must not be NaN"));
    }
    let steps = (s.horizon / dt).round();
    if !(1.0..=1e10).contains(&steps) {
        return Err(invalid(
            "dt",
            dt,
            "the horizon must be between 1 and 1e10 steps",
        ));
    }
    let e0 = s.e0.clone().unwrap_or_else(|| vec![1.0; N]);
    if e0.len() != N {
        return Err(Error::DimensionMismatch {
            what: "e0 (one initial error per state)".into(),
            expected: N,
            got: e0.len(),
        });
    }
    if let Some((i0, v)) = e0.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(invalid(
            crate::Field::entry("e0", i0 + 1),
            *v,
            "must be finite",
        ));
    }
    let w0 = s
        .initial_weights
        .clone()
        .unwrap_or_else(|| vec![0.0; features]);
    if w0.len() != features {
        return Err(Error::DimensionMismatch {
            what: "initial_weights (W0, one weight per basis feature)".into(),
            expected: features,
            got: w0.len(),
        });
    }
    let sample_every = ((s.sample_period / dt).round() as u64).max(1);
    let reset_every = if rs.period > 0.0 {
        ((rs.period / dt).round() as u64).max(1)
    } else {
        0
    };
    Ok(Checked {
        steps: steps as u64,
        sample_every,
        reset_every,
        e0,
        w0,
    })
}

fn rel(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

/// Learns `problem`'s value on `basis` with the learned controller under [`crate::simulate`]
/// (module docs: segments between resets, one controller) and compares the final weights with
/// the known answer `W*` ([`LinearQuadratic::w_star`]).
///
/// `D = 2N` (the controller's `eta = [e; x_r]`) is checked at compile time.
///
/// # Errors
/// [`Error::InvalidSetting`] naming the setting (`dt`, `horizon`, `sample_period`,
/// `resets.*`, `exploration.*`, `e0[i]`); [`Error::DimensionMismatch`] for `e0` or
/// `initial_weights` of the wrong length; [`critic::Error::NotRepresentable`] (wrapped) when
/// the basis cannot express the value; the controller's errors (law and buffer settings);
/// [`Error::RunStopped`] when a segment does not complete (e.g. `step_too_large`: `dt` too
/// large for the law's gains, `diverged`).
pub fn run_known_answer<B, const N: usize, const M: usize, const D: usize>(
    problem: &LinearQuadratic<N, M>,
    basis: B,
    settings: &KnownAnswerSettings,
) -> Result<KnownAnswerReport>
where
    B: Basis<D>,
    Const<N>: DimMin<Const<N>, Output = Const<N>>,
{
    let n = basis.len();
    let Checked {
        steps,
        sample_every,
        reset_every,
        e0,
        w0,
    } = check_settings::<N>(settings, n)?;
    let (w_star, care) = problem.w_star(&basis)?;
    let feature_names: Vec<String> = (0..n).map(|i| basis.name(i)).collect();
    let buffer = BufferSettings {
        capacity: settings.capacity.unwrap_or(2 * n),
        recorder: settings.recorder,
        replay: settings.replay,
        normalise: settings.law.normalise,
        record_period: settings.record_period,
        ..BufferSettings::default()
    };
    let cs = problem.controller_settings(&settings.law, buffer, w0.clone());
    let mut controller =
        Controller::with_initial_weights(*problem.plant(), *problem.reference(), basis, &cs)?;
    let dt = settings.dt;
    // A quadratic cost has no funnel; the metrics need one: a bound no state reaches.
    let unbounded = Funnel::uniform([1e100; N], ConstantPpf::new(1.0)?.into())?;
    let sim_settings = SimSettings {
        dt,
        trace_period: sample_every as f64 * dt,
        ..SimSettings::new().with_metrics_funnel(Some(unbounded))
    };
    // Segment boundaries: the reset steps k · reset_every (k = 1 … K) inside the horizon.
    let resets = polarisation(N);
    let mut bounds = vec![0_u64];
    if reset_every > 0 {
        bounds.extend(
            (1..=resets.len() as u64)
                .map(|k| k * reset_every)
                .filter(|s| *s < steps),
        );
    }
    bounds.push(steps);

    let mut seg = Segment {
        inner: &mut controller,
        start: DVector::from_column_slice(&w0),
        probe: settings.exploration,
        max_stiffness: 0.0,
    };
    let mut samples: Vec<(f64, Vec<f64>)> = Vec::new();
    let mut taken = 0;
    let mut x_end = SVector::<f64, N>::zeros();
    let mut t_end = 0.0;
    for (k, win) in bounds.windows(2).enumerate() {
        let t0 = win[0] as f64 * dt;
        let e = if k == 0 {
            SVector::<f64, N>::from_column_slice(&e0)
        } else {
            SVector::<f64, N>::from_column_slice(&resets[k - 1]) * settings.resets.scale
        };
        let x0 = seg.reference(t0) + e;
        let s = SimSettings {
            t0,
            horizon: (win[1] - win[0]) as f64 * dt,
            ..sim_settings.clone()
        };
        let run = simulate(problem.plant(), &mut seg, &x0, &s, ())?;
        if !run.outcome.is_completed() {
            let f = failure_of(&run.outcome, N, s.divergence_limit);
            return Err(Error::RunStopped {
                status: run.metrics.status,
                time: run.metrics.t_end_s,
                message: f.map_or_else(|| run.metrics.status.to_string(), |f| f.message),
            });
        }
        taken += run.metrics.steps;
        for row in &run.trace {
            if samples
                .last()
                .is_some_and(|(t, _)| (row.t - t).abs() <= 1e-9 * dt)
            {
                continue;
            }
            samples.push((row.t, row.w.clone()));
        }
        seg.start = DVector::from_column_slice(&run.metrics.final_weights);
        x_end = SVector::<f64, N>::from_column_slice(&run.final_state);
        t_end = run.metrics.t_end_s;
    }
    let w = seg.start.clone();
    let max_stiffness = seg.max_stiffness;
    if samples
        .last()
        .is_some_and(|(t, _)| (t_end - t).abs() > 1e-9 * dt)
    {
        samples.push((t_end, w.as_slice().to_vec()));
    }
    let x_r = controller.reference(t_end);
    let final_state_norm = ((x_end - x_r).norm_squared() + x_r.norm_squared()).sqrt();
    let rel_error = rel(&w, &w_star);
    let hjb_residual_rms = controller.hjb_residual_rms(&w)?;
    let diag = controller.buffer_diagnostics(&w)?;
    let buffer = controller.critic().buffer();
    let (fp, gap, fp_err, s_rank) = if settings.replay == Replay::Frozen {
        let (wf, rank) = buffer.frozen_fixed_point()?;
        (
            Some(wf.as_slice().to_vec()),
            Some(rel(&w, &wf)),
            Some(rel(&wf, &w_star)),
            Some(rank),
        )
    } else {
        (None, None, None, None)
    };
    Ok(KnownAnswerReport {
        replay: settings.replay,
        feature_names,
        p: (0..N)
            .map(|i| (0..N).map(|j| care.p[(i, j)]).collect())
            .collect(),
        care_residual: care.residual,
        w_star: w_star.as_slice().to_vec(),
        initial_weights: w0,
        final_weights: w.as_slice().to_vec(),
        rel_error,
        samples,
        steps: taken,
        dt,
        horizon: settings.horizon,
        resets: bounds.len() - 2,
        max_stiffness,
        stored: buffer.stored(),
        swaps: buffer.swaps(),
        rank_b: diag.rank_b,
        singular_values: diag.singular_values,
        hjb_residual_rms,
        final_state_norm,
        recorded_rows: buffer
            .slots()
            .iter()
            .map(|sl| sl.y.as_slice().to_vec())
            .collect(),
        recorded_thetas: buffer.slots().iter().map(|sl| sl.theta).collect(),
        frozen_fixed_point: fp,
        frozen_fixed_point_gap: gap,
        frozen_fixed_point_rel_error: fp_err,
        frozen_s_rank: s_rank,
    })
}
