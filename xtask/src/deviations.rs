//! Deviations from the paper's literal setting, found by comparing settings, not by hand.
//!
//! A suite's resolved settings are serialised and compared leaf by leaf with the paper's literal
//! settings for the same experiment; every difference becomes a line of `deviations`, with the
//! reason when one is recorded below and an explicit "no reason recorded" otherwise. So a
//! departure (a `--recorder` override, a changed `--dt`, a gain edited in a suite) can never be
//! silent.

use serde_json::Value;

/// The resolutions of SPEC that every suite applies (they are not departures from the paper's
/// intent but from its printed text).
pub const RESOLUTIONS: [&str; 3] = [
    "[R1] feedforward uses g+(x_r) as the 2x4 left inverse [0, M(q_r)] (the paper prints a 4x2 block)",
    "[R3] static friction inside M^-1: f = [qdot; M^-1(-(C + F_d) qdot - F_s(qdot))] (the paper prints F_s outside M^-1, which does not follow from the equation of motion)",
    "[R4] the reference generator is y(x_r) = [x_r3, x_r4, -4 x_r1, -x_r2], an autonomous function of x_r (the paper writes it as a function of t); closed form used for x_r(t)",
];

/// Why a known departure is made, keyed by the JSON path prefix of the setting.
fn reason(path: &str) -> Option<&'static str> {
    const REASONS: [(&str, &str); 10] = [
        (
            "buffer.search",
            "swap search overridden on the command line (--swap-search): a different computation of the same SV-max rule",
        ),
        (
            "buffer.replay",
            "[R5] re-evaluated replay (Kamalapurkar et al. 2016): each stored point is re-costed under the current policy, so the replay term is the gradient of the squared HJB residual and its fixed point is the least-squares HJB solution; the frozen reading converges to a Lyapunov solution of old policies (SPEC §8)",
        ),
        (
            "initial_weights",
            "[R7] W0 = projected LQR value of the linearisation at the origin: W0 = 0 gives u = nu (no position feedback), which is not an admissible initial policy; e1 leaves the funnel within seconds",
        ),
        (
            "law.k_c",
            "SPEC §10: the paper's k_c = 100, k_e = 10 cross the e4 barrier within a second even from the LQR start; k_c = 10, k_e = 1 keep RK4 inside its stability interval",
        ),
        (
            "law.k_e",
            "SPEC §10: see k_c",
        ),
        (
            "cost.reference_ppf",
            "[R2] the reference barrier has its own constant PPF rho_r = rho_0 (|x_ri| < beta rho_0 = 10.47): with rho_r = rho the reference itself leaves the barrier at t = 30.57 s (x_r3), whatever the controller does",
        ),
        (
            "buffer.recorder",
            "recorder overridden on the command line (--recorder); `schedule` is deterministic across machines and libraries, `svmax_rank` is the rank-aware variant of [R6]",
        ),
        ("dt", "integration step changed on the command line (--dt)"),
        ("law.normalise", "Vamvoudakis-Lewis normalisation of the law"),
        ("law.gamma", "learning-rate matrix Gamma changed"),
    ];
    REASONS
        .iter()
        .find(|(p, _)| path == *p || path.starts_with(&format!("{p}.")))
        .map(|(_, r)| *r)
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
/// the paper's literal settings with its reason.
pub fn deviations(paper: &Value, actual: &Value) -> Vec<String> {
    let mut out: Vec<String> = RESOLUTIONS.iter().map(|s| (*s).to_string()).collect();
    for (path, p, a) in diff(paper, actual) {
        let why = reason(&path)
            .unwrap_or("no reason recorded: an unexplained departure, treat it as a defect");
        out.push(format!("`{path}`: paper {p}, here {a} — {why}"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn every_difference_is_listed_with_its_reason() {
        let paper = json!({"law": {"k_c": 100.0, "k_e": 10.0}, "buffer": {"replay": "frozen"}, "dt": 0.001, "x": [1, 2]});
        let here = json!({"law": {"k_c": 10.0, "k_e": 10.0}, "buffer": {"replay": "reevaluated"}, "dt": 0.001, "x": [1, 3]});
        let d = deviations(&paper, &here);
        assert_eq!(d.len(), RESOLUTIONS.len() + 3);
        assert!(d
            .iter()
            .any(|s| s.starts_with("`law.k_c`: paper 100.0, here 10.0") && s.contains("SPEC §10")));
        assert!(d
            .iter()
            .any(|s| s.starts_with("`buffer.replay`") && s.contains("[R5]")));
        assert!(d
            .iter()
            .any(|s| s.starts_with("`x`") && s.contains("no reason recorded")));
    }

    #[test]
    fn identical_settings_have_only_the_resolutions() {
        let v = json!({"a": {"b": [1.0, 2.0]}, "c": "d"});
        assert_eq!(deviations(&v, &v).len(), RESOLUTIONS.len());
    }

    #[test]
    fn a_changed_enum_variant_is_reported_whole() {
        let paper = json!({"initial_weights": "zero"});
        let here = json!({"initial_weights": {"lqr": {"q": [8.0, 8.0]}}});
        let d = diff(&paper, &here);
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].0, "initial_weights");
    }
}
