//! The engineer's alternatives on the paper's robot (PP cost, nominal model):
//! - `nmpc/warm_solve`: one NMPC sample (0.5 s horizon, 25 ms steps, 5 sub-steps, at most 10
//!   iLQR iterations; the two CAREs of its LQR end cost and fallback included) at `t = 1.025 s`,
//!   warm-started from the plan of the sample before, from a state 0.02 rad off the
//!   reference;
//! - `nmpc/cold_solve`: the first sample (the LQR rollout as its start);
//! - `cbf/filtered_step`: one evaluation of the fixed LQR-PP critic behind the CBF-QP filter
//!   at a state where the filter must act (`e1` at 90 % of its bound, moving outwards: one
//!   Clarabel QP) and at one where it need not (the conditions only).
//!
//! `cargo bench -p prescribed-benches --bench baselines`

use std::hint::black_box;

use control::{
    CbfFiltered, CbfSettings, ControlLaw, ControllerSettings, InitialWeights,
    ManipulatorController, Nmpc, NmpcSettings, TrackingProblem,
};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use dynamics::{Manipulator, PaperReference, Reference};
use nalgebra::{vector, DVector};

fn pp_problem() -> TrackingProblem<Manipulator, PaperReference, 4, 2, 8> {
    let cost = ControllerSettings::pp()
        .validate::<4, 2>()
        .expect("pp settings")
        .cost()
        .clone();
    TrackingProblem::new(Manipulator::paper(), PaperReference, cost).expect("problem")
}

fn nmpc(c: &mut Criterion) {
    let mut group = c.benchmark_group("nmpc");
    let w = DVector::zeros(0);
    let settings = NmpcSettings::default();
    let t0 = 1.0;
    let x = PaperReference.x_r(t0) + vector![0.02, -0.02, 0.0, 0.0];
    let mut warm = Nmpc::new(pp_problem(), settings).expect("nmpc");
    // Samples up to t0 so that the next one is warm.
    let mut t = 0.0;
    while t < t0 - 1e-9 {
        warm.before_step(
            t,
            &(PaperReference.x_r(t) + vector![0.02, -0.02, 0.0, 0.0]),
            &w,
        )
        .expect("sample");
        t += settings.step;
    }
    warm.before_step(t0, &x, &w).expect("sample");
    let t1 = t0 + settings.step;
    let x1 = PaperReference.x_r(t1) + vector![0.02, -0.02, 0.0, 0.0];
    group.bench_function("warm_solve", |b| {
        b.iter_batched(
            || warm.clone(),
            |mut n| {
                n.before_step(black_box(t1), black_box(&x1), &w)
                    .expect("sample");
                black_box(n.applied())
            },
            BatchSize::SmallInput,
        );
    });
    let cold = Nmpc::new(pp_problem(), settings).expect("nmpc");
    group.bench_function("cold_solve", |b| {
        b.iter_batched(
            || cold.clone(),
            |mut n| {
                n.before_step(black_box(t1), black_box(&x1), &w)
                    .expect("sample");
                black_box(n.applied())
            },
            BatchSize::SmallInput,
        );
    });
    group.finish();
}

fn cbf(c: &mut Criterion) {
    let mut group = c.benchmark_group("cbf");
    let mut settings = ControllerSettings::pp();
    settings.initial_weights = InitialWeights::LqrPp { design_time: 0.0 };
    let nominal = control::Fixed(ManipulatorController::paper(&settings).expect("lqr-pp"));
    let mut filtered =
        CbfFiltered::new(nominal, pp_problem(), CbfSettings::default()).expect("filter");
    let w = filtered.initial_parameters();
    let t = 1.0;
    let funnel = pp_problem().cost().error_funnel().expect("funnel").clone();
    let b1 = funnel.bound(0, t);
    let acting = PaperReference.x_r(t) + vector![0.9 * b1, 0.0, 0.5, 0.0];
    let idle = PaperReference.x_r(t) + vector![0.01, 0.0, 0.0, 0.0];
    let u_nom = filtered
        .nominal_mut()
        .control(t, &acting, &w)
        .expect("nominal")
        .u;
    assert!(
        filtered
            .filter(t, &acting, &u_nom)
            .expect("filter")
            .solved_qp,
        "the filter acts at the `acting` state"
    );
    for (name, x) in [("filtered_step_qp", acting), ("filtered_step_idle", idle)] {
        group.bench_function(name, |b| {
            b.iter(|| {
                black_box(
                    filtered
                        .control(black_box(t), black_box(&x), &w)
                        .expect("u"),
                )
            });
        });
    }
    group.finish();
}

criterion_group!(benches, nmpc, cbf);
criterion_main!(benches);
