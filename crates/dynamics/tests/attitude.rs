//! The rigid-body attitude plant (SPEC §16): validation of the inertia tensor by name, the
//! Euler-angle kinematics against the rotation matrix, the skew Coriolis factorisation, the
//! energy balance, the regressor in closed form and in its integral form, the parameter round
//! trips and the projection.

mod common;

use common::{integral_identity, rk4_step};
use dynamics::{
    left_inverse, Attitude, AttitudeParams, ControlAffine, Error, LinearInParameters,
    NamedParameters, ATTITUDE_PARAMETER_NAMES,
};
use nalgebra::{Matrix3, SVector, Vector3};
use proptest::prelude::*;

type X = SVector<f64, 6>;

/// A physical body: principal moments `(a, b, c)` obeying the triangle inequalities,
/// turned by a random rotation (so the products are random too).
fn body() -> impl Strategy<Value = Attitude> {
    (
        0.5..2.0_f64,
        0.5..2.0_f64,
        0.0..1.0_f64,
        -3.0..3.0_f64,
        -1.5..1.5_f64,
        -3.0..3.0_f64,
    )
        .prop_map(|(a, b, s, r, p, y)| {
            // |a − b| ≤ c ≤ a + b: the triangle inequalities, with room at both ends.
            let c = (a - b).abs() + (a + b - (a - b).abs()) * (0.05 + 0.9 * s);
            let d = Matrix3::from_diagonal(&Vector3::new(a, b, c));
            let rot = Attitude::rotation(r, p, y);
            let j = rot * d * rot.transpose();
            AttitudeParams {
                inertia: [j[(0, 0)], j[(1, 1)], j[(2, 2)]],
                products: [j[(0, 1)], j[(0, 2)], j[(1, 2)]],
            }
            .validate()
            .expect("a rotated physical tensor is physical")
        })
}

fn x_in(angles: f64, rates: f64) -> impl Strategy<Value = X> {
    (
        proptest::collection::vec(-angles..angles, 3),
        proptest::collection::vec(-rates..rates, 3),
    )
        .prop_map(|(a, w)| X::new(a[0], a[1], a[2], w[0], w[1], w[2]))
}

fn omega(x: &X) -> Vector3<f64> {
    Vector3::new(x[3], x[4], x[5])
}

#[test]
fn default_is_valid_and_rests_at_zero() {
    let body = AttitudeParams::default().validate().expect("valid");
    assert_eq!(body, Attitude::default());
    assert_eq!(body.f(&X::zeros()), X::zeros());
    let moments = body.principal_moments();
    assert!(moments
        .iter()
        .zip([1.0, 1.5, 2.0])
        .all(|(a, b)| (a - b).abs() < 1e-15));
}

#[test]
fn validation_names_the_entry_or_gives_the_principal_moments() {
    let base = AttitudeParams::default();
    let cases: [(&str, f64, &str); 5] = [
        ("inertia.1", 0.0, "must be positive"),
        ("inertia.2", -1.0, "must be positive"),
        ("products.3", f64::NAN, "must be finite"),
        (
            "inertia.3",
            3.0,
            "a moment of inertia cannot exceed the sum of the other two (triangle inequality)",
        ),
        (
            "inertia.1",
            3.6,
            "a moment of inertia cannot exceed the sum of the other two (triangle inequality)",
        ),
    ];
    for (name, value, why) in cases {
        let p = base.with_parameter(name, value).expect("known");
        match p.validate() {
            Err(Error::InvalidParameter {
                name: n,
                value: v,
                reason,
            }) => {
                assert_eq!(n, name);
                assert_eq!(v.to_bits(), value.to_bits());
                assert_eq!(reason, why);
            }
            other => panic!("{name} = {value}: {other:?}"),
        }
    }
    // A flat body (Jz = Jx + Jy) is physical.
    let flat = base.with_parameter("inertia.3", 2.5).expect("known");
    assert!(flat.validate().is_ok());
    // Products that break positive definiteness: [[1, 1.2], [1.2, 1.5]] has det < 0.
    let p = base.with_parameter("products.1", 1.3).expect("known");
    match p.validate() {
        Err(Error::InertiaNotPhysical { principal, reason }) => {
            assert!(principal[0] < 0.0, "{principal:?}");
            assert_eq!(reason, "the tensor is not positive definite");
        }
        other => panic!("{other:?}"),
    }
    // Products that keep it definite but break the principal triangle inequality:
    // [[1, 0.9, 0], [0.9, 1, 0], [0, 0, 1.5]] has principal moments 0.1, 1.5, 1.9.
    let p = AttitudeParams {
        inertia: [1.0, 1.0, 1.5],
        products: [0.9, 0.0, 0.0],
    };
    match p.validate() {
        Err(Error::InertiaNotPhysical { principal, .. }) => {
            let expected = [0.1, 1.5, 1.9];
            for (a, b) in principal.iter().zip(expected) {
                assert!((a - b).abs() < 1e-12, "{principal:?}");
            }
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(base.parameter_names(), ATTITUDE_PARAMETER_NAMES);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// The Euler-angle rates `W ω` move `R = R_z R_y R_x` as `Ṙ = R S(ω)` (body rates): the
    /// central difference of `R` along `W ω` against `R S(ω)`.
    #[test]
    fn euler_kinematics_match_the_rotation(body in body(), x in x_in(1.2, 3.0)) {
        let rates = body.f(&x).fixed_rows::<3>(0).into_owned();
        let h = 1e-6;
        let r = |s: f64| Attitude::rotation(x[0] + s * rates[0], x[1] + s * rates[1],
                                            x[2] + s * rates[2]);
        let rdot = (r(h) - r(-h)) / (2.0 * h);
        let w = omega(&x);
        let s = Matrix3::new(0.0, -w[2], w[1], w[2], 0.0, -w[0], -w[1], w[0], 0.0);
        let expected = r(0.0) * s;
        prop_assert!((rdot - expected).amax() <= 1e-7 * (1.0 + expected.amax()),
                     "{rdot} vs {expected}");
    }

    /// `J` SPD; `C ω = ω × J ω` with `C = −S(J ω)` skew (so `Ṁ − 2C = −2C` is skew); `ẋ`
    /// solves Euler's equations `J ω̇ + ω × J ω = τ`.
    #[test]
    fn tensor_coriolis_and_euler_equations(body in body(), x in x_in(1.2, 3.0),
                                           u in proptest::collection::vec(-5.0..5.0_f64, 3)) {
        let j = body.inertia_tensor();
        prop_assert!(j.cholesky().is_some());
        let w = omega(&x);
        let c = body.coriolis(&w);
        prop_assert!((c + c.transpose()).amax() <= 1e-300);
        prop_assert!((c * w - body.gyroscopic(&w)).amax() <= 1e-13 * (1.0 + c.amax()));
        let tau = Vector3::from_column_slice(&u);
        let wdot = body.xdot(&x, &tau).fixed_rows::<3>(3).into_owned();
        let residual = j * wdot + w.cross(&(j * w)) - tau;
        prop_assert!(residual.amax() <= 1e-12 * (1.0 + tau.amax() + c.amax() * w.amax()));
    }

    /// `Y_a θ = J ω`, `Y_b θ = ω × J ω`.
    #[test]
    fn regressors_reproduce_the_model(body in body(), x in x_in(1.2, 3.0)) {
        let th = body.parameters();
        let w = omega(&x);
        let momentum = body.inertia_tensor() * w;
        prop_assert!((body.regressor_a(&x) * th - momentum).amax()
            <= 1e-14 * (1.0 + momentum.amax()));
        let gyro = body.gyroscopic(&w);
        prop_assert!((body.regressor_b(&x) * th - gyro).amax() <= 1e-13 * (1.0 + gyro.amax()));
    }

    /// Along 1 s of RK4 under a smooth torque: `∫ τ = ΔY_a θ + ∫ Y_b θ`, and the kinetic
    /// energy changes by `∫ ωᵀ τ` (no dissipation).
    #[test]
    fn integral_identity_and_energy_balance(body in body(), x0 in x_in(0.5, 1.0),
                                            a in proptest::collection::vec(-2.0..2.0_f64, 3)) {
        let u = |t: f64| Vector3::new(a[0] * (2.0 * t).sin(), a[1] * (3.0 * t).cos(),
                                      a[2] * (t + 0.5).sin());
        let (lhs, rhs, _) = integral_identity(&body, &u, &x0, 1e-3, 1000);
        prop_assert!((lhs - rhs).amax() <= 1e-7 * (1.0 + lhs.amax()), "{lhs} vs {rhs}");
        let h = 1e-3;
        let mut x = x0;
        let mut work = 0.0;
        for k in 0..1000 {
            let t = f64::from(k) * h;
            let xm = rk4_step(&body, &u, t, &x, 0.5 * h);
            let x1 = rk4_step(&body, &u, t, &x, h);
            work += (omega(&x).dot(&u(t)) + 4.0 * omega(&xm).dot(&u(t + 0.5 * h))
                + omega(&x1).dot(&u(t + h))) * (h / 6.0);
            x = x1;
        }
        let de = body.kinetic_energy(&omega(&x)) - body.kinetic_energy(&omega(&x0));
        prop_assert!((de - work).abs() <= 1e-8 * (1.0 + body.kinetic_energy(&omega(&x))),
                     "{de} vs {work}");
    }

    /// `g⁺ = [0, J]` is the generic left inverse; `with_parameters(parameters())` is the
    /// body; the projection makes any vector physical and leaves a physical one alone.
    #[test]
    fn parameters_round_trip_and_project(body in body(), x in x_in(1.2, 3.0),
                                         th in proptest::collection::vec(-3.0..3.0_f64, 6)) {
        let closed = body.g_plus(&x).expect("closed form");
        let generic = left_inverse(&body.g(&x), &x).expect("full rank");
        prop_assert!((closed - generic).amax() <= 1e-10 * closed.amax());
        prop_assert_eq!(body.with_parameters(&body.parameters()).expect("own"), body);
        let mut v = SVector::<f64, 6>::from_column_slice(&th);
        body.project_physical(&mut v, 1e-2);
        prop_assert!(body.with_parameters(&v).is_ok(), "{v}");
        let mut again = v;
        body.project_physical(&mut again, 1e-2);
        prop_assert!((again - v).amax() <= 1e-9 * v.amax());
        let mut own = Attitude::default().parameters();
        prop_assert!(!Attitude::default().project_physical(&mut own, 1e-2));
    }
}
