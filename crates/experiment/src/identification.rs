//! Outputs of a run with online identification (SPEC §11): `identification.csv`, the
//! `identification` key of `metrics.json`, and the figure `identification`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;

use crate::record::RunRecord;

/// A float for the CSV: finite as is, anything else as an empty cell (never NaN in a file).
fn cell(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

/// Writes `identification.csv` and the figure into `dir` (the run's staging folder) and sets
/// `identification` of `record`.
///
/// # Errors
/// I/O and serialisation errors.
pub fn write_outputs(
    dir: &Path,
    summary: &control::IdentificationSummary,
    rows: &[control::IdentificationRow],
    record: &mut RunRecord,
    figures: bool,
) -> Result<()> {
    let names = &summary.names;
    let mut csv = String::from("t");
    for i in 1..=names.len() {
        let _ = write!(csv, ",theta{i}");
    }
    csv.push_str(",rel_error,stack_min_eig,stack_stored\n");
    for r in rows {
        csv.push_str(&cell(r.t));
        for v in &r.theta {
            csv.push(',');
            csv.push_str(&cell(*v));
        }
        let _ = writeln!(
            csv,
            ",{},{},{}",
            r.rel_error.map_or(String::new(), cell),
            cell(r.stack_min_eig),
            r.stack_stored
        );
    }
    sim::write_bytes_atomic(dir.join("identification.csv"), csv.as_bytes())?;
    record.identification = Some(summary.clone());
    if figures {
        crate::figures::renderer().identification(dir, summary, rows)?;
    }
    Ok(())
}
