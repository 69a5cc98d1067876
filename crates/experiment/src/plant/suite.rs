//! The `plants` suite of `cargo xtask reproduce`: the shipped plant scenarios
//! ([`super::BUILTIN_PLANT_SCENARIOS`]) run as `cargo xtask run` runs them, each into
//! `DIR/plants/<name>/`, and one REPORT.md section with a row per scenario: its status,
//! whether it kept its funnel, its cost on its own funnel, and what learning changed (the
//! fixed policy at the initial weights against the fixed policy at the final ones), and the
//! yardstick of SPEC §15: each scenario's `J*` ([`super::optimum`]), written into its
//! `metrics.json` with `optimality_gap` and `learning_gain`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use rayon::prelude::*;

use super::optimum::PlantRefinement;
use super::{run_plant_scenario, PlantScenario, BUILTIN_PLANT_SCENARIOS};
use crate::progress::ProgressBar;
use crate::record::{Optimal, RunRecord};
use crate::runs::{SuiteOutput, SuiteRecord};

/// The suite's name.
pub const SUITE: &str = crate::Suite::Plants.as_str();

/// A number as the file holds it: a non-finite one is written as `null`.
fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

fn cell(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite())
        .map_or_else(|| "n/a".to_string(), |x| format!("{x:.4}"))
}

/// Whether a run (or a policy check) kept its funnel: completed, no sample at a ratio ≥ 1.
fn kept(status: sim::Status, first_violation_time_s: Option<f64>) -> bool {
    status.is_completed() && first_violation_time_s.is_none()
}

fn yes_no(v: Option<bool>) -> &'static str {
    match v {
        Some(true) => "yes",
        Some(false) => "**no**",
        None => "n/a",
    }
}

/// One row of the section (`m`: the record of the run of `name`).
fn row(name: &str, m: &RunRecord) -> String {
    let size = m
        .config
        .as_ref()
        .and_then(|c| c.pointer("/plant/kind"))
        .and_then(serde_json::Value::as_str)
        .unwrap_or("?");
    let ratio = Some(
        m.metrics
            .max_funnel_ratio
            .iter()
            .copied()
            .filter(|r| r.is_finite())
            .fold(0.0, f64::max),
    );
    let cost = finite(m.metrics.comparison_cost_integral);
    let j_star = finite(m.optimal_cost.flatten());
    let gain = finite(m.learning_gain.flatten());
    let j_star_cell = match (j_star, m.optimal.as_ref()) {
        (Some(j), Some(o)) => {
            let plant = match o {
                Some(Optimal::Plant(p)) => Some(p),
                _ => None,
            };
            let mut c = format!("{j:.4}");
            if !plant.is_some_and(|p| p.refined) {
                c.push_str(" (not refined)");
            }
            if !plant.is_some_and(|p| p.replay_holds) {
                c.push_str(" (replay differs)");
            }
            c
        }
        _ => "n/a".into(),
    };
    let initial = finite(
        m.initial_policy_check
            .as_ref()
            .and_then(|c| c.comparison_cost_integral),
    );
    let last = finite(
        m.final_policy_check
            .as_ref()
            .and_then(|c| c.comparison_cost_integral),
    );
    let pays = match (initial, last) {
        (Some(a), Some(b)) => {
            if b < a {
                format!("yes ({:+.1} %)", 100.0 * (b - a) / a)
            } else {
                format!("**no** ({:+.1} %)", 100.0 * (b - a) / a)
            }
        }
        _ => "n/a".into(),
    };
    format!(
        "| `{name}` | {size} | {} | {} | {} | {}{} | {} | {} | {} | {} | {j_star_cell} | {} | {} |",
        m.metrics.status,
        yes_no(Some(kept(
            m.metrics.status,
            m.metrics.first_violation_time_s
        ))),
        cell(ratio),
        cell(cost),
        if m.cost_comparable || cost.is_none() {
            ""
        } else {
            " (not comparable: stopped early)"
        },
        cell(initial),
        cell(last),
        yes_no(
            m.final_policy_check
                .as_ref()
                .map(|c| kept(c.status, c.first_violation_time_s))
        ),
        pays,
        gain.map_or_else(|| "n/a".to_string(), |g| format!("{g:.3}")),
        cell(Some(m.wall_time_s)),
    )
}

/// Runs every shipped plant scenario (on rayon's pool) into `out/plants/<name>/` and returns
/// the suite's output: one record per scenario ([`SuiteRecord::Plants`]) and the REPORT.md
/// section. `horizon` overrides the scenarios' horizons (s).
///
/// # Errors
/// A shipped scenario that does not load (a bug), simulation and I/O errors.
pub fn run(out: &Path, horizon: Option<f64>, pb: &ProgressBar) -> Result<SuiteOutput> {
    let dir = out.join(SUITE);
    pb.set_length(BUILTIN_PLANT_SCENARIOS.len() as u64);
    let outputs: Vec<Result<(String, RunRecord)>> = BUILTIN_PLANT_SCENARIOS
        .par_iter()
        .map(|(name, text)| {
            let sets: Vec<String> = horizon
                .map(|h| format!("run.horizon={h:?}"))
                .into_iter()
                .collect();
            let text = crate::scenario::apply_sets(text, name, &sets)?;
            let s = PlantScenario::load_str(&text, name)
                .with_context(|| format!("the shipped plant scenario `{name}`"))?;
            let o = run_plant_scenario(&s, &dir, &ProgressBar::hidden())?;
            let SuiteRecord::Run(mut record) = o.record else {
                anyhow::bail!("`{name}`: a plant scenario's run has one record");
            };
            let optimum = super::optimum::optimum(&s, &PlantRefinement::for_step(s.file.run.dt))
                .with_context(|| format!("the optimum of `{name}`"))?;
            super::optimum::annotate(&mut record, Some(&optimum));
            let path = dir.join(name).join("metrics.json");
            record
                .write(&path)
                .with_context(|| format!("rewriting {}", path.display()))?;
            pb.inc(1);
            Ok(((*name).to_string(), *record))
        })
        .collect();
    pb.finish();
    let outputs: Vec<(String, RunRecord)> = outputs.into_iter().collect::<Result<_>>()?;
    let mut md = String::from("\n## Plants other than the paper's arm (SPEC §16)\n\n");
    md.push_str(
        "The shipped plant scenarios, each run as `cargo xtask run NAME` runs it (files in `plants/NAME/`), each judged by its own cost on its own funnel (`comparison_cost_integral`, J_learned). *W(0) / final policy*: the critic's policy at its initial / final weights, fixed, on the same plant and horizon (the learning checks of SPEC §12; W(0)'s cost is J0): learning pays when the final policy's cost is below the initial one's. *J\\**: the open-loop optimum of the same cost over the same horizon on the model from the same x0 (iLQR, `experiment::plant::optimum`, replayed on the simulator); *gain* = (J0 − J_learned) / (J0 − J\\*) (SPEC §15).\n\n",
    );
    md.push_str("| scenario | kind | status | funnel kept | max funnel ratio | cost ∫ Θ dt | W(0) policy cost | final policy cost | final policy keeps funnel | learning pays | J\\* | gain | wall [s] |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for (name, m) in &outputs {
        let _ = writeln!(md, "{}", row(name, m));
    }
    Ok(SuiteOutput {
        name: SUITE.to_string(),
        record: SuiteRecord::Plants(outputs),
        trace: Vec::new(),
        extra_markdown: Some(md),
    })
}
