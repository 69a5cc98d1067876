//! The crate's error type, [`Error`], for the signatures that read and write run records:
//! each variant carries what failed and where (the file, the record), and wraps the lower
//! crates' errors with `#[from]`. Its message is whole (the file, then serde's or the system's
//! reason), so it reads the same printed alone or through `anyhow` (`?` converts it).

use std::path::PathBuf;

/// An error of the experiment layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {message}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong (the system's reason, or the size limit it exceeds).
        message: String,
    },
    /// A JSON text or object is not what it should hold (`what` names it: the file, or
    /// "not a run's metrics.json"), with serde's reason, which names the key.
    #[error("{what}: {reason}")]
    Json {
        /// What was read or written.
        what: String,
        /// serde's reason (the missing key, the wrong type, with the line).
        reason: serde_json::Error,
    },
    /// A scenario file that is not valid.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// The simulator's error.
    #[error(transparent)]
    Sim(#[from] sim::Error),
    /// A malformed request (a command line's exit 2).
    #[error(transparent)]
    Usage(#[from] crate::UsageError),
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// A [`Error::Json`] for `what`.
    pub(crate) fn json(what: impl Into<String>, source: serde_json::Error) -> Self {
        Error::Json {
            what: what.into(),
            reason: source,
        }
    }
}
