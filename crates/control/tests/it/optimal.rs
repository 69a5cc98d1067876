//! The iLQR yardstick (SPEC §15): the LQ answer (discrete Riccati on the same discretisation,
//! and the CARE for a long horizon), monotone descent, a vanishing gradient at the solution,
//! the barrier derivatives, and the same code on a second plant (a pendulum with a funnel).

use control::optimal::state_derivatives;
use control::{
    Controller, ControllerSettings, Fixed, Linearise, OptimalControl, OptimalSettings,
    PrescribedSettings, RunningCost, Termination, TrackingProblem,
};
use dynamics::{ControlAffine, LinearReference, LinearSystem};
use nalgebra::{matrix, vector, DMatrix, SMatrix, SVector};
use ppf::PpfSpec;

type Res = Result<(), Box<dyn std::error::Error>>;

type LinearProblem = TrackingProblem<LinearSystem<2, 1>, LinearReference<2>, 2, 1, 4>;

/// `xdot = [[0, 1], [−1, −1]] x + [0, 1]ᵀ u`, regulated to 0 (`x_r ≡ 0`), `Q = diag(1, 2)`,
/// `R = 0.5`.
fn linear_problem() -> Result<LinearProblem, Box<dyn std::error::Error>> {
    let plant = LinearSystem::new(matrix![0.0, 1.0; -1.0, -1.0], matrix![0.0; 1.0])?;
    let reference = LinearReference::new(SMatrix::zeros(), SVector::zeros())?;
    let cost = RunningCost::quadratic(matrix![1.0, 0.0; 0.0, 2.0], matrix![0.5])?;
    Ok(TrackingProblem::new(plant, reference, cost)?)
}

fn settings(horizon: f64, mesh_dt: f64, substeps: usize) -> OptimalSettings {
    OptimalSettings {
        horizon,
        mesh_dt,
        substeps,
        tolerance: 1e-12,
        max_iterations: 50,
        fd_step: 1e-6,
    }
}

/// The exact optimum of the discretised LQ problem, built independently of the solver: the RK4
/// sub-step of a linear system with constant input is `x ← Φ x + Γ u`, `Φ = Σ_{i≤4} (hA)^i/i!`,
/// `Γ = h Σ_{i≤3} (hA)^i/(i+1)! B`; the interval's trapezoid cost is a quadratic form in
/// `(x_k, u_k)`; then the finite-horizon discrete Riccati recursion with cross terms.
fn discrete_lq_optimum(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    s: &OptimalSettings,
    x0: &DMatrix<f64>,
) -> f64 {
    let n = a.nrows();
    let m = b.ncols();
    let h = s.mesh_dt / s.substeps as f64;
    let ha = a * h;
    let id = DMatrix::<f64>::identity(n, n);
    let ha2 = &ha * &ha;
    let ha3 = &ha2 * &ha;
    let ha4 = &ha3 * &ha;
    let phi = &id + &ha + &ha2 / 2.0 + &ha3 / 6.0 + &ha4 / 24.0;
    let gamma = (&id + &ha / 2.0 + &ha2 / 6.0 + &ha3 / 24.0) * b * h;
    // x_j = Φ^j x + Ψ_j u over the interval.
    let mut phij = id.clone();
    let mut psij = DMatrix::<f64>::zeros(n, m);
    let mut qxx = DMatrix::<f64>::zeros(n, n);
    let mut qxu = DMatrix::<f64>::zeros(n, m);
    let mut quu = r * s.mesh_dt;
    for j in 0..=s.substeps {
        let w = if j == 0 || j == s.substeps {
            0.5 * h
        } else {
            h
        };
        qxx += phij.transpose() * q * &phij * w;
        qxu += phij.transpose() * q * &psij * w;
        quu += psij.transpose() * q * &psij * w;
        psij = &phi * &psij + &gamma;
        phij = &phi * &phij;
    }
    // After the loop phij = Φ^{s+1}; the interval map is Φ^s, Ψ_s.
    let ad = {
        let mut p = id.clone();
        for _ in 0..s.substeps {
            p = &phi * &p;
        }
        p
    };
    let bd = {
        let mut p = DMatrix::<f64>::zeros(n, m);
        for _ in 0..s.substeps {
            p = &phi * &p + &gamma;
        }
        p
    };
    let k = (s.horizon / s.mesh_dt).round() as usize;
    let mut p = DMatrix::<f64>::zeros(n, n);
    for _ in 0..k {
        let sxu = &qxu + ad.transpose() * &p * &bd;
        let suu = &quu + bd.transpose() * &p * &bd;
        let sxx = &qxx + ad.transpose() * &p * &ad;
        let gain = suu
            .clone()
            .cholesky()
            .expect("Suu > 0")
            .solve(&sxu.transpose());
        p = &sxx - &sxu * gain;
        p = (&p + p.transpose()) / 2.0;
    }
    (x0.transpose() * p * x0)[0]
}

#[test]
fn linear_quadratic_problem_reaches_the_discrete_riccati_optimum() -> Res {
    let problem = linear_problem()?;
    let s = settings(4.0, 0.1, 4);
    let solver = OptimalControl::new(&problem, s)?;
    let x0 = vector![1.0, -0.5];
    let sol = solver.solve(&x0, &vec![SVector::zeros(); solver.intervals()])?;
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, -1.0]);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 2.0]);
    let r = DMatrix::from_element(1, 1, 0.5);
    let exact = discrete_lq_optimum(
        &a,
        &b,
        &q,
        &r,
        &s,
        &DMatrix::from_column_slice(2, 1, x0.as_slice()),
    );
    assert_eq!(sol.termination, Termination::Converged);
    let rel = (sol.cost - exact).abs() / exact;
    assert!(
        rel < 1e-9,
        "J = {} vs Riccati {exact} (rel {rel:e})",
        sol.cost
    );
    // The problem is quadratic and the Gauss–Newton model exact: Newton's step solves it at
    // once (up to the finite differences), a second one only confirms.
    assert!(sol.iterations <= 2, "{} iterations", sol.iterations);
    Ok(())
}

#[test]
fn long_horizon_linear_quadratic_optimum_approaches_the_care_value() -> Res {
    let problem = linear_problem()?;
    // 20 s: the closed loop's slowest pole (≈ −0.9) leaves e^{-36} of the value beyond.
    let x0 = vector![1.0, -0.5];
    let care = critic::care::care(
        &DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, -1.0]),
        &DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        &DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 2.0]),
        &DMatrix::from_element(1, 1, 0.5),
    )?;
    let v = (DMatrix::from_column_slice(1, 2, x0.as_slice())
        * &care
        * DMatrix::from_column_slice(2, 1, x0.as_slice()))[0];
    let mut errors = Vec::new();
    for mesh in [0.02, 0.01] {
        let solver = OptimalControl::new(&problem, settings(20.0, mesh, 1))?;
        let sol = solver.solve(&x0, &vec![SVector::zeros(); solver.intervals()])?;
        assert!(sol.converged());
        errors.push((sol.cost - v).abs() / v);
    }
    // Zero-order hold and the trapezoid rule: the gap to the continuous optimum is O(dt²)
    // (the first-order term vanishes at the optimum): halving the mesh divides it by ≈ 4.
    let ratio = errors[0] / errors[1];
    assert!(errors[1] < 2e-5, "relative gap to x0'Px0 {:e}", errors[1]);
    assert!((3.5..4.5).contains(&ratio), "{errors:?}, ratio {ratio}");
    Ok(())
}

#[test]
fn settings_are_validated() -> Res {
    let problem = linear_problem()?;
    let bad = [
        OptimalSettings {
            horizon: 0.0,
            ..settings(1.0, 0.1, 1)
        },
        OptimalSettings {
            horizon: 1.05,
            ..settings(1.0, 0.1, 1)
        },
        OptimalSettings {
            mesh_dt: f64::NAN,
            ..settings(1.0, 0.1, 1)
        },
        OptimalSettings {
            substeps: 0,
            ..settings(1.0, 0.1, 1)
        },
        OptimalSettings {
            tolerance: 0.0,
            ..settings(1.0, 0.1, 1)
        },
        OptimalSettings {
            max_iterations: 0,
            ..settings(1.0, 0.1, 1)
        },
        OptimalSettings {
            fd_step: 2.0,
            ..settings(1.0, 0.1, 1)
        },
    ];
    for s in bad {
        let err = OptimalControl::new(&problem, s).expect_err("invalid settings");
        assert!(
            matches!(err, control::Error::InvalidSetting { .. }),
            "{err}"
        );
    }
    let solver = OptimalControl::new(&problem, settings(1.0, 0.1, 1))?;
    let err = solver
        .solve(&vector![1.0, 0.0], &[SVector::zeros(); 3])
        .expect_err("wrong length");
    assert!(
        matches!(
            err,
            control::Error::DimensionMismatch {
                expected: 10,
                got: 3,
                ..
            }
        ),
        "{err}"
    );
    Ok(())
}

/// The pendulum of `examples/pendulum.rs`: `x = [q, q̇]`, `q̈ = −(g/l) sin q − b q̇ + u/(m l²)`.
#[derive(Clone)]
struct Pendulum;

impl ControlAffine<2, 1> for Pendulum {
    fn f(&self, x: &SVector<f64, 2>) -> SVector<f64, 2> {
        vector![x[1], -9.81 * x[0].sin() - 0.5 * x[1]]
    }
    fn g(&self, _x: &SVector<f64, 2>) -> SMatrix<f64, 2, 1> {
        matrix![0.0; 1.0]
    }
}

impl Linearise<2, 1> for Pendulum {}

fn pendulum_settings() -> ControllerSettings {
    let rho = PpfSpec::Exponential {
        rho_0: 1.0,
        rho_inf: 0.05,
        l: 0.5,
    };
    let funnel = PrescribedSettings::funnel(vec![rho; 2], vec![0.6, 2.0], vec![1.0, 0.1]);
    ControllerSettings::prescribed(funnel, vec![1.0])
}

fn pendulum_reference() -> Result<LinearReference<2>, dynamics::Error> {
    LinearReference::new(matrix![0.0, 1.0; -2.25, 0.0], vector![0.0, 0.75])
}

/// The same solver on a second plant, with the prescribed-performance barrier cost: from the
/// sample-and-hold LQR start it descends monotonically to a point where the gradient of `J`
/// (by finite differences of `J` itself, independent of the solver's adjoint) vanishes.
#[test]
fn pendulum_with_a_funnel_descends_to_a_stationary_point() -> Res {
    let settings = pendulum_settings();
    let cost = settings.validate::<2, 1>()?.cost().clone();
    let problem: TrackingProblem<_, _, 2, 1, 4> =
        TrackingProblem::new(Pendulum, pendulum_reference()?, cost)?;
    let solver = OptimalControl::new(
        &problem,
        OptimalSettings {
            horizon: 6.0,
            mesh_dt: 0.05,
            substeps: 5,
            tolerance: 1e-12,
            max_iterations: 100,
            fd_step: 1e-6,
        },
    )?;
    let x0 = vector![0.3, 0.0];
    let basis = critic::PolynomialBasis::<4>::quadratic_in(&[0, 1])?;
    let mut lqr = Fixed(Controller::new(
        Pendulum,
        pendulum_reference()?,
        basis,
        &settings,
    )?);
    let start = solver.policy_controls(&x0, &mut lqr)?;
    let j0 = solver.cost(&x0, &start)?;

    // The adjoint gradient agrees with central differences of J at the (non-optimal) start.
    let (j, grad) = solver.gradient(&x0, &start)?;
    assert!((j - j0).abs() <= 1e-14 * j0);
    let fd = |controls: &[SVector<f64, 1>], k: usize| -> Result<f64, control::Error> {
        let eps = 1e-5;
        let mut p = controls.to_vec();
        let mut m = controls.to_vec();
        p[k][0] += eps;
        m[k][0] -= eps;
        Ok((solver.cost(&x0, &p)? - solver.cost(&x0, &m)?) / (2.0 * eps))
    };
    let probes = [0, 7, 40, 119];
    let scale = grad.iter().map(|g| g.abs().max()).fold(0.0, f64::max);
    for &k in &probes {
        let d = fd(&start, k)?;
        assert!(
            (d - grad[k][0]).abs() < 1e-6 * scale,
            "k = {k}: fd {d} adjoint {}",
            grad[k][0]
        );
    }

    let sol = solver.solve(&x0, &start)?;
    assert_eq!(
        sol.termination,
        Termination::Converged,
        "{:?}",
        sol.cost_history
    );
    assert!(
        sol.cost_history.windows(2).all(|w| w[1] < w[0]),
        "not monotone: {:?}",
        sol.cost_history
    );
    assert!(
        sol.cost < 0.9 * j0,
        "J* = {} vs the LQR start {j0}",
        sol.cost
    );
    assert!(
        sol.gradient_norm < 1e-5 * sol.initial_gradient_norm,
        "{} vs {}",
        sol.gradient_norm,
        sol.initial_gradient_norm
    );
    for &k in &probes {
        let d = fd(&sol.controls, k)?;
        assert!(
            d.abs() < 1e-5 * scale,
            "k = {k}: dJ/dmu = {d} at the solution (start scale {scale})"
        );
    }
    // The rollout of the returned controls is the returned cost and trajectory.
    let roll = solver.rollout(&x0, &sol.controls)?;
    assert!((roll.cost - sol.cost).abs() <= 1e-14 * sol.cost);
    assert_eq!(roll.states.last(), sol.states.last());
    Ok(())
}

/// A start that leaves the funnel has no cost: the solver reports where, it does not guess.
#[test]
fn an_infeasible_start_is_a_typed_error() -> Res {
    let settings = pendulum_settings();
    let cost = settings.validate::<2, 1>()?.cost().clone();
    let problem: TrackingProblem<_, _, 2, 1, 4> =
        TrackingProblem::new(Pendulum, pendulum_reference()?, cost)?;
    let solver = OptimalControl::new(&problem, settings_pendulum_short())?;
    // Zero feedback: the start's error does not decay while the funnel shrinks.
    let err = solver
        .solve(
            &vector![0.3, 0.0],
            &vec![SVector::zeros(); solver.intervals()],
        )
        .expect_err("leaves the funnel");
    assert!(
        matches!(err, control::Error::CostUndefined { index: 1, time, .. } if time > 0.0 && time < 6.0),
        "{err}"
    );
    Ok(())
}

fn settings_pendulum_short() -> OptimalSettings {
    OptimalSettings {
        horizon: 6.0,
        mesh_dt: 0.05,
        substeps: 5,
        ..OptimalSettings::default()
    }
}

#[test]
fn barrier_derivatives_match_finite_differences() -> Res {
    let cost = pendulum_settings().validate::<2, 1>()?.cost().clone();
    let t = 1.3;
    let e = vector![0.12, -0.4];
    let (g, h) = state_derivatives(&cost, &e, t)?;
    let xr = vector![0.2, 0.1];
    let mu = vector![0.0];
    let f = |e: SVector<f64, 2>| cost.evaluate(&e, &xr, &mu, t).expect("inside");
    let eps = 1e-5;
    for i in 0..2 {
        let mut p = e;
        let mut m = e;
        p[i] += eps;
        m[i] -= eps;
        let d1 = (f(p) - f(m)) / (2.0 * eps);
        let d2 = (f(p) - 2.0 * f(e) + f(m)) / (eps * eps);
        assert!(
            (d1 - g[i]).abs() < 1e-8 * g[i].abs().max(1.0),
            "grad {i}: {d1} vs {}",
            g[i]
        );
        assert!(
            (d2 - h[(i, i)]).abs() < 1e-4 * h[(i, i)].abs(),
            "hess {i}: {d2} vs {}",
            h[(i, i)]
        );
    }
    assert!(h[(0, 1)] == 0.0 && h[(1, 0)] == 0.0);
    let bound = 0.6 * ppf::Ppf::value(&ppf::ExponentialPpf::new(1.0, 0.05, 0.5)?, t);
    let err = state_derivatives(&cost, &vector![bound, 0.0], t).expect_err("on the bound");
    assert!(
        matches!(err, control::Error::CostUndefined { index: 1, .. }),
        "{err}"
    );
    // The quadratic cost's: (2 Q e, 2 Q).
    let q = matrix![1.0, 0.5; 0.5, 2.0];
    let quad = RunningCost::<2, 1>::quadratic(q, matrix![1.0])?;
    let (g, h) = state_derivatives(&quad, &e, t)?;
    assert!((g - q * e * 2.0).amax() < 1e-15 && (h - q * 2.0).amax() < 1e-15);
    Ok(())
}
