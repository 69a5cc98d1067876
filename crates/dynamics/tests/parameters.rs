//! The manipulator as a linear-in-parameters plant (SPEC §11): the split regressor against
//! `M`, `C` and friction to round-off, and the integral identity `∫ tau = ΔY_a θ + ∫ Y_b θ`
//! along simulated trajectories (what integral concurrent learning relies on).

use std::f64::consts::PI;

use dynamics::{
    ControlAffine, LinearInParameters, Manipulator, ManipulatorParams, MANIPULATOR_PARAMETER_NAMES,
};
use nalgebra::{SVector, Vector2};
use proptest::prelude::*;

type X = SVector<f64, 4>;

fn params() -> impl Strategy<Value = Manipulator> {
    // Each parameter within ±50 % of the paper's; redrawn (filtered) when M is not SPD.
    proptest::collection::vec(0.5..1.5_f64, 7).prop_filter_map("M must be SPD", |s| {
        let nominal = Manipulator::paper().parameters();
        let theta = SVector::<f64, 7>::from_iterator(nominal.iter().zip(&s).map(|(a, b)| a * b));
        ManipulatorParams::from_vector(&theta).validate().ok()
    })
}

fn x_in(range_q: f64, range_qd: f64) -> impl Strategy<Value = X> {
    (
        -range_q..range_q,
        -range_q..range_q,
        -range_qd..range_qd,
        -range_qd..range_qd,
    )
        .prop_map(|(a, b, c, d)| X::new(a, b, c, d))
}

#[test]
fn names_and_vector_round_trip() {
    let arm = Manipulator::paper();
    assert_eq!(arm.parameter_names(), MANIPULATOR_PARAMETER_NAMES);
    let th = arm.parameters();
    assert_eq!(
        th,
        SVector::<f64, 7>::from([3.4743, 0.196, 0.242, 5.3, 1.1, 8.45, 2.35])
    );
    assert_eq!(arm.with_parameters(&th).expect("valid"), arm);
    // A non-physical vector is refused by the plant's own validation.
    let mut bad = th;
    bad[2] = 2.0; // p1 p2 − p2² − p3² < 0
    assert!(arm.with_parameters(&bad).is_err());
}

/// `Ṁ(q, q̇)` in closed form: only `cos q2` varies, `d/dt cos q2 = −sin q2 q̇2`.
fn mass_matrix_rate(arm: &Manipulator, x: &X) -> nalgebra::Matrix2<f64> {
    let p3 = arm.params().p3;
    let d = -x[1].sin() * x[3] * p3;
    nalgebra::Matrix2::new(2.0 * d, d, d, 0.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// `Y_a θ = M q̇` and `Y_b θ = C q̇ − Ṁ q̇ + F_d q̇ + F_s(q̇)`, to round-off.
    #[test]
    fn regressors_reproduce_the_model(arm in params(), x in x_in(2.0 * PI, 5.0)) {
        let th = arm.parameters();
        let q = Vector2::new(x[0], x[1]);
        let qd = Vector2::new(x[2], x[3]);
        let momentum = arm.mass_matrix(q[1]) * qd;
        let ya = arm.regressor_a(&x) * th;
        prop_assert!((ya - momentum).amax() <= 1e-13 * (1.0 + momentum.amax()));
        let rest = arm.coriolis(&q, &qd) * qd - mass_matrix_rate(&arm, &x) * qd
            + arm.viscous_friction() * qd
            + arm.static_friction(&qd);
        let yb = arm.regressor_b(&x) * th;
        prop_assert!((yb - rest).amax() <= 1e-13 * (1.0 + rest.amax()));
    }

    /// Along an RK4 trajectory under a smooth torque, `∫ tau dt = Y_a(T) θ − Y_a(0) θ +
    /// ∫ Y_b θ dt` (Simpson on a fine grid), i.e. `d/dt (Y_a θ) + Y_b θ = tau`.
    #[test]
    fn integral_identity_holds_along_trajectories(arm in params(), x0 in x_in(PI, 2.0),
                                                 a in -5.0..5.0_f64, b in -5.0..5.0_f64) {
        let tau = |t: f64| Vector2::new(a * (3.0 * t).sin() + 1.0, b * (2.0 * t).cos());
        let h = 1e-3;
        let steps = 1000; // 1 s
        let mut x = x0;
        let th = arm.parameters();
        let mut int_tau = Vector2::zeros();
        let mut int_yb = Vector2::zeros();
        let ya0 = arm.regressor_a(&x0) * th;
        for k in 0..steps {
            let t = f64::from(k) * h;
            let f = |t: f64, x: &X| arm.xdot(x, &tau(t));
            let k1 = f(t, &x);
            let k2 = f(t + 0.5 * h, &(x + k1 * (0.5 * h)));
            let k3 = f(t + 0.5 * h, &(x + k2 * (0.5 * h)));
            let k4 = f(t + h, &(x + k3 * h));
            let x1 = x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
            // Simpson on [t, t + h]; the midpoint state x + (k1 + k2) h/4 is second order, so
            // the rule's error is O(h^3) per step, about 1e-9 over the run.
            let xm = x + (k1 + k2) * (0.25 * h);
            int_tau += (tau(t) + tau(t + 0.5 * h) * 4.0 + tau(t + h)) * (h / 6.0);
            int_yb += (arm.regressor_b(&x) * th + arm.regressor_b(&xm) * th * 4.0
                + arm.regressor_b(&x1) * th) * (h / 6.0);
            x = x1;
        }
        let lhs = int_tau;
        let rhs = arm.regressor_a(&x) * th - ya0 + int_yb;
        prop_assert!((lhs - rhs).amax() <= 1e-6 * (1.0 + lhs.amax()), "{lhs} vs {rhs}");
    }

    /// Whatever the input, the projected vector is a valid plant, and a physical vector with
    /// margin to spare is left alone.
    #[test]
    fn projection_lands_in_the_physical_set(th in proptest::collection::vec(-10.0..10.0_f64, 7)) {
        let arm = Manipulator::paper();
        let mut v = SVector::<f64, 7>::from_column_slice(&th);
        arm.project_physical(&mut v, 1e-2);
        prop_assert!(arm.with_parameters(&v).is_ok(), "{v:?}");
        let mut again = v;
        prop_assert!(!arm.project_physical(&mut again, 1e-2) || (again - v).amax() < 1e-9);
    }
}

#[test]
fn manipulator_parameters_by_name() {
    use dynamics::NamedParameters;
    let p = ManipulatorParams::default();
    assert_eq!(p.parameter_names(), MANIPULATOR_PARAMETER_NAMES);
    assert_eq!(p.parameter_values(), p.to_vector().as_slice());
    let q = p.with_parameter("p3", 0.3).expect("known");
    assert_eq!(q.p3.to_bits(), 0.3_f64.to_bits());
    assert_eq!(q.with_parameter("p3", 0.242).expect("known"), p);
    assert!(p.with_parameter("m1", 1.0).is_err());
}
