//! Suite `baseline-optimal` (SPEC §15): the optimum's control replayed on the suite's RK4
//! reproduces `J*`, and `J*` lies below the fixed LQR-PP start it is warm-started from.

use control::{ControlLaw, OptimalReplay, OptimalSettings};
use experiment::optimal::{problem, solve, tail_policy, tail_scenario, Refinement};
use experiment::progress::ProgressBar;

type Res = Result<(), Box<dyn std::error::Error>>;

/// A short open-loop part (4 s, then the LQR-PP policy to 100 s): cheap, and the replay sees
/// both parts and the switch between them.
#[test]
fn the_replayed_control_reproduces_j_star() -> Res {
    let s = tail_scenario(None)?;
    let refinement = Refinement {
        levels: vec![OptimalSettings {
            horizon: 4.0,
            mesh_dt: 0.04,
            substeps: 8,
            tolerance: 1e-8,
            max_iterations: 100,
            fd_step: 1e-6,
        }],
    };
    let optimum = solve(&s, &refinement, &ProgressBar::hidden())?;
    let j_star = optimum.j_star();
    let level = &optimum.levels[0];
    assert_eq!(level.termination, control::Termination::Converged);
    assert!(level.open_loop_cost < level.initial_cost);

    // The fixed LQR-PP policy alone over the same horizon (baseline-lqr-pp's cost).
    let settings = s.sim_settings().clone().without_trace();
    let mut lqr = tail_policy(&s)?;
    let start = sim::simulate(s.plant(), &mut lqr, &s.x0(), &settings, ())?;
    let j_lqr = start
        .metrics
        .comparison_cost_integral
        .ok_or("LQR-PP left the funnel")?;
    assert!(j_star < j_lqr, "J* = {j_star} vs LQR-PP {j_lqr}");

    let mut replay = OptimalReplay::new(
        problem(&s)?,
        optimum.solution.controls.clone(),
        optimum.settings.mesh_dt,
        tail_policy(&s)?,
    )?;
    assert!((replay.switch_time() - 4.0).abs() < 1e-12);
    assert_eq!(replay.parameter_count(), lqr.parameter_count());
    let run = sim::simulate(s.plant(), &mut replay, &s.x0(), &settings, ())?;
    let replayed = run
        .metrics
        .comparison_cost_integral
        .ok_or("the replay left the funnel")?;
    let rel = (replayed - j_star).abs() / j_star;
    assert!(rel < 1e-3, "replay {replayed} vs J* {j_star}: rel {rel:e}");
    Ok(())
}
