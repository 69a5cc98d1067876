use experiment::check::*;
use std::collections::BTreeSet;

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
    let status = pin("file = \"pp/metrics.json\"\npointer = \"/status\"\nequals = \"completed\"");
    assert!(matches!(check(&status, &out, &ran, &[]), Outcome::Held(_)));
    let crossed =
        pin("file = \"pp/metrics.json\"\npointer = \"/status\"\nequals = \"barrier_crossed\"");
    assert!(matches!(
        check(&crossed, &out, &ran, &[]),
        Outcome::Changed(_)
    ));
    let ratio = pin("file = \"pp/metrics.json\"\npointer = \"/cost\"\nvalue = 0.94\ntolerance = 1e-9\ndivided_by = { file = \"baseline-lqr/metrics.json\", pointer = \"/cost\" }");
    assert!(matches!(check(&ratio, &out, &ran, &[]), Outcome::Held(_)));
    let off = pin("file = \"pp/metrics.json\"\npointer = \"/cost\"\nvalue = 0.9\ntolerance = 0.01");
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
    let other = pin("file = \"otcp/metrics.json\"\npointer = \"/status\"\nequals = \"completed\"");
    assert!(matches!(
        check(&other, &out, &ran, &[]),
        Outcome::Skipped(_)
    ));
    let ctrl =
        pin("file = \"pp/metrics.json\"\npointer = \"/kept/1\"\nequals = 3\ncontroller = \"pp\"");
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
    let unnamed =
        pin("file = \"robustness/summary.json\"\npointer = \"/controllers/pp/kept/2\"\nequals = 3");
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
            assert_eq!(
                p.level,
                Some(experiment::robustness::LEVELS[i]),
                "{}",
                p.claim
            );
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
