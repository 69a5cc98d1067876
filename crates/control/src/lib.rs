//! Tracking control with prescribed performance, learned online by an off-policy adaptive
//! critic (SPEC §1, §2, §4, §5, §10).
//!
//! # The transform (SPEC §1)
//!
//! ```text
//! e = x − x_r,  eta = [e; x_r],  nu = g⁺(x_r)(y(x_r) − f(x_r)),  u = mu + nu
//! etadot = F(eta) + G(eta) mu,
//! F = [f(e + x_r) − y(x_r) + g(e + x_r) nu; y(x_r)],  G = [g(e + x_r); 0]
//! ```
//!
//! [`TrackingProblem`] implements it for any plant of [`dynamics::ControlAffine`] and any
//! [`dynamics::Reference`], and is the [`critic::Problem`] the critic learns on, with a
//! [`RunningCost`]: quadratic `eᵀQe + muᵀRmu` or prescribed-performance `P(eta, t) + muᵀRmu`
//! (the barrier penalty of `ppf`, with the reference barrier on its own PPF, \[R2\]).
//!
//! # The controller
//!
//! [`Controller`] = tracking problem + critic (basis, buffer, law) + weights `W`, built from
//! [`ControllerSettings`] (serde; the paper's and the working configurations as named
//! constructors). It runs in a discrete-time loop ([`Controller::u`], [`Controller::update`])
//! and, through the [`ControlLaw`] trait it shares with the [`baselines`] (among them the
//! model-free prescribed performance law [`LowComplexityPpc`], SPEC §11) and [`Fixed`] (a
//! policy at frozen weights), in the simulator, which integrates the true plant separately.
//!
//! # Before a run
//!
//! [`preflight()`] checks the reference against its barrier over the horizon and `e(0)` against
//! the error funnel (\[R2\]); the initial weights of SPEC §10 \[R7\] come from [`initial`]
//! (with the LQR start designed for the PP cost, [`InitialWeights::LqrPp`]); [`basis_preflight`]
//! reports what the basis and `W0` can do on the problem (identifiable rank, representability of
//! the LQR value, admissibility of the initial policy; SPEC §12); [`crossing_preflight`] whether
//! the learning gain, the funnel's rate or the start make a barrier crossing likely.
//!
//! # What an engineer would pick instead
//!
//! [`Nmpc`] (module [`nmpc`]): receding-horizon NMPC of the same cost on the model, by the
//! yardstick's iLQR, warm-started; [`CbfFiltered`] (module [`cbf`]): a fixed policy behind a
//! CBF-QP safety filter of the error funnel (high-order CBF for the position errors, Clarabel).
//!
//! # The yardstick
//!
//! [`optimal`] computes the optimum of a problem's running cost from a start by iterative LQR
//! on the RK4-discretised plant (any [`dynamics::ControlAffine`] plant), and replays it in the
//! simulator ([`OptimalReplay`]) (SPEC §15).

#![deny(clippy::float_cmp)]

pub mod adaptive;
pub mod baselines;
pub mod basis_check;
pub mod cbf;
mod controller;
mod cost;
pub mod crossing;
mod error;
pub mod guard;
pub mod identification;
pub mod initial;
pub mod nmpc;
pub mod optimal;
mod ppc;
mod preflight;
mod problem;
mod settings;
mod wrap;

pub use adaptive::{AdaptiveModel, IdentificationRow, IdentificationSummary, Identified};
pub use baselines::{ComputedTorquePd, FeedforwardOnly};
pub use basis_check::{basis_preflight, BasisPreflight, BasisPreflightSettings};
pub use cbf::{CbfFiltered, CbfSettings, CbfSummary, Filtered};
pub use controller::{
    BufferStatus, Control, ControlLaw, Controller, Diagnostics, Fixed, IterationReport,
    ManipulatorController, StageRates, DIAGNOSTICS_PERIOD, PROJECTION_SPAN,
};
pub use cost::{RunningCost, StateCost};
pub use crossing::{crossing_preflight, CrossingPreflight, CrossingPreflightSettings};
pub use error::{Error, Field, Result};
pub use guard::{FunnelGuarded, GuardSettings};
pub use identification::{IclEstimator, IclSample, IdentificationSettings, StackDiagnostics};
pub use initial::{Linearise, LqrProjection};
pub use nmpc::{Applied, Nmpc, NmpcSettings, NmpcSummary};
pub use optimal::{
    OptimalControl, OptimalReplay, OptimalSettings, OptimalSolution, Rollout, Termination,
};
pub use ppc::{ppc_transform, LowComplexityPpc, PpcLaw, PpcSettings};
pub use preflight::{
    preflight, preflight_from, Preflight, PreflightFailure, PreflightKind, PREFLIGHT_DT,
};
pub use problem::{check_eta_dim, split, stack, Point, ReferenceAt, TrackingProblem};
pub use settings::{
    ControllerSettings, CostSettings, InitialWeights, PrescribedSettings, ReferencePpf,
    ValidSettings, PAPER_L, PAPER_RHO_0, PAPER_RHO_INF,
};
pub use wrap::Around;
