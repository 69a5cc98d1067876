//! Runs and sweeps in memory: the code path of `cargo xtask run` and `sweep` up to the point
//! where they write files, for callers that want the results as values (the Python package).
//! The record is the one `metrics.json` holds and the trace the rows of `trace.csv`,
//! computed by the same functions ([`crate::reproduce::simulate_loop`],
//! [`crate::sweep::prepare`], [`crate::sweep::run_all`]), so the numbers are bit-identical to
//! the files of the command line (only `wall_time_s` differs from run to run).

use std::time::Instant;

use anyhow::{Context, Result};

use crate::progress::ProgressBar;
use crate::record::RunRecord;
use crate::reproduce::simulate_loop;
use crate::scenario::{Scenario, ScenarioLoop};

/// A finished run: the `metrics.json` record and the simulator's run (trace rows, sizes).
pub struct MemoryRun {
    /// The `metrics.json` record, as `cargo xtask run` writes it.
    pub record: RunRecord,
    /// The run (its `trace` holds the rows of `trace.csv`).
    pub run: sim::Run,
    /// The notes of the run (the basis pre-flight's warnings, …), each once, not printed.
    pub notes: Vec<String>,
}

/// Runs a checked scenario without writing anything: what [`crate::reproduce::run_scenario`]
/// computes before it writes `DIR/<name>/`.
///
/// # Errors
/// Hard errors of the simulation (numerical events are outcomes in the metrics).
pub fn run(s: &Scenario) -> Result<MemoryRun> {
    let (pb, notes) = ProgressBar::collecting();
    let mut r = run_with(s, &pb)?;
    r.notes = notes.take();
    Ok(r)
}

/// [`run`], reporting to `pb`: the simulated time (in tenths of a second, as the command
/// line's bar) and the notes, which go to `pb` instead of [`MemoryRun::notes`] (left empty).
///
/// # Errors
/// As [`run`].
pub fn run_with(s: &Scenario, pb: &ProgressBar) -> Result<MemoryRun> {
    let start = Instant::now();
    let config = s.run_config()?;
    // The pre-flight first: it reads the controller the check built, which the run then takes.
    let preflight = crate::scenario::basis_preflight_reported(s, pb);
    let cl = s
        .closed_loop()
        .with_context(|| format!("{}: building the controller", s.source()))?;
    let (x0, settings, devs) = (s.x0(), s.sim_settings(), s.deviations());
    // One closed loop of whichever kind, with the same arguments (the simulator is generic:
    // one monomorphised run per kind of loop).
    macro_rules! run_on {
        ($cl:ident) => {
            simulate_loop(
                s.name(),
                s.plant(),
                &mut $cl,
                &x0,
                settings,
                config,
                devs,
                start,
                pb,
            )?
        };
    }
    let (run, mut record) = match cl {
        ScenarioLoop::Learned(mut cl) => run_on!(cl),
        ScenarioLoop::Ppc(mut cl) => run_on!(cl),
        ScenarioLoop::Fixed(mut cl) => run_on!(cl),
        ScenarioLoop::Nmpc(mut cl) => {
            let (run, mut record) = run_on!(cl);
            record.nmpc = Some(cl.summary());
            (run, record)
        }
        ScenarioLoop::NmpcIdentified(mut cl) => {
            let (run, mut record) = run_on!(cl);
            record.identification = Some(cl.summary());
            record.nmpc = Some(cl.inner().summary());
            (run, record)
        }
        ScenarioLoop::Cbf(mut cl) => {
            let (run, mut record) = run_on!(cl);
            record.cbf = Some(cl.summary());
            (run, record)
        }
        ScenarioLoop::Identified(mut cl) => {
            let (run, mut record) = run_on!(cl);
            record.identification = Some(cl.summary());
            (run, record)
        }
    };
    crate::scenario::add_learning_checks(s, &mut record, preflight.as_ref(), pb)?;
    Ok(MemoryRun {
        record,
        run,
        notes: Vec::new(),
    })
}

/// Runs a checked scenario and writes `out/<name>/` with the function of `cargo xtask run
/// --out OUT` (without its progress bar), with its notes (each once, not printed).
///
/// # Errors
/// As [`crate::reproduce::run_scenario`].
pub fn run_to(
    s: &Scenario,
    out: &std::path::Path,
) -> Result<(crate::reproduce::SuiteOutput, Vec<String>)> {
    let (pb, notes) = ProgressBar::collecting();
    let o = crate::reproduce::run_scenario(s, out, &pb)?;
    Ok((o, notes.take()))
}

/// Reads a scenario (an embedded name, a path, or TOML text) and applies `--set` overrides,
/// exactly as `cargo xtask run SCENARIO --set …` does. Text is recognised by a line break or
/// an `=`, which neither a name nor a sensible path holds; its messages name `<text>`.
///
/// # Errors
/// [`crate::scenario::ScenarioError`] (in the chain) for a bad scenario or override.
pub fn load(scenario: &str, sets: &[String]) -> Result<Scenario> {
    let (text, file) = if scenario.contains(['\n', '=']) {
        (scenario.to_string(), "<text>".to_string())
    } else {
        crate::scenario::scenario_text(scenario)?
    };
    let (_, s) = crate::scenario::load_with_sets(&text, &file, sets)?;
    Ok(s)
}

/// The `sweep.csv` text of a sweep, run without writing anything (as `cargo xtask sweep`
/// computes it before it writes its folder), with the notes of its runs (each text once, not
/// printed).
///
/// # Errors
/// As [`crate::sweep::prepare`] and [`crate::sweep::run_all`].
pub fn sweep_csv(args: &crate::sweep::Args) -> Result<(String, Vec<String>)> {
    let (pb, notes) = ProgressBar::collecting();
    let prepared = crate::sweep::prepare(args, &pb)?;
    let results = crate::sweep::run_all(&prepared.runs, &pb)?;
    Ok((crate::sweep::csv(&results), notes.take()))
}
