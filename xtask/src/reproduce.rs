//! `cargo xtask reproduce`: the reproduction suites of SPEC §7, run in parallel, each written to
//! `DIR/<suite>/` (metrics.json, trace.csv, figures), then `DIR/compare/` and `DIR/REPORT.md`.
//!
//! Each suite is data plus one harness ([`run_loop`]): the learning suites are the scenario
//! files `scenarios/{otcp-paper,pp-paper,otcp,pp}.toml` (embedded; the same path as `cargo xtask
//! run`), the baselines fixed policies built here (`baseline-ppc` is a scenario file too); the report reads back exactly the JSON
//! objects that were written.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use control::{ControllerSettings, ManipulatorController, PrescribedSettings};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use nalgebra::SVector;
use rayon::prelude::*;
use serde_json::{json, Value};
use sim::{SimSettings, TraceRow};

use crate::figures::{compare_figures, suite_figures, Compared};
use crate::report;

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
pub const TRIED: [(&str, &str, &[&str]); 20] = [
    ("pp, quadratic_e basis", "pp", &["basis.kind=quadratic_e"]),
    ("pp, extended basis", "pp", &["basis.kind=extended"]),
    (
        "pp, LQR-PP start (t_d = 0)",
        "pp",
        &["controller.initial_weights={ lqr_pp = { design_time = 0.0 } }"],
    ),
    (
        "fixed schedule from t = 8 s every 0.25 s, k_e = 300 (pp-converged before the window): inert",
        "pp-converged",
        &FIXED_AFTER_8S,
    ),
    (
        "fixed schedule from t = 8 s, without leakage",
        "pp-converged",
        &[
            "controller.buffer.sliding=false",
            "controller.buffer.record_start=8",
            "controller.buffer.recorder={ schedule = { period = 0.25 } }",
            "controller.law.k_e=300",
            "controller.law.leakage=0",
        ],
    ),
    (
        "fixed schedule from t = 8 s, extended basis",
        "pp-converged",
        &[
            "controller.buffer.sliding=false",
            "controller.buffer.record_start=8",
            "controller.buffer.recorder={ schedule = { period = 0.25 } }",
            "controller.law.k_e=300",
            "basis.kind=extended",
        ],
    ),
    (
        "fixed schedule from t = 8 s, k_e = 3e4, no leakage: the small-e fit as a fixed policy",
        "pp-converged",
        &[
            "controller.buffer.sliding=false",
            "controller.buffer.record_start=8",
            "controller.buffer.recorder={ schedule = { period = 0.25 } }",
            "controller.law.k_e=30000",
            "controller.law.leakage=0",
        ],
    ),
    (
        "fixed transient buffer (from t = 0, every 0.1 s), k_e = 10, leakage 0.1",
        "pp-converged",
        &[
            "controller.buffer.sliding=false",
            "controller.buffer.record_start=0",
            "controller.law.k_e=10",
            "controller.law.leakage=0.1",
        ],
    ),
    (
        "fixed schedule from t = 8 s, tight fit at small e: W0 = LQR-PP (t_d = 0), every 0.1 s, k_e = 1e4, leakage 0.2",
        "pp-converged",
        &[
            "controller.buffer.sliding=false",
            "controller.buffer.record_start=8",
            "controller.initial_weights={ lqr_pp = { design_time = 0.0 } }",
            "controller.law.k_e=10000",
            "controller.law.leakage=0.2",
        ],
    ),
    (
        "fixed buffer from t = 2 s, over-aggressive W0 = LQR-PP (t_d = 10), k_e = 300, leakage 0.1",
        "pp-converged",
        &[
            "controller.buffer.sliding=false",
            "controller.initial_weights={ lqr_pp = { design_time = 10.0 } }",
            "controller.law.k_e=300",
            "controller.law.leakage=0.1",
        ],
    ),
    (
        "window: fixed buffer instead (no sliding)",
        "pp-converged",
        &["controller.buffer.sliding=false"],
    ),
    (
        "window from t = 0.5 s",
        "pp-converged",
        &["controller.buffer.record_start=0.5"],
    ),
    (
        "window from t = 1 s",
        "pp-converged",
        &["controller.buffer.record_start=1"],
    ),
    (
        "window from t = 3 s",
        "pp-converged",
        &["controller.buffer.record_start=3"],
    ),
    (
        "window, k_e = 1e4",
        "pp-converged",
        &["controller.law.k_e=10000"],
    ),
    (
        "window, k_e = 1e4, W0 = LQR-PP (t_d = 2)",
        "pp-converged",
        &[
            "controller.law.k_e=10000",
            "controller.initial_weights={ lqr_pp = { design_time = 2.0 } }",
        ],
    ),
    (
        "window, leakage 0.5",
        "pp-converged",
        &["controller.law.leakage=0.5"],
    ),
    (
        "window without leakage",
        "pp-converged",
        &["controller.law.leakage=0"],
    ),
    (
        "window, W0 = LQR-PP (t_d = 0)",
        "pp-converged",
        &["controller.initial_weights={ lqr_pp = { design_time = 0.0 } }"],
    ),
    (
        "window, paper basis",
        "pp-converged",
        &["basis.kind=paper"],
    ),
];

/// pp-converged's buffer and gain before the sliding window: a schedule every 0.25 s from
/// t = 8 s, never replaced, k_e = 300 (learning inert: the run 2.8e-9 above W0 as a fixed
/// policy).
const FIXED_AFTER_8S: [&str; 4] = [
    "controller.buffer.sliding=false",
    "controller.buffer.record_start=8",
    "controller.buffer.recorder={ schedule = { period = 0.25 } }",
    "controller.law.k_e=300",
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
fn run_tried(args: &Args, pb: &ProgressBar) -> Result<Vec<SuiteOutput>> {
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

/// `--recorder` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RecorderArg {
    /// Chowdhary–Johnson σ_min maximisation (the paper's).
    Svmax,
    /// Rank-aware (SPEC R6): maximise the 17th singular value.
    SvmaxRank,
    /// Deterministic schedule every 0.1 s until full.
    Schedule,
}

impl RecorderArg {
    fn kind(self) -> critic::RecorderKind {
        match self {
            RecorderArg::Svmax => critic::RecorderKind::SvMax { eps_new: 0.1 },
            RecorderArg::SvmaxRank => critic::RecorderKind::SvMaxRank {
                rank: 17,
                eps_new: 0.1,
            },
            RecorderArg::Schedule => critic::RecorderKind::Schedule { period: 0.1 },
        }
    }
}

/// Options of `cargo xtask reproduce`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "target/reproduce")]
    pub out: PathBuf,
    /// Suites to run (repeatable); all when absent.
    #[arg(long = "suite", value_name = "NAME")]
    pub suites: Vec<String>,
    /// Integration step in seconds (default 1e-3).
    #[arg(long)]
    pub dt: Option<f64>,
    /// Override the recorder of every learning suite.
    #[arg(long, value_enum)]
    pub recorder: Option<RecorderArg>,
    /// Override how the SV-max swap search computes trial singular values (`plain`: one SVD
    /// per trial, exact down to round-off of B; `gram`/`rank-one`: eigenvalues of BᵀB, fast but
    /// blind below sqrt(eps)·|B|).
    #[arg(long, value_enum)]
    pub swap_search: Option<SwapSearchArg>,
    /// Draws per error level of the `robustness` suite (SPEC §11: 100; every controller runs
    /// on the same draws, so the study is 5 controllers x 7 rows x this many closed loops).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub robustness_draws: u64,
    /// Controllers of the `robustness` suite (repeatable; default: all of `pp`, `pp-robust`,
    /// `baseline-lqr`, `baseline-ctpd`, `baseline-ppc`).
    #[arg(long = "robustness-controller", value_name = "NAME")]
    pub robustness_controllers: Vec<String>,
    /// Seed of the `robustness` suite's plant draws and noise.
    #[arg(long, default_value_t = 1)]
    pub robustness_seed: u64,
    /// After the run, compare the written results with the committed pins of
    /// `xtask/reproduce-expected.toml` (the README's headline numbers, each with its
    /// tolerance); pins of suites not run are skipped. Exit 4 when one changed.
    #[arg(long)]
    pub check: bool,
}

/// `--swap-search` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SwapSearchArg {
    /// P SVDs per offer.
    Plain,
    /// P symmetric eigenvalue problems per offer.
    Gram,
    /// One eigendecomposition and P rank-one downdates per offer (default).
    RankOne,
}

impl SwapSearchArg {
    fn search(self) -> critic::SwapSearch {
        match self {
            SwapSearchArg::Plain => critic::SwapSearch::Plain,
            SwapSearchArg::Gram => critic::SwapSearch::Gram,
            SwapSearchArg::RankOne => critic::SwapSearch::RankOne,
        }
    }
}

/// The start of the paper's experiments, `x0 = [0.4, 1.1, 0, 0]`.
pub fn paper_x0() -> SVector<f64, 4> {
    SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0)
}

/// What a finished suite hands to the report.
pub struct SuiteOutput {
    /// Suite name.
    pub name: String,
    /// The `metrics.json` object as written.
    pub metrics: Value,
    /// The trace (for comparison figures).
    pub trace: Vec<TraceRow>,
    /// Markdown section for the report (known answers).
    pub extra_markdown: Option<String>,
}

fn pp_alpha() -> Vec<f64> {
    PrescribedSettings::paper().alpha
}

fn bar(mp: &MultiProgress, name: &str, horizon: f64) -> ProgressBar {
    let pb = mp.add(ProgressBar::new((horizon * 10.0).round() as u64));
    pb.set_style(
        ProgressStyle::with_template("{prefix:>12} [{bar:30}] t = {msg} s  ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(name.to_string());
    pb
}

/// The PP cost of the `pp` suite (loose reference barrier), by which every suite is ranked.
fn ranking_cost() -> Result<sim::ComparisonCost<4>> {
    let pp = ControllerSettings::pp();
    let control::CostSettings::Prescribed(p) = &pp.cost else {
        bail!("the pp suite must have a prescribed-performance cost");
    };
    Ok(sim::ComparisonCost {
        penalty: p.penalty::<4>()?,
        r: pp.r.clone(),
    })
}

fn sim_settings(dt: Option<f64>) -> Result<SimSettings<4>> {
    let mut s = SimSettings::<4>::paper();
    if let Some(dt) = dt {
        s.dt = dt;
    }
    s.comparison_cost = Some(ranking_cost()?);
    Ok(s)
}

/// Runs one manipulator suite that is a scenario file (`scenarios/<name>.toml`, embedded: the
/// learning suites and `baseline-ppc`, whose critic settings the overrides leave unused), with
/// the command line's overrides, through the scenario harness, the path of every `cargo xtask
/// run`.
fn run_manipulator_suite(name: &str, args: &Args, pb: &ProgressBar) -> Result<SuiteOutput> {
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

/// The `config` object of `metrics.json`: the controller, the plant, reference, start and
/// integration settings, enough to rerun the suite.
fn run_config(controller: &Value, sim: &SimSettings<4>, x0: &SVector<f64, 4>) -> Value {
    json!({
        "controller": controller,
        "plant": dynamics::ManipulatorParams::default(),
        "reference": "paper: x_r(t) = [0.5 cos 2t, cos t, -sin 2t, -sin t]",
        "x0": x0.as_slice(),
        "dt": sim.dt,
        "horizon_s": sim.horizon,
        "trace_period_s": sim.trace_period,
        "divergence_limit": sim.divergence_limit,
        "ranking_cost": "the pp suite's PP cost (comparison_cost_integral)",
    })
}

/// The one harness every manipulator suite (learned or baseline) goes through: simulate, then
/// write `metrics.json`, `trace.csv` and (given the funnel's `alpha` for the `errors` bands)
/// the figures of `DIR/<name>/`.
#[allow(clippy::too_many_arguments)]
pub fn run_loop<C: control::ClosedLoop<4, 2>>(
    name: &str,
    cl: &mut C,
    x0: &SVector<f64, 4>,
    sim_settings: &SimSettings<4>,
    config: Value,
    devs: Vec<String>,
    start: Instant,
    out: &Path,
    figures: Option<&[f64]>,
    pb: &ProgressBar,
) -> Result<SuiteOutput> {
    run_loop_with(
        name,
        cl,
        x0,
        sim_settings,
        config,
        devs,
        start,
        out,
        figures,
        pb,
        |_, _, _| Ok(()),
    )
}

/// [`run_loop`], with `extra(loop, staging folder, metrics)` run after the simulation and
/// before anything is written, so that a wrapper's own files and metrics keys (an identified
/// model's) are staged and committed with the rest.
#[allow(clippy::too_many_arguments)]
pub fn run_loop_with<C: control::ClosedLoop<4, 2>>(
    name: &str,
    cl: &mut C,
    x0: &SVector<f64, 4>,
    sim_settings: &SimSettings<4>,
    config: Value,
    devs: Vec<String>,
    start: Instant,
    out: &Path,
    figures: Option<&[f64]>,
    pb: &ProgressBar,
    extra: impl FnOnce(&C, &Path, &mut Value) -> Result<()>,
) -> Result<SuiteOutput> {
    // Locked and staged before the simulation, so that a folder in use is refused at once.
    let staged = crate::output::Staged::begin(&out.join(name))?;
    let (run, mut metrics) = simulate_loop(name, cl, x0, sim_settings, config, devs, start, pb)?;

    let dir = staged.path();
    extra(cl, dir, &mut metrics)?;
    sim::write_json_atomic(dir.join("metrics.json"), &metrics)?;
    run.write_trace_csv(dir.join("trace.csv"))?;
    if let Some(alpha) = figures {
        suite_figures(dir, name, &run.trace, alpha, run.metrics.buffer.is_some())?;
    }
    staged.commit()?;
    Ok(SuiteOutput {
        name: name.to_string(),
        metrics,
        trace: run.trace,
        extra_markdown: None,
    })
}

/// Simulates a loop and assembles its `metrics.json` object (SPEC §7) without writing
/// anything: the computation of [`run_loop_with`], which the Python package calls directly.
///
/// # Errors
/// Hard errors of the simulation; serialisation errors.
#[allow(clippy::too_many_arguments)]
pub fn simulate_loop<C: control::ClosedLoop<4, 2>>(
    name: &str,
    cl: &mut C,
    x0: &SVector<f64, 4>,
    sim_settings: &SimSettings<4>,
    config: Value,
    devs: Vec<String>,
    start: Instant,
    pb: &ProgressBar,
) -> Result<(sim::Run, Value)> {
    let run = sim::simulate(cl, x0, sim_settings, &mut |t| {
        pb.set_position((t * 10.0).round() as u64);
        pb.set_message(format!("{t:6.1}"));
    })
    .with_context(|| format!("suite {name}: simulation"))?;
    let wall = start.elapsed().as_secs_f64();
    pb.finish_with_message(format!(
        "{:6.1} {}",
        run.metrics.t_end_s, run.metrics.status
    ));

    let mut metrics = serde_json::to_value(&run.metrics)?;
    let obj = metrics
        .as_object_mut()
        .context("metrics must serialise to a JSON object")?;
    obj.insert("suite".into(), json!(name));
    obj.insert("config".into(), config);
    obj.insert("deviations".into(), json!(devs));
    obj.insert("preflight".into(), serde_json::to_value(&run.preflight)?);
    obj.insert("wall_time_s".into(), json!(wall));
    // SPEC §11: `identification` is null for a run without it (`extra` of an identified run
    // fills it in).
    obj.insert("identification".into(), Value::Null);
    // SPEC §12: null for a run that does not learn (`extra` of a learning run fills them in).
    obj.insert("basis_preflight".into(), Value::Null);
    obj.insert("final_policy_check".into(), Value::Null);
    obj.insert("initial_policy_check".into(), Value::Null);
    Ok((run, metrics))
}

/// The PP cost of the `pp` suite as a `control` running cost (what baselines are judged by).
fn pp_running_cost() -> Result<control::RunningCost<4, 2>> {
    Ok(ControllerSettings::pp().validate::<4, 2>()?.cost().clone())
}

/// The baseline suites of SPEC §7 (issue 6): fixed policies judged by the `pp` suite's PP cost.
fn run_baseline(name: &str, args: &Args, pb: &ProgressBar) -> Result<SuiteOutput> {
    let sim_settings = sim_settings(args.dt)?;
    let x0 = paper_x0();
    let plant = dynamics::Manipulator::paper();
    let reference = dynamics::PaperReference;
    let common = "not a paper experiment: a fixed-policy baseline, judged by the pp suite's PP cost (loose reference barrier); a funnel violation does not end its run (recorded in first_violation_time_s; cost_integral is null past the bound)".to_string();
    let start = Instant::now();
    match name {
        "baseline-feedforward" => {
            let controller = json!({"kind": "feedforward", "u": "nu = g+(x_r)(y(x_r) - f(x_r))"});
            let config = run_config(&controller, &sim_settings, &x0);
            let mut cl = control::FeedforwardOnly::<_, _, 4, 2, 8>::new(
                plant,
                reference,
                pp_running_cost()?,
            )?;
            run_loop(
                name,
                &mut cl,
                &x0,
                &sim_settings,
                config,
                vec![common, "u = nu: what W0 = 0 means (no feedback)".into()],
                start,
                &args.out,
                Some(&pp_alpha()),
                pb,
            )
        }
        "baseline-lqr" => {
            let settings = ControllerSettings::pp();
            let controller = json!({"kind": "fixed_critic", "weights": "projected LQR W0 of SPEC §10 [R7], never updated", "settings": settings});
            let config = run_config(&controller, &sim_settings, &x0);
            let mut cl = control::FixedCritic::new(ManipulatorController::paper(&settings)?);
            run_loop(
                name,
                &mut cl,
                &x0,
                &sim_settings,
                config,
                vec![
                    common,
                    "W fixed at the projected LQR weights (SPEC §10 [R7]); no learning".into(),
                ],
                start,
                &args.out,
                Some(&pp_alpha()),
                pb,
            )
        }
        "baseline-ctpd" => {
            let controller = json!({"kind": "computed_torque_pd", "k_p": [25.0, 25.0], "k_d": [10.0, 10.0],
                "law": "tau = M(q)(qdd_r - K_d de_q - K_p e_q) + (C + F_d) qd + F_s(qd); mu = u - nu"});
            let config = run_config(&controller, &sim_settings, &x0);
            let mut cl = control::ComputedTorquePd::new(plant, reference, pp_running_cost()?)?;
            run_loop(
                name,
                &mut cl,
                &x0,
                &sim_settings,
                config,
                vec![
                    common,
                    "computed torque + PD with K_p = 25 I, K_d = 10 I (SPEC §7)".into(),
                ],
                start,
                &args.out,
                Some(&pp_alpha()),
                pb,
            )
        }
        // A scenario file (embedded), the path of `cargo xtask run`.
        "baseline-ppc" | "baseline-lqr-pp" => run_manipulator_suite(name, args, pb),
        other => bail!("unknown baseline `{other}`"),
    }
}

fn selected(args: &Args) -> Result<Vec<&'static str>> {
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

fn git_revision() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Runs one suite (every suite but `pp-converged`, whose tried configurations come with it).
fn run_one(name: &'static str, args: &Args, pb: &ProgressBar) -> Result<SuiteOutput> {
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
    } else if name.starts_with("baseline-") {
        run_baseline(name, args, pb)
    } else {
        run_manipulator_suite(name, args, pb)
    }
}

/// Entry point of `cargo xtask reproduce`.
///
/// # Errors
/// Usage errors, hard errors of a suite, I/O errors.
pub fn reproduce(args: &Args) -> Result<crate::Finished> {
    if let Some(dt) = args.dt {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(crate::usage(format!(
                "--dt must be a positive number of seconds, got {dt}"
            )));
        }
    }
    let names = selected(args)?;
    // One reproduction per DIR at a time; each suite folder and compare/ is staged whole.
    let _lock = crate::output::Lock::inside(&args.out)?;
    let compare = crate::output::Staged::begin(&args.out.join("compare"))?;
    let started = Instant::now();
    let mp = MultiProgress::new();
    let horizon = sim_settings(args.dt)?.horizon;
    let jobs: Vec<(&'static str, ProgressBar)> =
        names.iter().map(|n| (*n, bar(&mp, n, horizon))).collect();
    let results: Vec<Result<Vec<SuiteOutput>>> = jobs
        .into_par_iter()
        .map(|(name, pb)| {
            if name == "pp-converged" {
                let mut v = vec![run_manipulator_suite(name, args, &pb)?];
                v.extend(run_tried(args, &pb)?);
                Ok(v)
            } else {
                run_one(name, args, &pb).map(|o| vec![o])
            }
        })
        .collect();
    let mut outputs = Vec::new();
    let mut tried = Vec::new();
    for r in results {
        for o in r? {
            if let Some(label) = o.name.strip_prefix(TRIED_PREFIX) {
                tried.push((label.to_string(), o.metrics));
            } else {
                outputs.push(o);
            }
        }
    }

    // Comparison figures: the working pair, with the literal runs up to where they ended.
    let by_name: BTreeMap<&str, &SuiteOutput> =
        outputs.iter().map(|o| (o.name.as_str(), o)).collect();
    let compared: Vec<Compared<'_>> = ["pp", "otcp", "pp-paper", "otcp-paper"]
        .iter()
        .filter_map(|n| by_name.get(n))
        .map(|o| Compared {
            name: match o.name.as_str() {
                "pp" => "PP cost (pp)".to_string(),
                "otcp" => "quadratic cost (otcp)".to_string(),
                other => format!("{other} (literal)"),
            },
            trace: &o.trace,
        })
        .collect();
    if !compared.is_empty() {
        compare_figures(
            compare.path(),
            "",
            &compared,
            &pp_alpha(),
            "prescribed-performance cost against quadratic cost",
        )?;
    }
    // Every controller, learned and baseline, on one funnel; and the cost / energy bars.
    let all: Vec<Compared<'_>> = report::COMPARED
        .iter()
        .filter_map(|(n, _)| by_name.get(n))
        .map(|o| Compared {
            name: o.name.clone(),
            trace: &o.trace,
        })
        .collect();
    if all.len() > 1 {
        compare_figures(
            compare.path(),
            "controllers-",
            &all,
            &pp_alpha(),
            "every controller",
        )?;
        let bars = |key: &str| -> Vec<(String, Option<f64>, plotters::style::RGBColor)> {
            all.iter()
                .enumerate()
                .map(|(k, c)| {
                    let (label, v) = by_name
                        .get(c.name.as_str())
                        .map_or((c.name.clone(), None), |o| {
                            cost_bar(&c.name, &o.metrics, key)
                        });
                    (label, v, crate::plot::palette::CONTROLLERS[k % 8])
                })
                .collect()
        };
        crate::plot::write_bars(
            compare.path(),
            "cost",
            "Cost and feedback effort per controller (same PP cost, same funnel)",
            &[
                crate::plot::BarPanel {
                    title: "PP cost ∫ Θ dt of the pp suite (n/a: the run ended early or crossed a barrier, as in the report's table)"
                        .into(),
                    y_label: "∫ Θ dt [-]".into(),
                    bars: bars("comparison_cost_integral"),
                },
                crate::plot::BarPanel {
                    title: "feedback effort ∫ μᵀμ dt, μ = u − ν (the feedforward ν is the same for all; n/a: the run ended early)".into(),
                    y_label: "∫ μᵀμ dt [(N·m)²·s]".into(),
                    bars: bars("feedback_energy"),
                },
            ],
            (1300, 900),
        )?;
    }

    compare.commit()?;

    let metrics: BTreeMap<String, Value> = outputs
        .iter()
        .filter(|o| o.name != "known-lqr" && o.name != "robustness")
        .map(|o| (o.name.clone(), o.metrics.clone()))
        .collect();
    let known_md = outputs
        .iter()
        .find(|o| o.name == "known-lqr")
        .and_then(|o| o.extra_markdown.clone());
    let robustness_md = outputs
        .iter()
        .find(|o| o.name == "robustness")
        .and_then(|o| o.extra_markdown.clone());
    let header = format!(
        "Generated by `cargo xtask reproduce` at git revision `{}` on a machine with {} cores; dt = {} s; recorder override: {}; total wall time {:.1} s.",
        git_revision(),
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        args.dt.unwrap_or(sim::DEFAULT_DT),
        args.recorder.map(|r| format!("{r:?}")).unwrap_or_else(|| "none".into()),
        started.elapsed().as_secs_f64()
    );
    let mut text = report::render(&metrics, &header, known_md.as_deref(), &tried);
    if let Some(r) = robustness_md {
        text.push_str(&format!(
            "{r}\nFiles of this section: `robustness/` (`summary.json`, `runs.csv` with one row per closed loop, the figure `robustness`).\n"
        ));
    }
    sim::write_bytes_atomic(args.out.join("REPORT.md"), text.as_bytes())?;

    // Summary table on stdout.
    print!("{}", summary_table(&outputs));
    println!(
        "\nwrote {} (REPORT.md, per-suite metrics.json, trace.csv, figures)",
        args.out.display()
    );
    if args.check {
        let ran: std::collections::BTreeSet<&str> = names.iter().copied().collect();
        let controllers: Vec<&str> = crate::robustness::CONTROLLERS
            .iter()
            .copied()
            .filter(|c| {
                args.robustness_controllers.is_empty()
                    || args.robustness_controllers.iter().any(|o| o == c)
            })
            .collect();
        if !crate::check::run(&args.out, &ran, &controllers)? {
            return Ok(crate::Finished::Changed);
        }
    }
    Ok(crate::Finished::Completed)
}

/// One bar of the cost figure: the value only where the report's table can rank it (a
/// completed run; issue 14 item 17: pp-paper's 0.26 over its 0.52 s was drawn beside 100 s
/// runs), else `None` with the end time in the label.
#[must_use]
pub fn cost_bar(name: &str, m: &Value, key: &str) -> (String, Option<f64>) {
    let status = m.get("status").and_then(Value::as_str).unwrap_or("unknown");
    if status == "completed" {
        (name.to_string(), m.get(key).and_then(Value::as_f64))
    } else {
        let t = m
            .get("t_end_s")
            .and_then(Value::as_f64)
            .map_or_else(|| "?".into(), report::sig);
        (format!("{name} (ended at {t} s)"), None)
    }
}

/// The summary table printed at the end of `reproduce`: one row per suite, every column as
/// wide as its widest cell (issue 14 item 19: long suite names pushed their rows out of line).
#[must_use]
pub fn summary_table(outputs: &[SuiteOutput]) -> String {
    let dash = || "-".to_string();
    let mut rows: Vec<[String; 8]> = vec![[
        "suite".into(),
        "status".into(),
        "t_end".into(),
        "converge[s]".into(),
        "max funnel ratio e1..e4".into(),
        "rms e".into(),
        "rank".into(),
        "wall[s]".into(),
    ]];
    for o in outputs {
        let m = &o.metrics;
        let f = |k: &str| m.get(k).and_then(Value::as_f64);
        let ratios = m
            .get("max_funnel_ratio")
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(Value::as_f64)
                    .map(report::sig)
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .filter(|r| !r.is_empty())
            .unwrap_or_else(dash);
        let rank = m
            .get("buffer")
            .and_then(|b| b.get("rank_bbt"))
            .and_then(Value::as_u64)
            .map_or_else(dash, |r| r.to_string());
        rows.push([
            o.name.clone(),
            m.get("status")
                .and_then(Value::as_str)
                .unwrap_or("-")
                .into(),
            f("t_end_s").map_or_else(dash, report::sig),
            f("convergence_time_s").map_or_else(dash, report::sig),
            ratios,
            f("rms_error_last_20s").map_or_else(dash, report::sig),
            rank,
            f("wall_time_s").map_or_else(dash, |w| format!("{w:.2}")),
        ]);
    }
    let width = |c: usize| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0);
    let widths: Vec<usize> = (0..8).map(width).collect();
    let mut out = String::new();
    for r in &rows {
        let cells: Vec<String> = r
            .iter()
            .zip(&widths)
            .enumerate()
            .map(|(c, (v, &w))| {
                if c < 2 {
                    format!("{v:<w$}")
                } else {
                    format!("{v:>w$}")
                }
            })
            .collect();
        out.push_str(cells.join(" ").trim_end());
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod summary_tests {
    use super::*;

    #[test]
    fn only_completed_runs_get_a_cost_bar() {
        let done =
            json!({"status": "completed", "t_end_s": 100.0, "comparison_cost_integral": 1.2});
        let early =
            json!({"status": "barrier_crossed", "t_end_s": 0.52, "comparison_cost_integral": 0.26});
        assert_eq!(
            cost_bar("pp", &done, "comparison_cost_integral"),
            ("pp".to_string(), Some(1.2))
        );
        assert_eq!(
            cost_bar("pp-paper", &early, "comparison_cost_integral"),
            ("pp-paper (ended at 0.5200 s)".to_string(), None)
        );
    }

    /// Issue 14 item 19: every row's columns start at the same place, whatever the names.
    #[test]
    fn the_summary_table_aligns_long_suite_names() {
        let out = |name: &str, status: &str| SuiteOutput {
            name: name.into(),
            metrics: json!({"status": status, "t_end_s": 100.0, "max_funnel_ratio": [0.5, 0.25, 0.125, 1.5e-5], "wall_time_s": 1.0}),
            trace: Vec::new(),
            extra_markdown: None,
        };
        let t = summary_table(&[
            out("pp", "completed"),
            out("baseline-feedforward-with-a-long-name", "barrier_crossed"),
        ]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 3);
        let col = |l: &str, word: &str| l.find(word).expect(word);
        let status = col(lines[0], "status");
        assert_eq!(col(lines[1], "completed"), status, "{t}");
        assert_eq!(col(lines[2], "barrier_crossed"), status, "{t}");
        let wall_end = lines[0].len();
        assert!(lines.iter().all(|l| l.len() == wall_end), "{t}");
    }
}
