//! The harness every manipulator suite runs through ([`simulate_loop`] computes the
//! `metrics.json` object of a loop, [`run_loop`] writes it with `trace.csv` and the figures into
//! `DIR/<suite>/`), the options of a reproduction ([`Args`]), the paper's start and integration
//! settings, and the baselines built in code ([`run_baseline`]). Which suite runs which code is
//! [`crate::suites`]; `cargo xtask reproduce` writes `DIR/compare/` and `DIR/REPORT.md`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use control::{ControllerSettings, ManipulatorController, PrescribedSettings};
use nalgebra::SVector;
use serde_json::{json, Value};
use sim::{SimSettings, TraceRow};

use crate::progress::ProgressBar;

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
    let mut s = SimSettings::<4>::paper();
    if let Some(dt) = dt {
        s.dt = dt;
    }
    s.comparison_cost = Some(ranking_cost()?);
    Ok(s)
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
/// The baseline suites built in code (`baseline-feedforward`, `baseline-lqr`, `baseline-ctpd`;
/// the other baselines are scenario files).
///
/// # Errors
/// An unknown baseline; hard errors of the run; I/O errors.
pub fn run_baseline(name: &str, args: &Args, pb: &ProgressBar) -> Result<SuiteOutput> {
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
        other => bail!(
            "unknown baseline `{other}` (baseline-ppc and baseline-lqr-pp are scenario files)"
        ),
    }
}
