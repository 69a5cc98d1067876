//! `cargo xtask sweep`: a scenario file varied over a grid of values (`--vary`) and/or Monte
//! Carlo draws of the true plant's parameters and of `x0` (`--monte-carlo N --seed S`, spreads
//! from the file's `[monte_carlo]` table), run in parallel with rayon.
//!
//! Every run is an independent scenario, checked like any file before anything runs: the base
//! file is read once into its typed [`scenario::ScenarioFile`], each `--vary` value is set on a
//! copy with [`scenario::ScenarioFile::set`] and each Monte Carlo draw on its typed field (plant
//! parameters, `run.x0`, `run.seed`), then [`Scenario::new`] checks the run. Its random draws come
//! from its own SplitMix64 stream seeded by `(S, run index)`, so a sweep is repeatable and a run
//! can be rerun alone (`--emit` writes each run's file, [`Scenario::to_toml`], for a batch engine
//! instead of running it).
//!
//! Output (`DIR`, default `target/sweep/<name>`): `sweep.csv` (one row per run), `summary.json`,
//! `SUMMARY.md`, and the figures `funnel_keeping` (share of runs that keep the funnel against
//! the first varied key) and `max_funnel_ratio` (histogram).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;

use crate::progress::ProgressBar;
pub use crate::runs::{RunResult, Vary};
use crate::scenario::{self, Scenario};

pub mod engine;
use engine::Origin;
pub use engine::{Draw, Perturbation, Planned, Sweepable};

/// SplitMix64 (Steele, Lea, Flood 2014; the seeding generator of `xoshiro`): a 64-bit state
/// advanced by the golden-ratio increment and mixed by two xor-shift-multiplies. Small,
/// statistically sound for drawing a handful of uniforms per run, and fully specified here, so
/// the draws do not depend on a crate's version.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A stream from `seed`.
    #[must_use]
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[-1, 1)` (53 random bits).
    pub fn symmetric(&mut self) -> f64 {
        #[allow(clippy::cast_precision_loss)]
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        2.0 * u - 1.0
    }
}

/// The seed of run `index` of a sweep seeded with `seed`: the `index`-th output of the
/// SplitMix64 stream of `seed` (independent streams per run, the same for any number of
/// threads or runs).
#[must_use]
pub fn run_seed(seed: u64, index: usize) -> u64 {
    let mut g = SplitMix64::new(seed);
    let mut s = 0;
    for _ in 0..=index {
        s = g.next_u64();
    }
    s
}

/// Options of `cargo xtask sweep`.
#[derive(Debug, Clone)]
pub struct Args {
    /// The scenario file, or the name of an embedded one (a bare embedded name always means
    /// the embedded file; `./pp` names a file `pp`).
    pub scenario: String,
    /// `KEY=START:STOP:COUNT` (COUNT values, ends included) or `KEY=V1,V2,…` (repeatable; the
    /// runs are the grid of all of them). KEY is a dotted path into the scenario
    /// (`controller.law.k_c`, `controller.cost.alpha.1`).
    pub vary: Vec<String>,
    /// Monte Carlo draws per grid point (spreads from the file's `[monte_carlo]` table).
    pub monte_carlo: Option<usize>,
    /// Seed of the Monte Carlo draws (run i uses its own stream derived from S and i).
    pub seed: u64,
    /// Override the simulated horizon of every run (s).
    pub horizon: Option<f64>,
    /// Fixed overrides applied before the sweep (`--set KEY=VALUE`, repeatable).
    pub set: Vec<String>,
    /// Output directory (default `target/sweep/<name>`).
    pub out: Option<PathBuf>,
    /// Write one scenario file per run into this directory (and `runs.csv`) instead of
    /// running them, for a batch engine (Slurm job arrays, GNU parallel).
    pub emit: Option<PathBuf>,
}

/// Point `i` of `n` (`n >= 2`) evenly spaced from `a` to `b`, both ends exact:
/// `a (1 - s) + b s` with `s = i / (n - 1)`, whose terms stay finite for finite ends (the
/// form `a + (b - a) s` overflows to NaN for `a = -1e308`, `b = 1e308`).
#[must_use]
pub fn grid_point(a: f64, b: f64, i: usize, n: usize) -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let s = i as f64 / (n - 1) as f64;
    if i + 1 == n {
        b
    } else {
        a * (1.0 - s) + b * s
    }
}

/// Parses `KEY=START:STOP:COUNT` or `KEY=V1,V2,…`. A malformed option is a
/// [`crate::UsageError`] (exit 2): no `=`, an empty key, an empty list or list element, a
/// range of other than three parts, non-finite ends or a count outside `1..=MAX_RUNS`.
///
/// # Errors
/// A message naming the malformed part.
pub fn parse_vary(s: &str) -> Result<Vary> {
    let bad = |m: String| crate::usage(format!("--vary `{s:.80}`: {m}"));
    let (key, spec) = s
        .split_once('=')
        .ok_or_else(|| bad("expected KEY=START:STOP:COUNT or KEY=V1,V2,...".into()))?;
    let key = key.trim().to_string();
    if key.is_empty() {
        return Err(bad("empty key".into()));
    }
    crate::limits::check_key(&key).map_err(bad)?;
    let spec = spec.trim();
    if spec.is_empty() {
        return Err(bad(
            "no values (expected START:STOP:COUNT or V1,V2,...)".into()
        ));
    }
    // A `:` outside a quoted TOML string is a range, and a range has exactly three parts.
    let quoted = spec.contains(['"', '\'']);
    let parts: Vec<&str> = spec.split(':').collect();
    let values = if !quoted && parts.len() > 1 {
        if parts.len() != 3 {
            return Err(bad(format!(
                "a range is START:STOP:COUNT (3 parts), this one has {}",
                parts.len()
            )));
        }
        let num = |p: &str, what: &str| -> Result<f64> {
            p.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("{what} `{p}` is not a finite number")))
        };
        let (a, b) = (num(parts[0], "START")?, num(parts[1], "STOP")?);
        let n: usize = parts[2]
            .trim()
            .parse()
            .ok()
            .filter(|n| (1..=crate::limits::MAX_RUNS).contains(n))
            .ok_or_else(|| {
                bad(format!(
                    "COUNT `{}` must be in 1..={}",
                    parts[2],
                    crate::limits::MAX_RUNS
                ))
            })?;
        (0..n)
            .map(|i| {
                let v = if n == 1 { a } else { grid_point(a, b, i, n) };
                scenario::integral(toml::Value::Float(v))
            })
            .collect()
    } else {
        let items: Vec<&str> = spec.split(',').map(str::trim).collect();
        if items.len() > crate::limits::MAX_RUNS {
            return Err(bad(format!(
                "{} values; the limit is {}",
                items.len(),
                crate::limits::MAX_RUNS
            )));
        }
        if let Some(i0) = items.iter().position(|v| v.is_empty()) {
            return Err(bad(format!("value {} of the list is empty", i0 + 1)));
        }
        items.iter().map(|v| scenario::cli_value(v)).collect()
    };
    Ok(Vary { key, values })
}

/// Refuses two `--vary` of one setting (issue 14 item 9: the first silently had no effect),
/// also when one key lies inside the other (`controller.cost.alpha` and `…alpha.1`).
///
/// # Errors
/// A message naming both.
pub fn check_distinct(varies: &[Vary]) -> std::result::Result<(), String> {
    let within = |outer: &str, inner: &str| {
        inner == outer
            || inner
                .strip_prefix(outer)
                .is_some_and(|r| r.starts_with('.'))
    };
    for (i, a) in varies.iter().enumerate() {
        if let Some(b) = varies[i + 1..]
            .iter()
            .find(|b| within(&a.key, &b.key) || within(&b.key, &a.key))
        {
            return Err(format!(
                "--vary `{}` and --vary `{}` set the same value; the later one would override the earlier: give each setting once (a list: KEY=V1,V2,...)",
                a.key, b.key
            ));
        }
    }
    Ok(())
}

/// One run of a sweep of the arm's schema, before it is run ([`engine::Planned`]).
pub type PlannedRun = Planned<Scenario>;

/// A value of a varied key as `sweep.csv` and the figures write it: a string as is, a float in
/// its shortest round-trip form.
#[must_use]
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        // Rust's shortest round-trip form, with an exponent for large and small values (toml's
        // Display writes 1e300 as 301 digits).
        toml::Value::Float(f) => format!("{f:?}"),
        other => other.to_string(),
    }
}

/// The reason of a Monte Carlo draw, for the run's `[deviations]`.
fn drawn_by(seed: u64) -> String {
    format!("drawn by the Monte Carlo of the sweep (run seed {seed}; SPEC §11)")
}

/// The arm's drawn parameters by name ([`dynamics::MANIPULATOR_PARAMETER_NAMES`]), with
/// their spreads from `[monte_carlo]`.
fn arm_spreads(mc: &scenario::MonteCarloSpec) -> [(&'static str, f64); 7] {
    let by_name = [mc.p1, mc.p2, mc.p3, mc.fd1, mc.fd2, mc.fs1, mc.fs2];
    let mut out = [("", 0.0); 7];
    for (o, (name, s)) in out
        .iter_mut()
        .zip(dynamics::MANIPULATOR_PARAMETER_NAMES.iter().zip(by_name))
    {
        *o = (*name, s);
    }
    out
}

impl Sweepable for Scenario {
    type File = scenario::ScenarioFile;

    fn name(&self) -> &str {
        Scenario::name(self)
    }
    fn file(&self) -> &Self::File {
        Scenario::file(self)
    }
    fn horizon_s(&self) -> f64 {
        self.sim_settings().horizon
    }
    /// The true plant's seven parameters (`p1 … fs2`, the columns of `sweep.csv`) and the
    /// four states of `x0`.
    fn perturbation(&self) -> Option<Perturbation> {
        let mc = self.file().monte_carlo.as_ref()?;
        let k = mc.scale;
        let spreads = arm_spreads(mc);
        let x0 = self.x0();
        Some(Perturbation {
            names: spreads.iter().map(|(n, _)| (*n).to_string()).collect(),
            nominal: self.file().plant.to_vector().as_slice().to_vec(),
            spreads: spreads.iter().map(|(_, s)| s * k).collect(),
            x0: x0.as_slice().to_vec(),
            x0_rel: (0..x0.len())
                .map(|i| k * mc.x0.get(i).copied().unwrap_or(0.0))
                .collect(),
            x0_abs: (0..x0.len())
                .map(|i| k * mc.x0_abs.get(i).copied().unwrap_or(0.0))
                .collect(),
        })
    }
    fn grid_point(&self, _: &str, _: &str, picks: &[(&Vary, usize)]) -> Result<Self::File> {
        let mut point = self.file().clone();
        for (v, i) in picks {
            point
                .set(&v.key, v.values[*i].clone())
                .map_err(|e| anyhow::anyhow!("--vary {}: {e}", v.key))?;
            point.note_reason(&v.key, format!("varied by the sweep (`--vary {}`)", v.key));
        }
        Ok(point)
    }
    /// On the typed fields; `model` is pinned to the nominal model first, so the controller
    /// keeps the nominal values.
    fn apply_draw(&self, file: &mut Self::File, draw: &Draw, seed: u64) -> Result<()> {
        let plant = self.file().plant;
        file.model = Some(self.file().model.unwrap_or(plant));
        let theta: [f64; 7] = draw
            .parameters
            .as_slice()
            .try_into()
            .context("the arm has seven parameters")?;
        file.plant = dynamics::ManipulatorParams::from_vector(&nalgebra::SVector::from(theta));
        for name in dynamics::MANIPULATOR_PARAMETER_NAMES {
            file.note_reason(&format!("plant.{name}"), drawn_by(seed));
        }
        file.run.x0.clone_from(&draw.x0);
        file.note_reason("run.x0", drawn_by(seed));
        // Each run's measurement noise from its own stream (SPEC §11), so draws are independent
        // and the sweep repeatable; halved, the run seed is also a valid TOML integer.
        file.run.seed = seed >> 1;
        file.note_reason(
            "model",
            "pinned to the nominal plant by the Monte Carlo of the sweep: the controller keeps the nominal values".into(),
        );
        Ok(())
    }
    fn rename(file: &mut Self::File, name: &str) {
        file.name = name.to_string();
    }
    fn check_point(file: Self::File, source: &str) -> Result<Self> {
        Ok(Scenario::new(file, source)?)
    }
    /// An error is placed on the `--vary` or the draw that gave the value, else in the file.
    fn check_run(file: Self::File, name: &str, o: &Origin<'_>) -> Result<Self> {
        Scenario::new(file, name).map_err(|e| {
            let overrides: Vec<(String, String)> = o
                .varied
                .iter()
                .map(|(k, v)| (k.clone(), format!("--vary {k}={v}")))
                .chain(o.drawn.iter().map(|(k, v)| {
                    let key = match k.strip_prefix("x0_") {
                        Some(i) => format!("run.x0.{i}"),
                        None => format!("plant.{k}"),
                    };
                    let label = format!("--monte-carlo draw {key}={v:?} (seed {})", o.seed);
                    (key, label)
                }))
                .collect();
            scenario::relocate(e, o.text, o.source, &overrides).into()
        })
    }
    fn to_toml(&self) -> Result<String> {
        Scenario::to_toml(self)
    }
    fn simulate(&self) -> Result<(sim::Metrics, f64)> {
        let (run, wall) = Scenario::simulate(self, &mut |_| {})?;
        Ok((run.metrics, wall))
    }
}

/// Plans every run of a sweep: the grid of `varies` (× `monte_carlo` draws), each run's text
/// checked as a scenario ([`engine::plan`]). Nothing is written.
///
/// # Errors
/// The first invalid run, by index and with its [`scenario::ScenarioError`].
pub fn plan(
    base_text: &str,
    file: &str,
    varies: &[Vary],
    monte_carlo: Option<usize>,
    seed: u64,
    checking: &ProgressBar,
) -> Result<Vec<PlannedRun>> {
    let base = scenario::load_str(base_text, file)?;
    engine::plan(&base, base_text, file, varies, monte_carlo, seed, checking)
}

/// Runs one planned run ([`engine::run_one`]).
///
/// # Errors
/// Hard errors of the simulation.
pub fn run_one(p: &PlannedRun) -> Result<RunResult> {
    engine::run_one(p)
}

fn opt(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite())
        .map(|x| format!("{x}"))
        .unwrap_or_default()
}

pub(crate) fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `sweep.csv`: one row per run. `cost_comparable` is false for a run that stopped before its
/// horizon (a barrier crossing, a divergence): its `cost_integral` is the integral up to the
/// stop and cannot be compared with a run that went on.
#[must_use]
pub fn csv(results: &[RunResult]) -> String {
    let mut out = String::from("run,seed");
    if let Some(r) = results.first() {
        for (k, _) in &r.varied {
            out.push(',');
            out.push_str(&csv_field(k));
        }
        for (k, _) in &r.drawn {
            out.push(',');
            out.push_str(k);
        }
    }
    out.push_str(",status,keeps_funnel,t_end_s,first_violation_time_s,max_funnel_ratio,max_funnel_index,settling_1e-2_s,settling_1e-3_s,cost_integral,comparison_cost_integral,wall_time_s,cost_comparable\n");
    for r in results {
        out.push_str(&format!("{},{}", r.run, r.seed));
        for (_, v) in &r.varied {
            out.push(',');
            out.push_str(&csv_field(v));
        }
        for (_, v) in &r.drawn {
            out.push(',');
            out.push_str(&opt(Some(*v)));
        }
        out.push_str(&format!(
            ",{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.status,
            r.keeps_funnel(),
            opt(Some(r.t_end_s)),
            opt(r.first_violation_time_s),
            opt(r.max_funnel_ratio),
            r.max_funnel_index
                .map(|i| i.to_string())
                .unwrap_or_default(),
            opt(r.settling_1e_2_s),
            opt(r.settling_1e_3_s),
            opt(r.cost_integral),
            opt(r.comparison_cost_integral),
            opt(Some((r.wall_time_s * 1e3).round() / 1e3)),
            r.status.is_completed(),
        ));
    }
    out
}

/// What a sweep found, for `summary.json` and the report.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The base scenario's name.
    pub scenario: String,
    /// The command line that reproduces it.
    pub command: String,
    /// Runs.
    pub runs: usize,
    /// Runs that completed without a funnel violation.
    pub kept_funnel: usize,
    /// `kept_funnel / runs`.
    pub keep_rate: f64,
    /// Runs by status.
    pub statuses: Vec<(sim::Status, usize)>,
    /// The run with the largest max funnel ratio.
    pub worst: Option<RunResult>,
    /// Median of the max funnel ratios.
    pub median_max_funnel_ratio: Option<f64>,
    /// Median time of losing the funnel over the runs that lost it (s).
    pub median_failure_time_s: Option<f64>,
    /// Simulated horizon of each run (s).
    pub horizon_s: f64,
    /// Wall time of the whole sweep (s).
    pub wall_time_s: f64,
    /// Sum of the runs' wall times (s).
    pub cpu_time_s: f64,
    /// Threads of the rayon pool.
    pub threads: usize,
    /// The figures written (stems; each as `.svg` and `.png`).
    pub figures: Vec<String>,
}

/// Summarises results.
#[must_use]
pub fn summarise(
    scenario: &str,
    command: &str,
    results: &[RunResult],
    horizon: f64,
    wall: f64,
) -> Summary {
    let kept = results.iter().filter(|r| r.keeps_funnel()).count();
    let mut statuses: Vec<(sim::Status, usize)> = Vec::new();
    for r in results {
        match statuses.iter_mut().find(|(s, _)| *s == r.status) {
            Some((_, n)) => *n += 1,
            None => statuses.push((r.status, 1)),
        }
    }
    // The worst case: the earliest failure if any run lost the funnel, else the largest
    // max funnel ratio.
    let worst = results
        .iter()
        .filter(|r| !r.keeps_funnel())
        .min_by(|a, b| a.failure_time().total_cmp(&b.failure_time()))
        .or_else(|| {
            results
                .iter()
                .filter(|r| r.max_funnel_ratio.is_some())
                .max_by(|a, b| {
                    let r = |x: &RunResult| x.max_funnel_ratio.unwrap_or(f64::NEG_INFINITY);
                    r(a).total_cmp(&r(b))
                })
        })
        .cloned();
    let mut failures: Vec<f64> = results
        .iter()
        .filter(|r| !r.keeps_funnel())
        .map(RunResult::failure_time)
        .collect();
    failures.sort_by(f64::total_cmp);
    let median_failure = (!failures.is_empty()).then(|| failures[failures.len() / 2]);
    let mut ratios: Vec<f64> = results.iter().filter_map(|r| r.max_funnel_ratio).collect();
    ratios.sort_by(f64::total_cmp);
    let median = (!ratios.is_empty()).then(|| ratios[ratios.len() / 2]);
    #[allow(clippy::cast_precision_loss)]
    let keep_rate = if results.is_empty() {
        0.0
    } else {
        kept as f64 / results.len() as f64
    };
    Summary {
        scenario: scenario.to_string(),
        command: command.to_string(),
        runs: results.len(),
        kept_funnel: kept,
        keep_rate,
        statuses,
        worst,
        median_max_funnel_ratio: median,
        median_failure_time_s: median_failure,
        horizon_s: horizon,
        wall_time_s: wall,
        cpu_time_s: results.iter().map(|r| r.wall_time_s).sum(),
        threads: rayon::current_num_threads(),
        figures: Vec::new(),
    }
}

/// The summary as a markdown section (what REPORT.md shows for the robustness suite).
#[must_use]
pub fn markdown(s: &Summary, title: &str) -> String {
    let mut md = format!("## {title}\n\n");
    md.push_str(&format!(
        "`{}` — {} runs of {} s simulated, {:.1} s wall time on {} threads ({:.1} s of run time).\n\n",
        s.command, s.runs, s.horizon_s, s.wall_time_s, s.threads, s.cpu_time_s
    ));
    md.push_str(&format!(
        "- keeps the funnel (completed, no sample with |e_i| >= alpha_i rho_i): **{} of {} ({:.0} %)**\n",
        s.kept_funnel,
        s.runs,
        100.0 * s.keep_rate
    ));
    let st: Vec<String> = s
        .statuses
        .iter()
        .map(|(k, n)| format!("{k}: {n}"))
        .collect();
    md.push_str(&format!("- outcomes: {}\n", st.join(", ")));
    if let Some(m) = s.median_max_funnel_ratio {
        md.push_str(&format!(
            "- median of the max funnel ratio (sampled at step ends, before a crossing): {m:.3}\n"
        ));
    }
    if let Some(t) = s.median_failure_time_s {
        md.push_str(&format!(
            "- median time the funnel was lost, over the runs that lost it: {t:.2} s\n"
        ));
    }
    if let Some(w) = &s.worst {
        let drawn: Vec<String> = w
            .drawn
            .iter()
            .map(|(k, v)| format!("{k} = {v:.4}"))
            .collect();
        let varied: Vec<String> = w.varied.iter().map(|(k, v)| format!("{k} = {v}")).collect();
        md.push_str(&format!(
            "- worst case: run {} (seed {}), status {}{}, {}; {}\n",
            w.run,
            w.seed,
            w.status,
            if w.keeps_funnel() {
                String::new()
            } else {
                format!(" at t = {:.3} s", w.failure_time())
            },
            match (w.max_funnel_ratio, w.max_funnel_index) {
                (Some(r), Some(i)) => format!("max funnel ratio {r:.3} on e{i}"),
                _ => "no sample (ended at its start)".to_string(),
            },
            varied
                .iter()
                .chain(drawn.iter())
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let figures = if s.figures.is_empty() {
        "none (no run had a sample to draw)".to_string()
    } else {
        s.figures
            .iter()
            .map(|f| format!("`{f}`"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    md.push_str(&format!(
        "\nPer-run rows: `sweep.csv`; figures: {figures}.\n"
    ));
    md
}

/// The command line of a sweep, for the summary.
pub fn command_line(args: &Args) -> String {
    let mut c = format!("cargo xtask sweep {}", args.scenario);
    for v in &args.vary {
        c.push_str(&format!(" --vary {v}"));
    }
    if let Some(n) = args.monte_carlo {
        c.push_str(&format!(" --monte-carlo {n} --seed {}", args.seed));
    }
    if let Some(h) = args.horizon {
        c.push_str(&format!(" --horizon {h}"));
    }
    for s in &args.set {
        c.push_str(&format!(" --set {s}"));
    }
    c
}

/// A sweep of the arm's schema planned and checked, before anything is run or written.
pub type Prepared = engine::Prepared<Scenario>;

/// Refuses options of one sweep that contradict each other, each of which would otherwise be
/// dropped without a word: a `--vary` of a key that a `--set` (or `--horizon`) also gives, a
/// `--vary name` (every run is named `<name>-<run>`), a `--vary monte_carlo.…` without
/// `--monte-carlo` (the spreads would not be drawn), and `--out` beside `--emit` (an emit
/// writes no sweep folder).
///
/// # Errors
/// A message naming both options.
pub fn check_options(args: &Args, varies: &[Vary]) -> std::result::Result<(), String> {
    if let (Some(out), Some(emit)) = (&args.out, &args.emit) {
        return Err(format!(
            "--out {} and --emit {}: an emit runs nothing and writes no sweep folder; give one of them (gather the emitted runs with `cargo xtask gather {} --out {}`)",
            out.display(),
            emit.display(),
            emit.display(),
            out.display()
        ));
    }
    let within = |outer: &str, inner: &str| {
        inner == outer
            || inner
                .strip_prefix(outer)
                .is_some_and(|r| r.starts_with('.'))
    };
    let mut fixed: Vec<(String, String)> = args
        .set
        .iter()
        .filter_map(|s| {
            let (k, _) = s.split_once('=')?;
            Some((k.trim().to_string(), format!("--set {}", s.trim())))
        })
        .collect();
    if let Some(h) = args.horizon {
        fixed.push(("run.horizon".into(), format!("--horizon {h}")));
    }
    for v in varies {
        if v.key == "name" {
            return Err(format!(
                "--vary `{}`: every run of a sweep is named `<name>-<run>` after the scenario; vary a setting, not the name",
                v.key
            ));
        }
        if let Some((_, given)) = fixed
            .iter()
            .find(|(k, _)| within(k, &v.key) || within(&v.key, k))
        {
            return Err(format!(
                "--vary `{}` and {given} set the same value, and the --vary would override it; give the setting once",
                v.key
            ));
        }
        if args.monte_carlo.is_none() && within("monte_carlo", &v.key) {
            return Err(format!(
                "--vary `{}` changes the Monte Carlo spreads, but without --monte-carlo N nothing is drawn and every run would be the same; add --monte-carlo N",
                v.key
            ));
        }
    }
    Ok(())
}

/// Reads, edits (`--set`, `--horizon`) and plans a sweep; nothing is run or written.
///
/// # Errors
/// An invalid scenario or sweep definition.
pub fn prepare(args: &Args, checking: &ProgressBar) -> Result<Prepared> {
    let varies: Vec<Vary> = args
        .vary
        .iter()
        .map(|v| parse_vary(v))
        .collect::<Result<_>>()?;
    check_distinct(&varies).map_err(crate::usage)?;
    check_options(args, &varies).map_err(crate::usage)?;
    let (text, file) = scenario::scenario_text(&args.scenario)?;
    let mut overrides: Vec<scenario::Override> = args
        .set
        .iter()
        .map(|s| scenario::Override::set(s))
        .collect();
    if let Some(h) = args.horizon {
        if !(h.is_finite() && h > 0.0) {
            return Err(crate::usage(format!(
                "--horizon must be a finite number of seconds > 0, got {h}"
            )));
        }
        overrides.push(scenario::Override {
            assignment: format!("run.horizon={h:?}"),
            label: format!("--horizon {h}"),
        });
    }
    let (text, _) = scenario::load_with_overrides(&text, &file, &overrides)?;
    let runs = plan(&text, &file, &varies, args.monte_carlo, args.seed, checking)?;
    let base = scenario::load_str(&text, &file)?;
    let horizon = base.sim_settings().horizon;
    Ok(Prepared {
        runs,
        base,
        varies,
        horizon,
    })
}

/// Runs every planned run on rayon's pool, ticking `pb` once per run ([`engine::run_all`]).
///
/// # Errors
/// The first hard error of a simulation.
pub fn run_all(runs: &[PlannedRun], pb: &ProgressBar) -> Result<Vec<RunResult>> {
    engine::run_all(runs, pb)
}

/// One run of `--emit`: its 0-based index, seed, name, scenario text and the row's values.
#[doc(hidden)]
pub struct EmittedRun<'a> {
    pub(crate) index: usize,
    pub(crate) seed: u64,
    pub(crate) name: &'a str,
    pub(crate) text: String,
    pub(crate) varied: &'a [(String, String)],
    pub(crate) drawn: &'a [(String, f64)],
}

/// Writes the `--emit` folder `target`, staged whole (no file of an earlier `--emit` survives
/// for `parallel ... ::: runs/*.toml`): one file per run headed `# Run N of `COMMAND` (seed
/// S).` (what gather checks) and `runs.csv` (`run, seed, file`, the varied keys, the drawn
/// names).
///
/// # Errors
/// I/O errors.
pub(crate) fn write_emitted(target: &Path, args: &Args, runs: &[EmittedRun<'_>]) -> Result<()> {
    let staged = crate::output::Staged::begin(target, crate::output::Kind::Emit)?;
    let dir = staged.path();
    let mut manifest = String::from("run,seed,file");
    if let Some(r) = runs.first() {
        for (k, _) in r.varied {
            manifest.push_str(&format!(",{}", csv_field(k)));
        }
        for (k, _) in r.drawn {
            manifest.push_str(&format!(",{}", csv_field(k)));
        }
    }
    manifest.push('\n');
    for r in runs {
        let name = format!("{}.toml", r.name);
        let header = format!(
            "# Run {} of `{}` (seed {}).\n",
            r.index + 1,
            command_line(args),
            r.seed
        );
        sim::write_bytes_atomic(dir.join(&name), format!("{header}{}", r.text).as_bytes())?;
        manifest.push_str(&format!("{},{},{name}", r.index + 1, r.seed));
        for (_, v) in r.varied {
            manifest.push_str(&format!(",{}", csv_field(v)));
        }
        for (_, v) in r.drawn {
            manifest.push_str(&format!(",{v}"));
        }
        manifest.push('\n');
    }
    sim::write_bytes_atomic(dir.join("runs.csv"), manifest.as_bytes())?;
    staged.commit()?;
    Ok(())
}

/// Runs a sweep and writes its files into `out` (with `emit`: writes one scenario file per run
/// and `runs.csv` there, runs nothing, and the summary only counts the runs); the checking of
/// the runs reports to `checking`, the runs to `pb`. Returns the summary and the folder
/// written.
///
/// # Errors
/// An invalid scenario or sweep definition (before anything is written), simulation and I/O
/// errors.
pub fn sweep(args: &Args, checking: &ProgressBar, pb: &ProgressBar) -> Result<(Summary, PathBuf)> {
    engine::execute(args, prepare(args, checking)?, pb)
}
