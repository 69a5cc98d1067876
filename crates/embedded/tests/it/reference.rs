//! The simulator's runs the C and C++ closed loops are compared with (examples/c/run.sh):
//! `sim::simulate` of the host controller built from an exported list alone, frozen at the
//! list's final weights and learning from its `W0`, 100 s at dt = 1e-3 from `x0 = [0.4, 1.1,
//! 0, 0]`. An ignored test (a test binary CI has already built), run with its two files:
//!
//! ```text
//! PP_EMBEDDED_LIST=LIST PP_EMBEDDED_REFERENCE=OUT \
//!   cargo test --workspace --release --test it -- --ignored --exact reference::write_the_reference_runs
//! ```
//!
//! OUT, one number per line: `n`; the frozen run's final state (4) and its state at t = 1,
//! 10, 50 s (3 × 4); the learning run's final state (4) and final weights (n). The learning
//! run must end with the list's final weights (the run `cargo xtask run` exported them from)
//! to 1e-12, else the test fails.
#![allow(missing_docs, clippy::unwrap_used)]

use std::fmt::Write as _;

use embedded::host::host_controller;
use embedded::Settings;
use nalgebra::SVector;

#[test]
#[ignore = "run by examples/c/run.sh with PP_EMBEDDED_LIST and PP_EMBEDDED_REFERENCE"]
fn write_the_reference_runs() {
    let args = [
        String::new(),
        std::env::var("PP_EMBEDDED_LIST").expect("PP_EMBEDDED_LIST: the exported list"),
        std::env::var("PP_EMBEDDED_REFERENCE").expect("PP_EMBEDDED_REFERENCE: the output file"),
    ];
    let text = std::fs::read_to_string(&args[1]).unwrap();
    let list: Vec<f64> = text
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let s = Settings::<256>::from_flat(&list).unwrap();
    let n = s.basis.n;
    let plant = dynamics::Manipulator::paper();
    let x0 = SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0);
    let mut st = sim::SimSettings::<4> {
        dt: 1e-3,
        horizon: 100.0,
        trace_period: 1.0,
        ..sim::SimSettings::default()
    };
    st.record_trace = true;
    let frozen = {
        let mut c = control::Fixed(host_controller(&s, &s.w_final[..n]).unwrap());
        sim::simulate(&plant, &mut c, &x0, &st, ()).unwrap()
    };
    let learning = {
        let mut c = host_controller(&s, &s.w0[..n]).unwrap();
        sim::simulate(&plant, &mut c, &x0, &st, ()).unwrap()
    };
    assert!(
        frozen.outcome.is_completed() && learning.outcome.is_completed(),
        "a reference run did not complete: frozen {:?}, learning {:?}",
        frozen.outcome,
        learning.outcome
    );
    let mut out = String::new();
    let _ = writeln!(out, "{n}");
    for v in &frozen.final_state {
        let _ = writeln!(out, "{v:e}");
    }
    for t in [1.0, 10.0, 50.0] {
        let row = frozen
            .trace
            .iter()
            .find(|r| (r.t - t).abs() < 1e-9)
            .unwrap();
        for v in &row.x {
            let _ = writeln!(out, "{v:e}");
        }
    }
    for v in learning
        .final_state
        .iter()
        .chain(&learning.metrics.final_weights)
    {
        let _ = writeln!(out, "{v:e}");
    }
    std::fs::write(&args[2], out).unwrap();
    let w = &learning.metrics.final_weights;
    let d: f64 = w
        .iter()
        .zip(&s.w_final[..n])
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let nb: f64 = s.w_final[..n].iter().map(|b| b * b).sum::<f64>().sqrt();
    println!(
        "reference: learning run's W(T) vs the exported final weights: {:.3e} relative",
        d / nb
    );
    assert!(
        d <= 1e-12 * nb,
        "the exported final weights are not this run's ({:e} relative)",
        d / nb
    );
}
