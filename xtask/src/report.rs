//! `REPORT.md`, rendered: the claims of the paper with the measured value and a verdict each
//! (computed by [`experiment::claims`] on the typed metrics), the comparison with the
//! baselines, the tried configurations, the pre-flight results, the deviations per suite, and
//! a summary table. Every cell is read from the `metrics.json` objects written beside it.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use experiment::claims::claims;
use serde_json::Value;
use sim::Status;

fn num(v: &Value, key: &str) -> Option<f64> {
    v.get(key).and_then(Value::as_f64)
}

fn fmt_opt(x: Option<f64>, unit: &str) -> String {
    match x {
        Some(x) => format!("{}{unit}", sig(x)),
        None => "null".to_string(),
    }
}

pub use experiment::sig;

/// `status` as written, for the report's text (`missing` when absent).
fn status_str(m: &Value) -> &str {
    m.get("status").and_then(Value::as_str).unwrap_or("missing")
}

/// Whether the run completed: its `status` is [`Status::Completed`] (an absent status, or one
/// that is none of [`Status`]'s values, is not).
fn completed(m: &Value) -> bool {
    m.get("status")
        .and_then(|s| serde_json::from_value::<Status>(s.clone()).ok())
        == Some(Status::Completed)
}

fn ratios(m: &Value, key: &str) -> Vec<f64> {
    m.get(key)
        .and_then(Value::as_array)
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

fn failure_text(m: &Value) -> String {
    match m.get("failure") {
        Some(f) if !f.is_null() => {
            let kind = f.get("kind").and_then(Value::as_str).unwrap_or("?");
            let t = f.get("time_s").and_then(Value::as_f64);
            let msg = f.get("message").and_then(Value::as_str).unwrap_or("");
            format!(
                "{kind} at t = {} s: {msg}",
                t.map(sig).unwrap_or_else(|| "?".into())
            )
        }
        _ => String::new(),
    }
}

/// The basis pre-flight of every learning suite (SPEC §12).
#[must_use]
pub fn basis_preflight_section(metrics: &BTreeMap<String, Value>) -> Option<String> {
    let mut out = String::new();
    for (name, m) in metrics {
        let Some(p) = m.get("basis_preflight").filter(|p| !p.is_null()) else {
            continue;
        };
        let u = |k: &str| {
            p.get(k)
                .and_then(Value::as_u64)
                .map_or_else(|| "?".into(), |v| v.to_string())
        };
        let warnings: Vec<&str> = p
            .get("warnings")
            .and_then(Value::as_array)
            .map(|a| a.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        let _ = writeln!(
            out,
            "| `{name}` | {} | {} / {} | {} | {} | {} |",
            u("samples"),
            u("rank"),
            u("required_rank"),
            fmt_opt(num(p, "lqr_value_residual"), ""),
            p.get("admissible")
                .and_then(Value::as_bool)
                .map_or_else(|| "?".into(), |b| b.to_string()),
            if warnings.is_empty() {
                "none".to_string()
            } else {
                // The null directions are listed in metrics.json; the table keeps the sentence.
                escape(
                    &warnings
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

/// The recorder of a run's buffer settings, with its first recording time when not 0.
fn recorder_text(buffer: Option<&Value>, fallback: Option<&Value>) -> String {
    let Some(b) = buffer else {
        return compact(fallback);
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
fn configuration_row(label: &str, m: &Value, lqr_cost: Option<f64>) -> String {
    let cfg = m.get("config");
    let ctl = cfg.and_then(|c| c.get("controller"));
    let law = ctl.and_then(|c| c.get("law"));
    let law_text = format!(
        "{} {}",
        m.get("replay").and_then(Value::as_str).unwrap_or("-"),
        law.map_or_else(|| "-".into(), law_summary)
    );
    let r = ratios(m, "max_funnel_ratio");
    let st = status_str(m);
    let cost = num(m, "comparison_cost_integral").filter(|_| completed(m));
    let rel = match (cost, lqr_cost) {
        (Some(c), Some(l)) if l > 0.0 => sig(c / l),
        _ => "n/a".into(),
    };
    let check = m.get("final_policy_check").filter(|c| !c.is_null());
    let check_text = check.map_or_else(
        || "-".into(),
        |c| {
            let first = num(c, "first_violation_time_s");
            format!(
                "{}{}, cost {}",
                c.get("status").and_then(Value::as_str).unwrap_or("?"),
                first.map_or_else(
                    || ", funnel kept".to_string(),
                    |t| format!(", leaves the funnel at {} s", sig(t))
                ),
                fmt_opt(num(c, "comparison_cost_integral"), "")
            )
        },
    );
    let w0_rel = match (
        cost,
        m.get("initial_policy_check")
            .and_then(|c| num(c, "comparison_cost_integral")),
    ) {
        (Some(c), Some(f)) if f > 0.0 => format!("{:+.2e}", (c - f) / f),
        _ => "n/a".into(),
    };
    let rank = m
        .get("basis_preflight")
        .filter(|p| !p.is_null())
        .map_or_else(
            || "-".into(),
            |p| {
                format!(
                    "{} / {}",
                    p.get("rank").and_then(Value::as_u64).unwrap_or(0),
                    p.get("required_rank").and_then(Value::as_u64).unwrap_or(0)
                )
            },
        );
    format!(
        "| {label} | {} | {} | {} | {} | {}{} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
        escape(&compact(cfg.and_then(|c| c.get("basis")))),
        escape(&recorder_text(
            ctl.and_then(|c| c.get("buffer")),
            m.get("recorder")
        )),
        escape(&law_text),
        escape(&compact(ctl.and_then(|c| c.get("initial_weights")))),
        m.get("converged").and_then(Value::as_bool).unwrap_or(false),
        if completed(m) {
            String::new()
        } else {
            format!(" ({st} at {} s)", fmt_opt(num(m, "t_end_s"), ""))
        },
        fmt_opt(num(m, "weight_change_norm"), ""),
        fmt_opt(num(m, "convergence_time_s"), ""),
        fmt_opt(num(m, "wdot_norm_last_1s"), ""),
        fmt_opt(num(m, "hjb_residual_rms"), ""),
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
    metrics: &BTreeMap<String, Value>,
    tried: &[(String, Value)],
) -> Option<String> {
    let lqr_cost = metrics.get("baseline-lqr").and_then(ranking_cost);
    let mut rows = Vec::new();
    for (name, m) in metrics {
        if m.get("final_policy_check").is_some_and(|c| !c.is_null()) {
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
pub const COMPARED: [(&str, &str); 15] = [
    ("pp", "learned, PP cost (working)"),
    ("otcp", "learned, quadratic cost (working)"),
    (
        "pp-robust",
        "learned, PP cost, online identification + funnel guard",
    ),
    (
        "pp-converged",
        "learned, PP cost, configuration that converges",
    ),
    (
        "pp-learned",
        "learned, policy iteration with evaluated switches",
    ),
    ("baseline-lqr", "fixed projected-LQR critic"),
    (
        "baseline-lqr-pp",
        "fixed LQR critic designed for the PP cost",
    ),
    ("baseline-ctpd", "computed torque + PD"),
    ("baseline-ppc", "model-free PPC (no model)"),
    (
        "baseline-nmpc",
        "NMPC of the PP cost on the model (iLQR, 0.5 s horizon, 25 ms steps)",
    ),
    (
        "baseline-cbf",
        "fixed LQR-PP critic behind a CBF-QP filter of the funnel",
    ),
    ("baseline-feedforward", "u = nu (W0 = 0)"),
    (
        "baseline-optimal",
        "the optimum J* of the PP cost (iLQR on [0, T_opt], then LQR-PP; SPEC §15)",
    ),
    ("pp-paper", "learned, PP cost (literal)"),
    ("otcp-paper", "learned, quadratic cost (literal)"),
];

/// Wall time per simulated step (µs) of a run: `wall_time_s` over `t_end_s / dt` (every
/// suite's whole closed loop, the integrator included; the controller's own time is what the
/// benches measure).
fn per_step_us(m: &Value) -> Option<f64> {
    let wall = num(m, "wall_time_s")?;
    let t = num(m, "t_end_s")?;
    let dt = m
        .get("config")?
        .get("run")
        .and_then(|r| num(r, "dt"))
        .unwrap_or(1e-3);
    (t > 0.0).then(|| 1e6 * wall / (t / dt))
}

/// The NMPC's solve statistics and the CBF filter's interventions (metrics `nmpc`, `cbf`),
/// with the compute per step of every compared controller.
#[must_use]
pub fn alternatives(metrics: &BTreeMap<String, Value>) -> Option<String> {
    let nmpc = metrics.get("baseline-nmpc").and_then(|m| m.get("nmpc"));
    let cbf = metrics.get("baseline-cbf").and_then(|m| m.get("cbf"));
    if nmpc.is_none() && cbf.is_none() {
        return None;
    }
    let mut out = String::new();
    let us = |v: Option<f64>| v.map_or_else(|| "n/a".into(), |x| sig(1e6 * x));
    // Counts as whole numbers (`sig` would write 0 as 0.000).
    let count = |v: Option<f64>| v.map_or_else(|| "null".into(), |x| format!("{x:.0}"));
    if let Some(n) = nmpc {
        let _ = writeln!(
            out,
            "`baseline-nmpc` solves the horizon problem of the PP cost on the model every `step` from the measured state (the iLQR of `control::optimal`, warm-started from the shifted plan, at most `max_iterations`); a failed solve applies the shifted plan, or the LQR law without one (never a zero input). Solve times are wall-clock times of each sample under the reproduction's parallel load: a sample does at most `iterations max + 1` linearisations of the horizon (and a cold start at most twice that), so a tail far above that many medians is time the thread was not running, not solver work (`cargo bench -p prescribed-benches --bench baselines` times one sample alone).\n\n| samples | solve time median / p99 / max [µs] | iterations mean / max | not converged | failures | applied shifted plan / LQR law | cold starts |\n|---|---|---|---|---|---|---|\n| {} | {} / {} / {} | {} / {} | {} | {} | {} / {} | {} |\n",
            count(num(n, "samples")),
            us(num(n, "solve_time_median_s")),
            us(num(n, "solve_time_p99_s")),
            us(num(n, "solve_time_max_s")),
            fmt_opt(num(n, "iterations_mean"), ""),
            count(num(n, "iterations_max")),
            count(num(n, "not_converged")),
            count(num(n, "failures")),
            count(num(n, "applied_shifted_plan")),
            count(num(n, "applied_lqr")),
            count(num(n, "cold_starts")),
        );
    }
    if let Some(c) = cbf {
        let _ = writeln!(
            out,
            "`baseline-cbf` filters the fixed LQR-PP policy by the QP `min (u − u_nom)ᵀR(u − u_nom)` under the high-order CBF conditions of the funnel (Clarabel; statistics at every step start, QPs at every evaluation).\n\n| steps | interventions (fraction) | max / mean correction \\|u − u_nom\\| [N·m] | QPs solved | infeasible (relaxed QP applied) | nominal applied (solver failed) | smallest barrier margin |\n|---|---|---|---|---|---|---|\n| {} | {} ({}) | {} / {} | {} | {} | {} | {} |\n",
            count(num(c, "steps")),
            count(num(c, "interventions")),
            fmt_opt(num(c, "intervention_fraction"), ""),
            fmt_opt(num(c, "max_correction"), ""),
            fmt_opt(num(c, "mean_correction"), ""),
            count(num(c, "qp_solves")),
            count(num(c, "infeasible")),
            count(num(c, "applied_nominal")),
            fmt_opt(num(c, "min_margin"), ""),
        );
    }
    let _ = writeln!(
        out,
        "Compute per simulated step (the suite's wall time over its steps, the integrator and the true plant included; under the reproduction's parallel load):\n\n| controller | µs per step |\n|---|---|"
    );
    for (name, _) in COMPARED {
        if let Some(m) = metrics.get(name) {
            let _ = writeln!(
                out,
                "| `{name}` | {} |",
                per_step_us(m).map_or_else(|| "n/a".into(), sig)
            );
        }
    }
    Some(out)
}

fn ranking_cost(m: &Value) -> Option<f64> {
    num(m, "comparison_cost_integral")
}

/// `J*` of `baseline-optimal` (its `optimal.j_star`), when it ran.
#[must_use]
pub fn optimum(metrics: &BTreeMap<String, Value>) -> Option<f64> {
    metrics
        .get(experiment::optimal::SUITE)
        .and_then(|m| m.get("optimal"))
        .and_then(|o| num(o, "j_star"))
}

/// The comparison of every controller on the same funnel and the same (PP) cost.
pub fn comparison(metrics: &BTreeMap<String, Value>) -> Option<String> {
    if !COMPARED.iter().any(|(n, _)| metrics.contains_key(*n)) {
        return None;
    }
    let mut out = String::new();
    let lqr_cost = metrics.get("baseline-lqr").and_then(ranking_cost);
    let _ = writeln!(
        out,
        "Every controller is judged on the same funnel (the PP-OTCP `alpha`, `rho`) and the same cost: the `pp` suite's PP running cost `P(eta, t) + mu^T R mu` with the loose reference barrier, integrated over the run (`comparison_cost_integral`; `null` when the run crosses a barrier, where the cost is undefined). `∫ u^T u` is in (N·m)²·s. *Gap to J\\** is `optimality_gap = cost / J* − 1` (SPEC §15), `J*` the optimum of the same cost from the same `x0` (`baseline-optimal`; n/a without it).\n"
    );
    let _ = writeln!(
        out,
        "| controller | what | status | first funnel violation [s] | max funnel ratio e1, e2, e3, e4 | settling \\|e\\| < 1e-2 / 1e-3 [s] | ∫ u^T u dt | PP cost ∫ Θ dt | cost / baseline-lqr | gap to J\\* |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    for (name, what) in COMPARED {
        let Some(m) = metrics.get(name) else {
            continue;
        };
        let r = ratios(m, "max_funnel_ratio");
        let settle = |k: &str| {
            m.get("settling_time_s")
                .and_then(|s| s.get(k))
                .and_then(Value::as_f64)
        };
        let st = status_str(m);
        // A run that ended early integrated its cost over a shorter horizon: not comparable.
        let cost = ranking_cost(m).filter(|_| completed(m));
        let rel = match (cost, lqr_cost) {
            (Some(c), Some(l)) if l > 0.0 => sig(c / l),
            _ if !completed(m) => "n/a (ended early)".into(),
            _ => "n/a".into(),
        };
        let status_text = if completed(m) {
            st.to_string()
        } else {
            format!("{st} at {} s", fmt_opt(num(m, "t_end_s"), ""))
        };
        let _ = writeln!(
            out,
            "| `{name}` | {what} | {status_text} | {} | {} | {} / {} | {} | {} | {rel} | {} |",
            fmt_opt(num(m, "first_violation_time_s"), ""),
            if r.is_empty() {
                "n/a".into()
            } else {
                r.iter().map(|x| sig(*x)).collect::<Vec<_>>().join(", ")
            },
            fmt_opt(settle("1e-2"), ""),
            fmt_opt(settle("1e-3"), ""),
            fmt_opt(num(m, "control_energy"), ""),
            fmt_opt(cost, ""),
            num(m, "optimality_gap")
                .map_or_else(|| "n/a".into(), |g| format!("{:+.2} %", 100.0 * g)),
        );
    }
    let cost_of = |n: &str| metrics.get(n).and_then(ranking_cost);
    let pct = |a: f64, b: f64| 100.0 * (b - a) / b;
    let mut sentence = String::new();
    if let Some(pp) = cost_of("pp") {
        match cost_of("baseline-lqr") {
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
        match cost_of("baseline-ctpd") {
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
        if let Some(q) = cost_of("otcp") {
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
        if let (Some(m), Some(l)) = (metrics.get("pp"), metrics.get("baseline-lqr")) {
            let rp = ratios(m, "max_funnel_ratio");
            let rl = ratios(l, "max_funnel_ratio");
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
            cost_of("pp").map_or_else(String::new, |pp| format!(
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
    metrics: &BTreeMap<String, Value>,
    header: &str,
    known_lqr: Option<&str>,
    tried: &[(String, Value)],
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
        let r = ratios(m, "max_funnel_ratio");
        let buf = m.get("buffer");
        let rank = buf.and_then(|b| b.get("rank_bbt")).and_then(Value::as_u64);
        let rank_b = buf.and_then(|b| b.get("rank_b")).and_then(Value::as_u64);
        let req = buf
            .and_then(|b| b.get("required_rank"))
            .and_then(Value::as_u64);
        let full = buf
            .and_then(|b| b.get("full_rank_time_s"))
            .and_then(Value::as_f64);
        let _ = writeln!(
            out,
            "| `{name}` | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            status_str(m),
            fmt_opt(num(m, "t_end_s"), ""),
            escape(&failure_text(m)),
            fmt_opt(num(m, "convergence_time_s"), ""),
            if r.is_empty() {
                "n/a".to_string()
            } else {
                r.iter().map(|x| sig(*x)).collect::<Vec<_>>().join(", ")
            },
            fmt_opt(num(m, "rms_error_last_20s"), ""),
            match (rank_b, rank, req) {
                (Some(rb), Some(a), Some(b)) => format!("{rb} / {a} / {b}"),
                _ => "n/a".into(),
            },
            fmt_opt(full, ""),
            fmt_opt(num(m, "wall_time_s"), ""),
        );
    }
    let _ = writeln!(out, "\n## Pre-flight checks (SPEC [R2])\n");
    let _ = writeln!(out, "| suite | feasible | failure |\n|---|---|---|");
    for (name, m) in metrics {
        let Some(p) = m.get("preflight").filter(|p| !p.is_null()) else {
            continue;
        };
        let feasible = p.get("feasible").and_then(Value::as_bool);
        let failure = match p.get("failure") {
            Some(f) if !f.is_null() => f
                .get("message")
                .and_then(Value::as_str)
                .map(str::to_string)
                .unwrap_or_else(|| f.to_string()),
            _ => String::new(),
        };
        let _ = writeln!(
            out,
            "| `{name}` | {} | {} |",
            feasible
                .map(|b| b.to_string())
                .unwrap_or_else(|| "?".into()),
            escape(&failure)
        );
    }
    let _ = writeln!(
        out,
        "\n## Deviations from the paper's literal setting, per suite\n"
    );
    for (name, m) in metrics {
        let devs: Vec<&str> = m
            .get("deviations")
            .and_then(Value::as_array)
            .map(|a| a.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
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

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn suite(status: &str, converged: bool, tc: f64, ratios: [f64; 4]) -> Value {
        json!({
            "status": status, "converged": converged, "convergence_time_s": tc,
            "convergence_time_paper_s": tc, "wdot_norm_last_1s": 1e-6, "hjb_residual_rms": 1e-5,
            "max_funnel_ratio": ratios, "first_violation_time_s": if ratios.iter().any(|r| *r >= 1.0) { json!(1.0) } else { Value::Null },
            "rms_error_last_20s": 1e-3, "settling_time_s": {"1e-2": 5.0, "1e-3": null},
            "t_end_s": 100.0, "failure": null, "deviations": ["x"], "preflight": {"feasible": true, "failure": null},
        })
    }

    #[test]
    fn the_comparison_ranks_on_the_shared_cost() {
        let mut m = BTreeMap::new();
        let mut pp = suite("completed", false, 90.0, [0.5, 0.4, 0.3, 0.6]);
        pp["comparison_cost_integral"] = json!(0.9);
        let mut lqr = suite("completed", false, 0.0, [0.5, 0.4, 0.3, 0.6]);
        lqr["comparison_cost_integral"] = json!(1.0);
        let mut ff = suite("completed", false, 0.0, [9.0, 1.4, 0.1, 0.1]);
        ff["comparison_cost_integral"] = Value::Null;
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
        let mut m = BTreeMap::new();
        let mut pp = suite("completed", false, 90.0, [0.5, 0.4, 0.3, 0.6]);
        pp["comparison_cost_integral"] = json!(0.9);
        pp["optimality_gap"] = json!(0.125);
        let mut opt = suite("completed", false, 0.0, [0.5, 0.4, 0.3, 0.6]);
        opt["comparison_cost_integral"] = json!(0.8);
        opt["optimality_gap"] = json!(1e-5);
        opt["optimal"] = json!({"j_star": 0.8});
        m.insert("pp".to_string(), pp);
        m.insert("baseline-optimal".to_string(), opt);
        let text = comparison(&m).unwrap_or_default();
        assert!(text.contains("| +12.50 % |"), "{text}");
        assert!(text.contains("| +0.00 % |"), "{text}");
        assert!(
            text.contains("J* = 0.8000 (`baseline-optimal`): `pp` is 12.5 % above it"),
            "{text}"
        );
    }

    /// SPEC §12: every learning run and every tried configuration gets a row of the table, a
    /// failed one too (the claims' verdicts are `experiment::claims`' tests).
    #[test]
    fn the_configurations_table_has_every_configuration() {
        let mut m = BTreeMap::new();
        let mut pp = suite("completed", false, 90.0, [0.5, 0.4, 0.3, 0.6]);
        pp["comparison_cost_integral"] = json!(0.9);
        pp["final_policy_check"] = json!({"status": "completed", "first_violation_time_s": 2.5,
            "max_funnel_ratio": [1.2, 0.4, 0.3, 0.6], "comparison_cost_integral": null});
        pp["basis_preflight"] = json!({"samples": 400, "rank": 17, "required_rank": 23,
            "null_space": [], "lqr_value_residual": 0.0215, "admissible": true, "warnings": ["w"]});
        let mut conv = pp.clone();
        conv["final_policy_check"] = json!({"status": "completed", "first_violation_time_s": null,
            "max_funnel_ratio": [0.5, 0.4, 0.3, 0.6], "comparison_cost_integral": 0.91});
        let mut lqr = suite("completed", false, 0.0, [0.5, 0.4, 0.3, 0.6]);
        lqr["comparison_cost_integral"] = json!(1.0);
        m.insert("pp".to_string(), pp);
        m.insert("pp-converged".to_string(), conv);
        m.insert("baseline-lqr".to_string(), lqr);
        let crashed = json!({"status": "barrier_crossed", "t_end_s": 35.5, "converged": false,
            "max_funnel_ratio": [0.5, 0.4, 0.2, 1.0], "config": {"basis": {"kind": "quadratic_e"}}});
        let table = configurations_table(&m, &[("tried one".into(), crashed)]).unwrap_or_default();
        assert_eq!(table.matches("\n| ").count(), 4, "{table}");
        assert!(table.contains("leaves the funnel at 2.500 s"), "{table}");
        assert!(table.contains("| 0.9000 |"), "{table}");
        assert!(table.contains("(barrier_crossed at 35.50 s)"), "{table}");
        assert!(table.contains("| 17 / 23 |"), "{table}");
        let text = render(&m, "header", None, &[]);
        assert!(text.contains("## Basis pre-flight"), "{text}");
    }
}
