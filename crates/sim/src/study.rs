//! A learning run with the checks that judge it, for the plain route (SPEC §15).
//!
//! A learning run alone does not say whether learning paid: its cost has to be compared with
//! the cost of the policy it started from, and its final weights have to stand as a fixed
//! policy. [`learning_study`] does what the scenario runner does for every learning suite:
//!
//! 1. the learning run itself;
//! 2. `initial_policy_check`: the same controller with its parameters frozen at `w(0)`, from the
//!    same `x0` over the same horizon on the same plant;
//! 3. `final_policy_check`: the learning run's final parameters as a fixed policy, the same way;
//!
//! all three judged by one comparison cost (`comparison_cost_integral`): the settings' own
//! [`ComparisonCost`] when given, else the controller's prescribed-performance cost (its
//! barrier penalty and the diagonal of `R`). A run that left the funnel has no comparable cost
//! (`None`), so a stopped run is never compared with a completed one.
//!
//! ```text
//! gain = (J0 − J_learned) / (J0 − J*)            regression: J_final > J0, or the final
//!                                                policy loses the funnel the start kept
//! ```

use control::{Control, ControlLaw, RunningCost, StateCost};
use dynamics::ControlAffine;
use nalgebra::{DVector, SVector};

use crate::error::{Error, Result};
use crate::metrics::FinalPolicyCheck;
use crate::run::{simulate, Run};
use crate::settings::{ComparisonCost, SimSettings};

/// Where the comparison cost of a [`LearningStudy`] came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CostSource {
    /// The settings' own [`SimSettings::comparison_cost`].
    Settings,
    /// The controller's prescribed-performance cost (barrier penalty and `diag R`).
    Controller,
    /// None could be built: the reason (a quadratic cost has no barrier to compare by, or `R`
    /// is not diagonal). The costs of the study are then `None`.
    Unavailable(String),
}

/// A learning run and the two fixed-policy runs that judge it ([`learning_study`]).
#[derive(Debug, Clone)]
pub struct LearningStudy {
    /// The learning run (with its trace when the settings record one).
    pub run: Run,
    /// The controller at `w(0)` as a fixed policy (`J0`).
    pub initial_policy_check: FinalPolicyCheck,
    /// The learning run's final parameters as a fixed policy.
    pub final_policy_check: FinalPolicyCheck,
    /// Where the comparison cost came from.
    pub cost_source: CostSource,
}

impl LearningStudy {
    /// `J_learned`: the learning run's `comparison_cost_integral` when it completed inside the
    /// funnel; `None` for a run that stopped (its cost up to the stop is not comparable).
    #[must_use]
    pub fn learned_cost(&self) -> Option<f64> {
        let m = &self.run.metrics;
        if m.status.is_completed() && m.first_violation_time_s.is_none() {
            m.comparison_cost_integral
        } else {
            None
        }
    }

    /// `J0`: the start's cost as a fixed policy, when it kept the funnel.
    #[must_use]
    pub fn start_cost(&self) -> Option<f64> {
        comparable(&self.initial_policy_check)
    }

    /// The final policy's cost as a fixed policy, when it kept the funnel.
    #[must_use]
    pub fn final_policy_cost(&self) -> Option<f64> {
        comparable(&self.final_policy_check)
    }

    /// Whether the final policy is worse than the start: it loses the funnel the start kept,
    /// or costs more. `None` when neither kept the funnel or no cost could be built.
    #[must_use]
    pub fn regression(&self) -> Option<bool> {
        let start = self.initial_policy_check.keeps_funnel();
        let end = self.final_policy_check.keeps_funnel();
        match (start, end) {
            (true, false) => Some(true),
            (false, true) => Some(false),
            (false, false) => None,
            (true, true) => Some(self.final_policy_cost()? > self.start_cost()?),
        }
    }

    /// `(J0 − J_learned) / J0`: the share of the start's cost learning removed.
    #[must_use]
    pub fn improvement(&self) -> Option<f64> {
        let (j0, jl) = (self.start_cost()?, self.learned_cost()?);
        (j0 > 0.0).then(|| (j0 - jl) / j0)
    }

    /// `(J0 − J_learned) / (J0 − J*)` for the optimum `j_star` of the same cost from the same
    /// start (SPEC §15); `None` without both costs or when `J0 <= J*` (nothing to gain).
    #[must_use]
    pub fn learning_gain(&self, j_star: f64) -> Option<f64> {
        let (j0, jl) = (self.start_cost()?, self.learned_cost()?);
        (j_star.is_finite() && j0 > j_star).then(|| (j0 - jl) / (j0 - j_star))
    }
}

fn comparable(c: &FinalPolicyCheck) -> Option<f64> {
    if c.keeps_funnel() {
        c.comparison_cost_integral
    } else {
        None
    }
}

/// The comparison cost of a controller's running cost: its barrier penalty and `diag R`.
///
/// # Errors
/// The reason when there is none (a quadratic cost; an `R` with off-diagonal entries).
pub fn comparison_cost_of<const N: usize, const M: usize>(
    cost: &RunningCost<N, M>,
) -> std::result::Result<ComparisonCost<N>, String> {
    let StateCost::Prescribed(penalty) = cost.state() else {
        return Err(
            "the controller's cost is quadratic: it has no funnel to compare runs by; give \
             SimSettings::comparison_cost"
                .into(),
        );
    };
    let r = cost.r();
    for i in 0..M {
        for j in 0..M {
            if i != j && r[(i, j)] != 0.0 {
                return Err(format!(
                    "R[{},{}] = {:e}: the comparison cost takes a diagonal R; give \
                     SimSettings::comparison_cost",
                    i + 1,
                    j + 1,
                    r[(i, j)]
                ));
            }
        }
    }
    Ok(ComparisonCost {
        penalty: penalty.clone(),
        r: (0..M).map(|i| r[(i, i)]).collect(),
    })
}

/// `law` with its parameters frozen at `w` (no rate, no recording, no step check): the
/// policy of a learning run's start or end as a fixed policy. A crossing does not end its run.
struct FrozenAt<C> {
    law: C,
    w: DVector<f64>,
}

impl<C: ControlLaw<N, M>, const N: usize, const M: usize> ControlLaw<N, M> for FrozenAt<C> {
    fn parameter_count(&self) -> usize {
        self.w.len()
    }
    fn initial_parameters(&self) -> DVector<f64> {
        self.w.clone()
    }
    fn reference(&self, t: f64) -> SVector<f64, N> {
        self.law.reference(t)
    }
    fn control(
        &mut self,
        t: f64,
        x: &SVector<f64, N>,
        w: &DVector<f64>,
    ) -> control::Result<Control<M>> {
        self.law.control(t, x, w)
    }
    fn cost(&self) -> &RunningCost<N, M> {
        self.law.cost()
    }
    fn evaluation_epoch(&self) -> Option<u64> {
        Some(0)
    }
}

/// Runs the learning controller `build()` makes on `plant` from `x0`, then its start and its
/// final parameters as fixed policies, all under `settings` with one comparison cost (module
/// docs). `build` is called once per run, so that every run starts from a fresh controller
/// (an empty buffer, `w(0)`): give a closure that constructs it,
/// `|| Controller::new(model.clone(), reference.clone(), basis.clone(), &settings)`.
///
/// The two checks record no trace (their metrics are what is compared).
///
/// # Errors
/// The first error of `build` ([`Error::Control`]); hard errors of [`simulate`] (numerical
/// events are outcomes, in the runs' metrics); [`Error::DimensionMismatch`] when the run's
/// final weights do not fit the controller.
pub fn learning_study<P, C, F, const N: usize, const M: usize>(
    plant: &P,
    build: F,
    x0: &SVector<f64, N>,
    settings: &SimSettings<N>,
) -> Result<LearningStudy>
where
    P: ControlAffine<N, M>,
    C: ControlLaw<N, M>,
    F: Fn() -> control::Result<C>,
{
    let make = || build().map_err(Error::from);
    let law = make()?;
    let mut settings = settings.clone();
    let cost_source = if settings.comparison_cost.is_some() {
        CostSource::Settings
    } else {
        match comparison_cost_of(law.cost()) {
            Ok(c) => {
                settings.comparison_cost = Some(c);
                CostSource::Controller
            }
            Err(why) => CostSource::Unavailable(why),
        }
    };
    let (w0, count) = (law.initial_parameters(), law.parameter_count());
    let mut learner = law;
    let run = simulate(plant, &mut learner, x0, &settings, ())?;
    let mut quiet = settings.clone();
    quiet.record_trace = false;
    let fixed_at = |w: DVector<f64>| -> Result<FinalPolicyCheck> {
        let mut frozen = FrozenAt { law: make()?, w };
        let checked = simulate(plant, &mut frozen, x0, &quiet, ())?;
        Ok(FinalPolicyCheck::of(&checked.metrics))
    };
    let initial_policy_check = fixed_at(w0)?;
    let w_final = DVector::from_column_slice(&run.metrics.final_weights);
    if w_final.len() != count {
        return Err(Error::DimensionMismatch {
            what: "final weights of the learning run".into(),
            expected: count,
            got: w_final.len(),
        });
    }
    let final_policy_check = fixed_at(w_final)?;
    Ok(LearningStudy {
        run,
        initial_policy_check,
        final_policy_check,
        cost_source,
    })
}
