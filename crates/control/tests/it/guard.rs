//! The funnel guard (control::guard): zero inside its threshold (the guarded loop is then the
//! unguarded one, bit for bit), the PPC transformed error beyond it, pointing back into the
//! funnel, finite at the bound; validated settings.

use control::guard::guard_shape;
use control::{
    AdaptiveModel, ControlLaw, ControllerSettings, FunnelGuarded, GuardSettings,
    ManipulatorController,
};
use nalgebra::{DVector, SVector};
use proptest::prelude::*;

fn transformed(z: f64) -> f64 {
    ((1.0 + z) / (1.0 - z)).ln()
}

proptest! {
    #[test]
    fn shape_is_dead_below_the_threshold_and_the_transformed_error_beyond(z in -0.999..0.999_f64, z0 in 0.05..0.95_f64) {
        let s = guard_shape(z, z0);
        if z.abs() < z0 {
            prop_assert!(s.abs() <= 0.0, "{s}");
        } else {
            let expected = z.signum() * (transformed(z.abs()) - transformed(z0));
            prop_assert!((s - expected).abs() <= 1e-12 * (1.0 + expected.abs()));
        }
        prop_assert!(s.is_finite());
        // Odd and non-decreasing.
        prop_assert_eq!(guard_shape(-z, z0).to_bits(), (-s).to_bits());
        prop_assert!(guard_shape(z + 1e-3_f64.copysign(z), z0).abs() >= s.abs());
    }
}

#[test]
fn shape_is_finite_at_and_beyond_the_bound() {
    for z in [1.0, -1.0, 3.0, f64::MAX] {
        assert!(guard_shape(z, 0.6).is_finite());
    }
    assert!(guard_shape(1.0, 0.6) > 25.0);
}

fn loop_with(gain: f64) -> FunnelGuarded<ManipulatorController, dynamics::Manipulator> {
    let c = ManipulatorController::paper(&ControllerSettings::pp()).expect("pp is valid");
    FunnelGuarded::new(
        c,
        &GuardSettings {
            gain,
            ..GuardSettings::default()
        },
    )
    .expect("valid")
}

#[test]
fn inside_the_threshold_the_guarded_loop_is_the_plain_one() {
    let mut plain = ManipulatorController::paper(&ControllerSettings::pp()).expect("valid");
    let mut guarded = loop_with(20.0);
    let w: DVector<f64> = plain.initial_parameters();
    let x = SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0); // ratios 0.48, 0.38, 0, 0 at t = 0
    let (mut a, mut b) = (DVector::zeros(w.len()), DVector::zeros(w.len()));
    let rp = plain.rates(0.0, &x, &w, &mut a).expect("defined");
    let rg = guarded.rates(0.0, &x, &w, &mut b).expect("defined");
    assert_eq!(rp, rg);
    assert_eq!(a, b);
}

#[test]
fn beyond_the_threshold_the_guard_pushes_back_into_the_funnel() {
    let mut plain = ManipulatorController::paper(&ControllerSettings::pp()).expect("valid");
    let mut guarded = loop_with(20.0);
    let w = plain.initial_parameters();
    // e4 at 0.9 of its bound at t = 0 (alpha 0.25, rho 1.047): the guard decelerates joint 2.
    let x = SVector::<f64, 4>::new(0.5, 1.0, 0.0, 0.9 * 0.25 * 1.047_197_551_196_597_6);
    let cp = plain.control(0.0, &x, &w).expect("defined");
    let cg = guarded.control(0.0, &x, &w).expect("defined");
    let du = cg.u - cp.u;
    let model = guarded.model();
    let qdd = model.mass_matrix_inverse(x[1]) * du;
    assert!(qdd[1] < -10.0, "{qdd}");
    assert!(qdd[0].abs() < 1e-9, "{qdd}");
    assert_eq!(cg.u - cg.nu, cg.mu, "the cost sees the guard in mu");
}

#[test]
fn settings_are_validated_with_their_key() {
    for (s, key) in [
        (
            GuardSettings {
                threshold: 1.0,
                ..Default::default()
            },
            "guard.threshold",
        ),
        (
            GuardSettings {
                threshold: 0.0,
                ..Default::default()
            },
            "guard.threshold",
        ),
        (
            GuardSettings {
                gain: -1.0,
                ..Default::default()
            },
            "guard.gain",
        ),
        (
            GuardSettings {
                gain: f64::NAN,
                ..Default::default()
            },
            "guard.gain",
        ),
    ] {
        let e = s.validate().expect_err("invalid");
        assert!(e.to_string().contains(key), "{e}");
    }
}

/// A first-order plant `xdot = -x + u` with three states and three inputs: not `[q; q̇]`.
#[derive(Debug, Clone)]
struct FirstOrder3;

impl dynamics::ControlAffine<3, 3> for FirstOrder3 {
    fn f(&self, x: &SVector<f64, 3>) -> SVector<f64, 3> {
        -x
    }
    fn g(&self, _: &SVector<f64, 3>) -> nalgebra::SMatrix<f64, 3, 3> {
        nalgebra::SMatrix::identity()
    }
}

/// A loop without parameters on [`FirstOrder3`]: zero input, a quadratic cost.
struct Zero3(control::RunningCost<3, 3>);

impl ControlLaw<3, 3> for Zero3 {
    fn reference(&self, _: f64) -> SVector<f64, 3> {
        SVector::zeros()
    }
    fn control(
        &mut self,
        _: f64,
        _: &SVector<f64, 3>,
        _: &DVector<f64>,
    ) -> control::Result<control::Control<3>> {
        Ok(control::Control {
            u: SVector::zeros(),
            mu: SVector::zeros(),
            nu: SVector::zeros(),
        })
    }
    fn cost(&self) -> &control::RunningCost<3, 3> {
        &self.0
    }
}

/// The guard acts through `q̈`: a plant whose state is not `[q; q̇]` (N ≠ 2M) is refused, by
/// the plant's name and its sizes, instead of being guarded by nothing (a guard of gain 0,
/// which never acts, is accepted).
#[test]
fn a_plant_that_is_not_second_order_is_refused_by_name() {
    let cost = control::RunningCost::quadratic(
        nalgebra::SMatrix::identity(),
        nalgebra::SMatrix::identity(),
    )
    .expect("valid");
    let off = GuardSettings {
        gain: 0.0,
        ..GuardSettings::default()
    };
    assert!(
        FunnelGuarded::<_, FirstOrder3>::new(Zero3(cost.clone()), &off).is_ok(),
        "a guard of gain 0 never acts: any plant"
    );
    let e = FunnelGuarded::<_, FirstOrder3>::new(Zero3(cost), &GuardSettings::default())
        .err()
        .expect("N = 3 states, M = 3 inputs: refused");
    let m = e.to_string();
    for word in ["FirstOrder3", "[q; q̇]", "N = 3", "M = 3"] {
        assert!(m.contains(word), "{word} not in: {m}");
    }
    assert!(matches!(
        e,
        control::Error::DimensionMismatch {
            expected: 6,
            got: 3,
            ..
        }
    ));
}
