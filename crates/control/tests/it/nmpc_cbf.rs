//! The engineer's alternatives: receding-horizon NMPC ([`Nmpc`]) and the CBF-QP safety filter
//! ([`CbfFiltered`]), each against an independent answer — the CARE value as the cost of an
//! LQR-terminated horizon, the open-loop optimum of `control::optimal` from another start, the
//! closed form of a one-constraint projection and the KKT conditions of two, the barrier's
//! derivatives by finite differences along a trajectory, and the funnel (and the HOCBF
//! condition) held along a closed loop whose nominal policy alone leaves it.

use control::cbf::min_correction;
use control::{
    Applied, CbfFiltered, CbfSettings, ControlLaw, ControllerSettings, FeedforwardOnly, Linearise,
    Nmpc, NmpcSettings, OptimalControl, OptimalSettings, RunningCost, TrackingProblem,
};
use dynamics::{
    ControlAffine, LinearReference, LinearSystem, Manipulator, PaperReference, Reference,
};
use nalgebra::{matrix, vector, DVector, SMatrix, SVector};

type Res = Result<(), Box<dyn std::error::Error>>;
type PaperProblem = TrackingProblem<Manipulator, PaperReference, 4, 2, 8>;

fn pp_cost() -> Result<RunningCost<4, 2>, Box<dyn std::error::Error>> {
    Ok(ControllerSettings::pp().validate::<4, 2>()?.cost().clone())
}

fn paper_problem() -> Result<PaperProblem, Box<dyn std::error::Error>> {
    Ok(TrackingProblem::new(
        Manipulator::paper(),
        PaperReference,
        pp_cost()?,
    )?)
}

/// `(t, x)` at the step ends.
type Trajectory = Vec<(f64, SVector<f64, 4>)>;

const X0: SVector<f64, 4> = SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0);

/// A closed loop of `law` on `plant` by RK4 at `dt` over `[0, horizon]`, as the simulator
/// drives it (`before_step` at each step start, `control` at every stage); returns the states
/// at the step ends and the trapezoid cost of `law.cost()`.
fn closed_loop<C: ControlLaw<4, 2>>(
    plant: &Manipulator,
    law: &mut C,
    dt: f64,
    horizon: f64,
) -> Result<(Trajectory, f64), Box<dyn std::error::Error>> {
    let w = law.initial_parameters();
    let steps = (horizon / dt).round() as usize;
    let mut x = X0;
    let mut out = vec![(0.0, x)];
    let mut cost = 0.0;
    for k in 0..steps {
        let t = k as f64 * dt;
        law.before_step(t, &x, &w)?;
        let rate = |t: f64, x: &SVector<f64, 4>, law: &mut C| -> Result<_, control::Error> {
            let c = law.control(t, x, &w)?;
            Ok((plant.xdot(x, &c.u), c.mu))
        };
        let (k1, mu0) = rate(t, &x, law)?;
        let r0 = law
            .running_cost(t, &x, &mu0)
            .map_err(|e| format!("t = {t}: {e:?}"))?;
        let (k2, _) = rate(t + dt / 2.0, &(x + k1 * (dt / 2.0)), law)?;
        let (k3, _) = rate(t + dt / 2.0, &(x + k2 * (dt / 2.0)), law)?;
        let (k4, _) = rate(t + dt, &(x + k3 * dt), law)?;
        x += (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0);
        let (_, mu1) = rate(t + dt, &x, law)?;
        let r1 = law
            .running_cost(t + dt, &x, &mu1)
            .map_err(|e| format!("t = {}: {e:?}", t + dt))?;
        cost += 0.5 * dt * (r0 + r1);
        out.push((t + dt, x));
    }
    Ok((out, cost))
}

/// Bad settings are refused by name.
#[test]
fn nmpc_settings_are_validated_by_name() -> Res {
    let ok = NmpcSettings::default();
    ok.validate()?;
    let cases: [(NmpcSettings, &str); 5] = [
        (NmpcSettings { step: 0.0, ..ok }, "nmpc.step"),
        (
            NmpcSettings {
                horizon: 0.51,
                ..ok
            },
            "nmpc.horizon",
        ),
        (NmpcSettings { substeps: 0, ..ok }, "nmpc.substeps"),
        (
            NmpcSettings {
                tolerance: 2.0,
                ..ok
            },
            "nmpc.tolerance",
        ),
        (
            NmpcSettings {
                max_iterations: 0,
                ..ok
            },
            "nmpc.max_iterations",
        ),
    ];
    for (s, name) in cases {
        let e = s.validate().expect_err(name);
        assert!(
            matches!(&e, control::Error::InvalidSetting { name: n, .. } if n == name),
            "{name}: {e}"
        );
        assert!(Nmpc::new(paper_problem()?, s).is_err());
    }
    let bad = CbfSettings {
        gamma2: -1.0,
        ..CbfSettings::default()
    };
    let e = bad.validate().expect_err("gamma2");
    assert!(e.to_string().contains("cbf.gamma2"), "{e}");
    Ok(())
}

type LinearProblem = TrackingProblem<LinearSystem<2, 1>, LinearReference<2>, 2, 1, 4>;

fn linear_problem() -> Result<LinearProblem, Box<dyn std::error::Error>> {
    let plant = LinearSystem::new(matrix![0.0, 1.0; -1.0, -1.0], matrix![0.0; 1.0])?;
    let reference = LinearReference::new(SMatrix::zeros(), SVector::zeros())?;
    let cost = RunningCost::quadratic(matrix![1.0, 0.0; 0.0, 2.0], matrix![0.5])?;
    Ok(TrackingProblem::new(plant, reference, cost)?)
}

/// With the CARE value `xᵀ P x` as the end cost, the optimum of any horizon from `x0` is the
/// infinite-horizon cost `x0ᵀ P x0` (the value function is its own cost-to-go): the end cost
/// enters `J`, its gradient and the backward pass correctly. The same problem started at
/// `t0 = 3.7` (time-invariant) has the same solution.
#[test]
fn an_lqr_end_cost_makes_a_short_horizon_cost_the_care_value() -> Res {
    let problem = linear_problem()?;
    let (a, b) = problem.plant().linearisation_at_origin()?;
    let p = control::initial::lqr_value(&a, &b, &matrix![1.0, 0.0; 0.0, 2.0], &matrix![0.5])?;
    let settings = OptimalSettings {
        horizon: 0.5,
        mesh_dt: 0.01,
        substeps: 4,
        tolerance: 1e-13,
        max_iterations: 50,
        fd_step: 1e-6,
    };
    let x0 = vector![1.0, -0.5];
    let zeros = vec![SVector::<f64, 1>::zeros(); 50];
    let oc = OptimalControl::new_at(&problem, settings, 0.0, Some(p))?;
    let sol = oc.solve(&x0, &zeros)?;
    let care = (x0.transpose() * p * x0)[0];
    assert!(
        (sol.cost / care - 1.0).abs() < 1e-4,
        "J = {} vs x0ᵀPx0 = {care}",
        sol.cost
    );
    // Without the end cost the horizon's optimum is far below the infinite-horizon value.
    let free = OptimalControl::new(&problem, settings)?.solve(&x0, &zeros)?;
    assert!(free.cost < 0.9 * care, "{} vs {care}", free.cost);
    // Time invariance.
    let later = OptimalControl::new_at(&problem, settings, 3.7, Some(p))?.solve(&x0, &zeros)?;
    assert!((later.cost - sol.cost).abs() < 1e-10 * sol.cost);
    assert!((later.times[0] - 3.7).abs() < 1e-15);
    // A non-symmetric end weight and a negative start are refused by name.
    let e = OptimalControl::new_at(&problem, settings, 0.0, Some(matrix![1.0, 1.0; 0.0, 1.0]))
        .expect_err("asymmetric");
    assert!(e.to_string().contains("optimal.terminal"), "{e}");
    let e = OptimalControl::new_at(&problem, settings, -1.0, None).expect_err("t0");
    assert!(e.to_string().contains("optimal.t0"), "{e}");
    Ok(())
}

/// The NMPC's first plan on the paper's robot is the open-loop optimum of its horizon problem
/// that `control::optimal` reaches from another start (the fixed LQR-PP policy's rollout
/// instead of the NMPC's LQR law): same cost to 1e-7 relative, same first control to 1e-3.
#[test]
fn the_first_nmpc_plan_is_the_open_loop_optimum_of_its_horizon() -> Res {
    let settings = NmpcSettings {
        horizon: 0.3,
        step: 0.025,
        substeps: 5,
        tolerance: 1e-12,
        max_iterations: 200,
        fd_step: 1e-6,
        terminal_lqr: false,
    };
    let mut nmpc = Nmpc::new(paper_problem()?, settings)?;
    let w = DVector::zeros(0);
    nmpc.before_step(0.0, &X0, &w)?;
    assert_eq!(nmpc.applied(), Applied::Plan);
    let problem = paper_problem()?;
    let oc = OptimalControl::new(&problem, settings.validate()?)?;
    let mut pp = ControllerSettings::pp();
    pp.initial_weights = control::InitialWeights::LqrPp { design_time: 0.0 };
    let mut start = control::Fixed(control::ManipulatorController::paper(&pp)?);
    let guess = oc.policy_controls(&X0, &mut start)?;
    let reference = oc.solve(&X0, &guess)?;
    assert!(reference.converged());
    let plan_cost = oc.cost(&X0, nmpc.plan())?;
    assert!(
        (plan_cost / reference.cost - 1.0).abs() < 1e-7,
        "plan {plan_cost} vs optimum {}",
        reference.cost
    );
    let d = (nmpc.plan()[0] - reference.controls[0]).norm();
    assert!(d < 1e-3 * (1.0 + reference.controls[0].norm()), "{d}");
    // The input is the plan's first control plus the feedforward, held until the next sample.
    let c = nmpc.control(0.01, &X0, &w)?;
    assert_eq!(c.mu, nmpc.plan()[0]);
    let summary = nmpc.summary();
    assert_eq!(summary.samples, 1);
    assert_eq!(summary.failures, 0);
    Ok(())
}

/// In closed loop on the exact model the NMPC keeps the funnel and costs less than the fixed
/// LQR-PP policy over the same 3 s (it optimises the cost the policy only approximates);
/// every sample has a plan (no fallback).
#[test]
fn nmpc_keeps_the_funnel_and_beats_the_lqr_pp_policy() -> Res {
    let plant = Manipulator::paper();
    let mut nmpc = Nmpc::new(paper_problem()?, NmpcSettings::default())?;
    let (traj, cost) = closed_loop(&plant, &mut nmpc, 1e-3, 3.0)?;
    let funnel = pp_cost()?;
    let funnel = funnel.error_funnel().expect("pp funnel");
    for (t, x) in &traj {
        assert!(
            funnel.contains(&(x - PaperReference.x_r(*t)), *t),
            "t = {t}"
        );
    }
    let mut pp = ControllerSettings::pp();
    pp.initial_weights = control::InitialWeights::LqrPp { design_time: 0.0 };
    let mut lqr = control::Fixed(control::ManipulatorController::paper(&pp)?);
    let (_, lqr_cost) = closed_loop(&plant, &mut lqr, 1e-3, 3.0)?;
    assert!(cost < lqr_cost, "nmpc {cost} vs lqr-pp {lqr_cost}");
    let s = nmpc.summary();
    assert_eq!(s.samples, 120);
    assert_eq!(s.failures, 0);
    assert_eq!(s.applied_lqr + s.applied_shifted_plan, 0);
    assert!(s.solve_time_median_s.is_some());
    Ok(())
}

/// A state already outside the funnel has no plan (its cost is undefined): the LQR law is
/// applied, counted, finite and not zero; the next sample, with a plan to shift, applies the
/// shifted plan, until the plan is used up.
#[test]
fn a_failed_solve_applies_the_lqr_law_then_the_shifted_plan() -> Res {
    let mut nmpc = Nmpc::new(paper_problem()?, NmpcSettings::default())?;
    let w = DVector::zeros(0);
    let outside = vector![0.4 + 0.5, 1.1, 0.0, 0.0];
    nmpc.before_step(0.0, &outside, &w)?;
    assert_eq!(nmpc.applied(), Applied::Lqr);
    let c = nmpc.control(0.0, &outside, &w)?;
    assert!(
        c.mu.norm() > 1.0 && c.mu.iter().all(|v| v.is_finite()),
        "{c:?}"
    );
    // A plan from inside, then a failure: the shifted plan.
    nmpc.before_step(0.025, &X0, &w)?;
    assert_eq!(nmpc.applied(), Applied::Plan);
    let plan = nmpc.plan().to_vec();
    nmpc.before_step(0.05, &outside, &w)?;
    assert_eq!(nmpc.applied(), Applied::ShiftedPlan);
    assert_eq!(nmpc.plan()[0], plan[1]);
    let s = nmpc.summary();
    assert_eq!(
        (s.failures, s.applied_lqr, s.applied_shifted_plan),
        (2, 1, 1)
    );
    // Failures on: the plan's own controls, one per sample, then the LQR law (not its last
    // control held open-loop).
    let k = plan.len();
    for (j, planned) in plan.iter().enumerate().skip(2) {
        nmpc.before_step(0.025 * (j + 1) as f64, &outside, &w)?;
        assert_eq!(nmpc.applied(), Applied::ShiftedPlan, "sample {j}");
        assert_eq!(nmpc.plan()[0], *planned);
    }
    nmpc.before_step(0.025 * (k + 1) as f64, &outside, &w)?;
    assert_eq!(nmpc.applied(), Applied::Lqr);
    let s = nmpc.summary();
    assert_eq!(
        (s.failures, s.applied_lqr, s.applied_shifted_plan),
        (k as u64 + 1, 2, k as u64 - 1)
    );
    Ok(())
}

/// One condition: the closed form of the projection in the `R` metric, `u* = u0 − max(0, aᵀu0
/// − c) / (aᵀR⁻¹a) R⁻¹ a`. Two: the KKT point (both active: the 2×2 solve; its multipliers
/// ≥ 0). Contradictory conditions: the relaxed QP, flagged.
#[test]
fn the_qp_is_the_projection_of_its_closed_form() -> Res {
    let r = matrix![2.0, 0.3; 0.3, 1.0];
    let r_inv = r.try_inverse().expect("spd");
    let u0 = vector![1.0, -2.0];
    let a = vector![1.0, 0.5];
    for c in [-3.0, -0.5, 0.2, 4.0] {
        let (u, relaxed) = min_correction(&r, &u0, &[(a, c)], 1e6).expect("solved");
        let viol = (a.dot(&u0) - c).max(0.0);
        let expected = u0 - r_inv * a * (viol / (a.transpose() * r_inv * a)[0]);
        assert!(!relaxed);
        assert!((u - expected).norm() < 1e-6, "c = {c}: {u} vs {expected}");
    }
    // Two active conditions: u = the intersection, multipliers λ = (A R⁻¹ Aᵀ)⁻¹ (A u0 − c) ≥ 0.
    let a2 = vector![-0.2, 1.0];
    let (c1, c2) = (-1.0, -3.0);
    let (u, _) = min_correction(&r, &u0, &[(a, c1), (a2, c2)], 1e6).expect("solved");
    let am = matrix![a[0], a[1]; a2[0], a2[1]];
    let lam = (am * r_inv * am.transpose())
        .try_inverse()
        .expect("regular")
        * (am * u0 - vector![c1, c2]);
    assert!(lam.iter().all(|&l| l >= 0.0), "{lam}");
    let expected = u0 - r_inv * am.transpose() * lam;
    assert!((u - expected).norm() < 1e-6, "{u} vs {expected}");
    // aᵀu ≤ −1 and −aᵀu ≤ −1 cannot both hold.
    let (_, relaxed) = min_correction(&r, &u0, &[(a, -1.0), (-a, -1.0)], 1e6).expect("relaxed");
    assert!(relaxed);
    Ok(())
}

/// The affine conditions against finite differences of `h_i = b_i² − e_i²` along the model's
/// trajectory at a constant input: `c_i − a_iᵀ u = ḧ_i + (γ1 + γ2) ḣ_i + γ1 γ2 h_i` for the
/// position errors, `ḣ_i + γ_v h_i` for the velocity errors.
#[test]
fn cbf_conditions_match_finite_differences_of_the_barrier() -> Res {
    let plant = Manipulator::paper();
    let problem = paper_problem()?;
    let funnel = pp_cost()?.error_funnel().expect("funnel").clone();
    let s = CbfSettings::default();
    let ff = FeedforwardOnly::<_, _, 4, 2, 8>::new(plant, PaperReference, pp_cost()?)?;
    let filter = CbfFiltered::new(ff, problem, s)?;
    let u = vector![3.0, -1.5];
    let (t0, x0) = (
        2.3,
        vector![
            0.5 * (4.6f64).cos() + 0.05,
            (2.3f64).cos() - 0.04,
            0.3,
            -0.2
        ],
    );
    // RK4 of the model at constant u, tiny steps: x(t0 + s).
    let at = |s: f64| -> SVector<f64, 4> {
        let n = 200;
        let h = s / n as f64;
        let mut x = x0;
        for _ in 0..n {
            let k1 = plant.xdot(&x, &u);
            let k2 = plant.xdot(&(x + k1 * (h / 2.0)), &u);
            let k3 = plant.xdot(&(x + k2 * (h / 2.0)), &u);
            let k4 = plant.xdot(&(x + k3 * h), &u);
            x += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        }
        x
    };
    let hval = |s: f64, i: usize| {
        let x = at(s);
        let e = x - PaperReference.x_r(t0 + s);
        let b = funnel.bound(i, t0 + s);
        b * b - e[i] * e[i]
    };
    let conditions = filter.conditions(t0, &x0)?;
    assert_eq!(conditions.len(), 4);
    // Central differences, Richardson-extrapolated (error O(d⁴)).
    let diffs = |i: usize, d: f64| {
        let (hm, h0, hp) = (hval(-d, i), hval(0.0, i), hval(d, i));
        ((hp - hm) / (2.0 * d), (hp - 2.0 * h0 + hm) / (d * d), h0)
    };
    for (i, (a, c)) in conditions.iter().enumerate() {
        let (d1, dd1, h0) = diffs(i, 2e-3);
        let (d2, dd2, _) = diffs(i, 1e-3);
        let hd = (4.0 * d2 - d1) / 3.0;
        let hdd = (4.0 * dd2 - dd1) / 3.0;
        let expected = if i < 2 {
            hdd + (s.gamma1 + s.gamma2) * hd + s.gamma1 * s.gamma2 * h0
        } else {
            hd + s.gamma_velocity * h0
        };
        let got = c - a.dot(&u);
        assert!(
            (got - expected).abs() < 1e-5 * (1.0 + expected.abs()),
            "condition {}: {got} vs {expected}",
            i + 1
        );
    }
    Ok(())
}

/// The feedforward alone (no feedback, SPEC §10) leaves the funnel; behind the filter it keeps
/// it over 10 s, the high-order condition's sets (`h_i ≥ 0` and `ψ_1 ≥ 0`) hold at every step,
/// and the filter intervened.
#[test]
fn the_filter_keeps_the_funnel_the_feedforward_alone_leaves() -> Res {
    let plant = Manipulator::paper();
    let funnel = pp_cost()?.error_funnel().expect("funnel").clone();
    let mut ff = FeedforwardOnly::<_, _, 4, 2, 8>::new(plant, PaperReference, pp_cost()?)?;
    let left = closed_loop(&plant, &mut ff, 1e-3, 10.0);
    assert!(left.is_err(), "the feedforward alone keeps the funnel?");
    let ff = FeedforwardOnly::<_, _, 4, 2, 8>::new(plant, PaperReference, pp_cost()?)?;
    let mut filtered = CbfFiltered::new(ff, paper_problem()?, CbfSettings::default())?;
    let (traj, _) = closed_loop(&plant, &mut filtered, 1e-3, 10.0)?;
    for (t, x) in &traj {
        assert!(
            funnel.contains(&(x - PaperReference.x_r(*t)), *t),
            "t = {t}"
        );
        let m = filtered.margins(*t, x);
        assert!(m.min() >= -1e-6, "t = {t}: {m}");
    }
    let s = filtered.summary();
    assert!(s.interventions > 0 && s.max_correction > 0.0, "{s:?}");
    assert_eq!(s.steps, 10_000);
    assert!(s.min_margin >= -1e-6, "{s:?}");
    Ok(())
}
