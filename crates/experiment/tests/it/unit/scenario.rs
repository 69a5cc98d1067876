//! Tests of scenario files: the suites' files resolve to the suites' settings, errors name
//! the key and line, and the scenario path reproduces the suite path bit for bit.

mod generated;
mod reference;
mod spans;

use control::{ControllerSettings, CostSettings};
use dynamics::ManipulatorParams;
use experiment::scenario::*;

fn load(name: &str) -> Scenario {
    let text = builtin(name).expect("embedded");
    load_str(text, name).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn suite_files_resolve_to_the_named_settings() {
    assert_eq!(
        load("otcp-paper").settings(),
        &ControllerSettings::paper_otcp()
    );
    assert_eq!(load("pp-paper").settings(), &ControllerSettings::paper_pp());
    assert_eq!(load("otcp").settings(), &ControllerSettings::otcp());
    assert_eq!(load("pp").settings(), &ControllerSettings::pp());
    assert_eq!(load("robustness-pp").settings(), &ControllerSettings::pp());
    let s = load("pp");
    assert_eq!(s.file().plant, ManipulatorParams::default());
    assert_eq!(s.x0(), experiment::reproduce::paper_x0());
    assert_eq!(s.sim_settings().dt.to_bits(), sim::DEFAULT_DT.to_bits());
    assert!((s.sim_settings().horizon - 100.0).abs() < 1e-12);
}

#[test]
fn suite_deviations_are_the_working_configurations_only() {
    assert!(load("pp-paper")
        .deviations()
        .iter()
        .all(|d| d.starts_with("[R")));
    let pp = load("pp").deviations().join("\n");
    for k in [
        "buffer.replay",
        "initial_weights",
        "law.k_c",
        "law.k_e",
        "reference_ppf",
    ] {
        assert!(pp.contains(k), "pp deviations lack {k}: {pp}");
    }
    assert!(!pp.contains("plant"), "{pp}");
}

/// Issue 14 item 16: the working suites' departures carry the reasons of SPEC §10 from their
/// files (they read "no reason recorded" once the suites became scenario files).
#[test]
fn every_departure_of_a_suite_file_has_its_reason() {
    for (name, _) in BUILTIN {
        for d in load(name).deviations() {
            assert!(!d.contains("no reason recorded"), "{name}: {d}");
        }
    }
    let pp = load("pp").deviations().join("\n");
    for (key, why) in [
        ("controller.law.k_c", "SPEC §10"),
        ("controller.buffer.replay", "[R5]"),
        ("controller.initial_weights", "[R7]"),
        ("controller.cost.reference_ppf", "[R2]"),
    ] {
        assert!(
            pp.lines()
                .any(|l| l.starts_with(&format!("`{key}`")) && l.contains(why)),
            "{key}: {pp}"
        );
    }
}

#[test]
fn a_users_file_carries_its_own_reasons_flat_or_nested() {
    let edited = MINIMAL.replace("k_c = 10.0", "k_c = 5.0");
    let flat = format!("{edited}\n[deviations]\n\"controller.law.k_c\" = \"slower learning\"\n");
    let nested = format!("{edited}\n[deviations.controller.law]\nk_c = \"slower learning\"\n");
    for text in [&flat, &nested] {
        let d = load_str(text, "mine.toml").expect("valid").deviations();
        assert!(
            d.iter()
                .any(|l| l
                    .starts_with("`controller.law.k_c`: paper 100.0, here 5.0 — slower learning")),
            "{d:?}"
        );
    }
    // Without a reason the departure is still listed, as unexplained.
    let d = load_str(&edited, "mine.toml").expect("valid").deviations();
    assert!(
        d.iter()
            .any(|l| l.starts_with("`controller.law.k_c`") && l.contains("no reason recorded")),
        "{d:?}"
    );
    // The resolved file written to metrics.json keeps the reasons (flat, quoted keys).
    let s = load_str(&nested, "mine.toml").expect("valid");
    let again = load_str(&s.to_toml().expect("ser"), "again.toml").expect("valid");
    assert_eq!(again.file().deviations, s.file().deviations);
}

#[test]
fn a_reason_must_name_a_compared_setting() {
    for (entry, key, line) in [
        (
            "\"controller.law.kc\" = \"typo\"",
            "deviations.controller.law.kc",
            16,
        ),
        (
            "\"output.figures\" = \"not compared\"",
            "deviations.output.figures",
            16,
        ),
        (
            "\"run.x0.5\" = \"no such element\"",
            "deviations.run.x0.5",
            16,
        ),
        ("\"run.dt\" = \" \"", "deviations.run.dt", 16),
    ] {
        let e = err(&format!("{MINIMAL}\n[deviations]\n{entry}\n"));
        assert!(
            matches!(&e, ScenarioError::InvalidValue { key: k, line: Some(l), .. } if k == key && *l == line),
            "{entry}: {e:?}"
        );
    }
    let e = err(&format!("{MINIMAL}\n[deviations]\n\"run.dt\" = 3\n"));
    assert!(e.to_string().contains("a reason (a string)"), "{e}");
}

#[test]
fn a_value_set_on_the_command_line_says_so() {
    let text = apply_sets(
        builtin("pp").expect("embedded"),
        "pp",
        &[
            "controller.law.k_c = 5".into(),
            "output.figures=false".into(),
        ],
    )
    .expect("settable");
    let d = load_str(&text, "pp").expect("valid").deviations();
    assert!(
        d.iter().any(|l| l
            == "`controller.law.k_c`: paper 100.0, here 5.0 — set on the command line (`--set controller.law.k_c=5`)"),
        "{d:?}"
    );
    assert!(d
        .iter()
        .any(|l| l.starts_with("`controller.law.k_e`") && l.contains("SPEC §10")));
}

/// `--set basis.kind=paper` loads on every embedded scenario: the paper's basis appears in the
/// config as `{kind, terms}` like every other kind, so the command line's reason, recorded under
/// `basis.kind`, names a setting (it used to be a bare string, and the key was refused).
#[test]
fn the_paper_basis_can_be_set_on_every_embedded_scenario() {
    for (name, text) in BUILTIN {
        let (_, s) = load_with_sets(text, name, &["basis.kind=paper".into()])
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(critic::Basis::len(s.basis()), 23, "{name}");
        assert_eq!(s.config()["basis"]["kind"], "paper", "{name}");
    }
    let (_, s) = load_with_sets(
        builtin("pp-converged").expect("embedded"),
        "pp-converged",
        &["basis.kind=paper".into()],
    )
    .expect("loads");
    let d = s.deviations();
    assert!(!d.iter().any(|l| l.starts_with("`basis")), "{d:?}");
    // Unset, pp-converged's basis departs from the paper's, with the file's reason for `basis`.
    let d = load("pp-converged").deviations();
    assert!(
        d.iter().any(
            |l| l.starts_with("`basis.kind`: paper paper, here quadratic_e")
                && l.contains("SPEC §12: all e_i e_j")
        ),
        "{d:?}"
    );
}

#[test]
fn the_ppc_file_runs_the_model_free_law_judged_by_the_pp_cost() {
    let s = load("baseline-ppc");
    // The file spells out the library's defaults, and the judge is the pp suite's cost.
    assert_eq!(
        s.file().policy,
        PolicySpec::Ppc(control::PpcSettings::default())
    );
    assert_eq!(s.settings().cost, ControllerSettings::pp().cost);
    assert_eq!(s.settings().r, ControllerSettings::pp().r);
    // Deviations: the resolutions, the policy, and the loose reference barrier of the judge;
    // the unused critic keys are not departures.
    let d = s.deviations();
    assert!(
        d.iter()
            .any(|l| l.starts_with("`policy`") && l.contains("SPEC §11")),
        "{d:?}"
    );
    assert!(d.iter().any(|l| l.contains("reference_ppf")), "{d:?}");
    assert!(
        !d.iter()
            .any(|l| l.contains("law.") || l.contains("buffer.") || l.contains("initial_weights")),
        "{d:?}"
    );
    assert!(!d.iter().any(|l| l.contains("no reason recorded")), "{d:?}");
    let text = apply_sets(
        builtin("baseline-ppc").expect("embedded"),
        "baseline-ppc",
        &["run.horizon=2".to_string()],
    )
    .expect("settable");
    let (run, _) = load_str(&text, "baseline-ppc")
        .expect("valid")
        .simulate(())
        .expect("runs");
    assert_eq!(
        run.outcome,
        sim::Outcome::Completed,
        "{:?}",
        run.metrics.failure
    );
    assert!(run.metrics.max_funnel_ratio.iter().all(|r| *r < 1.0));
    assert!(run.metrics.buffer.is_none() && run.metrics.comparison_cost_integral.is_some());
    // The resolved file names the policy, so that metrics.json can rerun it.
    let toml = s.to_toml().expect("toml");
    assert!(
        toml.contains("[policy]") && toml.contains("kind = \"ppc\""),
        "{toml}"
    );
    assert_eq!(s.config()["policy"]["kind"], "ppc");
    // A learned scenario does not write the default policy.
    assert!(!load("pp").to_toml().expect("toml").contains("[policy]"));
}

#[test]
fn ppc_keys_are_checked_like_every_other_key() {
    let text = builtin("baseline-ppc").expect("embedded");
    let e = err(&text.replace("k1 = [0.01, 0.01]", "k1 = [0.01, 0.01]\nk3 = 1.0"));
    assert!(
        matches!(&e, ScenarioError::UnknownKey { key, .. } if key == "policy.k3"),
        "{e:?}"
    );
    let e = err(&text.replace("k1 = [0.01, 0.01]", "k1 = [0.0, 0.01]"));
    assert!(
        matches!(
            &e,
            ScenarioError::Rejected { key, error: source, .. }
                if key == "policy.k1.1" && matches!(&**source, CrateError::Control(control::Error::InvalidSetting { name, .. }) if name == "k1[1]")
        ),
        "{e:?}"
    );
    // A model-free law has no model to identify.
    let e = err(&format!("{text}\n[identification]\n"));
    assert!(
        matches!(&e, ScenarioError::Rejected { key, .. } if key == "policy")
            && e.to_string()
                .contains("neither identification nor a guard applies"),
        "{e}"
    );
    // A law key set on the command line is a compared setting with its own reason.
    let set = apply_sets(
        text,
        "baseline-ppc",
        &["policy.rho_v.2.rho=0.15".to_string()],
    )
    .expect("settable");
    let d = load_str(&set, "baseline-ppc").expect("valid").deviations();
    assert!(
        d.iter()
            .any(|l| l.starts_with("`policy`") && l.contains("set on the command line")),
        "{d:?}"
    );
    let e = err(&text.replace("kind = \"ppc\"", "kind = \"pcc\""));
    assert!(e.to_string().contains("policy"), "{e}");
}

const MINIMAL: &str = r#"
name = "mini"
[controller]
r = [1.0, 1.0]
initial_weights = "zero"
[controller.cost]
kind = "quadratic"
q = [8.0, 8.0, 8.0, 8.0]
[controller.law]
k_c = 10.0
[controller.buffer]
[run]
horizon = 0.05
"#;

#[test]
fn a_minimal_file_takes_the_defaults() {
    let s = load_str(MINIMAL, "mini.toml").expect("valid");
    assert_eq!(s.file().plant, ManipulatorParams::default());
    assert_eq!(s.settings().buffer, critic::BufferSettings::default());
    assert!((s.settings().law.k_e - 10.0).abs() < 1e-12);
}

fn err(text: &str) -> ScenarioError {
    load_str(text, "t.toml").expect_err("must be rejected")
}

#[test]
fn unknown_keys_name_the_key_and_line() {
    // Inside a table whose type denies unknown fields.
    let e = err(&MINIMAL.replace("[run]\n", "[run]\nhorizn = 3.0\n"));
    assert!(
        matches!(&e, ScenarioError::UnknownKey { key, line: Some(13), .. } if key == "run.horizn"),
        "{e:?}"
    );
    // Inside a critic table with serde(default) (found by serde_ignored).
    let e = err(&MINIMAL.replace("k_c = 10.0\n", "k_c = 10.0\nkc = 1.0\n"));
    assert!(
        matches!(&e, ScenarioError::UnknownKey { key, line: Some(11), .. } if key == "controller.law.kc"),
        "{e:?}"
    );
    // At the top level.
    let e = err(&format!("{MINIMAL}\nfoo = 1\n"));
    assert!(
        matches!(&e, ScenarioError::UnknownKey { key, .. } if key.ends_with("foo")),
        "{e:?}"
    );
    assert!(e.to_string().contains("foo"), "{e}");
}

#[test]
fn missing_and_mistyped_values_name_the_key() {
    let e = err(&MINIMAL.replace("r = [1.0, 1.0]\n", ""));
    assert!(
        matches!(&e, ScenarioError::MissingKey { key, .. } if key == "controller.r"),
        "{e:?}"
    );
    let e = err(&MINIMAL.replace("k_c = 10.0", "k_c = \"ten\""));
    assert!(
        matches!(&e, ScenarioError::InvalidValue { key, line: Some(10), .. } if key == "controller.law.k_c"),
        "{e:?}"
    );
    let e = err("name = [");
    assert!(matches!(e, ScenarioError::Syntax { line: 1, .. }), "{e:?}");
}

#[test]
fn invalid_values_carry_the_crates_typed_errors() {
    let e = err(&MINIMAL.replace("k_c = 10.0", "k_c = -1.0"));
    assert!(
        matches!(
            &e,
            ScenarioError::Rejected { key, error: source, .. }
                if key == "controller.law.k_c" && matches!(&**source, CrateError::Control(control::Error::Critic(critic::Error::InvalidSetting { name, .. })) if name == "k_c")
        ),
        "{e:?}"
    );
    let e = err(&format!("{MINIMAL}\n[plant]\np1 = 0.1\np2 = 0.196\np3 = 0.242\nfd1 = 5.3\nfd2 = 1.1\nfs1 = 8.45\nfs2 = 2.35\n"));
    assert!(
        matches!(
            &e,
            ScenarioError::Rejected { key, line: Some(_), error: source, .. }
                if key == "plant" && matches!(**source, CrateError::Dynamics(dynamics::Error::MassNotPositiveDefinite { .. }))
        ),
        "{e:?}"
    );
    let e = err(&MINIMAL.replace("horizon = 0.05", "horizon = 0.05\ndt = nan"));
    assert!(
        matches!(&e, ScenarioError::Rejected { key, error: source, .. } if key == "run.dt" && matches!(**source, CrateError::Sim(_))),
        "{e:?}"
    );
    let e = err(&MINIMAL.replace("\"zero\"", "{ given = [1.0, 2.0] }"));
    assert!(
        matches!(
            &e,
            ScenarioError::Rejected { error: source, .. }
                if matches!(**source, CrateError::Control(control::Error::DimensionMismatch { .. }))
        ),
        "{e:?}"
    );
}

#[test]
fn set_path_edits_nested_keys_and_array_elements() {
    let mut t: toml::Table = MINIMAL.parse().expect("toml");
    set_path(&mut t, "controller.law.k_e", toml::Value::Float(2.5)).expect("settable");
    set_path(&mut t, "controller.cost.q.2", toml::Value::Float(3.0)).expect("settable");
    set_path(
        &mut t,
        "controller.buffer.capacity",
        toml::Value::Float(30.0),
    )
    .expect("settable");
    assert!(set_path(&mut t, "controller.cost.q.9", toml::Value::Float(3.0)).is_err());
    let s = load_str(&toml::to_string(&t).expect("ser"), "edited").expect("valid");
    assert!((s.settings().law.k_e - 2.5).abs() < 1e-12);
    assert_eq!(s.settings().buffer.capacity, 30);
    let CostSettings::Quadratic { q } = &s.settings().cost else {
        panic!("quadratic")
    };
    assert!((q[1] - 3.0).abs() < 1e-12);
}

/// The suite path of `reproduce` before scenarios: the named settings on the paper's plant,
/// reference and basis, the paper's x0, ``experiment::paper::sim_settings()` with the ranking cost.
fn suite_path_trace(settings: &ControllerSettings, horizon: f64) -> String {
    let mut c = control::ManipulatorController::paper(settings).expect("valid");
    let mut s = experiment::paper::sim_settings();
    s.horizon = horizon;
    s.comparison_cost = Some(ranking_cost().expect("pp cost"));
    let run = sim::simulate(
        &dynamics::Manipulator::paper(),
        &mut c,
        &experiment::reproduce::paper_x0(),
        &s,
        (),
    )
    .expect("runs");
    sim::trace_csv(&run.trace).expect("csv")
}

#[test]
fn the_pp_file_reproduces_the_pp_suite_bit_for_bit() {
    let horizon = 2.0;
    let text = apply_sets(
        builtin("pp").expect("embedded"),
        "pp",
        &[format!("run.horizon={horizon}")],
    )
    .expect("settable");
    let s = load_str(&text, "pp").expect("valid");
    let (run, _) = s.simulate(()).expect("runs");
    let scenario_csv = sim::trace_csv(&run.trace).expect("csv");
    let suite_csv = suite_path_trace(&ControllerSettings::pp(), horizon);
    assert_eq!(run.trace.len(), 201);
    assert!(scenario_csv == suite_csv, "trace.csv bytes differ");
}

#[test]
fn an_invalid_file_writes_nothing() {
    let out = std::env::temp_dir().join(format!("xtask-scenario-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let path = out.with_extension("toml");
    std::fs::write(&path, MINIMAL.replace("k_c = 10.0", "k_c = -1.0")).expect("temp file");
    let (text, file) = scenario_text(&path.display().to_string()).expect("readable");
    assert!(load_with_sets(&text, &file, &[]).is_err());
    assert!(
        !out.exists(),
        "nothing may be created for an invalid scenario"
    );
    let _ = std::fs::remove_file(&path);
}

/// Every dotted table key and array element of a document (array elements 1-based).
fn paths(v: &toml::Value, prefix: &str, out: &mut Vec<(String, bool)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                out.push((p.clone(), true));
                paths(v, &p, out);
            }
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                let p = format!("{prefix}.{}", i + 1);
                out.push((p.clone(), false));
                paths(v, &p, out);
            }
        }
        _ => {}
    }
}

fn remove_path(t: &mut toml::Table, key: &str) {
    let segs: Vec<&str> = key.split('.').collect();
    let mut cur = t;
    for s in &segs[..segs.len() - 1] {
        match cur.get_mut(*s) {
            Some(toml::Value::Table(next)) => cur = next,
            _ => return,
        }
    }
    cur.remove(segs[segs.len() - 1]);
}

fn value_strategy() -> impl proptest::strategy::Strategy<Value = toml::Value> {
    use proptest::prelude::*;
    prop_oneof![
        any::<i64>().prop_map(toml::Value::Integer),
        any::<f64>().prop_map(toml::Value::Float),
        Just(toml::Value::Float(f64::NAN)),
        Just(toml::Value::Float(-1.0)),
        Just(toml::Value::Float(0.0)),
        any::<bool>().prop_map(toml::Value::Boolean),
        "[a-z_]{0,8}".prop_map(toml::Value::String),
        Just(toml::Value::Array(Vec::new())),
        Just(toml::Value::Array(vec![toml::Value::Float(1.0); 3])),
        Just(toml::Value::Table(toml::Table::new())),
    ]
}

mod malformed {
    use super::*;
    use proptest::prelude::*;

    fn base() -> (toml::Table, Vec<(String, bool)>) {
        let t: toml::Table = builtin("pp")
            .expect("embedded")
            .replace("horizon = 100.0", "horizon = 0.01")
            .parse()
            .expect("toml");
        // The reasons' keys are quoted dotted keys, which these dotted-path helpers cannot
        // address; `[deviations]` has tests of its own.
        let mut t = t;
        t.remove("deviations");
        let mut p = Vec::new();
        paths(&toml::Value::Table(t.clone()), "", &mut p);
        (t, p)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 96, failure_persistence: None, ..ProptestConfig::default() })]

        /// A removed key: accepted (it has a default) or a typed error naming a key; a
        /// missing-key error names exactly the removed key.
        #[test]
        fn removed_keys(pick in any::<proptest::sample::Index>()) {
            let (mut t, p) = base();
            let keys: Vec<&String> = p.iter().filter(|(_, table_key)| *table_key).map(|(k, _)| k).collect();
            let key = keys[pick.index(keys.len())].clone();
            remove_path(&mut t, &key);
            let text = toml::to_string(&t).expect("ser");
            if let Err(e) = load_str(&text, "m.toml") {
                prop_assert!(e.key().is_some_and(|k| !k.is_empty()), "{e:?}");
                if let ScenarioError::MissingKey { key: k, .. } = &e {
                    prop_assert_eq!(k, &key);
                }
            }
        }

        /// A value replaced by one of another type or out of its domain: accepted or a typed
        /// error naming a key and a line.
        #[test]
        fn replaced_values(pick in any::<proptest::sample::Index>(), v in value_strategy()) {
            let (mut t, p) = base();
            let key = p[pick.index(p.len())].0.clone();
            set_path(&mut t, &key, v).expect("settable");
            let text = toml::to_string(&t).expect("ser");
            if let Err(e) = load_str(&text, "m.toml") {
                prop_assert!(e.key().is_some_and(|k| !k.is_empty()), "{e:?}");
                prop_assert!(e.line().is_some(), "{e:?}");
            }
        }

        /// An unknown key anywhere is reported as such, by name, with its line.
        #[test]
        fn unknown_keys(pick in any::<proptest::sample::Index>()) {
            let (mut t, p) = base();
            let mut tables: Vec<String> = vec![String::new()];
            let doc = toml::Value::Table(t.clone());
            for (k, _) in &p {
                let mut cur = &doc;
                for s in k.split('.') {
                    cur = match cur {
                        toml::Value::Table(t) => &t[s],
                        toml::Value::Array(a) => &a[s.parse::<usize>().expect("index") - 1],
                        _ => unreachable!("paths go through tables and arrays"),
                    };
                }
                if cur.is_table() {
                    tables.push(k.clone());
                }
            }
            let at = tables[pick.index(tables.len())].clone();
            let key = if at.is_empty() { "zz_unknown".to_string() } else { format!("{at}.zz_unknown") };
            set_path(&mut t, &key, toml::Value::Integer(1)).expect("settable");
            let text = toml::to_string(&t).expect("ser");
            let r = load_str(&text, "m.toml");
            prop_assert!(r.is_err(), "unknown key {key} was accepted");
            let Err(e) = r else { unreachable!("checked") };
            // An enum table (one key: the variant) with a second key is an invalid value of
            // that table (or, inside a tagged table, of the tagged table: serde keeps no finer
            // position there); everywhere else the key itself is unknown.
            prop_assert!(
                matches!(&e, ScenarioError::UnknownKey { key: k, line: Some(_), .. } if *k == key)
                    || matches!(&e, ScenarioError::InvalidValue { key: k, line: Some(_), message, .. }
                        if at.starts_with(k.as_str()) && message.contains("exactly one key")),
                "{key}: {e:?}"
            );
        }

        /// Arbitrary text never panics.
        #[test]
        fn arbitrary_text(text in "[a-z_=\\[\\]\\.\"0-9 \n{},]{0,200}") {
            let _ = load_str(&text, "junk.toml");
        }
    }
}

#[test]
fn the_robust_file_identifies_its_model_and_lists_why() {
    let s = load("pp-robust");
    assert!(s.file().identification.is_some());
    assert_eq!(s.file().model, Some(ManipulatorParams::default()));
    assert!(matches!(s.closed_loop(), Ok(ScenarioLoop::Identified(_))));
    assert!(s.file().guard.is_some());
    let devs = s.deviations().join("\n");
    for key in ["identification", "guard"] {
        assert!(
            devs.lines()
                .any(|l| l.starts_with(&format!("`{key}`")) && l.contains("SPEC §11")),
            "{key}: {devs}"
        );
    }
    // Without [identification] the loop keeps its model.
    assert!(matches!(
        load("pp").closed_loop(),
        Ok(ScenarioLoop::Learned(_))
    ));
}

#[test]
fn noise_and_identification_values_name_their_key() {
    let e = err(&MINIMAL.replace(
        "[run]\n",
        "[run]\nmeasurement_noise = [0.0, -1.0, 0.0, 0.0]\n",
    ));
    assert!(
        matches!(&e, ScenarioError::InvalidValue { key, .. } if key == "run.measurement_noise.2"),
        "{e:?}"
    );
    let e = err(&MINIMAL.replace("[run]\n", "[run]\nmeasurement_noise = [0.001]\n"));
    assert!(
        matches!(&e, ScenarioError::InvalidValue { key, .. } if key == "run.measurement_noise"),
        "{e:?}"
    );
    let e = err(&format!("{MINIMAL}\n[identification]\nwindow = 0.23\n"));
    assert!(
        matches!(&e, ScenarioError::Rejected { key, .. } if key == "identification.window"),
        "{e:?}"
    );
    assert!(e.to_string().contains("identification.window"), "{e}");
    let e = err(&format!("{MINIMAL}\n[identification]\nwindw = 0.2\n"));
    assert!(
        matches!(&e, ScenarioError::UnknownKey { key, .. } if key == "identification.windw"),
        "{e:?}"
    );
}

/// Issue 14 item 15: the summary printed `Some(Array [Number(0.48…)])` and `None s`.
#[test]
fn the_run_summary_has_no_debug_output() {
    let mut m = crate::unit::record::sample();
    m.metrics.status = sim::Status::BarrierCrossed;
    m.metrics.t_end_s = 0.52;
    m.metrics.max_funnel_ratio = vec![0.48, 0.38, 0.02, 0.99];
    m.metrics.first_violation_time_s = None;
    m.metrics.cost_integral = None;
    m.wall_time_s = 0.01;
    let s = run_summary("pp", &m);
    assert_eq!(
        s,
        "pp: status barrier_crossed, t_end 0.5200 s, max funnel ratio [0.4800, 0.3800, 0.02000, 0.9900], first violation none, cost n/a (undefined past a barrier), wall 0.01000 s"
    );
    for bad in ["Some", "None", "Array", "Number", "NaN"] {
        assert!(!s.contains(bad), "{s}");
    }
}

/// Issue 14 item 10: dt and the trace period are checked against the horizon.
#[test]
fn dt_and_trace_period_fit_the_horizon() {
    for (edit, key) in [
        ("horizon = 0.3\ndt = 1.0\ntrace_period = 1.0", "run.dt"),
        (
            "horizon = 0.35\ndt = 0.1\ntrace_period = 0.1",
            "run.horizon",
        ),
        (
            "horizon = 0.3\ndt = 0.001\ntrace_period = 0.5",
            "run.trace_period",
        ),
    ] {
        let e = err(&MINIMAL.replace("horizon = 0.05", edit));
        assert!(
            matches!(&e, ScenarioError::InvalidValue { key: k, line: Some(_), .. } if k == key),
            "{edit}: {e:?}"
        );
    }
    // Whole numbers of steps up to round-off are fine (0.3 / 0.1 = 2.9999999999999996).
    load_str(
        &MINIMAL.replace(
            "horizon = 0.05",
            "horizon = 0.3\ndt = 0.1\ntrace_period = 0.1",
        ),
        "t.toml",
    )
    .expect("valid");
}

/// Issue 14 item 7: with --set, lines came from the re-serialised document under the file's
/// name, a key set by --set was not reported as such, and syntax errors lost line:col.
#[test]
fn errors_after_set_are_placed_in_the_file_or_on_the_set() {
    let bad = MINIMAL.replace("k_c = 10.0", "k_c = -10.0");
    // k_c is on line 10 of the file; an unrelated --set must not move it.
    let e = load_with_sets(&bad, "mine.toml", &["run.horizon=0.1".into()])
        .expect_err("k_c = -10")
        .downcast::<ScenarioError>()
        .expect("a scenario error");
    assert_eq!(
        (e.line(), e.to_string().starts_with("mine.toml:10:")),
        (Some(10), true),
        "{e}"
    );
    // A value given by --set is reported as coming from it.
    let e = load_with_sets(MINIMAL, "mine.toml", &["controller.law.k_c=-1".into()])
        .expect_err("k_c = -1")
        .downcast::<ScenarioError>()
        .expect("a scenario error");
    assert!(
        e.to_string().starts_with("--set controller.law.k_c=-1: "),
        "{e}"
    );
    let e = load_with_sets(MINIMAL, "mine.toml", &["run.horizn=1".into()])
        .expect_err("unknown key")
        .downcast::<ScenarioError>()
        .expect("a scenario error");
    assert_eq!(
        e.to_string(),
        "--set run.horizn=1: unknown key `run.horizn`"
    );
    // A syntax error of the file keeps its line and column.
    let e = load_with_sets(
        "name = \"x\"\n[controller\n",
        "syn.toml",
        &["run.horizon=1".into()],
    )
    .expect_err("syntax")
    .downcast::<ScenarioError>()
    .expect("a scenario error");
    assert!(matches!(e, ScenarioError::Syntax { line: 2, .. }), "{e:?}");
}

/// Issue 14 item 8: a bad `beta` was reported as `alpha[1]`.
#[test]
fn a_bad_beta_is_named_beta() {
    let text = apply_sets(
        builtin("pp").expect("embedded"),
        "pp",
        &["controller.cost.beta.2=-1".into()],
    )
    .expect("settable");
    let e = load_str(&text, "pp").expect_err("beta < 0");
    let m = e.to_string();
    assert!(m.contains("`beta[2]`") && !m.contains("alpha"), "{m}");
}

/// Issue 14 item 11: values that passed the check and failed in the simulation naming no key.
#[test]
fn overflowing_magnitudes_are_refused_with_their_key() {
    for (set, key) in [
        (
            "controller.cost.reference_ppf.own.1.rho=1e308",
            "controller.cost.reference_ppf.own.1",
        ),
        ("controller.cost.alpha.3=1e200", "controller.cost.alpha.3"),
        ("controller.r.2=1e308", "controller.r.2"),
        (
            "reference={kind=\"sinusoids\",amplitude=[1e308,1.0],omega=[2.0,1.0],phase=[0.0,0.0]}",
            "reference.amplitude.1",
        ),
    ] {
        let text =
            apply_sets(builtin("pp").expect("embedded"), "pp", &[set.into()]).expect("settable");
        let e = load_str(&text, "pp").expect_err(set);
        assert!(
            matches!(&e, ScenarioError::InvalidValue { key: k, .. } if k == key),
            "{set}: {e:?}"
        );
    }
}

/// SPEC §12: the named bases load from their kinds with their sizes; a fixed policy builds
/// the critic at its initial weights; the final-policy scenario carries the given weights and
/// drops learning, guard and identification.
#[test]
fn basis_kinds_and_the_fixed_policy_load() {
    let base = builtin("pp").expect("embedded");
    assert_eq!(critic::Basis::len(load("pp").basis()), 23);
    for (kind, n) in [("quadratic_e", 10), ("extended", 35)] {
        let sets = [format!("basis.kind={kind}")];
        let (_, s) = load_with_sets(base, "pp", &sets).unwrap_or_else(|e| panic!("{kind}: {e}"));
        assert_eq!(critic::Basis::len(s.basis()), n, "{kind}");
        let p = s.basis_preflight().expect("pre-flight").expect("learning");
        assert_eq!(p.required_rank, n);
    }
    let fixed = load("baseline-lqr-pp");
    assert!(matches!(fixed.file().policy, PolicySpec::Fixed {}));
    assert!(matches!(fixed.closed_loop(), Ok(ScenarioLoop::Fixed(_))));
    assert!(fixed.basis_preflight().expect("no error").is_none());
    let s = load("pp-robust");
    let w = vec![0.5; 23];
    let f = s.with_fixed_policy(&w).expect("23 finite weights");
    assert!(f.file().guard.is_none() && f.file().identification.is_none());
    assert_eq!(
        f.settings().initial_weights,
        control::InitialWeights::Given(w.clone())
    );
    assert!(s.with_fixed_policy(&w[..3]).is_err());
    // A fixed policy with a guard is refused.
    let guarded = load_with_sets(
        builtin("baseline-lqr-pp").expect("embedded"),
        "baseline-lqr-pp",
        &["guard.gain=1".to_string()],
    );
    assert!(guarded.is_err());
}

/// The typed setter of the sweep gives the file that editing the text gives (where the text
/// edit gives a file), and refuses a key that names no setting, leaving the file unchanged.
#[test]
fn a_typed_setting_is_the_text_edit() {
    let mut compared = 0;
    for (name, text) in BUILTIN {
        let base = parse_str(text, name).expect("parses");
        for (key, value) in [
            ("controller.law.k_c", toml::Value::Float(7.5)),
            ("controller.law.k_e", toml::Value::Integer(3)),
            ("run.horizon", toml::Value::Float(3.25)),
            ("run.x0.2", toml::Value::Float(0.9)),
            ("plant.p1", toml::Value::Float(3.5)),
            ("monte_carlo.scale", toml::Value::Float(0.5)),
        ] {
            let mut typed = base.clone();
            typed.set(key, value.clone()).expect("a setting");
            let mut table: toml::Table = text.parse().expect("toml");
            set_path(&mut table, key, value).expect("settable");
            let edited = toml::to_string(&table).expect("serialises");
            if let Ok(edited) = parse_str(&edited, name) {
                assert_eq!(typed, edited, "{name}: {key}");
                compared += 1;
            }
        }
        let mut typed = base.clone();
        let e = typed
            .set("controller.law.kc", toml::Value::Float(1.0))
            .expect_err("not a setting");
        assert!(e.contains("controller.law.kc"), "{e}");
        assert!(typed
            .set("controller.law.k_c", toml::Value::String("x".into()))
            .is_err());
        assert_eq!(typed, base);
    }
    assert!(compared >= 2 * BUILTIN.len(), "{compared}");
}

/// The 1-based line of the first line of `text` that starts with `prefix`.
fn line_starting(text: &str, prefix: &str) -> usize {
    text.lines()
        .position(|l| l.trim_start().starts_with(prefix))
        .expect("present")
        + 1
}

/// A crate's constructor error names the full key of the setting it rejects and that key's
/// line, from the typed fields of the error (the setting's name and value), not the section
/// and its header's line: one `rho_0` of four, a buffer setting, a run setting, a plant
/// parameter.
#[test]
fn constructor_errors_name_the_full_key_and_its_line() {
    let rho3 = "  { kind = \"exponential\", rho_0 = 0.0, rho_inf = 0.05235987755982988, l = 0.1 },";
    let text = builtin("pp").expect("embedded");
    let lines: Vec<&str> = text.lines().collect();
    let third = line_starting(text, "rho = [") + 3;
    let mut edited: Vec<String> = lines.iter().map(|l| (*l).to_string()).collect();
    edited[third - 1] = rho3.to_string();
    let edited = edited.join("\n");
    let e = load_str(&edited, "pp.toml").expect_err("rho_0 = 0");
    assert_eq!(e.key(), Some("controller.cost.rho.3.rho_0"), "{e}");
    assert_eq!(e.line(), Some(third), "{e}");
    assert!(matches!(e, ScenarioError::Rejected { .. }), "{e:?}");

    let e = err(&MINIMAL.replace("k_c = 10.0", "k_c = -1.0"));
    assert_eq!(
        (e.key(), e.line()),
        (Some("controller.law.k_c"), Some(10)),
        "{e}"
    );
    let e = err(&MINIMAL.replace(
        "[controller.buffer]\n",
        "[controller.buffer]\nrecord_period = -1.0\n",
    ));
    assert_eq!(
        (e.key(), e.line()),
        (Some("controller.buffer.record_period"), Some(12)),
        "{e}"
    );
    let e = err(&MINIMAL.replace("horizon = 0.05", "horizon = 0.05\ndt = nan"));
    assert_eq!((e.key(), e.line()), (Some("run.dt"), Some(14)), "{e}");
    let e = err(&format!("{MINIMAL}[plant]\np1 = 2.0\np2 = 0.196\np3 = 0.242\nfd1 = -5.3\nfd2 = 1.1\nfs1 = 8.45\nfs2 = 2.35\n"));
    assert_eq!(e.key(), Some("plant.fd1"), "{e}");
    assert_eq!(e.line(), Some(18), "{e}");
    // Without text (a scenario built in code, as a sweep's run) the key is found all the same.
    let mut f = parse_str(MINIMAL, "mini").expect("valid");
    f.controller.law.k_e = -3.0;
    let e = Scenario::new(f, "mini").expect_err("k_e < 0");
    assert_eq!(e.key(), Some("controller.law.k_e"), "{e}");
    // With --set, placed on the --set.
    let e = load_with_sets(&edited, "pp.toml", &["controller.law.k_c=3".into()])
        .expect_err("rho_0 = 0")
        .downcast::<ScenarioError>()
        .expect("typed");
    assert_eq!(e.line(), Some(third), "{e}");
}

/// Numbers in messages are short: 1e308 as `1e308`, 1e-320 as `1e-320`, never 309 digits.
#[test]
fn numbers_in_messages_are_compact() {
    let base = builtin("pp").expect("embedded");
    for (set, shown) in [
        ("monte_carlo.p1=1e308", "1e308"),
        ("run.x0.1=1e308", ""),
        ("monte_carlo.scale=-1e-320", "-1e-320"),
    ] {
        let m = match load_with_sets(base, "pp", &[set.into()]) {
            Ok(_) => continue,
            Err(e) => format!("{e:#}"),
        };
        assert!(m.len() < 400, "{set}: {m}");
        assert!(!m.contains("00000000000"), "{set}: {m}");
        assert!(m.contains(shown), "{set}: {m}");
    }
}

/// A quoted key with a dot is one key, and the message says so.
#[test]
fn a_quoted_dotted_key_is_named_as_one_key() {
    let e = err(&format!("\"run.horizon\" = 5.0\n{MINIMAL}"));
    assert!(
        matches!(&e, ScenarioError::QuotedKey { key, line: Some(1), .. } if key == "run.horizon"),
        "{e:?}"
    );
    assert!(e.to_string().contains("a quoted key is one key"), "{e}");
    // Before a file whose [run] table comes later.
    let otcp = builtin("otcp").expect("embedded");
    let e = err(&format!("\"run.horizon\" = 5\n{otcp}"));
    assert!(
        matches!(&e, ScenarioError::QuotedKey { line: Some(1), .. }),
        "{e:?}"
    );
    let e = err(&MINIMAL.replace("k_c = 10.0\n", "k_c = 10.0\n\"k.e\" = 1.0\n"));
    assert!(
        matches!(&e, ScenarioError::QuotedKey { key, .. } if key == "k.e"),
        "{e:?}"
    );
}

/// A TOML date where a number belongs is called a date, not a map.
#[test]
fn a_date_is_called_a_date() {
    let e = err(&MINIMAL.replace("k_c = 10.0", "k_c = 1979-05-27"));
    let m = e.to_string();
    assert_eq!(e.key(), Some("controller.law.k_c"), "{m}");
    assert!(m.contains("expected a number, found a date"), "{m}");
    assert!(!m.contains("map"), "{m}");
}

/// A name longer than a file name can be is refused with its length and the limit, before
/// anything is written.
#[test]
fn a_long_name_is_refused_up_front() {
    let long = "n".repeat(300);
    let e = err(&MINIMAL.replace("name = \"mini\"", &format!("name = \"{long}\"")));
    let m = e.to_string();
    assert_eq!(e.key(), Some("name"), "{m}");
    assert!(
        m.contains("300 characters") && m.contains("limit is 200"),
        "{m}"
    );
    assert!(validate_name(&"n".repeat(200)).is_ok());
    assert!(validate_name("a/b").is_err());
}

/// `model.p1` set in a file without `[model]` starts the model from the plant's values.
#[test]
fn one_model_parameter_can_be_set_without_a_model_table() {
    let (_, s) = load_with_sets(MINIMAL, "mini", &["model.p1=3".into()]).expect("settable");
    let m = s.file().model.expect("a model");
    assert!((m.p1 - 3.0).abs() < 1e-12);
    assert_eq!(m.p2.to_bits(), s.file().plant.p2.to_bits());
    let mut f = s.file().clone();
    f.model = None;
    f.set("model.p2", toml::Value::Float(0.5))
        .expect("typed set");
    let m = f.model.expect("a model");
    assert!((m.p2 - 0.5).abs() < 1e-12);
    assert_eq!(m.p1.to_bits(), f.plant.p1.to_bits());
}

/// Scenario files are regular files of bounded size: a FIFO is refused at once (it would
/// block with no writer), a device too (`/dev/zero` never ends), a file above the limit with
/// its size, a symbolic link loop as such.
#[cfg(unix)]
#[test]
fn special_and_huge_scenario_files_are_refused() {
    let dir = std::env::temp_dir().join(format!("scenario-special-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp");
    let fifo = dir.join("fifo.toml");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo runs");
    assert!(made.success());
    let e = scenario_text(fifo.to_str().expect("utf-8")).expect_err("a FIFO");
    assert!(e.to_string().contains("FIFO"), "{e}");
    let e = scenario_text("/dev/zero").expect_err("a device");
    assert!(e.to_string().contains("character device"), "{e}");
    let big = dir.join("big.toml");
    let f = std::fs::File::create(&big).expect("create");
    f.set_len(experiment::limits::MAX_SCENARIO_BYTES + 1)
        .expect("sparse");
    let e = scenario_text(big.to_str().expect("utf-8")).expect_err("too big");
    assert!(e.to_string().contains("the limit is 16.0 MiB"), "{e}");
    let a = dir.join("a.toml");
    let b = dir.join("b.toml");
    std::os::unix::fs::symlink(&b, &a).expect("link");
    std::os::unix::fs::symlink(&a, &b).expect("link");
    let e = scenario_text(a.to_str().expect("utf-8")).expect_err("a loop");
    assert!(e.to_string().contains("symbolic link loop"), "{e}");
    let ok = dir.join("ok.toml");
    std::fs::write(&ok, MINIMAL).expect("write");
    assert_eq!(
        scenario_text(ok.to_str().expect("utf-8"))
            .expect("a file")
            .0,
        MINIMAL
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Many unknown keys are reported in time linear in their number (each is located by map
/// lookups, not by scanning its table: 100,000 keys took minutes).
#[test]
fn many_unknown_keys_cost_linear_work() {
    let n = 20_000;
    let extra: String = (0..n).map(|i| format!("zz{i:06} = 1\n")).collect();
    let text = MINIMAL.replace(
        "[controller.buffer]\n",
        &format!("{extra}[controller.buffer]\n"),
    );
    experiment::scenario::spans::LOOKUPS.with(|c| c.set(0));
    let e = err(&text);
    let lookups = experiment::scenario::spans::LOOKUPS.with(std::cell::Cell::get);
    assert_eq!(e.key(), Some("controller.law.zz000000"), "{e}");
    assert!(
        lookups <= 10 * n,
        "{lookups} table lookups for {n} unknown keys"
    );
}

/// The checked scenario keeps the loop its check built: a learning run builds its controller
/// once for the check (which the pre-flight reads and the run takes) and once for each
/// fixed-policy check (the final and the initial weights), three in all.
#[test]
fn a_learning_run_builds_its_controller_once_per_policy() {
    let builds = || CONTROLLER_BUILDS.with(std::cell::Cell::get);
    CONTROLLER_BUILDS.with(|b| b.set(0));
    let (_, s) = load_with_sets(
        builtin("pp").expect("embedded"),
        "pp",
        &["run.horizon=0.05".into()],
    )
    .expect("valid");
    assert_eq!(builds(), 1, "the check");
    let r = experiment::memory::run(&s).expect("runs");
    assert!(
        r.record.final_policy_check.is_some(),
        "{:?}",
        r.record.to_json()
    );
    assert_eq!(builds(), 3, "the check and the two fixed-policy checks");
    // A second run of the same scenario builds afresh: the kept loop was taken.
    CONTROLLER_BUILDS.with(|b| b.set(0));
    experiment::memory::run(&s).expect("runs again");
    assert_eq!(
        builds(),
        4,
        "a fresh loop, the pre-flight's and the two checks'"
    );
}
