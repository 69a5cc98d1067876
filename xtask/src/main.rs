//! `cargo xtask`: workspace automation.
//!
//! - `cargo xtask reproduce [--out DIR] [--suite NAME]… [--dt DT] [--recorder svmax|svmax-rank|schedule]`
//!   runs the reproduction suites of SPEC §7 and writes figures, metrics and `REPORT.md`.
//! - `cargo xtask run SCENARIO.toml [--out DIR] [--set KEY=VALUE]…` runs one scenario file
//!   (docs/SCENARIOS.md) and writes the same files as a suite.
//! - `cargo xtask sweep SCENARIO.toml [--vary KEY=START:STOP:COUNT]… [--monte-carlo N --seed S]
//!   [--horizon H] [--emit DIR]` varies one: `sweep.csv`, figures, `SUMMARY.md`.

mod deviations;
mod figures;
mod identification;
mod known;
mod plot;
mod report;
mod reproduce;
mod robustness;
mod scenario;
mod sweep;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "cargo xtask", about = "prescribed workspace tasks")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the reproduction suites (SPEC §7): figures, metrics.json, trace.csv, REPORT.md.
    Reproduce(reproduce::Args),
    /// Run one scenario file (docs/SCENARIOS.md): metrics.json, trace.csv, figures.
    Run(scenario::RunArgs),
    /// Sweep a scenario (--vary KEY=START:STOP:COUNT, --monte-carlo N --seed S, --emit DIR).
    Sweep(sweep::Args),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Reproduce(args) => reproduce::reproduce(&args),
        Command::Run(args) => scenario::run_command(&args),
        Command::Sweep(args) => sweep::sweep_command(&args),
    }
}
