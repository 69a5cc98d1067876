//! The crate's error type. Both critic modules add variants here (keep data in variants).

/// A setting named in typed form, for a caller that maps it to its own keys without reading
/// the message (the model: Clarabel's `SettingsError::BadFieldValue(&'static str)`): the key
/// as the settings struct's serde fields spell it, dotted below the struct that was checked
/// (`k_c`, `gamma.scale`, `law.rule.policy_iteration.window`) and, for an entry of a list,
/// the entry's 1-based index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Field {
    /// The dotted key (`k_c`, `gamma.scale`).
    pub key: &'static str,
    /// The 1-based index of a list entry (`r[2]` → `Some(2)`), `None` for a scalar.
    pub index: Option<usize>,
}

impl Field {
    /// A scalar setting.
    #[must_use]
    pub const fn key(key: &'static str) -> Self {
        Self { key, index: None }
    }

    /// Entry `index` (1-based) of list `key`.
    #[must_use]
    pub const fn entry(key: &'static str, index: usize) -> Self {
        Self {
            key,
            index: Some(index),
        }
    }
}

impl std::fmt::Display for Field {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.index {
            Some(i) => write!(f, "{}[{i}]", self.key),
            None => f.write_str(self.key),
        }
    }
}

/// Errors of the `critic` crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A setting is out of its domain.
    #[error("invalid setting `{name}` = {value:?}: {reason}")]
    InvalidSetting {
        /// Setting name, e.g. `k_c`, `capacity`, `gamma`, as the message shows it.
        name: String,
        /// The setting in typed form, when it is one of a settings struct (`None` for an
        /// argument such as a basis's evaluation points).
        field: Option<Field>,
        /// Offending value (a representative number for matrices).
        value: f64,
        /// Why it is rejected.
        reason: String,
    },
    /// Sizes of two objects do not agree.
    #[error("dimension mismatch for `{what}`: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was checked.
        what: String,
        /// Expected size.
        expected: usize,
        /// Given size.
        got: usize,
    },
    /// A matrix that must be symmetric positive definite is not.
    #[error(
        "`{name}` is not symmetric positive definite (smallest eigenvalue {min_eigenvalue:e})"
    )]
    NotPositiveDefinite {
        /// Which matrix (`Gamma`, `R`, ...).
        name: String,
        /// Its smallest eigenvalue (or the failing pivot).
        min_eigenvalue: f64,
    },
    /// The running cost is undefined at an evaluation point (a barrier is crossed).
    #[error(
        "running cost undefined at t = {time} s: component {index} = {value} reached bound {bound}"
    )]
    CostUndefined {
        /// 1-based component index as numbered by the problem.
        index: usize,
        /// Time (s).
        time: f64,
        /// Value.
        value: f64,
        /// Bound.
        bound: f64,
    },
    /// The explicit integrator's step is outside the stability interval of the critic law.
    #[error("step too large: dt = {dt} s gives dt*stiffness = {stiffness} beyond the RK4 stability bound {bound}")]
    StepTooLarge {
        /// Step (s).
        dt: f64,
        /// `dt λ_max(Γ) (k_c c |Y|² + k_e λ_max(S))`, `c` the normalisation factor
        /// (dimensionless; see `law` module docs).
        stiffness: f64,
        /// The real-axis stability bound of classical RK4 (≈ 2.785).
        bound: f64,
    },
    /// A non-finite number appeared in a computation (which quantity, where).
    #[error("non-finite {what} at t = {time} s")]
    NonFinite {
        /// What became non-finite.
        what: String,
        /// Time (s).
        time: f64,
    },
    /// The CARE has no stabilising solution for this data (unstabilisable pair, eigenvalues on the axis, ...).
    #[error("CARE has no stabilising solution: {reason}")]
    NoStabilisingSolution {
        /// Why.
        reason: String,
    },
    /// An iterative solver did not converge.
    #[error("{solver} did not converge in {iterations} iterations (last residual {residual:e})")]
    NoConvergence {
        /// Which solver.
        solver: String,
        /// Iterations performed.
        iterations: usize,
        /// Last residual or update norm.
        residual: f64,
    },
    /// A quantity over the stored points was requested from an empty experience buffer.
    #[error("{what}: the experience buffer is empty")]
    EmptyBuffer {
        /// What was requested.
        what: String,
    },
    /// The problem's running cost is not `q(eta, t) + muᵀ R mu` with the critic's `R` at a point
    /// offered for storage (`Reevaluated` reading, checked at every insertion by
    /// `Critic::offer`): `got = r(eta, mu, t)` at the current policy `mu` differs from
    /// `expected = r(eta, 0, t) + muᵀ R mu` by more than
    /// `1e-10 (|r(eta, 0, t)| + muᵀ R mu) + 1e-14`. The stored points' costs are cached as
    /// `q + muᵀ R mu`, and the policy of paper (25) presumes this form, so the critic refuses
    /// the point (nothing is stored). With `mu = 0` (e.g. `W = 0`) the check is vacuous.
    #[error(
        "running cost is not separable as q(eta, t) + mu^T R mu with the critic's R at t = {time} s: \
         expected {expected}, got {got}"
    )]
    CostNotSeparable {
        /// Time of the offered point (s).
        time: f64,
        /// `r(eta, 0, t) + muᵀ R mu`.
        expected: f64,
        /// `r(eta, mu, t)`.
        got: f64,
    },
    /// A linear-algebra decomposition failed.
    #[error("decomposition failed: {what}")]
    Decomposition {
        /// Which.
        what: String,
    },
    /// A quadratic value `eᵀ P e` is not exactly representable on a basis
    /// ([`crate::projection::project_quadratic_exact`]): the basis cannot express it (residual)
    /// or expresses it in more than one way (rank).
    #[error(
        "the value e^T P e is not exactly representable on the basis: rank {rank} of {features}          features, RMS fit residual {residual_rms:e} of RMS value {value_rms:e} (choose a basis          that contains every quadratic monomial of e with P_ij != 0, without duplicate features)"
    )]
    NotRepresentable {
        /// Numerical rank of the fit over generic points.
        rank: usize,
        /// Number of features.
        features: usize,
        /// RMS of the fit residual.
        residual_rms: f64,
        /// RMS of the values fitted.
        value_rms: f64,
    },
}

impl From<crate::CostUndefined> for Error {
    fn from(c: crate::CostUndefined) -> Self {
        Error::CostUndefined {
            index: c.index,
            time: c.time,
            value: c.value,
            bound: c.bound,
        }
    }
}

/// Crate result alias.
pub type Result<T> = std::result::Result<T, Error>;
