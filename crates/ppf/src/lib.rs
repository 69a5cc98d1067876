//! Prescribed performance functions (PPFs), funnels and log-barrier penalties.
//!
//! API CONTRACT (skeleton written by the lead; bodies to be implemented). Keep the public
//! names and signatures; add items freely. See `../shared/SPEC.md` §2.

#![deny(clippy::float_cmp)]

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

/// Errors of the `ppf` crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A constructor parameter is out of its domain.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name, e.g. `rho_inf` or `alpha[2]` (1-based index).
        name: String,
        /// Offending value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// `|e_i| >= alpha_i rho_i(t)`: the tracking-error barrier is crossed (1-based `index`).
    #[error("tracking-error barrier e{index} crossed at t = {time} s: |e{index}| = {value} >= bound {bound}")]
    BarrierViolated {
        /// 1-based component index.
        index: usize,
        /// Time in seconds.
        time: f64,
        /// Signed value of the component.
        value: f64,
        /// The bound `alpha_i rho_i(t)` (positive).
        bound: f64,
    },
    /// `|x_ri| >= beta_i rho_ri(t)`: the reference barrier is crossed (1-based `index`).
    #[error("reference barrier xr{index} crossed at t = {time} s: |xr{index}| = {value} >= bound {bound}")]
    ReferenceBarrierViolated {
        /// 1-based component index.
        index: usize,
        /// Time in seconds.
        time: f64,
        /// Signed value of the reference component.
        value: f64,
        /// The bound `beta_i rho_ri(t)`.
        bound: f64,
    },
    /// A signal value or time given to the crate is not finite.
    #[error("non-finite input `{name}` (component {index}) at t = {time} s: {value}")]
    NonFinite {
        /// What was given.
        name: &'static str,
        /// 1-based component index (0 when the time itself is not finite).
        index: usize,
        /// Time in seconds.
        time: f64,
        /// Offending value.
        value: f64,
    },
}

/// Crate result alias.
pub type Result<T> = std::result::Result<T, Error>;

/// A prescribed performance function: smooth, positive, non-increasing, with a positive limit.
pub trait Ppf {
    /// `rho(t)`, t in seconds (dimension of the bounded signal).
    fn value(&self, t: f64) -> f64;
    /// `d rho / dt` (per second).
    fn derivative(&self, t: f64) -> f64;
}

/// `rho(t) = (rho_0 - rho_inf) exp(-l t) + rho_inf`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExponentialPpf {
    rho_0: f64,
    rho_inf: f64,
    l: f64,
}

/// Constant `rho(t) = rho`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConstantPpf {
    rho: f64,
}

/// A PPF chosen at run time (settings files); validated on construction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PpfSpec {
    /// See [`ExponentialPpf`].
    Exponential {
        /// `rho(0)`.
        rho_0: f64,
        /// `lim rho`.
        rho_inf: f64,
        /// Decay rate (1/s).
        l: f64,
    },
    /// See [`ConstantPpf`].
    Constant {
        /// The constant value.
        rho: f64,
    },
}

/// A validated PPF of either shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnyPpf {
    /// Exponential.
    Exponential(ExponentialPpf),
    /// Constant.
    Constant(ConstantPpf),
}

/// Per-component funnel `|s_i(t)| < alpha_i rho_i(t)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Funnel<const N: usize, P: Ppf = AnyPpf> {
    alpha: [f64; N],
    ppf: [P; N],
}

/// Barrier penalty of SPEC §2:
/// `P(e, x_r, t) = sum_i -k_i ln_1p(-zeta_i^2/alpha_i^2) - h_i ln_1p(-delta_i^2/beta_i^2)`.
#[derive(Debug, Clone, PartialEq)]
pub struct BarrierPenalty<const N: usize, P: Ppf = AnyPpf> {
    error_funnel: Funnel<N, P>,
    k: [f64; N],
    /// Reference barrier: funnel with `alpha = beta`, its own PPF `rho_r`, and weights `h`.
    reference: Option<(Funnel<N, P>, [f64; N])>,
}

/// Result of a pre-flight feasibility check.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Feasibility {
    /// The signal stays strictly inside the funnel on the horizon.
    Feasible {
        /// `1 - max ratio` over the horizon.
        min_margin: f64,
        /// 1-based component where the margin is smallest.
        index: usize,
        /// Time (s) where the margin is smallest.
        time: f64,
    },
    /// First instant the signal reaches the bound (ratio >= 1).
    Infeasible {
        /// 1-based component.
        index: usize,
        /// Time in seconds, refined to better than 1e-6 s.
        time: f64,
        /// `|s_i| / bound` at that time (>= 1 up to refinement).
        ratio: f64,
    },
}

// Bodies and the following items are to be implemented (signatures are the contract):
// impl ExponentialPpf { pub fn new(rho_0, rho_inf, l) -> Result<Self>; pub fn paper() -> Self
//   (rho_0 = 60 pi/180, rho_inf = 3 pi/180, l = 0.1); getters rho_0(), rho_inf(), l() }
// impl ConstantPpf { pub fn new(rho) -> Result<Self>; pub fn rho() }
// impl PpfSpec { pub fn build(&self) -> Result<AnyPpf> }  (+ From<AnyPpf> for PpfSpec)
// impl Ppf for ExponentialPpf / ConstantPpf / AnyPpf
// impl<const N: usize, P: Ppf + Clone> Funnel<N, P> {
//   pub fn new(alpha: [f64; N], ppf: [P; N]) -> Result<Self>;      // alpha_i > 0 finite
//   pub fn uniform(alpha: [f64; N], ppf: P) -> Result<Self>;
//   pub fn alpha(&self) -> &[f64; N]; pub fn ppf(&self, i0: usize) -> &P;
//   pub fn bound(&self, i0: usize, t: f64) -> f64;                 // alpha_i rho_i(t), 0-based i0
//   pub fn bounds(&self, t: f64) -> SVector<f64, N>;
//   pub fn zeta(&self, s: &SVector<f64, N>, t: f64) -> SVector<f64, N>;   // s_i / rho_i(t)
//   pub fn ratios(&self, s: &SVector<f64, N>, t: f64) -> SVector<f64, N>; // |s_i| / bound_i
//   pub fn contains(&self, s: &SVector<f64, N>, t: f64) -> bool;
//   pub fn check(&self, s: &SVector<f64, N>, t: f64) -> Result<()>;   // BarrierViolated, first index
// }
// impl<const N: usize, P: Ppf + Clone> BarrierPenalty<N, P> {
//   pub fn new(error_funnel: Funnel<N, P>, k: [f64; N]) -> Result<Self>;   // k_i >= 0 finite
//   pub fn with_reference(self, reference_funnel: Funnel<N, P>, h: [f64; N]) -> Result<Self>;
//   pub fn error_funnel(&self) -> &Funnel<N, P>; pub fn reference_funnel(&self) -> Option<&Funnel<N,P>>;
//   pub fn value(&self, e: &SVector<f64, N>, x_r: &SVector<f64, N>, t: f64) -> Result<f64>;
//   pub fn error_term(&self, e, t) -> Result<f64>; pub fn reference_term(&self, x_r, t) -> Result<f64>;
//   pub fn gradient_e(&self, e, t) -> Result<SVector<f64, N>>;   // d P / d e
//   pub fn gradient_xr(&self, x_r, t) -> Result<SVector<f64, N>>; // d P / d x_r (explicit, t fixed)
// }
// pub fn check_signal<const N, P, S: Fn(f64) -> SVector<f64, N>>(funnel: &Funnel<N, P>, signal: S,
//   t0: f64, t1: f64, dt: f64) -> Result<Feasibility>   // sample on grid, bisect first crossing
// pub fn check_samples<const N, P>(funnel, times: &[f64], samples: &[SVector<f64, N>]) -> Result<Feasibility>
