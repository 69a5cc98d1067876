//! The stepping core ([`sim::Simulation`]) with the default observers is [`sim::simulate`],
//! and both give the same runs as the one-function reference (`sim::reference`), to the bit
//! (the same operations in the same order): runs that complete (frozen and re-evaluated
//! replay, a fixed policy with measurement noise, an input limit and a comparison cost), stop
//! on the step-size check, or cross the barrier; progress is reported at the same times.
//! Stepping the core by hand with an observer of one's own sees the same samples.

use crate::paper_settings;

use control::{ControlLaw, ControllerSettings, Fixed, ManipulatorController};
use critic::{RecorderKind, Replay};
use nalgebra::{DVector, SVector};
use sim::reference::simulate_reference;
use sim::{simulate, Outcome, Run, Sample, SimSettings, Simulation, StepObserver};

fn x0() -> SVector<f64, 4> {
    SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0)
}

/// `simulate` and the reference on fresh copies of the same loop: equal runs and progress.
fn same<C: ControlLaw<4, 2>>(name: &str, mk: impl Fn() -> C, s: &SimSettings<4>) -> Run {
    let plant = dynamics::Manipulator::paper();
    let (mut p_new, mut p_ref) = (Vec::new(), Vec::new());
    let new = simulate(&plant, &mut mk(), &x0(), s, |t| p_new.push(t)).expect("simulate");
    let old =
        simulate_reference(&plant, &mut mk(), &x0(), s, |t| p_ref.push(t)).expect("reference");
    assert_eq!(new, old, "{name}");
    assert_eq!(p_new, p_ref, "{name}: progress");
    new
}

fn pp(replay: Replay, recorder: RecorderKind) -> ControllerSettings {
    let mut s = ControllerSettings::pp();
    s.buffer.recorder = recorder;
    s.buffer.replay = replay;
    s
}

#[test]
fn the_core_with_the_default_observers_is_the_reference_run() {
    let paper = |c: &ControllerSettings| {
        let c = c.clone();
        move || ManipulatorController::paper(&c).expect("settings")
    };
    let s = paper_settings::manipulator(2.5);
    let frozen = pp(Replay::Frozen, RecorderKind::Schedule { period: 0.1 });
    let r = same("frozen", paper(&frozen), &s);
    assert!(
        r.outcome.is_completed() && r.trace.len() == 251,
        "{:?}",
        r.outcome
    );
    assert_eq!(r.metrics.steps, 2500);
    let r = same("reevaluated, SV-max", paper(&ControllerSettings::pp()), &s);
    assert!(r.outcome.is_completed(), "{:?}", r.outcome);
    let buffer = r.metrics.buffer.as_ref().expect("a learning loop's buffer");
    assert!(buffer.stored > 0, "{buffer:?}");
    let r = same("without trace", paper(&frozen), &s.clone().without_trace());
    assert!(r.trace.is_empty() && r.outcome.is_completed());
    let r = same("otcp-paper", paper(&ControllerSettings::paper_otcp()), &s);
    assert!(
        matches!(r.outcome, Outcome::StepTooLarge { .. }),
        "{:?}",
        r.outcome
    );
    let r = same("pp-paper", paper(&ControllerSettings::paper_pp()), &s);
    assert!(
        matches!(r.outcome, Outcome::BarrierCrossed { .. }),
        "{:?}",
        r.outcome
    );
    // A fixed policy with noise, actuator limits that bind and the comparison cost.
    let pp = ControllerSettings::pp();
    let control::CostSettings::Prescribed(p) = &pp.cost else {
        panic!("pp has a prescribed cost");
    };
    let cmp = sim::ComparisonCost {
        penalty: p.penalty::<4>().expect("penalty"),
        r: pp.r.clone(),
    };
    let s = SimSettings {
        comparison_cost: Some(cmp),
        ..paper_settings::manipulator(1.5)
            .with_measurement_noise(&[1e-3; 4], 7)
            .expect("noise")
            .with_input_limit(Some(vec![5.0, 2.0]))
    };
    let r = same("fixed, noise, limit", || Fixed(paper(&pp)()), &s);
    assert!(
        r.metrics.saturated_time_s.is_some_and(|v| v > 0.0),
        "{:?}",
        r.metrics
    );
    let s = SimSettings {
        input_limit: None,
        ..s
    };
    let r = same("fixed, noise, comparison cost", || Fixed(paper(&pp)()), &s);
    assert!(r.metrics.saturated_time_s.is_none() && r.outcome.is_completed());
}

/// Collects what the core shows an observer.
#[derive(Default)]
struct Collect {
    samples: Vec<(u64, f64, Vec<f64>, Vec<f64>)>,
    first_stages: usize,
}

impl<C> StepObserver<C, 4, 2> for Collect {
    fn sample(&mut self, _cl: &mut C, s: &Sample<'_, 4, 2>) {
        self.samples.push((
            s.step,
            s.t,
            s.x.iter().copied().collect(),
            s.applied.iter().copied().collect(),
        ));
    }
    fn first_stage(&mut self, _t: f64, wdot: &DVector<f64>) {
        assert!(wdot.iter().all(|v| v.is_finite()));
        self.first_stages += 1;
    }
}

#[test]
fn stepping_the_core_by_hand_sees_the_samples_of_the_run() {
    let settings = pp(Replay::Frozen, RecorderKind::Schedule { period: 0.1 });
    let s = SimSettings {
        trace_period: 1e-3,
        ..paper_settings::manipulator(0.2)
    };
    let plant = dynamics::Manipulator::paper();
    let run = simulate(
        &plant,
        &mut ManipulatorController::paper(&settings).expect("settings"),
        &x0(),
        &s,
        (),
    )
    .expect("simulate");
    let mut cl = ManipulatorController::paper(&settings).expect("settings");
    let mut sim = Simulation::new(&plant, &mut cl, &x0(), &s).expect("core");
    let mut obs = Collect::default();
    let mut steps = 0;
    let outcome = loop {
        if let Some(o) = sim.step(&mut obs).expect("step") {
            break o;
        }
        steps += 1;
        assert_eq!(sim.steps(), steps);
    };
    assert!(outcome.is_completed());
    // A finished core keeps answering with its outcome.
    assert_eq!(sim.step(&mut obs).expect("ended"), Some(outcome));
    assert_eq!(sim.steps(), 200);
    assert_eq!(obs.first_stages, 200);
    assert_eq!(obs.samples.len(), run.trace.len());
    for ((step, t, x, u), row) in obs.samples.iter().zip(&run.trace) {
        assert_eq!((*t, x, u), (row.t, &row.x, &row.u), "step {step}");
    }
    assert_eq!(
        sim.weights().as_slice(),
        run.metrics.final_weights.as_slice()
    );
    assert_eq!(sim.state().as_slice(), run.final_state.as_slice());
}

#[test]
fn the_core_rejects_what_simulate_rejects() {
    let plant = dynamics::Manipulator::paper();
    let settings = ControllerSettings::pp();
    let bad = SimSettings {
        dt: -1.0,
        ..paper_settings::manipulator(1.0)
    };
    let mut cl = ManipulatorController::paper(&settings).expect("settings");
    let err = Simulation::new(&plant, &mut cl, &x0(), &bad)
        .err()
        .expect("bad dt");
    assert!(err.to_string().contains("dt"), "{err}");
    let limit = paper_settings::manipulator(1.0).with_input_limit(Some(vec![1.0]));
    let err = Simulation::new(&plant, &mut cl, &x0(), &limit)
        .err()
        .expect("one limit");
    assert!(matches!(err, sim::Error::DimensionMismatch { .. }), "{err}");
}

/// The controller's model rate, which the core uses as the true plant's when the keys agree:
/// after the rates at `x` it is the plant's `xdot` at `x` to the bit with the plant's key, at
/// any other state there is none, and a plant with other parameters has another key (so a
/// mismatched model is never used for it). The runs above check that the shared rates leave
/// whole runs equal to the reference's, which always calls the plant.
#[test]
fn the_model_rate_is_the_plants_xdot_at_the_last_state() {
    let plant = dynamics::Manipulator::paper();
    let mut cl = ManipulatorController::paper(&ControllerSettings::pp()).expect("settings");
    // Near the reference (inside the funnel, so the cost is defined).
    let t = 0.3;
    let x = cl.reference(t) + SVector::<f64, 4>::new(1e-3, -2e-3, 3e-3, -1e-3);
    let w = cl.initial_parameters();
    let mut wdot = DVector::zeros(w.len());
    let r = cl.rates(t, &x, &w, &mut wdot).expect("rates");
    let u = r.control.u;
    let (key, xdot) = cl.model_rate(&x, &u).expect("f, g at x");
    assert_eq!(Some(key), dynamics::ControlAffine::model_key(&plant));
    let want = dynamics::ControlAffine::xdot(&plant, &x, &u);
    assert!(xdot
        .iter()
        .zip(want.iter())
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    let mut other = x;
    other[2] += 1e-12;
    assert!(cl.model_rate(&other, &u).is_none());
    let heavier = dynamics::ManipulatorParams {
        p1: 3.5,
        ..dynamics::ManipulatorParams::default()
    }
    .validate()
    .expect("valid");
    assert_ne!(
        dynamics::ControlAffine::model_key(&heavier),
        Some(key),
        "another plant, another key"
    );
}
