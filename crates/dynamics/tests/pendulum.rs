//! The pendulum (SPEC §16): validation by name, the closed forms (`g⁺`, linearisation), the
//! energy balance, the regressor identity in closed form and along trajectories, and the
//! parameter round trips.

mod common;

use std::f64::consts::PI;

use common::{integral_identity, rk4_step};
use dynamics::{
    left_inverse, linearise, ControlAffine, Error, LinearInParameters, NamedParameters, Pendulum,
    PendulumParams, PENDULUM_PARAMETER_NAMES,
};
use nalgebra::{SVector, Vector1, Vector2};
use proptest::prelude::*;

type X = SVector<f64, 2>;

fn pendulum(damping: bool) -> impl Strategy<Value = Pendulum> {
    // m l² ≥ 0.045 kg·m² and b ≤ 1 N·m·s/rad: time constants above 0.04 s, so RK4 with
    // dt = 1e-3 s is accurate to far below the tolerances.
    let b = if damping {
        0.0..1.0
    } else {
        0.0..f64::MIN_POSITIVE
    };
    (0.5..5.0_f64, 0.3..2.0_f64, b, 0.0..20.0_f64).prop_map(|(mass, length, damping, g)| {
        PendulumParams {
            mass,
            length,
            damping: if damping < 1e-300 { 0.0 } else { damping },
            g,
        }
        .validate()
        .expect("drawn in range")
    })
}

fn x_in(range_q: f64, range_qd: f64) -> impl Strategy<Value = X> {
    (-range_q..range_q, -range_qd..range_qd).prop_map(|(a, b)| X::new(a, b))
}

#[test]
fn default_is_valid_and_rests_at_zero() {
    let p = PendulumParams::default().validate().expect("valid");
    assert_eq!(p, Pendulum::default());
    assert_eq!(p.f(&X::zeros()), X::zeros());
    // m l² = 1 kg·m², m g l = 9.81 N·m for the default.
    assert!((p.inertia() - 1.0).abs() < 1e-15);
    assert!((p.gravity_torque() - 9.81).abs() < 1e-15);
}

#[test]
fn validation_names_the_parameter_and_value() {
    let cases: [(&str, f64, &str); 7] = [
        ("mass", 0.0, "must be positive"),
        ("mass", -1.0, "must be positive"),
        ("length", 0.0, "must be positive"),
        ("damping", -0.1, "must be non-negative"),
        ("g", -9.81, "must be non-negative"),
        ("g", f64::NAN, "must be finite"),
        ("length", f64::INFINITY, "must be finite"),
    ];
    for (name, value, why) in cases {
        let params = PendulumParams::default()
            .with_parameter(name, value)
            .expect("known name");
        match params.validate() {
            Err(Error::InvalidParameter {
                name: n,
                value: v,
                reason,
            }) => {
                assert_eq!(n, name);
                assert!(v.to_bits() == value.to_bits(), "{v} vs {value}");
                assert_eq!(reason, why);
            }
            other => panic!("{name} = {value}: {other:?}"),
        }
    }
    // m l² overflows although each factor is finite.
    let huge = PendulumParams {
        mass: 1e300,
        length: 1e10,
        ..PendulumParams::default()
    };
    assert!(matches!(huge.validate(), Err(Error::InvalidParameter { name, .. }) if name == "mass"));
}

#[test]
fn named_parameters_round_trip_and_refuse_unknown_names() {
    let p = PendulumParams::default();
    assert_eq!(p.parameter_names(), PENDULUM_PARAMETER_NAMES);
    assert_eq!(p.parameter_values(), vec![1.0, 1.0, 0.1, 9.81]);
    assert_eq!(
        p.with_parameter_values(&p.parameter_values()).expect("4"),
        p
    );
    let shorter = p.with_parameter("length", 0.5).expect("known");
    assert_eq!(shorter.length.to_bits(), 0.5_f64.to_bits());
    assert_eq!(p.parameter("g"), Some(9.81));
    assert_eq!(p.parameter("links.1.mass"), None);
    match p.with_parameter("lenght", 0.5) {
        Err(Error::UnknownParameter { name, known }) => {
            assert_eq!(name, "lenght");
            assert_eq!(known, "mass, length, damping, g");
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        p.with_parameter_values(&[1.0, 2.0]),
        Err(Error::ParameterCount {
            expected: 4,
            got: 2,
            ..
        })
    ));
}

#[test]
fn linearisation_at_rest_matches_finite_differences() {
    let p = PendulumParams {
        mass: 2.0,
        length: 0.5,
        damping: 0.3,
        g: 9.81,
    }
    .validate()
    .expect("valid");
    let (a, b) = p.linearisation_at_rest();
    // By hand: m l² = 0.5, so A = [[0, 1], [−19.62, −0.6]], B = [0; 2].
    assert!((a - nalgebra::Matrix2::new(0.0, 1.0, -19.62, -0.6)).amax() < 1e-13);
    assert!((b - Vector2::new(0.0, 2.0)).amax() < 1e-15);
    let (a_fd, b_fd) = linearise(&p, &X::zeros(), &Vector1::zeros(), 1e-5).expect("h > 0");
    assert!((a - a_fd).amax() < 1e-8, "{a} vs {a_fd}");
    assert!((b - b_fd).amax() < 1e-8, "{b} vs {b_fd}");
}

#[test]
fn with_parameters_refuses_unphysical_vectors_by_name() {
    let p = Pendulum::default();
    for (i0, value, name) in [
        (0, 0.0, "inertia"),
        (1, -1.0, "damping"),
        (2, -1.0, "gravity_torque"),
        (2, f64::NAN, "gravity_torque"),
    ] {
        let mut th = p.parameters();
        th[i0] = value;
        match p.with_parameters(&th) {
            Err(Error::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{name}: {other:?}"),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// `Y_a θ = m l² θ̇` and `Y_b θ = b θ̇ + m g l sin θ`, against the closed form of `f`:
    /// `m l² (f₂(x) + g₂ u) + Y_b θ = u`.
    #[test]
    fn regressors_reproduce_the_model(p in pendulum(true), x in x_in(2.0 * PI, 5.0),
                                      u in -5.0..5.0_f64) {
        let th = p.parameters();
        let ya = (p.regressor_a(&x) * th)[0];
        prop_assert!((ya - p.inertia() * x[1]).abs() <= 1e-14 * (1.0 + ya.abs()));
        let yb = (p.regressor_b(&x) * th)[0];
        let prm = p.params();
        let expected = prm.damping * x[1] + prm.mass * prm.g * prm.length * x[0].sin();
        prop_assert!((yb - expected).abs() <= 1e-13 * (1.0 + expected.abs()));
        let qdd = p.xdot(&x, &Vector1::new(u))[1];
        let residual = p.inertia() * qdd + yb - u;
        prop_assert!(residual.abs() <= 1e-12 * (1.0 + u.abs() + yb.abs()), "{residual}");
    }

    /// Along 1 s of RK4 under a smooth torque, `∫ u = ΔY_a θ + ∫ Y_b θ`.
    #[test]
    fn integral_identity_holds_along_trajectories(p in pendulum(true), x0 in x_in(PI, 3.0),
                                                 a in -5.0..5.0_f64) {
        let u = |t: f64| Vector1::new(a * (3.0 * t).sin() + 1.0);
        let (lhs, rhs, _) = integral_identity(&p, &u, &x0, 1e-3, 1000);
        prop_assert!((lhs - rhs).amax() <= 1e-7 * (1.0 + lhs.amax()), "{lhs} vs {rhs}");
    }

    /// Without damping, `d/dt (T + V) = θ̇ u` along the flow: `E(T) − E(0) = ∫ θ̇ u dt` over
    /// 1 s of RK4 (dt = 1e-3; Simpson of `θ̇ u` on the step's ends and midpoint).
    #[test]
    fn energy_balance_without_damping(p in pendulum(false), x0 in x_in(PI, 3.0),
                                      a in -5.0..5.0_f64) {
        let u = |t: f64| Vector1::new(a * (2.0 * t).cos());
        let h = 1e-3;
        let mut x = x0;
        let mut work = 0.0;
        for k in 0..1000 {
            let t = f64::from(k) * h;
            let xm = rk4_step(&p, &u, t, &x, 0.5 * h);
            let x1 = rk4_step(&p, &u, t, &x, h);
            work += (x[1] * u(t)[0] + 4.0 * xm[1] * u(t + 0.5 * h)[0] + x1[1] * u(t + h)[0])
                * (h / 6.0);
            x = x1;
        }
        let de = p.energy(&x) - p.energy(&x0);
        let scale = 1.0 + p.energy(&x0).abs() + p.energy(&x).abs();
        prop_assert!((de - work).abs() <= 1e-8 * scale, "{de} vs {work}");
    }

    /// The analytic energy rate `θ̇ u − b θ̇²` equals the central difference of the energy
    /// along the flow (damped, forced).
    #[test]
    fn energy_rate_matches_the_flow(p in pendulum(true), x in x_in(PI, 3.0), u in -5.0..5.0_f64) {
        let uf = |_t: f64| Vector1::new(u);
        let h = 1e-5;
        let ep = p.energy(&rk4_step(&p, &uf, 0.0, &x, h));
        let em = p.energy(&rk4_step(&p, &uf, 0.0, &x, -h));
        let rate = p.energy_rate(&x, u);
        prop_assert!(((ep - em) / (2.0 * h) - rate).abs() < 1e-6 * (1.0 + rate.abs()));
    }

    /// The closed form `g⁺ = [0, m l²]` is the generic left inverse.
    #[test]
    fn closed_form_g_plus_equals_generic(p in pendulum(true), x in x_in(10.0, 5.0)) {
        let closed = p.g_plus(&x).expect("closed form");
        let generic = left_inverse(&p.g(&x), &x).expect("full rank");
        prop_assert!((closed - generic).amax() <= 1e-13 * closed.amax());
        prop_assert!(((closed * p.g(&x))[0] - 1.0).abs() < 1e-15);
    }

    /// `with_parameters(parameters())` gives the same dynamics, and `parameters()` of any
    /// physical `θ`'s plant is `θ` (to round-off: the realisation divides by `l²`).
    #[test]
    fn parameter_round_trips(p in pendulum(true), s in proptest::collection::vec(0.1..3.0_f64, 3),
                             x in x_in(PI, 3.0)) {
        let th = p.parameters();
        let again = p.with_parameters(&th).expect("own parameters are physical");
        prop_assert!((again.parameters() - th).amax() <= 1e-14 * th.amax());
        prop_assert!((again.f(&x) - p.f(&x)).amax() <= 1e-12 * (1.0 + p.f(&x).amax()));
        let other = SVector::<f64, 3>::from_iterator(th.iter().zip(&s).map(|(a, b)| a * b));
        let q = p.with_parameters(&other).expect("physical");
        prop_assert!((q.parameters() - other).amax() <= 1e-14 * other.amax());
        prop_assert_eq!(q.params().length.to_bits(), p.params().length.to_bits());
    }

    /// Whatever the input, the projected vector is a valid plant, and a physical vector is
    /// left alone.
    #[test]
    fn projection_lands_in_the_physical_set(th in proptest::collection::vec(-10.0..10.0_f64, 3)) {
        let p = Pendulum::default();
        let mut v = SVector::<f64, 3>::from_column_slice(&th);
        p.project_physical(&mut v, 1e-2);
        prop_assert!(p.with_parameters(&v).is_ok(), "{v:?}");
        let mut again = v;
        prop_assert!(!p.project_physical(&mut again, 1e-2));
    }
}
