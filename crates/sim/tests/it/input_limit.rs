//! Actuator limits (`SimSettings::input_limit`): the plant gets the clipped input, the trace
//! shows it, and `saturated_time_s` measures how long it was clipped, on loops with closed-form
//! answers; bad limits are refused by name.

use crate::support;

use nalgebra::Vector1;
use sim::{simulate, Error, SimSettings};
use support::{funnel, Scalar};

type Res = Result<(), Box<dyn std::error::Error>>;

fn settings(horizon: f64, limit: Option<Vec<f64>>) -> SimSettings<1> {
    SimSettings {
        dt: 1e-3,
        horizon,
        trace_period: 1e-3,
        ..SimSettings::new()
            .with_metrics_funnel(Some(funnel(100.0)))
            .with_input_limit(limit)
    }
}

/// `xdot = u`, `u = k x + c` (a fixed policy).
fn integrator(k: f64, c: f64) -> Scalar {
    Scalar {
        k,
        c,
        learns: false,
        ..Scalar::decay()
    }
}

/// A constant command 3 under the limit 1: `x = t` (not `3 t`), the trace shows `u = 1`,
/// saturated the whole horizon (2 s).
#[test]
fn constant_command_is_clipped_all_the_time() -> Res {
    let mut cl = integrator(0.0, 3.0);
    let run = simulate(
        &cl.plant(),
        &mut cl,
        &Vector1::new(0.0),
        &settings(2.0, Some(vec![1.0])),
        (),
    )?;
    assert!(
        (run.final_state[0] - 2.0).abs() < 1e-12,
        "{:?}",
        run.final_state
    );
    assert!(run.trace.iter().all(|r| (r.u[0] - 1.0).abs() < 1e-15));
    let sat = run.metrics.saturated_time_s.expect("measured with a limit");
    assert!((sat - 2.0).abs() < 1e-9, "{sat}");
    // ∫ uᵀu of the applied input: 1 · 2 s (not 9 · 2 s).
    assert!((run.metrics.control_energy - 2.0).abs() < 1e-6);
    Ok(())
}

/// `u = 2 − x` from `x = 0` under the limit 1: clipped to 1 until `x = 1` at `t = 1`, then
/// `x = 2 − e^{−(t − 1)}` unclipped. Saturated for 1 s (to half a step per switch), and the
/// final state is the closed form's. The applied input never exceeds the limit.
#[test]
fn saturation_ends_when_the_command_falls_within_the_limit() -> Res {
    let mut cl = integrator(-1.0, 2.0);
    let run = simulate(
        &cl.plant(),
        &mut cl,
        &Vector1::new(0.0),
        &settings(3.0, Some(vec![1.0])),
        (),
    )?;
    let sat = run.metrics.saturated_time_s.expect("measured with a limit");
    assert!((sat - 1.0).abs() <= 1e-3, "{sat}");
    let x_end = 2.0 - (-2.0_f64).exp();
    assert!(
        (run.final_state[0] - x_end).abs() < 1e-6,
        "{:?} vs {x_end}",
        run.final_state
    );
    assert!(run.trace.iter().all(|r| r.u[0].abs() <= 1.0));
    // At t = 0.5 the command is 1.5 and the applied input 1; at t = 2 both are 2 − x(2).
    let at = |t: f64| {
        run.trace
            .iter()
            .find(|r| (r.t - t).abs() < 1e-9)
            .expect("row")
    };
    assert!((at(0.5).u[0] - 1.0).abs() < 1e-15);
    assert!((at(2.0).u[0] - (-1.0_f64).exp()).abs() < 1e-6);
    Ok(())
}

/// A limit that never acts changes nothing but adds `saturated_time_s = 0`; without a limit
/// the metric is absent from `metrics.json`.
#[test]
fn an_idle_limit_changes_nothing() -> Res {
    let mut a = integrator(-1.0, 0.5);
    let free = simulate(
        &a.plant(),
        &mut a,
        &Vector1::new(0.0),
        &settings(1.0, None),
        (),
    )?;
    let mut b = integrator(-1.0, 0.5);
    let idle = simulate(
        &b.plant(),
        &mut b,
        &Vector1::new(0.0),
        &settings(1.0, Some(vec![f64::INFINITY])),
        (),
    )?;
    assert_eq!(free.final_state, idle.final_state);
    assert_eq!(free.metrics.saturated_time_s, None);
    assert_eq!(idle.metrics.saturated_time_s, Some(0.0));
    let json = serde_json::to_value(&free.metrics)?;
    assert!(json.get("saturated_time_s").is_none());
    let json = serde_json::to_value(&idle.metrics)?;
    assert_eq!(json["saturated_time_s"], 0.0);
    Ok(())
}

#[test]
fn bad_limits_are_refused_by_index() {
    for (limit, index) in [
        (vec![0.0], "input_limit[1]"),
        (vec![-1.0], "input_limit[1]"),
        (vec![f64::NAN], "input_limit[1]"),
    ] {
        let mut cl = integrator(0.0, 1.0);
        let err = simulate(
            &cl.plant(),
            &mut cl,
            &Vector1::new(0.0),
            &settings(1.0, Some(limit)),
            (),
        )
        .expect_err("refused");
        assert!(
            matches!(&err, Error::InvalidSetting { name, .. } if name == index),
            "{err:?}"
        );
    }
    let mut cl = integrator(0.0, 1.0);
    let err = simulate(
        &cl.plant(),
        &mut cl,
        &Vector1::new(0.0),
        &settings(1.0, Some(vec![1.0, 2.0])),
        (),
    )
    .expect_err("refused");
    assert!(
        matches!(
            err,
            Error::DimensionMismatch {
                expected: 1,
                got: 2,
                ..
            }
        ),
        "{err:?}"
    );
}
