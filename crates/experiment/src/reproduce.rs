//! The reproduction suites of SPEC §7 and the one harness every manipulator suite runs through
//! ([`simulate_loop`] computes the `metrics.json` object of a loop, [`run_loop`] writes it with
//! `trace.csv` and the figures into `DIR/<suite>/`; [`run_scenario`] runs a scenario file through
//! it). The learning suites and `baseline-ppc` are the embedded scenario files (the same path as
//! `cargo xtask run`), the other baselines fixed policies built here; `cargo xtask reproduce`
//! writes `DIR/compare/` and `DIR/REPORT.md` from what the suites return.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use control::{ControllerSettings, ManipulatorController, PrescribedSettings};
use dynamics::Manipulator;
use nalgebra::SVector;
use serde_json::{json, Value};
use sim::SimSettings;

use crate::progress::ProgressBar;
use crate::record::RunRecord;
pub use crate::runs::{SuiteOutput, SuiteRecord};
use crate::scenario::{add_learning_checks, basis_preflight_reported, Scenario, ScenarioLoop};
use crate::suite::Suite;

/// Names of the suites, in report order (part of the contract of SPEC §7).
pub const SUITES: [&str; 18] = Suite::NAMES;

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
        let scenario = checked(scenario.file().clone(), args, &source)?;
        pb.set_message(format!("tried: {label}"));
        let mut o = run_scenario(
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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecorderArg {
    /// Chowdhary–Johnson σ_min maximisation (the paper's).
    Svmax,
    /// Rank-aware (SPEC R6): maximise the 17th singular value.
    SvmaxRank,
    /// Deterministic schedule every 0.1 s until full.
    Schedule,
}

impl RecorderArg {
    /// The recorder this value names.
    #[must_use]
    pub fn kind(self) -> critic::RecorderKind {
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
#[derive(Debug, Clone)]
pub struct Args {
    /// Output directory.
    pub out: PathBuf,
    /// Suites to run (repeatable); all when absent.
    pub suites: Vec<String>,
    /// Integration step in seconds (default 1e-3).
    pub dt: Option<f64>,
    /// Override the recorder of every learning suite.
    pub recorder: Option<RecorderArg>,
    /// Override how the SV-max swap search computes trial singular values (`plain`: one SVD
    /// per trial, exact down to round-off of B; `gram`/`rank-one`: eigenvalues of BᵀB, fast but
    /// blind below sqrt(eps)·|B|).
    pub swap_search: Option<SwapSearchArg>,
    /// Draws per error level of the `robustness` suite (SPEC §11: 100; every controller runs
    /// on the same draws, so the study is 5 controllers x 7 rows x this many closed loops).
    pub robustness_draws: u64,
    /// Controllers of the `robustness` suite (repeatable; default: all of `pp`, `pp-robust`,
    /// `baseline-lqr`, `baseline-ctpd`, `baseline-ppc`).
    pub robustness_controllers: Vec<String>,
    /// Seed of the `robustness` suite's plant draws and noise.
    pub robustness_seed: u64,
    /// Rows of the `robustness` suite (levels of [`crate::robustness::LEVELS`] and `noise`,
    /// [`crate::robustness::Rows::parse`]); every row when empty.
    pub robustness_levels: Vec<String>,
    /// After the run, compare the written results with the committed pins of
    /// `xtask/reproduce-expected.toml` (the README's headline numbers, each with its
    /// tolerance); pins of suites not run are skipped. Exit 4 when one changed.
    pub check: bool,
}

/// `--swap-search` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SwapSearchArg {
    /// P SVDs per offer.
    Plain,
    /// P symmetric eigenvalue problems per offer.
    Gram,
    /// One eigendecomposition and P rank-one downdates per offer (default).
    RankOne,
}

impl SwapSearchArg {
    /// The swap search this value names.
    #[must_use]
    pub fn search(self) -> critic::SwapSearch {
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

/// The `alpha` of the paper's PP funnel (the comparison figures' bands).
pub fn pp_alpha() -> Vec<f64> {
    PrescribedSettings::paper().alpha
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

/// The paper's integration settings with the ranking cost (the baselines'; `dt` overrides
/// the step).
///
/// # Errors
/// The ranking cost cannot be built.
pub fn sim_settings(dt: Option<f64>) -> Result<SimSettings<4>> {
    let mut s = crate::paper::sim_settings();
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
pub fn run_manipulator_suite(name: &str, args: &Args, pb: &ProgressBar) -> Result<SuiteOutput> {
    let source = format!("scenarios/{name}.toml");
    let text = crate::scenario::builtin(name)
        .with_context(|| format!("suite {name}: no embedded scenario file"))?;
    let file = crate::scenario::parse_str(text, &source)?;
    let scenario = checked(file, args, &source)?;
    run_scenario(&scenario, &args.out, pb)
}

/// A suite's file with the command line's overrides ([`with_overrides`]), checked; an error
/// in `[run]` under `--dt` names the option, which gave the value (the file's own `[run]` is
/// valid).
#[doc(hidden)]
pub fn checked(
    file: crate::scenario::ScenarioFile,
    args: &Args,
    source: &str,
) -> Result<crate::scenario::Scenario> {
    crate::scenario::Scenario::new(with_overrides(file, args), source).map_err(|e| {
        let in_run = e.key().is_some_and(|k| k == "run" || k.starts_with("run."));
        match args.dt {
            Some(dt) if in_run => e
                .relocated(&format!("{source} with --dt {dt}"), None)
                .into(),
            _ => e.into(),
        }
    })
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
pub fn run_loop<C: control::ControlLaw<4, 2>>(
    name: &str,
    plant: &Manipulator,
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
        plant,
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

/// [`run_loop`], with `extra(loop, staging folder, record)` run after the simulation and
/// before anything is written, so that a wrapper's own files and record keys (an identified
/// model's) are staged and committed with the rest.
#[allow(clippy::too_many_arguments)]
pub fn run_loop_with<C: control::ControlLaw<4, 2>>(
    name: &str,
    plant: &Manipulator,
    cl: &mut C,
    x0: &SVector<f64, 4>,
    sim_settings: &SimSettings<4>,
    config: Value,
    devs: Vec<String>,
    start: Instant,
    out: &Path,
    figures: Option<&[f64]>,
    pb: &ProgressBar,
    extra: impl FnOnce(&C, &Path, &mut RunRecord) -> Result<()>,
) -> Result<SuiteOutput> {
    // Locked and staged before the simulation, so that a folder in use is refused at once.
    let staged = crate::output::Staged::begin(&out.join(name), crate::output::Kind::Run)?;
    let (run, mut record) =
        simulate_loop(name, plant, cl, x0, sim_settings, config, devs, start, pb)?;

    let dir = staged.path();
    extra(cl, dir, &mut record)?;
    record.write(&dir.join("metrics.json"))?;
    run.write_trace_csv(dir.join("trace.csv"))?;
    if let Some(alpha) = figures {
        crate::figures::renderer().suite_figures(
            dir,
            name,
            &run.trace,
            alpha,
            run.metrics.buffer.is_some(),
        )?;
    }
    staged.commit()?;
    Ok(SuiteOutput {
        name: name.to_string(),
        record: SuiteRecord::Run(Box::new(record)),
        trace: run.trace,
        extra_markdown: None,
    })
}

/// Simulates a loop and assembles its `metrics.json` record (SPEC §7; `identification` and
/// the learning checks of SPEC §12 left `null` for the caller to fill in) without writing
/// anything: the computation of [`run_loop_with`], which the Python package calls directly.
///
/// # Errors
/// Hard errors of the simulation; serialisation errors.
#[allow(clippy::too_many_arguments)]
pub fn simulate_loop<C: control::ControlLaw<4, 2>>(
    name: &str,
    plant: &Manipulator,
    cl: &mut C,
    x0: &SVector<f64, 4>,
    sim_settings: &SimSettings<4>,
    config: Value,
    devs: Vec<String>,
    start: Instant,
    pb: &ProgressBar,
) -> Result<(sim::Run, RunRecord)> {
    // The observer type of `Scenario::simulate`, so that a loop run by both is compiled once.
    let observer: &mut dyn FnMut(f64) = &mut |t: f64| {
        pb.set_position((t * 10.0).round() as u64);
        pb.set_message(format!("{t:6.1}"));
    };
    let run = sim::simulate(plant, cl, x0, sim_settings, observer)
        .with_context(|| format!("suite {name}: simulation"))?;
    let wall = start.elapsed().as_secs_f64();
    pb.finish_with_message(format!(
        "{:6.1} {}",
        run.metrics.t_end_s, run.metrics.status
    ));

    let mut record = RunRecord::new(name, &run, wall);
    record.config = Some(config);
    record.deviations = Some(devs);
    Ok((run, record))
}

/// The PP cost of the `pp` suite as a `control` running cost (what baselines are judged by).
fn pp_running_cost() -> Result<control::RunningCost<4, 2>> {
    Ok(ControllerSettings::pp().validate::<4, 2>()?.cost().clone())
}

/// The baseline suites of SPEC §7 (issue 6): fixed policies judged by the `pp` suite's PP cost.
pub fn run_baseline(suite: Suite, args: &Args, pb: &ProgressBar) -> Result<SuiteOutput> {
    let name = suite.as_str();
    let sim_settings = sim_settings(args.dt)?;
    let x0 = paper_x0();
    let plant = dynamics::Manipulator::paper();
    let reference = dynamics::PaperReference;
    let common = "not a paper experiment: a fixed-policy baseline, judged by the pp suite's PP cost (loose reference barrier); a funnel violation does not end its run (recorded in first_violation_time_s; cost_integral is null past the bound)".to_string();
    let start = Instant::now();
    match suite {
        Suite::BaselineFeedforward => {
            let controller = json!({"kind": "feedforward", "u": "nu = g+(x_r)(y(x_r) - f(x_r))"});
            let config = run_config(&controller, &sim_settings, &x0);
            let mut cl = control::FeedforwardOnly::<_, _, 4, 2, 8>::new(
                plant,
                reference,
                pp_running_cost()?,
            )?;
            run_loop(
                name,
                &Manipulator::paper(),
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
        Suite::BaselineLqr => {
            let settings = ControllerSettings::pp();
            let controller = json!({"kind": "fixed_critic", "weights": "projected LQR W0 of SPEC §10 [R7], never updated", "settings": settings});
            let config = run_config(&controller, &sim_settings, &x0);
            let mut cl = control::Fixed(ManipulatorController::paper(&settings)?);
            run_loop(
                name,
                &Manipulator::paper(),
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
        Suite::BaselineCtpd => {
            let controller = json!({"kind": "computed_torque_pd", "k_p": [25.0, 25.0], "k_d": [10.0, 10.0],
                "law": "tau = M(q)(qdd_r - K_d de_q - K_p e_q) + (C + F_d) qd + F_s(qd); mu = u - nu"});
            let config = run_config(&controller, &sim_settings, &x0);
            let mut cl = control::ComputedTorquePd::new(plant, reference, pp_running_cost()?)?;
            run_loop(
                name,
                &Manipulator::paper(),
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
        Suite::BaselinePpc | Suite::BaselineLqrPp | Suite::BaselineNmpc | Suite::BaselineCbf => {
            run_manipulator_suite(name, args, pb)
        }
        other => bail!("`{other}` is not a baseline of this harness"),
    }
}

/// The suites `args.suites` names, in report order (all when empty).
///
/// # Errors
/// A [`crate::UsageError`] for an unknown suite (listing the known ones) or
/// `--robustness-controller`.
pub fn selected(args: &Args) -> Result<Vec<Suite>> {
    crate::robustness::check_controllers(&args.robustness_controllers)?;
    crate::robustness::Rows::parse(&args.robustness_levels)?;
    if args.suites.is_empty() {
        return Ok(Suite::ALL.to_vec());
    }
    let mut out = Vec::new();
    for s in &args.suites {
        let suite: Suite = s
            .parse()
            .map_err(|e: crate::suite::UnknownSuite| crate::usage(e.to_string()))?;
        if !out.contains(&suite) {
            out.push(suite);
        }
    }
    Ok(out)
}

/// Runs one suite (every suite but `pp-converged`, whose tried configurations come with it).
pub fn run_one(suite: Suite, args: &Args, pb: &ProgressBar) -> Result<SuiteOutput> {
    let name = suite.as_str();
    match suite {
        Suite::KnownLqr => crate::known::run(&args.out, pb),
        Suite::Robustness => {
            // SPEC §11: every controller on the same seeded plant draws per error level.
            pb.set_message(format!("{} draws per level", args.robustness_draws));
            let md = crate::robustness::run(
                &args.out.join(name),
                usize::try_from(args.robustness_draws)?,
                args.robustness_seed,
                &args.robustness_controllers,
                &crate::robustness::Rows::parse(&args.robustness_levels)?,
                pb,
            )?;
            Ok(SuiteOutput {
                name: name.to_string(),
                record: SuiteRecord::Study,
                trace: Vec::new(),
                extra_markdown: Some(md),
            })
        }
        // SPEC §16: the shipped plant scenarios, one REPORT.md section.
        Suite::Plants => crate::plant::suite::run(&args.out, None, pb),
        // SPEC §15: the optimum of the comparison cost, the yardstick of every suite.
        Suite::BaselineOptimal => crate::optimal::run(args, pb),
        Suite::BaselineFeedforward
        | Suite::BaselineLqr
        | Suite::BaselineLqrPp
        | Suite::BaselineCtpd
        | Suite::BaselinePpc
        | Suite::BaselineNmpc
        | Suite::BaselineCbf => run_baseline(suite, args, pb),
        Suite::OtcpPaper
        | Suite::PpPaper
        | Suite::Otcp
        | Suite::Pp
        | Suite::PpRobust
        | Suite::PpConverged
        | Suite::PpLearned => run_manipulator_suite(name, args, pb),
    }
}

/// The alpha of the metrics funnel (for the `errors` figure's bands).
fn funnel_alpha(s: &Scenario) -> Vec<f64> {
    s.sim_settings()
        .metrics_funnel
        .as_ref()
        .map(|f| f.alpha().to_vec())
        .unwrap_or_default()
}

/// Runs a scenario and writes `DIR/<name>/metrics.json`, `trace.csv` and the figures (SPEC
/// §7) through the suites' harness ([`run_loop`]). Nothing is created before
/// the simulation has finished; the scenario was checked whole when it was read.
///
/// # Errors
/// Hard errors of the simulation; I/O errors.
pub fn run_scenario(s: &Scenario, out: &Path, pb: &ProgressBar) -> Result<SuiteOutput> {
    let start = Instant::now();
    let config = s.run_config()?;
    // The pre-flight first: it reads the controller the check built, which the run then takes.
    let preflight = basis_preflight_reported(s, pb);
    let cl = s
        .closed_loop()
        .with_context(|| format!("{}: building the controller", s.source()))?;
    let alpha = funnel_alpha(s);
    let figures = s.file().output.figures.then_some(alpha.as_slice());
    let checks = |record: &mut RunRecord| add_learning_checks(s, record, preflight.as_ref(), pb);
    match cl {
        ScenarioLoop::Learned(mut cl) => {
            run_in_harness(s, &mut cl, config, start, out, figures, pb, checks)
        }
        ScenarioLoop::Ppc(mut cl) => {
            run_in_harness(s, &mut cl, config, start, out, figures, pb, checks)
        }
        ScenarioLoop::Fixed(mut cl) => {
            run_in_harness(s, &mut cl, config, start, out, figures, pb, checks)
        }
        ScenarioLoop::Nmpc(mut cl) => {
            run_in_harness_with(s, &mut cl, config, start, out, figures, pb, |cl, record| {
                record.nmpc = Some(cl.summary());
                checks(record)
            })
        }
        ScenarioLoop::Cbf(mut cl) => {
            run_in_harness_with(s, &mut cl, config, start, out, figures, pb, |cl, record| {
                record.cbf = Some(cl.summary());
                checks(record)
            })
        }
        ScenarioLoop::NmpcIdentified(mut cl) => run_loop_with(
            s.name(),
            s.plant(),
            &mut cl,
            &s.x0(),
            s.sim_settings(),
            config,
            s.deviations(),
            start,
            out,
            figures,
            pb,
            |cl, dir, record| {
                crate::identification::write_outputs(
                    dir,
                    &cl.summary(),
                    cl.history(),
                    record,
                    figures.is_some(),
                )?;
                record.nmpc = Some(cl.inner().summary());
                checks(record)
            },
        ),
        ScenarioLoop::Identified(mut cl) => run_loop_with(
            s.name(),
            s.plant(),
            &mut cl,
            &s.x0(),
            s.sim_settings(),
            config,
            s.deviations(),
            start,
            out,
            figures,
            pb,
            |cl, dir, record| {
                crate::identification::write_outputs(
                    dir,
                    &cl.summary(),
                    cl.history(),
                    record,
                    figures.is_some(),
                )?;
                checks(record)
            },
        ),
    }
}

/// [`run_loop_with`] with the scenario's name, start, settings and
/// deviations, and `checks` adding the keys of SPEC §12 to the record.
#[allow(clippy::too_many_arguments)]
fn run_in_harness<C: control::ControlLaw<4, 2>>(
    s: &Scenario,
    cl: &mut C,
    config: Value,
    start: Instant,
    out: &Path,
    figures: Option<&[f64]>,
    pb: &ProgressBar,
    checks: impl FnOnce(&mut RunRecord) -> Result<()>,
) -> Result<SuiteOutput> {
    run_loop_with(
        s.name(),
        s.plant(),
        cl,
        &s.x0(),
        s.sim_settings(),
        config,
        s.deviations(),
        start,
        out,
        figures,
        pb,
        |_, _, record| checks(record),
    )
}

/// [`run_in_harness`] with `extra(loop, record)`: a loop's own statistics (NMPC solves, CBF
/// interventions) added to the record with the checks.
#[allow(clippy::too_many_arguments)]
fn run_in_harness_with<C: control::ControlLaw<4, 2>>(
    s: &Scenario,
    cl: &mut C,
    config: Value,
    start: Instant,
    out: &Path,
    figures: Option<&[f64]>,
    pb: &ProgressBar,
    extra: impl FnOnce(&C, &mut RunRecord) -> Result<()>,
) -> Result<SuiteOutput> {
    run_loop_with(
        s.name(),
        s.plant(),
        cl,
        &s.x0(),
        s.sim_settings(),
        config,
        s.deviations(),
        start,
        out,
        figures,
        pb,
        |cl, _, record| extra(cl, record),
    )
}
