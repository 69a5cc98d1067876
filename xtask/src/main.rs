//! `cargo xtask`: workspace automation. `cargo xtask reproduce` runs the reproduction suites.
// Wired into `reproduce` in the next step; until then the modules are exercised by their tests.
#![allow(dead_code)]

mod deviations;
mod plot;
mod report;

use std::path::Path;

/// Temporary until `sim` provides its atomic writer.
fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)?;
    Ok(())
}

fn main() -> anyhow::Result<()> {
    anyhow::bail!("no xtask command yet")
}
