use experiment::record::RunRecord;
use experiment::reproduce::{SuiteOutput, SuiteRecord};
use xtask::command::reproduce::*;

/// A learning run's record as a reproduction writes it.
fn record() -> RunRecord {
    serde_json::from_str(include_str!(
        "../../../../crates/experiment/tests/data/metrics/pp-robust.json"
    ))
    .expect("reads")
}

#[test]
fn only_completed_runs_get_a_cost_bar() {
    let mut done = record();
    done.metrics.status = sim::Status::Completed;
    done.metrics.t_end_s = 100.0;
    done.metrics.comparison_cost_integral = Some(1.2);
    let mut early = done.clone();
    early.metrics.status = sim::Status::BarrierCrossed;
    early.metrics.t_end_s = 0.52;
    early.metrics.comparison_cost_integral = Some(0.26);
    let cost = |r: &RunRecord| r.metrics.comparison_cost_integral;
    assert_eq!(cost_bar("pp", &done, cost), ("pp".to_string(), Some(1.2)));
    assert_eq!(
        cost_bar("pp-paper", &early, cost),
        ("pp-paper (ended at 0.5200 s)".to_string(), None)
    );
}

/// Issue 14 item 19: every row's columns start at the same place, whatever the names.
#[test]
fn the_summary_table_aligns_long_suite_names() {
    let out = |name: &str, status: sim::Status| {
        let mut r = record();
        r.metrics.status = status;
        r.metrics.t_end_s = 100.0;
        r.metrics.max_funnel_ratio = vec![0.5, 0.25, 0.125, 1.5e-5];
        r.wall_time_s = 1.0;
        SuiteOutput {
            name: name.into(),
            record: SuiteRecord::Run(Box::new(r)),
            trace: Vec::new(),
            extra_markdown: None,
        }
    };
    let t = summary_table(&[
        out("pp", sim::Status::Completed),
        out(
            "baseline-feedforward-with-a-long-name",
            sim::Status::BarrierCrossed,
        ),
    ]);
    let lines: Vec<&str> = t.lines().collect();
    assert_eq!(lines.len(), 3);
    let col = |l: &str, word: &str| l.find(word).expect(word);
    let status = col(lines[0], "status");
    assert_eq!(col(lines[1], "completed"), status, "{t}");
    assert_eq!(col(lines[2], "barrier_crossed"), status, "{t}");
    let wall_end = lines[0].len();
    assert!(lines.iter().all(|l| l.len() == wall_end), "{t}");
}
