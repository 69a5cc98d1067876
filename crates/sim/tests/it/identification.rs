//! Online identification in the closed loop (SPEC §11): the learned controller on a plant off
//! its model by up to 20 %, with the model identified online, reaches the true parameters and
//! keeps the funnel; measurement noise is seeded (repeatable) and seen only by the controller.

use crate::paper_settings;

use control::{
    ControllerSettings, FunnelGuarded, GuardSettings, IdentificationSettings, Identified,
    ManipulatorController,
};
use dynamics::{LinearInParameters, Manipulator, ManipulatorParams};
use nalgebra::SVector;
use sim::simulate;

fn truth() -> Manipulator {
    let f = [1.2, 0.8, 1.15, 0.85, 1.2, 0.8, 1.1];
    let n = Manipulator::paper().parameters();
    ManipulatorParams::from_vector(&SVector::<f64, 7>::from_fn(|i, _| n[i] * f[i]))
        .validate()
        .expect("physical")
}

fn run(noise: f64, seed: u64, horizon: f64) -> (sim::Run, control::IdentificationSummary) {
    let ctrl = ManipulatorController::paper(&ControllerSettings::pp()).expect("valid");
    let guarded = FunnelGuarded::new(ctrl, &GuardSettings::default()).expect("valid");
    let id = Identified::new(
        guarded,
        &IdentificationSettings::default(),
        Some(truth().parameters()),
        0.01,
        horizon,
    )
    .expect("valid");
    let mut cl = id;
    let s = paper_settings::manipulator(horizon)
        .with_measurement_noise(&[noise; 4], seed)
        .expect("valid");
    let run = simulate(
        &truth(),
        &mut cl,
        &SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0),
        &s,
        &mut |_| {},
    )
    .expect("runs");
    (run, cl.summary())
}

#[test]
fn identifies_the_true_plant_within_five_seconds_and_keeps_the_funnel() {
    let (run, id) = run(0.0, 1, 8.0);
    assert_eq!(run.metrics.status, sim::Status::Completed);
    assert_eq!(run.metrics.first_violation_time_s, None);
    let t1 = id.time_to_1pct_s.expect("reaches 1 %");
    assert!(t1 <= 5.0, "1 % at {t1} s");
    assert!(id.rel_error_final.expect("known truth") < 1e-4, "{id:?}");
    assert_eq!(id.stack.rank, 7);
    assert!(id.learning_since_s.is_some_and(|t| t > t1 - 1e-9), "{id:?}");
    assert!(id.model_updates > 0);
}

#[test]
fn measurement_noise_is_seeded_and_reaches_only_the_controller() {
    let (a, _) = run(1e-3, 7, 1.0);
    let (b, _) = run(1e-3, 7, 1.0);
    let (c, _) = run(1e-3, 8, 1.0);
    let (clean, _) = run(0.0, 7, 1.0);
    assert_eq!(a.trace, b.trace, "same seed, same run");
    assert_ne!(a.trace, c.trace, "another seed, another run");
    assert_ne!(a.trace, clean.trace);
    // The trace records the true state: the first row is x0 exactly, noise or not.
    assert_eq!(a.trace[0].x, clean.trace[0].x);
}

/// The paper's controller (Q = 8 I start, paper projection) on `truth()` with a fast
/// identifier (ramp windows every step, rate 200/s, the model replaced every step), with or
/// without the start's redesign; 1 s, inside the learning hold (it needs a settled second).
fn held_run(
    redesign_rate: f64,
) -> (
    sim::Run,
    control::IdentificationSummary,
    ManipulatorController,
) {
    let mut settings = ControllerSettings::pp();
    settings.initial_weights = control::InitialWeights::Lqr { q: vec![8.0; 4] };
    let ctrl = ManipulatorController::paper(&settings).expect("valid");
    let guarded = FunnelGuarded::new(ctrl, &GuardSettings::default()).expect("valid");
    let id = IdentificationSettings {
        ramp_windows: true,
        ramp_period: 0.001,
        rate: 200.0,
        model_update_period: 0.001,
        redesign_rate,
        ..IdentificationSettings::default()
    };
    let mut cl =
        Identified::new(guarded, &id, Some(truth().parameters()), 0.01, 1.0).expect("valid");
    let run = simulate(
        &truth(),
        &mut cl,
        &SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0),
        &paper_settings::manipulator(1.0),
        &mut |_| {},
    )
    .expect("runs");
    let summary = cl.summary();
    // The independent answer: the constructor's start on the true plant.
    let on_truth = control::Controller::with_lqr_projection(
        truth(),
        dynamics::PaperReference,
        critic::PolynomialBasis::<8>::paper(),
        &settings,
        control::LqrProjection::PaperRule,
    )
    .expect("valid");
    (run, summary, on_truth)
}

/// While the learning is held, the weights stand still at the nominal start without a
/// redesign, and with one follow the start designed on the estimate: after 1 s (estimate
/// within 1e-4) they are the start of a controller built on the true plant, whose distance
/// from the nominal start is 100 times larger than what is left.
#[test]
fn during_the_hold_the_weights_follow_the_start_designed_on_the_estimate() {
    let (still, id0, on_truth) = held_run(0.0);
    let nominal = ManipulatorController::paper(&{
        let mut s = ControllerSettings::pp();
        s.initial_weights = control::InitialWeights::Lqr { q: vec![8.0; 4] };
        s
    })
    .expect("valid")
    .initial_weights()
    .clone();
    assert_eq!(id0.learning_since_s, None, "held for the whole second");
    assert_eq!(id0.start_redesigns, 0);
    assert_eq!(
        still.metrics.final_weights,
        nominal.iter().copied().collect::<Vec<_>>()
    );

    let (moved, id, _) = held_run(200.0);
    assert_eq!(id.learning_since_s, None);
    assert!(id.start_redesigns > 10, "{}", id.start_redesigns);
    assert!(id.rel_error_final.expect("known truth") < 1e-4, "{id:?}");
    let w = nalgebra::DVector::from_vec(moved.metrics.final_weights.clone());
    let target = on_truth.initial_weights();
    let left = (&w - target).norm();
    let span = (&nominal - target).norm();
    assert!(span > 1e-2 * target.norm(), "the starts differ: {span}");
    assert!(left < 1e-2 * span, "left {left} of {span}");
    assert_eq!(moved.metrics.first_violation_time_s, None);
}
