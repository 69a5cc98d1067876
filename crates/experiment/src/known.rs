//! The `known-lqr` suite (SPEC §8): linear problems whose value is the CARE solution, learned
//! by the critic in both replay readings; `metrics.json` holds `w_star`, `final_weights` and
//! `rel_error` per reading, and the report a table of all cases.
//!
//! `trace.csv` of this suite is in long form (the SPEC §7 header is the manipulator's):
//! `case,replay,t,w_index,w,w_star`, one row per sample (0.1 s) and weight.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use critic::known_answer::{
    run_known_answer, KnownAnswerCase, KnownAnswerReport, KnownAnswerSettings,
};
use critic::Replay;
use rayon::prelude::*;
use serde_json::{json, Value};

use crate::progress::ProgressBar;
use crate::runs::SuiteOutput;
use crate::sig;

/// The two replay readings every case is learned in.
pub const READINGS: [Replay; 2] = [Replay::Reevaluated, Replay::Frozen];

/// The name of a replay reading in `metrics.json` and `trace.csv`.
#[must_use]
pub fn reading_name(r: Replay) -> &'static str {
    match r {
        Replay::Frozen => "frozen",
        Replay::Reevaluated => "reevaluated",
    }
}

/// Runs the known-answer problems and writes `DIR/known-lqr/`.
pub fn run(out: &Path, pb: &ProgressBar) -> Result<SuiteOutput> {
    let staged = crate::output::Staged::begin(&out.join("known-lqr"))?;
    let start = Instant::now();
    let settings = KnownAnswerSettings::default();
    let jobs: Vec<(KnownAnswerCase, Replay)> = KnownAnswerCase::ALL
        .iter()
        .flat_map(|c| READINGS.iter().map(move |r| (*c, *r)))
        .collect();
    pb.set_length(jobs.len() as u64);
    pb.set_message("known answers");
    let reports: Vec<KnownAnswerReport> = jobs
        .par_iter()
        .map(|(c, r)| {
            let rep = run_known_answer(*c, *r, &settings)
                .with_context(|| format!("known-lqr: case {} ({})", c.name(), reading_name(*r)));
            pb.inc(1);
            rep
        })
        .collect::<Result<_>>()?;
    let wall = start.elapsed().as_secs_f64();
    pb.finish_with_message("done");

    let dir = staged.path();

    // metrics.json: per case and reading, plus the SPEC §7 top-level keys (F-16, the first
    // example of §8) and `null` for the manipulator-only keys.
    let mut cases = serde_json::Map::new();
    for rep in &reports {
        let entry = cases
            .entry(rep.case.name().to_string())
            .or_insert_with(|| json!({}));
        entry[reading_name(rep.replay)] = json!({
            "w_star": rep.w_star,
            "final_weights": rep.final_weights,
            "initial_weights": rep.initial_weights,
            "rel_error": rep.rel_error,
            "feature_names": rep.feature_names,
            "p": rep.p,
            "care_residual": rep.care_residual,
            "horizon_s": rep.horizon,
            "steps": rep.steps,
            "max_dt_stiffness": rep.max_stiffness,
            "stored": rep.stored,
            "swaps": rep.swaps,
            "rank_b": rep.rank_b,
            "singular_values": rep.singular_values,
            "hjb_residual_rms": rep.hjb_residual_rms,
            "final_state_norm": rep.final_state_norm,
            "frozen_fixed_point": rep.frozen_fixed_point,
            "frozen_fixed_point_gap": rep.frozen_fixed_point_gap,
            "frozen_fixed_point_rel_error": rep.frozen_fixed_point_rel_error,
            "frozen_s_rank": rep.frozen_s_rank,
        });
    }
    let per_reading = |key: &str| -> Value {
        let mut m = serde_json::Map::new();
        for r in READINGS {
            m.insert(
                reading_name(r).into(),
                cases
                    .get("f16")
                    .and_then(|c| c.get(reading_name(r)))
                    .and_then(|c| c.get(key))
                    .cloned()
                    .unwrap_or(Value::Null),
            );
        }
        Value::Object(m)
    };
    let reevaluated_ok = reports
        .iter()
        .filter(|r| r.replay == Replay::Reevaluated)
        .all(|r| r.rel_error <= 1e-6);
    let metrics = json!({
        "suite": "known-lqr",
        "config": settings,
        "deviations": [
            "not a paper experiment: the linear known-answer problems of SPEC §8 (F-16 of Vrabie et al. 2009; linear tracking through the auxiliary transform)",
            "excitation by state resets of the error coordinates every 2 s through a polarisation set (norm 0.8): a decaying regulation trajectory alone leaves the buffer ill-conditioned (cond(S) 1e5..1e7 for the F-16)",
            "buffer size P = 2N per case; TrackingFull uses the rank-aware recorder SvMaxRank{rank: 9} because x_r1^2 + x_r2^2 is constant on the reference ([R6])",
        ],
        "dt": settings.dt,
        "integrator": sim::Integrator::Rk4,
        "replay": "both",
        "recorder": settings.recorder,
        "steps": reports.iter().map(|r| r.steps).sum::<usize>(),
        "wall_time_s": wall,
        "preflight": Value::Null,
        "status": sim::Status::Completed,
        "failure": Value::Null,
        "t_end_s": Value::Null,
        "w_star": per_reading("w_star"),
        "final_weights": per_reading("final_weights"),
        "initial_weights": per_reading("initial_weights"),
        "rel_error": per_reading("rel_error"),
        "reevaluated_within_1e-6": reevaluated_ok,
        "cases": Value::Object(cases.clone()),
        "weight_change_norm": Value::Null,
        "convergence_time_s": Value::Null,
        "convergence_time_paper_s": Value::Null,
        "wdot_norm_last_1s": Value::Null,
        "hjb_residual_rms": per_reading("hjb_residual_rms"),
        "converged": Value::Null,
        "max_funnel_ratio": Value::Null,
        "max_funnel_ratio_after_10s": Value::Null,
        "first_violation_time_s": Value::Null,
        "settling_time_s": Value::Null,
        "rms_error_last_20s": Value::Null,
        "control_energy": Value::Null,
        "cost_integral": Value::Null,
        "buffer": Value::Null,
    });
    sim::write_json_atomic(dir.join("metrics.json"), &metrics)?;

    // trace.csv (long form).
    let mut csv = String::from("case,replay,t,w_index,w,w_star\n");
    for rep in &reports {
        for (t, w) in &rep.samples {
            for (i, (wi, ws)) in w.iter().zip(&rep.w_star).enumerate() {
                let _ = writeln!(
                    csv,
                    "{},{},{t},{},{wi},{ws}",
                    rep.case.name(),
                    reading_name(rep.replay),
                    i + 1
                );
            }
        }
    }
    sim::write_bytes_atomic(dir.join("trace.csv"), csv.as_bytes())?;

    // Figures: weights against W* per case and reading; relative error over time.
    crate::figures::renderer().known(dir, &reports)?;

    // Report section.
    let mut md = String::new();
    let _ = writeln!(
        md,
        "Rule: the re-evaluated reading must reach W* to relative error <= 1e-6 (SPEC §8): **{}**. The frozen reading converges to the least-squares solution W_f = -S^+ b of the Bellman equations of the *recorded* (old) policies, computed here independently from the final buffer. Figures: [weights](known-lqr/weights.png), [convergence](known-lqr/convergence.png).\n",
        if reevaluated_ok { "holds" } else { "fails" }
    );
    let _ = writeln!(
        md,
        "| case | reading | horizon [s] | rel. error to W* | HJB residual RMS | rank B | frozen: \\|W(T) − W_f\\|/\\|W_f\\| | frozen: \\|W_f − W*\\|/\\|W*\\| | CARE residual |\n|---|---|---|---|---|---|---|---|---|"
    );
    for rep in &reports {
        let o = |x: Option<f64>| x.map(sig).unwrap_or_else(|| "–".into());
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            rep.case.name(),
            reading_name(rep.replay),
            sig(rep.horizon),
            sig(rep.rel_error),
            sig(rep.hjb_residual_rms),
            rep.rank_b,
            o(rep.frozen_fixed_point_gap),
            o(rep.frozen_fixed_point_rel_error),
            sig(rep.care_residual),
        );
    }
    staged.commit()?;
    Ok(SuiteOutput {
        name: "known-lqr".into(),
        metrics,
        trace: Vec::new(),
        extra_markdown: Some(md),
    })
}
