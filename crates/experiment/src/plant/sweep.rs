//! `cargo xtask sweep` for a plant scenario: the `--vary` grid and the Monte Carlo draws of the
//! TRUE plant's parameters by name (the model stays nominal), run on rayon's pool, written as
//! the arm's sweeps are (`sweep.csv`, `summary.json`, `SUMMARY.md`, figures).

use std::path::PathBuf;

use anyhow::{bail, Result};

use super::file::{PlantScenario, PlantScenarioFile};
use crate::gather::{Emitted, Listed};
use crate::progress::ProgressBar;
use crate::runs::{RunResult, Vary};
use crate::sweep::engine::{self, Draw, Origin, Perturbation, Planned, Sweepable};
use crate::sweep::{parse_vary, Args, Summary};

/// One run of a plant sweep, checked ([`crate::sweep::engine::Planned`]).
pub type PlannedPlantRun = Planned<PlantScenario>;

impl Sweepable for PlantScenario {
    type File = PlantScenarioFile;

    fn name(&self) -> &str {
        PlantScenario::name(self)
    }
    fn file(&self) -> &Self::File {
        &self.file
    }
    fn horizon_s(&self) -> f64 {
        self.file.run.horizon
    }
    /// Every parameter of the true plant in its kind's order, by name (`plant.<name>`), and
    /// every state of `x0`.
    fn perturbation(&self) -> Option<Perturbation> {
        let mc = self.monte_carlo.as_ref()?;
        let x0 = &self.file.run.x0;
        Some(Perturbation {
            names: self
                .plant
                .parameter_names()
                .iter()
                .map(|n| format!("plant.{n}"))
                .collect(),
            nominal: self.plant.parameters(),
            spreads: mc.spreads.iter().map(|s| s * mc.scale).collect(),
            x0: x0.clone(),
            x0_rel: (0..x0.len())
                .map(|i| mc.scale * mc.x0.get(i).copied().unwrap_or(0.0))
                .collect(),
            x0_abs: (0..x0.len())
                .map(|i| mc.scale * mc.x0_abs.get(i).copied().unwrap_or(0.0))
                .collect(),
        })
    }
    /// On the file's table, as `--set` is (a `model.<name>` in a file without `[model]`
    /// starts the model from `[plant]`).
    fn grid_point(&self, text: &str, source: &str, picks: &[(&Vary, usize)]) -> Result<Self::File> {
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| anyhow::anyhow!("{source}: {}", e.message()))?;
        for (v, i) in picks {
            crate::scenario::model_from_plant(&mut table, &v.key);
            crate::scenario::set_path(&mut table, &v.key, v.values[*i].clone())
                .map_err(|e| anyhow::anyhow!("--vary {}: {e}", v.key))?;
        }
        let point_text = toml::to_string(&table)?;
        let mut file = PlantScenario::load_str(&point_text, source)?.file;
        for (v, _) in picks {
            file.deviations.insert(
                v.key.clone(),
                format!("varied by the sweep (`--vary {}`)", v.key),
            );
        }
        Ok(file)
    }
    /// The true plant from the drawn parameters (its `input_limit` kept), `[model]` pinned
    /// to the nominal model.
    fn apply_draw(&self, file: &mut Self::File, draw: &Draw, seed: u64) -> Result<()> {
        file.model = Some(self.model.to_table());
        let plant = self
            .plant
            .with_parameters(&draw.parameters)
            .map_err(|m| anyhow::anyhow!("the Monte Carlo draw of seed {seed}: {m}"))?;
        file.plant = plant.to_table();
        if let Some(limit) = self.file.plant.get("input_limit") {
            file.plant.insert("input_limit".into(), limit.clone());
        }
        file.run.x0.clone_from(&draw.x0);
        file.run.seed = seed >> 1;
        let why = format!("drawn by the Monte Carlo of the sweep (run seed {seed})");
        file.deviations.insert("plant".into(), why.clone());
        file.deviations.insert("run.x0".into(), why);
        file.deviations.insert(
            "model".into(),
            "pinned to the nominal model by the Monte Carlo: the controller keeps the nominal values"
                .into(),
        );
        Ok(())
    }
    fn rename(file: &mut Self::File, name: &str) {
        file.name = name.to_string();
    }
    fn check_point(file: Self::File, source: &str) -> Result<Self> {
        Ok(PlantScenario::new(file, source)?)
    }
    fn check_run(file: Self::File, name: &str, _: &Origin<'_>) -> Result<Self> {
        Ok(PlantScenario::new(file, name)?)
    }
    fn to_toml(&self) -> Result<String> {
        PlantScenario::to_toml(self)
    }
    fn simulate(&self) -> Result<(sim::Metrics, f64)> {
        let r = super::run::simulate(self, |_: f64| {})?;
        Ok((r.run.metrics, r.record.wall_time_s))
    }
}

/// The Monte Carlo draw of run `seed` ([`Perturbation::draw`] of the nominal's
/// [`Sweepable::perturbation`]): every parameter of the true plant in its kind's order, then
/// `x0`; `[model]` is pinned to the nominal model.
///
/// # Errors
/// No `[monte_carlo]` table; a drawn plant its kind refuses (e.g. a mass matrix that is not
/// positive definite), named.
pub fn perturb(
    nominal: &PlantScenario,
    seed: u64,
) -> Result<(PlantScenarioFile, Vec<(String, f64)>)> {
    let Some(p) = nominal.perturbation() else {
        bail!(
            "{}: --monte-carlo needs a [monte_carlo] table of spreads",
            nominal.source
        );
    };
    let mut file = nominal.file.clone();
    let d = p.draw(seed);
    nominal.apply_draw(&mut file, &d, seed)?;
    Ok((file, p.columns(&d)))
}

/// Plans every run of a plant sweep (the grid of `varies` × `monte_carlo` draws), each
/// checked ([`crate::sweep::engine::plan`]); nothing is run or written.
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
    let base = PlantScenario::load_str(text, file)?;
    engine::plan(
        &base,
        text,
        file,
        varies,
        monte_carlo,
        seed,
        &ProgressBar::hidden(),
    )
}

/// Runs one planned run in memory: its row of `sweep.csv`.
///
/// # Errors
/// Hard errors of the simulation (numerical events are outcomes in the row).
pub fn run_one(p: &PlannedPlantRun) -> Result<RunResult> {
    engine::run_one(p)
}

/// Reads, edits (`--set`, `--horizon`) and plans a sweep of a plant scenario; nothing is run
/// or written.
///
/// # Errors
/// A malformed or contradicting option, an invalid scenario or run.
pub fn prepare(args: &Args, text: &str, file: &str) -> Result<engine::Prepared<PlantScenario>> {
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
    Ok(engine::Prepared {
        runs,
        base,
        varies,
        horizon,
    })
}

/// Runs a sweep of a plant scenario (`args.scenario`'s text has a plant `kind`) and writes its
/// folder as [`crate::sweep::sweep`] does; `--emit` writes one scenario file per run instead.
///
/// # Errors
/// An invalid scenario or sweep (before anything is written), simulation and I/O errors.
pub fn sweep(args: &Args, text: &str, file: &str, pb: &ProgressBar) -> Result<(Summary, PathBuf)> {
    engine::execute(args, prepare(args, text, file)?, pb)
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
