//! The one sweep engine of both scenario schemas: the grid of `--vary` values × the Monte Carlo
//! draws of named parameters, each run checked before anything runs, run on rayon's pool and
//! written as `sweep.csv`, `summary.json`, `SUMMARY.md` and the figures (or, with `--emit`, one
//! scenario file per run).
//!
//! A schema takes part through [`Sweepable`]: how a grid point's values are set on its typed
//! file, which parameters its Monte Carlo draws ([`Perturbation`], by name) and how a draw is
//! written back, how a run is checked and simulated. The paper's arm ([`crate::scenario::Scenario`])
//! and a plant of any kind ([`crate::plant::PlantScenario`]) implement it; the draws, the grid,
//! the seeds, the rows and the files are this module's alone.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use rayon::prelude::*;

use super::{
    command_line, csv, markdown, run_seed, summarise, value_text, Args, EmittedRun, SplitMix64,
    Summary,
};
use crate::progress::ProgressBar;
use crate::runs::{RunResult, Vary};

/// The quantities a Monte Carlo run draws: named parameters of the true plant around their
/// nominal values, then every component of `x0`.
#[derive(Debug, Clone, PartialEq)]
pub struct Perturbation {
    /// The parameters' names as `sweep.csv` heads their columns, in draw order.
    pub names: Vec<String>,
    /// Their nominal values.
    pub nominal: Vec<f64>,
    /// Their relative spreads, already times the `[monte_carlo]` scale.
    pub spreads: Vec<f64>,
    /// The nominal `x0`.
    pub x0: Vec<f64>,
    /// Relative spreads of `x0` (times the scale), one per state.
    pub x0_rel: Vec<f64>,
    /// Absolute spreads of `x0` (times the scale), one per state.
    pub x0_abs: Vec<f64>,
}

/// One run's draw of a [`Perturbation`].
#[derive(Debug, Clone, PartialEq)]
pub struct Draw {
    /// The parameters, in the perturbation's order.
    pub parameters: Vec<f64>,
    /// `x0`.
    pub x0: Vec<f64>,
}

impl Perturbation {
    /// The draw of run seed `seed`: each parameter `v (1 + s u)` in order, then each `x0_i`
    /// as `x0_i (1 + s_rel u_rel) + s_abs u_abs`, every `u` uniform in `[−1, 1)` from one
    /// SplitMix64 stream of `seed`. Every quantity is drawn whatever its spread, so that a new
    /// spread leaves the other draws of a seed alone.
    #[must_use]
    pub fn draw(&self, seed: u64) -> Draw {
        let mut g = SplitMix64::new(seed);
        let parameters = self
            .nominal
            .iter()
            .zip(&self.spreads)
            .map(|(v, s)| v * (1.0 + s * g.symmetric()))
            .collect();
        let at = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
        let x0 = self
            .x0
            .iter()
            .enumerate()
            .map(|(i, x)| {
                let (u_rel, u_abs) = (g.symmetric(), g.symmetric());
                x * (1.0 + at(&self.x0_rel, i) * u_rel) + at(&self.x0_abs, i) * u_abs
            })
            .collect();
        Draw { parameters, x0 }
    }

    /// The drawn columns of `sweep.csv`: `(name, value)` of every parameter, then `x0_1 …`.
    #[must_use]
    pub fn columns(&self, d: &Draw) -> Vec<(String, f64)> {
        self.names
            .iter()
            .cloned()
            .zip(d.parameters.iter().copied())
            .chain(
                d.x0.iter()
                    .enumerate()
                    .map(|(i, v)| (format!("x0_{}", i + 1), *v)),
            )
            .collect()
    }

    /// The names of [`Perturbation::columns`].
    #[must_use]
    pub fn column_names(&self) -> Vec<String> {
        self.names
            .iter()
            .cloned()
            .chain((1..=self.x0.len()).map(|i| format!("x0_{i}")))
            .collect()
    }
}

/// Where a run's values came from, for an error that names the option that gave them.
#[derive(Debug, Clone, Copy)]
pub struct Origin<'a> {
    /// The base scenario text (after `--set`).
    pub text: &'a str,
    /// Its label.
    pub source: &'a str,
    /// `(key, value)` of the varied keys.
    pub varied: &'a [(String, String)],
    /// `(name, value)` of the drawn quantities.
    pub drawn: &'a [(String, f64)],
    /// The run's seed.
    pub seed: u64,
}

/// A checked scenario of one schema, as the sweep engine plans, checks and runs it.
pub trait Sweepable: Sized + Send + Sync {
    /// Its typed file, on which a run's values are set.
    type File: Clone;

    /// The run's name.
    fn name(&self) -> &str;
    /// The file it was checked from.
    fn file(&self) -> &Self::File;
    /// The simulated horizon (s).
    fn horizon_s(&self) -> f64;
    /// The Monte Carlo's quantities, `None` without a `[monte_carlo]` table.
    fn perturbation(&self) -> Option<Perturbation>;
    /// The file of a grid point: each `(vary, index)` value set on a copy of this scenario's
    /// file (read from `text`, labelled `source`) and noted as varied by the sweep.
    ///
    /// # Errors
    /// A key the schema cannot set, named by its `--vary`.
    fn grid_point(&self, text: &str, source: &str, picks: &[(&Vary, usize)]) -> Result<Self::File>;
    /// Writes `draw` (of run seed `seed`, of this nominal scenario's [`Perturbation`]) into
    /// `file`: the true plant's parameters, `x0`, the measurement-noise seed, the model pinned
    /// to this scenario's, and the reasons in `[deviations]`.
    ///
    /// # Errors
    /// A drawn plant the schema refuses before the run's check.
    fn apply_draw(&self, file: &mut Self::File, draw: &Draw, seed: u64) -> Result<()>;
    /// Names the run.
    fn rename(file: &mut Self::File, name: &str);
    /// Checks a grid point (the nominal of its Monte Carlo draws).
    ///
    /// # Errors
    /// The scenario's error.
    fn check_point(file: Self::File, source: &str) -> Result<Self>;
    /// Checks one run.
    ///
    /// # Errors
    /// The scenario's error, placed on the option that gave the value where it can be.
    fn check_run(file: Self::File, name: &str, origin: &Origin<'_>) -> Result<Self>;
    /// The run's scenario text (what `--emit` writes).
    ///
    /// # Errors
    /// Serialisation errors.
    fn to_toml(&self) -> Result<String>;
    /// Simulates the run: its metrics and wall time (s).
    ///
    /// # Errors
    /// Hard errors of the simulation (numerical events are outcomes in the metrics).
    fn simulate(&self) -> Result<(sim::Metrics, f64)>;
}

/// One run of a sweep, checked, before it is run.
#[derive(Debug, Clone)]
pub struct Planned<S> {
    /// 0-based run index.
    pub index: usize,
    /// The run's own seed (0 without Monte Carlo).
    pub seed: u64,
    /// `(key, value)` of the varied keys.
    pub varied: Vec<(String, String)>,
    /// `(name, value)` of the drawn quantities.
    pub drawn: Vec<(String, f64)>,
    /// The run's scenario text (what `--emit` writes).
    pub text: String,
    /// The checked scenario.
    pub scenario: S,
}

/// Plans every run of a sweep of `base` (read from `text`, labelled `source`): the grid of
/// `varies` (the last one changing fastest) × `monte_carlo` draws per grid point, each run
/// checked; `checking` counts the checked runs. Nothing is run or written.
///
/// # Errors
/// `--monte-carlo 0` or too many runs (usage errors), `--monte-carlo` without spreads, the
/// first invalid run by index.
pub fn plan<S: Sweepable>(
    base: &S,
    text: &str,
    source: &str,
    varies: &[Vary],
    monte_carlo: Option<usize>,
    seed: u64,
    checking: &ProgressBar,
) -> Result<Vec<Planned<S>>> {
    let per_point = match monte_carlo {
        Some(0) => return Err(crate::usage("--monte-carlo N needs N >= 1")),
        Some(n) => {
            if base.perturbation().is_none() {
                bail!("{source}: --monte-carlo needs a [monte_carlo] table of spreads");
            }
            n
        }
        None => 1,
    };
    let counts: Vec<usize> = varies.iter().map(|v| v.values.len()).collect();
    // Bounded before anything is allocated (a 1e9-run plan aborted the process).
    let total = crate::limits::check_runs(&counts, per_point).map_err(crate::usage)?;
    if total == 0 {
        bail!("the sweep has no runs");
    }
    checking.set_length(total as u64);
    let width = total.to_string().len().max(4);
    let mut runs = Vec::with_capacity(total);
    for g in 0..total / per_point {
        let mut rem = g;
        let mut picks = vec![0; varies.len()];
        for (k, v) in varies.iter().enumerate().rev() {
            picks[k] = rem % v.values.len();
            rem /= v.values.len();
        }
        let picked: Vec<(&Vary, usize)> = varies.iter().zip(picks).collect();
        let varied: Vec<(String, String)> = picked
            .iter()
            .map(|(v, i)| (v.key.clone(), value_text(&v.values[*i])))
            .collect();
        let point = base
            .grid_point(text, source, &picked)
            .with_context(|| format!("grid point {}", g + 1))?;
        // The nominal of this grid point's draws (a --vary may move the plant or the spreads).
        let nominal = match monte_carlo {
            Some(_) => Some(
                S::check_point(point.clone(), source)
                    .with_context(|| format!("grid point {}", g + 1))?,
            ),
            None => None,
        };
        let perturbation = nominal.as_ref().and_then(Sweepable::perturbation);
        for m in 0..per_point {
            let index = g * per_point + m;
            let mut file = point.clone();
            let (run_seed, drawn) = match (&nominal, &perturbation) {
                (Some(nom), Some(p)) => {
                    let s = run_seed(seed, index);
                    let d = p.draw(s);
                    nom.apply_draw(&mut file, &d, s)
                        .with_context(|| format!("run {} of the sweep", index + 1))?;
                    (s, p.columns(&d))
                }
                _ => (0, Vec::new()),
            };
            let name = format!("{}-{:0width$}", base.name(), index + 1);
            S::rename(&mut file, &name);
            let origin = Origin {
                text,
                source,
                varied: &varied,
                drawn: &drawn,
                seed: run_seed,
            };
            let scenario = S::check_run(file, &name, &origin)
                .with_context(|| format!("run {} of the sweep", index + 1))?;
            let text = scenario.to_toml()?;
            checking.inc(1);
            runs.push(Planned {
                index,
                seed: run_seed,
                varied: varied.clone(),
                drawn,
                text,
                scenario,
            });
        }
    }
    checking.finish_and_clear();
    Ok(runs)
}

/// Runs one planned run: its row of `sweep.csv`.
///
/// # Errors
/// Hard errors of the simulation.
pub fn run_one<S: Sweepable>(p: &Planned<S>) -> Result<RunResult> {
    let (m, wall) = p.scenario.simulate()?;
    let largest = m
        .max_funnel_ratio
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .max_by(|a, b| a.1.total_cmp(b.1));
    Ok(RunResult {
        run: p.index + 1,
        seed: p.seed,
        varied: p.varied.clone(),
        drawn: p.drawn.clone(),
        status: m.status,
        t_end_s: m.t_end_s,
        first_violation_time_s: m.first_violation_time_s,
        max_funnel_ratio: largest.map(|(_, v)| *v),
        max_funnel_index: largest.map(|(i, _)| i + 1),
        settling_1e_2_s: m.settling_time_s.below_1e_2,
        settling_1e_3_s: m.settling_time_s.below_1e_3,
        cost_integral: m.cost_integral,
        comparison_cost_integral: m.comparison_cost_integral,
        wall_time_s: wall,
    })
}

/// Runs every planned run on rayon's pool, ticking `pb` once per run; the rows in run order.
///
/// # Errors
/// The first hard error of a simulation.
pub fn run_all<S: Sweepable>(runs: &[Planned<S>], pb: &ProgressBar) -> Result<Vec<RunResult>> {
    let results: Vec<Result<RunResult>> = runs
        .par_iter()
        .map(|r| {
            let res = run_one(r);
            pb.inc(1);
            res
        })
        .collect();
    pb.finish();
    results.into_iter().collect()
}

/// A sweep planned and checked, before anything is run or written.
pub struct Prepared<S> {
    /// Every run, checked.
    pub runs: Vec<Planned<S>>,
    /// The base scenario (after `--set` and `--horizon`).
    pub base: S,
    /// The parsed `--vary` options.
    pub varies: Vec<Vary>,
    /// The simulated horizon of each run (s).
    pub horizon: f64,
}

/// Runs a prepared sweep and writes its folder (`args.out`, default `target/sweep/<name>`):
/// `sweep.csv`, `summary.json`, `SUMMARY.md` and the figures, staged whole; with `args.emit`,
/// writes one scenario file per run and `runs.csv` there instead, runs nothing, and the summary
/// only counts the runs. Returns the summary and the folder written.
///
/// # Errors
/// Simulation and I/O errors (a folder in use is refused before any run).
pub fn execute<S: Sweepable>(
    args: &Args,
    prepared: Prepared<S>,
    pb: &ProgressBar,
) -> Result<(Summary, PathBuf)> {
    let Prepared {
        runs,
        base,
        varies,
        horizon,
    } = prepared;
    if let Some(target) = &args.emit {
        let emitted: Vec<EmittedRun<'_>> = runs
            .iter()
            .map(|r| EmittedRun {
                index: r.index,
                seed: r.seed,
                name: r.scenario.name(),
                text: r.text.clone(),
                varied: &r.varied,
                drawn: &r.drawn,
            })
            .collect();
        super::write_emitted(target, args, &emitted)?;
        // Nothing ran: the summary only counts the runs emitted.
        let mut s = summarise(base.name(), &command_line(args), &[], horizon, 0.0);
        s.runs = runs.len();
        return Ok((s, target.clone()));
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("target/sweep").join(base.name()));
    pb.set_length(runs.len() as u64);
    pb.set_prefix(base.name().to_string());
    // Locked and staged before the runs, so that a folder in use is refused at once.
    let staged = crate::output::Staged::begin(&out, crate::output::Kind::Sweep)?;
    let started = Instant::now();
    let results = run_all(&runs, pb)?;
    let wall = started.elapsed().as_secs_f64();
    let mut summary = summarise(base.name(), &command_line(args), &results, horizon, wall);
    let dir = staged.path();
    summary.figures = crate::figures::renderer().sweep(dir, &results, &varies)?;
    sim::write_bytes_atomic(dir.join("sweep.csv"), csv(&results).as_bytes())?;
    sim::write_json_atomic(dir.join("summary.json"), &summary)?;
    let md = markdown(&summary, &format!("Sweep of `{}`", base.name()));
    sim::write_bytes_atomic(dir.join("SUMMARY.md"), md.as_bytes())?;
    staged.commit()?;
    Ok((summary, out))
}
