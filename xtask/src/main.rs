//! `cargo xtask`: workspace automation.
//!
//! - `cargo xtask reproduce [--out DIR] [--suite NAME]… [--dt DT] [--recorder svmax|svmax-rank|schedule]`
//!   runs the reproduction suites of SPEC §7 and writes figures, metrics and `REPORT.md`.
//! - `cargo xtask run SCENARIO.toml [--out DIR] [--set KEY=VALUE]…` runs one scenario file
//!   (docs/SCENARIOS.md) and writes the same files as a suite.
//! - `cargo xtask sweep SCENARIO.toml [--vary KEY=START:STOP:COUNT]… [--monte-carlo N --seed S]
//!   [--horizon H] [--emit DIR]` varies one: `sweep.csv`, figures, `SUMMARY.md`.
//! - `cargo xtask gather DIR [--results R] [--out O]` reads the finished runs of an `--emit`
//!   folder back into the same files.
//!
//! Exit codes (SPEC §14): `run` and `sweep` exit 0 when every run completed, 3 when the runs
//! were carried out but at least one ended otherwise (barrier crossed, diverged, infeasible, step
//! too large; the files are written), 1 on an error (nothing written), 2 on a usage error;
//! `reproduce` exits 0 when every suite ran, whatever its outcome; with `--check`, 4 when a
//! pinned result of `xtask/reproduce-expected.toml` changed; every command exits 5 when its new
//! result is installed but the old folder could not be removed (the leftover is named).

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use xtask::command::{gather, reproduce, run, sweep};
use xtask::{error_code, final_code, install_signal_cleanup, warn};

const EXIT_CODES: &str = "Exit codes: 0 every run completed; 3 the runs were carried out and their files written, but at least one ended otherwise (barrier crossed, diverged, infeasible, step too large); 1 an error (nothing written; or stdout failed after the files were written, said on stderr; a closed stdout keeps the code); 2 a usage error; 5 the new result is installed but the old folder could not be removed (named on stderr). `reproduce` exits 0 when every suite ran, whatever its outcome; with --check, 4 when a pinned result of xtask/reproduce-expected.toml changed (the files are written). An output folder keeps every entry xtask did not write (see docs/SCENARIOS.md).";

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
    Run(run::RunArgs),
    /// Sweep a scenario (--vary KEY=START:STOP:COUNT, --monte-carlo N --seed S, --emit DIR).
    #[command(after_help = EXIT_CODES)]
    Sweep(sweep::Args),
    /// Gather the finished runs of a `sweep --emit DIR` folder into sweep.csv, summary.json,
    /// SUMMARY.md and figures, naming the runs missing or not completed.
    #[command(after_help = EXIT_CODES)]
    Gather(gather::Args),
}

fn main() -> ExitCode {
    if let Err(e) = install_signal_cleanup() {
        warn(&format!("Error: {e:#}"));
        return ExitCode::from(1);
    }
    // rayon starts as many threads as RAYON_NUM_THREADS asks: bounded (exit 2 beyond).
    if let Err(m) = experiment::limits::init_thread_pool() {
        eprintln!("Error: {m}");
        return ExitCode::from(2);
    }
    xtask::figures::install();
    let result = match Cli::parse().command {
        Command::Reproduce(args) => reproduce::reproduce(&args),
        Command::Run(args) => run::run_command(&args),
        Command::Sweep(args) => sweep::sweep_command(&args),
        Command::Gather(args) => gather::gather_command(&args),
    };
    let code = match result {
        Ok(f) => f.code(),
        Err(e) => {
            warn(&format!("Error: {e:#}"));
            error_code(&e)
        }
    };
    ExitCode::from(final_code(code))
}
