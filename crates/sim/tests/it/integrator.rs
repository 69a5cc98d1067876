//! RK4 order, outcomes (barrier crossing, divergence), and the loop's contract with the trace.

use crate::support;

use nalgebra::Vector1;
use sim::{simulate, FailureKind, Outcome, SimSettings, Status};
use support::{barrier, funnel, Scalar};

type Res = Result<(), Box<dyn std::error::Error>>;

fn settings(dt: f64, horizon: f64) -> SimSettings<1> {
    SimSettings {
        dt,
        horizon,
        trace_period: dt,
        ..SimSettings::new().with_metrics_funnel(Some(funnel(10.0)))
    }
}

/// Global error of classical RK4 is O(dt⁴): halving dt divides it by ≈ 16, both for the plant
/// (`x = e^{−t}`) and for the parameters (`w = exp(sin t)`, non-autonomous).
#[test]
fn rk4_is_fourth_order() -> Res {
    let mut errors = Vec::new();
    for dt in [0.1, 0.05, 0.025] {
        let mut l = Scalar::decay();
        let run = simulate(
            &l.plant(),
            &mut l,
            &Vector1::new(1.0),
            &settings(dt, 1.0),
            &mut |_| {},
        )?;
        assert_eq!(run.outcome, Outcome::Completed);
        let last = run.trace.last().ok_or("rows")?;
        assert!((last.t - 1.0).abs() < 1e-12);
        errors.push((
            (last.x[0] - (-1.0f64).exp()).abs(),
            (last.w[0] - 1.0f64.sin().exp()).abs(),
        ));
    }
    for k in 0..2 {
        let rx = errors[k].0 / errors[k + 1].0;
        let rw = errors[k].1 / errors[k + 1].1;
        assert!((14.0..18.0).contains(&rx), "x ratio {rx}");
        assert!((14.0..18.0).contains(&rw), "w ratio {rw}");
    }
    Ok(())
}

#[test]
fn a_learner_crossing_the_error_barrier_ends_the_run_with_the_data() -> Res {
    // e = x = t (u = 1), bound 0.5: the crossing is at t ≈ 0.5.
    let mut l = Scalar {
        k: 0.0,
        c: 1.0,
        cost: barrier(0.5, 100.0),
        ..Scalar::decay()
    };
    let s = SimSettings {
        trace_period: 0.01,
        ..settings(1e-3, 2.0)
    };
    let run = simulate(&l.plant(), &mut l, &Vector1::new(0.0), &s, &mut |_| {})?;
    let Outcome::BarrierCrossed {
        time,
        index,
        value,
        bound,
    } = run.outcome
    else {
        return Err(format!("{:?}", run.outcome).into());
    };
    assert_eq!(index, 1);
    assert!((time - 0.5).abs() <= 1e-3, "{time}");
    assert!(value >= bound && (bound - 0.5).abs() < 1e-12 && value < 0.5 + 1e-3);
    assert_eq!(run.metrics.status, Status::BarrierCrossed);
    let f = run.metrics.failure.ok_or("failure")?;
    assert_eq!((f.kind, f.index), (FailureKind::ErrorBarrier, Some(1)));
    assert!((run.metrics.t_end_s - time).abs() < 1e-15);
    // The crossing stage counts in the funnel metrics (it reported 0.999 and no violation).
    assert!(
        run.metrics.max_funnel_ratio[0] >= 1.0,
        "{:?}",
        run.metrics.max_funnel_ratio
    );
    assert_eq!(run.metrics.first_violation_time_s, Some(time));
    // Every recorded row is before the crossing and inside.
    assert!(run.trace.iter().all(|r| r.t < time && r.e[0].abs() < 0.5));
    Ok(())
}

#[test]
fn a_reference_barrier_crossing_is_numbered_n_plus_i() -> Res {
    // x_r = t against beta = 0.8: index N + 1 = 2 in the outcome, reference_barrier 1 in metrics.
    let mut l = Scalar {
        k: 0.0,
        slope: 1.0,
        cost: barrier(0.5, 0.8),
        ..Scalar::decay()
    };
    let s = SimSettings {
        trace_period: 0.01,
        ..settings(1e-3, 2.0)
    };
    let run = simulate(&l.plant(), &mut l, &Vector1::new(0.0), &s, &mut |_| {})?;
    assert!(
        matches!(run.outcome, Outcome::BarrierCrossed { index: 2, time, .. } if (time - 0.8).abs() <= 1e-3),
        "{:?}",
        run.outcome
    );
    let f = run.metrics.failure.ok_or("failure")?;
    assert_eq!((f.kind, f.index), (FailureKind::ReferenceBarrier, Some(1)));
    // The pre-flight check saw it coming.
    let p = run.preflight.ok_or("preflight")?;
    assert!(!p.feasible);
    let pf = p.failure.ok_or("preflight failure")?;
    assert_eq!(pf.index, 1);
    assert!((pf.time_s - 0.8).abs() < 1e-6);
    Ok(())
}

#[test]
fn a_fixed_policy_goes_on_through_the_barrier() -> Res {
    let mut l = Scalar {
        k: 0.0,
        c: 1.0,
        learns: false,
        cost: barrier(0.5, 100.0),
        ..Scalar::decay()
    };
    let s = SimSettings {
        metrics_funnel: Some(funnel(0.5)),
        trace_period: 0.01,
        ..settings(1e-3, 1.0)
    };
    let run = simulate(&l.plant(), &mut l, &Vector1::new(0.0), &s, &mut |_| {})?;
    assert_eq!(run.outcome, Outcome::Completed);
    let tv = run.metrics.first_violation_time_s.ok_or("violation")?;
    assert!((tv - 0.5).abs() <= 1e-3 + 1e-12, "{tv}");
    assert!(run.metrics.cost_integral.is_none());
    assert!((run.metrics.max_funnel_ratio[0] - 2.0).abs() < 1e-9);
    // Rows past the bound have no theta (empty CSV field), never NaN.
    assert!(run
        .trace
        .iter()
        .filter(|r| r.t > 0.51)
        .all(|r| r.theta.is_none()));
    assert!(!sim::trace_csv(&run.trace)?.contains("NaN"));
    Ok(())
}

#[test]
fn a_learner_starting_outside_the_funnel_is_infeasible() -> Res {
    let mut l = Scalar {
        cost: barrier(0.5, 100.0),
        ..Scalar::decay()
    };
    let run = simulate(
        &l.plant(),
        &mut l,
        &Vector1::new(0.7),
        &settings(1e-3, 1.0),
        &mut |_| {},
    )?;
    assert!(
        matches!(run.outcome, Outcome::Infeasible { index: 1, .. }),
        "{:?}",
        run.outcome
    );
    assert_eq!(run.metrics.status, Status::Infeasible);
    assert!(run.trace.is_empty());
    // Issue 14 item 4: its trace.csv still has the contract's header (it had 5 columns).
    assert_eq!(
        run.trace_csv()?,
        format!("{}\n", sim::trace_header(1, 1, 1))
    );
    assert_eq!(
        sim::trace_header(1, 1, 1),
        "t,x1,xr1,e1,rho1,u1,theta,w1,buffer_stored,buffer_rank,sigma_min"
    );
    Ok(())
}

#[test]
fn weights_beyond_the_limit_diverge() -> Res {
    let mut l = Scalar {
        w_exp: true,
        ..Scalar::decay()
    };
    let s = SimSettings {
        divergence_limit: 1e3,
        ..settings(1e-3, 10.0)
    };
    let run = simulate(&l.plant(), &mut l, &Vector1::new(1.0), &s, &mut |_| {})?;
    let Outcome::Diverged {
        time,
        ref what,
        index,
        value,
    } = run.outcome
    else {
        return Err(format!("{:?}", run.outcome).into());
    };
    assert_eq!((what.as_str(), index), ("weights", 1));
    assert!((time - 1000f64.ln()).abs() < 2e-3, "{time}");
    assert!(value > 1e3);
    let f = run.metrics.failure.ok_or("failure")?;
    assert_eq!(f.bound, Some(1e3));
    assert!(run.trace.iter().all(|r| r.w[0] <= 1e3));
    Ok(())
}

#[test]
fn a_blow_up_diverges_without_writing_nan() -> Res {
    // xdot = x², x(0) = 1: x = 1/(1 − t) blows up at t = 1.
    let mut l = Scalar {
        k: 0.0,
        b: 1.0,
        ..Scalar::decay()
    };
    let s = SimSettings {
        trace_period: 0.01,
        ..settings(1e-3, 2.0)
    };
    let run = simulate(&l.plant(), &mut l, &Vector1::new(1.0), &s, &mut |_| {})?;
    assert!(
        matches!(run.outcome, Outcome::Diverged { ref what, .. } if what == "state" || what == "running cost"),
        "{:?}",
        run.outcome
    );
    assert!(run.metrics.t_end_s > 0.9 && run.metrics.t_end_s < 1.1);
    let csv = sim::trace_csv(&run.trace)?;
    assert!(!csv.contains("NaN") && !csv.contains("inf"));
    let json = serde_json::to_string(&run.metrics)?;
    assert!(!json.contains("NaN"));
    Ok(())
}

#[test]
fn bad_settings_are_errors() {
    let mut l = Scalar::decay();
    for s in [
        settings(0.0, 1.0),
        settings(f64::NAN, 1.0),
        settings(1e-3, -1.0),
        SimSettings {
            trace_period: 0.0015,
            ..settings(1e-3, 1.0)
        },
        SimSettings {
            divergence_limit: 0.0,
            ..settings(1e-3, 1.0)
        },
    ] {
        assert!(matches!(
            simulate(&l.plant(), &mut l, &Vector1::new(1.0), &s, &mut |_| {}),
            Err(sim::Error::InvalidSetting { .. })
        ));
    }
}

#[test]
fn progress_is_reported_about_once_per_second() -> Res {
    let mut l = Scalar::decay();
    let mut seen = Vec::new();
    simulate(
        &l.plant(),
        &mut l,
        &Vector1::new(1.0),
        &SimSettings {
            trace_period: 0.01,
            ..settings(1e-3, 3.0)
        },
        &mut |t| seen.push(t),
    )?;
    assert_eq!(seen.len(), 3, "{seen:?}");
    assert!((seen[2] - 3.0).abs() < 1e-9);
    Ok(())
}
