//! Errors of the controller step: plain data (no strings, no allocation), each with the
//! numbers that locate it (entry, index, time, value, bound).

use core::fmt;

/// A setting, named by its place in the exported list ([`crate::layout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// The format version (entry 0).
    Version,
    /// The list's length (entry 1, or the slice given).
    Length,
    /// A plant parameter (`p1, p2, p3, fd1, fd2, fs1, fs2`, 0-based).
    Plant(u8),
    /// The input weight `R` (symmetric positive definite).
    R,
    /// The cost kind (0 quadratic, 1 prescribed).
    CostKind,
    /// The state weight `Q` (symmetric positive semi-definite).
    Q,
    /// The error funnel's PPF of component `i` (0-based).
    ErrorPpf(u8),
    /// `alpha_i` (0-based).
    Alpha(u8),
    /// `k_i` (0-based).
    K(u8),
    /// The reference-barrier flag (0 or 1).
    ReferenceFlag,
    /// The reference funnel's PPF of component `i` (0-based).
    ReferencePpf(u8),
    /// `beta_i` (0-based).
    Beta(u8),
    /// `h_i` (0-based).
    H(u8),
    /// `k_c`.
    KC,
    /// `k_e`.
    KE,
    /// The scale of `Gamma = scale * I`.
    Gamma,
    /// The leakage `sigma`.
    Leakage,
    /// The normalisation flag.
    Normalise,
    /// The step check (0 error, 1 warn, 2 off).
    StepCheck,
    /// The buffer's capacity `P`.
    Capacity,
    /// The replay reading (0 frozen, 1 re-evaluated).
    Replay,
    /// The recorder and its parameters.
    Recorder,
    /// `record_period`.
    RecordPeriod,
    /// `record_start`.
    RecordStart,
    /// The number of basis features.
    Features,
    /// Feature `k`'s exponents or scale (0-based).
    Feature(u16),
    /// The initial weights `W0` (entry `k`, 0-based).
    W0(u16),
    /// The final weights of the host's run (entry `k`, 0-based).
    WFinal(u16),
    /// The time step `dt` of an update.
    Dt,
    /// Weights given to [`crate::Controller::set_weights`] or the rates (entry `k`).
    Weights(u16),
}

/// A quantity that was not finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// The time `t`.
    Time,
    /// The state `x` (component `index`, 1-based).
    State,
    /// The input `u`.
    Control,
    /// The policy `mu` (current point or a stored point).
    Policy,
    /// The regressor `Y`.
    Regressor,
    /// The running cost or the Bellman residual.
    Cost,
    /// `W_dot`, or `W` after an update.
    Weights,
    /// A stored point's cached data (`J F`, `J G`, state cost).
    StoredPoint,
}

/// Why a call failed. Every failure of the controller is one of these; nothing panics on bad
/// input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Error {
    /// A setting is out of range: `field`, the offending `value`, and `entry`, its index in
    /// the exported list (`usize::MAX` when not from a list).
    InvalidSetting {
        /// The setting.
        field: Field,
        /// Its value.
        value: f64,
        /// Index in the exported list.
        entry: usize,
    },
    /// A valid setting this crate does not implement (e.g. the SV-max recorders, which need
    /// an SVD, or the `Frozen` replay) when learning is on, or a basis larger than the
    /// controller's capacity.
    Unsupported {
        /// The setting.
        field: Field,
        /// Its value.
        value: f64,
    },
    /// A non-finite quantity at time `time` (`index` 1-based where it applies, else 0).
    NonFinite {
        /// What.
        what: Quantity,
        /// Component, 1-based (0: not a vector).
        index: usize,
        /// When (s).
        time: f64,
    },
    /// The running cost is undefined: component `index` (1..=4: the error `e_i` against
    /// `alpha_i rho_i(t)`; 5..=8: the reference `x_r(i-4)` against `beta rho_r(t)`) reached
    /// its bound at `time`.
    BarrierCrossed {
        /// 1..=4 error, 5..=8 reference.
        index: usize,
        /// When (s).
        time: f64,
        /// The component's value.
        value: f64,
        /// Its bound.
        bound: f64,
    },
    /// The explicit step `dt` is outside the stability interval of the update law:
    /// `stiffness = dt lambda_max(Gamma) (k_c c |Y|^2 + k_e lambda_max(S) + sigma) > bound`.
    StepTooLarge {
        /// The step (s).
        dt: f64,
        /// `dt` times the law's largest rate.
        stiffness: f64,
        /// The method's real-axis stability bound.
        bound: f64,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::InvalidSetting {
                field,
                value,
                entry,
            } => write!(f, "invalid setting {field:?} = {value} (entry {entry})"),
            Error::Unsupported { field, value } => {
                write!(f, "unsupported setting {field:?} = {value}")
            }
            Error::NonFinite { what, index, time } => {
                write!(f, "non-finite {what:?} (index {index}) at t = {time} s")
            }
            Error::BarrierCrossed {
                index,
                time,
                value,
                bound,
            } => write!(
                f,
                "barrier crossed: component {index} = {value} reached its bound {bound} at t = {time} s"
            ),
            Error::StepTooLarge {
                dt,
                stiffness,
                bound,
            } => write!(
                f,
                "dt = {dt} s is too large for the update law: dt * stiffness = {stiffness} > {bound}"
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for Error {}

/// `Result` with [`Error`].
pub type Result<T> = core::result::Result<T, Error>;

pub(crate) fn invalid(field: Field, value: f64, entry: usize) -> Error {
    Error::InvalidSetting {
        field,
        value,
        entry,
    }
}
