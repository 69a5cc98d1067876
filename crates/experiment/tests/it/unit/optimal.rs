use control::OptimalSettings;
use experiment::optimal::*;

#[test]
fn gap_and_gain_follow_their_definitions() {
    let mut m = crate::unit::record::sample();
    m.metrics.status = sim::Status::Completed;
    m.metrics.comparison_cost_integral = Some(1.1);
    m.initial_policy_check
        .as_mut()
        .expect("a learning run")
        .comparison_cost_integral = Some(1.3);
    let (gap, gain) = gap_and_gain(&m, Some(1.0));
    assert!((gap.expect("gap") - 0.1).abs() < 1e-12);
    assert!((gain.expect("gain") - (0.2 / 0.3)).abs() < 1e-12);
    // Without J*, or for a run that did not complete, or one that does not learn: null.
    assert_eq!(gap_and_gain(&m, None), (None, None));
    let mut crossed = m.clone();
    crossed.metrics.status = sim::Status::BarrierCrossed;
    crossed.metrics.comparison_cost_integral = Some(0.2);
    assert_eq!(gap_and_gain(&crossed, Some(1.0)), (None, None));
    let mut fixed = m;
    fixed.metrics.comparison_cost_integral = Some(1.2);
    fixed.initial_policy_check = None;
    let (gap, gain) = gap_and_gain(&fixed, Some(1.0));
    assert!((gap.expect("gap") - 0.2).abs() < 1e-12 && gain.is_none());
}

#[test]
fn refinement_levels_are_checked() {
    assert!(Refinement::reproduce().validate(100.0).is_ok());
    assert!(Refinement { levels: vec![] }.validate(100.0).is_err());
    let long = Refinement {
        levels: vec![OptimalSettings {
            horizon: 100.0,
            ..OptimalSettings::default()
        }],
    };
    assert!(long.validate(100.0).is_err());
}
