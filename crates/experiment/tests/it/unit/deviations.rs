use experiment::deviations::*;
use std::collections::BTreeMap;

use serde_json::json;

fn reasons(pairs: &[(&str, &str)]) -> BTreeMap<String, String> {
    pairs
        .iter()
        .map(|(k, r)| ((*k).to_string(), (*r).to_string()))
        .collect()
}

#[test]
fn every_difference_is_listed_with_the_reason_the_scenario_gives() {
    let paper = json!({"controller": {"law": {"k_c": 100.0, "k_e": 10.0}, "buffer": {"replay": "frozen"}}, "dt": 0.001, "horizon_s": 100.0, "x": [1, 2]});
    let here = json!({"controller": {"law": {"k_c": 10.0, "k_e": 10.0}, "buffer": {"replay": "reevaluated"}}, "dt": 0.002, "horizon_s": 100.0, "x": [1, 3]});
    let why = reasons(&[
        ("controller.law", "gains of the law"),
        ("controller.law.k_c", "SPEC §10: k_c"),
        ("run.dt", "a coarser step"),
    ]);
    let d = deviations(&paper, &here, &why);
    assert_eq!(d.len(), RESOLUTIONS.len() + 4, "{d:?}");
    // The most specific key wins; config paths are named by their scenario key.
    assert!(d
        .iter()
        .any(|s| s == "`controller.law.k_c`: paper 100.0, here 10.0 — SPEC §10: k_c"));
    assert!(d
        .iter()
        .any(|s| s.starts_with("`run.dt`: paper 0.001, here 0.002 — a coarser step")));
    for k in ["`controller.buffer.replay`", "`x`"] {
        assert!(
            d.iter()
                .any(|s| s.starts_with(k) && s.contains("no reason recorded")),
            "{k}: {d:?}"
        );
    }
}

#[test]
fn identical_settings_have_only_the_resolutions() {
    let v = json!({"a": {"b": [1.0, 2.0]}, "c": "d"});
    assert_eq!(
        deviations(&v, &v, &reasons(&[("a", "unused")])).len(),
        RESOLUTIONS.len()
    );
}

#[test]
fn scenario_keys_and_config_paths_map_both_ways() {
    for (key, path) in [
        ("run.horizon", "horizon_s"),
        ("run.x0.2", "x0.2"),
        ("model.p1", "model_plant.p1"),
        ("controller.law.k_c", "controller.law.k_c"),
    ] {
        assert_eq!(config_path(key).as_deref(), Some(path));
        assert_eq!(scenario_key(path), key);
    }
    for key in ["name", "output.figures", "monte_carlo.p1", "run.x0x"] {
        assert_eq!(config_path(key), None, "{key}");
    }
    let v = json!({"x0": [0.4, 1.1], "c": {"k": 1}});
    assert!(has_path(&v, "x0.2") && has_path(&v, "c.k") && has_path(&v, "c"));
    assert!(!has_path(&v, "x0.3") && !has_path(&v, "x0.0") && !has_path(&v, "c.j"));
}

#[test]
fn a_reason_for_a_part_explains_a_setting_reported_whole() {
    let why = reasons(&[("controller.cost.alpha.1", "a wider e1 funnel")]);
    assert_eq!(
        reason_for(&why, "controller.cost.alpha"),
        Some("a wider e1 funnel")
    );
    assert_eq!(reason_for(&why, "controller.cost.alphas"), None);
    assert_eq!(reason_for(&why, "controller.cost.k"), None);
}

#[test]
fn a_changed_enum_variant_is_reported_whole() {
    let paper = json!({"initial_weights": "zero"});
    let here = json!({"initial_weights": {"lqr": {"q": [8.0, 8.0]}}});
    let d = diff(&paper, &here);
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].0, "initial_weights");
}
