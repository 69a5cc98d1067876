use experiment::error::Error;
use experiment::record::*;
use serde_json::Value;

/// A learning run's record (`pp-robust` of a reproduction), for tests that change a field.
pub(crate) fn sample() -> RunRecord {
    serde_json::from_str(include_str!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/metrics/pp-robust.json"
    )))
    .expect("reads")
}

/// `metrics.json` files written by `cargo xtask reproduce` before the record was typed:
/// a learning run with identification, the optimum, the CBF and NMPC baselines, a plant
/// scenario of the `plants` suite (policy iteration, its `J*`).
const FILES: [(&str, &str); 5] = [
    (
        "pp-robust",
        include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/metrics/pp-robust.json"
        )),
    ),
    (
        "baseline-optimal",
        include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/metrics/baseline-optimal.json"
        )),
    ),
    (
        "baseline-cbf",
        include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/metrics/baseline-cbf.json"
        )),
    ),
    (
        "baseline-nmpc",
        include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/metrics/baseline-nmpc.json"
        )),
    ),
    (
        "plants/arm3",
        include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/metrics/plants-arm3.json"
        )),
    ),
];

fn pretty(r: &RunRecord) -> String {
    let mut s = serde_json::to_string_pretty(&r.to_json().expect("serialises")).expect("text");
    s.push('\n');
    s
}

/// Each file reads into a record, and the record writes the same bytes back: no key of
/// the contract is lost, renamed, added or reordered.
#[test]
fn the_metrics_files_of_the_suites_read_and_write_back_byte_for_byte() {
    for (name, text) in FILES {
        let r: RunRecord =
            serde_json::from_str(text).unwrap_or_else(|e| panic!("{name}: does not read: {e}"));
        assert_eq!(pretty(&r), text, "{name}: written differently");
    }
}

/// Record → JSON → record is the identity, and each route's keys land in their fields.
#[test]
fn a_record_survives_a_round_trip_through_json() {
    for (name, text) in FILES {
        let r: RunRecord = serde_json::from_str(text).expect("reads");
        let back = RunRecord::from_json(r.to_json().expect("serialises")).expect("reads back");
        assert_eq!(back, r, "{name}");
    }
    let read = |i: usize| -> RunRecord { serde_json::from_str(FILES[i].1).expect("reads") };
    let robust = read(0);
    assert!(robust.identification.is_some() && robust.final_policy_check.is_some());
    assert!(robust.policy_iteration.is_none() && robust.optimal.is_none());
    assert!(matches!(
        read(1).optimal,
        Some(Some(Optimal::Suite(ref o))) if o.replay.is_some() && o.j_star > 0.0
    ));
    assert!(read(2).cbf.is_some() && read(2).nmpc.is_none());
    assert!(read(3).nmpc.is_some() && read(3).cbf.is_none());
    let arm3 = read(4);
    assert!(matches!(arm3.optimal, Some(Some(Optimal::Plant(_)))));
    assert!(arm3.policy_iteration.is_some() && arm3.optimal_cost.is_some());
}

/// Reading a file that is absent, or not a run's `metrics.json`, is a typed error naming
/// the file (and serde's key); the error crosses into `anyhow` with `?` unchanged.
#[test]
fn a_file_that_does_not_read_is_a_typed_error_naming_it() {
    fn send_sync<T: Send + Sync + 'static>() {}
    send_sync::<Error>();
    let dir = std::env::temp_dir().join(format!("record-read-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("folder");
    let path = dir.join("metrics.json");
    let e = RunRecord::read(&path).expect_err("absent");
    assert!(
        matches!(&e, Error::File { path: p, .. } if *p == path),
        "{e}"
    );
    let mut v: Value = serde_json::from_str(FILES[0].1).expect("json");
    v.as_object_mut().expect("object").remove("wall_time_s");
    std::fs::write(&path, v.to_string()).expect("write");
    let e = RunRecord::read(&path).expect_err("a key missing");
    assert!(matches!(e, Error::Json { .. }), "{e}");
    let text = anyhow::Error::from(e).to_string();
    assert!(
        text.starts_with(&format!("{}: not a run's metrics.json", path.display()))
            && text.contains("`wall_time_s`"),
        "{text}"
    );
    std::fs::write(&path, FILES[0].1).expect("write");
    assert!(RunRecord::read(&path).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A key the contract always writes is required on reading, also when its value may be
/// `null`: an absent key is named, not read as "none".
#[test]
fn a_missing_key_is_refused_with_its_name() {
    for key in [
        "final_policy_check",
        "identification",
        "cost_comparable",
        "status",
    ] {
        let mut v: Value = serde_json::from_str(FILES[0].1).expect("json");
        v.as_object_mut().expect("object").remove(key);
        let e = RunRecord::from_json(v).expect_err(key);
        assert!(format!("{e:#}").contains(key), "{key}: {e:#}");
    }
    // The keys the claims' verdicts turn on: an absent `first_violation_time_s` must not
    // read as `null` ("no violation").
    for key in [
        "first_violation_time_s",
        "converged",
        "settling_time_s",
        "initial_policy_check",
        "comparison_cost_integral",
    ] {
        let mut v: Value = serde_json::from_str(FILES[0].1).expect("json");
        v.as_object_mut().expect("object").remove(key);
        let e = RunRecord::from_json(v).expect_err(key);
        assert!(
            format!("{e:#}").contains(&format!("`{key}`")),
            "{key}: {e:#}"
        );
    }
    // Nested keys too: a failure without `time_s`.
    let mut v: Value = serde_json::from_str(FILES[0].1).expect("json");
    v["failure"] = serde_json::json!({"kind": "error_barrier", "index": 4, "value": 1.0,
        "bound": 1.0, "message": "e4"});
    let e = RunRecord::from_json(v).expect_err("time_s");
    assert!(format!("{e:#}").contains("`time_s`"), "{e:#}");
    // A status none of `sim::Status`'s values, and a value of the wrong type.
    let mut v: Value = serde_json::from_str(FILES[0].1).expect("json");
    v["status"] = serde_json::json!("finished");
    let e = RunRecord::from_json(v).expect_err("status");
    assert!(
        format!("{e:#}").contains("unknown variant `finished`"),
        "{e:#}"
    );
    let mut v: Value = serde_json::from_str(FILES[0].1).expect("json");
    v["converged"] = serde_json::json!("yes");
    let e = RunRecord::from_json(v).expect_err("converged");
    assert!(format!("{e:#}").contains("invalid type"), "{e:#}");
    // A key only some runs carry may be absent.
    let mut v: Value = serde_json::from_str(FILES[0].1).expect("json");
    v.as_object_mut().expect("object").remove("learning_gain");
    assert_eq!(RunRecord::from_json(v).expect("reads").learning_gain, None);
}
