//! `cargo xtask reproduce`: the reproduction suites of SPEC §7 ([`experiment::reproduce`]),
//! run in parallel with one progress bar each, then `DIR/compare/` (comparison figures) and
//! `DIR/REPORT.md`, the summary table on stdout and, with `--check`, the pinned results.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use experiment::record::RunRecord;
use experiment::reproduce::{
    self, pp_alpha, run_manipulator_suite, run_one, run_tried, selected, sim_settings, SuiteOutput,
    SuiteRecord, TRIED_PREFIX,
};
use experiment::Suite;
use indicatif::{MultiProgress, ProgressBar};
use rayon::prelude::*;
use serde_json::Value;

use crate::figures::{compare_figures, Compared};
use crate::report;

/// The committed pins.
pub const EXPECTED: &str = include_str!("../../reproduce-expected.toml");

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

impl From<RecorderArg> for reproduce::RecorderArg {
    fn from(r: RecorderArg) -> Self {
        match r {
            RecorderArg::Svmax => reproduce::RecorderArg::Svmax,
            RecorderArg::SvmaxRank => reproduce::RecorderArg::SvmaxRank,
            RecorderArg::Schedule => reproduce::RecorderArg::Schedule,
        }
    }
}

/// Options of `cargo xtask reproduce`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Output directory: replaced whole by this reproduction (the suites run, compare/,
    /// REPORT.md), keeping any entry that xtask did not write; a folder without xtask's
    /// marker that holds anything else (your own REPORT.md) is refused.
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
    /// Rows of the `robustness` suite (repeatable): a level of the study (`0`, `0.05`, `0.1`,
    /// `0.2`, `0.3`, `0.5`, or as a percentage, `20%`) or `noise` (the ±20 % row with
    /// measurement noise); every row when absent. `summary.json` keeps every level's entry,
    /// `null` for a row not run; `--check` skips the pins of rows not run.
    #[arg(long = "robustness-level", value_name = "LEVEL")]
    pub robustness_levels: Vec<String>,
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

impl From<SwapSearchArg> for reproduce::SwapSearchArg {
    fn from(s: SwapSearchArg) -> Self {
        match s {
            SwapSearchArg::Plain => reproduce::SwapSearchArg::Plain,
            SwapSearchArg::Gram => reproduce::SwapSearchArg::Gram,
            SwapSearchArg::RankOne => reproduce::SwapSearchArg::RankOne,
        }
    }
}

impl Args {
    /// The library's options of this reproduction.
    #[must_use]
    pub fn options(&self) -> reproduce::Args {
        reproduce::Args {
            out: self.out.clone(),
            suites: self.suites.clone(),
            dt: self.dt,
            recorder: self.recorder.map(Into::into),
            swap_search: self.swap_search.map(Into::into),
            robustness_draws: self.robustness_draws,
            robustness_controllers: self.robustness_controllers.clone(),
            robustness_seed: self.robustness_seed,
            robustness_levels: self.robustness_levels.clone(),
            check: self.check,
        }
    }
}

fn bar(mp: &MultiProgress, name: &str, horizon: f64) -> experiment::progress::ProgressBar {
    let pb = mp.add(ProgressBar::new((horizon * 10.0).round() as u64));
    let pb = super::Bar::new(pb, super::SIMULATION).handle();
    pb.set_prefix(name.to_string());
    pb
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

/// Entry point of `cargo xtask reproduce`.
///
/// # Errors
/// Usage errors, hard errors of a suite, I/O errors.
pub fn reproduce(cli: &Args) -> Result<crate::Finished> {
    let args = &cli.options();
    if let Some(dt) = args.dt {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(experiment::usage(format!(
                "--dt must be a positive number of seconds, got {dt}"
            )));
        }
    }
    let names = selected(args)?;
    // The whole reproduction (every suite folder, compare/, REPORT.md, check.json) is written
    // into one staging folder and installed with one rename: a signal never leaves a mix of
    // two reproductions, and DIR always holds what its REPORT.md describes.
    let staged = experiment::output::Staged::begin(&cli.out, experiment::output::Kind::Reproduce)?;
    let root = staged.path().to_path_buf();
    let staged_args = reproduce::Args {
        out: root.clone(),
        ..args.clone()
    };
    let args = &staged_args;
    let compare_dir = root.join("compare");
    std::fs::create_dir(&compare_dir)
        .map_err(|e| anyhow::anyhow!("creating {}: {e}", compare_dir.display()))?;
    let started = Instant::now();
    let mp = MultiProgress::new();
    let horizon = sim_settings(args.dt)?.horizon;
    let jobs: Vec<(Suite, experiment::progress::ProgressBar)> = names
        .iter()
        .map(|s| (*s, bar(&mp, s.as_str(), horizon)))
        .collect();
    let results: Vec<Result<Vec<SuiteOutput>>> = jobs
        .into_par_iter()
        .map(|(suite, pb)| {
            if suite == Suite::PpConverged {
                let mut v = vec![run_manipulator_suite(suite.as_str(), args, &pb)?];
                v.extend(run_tried(args, &pb)?);
                Ok(v)
            } else {
                run_one(suite, args, &pb).map(|o| vec![o])
            }
        })
        .collect();
    let mut outputs = Vec::new();
    let mut tried = Vec::new();
    for r in results {
        for o in r? {
            if let Some(label) = o.name.strip_prefix(TRIED_PREFIX) {
                let SuiteRecord::Run(record) = o.record else {
                    anyhow::bail!("{}: a tried configuration is one run", o.name);
                };
                tried.push((label.to_string(), *record));
            } else {
                outputs.push(o);
            }
        }
    }
    // SPEC §15: `optimality_gap` and `learning_gain` in every suite's metrics.json (null
    // without `baseline-optimal` in the run), once J* is known.
    experiment::optimal::annotate(&mut outputs, &args.out)?;

    // Comparison figures: the working pair, with the literal runs up to where they ended.
    let by_name: BTreeMap<&str, &SuiteOutput> =
        outputs.iter().map(|o| (o.name.as_str(), o)).collect();
    let compared: Vec<Compared<'_>> = [Suite::Pp, Suite::Otcp, Suite::PpPaper, Suite::OtcpPaper]
        .into_iter()
        .filter_map(|s| by_name.get(s.as_str()).map(|o| (s, o)))
        .map(|(s, o)| Compared {
            name: match s {
                Suite::Pp => "PP cost (pp)".to_string(),
                Suite::Otcp => "quadratic cost (otcp)".to_string(),
                other => format!("{other} (literal)"),
            },
            trace: &o.trace,
        })
        .collect();
    if !compared.is_empty() {
        compare_figures(
            compare_dir.as_path(),
            "",
            &compared,
            &pp_alpha(),
            "prescribed-performance cost against quadratic cost",
        )?;
    }
    // Every controller, learned and baseline, on one funnel; and the cost / energy bars.
    let all: Vec<Compared<'_>> = report::COMPARED
        .iter()
        .filter_map(|(s, _)| by_name.get(s.as_str()))
        .map(|o| Compared {
            name: o.name.clone(),
            trace: &o.trace,
        })
        .collect();
    if all.len() > 1 {
        compare_figures(
            compare_dir.as_path(),
            "controllers-",
            &all,
            &pp_alpha(),
            "every controller",
        )?;
        let bars = |key: fn(&RunRecord) -> Option<f64>| -> Vec<(String, Option<f64>, plotters::style::RGBColor)> {
            all.iter()
                .enumerate()
                .map(|(k, c)| {
                    let (label, v) = by_name
                        .get(c.name.as_str())
                        .and_then(|o| o.run())
                        .map_or((c.name.clone(), None), |r| cost_bar(&c.name, r, key));
                    (
                        label,
                        v,
                        crate::plot::palette::CONTROLLERS
                            [k % crate::plot::palette::CONTROLLERS.len()],
                    )
                })
                .collect()
        };
        let j_star = experiment::optimal::j_star_of(&outputs);
        // Zoom: up to twice the optimum (or 2.5 without it), in steps of 0.5.
        let zoom_top = j_star.map_or(2.5, |j| (4.0 * j).ceil() / 2.0);
        crate::plot::write_bars(
            compare_dir.as_path(),
            "cost",
            "Cost and feedback effort per controller (same PP cost, same funnel)",
            &[
                crate::plot::BarPanel {
                    title: "PP cost ∫ Θ dt of the pp suite (n/a: the run ended early or crossed a barrier, as in the report's table)"
                        .into(),
                    y_label: "∫ Θ dt [-]".into(),
                    bars: bars(|r| r.metrics.comparison_cost_integral),
                    line: j_star.map(|j| ("J* (baseline-optimal)".to_string(), j)),
                    y_max: None,
                },
                // The controllers near the optimum differ by a few percent, which the full
                // scale (PPC, computed torque) hides.
                crate::plot::BarPanel {
                    title: format!(
                        "the same, zoomed to [0, {zoom_top}] (taller bars cut at the top, their label gives the value)"
                    ),
                    y_label: "∫ Θ dt [-]".into(),
                    bars: bars(|r| r.metrics.comparison_cost_integral),
                    line: j_star.map(|j| ("J* (baseline-optimal)".to_string(), j)),
                    y_max: Some(zoom_top),
                },
                crate::plot::BarPanel {
                    title: "feedback effort ∫ μᵀμ dt, μ = u − ν (the feedforward ν is the same for all; n/a: the run ended early)".into(),
                    y_label: "∫ μᵀμ dt [(N·m)²·s]".into(),
                    bars: bars(|r| Some(r.metrics.feedback_energy)),
                    line: None,
                    y_max: None,
                },
            ],
            (1300, 1300),
        )?;
    }

    // The suites of one run (the known answers, the plants and the study have their own
    // sections).
    let metrics: BTreeMap<String, RunRecord> = outputs
        .iter()
        .filter_map(|o| o.run().map(|r| (o.name.clone(), r.clone())))
        .collect();
    let known_md = outputs
        .iter()
        .find(|o| o.name == Suite::KnownLqr.as_str())
        .and_then(|o| o.extra_markdown.clone());
    let robustness_md = outputs
        .iter()
        .find(|o| o.name == Suite::Robustness.as_str())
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
            "{r}\nFiles of this section: `robustness/` (`summary.json`, `runs.csv` with one row per controller and draw, the figure `robustness`).\n"
        ));
    }
    if let Some(p) = outputs
        .iter()
        .find(|o| o.name == Suite::Plants.as_str())
        .and_then(|o| o.extra_markdown.clone())
    {
        text.push_str(&p);
    }
    sim::write_bytes_atomic(root.join("REPORT.md"), text.as_bytes())?;

    // The pins are checked against the staged files, so that check.json is part of them.
    let check = if args.check {
        let ran: std::collections::BTreeSet<&str> = names.iter().map(|s| s.as_str()).collect();
        let controllers: Vec<&str> = experiment::robustness::CONTROLLERS
            .iter()
            .copied()
            .filter(|c| {
                if args.robustness_controllers.is_empty() {
                    experiment::robustness::default_controller(c)
                } else {
                    args.robustness_controllers.iter().any(|o| o == c)
                }
            })
            .collect();
        Some(experiment::check::run_report(
            EXPECTED,
            &root,
            &ran,
            &controllers,
        )?)
    } else {
        None
    };
    staged.commit()?;

    // Summary table on stdout.
    crate::say(&summary_table(&outputs));
    crate::say_line(&format!(
        "\nwrote {} (REPORT.md, per-suite metrics.json, trace.csv, figures)",
        cli.out.display()
    ));
    if let Some((held, text)) = check {
        crate::say(&text);
        if !held {
            return Ok(crate::Finished::Changed);
        }
    }
    Ok(crate::Finished::Completed)
}

/// One bar of the cost figure: the value only where the report's table can rank it (a
/// completed run; issue 14 item 17: pp-paper's 0.26 over its 0.52 s was drawn beside 100 s
/// runs), else `None` with the end time in the label.
#[must_use]
pub fn cost_bar(
    name: &str,
    m: &RunRecord,
    key: fn(&RunRecord) -> Option<f64>,
) -> (String, Option<f64>) {
    if m.completed() {
        (name.to_string(), key(m).filter(|v| v.is_finite()))
    } else {
        let t = m.metrics.t_end_s;
        let t = if t.is_finite() {
            experiment::sig(t)
        } else {
            "?".into()
        };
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
        let f = |v: Option<f64>| v.filter(|x| x.is_finite());
        let row = if let Some(r) = o.run() {
            let m = &r.metrics;
            let ratios = m
                .max_funnel_ratio
                .iter()
                .filter(|x| x.is_finite())
                .map(|x| experiment::sig(*x))
                .collect::<Vec<_>>()
                .join(",");
            [
                o.name.clone(),
                m.status.to_string(),
                f(Some(m.t_end_s)).map_or_else(dash, experiment::sig),
                f(m.convergence_time_s).map_or_else(dash, experiment::sig),
                if ratios.is_empty() { dash() } else { ratios },
                f(Some(m.rms_error_last_20s)).map_or_else(dash, experiment::sig),
                m.buffer
                    .as_ref()
                    .map_or_else(dash, |b| b.rank_bbt.to_string()),
                f(Some(r.wall_time_s)).map_or_else(dash, |w| format!("{w:.2}")),
            ]
        } else {
            // The known answers, the plants and the studies have their own sections.
            let (status, wall) = match &o.record {
                SuiteRecord::Known(k) => (
                    k.get("status").and_then(Value::as_str).map(str::to_string),
                    k.get("wall_time_s").and_then(Value::as_f64),
                ),
                _ => (None, None),
            };
            [
                o.name.clone(),
                status.unwrap_or_else(dash),
                dash(),
                dash(),
                dash(),
                dash(),
                dash(),
                wall.map_or_else(dash, |w| format!("{w:.2}")),
            ]
        };
        rows.push(row);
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
