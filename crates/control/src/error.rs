//! The crate's error type: its own failures, and those of `ppf`, `dynamics` and `critic`.

/// Errors of the `control` crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Sizes of two objects do not agree (e.g. `D != 2 N`, a settings vector of the wrong length).
    #[error("dimension mismatch for `{what}`: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was checked.
        what: String,
        /// Expected size.
        expected: usize,
        /// Given size.
        got: usize,
    },
    /// A setting is out of its domain.
    #[error("invalid setting `{name}` = {value:?}: {reason}")]
    InvalidSetting {
        /// Setting name, 1-based index where it applies (`r[2]`, `record_period`).
        name: String,
        /// Offending value.
        value: f64,
        /// Why it is rejected.
        reason: String,
    },
    /// The running cost is undefined: a barrier is crossed (1-based `index`: `e_i` → `i`,
    /// reference `x_ri` → `N + i`).
    #[error(
        "running cost undefined at t = {time} s: component {index} = {value} reached bound {bound}"
    )]
    CostUndefined {
        /// 1-based component index (`e_i` → `i`, `x_ri` → `N + i`).
        index: usize,
        /// Time (s).
        time: f64,
        /// Signed value of the component.
        value: f64,
        /// The bound it reached.
        bound: f64,
    },
    /// A non-finite number appeared (which quantity, where).
    #[error("non-finite {what} (component {index}) at t = {time} s")]
    NonFinite {
        /// What became non-finite (`state`, `weights`, `control`, ...).
        what: String,
        /// 1-based component index (0 when not applicable).
        index: usize,
        /// Time (s).
        time: f64,
    },
    /// A funnel-based control law (the PPC baseline) is undefined: a normalised error left
    /// `(−1, 1)`, i.e. `|value| >= bound`. Without clipping or saturation there is no torque to
    /// apply.
    #[error(
        "control law undefined at t = {time} s: {what} {index} = {value} is outside its funnel ±{bound}"
    )]
    ControlUndefined {
        /// Which funnel (`position error e_q`, `velocity error e_v`).
        what: String,
        /// 1-based joint.
        index: usize,
        /// Time (s).
        time: f64,
        /// Signed value of the error.
        value: f64,
        /// The bound it reached (> 0).
        bound: f64,
    },
    /// An error of the `ppf` crate (funnels, barrier penalties, feasibility checks).
    #[error(transparent)]
    Ppf(#[from] ppf::Error),
    /// An error of the `dynamics` crate (plants, references, left inverse).
    #[error(transparent)]
    Dynamics(#[from] dynamics::Error),
    /// An error of the `critic` crate (basis, buffer, update law, CARE).
    #[error(transparent)]
    Critic(#[from] critic::Error),
}

impl From<critic::CostUndefined> for Error {
    fn from(c: critic::CostUndefined) -> Self {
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

/// `InvalidSetting` with a formatted reason.
pub(crate) fn invalid(name: impl Into<String>, value: f64, reason: impl Into<String>) -> Error {
    Error::InvalidSetting {
        name: name.into(),
        value,
        reason: reason.into(),
    }
}

/// Checks that a settings vector has the expected length.
pub(crate) fn check_len(what: &str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(Error::DimensionMismatch {
            what: what.into(),
            expected,
            got,
        })
    }
}
