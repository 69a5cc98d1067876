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

#[cfg(test)]
mod tests {
    use super::*;

    fn args(vary: &[&str], monte_carlo: Option<usize>) -> Args {
        Args {
            scenario: String::new(),
            vary: vary.iter().map(|s| (*s).to_string()).collect(),
            monte_carlo,
            seed: 7,
            horizon: Some(0.2),
            set: Vec::new(),
            out: None,
            emit: None,
        }
    }

    /// An arm file is not a plant scenario; a plant scenario is read with its overrides.
    #[test]
    fn load_tells_plant_scenarios_from_the_arm_schema() {
        let (text, file) = text_of("pp").expect("embedded");
        assert!(load(&text, &file, &[]).expect("reads").is_none());
        let (text, file) = text_of("pendulum").expect("embedded");
        let s = load(&text, &file, &["run.horizon=2.0".into()])
            .expect("valid")
            .expect("a plant scenario");
        assert!((s.file.run.horizon - 2.0).abs() < 1e-15);
        let e = load(&text, &file, &["plant.mass=-1.0".into()]).expect_err("negative mass");
        let se = e
            .chain()
            .find_map(|c| c.downcast_ref::<crate::scenario::ScenarioError>())
            .expect("a scenario error");
        assert_eq!(se.key(), Some("plant"), "{e:#}");
    }

    /// The in-memory sweep gives the rows of the plan in its order: the grid's value in each
    /// row, and a Monte Carlo's draws as the plant's parameters by name.
    #[test]
    fn a_sweep_in_memory_runs_the_plan_in_order() {
        let (text, file) = text_of("pendulum").expect("embedded");
        let runs = plan(&args(&["controller.law.leakage=1,2"], None), &text, &file).expect("plan");
        let rows = run_all(&runs, &ProgressBar::hidden()).expect("runs");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].run, 2);
        assert_eq!(
            rows[1].varied,
            [("controller.law.leakage".into(), "2".into())]
        );
        assert!(rows.iter().all(|r| r.status.is_completed()));
        let runs = plan(&args(&[], Some(2)), &text, &file).expect("plan");
        let rows = run_all(&runs, &ProgressBar::hidden()).expect("runs");
        let mass = |r: &RunResult| {
            r.drawn
                .iter()
                .find(|(k, _)| k == "plant.mass")
                .map(|(_, v)| *v)
        };
        let (a, b) = (
            mass(&rows[0]).expect("drawn"),
            mass(&rows[1]).expect("drawn"),
        );
        assert!(
            (a - b).abs() > 1e-12 && (a - 1.0).abs() <= 0.2 && (b - 1.0).abs() <= 0.2,
            "{a} {b}"
        );
    }
}
