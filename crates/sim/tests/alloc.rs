//! Zero heap allocations on the per-step path (SPEC §5, ARCHITECTURE "the per-step path ...
//! does not allocate"): a counting global allocator around `System` counts every allocation
//! while the discrete-time loop `u = controller.u(t, x)`, `controller.update(t, x, dt)` and an
//! RK4 step of the plant run for 1,000 steps after a warm-up.
//!
//! Two phases, in one test so that no other test thread of this binary allocates while a
//! phase is counted (the allocator is process-wide):
//! 1. the per-step path, `Schedule` recorder, buffer full (no decomposition can run), both
//!    replay readings: exactly 0 allocations; the same for the simulator's per-stage calls
//!    (`before_step`, `rates`, `check_step`);
//! 2. the SV-max offer path (the paper's recorder, buffer full, a swap search on each novel
//!    offer every 10 ms): the count is measured and asserted, so a change is noticed.

use control::{ControlLaw, ControllerSettings, ManipulatorController};
use critic::{RecorderKind, Replay};
use dynamics::ControlAffine;
use nalgebra::{DVector, SVector};
use stats_alloc::{Region, StatsAlloc, INSTRUMENTED_SYSTEM};

#[global_allocator]
static GLOBAL: &StatsAlloc<std::alloc::System> = &INSTRUMENTED_SYSTEM;

const DT: f64 = 1e-3;

/// `x0` of the paper (SPEC §6).
fn x0() -> SVector<f64, 4> {
    SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0)
}

/// One step of the discrete-time loop: the input, the learning step, then RK4 of the plant
/// with the input held over the step.
fn step(c: &mut ManipulatorController, t: f64, x: &mut SVector<f64, 4>) {
    let u = c.u(t, x).expect("finite input");
    c.update(t, x, DT).expect("learning step");
    let plant = c.problem().plant();
    let k1 = plant.xdot(x, &u);
    let k2 = plant.xdot(&(*x + k1 * (0.5 * DT)), &u);
    let k3 = plant.xdot(&(*x + k2 * (0.5 * DT)), &u);
    let k4 = plant.xdot(&(*x + k3 * DT), &u);
    *x += (k1 + (k2 + k3) * 2.0 + k4) * (DT / 6.0);
}

/// Runs `steps` steps from step index `*i`; returns the allocations counted meanwhile.
fn count_steps(
    c: &mut ManipulatorController,
    i: &mut u64,
    x: &mut SVector<f64, 4>,
    steps: u64,
) -> usize {
    let region = Region::new(GLOBAL);
    for _ in 0..steps {
        let t = *i as f64 * DT;
        step(c, t, x);
        *i += 1;
    }
    region.change().allocations
}

/// The working `pp` configuration (SPEC §10) with the given recorder and reading.
fn settings(recorder: RecorderKind, replay: Replay) -> ControllerSettings {
    let mut s = ControllerSettings::pp();
    s.buffer.recorder = recorder;
    s.buffer.replay = replay;
    s
}

#[test]
fn per_step_path_does_not_allocate_and_svmax_offers_are_counted() {
    // The counter sees allocations (else every assertion below is vacuous).
    let region = Region::new(GLOBAL);
    let v = std::hint::black_box(Vec::<f64>::with_capacity(8));
    assert_eq!(
        region.change().allocations,
        1,
        "the counting allocator counts"
    );
    drop(v);

    // Phase 1: Schedule recorder (0.1 s), full after 25 offers (t = 2.4 s): warm up 2.6 s.
    for replay in [Replay::Frozen, Replay::Reevaluated] {
        let mut c =
            ManipulatorController::paper(&settings(RecorderKind::Schedule { period: 0.1 }, replay))
                .expect("pp settings");
        let (mut i, mut x) = (0, x0());
        let _ = count_steps(&mut c, &mut i, &mut x, 2600);
        assert!(
            c.critic().buffer().is_full(),
            "{replay:?}: buffer full after warm-up"
        );
        let n = count_steps(&mut c, &mut i, &mut x, 1000);
        assert_eq!(
            n, 0,
            "{replay:?}: allocations in 1,000 steps of u + update + plant RK4"
        );
        // The simulator's per-stage calls (ControlLaw): the recorder's offer, the shared
        // rates and the step-size check from the stage's |Y|².
        let mut w = c.weights().clone();
        let mut wdot = DVector::zeros(w.len());
        let region = Region::new(GLOBAL);
        for _ in 0..1000 {
            let t = i as f64 * DT;
            w.copy_from(c.weights());
            c.before_step(t, &x, &w).expect("offer");
            let r = c.rates(t, &x, &w, &mut wdot).expect("rates");
            c.check_step(t, &x, &w, DT, r.y_norm2).expect("step check");
            step(&mut c, t, &mut x);
            i += 1;
            std::hint::black_box(r);
        }
        assert_eq!(
            region.change().allocations,
            0,
            "{replay:?}: allocations in 1,000 × (before_step + rates + check_step + step)"
        );
    }

    // Phase 2: the paper's SV-max recorder; 100 offers over 1 s once the buffer is full.
    let mut c = ManipulatorController::paper(&settings(
        RecorderKind::SvMax { eps_new: 0.1 },
        Replay::Reevaluated,
    ))
    .expect("pp settings");
    let (mut i, mut x) = (0, x0());
    while !c.critic().buffer().is_full() {
        let _ = count_steps(&mut c, &mut i, &mut x, 10);
        assert!(i < 20_000, "SV-max buffer did not fill in 20 s");
    }
    let _ = count_steps(&mut c, &mut i, &mut x, 100);
    let n = count_steps(&mut c, &mut i, &mut x, 1000);
    assert_eq!(
        n, 0,
        "allocations in 1,000 steps (100 SV-max offers on a full buffer)"
    );
}
