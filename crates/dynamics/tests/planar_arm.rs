//! The planar arm (SPEC §16), for 1, 2 and 3 links: the energies against the links' own
//! kinematics, `M` SPD, `C` against the Christoffel symbols of finite-differenced `M`,
//! `Ṁ − 2C` skew, `G = ∂V/∂q`, the energy balance without friction, the regressor in closed
//! form and in its integral form, the parameter round trips, and the maps to the paper's
//! manipulator (2 links, `g = 0`) and to the pendulum (1 point-mass link).

mod common;

use std::f64::consts::PI;

use common::{integral_identity, rk4_step};
use dynamics::{
    left_inverse, ControlAffine, Error, LinearInParameters, Link, Manipulator, ManipulatorParams,
    NamedParameters, Pendulum, PendulumParams, PlanarArm, PlanarArmParams,
};
use nalgebra::{SMatrix, SVector, Vector2};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

type R = Result<(), TestCaseError>;

/// A link with `com` in `[−0.2, 1] · length` and friction (when `friction`) up to 2.
fn link(friction: bool) -> impl Strategy<Value = Link> {
    let f = if friction { 2.0 } else { 1e-300 };
    (
        0.3..1.0_f64,
        0.5..3.0_f64,
        -0.2..1.0_f64,
        0.0..0.1_f64,
        0.0..f,
        0.0..f,
    )
        .prop_map(move |(length, mass, c, inertia, viscous, coulomb)| Link {
            length,
            mass,
            com: c * length,
            // Keep inertia + m c² away from 0 (a link with c ≈ 0 and I ≈ 0).
            inertia: inertia + 0.01,
            viscous: if friction { viscous } else { 0.0 },
            coulomb: if friction { coulomb } else { 0.0 },
        })
}

fn params(m: usize, friction: bool, gravity: bool) -> impl Strategy<Value = PlanarArmParams> {
    let g = if gravity { 0.0..10.0 } else { 0.0..1e-300 };
    (g, proptest::collection::vec(link(friction), m)).prop_map(move |(g, links)| PlanarArmParams {
        g: if gravity { g } else { 0.0 },
        links,
    })
}

fn vector<const K: usize>(range: f64) -> impl Strategy<Value = SVector<f64, K>> {
    proptest::collection::vec(-range..range, K).prop_map(|v| SVector::from_column_slice(&v))
}

fn state<const N: usize, const M: usize>(
    q: &SVector<f64, M>,
    qd: &SVector<f64, M>,
) -> SVector<f64, N> {
    SVector::from_iterator(q.iter().chain(qd.iter()).copied())
}

/// Centres of mass `p_k(q)` (m), `y` up, hanging down at `q = 0`.
fn com_positions(p: &PlanarArmParams, q: &[f64]) -> Vec<Vector2<f64>> {
    let mut joint = Vector2::zeros();
    let mut phi = 0.0;
    let mut out = Vec::new();
    for (l, qk) in p.links.iter().zip(q) {
        phi += qk;
        let dir = Vector2::new(phi.sin(), -phi.cos());
        out.push(joint + dir * l.com);
        joint += dir * l.length;
    }
    out
}

/// `T` from the links' velocities (central difference of `p_k(q + s q̇)` in `s`) and `V`
/// from their heights: independent of the lumped parameters.
fn energies_from_kinematics(p: &PlanarArmParams, q: &[f64], qd: &[f64]) -> (f64, f64) {
    let h = 1e-6;
    let at = |s: f64| -> Vec<f64> { q.iter().zip(qd).map(|(a, b)| a + s * b).collect() };
    let (pp, pm) = (com_positions(p, &at(h)), com_positions(p, &at(-h)));
    let (mut t, mut v) = (0.0, 0.0);
    let mut w = 0.0;
    let (now, rest) = (com_positions(p, q), com_positions(p, &vec![0.0; q.len()]));
    for (k, l) in p.links.iter().enumerate() {
        w += qd[k];
        let vel = (pp[k] - pm[k]) / (2.0 * h);
        t += 0.5 * l.mass * vel.norm_squared() + 0.5 * l.inertia * w * w;
        v += l.mass * p.g * (now[k].y - rest[k].y);
    }
    (t, v)
}

fn check_energies<const N: usize, const M: usize>(
    p: &PlanarArmParams,
    q: &SVector<f64, M>,
    qd: &SVector<f64, M>,
) -> R {
    let arm = p.validate::<N, M>().expect("drawn in range");
    let (t, v) = energies_from_kinematics(p, q.as_slice(), qd.as_slice());
    let t_arm = arm.kinetic_energy(q, qd);
    let v_arm = arm.potential_energy(q);
    // The kinematic T has the central difference's O(h²) ≈ 1e-12 relative error.
    prop_assert!(
        (t - t_arm).abs() <= 1e-8 * (1.0 + t.abs()),
        "T {t} vs {t_arm}"
    );
    prop_assert!(
        (v - v_arm).abs() <= 1e-12 * (1.0 + v.abs()),
        "V {v} vs {v_arm}"
    );
    Ok(())
}

/// `M` SPD; `C` equals the Christoffel form of finite-differenced `M`; `Ṁ` (closed form)
/// equals the central difference of `M` along `q̇`; `Ṁ − 2C` is skew; `G = ∂V/∂q`.
fn check_structure<const N: usize, const M: usize>(
    arm: &PlanarArm<N, M>,
    q: &SVector<f64, M>,
    qd: &SVector<f64, M>,
) -> R {
    let m = arm.mass_matrix(q);
    prop_assert!((m - m.transpose()).amax() <= 1e-14 * m.amax());
    prop_assert!(m.cholesky().is_some(), "M not positive definite: {m}");
    let h = 1e-6;
    let dm: Vec<SMatrix<f64, M, M>> = (0..M)
        .map(|k| {
            let mut e = SVector::<f64, M>::zeros();
            e[k] = h;
            (arm.mass_matrix(&(q + e)) - arm.mass_matrix(&(q - e))) / (2.0 * h)
        })
        .collect();
    let christoffel = SMatrix::<f64, M, M>::from_fn(|i, j| {
        (0..M)
            .map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k])
            .sum()
    });
    let c = arm.coriolis(q, qd);
    let scale = 1.0 + c.amax();
    prop_assert!(
        (c - christoffel).amax() <= 1e-7 * scale,
        "C {c} vs {christoffel}"
    );
    let mdot = arm.mass_matrix_rate(q, qd);
    let mdot_fd = (arm.mass_matrix(&(q + qd * h)) - arm.mass_matrix(&(q - qd * h))) / (2.0 * h);
    prop_assert!((mdot - mdot_fd).amax() <= 1e-7 * (1.0 + mdot.amax()));
    let s = mdot - 2.0 * c;
    prop_assert!(
        (s + s.transpose()).amax() <= 1e-12 * (1.0 + s.amax()),
        "S = {s}"
    );
    let grad = SVector::<f64, M>::from_fn(|k, _| {
        let mut e = SVector::<f64, M>::zeros();
        e[k] = h;
        (arm.potential_energy(&(q + e)) - arm.potential_energy(&(q - e))) / (2.0 * h)
    });
    let g = arm.gravity(q);
    prop_assert!(
        (g - grad).amax() <= 1e-7 * (1.0 + g.amax()),
        "G {g} vs {grad}"
    );
    Ok(())
}

/// `Y_a θ = M q̇`, `Y_b θ = (C − Ṁ) q̇ + G + F`, and `ẋ` solves the equation of motion.
fn check_regressor<const N: usize, const M: usize, const P: usize>(
    arm: &PlanarArm<N, M>,
    q: &SVector<f64, M>,
    qd: &SVector<f64, M>,
    u: &SVector<f64, M>,
) -> R
where
    PlanarArm<N, M>: LinearInParameters<N, M, P>,
{
    let x = state::<N, M>(q, qd);
    let th = arm.parameters();
    let momentum = arm.mass_matrix(q) * qd;
    let ya = arm.regressor_a(&x) * th;
    prop_assert!((ya - momentum).amax() <= 1e-13 * (1.0 + momentum.amax()));
    let rest = (arm.coriolis(q, qd) - arm.mass_matrix_rate(q, qd)) * qd
        + arm.gravity(q)
        + arm.friction(qd);
    let yb = arm.regressor_b(&x) * th;
    prop_assert!(
        (yb - rest).amax() <= 1e-12 * (1.0 + rest.amax()),
        "{yb} vs {rest}"
    );
    let xdot = arm.xdot(&x, u);
    let qdd: SVector<f64, M> = xdot.fixed_rows::<M>(M).into_owned();
    prop_assert!((xdot.fixed_rows::<M>(0) - qd).amax() <= 1e-300);
    let tau = arm.inverse_dynamics(q, qd, &qdd);
    prop_assert!(
        (tau - u).amax() <= 1e-10 * (1.0 + u.amax() + rest.amax()),
        "{tau} vs {u}"
    );
    Ok(())
}

/// Without friction, `T + V` changes by `∫ q̇ᵀ u` along 1 s of RK4 (dt = 1e-3).
fn check_energy_balance<const N: usize, const M: usize>(
    arm: &PlanarArm<N, M>,
    x0: &SVector<f64, N>,
    a: &SVector<f64, M>,
) -> R {
    let u = |t: f64| SVector::<f64, M>::from_fn(|k, _| a[k] * (2.0 * t + k as f64).cos());
    let energy = |x: &SVector<f64, N>| {
        let q = x.fixed_rows::<M>(0).into_owned();
        let qd = x.fixed_rows::<M>(M).into_owned();
        arm.kinetic_energy(&q, &qd) + arm.potential_energy(&q)
    };
    let power = |t: f64, x: &SVector<f64, N>| x.fixed_rows::<M>(M).dot(&u(t));
    let h = 1e-3;
    let mut x = *x0;
    let mut work = 0.0;
    let mut scale = energy(x0).abs();
    for k in 0..1000 {
        let t = f64::from(k) * h;
        let xm = rk4_step(arm, &u, t, &x, 0.5 * h);
        let x1 = rk4_step(arm, &u, t, &x, h);
        work += (power(t, &x) + 4.0 * power(t + 0.5 * h, &xm) + power(t + h, &x1)) * (h / 6.0);
        x = x1;
        scale = scale.max(energy(&x).abs());
    }
    let de = energy(&x) - energy(x0);
    prop_assert!((de - work).abs() <= 1e-7 * (1.0 + scale), "{de} vs {work}");
    Ok(())
}

/// Along 1 s of RK4 under a smooth torque, `∫ u = ΔY_a θ + ∫ Y_b θ`.
fn check_integral_identity<const N: usize, const M: usize, const P: usize>(
    arm: &PlanarArm<N, M>,
    x0: &SVector<f64, N>,
    a: &SVector<f64, M>,
) -> R
where
    PlanarArm<N, M>: LinearInParameters<N, M, P>,
{
    let u = |t: f64| SVector::<f64, M>::from_fn(|k, _| a[k] * (3.0 * t + k as f64).sin());
    let (lhs, rhs, _) = integral_identity(arm, &u, x0, 1e-3, 1000);
    prop_assert!(
        (lhs - rhs).amax() <= 1e-6 * (1.0 + lhs.amax()),
        "{lhs} vs {rhs}"
    );
    Ok(())
}

/// `g⁺ = [0, M]` is the generic left inverse; `with_parameters(parameters())` is the arm
/// itself; the projection makes any vector physical.
fn check_parameters<const N: usize, const M: usize, const P: usize>(
    arm: &PlanarArm<N, M>,
    x: &SVector<f64, N>,
    noise: &[f64],
) -> R
where
    PlanarArm<N, M>: LinearInParameters<N, M, P>,
{
    let closed = arm.g_plus(x).expect("closed form");
    let generic = left_inverse(&arm.g(x), x).expect("full rank");
    prop_assert!((closed - generic).amax() <= 1e-9 * closed.amax());
    prop_assert_eq!(arm.with_parameters(&arm.parameters()).expect("own"), *arm);
    let mut th = SVector::<f64, P>::from_iterator(noise.iter().copied());
    arm.project_physical(&mut th, 1e-2);
    prop_assert!(arm.with_parameters(&th).is_ok(), "{th}");
    let mut again = th;
    prop_assert!(!arm.project_physical(&mut again, 1e-2));
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn energies_match_the_links_kinematics(p1 in params(1, true, true), p2 in params(2, true, true),
                                           p3 in params(3, true, true),
                                           q in vector::<3>(PI), qd in vector::<3>(3.0)) {
        check_energies::<2, 1>(&p1, &q.fixed_rows::<1>(0).into(), &qd.fixed_rows::<1>(0).into())?;
        check_energies::<4, 2>(&p2, &q.fixed_rows::<2>(0).into(), &qd.fixed_rows::<2>(0).into())?;
        check_energies::<6, 3>(&p3, &q, &qd)?;
    }

    #[test]
    fn mass_coriolis_gravity_structure(p1 in params(1, true, true), p2 in params(2, true, true),
                                       p3 in params(3, true, true),
                                       q in vector::<3>(PI), qd in vector::<3>(3.0)) {
        check_structure(&p1.validate::<2, 1>().expect("valid"), &q.fixed_rows::<1>(0).into(),
                        &qd.fixed_rows::<1>(0).into())?;
        check_structure(&p2.validate::<4, 2>().expect("valid"), &q.fixed_rows::<2>(0).into(),
                        &qd.fixed_rows::<2>(0).into())?;
        check_structure(&p3.validate::<6, 3>().expect("valid"), &q, &qd)?;
    }

    #[test]
    fn regressors_reproduce_the_model(p1 in params(1, true, true), p2 in params(2, true, true),
                                      p3 in params(3, true, true), q in vector::<3>(PI),
                                      qd in vector::<3>(3.0), u in vector::<3>(10.0)) {
        check_regressor(&p1.validate::<2, 1>().expect("valid"), &q.fixed_rows::<1>(0).into(),
                        &qd.fixed_rows::<1>(0).into(), &u.fixed_rows::<1>(0).into())?;
        check_regressor(&p2.validate::<4, 2>().expect("valid"), &q.fixed_rows::<2>(0).into(),
                        &qd.fixed_rows::<2>(0).into(), &u.fixed_rows::<2>(0).into())?;
        check_regressor(&p3.validate::<6, 3>().expect("valid"), &q, &qd, &u)?;
    }

    #[test]
    fn parameters_round_trip_and_project(p1 in params(1, true, true), p2 in params(2, true, true),
                                         p3 in params(3, true, true), x in vector::<6>(PI),
                                         noise in proptest::collection::vec(-3.0..3.0_f64, 12)) {
        check_parameters(&p1.validate::<2, 1>().expect("valid"), &x.fixed_rows::<2>(0).into(),
                         &noise[..4])?;
        check_parameters(&p2.validate::<4, 2>().expect("valid"), &x.fixed_rows::<4>(0).into(),
                         &noise[..8])?;
        check_parameters(&p3.validate::<6, 3>().expect("valid"), &x, &noise)?;
    }

    /// The named parameters round-trip, and one set by name is the one read back.
    #[test]
    fn named_parameters_round_trip(p in params(3, true, true), v in 0.1..1.0_f64) {
        let names = p.parameter_names();
        prop_assert_eq!(names.len(), 19);
        prop_assert_eq!(&names[0], "g");
        prop_assert_eq!(&names[7], "links.2.length");
        prop_assert_eq!(&names[18], "links.3.coulomb");
        prop_assert_eq!(p.with_parameter_values(&p.parameter_values()).expect("valid"), p.clone());
        let q = p.with_parameter("links.2.mass", v).expect("valid");
        prop_assert_eq!(q.links[1].mass.to_bits(), v.to_bits());
        prop_assert_eq!(q.parameter("links.2.mass").map(f64::to_bits), Some(v.to_bits()));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn energy_balance_without_friction(p1 in params(1, false, true), p2 in params(2, false, true),
                                       p3 in params(3, false, true), x in vector::<6>(1.0),
                                       a in vector::<3>(2.0)) {
        check_energy_balance(&p1.validate::<2, 1>().expect("valid"), &x.fixed_rows::<2>(0).into(),
                             &a.fixed_rows::<1>(0).into())?;
        check_energy_balance(&p2.validate::<4, 2>().expect("valid"), &x.fixed_rows::<4>(0).into(),
                             &a.fixed_rows::<2>(0).into())?;
        check_energy_balance(&p3.validate::<6, 3>().expect("valid"), &x, &a)?;
    }

    #[test]
    fn integral_identity_holds_along_trajectories(p1 in params(1, true, true),
                                                 p2 in params(2, true, true),
                                                 p3 in params(3, true, true),
                                                 x in vector::<6>(1.0), a in vector::<3>(2.0)) {
        check_integral_identity(&p1.validate::<2, 1>().expect("valid"), &x.fixed_rows::<2>(0).into(),
                                &a.fixed_rows::<1>(0).into())?;
        check_integral_identity(&p2.validate::<4, 2>().expect("valid"), &x.fixed_rows::<4>(0).into(),
                                &a.fixed_rows::<2>(0).into())?;
        check_integral_identity(&p3.validate::<6, 3>().expect("valid"), &x, &a)?;
    }

    /// Two links with `g = 0` are the paper's manipulator under `p1 = a_1 + a_2`,
    /// `p2 = a_2`, `p3 = l_1 b_2` (here from the links directly), `fd = viscous`,
    /// `fs = coulomb`: `f`, `g`, `M` and `C` agree to round-off.
    #[test]
    fn two_horizontal_links_are_the_manipulator(p in params(2, true, false),
                                                q in vector::<2>(PI), qd in vector::<2>(3.0)) {
        // The manipulator needs p3 > 0: link 2's centre of mass ahead of joint 2.
        let mut p = p;
        p.links[1].com = p.links[1].com.abs() + 0.05;
        let arm = p.validate::<4, 2>().expect("valid");
        let (l1, l2) = (&p.links[0], &p.links[1]);
        let a2 = l2.inertia + l2.mass * l2.com * l2.com;
        let expected = ManipulatorParams {
            p1: l1.inertia + l1.mass * l1.com * l1.com + l2.mass * l1.length * l1.length + a2,
            p2: a2,
            p3: l2.mass * l1.length * l2.com,
            fd1: l1.viscous,
            fd2: l2.viscous,
            fs1: l1.coulomb,
            fs2: l2.coulomb,
        };
        let man = arm.to_manipulator().expect("valid");
        let got = man.params().to_vector();
        prop_assert!((got - expected.to_vector()).amax() <= 1e-14 * got.amax());
        let x = state::<4, 2>(&q, &qd);
        prop_assert!((arm.f(&x) - man.f(&x)).amax() <= 1e-11 * (1.0 + man.f(&x).amax()));
        prop_assert!((arm.g(&x) - man.g(&x)).amax() <= 1e-11 * man.g(&x).amax());
        prop_assert!((arm.mass_matrix(&q) - man.mass_matrix(q[1])).amax() <= 1e-14 * 10.0);
        let c_man = man.coriolis(&Vector2::new(q[0], q[1]), &Vector2::new(qd[0], qd[1]));
        prop_assert!((arm.coriolis(&q, &qd) - c_man).amax() <= 1e-13 * (1.0 + c_man.amax()));
    }

    /// One point-mass link (`com = length`, `inertia = 0`) is the pendulum of that mass and
    /// length (`damping = viscous`): same `f` (the gravity's sign and size included).
    #[test]
    fn one_point_mass_link_is_the_pendulum(mass in 0.5..3.0_f64, length in 0.3..1.5_f64,
                                          b in 0.0..1.0_f64, g in 0.0..10.0_f64,
                                          x in vector::<2>(PI)) {
        let arm = PlanarArmParams {
            g,
            links: vec![Link { length, mass, com: length, inertia: 0.0, viscous: b, coulomb: 0.0 }],
        }
        .validate::<2, 1>()
        .expect("valid");
        let pend: Pendulum = PendulumParams { mass, length, damping: b, g }.validate().expect("valid");
        prop_assert!((arm.f(&x) - pend.f(&x)).amax() <= 1e-12 * (1.0 + pend.f(&x).amax()));
        prop_assert!((arm.g(&x) - pend.g(&x)).amax() <= 1e-12 * pend.g(&x).amax());
    }
}

#[test]
fn worked_example_maps_to_the_papers_values() {
    // l1 = 0.5, m2 = 1.936, c2 = 0.25, I2 = 0.075: p2 = 0.075 + 1.936 · 0.0625 = 0.196,
    // p3 = 1.936 · 0.5 · 0.25 = 0.242; m1 = 3, c1 = 0.4, I1 = 2.3143:
    // p1 = 2.3143 + 0.48 + 1.936 · 0.25 + 0.196 = 3.4743.
    let p = PlanarArmParams {
        g: 0.0,
        links: vec![
            Link {
                length: 0.5,
                mass: 3.0,
                com: 0.4,
                inertia: 2.3143,
                viscous: 5.3,
                coulomb: 8.45,
            },
            Link {
                length: 0.4,
                mass: 1.936,
                com: 0.25,
                inertia: 0.075,
                viscous: 1.1,
                coulomb: 2.35,
            },
        ],
    };
    let man = p
        .validate::<4, 2>()
        .expect("valid")
        .to_manipulator()
        .expect("valid");
    let err = (man.params().to_vector() - Manipulator::paper().params().to_vector()).amax();
    assert!(err < 1e-14, "{err:e}");
    // With gravity it is not the paper's arm.
    let vertical = PlanarArmParams { g: 9.81, ..p };
    assert!(matches!(
        vertical.validate::<4, 2>().expect("valid").to_manipulator(),
        Err(Error::InvalidParameter { name, .. }) if name == "g"
    ));
}

#[test]
fn rests_hanging_down_and_names_its_regression_parameters() {
    let arm = PlanarArmParams::default()
        .validate::<6, 3>()
        .expect("valid");
    assert_eq!(arm.f(&SVector::zeros()), SVector::<f64, 6>::zeros());
    let names = arm.parameter_names();
    assert_eq!(names[0], "links.1.lumped_inertia");
    assert_eq!(names[5], "links.2.lumped_moment");
    assert_eq!(names[11], "links.3.coulomb");
    // Default rods: a_3 = 1/48 + 1/16 = 1/12, b_3 = 0.25; a_2 = 1/12 + 0.25, b_2 = 0.75.
    let th = arm.parameters();
    assert!((th[8] - 1.0 / 12.0).abs() < 1e-15);
    assert!((th[9] - 0.25).abs() < 1e-15);
    assert!((th[4] - (1.0 / 12.0 + 0.25)).abs() < 1e-15);
    assert!((th[5] - 0.75).abs() < 1e-15);
}

#[test]
fn horizontal_arm_has_no_first_moment_column() {
    // With g = 0, b_1 enters nowhere: its regressor columns are zero (not identifiable).
    let p = PlanarArmParams {
        g: 0.0,
        ..PlanarArmParams::default()
    };
    let arm = p.validate::<6, 3>().expect("valid");
    let x = SVector::<f64, 6>::from([0.3, -0.7, 1.1, 0.5, -1.5, 2.0]);
    assert!(arm.regressor_a(&x).column(1).amax() < 1e-300);
    assert!(arm.regressor_b(&x).column(1).amax() < 1e-300);
    let vertical = PlanarArmParams::default()
        .validate::<6, 3>()
        .expect("valid");
    assert!(vertical.regressor_b(&x).column(1).amax() > 0.1);
}

#[test]
fn validation_names_the_link_parameter_and_value() {
    let base = PlanarArmParams::default();
    let cases: [(&str, f64, &str); 8] = [
        ("g", -1.0, "must be non-negative"),
        ("links.1.length", 0.0, "must be positive"),
        ("links.2.mass", -1.0, "must be positive"),
        ("links.3.com", f64::NAN, "must be finite"),
        ("links.2.inertia", -0.1, "must be non-negative"),
        ("links.3.viscous", -0.1, "must be non-negative"),
        ("links.1.coulomb", f64::INFINITY, "must be finite"),
        ("links.3.mass", 0.0, "must be positive"),
    ];
    for (name, value, why) in cases {
        let p = base.with_parameter(name, value).expect("valid");
        match p.validate::<6, 3>() {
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
    // No inertia about the joint: a point mass on the joint.
    let p = base
        .with_parameter("links.2.com", 0.0)
        .and_then(|p| p.with_parameter("links.2.inertia", 0.0))
        .expect("valid");
    assert!(matches!(p.validate::<6, 3>(),
        Err(Error::InvalidParameter { name, .. }) if name == "links.2.inertia"));
    // Three links given to a two-link arm.
    assert!(matches!(
        base.validate::<4, 2>(),
        Err(Error::ParameterCount {
            expected: 2,
            got: 3,
            ..
        })
    ));
}

#[test]
fn with_parameters_refuses_a_coupling_that_is_not_positive_definite() {
    let arm = PlanarArmParams::default()
        .validate::<6, 3>()
        .expect("valid");
    let mut th = arm.parameters();
    th[5] = 10.0; // b_2: h_12 = l_1 b_2 = 5 against a_1 a_2 ≈ 1.6 · 0.33
    assert!(matches!(
        arm.with_parameters(&th),
        Err(Error::ArmInertiaNotPositiveDefinite { link: 2, .. })
    ));
    let mut th = arm.parameters();
    th[4] = -1.0;
    assert!(matches!(arm.with_parameters(&th),
        Err(Error::InvalidParameter { name, .. }) if name == "links.2.lumped_inertia"));
    // The projection repairs it and leaves the friction alone.
    let mut th = arm.parameters();
    th[5] = 10.0;
    assert!(arm.project_physical(&mut th, 1e-2));
    assert!(arm.with_parameters(&th).is_ok());
    assert_eq!(th[6].to_bits(), arm.parameters()[6].to_bits());
}
