//! A learning run with a reference that is not autonomous: a 1-DoF pendulum
//! (`q̈ = −(g/l) sin q − b q̇ + u / (m l²)`) tracks two frequencies with the learned
//! prescribed-performance controller and keeps its funnel.

use control::{
    Controller, ControllerSettings, CostSettings, InitialWeights, Linearise, PrescribedSettings,
    ReferencePpf,
};
use critic::PolynomialBasis;
use dynamics::{ControlAffine, Reference, Sine, SumOfSines};
use nalgebra::{SMatrix, SVector, Vector2};
use ppf::PpfSpec;
use sim::{simulate, Outcome, SimSettings};

type Res = Result<(), Box<dyn std::error::Error>>;

/// `g/l = 9.81 1/s²`, `b = 0.2 1/s`, `m l² = 0.5 kg·m²`; `x = [q, q̇]` (rad, rad/s).
#[derive(Debug, Clone, Copy)]
struct Pendulum;

impl ControlAffine<2, 1> for Pendulum {
    fn f(&self, x: &SVector<f64, 2>) -> SVector<f64, 2> {
        Vector2::new(x[1], -9.81 * x[0].sin() - 0.2 * x[1])
    }
    fn g(&self, _x: &SVector<f64, 2>) -> SMatrix<f64, 2, 1> {
        SMatrix::<f64, 2, 1>::new(0.0, 1.0 / 0.5)
    }
}

impl Linearise<2, 1> for Pendulum {}

#[test]
fn a_pendulum_tracking_two_frequencies_keeps_its_funnel() -> Res {
    let reference = SumOfSines::<2>::new(vec![vec![
        Sine::new(0.5, 1.0, 0.0),
        Sine::new(0.2, 3.0, 0.5),
    ]])?;
    let mut settings = ControllerSettings::pp();
    settings.r = vec![1.0];
    settings.initial_weights = InitialWeights::LqrPp { design_time: 0.0 };
    settings.cost = CostSettings::Prescribed(PrescribedSettings {
        rho: vec![
            PpfSpec::Exponential {
                rho_0: 0.5,
                rho_inf: 0.05,
                l: 0.5,
            },
            PpfSpec::Exponential {
                rho_0: 1.5,
                rho_inf: 0.3,
                l: 0.5,
            },
        ],
        alpha: vec![1.0; 2],
        k: vec![1.0; 2],
        h: vec![0.0; 2],
        beta: vec![1.0; 2],
        reference_ppf: ReferencePpf::None,
    });
    // The quadratic form in e = [eta1, eta2]: e1², e1 e2, e2².
    let basis =
        PolynomialBasis::<4>::new(vec![[2, 0, 0, 0], [1, 1, 0, 0], [0, 2, 0, 0]], vec![1.0; 3])?;
    let mut c = Controller::new(Pendulum, reference.clone(), basis, &settings)?;
    let x0 = reference.x_r(0.0) + Vector2::new(0.2, 0.0);
    let sim = SimSettings {
        horizon: 20.0,
        ..SimSettings::new()
    };
    let run = simulate(&Pendulum, &mut c, &x0, &sim, ())?;
    let m = &run.metrics;
    assert_eq!(run.outcome, Outcome::Completed, "{:?}", m.failure);
    assert_eq!(m.steps, 20_000);
    assert!(
        m.max_funnel_ratio.iter().all(|r| *r < 1.0),
        "{:?}",
        m.max_funnel_ratio
    );
    assert!(m.first_violation_time_s.is_none());
    // The weights learned something and stayed finite.
    assert!(m.weight_change_norm.is_finite() && m.weight_change_norm > 0.0);
    Ok(())
}
