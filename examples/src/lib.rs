//! What the examples share: writing a run's `metrics.json` and `trace.csv`, and the verdict
//! they end with. Nothing here is needed to use the library; it keeps the examples to the
//! lines a user writes.

use std::error::Error;
use std::path::PathBuf;

/// Where the examples write: `<target>/examples/<name>/` (`CARGO_TARGET_DIR` when set, else
/// the workspace's `target/`).
#[must_use]
pub fn output_dir(name: &str) -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("target"),
        PathBuf::from,
    );
    target.join("examples").join(name)
}

/// Writes `metrics.json` and `trace.csv` of `run` (each atomically, whole or not at all) under
/// [`output_dir`], prints the outcome, and fails unless the run completed inside its funnel
/// (every `max_funnel_ratio` below 1).
///
/// # Errors
/// An I/O error writing the files, or a message naming the failure, the component and the
/// ratio when the funnel was not kept.
pub fn finish(name: &str, run: &sim::Run) -> Result<(), Box<dyn Error>> {
    finish_with(name, run, serde_json::Map::new())
}

/// [`finish`] with `extra` keys added to `metrics.json` (e.g. a learning run's
/// `initial_policy_check`, `final_policy_check` and `learning_gain`).
///
/// # Errors
/// As [`finish`].
pub fn finish_with(
    name: &str,
    run: &sim::Run,
    extra: serde_json::Map<String, serde_json::Value>,
) -> Result<(), Box<dyn Error>> {
    let dir = output_dir(name);
    std::fs::create_dir_all(&dir)?;
    let dir = dir.canonicalize()?;
    let mut metrics = serde_json::to_value(&run.metrics)?;
    if let Some(obj) = metrics.as_object_mut() {
        obj.extend(extra);
    }
    sim::write_json_atomic(dir.join("metrics.json"), &metrics)?;
    run.write_trace_csv(dir.join("trace.csv"))?;
    let m = &run.metrics;
    println!(
        "{name}: {} at t = {} s, max funnel ratio {:?}, cost {:?}; files in {}",
        m.status,
        m.t_end_s,
        m.max_funnel_ratio,
        m.cost_integral,
        dir.display()
    );
    if let Some(f) = &m.failure {
        return Err(format!("{name}: {}", f.message).into());
    }
    if let Some((i, r)) = m.max_funnel_ratio.iter().enumerate().find(|(_, r)| **r >= 1.0) {
        return Err(format!("{name}: e{} left its funnel (max ratio {r})", i + 1).into());
    }
    Ok(())
}
