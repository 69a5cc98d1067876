//! The policy-iteration rule in the controller: a switched-to policy is certified on the model
//! (checked here by an independent RK4 rollout of the public discrete-time API), the weights
//! follow the accepted policy at the leakage rate, and the paper's law is untouched.

use control::{ControlLaw, Controller, ControllerSettings};
use critic::{LawRule, PolicyIterationSettings, PolynomialBasis};
use dynamics::{ControlAffine, Manipulator, PaperReference, Reference};
use nalgebra::{DVector, Vector4};

type Res = Result<(), Box<dyn std::error::Error>>;

fn x0() -> Vector4<f64> {
    Vector4::new(0.4, 1.1, 0.0, 0.0)
}

fn settings(pi: PolicyIterationSettings) -> ControllerSettings {
    let mut s = ControllerSettings::pp();
    s.law.k_c = 0.0;
    s.law.k_e = 0.0;
    s.law.leakage = 20.0;
    s.law.rule = LawRule::PolicyIteration(pi);
    s
}

type Ctl = Controller<Manipulator, PaperReference, PolynomialBasis<8>, 4, 2, 8>;

fn controller(pi: PolicyIterationSettings) -> Result<Ctl, control::Error> {
    Controller::new(
        Manipulator::paper(),
        PaperReference,
        PolynomialBasis::<8>::quadratic_e(),
        &settings(pi),
    )
}

/// The PP cost of the fixed policy `w` from `x0` over `horizon` s on the nominal plant, by
/// classical RK4 at `dt` with the cost integrated alongside; `None` if the funnel is crossed.
fn fixed_cost(c: &mut Ctl, w: &DVector<f64>, horizon: f64, dt: f64) -> Option<f64> {
    let plant = Manipulator::paper();
    c.set_weights(w).ok()?;
    let rate = |c: &mut Ctl, t: f64, x: &Vector4<f64>| -> Option<(Vector4<f64>, f64)> {
        let u = c.u(t, x).ok()?;
        let x_r = PaperReference.x_r(t);
        let nu = c.problem().feedforward(t, &x_r).ok()?;
        let theta = ControlLaw::running_cost(c, t, x, &(u - nu)).ok()?;
        Some((plant.xdot(x, &u), theta))
    };
    let (mut x, mut j) = (x0(), 0.0);
    let steps = (horizon / dt).round() as usize;
    for k in 0..steps {
        let t = k as f64 * dt;
        let (k1, c1) = rate(c, t, &x)?;
        let (k2, c2) = rate(c, t + dt / 2.0, &(x + k1 * (dt / 2.0)))?;
        let (k3, c3) = rate(c, t + dt / 2.0, &(x + k2 * (dt / 2.0)))?;
        let (k4, c4) = rate(c, t + dt, &(x + k3 * dt))?;
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        j += (c1 + 2.0 * c2 + 2.0 * c3 + c4) * (dt / 6.0);
    }
    Some(j)
}

#[test]
fn a_switched_policy_is_no_worse_than_the_start_from_x0() -> Res {
    let pi = PolicyIterationSettings {
        period: 1.0,
        stop: Some(0.0),
        samples: 120,
        designs: 2,
        iterations: 2,
        reference_span: 6.3,
        lookahead: 4.0,
        window: 4.0,
        certify_horizon: 4.0,
        rollout_dt: 2e-3,
        ..PolicyIterationSettings::default()
    };
    let mut c = controller(pi)?;
    let w0 = c.initial_weights().clone();
    c.before_step(0.0, &x0(), &w0)?;
    let report = c.iteration_report().expect("the rule's report");
    assert_eq!(report.rounds, 1);
    // Measured: one of the two candidates passes on this problem.
    assert_eq!(report.accepted, 1, "{report:?}");
    let anchor = c.critic().anchor().clone();
    assert!((&anchor - &w0).norm() > 1e-3 * w0.norm());
    let j0 = fixed_cost(&mut c, &w0, 4.0, 2e-3).expect("W0 keeps the funnel");
    let j1 = fixed_cost(&mut c, &anchor, 4.0, 2e-3).expect("the switched policy keeps it");
    assert!(j1 <= j0, "certified {j1} > start {j0}");
    // A second call at the same time is no new round (stop = 0).
    c.before_step(0.001, &x0(), &w0)?;
    assert_eq!(c.iteration_report().map(|r| r.rounds), Some(1));
    // The weights follow the accepted policy through the leakage: Ẇ = −σ (W − W_a).
    let mut wdot = DVector::zeros(w0.len());
    c.parameter_rate(0.0, &x0(), &w0, &mut wdot)?;
    let expect = (&anchor - &w0) * 20.0;
    assert!((&wdot - &expect).norm() < 1e-9 * expect.norm());
    Ok(())
}

#[test]
fn the_paper_law_has_no_rounds() -> Res {
    let c = Controller::new(
        Manipulator::paper(),
        PaperReference,
        PolynomialBasis::<8>::quadratic_e(),
        &ControllerSettings::pp(),
    )?;
    assert!(c.iteration_report().is_none());
    // And the rule's settings are validated when the controller is built.
    let bad = PolicyIterationSettings {
        spread: 0.0,
        ..PolicyIterationSettings::default()
    };
    assert!(controller(bad).is_err());
    Ok(())
}
