mod engine;

use anyhow::Result;
use experiment::progress::ProgressBar;
use experiment::scenario::{self};
use experiment::sweep::*;
use std::path::PathBuf;

/// A sweep with hidden progress.
fn run_sweep(args: &Args) -> Result<(Summary, PathBuf)> {
    sweep(args, &ProgressBar::hidden(), &ProgressBar::hidden())
}

#[test]
fn splitmix_matches_the_reference_values() {
    // First outputs of SplitMix64 seeded with 0 (Vigna's reference implementation).
    let mut g = SplitMix64::new(0);
    assert_eq!(g.next_u64(), 0xE220_A839_7B1D_CDAF);
    assert_eq!(g.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    let mut g = SplitMix64::new(7);
    for _ in 0..1000 {
        let u = g.symmetric();
        assert!((-1.0..1.0).contains(&u));
    }
    assert_ne!(run_seed(1, 0), run_seed(1, 1));
    assert_eq!(run_seed(1, 5), run_seed(1, 5));
}

/// Issue 14 item 9: the same key twice was accepted and the first had no effect.
#[test]
fn a_key_varied_twice_is_refused() {
    let v = |s: &str| parse_vary(s).expect("valid");
    let ok = [v("controller.law.k_c=1,2"), v("controller.law.k_e=1,2")];
    assert!(check_distinct(&ok).is_ok());
    for pair in [
        ["controller.law.k_c=1,2", "controller.law.k_c=3,4"],
        [
            "controller.cost.alpha=[0.2,0.2,0.2,0.2]",
            "controller.cost.alpha.1=0.1,0.3",
        ],
    ] {
        let e = check_distinct(&[v(pair[0]), v(pair[1])]).expect_err("the same setting");
        assert!(e.contains("set the same value"), "{e}");
    }
    assert!(check_distinct(&[v("controller.law.k=1"), v("controller.law.k_c=1")]).is_ok());
}

#[test]
fn vary_specs_parse() {
    let v = parse_vary("controller.law.k_c=1:3:3").expect("valid");
    assert_eq!(v.key, "controller.law.k_c");
    assert_eq!(
        v.values,
        vec![
            toml::Value::Integer(1),
            toml::Value::Integer(2),
            toml::Value::Integer(3)
        ]
    );
    let v = parse_vary("controller.buffer.replay=frozen,reevaluated").expect("valid");
    assert_eq!(v.values[1], toml::Value::String("reevaluated".into()));
    assert!(parse_vary("k=1:2:0").is_err());
    assert!(parse_vary("=1").is_err());
    // A quoted string may hold a colon.
    assert!(parse_vary("k=\"a:b\",\"c\"").is_ok());
}

fn is_usage(e: &anyhow::Error) -> bool {
    e.chain()
        .any(|c| c.downcast_ref::<experiment::UsageError>().is_some())
}

/// A malformed `--vary` is a usage error (exit 2), not a scenario error found later.
#[test]
fn malformed_vary_options_are_usage_errors() {
    for bad in [
        "k=1:2",
        "k=1:2:3:4",
        "k=",
        "k=1,,2",
        "k=,1",
        "k=1:2:0",
        "k=nan:1:3",
        "=1",
        "k",
    ] {
        let e = parse_vary(bad).expect_err(bad);
        assert!(is_usage(&e), "{bad}: {e:#}");
        assert!(format!("{e:#}").contains("--vary"), "{bad}: {e:#}");
    }
}

/// The grid of finite ends is finite (the difference of the ends overflowed to NaN).
#[test]
fn a_grid_between_huge_ends_stays_finite_and_exact_at_the_ends() {
    let v = parse_vary("k=-1e308:1e308:3").expect("valid");
    assert_eq!(
        v.values,
        vec![
            toml::Value::Float(-1e308),
            toml::Value::Integer(0),
            toml::Value::Float(1e308)
        ]
    );
    for (a, b, n) in [(0.1, 0.7, 7), (-3.0, 5.0, 11), (1e-300, 1e300, 5)] {
        assert_eq!(grid_point(a, b, 0, n).to_bits(), f64::to_bits(a));
        assert_eq!(grid_point(a, b, n - 1, n).to_bits(), f64::to_bits(b));
        for i in 1..n {
            let (x, y) = (grid_point(a, b, i - 1, n), grid_point(a, b, i, n));
            assert!(x.is_finite() && y.is_finite() && x < y, "{a} {b} {i}");
            // Evenly spaced to rounding.
            #[allow(clippy::cast_precision_loss)]
            let step = (b / 2.0 - a / 2.0) * 2.0 / (n - 1) as f64;
            assert!(
                ((y - x) - step).abs() <= 1e-12 * step.abs().max(b.abs()),
                "{a} {b} {i}"
            );
        }
    }
}

fn args(vary: &[&str]) -> Args {
    Args {
        scenario: "pp".into(),
        vary: vary.iter().map(|v| (*v).to_string()).collect(),
        monte_carlo: None,
        seed: 1,
        horizon: None,
        set: Vec::new(),
        out: None,
        emit: None,
    }
}

/// Options that would be dropped without a word are refused, naming both (exit 2).
#[test]
fn contradicting_options_are_refused() {
    let pb = ProgressBar::hidden();
    let refused = |a: &Args, words: &[&str]| {
        let e = match prepare(a, &pb) {
            Ok(_) => panic!("{a:?} accepted"),
            Err(e) => e,
        };
        let m = format!("{e:#}");
        assert!(is_usage(&e), "{m}");
        for w in words {
            assert!(m.contains(w), "{w} not in: {m}");
        }
    };
    let mut a = args(&["controller.law.k_c=1,2"]);
    a.set = vec!["controller.law.k_c=3".into()];
    refused(
        &a,
        &["--vary `controller.law.k_c`", "--set controller.law.k_c=3"],
    );
    let mut a = args(&["controller.law=[1]"]);
    a.set = vec!["controller.law.k_c=3".into()];
    refused(
        &a,
        &["--vary `controller.law`", "--set controller.law.k_c=3"],
    );
    let mut a = args(&["run.horizon=1,2"]);
    a.horizon = Some(2.0);
    refused(&a, &["--vary `run.horizon`", "--horizon 2"]);
    refused(&args(&["name=a,b"]), &["--vary `name`"]);
    refused(&args(&["monte_carlo.p1=0.1,0.2"]), &["--monte-carlo"]);
    let mut a = args(&[]);
    a.out = Some("x".into());
    a.emit = Some("y".into());
    refused(&a, &["--out x", "--emit y"]);
    for h in [0.0, -1.0, f64::NAN] {
        let mut a = args(&[]);
        a.horizon = Some(h);
        refused(&a, &["--horizon"]);
    }
}

/// A horizon the scenario refuses is reported on `--horizon`, not on a `--set` the user
/// never typed.
#[test]
fn a_bad_horizon_is_named_as_the_option() {
    let mut a = args(&[]);
    a.horizon = Some(0.0015);
    let e = prepare(&a, &ProgressBar::hidden())
        .err()
        .expect("not whole steps");
    let m = format!("{e:#}");
    assert!(
        m.contains("--horizon 0.0015") && !m.contains("--set"),
        "{m}"
    );
}

#[test]
fn monte_carlo_runs_are_seeded_and_keep_the_nominal_model() {
    let text = builtin_short("pp", 0.05);
    let a = plan(&text, "pp", &[], Some(3), 1, &ProgressBar::hidden()).expect("valid");
    let b = plan(&text, "pp", &[], Some(3), 1, &ProgressBar::hidden()).expect("valid");
    assert_eq!(a.len(), 3);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.text, y.text, "same seed, same runs");
    }
    let nominal = dynamics::ManipulatorParams::default();
    for r in &a {
        let f = r.scenario.file();
        assert_eq!(
            f.model,
            Some(nominal),
            "the controller keeps the nominal model"
        );
        let p1 = f.plant.p1 / nominal.p1 - 1.0;
        assert!(p1.abs() <= 0.2 && p1.abs() > 0.0, "{p1}");
        assert_eq!(
            f.run.x0,
            vec![0.4, 1.1, 0.0, 0.0],
            "no x0 spread in pp.toml"
        );
    }
    assert_ne!(a[0].text, a[1].text);
    let c = plan(&text, "pp", &[], Some(3), 2, &ProgressBar::hidden()).expect("valid");
    assert_ne!(a[0].text, c[0].text, "another seed, other draws");
    // A varied spread level is the grid point's: scale 0 draws the nominal plant.
    let vary = parse_vary("monte_carlo.scale=0,1").expect("valid");
    let d = plan(&text, "pp", &[vary], Some(2), 1, &ProgressBar::hidden()).expect("valid");
    assert_eq!(d[0].scenario.file().plant, nominal);
    assert_eq!(d[1].scenario.file().plant, nominal);
    assert_ne!(d[2].scenario.file().plant, nominal);
}

fn builtin_short(name: &str, horizon: f64) -> String {
    scenario::apply_sets(
        scenario::builtin(name).expect("embedded"),
        name,
        &[format!("run.horizon={horizon:?}")],
    )
    .expect("settable")
}

#[test]
fn a_small_sweep_runs_and_writes_its_files() {
    let dir = std::env::temp_dir().join(format!("xtask-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let args = Args {
        scenario: "pp".into(),
        vary: vec!["controller.law.k_c=5:10:2".into()],
        monte_carlo: Some(2),
        seed: 1,
        horizon: Some(0.2),
        set: Vec::new(),
        out: Some(dir.clone()),
        emit: None,
    };
    let (s, _) = run_sweep(&args).expect("runs");
    assert_eq!(s.runs, 4);
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).expect("written");
    assert_eq!(csv.lines().count(), 5);
    assert!(csv.starts_with("run,seed,controller.law.k_c,p1,"), "{csv}");
    // Repeatable: the same command gives the same rows (wall time aside).
    let (s2, _) = run_sweep(&args).expect("runs");
    assert_eq!(s.kept_funnel, s2.kept_funnel);
    // Without the wall-time column (found by its name in the header).
    let strip = |c: &str| {
        let wall = c
            .lines()
            .next()
            .and_then(|h| h.split(',').position(|f| f == "wall_time_s"))
            .expect("a wall_time_s column");
        c.lines()
            .map(|l| {
                l.split(',')
                    .enumerate()
                    .filter(|(i, _)| *i != wall)
                    .map(|(_, f)| f)
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect::<Vec<_>>()
    };
    let csv2 = std::fs::read_to_string(dir.join("sweep.csv")).expect("written");
    assert_eq!(strip(&csv), strip(&csv2));

    // --emit writes one file per run, each a valid scenario, and runs nothing.
    let emit = dir.join("emit");
    let e = Args {
        emit: Some(emit.clone()),
        out: None,
        ..args
    };
    run_sweep(&e).expect("emits");
    let files: Vec<_> = std::fs::read_dir(&emit)
        .expect("written")
        .filter_map(|f| f.ok())
        .filter(|f| f.path().extension().is_some_and(|x| x == "toml"))
        .collect();
    assert_eq!(files.len(), 4);
    for f in files {
        let text = std::fs::read_to_string(f.path()).expect("readable");
        scenario::load_str(&text, "emitted").expect("every emitted file is a valid scenario");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_invalid_sweep_writes_nothing() {
    let dir = std::env::temp_dir().join(format!("xtask-sweep-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let args = Args {
        scenario: "pp".into(),
        vary: vec!["controller.law.k_c=-1:1:3".into()],
        monte_carlo: None,
        seed: 1,
        horizon: Some(0.05),
        set: Vec::new(),
        out: Some(dir.clone()),
        emit: None,
    };
    let e = run_sweep(&args).expect_err("k_c = -1 is invalid");
    assert!(format!("{e:#}").contains("k_c"), "{e:#}");
    assert!(!dir.exists());
    // otcp has no [monte_carlo] table.
    let args = Args {
        scenario: "otcp".into(),
        vary: Vec::new(),
        monte_carlo: Some(2),
        ..args
    };
    assert!(run_sweep(&args).is_err());
    assert!(!dir.exists());
}
