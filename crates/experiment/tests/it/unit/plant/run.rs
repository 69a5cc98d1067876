use experiment::plant::file::PlantScenario;
use experiment::plant::run::*;
use experiment::plant::spec::{BuiltPlant, DynPlant};

use dynamics::LinearInParameters;

/// The contrast of `an_input_limit_clips_the_plant_and_the_identifier_sees_the_clipped_input`:
/// the same saturating loop whose identifier is not told the limit integrates the
/// commanded input, which the plant never received, and its estimate of the exact model
/// drifts away.
#[test]
fn the_commanded_input_biases_the_estimate_under_saturation() {
    let text = experiment::scenario::builtin("linear").expect("shipped");
    let text = experiment::scenario::apply_sets(
        text,
        "linear.toml",
        &["plant.input_limit=[0.6]".into(), "run.horizon=6.0".into()],
    )
    .expect("sets");
    let s = PlantScenario::load_str(&text, "linear.toml").expect("valid");
    let BuiltPlant::S2x1(p) = s.plant.build().expect("builds") else {
        panic!("2x1");
    };
    let at = at_size::<2, 1, 4>(&s.file).expect("sized");
    let ctrl = controller(&s.file, &s.file.controller, &p, &at).expect("controller");
    let guarded = control::FunnelGuarded::<_, DynPlant<2, 1>>::new(
        ctrl,
        &control::GuardSettings {
            gain: 0.0,
            ..control::GuardSettings::default()
        },
    )
    .expect("guard");
    let truth = LinearInParameters::<2, 1, 3>::parameters(&p);
    let mut id = control::Identified::<_, DynPlant<2, 1>, 2, 1, 3>::new(
        guarded,
        &control::IdentificationSettings::default(),
        Some(truth),
        at.sim.trace_period,
        at.sim.horizon,
    )
    .expect("identified");
    let run = sim::simulate(&p, &mut id, &at.x0, &at.sim, |_: f64| {}).expect("runs");
    assert!(run.metrics.saturated_time_s.is_some_and(|t| t > 0.2));
    let err = id.summary().rel_error_final.expect("the truth is known");
    assert!(
        err > 1e-2,
        "the commanded input left the estimate within {err:e}"
    );
}
