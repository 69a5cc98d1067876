//! Properties of the 2-DoF manipulator (SPEC §3): inertia, skew-symmetry, passivity, [R1] and
//! [R3] identities, inverse dynamics, and the [R7] linearisation.

use std::f64::consts::PI;

use dynamics::{
    left_inverse, linearise, ControlAffine, Manipulator, ManipulatorParams, PaperReference,
    Reference,
};
use nalgebra::{Matrix2, SVector, Vector2};
use proptest::prelude::*;

type X = SVector<f64, 4>;
type U = SVector<f64, 2>;

fn state(q: Vector2<f64>, qd: Vector2<f64>) -> X {
    X::new(q[0], q[1], qd[0], qd[1])
}

/// One classical RK4 step of the plant with constant input.
fn rk4_step<S: ControlAffine<4, 2>>(sys: &S, x: &X, u: &U, dt: f64) -> X {
    let k1 = sys.xdot(x, u);
    let k2 = sys.xdot(&(x + k1 * (0.5 * dt)), u);
    let k3 = sys.xdot(&(x + k2 * (0.5 * dt)), u);
    let k4 = sys.xdot(&(x + k3 * dt), u);
    x + (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0)
}

fn energy(sys: &Manipulator, x: &X) -> f64 {
    sys.kinetic_energy(&Vector2::new(x[0], x[1]), &Vector2::new(x[2], x[3]))
}

fn vec2(range: f64) -> impl Strategy<Value = Vector2<f64>> {
    (-range..range, -range..range).prop_map(|(a, b)| Vector2::new(a, b))
}

#[test]
fn paper_defaults_are_valid_and_equal_paper() {
    let m = ManipulatorParams::default()
        .validate()
        .expect("paper values are valid");
    assert_eq!(m, Manipulator::paper());
    assert_eq!(*m.params(), ManipulatorParams::default());
}

#[test]
fn drift_vanishes_at_rest() {
    // SPEC §1 requires f(0) = 0; with [R3] it holds exactly (tanh 0 = 0).
    assert_eq!(Manipulator::paper().f(&X::zeros()), X::zeros());
}

#[test]
fn mass_matrix_known_values_at_q2_zero() {
    // Hand computation: M0 = [[p1 + 2p3, p2 + p3], [p2 + p3, p2]], det0 = 0.5839828.
    let sys = Manipulator::paper();
    let m0 = sys.mass_matrix(0.0);
    let expected = Matrix2::new(3.9583, 0.438, 0.438, 0.196);
    assert!((m0 - expected).amax() < 1e-14);
    assert!((sys.mass_matrix_det(0.0) - 0.583_982_8).abs() < 1e-12);
    assert!((m0 * sys.mass_matrix_inverse(0.0) - Matrix2::identity()).amax() < 1e-14);
}

#[test]
fn linearisation_at_rest_matches_hand_values_and_finite_differences() {
    let sys = Manipulator::paper();
    let (a, b) = sys.linearisation_at_rest();
    // M0⁻¹ = [[0.196, −0.438], [−0.438, 3.9583]] / 0.5839828 (hand computation).
    let m0_inv = Matrix2::new(0.196, -0.438, -0.438, 3.9583) / 0.583_982_8;
    let damping = Matrix2::new(5.3 + 8.45, 0.0, 0.0, 1.1 + 2.35);
    assert!((b.fixed_view::<2, 2>(2, 0) - m0_inv).amax() < 1e-12);
    assert!(b.fixed_view::<2, 2>(0, 0).amax() < 1e-300);
    assert!((a.fixed_view::<2, 2>(0, 2) - Matrix2::identity()).amax() < 1e-300);
    assert!(a.fixed_view::<2, 2>(0, 0).amax() < 1e-300);
    assert!(a.fixed_view::<2, 2>(2, 0).amax() < 1e-300);
    assert!((a.fixed_view::<2, 2>(2, 2) + m0_inv * damping).amax() < 1e-12);

    // Central differences: truncation O(h²)·|f'''| ≈ 1e-10·50, round-off eps·|f|/h ≈ 0.
    let (a_fd, b_fd) = linearise(&sys, &X::zeros(), &U::zeros(), 1e-5).expect("h > 0");
    let err_a = (a - a_fd).amax();
    let err_b = (b - b_fd).amax();
    assert!(err_a < 1e-7 * a.amax(), "A: {err_a:e}\n{a}\n{a_fd}");
    assert!(err_b < 1e-7 * b.amax(), "B: {err_b:e}\n{b}\n{b_fd}");
}

#[test]
fn closed_form_reference_satisfies_feedforward_identity_at_start() {
    // A deterministic point of the proptest below, at t = 0 (x_r = X0).
    let sys = Manipulator::paper();
    let xr = PaperReference::X0;
    let y = PaperReference.y(&xr);
    let gp = sys.g_plus(&xr).expect("closed form");
    let nu = gp * (y - sys.f(&xr));
    let res = sys.f(&xr) + sys.g(&xr) * nu - y;
    assert!(res.amax() < 1e-12, "{res}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// M(q) is symmetric positive definite for every q2, with det = p1p2 − p2² − p3²cos²q2
    /// bounded below by its value at q2 = 0.
    #[test]
    fn mass_matrix_is_spd(q2 in -100.0..100.0_f64) {
        let sys = Manipulator::paper();
        let m = sys.mass_matrix(q2);
        prop_assert!((m - m.transpose()).amax() < 1e-300);
        let det = sys.mass_matrix_det(q2);
        prop_assert!((det - m.determinant()).abs() < 1e-14);
        prop_assert!(det >= sys.mass_matrix_det(0.0) * (1.0 - 1e-14));
        let eig = m.symmetric_eigenvalues();
        prop_assert!(eig.min() > 0.1, "eigenvalues {eig}");
        let inv = sys.mass_matrix_inverse(q2);
        prop_assert!((m * inv - Matrix2::identity()).amax() < 1e-13);
    }

    /// Ṁ − 2C is skew-symmetric, with Ṁ the central difference of M(q(t)) along the
    /// unforced trajectory through (q, q̇) (SPEC §3). Also matches the analytic
    /// Ṁ − 2C = p3 sin q2 (2q̇1 + q̇2) [[0, 1], [−1, 0]], which checks the difference itself.
    #[test]
    fn mdot_minus_2c_is_skew(q in vec2(PI), qd in vec2(3.0)) {
        let sys = Manipulator::paper();
        let x = state(q, qd);
        let h = 1e-5;
        let xp = rk4_step(&sys, &x, &U::zeros(), h);
        let xm = rk4_step(&sys, &x, &U::zeros(), -h);
        let mdot = (sys.mass_matrix(xp[1]) - sys.mass_matrix(xm[1])) / (2.0 * h);
        let s = mdot - 2.0 * sys.coriolis(&q, &qd);
        prop_assert!((s + s.transpose()).amax() < 1e-6, "S = {s}");
        let k = sys.params().p3 * q[1].sin() * (2.0 * qd[0] + qd[1]);
        let expected = Matrix2::new(0.0, k, -k, 0.0);
        prop_assert!((s - expected).amax() < 1e-6, "S = {s}, expected {expected}");
    }

    /// Passivity, analytically: dE/dt = −q̇ᵀF_d q̇ − q̇ᵀF_s(q̇) ≤ 0 without input, and the central
    /// difference of E along the RK4 trajectory agrees with it.
    #[test]
    fn energy_rate_matches_trajectory(q in vec2(PI), qd in vec2(3.0)) {
        let sys = Manipulator::paper();
        let x = state(q, qd);
        let rate = sys.energy_rate(&qd, &Vector2::zeros());
        prop_assert!(rate <= 0.0);
        let fd = &sys.viscous_friction();
        let by_formula = -qd.dot(&(fd * qd)) - qd.dot(&sys.static_friction(&qd));
        prop_assert!((rate - by_formula).abs() <= 1e-12 * (1.0 + by_formula.abs()));
        let h = 1e-5;
        let ep = energy(&sys, &rk4_step(&sys, &x, &U::zeros(), h));
        let em = energy(&sys, &rk4_step(&sys, &x, &U::zeros(), -h));
        let rate_fd = (ep - em) / (2.0 * h);
        prop_assert!((rate_fd - rate).abs() < 1e-6 * (1.0 + rate.abs()),
            "dE/dt: FD {rate_fd}, formula {rate}");
    }

    /// Passivity, by integration: E(t_k) is non-increasing along 1 s of unforced RK4
    /// (dt = 1e-3), and strictly lower at the end when the arm starts moving.
    #[test]
    fn energy_decreases_without_input(q in vec2(PI), qd in vec2(3.0)) {
        let sys = Manipulator::paper();
        let mut x = state(q, qd);
        let e0 = energy(&sys, &x);
        let mut e = e0;
        for _ in 0..1000 {
            x = rk4_step(&sys, &x, &U::zeros(), 1e-3);
            let e_next = energy(&sys, &x);
            prop_assert!(e_next.is_finite());
            // Relative slack for round-off only: RK4 error is O(dt⁵) against an O(dt) decrease.
            prop_assert!(e_next <= e * (1.0 + 1e-12), "E rose from {e} to {e_next}");
            e = e_next;
        }
        if qd.amax() > 1e-3 {
            prop_assert!(e < e0);
        }
    }

    /// [R1]/SPEC §1: f(x_r) + g(x_r) nu = y(x_r) along the reference, with
    /// nu = g⁺(x_r)(y(x_r) − f(x_r)).
    #[test]
    fn feedforward_reproduces_reference(t in 0.0..100.0_f64) {
        let sys = Manipulator::paper();
        let xr = PaperReference.x_r(t);
        let y = PaperReference.y(&xr);
        let f = sys.f(&xr);
        let nu = sys.g_plus(&xr).expect("closed form") * (y - f);
        let res = f + sys.g(&xr) * nu - y;
        prop_assert!(res.amax() < 1e-12 * (1.0 + y.amax() + f.amax()), "residual {res}");
    }

    /// The closed form g⁺ = [0, M] equals the generic (gᵀg)⁻¹gᵀ, and is a left inverse.
    #[test]
    fn closed_form_g_plus_equals_generic(q in vec2(10.0), qd in vec2(5.0)) {
        let sys = Manipulator::paper();
        let x = state(q, qd);
        let closed = sys.g_plus(&x).expect("closed form");
        let generic = left_inverse(&sys.g(&x), &x).expect("g has full column rank");
        // cond(gᵀg) = cond(M)² ≲ 1e3, so the normal equations lose ~3 digits at most.
        prop_assert!((closed - generic).amax() < 1e-10 * closed.amax(),
            "closed {closed}\ngeneric {generic}");
        prop_assert!((closed * sys.g(&x) - Matrix2::identity()).amax() < 1e-13);
    }

    /// Inverse dynamics is consistent with f and g: xdot(x, tau(q, q̇, q̈)) = [q̇; q̈].
    #[test]
    fn inverse_dynamics_inverts_xdot(q in vec2(10.0), qd in vec2(5.0), qdd in vec2(20.0)) {
        let sys = Manipulator::paper();
        let x = state(q, qd);
        let tau = sys.inverse_dynamics(&q, &qd, &qdd);
        let xdot = sys.xdot(&x, &tau);
        let expected = state(qd, qdd);
        prop_assert!((xdot - expected).amax() < 1e-11 * (1.0 + tau.amax()),
            "xdot {xdot}, expected {expected}");
    }

    /// The fused `f_and_g` and `xdot` (one `M(q)⁻¹`, one `sin`/`cos` of `q2`) are the separate
    /// `f`, `g` and the provided `f(x) + g(x) u` to the bit; `g` is `[0; M⁻¹]` from the mass
    /// matrix and `f` solves `M q̈ = −(C + F_d) q̇ − F_s` (independent of the fused code).
    #[test]
    fn fused_f_and_g_equal_the_separate_ones(q in vec2(10.0), qd in vec2(5.0), u in vec2(20.0)) {
        let sys = Manipulator::paper();
        let x = state(q, qd);
        let (f, g) = sys.f_and_g(&x);
        let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(p, r)| p.to_bits() == r.to_bits());
        prop_assert!(same(f.as_slice(), sys.f(&x).as_slice()));
        prop_assert!(same(g.as_slice(), sys.g(&x).as_slice()));
        let separate = sys.f(&x) + sys.g(&x) * u;
        prop_assert!(same(sys.xdot(&x, &u).as_slice(), separate.as_slice()));
        let m = sys.mass_matrix(q[1]);
        let m_g = m * g.fixed_view::<2, 2>(2, 0);
        prop_assert!((m_g - Matrix2::identity()).amax() < 1e-13);
        prop_assert!(g.fixed_view::<2, 2>(0, 0).iter().all(|v| v.to_bits() == 0));
        let rhs = -(sys.coriolis(&q, &qd) + sys.viscous_friction()) * qd - sys.static_friction(&qd);
        let qdd = Vector2::new(f[2], f[3]);
        prop_assert!((m * qdd - rhs).amax() < 1e-12 * (1.0 + rhs.amax()));
        prop_assert!(same(&[f[0], f[1]], qd.as_slice()));
    }

    /// The generic linearisation of the plant at an arbitrary state agrees with a second
    /// step size (a consistency check of the difference scheme away from rest).
    #[test]
    fn linearise_is_step_consistent(q in vec2(PI), qd in vec2(2.0), u in vec2(5.0)) {
        let sys = Manipulator::paper();
        let x = state(q, qd);
        let (a1, b1) = linearise(&sys, &x, &u, 1e-4).expect("h > 0");
        let (a2, b2) = linearise(&sys, &x, &u, 1e-5).expect("h > 0");
        let scale = 1.0 + a1.amax();
        prop_assert!((a1 - a2).amax() < 1e-6 * scale);
        prop_assert!((b1 - b2).amax() < 1e-6 * (1.0 + b1.amax()));
        // B = g(x) exactly up to round-off, since xdot is affine in u.
        prop_assert!((b2 - sys.g(&x)).amax() < 1e-8);
    }
}
