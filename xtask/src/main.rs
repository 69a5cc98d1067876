//! `cargo xtask`: workspace automation.
//!
//! - `cargo xtask reproduce [--out DIR] [--suite NAME]… [--dt DT] [--recorder svmax|svmax-rank|schedule]`
//!   runs the reproduction suites of SPEC §7 and writes figures, metrics and `REPORT.md`.

mod deviations;
mod figures;
mod known;
mod plot;
mod report;
mod reproduce;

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
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Reproduce(args) => reproduce::reproduce(&args),
    }
}
