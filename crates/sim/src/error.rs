//! The crate's error type.

/// Errors of the `sim` crate: bad settings, hard failures of the closed loop (not numerical
/// outcomes of a run, which are [`crate::Outcome`]s), and file-system failures.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A simulation setting is out of its domain.
    #[error("invalid simulation setting `{name}` = {value:?}: {reason}")]
    InvalidSetting {
        /// Setting name (`dt`, `horizon`, `trace_period`, ...).
        name: String,
        /// Offending value.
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
    /// Reading or writing a file failed.
    #[error("i/o error on `{path}`: {message}")]
    Io {
        /// The file.
        path: String,
        /// The system's message.
        message: String,
    },
    /// Serialising a result failed.
    #[error("serialisation failed: {message}")]
    Serialize {
        /// serde_json's message.
        message: String,
    },
    /// A run that had to complete stopped early (a known-answer segment,
    /// [`crate::known_answer::run_known_answer`]): its status (`metrics.json`'s, e.g.
    /// `step_too_large`), time and the failure's message.
    #[error("the run stopped at t = {time} s ({status}): {message}")]
    RunStopped {
        /// The status (`step_too_large`, `diverged`, …).
        status: crate::Status,
        /// When (s).
        time: f64,
        /// What happened, naming the quantity and the setting.
        message: String,
    },
    /// The run was stopped from outside ([`crate::interrupt::Interrupt`]) at simulated time
    /// `time` (s); it has no result.
    #[error("the run was interrupted at t = {time} s")]
    Interrupted {
        /// The simulated time reached (s).
        time: f64,
    },
    /// An error of the closed loop that is not a numerical outcome of the run.
    #[error(transparent)]
    Control(#[from] control::Error),
    /// An error of `ppf` (funnels of the settings).
    #[error(transparent)]
    Ppf(#[from] ppf::Error),
    /// An error of `critic`.
    #[error(transparent)]
    Critic(#[from] critic::Error),
    /// An error of `dynamics`.
    #[error(transparent)]
    Dynamics(#[from] dynamics::Error),
}

/// Crate result alias.
pub type Result<T> = std::result::Result<T, Error>;

pub(crate) fn invalid(name: &str, value: f64, reason: impl Into<String>) -> Error {
    Error::InvalidSetting {
        name: name.into(),
        value,
        reason: reason.into(),
    }
}
