//! `REPORT.md`, rendered: the claims of the paper with the measured value and a verdict each
//! (computed by [`experiment::claims`] on the typed records), the comparison with the
//! baselines, the tried configurations, the pre-flight results, the deviations per suite, and
//! a summary table. Every cell is read from the suites' [`RunRecord`]s, which their
//! `metrics.json` files hold; only the free-form `config` object is read as JSON.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use experiment::claims::{claims, failure_text};
use experiment::record::{Optimal, RunRecord};
use experiment::Suite;
use serde_json::Value;

/// A number as `metrics.json` holds it: a non-finite value is written `null`, and reads as
/// none.
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn fmt_opt(x: Option<f64>, unit: &str) -> String {
    match x.and_then(finite) {
        Some(x) => format!("{}{unit}", sig(x)),
        None => "null".to_string(),
    }
}

pub use experiment::sig;

/// The finite entries of a ratio list (a non-finite one is `null` in the file).
fn ratios(r: &[f64]) -> Vec<f64> {
    r.iter().copied().filter(|x| x.is_finite()).collect()
}

/// The basis pre-flight of every learning suite (SPEC §12).
#[must_use]
pub fn basis_preflight_section(metrics: &BTreeMap<String, RunRecord>) -> Option<String> {
    let mut out = String::new();
    for (name, m) in metrics {
        let Some(p) = &m.basis_preflight else {
            continue;
        };
        let _ = writeln!(
            out,
            "| `{name}` | {} | {} / {} | {} | {} | {} |",
            p.samples,
            p.rank,
            p.required_rank,
            fmt_opt(Some(p.lqr_value_residual), ""),
            p.admissible,
            if p.warnings.is_empty() {
                "none".to_string()
            } else {
                // The null directions are listed in metrics.json; the table keeps the sentence.
                escape(
                    &p.warnings
                        .iter()
                        .map(|w| w.split(" (").next().unwrap_or(w))
                        .collect::<Vec<_>>()
                        .join(" / "),
                )
            },
        );
    }
    (!out.is_empty()).then(|| {
        format!(
            "Before every learning run: the rank of the stacked Bellman regressors `Y = dPhi (F + G mu0)` under the initial policy at samples of the reference over the horizon with seeded `e` inside the initial funnel (the weights a buffer of such points can determine), the relative least-squares residual of the LQR value `e^T P e` projected on the basis, and whether `W0`'s policy is stabilising on the linearisation at every sampled reference point. The null directions are in each suite's `metrics.json` (`basis_preflight.null_space`).\n\n| suite | samples | rank / required | LQR value residual | W0 admissible | warnings |\n|---|---|---|---|---|---|\n{out}"
        )
    })
}

/// A compact text of a JSON setting (`{"lqr_pp":{"design_time":0.0}}` -> `lqr_pp design_time=0`).
fn compact(v: Option<&Value>) -> String {
    match v {
        None | Some(Value::Null) => "-".into(),
        Some(Value::String(s)) => s.split(" (").next().unwrap_or(s).to_string(),
        Some(Value::Object(o)) => o
            .iter()
            .map(|(k, v)| match v {
                Value::Object(_) => format!("{k} {}", compact(Some(v))),
                Value::Array(a) if a.len() > 4 => format!("{k}=[{} values]", a.len()),
                other => format!("{k}={}", compact(Some(other))),
            })
            .collect::<Vec<_>>()
            .join(" "),
        Some(Value::Array(a)) if a.len() > 4 => format!("[{} values]", a.len()),
        Some(other) => other.to_string(),
    }
}

/// `k_c=… k_e=…`, with the normalisation and the leakage when on.
fn law_summary(l: &Value) -> String {
    let text = |k: &str| l.get(k).map_or_else(|| "?".into(), ToString::to_string);
    let mut out = format!("k_c={} k_e={}", text("k_c"), text("k_e"));
    if l.get("normalise").and_then(Value::as_bool) == Some(true) {
        out.push_str(" normalised");
    }
    if let Some(v) = l
        .get("leakage")
        .and_then(Value::as_f64)
        .filter(|v| *v > 0.0)
    {
        out.push_str(&format!(" leakage={v}"));
    }
    out
}

/// The recorder of a run's buffer settings (from its `config`), with its first recording time
/// when not 0; the run's own `recorder` without them.
fn recorder_text(buffer: Option<&Value>, fallback: Option<sim::Recorder>) -> String {
    let Some(b) = buffer else {
        return fallback.map_or("-", sim::Recorder::as_str).to_string();
    };
    let start = b
        .get("record_start")
        .and_then(Value::as_f64)
        .filter(|t| *t > 0.0)
        .map_or_else(String::new, |t| format!(", from t = {t} s"));
    let sliding = if b.get("sliding").and_then(Value::as_bool) == Some(true) {
        ", sliding window"
    } else {
        ""
    };
    format!("{}{sliding}{start}", compact(b.get("recorder")))
}

/// One row of the tried-configurations table (issue 11): what was run and what it gave.
fn configuration_row(label: &str, m: &RunRecord, lqr_cost: Option<f64>) -> String {
    let run = &m.metrics;
    let cfg = m.config.as_ref();
    let ctl = cfg.and_then(|c| c.get("controller"));
    let law = ctl.and_then(|c| c.get("law"));
    let law_text = format!(
        "{} {}",
        run.replay.map_or("-", critic::Replay::as_str),
        law.map_or_else(|| "-".into(), law_summary)
    );
    let r = ratios(&run.max_funnel_ratio);
    let cost = ranking_cost(m).filter(|_| m.completed());
    let rel = match (cost, lqr_cost) {
        (Some(c), Some(l)) if l > 0.0 => sig(c / l),
        _ => "n/a".into(),
    };
    let check_text = m.final_policy_check.as_ref().map_or_else(
        || "-".into(),
        |c| {
            format!(
                "{}{}, cost {}",
                c.status,
                c.first_violation_time_s.and_then(finite).map_or_else(
                    || ", funnel kept".to_string(),
                    |t| format!(", leaves the funnel at {} s", sig(t))
                ),
                fmt_opt(c.comparison_cost_integral, "")
            )
        },
    );
    let w0_rel = match (
        cost,
        m.initial_policy_check
            .as_ref()
            .and_then(|c| c.comparison_cost_integral.and_then(finite)),
    ) {
        (Some(c), Some(f)) if f > 0.0 => format!("{:+.2e}", (c - f) / f),
        _ => "n/a".into(),
    };
    let rank = m.basis_preflight.as_ref().map_or_else(
        || "-".into(),
        |p| format!("{} / {}", p.rank, p.required_rank),
    );
    format!(
        "| {label} | {} | {} | {} | {} | {}{} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
        escape(&compact(cfg.and_then(|c| c.get("basis")))),
        escape(&recorder_text(
            ctl.and_then(|c| c.get("buffer")),
            run.recorder
        )),
        escape(&law_text),
        escape(&compact(ctl.and_then(|c| c.get("initial_weights")))),
        run.converged,
        if m.completed() {
            String::new()
        } else {
            format!(" ({} at {} s)", run.status, fmt_opt(Some(run.t_end_s), ""))
        },
        fmt_opt(Some(run.weight_change_norm), ""),
        fmt_opt(run.convergence_time_s, ""),
        fmt_opt(run.wdot_norm_last_1s, ""),
        fmt_opt(run.hjb_residual_rms, ""),
        if r.is_empty() {
            "n/a".into()
        } else {
            sig(r.iter().copied().fold(0.0_f64, f64::max))
        },
        rel,
        w0_rel,
        escape(&check_text),
        rank,
    )
}

/// The table of every tried learning configuration (issue 11): the learning suites of this
/// reproduction and the `tried` runs (label, metrics), failures included.
#[must_use]
pub fn configurations_table(
    metrics: &BTreeMap<String, RunRecord>,
    tried: &[(String, RunRecord)],
) -> Option<String> {
    let lqr_cost = of(metrics, Suite::BaselineLqr).and_then(ranking_cost);
    let mut rows = Vec::new();
    for (name, m) in metrics {
        if m.final_policy_check.is_some() {
            rows.push(configuration_row(&format!("`{name}`"), m, lqr_cost));
        }
    }
    for (label, m) in tried {
        rows.push(configuration_row(&escape(label), m, lqr_cost));
    }
    if rows.is_empty() {
        return None;
    }
    Some(format!(
        "One row per tried learning configuration; failures stay in the table. *converged* is SPEC §7's rule (completed, convergence before 0.8 T, mean |Wdot| over the last second < 1e-4, HJB residual RMS < 1e-3); *PP cost / baseline-lqr* compares `comparison_cost_integral` of completed runs; *vs W0* is `(cost − cost of W0 as a fixed policy) / cost of W0` (negative: learning lowered the cost); the final-policy check applies the final weights as a fixed policy from the same `x0` over the same horizon; the pre-flight rank is the identifiable rank of the basis under the initial policy.\n\n| configuration | basis | recorder | law / gains | W0 | converged? | \\|W(T) − W(0)\\| | convergence [s] | mean \\|Wdot\\| last 1 s | HJB residual RMS | max funnel ratio | PP cost / baseline-lqr | PP cost vs W0 as a fixed policy (relative) | final-policy check (status, cost) | pre-flight rank |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n{}\n",
        rows.join("\n")
    ))
}

/// Controllers of the comparison, in table order, with a short description.
pub const COMPARED: [(Suite, &str); 15] = [
    (Suite::Pp, "learned, PP cost (working)"),
    (Suite::Otcp, "learned, quadratic cost (working)"),
    (
        Suite::PpRobust,
        "learned, PP cost, online identification + funnel guard",
    ),
    (
        Suite::PpConverged,
        "learned, PP cost, configuration that converges",
    ),
    (
        Suite::PpLearned,
        "learned, policy iteration with evaluated switches",
    ),
    (Suite::BaselineLqr, "fixed projected-LQR critic"),
    (
        Suite::BaselineLqrPp,
        "fixed LQR critic designed for the PP cost",
    ),
    (Suite::BaselineCtpd, "computed torque + PD"),
    (Suite::BaselinePpc, "model-free PPC (no model)"),
    (
        Suite::BaselineNmpc,
        "NMPC of the PP cost on the model (iLQR, 0.5 s horizon, 25 ms steps)",
    ),
    (
        Suite::BaselineCbf,
        "fixed LQR-PP critic behind a CBF-QP filter of the funnel",
    ),
    (Suite::BaselineFeedforward, "u = nu (W0 = 0)"),
    (
        Suite::BaselineOptimal,
        "the optimum J* of the PP cost (iLQR on [0, T_opt], then LQR-PP; SPEC §15)",
    ),
    (Suite::PpPaper, "learned, PP cost (literal)"),
    (Suite::OtcpPaper, "learned, quadratic cost (literal)"),
];

/// The record of `suite`, when it ran.
fn of(metrics: &BTreeMap<String, RunRecord>, suite: Suite) -> Option<&RunRecord> {
    metrics.get(suite.as_str())
}

/// Wall time per simulated step (µs) of a run: `wall_time_s` over `t_end_s / dt` (every
/// suite's whole closed loop, the integrator included; the controller's own time is what the
/// benches measure).
fn per_step_us(m: &RunRecord) -> Option<f64> {
    let wall = finite(m.wall_time_s)?;
    let t = finite(m.metrics.t_end_s)?;
    let dt = m.metrics.dt;
    (t > 0.0 && dt > 0.0).then(|| 1e6 * wall / (t / dt))
}

/// The NMPC's solve statistics and the CBF filter's interventions (metrics `nmpc`, `cbf`),
/// with the compute per step of every compared controller.
#[must_use]
pub fn alternatives(metrics: &BTreeMap<String, RunRecord>) -> Option<String> {
    let nmpc = of(metrics, Suite::BaselineNmpc).and_then(|m| m.nmpc.as_ref());
    let cbf = of(metrics, Suite::BaselineCbf).and_then(|m| m.cbf.as_ref());
    if nmpc.is_none() && cbf.is_none() {
        return None;
    }
    let mut out = String::new();
    let us = |v: Option<f64>| {
        v.and_then(finite)
            .map_or_else(|| "n/a".into(), |x| sig(1e6 * x))
    };
    if let Some(n) = nmpc {
        let _ = writeln!(
            out,
            "`baseline-nmpc` solves the horizon problem of the PP cost on the model every `step` from the measured state (the iLQR of `control::optimal`, warm-started from the shifted plan, at most `max_iterations`); a failed solve applies the shifted plan, or the LQR law without one (never a zero input). Solve times are wall-clock times of each sample under the reproduction's parallel load: a sample does at most `iterations max + 1` linearisations of the horizon (and a cold start at most twice that), so a tail far above that many medians is time the thread was not running, not solver work (`cargo bench -p prescribed-benches --bench baselines` times one sample alone).\n\n| samples | solve time median / p99 / max [µs] | iterations mean / max | not converged | failures | applied shifted plan / LQR law | cold starts |\n|---|---|---|---|---|---|---|\n| {} | {} / {} / {} | {} / {} | {} | {} | {} / {} | {} |\n",
            n.samples,
            us(n.solve_time_median_s),
            us(n.solve_time_p99_s),
            us(n.solve_time_max_s),
            fmt_opt(n.iterations_mean, ""),
            n.iterations_max,
            n.not_converged,
            n.failures,
            n.applied_shifted_plan,
            n.applied_lqr,
            n.cold_starts,
        );
    }
    if let Some(c) = cbf {
        let _ = writeln!(
            out,
            "`baseline-cbf` filters the fixed LQR-PP policy by the QP `min (u − u_nom)ᵀR(u − u_nom)` under the high-order CBF conditions of the funnel (Clarabel; statistics at every step start, QPs at every evaluation).\n\n| steps | interventions (fraction) | max / mean correction \\|u − u_nom\\| [N·m] | QPs solved | infeasible (relaxed QP applied) | nominal applied (solver failed) | smallest barrier margin |\n|---|---|---|---|---|---|---|\n| {} | {} ({}) | {} / {} | {} | {} | {} | {} |\n",
            c.steps,
            c.interventions,
            fmt_opt(Some(c.intervention_fraction), ""),
            fmt_opt(Some(c.max_correction), ""),
            fmt_opt(Some(c.mean_correction), ""),
            c.qp_solves,
            c.infeasible,
            c.applied_nominal,
            fmt_opt(Some(c.min_margin), ""),
        );
    }
    let _ = writeln!(
        out,
        "Compute per simulated step (the suite's wall time over its steps, the integrator and the true plant included; under the reproduction's parallel load):\n\n| controller | µs per step |\n|---|---|"
    );
    for (name, _) in COMPARED {
        if let Some(m) = of(metrics, name) {
            let _ = writeln!(
                out,
                "| `{name}` | {} |",
                per_step_us(m).map_or_else(|| "n/a".into(), sig)
            );
        }
    }
    Some(out)
}

fn ranking_cost(m: &RunRecord) -> Option<f64> {
    m.metrics.comparison_cost_integral.and_then(finite)
}

/// `J*` of `baseline-optimal` (its `optimal.j_star`), when it ran.
#[must_use]
pub fn optimum(metrics: &BTreeMap<String, RunRecord>) -> Option<f64> {
    match of(metrics, Suite::BaselineOptimal)?.optimal.as_ref()? {
        Some(Optimal::Suite(o)) => finite(o.j_star),
        Some(Optimal::Plant(o)) => finite(o.j_star),
        None => None,
    }
}

/// The comparison of every controller on the same funnel and the same (PP) cost.
pub fn comparison(metrics: &BTreeMap<String, RunRecord>) -> Option<String> {
    if !COMPARED
        .iter()
        .any(|(n, _)| metrics.contains_key(n.as_str()))
    {
        return None;
    }
    let mut out = String::new();
    let lqr_cost = of(metrics, Suite::BaselineLqr).and_then(ranking_cost);
    let _ = writeln!(
        out,
        "Every controller is judged on the same funnel (the PP-OTCP `alpha`, `rho`) and the same cost: the `pp` suite's PP running cost `P(eta, t) + mu^T R mu` with the loose reference barrier, integrated over the run (`comparison_cost_integral`; `null` when the run crosses a barrier, where the cost is undefined). `∫ u^T u` is in (N·m)²·s. *Gap to J\\** is `optimality_gap = cost / J* − 1` (SPEC §15), `J*` the optimum of the same cost from the same `x0` (`baseline-optimal`; n/a without it).\n"
    );
    let _ = writeln!(
        out,
        "| controller | what | status | first funnel violation [s] | max funnel ratio e1, e2, e3, e4 | settling \\|e\\| < 1e-2 / 1e-3 [s] | ∫ u^T u dt | PP cost ∫ Θ dt | cost / baseline-lqr | gap to J\\* |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for (name, what) in COMPARED {
        let Some(m) = of(metrics, name) else {
            continue;
        };
        let run = &m.metrics;
        let r = ratios(&run.max_funnel_ratio);
        // A run that ended early integrated its cost over a shorter horizon: not comparable.
        let cost = ranking_cost(m).filter(|_| m.completed());
        let rel = match (cost, lqr_cost) {
            (Some(c), Some(l)) if l > 0.0 => sig(c / l),
            _ if !m.completed() => "n/a (ended early)".into(),
            _ => "n/a".into(),
        };
        let status_text = if m.completed() {
            run.status.to_string()
        } else {
            format!("{} at {} s", run.status, fmt_opt(Some(run.t_end_s), ""))
        };
        let _ = writeln!(
            out,
            "| `{name}` | {what} | {status_text} | {} | {} | {} / {} | {} | {} | {rel} | {} |",
            fmt_opt(run.first_violation_time_s, ""),
            if r.is_empty() {
                "n/a".into()
            } else {
                r.iter().map(|x| sig(*x)).collect::<Vec<_>>().join(", ")
            },
            fmt_opt(run.settling_time_s.below_1e_2, ""),
            fmt_opt(run.settling_time_s.below_1e_3, ""),
            fmt_opt(Some(run.control_energy), ""),
            fmt_opt(cost, ""),
            m.optimality_gap
                .flatten()
                .and_then(finite)
                .map_or_else(|| "n/a".into(), |g| format!("{:+.2} %", 100.0 * g)),
        );
    }
    let cost_of = |s: Suite| of(metrics, s).and_then(ranking_cost);
    let pct = |a: f64, b: f64| 100.0 * (b - a) / b;
    let mut sentence = String::new();
    if let Some(pp) = cost_of(Suite::Pp) {
        match cost_of(Suite::BaselineLqr) {
            Some(l) => {
                let _ = write!(
                    sentence,
                    "Learning (`pp`) {} the PP cost by {:.1} % against the fixed LQR policy it starts from (`baseline-lqr`: {} vs {})",
                    if pp <= l { "lowers" } else { "raises" },
                    pct(pp, l).abs(),
                    sig(pp),
                    sig(l)
                );
            }
            None => {
                let _ = write!(sentence, "The fixed LQR policy was not run");
            }
        }
        match cost_of(Suite::BaselineCtpd) {
            Some(c) => {
                let _ = write!(
                    sentence,
                    ", and is {:.1} % {} than computed torque + PD (`baseline-ctpd`: {})",
                    pct(pp, c).abs(),
                    if pp <= c { "cheaper" } else { "dearer" },
                    sig(c)
                );
            }
            None => {
                let _ = write!(
                    sentence,
                    "; computed torque + PD was not run or crossed the funnel"
                );
            }
        }
        let _ = write!(sentence, ".");
        if let Some(q) = cost_of(Suite::Otcp) {
            let _ = write!(
                sentence,
                " The quadratic-cost learner (`otcp`), started from the same LQR policy, scores {} on the same PP cost: {}.",
                sig(q),
                if q < pp {
                    format!("{:.1} % lower than `pp`, so the barrier terms do not pay for themselves on this run", pct(q, pp).abs())
                } else {
                    format!("{:.1} % higher than `pp`", pct(q, pp).abs())
                }
            );
        }
        if let (Some(m), Some(l)) = (of(metrics, Suite::Pp), of(metrics, Suite::BaselineLqr)) {
            let rp = ratios(&m.metrics.max_funnel_ratio);
            let rl = ratios(&l.metrics.max_funnel_ratio);
            let _ = write!(
                sentence,
                " Both keep the funnel: largest ratio {} (pp) and {} (baseline-lqr).",
                rp.iter().copied().fold(0.0_f64, f64::max).pipe(sig),
                rl.iter().copied().fold(0.0_f64, f64::max).pipe(sig),
            );
        }
    }
    if let Some(j) = optimum(metrics) {
        let _ = write!(
            sentence,
            " The optimum of this cost from this start is J* = {} (`baseline-optimal`){}.",
            sig(j),
            cost_of(Suite::Pp).map_or_else(String::new, |pp| format!(
                ": `pp` is {:.1} % above it",
                100.0 * (pp / j - 1.0)
            ))
        );
    }
    if !sentence.is_empty() {
        let _ = writeln!(
            out,
            "\n**What learning buys, by the numbers.** {sentence}\n"
        );
    }
    let _ = writeln!(
        out,
        "Figures: [compare/controllers-e1](compare/controllers-e1.png) … [e4](compare/controllers-e4.png) (every controller with the funnel), [compare/cost](compare/cost.png) (cost and control energy per controller).\n"
    );
    Some(out)
}

/// `x.pipe(f)` = `f(x)`, for readable chains.
trait Pipe: Sized {
    fn pipe<T>(self, f: impl FnOnce(Self) -> T) -> T {
        f(self)
    }
}
impl Pipe for f64 {}

fn escape(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// The whole `REPORT.md`.
pub fn render(
    metrics: &BTreeMap<String, RunRecord>,
    header: &str,
    known_lqr: Option<&str>,
    tried: &[(String, RunRecord)],
) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# Reproduction report\n");
    let _ = writeln!(out, "{header}\n");
    let _ = writeln!(
        out,
        "Each verdict below is computed from the `metrics.json` of the suite named in its row, with the rule given in the *measured* column. `*-paper` suites are the paper's literal settings (with SPEC [R1] [R3] [R4] only); `otcp` and `pp` are the working configurations of SPEC §10, whose departures are listed per suite below.\n"
    );
    let _ = writeln!(out, "## Claims of the paper\n");
    let _ = writeln!(
        out,
        "| claim | paper | suite | measured | verdict | figure |\n|---|---|---|---|---|---|"
    );
    for r in claims(metrics) {
        let _ = writeln!(
            out,
            "| {} | {} | `{}` | {} | **{}** | {} |",
            escape(&r.claim),
            escape(&r.paper),
            r.suite,
            escape(&r.measured),
            r.verdict.as_str(),
            r.figure
        );
    }
    if let Some(c) = comparison(metrics) {
        let _ = writeln!(out, "\n## Comparison with baselines\n\n{c}");
    }
    if let Some(c) = alternatives(metrics) {
        let _ = writeln!(
            out,
            "\n## What an engineer would pick instead: NMPC and a CBF safety filter\n\n{c}"
        );
    }
    if let Some(t) = configurations_table(metrics, tried) {
        let _ = writeln!(out, "\n## Tried learning configurations (issue 11)\n\n{t}");
    }
    if let Some(p) = basis_preflight_section(metrics) {
        let _ = writeln!(out, "\n## Basis pre-flight (SPEC §12)\n\n{p}");
    }
    let _ = writeln!(out, "\n## Summary per suite\n");
    let _ = writeln!(
        out,
        "| suite | status | t_end [s] | failure | convergence [s] | max funnel ratio e1..e4 | RMS e (last 20 s) | buffer rank B / rank B^T B / required | full rank at [s] | wall [s] |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for (name, m) in metrics {
        let run = &m.metrics;
        let r = ratios(&run.max_funnel_ratio);
        let _ = writeln!(
            out,
            "| `{name}` | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            run.status,
            fmt_opt(Some(run.t_end_s), ""),
            escape(&failure_text(run)),
            fmt_opt(run.convergence_time_s, ""),
            if r.is_empty() {
                "n/a".to_string()
            } else {
                r.iter().map(|x| sig(*x)).collect::<Vec<_>>().join(", ")
            },
            fmt_opt(Some(run.rms_error_last_20s), ""),
            run.buffer.as_ref().map_or_else(
                || "n/a".into(),
                |b| format!("{} / {} / {}", b.rank_b, b.rank_bbt, b.required_rank)
            ),
            fmt_opt(run.buffer.as_ref().and_then(|b| b.full_rank_time_s), ""),
            fmt_opt(Some(m.wall_time_s), ""),
        );
    }
    let _ = writeln!(out, "\n## Pre-flight checks (SPEC [R2])\n");
    let _ = writeln!(out, "| suite | feasible | failure |\n|---|---|---|");
    for (name, m) in metrics {
        let Some(p) = &m.preflight else {
            continue;
        };
        let failure = p.failure.as_ref().map_or("", |f| f.message.as_str());
        let _ = writeln!(out, "| `{name}` | {} | {} |", p.feasible, escape(failure));
    }
    let _ = writeln!(
        out,
        "\n## Deviations from the paper's literal setting, per suite\n"
    );
    for (name, m) in metrics {
        let devs = m.deviations.as_deref().unwrap_or_default();
        let _ = writeln!(out, "### `{name}`\n");
        if devs.is_empty() {
            let _ = writeln!(out, "- none\n");
        } else {
            for d in devs {
                let _ = writeln!(out, "- {d}");
            }
            let _ = writeln!(out);
        }
    }
    if let Some(k) = known_lqr {
        let _ = writeln!(out, "## Known answers (`known-lqr`, SPEC §8)\n\n{k}\n");
    }
    out
}
