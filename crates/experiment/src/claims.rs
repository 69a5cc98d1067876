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

#[doc(hidden)]
pub const FINAL_POLICY_CLAIM: &str = "the learned policy keeps the funnel on its own (final weights as a fixed policy, no learning, same x0 and horizon)";
#[doc(hidden)]
pub const NOT_WORSE_CLAIM: &str = "learning never makes it worse: the learning run's PP cost <= its initial weights' as a fixed policy";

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
