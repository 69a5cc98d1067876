//! The closed loop of the paper's manipulator (N = 23 features, P = 25 slots), per reading
//! ([R5]):
//! - `rhs`: one right-hand side of `[x; W]` through the `ControlLaw` trait (`control` +
//!   `parameter_rate`) and the plant's `xdot` at the end point of a 3 s run (buffer full);
//! - `rk4_step_via_1s_simulate`: `sim` has no public step function, so 1,000 RK4 steps are
//!   timed as one `simulate()` of 1 s (throughput = 1,000 elements: criterion's element rate
//!   is steps per second); this includes the recorder's offers, metrics and trace of that
//!   second, and a buffer that fills from empty (10 of 25 slots at t = 1 s);
//! - `run_100s`: the whole 100 s at dt = 1e-3 (1e5 steps) of `otcp-paper` with the `Schedule`
//!   recorder (literal settings otherwise, frozen reading) and of the working `pp` suite (its own
//!   SV-max recorder, re-evaluated reading), controller construction (CARE, projection) outside
//!   the timed part.
//!
//! Per-evaluation benchmarks use `pp` with the `Schedule { period: 0.1 }` recorder and the
//! reading switched, so the two readings differ only in the replayed term.

use std::hint::black_box;
use std::time::Duration;

use control::{ControlLaw, ManipulatorController};
use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use critic::Replay;
use dynamics::ControlAffine;
use nalgebra::DVector;
use prescribed_benches::{otcp_paper_schedule, paper_x0, pp_schedule, warmed_up};

const READINGS: [(&str, Replay); 2] = [
    ("frozen", Replay::Frozen),
    ("reevaluated", Replay::Reevaluated),
];

fn rhs(c: &mut Criterion) {
    let mut group = c.benchmark_group("rhs");
    for (name, replay) in READINGS {
        let (mut cl, t, x, w) = warmed_up(&pp_schedule(replay), 3.0);
        assert!(cl.critic().buffer().is_full(), "buffer full after 3 s");
        let mut wdot = DVector::zeros(w.len());
        group.bench_function(BenchmarkId::new(name, "N=23/P=25"), |b| {
            b.iter(|| {
                let ctrl = cl
                    .control(black_box(t), black_box(&x), black_box(&w))
                    .expect("control");
                cl.parameter_rate(t, &x, &w, &mut wdot)
                    .expect("parameter rate");
                black_box(&wdot);
                black_box(cl.problem().plant().xdot(&x, &ctrl.u))
            });
        });
    }
    group.finish();
}

fn simulate_for(settings: &control::ControllerSettings, horizon: f64) -> sim::Run {
    let mut sim_settings = experiment::paper::sim_settings();
    sim_settings.horizon = horizon;
    let mut cl = ManipulatorController::paper(settings).expect("valid settings");
    sim::simulate(
        &dynamics::Manipulator::paper(),
        &mut cl,
        &paper_x0(),
        &sim_settings,
        (),
    )
    .expect("simulate")
}

fn rk4_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("rk4_step_via_1s_simulate");
    group.throughput(Throughput::Elements(1000));
    for (name, replay) in READINGS {
        let settings = pp_schedule(replay);
        group.bench_function(
            BenchmarkId::new(name, "N=23/P=25/dt=1e-3/steps=1000"),
            |b| {
                b.iter_batched(
                    || {
                        let mut s = experiment::paper::sim_settings();
                        s.horizon = 1.0;
                        (
                            ManipulatorController::paper(&settings).expect("valid settings"),
                            s,
                        )
                    },
                    |(mut cl, s)| {
                        let run = sim::simulate(
                            &dynamics::Manipulator::paper(),
                            &mut cl,
                            &paper_x0(),
                            &s,
                            (),
                        )
                        .expect("simulate");
                        assert_eq!(run.metrics.steps, 1000);
                        run
                    },
                    BatchSize::PerIteration,
                );
            },
        );
    }
    group.finish();
}

fn run_100s(c: &mut Criterion) {
    let mut group = c.benchmark_group("run_100s");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(20));
    group.throughput(Throughput::Elements(100_000));
    let suites = [
        ("otcp-paper+schedule", otcp_paper_schedule()),
        ("pp", control::ControllerSettings::pp()),
    ];
    for (name, settings) in suites {
        // One run outside the timing to check it completes (a failing run would time less).
        let run = simulate_for(&settings, 100.0);
        assert!(run.outcome.is_completed(), "{name}: {:?}", run.outcome);
        group.bench_function(BenchmarkId::new(name, "dt=1e-3/T=100s"), |b| {
            b.iter_batched(
                || {
                    let mut s = experiment::paper::sim_settings();
                    s.horizon = 100.0;
                    (
                        ManipulatorController::paper(&settings).expect("valid settings"),
                        s,
                    )
                },
                |(mut cl, s)| {
                    sim::simulate(
                        &dynamics::Manipulator::paper(),
                        &mut cl,
                        &paper_x0(),
                        &s,
                        (),
                    )
                    .expect("simulate")
                },
                BatchSize::PerIteration,
            );
        });
    }
    group.finish();
}

criterion_group!(per_evaluation, rhs, rk4_step);
criterion_group!(whole_runs, run_100s);
criterion_main!(per_evaluation, whole_runs);
