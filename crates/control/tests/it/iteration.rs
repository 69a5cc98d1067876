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

/// One round at t = 0 with two candidates, certified over 4 s: on the paper's arm one of them
/// passes.
fn one_round() -> PolicyIterationSettings {
    PolicyIterationSettings {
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
    }
}

#[test]
fn a_switched_policy_is_no_worse_than_the_start_from_x0() -> Res {
    let mut c = controller(one_round())?;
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

/// `slowest_decay_rate` against the closed form: on `ẋ = A x + B u` with `V = eᵀ P e`, the
/// policy is `u = −R⁻¹ Bᵀ P e + ν` and the loop about the reference is `A − B R⁻¹ Bᵀ P`,
/// whose eigenvalues solve `λ² + (1 + p22) λ + 1 = 0` for `A = [[0, 1], [−1, −1]]`, `B = [0,
/// 1]`, `R = 1` and `P = diag(1, p22)` (the `e1 e2` weight 0).
#[test]
fn the_slowest_decay_rate_is_that_of_the_linear_closed_loop() -> Res {
    use control::{CostSettings, InitialWeights};
    use dynamics::{LinearReference, LinearSystem};
    use nalgebra::{Matrix2, SMatrix, Vector2};
    let plant = LinearSystem::<2, 1>::new(
        Matrix2::new(0.0, 1.0, -1.0, -1.0),
        SMatrix::<f64, 2, 1>::new(0.0, 1.0),
    )?;
    let reference =
        LinearReference::<2>::new(Matrix2::new(0.0, 1.0, -1.0, 0.0), Vector2::new(1.0, 0.0))?;
    let basis =
        PolynomialBasis::<4>::new(vec![[2, 0, 0, 0], [1, 1, 0, 0], [0, 2, 0, 0]], vec![1.0; 3])?;
    let mut s = ControllerSettings::otcp();
    s.cost = CostSettings::Quadratic { q: vec![1.0; 2] };
    s.r = vec![1.0];
    s.initial_weights = InitialWeights::Zero;
    let mut c = Controller::new(plant, reference, basis, &s)?;
    for (p22, tol) in [
        (1.0, 1e-4),
        (0.25, 1e-7),
        (-0.25, 1e-7),
        (-1.0, 1e-7),
        (-1.5, 1e-7),
    ] {
        // λ = (−(1 + p22) ± sqrt((1 + p22)² − 4)) / 2; here (1 + p22)² < 4 but for p22 = 1
        // (a double root at −1): Re λ = −(1 + p22) / 2.
        let want = (1.0 + p22) / 2.0;
        let w = DVector::from_vec(vec![1.0, 0.0, p22]);
        let got = c
            .slowest_decay_rate(0.3, &w, 6.3)
            .expect("a finite linearisation");
        // The double root of p22 = 1 is sensitive to the differences' round-off (~sqrt): a
        // looser tolerance there.
        assert!((got - want).abs() < tol, "p22 = {p22}: {got} vs {want}");
    }
    Ok(())
}

/// With a decay rate no policy reaches, every candidate is refused before its rollouts, and
/// counted; without the test the same round switches (the first test).
#[test]
fn a_candidate_that_decays_too_slowly_is_refused() -> Res {
    let pi = PolicyIterationSettings {
        min_decay_rate: Some(1e3),
        ..one_round()
    };
    let mut c = controller(pi.clone())?;
    let w0 = c.initial_weights().clone();
    c.before_step(0.0, &x0(), &w0)?;
    let report = c.iteration_report().expect("the rule's report");
    assert_eq!(
        (report.accepted, report.refused_unstable),
        (0, 2),
        "{report:?}"
    );
    assert_eq!(report.refused_cost + report.refused_funnel, 0, "{report:?}");
    // The start itself decays at a finite positive rate on the paper's arm.
    let rate = c.slowest_decay_rate(0.0, &w0, 6.3).expect("finite");
    assert!(rate > 0.0 && rate < 1e3, "{rate}");
    let bad = PolicyIterationSettings {
        min_decay_rate: Some(f64::NAN),
        ..pi
    };
    let Err(e) = controller(bad) else {
        panic!("a NaN min_decay_rate was accepted");
    };
    assert!(e.to_string().contains("min_decay_rate"), "{e}");
    Ok(())
}
