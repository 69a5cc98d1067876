use control::Fixed;
use dynamics::{LinearInParameters, Manipulator, PaperReference};
use experiment::progress::ProgressBar;
use experiment::robustness::*;
use experiment::scenario::{self, Scenario, ScenarioLoop};
use experiment::sweep::run_seed;
use nalgebra::SVector;
use serde_json::{json, Value};

/// The header names every field of a run, and each row has one field per column (the
/// header once lacked `time_to_1pct_s` and `rel_error_final`, so every reader took the
/// identification time for `wall_s`).
#[test]
fn runs_csv_has_one_column_per_field_and_every_row_fits_the_header() {
    let run = |id: bool| StudyRun {
        controller: if id { "pp-robust" } else { "pp" }.into(),
        level: 0.2,
        noise: 0.0,
        draw: 3,
        status: sim::Status::Completed,
        kept: true,
        first_violation_s: None,
        max_funnel_ratio: 0.5,
        cost: Some(1.25),
        time_to_1pct_s: id.then_some(1.5),
        rel_error_final: id.then_some(2e-4),
        twin_cost: id.then_some(1.0),
        regret: id.then_some(1.25),
        true_cost: Some(1.5),
        twin_true_cost: id.then_some(1.0),
        true_regret: id.then_some(1.5),
        start_cost: id.then_some(1.3),
        start_true_cost: id.then_some(1.35),
        wall_s: 0.75,
        reused_from_draw: (!id).then_some(0),
    };
    let fields: std::collections::BTreeSet<String> = serde_json::to_value(run(true))
        .expect("serialises")
        .as_object()
        .expect("an object")
        .keys()
        .cloned()
        .collect();
    let columns: std::collections::BTreeSet<String> =
        RUNS_CSV_COLUMNS.iter().map(|c| c.to_string()).collect();
    assert_eq!(fields, columns);
    let text = runs_csv(&[run(false), run(true)]);
    let lines: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(lines[0], RUNS_CSV_COLUMNS.to_vec());
    assert!(
        lines.iter().all(|l| l.len() == RUNS_CSV_COLUMNS.len()),
        "{text}"
    );
    let col = |name: &str| {
        RUNS_CSV_COLUMNS
            .iter()
            .position(|c| *c == name)
            .expect(name)
    };
    assert_eq!(lines[1][col("time_to_1pct_s")], "");
    assert_eq!(lines[2][col("time_to_1pct_s")], "1.5");
    assert_eq!(lines[2][col("rel_error_final")], "0.0002");
    assert_eq!(lines[2][col("wall_s")], "0.75");
    assert_eq!(lines[2][col("status")], "completed");
    assert_eq!(lines[1][col("reused_from_draw")], "0");
    assert_eq!(lines[2][col("reused_from_draw")], "");
}

#[test]
fn draws_are_nested_bounded_and_nominal_at_level_zero() {
    let nominal = Manipulator::paper().parameters();
    for k in 0..50 {
        let (p0, r0) = draw_plant(7, k, 0.0);
        assert_eq!((p0.parameters(), r0), (nominal, 0));
        for level in [0.05, 0.2, 0.5] {
            let (p, _) = draw_plant(7, k, level);
            let th = p.parameters();
            for i in 0..7 {
                let rel = (th[i] / nominal[i] - 1.0).abs();
                assert!(rel <= level + 1e-12, "draw {k} level {level}: {rel}");
            }
        }
        // Without a redraw, the same u scales with the level (nested levels).
        let (a, ra) = draw_plant(7, k, 0.1);
        let (b, rb) = draw_plant(7, k, 0.2);
        if ra == 0 && rb == 0 {
            for i in 0..7 {
                let (ua, ub) = (
                    a.parameters()[i] / nominal[i] - 1.0,
                    b.parameters()[i] / nominal[i] - 1.0,
                );
                assert!((2.0 * ua - ub).abs() < 1e-12);
            }
        }
    }
}

/// Every draw at level 0 is one closed loop per controller; drawn plants, noisy runs with
/// their own seeds and other controllers are each their own.
#[test]
fn a_closed_loop_runs_once_per_distinct_plant_and_noise() {
    let seed = 1;
    let key = |c: usize, level: f64, noise: f64, k: usize| {
        LoopKey::of(
            c,
            &draw_plant(seed, k, level).0,
            noise,
            run_seed(seed ^ 0x5EED, k),
        )
    };
    let mut keys = Vec::new();
    for c in 0..2 {
        for &l in &[0.0, 0.05] {
            for k in 0..4 {
                keys.push(key(c, l, 0.0, k));
            }
        }
        for k in 0..4 {
            keys.push(key(c, 0.2, 1e-3, k));
        }
    }
    let (first, of) = distinct_loops(&keys);
    // Per controller: 1 nominal loop + 4 drawn + 4 noisy.
    assert_eq!(first.len(), 2 * 9);
    assert_eq!(of.len(), keys.len());
    for (i, &u) in of.iter().enumerate() {
        assert_eq!(keys[first[u]], keys[i]);
    }
    // The four nominal draws of controller 0 share their first loop.
    assert_eq!(&of[0..4], &[0, 0, 0, 0]);
    assert_eq!(&of[4..8], &[1, 2, 3, 4]);
    // Without noise the noise seed is irrelevant; -0.0 noise is no noise.
    assert_eq!(
        LoopKey::of(0, &Manipulator::paper(), 0.0, 1),
        LoopKey::of(0, &Manipulator::paper(), -0.0, 2)
    );
    assert_ne!(
        LoopKey::of(0, &Manipulator::paper(), 1e-3, 1),
        LoopKey::of(0, &Manipulator::paper(), 1e-3, 2)
    );
}

/// numpy's `np.quantile(v, [0.25, 0.5, 0.75])` (method "linear") on the same values.
#[test]
fn quartiles_interpolate_like_numpy() {
    assert_eq!(quartiles(vec![]), None);
    assert_eq!(quartiles(vec![f64::NAN]), None);
    assert_eq!(quartiles(vec![2.0]), Some([2.0, 2.0, 2.0]));
    // np.quantile([1, 2, 3, 4], [.25, .5, .75]) = [1.75, 2.5, 3.25]
    assert_eq!(quartiles(vec![4.0, 1.0, 3.0, 2.0]), Some([1.75, 2.5, 3.25]));
    // np.quantile([1, 1.5, 60, 2, 58], ...) = [1.5, 2.0, 58.0]: two modes are visible
    // in the quartiles where the median alone hides them.
    assert_eq!(
        quartiles(vec![1.0, 1.5, 60.0, 2.0, 58.0, f64::INFINITY]),
        Some([1.5, 2.0, 58.0])
    );
}

/// The known-model twin knows the drawn plant and nothing else changes: the same true
/// plant, settings and identification; its configuration records the model.
#[test]
fn the_twin_knows_the_drawn_plant_and_keeps_every_other_setting() {
    let robust = loaded("pp-robust").expect("embedded");
    let (truth, _) = draw_plant(1, 3, 0.2);
    let twin = robust.with_model(&truth);
    assert_eq!(twin.model().parameters(), truth.parameters());
    assert_ne!(robust.model().parameters(), truth.parameters());
    assert_eq!(twin.plant().parameters(), robust.plant().parameters());
    assert_eq!(twin.sim_settings(), robust.sim_settings());
    assert_eq!(
        twin.config()["model_plant"],
        serde_json::to_value(truth.params()).expect("serialises")
    );
    let (mut a, mut b) = (twin.config(), robust.config());
    for c in [&mut a, &mut b] {
        c.as_object_mut().expect("object").remove("model_plant");
    }
    assert_eq!(a["identification"], b["identification"]);
    assert!(matches!(
        twin.closed_loop_on(&truth).expect("builds"),
        ScenarioLoop::Identified(_)
    ));
}

/// The fixed start of a learned run is the same loop with no policy-iteration round: over
/// 3.5 s on a drawn plant (rounds due at 2 s and 3 s) the learned loop runs rounds, the
/// start runs none, and both identify under the same settings. The file's start follows
/// its start policy designed again on each estimate (`identification.redesign_rate`), so
/// its weights move (they follow `W0(θ̂)` at a finite rate: at 3.5 s they are 5e-2 of
/// the last design away, measured); without the redesign they end on the initial weights
/// to the bit. A law without the rule has no start to switch off.
#[test]
fn the_fixed_start_is_the_same_loop_with_learning_off() {
    let learned = loaded("pp-learned-robust").expect("embedded");
    let start = learned.without_learning().expect("a policy-iteration rule");
    assert!(loaded("pp-robust")
        .expect("embedded")
        .without_learning()
        .is_none());
    assert_eq!(
        start.config()["identification"],
        learned.config()["identification"]
    );
    assert_eq!(start.config()["guard"], learned.config()["guard"]);
    let (truth, _) = draw_plant(1, 3, 0.2);
    let settings = learned
        .sim_settings()
        .clone()
        .with_horizon(3.5)
        .without_trace();
    let run = |s: &Scenario| {
        let ScenarioLoop::Identified(cl) = s.closed_loop_on(&truth).expect("builds") else {
            panic!("an identified loop")
        };
        let (run, _, cl) = simulate_true(&truth, cl, &s.x0(), &settings).expect("runs");
        assert!(run.metrics.status.is_completed());
        let ctl = cl.inner().inner();
        (
            ctl.iteration_report().expect("the rule").rounds,
            ctl.weights() == ctl.initial_weights(),
            cl.summary().learning_since_s,
            cl.summary().start_redesigns,
        )
    };
    let (rounds, _, learning, _) = run(&learned);
    assert!(learning.is_some_and(|t| t < 3.0), "{learning:?}");
    assert!(rounds >= 1, "{rounds}");
    let (rounds, unchanged, _, redesigns) = run(&start);
    assert_eq!(rounds, 0);
    assert!(
        redesigns >= 1,
        "the file's start is designed again: {redesigns}"
    );
    assert!(!unchanged, "the redesigned start moves the weights");
    // Without the redesign the start's weights never move.
    let (_, plain) = scenario::load_with_sets(
        scenario::builtin("pp-learned-robust").expect("embedded"),
        "pp-learned-robust.toml",
        &["identification.redesign_rate=0.0".into()],
    )
    .expect("valid");
    let (rounds, unchanged, _, redesigns) =
        run(&plain.without_learning().expect("a policy-iteration rule"));
    assert_eq!((rounds, redesigns), (0, 0));
    assert!(unchanged);
}

/// The true problem's cost: on the model's own plant it is `comparison_cost_integral` (the
/// feedforward is the truth's); on a drawn plant it is the trapezoid, at every step, of
/// the ranking cost with `mu = u − nu_true`, `nu_true` the drawn arm's inverse dynamics
/// along the reference (computed here independently of `g⁺`).
#[test]
fn the_true_cost_charges_the_input_against_the_true_plants_feedforward() {
    let pp = loaded("pp").expect("embedded");
    let mut settings = pp.sim_settings().clone();
    settings.horizon = 1.0;
    settings.trace_period = settings.dt;
    let x0 = pp.x0();
    let nominal = Manipulator::paper();
    let (run, true_cost, _) = simulate_true(
        &nominal,
        Fixed(pp.controller().expect("builds")),
        &x0,
        &settings,
    )
    .expect("runs");
    let ranked = run.metrics.comparison_cost_integral.expect("kept");
    let own = true_cost.expect("kept");
    assert!((own / ranked - 1.0).abs() < 1e-12, "{own} vs {ranked}");

    let (truth, _) = draw_plant(1, 3, 0.3);
    let (run, true_cost, _) = simulate_true(
        &truth,
        Fixed(pp.controller().expect("builds")),
        &x0,
        &settings,
    )
    .expect("runs");
    let cost = settings.comparison_cost.as_ref().expect("ranking cost");
    let value = |row: &sim::TraceRow| {
        let v = |s: &[f64]| SVector::<f64, 4>::from_column_slice(s);
        let (e, xr) = (v(&row.e), v(&row.xr));
        let y = dynamics::Reference::rate(&PaperReference, row.t, &xr);
        let nu = truth.inverse_dynamics(
            &nalgebra::Vector2::new(xr[0], xr[1]),
            &nalgebra::Vector2::new(xr[2], xr[3]),
            &nalgebra::Vector2::new(y[2], y[3]),
        );
        let mu = [row.u[0] - nu[0], row.u[1] - nu[1]];
        cost.evaluate(&e, &xr, &mu, row.t).expect("inside")
    };
    let rows = &run.trace;
    assert!(rows.len() >= 1000, "{} rows", rows.len());
    let independent: f64 = rows
        .windows(2)
        .map(|w| 0.5 * (value(&w[0]) + value(&w[1])) * (w[1].t - w[0].t))
        .sum();
    let own = true_cost.expect("kept");
    assert!(
        (own / independent - 1.0).abs() < 1e-9,
        "{own} vs {independent}"
    );
    // The nominal model's feedforward is not the drawn plant's: the costs differ.
    let ranked = run.metrics.comparison_cost_integral.expect("kept");
    assert!((own / ranked - 1.0).abs() > 1e-3, "{own} vs {ranked}");
}

#[test]
fn rows_are_levels_of_the_study_or_the_noise_row() {
    let all = Rows::parse(&[]).expect("all");
    assert!(all.is_all() && all == Rows::all());
    let some =
        Rows::parse(&["0.2".into(), "5%".into(), "noise".into(), "20 %".into()]).expect("some");
    assert_eq!(some.levels(), &[0.05, 0.2]);
    assert!(some.runs_noise() && some.runs_level(0.2) && !some.runs_level(0.1));
    assert!(!some.is_all());
    let no_noise = Rows::parse(&["0".into()]).expect("nominal");
    assert!(!no_noise.runs_noise() && no_noise.runs_level(0.0));
    for bad in ["0.4", "x", "-0.2", "noisy"] {
        let e = Rows::parse(&[bad.into()]).expect_err(bad);
        assert!(
            e.downcast_ref::<experiment::UsageError>().is_some(),
            "{bad}"
        );
        let text = e.to_string();
        assert!(
            text.contains(bad) && text.contains("0.05") && text.contains("noise"),
            "{text}"
        );
    }
}

/// A study of some rows runs only those, and its summary keeps one entry per level of
/// [`LEVELS`], `null` where the row did not run, with the rows it ran named.
#[test]
fn a_study_of_some_rows_runs_those_and_writes_null_for_the_others() {
    let dir = std::env::temp_dir().join(format!("study-rows-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let rows = Rows::parse(&["0.05".into()]).expect("rows");
    let md = run(
        &dir,
        2,
        3,
        &["baseline-lqr".to_string()],
        &rows,
        &ProgressBar::hidden(),
    )
    .expect("study");
    assert!(
        md.contains("not run") && md.contains("Only some rows"),
        "{md}"
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("read"))
            .expect("json");
    assert_eq!(summary["levels_run"], json!([0.05]));
    assert_eq!(summary["noise_row_run"], json!(false));
    let kept = summary["controllers"]["baseline-lqr"]["kept"]
        .as_array()
        .expect("kept");
    assert_eq!(kept.len(), LEVELS.len());
    for (i, k) in kept.iter().enumerate() {
        assert_eq!(k.is_null(), i != 1, "level {}: {k}", LEVELS[i]);
    }
    assert!(summary["controllers"]["baseline-lqr"]["noise_row"]["kept"].is_null());
    let csv = std::fs::read_to_string(dir.join("runs.csv")).expect("runs.csv");
    assert_eq!(csv.lines().count(), 1 + 2, "{csv}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn medians_skip_what_is_not_a_number() {
    assert_eq!(median(vec![]), None);
    assert_eq!(median(vec![3.0, f64::NAN, 1.0]), Some(2.0));
    assert_eq!(median(vec![5.0, 1.0, 3.0]), Some(3.0));
}

#[test]
fn an_unknown_controller_is_refused() {
    let dir = std::env::temp_dir().join("prescribed-robustness-refused");
    let e = run(
        &dir,
        1,
        1,
        &["lqr".to_string()],
        &Rows::all(),
        &ProgressBar::hidden(),
    )
    .expect_err("unknown");
    assert!(e.to_string().contains("--robustness-controller lqr"), "{e}");
    assert!(
        e.downcast_ref::<experiment::UsageError>().is_some(),
        "a usage error (exit 2): {e}"
    );
    assert!(!dir.exists());
}

/// A learned run that leaves the funnel gets no twin (its regret is undefined: SPEC §15 takes
/// it over kept draws), and one that keeps it gets one: `pp` at ±30 % loses the funnel within
/// seconds, at level 0 it keeps it and is its own twin.
#[test]
fn the_twin_runs_only_for_a_run_that_kept_the_funnel() {
    let dir = std::env::temp_dir().join(format!("study-twin-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let rows = Rows::parse(&["0".into(), "0.3".into()]).expect("rows");
    run(
        &dir,
        1,
        1,
        &["pp".to_string()],
        &rows,
        &ProgressBar::hidden(),
    )
    .expect("study");
    let csv = std::fs::read_to_string(dir.join("runs.csv")).expect("runs.csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |row: &[&str], name: &str| -> String {
        let i = header.iter().position(|h| *h == name).expect(name);
        row[i].to_string()
    };
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2, "{csv}");
    let (nominal, drawn) = (&rows[0], &rows[1]);
    assert_eq!(col(nominal, "level"), "0");
    assert_eq!(col(nominal, "kept"), "true", "{csv}");
    assert_eq!(col(nominal, "twin_cost"), col(nominal, "cost"));
    assert_eq!(col(nominal, "regret"), "1");
    assert_eq!(col(drawn, "level"), "0.3");
    assert_eq!(col(drawn, "kept"), "false", "{csv}");
    let lost: f64 = col(drawn, "first_violation_s").parse().expect("a time");
    assert!(lost < 50.0, "{csv}");
    for c in ["twin_cost", "regret", "twin_true_cost", "true_regret"] {
        assert_eq!(col(drawn, c), "", "{c}: {csv}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
