//! The simulator's shared evaluation ([`ControlLaw::rates`] of the controller: one critic
//! evaluation per stage, the end point reused as the next step's first stage) gives the same
//! runs, to the bit, as the separate calls (`control`, `running_cost`, `parameter_rate`,
//! `check_step` re-evaluating the point) without reuse — for runs that complete,
//! stop on the step-size check, cross the barrier, and for a fixed policy.

use crate::paper_settings;

use control::{
    Control, ControlLaw, ControllerSettings, Diagnostics, Fixed, ManipulatorController, RunningCost,
};
use critic::{CostUndefined, RecorderKind, Replay};
use nalgebra::{DVector, SVector};
use sim::{simulate, Run};

/// `inner` through the separate methods only: the provided `rates` and `evaluation_epoch`
/// (`None`: the simulator never reuses an evaluation), `check_step` without `|Y|²`.
struct Separate<C>(C);

impl<C: ControlLaw<4, 2>> ControlLaw<4, 2> for Separate<C> {
    fn parameter_count(&self) -> usize {
        self.0.parameter_count()
    }
    fn initial_parameters(&self) -> DVector<f64> {
        self.0.initial_parameters()
    }
    fn reference(&self, t: f64) -> SVector<f64, 4> {
        self.0.reference(t)
    }
    fn control(
        &mut self,
        t: f64,
        x: &SVector<f64, 4>,
        w: &DVector<f64>,
    ) -> control::Result<Control<2>> {
        self.0.control(t, x, w)
    }
    fn parameter_rate(
        &mut self,
        t: f64,
        x: &SVector<f64, 4>,
        w: &DVector<f64>,
        out: &mut DVector<f64>,
    ) -> control::Result<()> {
        self.0.parameter_rate(t, x, w, out)
    }
    fn before_step(
        &mut self,
        t: f64,
        x: &SVector<f64, 4>,
        w: &DVector<f64>,
    ) -> control::Result<()> {
        self.0.before_step(t, x, w)
    }
    fn check_step(
        &mut self,
        t: f64,
        x: &SVector<f64, 4>,
        w: &DVector<f64>,
        dt: f64,
        _y_norm2: Option<f64>,
    ) -> control::Result<()> {
        self.0.check_step(t, x, w, dt, None)
    }
    fn cost(&self) -> &RunningCost<4, 2> {
        self.0.cost()
    }
    fn running_cost(
        &self,
        t: f64,
        x: &SVector<f64, 4>,
        mu: &SVector<f64, 2>,
    ) -> Result<f64, CostUndefined> {
        self.0.running_cost(t, x, mu)
    }
    fn learns(&self) -> bool {
        self.0.learns()
    }
    fn diagnostics(&mut self) -> Option<&mut dyn Diagnostics> {
        self.0.diagnostics()
    }
}

fn run<C: ControlLaw<4, 2>>(cl: &mut C, horizon: f64) -> Run {
    let s = paper_settings::manipulator(horizon);
    simulate(
        &dynamics::Manipulator::paper(),
        cl,
        &SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0),
        &s,
        &mut |_| {},
    )
    .expect("simulate")
}

fn same_runs(name: &str, settings: &ControllerSettings, horizon: f64) -> Run {
    let shared = run(
        &mut ManipulatorController::paper(settings).expect("settings"),
        horizon,
    );
    let separate = run(
        &mut Separate(ManipulatorController::paper(settings).expect("settings")),
        horizon,
    );
    assert_eq!(shared, separate, "{name}");
    shared
}

#[test]
fn shared_evaluation_and_reuse_give_the_same_runs() {
    // The working pp suite: SV-max recorder (offers every 10 ms change the buffer while it
    // fills), re-evaluated reading.
    let r = same_runs("pp", &ControllerSettings::pp(), 3.0);
    assert!(r.outcome.is_completed(), "pp: {:?}", r.outcome);
    // Frozen reading, Schedule recorder.
    let mut s = ControllerSettings::pp();
    s.buffer.recorder = RecorderKind::Schedule { period: 0.1 };
    s.buffer.replay = Replay::Frozen;
    let r = same_runs("pp+schedule+frozen", &s, 3.0);
    assert!(r.outcome.is_completed(), "pp+schedule: {:?}", r.outcome);
    // The literal OTCP setting stops on the step-size check (|Y|² of the first stage).
    let r = same_runs("otcp-paper", &ControllerSettings::paper_otcp(), 2.0);
    assert!(
        matches!(r.outcome, sim::Outcome::StepTooLarge { .. }),
        "otcp-paper: {:?}",
        r.outcome
    );
    // The literal PP-OTCP setting crosses the barrier at a stage.
    let r = same_runs("pp-paper", &ControllerSettings::paper_pp(), 1.0);
    assert!(
        matches!(r.outcome, sim::Outcome::BarrierCrossed { .. }),
        "pp-paper: {:?}",
        r.outcome
    );
    // A fixed policy (its end points are reused every step).
    let mk = || Fixed(ManipulatorController::paper(&ControllerSettings::pp()).expect("pp"));
    assert_eq!(
        run(&mut mk(), 2.0),
        run(&mut Separate(mk()), 2.0),
        "fixed critic"
    );
}
