//! The CARE solver on the CAREX benchmark collection (Abels & Benner 1999, SLICOT Working
//! Note 1999-14; generators in `support/carex.rs`).
//!
//! Every solved example is checked by what the stabilising solution is: symmetric, `A − BK`
//! Hurwitz (nalgebra's eigenvalues, independent of the solver's faer ones), relative residual
//! ≤ 1e-10 recomputed here (or `10 κ(R) u` for 2.2, whose `R` becomes singular as eps → 0), and a fixed point of Newton's method (one more Newton step, solved
//! here by an independent Kronecker LU, moves `P` by at most the conditioning-scaled rounding).
//! Where the collection documents the exact solution, `P` is compared with it to the accuracy
//! its condition number allows: `‖P − X‖/‖X‖ ≤ 20 κ u`, with `u` the unit roundoff and
//! `κ = ‖Ω⁻¹‖ (‖Q‖ + 2 ‖A‖ ‖X‖ + ‖G‖ ‖X‖²) / ‖X‖` the relative condition number of the CARE
//! (Kenney & Hewer 1990; `Ω(Z) = A_Kᵀ Z + Z A_K`, `‖Ω⁻¹‖` = 1 / σ_min of its Kronecker matrix,
//! computed here) — the ill-conditioned members (2.1 as eps → 0, 2.3 and 2.6 as eps → ∞, 2.4
//! as eps → 0) are included with their κ.

use crate::support;

use critic::care::{solve_care_with, CareOptions, MAX_CARE_ORDER};
use critic::Error;
use nalgebra::DMatrix;
use support::carex::{self, Example};

/// Unit roundoff of f64.
const U: f64 = f64::EPSILON / 2.0;

fn g_of(e: &Example) -> DMatrix<f64> {
    let ri = e.r.clone().try_inverse().expect("R invertible");
    &e.b * ri * e.b.transpose()
}

fn residual(e: &Example, p: &DMatrix<f64>) -> f64 {
    let g = g_of(e);
    let atp = e.a.transpose() * p;
    let pa = p * &e.a;
    let pgp = p * &g * p;
    let res = &atp + &pa - &pgp + &e.q;
    res.norm() / (atp.norm() + pa.norm() + pgp.norm() + e.q.norm())
}

/// Kronecker matrix of `Z ↦ A_Kᵀ Z + Z A_K` (column-major vec).
fn kron_operator(ak: &DMatrix<f64>) -> DMatrix<f64> {
    let n = ak.nrows();
    let mut l = DMatrix::zeros(n * n, n * n);
    for j in 0..n {
        for i in 0..n {
            for k in 0..n {
                l[(i + n * j, k + n * j)] += ak[(k, i)];
                l[(i + n * j, i + n * k)] += ak[(k, j)];
            }
        }
    }
    l
}

/// The relative condition number κ of the module docs, at the solution `x`.
fn condition(e: &Example, x: &DMatrix<f64>) -> f64 {
    let g = g_of(e);
    let ak = &e.a - &g * x;
    let sv = kron_operator(&ak).singular_values();
    let omega_inv = 1.0 / sv.min();
    omega_inv * (e.q.norm() + 2.0 * e.a.norm() * x.norm() + g.norm() * x.norm().powi(2)) / x.norm()
}

/// One Newton step from `p`, solved by a Kronecker LU: returns `‖N‖ / ‖P‖`.
fn newton_step(e: &Example, p: &DMatrix<f64>) -> f64 {
    let n = p.nrows();
    let g = g_of(e);
    let ak = &e.a - &g * p;
    let res = e.a.transpose() * p + p * &e.a - p * &g * p + &e.q;
    let rhs = DMatrix::from_fn(n * n, 1, |k, _| -res[(k % n, k / n)]);
    let sol = kron_operator(&ak)
        .full_piv_lu()
        .solve(&rhs)
        .expect("Ω invertible");
    sol.norm() / p.norm()
}

struct Report {
    p: DMatrix<f64>,
    residual: f64,
}

/// Solves `e` and checks the properties of the module docs; returns P.
fn check(e: &Example, semidefinite_q: bool) -> Report {
    let opts = CareOptions {
        require_semidefinite_q: semidefinite_q,
        ..CareOptions::default()
    };
    let sol = solve_care_with(&e.a, &e.b, &e.q, &e.r, &opts)
        .unwrap_or_else(|err| panic!("CAREX {}: {err}", e.name));
    let p = sol.p.clone();
    let n = p.nrows();
    assert!(
        (&p - p.transpose()).norm() <= 1e-14 * p.norm(),
        "{}: P symmetric",
        e.name
    );
    // 1e-10, or what a nearly singular R allows (G = B R⁻¹ Bᵀ is known to 10 κ(R) u).
    let r_ev = e.r.clone().symmetric_eigen().eigenvalues;
    let bound = 1e-10_f64.max(10.0 * r_ev.max() / r_ev.min() * U);
    let res = residual(e, &p);
    assert!(
        res <= bound && sol.residual <= bound,
        "{}: residual {res:e} (reported {:e}, bound {bound:e})",
        e.name,
        sol.residual
    );
    let k = e.r.clone().try_inverse().expect("R invertible") * e.b.transpose() * &p;
    // Two inverses of R agree to κ(R) u.
    let k_tol = 1e-12_f64.max(10.0 * r_ev.max() / r_ev.min() * U);
    assert!(
        (&k - &sol.k).norm() <= k_tol * k.norm(),
        "{}: K differs by {:e}",
        e.name,
        (&k - &sol.k).norm() / k.norm()
    );
    let abscissa = (&e.a - &e.b * &k)
        .complex_eigenvalues()
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        abscissa < 0.0,
        "{}: closed loop abscissa {abscissa}",
        e.name
    );
    assert!(
        sol.closed_loop_abscissa < 0.0
            && (sol.closed_loop_abscissa - abscissa).abs() <= 1e-6 * abscissa.abs().max(1.0),
        "{}: reported abscissa {} vs {abscissa}",
        e.name,
        sol.closed_loop_abscissa
    );
    if n <= 12 {
        let kappa = condition(e, &p);
        let step = newton_step(e, &p);
        assert!(
            step <= 20.0 * kappa * U + 1e-14,
            "{}: a Newton step moves P by {step:e} (κ = {kappa:e})",
            e.name
        );
        if let Some(x) = &e.x {
            let err = (&p - x).norm() / x.norm();
            let kappa_x = condition(e, x);
            assert!(
                err <= 20.0 * kappa_x * U,
                "{}: ‖P − X‖/‖X‖ = {err:e} > 20 κ u (κ = {kappa_x:e})",
                e.name
            );
        }
    } else if let Some(x) = &e.x {
        let err = (&p - x).norm() / x.norm();
        assert!(err <= 1e-12, "{}: ‖P − X‖/‖X‖ = {err:e}", e.name);
    }
    Report { p, residual: res }
}

#[test]
fn group_1_fixed_examples_with_their_solutions() {
    check(&carex::ex1_1(), true);
    check(&carex::ex1_2(), true);
}

#[test]
fn example_2_1_to_its_documented_conditioning() {
    for eps in [1.0, 1e-2, 1e-4, 1e-6] {
        check(&carex::ex2_1(eps), true);
    }
}

#[test]
fn example_2_1_at_eps_0_is_refused_as_unstabilisable() {
    let e = carex::ex2_1(0.0);
    let err = solve_care_with(&e.a, &e.b, &e.q, &e.r, &CareOptions::default())
        .expect_err("B = 0 and A has the eigenvalue 1");
    assert!(
        matches!(&err, Error::NoStabilisingSolution { reason }
            if reason.contains("not stabilisable") && reason.contains("λ = 1")),
        "{err}"
    );
}

#[test]
fn example_2_2_nearly_singular_r() {
    for eps in [1.0, 1e-4, 1e-8] {
        check(&carex::ex2_2(eps), true);
    }
}

#[test]
fn example_2_3_ill_conditioned_as_eps_grows() {
    for eps in [1.0, 1e2, 1e4, 1e6] {
        check(&carex::ex2_3(eps), true);
    }
}

#[test]
fn example_2_4_ill_conditioned_hamiltonian() {
    for eps in [1.0, 1e-2, 1e-4, 1e-7] {
        check(&carex::ex2_4(eps), true);
    }
}

#[test]
fn example_2_5_indefinite_q_near_the_axis() {
    for eps in [1.0, 0.5, 1e-2, 1e-4] {
        let e = carex::ex2_5(eps);
        // The regulator's contract refuses the indefinite Q by name ...
        let err = solve_care_with(&e.a, &e.b, &e.q, &e.r, &CareOptions::default())
            .expect_err("Q indefinite");
        assert!(
            matches!(&err, Error::InvalidSetting { name, .. } if name == "Q"),
            "{err}"
        );
        // ... the general CARE solves it.
        check(&e, false);
    }
}

#[test]
fn example_2_5_at_eps_0_is_refused_with_the_axis_eigenvalue() {
    let e = carex::ex2_5(0.0);
    let opts = CareOptions {
        require_semidefinite_q: false,
        ..CareOptions::default()
    };
    let err = solve_care_with(&e.a, &e.b, &e.q, &e.r, &opts).expect_err("eigenvalues ±i");
    assert!(
        matches!(&err, Error::NoStabilisingSolution { reason } if reason.contains("imaginary axis")),
        "{err}"
    );
}

#[test]
fn example_2_6_badly_scaled() {
    for eps in [1.0, 1e2, 1e4, 1e6] {
        check(&carex::ex2_6(eps), true);
    }
}

#[test]
fn examples_2_7_and_2_8_stiff_and_poorly_separated() {
    for eps in [1e-2, 1e-6] {
        check(&carex::ex2_7(eps), true);
    }
    for eps in [1.0, 1e-2, 1e-6] {
        check(&carex::ex2_8(eps), true);
    }
}

#[test]
fn example_3_1_vehicles() {
    check(&carex::ex3_1(20), true);
    check(&carex::ex3_1(5), true);
}

#[test]
fn example_3_2_circulant_with_its_solution() {
    check(&carex::ex3_2(6), true);
    check(&carex::ex3_2(64), true);
}

#[test]
fn example_4_1_ill_conditioned_chain() {
    for (n, q, r) in [(5, 1.0, 1.0), (21, 1.0, 1.0), (10, 100.0, 0.01)] {
        check(&carex::ex4_1(n, q, r), true);
    }
}

#[test]
fn example_4_2_heat_flow() {
    check(&carex::ex4_2(10, 0.01, 1.0, 1.0), true);
    check(&carex::ex4_2(100, 0.01, 1.0, 1.0), true);
}

#[test]
fn example_4_3_springs_and_masses_at_n_200() {
    check(&carex::ex4_3(5, 4.0, 4.0, 1.0), true);
    check(&carex::ex4_3(30, 4.0, 4.0, 1.0), true);
    let big = check(&carex::ex4_3(100, 4.0, 4.0, 1.0), true);
    assert_eq!(big.p.nrows(), 200);
    assert!(big.residual <= 1e-10);
}

#[test]
fn sizes_above_the_bound_are_refused_before_allocating() {
    let n = MAX_CARE_ORDER + 1;
    // Shapes only are checked first: a 1 × 1 `A` with n + 1 rows of B is a mismatch, and an
    // n + 1 square A is refused by its order.
    let a = DMatrix::<f64>::zeros(n, n);
    let b = DMatrix::<f64>::zeros(n, 1);
    let err = solve_care_with(
        &a,
        &b,
        &DMatrix::zeros(n, n),
        &DMatrix::identity(1, 1),
        &CareOptions::default(),
    )
    .expect_err("too large");
    assert!(
        matches!(&err, Error::DimensionMismatch { what, expected, got }
            if what.contains("MAX_CARE_ORDER") && *expected == MAX_CARE_ORDER && *got == n),
        "{err}"
    );
}

#[test]
fn newton_refinement_is_what_makes_the_badly_scaled_members_accurate() {
    // 2.6 at eps = 1e6: the sign function alone leaves a relative residual far above 1e-10
    // (about 1e-5), refused as such; the Newton–Kleinman steps bring it to rounding level.
    let e = carex::ex2_6(1e6);
    let no_newton = CareOptions {
        max_newton_steps: 0,
        ..CareOptions::default()
    };
    let err = solve_care_with(&e.a, &e.b, &e.q, &e.r, &no_newton).expect_err("unrefined");
    assert!(
        matches!(&err, Error::NoConvergence { residual, .. } if *residual > 1e-8),
        "{err}"
    );
    let sol = solve_care_with(&e.a, &e.b, &e.q, &e.r, &CareOptions::default()).expect("refined");
    assert!(sol.newton_steps >= 1 && sol.residual <= 1e-14, "{sol:?}");
    assert_eq!(sol.method, critic::CareMethod::SignFunctionNewtonKleinman);
}
