//! The public known-answer harness (SPEC §8) on users' own systems and bases: it reaches the
//! CARE answer, refuses what it cannot answer with a clear error, and shows why `W0` must be
//! admissible.

use critic::law::RK4_REAL_STABILITY_BOUND;
use critic::{LawSettings, PolynomialBasis};
use dynamics::{LinearReference, LinearSystem};
use nalgebra::{matrix, vector, SMatrix};
use sim::known_answer::{run_known_answer, KnownAnswerSettings, LinearQuadratic, Resets};
use sim::Error;

/// A 2-state, 2-input plant regulated to 0; `A` is Hurwitz, so the open loop `mu = 0` is an
/// admissible policy.
fn two_input() -> LinearQuadratic<2, 2> {
    let plant = LinearSystem::new(matrix![-0.5, 2.0; -1.0, -0.3], matrix![1.0, 0.0; 0.5, 1.0])
        .expect("plant");
    LinearQuadratic::regulation(plant, vec![2.0, 1.0], vec![1.0, 0.5]).expect("problem")
}

fn settings() -> KnownAnswerSettings {
    KnownAnswerSettings {
        horizon: 20.0,
        e0: Some(vec![0.5, -0.5]),
        ..KnownAnswerSettings::default()
    }
}

/// `W0` the value of the open loop (admissible, and a value: not far from `W*`).
fn open_loop_start() -> KnownAnswerSettings {
    let basis = PolynomialBasis::<4>::quadratic_in(&[0, 1]).expect("basis");
    let w0 = two_input()
        .admissible_weights(&basis, &SMatrix::zeros())
        .expect("W0");
    KnownAnswerSettings {
        initial_weights: Some(w0),
        ..settings()
    }
}

#[test]
fn a_users_own_two_input_system_reaches_the_care_answer() {
    let problem = two_input();
    let basis = PolynomialBasis::<4>::quadratic_in(&[0, 1]).expect("basis");
    let r = run_known_answer(&problem, basis, &open_loop_start()).expect("run");
    let p = problem.care().expect("care").p;
    // W* = [P11, 2 P12, P22] on [e1², e1e2, e2²].
    let expect = [p[(0, 0)], 2.0 * p[(0, 1)], p[(1, 1)]];
    for (w, e) in r.w_star.iter().zip(expect) {
        assert!((w - e).abs() <= 1e-10 * e.abs().max(1.0), "{w} vs {e}");
    }
    assert_eq!(r.resets, 3, "the polarisation set of R^2");
    assert_eq!(r.steps, 20_000);
    assert!(r.max_stiffness <= RK4_REAL_STABILITY_BOUND);
    assert!(r.rel_error <= 1e-6, "rel error {:e}", r.rel_error);
    assert!(r.hjb_residual_rms <= 1e-6, "{:e}", r.hjb_residual_rms);
    let (t0, w0) = &r.samples[0];
    assert!(t0.abs() <= 0.0);
    assert_eq!(Some(w0), open_loop_start().initial_weights.as_ref());
    let (t_end, w_end) = r.samples.last().expect("samples");
    assert!((t_end - 20.0).abs() <= 1e-9);
    assert_eq!(w_end, &r.final_weights);
    assert_eq!(
        r.samples.len(),
        201,
        "every 0.1 s, segment starts not repeated"
    );
}

/// `W0 = 0` is the value 0, not the value of the open loop: on this plant the first
/// current-point updates (along one regressor direction) leave the admissible set, the state
/// grows, and the step check stops the run. The value of the open loop as `W0` does not.
#[test]
fn from_w0_zero_the_transient_leaves_the_admissible_set_here() {
    let basis = PolynomialBasis::<4>::quadratic_in(&[0, 1]).expect("basis");
    let e = run_known_answer(&two_input(), basis, &settings()).expect_err("W0 = 0");
    assert!(
        matches!(e, Error::RunStopped { status, .. } if status == sim::Status::StepTooLarge),
        "{e}"
    );
}

#[test]
fn an_inadmissible_gain_is_refused() {
    // mu = −K e with K = −5 I destabilises: A − BK is not Hurwitz.
    let k = SMatrix::<f64, 2, 2>::identity() * -5.0;
    let e = two_input().policy_value(&k).expect_err("not admissible");
    assert!(
        matches!(e, Error::InvalidSetting { ref name, value, .. } if name == "gain" && value > 0.0),
        "{e}"
    );
}

#[test]
fn a_w0_of_the_wrong_length_is_refused() {
    let basis = PolynomialBasis::<4>::quadratic_in(&[0, 1]).expect("basis");
    let s = KnownAnswerSettings {
        initial_weights: Some(vec![0.0; 2]),
        ..settings()
    };
    let e = run_known_answer(&two_input(), basis, &s).expect_err("W0 of 2 for 3 features");
    assert!(
        matches!(e, Error::DimensionMismatch { ref what, expected: 3, got: 2 } if what.contains("initial_weights")),
        "{e}"
    );
}

#[test]
fn a_basis_that_cannot_express_the_value_is_refused() {
    // [e1²] alone cannot express P11 e1² + 2 P12 e1e2 + P22 e2².
    let basis = PolynomialBasis::<4>::quadratic_in(&[0]).expect("basis");
    let e = run_known_answer(&two_input(), basis, &settings()).expect_err("not representable");
    assert!(
        matches!(
            e,
            Error::Critic(critic::Error::NotRepresentable { features: 1, .. })
        ),
        "{e}"
    );
    assert!(e.to_string().contains("not exactly representable"), "{e}");
}

#[test]
fn a_reference_the_plant_cannot_follow_is_refused() {
    // B = [1, 0]ᵀ cannot supply (H − A) x_r = [0, x_r2]: the value is not eᵀPe.
    let plant = LinearSystem::new(matrix![0.0, 1.0; -1.0, -1.0], matrix![1.0; 0.0]).expect("plant");
    let reference =
        LinearReference::new(matrix![0.0, 1.0; -1.0, 0.0], vector![1.0, 0.0]).expect("ref");
    let e = LinearQuadratic::tracking(plant, reference, vec![1.0, 1.0], vec![1.0])
        .expect_err("unreachable reference");
    assert!(
        matches!(e, Error::InvalidSetting { ref name, .. } if name == "reference"),
        "{e}"
    );
}

#[test]
fn bad_settings_are_refused_naming_the_setting() {
    let basis = || PolynomialBasis::<4>::quadratic_in(&[0, 1]).expect("basis");
    let bad_dt = KnownAnswerSettings {
        dt: 0.0,
        ..settings()
    };
    let e = run_known_answer(&two_input(), basis(), &bad_dt).expect_err("dt");
    assert!(
        matches!(e, Error::InvalidSetting { ref name, .. } if name == "dt"),
        "{e}"
    );
    let bad_e0 = KnownAnswerSettings {
        e0: Some(vec![1.0, 2.0, 3.0]),
        ..settings()
    };
    let e = run_known_answer(&two_input(), basis(), &bad_e0).expect_err("e0");
    assert!(
        matches!(e, Error::DimensionMismatch { ref what, expected: 2, got: 3 } if what.contains("e0")),
        "{e}"
    );
    let bad_q = LinearQuadratic::regulation(*two_input().plant(), vec![1.0, -1.0], vec![1.0, 1.0])
        .expect_err("q");
    assert!(
        matches!(bad_q, Error::InvalidSetting { ref name, .. } if name == "q[2]"),
        "{bad_q}"
    );
    // The paper's k_c = 100 with dt = 10 ms: the step check stops the run at once.
    let big = KnownAnswerSettings {
        dt: 1e-2,
        ..open_loop_start()
    };
    let e = run_known_answer(&two_input(), basis(), &big).expect_err("dt too large");
    assert!(
        matches!(e, Error::RunStopped { status, ref message, .. }
            if status == sim::Status::StepTooLarge && message.contains("dt = 0.01") && message.contains("t = 0.0000 s")),
        "{e}"
    );
}

/// `xdot = x + u`, `Q = R = 1`: the Riccati equation `P² − 2P − 1 = 0` has the stabilising
/// root `1 + √2` (closed loop `1 − P = −√2`) and the non-stabilising `1 − √2`. The law solves
/// the HJB equation: from the inadmissible `W0 = 0` (policy `mu = 0`, the open loop, unstable)
/// it converges to the non-stabilising root, from the admissible `W0 = 2` to `W*`.
#[test]
fn an_inadmissible_w0_converges_to_the_other_riccati_root() {
    let plant = LinearSystem::new(matrix![1.0], matrix![1.0]).expect("plant");
    let problem = LinearQuadratic::regulation(plant, vec![1.0], vec![1.0]).expect("problem");
    let run = |w0: f64, e0: f64, horizon: f64| {
        let s = KnownAnswerSettings {
            law: LawSettings {
                k_c: 10.0,
                ..LawSettings::default()
            },
            initial_weights: Some(vec![w0]),
            e0: Some(vec![e0]),
            horizon,
            resets: Resets {
                period: 0.0,
                ..Resets::default()
            },
            ..KnownAnswerSettings::default()
        };
        let basis = PolynomialBasis::<2>::quadratic_in(&[0]).expect("basis");
        run_known_answer(&problem, basis, &s).expect("run")
    };
    let root2 = std::f64::consts::SQRT_2;
    let bad = run(0.0, 0.1, 2.0);
    assert!((bad.w_star[0] - (1.0 + root2)).abs() <= 1e-12);
    let w = bad.final_weights[0];
    assert!((w - (1.0 - root2)).abs() <= 1e-6, "W(T) = {w}");
    assert!(
        bad.hjb_residual_rms <= 1e-6,
        "an HJB solution: {:e}",
        bad.hjb_residual_rms
    );
    assert!(bad.rel_error > 0.9, "not W*: {:e}", bad.rel_error);
    let good = run(2.0, 1.0, 10.0);
    assert!(good.rel_error <= 1e-6, "from W0 = 2: {:e}", good.rel_error);
    println!(
        "inadmissible: W(T) = {w}, admissible: rel {:e}",
        good.rel_error
    );
}
