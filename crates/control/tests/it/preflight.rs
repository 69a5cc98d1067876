//! The pre-flight check of SPEC [R2].

use control::{preflight, ControllerSettings, CostSettings, PreflightKind};
use dynamics::{PaperReference, Reference};
use nalgebra::Vector4;

type Res = Result<(), Box<dyn std::error::Error>>;

fn x0() -> Vector4<f64> {
    Vector4::new(0.4, 1.1, 0.0, 0.0)
}

fn funnels(
    s: &ControllerSettings,
) -> Result<(ppf::Funnel<4>, ppf::Funnel<4>), Box<dyn std::error::Error>> {
    let CostSettings::Prescribed(p) = &s.cost else {
        unreachable!("prescribed settings")
    };
    Ok((
        p.error_funnel::<4>()?,
        p.reference_funnel::<4>()?.ok_or("a reference funnel")?,
    ))
}

#[test]
fn paper_pp_reference_leaves_its_barrier_at_30_566_s_index_3() -> Res {
    let (ef, rf) = funnels(&ControllerSettings::paper_pp())?;
    let p = preflight(|t| PaperReference.x_r(t), &x0(), &ef, Some(&rf), 100.0)?;
    assert!(!p.feasible);
    let f = p.failure.ok_or("a failure")?;
    assert_eq!(f.kind, PreflightKind::ReferenceBarrier);
    assert_eq!(f.index, 3);
    assert!((f.time_s - 30.566).abs() < 1e-3, "{}", f.time_s);
    assert!(f.ratio >= 1.0 && f.ratio < 1.0 + 1e-6);
    // Initial error inside: |e1(0)| = 0.1 against 0.2 * 60π/180.
    assert!((p.initial_error_ratio[0] - 0.1 / (0.2 * control::PAPER_RHO_0)).abs() < 1e-12);
    let text = serde_json::to_string(&f)?;
    assert!(text.contains("\"kind\":\"reference_barrier\""), "{text}");
    Ok(())
}

#[test]
fn working_pp_is_feasible() -> Res {
    let (ef, rf) = funnels(&ControllerSettings::pp())?;
    let p = preflight(|t| PaperReference.x_r(t), &x0(), &ef, Some(&rf), 100.0)?;
    assert!(p.feasible, "{p:?}");
    assert!(p.failure.is_none());
    // max |x_r| = 1 against 10 rho_0 = 10.47.
    let m = p.reference_min_margin.ok_or("margin")?;
    assert!(
        (m - (1.0 - 1.0 / (10.0 * control::PAPER_RHO_0))).abs() < 1e-6,
        "{m}"
    );
    Ok(())
}

#[test]
fn initial_error_outside_the_funnel_is_reported_first() -> Res {
    let (ef, rf) = funnels(&ControllerSettings::paper_pp())?;
    let far = Vector4::new(0.5 + 0.3, 1.0, 0.0, 0.0); // |e1| = 0.3 > 0.2 rho_0
    let p = preflight(|t| PaperReference.x_r(t), &far, &ef, Some(&rf), 100.0)?;
    let f = p.failure.ok_or("a failure")?;
    assert_eq!(f.kind, PreflightKind::InitialError);
    assert_eq!(f.index, 1);
    assert!(f.time_s.abs() < 1e-15);
    assert!(matches!(
        preflight(|t| PaperReference.x_r(t), &far, &ef, None, f64::NAN),
        Err(control::Error::InvalidSetting { .. })
    ));
    Ok(())
}
