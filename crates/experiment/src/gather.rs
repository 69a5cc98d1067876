//! `cargo xtask gather DIR`: the second half of `cargo xtask sweep --emit DIR`. A batch engine
//! (a Slurm job array, GNU parallel) has run the emitted scenario files with `xtask run FILE
//! --out DIR/results`; gather reads each run's `metrics.json` back into the files a sweep
//! writes (`sweep.csv`, `summary.json`, `SUMMARY.md`, figures), with the runs that are missing
//! or did not complete named.
//!
//! It refuses, before writing anything, a folder whose `runs.csv` does not match its files (a
//! listed file absent, a scenario file not listed, a file whose run name is not its own) and a
//! result that is not the run of its file (its `config.scenario` differs from the emitted
//! scenario: a stale result of an earlier `--emit`).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};

use crate::record::RunRecord;
use crate::scenario;
use crate::sweep::{self, RunResult, Vary};

/// Options of `cargo xtask gather`.
#[derive(Debug, Clone)]
pub struct Args {
    /// The folder written by `cargo xtask sweep … --emit DIR` (its `runs.csv` and scenario
    /// files).
    pub dir: PathBuf,
    /// Where the runs wrote their folders (`xtask run FILE --out RESULTS`; default
    /// `DIR/results`).
    pub results: Option<PathBuf>,
    /// Output folder of sweep.csv, summary.json, SUMMARY.md and the figures (default
    /// `DIR/sweep`).
    pub out: Option<PathBuf>,
}

/// The drawn columns of `runs.csv` when the sweep had `--monte-carlo` (in this order, last).
const DRAWN: [&str; 11] = [
    "p1", "p2", "p3", "fd1", "fd2", "fs1", "fs2", "x0_1", "x0_2", "x0_3", "x0_4",
];

/// One row of `runs.csv`.
#[derive(Debug, Clone)]
pub struct Listed {
    /// 1-based run number.
    pub run: usize,
    /// The run's seed.
    pub seed: u64,
    /// The scenario file's name (`<name>.toml`).
    pub file: String,
    /// `(key, value)` of the varied keys, as written.
    pub varied: Vec<(String, String)>,
    /// `(name, value)` of the drawn quantities.
    pub drawn: Vec<(String, f64)>,
}

impl Listed {
    /// The run's name (its file without `.toml`, its result folder).
    #[must_use]
    pub fn name(&self) -> &str {
        self.file.strip_suffix(".toml").unwrap_or(&self.file)
    }
}

/// What gather found.
#[derive(Debug, Clone)]
pub struct Gathered {
    /// The summary of the runs that finished (as `summary.json` of a sweep).
    pub summary: sweep::Summary,
    /// The finished runs, in run order.
    pub results: Vec<RunResult>,
    /// Runs listed in `runs.csv` without a `metrics.json`: `(run, name)`.
    pub missing: Vec<(usize, String)>,
    /// Finished runs whose status is not `completed`: `(run, name, status)`.
    pub failed: Vec<(usize, String, sim::Status)>,
    /// The folder written.
    pub out: PathBuf,
}

/// Splits one CSV line (fields quoted with `"` where they hold `,` or `"`, as `sweep` writes
/// them).
#[doc(hidden)]
pub fn split_csv(line: &str) -> Vec<String> {
    let mut fields = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => fields.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    fields.push(cur);
    fields
}

/// Reads `runs.csv`.
///
/// # Errors
/// A missing or malformed manifest.
pub fn read_manifest(dir: &Path) -> Result<Vec<Listed>> {
    let drawn: Vec<String> = DRAWN.iter().map(|s| (*s).to_string()).collect();
    read_manifest_drawn(dir, &drawn)
}

/// [`read_manifest`] with `drawn` the names of the drawn columns a Monte Carlo sweep writes
/// last (the arm's [`DRAWN`], or a plant scenario's `plant.<name>…, x0_1…`).
///
/// # Errors
/// A missing or malformed manifest.
pub(crate) fn read_manifest_drawn(dir: &Path, drawn_names: &[String]) -> Result<Vec<Listed>> {
    let path = dir.join("runs.csv");
    if !dir.is_dir() {
        bail!(
            "{}: not a folder of `cargo xtask sweep --emit` ({})",
            dir.display(),
            match std::fs::metadata(dir) {
                Ok(_) => "is a file, not a folder".to_string(),
                Err(e) => crate::limits::io_message(&e),
            }
        );
    }
    if std::fs::symlink_metadata(&path).is_err() {
        bail!(
            "{}: not a folder of `cargo xtask sweep --emit` (no runs.csv)",
            dir.display()
        );
    }
    let text = crate::limits::read_text(&path, crate::limits::MAX_BATCH_FILE_BYTES)
        .map_err(|m| anyhow::anyhow!("{}: {m}", path.display()))?;
    let mut lines = text.lines();
    let header = split_csv(lines.next().unwrap_or_default());
    if header.len() < 3 || header[..3] != ["run", "seed", "file"] {
        bail!(
            "{}: the header must start with run,seed,file",
            path.display()
        );
    }
    let rest = &header[3..];
    let n_drawn = if !drawn_names.is_empty() && rest.ends_with(drawn_names) {
        drawn_names.len()
    } else {
        0
    };
    let (varied_keys, drawn_keys) = rest.split_at(rest.len() - n_drawn);
    let mut listed = Vec::new();
    for (i, line) in lines.enumerate() {
        let at = || format!("{}:{}", path.display(), i + 2);
        let f = split_csv(line);
        if f.len() != header.len() {
            bail!(
                "{}: {} fields, the header has {}",
                at(),
                f.len(),
                header.len()
            );
        }
        let run: usize = f[0].parse().with_context(|| format!("{}: run", at()))?;
        if run != i + 1 {
            bail!("{}: run {run} where run {} was expected", at(), i + 1);
        }
        let drawn = drawn_keys
            .iter()
            .zip(&f[3 + varied_keys.len()..])
            .map(|(k, v)| {
                v.parse::<f64>()
                    .map(|x| (k.clone(), x))
                    .with_context(|| format!("{}: {k} = `{v}` is not a number", at()))
            })
            .collect::<Result<_>>()?;
        listed.push(Listed {
            run,
            seed: f[1].parse().with_context(|| format!("{}: seed", at()))?,
            file: f[2].clone(),
            varied: varied_keys
                .iter()
                .cloned()
                .zip(f[3..].iter().cloned())
                .collect(),
            drawn,
        });
    }
    if listed.is_empty() {
        bail!("{}: lists no run", path.display());
    }
    Ok(listed)
}

/// What gather needs of an emitted run's scenario: the arm's [`scenario::Scenario`] or a
/// plant scenario ([`crate::plant::PlantScenario`]).
pub(crate) trait Emitted: Sized {
    /// Reads and checks the file.
    fn load(text: &str, source: &str) -> Result<Self>;
    /// The run's name.
    fn run_name(&self) -> &str;
    /// The text the run records as `config.scenario`.
    fn scenario_toml(&self) -> Result<String>;
    /// The horizon (s).
    fn horizon_s(&self) -> f64;
    /// Checks the row's seed, drawn and varied values against the file (`at` names the row).
    fn check_values(&self, at: &str, l: &Listed) -> Result<()>;
}

impl Emitted for scenario::Scenario {
    fn load(text: &str, source: &str) -> Result<Self> {
        Ok(scenario::load_str(text, source)?)
    }
    fn run_name(&self) -> &str {
        self.name()
    }
    fn scenario_toml(&self) -> Result<String> {
        self.to_toml()
    }
    fn horizon_s(&self) -> f64 {
        self.sim_settings().horizon
    }
    fn check_values(&self, at: &str, l: &Listed) -> Result<()> {
        check_arm_values(at, l, self)
    }
}

/// Checks that `runs.csv` and the scenario files of `dir` agree; returns each listed run's
/// checked scenario.
fn check_files<S: Emitted>(dir: &Path, listed: &[Listed]) -> Result<Vec<S>> {
    let mut on_disk = BTreeSet::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if entry.file_type()?.is_file() && name.ends_with(".toml") {
            on_disk.insert(name);
        }
    }
    let names: BTreeSet<String> = listed.iter().map(|l| l.file.clone()).collect();
    let absent: Vec<&String> = names.difference(&on_disk).collect();
    let unlisted: Vec<&String> = on_disk.difference(&names).collect();
    if !absent.is_empty() || !unlisted.is_empty() || names.len() != listed.len() {
        bail!(
            "{}: runs.csv does not match the folder's files (listed but absent: {absent:?}; present but not listed: {unlisted:?}; listed twice: {}); gather refuses a folder it cannot trust, emit it again",
            dir.display(),
            listed.len() - names.len()
        );
    }
    listed
        .iter()
        .map(|l| {
            let path = dir.join(&l.file);
            let text = crate::limits::read_text(&path, crate::limits::MAX_BATCH_FILE_BYTES)
                .map_err(|m| anyhow::anyhow!("{}: {m}", path.display()))?;
            let s = S::load(&text, &path.display().to_string())?;
            check_row_of(&dir.join("runs.csv"), l, &s, &text)?;
            Ok(s)
        })
        .collect()
}

/// Checks one row of `runs.csv` against the scenario file it names: the file is its run's
/// (`<name>-<run>.toml`, named so inside), and the seed, the varied values and the drawn
/// values of the row are the file's own (a row edited or swapped with another would pair one
/// run's inputs with another's results in `sweep.csv`).
///
/// # Errors
/// A message naming the row (its line of `runs.csv`), the field and both values.
pub fn check_row(manifest: &Path, l: &Listed, s: &scenario::Scenario, text: &str) -> Result<()> {
    check_row_of(manifest, l, s, text)
}

/// [`check_row`] for either kind of scenario.
fn check_row_of<S: Emitted>(manifest: &Path, l: &Listed, s: &S, text: &str) -> Result<()> {
    let at = format!(
        "{}:{} (run {}, `{}`)",
        manifest.display(),
        l.run + 1,
        l.run,
        l.file
    );
    if s.run_name() != l.name() {
        bail!(
            "{at}: the file holds the scenario named `{}`, not `{}`",
            s.run_name(),
            l.name()
        );
    }
    let number = l
        .name()
        .rsplit_once('-')
        .and_then(|(_, n)| n.parse::<usize>().ok());
    if number != Some(l.run) {
        bail!(
            "{at}: field `file`: `{}` is not the file of run {} (an emitted run `<name>-<run>` is numbered by its run)",
            l.file,
            l.run
        );
    }
    // The header `--emit` writes: `# Run N of `…` (seed S).`
    let header = text.lines().next().unwrap_or_default();
    let header_run = header
        .strip_prefix("# Run ")
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse::<usize>().ok());
    let header_seed = header
        .rsplit_once("(seed ")
        .and_then(|(_, r)| r.strip_suffix(")."))
        .and_then(|n| n.parse::<u64>().ok());
    if header_run.is_some_and(|r| r != l.run) {
        bail!(
            "{at}: field `run`: the file's header says run {}",
            header_run.unwrap_or_default()
        );
    }
    if header_seed.is_some_and(|x| x != l.seed) {
        bail!(
            "{at}: field `seed`: runs.csv says {}, the file's header {}",
            l.seed,
            header_seed.unwrap_or_default()
        );
    }
    s.check_values(&at, l)
}

/// The arm's part of [`check_row`]: the seed, the drawn parameters and the varied values.
fn check_arm_values(at: &str, l: &Listed, s: &scenario::Scenario) -> Result<()> {
    let f = s.file();
    if !l.drawn.is_empty() && f.run.seed != l.seed >> 1 {
        bail!(
            "{at}: field `seed`: runs.csv says {} (run.seed {}), the file's run.seed is {}",
            l.seed,
            l.seed >> 1,
            f.run.seed
        );
    }
    let p = f.plant;
    for (k, v) in &l.drawn {
        let actual = match k.as_str() {
            "p1" => Some(p.p1),
            "p2" => Some(p.p2),
            "p3" => Some(p.p3),
            "fd1" => Some(p.fd1),
            "fd2" => Some(p.fd2),
            "fs1" => Some(p.fs1),
            "fs2" => Some(p.fs2),
            x => x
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
    let own = s.to_toml()?;
    for (k, v) in &l.varied {
        let mut copy = f.clone();
        let same = copy
            .set(k, scenario::integral(scenario::cli_value(v)))
            .is_ok()
            && toml::to_string(&copy).is_ok_and(|t| t == own);
        if !same {
            bail!("{at}: field `{k}`: runs.csv says `{v}`, which is not the file's value");
        }
    }
    Ok(())
}

/// The sweep row of a finished run, from its `metrics.json` object (read into a
/// [`RunRecord`] first; see [`result_from_record`]).
///
/// # Errors
/// An object that is not a run's `metrics.json`: the first key that is missing or of the
/// wrong type, named.
pub fn result_from_metrics(
    run: usize,
    seed: u64,
    varied: Vec<(String, String)>,
    drawn: Vec<(String, f64)>,
    m: &Value,
) -> crate::Result<RunResult> {
    let record = RunRecord::from_json(m.clone())?;
    Ok(result_from_record(run, seed, varied, drawn, &record))
}

/// The sweep row of a finished run, from its record (the numbers [`sweep::run_one`] takes
/// from the simulator's metrics, and the run's wall time).
#[must_use]
pub fn result_from_record(
    run: usize,
    seed: u64,
    varied: Vec<(String, String)>,
    drawn: Vec<(String, f64)>,
    m: &RunRecord,
) -> RunResult {
    let metrics = &m.metrics;
    // Non-finite ratios are null in JSON; run_one skips them too.
    let largest = metrics
        .max_funnel_ratio
        .iter()
        .copied()
        .enumerate()
        .filter(|(_, x)| x.is_finite())
        .max_by(|a, b| a.1.total_cmp(&b.1));
    RunResult {
        run,
        seed,
        varied,
        drawn,
        status: metrics.status,
        t_end_s: metrics.t_end_s,
        first_violation_time_s: metrics.first_violation_time_s,
        max_funnel_ratio: largest.map(|(_, v)| v),
        max_funnel_index: largest.map(|(i, _)| i + 1),
        settling_1e_2_s: metrics.settling_time_s.below_1e_2,
        settling_1e_3_s: metrics.settling_time_s.below_1e_3,
        cost_integral: metrics.cost_integral,
        comparison_cost_integral: metrics.comparison_cost_integral,
        wall_time_s: m.wall_time_s,
    }
}

/// Reads a run's `metrics.json` (within the batch files' size limit) into its record.
///
/// # Errors
/// I/O errors; a file that is not a run's `metrics.json`, naming the file and the first key
/// that is missing or of the wrong type.
pub fn read_result(path: &Path) -> crate::Result<RunRecord> {
    let text =
        crate::limits::read_text(path, crate::limits::MAX_BATCH_FILE_BYTES).map_err(|message| {
            crate::Error::File {
                path: path.to_path_buf(),
                message,
            }
        })?;
    serde_json::from_str(&text)
        .map_err(|e| crate::Error::json(format!("{}: not a run's metrics.json", path.display()), e))
}

/// The `--vary` options of the listed runs (their keys, and their values in order of first
/// appearance), for the `funnel_keeping` figure.
fn varies_of(listed: &[Listed]) -> Vec<Vary> {
    let Some(first) = listed.first() else {
        return Vec::new();
    };
    (0..first.varied.len())
        .map(|k| {
            let mut values: Vec<String> = Vec::new();
            for l in listed {
                if !values.contains(&l.varied[k].1) {
                    values.push(l.varied[k].1.clone());
                }
            }
            Vary {
                key: first.varied[k].0.clone(),
                values: values.into_iter().map(toml::Value::String).collect(),
            }
        })
        .collect()
}

/// The command of the sweep, from the header comment of an emitted file (`# Run 1 of
/// `cargo xtask sweep …` (seed …).`).
fn command_of(dir: &Path, l: &Listed) -> String {
    crate::limits::read_text(&dir.join(&l.file), crate::limits::MAX_BATCH_FILE_BYTES)
        .ok()
        .and_then(|t| {
            let first = t.lines().next()?.to_string();
            let (_, rest) = first.split_once('`')?;
            let (cmd, _) = rest.split_once('`')?;
            Some(cmd.to_string())
        })
        .unwrap_or_else(|| format!("cargo xtask sweep … --emit {}", dir.display()))
}

/// Gathers the finished runs of an `--emit` folder into a sweep's files.
///
/// # Errors
/// A folder whose `runs.csv` does not match its files, a result that is not its file's run, an
/// unreadable `metrics.json`, I/O errors (nothing is written before every check passed).
pub fn gather(args: &Args) -> Result<Gathered> {
    let dir = &args.dir;
    let listed = read_manifest(dir)?;
    // A plant scenario's batch (`[plant] kind`): its drawn columns are its kind's names.
    let first = dir.join(&listed[0].file);
    if let Ok(text) = crate::limits::read_text(&first, crate::limits::MAX_BATCH_FILE_BYTES) {
        if crate::plant::has_plant_kind(&text) {
            let s = crate::plant::PlantScenario::load_str(&text, &first.display().to_string())?;
            let drawn = crate::plant::drawn_names(&s);
            let listed = read_manifest_drawn(dir, &drawn)?;
            return gather_as::<crate::plant::PlantScenario>(args, listed);
        }
    }
    gather_as::<scenario::Scenario>(args, listed)
}

/// [`gather`] of runs whose files are scenarios of type `S`.
fn gather_as<S: Emitted>(args: &Args, listed: Vec<Listed>) -> Result<Gathered> {
    let dir = &args.dir;
    let scenarios: Vec<S> = check_files(dir, &listed)?;
    let results_dir = args.results.clone().unwrap_or_else(|| dir.join("results"));
    if results_dir.exists() && !results_dir.is_dir() {
        bail!(
            "{}: is a file, not a folder of results (`xtask run FILE --out {}` writes one folder per run there)",
            results_dir.display(),
            results_dir.display()
        );
    }
    let mut results = Vec::new();
    let mut missing = Vec::new();
    for (l, s) in listed.iter().zip(&scenarios) {
        let path = results_dir.join(l.name()).join("metrics.json");
        if !path.is_file() {
            missing.push((l.run, l.name().to_string()));
            continue;
        }
        let m = read_result(&path)?;
        if m.scenario_text() != Some(s.scenario_toml()?.as_str()) {
            bail!(
                "{} is not the result of {} (its config.scenario differs: a result of another --emit?); remove it or rerun the file",
                path.display(),
                dir.join(&l.file).display()
            );
        }
        results.push(result_from_record(
            l.run,
            l.seed,
            l.varied.clone(),
            l.drawn.clone(),
            &m,
        ));
    }
    let failed: Vec<(usize, String, sim::Status)> = results
        .iter()
        .filter(|r| !r.status.is_completed())
        .map(|r| {
            let name = listed[r.run - 1].name().to_string();
            (r.run, name, r.status)
        })
        .collect();

    let first = &scenarios[0];
    let base = first
        .run_name()
        .rsplit_once('-')
        .map_or(first.run_name(), |(b, _)| b)
        .to_string();
    let cpu: f64 = results.iter().map(|r| r.wall_time_s).sum();
    // The runs ran as separate jobs: the sweep's wall time is not known here; the sum of the
    // runs' own wall times stands in for it.
    let summary = sweep::summarise(
        &base,
        &command_of(dir, &listed[0]),
        &results,
        first.horizon_s(),
        cpu,
    );

    let out = args.out.clone().unwrap_or_else(|| dir.join("sweep"));
    // The output may not replace what is read: the emit folder (its default `sweep/` is
    // inside it) and the runs' results (not even a folder inside them).
    crate::output::refuse_overlap(&out, dir, "the emit folder", true)?;
    crate::output::refuse_overlap(&out, &results_dir, "the runs' results folder", false)?;
    let staged = crate::output::Staged::begin(&out, crate::output::Kind::Gather)?;
    let stage = staged.path();
    let mut summary = summary;
    summary.figures = crate::figures::renderer().sweep(stage, &results, &varies_of(&listed))?;
    sim::write_bytes_atomic(stage.join("sweep.csv"), sweep::csv(&results).as_bytes())?;
    let mut json = serde_json::to_value(&summary)?;
    if let Some(obj) = json.as_object_mut() {
        obj.insert("gathered_from".into(), json!(dir.display().to_string()));
        obj.insert("listed".into(), json!(listed.len()));
        obj.insert(
            "missing".into(),
            json!(missing
                .iter()
                .map(|(run, name)| json!({"run": run, "name": name}))
                .collect::<Vec<_>>()),
        );
        obj.insert(
            "failed".into(),
            json!(failed
                .iter()
                .map(|(run, name, status)| json!({"run": run, "name": name, "status": status}))
                .collect::<Vec<_>>()),
        );
    }
    sim::write_json_atomic(stage.join("summary.json"), &json)?;
    let mut md = sweep::markdown(&summary, &format!("Sweep of `{base}` (gathered)"));
    md.push_str(&format!(
        "\nGathered from `{}`: {} of {} listed runs finished (wall time above: the sum of the runs' own). Missing: {}. Not completed: {}.\n",
        dir.display(),
        results.len(),
        listed.len(),
        list_or_none(missing.iter().map(|(r, n)| format!("{r} `{n}`"))),
        list_or_none(failed.iter().map(|(r, n, s)| format!("{r} `{n}` ({s})"))),
    ));
    sim::write_bytes_atomic(stage.join("SUMMARY.md"), md.as_bytes())?;
    staged.commit()?;
    Ok(Gathered {
        summary,
        results,
        missing,
        failed,
        out,
    })
}

fn list_or_none(items: impl Iterator<Item = String>) -> String {
    let v: Vec<String> = items.collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}
