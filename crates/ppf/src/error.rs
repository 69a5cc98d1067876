//! The error type of the crate.

/// A parameter named in typed form, for a caller that maps it to its own keys without
/// reading the message: the key as the constructor's argument or the serde field spells it
/// (`rho_0`, `alpha`) and, for an entry of a list, the entry's 1-based index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Field {
    /// The key (`rho_0`, `alpha`, `horizon`).
    pub key: &'static str,
    /// The 1-based index of a list entry (`alpha[2]` → `Some(2)`), `None` for a scalar.
    pub index: Option<usize>,
}

impl Field {
    /// A scalar parameter.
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

/// Errors of the `ppf` crate.
///
/// Every variant carries the data needed to act on it (which parameter or component, at which
/// time, with which value and bound). Indices are **1-based**, as in the paper (`e1 … e4`).
/// No function of the crate panics on user input or returns NaN/∞ in place of one of these.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A constructor parameter is out of its domain.
    #[error("invalid parameter `{name}` = {value:?}: {reason}")]
    InvalidParameter {
        /// Parameter name, e.g. `rho_inf` or `alpha[2]` (1-based index), as the message
        /// shows it.
        name: String,
        /// The parameter in typed form: its key and, for an entry of a list, the entry's
        /// 1-based index (`alpha[2]` is key `alpha`, index 2).
        field: Field,
        /// Offending value (for a length, the length as a number).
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
        /// Signed value of the component (unit of the signal).
        value: f64,
        /// The bound `alpha_i rho_i(t)` (positive, unit of the signal).
        bound: f64,
    },
    /// `|x_ri| >= beta_i rho_ri(t)`: the reference barrier is crossed (1-based `index`).
    #[error("reference barrier xr{index} crossed at t = {time} s: |xr{index}| = {value} >= bound {bound}")]
    ReferenceBarrierViolated {
        /// 1-based component index.
        index: usize,
        /// Time in seconds.
        time: f64,
        /// Signed value of the reference component (unit of the signal).
        value: f64,
        /// The bound `beta_i rho_ri(t)` (positive, unit of the signal).
        bound: f64,
    },
    /// A signal value or time given to the crate is not finite.
    #[error("non-finite input `{name}` (component {index}) at t = {time} s: {value}")]
    NonFinite {
        /// What was given (`e`, `x_r`, `s`, `t`, `signal`, …).
        name: &'static str,
        /// 1-based component index (0 when the time itself is not finite).
        index: usize,
        /// Time in seconds.
        time: f64,
        /// Offending value.
        value: f64,
    },
    /// A PPF (typically a user implementation of [`Ppf`](crate::Ppf)) returned a value that is
    /// not finite and positive, so the bound `alpha_i rho_i(t)` is meaningless.
    #[error("PPF of component {index} returned rho({time} s) = {value}; a PPF must be finite and positive")]
    InvalidPpfValue {
        /// 1-based component index.
        index: usize,
        /// Time in seconds.
        time: f64,
        /// The value returned by the PPF, or the bound `alpha_i rho_i(t)` if only that overflowed.
        value: f64,
    },
    /// The time and sample slices given to [`check_samples`](crate::check_samples) differ in
    /// length.
    #[error("{times} sample times but {samples} samples")]
    LengthMismatch {
        /// Number of sample times.
        times: usize,
        /// Number of samples.
        samples: usize,
    },
    /// A penalty or gradient is mathematically finite but exceeds the `f64` range (huge weights
    /// or a tiny bound). Reported instead of returning ∞.
    #[error("{quantity} overflows f64 at t = {time} s")]
    Overflow {
        /// `"penalty"` or `"gradient"`.
        quantity: &'static str,
        /// Time in seconds.
        time: f64,
    },
}

/// Crate result alias.
pub type Result<T> = std::result::Result<T, Error>;
