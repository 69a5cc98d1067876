use experiment::claims::*;
use experiment::record::RunRecord;
use std::collections::BTreeMap;

use sim::Status;

/// A suite's whole record: a reproduction's (the `pp-robust` fixture) with the metrics the
/// claims read set here, and no policy checks.
fn suite(status: Status, converged: bool, tc: f64, ratios: [f64; 4]) -> RunRecord {
    let violated = ratios.iter().any(|r| *r >= 1.0);
    let mut r = crate::unit::record::sample();
    let m = &mut r.metrics;
    m.status = status;
    m.failure = None;
    m.t_end_s = 100.0;
    m.converged = converged;
    m.convergence_time_s = Some(tc);
    m.convergence_time_paper_s = Some(tc);
    m.wdot_norm_last_1s = Some(1e-6);
    m.hjb_residual_rms = Some(1e-5);
    m.max_funnel_ratio = ratios.to_vec();
    m.first_violation_time_s = violated.then_some(1.0);
    m.settling_time_s = sim::SettlingTimes {
        below_1e_2: Some(5.0),
        below_1e_3: None,
    };
    m.rms_error_last_20s = 1e-3;
    m.comparison_cost_integral = Some(0.9);
    r.final_policy_check = None;
    r.initial_policy_check = None;
    r
}

fn one(name: &str, r: RunRecord) -> BTreeMap<String, RunRecord> {
    BTreeMap::from([(name.to_string(), r)])
}

fn check(first: Option<f64>, r0: f64, cost: Option<f64>) -> sim::FinalPolicyCheck {
    sim::FinalPolicyCheck {
        status: Status::Completed,
        first_violation_time_s: first,
        max_funnel_ratio: vec![r0, 0.4, 0.3, 0.6],
        comparison_cost_integral: cost,
    }
}

/// The claims read a record as the file holds it: the fixture, read from its JSON, gives
/// the verdicts of its numbers (a file missing a key the claims read is refused when it is
/// read: `record`'s tests).
#[test]
fn the_claims_read_a_record_from_its_file() {
    let r = RunRecord::from_json(
        serde_json::from_str(include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/metrics/pp-robust.json"
        )))
        .expect("json"),
    )
    .expect("reads");
    let rows = claims(&one("pp-robust", r.clone()));
    let fin = rows
        .iter()
        .find(|row| row.claim == FINAL_POLICY_CLAIM)
        .expect("the final-policy row");
    let c = r.final_policy_check.as_ref().expect("a learning run");
    assert_eq!(fin.verdict == Verdict::Holds, c.keeps_funnel());
    assert!(
        fin.measured.contains(&format!("status {}", c.status)),
        "{}",
        fin.measured
    );
}

#[test]
fn verdicts_follow_the_numbers() {
    let mut m = one(
        "otcp",
        suite(Status::Completed, true, 30.0, [1.5, 1.2, 0.5, 0.5]),
    );
    m.insert(
        "pp".into(),
        suite(Status::Completed, false, 90.0, [0.5, 0.4, 0.3, 0.6]),
    );
    let v: Vec<Verdict> = claims(&m).iter().map(|r| r.verdict).collect();
    assert_eq!(
        v,
        vec![
            Verdict::Holds, // OTCP converges by 40 s
            Verdict::Holds, // precise
            Verdict::Fails, // PP does not converge
            Verdict::Holds, // funnel kept
            Verdict::Holds, // quadratic violates e1, e2
        ]
    );
    // Converged after the paper's time fails; a ratio at 1 breaks the funnel.
    let mut m = one(
        "otcp",
        suite(Status::Completed, true, 45.0, [0.9, 1.2, 0.5, 0.5]),
    );
    m.insert(
        "pp".into(),
        suite(Status::Completed, true, 20.0, [0.5, 0.4, 0.3, 1.0]),
    );
    let v: Vec<Verdict> = claims(&m).iter().map(|r| r.verdict).collect();
    assert_eq!(
        v,
        vec![
            Verdict::Fails,
            Verdict::Holds,
            Verdict::Holds,
            Verdict::Fails,
            Verdict::Fails
        ]
    );
}

#[test]
fn a_failed_run_fails_its_claims() {
    let mut pp = suite(Status::BarrierCrossed, false, 1.0, [0.9, 0.4, 0.3, 1.0]);
    pp.metrics.failure = Some(sim::Failure {
        kind: sim::FailureKind::ErrorBarrier,
        time_s: 0.8,
        index: Some(4),
        value: Some(0.2),
        bound: Some(0.2),
        message: "e4".into(),
    });
    let rows = claims(&one("pp-paper", pp));
    let own: Vec<&ClaimRow> = rows.iter().filter(|r| r.suite == "pp-paper").collect();
    assert_eq!(own.len(), 2);
    assert!(own.iter().all(|r| r.verdict == Verdict::Fails));
    assert!(
        own[1]
            .measured
            .contains("(error_barrier at t = 0.8000 s: e4)"),
        "{}",
        own[1].measured
    );
    assert!(rows
        .iter()
        .filter(|r| r.suite == "otcp-paper")
        .all(|r| r.verdict == Verdict::NotApplicable && r.measured == "suite not run"));
}

/// A quadratic-cost run that ended early below the funnel can neither confirm nor refute
/// that the quadratic cost leaves it.
#[test]
fn an_early_end_below_the_funnel_decides_nothing() {
    let otcp = suite(Status::StepTooLarge, false, 1.0, [0.9, 0.4, 0.3, 0.1]);
    let rows = claims(&one("otcp", otcp));
    let q = rows
        .iter()
        .find(|r| r.claim.starts_with("PP-OTCP vs OTCP"))
        .expect("row");
    assert_eq!(q.verdict, Verdict::NotApplicable);
}

/// SPEC §12 and issue 11: the policy-check claims follow the checks' numbers, and a suite
/// without the checks has no such rows.
#[test]
fn the_policy_claims_follow_the_checks() {
    let mut pp = suite(Status::Completed, false, 90.0, [0.5, 0.4, 0.3, 0.6]);
    pp.final_policy_check = Some(check(Some(2.5), 1.2, None));
    pp.initial_policy_check = Some(check(None, 0.5, Some(0.8)));
    let mut conv = suite(Status::Completed, true, 20.0, [0.5, 0.4, 0.3, 0.6]);
    conv.final_policy_check = Some(check(None, 0.5, Some(0.91)));
    conv.initial_policy_check = Some(check(None, 0.5, Some(0.95)));
    let mut m = one("pp", pp);
    m.insert("pp-converged".into(), conv);
    m.insert(
        "otcp".into(),
        suite(Status::Completed, true, 30.0, [1.5, 1.2, 0.5, 0.5]),
    );
    let rows = claims(&m);
    let policy: Vec<(&str, bool, Verdict)> = rows
        .iter()
        .filter(|r| r.claim == FINAL_POLICY_CLAIM || r.claim == NOT_WORSE_CLAIM)
        .map(|r| (r.suite.as_str(), r.claim == FINAL_POLICY_CLAIM, r.verdict))
        .collect();
    assert_eq!(
        policy,
        vec![
            ("pp", true, Verdict::Fails),  // the final policy leaves the funnel
            ("pp", false, Verdict::Fails), // 0.9 > 0.8
            ("pp-converged", true, Verdict::Holds),
            ("pp-converged", false, Verdict::Holds), // 0.9 <= 0.95
        ]
    );
    let worse = rows
        .iter()
        .find(|r| r.suite == "pp" && r.claim == NOT_WORSE_CLAIM)
        .expect("row");
    assert!(worse.measured.contains("+1.250e-1"), "{}", worse.measured);
    // The `otcp` suite has no checks, so no policy rows.
    assert!(!rows
        .iter()
        .any(|r| r.suite == "otcp" && r.claim == FINAL_POLICY_CLAIM));
}
