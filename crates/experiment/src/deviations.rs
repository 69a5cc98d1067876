//! Deviations from the paper's literal setting, found by comparing settings, not by hand.
//!
//! A suite's resolved settings are serialised and compared leaf by leaf with the paper's literal
//! settings for the same experiment; every difference becomes a line of `deviations`, with the
//! reason the scenario file gives for it in its `[deviations]` table (dotted scenario key ->
//! reason; see [`reason_for`]) and an explicit "no reason recorded" otherwise. So a departure (a
//! `--recorder` override, a changed `--dt`, a gain edited in a file) can never be silent, and a
//! user's own file carries its own reasons.

use std::collections::BTreeMap;

use serde_json::Value;

/// The resolutions of SPEC that every suite applies (they are not departures from the paper's
/// intent but from its printed text).
pub const RESOLUTIONS: [&str; 3] = [
    "[R1] feedforward uses g+(x_r) as the 2x4 left inverse [0, M(q_r)] (the paper prints a 4x2 block)",
    "[R3] static friction inside M^-1: f = [qdot; M^-1(-(C + F_d) qdot - F_s(qdot))] (the paper prints F_s outside M^-1, which does not follow from the equation of motion)",
    "[R4] the reference generator is y(x_r) = [x_r3, x_r4, -4 x_r1, -x_r2], an autonomous function of x_r (the paper writes it as a function of t); closed form used for x_r(t)",
];

/// Scenario-file key prefix -> path prefix in the `config` object of `metrics.json` (the
/// compared settings). A scenario key outside these is not compared with the paper.
const KEYS: [(&str, &str); 15] = [
    ("controller", "controller"),
    ("policy", "policy"),
    ("identification", "identification"),
    ("guard", "guard"),
    ("run.measurement_noise", "measurement_noise"),
    ("run.seed", "noise_seed"),
    ("plant", "plant"),
    ("model", "model_plant"),
    ("reference", "reference"),
    ("basis", "basis"),
    ("run.x0", "x0"),
    ("run.dt", "dt"),
    ("run.horizon", "horizon_s"),
    ("run.trace_period", "trace_period_s"),
    ("run.divergence_limit", "divergence_limit"),
];

/// Replaces the prefix `from` of the dotted `path` by `to`, if `path` starts with it.
fn swap_prefix(path: &str, from: &str, to: &str) -> Option<String> {
    if path == from {
        Some(to.to_string())
    } else {
        path.strip_prefix(from)
            .and_then(|r| r.strip_prefix('.'))
            .map(|r| format!("{to}.{r}"))
    }
}

/// The scenario-file key of a `config` path (`horizon_s` -> `run.horizon`).
#[must_use]
pub fn scenario_key(config_path: &str) -> String {
    KEYS.iter()
        .find_map(|(k, c)| swap_prefix(config_path, c, k))
        .unwrap_or_else(|| config_path.to_string())
}

/// The `config` path of a scenario-file key (`run.horizon` -> `horizon_s`), `None` for a key
/// that is not compared with the paper (`name`, `output.*`, `monte_carlo.*`, ...).
#[must_use]
pub fn config_path(key: &str) -> Option<String> {
    KEYS.iter().find_map(|(k, c)| swap_prefix(key, k, c))
}

/// Whether the dotted `path` (array elements 1-based) names a value inside `v`.
#[must_use]
pub fn has_path(v: &Value, path: &str) -> bool {
    path.split('.')
        .try_fold(v, |v, seg| match v {
            Value::Object(o) => o.get(seg),
            Value::Array(a) => seg
                .parse::<usize>()
                .ok()
                .and_then(|i| i.checked_sub(1))
                .and_then(|i| a.get(i)),
            _ => None,
        })
        .is_some()
}

/// The reason given for the setting at scenario key `key`: the entry of `reasons` with the
/// longest key that is `key`, a parent of it (`controller.law` covers `controller.law.k_c`) or a
/// part of it (`controller.cost.alpha.1` explains a change of the whole `alpha` array, reported
/// whole).
#[must_use]
pub fn reason_for<'a>(reasons: &'a BTreeMap<String, String>, key: &str) -> Option<&'a str> {
    let within = |outer: &str, inner: &str| {
        inner == outer
            || inner
                .strip_prefix(outer)
                .is_some_and(|r| r.starts_with('.'))
    };
    reasons
        .iter()
        .filter(|(k, _)| within(k, key) || within(key, k))
        .max_by_key(|(k, _)| k.len())
        .map(|(_, r)| r.as_str())
}

fn leaf_text(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Differences between `actual` and `paper`, as `(path, paper value, actual value)`. A subtree
/// that differs in shape (an enum variant changed) is reported whole at its path.
pub fn diff(paper: &Value, actual: &Value) -> Vec<(String, String, String)> {
    fn walk(p: &Value, a: &Value, path: &str, out: &mut Vec<(String, String, String)>) {
        match (p, a) {
            (Value::Object(po), Value::Object(ao)) if po.keys().eq(ao.keys()) => {
                for (k, pv) in po {
                    let sub = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    walk(pv, &ao[k], &sub, out);
                }
            }
            (Value::Array(pa), Value::Array(aa))
                if pa.len() == aa.len() && pa.iter().all(|x| !x.is_object()) =>
            {
                if pa != aa {
                    out.push((path.to_string(), leaf_text(p), leaf_text(a)));
                }
            }
            (Value::Number(x), Value::Number(y)) => {
                let same = match (x.as_f64(), y.as_f64()) {
                    (Some(x), Some(y)) => (x - y).abs() <= 1e-15 * x.abs().max(y.abs()),
                    _ => x == y,
                };
                if !same {
                    out.push((path.to_string(), leaf_text(p), leaf_text(a)));
                }
            }
            _ => {
                if p != a {
                    out.push((path.to_string(), leaf_text(p), leaf_text(a)));
                }
            }
        }
    }
    let mut out = Vec::new();
    walk(paper, actual, "", &mut out);
    out
}

/// The `deviations` list of a suite: the SPEC resolutions, then one line per difference from
/// the paper's literal settings, named by its scenario key, with the reason `reasons` (the
/// scenario's `[deviations]` table) gives for it.
pub fn deviations(
    paper: &Value,
    actual: &Value,
    reasons: &BTreeMap<String, String>,
) -> Vec<String> {
    let mut out: Vec<String> = RESOLUTIONS.iter().map(|s| (*s).to_string()).collect();
    for (path, p, a) in diff(paper, actual) {
        let key = scenario_key(&path);
        let line = match reason_for(reasons, &key) {
            Some(why) => format!("`{key}`: paper {p}, here {a} — {why}"),
            None => format!(
                "`{key}`: paper {p}, here {a} — no reason recorded: an unexplained departure, treat it as a defect (the scenario's `[deviations]` table gives reasons by key)"
            ),
        };
        out.push(line);
    }
    out
}
