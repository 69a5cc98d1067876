//! The run of a plant scenario at the plant's size: the reference, basis, controller and
//! simulation settings built from the file, the loop simulated, the learning checks, and the
//! files of `cargo xtask run`.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use control::{ControllerSettings, CostSettings, Linearise};
use critic::PolynomialBasis;
use dynamics::{Reference, Sine, SumOfSines};
use nalgebra::{SMatrix, SVector};
use serde_json::{json, Value};
use sim::SimSettings;

use super::file::{
    AnyBasisSpec, AnyPolicySpec, AnyReferenceSpec, PlantScenario, PlantScenarioFile,
};
use super::spec::{BuiltPlant, DynPlant, IdentifiedVisitor, SizeVisitor, SupportedSize};
use crate::progress::ProgressBar;
use crate::record::RunRecord;
use crate::runs::SuiteOutput;

/// The reference of a plant scenario at size N.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyReference<const N: usize> {
    /// The paper's (N = 4).
    Paper,
    /// A sum of sines per joint.
    Sines(SumOfSines<N>),
    /// A linear generator `xdot_r = H x_r`, `x_r(t) = expm(H t) x_r(0)` (the exponential of
    /// a dynamic matrix: no size bound on N).
    Linear {
        /// `H`.
        h: SMatrix<f64, N, N>,
        /// `x_r(0)`.
        x0: SVector<f64, N>,
    },
    /// A constant set point.
    Constant(SVector<f64, N>),
}

impl<const N: usize> Reference<N> for AnyReference<N> {
    fn x_r(&self, t: f64) -> SVector<f64, N> {
        match self {
            AnyReference::Paper => {
                let v = [0.5 * (2.0 * t).cos(), t.cos(), -(2.0 * t).sin(), -t.sin()];
                SVector::from_fn(|i, _| v[i])
            }
            AnyReference::Sines(s) => s.x_r(t),
            AnyReference::Linear { h, x0 } => {
                let e = nalgebra::DMatrix::from_column_slice(N, N, (h * t).as_slice()).exp();
                SVector::from_column_slice(
                    (e * nalgebra::DVector::from_column_slice(x0.as_slice())).as_slice(),
                )
            }
            AnyReference::Constant(x) => *x,
        }
    }
    fn rate(&self, t: f64, x_r: &SVector<f64, N>) -> SVector<f64, N> {
        match self {
            AnyReference::Paper => {
                let v = [x_r[2], x_r[3], -4.0 * x_r[0], -x_r[1]];
                SVector::from_fn(|i, _| v[i])
            }
            AnyReference::Sines(s) => sines_rate(s, t, x_r),
            AnyReference::Linear { h, .. } => h * x_r,
            AnyReference::Constant(_) => SVector::zeros(),
        }
    }
}

/// `ẋ_r` of a sum of sines. With one term per joint the reference is autonomous in `x_r`
/// (SPEC [R4]): `q_r = a sin(ω t + φ)` gives `ẋ_r = [q̇_r; −ω² q_r]`, read from `x_r` itself,
/// equal to the closed form on the reference's own trajectory. The controller then sees the
/// same reference dynamics at any `x_r` paired with any time: the policy-iteration rule
/// evaluates a policy at reference states of other times than the cost's (its extrapolated
/// points), where the closed form at the cost's time would add a spurious error drift `q̇_r(t)
/// − q̇_r(t')` that no value of the error can represent (measured on the pendulum: relative
/// Bellman residual 0.60 at any spread, every candidate refused). With several terms on a
/// joint `x_r = [q; q̇]` does not determine `q̈`, and the closed form at `t` is used.
fn sines_rate<const N: usize>(s: &SumOfSines<N>, t: f64, x_r: &SVector<f64, N>) -> SVector<f64, N> {
    let n = N / 2;
    let joints = s.joints();
    if joints.iter().all(|terms| terms.len() == 1) {
        let mut xd = SVector::<f64, N>::zeros();
        for (j, terms) in joints.iter().enumerate() {
            let w = terms[0].frequency;
            xd[j] = x_r[n + j];
            xd[n + j] = -w * w * x_r[j];
        }
        xd
    } else {
        s.rate(t, x_r)
    }
}

/// A problem found at the plant's size: `(dotted key, message)`.
pub type Problem = (String, String);

fn problem(key: &str, message: impl Into<String>) -> Problem {
    (key.to_string(), message.into())
}

fn vector<const N: usize>(key: &str, v: &[f64], what: &str) -> Result<SVector<f64, N>, Problem> {
    if v.len() != N {
        return Err(problem(
            key,
            format!("expected {N} entries ({what}), got {}", v.len()),
        ));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(problem(
            &format!("{key}.{}", i + 1),
            format!("must be finite, got {:?}", v[i]),
        ));
    }
    Ok(SVector::from_column_slice(v))
}

/// The reference of `spec` at size N.
///
/// # Errors
/// The key and what is wrong.
pub fn reference<const N: usize>(spec: &AnyReferenceSpec) -> Result<AnyReference<N>, Problem> {
    let dynamics_error = |e: dynamics::Error| problem("reference", e.to_string());
    match spec {
        AnyReferenceSpec::Paper {} => {
            if N == 4 {
                Ok(AnyReference::Paper)
            } else {
                Err(problem(
                    "reference.kind",
                    format!("the paper's reference has 4 states, the plant {N}"),
                ))
            }
        }
        AnyReferenceSpec::Sines {
            amplitude,
            omega,
            phase,
        } => {
            let joints = N / 2;
            if !N.is_multiple_of(2) {
                return Err(problem(
                    "reference.kind",
                    format!("a sum of sines is x_r = [q_r; q̇_r] and needs an even number of states, the plant has {N} (use kind = \"linear\" or \"constant\")"),
                ));
            }
            for (key, list, required) in [
                ("amplitude", amplitude, true),
                ("omega", omega, true),
                ("phase", phase, false),
            ] {
                if !(list.len() == joints || (!required && list.is_empty())) {
                    return Err(problem(
                        &format!("reference.{key}"),
                        format!(
                            "expected {joints} entries (one per joint q_j of x = [q; q̇]), got {}",
                            list.len()
                        ),
                    ));
                }
            }
            let mut terms = Vec::with_capacity(joints);
            for j in 0..joints {
                let (a, w) = (amplitude[j].values(), omega[j].values());
                let p = phase
                    .get(j)
                    .map_or_else(|| vec![0.0; a.len()], super::file::OneOrMany::values);
                if w.len() != a.len() || p.len() != a.len() {
                    return Err(problem(
                        &format!("reference.omega.{}", j + 1),
                        format!("joint {} has {} amplitudes, {} frequencies and {} phases: one of each per term", j + 1, a.len(), w.len(), p.len()),
                    ));
                }
                terms.push((0..a.len()).map(|k| Sine::new(a[k], w[k], p[k])).collect());
            }
            SumOfSines::new(terms)
                .map(AnyReference::Sines)
                .map_err(dynamics_error)
        }
        AnyReferenceSpec::Linear { h, x0 } => {
            if h.len() != N || h.iter().any(|r| r.len() != N) {
                return Err(problem(
                    "reference.h",
                    format!("expected {N} rows of {N} entries"),
                ));
            }
            if let Some((i, j)) = (0..N)
                .flat_map(|i| (0..N).map(move |j| (i, j)))
                .find(|(i, j)| !h[*i][*j].is_finite())
            {
                return Err(problem(
                    &format!("reference.h.{}.{}", i + 1, j + 1),
                    "must be finite",
                ));
            }
            let h = SMatrix::<f64, N, N>::from_fn(|i, j| h[i][j]);
            let x0 = vector::<N>("reference.x0", x0, "x_r(0)")?;
            Ok(AnyReference::Linear { h, x0 })
        }
        AnyReferenceSpec::Constant { x } => {
            let x = if x.is_empty() {
                SVector::zeros()
            } else {
                vector::<N>("reference.x", x, "the set point")?
            };
            Ok(AnyReference::Constant(x))
        }
    }
}

/// The basis of `spec` over `eta` (D = 2N variables).
///
/// # Errors
/// The key and what is wrong.
pub fn basis<const N: usize, const D: usize>(
    spec: &AnyBasisSpec,
) -> Result<PolynomialBasis<D>, Problem> {
    let critic_error = |e: critic::Error| problem("basis", e.to_string());
    match spec {
        AnyBasisSpec::QuadraticE {} => {
            let vars: Vec<usize> = (0..N).collect();
            PolynomialBasis::<D>::quadratic_in(&vars).map_err(critic_error)
        }
        AnyBasisSpec::Quadratic {} => PolynomialBasis::<D>::quadratic().map_err(critic_error),
        AnyBasisSpec::Paper {} => {
            if D != 8 {
                return Err(problem(
                    "basis.kind",
                    format!(
                        "the paper's basis is over 8 variables (4 states), this plant's over {D}"
                    ),
                ));
            }
            let paper = PolynomialBasis::<8>::paper();
            let n = critic::Basis::len(&paper);
            let rows: Vec<[u32; D]> = (0..n)
                .filter_map(|k| paper.exponents(k).map(|e| std::array::from_fn(|v| e[v])))
                .collect();
            let scales = (0..n).filter_map(|k| paper.scale(k)).collect();
            PolynomialBasis::<D>::new(rows, scales).map_err(critic_error)
        }
        AnyBasisSpec::Polynomial { exponents, scales } => {
            use crate::limits::{MAX_EXPONENT, MAX_FEATURES};
            if exponents.len() > MAX_FEATURES {
                return Err(problem(
                    "basis.exponents",
                    format!("{} features; the limit is {MAX_FEATURES}", exponents.len()),
                ));
            }
            let mut rows = Vec::with_capacity(exponents.len());
            for (k, e) in exponents.iter().enumerate() {
                if let Some(v) = e.iter().position(|x| *x > MAX_EXPONENT) {
                    return Err(problem(
                        &format!("basis.exponents.{}.{}", k + 1, v + 1),
                        format!("exponent {} is above the limit {MAX_EXPONENT}", e[v]),
                    ));
                }
                let row: [u32; D] = e.as_slice().try_into().map_err(|_| {
                    problem(
                        &format!("basis.exponents.{}", k + 1),
                        format!("expected {D} exponents (eta = [e; x_r]), got {}", e.len()),
                    )
                })?;
                rows.push(row);
            }
            let scales = scales.clone().unwrap_or_else(|| vec![1.0; rows.len()]);
            PolynomialBasis::<D>::new(rows, scales).map_err(critic_error)
        }
    }
}

/// What a plant scenario builds at its size, before a loop.
#[doc(hidden)]
pub struct AtSize<const N: usize, const M: usize, const D: usize> {
    pub(super) reference: AnyReference<N>,
    pub(super) basis: PolynomialBasis<D>,
    pub sim: SimSettings<N>,
    pub x0: SVector<f64, N>,
}

#[doc(hidden)]
pub fn at_size<const N: usize, const M: usize, const D: usize>(
    file: &PlantScenarioFile,
) -> Result<AtSize<N, M, D>, Problem> {
    let reference = reference::<N>(&file.reference)?;
    let basis = basis::<N, D>(&file.basis)?;
    let run = &file.run;
    let x0 = vector::<N>("run.x0", &run.x0, "one per state")?;
    let settings = &file.controller;
    let valid = settings
        .validate::<N, M>()
        .map_err(|e| problem("controller", e.to_string()))?;
    let CostSettings::Prescribed(pp) = &settings.cost else {
        return Err(problem(
            "controller.cost.kind",
            "a plant scenario needs a prescribed-performance cost: its funnel is what the run is measured by",
        ));
    };
    if !(run.horizon.is_finite() && run.horizon > 0.0) {
        return Err(problem(
            "run.horizon",
            format!(
                "must be a finite number of seconds > 0, got {:?}",
                run.horizon
            ),
        ));
    }
    let mut sim = SimSettings::<N>::new();
    if let Some(limit) =
        super::file::input_limit_of(&file.plant).map_err(|m| problem("plant.input_limit", m))?
    {
        vector::<M>("plant.input_limit", &limit, "one limit per input")?;
        sim.input_limit = Some(limit);
        sim.validate_input_limit(M)
            .map_err(|e| problem("plant.input_limit", e.to_string()))?;
    }
    sim.dt = run.dt;
    sim.horizon = run.horizon;
    sim.trace_period = run.trace_period;
    sim.divergence_limit = run.divergence_limit;
    sim.metrics_funnel = valid.cost().error_funnel().cloned();
    sim.preflight_reference_funnel = valid.cost().reference_funnel().cloned();
    sim.comparison_cost = Some(sim::ComparisonCost {
        penalty: pp
            .penalty::<N>()
            .map_err(|e| problem("controller.cost", e.to_string()))?,
        r: settings.r.clone(),
    });
    if !run.measurement_noise.is_empty() {
        vector::<N>(
            "run.measurement_noise",
            &run.measurement_noise,
            "one standard deviation per state",
        )?;
        sim.measurement_noise = sim::MeasurementNoise::new(&run.measurement_noise, run.seed)
            .map_err(|e| problem("run.measurement_noise", e.to_string()))?;
    }
    let (steps, _) = sim.validate().map_err(|e| problem("run", e.to_string()))?;
    #[allow(clippy::cast_precision_loss)]
    let end = steps as f64 * run.dt;
    if (end - run.horizon).abs() > 1e-9 * run.horizon {
        return Err(problem(
            "run.horizon",
            format!(
                "the horizon {:?} s is not a whole number of steps of dt = {:?} s",
                run.horizon, run.dt
            ),
        ));
    }
    Ok(AtSize {
        reference,
        basis,
        sim,
        x0,
    })
}

pub(super) type PlantController<const N: usize, const M: usize, const D: usize> =
    control::Controller<DynPlant<N, M>, AnyReference<N>, PolynomialBasis<D>, N, M, D>;

#[doc(hidden)]
pub fn controller<const N: usize, const M: usize, const D: usize>(
    file: &PlantScenarioFile,
    settings: &ControllerSettings,
    model: &DynPlant<N, M>,
    at: &AtSize<N, M, D>,
) -> control::Result<PlantController<N, M, D>> {
    let projection = match file.basis {
        AnyBasisSpec::Paper {} => control::LqrProjection::PaperRule,
        _ => control::LqrProjection::LeastSquares,
    };
    control::Controller::with_lqr_projection(
        model.clone(),
        at.reference.clone(),
        at.basis.clone(),
        settings,
        projection,
    )
}

struct CheckVisitor<'a>(&'a PlantScenarioFile);

impl SizeVisitor for CheckVisitor<'_> {
    type Output = Result<(), Problem>;
    fn visit<const N: usize, const M: usize, const D: usize>(
        self,
        _plant: DynPlant<N, M>,
        model: DynPlant<N, M>,
    ) -> Self::Output {
        let at = at_size::<N, M, D>(self.0)?;
        let c = controller(self.0, &self.0.controller, &model, &at)
            .map_err(|e| problem("controller", e.to_string()))?;
        if let Some(g) = &self.0.guard {
            control::FunnelGuarded::<_, DynPlant<N, M>>::new(c, g)
                .map_err(|e| problem("guard", e.to_string()))?;
        }
        Ok(())
    }
}

/// Builds the identified loop once (the estimator's settings checked against the model's
/// regressor).
struct CheckIdentified<'a>(&'a PlantScenarioFile, control::IdentificationSettings);

impl IdentifiedVisitor for CheckIdentified<'_> {
    type Output = Result<(), Problem>;
    fn visit<const N: usize, const M: usize, const D: usize, const K: usize>(
        self,
        _plant: DynPlant<N, M>,
        model: DynPlant<N, M>,
    ) -> Self::Output {
        let at = at_size::<N, M, D>(self.0)?;
        let c = controller(self.0, &self.0.controller, &model, &at)
            .map_err(|e| problem("controller", e.to_string()))?;
        control::Identified::<_, DynPlant<N, M>, N, M, K>::new(
            control::Fixed(c),
            &self.1,
            None,
            at.sim.trace_period,
            at.sim.horizon,
        )
        .and_then(|id| id.with_input_limit(at.sim.input_limit.as_deref()))
        .map_err(|e| problem("identification", e.to_string()))?;
        Ok(())
    }
}

/// Checks a plant scenario at its size (everything the run builds, built once).
pub(crate) fn check_at_size(
    s: &PlantScenario,
    plant: BuiltPlant,
    model: BuiltPlant,
) -> Result<(), Problem> {
    if let Some(id) = s.file.identification {
        BuiltPlant::visit_identified(plant.clone(), model.clone(), CheckIdentified(&s.file, id))
            .map_err(|m| problem("identification", m))??;
    }
    BuiltPlant::visit_pair(plant, model, CheckVisitor(&s.file))
        .map_err(|(p, m)| problem("model", format!("sizes {p:?} and {m:?} differ")))?
}

/// One finished run of a plant scenario: the simulator's run and its `metrics.json` record.
#[derive(Debug, Clone)]
pub struct PlantRun {
    /// The run (metrics, trace).
    pub run: sim::Run,
    /// `metrics.json` (SPEC §7's keys, `config` with the plant kind and its parameters, the
    /// learning checks of SPEC §12).
    pub record: RunRecord,
    /// The identification's summary and rows, with `[identification]`.
    pub identification: Option<PlantIdentification>,
}

/// The identification outputs of a run (`[identification]`).
#[derive(Debug, Clone)]
pub struct PlantIdentification {
    /// `metrics.json` `identification`.
    pub summary: control::IdentificationSummary,
    /// The rows of `identification.csv`.
    pub history: Vec<control::IdentificationRow>,
}

/// A simulated loop: the run, the identification's outputs, the policy-iteration rule's
/// report.
type Wrapped = (
    sim::Run,
    Option<PlantIdentification>,
    Option<control::IterationReport>,
);

/// The observer every simulation of this module is given: one type, so that the loop of each
/// size is compiled once here, whatever observer a caller passes (each closure type would
/// otherwise compile every size's loop again, in every crate that calls [`simulate`]).
type Progress<'a> = &'a mut dyn FnMut(f64);

/// What closes the loop around the guarded controller and simulates it: nothing
/// ([`Plain`]), or online identification of the model ([`WithIdentification`]).
trait Wrap<const N: usize, const M: usize> {
    fn simulate<C>(
        self,
        cl: C,
        plant: &DynPlant<N, M>,
        at: &AtSizeSim<'_, N>,
        observer: Progress<'_>,
    ) -> Result<Wrapped>
    where
        C: control::ControlLaw<N, M> + control::AdaptiveModel<DynPlant<N, M>>;
}

/// The start and settings of a simulation.
struct AtSizeSim<'a, const N: usize> {
    x0: &'a SVector<f64, N>,
    sim: &'a SimSettings<N>,
}

struct Plain;

impl<const N: usize, const M: usize> Wrap<N, M> for Plain {
    fn simulate<C>(
        self,
        mut cl: C,
        plant: &DynPlant<N, M>,
        at: &AtSizeSim<'_, N>,
        observer: Progress<'_>,
    ) -> Result<Wrapped>
    where
        C: control::ControlLaw<N, M> + control::AdaptiveModel<DynPlant<N, M>>,
    {
        let run = sim::simulate(plant, &mut cl, at.x0, at.sim, observer)?;
        let report = control::ControlLaw::diagnostics(&mut cl).and_then(|d| d.iteration_report());
        Ok((run, None, report))
    }
}

/// Integral concurrent learning of the model's `K` parameters around the loop; the estimator
/// integrates the input the plant receives (clipped to `[plant] input_limit`).
struct WithIdentification<const K: usize> {
    settings: control::IdentificationSettings,
    theta_true: Option<SVector<f64, K>>,
}

impl<const N: usize, const M: usize, const K: usize> Wrap<N, M> for WithIdentification<K>
where
    DynPlant<N, M>: dynamics::LinearInParameters<N, M, K>,
{
    fn simulate<C>(
        self,
        cl: C,
        plant: &DynPlant<N, M>,
        at: &AtSizeSim<'_, N>,
        observer: Progress<'_>,
    ) -> Result<Wrapped>
    where
        C: control::ControlLaw<N, M> + control::AdaptiveModel<DynPlant<N, M>>,
    {
        let mut id = control::Identified::<C, DynPlant<N, M>, N, M, K>::new(
            cl,
            &self.settings,
            self.theta_true,
            at.sim.trace_period,
            at.sim.horizon,
        )?
        .with_input_limit(at.sim.input_limit.as_deref())?;
        let run = sim::simulate(plant, &mut id, at.x0, at.sim, observer)?;
        let report = control::ControlLaw::diagnostics(&mut id).and_then(|d| d.iteration_report());
        Ok((
            run,
            Some(PlantIdentification {
                summary: id.summary(),
                history: id.history().to_vec(),
            }),
            report,
        ))
    }
}

/// Simulates `file`'s settings with the controller built on `model`, integrated on `plant`,
/// then (for a learning run) the basis pre-flight and the final- and initial-policy checks.
fn simulate_at<const N: usize, const M: usize, const D: usize>(
    file: &PlantScenarioFile,
    plant: &DynPlant<N, M>,
    model: &DynPlant<N, M>,
    observer: Progress<'_>,
    wrap: impl Wrap<N, M>,
) -> Simulated {
    let at = at_size::<N, M, D>(file).map_err(|(k, m)| anyhow::anyhow!("`{k}`: {m}"))?;
    let ctrl = controller(file, &file.controller, model, &at)?;
    let preflight = match file.policy {
        AnyPolicySpec::Learned => {
            let settings = control::BasisPreflightSettings {
                horizon: at.sim.horizon,
                seed: file.run.seed,
                ..control::BasisPreflightSettings::default()
            };
            let error_box = at
                .sim
                .metrics_funnel
                .as_ref()
                .map_or_else(SVector::zeros, |f| f.bounds(0.0));
            control::basis_preflight(&ctrl, &error_box, &settings).ok()
        }
        AnyPolicySpec::Fixed => None,
    };
    let sim_at = AtSizeSim {
        x0: &at.x0,
        sim: &at.sim,
    };
    let (run, identification, iteration) = match file.policy {
        AnyPolicySpec::Fixed => (
            sim::simulate(plant, &mut control::Fixed(ctrl), &at.x0, &at.sim, observer)?,
            None,
            None,
        ),
        AnyPolicySpec::Learned => {
            let guard = file.guard.unwrap_or(control::GuardSettings {
                gain: 0.0,
                ..control::GuardSettings::default()
            });
            let cl = control::FunnelGuarded::<_, DynPlant<N, M>>::new(ctrl, &guard)?;
            wrap.simulate(cl, plant, &sim_at, observer)?
        }
    };
    let fixed_check = |w: &[f64]| -> Result<sim::FinalPolicyCheck> {
        let mut settings = file.controller.clone();
        settings.initial_weights = control::InitialWeights::Given(w.to_vec());
        let c = controller(file, &settings, model, &at)?;
        let mut quiet = |_: f64| {};
        let r = sim::simulate(
            plant,
            &mut control::Fixed(c),
            &at.x0,
            &at.sim,
            &mut quiet as Progress<'_>,
        )?;
        Ok(sim::FinalPolicyCheck::of(&r.metrics))
    };
    let (final_check, initial_check) = match file.policy {
        AnyPolicySpec::Learned => (
            Some(fixed_check(&run.metrics.final_weights).context("final-policy check")?),
            Some(fixed_check(&run.metrics.initial_weights).context("initial-policy check")?),
        ),
        AnyPolicySpec::Fixed => (None, None),
    };
    // `suite` and `wall_time_s` are the caller's (the whole run, checks included).
    let mut record = RunRecord::new("", &run, 0.0);
    record.basis_preflight = preflight;
    record.final_policy_check = final_check;
    record.initial_policy_check = initial_check;
    record.policy_iteration = Some(iteration);
    record.identification = identification.as_ref().map(|id| id.summary.clone());
    Ok((run, record, identification))
}

struct RunVisitor<'a, 'o> {
    file: &'a PlantScenarioFile,
    observer: Progress<'o>,
}

type Simulated = Result<(sim::Run, RunRecord, Option<PlantIdentification>)>;

impl SizeVisitor for RunVisitor<'_, '_> {
    type Output = Simulated;
    fn visit<const N: usize, const M: usize, const D: usize>(
        self,
        plant: DynPlant<N, M>,
        model: DynPlant<N, M>,
    ) -> Self::Output {
        simulate_at::<N, M, D>(self.file, &plant, &model, self.observer, Plain)
    }
}

impl IdentifiedVisitor for RunVisitor<'_, '_> {
    type Output = Simulated;
    fn visit<const N: usize, const M: usize, const D: usize, const K: usize>(
        self,
        plant: DynPlant<N, M>,
        model: DynPlant<N, M>,
    ) -> Self::Output {
        use dynamics::LinearInParameters;
        let settings = self
            .file
            .identification
            .context("identification settings")?;
        // The true parameters are reported against only when the plant has the model's
        // parameters (the same names), never used by the loop.
        let names = |p: &DynPlant<N, M>| LinearInParameters::<N, M, K>::parameter_names(p);
        let theta_true = (plant.regressor_len() == Some(K) && names(&plant) == names(&model))
            .then(|| LinearInParameters::<N, M, K>::parameters(&plant));
        simulate_at::<N, M, D>(
            self.file,
            &plant,
            &model,
            self.observer,
            WithIdentification::<K> {
                settings,
                theta_true,
            },
        )
    }
}

/// Runs `file` on `plant` with its controller designed on `model`, with identification when
/// `[identification]` is given.
fn visit_run(
    plant: BuiltPlant,
    model: BuiltPlant,
    file: &PlantScenarioFile,
    observer: Progress<'_>,
) -> Simulated {
    let visitor = RunVisitor { file, observer };
    if file.identification.is_some() && file.policy == AnyPolicySpec::Learned {
        BuiltPlant::visit_identified(plant, model, visitor)
            .map_err(|m| anyhow::anyhow!("`identification`: {m}"))?
    } else {
        BuiltPlant::visit_pair(plant, model, visitor)
            .map_err(|(p, m)| anyhow::anyhow!("plant {p:?} and model {m:?} differ in size"))?
    }
}

/// The `config` object of a plant run's `metrics.json`.
fn config(s: &PlantScenario) -> Result<Value> {
    let named = |p: &dyn super::PlantSpec| -> Value {
        p.parameter_names()
            .into_iter()
            .zip(p.parameters())
            .map(|(k, v)| (k, json!(v)))
            .collect::<serde_json::Map<_, _>>()
            .into()
    };
    let f = &s.file;
    Ok(json!({
        "plant": s.plant.to_table(),
        "model_plant": s.model.to_table(),
        "plant_parameters": named(s.plant.as_ref()),
        "model_parameters": named(s.model.as_ref()),
        "reference": f.reference,
        "basis": f.basis,
        "controller": f.controller,
        "policy": f.policy,
        "x0": f.run.x0,
        "dt": f.run.dt,
        "horizon_s": f.run.horizon,
        "trace_period_s": f.run.trace_period,
        "divergence_limit": f.run.divergence_limit,
        "guard": f.guard,
        "identification": f.identification,
        "input_limit": super::file::input_limit_of(&f.plant).ok().flatten(),
        "measurement_noise": f.run.measurement_noise,
        "ranking_cost": "the scenario's own cost: controller.cost and controller.r (comparison_cost_integral)",
        "scenario": s.to_toml()?,
    }))
}

/// Runs a checked plant scenario without writing anything; `observer` sees the simulated time.
///
/// # Errors
/// Hard errors of the simulation and the checks.
pub fn simulate(s: &PlantScenario, mut observer: impl sim::Observer) -> Result<PlantRun> {
    let start = Instant::now();
    let plant = s
        .plant
        .build()
        .map_err(|m| anyhow::anyhow!("{}: `plant`: {m}", s.source))?;
    let model = s
        .model
        .build()
        .map_err(|m| anyhow::anyhow!("{}: `model`: {m}", s.source))?;
    let (run, mut record, identification) =
        visit_run(plant, model, &s.file, &mut |t| observer.progress(t))
            .with_context(|| format!("{}: simulation", s.source))?;
    record.suite = s.name().to_string();
    record.config = Some(config(s)?);
    record.deviations = Some(
        s.file
            .deviations
            .iter()
            .map(|(k, v)| format!("{k}: {v}"))
            .collect(),
    );
    record.wall_time_s = start.elapsed().as_secs_f64();
    Ok(PlantRun {
        run,
        record,
        identification,
    })
}

/// Runs `file`'s settings (reference, basis, controller, policy, run, guard; its `[plant]`
/// and `[model]` are not read) on a plant of your own: `plant` is integrated, the controller
/// is designed on `model` (default: `plant`). The plant is any [`Linearise`] (a
/// [`dynamics::ControlAffine`] with `impl control::Linearise<N, M> for MyPlant {}` for the
/// central-difference linearisation the LQR start needs) of a size this build supports
/// ([`super::SUPPORTED_SIZES`]; another size does not compile). The returned metrics are those
/// of `cargo xtask run`, learning checks included; nothing is written.
///
/// # Errors
/// The settings do not fit the plant's size (`(key, message)` in the error text), the
/// linearisation fails, hard errors of the simulation.
pub fn run_plant<P, const N: usize, const M: usize>(
    plant: P,
    model: Option<P>,
    file: &PlantScenarioFile,
    mut observer: impl sim::Observer,
) -> Result<PlantRun>
where
    P: Linearise<N, M> + Send + Sync + 'static,
    DynPlant<N, M>: SupportedSize,
{
    let start = Instant::now();
    let plant = DynPlant::new(plant)?;
    let model = match model {
        Some(m) => DynPlant::new(m)?,
        None => plant.clone(),
    };
    let (run, mut record, identification) =
        visit_run(plant.into_built(), model.into_built(), file, &mut |t| {
            observer.progress(t)
        })?;
    record.suite.clone_from(&file.name);
    record.wall_time_s = start.elapsed().as_secs_f64();
    Ok(PlantRun {
        run,
        record,
        identification,
    })
}

/// [`run_plant`] for plants already built at their size ([`super::fn_plant`],
/// [`PlantSpec::build`](super::PlantSpec::build)), so that a caller that knows the size only at
/// run time (a binding to another language) needs no constants.
///
/// # Errors
/// The plant and model differ in size; otherwise as [`run_plant`].
pub fn run_built(
    plant: BuiltPlant,
    model: Option<BuiltPlant>,
    file: &PlantScenarioFile,
    mut observer: impl sim::Observer,
) -> Result<PlantRun> {
    let start = Instant::now();
    let model = model.unwrap_or_else(|| plant.clone());
    let (run, mut record, identification) =
        visit_run(plant, model, file, &mut |t| observer.progress(t))?;
    record.suite.clone_from(&file.name);
    record.wall_time_s = start.elapsed().as_secs_f64();
    Ok(PlantRun {
        run,
        record,
        identification,
    })
}

/// Runs a plant scenario and writes `DIR/<name>/metrics.json`, `trace.csv` and the figures
/// (`weights`, `states`, `errors`, `buffer`), staged and committed whole.
///
/// # Errors
/// Hard errors of the simulation; I/O errors.
pub fn run_plant_scenario(s: &PlantScenario, out: &Path, pb: &ProgressBar) -> Result<SuiteOutput> {
    let staged = crate::output::Staged::begin(&out.join(s.name()), crate::output::Kind::Run)?;
    let r = simulate(s, |t: f64| {
        pb.set_position((t * 10.0).round() as u64);
        pb.set_message(format!("{t:6.1}"));
    })?;
    pb.finish_with_message(format!(
        "{:6.1} {}",
        r.run.metrics.t_end_s, r.run.metrics.status
    ));
    let dir = staged.path();
    let mut record = r.record;
    if let Some(id) = &r.identification {
        crate::identification::write_outputs(
            dir,
            &id.summary,
            &id.history,
            &mut record,
            s.file.output.figures,
        )?;
    }
    record.write(&dir.join("metrics.json"))?;
    r.run.write_trace_csv(dir.join("trace.csv"))?;
    if s.file.output.figures {
        let alpha: Vec<f64> = match &s.file.controller.cost {
            CostSettings::Prescribed(p) => p.alpha.clone(),
            CostSettings::Quadratic { .. } => Vec::new(),
        };
        crate::figures::renderer().suite_figures(
            dir,
            s.name(),
            &r.run.trace,
            &alpha,
            r.run.metrics.buffer.is_some(),
        )?;
    }
    staged.commit()?;
    Ok(SuiteOutput {
        name: s.name().to_string(),
        record: crate::runs::SuiteRecord::Run(Box::new(record)),
        trace: r.run.trace,
        extra_markdown: None,
    })
}
