//! The crate's error type.

pub use control::Field;

/// Errors of the `sim` crate: bad settings, hard failures of the closed loop (not numerical
/// outcomes of a run, which are [`crate::Outcome`]s), and file-system failures.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A simulation setting is out of its domain.
    #[error("invalid simulation setting `{name}` = {value:?}: {reason}")]
    InvalidSetting {
        /// Setting name (`dt`, `horizon`, `trace_period`, ...), as the message shows it.
        name: String,
        /// The setting in typed form (its key, 1-based list index), `None` for a name that
        /// is not one setting.
        field: Option<Field>,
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

/// The name of a rejected setting: a field in typed form (a static key names one), or a
/// description that is not one setting.
pub(crate) enum Setting {
    /// One setting.
    Field(Field),
    /// A description.
    Described(String),
}

impl From<&'static str> for Setting {
    fn from(key: &'static str) -> Self {
        Setting::Field(Field::key(key))
    }
}

impl From<Field> for Setting {
    fn from(field: Field) -> Self {
        Setting::Field(field)
    }
}

impl From<String> for Setting {
    fn from(name: String) -> Self {
        Setting::Described(name)
    }
}

/// `InvalidSetting` with a formatted reason; the message's name is the field's.
pub(crate) fn invalid(name: impl Into<Setting>, value: f64, reason: impl Into<String>) -> Error {
    let (name, field) = match name.into() {
        Setting::Field(f) => (f.to_string(), Some(f)),
        Setting::Described(d) => (d, None),
    };
    Error::InvalidSetting {
        name,
        field,
        value,
        reason: reason.into(),
    }
}
