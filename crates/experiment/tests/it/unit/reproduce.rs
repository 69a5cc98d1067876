use experiment::reproduce::*;
use experiment::suite::Suite;

fn args() -> Args {
    Args {
        out: std::env::temp_dir().join(format!("reproduce-args-{}", std::process::id())),
        suites: vec!["pp".into()],
        dt: None,
        recorder: None,
        swap_search: None,
        robustness_draws: 1,
        robustness_controllers: Vec::new(),
        robustness_seed: 1,
        robustness_levels: Vec::new(),
        check: false,
    }
}

/// An unknown `--robustness-controller` is a usage error (exit 2), found before any suite
/// runs.
#[test]
fn an_unknown_robustness_controller_is_a_usage_error() {
    let mut a = args();
    a.robustness_controllers = vec!["nope".into()];
    let e = selected(&a).expect_err("unknown");
    assert!(
        e.downcast_ref::<experiment::UsageError>().is_some(),
        "{e:#}"
    );
    assert!(
        e.to_string().contains("--robustness-controller nope"),
        "{e}"
    );
    a.robustness_controllers = vec!["pp".into()];
    assert!(selected(&a).is_ok());
}

/// `--suite` takes exactly the suites' names: an unknown one is a usage error (exit 2)
/// listing them all, and a repeated one runs once, in the order given.
#[test]
fn an_unknown_suite_is_a_usage_error_listing_the_suites() {
    let mut a = args();
    a.suites = vec!["pp".into(), "nope".into()];
    let e = selected(&a).expect_err("unknown");
    assert!(
        e.downcast_ref::<experiment::UsageError>().is_some(),
        "{e:#}"
    );
    assert_eq!(
        e.to_string(),
        format!("unknown suite `nope`; known suites: {}", SUITES.join(", "))
    );
    a.suites = vec!["pp".into(), "otcp".into(), "pp".into()];
    assert_eq!(selected(&a).expect("known"), vec![Suite::Pp, Suite::Otcp]);
    a.suites.clear();
    assert_eq!(selected(&a).expect("all"), Suite::ALL.to_vec());
}

/// A `--dt` that a suite's `[run]` refuses is named as `--dt`.
#[test]
fn a_refused_dt_names_the_option() {
    let mut a = args();
    a.dt = Some(10.0);
    let text = experiment::scenario::builtin("pp").expect("embedded");
    let file = experiment::scenario::parse_str(text, "scenarios/pp.toml").expect("valid");
    let e = checked(file, &a, "scenarios/pp.toml").expect_err("dt = 10");
    let m = format!("{e:#}");
    assert!(m.contains("--dt 10"), "{m}");
}
