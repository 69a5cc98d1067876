//! The start designed again on a new model (`Controller::redesign_start`): the same `W0` as a
//! controller built on that model from the start (the independent answer: the constructor's
//! own projection), by either projection rule; nothing for a given start or once the
//! policy-iteration rule has switched.

use control::{
    AdaptiveModel, ControlLaw, Controller, ControllerSettings, InitialWeights,
    ManipulatorController,
};
use critic::{LawRule, PolicyIterationSettings, PolynomialBasis};
use dynamics::{LinearInParameters, Manipulator, PaperReference};
use nalgebra::{DVector, SVector, Vector4};

type Res = Result<(), Box<dyn std::error::Error>>;
type Ctl = Controller<Manipulator, PaperReference, PolynomialBasis<8>, 4, 2, 8>;

/// The paper's arm with its first link 40 % lighter and every friction 30 % higher.
fn lighter() -> Manipulator {
    let f = [0.6, 1.0, 0.9, 1.3, 1.3, 1.3, 1.3];
    let n = Manipulator::paper().parameters();
    Manipulator::paper()
        .with_parameters(&SVector::<f64, 7>::from_fn(|i, _| n[i] * f[i]))
        .expect("physical")
}

fn quadratic(plant: Manipulator, settings: &ControllerSettings) -> Result<Ctl, control::Error> {
    Controller::new(
        plant,
        PaperReference,
        PolynomialBasis::<8>::quadratic_e(),
        settings,
    )
}

fn rel(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

/// Least squares (the cached unit projections summed) and the paper's closed rule, for the
/// `Q = 8 I` start and the LQR-PP start: after `set_model`, the redesigned `W0`, the leakage
/// anchor and the start the simulator's loop reports are those of a controller built on the
/// new model.
#[test]
fn the_redesigned_start_is_the_start_built_on_the_new_model() -> Res {
    let mut pp = ControllerSettings::pp();
    pp.initial_weights = InitialWeights::Lqr { q: vec![8.0; 4] };
    let mut lqr_pp = ControllerSettings::pp();
    lqr_pp.initial_weights = InitialWeights::LqrPp { design_time: 0.0 };
    for settings in [&pp, &lqr_pp] {
        let mut c = quadratic(Manipulator::paper(), settings)?;
        let w_nominal = c.initial_weights().clone();
        let direct = quadratic(lighter(), settings)?.initial_weights().clone();
        assert!(rel(&w_nominal, &direct) > 1e-2, "the models' starts differ");
        c.set_model(lighter(), &w_nominal)?;
        assert!(c.redesign_start()?);
        assert!(
            rel(c.initial_weights(), &direct) < 1e-10,
            "{}",
            rel(c.initial_weights(), &direct)
        );
        assert_eq!(c.critic().anchor(), c.initial_weights());
        assert_eq!(
            AdaptiveModel::start_parameters(&c),
            Some(c.initial_weights())
        );
        // Back on the nominal model: the nominal start again (the map is linear in P).
        c.set_model(Manipulator::paper(), &w_nominal)?;
        c.redesign_start()?;
        assert!(rel(c.initial_weights(), &w_nominal) < 1e-10);
        // The simulator's start of a fresh loop is unchanged: the constructor's.
        assert_eq!(
            quadratic(Manipulator::paper(), settings)?.initial_parameters(),
            w_nominal
        );
    }
    // The paper's basis and closed projection rule.
    let mut c = ManipulatorController::paper(&pp)?;
    let w_nominal = c.initial_weights().clone();
    let direct = Controller::with_lqr_projection(
        lighter(),
        PaperReference,
        PolynomialBasis::<8>::paper(),
        &pp,
        control::LqrProjection::PaperRule,
    )?
    .initial_weights()
    .clone();
    c.set_model(lighter(), &w_nominal)?;
    assert!(c.redesign_start()?);
    assert!(rel(c.initial_weights(), &direct) < 1e-12);
    Ok(())
}

/// A given start is not a design: nothing changes.
#[test]
fn a_given_start_is_never_redesigned() -> Res {
    let mut s = ControllerSettings::pp();
    let w = quadratic(Manipulator::paper(), &s)?
        .initial_weights()
        .clone();
    s.initial_weights = InitialWeights::Given(w.iter().copied().collect());
    let mut c = quadratic(Manipulator::paper(), &s)?;
    c.set_model(lighter(), &w)?;
    assert!(!c.redesign_start()?);
    assert_eq!(c.initial_weights(), &w);
    assert_eq!(c.critic().anchor(), &w);
    Ok(())
}

/// Once the policy-iteration rule has switched to a policy of its own, the start stays: the
/// accepted policy is the rule's, not a design of the model.
#[test]
fn no_redesign_after_the_rule_switched() -> Res {
    let mut s = ControllerSettings::pp();
    s.law.k_c = 0.0;
    s.law.k_e = 0.0;
    s.law.leakage = 20.0;
    s.law.rule = LawRule::PolicyIteration(PolicyIterationSettings {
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
    });
    let mut c = quadratic(Manipulator::paper(), &s)?;
    let w0 = c.initial_weights().clone();
    // Before any round: a redesign moves the start and the rule's accepted policy with it.
    c.set_model(lighter(), &w0)?;
    assert!(c.redesign_start()?);
    let redesigned = c.initial_weights().clone();
    c.set_model(Manipulator::paper(), &w0)?;
    c.redesign_start()?;
    // A round at t = 0 (the same problem as the rule's own test: one candidate passes).
    c.before_step(0.0, &Vector4::new(0.4, 1.1, 0.0, 0.0), &w0)?;
    assert_eq!(c.iteration_report().map(|r| r.accepted), Some(1));
    let anchor = c.critic().anchor().clone();
    c.set_model(lighter(), &w0)?;
    assert!(!c.redesign_start()?);
    assert!(rel(c.initial_weights(), &w0) < 1e-10);
    assert_eq!(c.critic().anchor(), &anchor);
    assert!(rel(&redesigned, &w0) > 1e-2);
    Ok(())
}
