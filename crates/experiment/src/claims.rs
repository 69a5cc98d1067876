//! The paper's claims, each with the measured value and a verdict, computed on the typed
//! records of the suites (`REPORT.md`'s first table; xtask renders it).
//!
//! Every claim reads a suite's [`RunRecord`]: the run's [`sim::Metrics`] and the policy checks
//! of SPEC §12. A record read from a file has every key of the contract (a missing one is
//! refused when the file is read, [`RunRecord::read`]), so a verdict is never read off a
//! default: `first_violation_time_s: null` is "no violation", and an absent key cannot be.
//!
//! Each row states its rule in the *measured* column, so a reader can check the verdict.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::record::RunRecord;
use crate::sig;
use crate::suite::Suite;

/// Verdict of a claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The measurement supports the claim.
    Holds,
    /// The measurement contradicts the claim.
    Fails,
    /// The claim cannot be evaluated on this suite (not run, or the run ended before the
    /// claim applies).
    NotApplicable,
}

impl Verdict {
    /// The verdict as the report prints it: `holds`, `fails`, `not applicable`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::Fails => "fails",
            Verdict::NotApplicable => "not applicable",
        }
    }
}

/// One row of the claims table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClaimRow {
    /// The claim, in the paper's words.
    pub claim: String,
    /// The paper's value.
    pub paper: String,
    /// Suite the claim is measured on.
    pub suite: String,
    /// The measured value, with the rule that decides the verdict.
    pub measured: String,
    /// Verdict.
    pub verdict: Verdict,
    /// Relative link to the figure (Markdown).
    pub figure: String,
}

/// What a claim is evaluated on: a suite's record, or none when the suite did not run.
#[derive(Debug, Clone, Copy)]
enum Input<'a> {
    NotRun,
    Read(&'a RunRecord),
}

fn completed(m: &sim::Metrics) -> bool {
    m.status.is_completed()
}

/// A number as `metrics.json` holds it: `null` for none and for a non-finite value (which the
/// file writes as `null`).
fn fmt_opt(x: Option<f64>, unit: &str) -> String {
    match x.filter(|v| v.is_finite()) {
        Some(x) => format!("{}{unit}", sig(x)),
        None => "null".to_string(),
    }
}

fn list(r: &[f64]) -> String {
    r.iter().map(|x| sig(*x)).collect::<Vec<_>>().join(", ")
}

/// `"{kind} at t = {t} s: {message}"` of the run's failure (`?` for a time that is not
/// finite), empty without one.
#[must_use]
pub fn failure_text(m: &sim::Metrics) -> String {
    m.failure
        .as_ref()
        .map(|f| {
            let t = if f.time_s.is_finite() {
                sig(f.time_s)
            } else {
                "?".to_string()
            };
            format!("{} at t = {t} s: {}", f.kind, f.message)
        })
        .unwrap_or_default()
}

/// `" ({failure})"` unless the run completed.
fn ended(m: &sim::Metrics) -> String {
    if completed(m) {
        String::new()
    } else {
        format!(" ({})", failure_text(m))
    }
}

impl Input<'_> {
    /// Why a claim cannot be evaluated on this input (empty for [`Input::Read`]).
    fn reason(self) -> String {
        match self {
            Input::Read(_) => String::new(),
            Input::NotRun => "suite not run".to_string(),
        }
    }
}

/// The row of a claim that cannot be evaluated.
fn not_evaluated(
    input: Input<'_>,
    claim: &str,
    paper: &str,
    suite: &str,
    figure: &str,
) -> ClaimRow {
    ClaimRow {
        claim: claim.into(),
        paper: paper.into(),
        suite: suite.into(),
        measured: input.reason(),
        verdict: Verdict::NotApplicable,
        figure: figure.into(),
    }
}

/// Claim "W converges after T s".
fn convergence_claim(paper_case: &str, t_paper: f64, suite: &str, input: Input<'_>) -> ClaimRow {
    let claim = format!("{paper_case}: W converges after {t_paper} s (no probing noise)");
    let paper = format!("{t_paper} s");
    let figure = format!("[weights]({suite}/weights.png)");
    let m = match input {
        Input::Read(m) => &m.metrics,
        other => return not_evaluated(other, &claim, &paper, suite, &figure),
    };
    let measured = format!(
        "status {}; convergence_time_s = {}, paper reading {}; mean |Wdot| last 1 s = {}; HJB residual RMS = {}; `converged` = {} (rule: converged and convergence_time_s <= {t_paper} s)",
        m.status,
        fmt_opt(m.convergence_time_s, " s"),
        fmt_opt(m.convergence_time_paper_s, " s"),
        fmt_opt(m.wdot_norm_last_1s, ""),
        fmt_opt(m.hjb_residual_rms, ""),
        m.converged,
    );
    let holds = completed(m) && m.converged && m.convergence_time_s.is_some_and(|t| t <= t_paper);
    ClaimRow {
        claim,
        paper,
        suite: suite.into(),
        measured,
        verdict: if holds {
            Verdict::Holds
        } else {
            Verdict::Fails
        },
        figure,
    }
}

/// Claim "tracking is precise" (OTCP).
fn precise_claim(suite: &str, input: Input<'_>) -> ClaimRow {
    let claim = "OTCP: the manipulator tracks the reference precisely";
    let paper = "qualitative (Figs. 3-4)";
    let figure = format!("[states]({suite}/states.png), [errors]({suite}/errors.png)");
    let m = match input {
        Input::Read(m) => &m.metrics,
        other => return not_evaluated(other, claim, paper, suite, &figure),
    };
    let rms = m.rms_error_last_20s;
    let settle = m.settling_time_s.below_1e_2;
    let holds = completed(m) && rms < 1e-2 && settle.is_some();
    ClaimRow {
        claim: claim.into(),
        paper: paper.into(),
        suite: suite.into(),
        measured: format!(
            "status {}{}; RMS |e| over the last 20 s = {}; settles below |e| < 1e-2 at {} (rule: completed, RMS < 1e-2 and settling below 1e-2)",
            m.status,
            ended(m),
            sig(rms),
            fmt_opt(settle, " s"),
        ),
        verdict: if holds { Verdict::Holds } else { Verdict::Fails },
        figure,
    }
}

/// Claim "e stays inside the funnel".
fn funnel_claim(suite: &str, input: Input<'_>) -> ClaimRow {
    let claim = "PP-OTCP: e stays inside ±alpha_i rho_i(t) for all t";
    let paper = "all t in [0, 100] s";
    let figure = format!("[errors]({suite}/errors.png)");
    let m = match input {
        Input::Read(m) => &m.metrics,
        other => return not_evaluated(other, claim, paper, suite, &figure),
    };
    let r = &m.max_funnel_ratio;
    let holds = completed(m) && m.first_violation_time_s.is_none() && r.iter().all(|&x| x < 1.0);
    ClaimRow {
        claim: claim.into(),
        paper: paper.into(),
        suite: suite.into(),
        measured: format!(
            "status {}{}; run ends at t = {}; max_t |e_i|/(alpha_i rho_i) = [{}]; first violation at {} (rule: completed, no ratio >= 1)",
            m.status,
            ended(m),
            fmt_opt(Some(m.t_end_s), " s"),
            list(r),
            fmt_opt(m.first_violation_time_s, " s"),
        ),
        verdict: if holds { Verdict::Holds } else { Verdict::Fails },
        figure,
    }
}

/// Claim "the quadratic-cost controller violates the e1 and e2 bounds".
fn quadratic_violates_claim(quad_suite: &str, input: Input<'_>) -> ClaimRow {
    let claim = "PP-OTCP vs OTCP: the quadratic-cost controller violates the e1 and e2 bounds";
    let paper = "e1, e2 leave the funnel (Figs. 7-8)";
    let figure = "[compare/e1](compare/e1.png), [compare/e2](compare/e2.png)";
    let m = match input {
        Input::Read(m) => &m.metrics,
        other => return not_evaluated(other, claim, paper, quad_suite, figure),
    };
    let r = &m.max_funnel_ratio;
    let (r1, r2) = (r.first().copied(), r.get(1).copied());
    // A run that ended early without crossing can neither confirm nor refute the claim.
    let verdict = match (r1, r2) {
        (Some(a), Some(b)) if a >= 1.0 && b >= 1.0 => Verdict::Holds,
        (Some(_), Some(_)) if completed(m) => Verdict::Fails,
        _ => Verdict::NotApplicable,
    };
    ClaimRow {
        claim: claim.into(),
        paper: paper.into(),
        suite: quad_suite.into(),
        measured: format!(
            "status {}, run ends at t = {}; max funnel ratio of the quadratic-cost run: e1 = {}, e2 = {} (rule: holds if both >= 1; fails if a completed run keeps either below 1; not applicable if the run ended early below 1)",
            m.status,
            fmt_opt(Some(m.t_end_s), " s"),
            fmt_opt(r1, ""),
            fmt_opt(r2, ""),
        ),
        verdict,
        figure: figure.into(),
    }
}

/// The paper's side of the two policy-check claims.
const FINAL_POLICY_PAPER: &str = "implied: the converged critic is the optimal policy";
const NOT_WORSE_PAPER: &str = "implied: policy iteration improves on an admissible start";

const FINAL_POLICY_CLAIM: &str = "the learned policy keeps the funnel on its own (final weights as a fixed policy, no learning, same x0 and horizon)";
const NOT_WORSE_CLAIM: &str = "learning never makes it worse: the learning run's PP cost <= its initial weights' as a fixed policy";

/// Claim "the learned policy keeps the funnel on its own" (SPEC §12): the final weights as a
/// fixed policy from the same start over the same horizon. `None` for a suite without the
/// check.
fn final_policy_claim(suite: &str, m: &RunRecord) -> Option<ClaimRow> {
    let c = m.final_policy_check.as_ref()?;
    let keeps = c.keeps_funnel() && !c.max_funnel_ratio.is_empty();
    Some(ClaimRow {
        claim: FINAL_POLICY_CLAIM.into(),
        paper: FINAL_POLICY_PAPER.into(),
        suite: suite.into(),
        measured: format!(
            "fixed-policy run: status {}; first violation at {}; max funnel ratio [{}]; PP cost {} (learning run: {}) (rule: completed, no ratio >= 1)",
            c.status,
            fmt_opt(c.first_violation_time_s, " s"),
            list(&c.max_funnel_ratio),
            fmt_opt(c.comparison_cost_integral, ""),
            fmt_opt(m.metrics.comparison_cost_integral, ""),
        ),
        verdict: if keeps { Verdict::Holds } else { Verdict::Fails },
        figure: format!("[errors]({suite}/errors.png)"),
    })
}

/// Claim "learning never makes it worse" (issue 11): the learning run's PP cost against its
/// own initial weights as a fixed policy. `None` for a suite without the check.
fn learning_not_worse_claim(suite: &str, m: &RunRecord) -> Option<ClaimRow> {
    let i = m.initial_policy_check.as_ref()?;
    let fixed = i.comparison_cost_integral;
    let own = m
        .metrics
        .comparison_cost_integral
        .filter(|_| completed(&m.metrics));
    let (verdict, rel) = match (own, fixed) {
        (Some(a), Some(b)) if b > 0.0 => (
            if a <= b {
                Verdict::Holds
            } else {
                Verdict::Fails
            },
            format!("{:+.3e}", (a - b) / b),
        ),
        _ => (Verdict::NotApplicable, "n/a".into()),
    };
    Some(ClaimRow {
        claim: NOT_WORSE_CLAIM.into(),
        paper: NOT_WORSE_PAPER.into(),
        suite: suite.into(),
        measured: format!(
            "learning run {} vs W0 fixed {} (relative difference {rel}) (rule: completed runs, <=)",
            fmt_opt(own, ""),
            fmt_opt(fixed, ""),
        ),
        verdict,
        figure: format!("[weights]({suite}/weights.png)"),
    })
}

/// Suites whose final policy is checked in the claims table, in order.
pub const FINAL_POLICY_SUITES: [Suite; 4] =
    [Suite::Otcp, Suite::Pp, Suite::PpRobust, Suite::PpConverged];

/// Every claim, for the literal and the working pair of suites and the policy checks, from the
/// suites' records (by suite name).
#[must_use]
pub fn claims(records: &BTreeMap<String, RunRecord>) -> Vec<ClaimRow> {
    let get = |s: &str| records.get(s).map_or(Input::NotRun, Input::Read);
    let mut rows = Vec::new();
    for (otcp, pp) in [(Suite::OtcpPaper, Suite::PpPaper), (Suite::Otcp, Suite::Pp)] {
        let (otcp, pp) = (otcp.as_str(), pp.as_str());
        if !records.contains_key(otcp) && !records.contains_key(pp) {
            continue;
        }
        rows.push(convergence_claim("OTCP", 40.0, otcp, get(otcp)));
        rows.push(precise_claim(otcp, get(otcp)));
        rows.push(convergence_claim("PP-OTCP", 50.0, pp, get(pp)));
        rows.push(funnel_claim(pp, get(pp)));
        rows.push(quadratic_violates_claim(otcp, get(otcp)));
    }
    for suite in FINAL_POLICY_SUITES.map(Suite::as_str) {
        if let Some(m) = records.get(suite) {
            rows.extend(final_policy_claim(suite, m));
            rows.extend(learning_not_worse_claim(suite, m));
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::Status;

    /// A suite's whole record: a reproduction's (the `pp-robust` fixture) with the metrics the
    /// claims read set here, and no policy checks.
    fn suite(status: Status, converged: bool, tc: f64, ratios: [f64; 4]) -> RunRecord {
        let violated = ratios.iter().any(|r| *r >= 1.0);
        let mut r = crate::record::sample();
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
            serde_json::from_str(include_str!("../tests/data/metrics/pp-robust.json"))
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
}
