//! Prescribed performance functions (PPFs), funnels and log-barrier penalties.
//!
//! This crate is the leaf of the workspace that knows what a *prescribed performance* is and
//! nothing of robots, critics or integrators. It implements SPEC §2; equation numbers below
//! are those of the paper (Li, Wang, Liu, Buss, *Off-Policy Risk-Sensitive RL Based Optimal
//! Tracking Control with Prescribed Performances*).
//!
//! # The mathematics
//!
//! **PPF** (Definition 1, eq. (2)). A smooth, positive, non-increasing `rho(t)` with a
//! positive limit; the paper's shape is [`ExponentialPpf`]:
//!
//! ```text
//! rho(t) = (rho_0 − rho_inf) e^{−l t} + rho_inf,    rho_0 > rho_inf > 0,  l > 0 (1/s),
//! rho(0) = rho_0,   rho'(t) = −l (rho_0 − rho_inf) e^{−l t} <= 0,   rho(t) → rho_inf.
//! ```
//!
//! Other shapes implement the [`Ppf`] trait; settings files use the serde form [`PpfSpec`],
//! validated by [`PpfSpec::build`] into an [`AnyPpf`].
//!
//! **Funnel** (eq. (3)). For each component `i`, `−alpha_i rho_i(t) < e_i(t) < alpha_i rho_i(t)`
//! (open interval), with normalised coordinates `zeta_i = e_i / rho_i(t)`, i.e.
//! `|zeta_i| < alpha_i`: [`Funnel`].
//!
//! **Barrier penalty** (eq. (8), the risk-sensitive state cost), on `eta = [e; x_r]`:
//!
//! ```text
//! P(eta, t) = Σ_i  k_i log(alpha_i² / (alpha_i² − zeta_i²))  +  h_i log(beta_i² / (beta_i² − delta_i²)),
//! zeta_i = e_i / rho_i(t),   delta_i = x_ri / rho_ri(t),
//! ```
//!
//! evaluated term by term as `−k_i ln_1p(−zeta_i²/alpha_i²)`, which is exact near `0`
//! (close to the bound an algebraically identical form keeps the result finite; see
//! [`BarrierPenalty`]). Its gradient is `∂P/∂e_i = 2 k_i e_i / (b_i² − e_i²)` with
//! `b_i = alpha_i rho_i(t)`, and likewise for `x_r` with `h_i` and `c_i = beta_i rho_ri(t)`.
//! Time enters only through `rho(t)`: evaluate at the current (RK4 stage) time, or at the
//! recording time for a replayed point.
//!
//! Invariants (each is a property test in `tests/properties.rs`): `P >= 0`; `P = 0` exactly at
//! `zeta = delta = 0` (and `> 0` elsewhere for positive weights); each term is even and
//! strictly increasing in `|zeta_i|` on `[0, alpha_i)`; it tends to `+∞` as
//! `|zeta_i| → alpha_i`; on or outside the bound it is an [`Error::BarrierViolated`] (or
//! [`Error::ReferenceBarrierViolated`]) naming the 1-based index, time, value and bound —
//! never NaN or ∞.
//!
//! # The reference barrier has its own PPF (SPEC \[R2\])
//!
//! The paper puts the reference `x_r` into the penalty with `delta_i = x_ri / rho_i` — the
//! *same* PPF as the error — and `beta_i = 10`. Then `beta rho_inf = 10 · 3π/180 ≈ 0.524 < 1`,
//! while `|x_r2|, |x_r3|, |x_r4|` of the paper's reference reach 1: the reference itself
//! leaves its barrier (first `x_r3`, at `t ≈ 30.57 s`) whatever the controller does, and the
//! cost is undefined from then on. The paper's Remark asks only for a *loose* bound on `x_r`.
//! So [`BarrierPenalty::with_reference`] takes a separate funnel: `beta` with its own PPF
//! `rho_r` (SPEC default: [`ConstantPpf`] with `rho_r = rho_0`, i.e. `|x_ri| < 10.47`), and
//! [`check_signal`] / [`check_samples`] are the **pre-flight check** that finds the first index
//! and time where a signal reaches its bound, so that the paper-literal configuration is
//! reported as infeasible instead of running into a NaN.
//!
//! # Conventions
//!
//! Time in seconds; bounds carry the unit of the bounded signal; indices in errors and reports
//! are 1-based (`e1 … e4`), method arguments named `i0` are 0-based. No function panics on
//! user data (only an out-of-range `i0`, like slice indexing).

#![deny(clippy::float_cmp)]

mod barrier;
mod error;
mod feasibility;
mod funnel;
mod shape;

pub use barrier::BarrierPenalty;
pub use error::{Error, Field, Result};
pub use feasibility::{
    check_samples, check_signal, Feasibility, CROSSING_TIME_TOLERANCE, MAX_GRID_INTERVALS,
};
pub use funnel::Funnel;
pub use shape::{AnyPpf, ConstantPpf, ExponentialPpf, Ppf, PpfSpec};
