use dynamics::{ControlAffine, LinearInParameters, LinearSystem};
use experiment::plant::identify::*;
use experiment::plant::spec::BuiltPlant;
use nalgebra::{SMatrix, SVector};

use experiment::plant::PlantSpec;

/// `u = d/dt[Y_a θ] + Y_b θ` for the linear form: with `v̇` from the plant's own `xdot`,
/// `Y_a(v̇) θ + Y_b θ` (`Y_a` linear in `v`, so `d/dt [Y_a(x) θ] = Y_a(ẋ) θ`) is the input
/// back, for a 4×2 system with coupled rows; and `with_parameters(parameters())` is the
/// same system.
#[test]
fn the_linear_regressor_gives_the_input_back() {
    let a = SMatrix::<f64, 4, 4>::from_row_slice(&[
        0.0, 0.0, 1.0, 0.0, //
        0.0, 0.0, 0.0, 1.0, //
        -2.0, 0.5, -0.3, 0.1, //
        0.7, -3.0, 0.2, -0.4,
    ]);
    let b = SMatrix::<f64, 4, 2>::from_row_slice(&[0.0, 0.0, 0.0, 0.0, 1.5, 0.3, -0.2, 0.8]);
    let sys = LinearSystem::new(a, b).expect("finite");
    let lip = LinearActuated::of(&sys).expect("actuated rows");
    let x = SVector::<f64, 4>::new(0.3, -0.2, 0.5, 0.1);
    let u = SVector::<f64, 2>::new(0.7, -1.1);
    let xdot = sys.xdot(&x, &u);
    let theta = LinearInParameters::<4, 2, 12>::parameters(&lip);
    let back = lip.regressor_a(&xdot) * theta + lip.regressor_b(&x) * theta;
    assert!((back - u).amax() < 1e-12, "{back} vs {u}");
    let again = LinearInParameters::<4, 2, 12>::with_parameters(&lip, &theta).expect("valid");
    assert!((again.system().a() - a).amax() < 1e-12);
    assert!((again.system().b() - b).amax() < 1e-12);
    assert_eq!(lip.names()[0], "mass.1.1");
    assert_eq!(lip.names()[4], "force.1.1");
}

/// The mass-spring-damper `m q̈ + c q̇ + k q = u` has `θ = (m, k, c)`; an input on `q` is
/// not of the form, nor is a singular `B₂`.
#[test]
fn the_mass_spring_damper_parameters_are_m_k_c() {
    let (m, k, c) = (2.0, 3.0, 0.5);
    let sys = LinearSystem::new(
        SMatrix::<f64, 2, 2>::new(0.0, 1.0, -k / m, -c / m),
        SMatrix::<f64, 2, 1>::new(0.0, 1.0 / m),
    )
    .expect("finite");
    let lip = LinearActuated::of(&sys).expect("form");
    let t = LinearInParameters::<2, 1, 3>::parameters(&lip);
    assert!((t - SVector::<f64, 3>::new(m, k, c)).amax() < 1e-12, "{t}");
    let on_q = LinearSystem::new(
        SMatrix::<f64, 2, 2>::zeros(),
        SMatrix::<f64, 2, 1>::new(1.0, 1.0),
    )
    .expect("finite");
    assert!(LinearActuated::of(&on_q).is_none());
    let singular = LinearSystem::new(
        SMatrix::<f64, 4, 4>::zeros(),
        SMatrix::<f64, 4, 2>::from_row_slice(&[0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 2.0, 4.0]),
    )
    .expect("finite");
    assert!(LinearActuated::of(&singular).is_none());
    let mut bad = SVector::<f64, 3>::new(-1.0, f64::NAN, 0.5);
    assert!(LinearInParameters::<2, 1, 3>::project_physical(
        &lip, &mut bad, 1e-2
    ));
    assert_eq!(bad, SVector::<f64, 3>::new(m, k, 0.5));
}

/// Behind the pointer, the regressor of a kind is the kind's own (the pendulum's, at its
/// size), and a replacement by `θ` is the plant of `θ`.
#[test]
fn the_erased_regressor_is_the_kinds() {
    let params = dynamics::PendulumParams {
        mass: 0.8,
        length: 0.6,
        damping: 0.2,
        g: 9.81,
    };
    let truth = params.validate().expect("valid");
    let BuiltPlant::S2x1(p) = experiment::plant::PendulumKind(params)
        .build()
        .expect("builds")
    else {
        panic!("size");
    };
    assert_eq!(p.regressor_len(), Some(3));
    let x = SVector::<f64, 2>::new(0.4, -0.3);
    let ya: SMatrix<f64, 1, 3> = p.regressor_a(&x);
    let yb: SMatrix<f64, 1, 3> = p.regressor_b(&x);
    assert_eq!(ya, truth.regressor_a(&x));
    assert_eq!(yb, truth.regressor_b(&x));
    let theta: SVector<f64, 3> = p.parameters();
    assert_eq!(theta, truth.parameters());
    let heavier =
        LinearInParameters::<2, 1, 3>::with_parameters(&p, &(theta * 1.5)).expect("valid");
    let u = SVector::<f64, 1>::new(0.3);
    let want = truth
        .with_parameters(&(theta * 1.5))
        .expect("valid")
        .xdot(&x, &u);
    assert!((heavier.xdot(&x, &u) - want).amax() < 1e-15);
    // At another size the regressor is absent, never garbage.
    let y4: SMatrix<f64, 1, 4> = p.regressor_a(&x);
    assert_eq!(y4, SMatrix::<f64, 1, 4>::zeros());
}
