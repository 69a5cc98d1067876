//! Runs one configuration of the paper's manipulator for the whole horizon and prints the
//! headline metrics: `cargo run --release -p prescribed-sim --example suite -- pp [horizon_s]`.
//! Names: `otcp-paper`, `pp-paper`, `otcp`, `pp`, `feedforward`, `lqr`, `ctpd`.

#[path = "../tests/it/paper_settings/mod.rs"]
mod paper_settings;

use control::{
    ComputedTorquePd, ControlLaw, ControllerSettings, FeedforwardOnly, Fixed, ManipulatorController,
};
use dynamics::{Manipulator, PaperReference};
use nalgebra::Vector4;
use sim::{simulate, Run};

fn run<C: ControlLaw<4, 2>>(c: &mut C, horizon: f64) -> sim::Result<Run> {
    let s = paper_settings::manipulator(horizon);
    simulate(
        &Manipulator::paper(),
        c,
        &Vector4::new(0.4, 1.1, 0.0, 0.0),
        &s,
        |t: f64| {
            eprint!("\r t = {t:5.1} s");
        },
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("pp", String::as_str);
    let horizon: f64 = args.get(2).map_or(Ok(100.0), |s| s.parse())?;
    let pp_cost = ControllerSettings::pp().validate::<4, 2>()?.cost().clone();
    let start = std::time::Instant::now();
    let r = match name {
        "otcp-paper" => run(
            &mut ManipulatorController::paper(&ControllerSettings::paper_otcp())?,
            horizon,
        )?,
        "pp-paper" => run(
            &mut ManipulatorController::paper(&ControllerSettings::paper_pp())?,
            horizon,
        )?,
        "otcp" => run(
            &mut ManipulatorController::paper(&ControllerSettings::otcp())?,
            horizon,
        )?,
        "pp" => run(
            &mut ManipulatorController::paper(&ControllerSettings::pp())?,
            horizon,
        )?,
        "feedforward" => run(
            &mut FeedforwardOnly::<_, _, 4, 2, 8>::new(
                Manipulator::paper(),
                PaperReference,
                pp_cost,
            )?,
            horizon,
        )?,
        "lqr" => run(
            &mut Fixed(ManipulatorController::paper(&ControllerSettings::pp())?),
            horizon,
        )?,
        "ctpd" => run(
            &mut ComputedTorquePd::new(Manipulator::paper(), PaperReference, pp_cost)?,
            horizon,
        )?,
        other => return Err(format!("unknown configuration `{other}`").into()),
    };
    let wall = start.elapsed().as_secs_f64();
    eprintln!();
    let m = &r.metrics;
    println!(
        "{name}: status {} at t = {:.3} s, wall {wall:.2} s",
        m.status, m.t_end_s
    );
    if let Some(f) = &m.failure {
        println!("  failure: {}", f.message);
    }
    if let Some(p) = &r.preflight {
        println!(
            "  preflight feasible {}: {:?}",
            p.feasible,
            p.failure.as_ref().map(|f| &f.message)
        );
    }
    println!("  max_funnel_ratio {:?}", m.max_funnel_ratio);
    println!(
        "  max_funnel_ratio_after_10s {:?}",
        m.max_funnel_ratio_after_10s
    );
    println!("  first_violation_time_s {:?}", m.first_violation_time_s);
    println!(
        "  |W0| {:.4}  |W(T)| {:.4}  |dW| {:.4}  convergence {:?} (paper {:?})  wdot_last_1s {:?}  hjb {:?}  converged {}",
        m.initial_weights.iter().map(|v| v * v).sum::<f64>().sqrt(),
        m.final_weights.iter().map(|v| v * v).sum::<f64>().sqrt(),
        m.weight_change_norm,
        m.convergence_time_s,
        m.convergence_time_paper_s,
        m.wdot_norm_last_1s,
        m.hjb_residual_rms,
        m.converged
    );
    println!(
        "  settling {:?}  rms_last_20s {:.3e}  energy {:.4}  cost {:?}",
        m.settling_time_s, m.rms_error_last_20s, m.control_energy, m.cost_integral
    );
    if let Some(b) = &m.buffer {
        println!(
            "  buffer stored {} rank_b {} rank_bbt {} / {} sigma_min {:.3e} swaps {} full_rank {:?} max_rank_bbt {}",
            b.stored, b.rank_b, b.rank_bbt, b.required_rank, b.sigma_min, b.swaps, b.full_rank_time_s, b.max_rank_bbt
        );
    }
    Ok(())
}
