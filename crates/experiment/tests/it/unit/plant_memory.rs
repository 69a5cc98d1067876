use experiment::plant_memory::*;
use experiment::progress::ProgressBar;
use experiment::runs::RunResult;
use experiment::sweep::Args;

fn args(vary: &[&str], monte_carlo: Option<usize>) -> Args {
    Args {
        scenario: String::new(),
        vary: vary.iter().map(|s| (*s).to_string()).collect(),
        monte_carlo,
        seed: 7,
        horizon: Some(0.2),
        set: Vec::new(),
        out: None,
        emit: None,
    }
}

/// An arm file is not a plant scenario; a plant scenario is read with its overrides.
#[test]
fn load_tells_plant_scenarios_from_the_arm_schema() {
    let (text, file) = text_of("pp").expect("embedded");
    assert!(load(&text, &file, &[]).expect("reads").is_none());
    let (text, file) = text_of("pendulum").expect("embedded");
    let s = load(&text, &file, &["run.horizon=2.0".into()])
        .expect("valid")
        .expect("a plant scenario");
    assert!((s.file.run.horizon - 2.0).abs() < 1e-15);
    let e = load(&text, &file, &["plant.mass=-1.0".into()]).expect_err("negative mass");
    let se = e
        .chain()
        .find_map(|c| c.downcast_ref::<experiment::scenario::ScenarioError>())
        .expect("a scenario error");
    assert_eq!(se.key(), Some("plant"), "{e:#}");
}

/// The in-memory sweep gives the rows of the plan in its order: the grid's value in each
/// row, and a Monte Carlo's draws as the plant's parameters by name.
#[test]
fn a_sweep_in_memory_runs_the_plan_in_order() {
    let (text, file) = text_of("pendulum").expect("embedded");
    let runs = plan(&args(&["controller.law.leakage=1,2"], None), &text, &file).expect("plan");
    let rows = run_all(&runs, &ProgressBar::hidden()).expect("runs");
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[1].run, 2);
    assert_eq!(
        rows[1].varied,
        [("controller.law.leakage".into(), "2".into())]
    );
    assert!(rows.iter().all(|r| r.status.is_completed()));
    let runs = plan(&args(&[], Some(2)), &text, &file).expect("plan");
    let rows = run_all(&runs, &ProgressBar::hidden()).expect("runs");
    let mass = |r: &RunResult| {
        r.drawn
            .iter()
            .find(|(k, _)| k == "plant.mass")
            .map(|(_, v)| *v)
    };
    let (a, b) = (
        mass(&rows[0]).expect("drawn"),
        mass(&rows[1]).expect("drawn"),
    );
    assert!(
        (a - b).abs() > 1e-12 && (a - 1.0).abs() <= 0.2 && (b - 1.0).abs() <= 0.2,
        "{a} {b}"
    );
}
