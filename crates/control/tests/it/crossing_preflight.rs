//! The crossing pre-flight both ways: the shipped `pp` configuration is not warned; a funnel
//! that closes faster than the start's slowest mode is warned (rates and start), and the fixed
//! start then does cross on the model (an RK4 closed loop written here); the paper's gains
//! are warned by the step check, and its number is the critic's own stiffness formula.

use control::{
    crossing_preflight, Controller, ControllerSettings, CostSettings, CrossingPreflightSettings,
    InitialWeights, ManipulatorController,
};
use critic::PolynomialBasis;
use dynamics::{ControlAffine, Manipulator, PaperReference, Reference};
use nalgebra::{SVector, Vector4};
use ppf::PpfSpec;

type Res = Result<(), Box<dyn std::error::Error>>;

/// The suites' start.
fn x0() -> Vector4<f64> {
    Vector4::new(0.4, 1.1, 0.0, 0.0)
}

fn settings() -> CrossingPreflightSettings {
    CrossingPreflightSettings {
        samples: 200,
        horizon: 20.0,
        ..CrossingPreflightSettings::default()
    }
}

/// `pp` with every funnel's rate `l` and the LQR start's `q`.
fn pp_with(l: f64, q: f64) -> ControllerSettings {
    let mut s = ControllerSettings::pp();
    if let CostSettings::Prescribed(p) = &mut s.cost {
        for rho in &mut p.rho {
            if let PpfSpec::Exponential { l: rate, .. } = rho {
                *rate = l;
            }
        }
    }
    s.initial_weights = InitialWeights::Lqr { q: vec![q; 4] };
    s
}

/// The fixed policy of `c` (weights never updated) on its own model from `x0` with RK4 at
/// 1 ms: the first time (s) the error leaves the funnel, `None` when it stays inside over
/// `horizon`.
fn first_exit<S, R, B>(
    c: &mut Controller<S, R, B, 4, 2, 8>,
    plant: &S,
    horizon: f64,
) -> Result<Option<f64>, Box<dyn std::error::Error>>
where
    S: ControlAffine<4, 2>,
    R: Reference<4>,
    B: critic::Basis<8>,
{
    let dt = 1e-3;
    let mut x = x0();
    let steps = (horizon / dt).round() as usize;
    for k in 0..steps {
        let t = k as f64 * dt;
        let mut f = |t: f64, x: &SVector<f64, 4>| -> Result<SVector<f64, 4>, control::Error> {
            Ok(plant.xdot(x, &c.u(t, x)?))
        };
        let k1 = f(t, &x)?;
        let k2 = f(t + 0.5 * dt, &(x + k1 * (0.5 * dt)))?;
        let k3 = f(t + 0.5 * dt, &(x + k2 * (0.5 * dt)))?;
        let k4 = f(t + dt, &(x + k3 * dt))?;
        x += (k1 + 2.0 * k2 + 2.0 * k3 + k4) * (dt / 6.0);
        let e = x - c.problem().reference().x_r(t + dt);
        let b = c
            .problem()
            .cost()
            .error_funnel()
            .ok_or("a prescribed cost has a funnel")?
            .bounds(t + dt);
        if (0..4).any(|i| e[i].abs() >= b[i]) {
            return Ok(Some(t + dt));
        }
    }
    Ok(None)
}

#[test]
fn the_shipped_pp_configuration_is_not_warned() -> Res {
    for basis in [
        PolynomialBasis::<8>::paper(),
        PolynomialBasis::<8>::quadratic_e(),
    ] {
        let c = Controller::new(
            Manipulator::paper(),
            PaperReference,
            basis,
            &ControllerSettings::pp(),
        )?;
        let p = crossing_preflight(&c, &x0(), &settings())?;
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
        assert!(
            p.step_ratio > 0.0 && p.step_ratio <= 0.5,
            "{}",
            p.step_ratio
        );
        // rho = (rho_0 - rho_inf) e^{-0.1 t} + rho_inf shrinks fastest at t = 0, at
        // 0.1 (rho_0 - rho_inf) / rho_0 = 0.095 1/s.
        assert!((p.funnel_rate - 0.095).abs() < 1e-3, "{}", p.funnel_rate);
        assert!(p.funnel_rate_at.1 < 0.02, "{:?}", p.funnel_rate_at);
        assert!(p.slowest_closed_loop_rate > p.funnel_rate);
        let ratio = p.predicted_funnel_ratio.ok_or("a funnel")?;
        assert!(ratio < 1.0, "{ratio}");
    }
    Ok(())
}

#[test]
fn a_funnel_faster_than_the_start_is_warned_and_the_start_does_cross() -> Res {
    // Funnel rate 3 1/s against a weak LQR start (q = 0.05).
    let plant = Manipulator::paper();
    let s = pp_with(3.0, 0.05);
    let mut c = Controller::new(
        plant,
        PaperReference,
        PolynomialBasis::<8>::quadratic_e(),
        &s,
    )?;
    let p = crossing_preflight(&c, &x0(), &settings())?;
    assert!(p.slowest_closed_loop_rate < p.funnel_rate, "{p:?}");
    assert!(
        p.warnings.iter().any(|w| w.contains("controller.cost.rho")),
        "{:?}",
        p.warnings
    );
    let ratio = p.predicted_funnel_ratio.ok_or("a funnel")?;
    assert!(ratio >= 1.0, "{ratio}");
    assert!(
        p.warnings.iter().any(|w| w.contains("run.x0")),
        "{:?}",
        p.warnings
    );
    // The nonlinear model with the fixed start crosses, as predicted.
    let exit = first_exit(&mut c, &plant, 20.0)?;
    assert!(exit.is_some(), "the warned start keeps the funnel");
    // pp's own start from the same place keeps the funnel over the same span.
    let mut kept = Controller::new(
        plant,
        PaperReference,
        PolynomialBasis::<8>::quadratic_e(),
        &ControllerSettings::pp(),
    )?;
    assert_eq!(first_exit(&mut kept, &plant, 20.0)?, None);
    Ok(())
}

#[test]
fn the_papers_gains_are_warned_by_the_step_check() -> Res {
    // pp with the paper's k_c = 100, k_e = 10 (SPEC §10: they cross the e4 barrier within a
    // second even from the LQR start).
    let mut s = ControllerSettings::pp();
    s.law.k_c = 100.0;
    s.law.k_e = 10.0;
    let paper = crossing_preflight(&ManipulatorController::paper(&s)?, &x0(), &settings())?;
    let pp = crossing_preflight(
        &ManipulatorController::paper(&ControllerSettings::pp())?,
        &x0(),
        &settings(),
    )?;
    // The stiffness is linear in the gains (no normalisation, no leakage): ten times pp's.
    assert!(
        (paper.step_ratio / pp.step_ratio - 10.0).abs() < 1e-9,
        "{} vs {}",
        paper.step_ratio,
        pp.step_ratio
    );
    assert!(paper.step_ratio > 0.5, "{}", paper.step_ratio);
    assert!(
        paper
            .warnings
            .iter()
            .any(|w| w.contains("controller.law.k_c")),
        "{:?}",
        paper.warnings
    );
    Ok(())
}

#[test]
fn bad_settings_are_errors() -> Res {
    let c = ManipulatorController::paper(&ControllerSettings::pp())?;
    for bad in [
        CrossingPreflightSettings {
            dt: 0.0,
            ..settings()
        },
        CrossingPreflightSettings {
            prediction_dt: f64::NAN,
            ..settings()
        },
        CrossingPreflightSettings {
            horizon: -1.0,
            ..settings()
        },
        CrossingPreflightSettings {
            samples: 0,
            ..settings()
        },
    ] {
        assert!(crossing_preflight(&c, &x0(), &bad).is_err(), "{bad:?}");
    }
    let nan = Vector4::new(f64::NAN, 0.0, 0.0, 0.0);
    assert!(crossing_preflight(&c, &nan, &settings()).is_err());
    Ok(())
}
