mod callbacks;
mod identify;
mod kinds;
mod optimum;
mod run;
mod spec;

use experiment::plant::*;

use experiment::progress::ProgressBar;

/// `text` with `key = value` set (dotted, as `--set`).
fn with(text: &str, sets: &[(&str, toml::Value)]) -> String {
    let mut t: toml::Table = text.parse().expect("toml");
    for (k, v) in sets {
        experiment::scenario::set_path(&mut t, k, v.clone()).expect("settable");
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
        let rec = &r.record;
        assert!(rec.final_policy_check.is_some(), "{name}");
        assert!(rec.initial_policy_check.is_some(), "{name}");
        assert!(rec.basis_preflight.is_some(), "{name}");
        assert!(rec.config.is_some(), "{name}");
        assert!(rec.cost_comparable);
    }
}

/// The pp suite's file, as a plant scenario (`kind = "manipulator2"`).
fn pp_as_kind() -> (String, String) {
    let legacy = experiment::scenario::builtin("pp").expect("embedded");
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
    let old = experiment::scenario::load_str(&legacy, "pp.toml").expect("valid");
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
    let old = experiment::sweep::plan(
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
    let text = experiment::scenario::builtin("linear").expect("shipped");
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
/// not `[q; q̇]`, an identification setting out of its range, a reference of the wrong size.
#[test]
fn plant_scenarios_refuse_what_does_not_fit_with_the_key() {
    let text = experiment::scenario::builtin("linear").expect("shipped");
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
        &[("identification.rate", toml::Value::Float(-1.0))],
        "identification",
        "rate",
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
        experiment::scenario::builtin("linear").expect("shipped"),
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
        experiment::scenario::builtin("linear").expect("shipped"),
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

/// `text` (a shipped plant scenario) with `[identification]` (defaults) over `horizon` and
/// its model moved by `model_sets` from the plant.
fn identified(name: &str, horizon: f64, model_sets: &[(&str, toml::Value)]) -> PlantScenario {
    let text = experiment::scenario::builtin(name).expect("shipped");
    let mut t: toml::Table = with(text, &[("run.horizon", toml::Value::Float(horizon))])
        .parse()
        .expect("toml");
    t.insert(
        "identification".into(),
        toml::Value::Table(toml::Table::new()),
    );
    let mut model = t
        .get("plant")
        .and_then(toml::Value::as_table)
        .expect("a plant table")
        .clone();
    model.remove("input_limit");
    let mut m = toml::Value::Table(model);
    for (k, v) in model_sets {
        let toml::Value::Table(inner) = &mut m else {
            unreachable!()
        };
        experiment::scenario::set_path(inner, k, v.clone()).expect("settable");
    }
    t.insert("model".into(), m);
    PlantScenario::load_str(&toml::to_string(&t).expect("serialises"), name).expect("valid")
}

/// The final estimate against hand-computed parameters, `max_i |θ̂_i − θ_i| / max(|θ_i|, 1e-2)`
/// (absolute below 1e-2: the parameters that are zero).
fn estimate_error(r: &PlantRun, want: &[f64]) -> f64 {
    let id = r.identification.as_ref().expect("identified");
    assert_eq!(
        id.summary.theta_final.len(),
        want.len(),
        "{:?}",
        id.summary.names
    );
    id.summary
        .theta_final
        .iter()
        .zip(want)
        .map(|(a, b)| (a - b).abs() / b.abs().max(1e-2))
        .fold(0.0, f64::max)
}

/// A kind, its model's departures from the plant, the plant's regression parameters.
type Case<'a> = (&'a str, Vec<(&'a str, toml::Value)>, Vec<f64>);

/// A `[plant]` table, its size, a funnel `(rho_0, rho_inf, l)` and a parameter to spread.
type Hidden<'a> = (String, usize, usize, (f64, f64, f64), &'a str);

/// `[identification]` on every kind: started from a model 20 % off, the estimate of an exact
/// plant (the model's kind is the plant's) ends at the plant's regression parameters,
/// computed here by hand from the scenario's physical ones (pendulum `(m l², b, m g l)`,
/// mass-spring-damper `(m, k, c)`, the body's inertia tensor, the 3-link arm's lumped
/// `a_k = I_k + m_k c_k² + l_k² Σ_{i>k} m_i`, `b_k = m_k c_k + l_k Σ_{i>k} m_i` and frictions),
/// and the run keeps its funnel.
#[test]
fn identification_recovers_the_parameters_of_every_kind() {
    let f = toml::Value::Float;
    let (a1, a2, a3) = (
        1.0 / 48.0 + 0.0625 + 0.25 * 2.0,
        1.0 / 48.0 + 0.0625 + 0.25,
        1.0 / 48.0 + 0.0625,
    );
    let cases: [Case<'_>; 4] = [
        ("pendulum", vec![("mass", f(1.2))], vec![1.0, 0.1, 9.81]),
        (
            "linear",
            vec![(
                "A",
                toml::Value::try_from(vec![vec![0.0, 1.0], vec![-2.4, -0.5]]).expect("value"),
            )],
            vec![1.0, 2.0, 0.5],
        ),
        (
            "attitude",
            vec![(
                "inertia",
                toml::Value::try_from(vec![0.144, 0.10, 0.08]).expect("value"),
            )],
            vec![0.12, 0.10, 0.08, 0.0, 0.0, 0.0],
        ),
        (
            "arm3",
            vec![("links.1.mass", f(1.2))],
            vec![a1, 1.25, 0.1, 0.0, a2, 0.75, 0.1, 0.0, a3, 0.25, 0.1, 0.0],
        ),
    ];
    for (name, model, want) in cases {
        let s = identified(name, 6.0, &model);
        let r = simulate(&s, |_: f64| {}).expect("runs");
        let id = r.identification.as_ref().expect("identified");
        let err = estimate_error(&r, &want);
        assert!(
            err < 1e-2,
            "{name}: θ̂ = {:?}, want {want:?} ({err:e}); initial {:?}",
            id.summary.theta_final,
            id.summary.theta_initial
        );
        assert!(id.summary.model_updates > 0, "{name}");
        assert!(
            r.run.metrics.status.is_completed(),
            "{name}: {}",
            r.run.metrics.status
        );
        assert!(
            r.record
                .identification
                .as_ref()
                .is_some_and(|i| !i.theta_final.is_empty()),
            "{name}"
        );
    }
}

/// With `[plant] input_limit` the plant receives the clipped input (the trace shows it, the
/// metrics count the time it saturated), and the identifier integrates that input: an exact
/// model stays exact although the commanded input is clipped for a good part of the run.
#[test]
fn an_input_limit_clips_the_plant_and_the_identifier_sees_the_clipped_input() {
    let f = toml::Value::Float;
    let limit = toml::Value::try_from(vec![0.6]).expect("value");
    let text = with(
        experiment::scenario::builtin("linear").expect("shipped"),
        &[("plant.input_limit", limit), ("run.horizon", f(6.0))],
    );
    let mut t: toml::Table = text.parse().expect("toml");
    t.insert(
        "identification".into(),
        toml::Value::Table(toml::Table::new()),
    );
    let s =
        PlantScenario::load_str(&toml::to_string(&t).expect("toml"), "linear.toml").expect("valid");
    let r = simulate(&s, |_: f64| {}).expect("runs");
    let saturated = r.run.metrics.saturated_time_s.expect("an input limit");
    assert!(saturated > 0.2, "saturated {saturated} s");
    assert!(r.run.trace.iter().all(|row| row.u[0].abs() <= 0.6));
    let err = estimate_error(&r, &[1.0, 2.0, 0.5]);
    assert!(
        err < 1e-6,
        "an exact model drifted by {err:e} under saturation"
    );
    assert_eq!(
        r.record.config.as_ref().map(|c| &c["input_limit"]),
        Some(&serde_json::json!([0.6]))
    );
    // The limit is the plant's: refused in [model], refused of the wrong length.
    let refuse = |sets: &[(&str, toml::Value)], key: &str| {
        let e = PlantScenario::load_str(&with(&text, sets), "t.toml").expect_err("refused");
        assert_eq!(e.key(), Some(key), "{e}");
    };
    refuse(
        &[(
            "plant.input_limit",
            toml::Value::try_from(vec![1.0, 1.0]).expect("value"),
        )],
        "plant.input_limit",
    );
    refuse(
        &[(
            "plant.input_limit",
            toml::Value::try_from(vec![-1.0]).expect("value"),
        )],
        "plant.input_limit",
    );
    let mut m: toml::Table = text.parse().expect("toml");
    let mut model = m
        .get("plant")
        .and_then(toml::Value::as_table)
        .expect("plant")
        .clone();
    model.insert(
        "input_limit".into(),
        toml::Value::try_from(vec![1.0]).expect("value"),
    );
    m.insert("model".into(), toml::Value::Table(model));
    let e = PlantScenario::load_str(&toml::to_string(&m).expect("toml"), "t.toml")
        .expect_err("refused");
    assert_eq!(e.key(), Some("model.input_limit"), "{e}");
    // A Monte Carlo draw keeps the plant's limit.
    let mut mc: toml::Table = text.parse().expect("toml");
    mc.remove("identification");
    let runs = plan(
        &toml::to_string(&mc).expect("toml"),
        "linear.toml",
        &[],
        Some(2),
        1,
    )
    .expect("plans");
    assert!(runs.iter().all(|r| r.scenario.file.plant.get("input_limit")
        == Some(&toml::Value::try_from(vec![0.6]).expect("value"))));
}

/// Without `[controller.buffer]` the buffer takes its defaults (as in the arm's files), and
/// the other checks still name their keys.
#[test]
fn a_plant_scenario_without_a_buffer_table_takes_the_defaults() {
    let text = experiment::scenario::builtin("pendulum").expect("shipped");
    let mut t: toml::Table = text.parse().expect("toml");
    t.get_mut("controller")
        .and_then(toml::Value::as_table_mut)
        .expect("controller")
        .remove("buffer");
    let without = toml::to_string(&t).expect("toml");
    assert!(!without.contains("[controller.buffer]"));
    let s = PlantScenario::load_str(&without, "p.toml").expect("valid");
    assert_eq!(s.file.controller.buffer, critic::BufferSettings::default());
    let bad = with(
        &without,
        &[(
            "run.x0",
            toml::Value::try_from(vec![0.3, 0.0, 1.0]).expect("value"),
        )],
    );
    let e = PlantScenario::load_str(&bad, "p.toml").expect_err("3 entries");
    assert_eq!(e.key(), Some("run.x0"), "{e}");
}

/// Identification refusals name the key: a fixed policy, and a linear model whose input acts
/// on `q` (not of the actuated-rows form).
#[test]
fn identification_is_refused_where_it_cannot_apply() {
    let text = experiment::scenario::builtin("linear").expect("shipped");
    let mut t: toml::Table = text.parse().expect("toml");
    t.insert(
        "identification".into(),
        toml::Value::Table(toml::Table::new()),
    );
    let base = toml::to_string(&t).expect("toml");
    let fixed = with(
        &base,
        &[("policy.kind", toml::Value::String("fixed".into()))],
    );
    let e = PlantScenario::load_str(&fixed, "t.toml").expect_err("fixed");
    assert_eq!(e.key(), Some("identification"), "{e}");
    let b_on_q = toml::Value::try_from(vec![vec![1.0], vec![1.0]]).expect("value");
    let e = PlantScenario::load_str(&with(&base, &[("plant.B", b_on_q)]), "t.toml")
        .expect_err("not of the form");
    assert_eq!(e.key(), Some("identification"), "{e}");
    assert!(e.to_string().contains("B = [0; B₂]"), "{e}");
}

/// A scenario for `plant` (a `[plant]` table's text) of `n` states and `m` inputs, in SPEC
/// §16's forms, with a funnel `rho_0 → rho_inf` (times `alpha`) and `[monte_carlo]` spreading
/// `spread` by name: what a scenario written elsewhere looks like.
fn written_elsewhere(
    plant: &str,
    n: usize,
    m: usize,
    funnel: (f64, f64, f64),
    spread: &str,
) -> String {
    let list = |v: f64, k: usize| vec![format!("{v:?}"); k].join(", ");
    let reference = if n.is_multiple_of(2) {
        let q = n / 2;
        let omega: Vec<String> = (0..q)
            .map(|j| format!("{:?}", 0.5 + 0.1 * j as f64))
            .collect();
        format!(
            "kind = \"sines\"\namplitude = [{}]\nomega = [{}]",
            list(0.2, q),
            omega.join(", ")
        )
    } else {
        "kind = \"constant\"".to_string()
    };
    let rho = vec![
        format!(
            "{{ kind = \"exponential\", rho_0 = {:?}, rho_inf = {:?}, l = {:?} }}",
            funnel.0, funnel.1, funnel.2
        );
        n
    ]
    .join(", ");
    format!(
        "name = \"elsewhere\"\n[plant]\n{plant}\n[reference]\n{reference}\n[run]\nx0 = [{x0}]\nhorizon = 0.2\n\
         [controller]\nr = [{r}]\ninitial_weights = {{ lqr = {{ q = [{q}] }} }}\n[controller.law]\nk_c = 1.0\nk_e = 0.1\n\
         [controller.cost]\nkind = \"prescribed\"\nrho = [{rho}]\nalpha = [{alpha}]\nk = [{k}]\nh = [{h}]\nbeta = [{beta}]\nreference_ppf = \"none\"\n\
         [monte_carlo]\n\"{spread}\" = 0.1\n",
        x0 = list(0.05, n),
        r = list(1.0, m),
        q = list(1.0, n),
        alpha = list(1.0, n),
        k = list(1.0, n),
        h = list(0.01, n),
        beta = list(10.0, n),
    )
}

/// Scenarios of each kind as others would write them (SPEC §16's forms: other sizes within
/// the build's, other parameter values, other funnels, no `[controller.buffer]`) load, run,
/// plan a Monte Carlo by the parameter's name and run one draw; those outside the build (5
/// links, a 5 × 1 linear plant, a 2-link arm whose links cannot be physical) are refused by a
/// named key. Nothing panics.
#[test]
fn hidden_scenarios_of_every_kind_run_or_are_refused_by_name() {
    let link = |l: f64, m: f64| {
        format!("{{ length = {l:?}, mass = {m:?}, com = {:?}, inertia = {:?}, viscous = 0.05, coulomb = 0.01 }}", l / 2.0, m * l * l / 12.0)
    };
    let arm = |g: f64, k: usize| {
        let links: Vec<String> = (0..k)
            .map(|i| link(0.4 + 0.1 * i as f64, 1.0 - 0.1 * i as f64))
            .collect();
        format!(
            "kind = \"planar_arm\"\ng = {g:?}\nlinks = [{}]",
            links.join(", ")
        )
    };
    let runs: Vec<Hidden<'_>> = vec![
        ("kind = \"pendulum\"\nmass = 0.3\nlength = 0.25\ndamping = 0.02\ng = 9.81".into(), 2, 1, (0.5, 0.02, 1.0), "length"),
        ("kind = \"pendulum\"\nmass = 5.0\nlength = 2.0\ndamping = 1.0\ng = 1.62".into(), 2, 1, (2.0, 0.2, 0.2), "plant.damping"),
        (arm(9.81, 1), 2, 1, (1.0, 0.1, 0.5), "links.1.mass"),
        (arm(0.0, 2), 4, 2, (1.0, 0.05, 0.3), "links.2.length"),
        (arm(9.81, 4), 8, 4, (1.0, 0.1, 0.5), "links.4.inertia"),
        ("kind = \"attitude\"\ninertia = [2.0, 3.0, 4.0]\nproducts = [0.1, 0.0, -0.05]".into(), 6, 3, (1.0, 0.05, 0.5), "inertia.3"),
        ("kind = \"linear\"\nA = [[-1.0]]\nB = [[2.0]]".into(), 1, 1, (1.0, 0.1, 0.5), "A.1.1"),
        ("kind = \"linear\"\nA = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]]\nB = [[0.0], [0.0], [1.0]]".into(), 3, 1, (1.0, 0.1, 0.5), "A.3.2"),
        ("kind = \"linear\"\nA = [[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [-2.0, 1.0, -0.1, 0.0], [1.0, -2.0, 0.0, -0.1]]\nB = [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]".into(), 4, 2, (1.0, 0.1, 0.5), "B.4.2"),
    ];
    for (plant, n, m, funnel, spread) in &runs {
        let text = written_elsewhere(plant, *n, *m, *funnel, spread);
        let s = PlantScenario::load_str(&text, "elsewhere.toml")
            .unwrap_or_else(|e| panic!("{plant}: {e}"));
        assert_eq!(s.plant.build().expect("builds").size(), (*n, *m), "{plant}");
        let r = simulate(&s, |_: f64| {}).unwrap_or_else(|e| panic!("{plant}: {e:#}"));
        assert!(r.run.metrics.t_end_s > 0.0, "{plant}");
        let planned = plan(&text, "elsewhere.toml", &[], Some(2), 5)
            .unwrap_or_else(|e| panic!("{plant}: {e:#}"));
        let bare = spread.strip_prefix("plant.").unwrap_or(spread);
        let k = s
            .plant
            .parameter_names()
            .iter()
            .position(|p| p == bare)
            .expect("named");
        let nominal = s.plant.parameters()[k];
        for p in &planned {
            let v = p.scenario.plant.parameters()[k];
            assert!(
                (v - nominal).abs() <= 0.1 * nominal.abs() + 1e-15,
                "{plant}: {v}"
            );
            assert_eq!(
                p.scenario.model.parameters(),
                s.plant.parameters(),
                "{plant}"
            );
        }
        simulate(&planned[0].scenario, |_: f64| {}).unwrap_or_else(|e| panic!("{plant}: {e:#}"));
    }
    let refused: Vec<(String, usize, usize, &str)> = vec![
        (arm(9.81, 5), 10, 5, "plant"),
        ("kind = \"linear\"\nA = [[0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0]]\nB = [[0.0], [0.0], [0.0], [0.0], [1.0]]".into(), 5, 1, "plant"),
        ("kind = \"planar_arm\"\ng = 9.81\nlinks = [{ length = 0.5, mass = -1.0, com = 0.25, inertia = 0.02 }, { length = 0.5, mass = 1.0, com = 0.25, inertia = 0.02 }]".into(), 4, 2, "plant"),
        ("kind = \"pendulum\"\nmass = -1.0\nlength = 1.0\ndamping = 0.1\ng = 9.81".into(), 2, 1, "plant"),
        ("kind = \"attitude\"\ninertia = [1.0, 1.0, 3.0]".into(), 6, 3, "plant"),
        ("kind = \"pendulum\"\nmass = 1.0\nlength = 1.0\ndamping = 0.1\ng = 9.81".into(), 4, 2, "reference"),
    ];
    for (plant, n, m, key) in &refused {
        let text = written_elsewhere(plant, *n, *m, (1.0, 0.1, 0.5), "mass");
        let e = PlantScenario::load_str(&text, "elsewhere.toml").expect_err(plant);
        assert!(
            e.key()
                .is_some_and(|k| k == *key || k.starts_with(&format!("{key}."))),
            "{plant}: {e} (key {:?})",
            e.key()
        );
    }
}

/// `sweep --emit` of a plant scenario writes one runnable file per run (with its header) and a
/// `runs.csv` with the varied and drawn columns; the files run as `xtask run FILE --out
/// DIR/results` does, and `gather` reads the results back into a sweep's files; a tampered
/// drawn value is refused naming the row and the field.
#[test]
fn a_plant_sweep_emits_runs_and_gathers_them() {
    let root = std::env::temp_dir().join(format!("plant-emit-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let emit = root.join("emit");
    let args = experiment::sweep::Args {
        scenario: "pendulum".into(),
        vary: vec!["controller.law.leakage=0.5,1.0".into()],
        monte_carlo: Some(2),
        seed: 3,
        horizon: Some(0.1),
        set: Vec::new(),
        out: None,
        emit: Some(emit.clone()),
    };
    let text = experiment::scenario::builtin("pendulum").expect("shipped");
    let (s, _) = sweep(&args, text, "pendulum", &ProgressBar::hidden()).expect("emits");
    assert_eq!(s.runs, 4);
    let csv = std::fs::read_to_string(emit.join("runs.csv")).expect("written");
    let header = csv.lines().next().expect("a header");
    assert_eq!(
        header,
        "run,seed,file,controller.law.leakage,plant.mass,plant.length,plant.damping,plant.g,x0_1,x0_2"
    );
    let results = emit.join("results");
    for i in 1..=4 {
        let file = emit.join(format!("pendulum-000{i}.toml"));
        let text = std::fs::read_to_string(&file).expect("emitted");
        assert!(text.starts_with(&format!("# Run {i} of `")), "{text}");
        let s = PlantScenario::load_str(&text, "emitted").expect("a valid scenario");
        if i < 4 {
            run_plant_scenario(&s, &results, &ProgressBar::hidden()).expect("runs");
        }
    }
    let out = root.join("gathered");
    let g = experiment::gather::gather(&experiment::gather::Args {
        dir: emit.clone(),
        results: None,
        out: Some(out.clone()),
    })
    .expect("gathers");
    assert_eq!(g.results.len(), 3);
    assert_eq!(g.missing, vec![(4, "pendulum-0004".to_string())]);
    assert_eq!(
        g.results[1].varied,
        vec![("controller.law.leakage".to_string(), "0.5".to_string())]
    );
    assert_eq!(g.results[1].drawn[0].0, "plant.mass");
    assert!(out.join("sweep.csv").is_file() && out.join("SUMMARY.md").is_file());
    // A drawn value edited in runs.csv.
    let lines: Vec<&str> = csv.lines().collect();
    let mut fields: Vec<String> = lines[2].split(',').map(str::to_string).collect();
    fields[4] = "0.5".into();
    let mut tampered: Vec<String> = lines.iter().map(|l| (*l).to_string()).collect();
    tampered[2] = fields.join(",");
    std::fs::write(emit.join("runs.csv"), tampered.join("\n") + "\n").expect("write");
    let e = experiment::gather::gather(&experiment::gather::Args {
        dir: emit.clone(),
        results: None,
        out: Some(root.join("again")),
    })
    .expect_err("tampered");
    let m = format!("{e:#}");
    assert!(
        m.contains("runs.csv:3 (run 2") && m.contains("field `plant.mass`"),
        "{m}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// The `plants` suite runs every shipped plant scenario into `DIR/plants/<name>/` and gives
/// one REPORT.md row per scenario, with the learning checks' costs.
#[test]
fn the_plants_suite_writes_every_shipped_scenario_and_a_row_each() {
    let root = std::env::temp_dir().join(format!("plants-suite-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let o = suite::run(&root, Some(0.3), &ProgressBar::hidden()).expect("runs");
    let md = o.extra_markdown.expect("a section");
    for (name, _) in BUILTIN_PLANT_SCENARIOS {
        assert!(
            root.join("plants")
                .join(name)
                .join("metrics.json")
                .is_file(),
            "{name}"
        );
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| `{name}` |")))
            .unwrap_or_else(|| panic!("no row for {name}: {md}"));
        assert!(row.contains("| completed | yes |"), "{row}");
        let experiment::runs::SuiteRecord::Plants(runs) = &o.record else {
            panic!("the plants suite has one record per scenario");
        };
        assert!(
            runs.iter()
                .any(|(n, r)| n == name && r.final_policy_check.is_some()),
            "{name}"
        );
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// The shipped arm3 learns with the policy-iteration rule certified against its start
/// (`certify_against = "start"`): over its 20 s it switches, the run costs less than its start
/// as a fixed policy, and its final policy as a fixed policy costs no more than the start (over
/// 6 s it would: the policies switched to late suit the tighter funnel, and are certified over
/// the file's 20 s).
#[test]
fn arm3_learning_pays_and_its_final_policy_is_no_worse_than_its_start() {
    let text = experiment::scenario::builtin("arm3").expect("shipped");
    let s = PlantScenario::load_str(text, "arm3.toml").expect("valid");
    let r = simulate(&s, |_: f64| {}).expect("runs");
    let m = &r.record;
    let iteration = m.policy_iteration.flatten().expect("policy iteration");
    assert!(iteration.accepted >= 1, "{iteration:?}");
    let j = m.metrics.comparison_cost_integral.expect("completed");
    let j0 = m
        .initial_policy_check
        .as_ref()
        .and_then(|c| c.comparison_cost_integral)
        .expect("start kept its funnel");
    let jf = m
        .final_policy_check
        .as_ref()
        .and_then(|c| c.comparison_cost_integral)
        .expect("final kept its funnel");
    assert!(j < j0 && jf <= j0, "J {j}, J0 {j0}, final {jf}");
}

/// `--set model.<name>` (and `--vary model.<name>`) on a plant scenario without `[model]`:
/// the model starts as a copy of `[plant]` (without the plant's actuator limits, which a model
/// cannot have), then the one parameter departs from it; the plant keeps its value.
#[test]
fn a_model_parameter_set_without_a_model_table_starts_from_the_plant() {
    let limit = toml::Value::try_from(vec![5.0]).expect("value");
    let text = with(
        experiment::scenario::builtin("pendulum").expect("shipped"),
        &[
            ("plant.input_limit", limit),
            ("run.horizon", toml::Value::Float(0.05)),
        ],
    );
    let s = experiment::plant_memory::load(&text, "pendulum.toml", &["model.mass=1.3".into()])
        .expect("settable")
        .expect("a plant scenario");
    let names = s.model.parameter_names();
    let at =
        |p: &dyn PlantSpec, n: &str| p.parameters()[names.iter().position(|x| x == n).expect(n)];
    assert_eq!(at(s.model.as_ref(), "mass").to_bits(), 1.3_f64.to_bits());
    assert_eq!(at(s.plant.as_ref(), "mass").to_bits(), 1.0_f64.to_bits());
    for n in ["length", "damping", "g"] {
        assert_eq!(
            at(s.model.as_ref(), n).to_bits(),
            at(s.plant.as_ref(), n).to_bits(),
            "{n}"
        );
    }
    assert_eq!(s.model.kind(), "pendulum");
    let model = s.file.model.as_ref().expect("a [model] table");
    assert!(!model.contains_key("input_limit"));
    assert!(s.file.plant.contains_key("input_limit"));
    // The same through the sweep's grid.
    let vary = experiment::sweep::parse_vary("model.mass=1.2,1.4").expect("valid");
    let runs = plan(&text, "pendulum.toml", &[vary], None, 1).expect("plans");
    let masses: Vec<f64> = runs
        .iter()
        .map(|r| at(r.scenario.model.as_ref(), "mass"))
        .collect();
    assert_eq!(masses, [1.2, 1.4]);
    assert!(runs
        .iter()
        .all(|r| at(r.scenario.plant.as_ref(), "mass").to_bits() == 1.0_f64.to_bits()));
}
