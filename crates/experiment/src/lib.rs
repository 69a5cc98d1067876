//! The experiments of the `prescribed` workspace as a library: what `cargo xtask` and the
//! Python package (`python/`) share (SPEC §13).
//!
//! - [`scenario`]: the scenario format (one TOML file describes a whole run), checked whole
//!   into a [`scenario::Scenario`], its errors ([`scenario::ScenarioError`]) naming the dotted
//!   key and the line; [`limits`] bounds what a file may ask for.
//! - [`reproduce`]: the suites of SPEC §7 and the one harness every manipulator suite runs
//!   through ([`reproduce::simulate_loop`], [`reproduce::run_loop`], [`reproduce::run_scenario`]);
//!   [`paper`] holds the paper's simulation settings the suites start from;
//!   [`deviations`] compares a
//!   suite with the paper's configuration and carries each departure's reason; [`known`] the
//!   known-answer suite, [`robustness`] the robustness study (SPEC §11), [`identification`] the
//!   files of an identified model.
//! - [`sweep`]: sweep planning (`--vary` grids) and Monte Carlo draws on the typed scenario,
//!   run on rayon's pool, its rows in [`runs`]; [`gather`] reads the runs of a batch back into a
//!   sweep's rows.
//! - [`memory`]: a scenario run without writing anything (the Python package's path).
//! - [`check`]: the pinned results of `reproduce --check`; [`claims`] the paper's claims with
//!   a verdict each, computed on the typed metrics.
//! - [`output`]: staged, locked output folders (SPEC §14).
//! - [`record`]: the typed record of a run ([`record::RunRecord`]), JSON only where it is
//!   written or handed on; [`suite`] the suites by name ([`Suite`]); [`error`] the crate's
//!   error ([`Error`]) of the signatures that read and write records.
//!
//! Nothing here parses a command line, draws a progress bar or a figure: progress goes through
//! [`progress::Progress`] and figures through [`figures::Figures`], both implemented by the
//! caller (`xtask` draws bars and figures; the Python package neither).

pub mod check;
pub mod claims;
pub mod deviations;
pub mod error;
pub mod figures;
pub mod gather;
pub mod identification;
pub mod known;
pub mod limits;
pub mod memory;
pub mod optimal;
pub mod output;
pub mod paper;
pub mod plant;
pub mod plant_memory;
pub mod progress;
pub mod record;
pub mod reproduce;
pub mod robustness;
pub mod runs;
pub mod scenario;
pub mod suite;
pub mod sweep;
pub mod true_cost;

pub use error::{Error, Result};
pub use suite::Suite;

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
    /// `Completed` iff every status is [`sim::Status::Completed`].
    pub fn of(statuses: impl IntoIterator<Item = sim::Status>) -> Self {
        if statuses.into_iter().all(sim::Status::is_completed) {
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

/// A malformed request (a command line's exit 2), as opposed to a bad scenario or a failed
/// run (exit 1).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// A [`UsageError`] as an `anyhow` error.
pub fn usage(message: impl Into<String>) -> anyhow::Error {
    UsageError(message.into()).into()
}

/// A number with 4 significant digits, plain or scientific as fits (the form of every number
/// in messages, summaries and the report).
pub fn sig(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{x:.3e}")
    } else {
        let digits = if a == 0.0 {
            3
        } else {
            (3 - a.log10().floor() as i32).clamp(0, 6) as usize
        };
        format!("{x:.digits$}")
    }
}
