//! The `pp` controller step of `prescribed` for a robot: `no_std`, no allocator, fixed-size
//! storage, `libm` for the maths (SPEC §18).
//!
//! One [`Controller`] holds the settings exported by the host (`cargo xtask run
//! --export-embedded FILE`, read by [`Settings::from_flat`]), the weights `W`, and the
//! experience buffer with its cached data. Per control period:
//!
//! ```text
//! x_r(t) = [0.5 cos 2t, cos t, -sin 2t, -sin t]            reference (SPEC §3, closed form)
//! nu     = g+(x_r) (y(x_r) - f(x_r)) = M(q_r) (y - f(x_r))[3..4]   feedforward (SPEC §1)
//! eta    = [x - x_r; x_r]
//! mu     = -1/2 R^-1 G(eta)^T dPhi(eta)^T W                  policy (SPEC §4)
//! u      = mu + nu
//! W_dot  = -Gamma (k_c c Y Theta~ + sum_l k_e c_l Y_l Theta~_l + sigma (W - W0))
//! ```
//!
//! with the replayed sum in the `Reevaluated` reading over the points stored by the
//! deterministic `Schedule` recorder (SPEC §4). The SV-max recorders need an SVD per swap
//! trial and are not provided (with learning on they are [`Error::Unsupported`]); with learning
//! off the recorder is irrelevant and any exported scenario runs.
//!
//! Two ways to drive it:
//! - **on a robot** (discrete time): [`Controller::step`] each period: the recorder's offer when
//!   due, `u(t, x)`, then one explicit Euler step `W += dt W_dot` (the host's
//!   `control::Controller::u` then `update`). [`Controller::control`] alone for frozen weights.
//! - **as the simulator does** (continuous time, RK4 on `[x; W]`):
//!   [`Controller::before_step`] once per step, then [`Controller::rates`] at each stage;
//!   this reproduces `sim::simulate` to round-off (the crate's tests).
//!
//! Nothing allocates, nothing panics on bad input: every failure is an [`Error`] with the
//! numbers that locate it.
#![no_std]
// Numerical kernels on fixed-size arrays: explicit indices follow the formulas (and the host
// crates' order of operations, which the agreement to round-off depends on).
#![allow(clippy::needless_range_loop)]
#![cfg_attr(docsrs, feature(doc_cfg))]

#[cfg(feature = "std")]
extern crate std;

mod controller;
mod error;
#[cfg(feature = "host")]
pub mod host;
mod model;
mod settings;

pub use controller::{
    Control, Controller, Rates, Start, EULER_REAL_STABILITY_BOUND, RK4_REAL_STABILITY_BOUND,
};
pub use error::{Error, Field, Quantity, Result};
pub use model::{reference, state_cost};
pub use settings::{
    Basis, Buffer, Cost, Law, Plant, Ppf, Recorder, ReferenceBarrier, Replay, Settings, StepCheck,
    MAX_EXPONENT,
};

/// The paper's controller: up to 23 features (the paper's basis), 25 buffer slots.
pub type PaperController = Controller<23, 25>;

/// The entries of the exported list of `f64` ([`Settings::from_flat`]), 0-based; `n` is the
/// number of basis features. Ranges are `[start, start + len)`.
///
/// | entries | content |
/// |---|---|
/// | 0 | format version ([`FORMAT_VERSION`](layout::FORMAT_VERSION)) |
/// | 1 | length of the list, `93 + 11 n` |
/// | 2..9 | plant model `p1 p2 p3 fd1 fd2 fs1 fs2` |
/// | 9..13 | `R` row-major |
/// | 13 | cost kind: 0 quadratic, 1 prescribed |
/// | 14..30 | `Q` row-major (quadratic; else 0) |
/// | 30..46 | error PPFs, 4 × `[kind, a, b, c]`: kind 0 constant `[0, rho, 0, 0]`, 1 exponential `[1, rho_0, rho_inf, l]` |
/// | 46..50 | `alpha` |
/// | 50..54 | `k` |
/// | 54 | reference barrier: 0 none, 1 present |
/// | 55..71 | reference PPFs `rho_r`, as the error PPFs |
/// | 71..75 | `beta` |
/// | 75..79 | `h` |
/// | 79..85 | law: `k_c, k_e, gamma (Gamma = gamma I), leakage sigma, normalise (0/1), step check (0 error, 1 warn, 2 off)` |
/// | 85..92 | buffer: `capacity, replay (0 frozen, 1 reevaluated), recorder (0 sv_max, 1 sv_max_rank, 2 schedule), eps_new or period, rank or sliding (0/1), record_period, record_start` |
/// | 92 | `n`, the number of features |
/// | 93..93+9n | feature `k`: 8 exponents of `eta_1..eta_8`, then its scale |
/// | 93+9n..93+10n | `W0` (initial weights, the leakage anchor) |
/// | 93+10n..93+11n | the host run's final weights `W(T)` |
pub mod layout {
    /// The format version this crate reads.
    pub const FORMAT_VERSION: f64 = 1.0;
    /// Entry of the version.
    pub const VERSION: usize = 0;
    /// Entry of the list's length.
    pub const LENGTH: usize = 1;
    /// First entry of the plant model (7).
    pub const PLANT: usize = 2;
    /// First entry of `R` (4).
    pub const R: usize = 9;
    /// Entry of the cost kind.
    pub const COST_KIND: usize = 13;
    /// First entry of `Q` (16).
    pub const Q: usize = 14;
    /// First entry of the error PPFs (16).
    pub const ERROR_PPF: usize = 30;
    /// First entry of `alpha` (4).
    pub const ALPHA: usize = 46;
    /// First entry of `k` (4).
    pub const K: usize = 50;
    /// Entry of the reference-barrier flag.
    pub const REFERENCE_FLAG: usize = 54;
    /// First entry of the reference PPFs (16).
    pub const REFERENCE_PPF: usize = 55;
    /// First entry of `beta` (4).
    pub const BETA: usize = 71;
    /// First entry of `h` (4).
    pub const H: usize = 75;
    /// Entry of `k_c`.
    pub const K_C: usize = 79;
    /// Entry of `k_e`.
    pub const K_E: usize = 80;
    /// Entry of `gamma`.
    pub const GAMMA: usize = 81;
    /// Entry of the leakage.
    pub const LEAKAGE: usize = 82;
    /// Entry of the normalisation flag.
    pub const NORMALISE: usize = 83;
    /// Entry of the step check.
    pub const STEP_CHECK: usize = 84;
    /// Entry of the capacity.
    pub const CAPACITY: usize = 85;
    /// Entry of the replay reading.
    pub const REPLAY: usize = 86;
    /// First entry of the recorder (kind and two parameters).
    pub const RECORDER: usize = 87;
    /// Entry of `record_period`.
    pub const RECORD_PERIOD: usize = 90;
    /// Entry of `record_start`.
    pub const RECORD_START: usize = 91;
    /// Entry of the number of features.
    pub const FEATURES: usize = 92;
    /// First entry of the basis.
    pub const BASIS: usize = 93;
    /// Length of the part before the basis.
    pub const HEADER: usize = 93;

    /// First entry of `W0` for `n` features.
    #[must_use]
    pub const fn w0(n: usize) -> usize {
        BASIS + 9 * n
    }
    /// First entry of the final weights for `n` features.
    #[must_use]
    pub const fn w_final(n: usize) -> usize {
        BASIS + 10 * n
    }
    /// Length of the list for `n` features.
    #[must_use]
    pub const fn len(n: usize) -> usize {
        BASIS + 11 * n
    }
}
