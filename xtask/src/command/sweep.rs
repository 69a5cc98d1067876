//! `cargo xtask sweep`: a scenario varied over a grid and/or Monte Carlo draws
//! ([`experiment::sweep`]), with progress bars, `SUMMARY.md` on stdout and its exit code.

use std::path::PathBuf;

use anyhow::Result;
use experiment::sweep::{markdown, sweep};

use super::Bar;

/// Options of `cargo xtask sweep`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The scenario file, or the name of an embedded one (a bare embedded name always means
    /// the embedded file; `./pp` names a file `pp`).
    pub scenario: String,
    /// `KEY=START:STOP:COUNT` (COUNT values, ends included) or `KEY=V1,V2,…` (repeatable; the
    /// runs are the grid of all of them). KEY is a dotted path into the scenario
    /// (`controller.law.k_c`, `controller.cost.alpha.1`).
    #[arg(long = "vary", value_name = "KEY=SPEC")]
    pub vary: Vec<String>,
    /// Monte Carlo draws per grid point (spreads from the file's `[monte_carlo]` table).
    #[arg(long = "monte-carlo", value_name = "N")]
    pub monte_carlo: Option<usize>,
    /// Seed of the Monte Carlo draws (run i uses its own stream derived from S and i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Override the simulated horizon of every run (s).
    #[arg(long)]
    pub horizon: Option<f64>,
    /// Fixed overrides applied before the sweep (`--set KEY=VALUE`, repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Output directory (default `target/sweep/<name>`; not with `--emit`, which runs nothing).
    #[arg(long, conflicts_with = "emit")]
    pub out: Option<PathBuf>,
    /// Write one scenario file per run into this directory (and `runs.csv`) instead of
    /// running them, for a batch engine (Slurm job arrays, GNU parallel). A new --emit into
    /// the same folder replaces only what the earlier one wrote: `results/` and any other
    /// entry of yours stay.
    #[arg(long)]
    pub emit: Option<PathBuf>,
}

impl Args {
    /// The library's options of this sweep.
    #[must_use]
    pub fn options(&self) -> experiment::sweep::Args {
        experiment::sweep::Args {
            scenario: self.scenario.clone(),
            vary: self.vary.clone(),
            monte_carlo: self.monte_carlo,
            seed: self.seed,
            horizon: self.horizon,
            set: self.set.clone(),
            out: self.out.clone(),
            emit: self.emit.clone(),
        }
    }
}

/// Entry point of `cargo xtask sweep`.
///
/// # Errors
/// As [`experiment::sweep::sweep`].
pub fn sweep_command(args: &Args) -> Result<crate::Finished> {
    let checking = Bar::on_length("checking runs [{bar:30}] {pos}/{len} ({elapsed})").handle();
    let running =
        Bar::on_length("{prefix:>12} [{bar:30}] {pos}/{len} runs ({elapsed}, eta {eta})").handle();
    let (text, file) = experiment::scenario::scenario_text(&args.scenario)?;
    let (s, out) = if experiment::plant::has_plant_kind(&text) {
        experiment::plant::sweep(&args.options(), &text, &file, &running)?
    } else {
        sweep(&args.options(), &checking, &running)?
    };
    if let Some(target) = &args.emit {
        crate::say_line(&format!(
            "wrote {} scenario files and runs.csv to {}",
            s.runs,
            target.display()
        ));
    } else {
        crate::say(&markdown(&s, &format!("Sweep of `{}`", s.scenario)));
        crate::say_line(&format!(
            "\nwrote {} (sweep.csv, summary.json, SUMMARY.md, figures)",
            out.display()
        ));
    }
    Ok(crate::Finished::of(s.statuses.iter().map(|(k, _)| *k)))
}
