//! A reference of two frequencies: a pendulum tracking `q_r(t) = 0.5 sin t + 0.2 sin(3t + 0.5)`
//! with the learned prescribed-performance controller. No `y(x_r)` on `[q_r, q̇_r]` generates
//! it, so it is a `SumOfSines`, whose rate uses the time (`Reference::rate`).
//! `cargo run --release --example sum_of_sines`.

use control::{Controller, ControllerSettings, Linearise, PrescribedSettings};
use dynamics::{ControlAffine, Reference, Sine, SumOfSines};
use nalgebra::{matrix, vector, SMatrix, SVector};
use ppf::PpfSpec;

/// `q̈ = −(g/l) sin q − b q̇ + u / (m l²)`: g/l = 9.81 1/s², b = 0.2 1/s, m l² = 0.5 kg·m².
#[derive(Clone)]
struct Pendulum;

impl ControlAffine<2, 1> for Pendulum {
    fn f(&self, x: &SVector<f64, 2>) -> SVector<f64, 2> {
        vector![x[1], -9.81 * x[0].sin() - 0.2 * x[1]]
    }
    fn g(&self, _x: &SVector<f64, 2>) -> SMatrix<f64, 2, 1> {
        matrix![0.0; 2.0]
    }
}

impl Linearise<2, 1> for Pendulum {}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // One joint, two terms (amplitude, angular frequency in rad/s, phase in rad).
    let two_tones = vec![Sine::new(0.5, 1.0, 0.0), Sine::new(0.2, 3.0, 0.5)];
    let reference = SumOfSines::<2>::new(vec![two_tones])?;
    let rho = [
        PpfSpec::Exponential { rho_0: 0.5, rho_inf: 0.05, l: 0.5 }, // rad
        PpfSpec::Exponential { rho_0: 1.5, rho_inf: 0.3, l: 0.5 },  // rad/s
    ];
    let funnel = PrescribedSettings::funnel(rho.to_vec(), vec![1.0; 2], vec![1.0; 2]);
    let settings = ControllerSettings::prescribed(funnel, vec![1.0]);
    let basis = critic::PolynomialBasis::<4>::quadratic_in(&[0, 1])?; // e1², e1e2, e2²
    let mut controller = Controller::new(Pendulum, reference.clone(), basis, &settings)?;
    let x0 = reference.x_r(0.0) + vector![0.2, 0.0];
    let horizon = sim::SimSettings::new().with_horizon(20.0);
    let run = sim::simulate(&Pendulum, &mut controller, &x0, &horizon, ())?;
    prescribed_examples::finish("sum_of_sines", &run)
}
