//! Settings: named configurations, serde round trip, validation errors.

use control::{ControllerSettings, CostSettings, Error, InitialWeights, ReferencePpf};

type Res = Result<(), Box<dyn std::error::Error>>;

#[test]
fn named_configurations_are_what_the_spec_says() {
    let d = ControllerSettings::paper_otcp();
    assert!(matches!(d.cost, CostSettings::Quadratic { ref q } if q == &vec![8.0; 4]));
    assert_eq!(d.r, vec![1.0; 2]);
    assert!((d.law.k_c - 100.0).abs() < 1e-12 && (d.law.k_e - 10.0).abs() < 1e-12);
    assert_eq!(d.buffer.capacity, 25);
    assert_eq!(d.buffer.replay, critic::Replay::Frozen);
    assert!((d.buffer.record_period - 0.01).abs() < 1e-15);
    assert_eq!(d.initial_weights, InitialWeights::Zero);

    let p = ControllerSettings::paper_pp();
    let CostSettings::Prescribed(pp) = &p.cost else {
        return;
    };
    assert_eq!(pp.alpha, vec![0.20, 0.25, 0.25, 0.25]);
    assert_eq!(pp.k, vec![1.0, 0.3, 1.0, 1.0]);
    assert_eq!(pp.reference_ppf, ReferencePpf::SameAsError);
    assert_eq!(p.buffer.replay, critic::Replay::Frozen);
    assert_eq!(p.initial_weights, InitialWeights::Zero);

    let o = ControllerSettings::otcp();
    assert_eq!(o.buffer.replay, critic::Replay::Reevaluated);
    assert_eq!(o.initial_weights, InitialWeights::Lqr { q: vec![8.0; 4] });

    let w = ControllerSettings::pp();
    assert_eq!(w.buffer.replay, critic::Replay::Reevaluated);
    assert!((w.law.k_c - 10.0).abs() < 1e-12 && (w.law.k_e - 1.0).abs() < 1e-12);
    let CostSettings::Prescribed(wp) = &w.cost else {
        panic!("pp is prescribed");
    };
    assert_eq!(
        wp.reference_ppf,
        ReferencePpf::Own(vec![
            ppf::PpfSpec::Constant {
                rho: control::PAPER_RHO_0
            };
            4
        ])
    );
}

#[test]
fn settings_round_trip_through_json() -> Res {
    for s in [
        ControllerSettings::paper_otcp(),
        ControllerSettings::paper_pp(),
        ControllerSettings::otcp(),
        ControllerSettings::pp(),
        ControllerSettings {
            initial_weights: InitialWeights::Given(vec![0.5; 23]),
            ..ControllerSettings::pp()
        },
    ] {
        let text = serde_json::to_string_pretty(&s)?;
        let back: ControllerSettings = serde_json::from_str(&text)?;
        assert_eq!(back, s, "{text}");
        s.validate::<4, 2>()?;
    }
    Ok(())
}

#[test]
fn unknown_fields_are_rejected() -> Res {
    let mut v = serde_json::to_value(ControllerSettings::pp())?;
    v["colour"] = serde_json::json!("blue");
    assert!(serde_json::from_value::<ControllerSettings>(v).is_err());
    let mut v = serde_json::to_value(ControllerSettings::pp())?;
    v["cost"]["gamma"] = serde_json::json!(1.0);
    assert!(serde_json::from_value::<ControllerSettings>(v).is_err());
    Ok(())
}

#[test]
fn validation_names_the_offending_setting() {
    let mut s = ControllerSettings::pp();
    s.r = vec![1.0];
    assert_eq!(
        s.validate::<4, 2>().err(),
        Some(Error::DimensionMismatch {
            what: "r (diagonal of R)".into(),
            field: Some(control::Field::key("r")),
            expected: 2,
            got: 1
        })
    );
    let mut s = ControllerSettings::pp();
    s.r = vec![1.0, -1.0];
    assert!(
        matches!(s.validate::<4, 2>(), Err(Error::InvalidSetting { name, .. }) if name == "r[2]")
    );
    let mut s = ControllerSettings::otcp();
    s.buffer.record_period = 0.0;
    assert!(
        matches!(s.validate::<4, 2>(), Err(Error::InvalidSetting { name, .. }) if name == "buffer.record_period")
    );
    let mut s = ControllerSettings::otcp();
    s.cost = CostSettings::Quadratic { q: vec![1.0; 3] };
    assert!(matches!(
        s.validate::<4, 2>(),
        Err(Error::DimensionMismatch {
            expected: 4,
            got: 3,
            ..
        })
    ));
    let mut s = ControllerSettings::otcp();
    s.initial_weights = InitialWeights::Lqr {
        q: vec![1.0, f64::NAN, 1.0, 1.0],
    };
    assert!(matches!(
        s.validate::<4, 2>(),
        Err(Error::InvalidSetting { .. })
    ));
    let mut s = ControllerSettings::pp();
    if let CostSettings::Prescribed(p) = &mut s.cost {
        p.alpha[1] = -0.1;
    }
    assert!(matches!(s.validate::<4, 2>(), Err(Error::Ppf(_))));
    let mut s = ControllerSettings::pp();
    if let CostSettings::Prescribed(p) = &mut s.cost {
        p.rho[0] = ppf::PpfSpec::Exponential {
            rho_0: 0.1,
            rho_inf: 0.2,
            l: 0.1,
        };
    }
    assert!(matches!(s.validate::<4, 2>(), Err(Error::Ppf(_))));
}

/// A prescribed cost without a reference barrier (`reference_ppf = "none"`): the cost has the
/// error funnel only, `beta` and `h` are not read, and the choice round-trips through JSON.
#[test]
fn a_prescribed_cost_can_have_no_reference_barrier() -> Res {
    let mut s = ControllerSettings::pp();
    let CostSettings::Prescribed(p) = &mut s.cost else {
        return Err("pp is prescribed".into());
    };
    p.reference_ppf = ReferencePpf::None;
    p.beta = vec![];
    p.h = vec![];
    let valid = s.validate::<4, 2>()?;
    assert!(valid.cost().error_funnel().is_some());
    assert!(valid.cost().reference_funnel().is_none());
    let json = serde_json::to_string(&s)?;
    assert!(json.contains("\"reference_ppf\":\"none\""), "{json}");
    let back: ControllerSettings = serde_json::from_str(&json)?;
    assert_eq!(back, s);
    Ok(())
}

/// The constructors for a plant of one's own (here 2 states, 1 input): the working defaults
/// of SPEC §10's `pp` that do not depend on the robot, and a funnel without a reference
/// barrier; sizes are checked against `N` and `M` when validated.
#[test]
fn a_prescribed_controller_for_any_plant_has_the_working_defaults() -> Res {
    let rho = ppf::PpfSpec::Exponential {
        rho_0: 1.0,
        rho_inf: 0.05,
        l: 0.5,
    };
    let cost = control::PrescribedSettings::funnel(vec![rho; 2], vec![0.6, 2.0], vec![1.0, 0.1]);
    let s = ControllerSettings::prescribed(cost, vec![1.0]);
    assert!((s.law.k_c - 10.0).abs() < 1e-12 && (s.law.k_e - 1.0).abs() < 1e-12);
    assert_eq!(s.law.gamma, ControllerSettings::pp().law.gamma);
    assert_eq!(s.buffer, ControllerSettings::pp().buffer);
    assert_eq!(
        s.initial_weights,
        InitialWeights::LqrPp { design_time: 0.0 }
    );
    let valid = s.validate::<2, 1>()?;
    let funnel = valid.cost().error_funnel().ok_or("an error funnel")?;
    assert!((funnel.bound(0, 0.0) - 0.6).abs() < 1e-15);
    assert!((funnel.bound(1, 0.0) - 2.0).abs() < 1e-15);
    assert!(valid.cost().reference_funnel().is_none());
    // One input weight for a plant with two inputs: refused, naming the setting.
    match s.validate::<2, 2>() {
        Err(Error::DimensionMismatch {
            what,
            expected,
            got,
            ..
        }) => {
            assert!(what.contains('r'), "{what}");
            assert_eq!((expected, got), (2, 1));
        }
        other => return Err(format!("expected a dimension mismatch, got {other:?}").into()),
    }
    Ok(())
}
