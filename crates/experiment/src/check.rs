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

#[cfg(test)]
const EXPECTED: &str = include_str!("../../../xtask/reproduce-expected.toml");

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

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("xtask-check-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("pp")).expect("scratch");
        std::fs::create_dir_all(d.join("baseline-lqr")).expect("scratch");
        d
    }

    fn pin(text: &str) -> Pin {
        parse(&format!("[[pin]]\nclaim = \"c\"\n{text}"))
            .expect("pin")
            .remove(0)
    }

    #[test]
    fn the_committed_pins_are_well_formed() {
        let pins = parse(EXPECTED).expect("reproduce-expected.toml parses");
        assert!(pins.len() >= 8, "{}", pins.len());
        for p in &pins {
            assert!(!p.claim.is_empty());
        }
    }

    #[test]
    fn a_pin_holds_changes_and_skips_as_it_should() {
        let out = scratch("pins");
        std::fs::write(
            out.join("pp/metrics.json"),
            r#"{"status": "completed", "cost": 0.94, "t": null, "kept": [0, 3]}"#,
        )
        .expect("write");
        std::fs::write(out.join("baseline-lqr/metrics.json"), r#"{"cost": 1.0}"#).expect("w");
        let ran: BTreeSet<&str> = ["pp", "baseline-lqr"].into_iter().collect();
        let status =
            pin("file = \"pp/metrics.json\"\npointer = \"/status\"\nequals = \"completed\"");
        assert!(matches!(check(&status, &out, &ran, &[]), Outcome::Held(_)));
        let crossed =
            pin("file = \"pp/metrics.json\"\npointer = \"/status\"\nequals = \"barrier_crossed\"");
        assert!(matches!(
            check(&crossed, &out, &ran, &[]),
            Outcome::Changed(_)
        ));
        let ratio = pin("file = \"pp/metrics.json\"\npointer = \"/cost\"\nvalue = 0.94\ntolerance = 1e-9\ndivided_by = { file = \"baseline-lqr/metrics.json\", pointer = \"/cost\" }");
        assert!(matches!(check(&ratio, &out, &ran, &[]), Outcome::Held(_)));
        let off =
            pin("file = \"pp/metrics.json\"\npointer = \"/cost\"\nvalue = 0.9\ntolerance = 0.01");
        assert!(matches!(check(&off, &out, &ran, &[]), Outcome::Changed(_)));
        let count = pin("file = \"pp/metrics.json\"\npointer = \"/kept/0\"\nequals = 0");
        assert!(matches!(check(&count, &out, &ran, &[]), Outcome::Held(_)));
        // A missing or null value is a change, never agreement.
        let missing = pin("file = \"pp/metrics.json\"\npointer = \"/nope\"\nequals = false");
        assert!(matches!(
            check(&missing, &out, &ran, &[]),
            Outcome::Changed(_)
        ));
        let null = pin("file = \"pp/metrics.json\"\npointer = \"/t\"\nvalue = 0.5\ntolerance = 1");
        assert!(matches!(check(&null, &out, &ran, &[]), Outcome::Changed(_)));
        // A suite that did not run is skipped, and so is a robustness controller left out.
        let other =
            pin("file = \"otcp/metrics.json\"\npointer = \"/status\"\nequals = \"completed\"");
        assert!(matches!(
            check(&other, &out, &ran, &[]),
            Outcome::Skipped(_)
        ));
        let ctrl = pin(
            "file = \"pp/metrics.json\"\npointer = \"/kept/1\"\nequals = 3\ncontroller = \"pp\"",
        );
        assert!(matches!(
            check(&ctrl, &out, &ran, &["baseline-lqr"]),
            Outcome::Skipped(_)
        ));
        assert!(matches!(
            check(&ctrl, &out, &ran, &["pp"]),
            Outcome::Held(_)
        ));
        let _ = std::fs::remove_dir_all(&out);
    }

    /// A study pin names its row: skipped when the study's `levels_run` / `noise_row_run` left
    /// it out, checked (and failing on `null`) when the row ran or the file names no rows.
    #[test]
    fn a_study_pin_is_skipped_when_its_row_did_not_run() {
        let out = scratch("rows");
        std::fs::create_dir_all(out.join("robustness")).expect("mkdir");
        let summary = out.join("robustness/summary.json");
        std::fs::write(
            &summary,
            r#"{"levels_run": [0.0, 0.2], "noise_row_run": false,
                "controllers": {"pp": {"kept": [5, null, null, 3, null, null],
                                       "noise_row": {"kept": null}}}}"#,
        )
        .expect("write");
        let ran: BTreeSet<&str> = ["robustness"].into_iter().collect();
        let at = |i: usize, level: f64| {
            pin(&format!(
                "file = \"robustness/summary.json\"\npointer = \"/controllers/pp/kept/{i}\"\nequals = 3\nlevel = {level:?}"
            ))
        };
        assert!(matches!(
            check(&at(3, 0.2), &out, &ran, &[]),
            Outcome::Held(_)
        ));
        assert!(matches!(
            check(&at(2, 0.1), &out, &ran, &[]),
            Outcome::Skipped(_)
        ));
        let noise = pin("file = \"robustness/summary.json\"\npointer = \"/controllers/pp/noise_row/kept\"\nequals = 99\nnoise_row = true");
        assert!(matches!(
            check(&noise, &out, &ran, &[]),
            Outcome::Skipped(_)
        ));
        // Without its row named, a pin on a row not run reads null: a change, not agreement.
        let unnamed = pin(
            "file = \"robustness/summary.json\"\npointer = \"/controllers/pp/kept/2\"\nequals = 3",
        );
        assert!(matches!(
            check(&unnamed, &out, &ran, &[]),
            Outcome::Changed(_)
        ));
        // A summary that names no rows ran them all: the pin is checked.
        std::fs::write(
            &summary,
            r#"{"controllers": {"pp": {"kept": [5, 1, 2, 3, 4, 5]}}}"#,
        )
        .expect("write");
        assert!(matches!(
            check(&at(2, 0.1), &out, &ran, &[]),
            Outcome::Changed(_)
        ));
        assert!(matches!(
            check(&at(3, 0.2), &out, &ran, &[]),
            Outcome::Held(_)
        ));
        let _ = std::fs::remove_dir_all(&out);
    }

    /// Every committed study pin on a level array names the level of its index, and every pin
    /// on the noise row says so: a pin that named the wrong row would be skipped (or checked)
    /// for the wrong run.
    #[test]
    fn the_committed_study_pins_name_their_rows() {
        let mut named = 0;
        for p in parse(EXPECTED).expect("pins") {
            if p.file != "robustness/summary.json" || !p.pointer.starts_with("/controllers/") {
                continue;
            }
            if p.pointer.contains("/noise_row/") {
                assert!(p.noise_row && p.level.is_none(), "{}", p.claim);
                named += 1;
            } else if let Some(i) = p
                .pointer
                .rsplit('/')
                .next()
                .and_then(|x| x.parse::<usize>().ok())
            {
                assert_eq!(p.level, Some(crate::robustness::LEVELS[i]), "{}", p.claim);
                assert!(!p.noise_row, "{}", p.claim);
                named += 1;
            }
        }
        assert!(named >= 10, "{named} study pins");
    }

    #[test]
    fn malformed_pins_are_refused() {
        for bad in [
            "file = \"pp/metrics.json\"\npointer = \"/a\"",
            "file = \"pp/metrics.json\"\npointer = \"/a\"\nvalue = 1.0",
            "file = \"pp/metrics.json\"\npointer = \"/a\"\nvalue = 1.0\ntolerance = -1.0",
            "file = \"pp/metrics.json\"\npointer = \"/a\"\nequals = 1\nvalue = 1.0\ntolerance = 1.0",
            "file = \"pp/metrics.json\"\npointer = \"a\"\nequals = 1",
            "file = \"nosuch/metrics.json\"\npointer = \"/a\"\nequals = 1",
            "file = \"pp/metrics.json\"\npointer = \"/a\"\nequals = 1\ntypo = 2",
        ] {
            assert!(
                parse(&format!("[[pin]]\nclaim = \"c\"\n{bad}")).is_err(),
                "{bad}"
            );
        }
    }
}
