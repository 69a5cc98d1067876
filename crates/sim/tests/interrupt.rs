//! Runs stopped from outside (`sim::interrupt`): a hold taken while a run goes on ends it at
//! its next check with `Error::Interrupted` and no result; a run started under a hold never
//! takes a step; with the hold dropped, runs complete. (A binary of its own: a hold is
//! process-wide and would stop the other tests' runs.)

#[path = "it/support/mod.rs"]
mod support;

use nalgebra::Vector1;
use sim::interrupt::{Interrupt, CHECK_EVERY};
use sim::{simulate, Error, Outcome, SimSettings};
use support::{funnel, Scalar};

fn settings() -> SimSettings<1> {
    SimSettings {
        dt: 1e-3,
        horizon: 5.0,
        trace_period: 1e-3,
        ..SimSettings::new().with_metrics_funnel(Some(funnel(10.0)))
    }
}

#[test]
fn a_hold_stops_runs_and_its_release_lets_them_complete() {
    let s = settings();
    // Taken from the progress callback at t = 1 s: the run ends within one check interval.
    let mut hold = None;
    let mut l = Scalar::decay();
    let err = simulate(&l.plant(), &mut l, &Vector1::new(1.0), &s, |t: f64| {
        if t >= 1.0 && hold.is_none() {
            hold = Some(Interrupt::hold());
        }
    })
    .expect_err("interrupted");
    let Error::Interrupted { time } = err else {
        panic!("expected Interrupted, got {err:?}")
    };
    let reach = CHECK_EVERY as f64 * s.dt;
    assert!(
        (1.0..=1.0 + reach + 1e-9).contains(&time),
        "stopped at {time}"
    );
    assert!(err.to_string().contains("interrupted at t = "), "{err}");

    // A run started while the hold is in force stops before its first step.
    let mut l = Scalar::decay();
    let err = simulate(&l.plant(), &mut l, &Vector1::new(1.0), &s, ()).expect_err("held");
    assert_eq!(err, Error::Interrupted { time: 0.0 });

    drop(hold);
    let mut l = Scalar::decay();
    let run = simulate(&l.plant(), &mut l, &Vector1::new(1.0), &s, ()).expect("runs");
    assert_eq!(run.outcome, Outcome::Completed);
    assert!((run.metrics.t_end_s - 5.0).abs() < 1e-9);
}
