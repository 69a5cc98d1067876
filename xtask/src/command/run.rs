//! `cargo xtask run SCENARIO`: one scenario file ([`experiment::scenario`]) run with a progress
//! bar, its one-line summary on stdout and its exit code.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use experiment::output::scenario_output_dir;
use experiment::reproduce::run_scenario;
use experiment::scenario::{load_with_sets, run_summary, scenario_text};
use indicatif::ProgressBar;

/// Options of `cargo xtask run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The scenario file, or the name of an embedded one (`pp`, `otcp`, `pp-paper`, …); a
    /// bare embedded name always means the embedded file (`./pp` names a file `pp`).
    pub scenario: String,
    /// Output root: the run writes `DIR/<name>/` (default: the file's `output.dir`, relative
    /// to the file's folder, else `target/scenarios`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a value before the run: `--set controller.law.k_c=5` (repeatable; dotted key,
    /// array elements 1-based).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Also write the controller's settings, W0 and the run's final weights for
    /// prescribed-embedded (docs/EMBEDDED.md): one number per line, or a C header when FILE
    /// ends in `.h`. Checked before the run.
    #[arg(long = "export-embedded", value_name = "FILE")]
    pub export_embedded: Option<PathBuf>,
    /// Take the scenario file's `[output] dir` as written (relative to the working directory,
    /// absolute, or with `..`); without it the value must name a folder below the scenario
    /// file's own (the working directory for an embedded scenario).
    #[arg(long)]
    pub allow_output_dir_anywhere: bool,
}

/// Entry point of `cargo xtask run`.
///
/// # Errors
/// Any [`experiment::scenario::ScenarioError`] (before anything is written), simulation and I/O errors.
pub fn run_command(args: &RunArgs) -> Result<crate::Finished> {
    let (text, file) = scenario_text(&args.scenario)?;
    if experiment::plant::has_plant_kind(&text) {
        return run_plant(args, &text, &file);
    }
    let (_, scenario) = load_with_sets(&text, &file, &args.set)?;
    let out = output_root(args, &file, scenario.file().output.dir.as_ref())?;
    if args.export_embedded.is_some() {
        super::embedded_export::settings(&scenario, None)?;
    }
    let pb = ProgressBar::new((scenario.sim_settings().horizon * 10.0).round() as u64);
    let pb = super::Bar::new(pb, super::SIMULATION).handle();
    pb.set_prefix(scenario.name().to_string());
    let o = run_scenario(&scenario, &out, &pb)?;
    let record = one_run(&o)?;
    crate::say_line(&run_summary(&o.name, record));
    crate::say_line(&format!("wrote {}", out.join(&o.name).display()));
    if let Some(path) = &args.export_embedded {
        super::embedded_export::export_run(&scenario, record, path)?;
        crate::say_line(&format!("wrote {}", path.display()));
    }
    Ok(crate::Finished::of([record.metrics.status]))
}

/// The record of a run's output (a scenario's run has one).
fn one_run(o: &experiment::reproduce::SuiteOutput) -> Result<&experiment::record::RunRecord> {
    o.run()
        .with_context(|| format!("{}: a scenario's run has one record", o.name))
}

/// The output root of a run: `--out`, else the file's `[output] dir` (confined to the file's
/// folder unless `--allow-output-dir-anywhere`), else `target/scenarios`.
fn output_root(args: &RunArgs, file: &str, dir: Option<&String>) -> Result<PathBuf> {
    Ok(match (&args.out, dir) {
        (Some(out), _) => out.clone(),
        (None, Some(dir)) => {
            // A scenario file is confined to its own folder: a stranger's file must not pick
            // where the runner writes.
            let file = (file == args.scenario).then(|| Path::new(&args.scenario));
            let out = scenario_output_dir(dir, file, args.allow_output_dir_anywhere).with_context(
                || format!("{file_name}: `[output] dir`", file_name = args.scenario),
            )?;
            crate::say_line(&format!(
                "output root {} (the scenario's `[output] dir`)",
                out.display()
            ));
            out
        }
        (None, None) => PathBuf::from("target/scenarios"),
    })
}

/// `cargo xtask run` of a scenario whose `[plant]` names a `kind` ([`experiment::plant`]).
fn run_plant(args: &RunArgs, text: &str, file: &str) -> Result<crate::Finished> {
    if args.export_embedded.is_some() {
        anyhow::bail!(
            "--export-embedded: prescribed-embedded runs the paper's arm; `{}` is a plant scenario",
            args.scenario
        );
    }
    let text = experiment::scenario::apply_sets(text, file, &args.set)?;
    let scenario = experiment::plant::PlantScenario::load_str(&text, file)?;
    let out = output_root(args, file, scenario.file.output.dir.as_ref())?;
    let pb = ProgressBar::new((scenario.file.run.horizon * 10.0).round() as u64);
    let pb = super::Bar::new(pb, super::SIMULATION).handle();
    pb.set_prefix(scenario.name().to_string());
    let o = experiment::plant::run_plant_scenario(&scenario, &out, &pb)?;
    let record = one_run(&o)?;
    crate::say_line(&run_summary(&o.name, record));
    crate::say_line(&format!("wrote {}", out.join(&o.name).display()));
    Ok(crate::Finished::of([record.metrics.status]))
}
