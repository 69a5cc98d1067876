//! Heap allocations of the engineer's alternatives, counted as `tests/alloc.rs` counts the
//! learned step's (a counting global allocator around `System`; one test, so that no other
//! test thread of this binary allocates while a phase is counted):
//! 1. the CBF-filtered step (the fixed LQR-PP policy behind the filter) where the filter need
//!    not act — the conditions only — allocates nothing, like the learned step;
//! 2. where it acts, the Clarabel QP allocates (its solver is built per QP: its KKT system,
//!    factorisation and iterates are heap data; 131 allocations); counted and bounded, so a
//!    change is noticed;
//! 3. one warm NMPC sample (iLQR over the horizon) allocates its horizon buffers (the
//!    reference and feedforward grid, rollouts, the local models, the backward pass): counted
//!    and bounded (344 allocations: the solve builds its buffers per sample; a workspace kept
//!    in the controller would remove them, for tens of ns each against a sample's hundreds
//!    of µs).

use control::{
    CbfFiltered, CbfSettings, ControlLaw, ControllerSettings, InitialWeights,
    ManipulatorController, Nmpc, NmpcSettings, TrackingProblem,
};
use dynamics::{Manipulator, PaperReference, Reference};
use nalgebra::{vector, DVector};
use stats_alloc::{Region, StatsAlloc, INSTRUMENTED_SYSTEM};

#[global_allocator]
static GLOBAL: &StatsAlloc<std::alloc::System> = &INSTRUMENTED_SYSTEM;

fn pp_problem() -> TrackingProblem<Manipulator, PaperReference, 4, 2, 8> {
    let cost = ControllerSettings::pp()
        .validate::<4, 2>()
        .expect("pp settings")
        .cost()
        .clone();
    TrackingProblem::new(Manipulator::paper(), PaperReference, cost).expect("problem")
}

#[test]
fn the_filtered_step_does_not_allocate_and_the_solvers_allocations_are_counted() {
    // The counter sees allocations (else every assertion below is vacuous).
    let region = Region::new(GLOBAL);
    let v = std::hint::black_box(Vec::<f64>::with_capacity(8));
    assert_eq!(
        region.change().allocations,
        1,
        "the counting allocator counts"
    );
    drop(v);

    // Phase 1: the filter idle, 1,000 steps along the reference 0.01 rad off.
    let mut settings = ControllerSettings::pp();
    settings.initial_weights = InitialWeights::LqrPp { design_time: 0.0 };
    let nominal = control::Fixed(ManipulatorController::paper(&settings).expect("lqr-pp"));
    let mut filtered =
        CbfFiltered::new(nominal, pp_problem(), CbfSettings::default()).expect("filter");
    let w = filtered.initial_parameters();
    let idle = |t: f64| PaperReference.x_r(t) + vector![0.01, 0.0, 0.0, 0.0];
    let _ = filtered.control(0.0, &idle(0.0), &w).expect("warm-up");
    let region = Region::new(GLOBAL);
    for i in 0..1000 {
        let t = 1.0 + f64::from(i) * 1e-3;
        filtered.before_step(t, &idle(t), &w).expect("before_step");
        std::hint::black_box(filtered.control(t, &idle(t), &w).expect("u"));
    }
    assert_eq!(
        region.change().allocations,
        0,
        "allocations in 1,000 filtered steps where the filter need not act"
    );
    assert_eq!(filtered.summary().qp_solves, 0);

    // Phase 2: one step where the filter acts (e1 at 90 % of its bound, moving outwards).
    let t = 1.0;
    let b1 = pp_problem()
        .cost()
        .error_funnel()
        .expect("funnel")
        .bound(0, t);
    let acting = PaperReference.x_r(t) + vector![0.9 * b1, 0.0, 0.5, 0.0];
    let region = Region::new(GLOBAL);
    std::hint::black_box(filtered.control(t, &acting, &w).expect("u"));
    let qp = region.change().allocations;
    assert_eq!(filtered.summary().qp_solves, 1, "the filter acted");
    assert!(
        (100..=170).contains(&qp),
        "allocations of one filtered step with a Clarabel QP: {qp}"
    );

    // Phase 3: one warm NMPC sample at t = 1.025 s (the criterion bench's warm_solve).
    let ns = NmpcSettings::default();
    let mut nmpc = Nmpc::new(pp_problem(), ns).expect("nmpc");
    let off = vector![0.02, -0.02, 0.0, 0.0];
    let w0 = DVector::zeros(0);
    let mut t = 0.0;
    while t < 1.0 + 1e-9 {
        nmpc.before_step(t, &(PaperReference.x_r(t) + off), &w0)
            .expect("sample");
        t += ns.step;
    }
    let region = Region::new(GLOBAL);
    nmpc.before_step(t, &(PaperReference.x_r(t) + off), &w0)
        .expect("sample");
    let sample = region.change().allocations;
    assert_eq!(nmpc.applied(), control::Applied::Plan);
    assert!(
        (250..=450).contains(&sample),
        "allocations of one warm NMPC sample: {sample}"
    );
    println!("allocations: CBF step with a QP {qp}, warm NMPC sample {sample}");
}
