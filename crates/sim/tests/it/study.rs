//! `sim::learning_study`: the learning run and its two checks are exactly the runs a user
//! would build by hand (the same controller frozen at `W0`, and rebuilt with the final
//! weights as its given start), judged by the controller's own PP cost; a run that left the
//! funnel has no comparable cost.

use control::{
    Controller, ControllerSettings, Fixed, InitialWeights, Linearise, PrescribedSettings,
};
use dynamics::{ControlAffine, LinearReference};
use nalgebra::{matrix, vector, DVector, SMatrix, SVector};
use ppf::PpfSpec;
use sim::{learning_study, CostSource, SimSettings, Status};

/// The tutorial's damped pendulum (docs/TUTORIAL.md).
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

type Pc = Controller<Pendulum, LinearReference<2>, critic::PolynomialBasis<4>, 2, 1, 4>;

fn reference() -> LinearReference<2> {
    LinearReference::new(matrix![0.0, 1.0; -2.25, 0.0], vector![0.0, 0.75])
        .unwrap_or_else(|e| panic!("{e}"))
}

fn settings() -> ControllerSettings {
    let rho = PpfSpec::Exponential {
        rho_0: 1.0,
        rho_inf: 0.05,
        l: 0.5,
    };
    let funnel = PrescribedSettings::funnel(vec![rho; 2], vec![0.6, 2.0], vec![1.0, 0.1]);
    ControllerSettings::prescribed(funnel, vec![1.0])
}

fn build(s: &ControllerSettings) -> control::Result<Pc> {
    let basis = critic::PolynomialBasis::<4>::quadratic_in(&[0, 1])?;
    Controller::new(Pendulum, reference(), basis, s)
}

fn sim_settings() -> SimSettings<2> {
    SimSettings::new().with_horizon(8.0)
}

const X0: SVector<f64, 2> = SVector::<f64, 2>::new(0.3, 0.0);

#[test]
fn the_checks_are_the_runs_a_user_would_build_by_hand() -> Result<(), Box<dyn std::error::Error>> {
    let s = settings();
    let study = learning_study(&Pendulum, || build(&s), &X0, &sim_settings())?;
    assert_eq!(study.cost_source, CostSource::Controller);

    // By hand: the controller's own PP cost as the comparison cost.
    let mut by_hand = sim_settings();
    let controller = build(&s)?;
    by_hand.comparison_cost = Some(sim::study::comparison_cost_of(control::ControlLaw::cost(
        &controller,
    ))?);
    let mut learner = controller;
    let run = sim::simulate(&Pendulum, &mut learner, &X0, &by_hand, ())?;
    assert_eq!(run.metrics.final_weights, study.run.metrics.final_weights);
    assert_eq!(
        run.metrics.comparison_cost_integral,
        study.run.metrics.comparison_cost_integral
    );

    // The start frozen: control::Fixed of the same controller.
    let mut quiet = by_hand.clone();
    quiet.record_trace = false;
    let start = sim::simulate(&Pendulum, &mut Fixed(build(&s)?), &X0, &quiet, ())?;
    assert_eq!(
        sim::FinalPolicyCheck::of(&start.metrics),
        study.initial_policy_check
    );

    // The end: a controller rebuilt with the final weights as its given start, fixed.
    let mut given = s.clone();
    given.initial_weights = InitialWeights::Given(study.run.metrics.final_weights.clone());
    let end = sim::simulate(&Pendulum, &mut Fixed(build(&given)?), &X0, &quiet, ())?;
    assert_eq!(
        sim::FinalPolicyCheck::of(&end.metrics),
        study.final_policy_check
    );

    // The learned weights moved, so the two checks are different runs.
    assert_ne!(
        DVector::from_column_slice(&study.run.metrics.final_weights),
        control::ControlLaw::initial_parameters(&build(&s)?)
    );
    assert!(study.initial_policy_check.keeps_funnel());
    let (j0, jl) = (study.start_cost(), study.learned_cost());
    assert!(j0.is_some() && jl.is_some(), "{j0:?} {jl:?}");
    let (j0, jl) = (j0.unwrap_or(f64::NAN), jl.unwrap_or(f64::NAN));
    let improvement = study.improvement().unwrap_or(f64::NAN);
    assert!((improvement - (j0 - jl) / j0).abs() <= 1e-15);
    // J* below both: the gain is the share of the possible improvement.
    let j_star = 0.5 * j0.min(jl);
    let gain = study.learning_gain(j_star).unwrap_or(f64::NAN);
    assert!((gain - (j0 - jl) / (j0 - j_star)).abs() <= 1e-15);
    assert_eq!(
        study.learning_gain(j0),
        None,
        "nothing to gain when J0 <= J*"
    );
    Ok(())
}

#[test]
fn a_stopped_run_or_a_lost_funnel_is_not_compared() -> Result<(), Box<dyn std::error::Error>> {
    let s = settings();
    let study = learning_study(&Pendulum, || build(&s), &X0, &sim_settings())?;
    assert!(study.learned_cost().is_some());

    // The learning run's cost up to a stop is a number, but not a comparable one.
    let mut stopped = study.clone();
    stopped.run.metrics.status = Status::BarrierCrossed;
    stopped.run.metrics.first_violation_time_s = Some(3.0);
    assert_eq!(stopped.learned_cost(), None);
    assert_eq!(stopped.improvement(), None);
    assert_eq!(stopped.learning_gain(0.0), None);

    // A final policy that loses the funnel the start kept is a regression whatever it costs.
    let mut lost = study.clone();
    lost.final_policy_check.first_violation_time_s = Some(1.0);
    lost.final_policy_check.max_funnel_ratio[0] = 1.2;
    assert_eq!(lost.final_policy_cost(), None);
    assert_eq!(lost.regression(), Some(true));

    // Both kept: a regression exactly when the final policy costs more.
    let mut dearer = study.clone();
    let j0 = dearer.start_cost().unwrap_or(f64::NAN);
    dearer.final_policy_check.comparison_cost_integral = Some(j0 * 1.01);
    assert_eq!(dearer.regression(), Some(true));
    dearer.final_policy_check.comparison_cost_integral = Some(j0 * 0.99);
    assert_eq!(dearer.regression(), Some(false));
    Ok(())
}

#[test]
fn a_quadratic_cost_has_no_comparison_cost_unless_given() -> Result<(), Box<dyn std::error::Error>>
{
    let mut s = settings();
    s.cost = control::CostSettings::Quadratic { q: vec![10.0, 1.0] };
    // A quadratic cost has no funnel of its own: the run is measured by the PP one.
    let pp = build(&settings())?;
    let mut measured = sim_settings();
    measured.metrics_funnel = control::ControlLaw::cost(&pp).error_funnel().cloned();
    let study = learning_study(&Pendulum, || build(&s), &X0, &measured)?;
    assert!(
        matches!(&study.cost_source, CostSource::Unavailable(why) if why.contains("quadratic")),
        "{:?}",
        study.cost_source
    );
    assert_eq!(study.run.metrics.comparison_cost_integral, None);
    assert_eq!(study.learned_cost(), None);
    assert_eq!(study.regression(), None, "no cost to compare by");

    // Given in the settings, it is used as it is.
    let mut given = measured;
    given.comparison_cost = Some(sim::study::comparison_cost_of(control::ControlLaw::cost(
        &pp,
    ))?);
    let study = learning_study(&Pendulum, || build(&s), &X0, &given)?;
    assert_eq!(study.cost_source, CostSource::Settings);
    assert!(study.run.metrics.comparison_cost_integral.is_some());
    Ok(())
}
