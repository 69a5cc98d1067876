//! `SimSettings::stop_at_first_violation`: a fixed policy's run ends at its first sample
//! outside the metrics funnel, with the same `first_violation_time_s` as the run that goes on;
//! a run that keeps the funnel is unchanged to the bit.

use crate::support;

use nalgebra::Vector1;
use sim::{simulate, Outcome, SimSettings, Status};
use support::{funnel, Scalar};

type Res = Result<(), Box<dyn std::error::Error>>;

fn settings(alpha: f64, stop: bool) -> SimSettings<1> {
    let s = SimSettings {
        dt: 1e-3,
        horizon: 2.0,
        trace_period: 1e-3,
        ..SimSettings::new().with_metrics_funnel(Some(funnel(alpha)))
    };
    if stop {
        s.stopping_at_first_violation()
    } else {
        s
    }
}

/// `xdot = u = 1` from `x = 0` (a fixed policy), reference 0: `e = t` leaves the funnel
/// `|e| < 0.5` at the first sample with `t ≥ 0.5`.
fn ramp() -> Scalar {
    Scalar {
        k: 0.0,
        c: 1.0,
        learns: false,
        ..Scalar::decay()
    }
}

#[test]
fn a_fixed_policy_stops_at_its_first_sample_outside_the_funnel() -> Res {
    let go_on = {
        let mut cl = ramp();
        simulate(
            &cl.plant(),
            &mut cl,
            &Vector1::new(0.0),
            &settings(0.5, false),
            (),
        )?
    };
    assert_eq!(go_on.metrics.status, Status::Completed);
    let tv = go_on
        .metrics
        .first_violation_time_s
        .expect("the ramp leaves");
    assert!((tv - 0.5).abs() <= 1.0e-3 + 1e-12, "{tv}");
    // It went on to the horizon: e = 2, ratio 4.
    assert!((go_on.metrics.max_funnel_ratio[0] - 4.0).abs() < 1e-9);

    let mut cl = ramp();
    let stopped = simulate(
        &cl.plant(),
        &mut cl,
        &Vector1::new(0.0),
        &settings(0.5, true),
        (),
    )?;
    assert_eq!(stopped.metrics.status, Status::BarrierCrossed);
    assert_eq!(stopped.metrics.first_violation_time_s, Some(tv));
    assert_eq!(stopped.metrics.t_end_s.to_bits(), tv.to_bits());
    assert_eq!(stopped.metrics.steps, (tv / 1e-3).round() as u64);
    match stopped.outcome {
        Outcome::BarrierCrossed {
            time,
            index,
            value,
            bound,
        } => {
            assert_eq!((time, index), (tv, 1));
            assert!((bound - 0.5).abs() < 1e-15, "{bound}");
            assert!(value >= bound && value < bound + 1.1e-3, "{value}");
            // The last sample is the one outside: ratio value / bound, not 4.
            assert!((stopped.metrics.max_funnel_ratio[0] - value / bound).abs() < 1e-12);
        }
        other => panic!("{other:?}"),
    }
    let failure = stopped.metrics.failure.expect("a failure is reported");
    assert_eq!(failure.index, Some(1));
    assert_eq!(stopped.trace.last().map(|r| r.t), Some(tv));
    Ok(())
}

#[test]
fn a_run_inside_the_funnel_is_the_same_with_or_without_the_stop() -> Res {
    let run = |stop| -> Result<sim::Run, sim::Error> {
        let mut cl = ramp();
        simulate(
            &cl.plant(),
            &mut cl,
            &Vector1::new(0.0),
            &settings(3.0, stop),
            (),
        )
    };
    let (a, b) = (run(false)?, run(true)?);
    assert_eq!(a.metrics.status, Status::Completed);
    assert_eq!(a, b);
    Ok(())
}

/// A start outside the funnel ends at `t0`, before any step.
#[test]
fn a_start_outside_the_funnel_stops_at_once() -> Res {
    let mut cl = ramp();
    let run = simulate(
        &cl.plant(),
        &mut cl,
        &Vector1::new(0.7),
        &settings(0.5, true),
        (),
    )?;
    assert_eq!(run.metrics.status, Status::BarrierCrossed);
    assert_eq!((run.metrics.t_end_s, run.metrics.steps), (0.0, 0));
    assert_eq!(run.metrics.first_violation_time_s, Some(0.0));
    Ok(())
}
