//! The simulator's runs the C and C++ closed loops are compared with (examples/c/run.sh):
//! `sim::simulate` of the host controller built from an exported list alone, frozen at the
//! list's final weights and learning from its `W0`, 100 s at dt = 1e-3 from `x0 = [0.4, 1.1,
//! 0, 0]`.
//!
//! ```text
//! cargo run --release -p prescribed-embedded --features host --example reference -- LIST OUT
//! ```
//!
//! OUT, one number per line: `n`; the frozen run's final state (4) and its state at t = 1,
//! 10, 50 s (3 × 4); the learning run's final state (4) and final weights (n). The learning
//! run must end with the list's final weights (the run `cargo xtask run` exported them from)
//! to 1e-12, else the exit status is 1.
#![allow(clippy::unwrap_used)]

use std::fmt::Write as _;
use std::process::ExitCode;

use embedded::host::host_controller;
use embedded::Settings;
use nalgebra::SVector;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        eprintln!("usage: reference LIST OUT");
        return ExitCode::from(2);
    }
    let text = match std::fs::read_to_string(&args[1]) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("reading {}: {e}", args[1]);
            return ExitCode::from(2);
        }
    };
    let list: Result<Vec<f64>, _> = text.split_whitespace().map(str::parse).collect();
    let list = match list {
        Ok(l) => l,
        Err(e) => {
            eprintln!("{}: not a list of numbers: {e}", args[1]);
            return ExitCode::from(2);
        }
    };
    let s = match Settings::<256>::from_flat(&list) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{}: {e}", args[1]);
            return ExitCode::from(2);
        }
    };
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
    if !frozen.outcome.is_completed() || !learning.outcome.is_completed() {
        eprintln!(
            "a reference run did not complete: frozen {:?}, learning {:?}",
            frozen.outcome, learning.outcome
        );
        return ExitCode::from(1);
    }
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
    if let Err(e) = std::fs::write(&args[2], out) {
        eprintln!("writing {}: {e}", args[2]);
        return ExitCode::from(2);
    }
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
    if d > 1e-12 * nb {
        eprintln!(
            "the exported final weights are not this run's (relative difference {:e})",
            d / nb
        );
        return ExitCode::from(1);
    }
    ExitCode::SUCCESS
}
