//! The model-free PPC baseline (SPEC §11) in closed loop: its position funnel holds on the
//! nominal plant and on plants with all seven parameters off by ±50 %, with the controller
//! built on the nominal model (which it never reads), and a law that is undefined ends the run
//! with its funnel, joint, time, value and bound.

use crate::paper_settings;

use control::{ControllerSettings, LowComplexityPpc, PpcSettings, RunningCost};
use dynamics::{Manipulator, ManipulatorParams, PaperReference};
use nalgebra::Vector4;
use sim::{simulate, FailureKind, Outcome, Status};

type Res = Result<(), Box<dyn std::error::Error>>;

fn pp_cost() -> Result<RunningCost<4, 2>, control::Error> {
    Ok(ControllerSettings::pp().validate::<4, 2>()?.cost().clone())
}

/// The paper's plant with parameter `i` scaled by `1 + 0.5 s_i`.
fn off_by_half(s: [f64; 7]) -> Result<Manipulator, dynamics::Error> {
    let n = ManipulatorParams::default();
    ManipulatorParams {
        p1: n.p1 * (1.0 + 0.5 * s[0]),
        p2: n.p2 * (1.0 + 0.5 * s[1]),
        p3: n.p3 * (1.0 + 0.5 * s[2]),
        fd1: n.fd1 * (1.0 + 0.5 * s[3]),
        fd2: n.fd2 * (1.0 + 0.5 * s[4]),
        fs1: n.fs1 * (1.0 + 0.5 * s[5]),
        fs2: n.fs2 * (1.0 + 0.5 * s[6]),
    }
    .validate()
}

/// The default PPC with the nominal model (which it never reads) for the bookkeeping.
fn nominal_ppc() -> Result<LowComplexityPpc<Manipulator, PaperReference>, control::Error> {
    LowComplexityPpc::new(
        Manipulator::paper(),
        PaperReference,
        pp_cost()?,
        &PpcSettings::default(),
    )
}

/// A 100 s run of the default PPC, designed on the nominal model, on `truth`.
fn run_on(truth: Manipulator) -> Result<sim::Run, Box<dyn std::error::Error>> {
    let mut cl = nominal_ppc()?;
    Ok(simulate(
        &truth,
        &mut cl,
        &Vector4::new(0.4, 1.1, 0.0, 0.0),
        &paper_settings::manipulator(100.0),
        &mut |_| {},
    )?)
}

#[test]
fn the_position_funnel_holds_on_the_nominal_plant_and_off_by_fifty_percent() -> Res {
    // Sign patterns of the seven ±50 % errors (p1, p2, p3, fd1, fd2, fs1, fs2): none, all up,
    // all down, a heavy first link over a light second one (λ_max(M⁻¹) ≈ 16, 2.6 times the
    // nominal), a nearly singular inertia (det M down to 0.029, 20 times below nominal) with
    // weak friction, and the mirror of the heavy-light case.
    let cases: [(&str, [f64; 7]); 6] = [
        ("nominal", [0.0; 7]),
        ("all +50 %", [1.0; 7]),
        ("all -50 %", [-1.0; 7]),
        ("heavy-light", [1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0]),
        ("near-singular M", [-1.0, -1.0, 1.0, -1.0, -1.0, -1.0, -1.0]),
        ("light-heavy", [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0]),
    ];
    for (name, s) in cases {
        let run = run_on(off_by_half(s)?)?;
        let m = &run.metrics;
        // The law stayed defined at every RK4 stage of the 100 s: e_q and e_v never left their
        // funnels.
        assert_eq!(run.outcome, Outcome::Completed, "{name}: {:?}", m.failure);
        assert_eq!(m.steps, 100_000, "{name}");
        // e1, e2 inside the judged funnel (the law's own position funnel is that one).
        let r = &m.max_funnel_ratio;
        assert!(r[0] < 1.0 && r[1] < 1.0, "{name}: {r:?}");
        assert!(m.control_energy.is_finite(), "{name}");
    }
    Ok(())
}

#[test]
fn a_start_outside_the_position_funnel_ends_the_run_as_control_undefined() -> Res {
    let mut cl = nominal_ppc()?;
    // e1(0) = -0.25 beyond alpha1 rho(0) = 0.2094.
    let run = simulate(
        &dynamics::Manipulator::paper(),
        &mut cl,
        &Vector4::new(0.25, 1.1, 0.0, 0.0),
        &paper_settings::manipulator(100.0),
        &mut |_| {},
    )?;
    match &run.outcome {
        Outcome::ControlUndefined {
            time,
            what,
            index,
            value,
            bound,
        } => {
            assert!(time.abs() < 1e-300 && *index == 1 && what.contains("position"));
            assert!((value + 0.25).abs() < 1e-12);
            assert!((bound - 0.2 * control::PAPER_RHO_0).abs() < 1e-12);
        }
        other => panic!("expected ControlUndefined, got {other:?}"),
    }
    assert_eq!(run.metrics.status, Status::ControlUndefined);
    let f = run.metrics.failure.as_ref().ok_or("failure")?;
    assert_eq!(f.kind, FailureKind::ControlUndefined);
    assert_eq!(f.index, Some(1));
    assert!(f.message.contains("position error e_q 1"), "{}", f.message);
    // Nothing non-finite reaches the metrics.
    let v = serde_json::to_string(&run.metrics)?;
    assert!(!v.contains("NaN") && !v.contains("inf"));
    Ok(())
}
