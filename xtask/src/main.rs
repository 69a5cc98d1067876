//! `cargo xtask`: workspace automation.
//!
//! - `cargo xtask reproduce [--out DIR] [--suite NAME]… [--dt DT] [--recorder svmax|svmax-rank|schedule]`
//!   runs the reproduction suites of SPEC §7 and writes figures, metrics and `REPORT.md`.
//! - `cargo xtask run SCENARIO.toml [--out DIR] [--set KEY=VALUE]…` runs one scenario file
//!   (docs/SCENARIOS.md) and writes the same files as a suite.
//! - `cargo xtask sweep SCENARIO.toml [--vary KEY=START:STOP:COUNT]… [--monte-carlo N --seed S]
//!   [--horizon H] [--emit DIR]` varies one: `sweep.csv`, figures, `SUMMARY.md`.
//!
//! Exit codes (SPEC §14): `run` and `sweep` exit 0 when every run completed, 3 when the runs
//! were carried out but at least one ended otherwise (barrier crossed, diverged, infeasible, step
//! too large; the files are written), 1 on an error (nothing written), 2 on a usage error;
//! `reproduce` exits 0 when every suite ran, whatever its outcome; with `--check`, 4 when a
//! pinned result of `xtask/reproduce-expected.toml` changed.

mod check;
mod deviations;
mod figures;
mod identification;
mod known;
mod limits;
mod output;
mod plot;
mod report;
mod reproduce;
mod robustness;
mod scenario;
mod sweep;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

const EXIT_CODES: &str = "Exit codes: 0 every run completed; 3 the runs were carried out and their files written, but at least one ended otherwise (barrier crossed, diverged, infeasible, step too large); 1 an error (nothing written); 2 a usage error. `reproduce` exits 0 when every suite ran, whatever its outcome; with --check, 4 when a pinned result of xtask/reproduce-expected.toml changed (the files are written).";

#[derive(Parser)]
#[command(name = "cargo xtask", about = "prescribed workspace tasks", after_help = EXIT_CODES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the reproduction suites (SPEC §7): figures, metrics.json, trace.csv, REPORT.md.
    #[command(after_help = EXIT_CODES)]
    Reproduce(reproduce::Args),
    /// Run one scenario file (docs/SCENARIOS.md): metrics.json, trace.csv, figures.
    #[command(after_help = EXIT_CODES)]
    Run(scenario::RunArgs),
    /// Sweep a scenario (--vary KEY=START:STOP:COUNT, --monte-carlo N --seed S, --emit DIR).
    #[command(after_help = EXIT_CODES)]
    Sweep(sweep::Args),
}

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
fn error_code(e: &anyhow::Error) -> u8 {
    if e.chain().any(|c| c.downcast_ref::<UsageError>().is_some()) {
        2
    } else {
        1
    }
}

fn main() -> ExitCode {
    if let Err(e) = output::install_signal_cleanup() {
        eprintln!("Error: {e:#}");
        return ExitCode::from(1);
    }
    let result = match Cli::parse().command {
        Command::Reproduce(args) => reproduce::reproduce(&args),
        Command::Run(args) => scenario::run_command(&args),
        Command::Sweep(args) => sweep::sweep_command(&args),
    };
    match result {
        Ok(f) => ExitCode::from(f.code()),
        Err(e) => {
            eprintln!("Error: {e:#}");
            ExitCode::from(error_code(&e))
        }
    }
}
