//! The paper's claims, each with the measured value and a verdict, computed on the typed
//! metrics of the suites (`REPORT.md`'s first table; xtask renders it).
//!
//! Every suite's `metrics.json` object is read into [`SuiteMetrics`] (the run's
//! [`sim::Metrics`] plus the policy checks of SPEC §12) before any claim looks at it. Every key
//! is required, also those whose value may be `null` (`first_violation_time_s: null` is "no
//! violation"; an absent key is "not measured"): a suite whose metrics lack one, or hold a
//! value of the wrong type, gets **not applicable** on every claim, with the reason, never a
//! verdict read off a default.
//!
//! Each row states its rule in the *measured* column, so a reader can check the verdict.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::sig;

/// Verdict of a claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The measurement supports the claim.
    Holds,
    /// The measurement contradicts the claim.
    Fails,
    /// The claim cannot be evaluated on this suite (not run, metrics unreadable, or the run
    /// ended before the claim applies).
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

/// The keys of one suite's `metrics.json` that the claims read: the run's metrics and the two
/// policy checks (`null` where the suite has none). Every key is required (module docs).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SuiteMetrics {
    /// The run's metrics (SPEC §7).
    #[serde(flatten)]
    pub run: sim::Metrics,
    /// The final weights as a fixed policy (SPEC §12), `null` for a suite without it.
    #[serde(deserialize_with = "Option::deserialize")]
    pub final_policy_check: Option<sim::FinalPolicyCheck>,
    /// The initial weights as a fixed policy (issue 11), `null` for a suite without it.
    #[serde(deserialize_with = "Option::deserialize")]
    pub initial_policy_check: Option<sim::FinalPolicyCheck>,
}

impl SuiteMetrics {
    /// Reads a suite's `metrics.json` object.
    ///
    /// # Errors
    /// The first key that is missing or of the wrong type, as serde names it.
    pub fn from_json(v: &Value) -> Result<Self, String> {
        Self::deserialize(v).map_err(|e| e.to_string())
    }
}

/// What a claim is evaluated on: a suite's typed metrics, or why there are none.
#[derive(Debug, Clone, Copy)]
enum Input<'a> {
    NotRun,
    Unreadable(&'a str),
    Read(&'a SuiteMetrics),
}

fn completed(m: &sim::Metrics) -> bool {
    m.status.is_completed()
}

fn fmt_opt(x: Option<f64>, unit: &str) -> String {
    match x {
        Some(x) => format!("{}{unit}", sig(x)),
        None => "null".to_string(),
    }
}

fn list(r: &[f64]) -> String {
    r.iter().map(|x| sig(*x)).collect::<Vec<_>>().join(", ")
}

/// `"{kind} at t = {t} s: {message}"` of the run's failure, empty without one.
#[must_use]
pub fn failure_text(m: &sim::Metrics) -> String {
    m.failure
        .as_ref()
        .map(|f| format!("{} at t = {} s: {}", f.kind, sig(f.time_s), f.message))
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
            Input::Unreadable(e) => format!("metrics.json unreadable ({e}): not evaluated"),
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
        Input::Read(m) => &m.run,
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
        Input::Read(m) => &m.run,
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
        Input::Read(m) => &m.run,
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
        Input::Read(m) => &m.run,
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

/// The two policy-check claims: metrics key, claim, paper, figure.
const POLICY_CLAIMS: [(&str, &str, &str, &str); 2] = [
    (
        "final_policy_check",
        FINAL_POLICY_CLAIM,
        "implied: the converged critic is the optimal policy",
        "errors",
    ),
    (
        "initial_policy_check",
        NOT_WORSE_CLAIM,
        "implied: policy iteration improves on an admissible start",
        "weights",
    ),
];

const FINAL_POLICY_CLAIM: &str = "the learned policy keeps the funnel on its own (final weights as a fixed policy, no learning, same x0 and horizon)";
const NOT_WORSE_CLAIM: &str = "learning never makes it worse: the learning run's PP cost <= its initial weights' as a fixed policy";

/// Claim "the learned policy keeps the funnel on its own" (SPEC §12): the final weights as a
/// fixed policy from the same start over the same horizon. `None` for a suite without the
/// check.
fn final_policy_claim(suite: &str, m: &SuiteMetrics) -> Option<ClaimRow> {
    let c = m.final_policy_check.as_ref()?;
    let keeps = c.keeps_funnel() && !c.max_funnel_ratio.is_empty();
    Some(ClaimRow {
        claim: FINAL_POLICY_CLAIM.into(),
        paper: POLICY_CLAIMS[0].2.into(),
        suite: suite.into(),
        measured: format!(
            "fixed-policy run: status {}; first violation at {}; max funnel ratio [{}]; PP cost {} (learning run: {}) (rule: completed, no ratio >= 1)",
            c.status,
            fmt_opt(c.first_violation_time_s, " s"),
            list(&c.max_funnel_ratio),
            fmt_opt(c.comparison_cost_integral, ""),
            fmt_opt(m.run.comparison_cost_integral, ""),
        ),
        verdict: if keeps { Verdict::Holds } else { Verdict::Fails },
        figure: format!("[errors]({suite}/errors.png)"),
    })
}

/// Claim "learning never makes it worse" (issue 11): the learning run's PP cost against its
/// own initial weights as a fixed policy. `None` for a suite without the check.
fn learning_not_worse_claim(suite: &str, m: &SuiteMetrics) -> Option<ClaimRow> {
    let i = m.initial_policy_check.as_ref()?;
    let fixed = i.comparison_cost_integral;
    let own = m.run.comparison_cost_integral.filter(|_| completed(&m.run));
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
        paper: POLICY_CLAIMS[1].2.into(),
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
pub const FINAL_POLICY_SUITES: [&str; 4] = ["otcp", "pp", "pp-robust", "pp-converged"];

/// Every claim, for the literal and the working pair of suites and the policy checks, from the
/// suites' `metrics.json` objects (by suite name). Each object is read into [`SuiteMetrics`]
/// once; an unreadable one makes its claims not applicable, with serde's reason.
#[must_use]
pub fn claims(metrics: &BTreeMap<String, Value>) -> Vec<ClaimRow> {
    let typed: BTreeMap<&str, Result<SuiteMetrics, String>> = metrics
        .iter()
        .map(|(k, v)| (k.as_str(), SuiteMetrics::from_json(v)))
        .collect();
    let get = |s: &str| match typed.get(s) {
        None => Input::NotRun,
        Some(Ok(m)) => Input::Read(m),
        Some(Err(e)) => Input::Unreadable(e),
    };
    let mut rows = Vec::new();
    for (otcp, pp) in [("otcp-paper", "pp-paper"), ("otcp", "pp")] {
        if !typed.contains_key(otcp) && !typed.contains_key(pp) {
            continue;
        }
        rows.push(convergence_claim("OTCP", 40.0, otcp, get(otcp)));
        rows.push(precise_claim(otcp, get(otcp)));
        rows.push(convergence_claim("PP-OTCP", 50.0, pp, get(pp)));
        rows.push(funnel_claim(pp, get(pp)));
        rows.push(quadratic_violates_claim(otcp, get(otcp)));
    }
    for suite in FINAL_POLICY_SUITES {
        match get(suite) {
            Input::Read(m) => {
                rows.extend(final_policy_claim(suite, m));
                rows.extend(learning_not_worse_claim(suite, m));
            }
            Input::Unreadable(e) => {
                // A check the file holds but that cannot be read is shown, not dropped.
                for (key, claim, paper, figure) in POLICY_CLAIMS {
                    if metrics[suite].get(key).is_some_and(|c| !c.is_null()) {
                        let figure = format!("[{figure}]({suite}/{figure}.png)");
                        rows.push(not_evaluated(
                            Input::Unreadable(e),
                            claim,
                            paper,
                            suite,
                            &figure,
                        ));
                    }
                }
            }
            Input::NotRun => {}
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use sim::Status;

    /// A whole `metrics.json` object of a suite (every key of [`SuiteMetrics`]).
    fn suite(status: Status, converged: bool, tc: f64, ratios: [f64; 4]) -> Value {
        let violated = ratios.iter().any(|r| *r >= 1.0);
        let m = sim::Metrics {
            status,
            failure: None,
            t_end_s: 100.0,
            steps: 100_000,
            dt: 1e-3,
            integrator: sim::Integrator::Rk4,
            replay: Some(critic::Replay::Reevaluated),
            recorder: Some(sim::Recorder::SvMax),
            final_weights: vec![1.0, 2.0],
            initial_weights: vec![0.0, 0.0],
            weight_change_norm: 5f64.sqrt(),
            convergence_time_s: Some(tc),
            convergence_time_paper_s: Some(tc),
            wdot_norm_last_1s: Some(1e-6),
            hjb_residual_rms: Some(1e-5),
            converged,
            max_funnel_ratio: ratios.to_vec(),
            max_funnel_ratio_after_10s: Some(ratios.to_vec()),
            first_violation_time_s: violated.then_some(1.0),
            settling_time_s: sim::SettlingTimes {
                below_1e_2: Some(5.0),
                below_1e_3: None,
            },
            rms_error_last_20s: 1e-3,
            control_energy: 10.0,
            feedback_energy: 1.0,
            cost_integral: Some(2.0),
            comparison_cost_integral: Some(0.9),
            saturated_time_s: None,
            buffer: None,
        };
        let mut v = serde_json::to_value(&m).expect("metrics serialise");
        v["final_policy_check"] = Value::Null;
        v["initial_policy_check"] = Value::Null;
        v["deviations"] = json!(["x"]);
        v
    }

    fn one(name: &str, v: Value) -> BTreeMap<String, Value> {
        BTreeMap::from([(name.to_string(), v)])
    }

    #[test]
    fn a_whole_metrics_object_reads_back_as_written() {
        let v = suite(Status::Completed, true, 30.0, [0.5; 4]);
        let m = SuiteMetrics::from_json(&v).expect("reads");
        assert_eq!(
            serde_json::to_value(&m.run)
                .ok()
                .as_ref()
                .map(|r| &r["t_end_s"]),
            Some(&json!(100.0))
        );
        assert_eq!(m.run.first_violation_time_s, None);
        assert_eq!(m.final_policy_check, None);
    }

    /// The defect the typed reading exists for: `first_violation_time_s` absent must not read
    /// as `null` ("no violation") and let the funnel claim hold.
    #[test]
    fn a_missing_key_is_not_applicable_never_a_default() {
        for key in [
            "first_violation_time_s",
            "converged",
            "status",
            "initial_policy_check",
            "settling_time_s",
        ] {
            let mut pp = suite(Status::Completed, true, 30.0, [0.5; 4]);
            pp.as_object_mut().expect("an object").remove(key);
            let rows = claims(&one("pp", pp));
            assert!(!rows.is_empty());
            for r in rows.iter().filter(|r| r.suite == "pp") {
                assert_eq!(r.verdict, Verdict::NotApplicable, "{key}: {r:?}");
                assert!(r.measured.contains(key), "{key}: {}", r.measured);
            }
        }
        // Nested keys too: a failure without `time_s`.
        let mut pp = suite(Status::BarrierCrossed, false, 1.0, [0.9, 0.4, 0.3, 1.0]);
        pp["failure"] = json!({"kind": "error_barrier", "index": 4, "value": 1.0, "bound": 1.0, "message": "e4"});
        let rows = claims(&one("pp", pp));
        let funnel = rows
            .iter()
            .find(|r| r.claim.contains("stays inside"))
            .expect("row");
        assert_eq!(funnel.verdict, Verdict::NotApplicable);
        assert!(funnel.measured.contains("time_s"), "{}", funnel.measured);
    }

    /// A status that is none of `sim::Status`'s values (not written by this program) makes
    /// the suite unreadable, with serde's message naming it: no claim reads it as completed or
    /// not.
    #[test]
    fn an_unknown_status_is_not_applicable_and_named() {
        let mut pp = suite(Status::Completed, true, 30.0, [0.5; 4]);
        pp["status"] = json!("finished");
        let rows = claims(&one("pp", pp));
        let on_pp: Vec<_> = rows.iter().filter(|r| r.suite == "pp").collect();
        assert!(!on_pp.is_empty());
        for r in on_pp {
            assert_eq!(r.verdict, Verdict::NotApplicable, "{r:?}");
            assert!(
                r.measured.contains("unknown variant `finished`"),
                "{}",
                r.measured
            );
        }
    }

    #[test]
    fn a_value_of_the_wrong_type_is_not_applicable() {
        let mut pp = suite(Status::Completed, true, 30.0, [0.5; 4]);
        pp["converged"] = json!("yes");
        let rows = claims(&one("pp", pp));
        let conv = rows
            .iter()
            .find(|r| r.claim.starts_with("PP-OTCP: W"))
            .expect("row");
        assert_eq!(conv.verdict, Verdict::NotApplicable);
        assert!(conv.measured.contains("unreadable"), "{}", conv.measured);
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
        pp["failure"] = json!({"kind": "error_barrier", "time_s": 0.8, "index": 4,
            "value": 0.2, "bound": 0.2, "message": "e4"});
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
        let check = |first: Option<f64>, r0: f64, cost: Option<f64>| {
            json!({"status": "completed", "first_violation_time_s": first,
                "max_funnel_ratio": [r0, 0.4, 0.3, 0.6], "comparison_cost_integral": cost})
        };
        let mut pp = suite(Status::Completed, false, 90.0, [0.5, 0.4, 0.3, 0.6]);
        pp["final_policy_check"] = check(Some(2.5), 1.2, None);
        pp["initial_policy_check"] = check(None, 0.5, Some(0.8));
        let mut conv = suite(Status::Completed, true, 20.0, [0.5, 0.4, 0.3, 0.6]);
        conv["final_policy_check"] = check(None, 0.5, Some(0.91));
        conv["initial_policy_check"] = check(None, 0.5, Some(0.95));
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
        // An unreadable suite keeps its policy rows, not applicable.
        let mut bad = m["pp"].clone();
        bad.as_object_mut().expect("object").remove("dt");
        let rows = claims(&one("pp", bad));
        let na: Vec<&ClaimRow> = rows
            .iter()
            .filter(|r| r.claim == FINAL_POLICY_CLAIM || r.claim == NOT_WORSE_CLAIM)
            .collect();
        assert_eq!(na.len(), 2);
        assert!(na
            .iter()
            .all(|r| r.verdict == Verdict::NotApplicable && r.measured.contains("dt")));
    }
}
