//! `SimSettings::t0`: a run split into two segments at `t0` (the second from the first's final
//! state) is the run in one piece, to round-off (the step times `t0 + i dt` and `(s + i) dt`
//! differ in the last bits), and the pre-flight and the trace are at the absolute times.

use control::{Controller, ControllerSettings, CostSettings, Fixed, InitialWeights};
use critic::PolynomialBasis;
use dynamics::{LinearReference, LinearSystem};
use nalgebra::{matrix, vector, SVector};
use ppf::{ConstantPpf, Funnel};
use sim::{simulate, SimSettings};

type Res = Result<(), Box<dyn std::error::Error>>;

#[test]
fn two_segments_are_the_run_in_one_piece() -> Res {
    let plant = LinearSystem::new(matrix![0.0, 1.0; -2.0, -0.5], matrix![0.0; 1.0])?;
    // x_r = [sin t, cos t]: the reference must go on in the second segment.
    let reference = LinearReference::new(matrix![0.0, 1.0; -1.0, 0.0], vector![0.0, 1.0])?;
    let settings = ControllerSettings {
        cost: CostSettings::Quadratic { q: vec![1.0, 1.0] },
        r: vec![1.0],
        initial_weights: InitialWeights::Given(vec![1.5, 0.5, 1.0]),
        ..ControllerSettings::otcp()
    };
    let basis = PolynomialBasis::<4>::quadratic_in(&[0, 1])?;
    let mut cl = Fixed(Controller::with_initial_weights(
        plant, reference, basis, &settings,
    )?);
    let funnel = Funnel::uniform([10.0; 2], ConstantPpf::new(1.0)?.into())?;
    let base = SimSettings::new().with_metrics_funnel(Some(funnel));
    let x0 = vector![0.5, 1.0];
    let whole = simulate(&plant, &mut cl, &x0, &base.clone().with_horizon(2.0), ())?;
    let first = simulate(&plant, &mut cl, &x0, &base.clone().with_horizon(1.0), ())?;
    let mid = SVector::<f64, 2>::from_column_slice(&first.final_state);
    let second = simulate(
        &plant,
        &mut cl,
        &mid,
        &base.clone().with_start_time(1.0).with_horizon(1.0),
        (),
    )?;
    assert_eq!(second.metrics.steps, 1000);
    assert!((second.metrics.t_end_s - 2.0).abs() <= 1e-12);
    assert!((second.trace[0].t - 1.0).abs() <= 1e-15);
    assert_eq!(second.trace[0].x, first.final_state);
    // e(t0) is checked against x_r(t0), not x_r(0).
    let ratio = &second
        .preflight
        .as_ref()
        .expect("preflight")
        .initial_error_ratio;
    let e_mid = mid - vector![1.0_f64.sin(), 1.0_f64.cos()];
    assert!((ratio[0] - e_mid[0].abs() / 10.0).abs() <= 1e-12);
    for (a, b) in whole.final_state.iter().zip(&second.final_state) {
        assert!((a - b).abs() <= 1e-12, "{a} vs {b}");
    }
    // Rows at the same times carry the same state.
    let row = whole
        .trace
        .iter()
        .find(|r| (r.t - 1.5).abs() <= 1e-9)
        .expect("row at 1.5 s");
    let row2 = second
        .trace
        .iter()
        .find(|r| (r.t - 1.5).abs() <= 1e-9)
        .expect("row at 1.5 s");
    for (a, b) in row.x.iter().zip(&row2.x) {
        assert!((a - b).abs() <= 1e-12, "{a} vs {b}");
    }
    Ok(())
}

#[test]
fn a_non_finite_start_time_is_refused() {
    let e = SimSettings::<1>::new()
        .with_start_time(f64::NAN)
        .validate()
        .expect_err("t0");
    assert!(
        matches!(e, sim::Error::InvalidSetting { ref name, .. } if name == "t0"),
        "{e}"
    );
}
