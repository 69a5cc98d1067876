use experiment::record::{Optimal, RunRecord};
use sim::Status;
use std::collections::BTreeMap;
use xtask::report::*;

const FIXTURE: &str =
    include_str!("../../../../crates/experiment/tests/data/metrics/pp-robust.json");

/// A suite's record: a reproduction's (the `pp-robust` fixture, read as a file is) with
/// the numbers the tables read set here, and no learning checks or optimum.
fn suite(status: Status, tc: f64, ratios: [f64; 4]) -> RunRecord {
    let mut r = RunRecord::from_json(serde_json::from_str(FIXTURE).expect("json"))
        .expect("the fixture reads");
    let m = &mut r.metrics;
    m.status = status;
    m.failure = None;
    m.t_end_s = 100.0;
    m.converged = false;
    m.convergence_time_s = Some(tc);
    m.max_funnel_ratio = ratios.to_vec();
    m.first_violation_time_s = ratios.iter().any(|r| *r >= 1.0).then_some(1.0);
    m.settling_time_s = sim::SettlingTimes {
        below_1e_2: Some(5.0),
        below_1e_3: None,
    };
    m.comparison_cost_integral = None;
    r.final_policy_check = None;
    r.initial_policy_check = None;
    r.basis_preflight = None;
    r.optimality_gap = None;
    r.optimal = None;
    r
}

fn check(first: Option<f64>, r0: f64, cost: Option<f64>) -> sim::FinalPolicyCheck {
    sim::FinalPolicyCheck {
        status: Status::Completed,
        first_violation_time_s: first,
        max_funnel_ratio: vec![r0, 0.4, 0.3, 0.6],
        comparison_cost_integral: cost,
    }
}

#[test]
fn the_comparison_ranks_on_the_shared_cost() {
    let mut m = BTreeMap::new();
    let mut pp = suite(Status::Completed, 90.0, [0.5, 0.4, 0.3, 0.6]);
    pp.metrics.comparison_cost_integral = Some(0.9);
    let mut lqr = suite(Status::Completed, 0.0, [0.5, 0.4, 0.3, 0.6]);
    lqr.metrics.comparison_cost_integral = Some(1.0);
    let ff = suite(Status::Completed, 0.0, [9.0, 1.4, 0.1, 0.1]);
    m.insert("pp".to_string(), pp);
    m.insert("baseline-lqr".to_string(), lqr);
    m.insert("baseline-feedforward".to_string(), ff);
    let text = comparison(&m).unwrap_or_default();
    assert!(text.contains("lowers the PP cost by 10.0 %"), "{text}");
    assert!(text.contains("| `pp` | learned, PP cost (working) | completed |"));
    assert!(text.contains("| 0.9000 |"));
    assert!(text.contains("| n/a |"));
    assert!(!text.contains("The optimum of this cost"), "{text}");
}

/// SPEC §15: the gap column reads `optimality_gap`, and the sentence names J*.
#[test]
fn the_comparison_shows_the_gap_to_the_optimum() {
    let optimal: RunRecord = serde_json::from_str(include_str!(
        "../../../../crates/experiment/tests/data/metrics/baseline-optimal.json"
    ))
    .expect("reads");
    let Some(Some(Optimal::Suite(o))) = &optimal.optimal else {
        panic!("baseline-optimal holds its solution");
    };
    let j = o.j_star;
    let mut m = BTreeMap::new();
    let mut pp = suite(Status::Completed, 90.0, [0.5, 0.4, 0.3, 0.6]);
    pp.metrics.comparison_cost_integral = Some(1.125 * j);
    pp.optimality_gap = Some(Some(0.125));
    let mut opt = optimal.clone();
    opt.optimality_gap = Some(Some(1e-5));
    m.insert("pp".to_string(), pp);
    m.insert("baseline-optimal".to_string(), opt);
    let text = comparison(&m).unwrap_or_default();
    assert!(text.contains("| +12.50 % |"), "{text}");
    assert!(text.contains("| +0.00 % |"), "{text}");
    assert!(
        text.contains(&format!(
            "J* = {} (`baseline-optimal`): `pp` is 12.5 % above it",
            sig(j)
        )),
        "{text}"
    );
    assert_eq!(optimum(&m), Some(j));
}

/// SPEC §12: every learning run and every tried configuration gets a row of the table, a
/// failed one too (the claims' verdicts are `experiment::claims`' tests).
#[test]
fn the_configurations_table_has_every_configuration() {
    let fixture: RunRecord = serde_json::from_str(FIXTURE).expect("reads");
    let mut m = BTreeMap::new();
    let mut pp = suite(Status::Completed, 90.0, [0.5, 0.4, 0.3, 0.6]);
    pp.metrics.comparison_cost_integral = Some(0.9);
    pp.final_policy_check = Some(check(Some(2.5), 1.2, None));
    let mut preflight = fixture.basis_preflight.clone().expect("a learning run");
    preflight.rank = 17;
    preflight.required_rank = 23;
    pp.basis_preflight = Some(preflight);
    let mut conv = pp.clone();
    conv.final_policy_check = Some(check(None, 0.5, Some(0.91)));
    let mut lqr = suite(Status::Completed, 0.0, [0.5, 0.4, 0.3, 0.6]);
    lqr.metrics.comparison_cost_integral = Some(1.0);
    m.insert("pp".to_string(), pp);
    m.insert("pp-converged".to_string(), conv);
    m.insert("baseline-lqr".to_string(), lqr);
    let mut crashed = suite(Status::BarrierCrossed, 0.0, [0.5, 0.4, 0.2, 1.0]);
    crashed.metrics.t_end_s = 35.5;
    crashed.config = Some(serde_json::json!({"basis": {"kind": "quadratic_e"}}));
    let table = configurations_table(&m, &[("tried one".into(), crashed)]).unwrap_or_default();
    assert_eq!(table.matches("\n| ").count(), 4, "{table}");
    assert!(table.contains("leaves the funnel at 2.500 s"), "{table}");
    assert!(table.contains("| 0.9000 |"), "{table}");
    assert!(table.contains("(barrier_crossed at 35.50 s)"), "{table}");
    assert!(table.contains("| 17 / 23 |"), "{table}");
    assert!(
        table.contains("| tried one | kind=quadratic_e |"),
        "{table}"
    );
    let text = render(&m, "header", None, &[]);
    assert!(text.contains("## Basis pre-flight"), "{text}");
}

/// The fixtures of the suites render every section they have numbers for: the NMPC and
/// CBF statistics, the basis pre-flight, the pre-flight and the deviations, each cell
/// from its record's field.
#[test]
fn the_fixtures_render_their_sections() {
    let read = |text: &str| -> RunRecord { serde_json::from_str(text).expect("reads") };
    let nmpc = read(include_str!(
        "../../../../crates/experiment/tests/data/metrics/baseline-nmpc.json"
    ));
    let cbf = read(include_str!(
        "../../../../crates/experiment/tests/data/metrics/baseline-cbf.json"
    ));
    let robust = read(FIXTURE);
    let n = nmpc.nmpc.clone().expect("the NMPC's statistics");
    let c = cbf.cbf.clone().expect("the CBF's statistics");
    let p = robust.basis_preflight.clone().expect("a learning run");
    let m = BTreeMap::from([
        ("baseline-nmpc".to_string(), nmpc),
        ("baseline-cbf".to_string(), cbf),
        ("pp-robust".to_string(), robust.clone()),
    ]);
    let text = alternatives(&m).expect("a section");
    assert!(
        text.contains(&format!(
            "| {} | {} / {} / {} | {} / {} |",
            n.samples,
            sig(1e6 * n.solve_time_median_s.expect("solved")),
            sig(1e6 * n.solve_time_p99_s.expect("solved")),
            sig(1e6 * n.solve_time_max_s.expect("solved")),
            sig(n.iterations_mean.expect("solved")),
            n.iterations_max
        )),
        "{text}"
    );
    assert!(
        text.contains(&format!(
            "| {} | {} ({}) |",
            c.steps,
            c.interventions,
            sig(c.intervention_fraction)
        )),
        "{text}"
    );
    let text = render(&m, "header", None, &[]);
    assert!(
        text.contains(&format!(
            "| `pp-robust` | {} | {} / {} |",
            p.samples, p.rank, p.required_rank
        )),
        "{text}"
    );
    let pre = robust.preflight.as_ref().expect("a reference barrier");
    assert!(
        text.contains(&format!("| `pp-robust` | {} |", pre.feasible)),
        "{text}"
    );
    for d in robust.deviations.as_deref().unwrap_or_default() {
        assert!(text.contains(&format!("- {d}\n")), "{d}");
    }
}
