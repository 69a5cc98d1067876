//! Suite `baseline-optimal` (SPEC §15, "the yardstick"): the optimum `J*` of the PP cost by
//! which every suite is ranked, and the keys `optimality_gap` and `learning_gain` of every
//! suite's `metrics.json`.
//!
//! `J* = J_open + J_tail`: the open-loop optimum of the comparison cost (the `pp` suite's PP
//! cost, loose reference barrier) over `[0, T_opt]` on the nominal model from the suite's
//! `x0`, by iLQR ([`control::optimal`]), plus the cost of the fixed LQR-PP policy (the
//! `baseline-lqr-pp` suite's) from the end state `x(T_opt)` to the horizon (100 s), simulated on
//! the suite's RK4. The refinement levels ([`Refinement`]) vary `T_opt`, the mesh and the
//! tolerance; the result is refined when the last level changes `J*` by less than
//! [`REFINED_TOLERANCE`] relative. The finest level's control is then replayed by the simulator
//! over the whole horizon ([`control::OptimalReplay`]: piecewise-constant `mu_k + nu(t)`, then the
//! LQR-PP policy), which is what `trace.csv`, the figures and the usual keys of `metrics.json`
//! show; the replay's `comparison_cost_integral` must reproduce `J*` to [`REPLAY_TOLERANCE`].

use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use control::{OptimalControl, OptimalReplay, OptimalSettings, OptimalSolution, TrackingProblem};
use dynamics::Manipulator;
use nalgebra::SVector;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::progress::ProgressBar;
use crate::record::{Optimal, RunRecord};
use crate::reproduce::Args;
use crate::runs::{SuiteOutput, SuiteRecord};
use crate::scenario::{Scenario, ScenarioFixed, ScenarioLoop, ScenarioReference};

/// The suite's name.
pub const SUITE: &str = crate::Suite::BaselineOptimal.as_str();

/// `J*` is refined when the last refinement level changes it by less than this (relative).
pub const REFINED_TOLERANCE: f64 = 1e-4;

/// The replay on the simulator must reproduce `J*` to this (relative).
pub const REPLAY_TOLERANCE: f64 = 1e-3;

/// The embedded scenario whose plant, reference, start and fixed policy the suite uses.
pub const TAIL_SCENARIO: &str = "baseline-lqr-pp";

/// The tracking problem of the suite: the nominal manipulator, the scenario's reference, the
/// comparison cost.
pub type Problem = TrackingProblem<Manipulator, ScenarioReference, 4, 2, 8>;

/// The refinement levels: each is solved (warm-started from the previous level's solution),
/// and `J*` of the last is the suite's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Refinement {
    /// The solver settings per level, coarse to fine.
    pub levels: Vec<OptimalSettings>,
}

impl Refinement {
    /// What `cargo xtask reproduce` runs, one change per row from `T_opt = 20 s`, mesh 0.02 s,
    /// 4 RK4 sub-steps of 5 ms, tolerance 1e-8: a longer horizon (30 s); the suite's own step
    /// (20 sub-steps of 1 ms: the manipulator's fast velocity modes make 5 ms visible at
    /// 1e-4); a finer mesh (0.01 s, then 0.005 s, at 1 ms); a tighter tolerance (1e-11). The last
    /// level integrates exactly as the suite does (RK4, 1 ms), so its replay differs from it only
    /// by the handling of the mesh points.
    #[must_use]
    pub fn reproduce() -> Self {
        let base = OptimalSettings {
            horizon: 20.0,
            mesh_dt: 0.02,
            substeps: 4,
            tolerance: 1e-8,
            max_iterations: 200,
            fd_step: 1e-6,
        };
        let longer = OptimalSettings {
            horizon: 30.0,
            ..base
        };
        let suite_step = OptimalSettings {
            substeps: 20,
            ..longer
        };
        let finer = OptimalSettings {
            mesh_dt: 0.01,
            substeps: 10,
            ..suite_step
        };
        let finest = OptimalSettings {
            mesh_dt: 0.005,
            substeps: 5,
            ..finer
        };
        let tighter = OptimalSettings {
            tolerance: 1e-11,
            ..finest
        };
        Self {
            levels: vec![base, longer, suite_step, finer, finest, tighter],
        }
    }

    /// Checks every level against the suite's horizon.
    ///
    /// # Errors
    /// No level; a level's settings invalid; a `T_opt` not below the horizon.
    pub fn validate(&self, horizon: f64) -> Result<()> {
        if self.levels.is_empty() {
            bail!("baseline-optimal: no refinement level");
        }
        for (i, l) in self.levels.iter().enumerate() {
            l.validate()
                .with_context(|| format!("baseline-optimal: refinement level {}", i + 1))?;
            if l.horizon >= horizon {
                bail!(
                    "baseline-optimal: refinement level {}: T_opt = {} s must be below the suite's horizon {horizon} s",
                    i + 1,
                    l.horizon
                );
            }
        }
        Ok(())
    }
}

/// One row of the refinement table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Level {
    /// `T_opt` (s).
    pub t_opt_s: f64,
    /// Mesh (s).
    pub mesh_dt_s: f64,
    /// RK4 sub-steps per mesh interval.
    pub substeps: usize,
    /// Solver tolerance (relative predicted decrease).
    pub tolerance: f64,
    /// The open-loop optimum over `[0, T_opt]`.
    pub open_loop_cost: f64,
    /// The LQR-PP policy's cost from `x(T_opt)` to the horizon.
    pub tail_cost: f64,
    /// `J* = open_loop_cost + tail_cost`.
    pub j_star: f64,
    /// `|J* − J*_previous| / J*` (`None` for the first level).
    pub change: Option<f64>,
    /// The warm start's `J` over `[0, T_opt]`.
    pub initial_cost: f64,
    /// iLQR iterations.
    pub iterations: usize,
    /// Why the solver stopped (`converged`, `max_iterations`, `line_search_failed`).
    pub termination: control::Termination,
    /// `|∂J/∂mu|` (L²) at the solution and at the warm start.
    pub gradient_norm: f64,
    /// The same at the warm start.
    pub initial_gradient_norm: f64,
    /// Wall time of the level (s), tail included.
    pub wall_time_s: f64,
}

/// The refined optimum.
#[derive(Debug, Clone)]
pub struct Optimum {
    /// One row per level.
    pub levels: Vec<Level>,
    /// The last level's solution.
    pub solution: OptimalSolution<4, 2>,
    /// The last level's settings.
    pub settings: OptimalSettings,
}

impl Optimum {
    /// `J*` of the last level.
    #[must_use]
    pub fn j_star(&self) -> f64 {
        self.levels.last().map_or(f64::NAN, |l| l.j_star)
    }

    /// Whether the last level changed `J*` by less than [`REFINED_TOLERANCE`] and its
    /// solver converged.
    #[must_use]
    pub fn refined(&self) -> bool {
        self.levels.last().is_some_and(|l| {
            l.change.is_some_and(|c| c < REFINED_TOLERANCE)
                && l.termination == control::Termination::Converged
        })
    }
}

/// The scenario of the tail policy (and the plant, reference and `x0`).
///
/// # Errors
/// The embedded scenario does not parse.
pub fn tail_scenario(dt: Option<f64>) -> Result<Scenario> {
    let source = format!("scenarios/{TAIL_SCENARIO}.toml");
    let text = crate::scenario::builtin(TAIL_SCENARIO)
        .with_context(|| format!("no embedded scenario {TAIL_SCENARIO}"))?;
    let mut file = crate::scenario::parse_str(text, &source)?;
    if let Some(dt) = dt {
        file.run.dt = dt;
    }
    Ok(Scenario::new(file, &source)?)
}

/// A fresh fixed LQR-PP policy of `s`.
///
/// # Errors
/// The scenario's policy is not a fixed one, or cannot be built.
pub fn tail_policy(s: &Scenario) -> Result<ScenarioFixed> {
    match s.closed_loop()? {
        ScenarioLoop::Fixed(cl) => Ok(cl),
        _ => bail!("{TAIL_SCENARIO}: the tail policy must be a fixed policy"),
    }
}

/// The comparison cost (`comparison_cost_integral`, the `pp` suite's PP cost) as a running
/// cost.
///
/// # Errors
/// The `pp` settings do not validate.
pub fn comparison_running_cost() -> Result<control::RunningCost<4, 2>> {
    Ok(control::ControllerSettings::pp()
        .validate::<4, 2>()?
        .cost()
        .clone())
}

/// The suite's tracking problem on the scenario's plant (nominal) and reference.
///
/// # Errors
/// As [`control::TrackingProblem::new`].
pub fn problem(s: &Scenario) -> Result<Problem> {
    let policy = tail_policy(s)?;
    let reference = policy.0.problem().reference().clone();
    Ok(TrackingProblem::new(
        *s.plant(),
        reference,
        comparison_running_cost()?,
    )?)
}

/// The LQR-PP policy's comparison cost from `(t0, x)` to the end of `s`'s horizon, on the
/// simulator.
///
/// # Errors
/// The simulation fails, or the policy leaves the funnel (the cost is undefined).
pub fn tail_cost(s: &Scenario, t0: f64, x: &SVector<f64, 4>) -> Result<f64> {
    let settings = s
        .sim_settings()
        .clone()
        .with_start_time(t0)
        .with_horizon(s.sim_settings().horizon - t0)
        .without_trace();
    let mut policy = tail_policy(s)?;
    let run = sim::simulate(s.plant(), &mut policy, x, &settings, ())
        .context("baseline-optimal: the tail's simulation")?;
    run.metrics.comparison_cost_integral.with_context(|| {
        format!(
            "baseline-optimal: the LQR-PP tail from t = {t0} s leaves the funnel (status {})",
            run.metrics.status
        )
    })
}

/// Solves every refinement level (each warm-started from the previous one's control,
/// resampled, and the LQR-PP policy beyond its horizon).
///
/// # Errors
/// As [`Refinement::validate`], [`control::OptimalControl::solve`], [`tail_cost`].
pub fn solve(s: &Scenario, refinement: &Refinement, pb: &ProgressBar) -> Result<Optimum> {
    let horizon = s.sim_settings().horizon;
    refinement.validate(horizon)?;
    let problem = problem(s)?;
    let x0 = s.x0();
    let mut levels: Vec<Level> = Vec::new();
    let mut previous: Option<(OptimalSolution<4, 2>, OptimalSettings)> = None;
    for (i, settings) in refinement.levels.iter().enumerate() {
        pb.set_message(format!(
            "level {}/{}: T_opt {} s, mesh {} s",
            i + 1,
            refinement.levels.len(),
            settings.horizon,
            settings.mesh_dt
        ));
        let started = Instant::now();
        let solver = OptimalControl::new(&problem, *settings)?;
        let initial = match &previous {
            None => solver.policy_controls(&x0, &mut tail_policy(s)?)?,
            Some((sol, prev)) => {
                let mut warm = OptimalReplay::new(
                    problem.clone(),
                    sol.controls.clone(),
                    prev.mesh_dt,
                    tail_policy(s)?,
                )?;
                solver.policy_controls(&x0, &mut warm)?
            }
        };
        let sol = solver
            .solve(&x0, &initial)
            .with_context(|| format!("baseline-optimal: refinement level {}", i + 1))?;
        let initial_cost = sol.cost_history[0];
        let x_end = *sol.states.last().context("no state")?;
        let tail = tail_cost(s, settings.horizon, &x_end)?;
        let j_star = sol.cost + tail;
        let change = levels
            .last()
            .map(|l: &Level| (j_star - l.j_star).abs() / j_star);
        levels.push(Level {
            t_opt_s: settings.horizon,
            mesh_dt_s: settings.mesh_dt,
            substeps: settings.substeps,
            tolerance: settings.tolerance,
            open_loop_cost: sol.cost,
            tail_cost: tail,
            j_star,
            change,
            initial_cost,
            iterations: sol.iterations,
            termination: sol.termination,
            gradient_norm: sol.gradient_norm,
            initial_gradient_norm: sol.initial_gradient_norm,
            wall_time_s: started.elapsed().as_secs_f64(),
        });
        previous = Some((sol, *settings));
    }
    let (solution, settings) = previous.context("no level")?;
    Ok(Optimum {
        levels,
        solution,
        settings,
    })
}

/// The refinement table as text (one row per level).
#[must_use]
pub fn table(levels: &[Level]) -> String {
    let mut out = String::from(
        "T_opt [s] | mesh [s] | substeps | tolerance | J_open | J_tail | J* | change | iterations | termination | |dJ/dmu| (start -> end) | wall [s]\n",
    );
    for l in levels {
        out.push_str(&format!(
            "{} | {} | {} | {:e} | {:.8} | {:.8} | {:.8} | {} | {} | {:?} | {:.3e} -> {:.3e} | {:.1}\n",
            l.t_opt_s,
            l.mesh_dt_s,
            l.substeps,
            l.tolerance,
            l.open_loop_cost,
            l.tail_cost,
            l.j_star,
            l.change.map_or_else(|| "-".into(), |c| format!("{c:.2e}")),
            l.iterations,
            l.termination,
            l.initial_gradient_norm,
            l.gradient_norm,
            l.wall_time_s
        ));
    }
    out
}

/// Runs the suite: solves the refinement, replays the last level's control on the simulator
/// through the suites' harness (`metrics.json`, `trace.csv`, figures), with the key `optimal`
/// (the refinement table, `j_star`, the replay's validation).
///
/// # Errors
/// As [`solve`]; hard errors of the simulation; I/O errors.
pub fn run(args: &Args, pb: &ProgressBar) -> Result<SuiteOutput> {
    run_with(args, &Refinement::reproduce(), pb)
}

/// [`run`] with the given refinement levels.
///
/// # Errors
/// As [`run`].
pub fn run_with(args: &Args, refinement: &Refinement, pb: &ProgressBar) -> Result<SuiteOutput> {
    let start = Instant::now();
    let s = tail_scenario(args.dt)?;
    let optimum = solve(&s, refinement, pb)?;
    let solver_wall = start.elapsed().as_secs_f64();
    let j_star = optimum.j_star();
    let sim_settings = crate::reproduce::sim_settings(args.dt)?;
    let mut replay = OptimalReplay::new(
        problem(&s)?,
        optimum.solution.controls.clone(),
        optimum.settings.mesh_dt,
        tail_policy(&s)?,
    )?;
    let config = json!({
        "controller": {
            "kind": "optimal",
            "method": "iLQR (Li & Todorov 2004; Tassa, Erez, Todorov 2012) on the RK4-discretised nominal plant: finite-difference sensitivities of the plant's f, g; exact barrier gradient and Gauss-Newton Hessian; regularised backward pass; line search rejecting candidates that leave the funnel",
            "control": "mu piecewise constant on the mesh (u = mu_k + nu(t)), open loop on [0, T_opt); from T_opt the fixed LQR-PP policy of baseline-lqr-pp",
            "refinement": refinement,
            "tail_policy": TAIL_SCENARIO,
        },
        "plant": s.plant().params(),
        "reference": "paper: x_r(t) = [0.5 cos 2t, cos t, -sin 2t, -sin t]",
        "x0": s.x0().as_slice(),
        "dt": sim_settings.dt,
        "horizon_s": sim_settings.horizon,
        "trace_period_s": sim_settings.trace_period,
        "ranking_cost": "the pp suite's PP cost (comparison_cost_integral)",
    });
    let devs = vec![
        "not a paper experiment: the optimum of the pp suite's PP cost (loose reference barrier) from x0 on the nominal model (SPEC §15), the yardstick of every suite's optimality_gap".to_string(),
        format!(
            "open-loop optimal control on [0, {} s] (iLQR, mesh {} s), then the fixed LQR-PP policy of baseline-lqr-pp to the horizon",
            optimum.settings.horizon, optimum.settings.mesh_dt
        ),
    ];
    let levels = optimum.levels.clone();
    let refined = optimum.refined();
    let sol = &optimum.solution;
    let mut record = OptimalRecord {
        j_star,
        open_loop_cost: levels.last().map(|l| l.open_loop_cost),
        tail_cost: levels.last().map(|l| l.tail_cost),
        t_opt_s: optimum.settings.horizon,
        mesh_dt_s: optimum.settings.mesh_dt,
        substeps: optimum.settings.substeps,
        tolerance: optimum.settings.tolerance,
        iterations: sol.iterations,
        termination: sol.termination,
        gradient_norm: sol.gradient_norm,
        initial_gradient_norm: sol.initial_gradient_norm,
        refinement: levels,
        refined,
        refined_tolerance: REFINED_TOLERANCE,
        solver_wall_time_s: solver_wall,
        replay: None,
    };
    crate::reproduce::run_loop_with(
        SUITE,
        s.plant(),
        &mut replay,
        &s.x0(),
        &sim_settings,
        config,
        devs,
        start,
        &args.out,
        Some(&crate::reproduce::pp_alpha()),
        pb,
        |_, _, run| {
            let replayed = run.metrics.comparison_cost_integral;
            let rel = replayed.map(|c| (c - j_star).abs() / j_star);
            record.replay = Some(OptimalReplayRecord {
                comparison_cost_integral: replayed,
                rel_error: rel,
                tolerance: REPLAY_TOLERANCE,
                holds: rel.is_some_and(|r| r < REPLAY_TOLERANCE),
                control: "mu_k + nu(t), mu_k latched at the start of each RK4 step (piecewise constant, the solver's discretisation), then the LQR-PP policy".into(),
            });
            run.optimal = Some(Some(Optimal::Suite(Box::new(record))));
            Ok(())
        },
    )
}

/// `optimal` of `baseline-optimal`'s `metrics.json`: the refined solution (its last level's
/// settings and solver statistics, every level) and its replay on the suite's RK4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimalRecord {
    /// `J*`: open loop over `[0, T_opt]` plus the LQR-PP tail.
    pub j_star: f64,
    /// The last level's open-loop cost.
    #[serde(deserialize_with = "Option::deserialize")]
    pub open_loop_cost: Option<f64>,
    /// The last level's tail cost.
    #[serde(deserialize_with = "Option::deserialize")]
    pub tail_cost: Option<f64>,
    /// `T_opt` (s).
    pub t_opt_s: f64,
    /// Mesh (s).
    pub mesh_dt_s: f64,
    /// RK4 sub-steps per mesh interval.
    pub substeps: usize,
    /// Solver tolerance.
    pub tolerance: f64,
    /// iLQR iterations of the last level.
    pub iterations: usize,
    /// Why the last level's solver stopped.
    pub termination: control::Termination,
    /// `|∂J/∂mu|` at the solution.
    pub gradient_norm: f64,
    /// The same at the warm start.
    pub initial_gradient_norm: f64,
    /// One row per level.
    pub refinement: Vec<Level>,
    /// Whether the last level changed `J*` by less than [`REFINED_TOLERANCE`] and converged.
    pub refined: bool,
    /// [`REFINED_TOLERANCE`].
    pub refined_tolerance: f64,
    /// Wall time of the solver (s).
    pub solver_wall_time_s: f64,
    /// The replay of the control on the suite's RK4 (written with the run's metrics).
    #[serde(deserialize_with = "Option::deserialize")]
    pub replay: Option<OptimalReplayRecord>,
}

/// `optimal.replay` of `baseline-optimal`'s `metrics.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimalReplayRecord {
    /// The replay's `comparison_cost_integral`.
    #[serde(deserialize_with = "Option::deserialize")]
    pub comparison_cost_integral: Option<f64>,
    /// `|replay − J*| / J*`.
    #[serde(deserialize_with = "Option::deserialize")]
    pub rel_error: Option<f64>,
    /// [`REPLAY_TOLERANCE`].
    pub tolerance: f64,
    /// Whether the replay reproduces `J*` to the tolerance.
    pub holds: bool,
    /// How the control is applied, in words.
    pub control: String,
}

/// `J*` of a reproduction's outputs (`baseline-optimal`'s `optimal.j_star`), if it ran.
#[must_use]
pub fn j_star_of(outputs: &[SuiteOutput]) -> Option<f64> {
    outputs
        .iter()
        .find(|o| o.name == SUITE)
        .and_then(SuiteOutput::run)
        .and_then(|r| match r.optimal.as_ref()?.as_ref()? {
            Optimal::Suite(o) => Some(o.j_star),
            Optimal::Plant(_) => None,
        })
        .filter(|j| j.is_finite() && *j > 0.0)
}

/// The cost a suite is ranked by: `comparison_cost_integral` of a completed run.
fn ranked_cost(m: &RunRecord) -> Option<f64> {
    m.metrics
        .comparison_cost_integral
        .filter(|c| c.is_finite() && m.completed())
}

/// `optimality_gap = cost / J* − 1` (cost: the comparison cost of a completed run) and
/// `learning_gain = (J0 − J_learned) / (J0 − J*)` (`J0`: `initial_policy_check.comparison_cost_integral`, the same
/// controller with its weights frozen at `W0`; `J_learned` the run's own cost), `null` where
/// they do not apply.
#[must_use]
pub fn gap_and_gain(m: &RunRecord, j_star: Option<f64>) -> (Option<f64>, Option<f64>) {
    let cost = ranked_cost(m);
    let gap = cost.zip(j_star).map(|(c, j)| c / j - 1.0);
    let j0 = m
        .initial_policy_check
        .as_ref()
        .and_then(|c| c.comparison_cost_integral)
        .filter(|c| c.is_finite());
    let gain = match (j0, cost, j_star) {
        (Some(j0), Some(jl), Some(js)) if (j0 - js).abs() > 0.0 => Some((j0 - jl) / (j0 - js)),
        _ => None,
    };
    (
        gap.filter(|v| v.is_finite()),
        gain.filter(|v| v.is_finite()),
    )
}

/// Sets `optimality_gap` and `learning_gain` (SPEC §15) in every output's record and
/// rewrites its `DIR/<suite>/metrics.json` (atomically) where one was written: the known-answer
/// suite's keys are its own (`null` both: it is ranked by no cost).
///
/// # Errors
/// I/O errors.
pub fn annotate(outputs: &mut [SuiteOutput], out: &Path) -> Result<()> {
    let j_star = j_star_of(outputs);
    for o in outputs.iter_mut() {
        let path = out.join(&o.name).join("metrics.json");
        if !path.is_file() {
            continue;
        }
        match &mut o.record {
            SuiteRecord::Run(r) => {
                let (gap, gain) = gap_and_gain(r, j_star);
                r.optimality_gap = Some(gap);
                r.learning_gain = Some(gain);
                r.write(&path)
            }
            SuiteRecord::Known(v) => {
                let Some(obj) = v.as_object_mut() else {
                    continue;
                };
                obj.insert("optimality_gap".into(), Value::Null);
                obj.insert("learning_gain".into(), Value::Null);
                sim::write_json_atomic(&path, v).map_err(crate::Error::from)
            }
            SuiteRecord::Plants(_) | SuiteRecord::Study => continue,
        }
        .with_context(|| format!("rewriting {}", path.display()))?;
    }
    Ok(())
}
