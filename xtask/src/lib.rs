//! The library behind `cargo xtask` (scenario files, sweeps, the reproduction suites, their
//! files and figures), so that the Python package (`python/`) calls the same code path as the
//! command line; `main.rs` only parses arguments and maps results to exit codes.
//!
//! Exit codes (SPEC §14): `run` and `sweep` exit 0 when every run completed, 3 when the runs
//! were carried out but at least one ended otherwise (barrier crossed, diverged, infeasible, step
//! too large; the files are written), 1 on an error (nothing written), 2 on a usage error;
//! `reproduce` exits 0 when every suite ran, whatever its outcome; with `--check`, 4 when a
//! pinned result of `xtask/reproduce-expected.toml` changed.

pub mod check;
mod deviations;
mod figures;
pub mod gather;
pub mod identification;
mod known;
mod limits;
pub mod memory;
pub mod output;
mod plot;
mod report;
pub mod reproduce;
mod robustness;
pub mod scenario;
pub mod sweep;

/// How a command that did its work ended (SPEC §14).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Finished {
    /// Every run completed (exit 0).
    Completed,
    /// The runs were carried out and written, but at least one ended otherwise (exit 3).
    NotAllCompleted,
    /// `reproduce --check`: every suite ran and was written, but a pinned result changed
    /// (exit 4).
    Changed,
}

impl Finished {
    /// `Completed` iff every status is `"completed"`.
    pub fn of<'a>(statuses: impl IntoIterator<Item = &'a str>) -> Self {
        if statuses.into_iter().all(|s| s == "completed") {
            Finished::Completed
        } else {
            Finished::NotAllCompleted
        }
    }

    /// The process exit code.
    #[must_use]
    pub fn code(self) -> u8 {
        match self {
            Finished::Completed => 0,
            Finished::NotAllCompleted => 3,
            Finished::Changed => 4,
        }
    }
}

/// A malformed command line (exit 2), as opposed to a bad scenario or a failed run (exit 1).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// A [`UsageError`] as an `anyhow` error.
pub fn usage(message: impl Into<String>) -> anyhow::Error {
    UsageError(message.into()).into()
}

/// The exit code of an error: 2 for a usage error anywhere in its chain, else 1.
pub fn error_code(e: &anyhow::Error) -> u8 {
    if e.chain().any(|c| c.downcast_ref::<UsageError>().is_some()) {
        2
    } else {
        1
    }
}
