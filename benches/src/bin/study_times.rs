//! Where a closed loop of the robustness study (SPEC §11, `experiment::robustness`) spends its
//! time: building the controller (wall time) against running the loop (this thread's CPU
//! time, steadier than wall time on a shared machine), per controller and error level, on the study's own
//! settings (the pp suite's, without a trace) unless `traced` is given.
//!
//! ```sh
//! cargo run --release -p prescribed-benches --bin study_times -- [DRAWS] [CONTROLLER] [traced]
//! ```
//!
//! `CONTROLLER` is one of the scenario-built controllers of the study (`pp`, `pp-robust`,
//! `baseline-ppc`) or `all` (default); `DRAWS` (default 3) draws per level, seed 1.

#![allow(missing_docs)]

use experiment::scenario::{self, ScenarioLoop};
use prescribed_benches::thread_cpu_seconds;

#[allow(clippy::expect_used)]
fn main() {
    let mut args = std::env::args().skip(1);
    let draws: usize = args
        .next()
        .map_or(3, |s| s.parse().expect("DRAWS is a number"));
    let only = args.next().unwrap_or_else(|| "all".into());
    let traced = args.next().is_some_and(|s| s == "traced");
    for name in ["pp", "pp-robust", "baseline-ppc"] {
        if only != "all" && only != name {
            continue;
        }
        let text = scenario::builtin(name).expect("a builtin scenario");
        let sc = scenario::load_str(text, &format!("{name}.toml")).expect("loads");
        let mut settings = sc.sim_settings().clone();
        if !traced {
            settings = settings.without_trace();
        }
        for level in experiment::robustness::LEVELS {
            let (mut build, mut run_s, mut steps) = (0.0, 0.0, 0_u64);
            for k in 0..draws {
                let (truth, _) = experiment::robustness::draw_plant(1, k, level);
                // Wall time: the thread CPU clock ticks too coarsely for a build (4 ms).
                let b0 = std::time::Instant::now();
                let cl = sc.closed_loop_on(&truth).expect("builds");
                build += b0.elapsed().as_secs_f64();
                let c1 = thread_cpu_seconds();
                let x0 = sc.x0();
                let s = &settings;
                let run = match cl {
                    ScenarioLoop::Learned(mut cl) => sim::simulate(&truth, &mut cl, &x0, s, ()),
                    ScenarioLoop::Identified(mut cl) => sim::simulate(&truth, &mut cl, &x0, s, ()),
                    ScenarioLoop::Ppc(mut cl) => sim::simulate(&truth, &mut cl, &x0, s, ()),
                    ScenarioLoop::Fixed(mut cl) => sim::simulate(&truth, &mut cl, &x0, s, ()),
                    ScenarioLoop::Nmpc(mut cl) => sim::simulate(&truth, &mut cl, &x0, s, ()),
                    ScenarioLoop::NmpcIdentified(mut cl) => {
                        sim::simulate(&truth, &mut cl, &x0, s, ())
                    }
                    ScenarioLoop::Cbf(mut cl) => sim::simulate(&truth, &mut cl, &x0, s, ()),
                }
                .expect("simulates");
                run_s += thread_cpu_seconds() - c1;
                steps += run.metrics.steps;
            }
            let d = draws as f64;
            println!(
                "{name:<13} L = {level:<4}  build {:>7.2} ms  loop {:>6.3} s  {:>7.0} steps  {:>5.2} µs/step",
                build / d * 1e3,
                run_s / d,
                steps as f64 / d,
                run_s / steps.max(1) as f64 * 1e6
            );
        }
    }
}
