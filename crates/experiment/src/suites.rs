//! The reproduction suites of SPEC §7: their names, the configurations tried besides
//! `pp-converged`, and which code runs each (a scenario file through
//! [`crate::scenario::run_scenario`], a baseline built in code through
//! [`crate::reproduce::run_baseline`], the known-answer and robustness suites). The harness
//! they share lives below, in [`crate::reproduce`].

use anyhow::{Context, Result};
use serde_json::json;

use crate::progress::ProgressBar;
use crate::reproduce::{run_baseline, Args, SuiteOutput};

/// Names of the suites, in report order (part of the contract of SPEC §7).
pub const SUITES: [&str; 13] = [
    "otcp-paper",
    "pp-paper",
    "otcp",
    "pp",
    "pp-robust",
    "pp-converged",
    "baseline-feedforward",
    "baseline-lqr",
    "baseline-lqr-pp",
    "baseline-ctpd",
    "baseline-ppc",
    "known-lqr",
    "robustness",
];

/// The learning configurations tried for `pp-converged` besides its own (issue 11), run with
/// it and listed in REPORT.md's table of tried configurations, failures included: `(label,
/// embedded scenario, --set overrides)`. Each writes `DIR/pp-converged-tried/<label>/`.
pub const TRIED: [(&str, &str, &[&str]); 7] = [
    ("pp, quadratic_e basis", "pp", &["basis.kind=quadratic_e"]),
    ("pp, extended basis", "pp", &["basis.kind=extended"]),
    (
        "pp, LQR-PP start (t_d = 0)",
        "pp",
        &["controller.initial_weights={ lqr_pp = { design_time = 0.0 } }"],
    ),
    (
        "pp-converged, transient buffer (from t = 0, every 0.1 s), k_e = 10, leakage 0.1",
        "pp-converged",
        &[
            "controller.buffer.record_start=0",
            "controller.buffer.recorder={ schedule = { period = 0.1 } }",
            "controller.law.k_e=10",
            "controller.law.leakage=0.1",
        ],
    ),
    (
        "pp-converged, tight fit at small e: W0 = LQR-PP (t_d = 0), every 0.1 s, k_e = 1e4, leakage 0.2",
        "pp-converged",
        &[
            "controller.initial_weights={ lqr_pp = { design_time = 0.0 } }",
            "controller.buffer.recorder={ schedule = { period = 0.1 } }",
            "controller.law.k_e=10000",
            "controller.law.leakage=0.2",
        ],
    ),
    (
        "pp-converged without leakage",
        "pp-converged",
        &["controller.law.leakage=0"],
    ),
    (
        "pp-converged, extended basis",
        "pp-converged",
        &["basis.kind=extended"],
    ),
];

/// Prefix of the names of [`TRIED`] runs among the suite outputs.
pub const TRIED_PREFIX: &str = "tried:";

/// The folder name of a tried configuration's label (`pp, quadratic_e basis` ->
/// `pp-quadratic_e-basis`).
fn tried_folder(label: &str) -> String {
    label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect::<String>()
        .split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}

/// Runs the [`TRIED`] configurations (figures off, the command line's overrides applied) into
/// `DIR/pp-converged-tried/`.
pub fn run_tried(args: &Args, pb: &ProgressBar) -> Result<Vec<SuiteOutput>> {
    let mut out = Vec::with_capacity(TRIED.len());
    for (label, base, sets) in TRIED {
        let text = crate::scenario::builtin(base).with_context(|| {
            format!("tried configuration `{label}`: no embedded scenario `{base}`")
        })?;
        let mut all: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
        all.push(format!("name=\"{}\"", tried_folder(label)));
        all.push("output.figures=false".into());
        let source = format!("scenarios/{base}.toml");
        let (_, scenario) = crate::scenario::load_with_sets(text, &source, &all)?;
        let scenario =
            crate::scenario::Scenario::new(with_overrides(scenario.file().clone(), args), &source)?;
        pb.set_message(format!("tried: {label}"));
        let mut o = crate::scenario::run_scenario(
            &scenario,
            &args.out.join("pp-converged-tried"),
            &ProgressBar::hidden(),
        )?;
        o.name = format!("{TRIED_PREFIX}{label}");
        o.trace = Vec::new();
        out.push(o);
    }
    Ok(out)
}

/// Runs one manipulator suite that is a scenario file (`scenarios/<name>.toml`, embedded: the
/// learning suites and `baseline-ppc`, whose critic settings the overrides leave unused), with
/// the command line's overrides, through the scenario harness, the path of every `cargo xtask
/// run`.
pub fn run_manipulator_suite(name: &str, args: &Args, pb: &ProgressBar) -> Result<SuiteOutput> {
    let source = format!("scenarios/{name}.toml");
    let text = crate::scenario::builtin(name)
        .with_context(|| format!("suite {name}: no embedded scenario file"))?;
    let file = crate::scenario::parse_str(text, &source)?;
    let scenario = crate::scenario::Scenario::new(with_overrides(file, args), &source)?;
    crate::scenario::run_scenario(&scenario, &args.out, pb)
}

/// The command line's overrides (`--recorder`, `--swap-search`, `--dt`) applied to a suite's
/// file, each with its reason.
fn with_overrides(
    mut file: crate::scenario::ScenarioFile,
    args: &Args,
) -> crate::scenario::ScenarioFile {
    let mut because = |key: &str, why: &str| {
        file.deviations.insert(key.into(), why.into());
    };
    if args.recorder.is_some() {
        because("controller.buffer.recorder", "recorder overridden on the command line (--recorder); `schedule` is deterministic across machines and libraries, `svmax_rank` is the rank-aware variant of [R6]");
    }
    if args.swap_search.is_some() {
        because("controller.buffer.search", "swap search overridden on the command line (--swap-search): a different computation of the same SV-max rule");
    }
    if args.dt.is_some() {
        because(
            "run.dt",
            "integration step changed on the command line (--dt)",
        );
    }
    if let Some(r) = args.recorder {
        file.controller.buffer.recorder = r.kind();
    }
    if let Some(s) = args.swap_search {
        file.controller.buffer.search = s.search();
    }
    if let Some(dt) = args.dt {
        file.run.dt = dt;
    }
    file
}

/// The suites `args.suites` names, in report order (all when empty).
///
/// # Errors
/// A [`crate::UsageError`] for an unknown suite.
pub fn selected(args: &Args) -> Result<Vec<&'static str>> {
    if args.suites.is_empty() {
        return Ok(SUITES.to_vec());
    }
    let mut out = Vec::new();
    for s in &args.suites {
        match SUITES.iter().find(|k| **k == s.as_str()) {
            Some(k) if !out.contains(k) => out.push(*k),
            Some(_) => {}
            None => {
                return Err(crate::usage(format!(
                    "unknown suite `{s}`; known suites: {}",
                    SUITES.join(", ")
                )))
            }
        }
    }
    Ok(out)
}

/// Runs one suite (every suite but `pp-converged`, whose tried configurations come with it).
pub fn run_one(name: &'static str, args: &Args, pb: &ProgressBar) -> Result<SuiteOutput> {
    if name == "known-lqr" {
        crate::known::run(&args.out, pb)
    } else if name == "robustness" {
        // SPEC §11: every controller on the same seeded plant draws per error level.
        pb.set_message(format!("{} draws per level", args.robustness_draws));
        let md = crate::robustness::run(
            &args.out.join(name),
            usize::try_from(args.robustness_draws)?,
            args.robustness_seed,
            &args.robustness_controllers,
            pb,
        )?;
        Ok(SuiteOutput {
            name: name.to_string(),
            metrics: json!({"suite": name}),
            trace: Vec::new(),
            extra_markdown: Some(md),
        })
    } else if name.starts_with("baseline-") && !matches!(name, "baseline-ppc" | "baseline-lqr-pp") {
        run_baseline(name, args, pb)
    } else {
        run_manipulator_suite(name, args, pb)
    }
}
