use experiment::paper::*;

/// The values the paper's suites ran with when these settings were `sim`'s.
#[test]
fn the_paper_settings_are_spec_5_with_the_pp_funnel_and_the_loose_barrier() {
    let s = sim_settings();
    assert_eq!(
        (s.dt, s.horizon, s.trace_period, s.divergence_limit),
        (1e-3, 100.0, 0.01, 1e8)
    );
    let rho_0 = 60.0 * std::f64::consts::PI / 180.0;
    let f = s.metrics_funnel.as_ref().expect("a metrics funnel");
    let at_0 = f.bounds(0.0);
    for (b, alpha) in at_0.iter().zip([0.20, 0.25, 0.25, 0.25]) {
        assert!((b - alpha * rho_0).abs() < 1e-15, "{b}");
    }
    let r = s
        .preflight_reference_funnel
        .as_ref()
        .expect("a reference funnel");
    for t in [0.0, 50.0] {
        assert!(r.bounds(t).iter().all(|b| (b - 10.0 * rho_0).abs() < 1e-14));
    }
    assert!(s.comparison_cost.is_none() && s.measurement_noise.is_none());
}
