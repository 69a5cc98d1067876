//! The crate's error type.

/// Errors of the `dynamics` crate.
///
/// Every variant carries the data needed to locate the failure (name, value, state).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A model parameter, matrix entry or numerical argument (step size, horizon) is out of its
    /// domain.
    #[error("invalid parameter `{name}` = {value:?}: {reason}")]
    InvalidParameter {
        /// Parameter name (`p1`, `fd2`, `a[1,2]`, `dt`, ...; matrix indices are 1-based).
        name: String,
        /// Offending value.
        value: f64,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// `g(x)^T g(x)` is singular (or numerically so): no left inverse at this state.
    #[error("g(x)^T g(x) is singular at x = {x:?} (reciprocal condition {rcond:e})")]
    SingularInputMatrix {
        /// The state.
        x: Vec<f64>,
        /// Reciprocal 1-norm condition number of `g^T g` (0 when its Cholesky factorisation
        /// fails).
        rcond: f64,
    },
    /// `g(x)` has a non-finite entry, so no left inverse can be formed at this state.
    #[error("g(x) has a non-finite entry {value} at row {row}, column {col} (x = {x:?})")]
    NonFiniteInputMatrix {
        /// The state.
        x: Vec<f64>,
        /// Row of the offending entry (1-based).
        row: usize,
        /// Column of the offending entry (1-based).
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// The inertia matrix is not positive definite at this configuration.
    #[error("inertia matrix not positive definite at q2 = {q2:?} rad (det = {det:?}): the inertia parameters p1, p2, p3 do not describe a physical arm")]
    MassNotPositiveDefinite {
        /// Joint 2 angle (rad).
        q2: f64,
        /// Determinant (kg²·m⁴).
        det: f64,
    },
    /// A planar arm's coupling matrix `H` (the inertia matrix in absolute link angles with
    /// the angles' cosines taken out) is not positive definite, so `M(q)` is not positive
    /// definite for every `q`.
    #[error("planar arm inertia not positive definite for every q: the Cholesky pivot of link {link} is {pivot:e} (links.{link}.lumped_inertia against the moments of the links around it)")]
    ArmInertiaNotPositiveDefinite {
        /// The link (1-based) at whose pivot the factorisation failed.
        link: usize,
        /// The pivot there (kg·m²), not positive or not finite.
        pivot: f64,
    },
    /// A parameter name that the plant does not have ([`crate::NamedParameters`]).
    #[error("unknown parameter `{name}`; the parameters are: {known}")]
    UnknownParameter {
        /// The name asked for.
        name: String,
        /// The plant's parameter names, comma-separated.
        known: String,
    },
    /// A parameter list of the wrong length ([`crate::NamedParameters::with_parameter_values`],
    /// a planar arm's `links` for its link count).
    #[error("{what}: expected {expected} values, got {got}")]
    ParameterCount {
        /// What was counted (`parameter values`, `links`).
        what: String,
        /// How many the plant has.
        expected: usize,
        /// How many were given.
        got: usize,
    },
    /// A rigid body's inertia tensor is not that of any mass distribution: not positive
    /// definite, or a principal moment exceeds the sum of the other two.
    #[error("inertia tensor not physical (principal moments {principal:?} kg·m²): {reason}")]
    InertiaNotPhysical {
        /// Principal moments of inertia, ascending (kg·m²).
        principal: [f64; 3],
        /// Which condition fails.
        reason: &'static str,
    },
}

/// Crate result alias.
pub type Result<T> = std::result::Result<T, Error>;
