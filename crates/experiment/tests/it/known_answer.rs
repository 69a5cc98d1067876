//! Known answers (SPEC §8), the three cases of the `known-lqr` suite through the public
//! harness (`sim::known_answer`: the learned controller under `sim::simulate`): the law
//! learns the CARE value in the Reevaluated reading, and the Frozen reading converges to the
//! least-squares solution of the recorded (old-policy) Bellman equations instead — both
//! measured here.

use critic::law::RK4_REAL_STABILITY_BOUND;
use critic::Replay;
use experiment::known::KnownAnswerCase;
use nalgebra::{DMatrix, DVector};
use sim::known_answer::{KnownAnswerReport, KnownAnswerSettings};
use sim::Error;

fn run(case: KnownAnswerCase, replay: Replay, horizon: Option<f64>) -> KnownAnswerReport {
    let mut settings = case.settings(replay);
    if let Some(h) = horizon {
        settings.horizon = h;
    }
    case.run(&settings).expect("run")
}

fn common_checks(r: &KnownAnswerReport, n: usize) {
    assert_eq!(r.w_star.len(), n);
    assert_eq!(r.final_weights.len(), n);
    assert!(
        r.care_residual <= 1e-12,
        "CARE residual {:e}",
        r.care_residual
    );
    assert!(r.max_stiffness <= RK4_REAL_STABILITY_BOUND);
    assert!(r.stored > 0);
    let (t0, w0) = &r.samples[0];
    assert!(t0.abs() <= 0.0 && w0.iter().all(|w| w.abs() <= 0.0));
    let (t_end, w_end) = r.samples.last().expect("samples");
    assert!((t_end - r.horizon).abs() <= 1e-9);
    assert_eq!(w_end, &r.final_weights);
}

/// `min_W Σ (Θ_l + Wᵀ Y_l)²` from the recorded slots, by SVD, independently of the buffer's
/// incremental `S`, `b` (minimum norm).
fn least_squares_of_recorded_equations(r: &KnownAnswerReport) -> DVector<f64> {
    let n = r.w_star.len();
    let rows = DMatrix::from_fn(r.recorded_rows.len(), n, |l, i| r.recorded_rows[l][i]);
    let rhs = -DVector::from_column_slice(&r.recorded_thetas);
    rows.svd(true, true)
        .solve(&rhs, 1e-12 * n as f64)
        .expect("least squares")
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let a = DVector::from_column_slice(a);
    let b = DVector::from_column_slice(b);
    (&a - &b).norm() / b.norm()
}

// ---- Reevaluated: reaches W* ----

#[test]
fn f16_reevaluated_reaches_w_star() {
    let r = run(KnownAnswerCase::F16, Replay::Reevaluated, None);
    common_checks(&r, 6);
    // W* = [P11, 2P12, 2P13, P22, 2P23, P33] of the python-control P (tests/care.rs).
    let expect = [
        1.424_521_798_799_549_5,
        2.0 * 1.168_192_555_601_589_5,
        2.0 * -0.135_231_680_463_637_37,
        1.434_940_240_752_023,
        2.0 * -0.150_102_562_164_255_3,
        0.432_927_948_573_082_8,
    ];
    assert!(rel(&r.w_star, &expect) <= 1e-12);
    assert_eq!(r.rank_b, 6);
    assert!(r.rel_error <= 1e-6, "rel error {:e}", r.rel_error);
    assert!(r.hjb_residual_rms <= 1e-6, "{:e}", r.hjb_residual_rms);
}

#[test]
fn tracking_reevaluated_reaches_w_star() {
    let r = run(KnownAnswerCase::Tracking, Replay::Reevaluated, None);
    common_checks(&r, 3);
    // SPEC §8: P_ee = [[1.37841, 0.41421], [0.41421, 0.68179]] → W* = [P11, 2P12, P22].
    assert!(rel(&r.w_star, &[1.37841, 0.82842, 0.68179]) <= 1e-5);
    assert!(r.rel_error <= 1e-6, "rel error {:e}", r.rel_error);
    // In fact at round-off (measured 7e-15).
    assert!(r.rel_error <= 1e-12, "rel error {:e}", r.rel_error);
}

/// Full quadratic basis in eta = [e; x_r]: the x_r terms go to 0 and the structural null
/// direction x_r1² + x_r2² (Y ≡ 0 on a rotation) keeps its initial weight 0.
#[test]
fn tracking_full_basis_reevaluated_reaches_w_star_and_keeps_the_null_direction() {
    let r = run(KnownAnswerCase::TrackingFull, Replay::Reevaluated, None);
    common_checks(&r, 10);
    assert_eq!(r.rank_b, 9, "rank 9 of 10: x_r1² + x_r2² is invisible");
    assert!(r.rel_error <= 1e-6, "rel error {:e}", r.rel_error);
    // Basis order [e1², e1e2, e1xr1, e1xr2, e2², e2xr1, e2xr2, xr1², xr1xr2, xr2²].
    for (t, w) in &r.samples {
        assert!(
            (w[7] + w[9]).abs() <= 1e-12,
            "null component at t = {t}: {}",
            w[7] + w[9]
        );
    }
    for k in [2, 3, 5, 6, 7, 8, 9] {
        assert!(
            r.final_weights[k].abs() <= 1e-6,
            "x_r term {k}: {}",
            r.final_weights[k]
        );
    }
}

// ---- Frozen: converges to −S⁻¹b of the recorded rows, not to W* ----

fn check_frozen_fixed_point(r: &KnownAnswerReport, gap_max: f64) -> f64 {
    let wf = r.frozen_fixed_point.as_ref().expect("fixed point");
    // Independent: least squares of the recorded Bellman equations from the slots.
    let ls = least_squares_of_recorded_equations(r);
    assert!(
        rel(wf, ls.as_slice()) <= 1e-8,
        "−S⁺b vs slot least squares {:e}",
        rel(wf, ls.as_slice())
    );
    let gap = r.frozen_fixed_point_gap.expect("gap");
    assert!(gap <= gap_max, "final W vs W_f: {gap:e}");
    assert!((rel(&r.final_weights, wf) - gap).abs() <= 1e-12);
    r.frozen_fixed_point_rel_error.expect("distance")
}

#[test]
fn f16_frozen_converges_to_the_recorded_fixed_point_not_w_star() {
    // Frozen is cheap (one gemv per stage) but its S is less well conditioned (the rows are
    // those of the recording policies): a longer run lets W settle (gap 5e-8 at 150 s).
    let r = run(KnownAnswerCase::F16, Replay::Frozen, Some(150.0));
    common_checks(&r, 6);
    assert_eq!(r.frozen_s_rank, Some(6));
    let dist = check_frozen_fixed_point(&r, 1e-6);
    // Measured: |W_f − W*| / |W*| = 0.1216.
    assert!((0.05..0.3).contains(&dist), "distance of W_f to W*: {dist}");
    assert!((r.rel_error - dist).abs() <= 1e-5);
}

#[test]
fn tracking_frozen_converges_to_the_recorded_fixed_point_not_w_star() {
    let r = run(KnownAnswerCase::Tracking, Replay::Frozen, Some(40.0));
    common_checks(&r, 3);
    let dist = check_frozen_fixed_point(&r, 1e-10);
    // Measured: 0.0590.
    assert!((0.02..0.2).contains(&dist), "distance of W_f to W*: {dist}");
}

/// With the full basis the reference keeps `Y ≠ 0` (x_r terms) for ever, so the current-point
/// term never switches off and W does not settle at −S⁺b either.
#[test]
fn tracking_full_frozen_stays_away_from_both() {
    let r = run(KnownAnswerCase::TrackingFull, Replay::Frozen, None);
    common_checks(&r, 10);
    assert_eq!(r.frozen_s_rank, Some(9));
    let wf = r.frozen_fixed_point.as_ref().expect("fixed point");
    let ls = least_squares_of_recorded_equations(&r);
    assert!(rel(wf, ls.as_slice()) <= 1e-8);
    // Measured at 30 s: gap 1.5e-2, |W − W*|/|W*| = 6.2e-2.
    assert!(r.frozen_fixed_point_gap.expect("gap") > 1e-3);
    assert!(r.rel_error > 1e-2, "rel error {:e}", r.rel_error);
}

// ---- errors ----

#[test]
fn known_answer_settings_are_checked() {
    let f16 = |replay| KnownAnswerCase::F16.settings(replay);
    let bad_dt = KnownAnswerSettings {
        dt: 0.0,
        ..f16(Replay::Frozen)
    };
    let e = KnownAnswerCase::F16.run(&bad_dt).expect_err("dt");
    assert!(
        matches!(e, Error::InvalidSetting { ref name, .. } if name == "dt"),
        "{e}"
    );
    let bad_e0 = KnownAnswerSettings {
        e0: Some(vec![1.0, 2.0]),
        ..f16(Replay::Frozen)
    };
    let e = KnownAnswerCase::F16.run(&bad_e0).expect_err("e0");
    assert!(
        matches!(e, Error::DimensionMismatch { ref what, expected: 3, got: 2 } if what.contains("e0")),
        "{e}"
    );
    // The paper's k_c = 100 with dt = 10 ms: the step check stops the run at once.
    let big = KnownAnswerSettings {
        dt: 1e-2,
        ..f16(Replay::Reevaluated)
    };
    let e = KnownAnswerCase::F16.run(&big).expect_err("dt");
    assert!(
        matches!(e, Error::RunStopped { status, time, ref message }
            if status == sim::Status::StepTooLarge && time <= 0.0 && message.contains("dt = 0.01")),
        "{e}"
    );
}
