use control::Linearise;
use dynamics::ControlAffine;
use experiment::plant::callbacks::*;
use experiment::plant::spec::BuiltPlant;
use nalgebra::{SMatrix, SVector};
use std::sync::Arc;

use dynamics::LinearInParameters;

/// The pendulum `J θ̈ = u − b θ̇ − τ_g sin θ` in its regression parameters
/// `θ = (J, b, τ_g)`, with its regressor `Y_a = [θ̇, 0, 0]`, `Y_b = [0, θ̇, sin θ]`.
struct Pendulum;

impl SliceDynamics for Pendulum {
    fn f(&self, x: &[f64], t: &[f64]) -> Option<Vec<f64>> {
        Some(vec![x[1], (-t[1] * x[1] - t[2] * x[0].sin()) / t[0]])
    }
    fn g(&self, _x: &[f64], t: &[f64]) -> Option<Vec<f64>> {
        Some(vec![0.0, 1.0 / t[0]])
    }
    fn regressor(&self, x: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        Some((vec![x[1], 0.0, 0.0], vec![0.0, x[1], x[0].sin()]))
    }
    fn linearisation(&self, t: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        Some((
            vec![0.0, 1.0, -t[2] / t[0], -t[1] / t[0]],
            vec![0.0, 1.0 / t[0]],
        ))
    }
}

fn spec(linearisation: FnLinearisation) -> FnPlantSpec {
    FnPlantSpec {
        n: 2,
        m: 1,
        dynamics: Arc::new(Pendulum),
        theta: vec![0.8 * 0.36, 0.2, 0.8 * 9.81 * 0.6],
        linearisation,
        identification: Some(FnIdentification {
            names: vec!["inertia".into(), "damping".into(), "gravity_torque".into()],
            lower: vec![1e-3, 0.0, 0.0],
            upper: vec![f64::INFINITY; 3],
        }),
    }
}

/// Behind the pointer, the regressor of the callbacks is the library's pendulum's (the
/// same parameters), a replacement by `θ` is the pendulum of `θ`, the given
/// linearisation is the pendulum's analytic one and the central difference agrees with it
/// to the difference's error, and the box projects.
#[test]
fn a_plant_of_callbacks_is_the_pendulum_it_describes() {
    let truth = dynamics::PendulumParams {
        mass: 0.8,
        length: 0.6,
        damping: 0.2,
        g: 9.81,
    }
    .validate()
    .expect("valid");
    let BuiltPlant::S2x1(p) = fn_plant_with(spec(FnLinearisation::Given)).expect("builds") else {
        panic!("size");
    };
    assert_eq!(p.regressor_len(), Some(3));
    let x = SVector::<f64, 2>::new(0.4, -0.3);
    let u = SVector::<f64, 1>::new(0.7);
    let ya: SMatrix<f64, 1, 3> = p.regressor_a(&x);
    let yb: SMatrix<f64, 1, 3> = p.regressor_b(&x);
    assert_eq!((ya, yb), (truth.regressor_a(&x), truth.regressor_b(&x)));
    let theta: SVector<f64, 3> = p.parameters();
    assert!((theta - truth.parameters()).amax() < 1e-15);
    assert!((p.xdot(&x, &u) - truth.xdot(&x, &u)).amax() < 1e-14);
    let heavier =
        LinearInParameters::<2, 1, 3>::with_parameters(&p, &(theta * 1.5)).expect("inside the box");
    let want = truth
        .with_parameters(&(truth.parameters() * 1.5))
        .expect("valid");
    assert!((heavier.xdot(&x, &u) - want.xdot(&x, &u)).amax() < 1e-14);
    let (a, b) = p.linearisation_at_origin().expect("given");
    let (a0, b0) = truth.linearisation_at_rest();
    assert!((a - a0).amax() < 1e-14 && (b - b0).amax() < 1e-14);
    let BuiltPlant::S2x1(fd) =
        fn_plant_with(spec(FnLinearisation::CentralDifference { step: 1e-5 })).expect("builds")
    else {
        panic!("size");
    };
    let (a, _) = fd.linearisation_at_origin().expect("difference");
    assert!(
        (a - a0).amax() < 1e-8 && (a - a0).amax() > 0.0,
        "{a} vs {a0}"
    );
    let mut out = SVector::<f64, 3>::new(-1.0, f64::NAN, 0.5);
    assert!(LinearInParameters::<2, 1, 3>::project_physical(
        &p, &mut out, 1e-2
    ));
    assert_eq!(out, SVector::<f64, 3>::new(1e-3, 0.2, 0.5));
    assert!(LinearInParameters::<2, 1, 3>::with_parameters(
        &p,
        &SVector::<f64, 3>::new(-1.0, 0.2, 0.5)
    )
    .is_err());
}

/// Bounds that exclude the parameters, a count that does not match, a size the build
/// does not run and a given linearisation of the wrong size are refused by name.
#[test]
fn bad_specs_are_refused_by_name() {
    let mut s = spec(FnLinearisation::Given);
    s.identification.as_mut().expect("some").lower[2] = 100.0;
    let e = fn_plant_with(s).expect_err("bound");
    assert!(e.contains("bounds of `gravity_torque`"), "{e}");
    let mut s = spec(FnLinearisation::Given);
    s.identification.as_mut().expect("some").names.pop();
    assert!(fn_plant_with(s).expect_err("names").contains("2 names"));
    let mut s = spec(FnLinearisation::Given);
    s.n = 5;
    assert!(fn_plant_with(s).expect_err("size").contains("5 states"));
    let e =
        fn_plant_with(spec(FnLinearisation::CentralDifference { step: 0.0 })).expect_err("step");
    assert!(e.contains("step"), "{e}");
    struct Short;
    impl SliceDynamics for Short {
        fn f(&self, x: &[f64], _: &[f64]) -> Option<Vec<f64>> {
            Some(x.to_vec())
        }
        fn g(&self, _: &[f64], _: &[f64]) -> Option<Vec<f64>> {
            Some(vec![0.0, 1.0])
        }
        fn linearisation(&self, _: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
            Some((vec![1.0; 3], vec![0.0, 1.0]))
        }
    }
    let e = fn_plant_with(FnPlantSpec {
        n: 2,
        m: 1,
        dynamics: Arc::new(Short),
        theta: Vec::new(),
        linearisation: FnLinearisation::Given,
        identification: None,
    })
    .expect_err("3 entries");
    assert!(e.contains("3 and 2 entries"), "{e}");
}

/// The sizes listed here are the build's.
#[test]
fn every_supported_size_builds() {
    for (n, m) in experiment::plant::SUPPORTED_SIZES {
        struct Zero(usize, usize);
        impl SliceDynamics for Zero {
            fn f(&self, _: &[f64], _: &[f64]) -> Option<Vec<f64>> {
                Some(vec![0.0; self.0])
            }
            fn g(&self, _: &[f64], _: &[f64]) -> Option<Vec<f64>> {
                Some(vec![1.0; self.0 * self.1])
            }
        }
        let built = fn_plant_with(FnPlantSpec {
            n,
            m,
            dynamics: Arc::new(Zero(n, m)),
            theta: Vec::new(),
            linearisation: FnLinearisation::default(),
            identification: None,
        })
        .expect("supported");
        assert_eq!(built.size(), (n, m));
    }
}
