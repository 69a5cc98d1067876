use control::OptimalControl;
use experiment::plant::file::PlantScenario;
use experiment::plant::optimum::*;
use experiment::plant::run::{at_size, controller};

use nalgebra::{DMatrix, SVector};

fn scenario(name: &str, sets: &[&str]) -> PlantScenario {
    let text = experiment::scenario::builtin(name).expect("shipped");
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
    let text = experiment::scenario::apply_sets(text, name, &sets).expect("sets");
    PlantScenario::load_str(&text, name).expect("valid")
}

/// On the linear plant with a constant funnel 100 times wider than the error and `k = 1e4`,
/// the barrier is `k z² (1 + O(z²))` with `z = e / 100`: the cost is LQ with `Q = I` to
/// 5e-6, regulated to 0. Its optimum over 10 s (the closed loop decays as `e^{−0.7 t}`)
/// is the CARE value `x0ᵀ P x0`, solved independently by `critic::care`.
#[test]
fn linear_j_star_is_the_riccati_cost_with_the_barrier_inactive() {
    let s = scenario(
        "linear",
        &[
            "run.horizon=10.0",
            "reference={ kind = \"constant\", x = [0.0, 0.0] }",
            "controller.cost.rho=[{ kind = \"constant\", rho = 100.0 }, { kind = \"constant\", rho = 100.0 }]",
            "controller.cost.alpha=[1.0, 1.0]",
            "controller.cost.k=[1e4, 1e4]",
        ],
    );
    let o = optimum(&s, &PlantRefinement::for_step(1e-3)).expect("solves");
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -2.0, -0.5]);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let p = critic::care(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)).expect("care");
    let x0 = nalgebra::DVector::from_column_slice(&[0.3, 0.0]);
    let lq = (x0.transpose() * &p * &x0)[(0, 0)];
    let rel = (o.j_star - lq).abs() / lq;
    assert!(rel < 1e-3, "J* {} against x0'Px0 {lq}: {rel:e}", o.j_star);
    assert!(o.refined, "{:?}", o.levels);
    assert!(o.replay_holds, "{:?}", o.replay_rel_error);
}

/// On the shipped pendulum (nonlinear, barrier active at the start: ratio 0.5) over 4 s:
/// `J*` is below the start policy's cost, the functional gradient fell by orders of
/// magnitude, and `J*` is a minimum along random smooth directions: the central
/// difference of `J` along each is ~0 next to its curvature, and both sides cost more.
#[test]
fn pendulum_j_star_is_first_order_optimal() {
    let s = scenario("pendulum", &["run.horizon=4.0"]);
    let o = optimum(&s, &PlantRefinement::for_step(1e-3)).expect("solves");
    let last = o.levels.last().expect("levels");
    let first = &o.levels[0];
    assert!(
        o.j_star < first.initial_cost,
        "{} vs {}",
        o.j_star,
        first.initial_cost
    );
    assert!(
        last.gradient_norm < 1e-4 * first.initial_gradient_norm,
        "{:?}",
        o.levels
    );
    assert!(o.refined && o.replay_holds, "{o:?}");
    // An independent evaluation of the discretised J at perturbed controls.
    let at = at_size::<2, 1, 4>(&s.file).expect("sized");
    let experiment::plant::spec::BuiltPlant::S2x1(model) = s.model.build().expect("builds") else {
        panic!("2x1");
    };
    let c = controller(&s.file, &s.file.controller, &model, &at).expect("controller");
    let settings = PlantRefinement::for_step(1e-3)
        .settings(4.0)
        .expect("levels");
    let solver = OptimalControl::new(c.problem(), *settings.last().expect("last")).expect("solver");
    let mu: Vec<SVector<f64, 1>> = o
        .controls
        .iter()
        .map(|v| SVector::from_column_slice(v))
        .collect();
    let j = solver.cost(&at.x0, &mu).expect("cost");
    assert!(
        (j - o.j_star).abs() <= 1e-12 * o.j_star,
        "{j} vs {}",
        o.j_star
    );
    let eps = 1e-3;
    for (w, phase) in [(1.0, 0.0), (2.5, 1.0), (7.0, 2.0)] {
        let d: Vec<SVector<f64, 1>> = (0..mu.len())
            .map(|k| SVector::from_element((w * k as f64 * o.mesh_dt_s + phase).sin()))
            .collect();
        let shifted = |sign: f64| -> f64 {
            let m: Vec<SVector<f64, 1>> = mu
                .iter()
                .zip(&d)
                .map(|(a, b)| a + b * (sign * eps))
                .collect();
            solver.cost(&at.x0, &m).expect("feasible")
        };
        let (plus, minus) = (shifted(1.0), shifted(-1.0));
        let slope = (plus - minus) / (2.0 * eps);
        let curvature = (plus + minus - 2.0 * j) / (eps * eps);
        assert!(plus > j && minus > j, "direction {w}: {minus} {j} {plus}");
        assert!(
            curvature > 0.0 && slope.abs() * eps < 1e-2 * curvature * eps * eps + 1e-12,
            "direction {w}: slope {slope:e}, curvature {curvature:e}"
        );
    }
}
