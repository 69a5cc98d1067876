use super::*;
use crate::progress::ProgressBar;

/// `text` with `key = value` set (dotted, as `--set`).
fn with(text: &str, sets: &[(&str, toml::Value)]) -> String {
    let mut t: toml::Table = text.parse().expect("toml");
    for (k, v) in sets {
        crate::scenario::set_path(&mut t, k, v.clone()).expect("settable");
    }
    toml::to_string(&t).expect("serialises")
}

fn short(text: &str, horizon: f64) -> PlantScenario {
    PlantScenario::load_str(
        &with(text, &[("run.horizon", toml::Value::Float(horizon))]),
        "test.toml",
    )
    .expect("valid")
}

/// Every shipped plant scenario reads, and on a short horizon completes inside its funnel with
/// a finite cost and the learning checks filled in.
#[test]
fn every_shipped_plant_scenario_runs_inside_its_funnel() {
    for (name, text) in BUILTIN_PLANT_SCENARIOS {
        assert!(has_plant_kind(text), "{name}");
        let s = short(text, 2.0);
        let r = simulate(&s, |_: f64| {}).expect("runs");
        let m = &r.run.metrics;
        assert!(m.status.is_completed(), "{name}: {}", m.status);
        assert!(m.first_violation_time_s.is_none(), "{name}");
        assert!(
            m.max_funnel_ratio.iter().all(|v| *v < 1.0),
            "{name}: {:?}",
            m.max_funnel_ratio
        );
        assert!(m.cost_integral.is_some_and(f64::is_finite), "{name}");
        for key in [
            "final_policy_check",
            "initial_policy_check",
            "basis_preflight",
            "config",
        ] {
            assert!(!r.metrics[key].is_null(), "{name}: {key}");
        }
        assert_eq!(r.metrics["cost_comparable"], true);
    }
}

/// The pp suite's file, as a plant scenario (`kind = "manipulator2"`).
fn pp_as_kind() -> (String, String) {
    let legacy = crate::scenario::builtin("pp").expect("embedded");
    let mut t: toml::Table = legacy.parse().expect("toml");
    t.remove("compare_with");
    t.get_mut("plant")
        .and_then(toml::Value::as_table_mut)
        .expect("a plant table")
        .insert("kind".into(), "manipulator2".into());
    (legacy.to_string(), toml::to_string(&t).expect("serialises"))
}

/// The arm through the generic path (its plant behind a pointer, the paper's reference and
/// basis rebuilt at N = 4, the same LQR projection rule) follows the arm's own path: the same
/// trajectory, weights and costs.
#[test]
fn the_arm_through_the_generic_path_matches_its_own_path() {
    let (legacy, generic) = pp_as_kind();
    let h = toml::Value::Float(0.3);
    let legacy = with(&legacy, &[("run.horizon", h.clone())]);
    let old = crate::scenario::load_str(&legacy, "pp.toml").expect("valid");
    let (old_run, _) = old.simulate(&mut |_| {}).expect("runs");
    let new = short(&generic, 0.3);
    assert_eq!(new.plant.kind(), "manipulator2");
    let new_run = simulate(&new, |_: f64| {}).expect("runs").run;
    let (a, b) = (
        old_run.trace.last().expect("rows"),
        new_run.trace.last().expect("rows"),
    );
    assert_eq!(old_run.trace.len(), new_run.trace.len());
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-10 * (1.0 + x.abs());
    for (x, y) in a.x.iter().zip(&b.x).chain(a.w.iter().zip(&b.w)) {
        assert!(close(*x, *y), "{x} vs {y}");
    }
    let (ca, cb) = (
        old_run.metrics.cost_integral.expect("cost"),
        new_run.metrics.cost_integral.expect("cost"),
    );
    assert!(close(ca, cb), "{ca} vs {cb}");
    let (ra, rb) = (
        old_run.metrics.comparison_cost_integral.expect("cost"),
        new_run.metrics.comparison_cost_integral.expect("cost"),
    );
    assert!(
        close(ra, rb),
        "{ra} vs {rb}: pp is judged by its own cost either way"
    );
}

/// The seven names of the arm's `[monte_carlo]` are its parameter names: the generic draw of
/// a seed is the arm's own sweep's draw, value for value.
#[test]
fn the_arms_seven_spreads_draw_as_the_arms_own_sweep() {
    let (legacy, generic) = pp_as_kind();
    let old = crate::sweep::plan(
        legacy.as_str(),
        "pp.toml",
        &[],
        Some(2),
        7,
        &ProgressBar::hidden(),
    )
    .expect("plans");
    let new = plan(&generic, "pp.toml", &[], Some(2), 7).expect("plans");
    for (o, n) in old.iter().zip(&new) {
        assert_eq!(o.seed, n.seed);
        let values = |d: &[(String, f64)]| d.iter().map(|(_, v)| *v).collect::<Vec<_>>();
        assert_eq!(values(&o.drawn), values(&n.drawn));
        assert_eq!(n.drawn[0].0, "plant.p1");
        // The model is pinned to the nominal arm.
        assert_eq!(
            n.scenario.model.parameters(),
            Manipulator2(dynamics::ManipulatorParams::default()).parameters()
        );
    }
}

/// A linear plant's spreads by name move only the named entries, within their spread, and
/// leave the model nominal.
#[test]
fn linear_spreads_by_name_move_the_true_plant_only() {
    let text = crate::scenario::builtin("linear").expect("shipped");
    let runs = plan(text, "linear.toml", &[], Some(20), 3).expect("plans");
    let nominal = PlantScenario::load_str(text, "linear.toml").expect("valid");
    let names = nominal.plant.parameter_names();
    let p0 = nominal.plant.parameters();
    let spread = |n: &str| match n {
        "A.2.1" | "A.2.2" => 0.2,
        "B.2.1" => 0.1,
        _ => 0.0,
    };
    let mut moved = vec![false; names.len()];
    for r in &runs {
        assert_eq!(r.scenario.model.parameters(), p0);
        for (k, (v, v0)) in r.scenario.plant.parameters().iter().zip(&p0).enumerate() {
            let s = spread(&names[k]);
            assert!(
                (v - v0).abs() <= s * v0.abs() + 1e-15,
                "{}: {v} from {v0}",
                names[k]
            );
            moved[k] |= (v - v0).abs() > 0.0;
        }
    }
    for (k, n) in names.iter().enumerate() {
        assert_eq!(moved[k], spread(n) > 0.0 && p0[k] != 0.0, "{n}");
    }
}

/// Refusals name the key: an unknown parameter in `[monte_carlo]`, a guard on a plant that is
/// not `[q; q̇]`, identification, a reference of the wrong size.
#[test]
fn plant_scenarios_refuse_what_does_not_fit_with_the_key() {
    let text = crate::scenario::builtin("linear").expect("shipped");
    let refuse = |sets: &[(&str, toml::Value)], key: &str, says: &str| {
        let e = PlantScenario::load_str(&with(text, sets), "t.toml").expect_err("refused");
        assert_eq!(e.key(), Some(key), "{e}");
        assert!(e.to_string().contains(says), "{e}");
    };
    refuse(
        &[("monte_carlo.mass", toml::Value::Float(0.1))],
        "monte_carlo.mass",
        "its parameters: A.1.1",
    );
    refuse(
        &[("monte_carlo.A.2.1", toml::Value::Float(1.5))],
        "monte_carlo.A.2.1",
        "in [0, 1)",
    );
    let b_on_q = toml::Value::try_from(vec![vec![1.0], vec![1.0]]).expect("value");
    refuse(
        &[("plant.B", b_on_q), ("guard.gain", toml::Value::Float(1.0))],
        "guard",
        "[q; q̇]",
    );
    refuse(
        &[("identification.gamma", toml::Value::Float(1.0))],
        "identification",
        "regressor",
    );
    refuse(
        &[(
            "run.x0",
            toml::Value::try_from(vec![0.0; 3]).expect("value"),
        )],
        "run.x0",
        "expected 2 entries",
    );
    refuse(
        &[("plant.kind", toml::Value::String("rocket".into()))],
        "plant.kind",
        "unknown plant kind `rocket`",
    );
}

/// A pendulum of a user's own, `m l² θ̈ = u − b θ̇ − m g l sin θ`, for the registration test.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct UserPendulum {
    mass: f64,
    length: f64,
}

impl dynamics::ControlAffine<2, 1> for UserPendulum {
    fn f(&self, x: &nalgebra::SVector<f64, 2>) -> nalgebra::SVector<f64, 2> {
        let (m, l) = (self.mass, self.length);
        nalgebra::SVector::<f64, 2>::new(x[1], -9.81 / l * x[0].sin() - 0.1 * x[1] / (m * l * l))
    }
    fn g(&self, _x: &nalgebra::SVector<f64, 2>) -> nalgebra::SMatrix<f64, 2, 1> {
        nalgebra::SMatrix::<f64, 2, 1>::new(0.0, 1.0 / (self.mass * self.length * self.length))
    }
}

impl control::Linearise<2, 1> for UserPendulum {}

impl PlantSpec for UserPendulum {
    fn kind(&self) -> &'static str {
        "user_pendulum"
    }
    fn parameter_names(&self) -> Vec<String> {
        vec!["mass".into(), "length".into()]
    }
    fn parameters(&self) -> Vec<f64> {
        vec![self.mass, self.length]
    }
    fn with_parameters(&self, v: &[f64]) -> Result<Box<dyn PlantSpec>, String> {
        Ok(Box::new(UserPendulum {
            mass: v[0],
            length: v[1],
        }))
    }
    fn build(&self) -> Result<BuiltPlant, String> {
        built::<_, 2, 1>(*self)
    }
    fn to_table(&self) -> toml::Table {
        let mut t = toml::Table::try_from(self).expect("a table");
        t.insert("kind".into(), "user_pendulum".into());
        t
    }
    fn clone_box(&self) -> Box<dyn PlantSpec> {
        Box::new(*self)
    }
}

/// A user's kind registered in one line runs from a file (and is swept by its own names), and
/// the same plant given in code through [`run_plant`] gives the same run.
#[test]
fn a_registered_user_plant_runs_from_a_file_and_from_code() {
    register::<UserPendulum>("user_pendulum").expect("registers");
    assert!(register::<UserPendulum>("linear").is_err());
    let text = with(
        crate::scenario::builtin("linear").expect("shipped"),
        &[("run.horizon", toml::Value::Float(1.0))],
    );
    let mut t: toml::Table = text.parse().expect("toml");
    t.insert(
        "plant".into(),
        toml::Value::Table(
            "kind = \"user_pendulum\"\nmass = 1.0\nlength = 0.5"
                .parse()
                .expect("toml"),
        ),
    );
    t.insert(
        "monte_carlo".into(),
        toml::Value::Table("mass = 0.1".parse().expect("toml")),
    );
    let text = toml::to_string(&t).expect("serialises");
    let s = PlantScenario::load_str(&text, "user.toml").expect("valid");
    let from_file = simulate(&s, |_: f64| {}).expect("runs");
    assert!(from_file.run.metrics.status.is_completed());
    let from_code = run_plant::<_, 2, 1>(
        UserPendulum {
            mass: 1.0,
            length: 0.5,
        },
        None,
        &s.file,
        |_: f64| {},
    )
    .expect("runs");
    assert_eq!(
        from_file.run.metrics.cost_integral,
        from_code.run.metrics.cost_integral
    );
    let runs = plan(&text, "user.toml", &[], Some(3), 1).expect("plans");
    assert!(runs
        .iter()
        .all(|r| r.drawn[0].0 == "plant.mass" && (r.drawn[0].1 - 1.0).abs() <= 0.1));
}

/// A plant given by two functions on slices (a binding's route) runs as the same plant given
/// as a kind; a size beyond the build's is refused naming the sizes.
#[test]
fn a_plant_from_slice_functions_runs_as_the_same_kind() {
    let text = with(
        crate::scenario::builtin("linear").expect("shipped"),
        &[("run.horizon", toml::Value::Float(0.5))],
    );
    let s = PlantScenario::load_str(&text, "linear.toml").expect("valid");
    let by_kind = simulate(&s, |_: f64| {}).expect("runs");
    let f: SliceFn = std::sync::Arc::new(|x: &[f64]| vec![x[1], -2.0 * x[0] - 0.5 * x[1]]);
    let g: SliceFn = std::sync::Arc::new(|_: &[f64]| vec![0.0, 1.0]);
    let plant = fn_plant(2, 1, f.clone(), g.clone()).expect("2x1");
    let by_fns = run_built(plant, None, &s.file, |_: f64| {}).expect("runs");
    let (a, b) = (
        by_kind.run.metrics.cost_integral.expect("cost"),
        by_fns.run.metrics.cost_integral.expect("cost"),
    );
    // The LQR start of the functions' plant is linearised by central differences (exact for
    // a linear plant up to round-off), the kind's analytically.
    assert!((a - b).abs() <= 1e-7 * a.abs(), "{a} vs {b}");
    let e = fn_plant(5, 2, f, g).expect_err("5x2");
    assert!(e.contains("5 states and 2 inputs"), "{e}");
}
