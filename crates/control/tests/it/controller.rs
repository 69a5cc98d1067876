//! The controller: initial weights (SPEC §10 [R7]), the discrete-time loop, the ControlLaw
//! trait, baselines, and the error variants.

use control::{
    ComputedTorquePd, ControlLaw, Controller, ControllerSettings, Error, FeedforwardOnly, Fixed,
    InitialWeights, Linearise, LqrProjection, ManipulatorController, RunningCost,
};
use critic::{Basis, PolynomialBasis};
use dynamics::{LinearInParameters, LinearSystem, Manipulator, PaperReference, Reference};
use nalgebra::{DVector, Matrix1, Matrix2, SMatrix, Vector2, Vector4};

type Res = Result<(), Box<dyn std::error::Error>>;

fn x0() -> Vector4<f64> {
    Vector4::new(0.4, 1.1, 0.0, 0.0)
}

#[test]
fn analytic_linearisation_matches_finite_differences() -> Res {
    let m = Manipulator::paper();
    let (a, b) = m.linearisation_at_origin()?;
    let (af, bf) = dynamics::linearise(&m, &Vector4::zeros(), &Vector2::zeros(), 1e-5)?;
    assert!((a - af).amax() < 1e-8, "{a} {af}");
    assert!((b - bf).amax() < 1e-8);
    Ok(())
}

/// The LQR value `P` of SPEC §10 (`Q = 8 I₄`, `R = I₂`) on the paper's plant.
fn spec_lqr_value() -> Result<SMatrix<f64, 4, 4>, control::Error> {
    let (a, b) = Manipulator::paper().linearisation_at_origin()?;
    control::initial::lqr_value(
        &a,
        &b,
        &(SMatrix::<f64, 4, 4>::identity() * 8.0),
        &SMatrix::<f64, 2, 2>::identity(),
    )
}

/// SPEC §10's LQR value projected on `basis` by least squares over the paper's reference.
fn least_squares_w0(
    basis: &PolynomialBasis<8>,
) -> Result<DVector<f64>, Box<dyn std::error::Error>> {
    let samples =
        control::initial::projection_samples::<4, 8, _>(&PaperReference, control::PROJECTION_SPAN);
    let p = spec_lqr_value()?;
    let p_d = nalgebra::DMatrix::from_column_slice(4, 4, p.as_slice());
    Ok(critic::project_quadratic(basis, &p_d, &samples)?)
}

/// Issue 12: the paper's projection rule is chosen, not recognised by the basis's feature
/// names. Chosen, it gives the weights of SPEC §10's closed rule bit for bit (what the paper's
/// basis got before, by name); `Controller::new` projects by least squares whatever the basis.
#[test]
fn the_paper_rule_is_chosen_explicitly_and_gives_the_closed_rules_weights() -> Res {
    let rule = critic::paper_projection(&spec_lqr_value()?);
    let settings = ControllerSettings::pp();
    let chosen = Controller::with_lqr_projection(
        Manipulator::paper(),
        PaperReference,
        PolynomialBasis::<8>::paper(),
        &settings,
        LqrProjection::PaperRule,
    )?;
    assert_eq!(chosen.initial_weights(), &rule);
    // The paper's controller chooses it.
    let paper = ManipulatorController::paper(&settings)?;
    assert_eq!(paper.initial_weights(), &rule);
    // The default is the general rule, for the paper's basis too.
    let general = Controller::new(
        Manipulator::paper(),
        PaperReference,
        PolynomialBasis::<8>::paper(),
        &settings,
    )?;
    let least_squares = least_squares_w0(&PolynomialBasis::<8>::paper())?;
    assert_eq!(general.initial_weights(), &least_squares);
    assert!((general.initial_weights() - &rule).amax() > 1e-3);
    Ok(())
}

/// A basis other than the paper's gets the general rule from `Controller::new`, and the
/// paper's rule, which needs 23 features, is refused for it (no panic, no silent fallback).
#[test]
fn another_basis_gets_least_squares_and_the_paper_rule_is_refused_for_it() -> Res {
    let settings = ControllerSettings::pp();
    let basis = PolynomialBasis::<8>::quadratic_e();
    let c = Controller::new(
        Manipulator::paper(),
        PaperReference,
        basis.clone(),
        &settings,
    )?;
    assert_eq!(c.initial_weights(), &least_squares_w0(&basis)?);
    let refused = Controller::with_lqr_projection(
        Manipulator::paper(),
        PaperReference,
        basis.clone(),
        &settings,
        LqrProjection::PaperRule,
    )
    .err()
    .ok_or("the paper's rule on a 10-feature basis must be refused")?;
    assert!(
        matches!(
            &refused,
            Error::DimensionMismatch { expected: 23, got, .. } if *got == basis.len()
        ),
        "{refused}"
    );
    Ok(())
}

#[test]
fn projected_lqr_weights_have_the_spec_norm() -> Res {
    let c = ManipulatorController::paper(&ControllerSettings::pp())?;
    let w0 = c.initial_weights();
    assert_eq!(w0.len(), 23);
    assert!((w0.norm() - 91.4497).abs() < 1e-4, "|W0| = {}", w0.norm());
    // The projection rule: W17 = W19, W21 = W23, and e1e2-type terms absent.
    assert!((w0[16] - w0[18]).abs() < 1e-12 && (w0[20] - w0[22]).abs() < 1e-12);
    let z = ManipulatorController::paper(&ControllerSettings::paper_pp())?;
    assert!(z.initial_weights().amax() < 1e-300);
    Ok(())
}

#[test]
fn zero_weights_give_the_feedforward() -> Res {
    let mut c = ManipulatorController::paper(&ControllerSettings::paper_otcp())?;
    let t = 0.7;
    let u = c.u(t, &x0())?;
    let xr = PaperReference.x_r(t);
    let nu = c.problem().feedforward(t, &xr)?;
    assert!((u - nu).amax() < 1e-12);
    let w = DVector::zeros(23);
    let ctrl = ControlLaw::control(&mut c, t, &x0(), &w)?;
    assert!(ctrl.mu.amax() < 1e-300 && (ctrl.u - nu).amax() < 1e-12);
    Ok(())
}

#[test]
fn discrete_time_loop_learns_and_stays_finite() -> Res {
    let mut c = ManipulatorController::paper(&ControllerSettings::pp())?;
    let m = Manipulator::paper();
    let dt = 1e-3;
    let mut x = x0();
    let w0 = c.weights().clone();
    for i in 0..500 {
        let t = f64::from(i) * dt;
        let u = c.u(t, &x)?;
        c.update(t, &x, dt)?;
        // Explicit Euler plant for the test (a real loop has the hardware here).
        x += dynamics::ControlAffine::xdot(&m, &x, &u) * dt;
    }
    assert!(c.weights().iter().all(|v| v.is_finite()));
    assert!((c.weights() - w0).norm() > 0.0, "weights moved");
    assert!(c.critic().buffer().stored() > 0);
    assert!(matches!(
        c.update(0.5, &x, -1.0),
        Err(Error::InvalidSetting { .. })
    ));
    Ok(())
}

#[test]
fn set_weights_checks_the_length() -> Res {
    let mut c = ManipulatorController::paper(&ControllerSettings::otcp())?;
    assert!(matches!(
        c.set_weights(&DVector::zeros(3)),
        Err(Error::DimensionMismatch {
            expected: 23,
            got: 3,
            ..
        })
    ));
    c.set_weights(&DVector::from_element(23, 0.5))?;
    assert!((c.weights()[4] - 0.5).abs() < 1e-15);
    Ok(())
}

fn pp_cost() -> Result<RunningCost<4, 2>, Error> {
    Ok(ControllerSettings::pp().validate::<4, 2>()?.cost().clone())
}

#[test]
fn computed_torque_on_the_reference_is_the_feedforward() -> Res {
    let mut b = ComputedTorquePd::new(Manipulator::paper(), PaperReference, pp_cost()?)?;
    let none = DVector::zeros(0);
    for k in 0..20 {
        let t = 0.37 * f64::from(k);
        let xr = PaperReference.x_r(t);
        let c = b.control(t, &xr, &none)?;
        assert!(
            c.mu.amax() < 1e-10 * (1.0 + c.u.amax()),
            "t = {t}: {}",
            c.mu
        );
    }
    // Off the reference the PD acts: mu = M0 (-Kp e_q) at rest with xr(0) velocities 0.
    let c = b.control(0.0, &x0(), &none)?;
    assert!(c.mu.norm() > 0.5);
    assert!(!b.learns() && b.parameter_count() == 0);
    Ok(())
}

#[test]
fn feedforward_and_fixed_critic_baselines() -> Res {
    let mut f =
        FeedforwardOnly::<_, _, 4, 2, 8>::new(Manipulator::paper(), PaperReference, pp_cost()?)?;
    let c = f.control(1.0, &x0(), &DVector::zeros(0))?;
    assert!(c.mu.amax() < 1e-300 && !f.learns());
    let ctrl = ManipulatorController::paper(&ControllerSettings::pp())?;
    let mut fixed = Fixed(ctrl);
    let w = fixed.initial_parameters();
    let mut out = DVector::from_element(23, 1.0);
    fixed.parameter_rate(0.0, &x0(), &w, &mut out)?;
    assert!(out.amax() < 1e-300 && !fixed.learns());
    let c = fixed.control(0.0, &x0(), &w)?;
    assert!(c.mu.norm() > 0.0);
    Ok(())
}

/// One test per error variant, each reached through a real code path.
#[test]
fn every_error_variant_is_reachable_and_displays_its_data() -> Res {
    // DimensionMismatch: D != 2 N.
    let e = control::TrackingProblem::<_, _, 4, 2, 6>::new(
        Manipulator::paper(),
        PaperReference,
        pp_cost()?,
    )
    .err()
    .ok_or("expected an error")?;
    assert!(matches!(
        e,
        Error::DimensionMismatch {
            expected: 8,
            got: 6,
            ..
        }
    ));
    assert!(e.to_string().contains("expected 8, got 6"));
    // InvalidSetting.
    let mut s = ControllerSettings::pp();
    s.r[0] = 0.0;
    let e = s.validate::<4, 2>().err().ok_or("expected an error")?;
    assert!(e.to_string().contains("r[1]"), "{e}");
    // Ppf.
    let mut s = ControllerSettings::pp();
    if let control::CostSettings::Prescribed(p) = &mut s.cost {
        p.k[0] = -1.0;
    }
    assert!(matches!(s.validate::<4, 2>(), Err(Error::Ppf(_))));
    // Critic (law settings rejected by the critic).
    let mut s = ControllerSettings::pp();
    s.buffer.capacity = 0;
    assert!(matches!(
        ManipulatorController::paper(&s),
        Err(Error::Critic(_))
    ));
    // Dynamics: g = 0 has no left inverse.
    let plant = LinearSystem::<2, 1>::new(Matrix2::identity(), SMatrix::<f64, 2, 1>::zeros())?;
    let reference =
        dynamics::LinearReference::<2>::new(Matrix2::zeros(), nalgebra::Vector2::new(1.0, 0.0))?;
    let cost = RunningCost::<2, 1>::quadratic(Matrix2::identity(), Matrix1::new(1.0))?;
    let e = control::TrackingProblem::<_, _, 2, 1, 4>::new(plant, reference, cost)
        .err()
        .ok_or("expected an error")?;
    assert!(matches!(e, Error::Dynamics(_)), "{e}");
    // NonFinite: a NaN state gives a NaN input.
    let mut c = ManipulatorController::paper(&ControllerSettings::otcp())?;
    let e = c
        .u(0.0, &Vector4::new(f64::NAN, 0.0, 0.0, 0.0))
        .err()
        .ok_or("expected an error")?;
    assert!(
        matches!(e, Error::NonFinite { ref what, index: 1, .. } if what == "state"),
        "{e}"
    );
    // CostUndefined (from the critic's type).
    let e = Error::from(critic::CostUndefined {
        index: 7,
        time: 30.5,
        value: 0.53,
        bound: 0.52,
    });
    assert!(matches!(e, Error::CostUndefined { index: 7, .. }));
    assert!(e.to_string().contains("component 7"));
    // The controller's learning step outside the funnel reports the crossing.
    let mut c = ManipulatorController::paper(&ControllerSettings::pp())?;
    let far = PaperReference.x_r(0.0) + Vector4::new(0.0, 0.0, 0.0, 0.5);
    let e = c.update(0.0, &far, 1e-3).err().ok_or("expected an error")?;
    assert!(
        matches!(
            e,
            Error::Critic(critic::Error::CostUndefined { index: 4, .. })
                | Error::CostUndefined { index: 4, .. }
        ),
        "{e}"
    );
    // ControlUndefined: the PPC law with e2 beyond its position funnel.
    let mut ppc = control::LowComplexityPpc::new(
        Manipulator::paper(),
        PaperReference,
        pp_cost()?,
        &control::PpcSettings::default(),
    )?;
    let off = PaperReference.x_r(0.0) + Vector4::new(0.0, 0.3, 0.0, 0.0);
    let e = ppc
        .control(0.0, &off, &DVector::zeros(0))
        .err()
        .ok_or("expected an error")?;
    assert!(matches!(e, Error::ControlUndefined { index: 2, .. }), "{e}");
    assert!(e.to_string().contains("position error e_q 2 = 0.3"), "{e}");
    Ok(())
}

#[test]
fn generic_plants_use_the_least_squares_projection() -> Res {
    // The linear tracking problem of SPEC §8 with a quadratic basis on eta.
    let plant = LinearSystem::<2, 1>::new(
        Matrix2::new(0.0, 1.0, -1.0, -1.0),
        SMatrix::<f64, 2, 1>::new(0.0, 1.0),
    )?;
    let reference = dynamics::LinearReference::<2>::new(
        Matrix2::new(0.0, 1.0, -1.0, 0.0),
        nalgebra::Vector2::new(1.0, 0.0),
    )?;
    let basis = critic::PolynomialBasis::<4>::quadratic()?;
    let mut s = ControllerSettings::otcp();
    s.cost = control::CostSettings::Quadratic { q: vec![1.0; 2] };
    s.r = vec![1.0];
    s.initial_weights = InitialWeights::Lqr { q: vec![1.0; 2] };
    let c = Controller::<_, _, _, 2, 1, 4>::new(plant, reference, basis, &s)?;
    // Regulation part in e: P_ee = [[1.37841, 0.41421], [0.41421, 0.68179]] (SPEC §8), so
    // with [e1², e1e2, e1xr1, e1xr2, e2², e2xr1, e2xr2, xr1², xr1xr2, xr2²] the exact fit is
    // [P11, 2 P12, 0, 0, P22, 0, ...].
    let w = c.initial_weights();
    let expected = [
        1.37841,
        2.0 * 0.41421,
        0.0,
        0.0,
        0.68179,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ];
    assert_eq!(w.len(), 10);
    for (k, (a, b)) in w.iter().zip(expected).enumerate() {
        assert!((a - b).abs() < 2e-5, "w{} = {a}, expected {b}", k + 1);
    }
    Ok(())
}

/// RK4's two middle stages share their time, so `rates` keeps the reference part (`x_r`, `y`,
/// `nu`) of its last point. It must serve only that time and only that model: at a kept time
/// with another state, and after `set_model` at the same time, `rates` gives what the separate
/// methods (which keep nothing) give, bit for bit.
#[test]
fn rates_keep_the_reference_part_only_for_its_time_and_model() -> Res {
    let mut c = ManipulatorController::paper(&ControllerSettings::pp())?;
    let w = c.initial_parameters();
    let n = w.len();
    let t = 0.25;
    let x = c.reference(t) + Vector4::new(0.05, -0.03, 0.02, 0.01);
    let separate = |c: &mut ManipulatorController, x: &Vector4<f64>| -> Result<_, Error> {
        let mut out = DVector::zeros(n);
        let control = c.control(t, x, &w)?;
        c.parameter_rate(t, x, &w, &mut out)?;
        Ok((control, out))
    };
    let shared = |c: &mut ManipulatorController, x: &Vector4<f64>| -> Result<_, Error> {
        let mut out = DVector::zeros(n);
        let r = c.rates(t, x, &w, &mut out)?;
        Ok((r.control, out))
    };
    let first = shared(&mut c, &x)?;
    assert_eq!(first, separate(&mut c, &x)?);
    // The same time, another state: the kept reference part, a new plant part.
    let moved = x + Vector4::new(0.01, -0.02, 0.01, 0.0);
    let second = shared(&mut c, &moved)?;
    assert_eq!(second, separate(&mut c, &moved)?);
    assert_ne!(second.0.u, first.0.u);
    // The same time and state under another model: the kept part must not be used.
    let theta = Manipulator::paper().parameters() * 1.2;
    let other = dynamics::ManipulatorParams::from_vector(&theta).validate()?;
    c.set_model(other, &w)?;
    let third = shared(&mut c, &x)?;
    assert_eq!(third, separate(&mut c, &x)?);
    assert_ne!(third.0.nu, first.0.nu);
    Ok(())
}
