//! The two per-run speed targets of docs/PERFORMANCE.md, the simulation loop only (controller
//! construction outside), built without `experiment` so that a change to the critic, the
//! controller or the simulator relinks quickly:
//!
//! ```sh
//! cargo build --release -p prescribed-sim --example hot_runs
//! target/release/examples/hot_runs [REPEATS] [ONLY] [DIGEST_FILE]
//! valgrind --tool=callgrind target/release/examples/hot_runs 1 frozen
//! ```
//!
//! - `frozen`: `otcp-paper` with the `Schedule { period: 0.1 }` recorder and the step check
//!   `Warn` (the literal setting stops on it at t = 10.66 s), frozen replay, 100 s;
//! - `reevaluated`: the working `otcp` (re-evaluated replay, LQR start) with the same recorder,
//!   100 s.
//!
//! Per run: the minimum and median of `REPEATS` (default 5) thread-CPU times
//! (`/proc/thread-self/schedstat`) and wall times, and (optional `DIGEST_FILE`) the final
//! weights and metrics for comparing two builds.

#[path = "../tests/it/paper_settings/mod.rs"]
mod paper_settings;

use std::fmt::Write as _;
use std::time::Instant;

use control::{ControllerSettings, ManipulatorController};
use critic::{RecorderKind, StepCheck};
use nalgebra::Vector4;

fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let repeats: usize = args.get(1).map_or(Ok(5), |s| s.parse())?;
    let only = args.get(2).filter(|s| !s.is_empty());
    let digest_file = args.get(3);
    let mut frozen = ControllerSettings::paper_otcp();
    frozen.buffer.recorder = RecorderKind::Schedule { period: 0.1 };
    frozen.law.step_check = StepCheck::Warn;
    let mut reevaluated = ControllerSettings::otcp();
    reevaluated.buffer.recorder = RecorderKind::Schedule { period: 0.1 };
    let mut digest = String::new();
    for (name, settings) in [("frozen", frozen), ("reevaluated", reevaluated)] {
        if only.is_some_and(|o| !name.contains(o.as_str())) {
            continue;
        }
        let s = paper_settings::manipulator(100.0);
        let (mut cpu, mut wall) = (Vec::new(), Vec::new());
        let mut last = None;
        for _ in 0..repeats.max(1) {
            let mut cl = ManipulatorController::paper(&settings)?;
            let (w0, c0) = (Instant::now(), thread_cpu_seconds());
            let run = sim::simulate(
                &dynamics::Manipulator::paper(),
                &mut cl,
                &Vector4::new(0.4, 1.1, 0.0, 0.0),
                &s,
                (),
            )?;
            cpu.push(thread_cpu_seconds() - c0);
            wall.push(w0.elapsed().as_secs_f64());
            last = Some(run);
        }
        cpu.sort_by(f64::total_cmp);
        wall.sort_by(f64::total_cmp);
        let run = last.ok_or("no run")?;
        println!(
            "{name:<12} cpu min {:.4} s  median {:.4} s | wall min {:.4} s  median {:.4} s  ({} runs, {:?}, {} steps)",
            cpu[0],
            cpu[cpu.len() / 2],
            wall[0],
            wall[wall.len() / 2],
            cpu.len(),
            run.outcome.status(),
            run.metrics.steps
        );
        let _ = writeln!(digest, "{name}: {:?}", run.metrics);
        let _ = writeln!(digest, "{name}: final state {:?}", run.final_state);
    }
    if let Some(path) = digest_file {
        std::fs::write(path, digest)?;
    }
    Ok(())
}
