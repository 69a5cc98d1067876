//! Metric definitions of SPEC §7 against hand-computed samples.

use sim::MetricsRecorder;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

#[test]
fn metrics_match_hand_computed_values() {
    let mut r = MetricsRecorder::new(1, 8);
    // t, e, ratio, u, theta, w
    let samples = [
        (0.0, 1.0, 0.2, 1.0, 1.0, 100.0),
        (1.0, 0.5, 1.2, 1.0, 1.0, 105.0),
        (2.0, 0.005, 0.5, 2.0, 1.0, 109.0),
        (3.0, 0.02, 0.1, 2.0, 1.0, 109.95),
        (4.0, 0.0005, 0.1, 0.0, 1.0, 110.0),
    ];
    for (k, (t, e, ratio, u, theta, w)) in samples.into_iter().enumerate() {
        r.push(t, &[e], &[ratio], &[u], Some(theta), &[w]);
        r.push_wdot(t, 5.0 - k as f64);
    }
    let m = r.finish(true);
    assert!(close(m.t_end, 4.0));
    // |W(T) − W(0)| = 10; threshold 0.1: distances 10, 5, 1, 0.05, 0 -> from t = 3.
    assert!(close(m.weight_change_norm, 10.0));
    assert_eq!(m.convergence_time, Some(3.0));
    // Paper reading, 0.01 |W(T)| = 1.1: from t = 2 (the distance 1 < 1.1).
    assert_eq!(m.convergence_time_paper, Some(2.0));
    // Mean |Ẇ| over t >= T − 1 = 3: (2 + 1) / 2.
    assert!(close(m.wdot_norm_last_1s.unwrap_or(f64::NAN), 1.5));
    assert_eq!(m.max_funnel_ratio, vec![1.2]);
    assert_eq!(m.max_funnel_ratio_after_10s, None);
    assert_eq!(m.first_violation_time, Some(1.0));
    // |e| < 1e-2 from t = 4 on (t = 3 has 0.02); |e| < 1e-3 from t = 4 on.
    assert_eq!(m.settling.below_1e_2, Some(4.0));
    assert_eq!(m.settling.below_1e_3, Some(4.0));
    // RMS over the last 20 s (all samples).
    let mean_e2 = (1.0 + 0.25 + 0.005f64.powi(2) + 0.02f64.powi(2) + 0.0005f64.powi(2)) / 5.0;
    assert!(close(m.rms_error_last_20s, mean_e2.sqrt()));
    // Trapezoid of u² = [1, 1, 4, 4, 0]: 1 + 2.5 + 4 + 2 = 9.5; of theta = 1: 4.
    assert!(close(m.control_energy, 9.5));
    assert!(close(m.cost_integral.unwrap_or(f64::NAN), 4.0));
    // A fixed policy has no weight metrics.
    let f = r.finish(false);
    assert_eq!((f.convergence_time, f.wdot_norm_last_1s), (None, None));
}

#[test]
fn windows_undefined_costs_and_unsettled_errors() {
    let mut r = MetricsRecorder::new(2, 64);
    for k in 0..=30 {
        let t = f64::from(k);
        let e = if k == 30 { 0.5 } else { 1e-4 };
        let theta = (k != 12).then_some(2.0);
        r.push(
            t,
            &[e, 0.0],
            &[0.5 + t / 100.0, 0.1],
            &[0.0],
            theta,
            &[1.0, 2.0],
        );
    }
    let m = r.finish(true);
    // The last sample is not settled: null.
    assert_eq!(m.settling.below_1e_2, None);
    // Undefined once -> null integral.
    assert_eq!(m.cost_integral, None);
    // No weight change: no convergence time (threshold 0); paper reading: from the start.
    assert_eq!(m.convergence_time, None);
    assert_eq!(m.convergence_time_paper, Some(0.0));
    // After 10 s the maximum is at t = 30.
    let after = m.max_funnel_ratio_after_10s.unwrap_or_default();
    assert!(close(after[0], 0.8) && close(after[1], 0.1));
    // RMS over t >= 10: 20 samples of 1e-8 and one of 0.25, over 21 samples.
    let rms = ((20.0 * 1e-8 + 0.25) / 21.0f64).sqrt();
    assert!(close(m.rms_error_last_20s, rms));
}

/// Issue 14 item 18: `feedback_energy = ∫ μᵀμ dt`, trapezoid: μ = [t, 1] on [0, 2] gives
/// ∫ (t² + 1) dt = 8/3 + 2 exactly up to the trapezoid's error (h²/12 · 2 · 2 = h²/3 for t²).
#[test]
fn feedback_energy_integrates_mu_squared() {
    let mut r = MetricsRecorder::new(0, 2001);
    let h = 1e-3;
    for k in 0..=2000 {
        let t = f64::from(k) * h;
        r.push(t, &[0.0], &[0.0], &[5.0, 5.0], Some(0.0), &[]);
        r.push_feedback(t, &[t, 1.0]);
    }
    let m = r.finish(false);
    let exact = 8.0 / 3.0 + 2.0 + h * h / 3.0;
    assert!(
        (m.feedback_energy - exact).abs() < 1e-12,
        "{}",
        m.feedback_energy
    );
    assert!(
        (m.control_energy - 100.0).abs() < 1e-9,
        "{}",
        m.control_energy
    );
}

/// The metric windows are settings (issue 12: no paper constants in `sim`): the same samples
/// as above with the funnel-ratio window from t = 2 s and an RMS window of the last 1.5 s.
#[test]
fn the_metric_windows_are_settings() {
    let settings = sim::MetricsSettings {
        funnel_ratio_after: 2.0,
        rms_window: 1.5,
        ..sim::MetricsSettings::default()
    };
    let mut r = MetricsRecorder::with_settings(1, 8, &settings);
    for (t, e, ratio) in [
        (0.0, 1.0, 0.2),
        (1.0, 0.5, 1.2),
        (2.0, 0.005, 0.5),
        (3.0, 0.02, 0.1),
        (4.0, 0.0005, 0.1),
    ] {
        r.push(t, &[e], &[ratio], &[0.0], Some(1.0), &[0.0]);
    }
    let m = r.finish(true);
    // max over t >= 2 of [0.5, 0.1, 0.1].
    assert_eq!(m.max_funnel_ratio_after_10s, Some(vec![0.5]));
    // RMS over t >= 4 - 1.5 = 2.5: samples at 3 and 4.
    let mean_e2 = (0.02f64.powi(2) + 0.0005f64.powi(2)) / 2.0;
    assert!(close(m.rms_error_last_20s, mean_e2.sqrt()));
    let bad = sim::MetricsSettings {
        converged_wdot: 0.0,
        ..sim::MetricsSettings::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(sim::Error::InvalidSetting { ref name, .. }) if name == "metrics.converged_wdot"
    ));
}
