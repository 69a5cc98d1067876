//! `cargo xtask reproduce --check`: the files a reproduction wrote, against the committed pins
//! of `xtask/reproduce-expected.toml` (the README's headline numbers), each within its stated
//! tolerance (issue 14 item 20).
//!
//! A pin names a file under the output folder (`<suite>/metrics.json`,
//! `robustness/summary.json`), a JSON pointer into it, and either an exact value (`equals`: a
//! status, a count, a flag) or a number with an absolute `tolerance`, optionally as a ratio to
//! another file's number (`divided_by`). A pin of a suite that this reproduction did not run is
//! skipped and counted; a pin whose suite ran but whose value is missing or `null` FAILS (a
//! missing key must never read as agreement).

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::{Context, Result};
use serde::Deserialize;
use serde_json::Value;

/// The pins file, as the tests read it.
#[doc(hidden)]
pub const EXPECTED: &str = include_str!("../../../xtask/reproduce-expected.toml");

/// A number elsewhere in the output that a pinned number is divided by.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ref {
    /// File under the output folder.
    pub file: String,
    /// JSON pointer into it.
    pub pointer: String,
}

/// One pinned result.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pin {
    /// The claim it pins, in the README's words.
    pub claim: String,
    /// File under the output folder, `<suite>/…`.
    pub file: String,
    /// JSON pointer (RFC 6901) into the file.
    pub pointer: String,
    /// Exact expected value (string, boolean or integer).
    #[serde(default)]
    pub equals: Option<toml::Value>,
    /// Expected number (with `tolerance`).
    #[serde(default)]
    pub value: Option<f64>,
    /// Absolute tolerance of `value`.
    #[serde(default)]
    pub tolerance: Option<f64>,
    /// The measured number is divided by this one before it is compared.
    #[serde(default)]
    pub divided_by: Option<Ref>,
    /// For `robustness/summary.json`: the controller of the study the pin needs (skipped when
    /// `--robustness-controller` left it out).
    #[serde(default)]
    pub controller: Option<String>,
    /// For `robustness/summary.json`: the error level of the row the pin reads, skipped when
    /// the study did not run it (its `levels_run`, `--robustness-level`).
    #[serde(default)]
    pub level: Option<f64>,
    /// For `robustness/summary.json`: the pin reads the noise row, skipped when the study did
    /// not run it (its `noise_row_run`).
    #[serde(default)]
    pub noise_row: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Pins {
    pin: Vec<Pin>,
}

impl Pin {
    /// The suite folder the pin reads.
    #[must_use]
    pub fn suite(&self) -> &str {
        self.file.split('/').next().unwrap_or("")
    }
}

/// The pins of a TOML text, each checked for a well-formed expectation.
///
/// # Errors
/// TOML or schema errors; a pin with neither or both of `equals` and `value`, a `value` without
/// a finite non-negative `tolerance`, a pointer that does not start with `/`, or a file of an
/// unknown suite.
pub fn parse(text: &str) -> Result<Vec<Pin>> {
    let pins: Pins = toml::from_str(text).context("reproduce-expected.toml")?;
    for (k, p) in pins.pin.iter().enumerate() {
        let at = || format!("pin {} (`{}`)", k + 1, p.claim);
        anyhow::ensure!(
            crate::reproduce::SUITES.contains(&p.suite()),
            "{}: `{}` is not in a suite folder ({})",
            at(),
            p.file,
            crate::reproduce::SUITES.join(", ")
        );
        let pointers = std::iter::once(&p.pointer).chain(p.divided_by.iter().map(|r| &r.pointer));
        for ptr in pointers {
            anyhow::ensure!(
                ptr.starts_with('/'),
                "{}: pointer `{ptr}` must start with /",
                at()
            );
        }
        match (&p.equals, p.value, p.tolerance) {
            (Some(_), None, None) if p.divided_by.is_none() => {}
            (None, Some(v), Some(t)) if v.is_finite() && t.is_finite() && t >= 0.0 => {}
            _ => anyhow::bail!(
                "{}: give either `equals`, or `value` with a finite `tolerance` >= 0 (and `divided_by` only with `value`)",
                at()
            ),
        }
    }
    Ok(pins.pin)
}

/// What became of one pin.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Within tolerance (or equal); the measured value as text.
    Held(String),
    /// Changed, missing or unreadable; what was found.
    Changed(String),
    /// Not checked by this reproduction; why.
    Skipped(String),
}

fn read(out: &Path, file: &str, pointer: &str) -> std::result::Result<Value, String> {
    let path = out.join(file);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let v: Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: not JSON: {e}", path.display()))?;
    match v.pointer(pointer) {
        None => Err(format!("{file}: no value at {pointer}")),
        Some(Value::Null) => Err(format!("{file}: {pointer} is null")),
        Some(x) => Ok(x.clone()),
    }
}

fn number(out: &Path, file: &str, pointer: &str) -> std::result::Result<f64, String> {
    let v = read(out, file, pointer)?;
    v.as_f64()
        .ok_or_else(|| format!("{file}: {pointer} is {v}, not a number"))
}

fn same(found: &Value, expected: &toml::Value) -> bool {
    match expected {
        toml::Value::String(s) => found.as_str() == Some(s.as_str()),
        toml::Value::Boolean(b) => found.as_bool() == Some(*b),
        #[allow(clippy::cast_precision_loss)]
        toml::Value::Integer(i) => found.as_f64() == Some(*i as f64),
        _ => false,
    }
}

/// Why a pin of a study row is skipped: its file names the rows it ran (`levels_run`,
/// `noise_row_run`), and the pin's row is not among them. A file without them ran every row;
/// an unreadable file is left to the check itself (which then fails).
fn row_not_run(pin: &Pin, out: &Path) -> Option<String> {
    if pin.level.is_none() && !pin.noise_row {
        return None;
    }
    let text = std::fs::read_to_string(out.join(&pin.file)).ok()?;
    let v: Value = serde_json::from_str(&text).ok()?;
    if pin.noise_row && v.get("noise_row_run").and_then(Value::as_bool) == Some(false) {
        return Some("the study did not run its noise row".into());
    }
    let level = pin.level?;
    let levels = v.get("levels_run")?.as_array()?;
    (!levels
        .iter()
        .filter_map(Value::as_f64)
        .any(|l| (l - level).abs() < 1e-9))
    .then(|| format!("the study did not run level ±{:.0} %", level * 100.0))
}

/// Checks one pin against the files under `out`; `ran` are the suites this reproduction ran,
/// `controllers` the controllers of its robustness study.
#[must_use]
pub fn check(pin: &Pin, out: &Path, ran: &BTreeSet<&str>, controllers: &[&str]) -> Outcome {
    if !ran.contains(pin.suite()) {
        return Outcome::Skipped(format!("suite `{}` not run", pin.suite()));
    }
    if let Some(c) = &pin.controller {
        if !controllers.contains(&c.as_str()) {
            return Outcome::Skipped(format!("controller `{c}` not in the robustness study"));
        }
    }
    if let Some(why) = row_not_run(pin, out) {
        return Outcome::Skipped(why);
    }
    if let Some(expected) = &pin.equals {
        return match read(out, &pin.file, &pin.pointer) {
            Ok(v) if same(&v, expected) => Outcome::Held(v.to_string()),
            Ok(v) => Outcome::Changed(format!("{v}, expected {expected}")),
            Err(e) => Outcome::Changed(e),
        };
    }
    let (Some(value), Some(tol)) = (pin.value, pin.tolerance) else {
        return Outcome::Changed("malformed pin".into());
    };
    let measured = number(out, &pin.file, &pin.pointer).and_then(|x| match &pin.divided_by {
        None => Ok(x),
        Some(r) => {
            let d = number(out, &r.file, &r.pointer)?;
            if d.is_finite() && d != 0.0 {
                Ok(x / d)
            } else {
                Err(format!(
                    "{}: {} is {d}, cannot divide by it",
                    r.file, r.pointer
                ))
            }
        }
    });
    match measured {
        Ok(m) if (m - value).abs() <= tol => Outcome::Held(format!("{m:.6}")),
        Ok(m) => Outcome::Changed(format!("{m:.6}, expected {value} ± {tol}")),
        Err(e) => Outcome::Changed(e),
    }
}

/// Checks every pin of `expected` (the text of a pins file, `xtask/reproduce-expected.toml` for
/// the command line), prints one line per pin and writes `out/check.json`; returns whether
/// every checked pin held.
///
/// # Errors
/// A malformed expected file; failure to write `check.json`.
pub fn run(expected: &str, out: &Path, ran: &BTreeSet<&str>, controllers: &[&str]) -> Result<bool> {
    let (held, text) = run_report(expected, out, ran, controllers)?;
    print!("{text}");
    Ok(held)
}

/// [`run`] without printing: whether every checked pin held, and the lines [`run`] prints
/// (for a caller that writes its own stdout).
///
/// # Errors
/// As [`run`].
pub fn run_report(
    expected: &str,
    out: &Path,
    ran: &BTreeSet<&str>,
    controllers: &[&str],
) -> Result<(bool, String)> {
    use std::fmt::Write as _;
    let pins = parse(expected)?;
    let mut rows = Vec::new();
    let (mut held, mut changed, mut skipped) = (0, 0, 0);
    let mut report = String::from("\npinned results (xtask/reproduce-expected.toml):\n");
    for p in &pins {
        let o = check(p, out, ran, controllers);
        let (mark, text) = match &o {
            Outcome::Held(t) => {
                held += 1;
                ("held", t)
            }
            Outcome::Changed(t) => {
                changed += 1;
                ("CHANGED", t)
            }
            Outcome::Skipped(t) => {
                skipped += 1;
                ("skipped", t)
            }
        };
        let _ = writeln!(report, "  {mark:<8} {}: {text}", p.claim);
        rows.push(serde_json::json!({
            "claim": p.claim, "file": p.file, "pointer": p.pointer,
            "outcome": mark.to_lowercase(), "found": text,
        }));
    }
    let _ = writeln!(
        report,
        "{held} held, {changed} changed, {skipped} skipped (suites not run)"
    );
    sim::write_json_atomic(
        out.join("check.json"),
        &serde_json::json!({"held": held, "changed": changed, "skipped": skipped, "pins": rows}),
    )?;
    Ok((changed == 0, report))
}
