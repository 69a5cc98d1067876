//! Whole-run wall times of the three 100 s runs of issue 15 (docs/PERFORMANCE.md), the
//! simulation loop only (`sim::simulate`; controller construction, CARE and projection outside
//! the timing), and a digest of each run's result for bit-identity checks across revisions.
//!
//! ```sh
//! cargo run --release -p prescribed-benches --bin run_times -- [REPEATS] [DIGEST_FILE] [ONLY]
//! ```
//!
//! (`DIGEST_FILE` may be `""`; `ONLY` keeps the runs whose name contains it.)
//!
//! Per run it prints the minimum and the median of `REPEATS` (default 5) timed runs (wall time,
//! and this thread's CPU time, which a loaded machine disturbs less), and writes
//! (optional) `DIGEST_FILE` with the final weights and a hash of every trace value's bits, so
//! that `diff` of two digests shows whether a change altered any result.

#![allow(missing_docs)]

use std::fmt::Write as _;
use std::time::Instant;

use control::ManipulatorController;
use prescribed_benches::{otcp_paper_schedule, otcp_schedule, paper_x0, thread_cpu_seconds};

fn fnv(hash: &mut u64, v: f64) {
    for b in v.to_bits().to_le_bytes() {
        *hash ^= u64::from(b);
        *hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
}

#[allow(clippy::expect_used)]
fn main() {
    let mut args = std::env::args().skip(1);
    let repeats: usize = args
        .next()
        .map_or(5, |s| s.parse().expect("REPEATS is a number"));
    let digest_file = args.next().filter(|s| !s.is_empty());
    let only = args.next();
    let runs = [
        ("otcp-paper+schedule (frozen, Warn)", otcp_paper_schedule()),
        ("otcp+schedule (reevaluated)", otcp_schedule()),
        (
            "pp (reevaluated, SV-max)",
            control::ControllerSettings::pp(),
        ),
    ];
    let mut digest = String::new();
    for (name, settings) in runs {
        if only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
            continue;
        }
        let mut times = Vec::with_capacity(repeats);
        let mut cpu = Vec::with_capacity(repeats);
        let mut last = None;
        for _ in 0..repeats.max(1) {
            let mut cl = ManipulatorController::paper(&settings).expect("valid settings");
            let mut s = experiment::paper::sim_settings();
            s.horizon = 100.0;
            let (start, cpu0) = (Instant::now(), thread_cpu_seconds());
            let run = sim::simulate(
                &dynamics::Manipulator::paper(),
                &mut cl,
                &paper_x0(),
                &s,
                (),
            )
            .expect("simulate");
            times.push(start.elapsed().as_secs_f64());
            cpu.push(thread_cpu_seconds() - cpu0);
            last = Some(run);
        }
        times.sort_by(f64::total_cmp);
        cpu.sort_by(f64::total_cmp);
        let run = last.expect("at least one run");
        println!(
            "{name:<36} wall min {:.4} s  median {:.4} s | cpu min {:.4} s  median {:.4} s  ({} runs, {:?}, {} steps)",
            times[0],
            times[times.len() / 2],
            cpu[0],
            cpu[cpu.len() / 2],
            times.len(),
            run.outcome.status(),
            run.metrics.steps
        );
        let mut h = 0xcbf2_9ce4_8422_2325_u64;
        for row in &run.trace {
            for v in row.x.iter().chain(&row.w).chain(&row.u) {
                fnv(&mut h, *v);
            }
            fnv(&mut h, row.theta.unwrap_or(f64::NAN));
            fnv(&mut h, row.sigma_min);
        }
        let _ = writeln!(digest, "{name}: trace hash {h:016x}");
        // Debug prints every f64 in its shortest round-trip form: equal text = equal bits.
        let mut hm = 0xcbf2_9ce4_8422_2325_u64;
        for b in format!("{:?}", run.metrics).bytes() {
            hm ^= u64::from(b);
            hm = hm.wrapping_mul(0x0100_0000_01b3);
        }
        let _ = writeln!(digest, "{name}: metrics hash {hm:016x}");
        let _ = writeln!(
            digest,
            "{name}: swaps {:?}",
            run.metrics.buffer.map(|b| b.swaps)
        );
        for (i, w) in run.metrics.final_weights.iter().enumerate() {
            let _ = writeln!(digest, "{name}: W[{}] = {w:e}", i + 1);
        }
    }
    if let Some(path) = digest_file {
        std::fs::write(&path, digest).expect("write digest");
    }
}
