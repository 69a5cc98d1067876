//! Plant scenarios (SPEC §16, [`crate::plant`]) in memory: read with `--set` overrides, and
//! swept without writing anything, by the functions `cargo xtask run` and `cargo xtask sweep`
//! use before they write their folders (for callers that want values: the Python package).
//! [`crate::memory`] is the same for the arm's own schema.

use anyhow::Result;
use rayon::prelude::*;

use crate::plant::{PlannedPlantRun, PlantScenario};
use crate::progress::ProgressBar;
use crate::runs::{RunResult, Vary};
use crate::sweep::Args;

/// The text and label of a scenario argument: TOML text (a line break or an `=`, labelled
/// `<text>`), else an embedded name or a path, as [`crate::memory::load`] reads it.
///
/// # Errors
/// [`crate::scenario::ScenarioError`] when the name or file cannot be read.
pub fn text_of(scenario: &str) -> Result<(String, String)> {
    Ok(if scenario.contains(['\n', '=']) {
        (scenario.to_string(), "<text>".to_string())
    } else {
        crate::scenario::scenario_text(scenario)?
    })
}

/// The checked plant scenario of `text` with `sets` applied, or `None` when the text is not
/// a plant scenario (its `[plant]` and `[model]` name no `kind`: the arm's schema).
///
/// # Errors
/// [`crate::scenario::ScenarioError`] (in the chain) for a bad scenario or override.
pub fn load(text: &str, file: &str, sets: &[String]) -> Result<Option<PlantScenario>> {
    if !crate::plant::has_plant_kind(text) {
        return Ok(None);
    }
    let text = crate::scenario::apply_sets(text, file, sets)?;
    Ok(Some(PlantScenario::load_str(&text, file)?))
}

/// Every run of a sweep of the plant scenario `text` (`args.vary`, `args.monte_carlo`,
/// `args.seed`, `args.set`, `args.horizon`; `args.scenario`, `out` and `emit` are not read),
/// each checked, as `cargo xtask sweep` plans them.
///
/// # Errors
/// A malformed `--vary`, an invalid scenario or run (by index).
pub fn plan(args: &Args, text: &str, file: &str) -> Result<Vec<PlannedPlantRun>> {
    let varies: Vec<Vary> = args
        .vary
        .iter()
        .map(|v| crate::sweep::parse_vary(v))
        .collect::<Result<_>>()?;
    crate::sweep::check_distinct(&varies).map_err(crate::usage)?;
    let mut sets = args.set.clone();
    if let Some(h) = args.horizon {
        sets.push(format!("run.horizon={h:?}"));
    }
    let text = crate::scenario::apply_sets(text, file, &sets)?;
    crate::plant::plan(&text, file, &varies, args.monte_carlo, args.seed)
}

/// Runs planned plant runs on rayon's pool, `pb` counting finished runs; the rows of
/// `sweep.csv` in run order ([`crate::sweep::csv`] writes them).
///
/// # Errors
/// The first hard error of a run (numerical events are outcomes in the rows).
pub fn run_all(runs: &[PlannedPlantRun], pb: &ProgressBar) -> Result<Vec<RunResult>> {
    pb.set_length(runs.len() as u64);
    let results: Vec<Result<RunResult>> = runs
        .par_iter()
        .map(|r| {
            let res = crate::plant::run_one(r);
            pb.inc(1);
            res
        })
        .collect();
    results.into_iter().collect()
}
