//! Closed-loop runs of the paper's manipulator.

use crate::paper_settings;

use control::{ControllerSettings, ManipulatorController};
use nalgebra::Vector4;
use sim::{simulate, trace_csv, Outcome, SimSettings};

type Res = Result<(), Box<dyn std::error::Error>>;

fn x0() -> Vector4<f64> {
    Vector4::new(0.4, 1.1, 0.0, 0.0)
}

fn short(horizon: f64) -> SimSettings<4> {
    paper_settings::manipulator(horizon)
}

#[test]
fn the_pp_working_configuration_stays_inside_the_funnel() -> Res {
    let mut c = ManipulatorController::paper(&ControllerSettings::pp())?;
    let run = simulate(
        &dynamics::Manipulator::paper(),
        &mut c,
        &x0(),
        &short(3.0),
        &mut |_| {},
    )?;
    assert_eq!(run.outcome, Outcome::Completed, "{:?}", run.metrics.failure);
    assert_eq!(run.metrics.steps, 3000);
    assert_eq!(run.trace.len(), 301);
    assert!(
        run.metrics.max_funnel_ratio.iter().all(|r| *r < 1.0),
        "{:?}",
        run.metrics.max_funnel_ratio
    );
    assert!(run.metrics.first_violation_time_s.is_none());
    assert!(run.metrics.cost_integral.is_some_and(f64::is_finite));
    let csv = trace_csv(&run.trace)?;
    assert!(!csv.contains("NaN") && !csv.contains("inf"));
    let p = run.preflight.ok_or("preflight")?;
    assert!(p.feasible);
    assert_eq!(run.metrics.replay, Some(critic::Replay::Reevaluated));
    assert_eq!(run.metrics.recorder, Some(sim::Recorder::SvMax));
    let b = run.metrics.buffer.as_ref().ok_or("buffer")?;
    assert_eq!(b.size, 25);
    assert!(b.stored > 0 && b.rank_b > 0);
    assert!(run
        .trace
        .last()
        .is_some_and(|r| r.buffer_stored == b.stored));
    // Every key of the contract is in the JSON.
    let v = serde_json::to_value(&run.metrics)?;
    for key in [
        "status",
        "failure",
        "t_end_s",
        "steps",
        "dt",
        "integrator",
        "replay",
        "recorder",
        "final_weights",
        "initial_weights",
        "weight_change_norm",
        "convergence_time_s",
        "convergence_time_paper_s",
        "wdot_norm_last_1s",
        "hjb_residual_rms",
        "converged",
        "max_funnel_ratio",
        "max_funnel_ratio_after_10s",
        "first_violation_time_s",
        "settling_time_s",
        "rms_error_last_20s",
        "control_energy",
        "cost_integral",
        "buffer",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert!(v["settling_time_s"].get("1e-2").is_some());
    Ok(())
}

#[test]
fn runs_are_deterministic_to_the_byte() -> Res {
    let mut bytes = Vec::new();
    for _ in 0..2 {
        let mut c = ManipulatorController::paper(&ControllerSettings::pp())?;
        let run = simulate(
            &dynamics::Manipulator::paper(),
            &mut c,
            &x0(),
            &short(1.5),
            &mut |_| {},
        )?;
        bytes.push((trace_csv(&run.trace)?, serde_json::to_string(&run.metrics)?));
    }
    assert_eq!(bytes[0], bytes[1]);
    Ok(())
}

#[test]
fn paper_pp_preflight_reports_the_reference_barrier() -> Res {
    // Over the 100 s horizon (a shorter run checks only its own horizon).
    let c = ManipulatorController::paper(&ControllerSettings::paper_pp())?;
    let p = sim::preflight_for(&c, &x0(), &paper_settings::manipulator(100.0))?;
    let f = p.failure.ok_or("failure")?;
    assert_eq!(f.index, 3);
    assert!((f.time_s - 30.566).abs() < 1e-3, "{}", f.time_s);
    Ok(())
}

#[test]
fn quadratic_suites_get_the_pp_preflight_for_information() -> Res {
    let mut c = ManipulatorController::paper(&ControllerSettings::otcp())?;
    let run = simulate(
        &dynamics::Manipulator::paper(),
        &mut c,
        &x0(),
        &short(0.1),
        &mut |_| {},
    )?;
    let p = run.preflight.ok_or("preflight")?;
    assert!(p.feasible, "{p:?}");
    assert!(p.reference_min_margin.is_some());
    Ok(())
}

#[test]
fn a_step_too_large_for_the_law_is_refused_before_it_is_taken() -> Res {
    let mut s = ControllerSettings::otcp();
    s.law.k_c = 1e7;
    let mut c = ManipulatorController::paper(&s)?;
    let run = simulate(
        &dynamics::Manipulator::paper(),
        &mut c,
        &x0(),
        &short(1.0),
        &mut |_| {},
    )?;
    let Outcome::StepTooLarge {
        time,
        dt,
        stiffness,
        bound,
    } = run.outcome
    else {
        return Err(format!("{:?}", run.outcome).into());
    };
    assert!(time.abs() < 1e-12 && (dt - 1e-3).abs() < 1e-15);
    assert!(stiffness > bound && (bound - 2.785).abs() < 1e-3);
    assert_eq!(run.metrics.status, sim::Status::StepTooLarge);
    let f = run.metrics.failure.ok_or("failure")?;
    assert_eq!(f.kind, sim::FailureKind::StepTooLarge);
    assert_eq!(run.metrics.steps, 0);
    // The initial point is recorded, nothing after it.
    assert_eq!(run.trace.len(), 1);
    Ok(())
}

/// The comparison cost integrates the same trapezoid as the loop's own cost: judged by its own
/// PP cost, a `pp` run's two integrals agree to round-off; a quadratic-cost run gets a finite
/// PP integral beside its own.
#[test]
fn the_comparison_cost_ranks_loops_on_one_cost() -> Res {
    let pp = ControllerSettings::pp();
    let control::CostSettings::Prescribed(p) = &pp.cost else {
        return Err("pp has a prescribed cost".into());
    };
    let cmp = sim::ComparisonCost {
        penalty: p.penalty::<4>()?,
        r: pp.r.clone(),
    };
    let settings = SimSettings {
        comparison_cost: Some(cmp),
        ..short(1.0)
    };
    let mut c = ManipulatorController::paper(&pp)?;
    let run = simulate(
        &dynamics::Manipulator::paper(),
        &mut c,
        &x0(),
        &settings,
        &mut |_| {},
    )?;
    let own = run.metrics.cost_integral.ok_or("own cost")?;
    let other = run
        .metrics
        .comparison_cost_integral
        .ok_or("comparison cost")?;
    assert!((own - other).abs() <= 1e-12 * own.abs(), "{own} vs {other}");
    let mut q = ManipulatorController::paper(&ControllerSettings::otcp())?;
    let run = simulate(
        &dynamics::Manipulator::paper(),
        &mut q,
        &x0(),
        &settings,
        &mut |_| {},
    )?;
    let own = run.metrics.cost_integral.ok_or("own cost")?;
    let other = run
        .metrics
        .comparison_cost_integral
        .ok_or("comparison cost")?;
    assert!(other.is_finite() && (own - other).abs() > 1e-6 * own.abs());
    // Without a comparison cost the key is null.
    assert!(simulate(
        &dynamics::Manipulator::paper(),
        &mut q,
        &x0(),
        &short(0.1),
        &mut |_| {}
    )?
    .metrics
    .comparison_cost_integral
    .is_none());
    Ok(())
}

/// A comparison cost whose `r` has not one entry per input was truncated by `zip` (issue 12):
/// it is refused, naming the length.
#[test]
fn a_comparison_cost_of_the_wrong_length_is_refused() -> Res {
    let pp = ControllerSettings::pp();
    let control::CostSettings::Prescribed(p) = &pp.cost else {
        return Err("pp has a prescribed cost".into());
    };
    let settings = SimSettings {
        comparison_cost: Some(sim::ComparisonCost {
            penalty: p.penalty::<4>()?,
            r: vec![0.1],
        }),
        ..short(0.1)
    };
    let mut c = ManipulatorController::paper(&pp)?;
    let e = simulate(
        &dynamics::Manipulator::paper(),
        &mut c,
        &x0(),
        &settings,
        (),
    )
    .err()
    .ok_or("refused")?;
    assert!(
        matches!(&e, sim::Error::DimensionMismatch { what, expected: 2, got: 1 } if what.contains("comparison_cost.r")),
        "{e}"
    );
    let settings = SimSettings {
        comparison_cost: Some(sim::ComparisonCost {
            penalty: p.penalty::<4>()?,
            r: vec![0.1, f64::NAN],
        }),
        ..short(0.1)
    };
    let e = simulate(
        &dynamics::Manipulator::paper(),
        &mut c,
        &x0(),
        &settings,
        (),
    )
    .err()
    .ok_or("refused")?;
    assert!(
        matches!(&e, sim::Error::InvalidSetting { name, .. } if name == "comparison_cost.r[2]"),
        "{e}"
    );
    Ok(())
}

/// The funnel has one source of truth: a controller with a prescribed cost is measured by its
/// own error funnel whatever the settings say; a quadratic-cost controller needs the
/// settings' funnel, and without one the run is refused (no panic, the setting named).
#[test]
fn the_metrics_funnel_is_the_controllers_own_when_it_has_one() -> Res {
    let plant = dynamics::Manipulator::paper();
    let mut c = ManipulatorController::paper(&ControllerSettings::pp())?;
    let paper = simulate(&plant, &mut c, &x0(), &short(0.2), ())?;
    let wide = ppf::Funnel::uniform([5.0; 4], ppf::ConstantPpf::new(1.0)?.into())?;
    let mut c = ManipulatorController::paper(&ControllerSettings::pp())?;
    let other = simulate(
        &plant,
        &mut c,
        &x0(),
        &short(0.2).with_metrics_funnel(Some(wide)),
        (),
    )?;
    assert_eq!(paper.metrics, other.metrics);
    let mut q = ManipulatorController::paper(&ControllerSettings::otcp())?;
    let e = simulate(
        &plant,
        &mut q,
        &x0(),
        &short(0.2).with_metrics_funnel(None),
        (),
    )
    .err()
    .ok_or("refused")?;
    assert!(
        matches!(&e, sim::Error::InvalidSetting { name, .. } if name == "metrics_funnel"),
        "{e}"
    );
    Ok(())
}

/// Measurement noise needs one standard deviation per state, each finite and `>= 0`.
#[test]
fn measurement_noise_is_checked() {
    assert!(matches!(
        sim::MeasurementNoise::<4>::new(&[0.1; 3], 1),
        Err(sim::Error::DimensionMismatch {
            expected: 4,
            got: 3,
            ..
        })
    ));
    assert!(matches!(
        sim::MeasurementNoise::<4>::new(&[0.0, -1.0, 0.0, 0.0], 1),
        Err(sim::Error::InvalidSetting { ref name, .. }) if name == "measurement_noise[2]"
    ));
    assert!(matches!(
        sim::MeasurementNoise::<4>::new(&[0.0; 4], 1),
        Ok(None)
    ));
}
