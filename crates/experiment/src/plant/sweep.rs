//! `cargo xtask sweep` for a plant scenario: the `--vary` grid and the Monte Carlo draws of the
//! TRUE plant's parameters by name (the model stays nominal), run on rayon's pool, written as
//! the arm's sweeps are (`sweep.csv`, `summary.json`, `SUMMARY.md`, figures).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use rayon::prelude::*;

use super::file::{PlantScenario, PlantScenarioFile};
use crate::gather::{Emitted, Listed};
use crate::progress::ProgressBar;
use crate::runs::{RunResult, Vary};
use crate::sweep::{
    command_line, csv, markdown, parse_vary, run_seed, summarise, value_text, Args, SplitMix64,
    Summary,
};

/// One run of a plant sweep, checked.
#[derive(Debug, Clone)]
pub struct PlannedPlantRun {
    /// 0-based index.
    pub index: usize,
    /// Its seed (0 without Monte Carlo).
    pub seed: u64,
    /// `(key, value)` of the varied keys.
    pub varied: Vec<(String, String)>,
    /// `(name, value)` of the drawn quantities (`plant.<parameter>`, `x0_<i>`).
    pub drawn: Vec<(String, f64)>,
    /// The checked scenario.
    pub scenario: PlantScenario,
}

/// The Monte Carlo draw of run `seed`: every parameter of the true plant in its kind's order
/// `v = v_nominal (1 + s u)`, `u` uniform in `[−1, 1]` (drawn whatever its spread, so that a new
/// spread leaves the other draws of a seed alone), then `x0` as for the arm; `[model]` is
/// pinned to the nominal model.
///
/// # Errors
/// A drawn plant its kind refuses (e.g. a mass matrix that is not positive definite), named.
pub fn perturb(
    nominal: &PlantScenario,
    seed: u64,
) -> Result<(PlantScenarioFile, Vec<(String, f64)>)> {
    let Some(mc) = &nominal.monte_carlo else {
        bail!(
            "{}: --monte-carlo needs a [monte_carlo] table of spreads",
            nominal.source
        );
    };
    let mut file = nominal.file.clone();
    file.model = Some(nominal.model.to_table());
    let mut g = SplitMix64::new(seed);
    let names = nominal.plant.parameter_names();
    let mut values = Vec::with_capacity(names.len());
    let mut drawn = Vec::new();
    for ((name, v), s) in names
        .iter()
        .zip(nominal.plant.parameters())
        .zip(&mc.spreads)
    {
        let v = v * (1.0 + s * mc.scale * g.symmetric());
        values.push(v);
        drawn.push((format!("plant.{name}"), v));
    }
    let plant = nominal
        .plant
        .with_parameters(&values)
        .map_err(|m| anyhow::anyhow!("the Monte Carlo draw of seed {seed}: {m}"))?;
    file.plant = plant.to_table();
    if let Some(limit) = nominal.file.plant.get("input_limit") {
        file.plant.insert("input_limit".into(), limit.clone());
    }
    let rel = |i: usize| mc.scale * mc.x0.get(i).copied().unwrap_or(0.0);
    let abs = |i: usize| mc.scale * mc.x0_abs.get(i).copied().unwrap_or(0.0);
    let mut x = Vec::with_capacity(file.run.x0.len());
    for (i, x0) in nominal.file.run.x0.iter().enumerate() {
        let (u_rel, u_abs) = (g.symmetric(), g.symmetric());
        let v = x0 * (1.0 + rel(i) * u_rel) + abs(i) * u_abs;
        x.push(v);
        drawn.push((format!("x0_{}", i + 1), v));
    }
    file.run.x0 = x;
    file.run.seed = seed >> 1;
    let why = format!("drawn by the Monte Carlo of the sweep (run seed {seed})");
    file.deviations.insert("plant".into(), why.clone());
    file.deviations.insert("run.x0".into(), why);
    file.deviations.insert(
        "model".into(),
        "pinned to the nominal model by the Monte Carlo: the controller keeps the nominal values"
            .into(),
    );
    Ok((file, drawn))
}

/// Plans every run of a plant sweep (the grid of `varies` × `monte_carlo` draws), each
/// checked; nothing is run or written.
///
/// # Errors
/// The first invalid run, by index.
pub fn plan(
    text: &str,
    file: &str,
    varies: &[Vary],
    monte_carlo: Option<usize>,
    seed: u64,
) -> Result<Vec<PlannedPlantRun>> {
    let per_point = match monte_carlo {
        Some(0) => return Err(crate::usage("--monte-carlo N needs N >= 1")),
        Some(n) => n,
        None => 1,
    };
    let counts: Vec<usize> = varies.iter().map(|v| v.values.len()).collect();
    let total = crate::limits::check_runs(&counts, per_point).map_err(crate::usage)?;
    if total == 0 {
        bail!("the sweep has no runs");
    }
    let base = PlantScenario::load_str(text, file)?;
    if monte_carlo.is_some() && base.monte_carlo.is_none() {
        bail!("{file}: --monte-carlo needs a [monte_carlo] table of spreads");
    }
    let width = total.to_string().len().max(4);
    let mut runs = Vec::with_capacity(total);
    for g in 0..total / per_point {
        let mut rem = g;
        let mut picks = vec![0; varies.len()];
        for (k, v) in varies.iter().enumerate().rev() {
            picks[k] = rem % v.values.len();
            rem /= v.values.len();
        }
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| anyhow::anyhow!("{file}: {}", e.message()))?;
        let mut varied = Vec::new();
        for (v, &i) in varies.iter().zip(&picks) {
            crate::scenario::set_path(&mut table, &v.key, v.values[i].clone())
                .map_err(|e| anyhow::anyhow!("--vary {}: {e}", v.key))?;
            varied.push((v.key.clone(), value_text(&v.values[i])));
        }
        let point_text = toml::to_string(&table)?;
        let point = PlantScenario::load_str(&point_text, file)
            .with_context(|| format!("grid point {}", g + 1))?;
        for m in 0..per_point {
            let index = g * per_point + m;
            let (run_seed, mut f, drawn) = if monte_carlo.is_some() {
                let s = run_seed(seed, index);
                let (f, d) = perturb(&point, s)
                    .with_context(|| format!("run {} of the sweep", index + 1))?;
                (s, f, d)
            } else {
                (0, point.file.clone(), Vec::new())
            };
            f.name = format!("{}-{:0width$}", base.name(), index + 1);
            for (k, _) in &varied {
                f.deviations
                    .insert(k.clone(), format!("varied by the sweep (`--vary {k}`)"));
            }
            let name = f.name.clone();
            let scenario = PlantScenario::new(f, &name)
                .with_context(|| format!("run {} of the sweep", index + 1))?;
            runs.push(PlannedPlantRun {
                index,
                seed: run_seed,
                varied: varied.clone(),
                drawn,
                scenario,
            });
        }
    }
    Ok(runs)
}

/// Runs one planned run in memory: its row of `sweep.csv`.
///
/// # Errors
/// Hard errors of the simulation (numerical events are outcomes in the row).
pub fn run_one(p: &PlannedPlantRun) -> Result<RunResult> {
    let r = super::run::simulate(&p.scenario, |_: f64| {})?;
    let m = &r.run.metrics;
    let wall = r
        .metrics
        .get("wall_time_s")
        .and_then(serde_json::Value::as_f64)
        .unwrap_or(0.0);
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

/// Runs a sweep of a plant scenario (`args.scenario`'s text has a plant `kind`) and writes its
/// folder as [`crate::sweep::sweep`] does; `--emit` writes one scenario file per run instead.
///
/// # Errors
/// An invalid scenario or sweep (before anything is written), simulation and I/O errors.
pub fn sweep(args: &Args, text: &str, file: &str, pb: &ProgressBar) -> Result<(Summary, PathBuf)> {
    let varies: Vec<Vary> = args
        .vary
        .iter()
        .map(|v| parse_vary(v))
        .collect::<Result<_>>()?;
    crate::sweep::check_distinct(&varies).map_err(crate::usage)?;
    crate::sweep::check_options(args, &varies).map_err(crate::usage)?;
    let mut sets = args.set.clone();
    if let Some(h) = args.horizon {
        sets.push(format!("run.horizon={h:?}"));
    }
    let text = crate::scenario::apply_sets(text, file, &sets)?;
    let runs = plan(&text, file, &varies, args.monte_carlo, args.seed)?;
    let base = PlantScenario::load_str(&text, file)?;
    let horizon = base.file.run.horizon;
    if let Some(target) = &args.emit {
        let emitted = runs
            .iter()
            .map(|r| {
                Ok(crate::sweep::EmittedRun {
                    index: r.index,
                    seed: r.seed,
                    name: r.scenario.name(),
                    text: r.scenario.to_toml()?,
                    varied: &r.varied,
                    drawn: &r.drawn,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        crate::sweep::write_emitted(target, args, &emitted)?;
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
    let staged = crate::output::Staged::begin(&out, crate::output::Kind::Sweep)?;
    let started = Instant::now();
    let results: Vec<Result<RunResult>> = runs
        .par_iter()
        .map(|r| {
            let res = run_one(r);
            pb.inc(1);
            res
        })
        .collect();
    pb.finish();
    let results: Vec<RunResult> = results.into_iter().collect::<Result<_>>()?;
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

/// The drawn columns of a Monte Carlo sweep of `s` (in the order of [`perturb`]): `plant.<name>`
/// for every parameter of its kind, then `x0_1 … x0_N`.
#[must_use]
pub fn drawn_names(s: &PlantScenario) -> Vec<String> {
    s.plant
        .parameter_names()
        .iter()
        .map(|n| format!("plant.{n}"))
        .chain((1..=s.file.run.x0.len()).map(|i| format!("x0_{i}")))
        .collect()
}

impl Emitted for PlantScenario {
    fn load(text: &str, source: &str) -> Result<Self> {
        Ok(PlantScenario::load_str(text, source)?)
    }
    fn run_name(&self) -> &str {
        self.name()
    }
    fn scenario_toml(&self) -> Result<String> {
        self.to_toml()
    }
    fn horizon_s(&self) -> f64 {
        self.file.run.horizon
    }
    /// The seed (`run.seed` is the run seed's upper bits), every drawn value (by its name:
    /// the plant's parameter or `x0_i`) and every varied value are the file's own.
    fn check_values(&self, at: &str, l: &Listed) -> Result<()> {
        let f = &self.file;
        if !l.drawn.is_empty() && f.run.seed != l.seed >> 1 {
            bail!(
                "{at}: field `seed`: runs.csv says {} (run.seed {}), the file's run.seed is {}",
                l.seed,
                l.seed >> 1,
                f.run.seed
            );
        }
        let names = self.plant.parameter_names();
        let values = self.plant.parameters();
        for (k, v) in &l.drawn {
            let actual = match k.strip_prefix("plant.") {
                Some(name) => names.iter().position(|n| n == name).map(|i| values[i]),
                None => k
                    .strip_prefix("x0_")
                    .and_then(|i| i.parse::<usize>().ok())
                    .and_then(|i| f.run.x0.get(i.wrapping_sub(1)).copied()),
            };
            if actual.map(f64::to_bits) != Some(v.to_bits()) {
                bail!(
                    "{at}: field `{k}`: runs.csv says {v:?}, the file holds {}",
                    actual.map_or_else(|| "none".to_string(), |a| format!("{a:?}"))
                );
            }
        }
        let own = self.to_toml()?;
        for (k, v) in &l.varied {
            let same = toml::Table::try_from(f).ok().is_some_and(|mut t| {
                crate::scenario::set_path(
                    &mut t,
                    k,
                    crate::scenario::integral(crate::scenario::cli_value(v)),
                )
                .is_ok()
                    && toml::Value::Table(t)
                        .try_into::<PlantScenarioFile>()
                        .ok()
                        .and_then(|back| toml::to_string(&back).ok())
                        .is_some_and(|text| text == own)
            });
            if !same {
                bail!("{at}: field `{k}`: runs.csv says `{v}`, which is not the file's value");
            }
        }
        Ok(())
    }
}
