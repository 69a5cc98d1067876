//! The embedded controller against the host crates it re-implements: the model pieces, the
//! input and `W_dot` point by point, and closed loops against `sim::simulate` (learning off
//! and on), from the settings the export builds for the `pp` suite.
#![allow(missing_docs, clippy::unwrap_used)]

use crate::common;

use common::*;
use control::ControlLaw;
use dynamics::{ControlAffine, Reference};
use embedded::{Controller, Error, Settings, Start};
use nalgebra::{DVector, SVector};

/// A deterministic stream in [-1, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

#[test]
fn reference_and_plant_match_the_host() {
    let mut g = Lcg(1);
    let plant = dynamics::Manipulator::paper();
    let ours = embedded::Plant::PAPER;
    for _ in 0..500 {
        let t = 50.0 * (g.next() + 1.0);
        let a = embedded::reference(t);
        let b = dynamics::PaperReference.x_r(t);
        assert!(rel(&a, b.as_slice()) <= 1e-15, "x_r({t})");
        let x = [
            2.0 * g.next(),
            3.0 * g.next(),
            4.0 * g.next(),
            4.0 * g.next(),
        ];
        let f = ours.f(&x);
        let fh = plant.f(&SVector::<f64, 4>::from_column_slice(&x));
        assert!(rel(&f, fh.as_slice()) <= 1e-14, "f({x:?})");
        let mi = ours.mass_matrix_inverse(x[1]);
        let mh = plant.mass_matrix_inverse(x[1]);
        for i in 0..2 {
            for j in 0..2 {
                assert!((mi[i][j] - mh[(i, j)]).abs() <= 1e-14 * mh.amax());
            }
        }
    }
    // The closed form is the oscillator's solution: y(x_r) = dx_r/dt (central difference).
    for k in 0..50 {
        let t = 0.7 * k as f64;
        let h = 1e-5;
        let (p, m) = (embedded::reference(t + h), embedded::reference(t - h));
        let y = dynamics::PaperReference.y(&dynamics::PaperReference.x_r(t));
        for i in 0..4 {
            assert!(((p[i] - m[i]) / (2.0 * h) - y[i]).abs() <= 1e-9);
        }
    }
}

#[test]
fn the_paper_basis_is_the_hosts() {
    let ours = embedded::Basis::<23>::paper().unwrap();
    let host = critic::PolynomialBasis::<8>::paper();
    let s = export(&pp(&[]), None);
    assert_eq!(s.basis.n, 23);
    let mut g = Lcg(2);
    for _ in 0..200 {
        let eta: [f64; 8] = core::array::from_fn(|_| 2.0 * g.next());
        let phi = ours.features(&eta);
        let e = SVector::<f64, 8>::from_column_slice(&eta);
        let mut ph = DVector::zeros(23);
        critic::Basis::eval(&host, &e, &mut ph);
        assert!(rel(&phi, ph.as_slice()) <= 1e-15);
    }
    for k in 0..23 {
        assert_eq!(s.basis.exponents[k], ours.exponents[k], "feature {k}");
        assert_eq!(s.basis.scales[k].to_bits(), ours.scales[k].to_bits());
    }
}

#[test]
fn the_list_reads_back_and_bad_entries_are_named() {
    let s = export(&pp(&[SCHEDULE]), None);
    let list = embedded::host::flat(&s);
    assert_eq!(list.len(), embedded::layout::len(23));
    let back = Settings::<23>::from_flat(&list).unwrap();
    let mut again = vec![0.0; list.len()];
    back.to_flat(&mut again).unwrap();
    assert_eq!(
        list.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        again.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    // Text round trip is exact.
    let text = embedded::host::flat_text(&list);
    let parsed: Vec<f64> = text.lines().map(|l| l.parse().unwrap()).collect();
    assert_eq!(parsed, list);
    // Too few features of capacity, a wrong length, a negative alpha, a non-integer flag.
    assert!(matches!(
        Settings::<22>::from_flat(&list),
        Err(Error::Unsupported { .. })
    ));
    assert!(matches!(
        Settings::<23>::from_flat(&list[..list.len() - 1]),
        Err(Error::InvalidSetting { entry: 1, .. })
    ));
    for (entry, value) in [
        (embedded::layout::ALPHA + 2, -0.1),
        (embedded::layout::REFERENCE_FLAG, 0.5),
        (embedded::layout::K_C, f64::NAN),
        (embedded::layout::PLANT + 1, 0.0),
        (embedded::layout::ERROR_PPF + 2, 2.0), // rho_inf > rho_0
        (embedded::layout::VERSION, 2.0),
    ] {
        let mut bad = list.clone();
        bad[entry] = value;
        match Settings::<23>::from_flat(&bad) {
            Err(Error::InvalidSetting { entry: e, .. }) => {
                assert!(
                    e == entry || e + 1 == entry || e + 2 == entry,
                    "{entry}: {e}"
                )
            }
            other => panic!("entry {entry} = {value}: {other:?}"),
        }
    }
    // SV-max needs an SVD: unsupported with learning on, fine with learning off.
    let sv = Settings::<23>::from_flat(&embedded::host::flat(&export(&pp(&[]), None))).unwrap();
    assert!(matches!(
        Controller::<23, 25>::new(&sv, true, Start::Initial),
        Err(Error::Unsupported { .. })
    ));
    assert!(Controller::<23, 25>::new(&sv, false, Start::Final).is_ok());
}

/// `u` and `W_dot` at many points off a trajectory, with the buffer filled along it by both.
#[test]
fn input_and_weight_rate_match_the_host_point_by_point() {
    for sets in [
        vec![SCHEDULE],
        vec![
            SCHEDULE,
            "controller.law.leakage=0.5",
            "controller.buffer.sliding=true",
        ],
    ] {
        let s = export(&pp(&sets), None);
        let small = small(&s);
        let w0 = s.w0[..23].to_vec();
        let mut host = embedded::host::host_controller(&s, &w0).unwrap();
        let mut ours: Controller<40, 32> = Controller::new(&small, true, Start::Initial).unwrap();
        let mut g = Lcg(3);
        let w = DVector::from_column_slice(&w0);
        let mut wdot_h = DVector::zeros(23);
        let mut wdot = vec![0.0; 23];
        let mut worst_u: f64 = 0.0;
        let mut worst_w: f64 = 0.0;
        // 4 s: the schedule (every 0.1 s, 25 slots) fills and, sliding, replaces.
        for k in 0..400 {
            let t = 0.01 * k as f64;
            let xr = embedded::reference(t);
            let x: [f64; 4] = core::array::from_fn(|i| xr[i] + 0.02 * g.next());
            let xs = SVector::<f64, 4>::from_column_slice(&x);
            host.before_step(t, &xs, &w).unwrap();
            ours.before_step(t, &x, &w0).unwrap();
            // A random point near the reference and random weights.
            let tq = t + 0.005;
            let xq: [f64; 4] =
                core::array::from_fn(|i| embedded::reference(tq)[i] + 0.03 * g.next());
            let wq: Vec<f64> = w0
                .iter()
                .map(|v| v + 0.1 * v.abs().max(0.1) * g.next())
                .collect();
            let wqv = DVector::from_column_slice(&wq);
            let xqs = SVector::<f64, 4>::from_column_slice(&xq);
            let rh = host.rates(tq, &xqs, &wqv, &mut wdot_h).unwrap();
            let r = ours.rates(tq, &xq, &wq, &mut wdot).unwrap();
            worst_u = worst_u.max(rel(&r.control.u, rh.control.u.as_slice()));
            worst_w = worst_w.max(rel(&wdot, wdot_h.as_slice()));
            assert!((r.theta - rh.theta.unwrap()).abs() <= 1e-12 * rh.theta.unwrap().abs());
            let c = host.control_with(tq, &xqs, &wqv).unwrap();
            assert!(
                rel(
                    &ours.control(tq, &xq).unwrap().u,
                    host.control_with(tq, &xqs, &w).unwrap().u.as_slice()
                ) <= 1e-12
            );
            assert!(rel(&r.control.u, c.u.as_slice()) <= 1e-12);
        }
        assert_eq!(ours.stored(), host.critic().buffer().stored());
        assert_eq!(ours.swaps(), host.critic().buffer().swaps());
        assert!(
            (ours.replay_lambda_max() - host.critic().replay_lambda_max()).abs()
                <= 1e-9 * host.critic().replay_lambda_max()
        );
        eprintln!("{sets:?}: worst u {worst_u:.3e}, worst W_dot {worst_w:.3e} relative");
        assert!(worst_u <= 1e-12, "u: {worst_u:e}");
        assert!(worst_w <= 1e-12, "W_dot: {worst_w:e}");
    }
}

#[test]
fn closed_loop_frozen_matches_the_simulator() {
    let horizon = 20.0;
    let s = export(&pp(&[]), None);
    // The projected LQR start as a fixed policy (what the C test runs with the learned W(T)).
    let w = s.w0[..23].to_vec();
    let run = simulate(&s, &w, false, horizon);
    assert!(run.outcome.is_completed());
    let mut c: Controller<23, 25> = Controller::new(
        &Settings::<23>::from_flat(&embedded::host::flat(&s)).unwrap(),
        false,
        Start::Initial,
    )
    .unwrap();
    let ours = embedded_rk4(&mut c, horizon, 10);
    assert!(ours.error.is_none(), "{:?}", ours.error);
    let d = rel(&ours.x, &run.final_state);
    eprintln!("frozen, {horizon} s: final state {d:.3e} relative to sim::simulate");
    assert!(d <= 1e-12, "final state: {d:e}");
    // The trace (every 10 ms) point by point.
    for row in &run.trace {
        let k = (row.t / 0.01).round() as usize;
        if k == 0 {
            continue;
        }
        assert!(rel(&ours.samples[k - 1], &row.x) <= 1e-12, "t = {}", row.t);
    }
}

#[test]
fn closed_loop_learning_matches_the_simulator() {
    let horizon = 10.0;
    let s = export(&pp(&[SCHEDULE]), None);
    let w0 = s.w0[..23].to_vec();
    let run = simulate(&s, &w0, true, horizon);
    assert!(run.outcome.is_completed(), "{:?}", run.outcome);
    let small = Settings::<23>::from_flat(&embedded::host::flat(&s)).unwrap();
    let mut c: Controller<23, 25> = Controller::new(&small, true, Start::Initial).unwrap();
    let ours = embedded_rk4(&mut c, horizon, 10);
    assert!(ours.error.is_none(), "{:?}", ours.error);
    assert_eq!(c.stored(), 25);
    let dx = rel(&ours.x, &run.final_state);
    let dw = rel(&ours.w, &run.metrics.final_weights);
    eprintln!("learning, {horizon} s: final state {dx:.3e}, final weights {dw:.3e} relative to sim::simulate");
    assert!(dx <= 1e-12, "final state: {dx:e}");
    assert!(dw <= 1e-12, "final weights: {dw:e}");
    assert!(rel(&ours.w, &w0) > 1e-3, "the weights learned");
    // The robot's loop (input held over the period, Euler step of W): the same outcome.
    let mut r: Controller<23, 25> = Controller::new(&small, true, Start::Initial).unwrap();
    let robot = embedded_robot(&mut r, horizon);
    assert!(robot.error.is_none(), "{:?}", robot.error);
    let dw = rel(&robot.w, &run.metrics.final_weights);
    eprintln!("robot loop, {horizon} s: final weights {dw:.3e} relative to sim::simulate");
    assert!(dw <= 2e-2, "robot loop's final weights: {dw:e}");
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let s =
        Settings::<23>::from_flat(&embedded::host::flat(&export(&pp(&[SCHEDULE]), None))).unwrap();
    let mut c: Controller<23, 25> = Controller::new(&s, true, Start::Initial).unwrap();
    assert!(matches!(
        c.step(0.0, &[f64::NAN, 0.0, 0.0, 0.0], 1e-3),
        Err(Error::NonFinite { index: 1, .. })
    ));
    assert!(matches!(
        c.step(f64::INFINITY, &[0.0; 4], 1e-3),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        c.step(0.0, &[0.4, 1.1, 0.0, 0.0], 0.0),
        Err(Error::InvalidSetting { .. })
    ));
    // e1 = 0.3 is outside alpha_1 rho_1(0) = 0.2 * 60° = 0.2094.
    match c.step(0.0, &[0.5 + 0.3, 1.0, 0.0, 0.0], 1e-3) {
        Err(Error::BarrierCrossed {
            index,
            value,
            bound,
            ..
        }) => {
            assert_eq!(index, 1);
            assert!(
                (value - 0.3).abs() < 1e-12 && (bound - 0.2 * 1.0471975511965976).abs() < 1e-12
            );
        }
        other => panic!("{other:?}"),
    }
    // A step far beyond the stability bound.
    let r = c.step(0.0, &[0.4, 1.1, 0.0, 0.0], 1e4);
    assert!(matches!(r, Err(Error::StepTooLarge { .. })), "{r:?}");
    assert!(c.set_weights(&[0.0; 3]).is_err());
}

/// A scenario on the policy-iteration learning rule (rollouts on the model between steps, not
/// in the embedded step) is refused by the export with the field named, not exported as the
/// paper's law.
#[test]
fn the_policy_iteration_rule_is_refused_by_the_export() {
    let text = include_str!("../../../../scenarios/pp-learned.toml");
    let (_, s) = experiment::scenario::load_with_sets(text, "pp-learned.toml", &[]).unwrap();
    let e = try_export(&s, None).expect_err("not representable");
    assert!(e.to_string().contains("controller.law.rule"), "{e}");
}
