//! `cargo xtask gather DIR`: the runs of a `sweep --emit DIR` folder read back
//! ([`experiment::gather`]), `SUMMARY.md` on stdout, the missing and failed runs on stderr.

use std::path::PathBuf;

use anyhow::Result;
use experiment::gather::gather;
use experiment::sweep;

/// Options of `cargo xtask gather`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// The folder written by `cargo xtask sweep … --emit DIR` (its `runs.csv` and scenario
    /// files).
    pub dir: PathBuf,
    /// Where the runs wrote their folders (`xtask run FILE --out RESULTS`; default
    /// `DIR/results`).
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Output folder of sweep.csv, summary.json, SUMMARY.md and the figures (default
    /// `DIR/sweep`); neither DIR, nor the results folder, nor a folder inside the results or
    /// holding DIR.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

impl Args {
    /// The library's options of this gather.
    #[must_use]
    pub fn options(&self) -> experiment::gather::Args {
        experiment::gather::Args {
            dir: self.dir.clone(),
            results: self.results.clone(),
            out: self.out.clone(),
        }
    }
}

/// Entry point of `cargo xtask gather`: exit 0 when every listed run finished and completed,
/// 3 when a run is missing or ended otherwise (the files are written for those that finished).
///
/// # Errors
/// As [`experiment::gather::gather`].
pub fn gather_command(args: &Args) -> Result<crate::Finished> {
    let g = gather(&args.options())?;
    crate::say(&sweep::markdown(
        &g.summary,
        &format!("Sweep of `{}`", g.summary.scenario),
    ));
    for (run, name) in &g.missing {
        crate::warn(&format!("missing: run {run} `{name}` (no metrics.json)"));
    }
    for (run, name, status) in &g.failed {
        crate::warn(&format!("not completed: run {run} `{name}`: {status}"));
    }
    crate::say_line(&format!(
        "\ngathered {} of {} runs into {} (sweep.csv, summary.json, SUMMARY.md, figures)",
        g.results.len(),
        g.results.len() + g.missing.len(),
        g.out.display()
    ));
    Ok(if g.missing.is_empty() {
        crate::Finished::of(g.results.iter().map(|r| r.status))
    } else {
        crate::Finished::NotAllCompleted
    })
}
