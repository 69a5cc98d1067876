//! The yardstick `J*` of a plant scenario (SPEC §15 on any plant of SPEC §16): the open-loop
//! optimum of the scenario's own cost (its `[controller.cost]` and `r`, what
//! `comparison_cost_integral` measures) over the whole horizon, on the controller's model from
//! the scenario's `x0`, by the iLQR of [`control::optimal`] (generic over the plant: any
//! [`dynamics::ControlAffine`] at any supported size). The refinement levels
//! ([`PlantRefinement`]) shrink the integration step to the run's own `dt` and then the mesh;
//! `J*` is refined when the last level changes it by less than
//! [`crate::optimal::REFINED_TOLERANCE`] relative and its solver converged. The last level's
//! control is replayed on the simulator on the TRUE plant at the run's `dt`
//! ([`control::OptimalReplay`]); the replay's cost must reproduce `J*` to
//! [`crate::optimal::REPLAY_TOLERANCE`] (it does when `[model]` = `[plant]`).
//!
//! Unlike the paper's robot (`baseline-optimal`, whose 100 s horizon ends with the LQR-PP
//! policy), the optimisation horizon is the run's horizon: plant scenarios are short (20 s),
//! and the run's cost is the integral over exactly that horizon.

use std::time::Instant;

use anyhow::{bail, Context, Result};
use control::{OptimalControl, OptimalReplay, OptimalSettings, OptimalSolution, Termination};
use serde::{Deserialize, Serialize};

use super::file::PlantScenario;
use super::run::{at_size, controller};
use super::spec::{DynPlant, SizeVisitor};
use crate::optimal::{REFINED_TOLERANCE, REPLAY_TOLERANCE};
use crate::record::{Optimal, RunRecord};

/// The refinement levels of a plant scenario's `J*`, coarse to fine; each level is
/// warm-started from the previous one's control.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlantRefinement {
    /// `(mesh_dt, integration step)` per level (s); the step divides the mesh.
    pub levels: Vec<(f64, f64)>,
    /// Solver tolerance of the last level (the others use 100 times it).
    pub tolerance: f64,
    /// Largest number of iterations per level.
    pub max_iterations: usize,
}

impl PlantRefinement {
    /// What the `plants` suite runs for a run step `dt`: mesh 0.02 s at 5 `dt`, then mesh
    /// 0.01 s and 0.005 s at `dt` (the run's own integration); tolerance 1e-10 (1e-8 on the
    /// first two levels). Measured on the shipped scenarios: the integration step changes `J*`
    /// by ~1e-6, the mesh 0.02 → 0.01 s by 1–4e-4 (piecewise-constant control, O(mesh²)).
    #[must_use]
    pub fn for_step(dt: f64) -> Self {
        Self {
            levels: vec![(0.02, 5.0 * dt), (0.01, dt), (0.005, dt)],
            tolerance: 1e-10,
            max_iterations: 200,
        }
    }

    /// The solver settings of every level over the horizon `horizon` (s).
    ///
    /// # Errors
    /// No level; a step that does not divide its mesh (to 1e-9), a mesh that does not divide
    /// the horizon, settings the solver refuses.
    pub fn settings(&self, horizon: f64) -> Result<Vec<OptimalSettings>> {
        if self.levels.is_empty() {
            bail!("J*: no refinement level");
        }
        let last = self.levels.len() - 1;
        self.levels
            .iter()
            .enumerate()
            .map(|(i, &(mesh_dt, step))| {
                let ratio = mesh_dt / step;
                let substeps = ratio.round();
                if !(substeps >= 1.0 && (ratio - substeps).abs() <= 1e-9 * ratio) {
                    bail!(
                        "J*: refinement level {}: the step {step} s does not divide the mesh {mesh_dt} s",
                        i + 1
                    );
                }
                let s = OptimalSettings {
                    horizon,
                    mesh_dt,
                    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                    substeps: substeps as usize,
                    tolerance: if i == last {
                        self.tolerance
                    } else {
                        100.0 * self.tolerance
                    },
                    max_iterations: self.max_iterations,
                    fd_step: 1e-6,
                };
                s.validate()
                    .with_context(|| format!("J*: refinement level {}", i + 1))?;
                Ok(s)
            })
            .collect()
    }
}

/// One refinement level of a plant scenario's `J*`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantLevel {
    /// Mesh (s).
    pub mesh_dt_s: f64,
    /// RK4 sub-steps per mesh interval.
    pub substeps: usize,
    /// Solver tolerance.
    pub tolerance: f64,
    /// `J*` of the level.
    pub j_star: f64,
    /// `|J* − J*_previous| / J*` (`None` for the first level).
    pub change: Option<f64>,
    /// The warm start's cost.
    pub initial_cost: f64,
    /// Accepted iterations.
    pub iterations: usize,
    /// Why the solver stopped.
    pub termination: Termination,
    /// `|∂J/∂mu|` (L²) at the warm start.
    pub initial_gradient_norm: f64,
    /// The same at the solution.
    pub gradient_norm: f64,
    /// Wall time (s).
    pub wall_time_s: f64,
}

/// The refined optimum of a plant scenario and its replay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantOptimum {
    /// `J*`: the last level's.
    pub j_star: f64,
    /// Whether the last level changed `J*` by less than [`REFINED_TOLERANCE`] and converged.
    pub refined: bool,
    /// [`REFINED_TOLERANCE`].
    pub refined_tolerance: f64,
    /// One row per level.
    pub levels: Vec<PlantLevel>,
    /// The replay's `comparison_cost_integral` on the true plant (`None`: it left the funnel).
    pub replay_cost: Option<f64>,
    /// `|replay − J*| / J*`.
    pub replay_rel_error: Option<f64>,
    /// [`REPLAY_TOLERANCE`].
    pub replay_tolerance: f64,
    /// Whether the replay reproduces `J*` to [`REPLAY_TOLERANCE`].
    pub replay_holds: bool,
    /// The replay's largest funnel ratio.
    pub replay_max_funnel_ratio: Option<f64>,
    /// The method, in words ([`METHOD`]).
    pub method: String,
    /// Wall time of the levels and the replay (s).
    pub wall_time_s: f64,
    /// The last level's mesh (s).
    pub mesh_dt_s: f64,
    /// The last level's controls `mu_k` (one vector of M per mesh interval; not written).
    #[serde(skip)]
    pub controls: Vec<Vec<f64>>,
}

/// The method as `metrics.json` names it.
pub const METHOD: &str = "iLQR (control::optimal) on the RK4-discretised model over the run's horizon from x0: mu piecewise constant on the mesh (u = mu_k + nu(t)), finite-difference sensitivities of the plant, exact barrier derivatives; replayed on the simulator on the true plant";

struct OptimumVisitor<'a> {
    s: &'a PlantScenario,
    refinement: &'a PlantRefinement,
}

impl SizeVisitor for OptimumVisitor<'_> {
    type Output = Result<PlantOptimum>;
    fn visit<const N: usize, const M: usize, const D: usize>(
        self,
        plant: DynPlant<N, M>,
        model: DynPlant<N, M>,
    ) -> Self::Output {
        let started = Instant::now();
        let file = &self.s.file;
        let at = at_size::<N, M, D>(file).map_err(|(k, m)| anyhow::anyhow!("`{k}`: {m}"))?;
        let start_policy = || controller(file, &file.controller, &model, &at);
        let problem = start_policy()?.problem().clone();
        let settings = self.refinement.settings(at.sim.horizon)?;
        let mut levels: Vec<PlantLevel> = Vec::new();
        let mut previous: Option<(OptimalSolution<N, M>, OptimalSettings)> = None;
        for (i, level) in settings.iter().enumerate() {
            let t = Instant::now();
            let solver = OptimalControl::new(&problem, *level)?;
            let initial = match &previous {
                None => solver.policy_controls(&at.x0, &mut control::Fixed(start_policy()?))?,
                Some((sol, prev)) => {
                    let mut warm = OptimalReplay::new(
                        problem.clone(),
                        sol.controls.clone(),
                        prev.mesh_dt,
                        control::Fixed(start_policy()?),
                    )?;
                    solver.policy_controls(&at.x0, &mut warm)?
                }
            };
            let sol = solver
                .solve(&at.x0, &initial)
                .with_context(|| format!("J*: refinement level {}", i + 1))?;
            let change = levels
                .last()
                .map(|l: &PlantLevel| (sol.cost - l.j_star).abs() / sol.cost);
            levels.push(PlantLevel {
                mesh_dt_s: level.mesh_dt,
                substeps: level.substeps,
                tolerance: level.tolerance,
                j_star: sol.cost,
                change,
                initial_cost: sol.cost_history[0],
                iterations: sol.iterations,
                termination: sol.termination,
                initial_gradient_norm: sol.initial_gradient_norm,
                gradient_norm: sol.gradient_norm,
                wall_time_s: t.elapsed().as_secs_f64(),
            });
            previous = Some((sol, *level));
        }
        let (sol, last) = previous.context("J*: no level")?;
        let j_star = sol.cost;
        let refined = levels.last().is_some_and(|l| {
            l.change.is_some_and(|c| c < REFINED_TOLERANCE)
                && l.termination == Termination::Converged
        });
        let controls: Vec<Vec<f64>> = sol.controls.iter().map(|c| c.as_slice().to_vec()).collect();
        let mut replay = OptimalReplay::new(
            problem,
            sol.controls,
            last.mesh_dt,
            control::Fixed(start_policy()?),
        )?;
        let settings = at.sim.clone().without_trace();
        let run = sim::simulate(&plant, &mut replay, &at.x0, &settings, |_: f64| {})
            .context("J*: the replay")?;
        let replay_cost = run
            .metrics
            .comparison_cost_integral
            .filter(|_| run.metrics.status.is_completed());
        let replay_rel_error = replay_cost.map(|c| (c - j_star).abs() / j_star);
        Ok(PlantOptimum {
            j_star,
            refined,
            refined_tolerance: REFINED_TOLERANCE,
            levels,
            replay_cost,
            replay_rel_error,
            replay_tolerance: REPLAY_TOLERANCE,
            replay_holds: replay_rel_error.is_some_and(|r| r < REPLAY_TOLERANCE),
            replay_max_funnel_ratio: Some(
                run.metrics
                    .max_funnel_ratio
                    .iter()
                    .copied()
                    .fold(0.0, f64::max),
            ),
            method: METHOD.to_string(),
            wall_time_s: started.elapsed().as_secs_f64(),
            mesh_dt_s: last.mesh_dt,
            controls,
        })
    }
}

/// `J*` of a checked plant scenario with `refinement` (module docs).
///
/// # Errors
/// The plant or model does not build; the refinement's settings; the start policy's rollout
/// leaves the funnel (the solver needs a feasible warm start); a hard error of the replay.
pub fn optimum(s: &PlantScenario, refinement: &PlantRefinement) -> Result<PlantOptimum> {
    let plant = s
        .plant
        .build()
        .map_err(|m| anyhow::anyhow!("{}: `plant`: {m}", s.source))?;
    let model = s
        .model
        .build()
        .map_err(|m| anyhow::anyhow!("{}: `model`: {m}", s.source))?;
    super::spec::BuiltPlant::visit_pair(plant, model, OptimumVisitor { s, refinement })
        .map_err(|(p, m)| anyhow::anyhow!("plant {p:?} and model {m:?} differ in size"))?
        .with_context(|| format!("{}: J*", s.source))
}

/// Sets SPEC §15's keys of a plant run's record: `optimal` (the [`PlantOptimum`]),
/// `optimal_cost` (`J*`), `optimality_gap = cost / J* − 1` and `learning_gain = (J0 −
/// J_learned) / (J0 − J*)` (`J0`: `initial_policy_check`), `null` where they do not apply (a
/// run that did not complete, a fixed policy).
pub fn annotate(record: &mut RunRecord, optimum: Option<&PlantOptimum>) {
    let j_star = optimum
        .map(|o| o.j_star)
        .filter(|j| j.is_finite() && *j > 0.0);
    let (gap, gain) = crate::optimal::gap_and_gain(record, j_star);
    record.optimal = Some(optimum.map(|o| Optimal::Plant(Box::new(o.clone()))));
    record.optimal_cost = Some(j_star);
    record.optimality_gap = Some(gap);
    record.learning_gain = Some(gain);
}
