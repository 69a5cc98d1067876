//! The basis pre-flight (SPEC §12) against known answers: the paper's basis loses exactly the
//! six directions of the reference's relations; a quadratic basis over eta on a circular
//! reference loses the direction of its invariant; the LQR value's residual against an
//! independent least-squares fit with the closed-form `P` of SPEC §8; admissibility of `W0`.

use control::{
    basis_check::preflight_samples, basis_preflight, BasisPreflightSettings, Controller,
    ControllerSettings, CostSettings, InitialWeights, ManipulatorController,
};
use critic::PolynomialBasis;
use dynamics::{LinearReference, LinearSystem, Manipulator, PaperReference};
use nalgebra::{DMatrix, DVector, Matrix2, SMatrix, Vector2, Vector4};

type Res = Result<(), Box<dyn std::error::Error>>;

/// The PP-OTCP funnel at t = 0: `alpha_i rho_0`.
fn paper_box() -> Vector4<f64> {
    let rho0 = control::PAPER_RHO_0;
    Vector4::new(0.2, 0.25, 0.25, 0.25) * rho0
}

fn settings(samples: usize) -> BasisPreflightSettings {
    BasisPreflightSettings {
        samples,
        horizon: 100.0,
        seed: 7,
    }
}

#[test]
fn the_paper_basis_is_rank_17_of_23_with_six_named_null_directions() -> Res {
    let c = ManipulatorController::paper(&ControllerSettings::pp())?;
    let p = basis_preflight(&c, &paper_box(), &settings(300))?;
    assert_eq!((p.rank, p.required_rank, p.samples), (17, 23, 300));
    assert_eq!(p.null_space.len(), 6, "{:?}", p.null_space);
    // The relations x_r2² + x_r4² = 1 and 4 x_r1² + x_r3² = 1 times e1², e2² (which the
    // basis has alone) and e3², e4² (which it has only with x_r factors).
    for term in ["eta1^2]", "eta2^2]", "eta3^2*eta5^2", "eta4^2*eta6^2"] {
        assert!(
            p.null_space.iter().any(|d| d.contains(term)),
            "{term} in {:?}",
            p.null_space
        );
    }
    assert!(
        p.admissible,
        "the projected LQR start stabilises the linearisation"
    );
    assert!(p.max_closed_loop_real_part < 0.0);
    // e1e2, e3e4 are missing: the LQR value is not in the span.
    assert!(p.lqr_value_residual > 1e-3, "{}", p.lqr_value_residual);
    assert_eq!(p.warnings.len(), 2, "{:?}", p.warnings);
    Ok(())
}

#[test]
fn representable_bases_hold_the_lqr_value_and_w0_zero_is_not_admissible() -> Res {
    let plant = Manipulator::paper();
    let mut s = ControllerSettings::pp();
    for basis in [
        PolynomialBasis::<8>::quadratic_e(),
        PolynomialBasis::<8>::extended(),
    ] {
        let c = Controller::new(plant, PaperReference, basis, &s)?;
        let p = basis_preflight(&c, &paper_box(), &settings(200))?;
        assert!(p.lqr_value_residual < 1e-10, "{}", p.lqr_value_residual);
        assert!(p.admissible);
    }
    // quadratic_e is identifiable on the paper's reference; extended is not: each group
    // {c, c x_r5², c x_r6², c x_r7², c x_r8²} (c = e1e2 or e3e4) satisfies the two relations
    // c (x_r6² + x_r8²) = c and c (4 x_r5² + x_r7²) = c (rank 3 of 5 each), and e3², e4² add
    // one term and one relation each to the paper's 17: 17 + 3 + 3 = 23.
    let q = Controller::new(
        plant,
        PaperReference,
        PolynomialBasis::<8>::quadratic_e(),
        &s,
    )?;
    assert_eq!(basis_preflight(&q, &paper_box(), &settings(200))?.rank, 10);
    let x = Controller::new(plant, PaperReference, PolynomialBasis::<8>::extended(), &s)?;
    let px = basis_preflight(&x, &paper_box(), &settings(200))?;
    assert_eq!(px.rank, 23);
    assert_eq!(px.null_space.len(), 35 - px.rank);

    s.initial_weights = InitialWeights::Zero;
    let z = ManipulatorController::paper(&s)?;
    let p = basis_preflight(&z, &paper_box(), &settings(50))?;
    assert!(!p.admissible);
    assert!(p.max_closed_loop_real_part >= 0.0);
    assert!(
        p.warnings.iter().any(|w| w.contains("not stabilising")),
        "{:?}",
        p.warnings
    );
    Ok(())
}

/// The linear tracking problem of SPEC §8 on the circular reference `x_r' = [[0, 1], [−1,
/// 0]] x_r`, with a cost `eᵀe + mu²` and W0 = 0 (so the pre-flight's `P` is the LQR of the
/// cost itself, the closed form `P_ee` of SPEC §8).
fn circular(
    basis: PolynomialBasis<4>,
) -> Result<
    Controller<LinearSystem<2, 1>, LinearReference<2>, PolynomialBasis<4>, 2, 1, 4>,
    control::Error,
> {
    let plant = LinearSystem::<2, 1>::new(
        Matrix2::new(0.0, 1.0, -1.0, -1.0),
        SMatrix::<f64, 2, 1>::new(0.0, 1.0),
    )?;
    let reference =
        LinearReference::<2>::new(Matrix2::new(0.0, 1.0, -1.0, 0.0), Vector2::new(1.0, 0.0))?;
    let mut s = ControllerSettings::otcp();
    s.cost = CostSettings::Quadratic { q: vec![1.0; 2] };
    s.r = vec![1.0];
    s.initial_weights = InitialWeights::Zero;
    Controller::new(plant, reference, basis, &s)
}

#[test]
fn quadratic_over_eta_on_a_circular_reference_loses_the_invariant() -> Res {
    let c = circular(PolynomialBasis::<4>::quadratic()?)?;
    let p = basis_preflight(&c, &Vector2::new(0.3, 0.3), &settings(200))?;
    assert_eq!((p.rank, p.required_rank), (9, 10));
    // x_r1² + x_r2² is constant along the reference, so the regressor of the weight
    // direction eta3² + eta4² (equal weights) vanishes at every point.
    assert_eq!(p.null_space.len(), 1);
    let d = &p.null_space[0];
    assert!(d.contains("[eta3^2]") && d.contains("[eta4^2]"), "{d}");
    assert!(!d.contains("eta1"), "{d}");
    Ok(())
}

#[test]
fn the_lqr_value_residual_matches_an_independent_fit_with_the_closed_form_p() -> Res {
    // P_ee of SPEC §8 (closed form of the CARE of A = [[0, 1], [-1, -1]], B = [0, 1], Q = I, R = 1).
    let p_ee = Matrix2::new(1.37841, 0.41421, 0.41421, 0.68179);
    let error_box = Vector2::new(0.3, 0.2);
    let set = settings(150);
    // A basis without e1e2: [e1², e2²] only.
    let diag = PolynomialBasis::<4>::new(vec![[2, 0, 0, 0], [0, 2, 0, 0]], vec![1.0, 1.0])?;
    let c = circular(diag)?;
    let got = basis_preflight(&c, &error_box, &set)?.lqr_value_residual;
    let points = preflight_samples::<_, 2, 4>(c.problem().reference(), &error_box, &set)?;
    let a = DMatrix::from_fn(points.len(), 2, |s, k| points[s].1[k].powi(2));
    let v = DVector::from_fn(points.len(), |s, _| {
        let e = Vector2::new(points[s].1[0], points[s].1[1]);
        (e.transpose() * p_ee * e)[0]
    });
    let w = a.clone().svd(true, true).solve(&v, 1e-14)?;
    let want = (&a * w - &v).norm() / v.norm();
    assert!(want > 1e-2, "e1e2 matters: {want}");
    // P_ee is given to 5 digits: the residuals agree to that.
    assert!((got - want).abs() <= 1e-4 * want, "{got} vs {want}");
    // With e1e2 the value is exact.
    let full = circular(PolynomialBasis::<4>::quadratic_in(&[0, 1])?)?;
    assert!(basis_preflight(&full, &error_box, &set)?.lqr_value_residual < 1e-12);
    Ok(())
}

#[test]
fn bad_preflight_settings_are_typed_errors() -> Res {
    let c = ManipulatorController::paper(&ControllerSettings::pp())?;
    for (s, b) in [
        (settings(0), paper_box()),
        (
            BasisPreflightSettings {
                horizon: f64::NAN,
                ..settings(10)
            },
            paper_box(),
        ),
        (settings(10), Vector4::new(0.1, -0.1, 0.1, 0.1)),
    ] {
        let e = basis_preflight(&c, &b, &s).expect_err("invalid");
        assert!(matches!(e, control::Error::InvalidSetting { .. }), "{e}");
    }
    Ok(())
}

#[test]
fn the_lqr_pp_start_weights_the_funnel_and_is_admissible() -> Res {
    let mut s = ControllerSettings::pp();
    s.initial_weights = InitialWeights::LqrPp { design_time: 0.0 };
    let v = s.validate::<4, 2>()?;
    let q = v.cost().quadratic_approximation(0.0);
    // Independent: k_i / (alpha_i rho_0)².
    let k = [1.0, 0.3, 1.0, 1.0];
    let alpha = [0.2, 0.25, 0.25, 0.25];
    for i in 0..4 {
        let want = k[i] / (alpha[i] * control::PAPER_RHO_0).powi(2);
        assert!((q[(i, i)] - want).abs() <= 1e-12 * want, "Q{i}{i}");
    }
    // Second derivative of the barrier at e = 0 by central differences: 2 Q.
    let cost = v.cost();
    let xr = Vector4::new(0.5, 1.0, 0.0, 0.0);
    let h = 1e-4;
    for i in 0..4 {
        let mut e = Vector4::zeros();
        let c0 = cost
            .state_cost(&e, &xr, 0.0)
            .map_err(|e| format!("{e:?}"))?;
        e[i] = h;
        let cp = cost
            .state_cost(&e, &xr, 0.0)
            .map_err(|e| format!("{e:?}"))?;
        e[i] = -h;
        let cm = cost
            .state_cost(&e, &xr, 0.0)
            .map_err(|e| format!("{e:?}"))?;
        let d2 = (cp - 2.0 * c0 + cm) / (h * h);
        assert!((d2 - 2.0 * q[(i, i)]).abs() < 1e-4 * q[(i, i)], "{d2}");
    }
    let c = Controller::new(
        Manipulator::paper(),
        PaperReference,
        PolynomialBasis::<8>::quadratic_e(),
        &s,
    )?;
    assert!(basis_preflight(&c, &paper_box(), &settings(50))?.admissible);
    s.initial_weights = InitialWeights::LqrPp { design_time: -1.0 };
    assert!(s.validate::<4, 2>().is_err());
    Ok(())
}
