//! `cargo xtask`: the command line over the [`experiment`] library (scenario files, sweeps,
//! the reproduction suites), with what only a command line has: argument parsing (clap),
//! progress bars (indicatif), the figures (plotters, [`figures::Plotters`]), the report's
//! rendering (`REPORT.md`) and the signal handler that removes unfinished output. `main.rs`
//! only parses arguments and maps results to exit codes.
//!
//! Exit codes (SPEC §14): `run` and `sweep` exit 0 when every run completed, 3 when the runs
//! were carried out but at least one ended otherwise (barrier crossed, diverged, infeasible, step
//! too large; the files are written), 1 on an error (nothing written), 2 on a usage error;
//! `reproduce` exits 0 when every suite ran, whatever its outcome; with `--check`, 4 when a
//! pinned result of `xtask/reproduce-expected.toml` changed.

pub mod command;
pub mod figures;
mod plot;
mod report;

use anyhow::{Context, Result};
pub use experiment::{usage, Finished, UsageError};

/// The exit code of an error: 2 for a usage error anywhere in its chain, else 1.
pub fn error_code(e: &anyhow::Error) -> u8 {
    if e.chain().any(|c| c.downcast_ref::<UsageError>().is_some()) {
        2
    } else {
        1
    }
}

/// Installs a SIGINT / SIGTERM handler that removes this process's staging folders and lock
/// files and exits with `128 + signal`. The handler only wakes a thread (`signal-hook`'s
/// self-pipe), so the cleanup runs as ordinary code, not in a signal context.
///
/// # Errors
/// When the handler cannot be registered or the thread cannot be started.
#[cfg(unix)]
pub fn install_signal_cleanup() -> Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])
        .context("registering the SIGINT/SIGTERM cleanup")?;
    std::thread::Builder::new()
        .name("signal-cleanup".into())
        .spawn(move || {
            if let Some(sig) = signals.forever().next() {
                experiment::output::remove_live();
                eprintln!("\ninterrupted (signal {sig}): removed this run's unfinished output");
                std::process::exit(128 + sig);
            }
        })
        .context("starting the signal-cleanup thread")?;
    Ok(())
}

/// On other platforms the default signal behaviour stands (the next run into the same folder
/// removes what an interrupted one left).
#[cfg(not(unix))]
pub fn install_signal_cleanup() -> Result<()> {
    Ok(())
}
