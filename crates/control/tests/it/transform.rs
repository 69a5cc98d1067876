//! The tracking-to-regulation transform (SPEC §1) and the running costs (SPEC §2, §4).

use control::{
    check_eta_dim, split, stack, ControllerSettings, CostSettings, Error, RunningCost,
    TrackingProblem,
};
use critic::Problem;
use dynamics::{ControlAffine, Manipulator, PaperReference, Reference};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2, Vector4};
use proptest::prelude::*;

fn pp_cost() -> RunningCost<4, 2> {
    ControllerSettings::pp()
        .validate::<4, 2>()
        .map(|v| v.cost().clone())
        .unwrap_or_else(|e| panic!("{e}"))
}

fn problem() -> TrackingProblem<Manipulator, PaperReference, 4, 2, 8> {
    TrackingProblem::new(Manipulator::paper(), PaperReference, pp_cost())
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn d_must_be_twice_n() {
    assert!(check_eta_dim::<4, 8>().is_ok());
    let err =
        TrackingProblem::<_, _, 4, 2, 7>::new(Manipulator::paper(), PaperReference, pp_cost())
            .err();
    assert_eq!(
        err,
        Some(Error::DimensionMismatch {
            what: "D = dim eta (must be 2 N)".into(),
            field: None,
            expected: 8,
            got: 7
        })
    );
}

#[test]
fn stack_and_split_are_inverse() {
    let e = Vector4::new(1.0, 2.0, 3.0, 4.0);
    let xr = Vector4::new(5.0, 6.0, 7.0, 8.0);
    let eta: SVector<f64, 8> = stack(&e, &xr);
    assert_eq!(eta.as_slice(), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
    let (e2, xr2) = split::<4, 8>(&eta);
    assert_eq!((e2, xr2), (e, xr));
}

/// [R1]: the feedforward keeps the plant on the reference, `f(x_r) + g(x_r) nu = y(x_r)`.
#[test]
fn feedforward_keeps_the_plant_on_the_reference() {
    let p = problem();
    for k in 0..200 {
        let t = 0.05 * f64::from(k);
        let xr = PaperReference.x_r(t);
        let nu = p.feedforward(t, &xr).unwrap_or_else(|e| panic!("{e}"));
        let lhs = Manipulator::paper().xdot(&xr, &nu);
        let rhs = PaperReference.y(&xr);
        assert!((lhs - rhs).amax() <= 1e-12 * (1.0 + rhs.amax()), "t = {t}");
    }
}

/// The generic left inverse gives the same feedforward as the manipulator's closed form.
#[test]
fn closed_form_and_generic_left_inverse_agree() {
    let m = Manipulator::paper();
    for k in 0..50 {
        let xr = PaperReference.x_r(0.3 * f64::from(k));
        let closed = m.g_plus(&xr).unwrap_or_else(|e| panic!("{e}"));
        let generic = dynamics::left_inverse(&m.g(&xr), &xr).unwrap_or_else(|e| panic!("{e}"));
        assert!((closed - generic).amax() <= 1e-9 * closed.amax());
    }
}

proptest! {
    /// `etadot = F(eta) + G(eta) mu` equals `[xdot − y(x_r); y(x_r)]` with `u = mu + nu`.
    #[test]
    fn auxiliary_dynamics_match_the_plant(
        e in prop::array::uniform4(-0.5f64..0.5),
        t in 0.0f64..20.0,
        mu in prop::array::uniform2(-5.0f64..5.0),
    ) {
        let p = problem();
        let xr = PaperReference.x_r(t);
        let e = Vector4::from(e);
        let mu = Vector2::from(mu);
        let eta: SVector<f64, 8> = stack(&e, &xr);
        let lhs = p.drift(&eta, t) + p.input_matrix(&eta, t) * mu;
        let nu = p.feedforward(t, &xr).unwrap_or_else(|e| panic!("{e}"));
        let x = e + xr;
        let xdot = Manipulator::paper().xdot(&x, &(mu + nu));
        let y = PaperReference.y(&xr);
        let rhs: SVector<f64, 8> = stack(&(xdot - y), &y);
        prop_assert!((lhs - rhs).amax() <= 1e-10 * (1.0 + rhs.amax()));
    }
}

#[test]
fn quadratic_cost_value() {
    let s = ControllerSettings::otcp()
        .validate::<4, 2>()
        .unwrap_or_else(|e| panic!("{e}"));
    let c = s.cost();
    let e = Vector4::new(1.0, -1.0, 0.5, 0.0);
    let mu = Vector2::new(1.0, 2.0);
    let v = c
        .evaluate(&e, &Vector4::zeros(), &mu, 0.0)
        .unwrap_or_else(|e| panic!("{e:?}"));
    assert!((v - (8.0 * 2.25 + 5.0)).abs() <= 1e-12);
    assert!(!c.is_time_varying());
    assert!(c.rho(1.0).is_none());
}

#[test]
fn prescribed_cost_knows_its_time_dependence_and_maps_indices() {
    let c = pp_cost();
    assert!(c.is_time_varying());
    let rho0 = c.rho(0.0).unwrap_or_else(|| panic!("prescribed"));
    assert!((rho0[0] - control::PAPER_RHO_0).abs() <= 1e-15);
    let rho_late = c.rho(1000.0).unwrap_or_else(|| panic!("prescribed"));
    assert!((rho_late[2] - control::PAPER_RHO_INF).abs() <= 1e-12);
    // e3 beyond alpha3 rho3(t) = 0.25 rho(t).
    let t = 5.0;
    let b3 = 0.25 * c.rho(t).unwrap_or_else(|| panic!("prescribed"))[2];
    let e = Vector4::new(0.0, 0.0, 1.01 * b3, 0.0);
    let err = c
        .evaluate(&e, &Vector4::zeros(), &Vector2::zeros(), t)
        .err();
    let err = err.unwrap_or_else(|| panic!("outside the funnel"));
    assert_eq!(err.index, 3);
    assert!((err.time - t).abs() <= 1e-12);
    assert!((err.bound - b3).abs() <= 1e-12);
    // The reference barrier (loose, beta rho_0 = 10.47): x_r4 = 11 -> index N + 4 = 8.
    let xr = Vector4::new(0.0, 0.0, 0.0, 11.0);
    let err = c
        .evaluate(&Vector4::zeros(), &xr, &Vector2::zeros(), t)
        .err();
    assert_eq!(err.map(|c| c.index), Some(8));
    // Inside: finite, positive, and = P + mu^T R mu.
    let v = c.evaluate(
        &Vector4::new(0.01, 0.0, 0.0, 0.0),
        &xr.map(|_| 0.1),
        &Vector2::new(1.0, 0.0),
        t,
    );
    let v = v.unwrap_or_else(|e| panic!("{e:?}"));
    assert!(v > 1.0 && v.is_finite());
}

#[test]
fn paper_pp_cost_costs_a_replayed_point_at_its_time() {
    // With rho_r = rho (paper), the same x_r is inside at t = 0 and outside at t = 60.
    let c = ControllerSettings::paper_pp()
        .validate::<4, 2>()
        .unwrap_or_else(|e| panic!("{e}"));
    let xr = Vector4::new(0.0, 0.0, 0.9, 0.0);
    assert!(c.cost().state_cost(&Vector4::zeros(), &xr, 0.0).is_ok());
    let err = c.cost().state_cost(&Vector4::zeros(), &xr, 60.0).err();
    assert_eq!(err.map(|e| e.index), Some(7));
}

#[test]
fn cost_constructors_reject_bad_matrices() {
    let q = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 0.0, 1.0);
    assert!(matches!(
        RunningCost::<2, 1>::quadratic(q, SMatrix::<f64, 1, 1>::new(1.0)),
        Err(Error::InvalidSetting { .. })
    ));
    let q = Matrix2::new(-1.0, 0.0, 0.0, 1.0);
    assert!(matches!(
        RunningCost::<2, 1>::quadratic(q, SMatrix::<f64, 1, 1>::new(1.0)),
        Err(Error::InvalidSetting { .. })
    ));
    assert!(matches!(
        RunningCost::<2, 1>::quadratic(Matrix2::identity(), SMatrix::<f64, 1, 1>::new(0.0)),
        Err(Error::InvalidSetting { .. })
    ));
    assert!(matches!(
        RunningCost::<2, 1>::quadratic(
            Matrix2::identity() * f64::NAN,
            SMatrix::<f64, 1, 1>::new(1.0)
        ),
        Err(Error::InvalidSetting { .. })
    ));
    let _ = CostSettings::Quadratic { q: vec![1.0; 2] };
}
