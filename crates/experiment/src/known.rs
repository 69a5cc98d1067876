//! The `known-lqr` suite (SPEC §8): linear problems whose value is the CARE solution, learned
//! by the critic in both replay readings; `metrics.json` holds `w_star`, `final_weights` and
//! `rel_error` per reading, and the report a table of all cases.
//!
//! The three cases are three calls of the public harness [`sim::known_answer`] (the learned
//! controller under `sim::simulate`, the real tracking transform): the F-16 short period of
//! Vrabie et al. 2009 as tracking of the zero reference, and linear tracking of a rotation
//! with a basis in `e` and with the full quadratic basis in `eta = [e; x_r]`.
//!
//! `trace.csv` of this suite is in long form (the SPEC §7 header is the manipulator's):
//! `case,replay,t,w_index,w,w_star`, one row per sample (0.1 s) and weight.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use critic::{PolynomialBasis, RecorderKind, Replay};
use dynamics::{LinearReference, LinearSystem};
use nalgebra::{matrix, vector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sim::known_answer::{
    run_known_answer, KnownAnswerReport, KnownAnswerSettings, LinearQuadratic,
};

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

/// Which known-answer problem of SPEC §8.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KnownAnswerCase {
    /// F-16 short period (regulation: tracking of `x_r ≡ 0`), quadratic basis of 6 terms in
    /// `e`. `A` is Hurwitz, so `W0 = 0` (policy `mu = 0`) is admissible.
    F16,
    /// Linear tracking, basis quadratic in `e` only (`[e1², e1e2, e2²]`, 3 terms). The plant's
    /// `A` is Hurwitz: `W0 = 0` is admissible.
    Tracking,
    /// Linear tracking, basis quadratic in `eta = [e; x_r]` (10 terms). `W*` is `P_ee` on the
    /// three `e` terms and 0 on the seven others. The reference is a rotation, so
    /// `x_r1² + x_r2²` is constant and that feature combination has `Y ≡ 0` at every point: a
    /// structural null direction of the regressors (rank 9 of 10) whose weight component never
    /// moves from its initial value (`Ẇ ∈ range Γ·span{Y}`, `Γ = I`). Any value
    /// `eᵀP_ee e + c (x_r1² + x_r2²)` solves the HJB equation exactly; from `W0 = 0` the run
    /// converges to `c = 0`, i.e. `W*`. The six other `x_r` terms are excited by the reference
    /// and are driven to 0. The recorder is `SvMaxRank { rank: 9 }` (\[R6\]: `σ_min` is
    /// structurally zero).
    TrackingFull,
}

impl KnownAnswerCase {
    /// All cases, in report order.
    pub const ALL: [KnownAnswerCase; 3] = [
        KnownAnswerCase::F16,
        KnownAnswerCase::Tracking,
        KnownAnswerCase::TrackingFull,
    ];

    /// Snake-case name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            KnownAnswerCase::F16 => "f16",
            KnownAnswerCase::Tracking => "tracking",
            KnownAnswerCase::TrackingFull => "tracking_full",
        }
    }

    /// The suite's settings of the case in `replay`: the harness's defaults (the paper's law,
    /// SV-max, resets every 2 s, dt = 1 ms) with `P = 2 N` buffer slots, `W0 = 0`, the case's
    /// initial error and horizon (40 s for the F-16, 10 s for tracking with the `e` basis,
    /// 30 s with the full basis: the Reevaluated runs are at round-off by then), and for
    /// [`KnownAnswerCase::TrackingFull`] the rank-aware recorder `SvMaxRank { rank: 9 }`.
    #[must_use]
    pub fn settings(self, replay: Replay) -> KnownAnswerSettings {
        let base = KnownAnswerSettings {
            replay,
            ..KnownAnswerSettings::default()
        };
        match self {
            KnownAnswerCase::F16 => KnownAnswerSettings {
                e0: Some(vec![1.0, -0.5, 0.8]),
                horizon: 40.0,
                ..base
            },
            KnownAnswerCase::Tracking => KnownAnswerSettings {
                e0: Some(vec![1.0, -1.0]),
                horizon: 10.0,
                ..base
            },
            KnownAnswerCase::TrackingFull => KnownAnswerSettings {
                e0: Some(vec![1.0, -1.0]),
                horizon: 30.0,
                recorder: RecorderKind::SvMaxRank {
                    rank: 9,
                    eps_new: 0.1,
                },
                ..base
            },
        }
    }

    /// Runs the case with `settings` (e.g. [`KnownAnswerCase::settings`] with a longer
    /// horizon) through [`run_known_answer`].
    ///
    /// # Errors
    /// As [`run_known_answer`].
    pub fn run(self, settings: &KnownAnswerSettings) -> sim::Result<KnownAnswerReport> {
        match self {
            KnownAnswerCase::F16 => {
                let basis = PolynomialBasis::<6>::quadratic_in(&[0, 1, 2])?;
                run_known_answer(&f16()?, basis, settings)
            }
            KnownAnswerCase::Tracking => {
                let basis = PolynomialBasis::<4>::quadratic_in(&[0, 1])?;
                run_known_answer(&tracking()?, basis, settings)
            }
            KnownAnswerCase::TrackingFull => {
                let basis = PolynomialBasis::<4>::quadratic()?;
                run_known_answer(&tracking()?, basis, settings)
            }
        }
    }
}

/// The F-16 short-period model of Vrabie et al. 2009 (SPEC §8): `A`, `B`, `Q = I`, `R = 1`,
/// regulated (tracking of `x_r ≡ 0`).
///
/// # Errors
/// Never with these constants (the constructors' checks).
pub fn f16() -> sim::Result<LinearQuadratic<3, 1>> {
    let plant = LinearSystem::new(
        matrix![-1.01887, 0.90506, -0.00215; 0.82225, -1.07741, -0.17555; 0.0, 0.0, -1.0],
        matrix![0.0; 0.0; 1.0],
    )?;
    LinearQuadratic::regulation(plant, vec![1.0; 3], vec![1.0])
}

/// Tracking through the auxiliary transform (SPEC §8): plant `A = [[0, 1], [−1, −1]]`,
/// `B = [0, 1]ᵀ`, reference generator `H = [[0, 1], [−1, 0]]` from `x_r(0) = [1, 0]`,
/// `Q = I` on `e`, `R = 1`. The feedforward `nu = B⁺(H − A) x_r` is exact here
/// (`(H − A) x_r = [0, x_r2]ᵀ ∈ range B`), so `F(eta) = [A e; H x_r]`, `G = [B; 0]`.
///
/// # Errors
/// Never with these constants (the constructors' checks).
pub fn tracking() -> sim::Result<LinearQuadratic<2, 1>> {
    let plant = LinearSystem::new(matrix![0.0, 1.0; -1.0, -1.0], matrix![0.0; 1.0])?;
    let reference = LinearReference::new(matrix![0.0, 1.0; -1.0, 0.0], vector![1.0, 0.0])?;
    LinearQuadratic::tracking(plant, reference, vec![1.0, 1.0], vec![1.0])
}

/// A case's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseReport {
    /// The case.
    pub case: KnownAnswerCase,
    /// Its report (the reading is `report.replay`).
    pub report: KnownAnswerReport,
}

/// The suite's name.
pub const SUITE: &str = crate::Suite::KnownLqr.as_str();

/// Runs the known-answer problems and writes `DIR/known-lqr/`.
pub fn run(out: &Path, pb: &ProgressBar) -> Result<SuiteOutput> {
    let staged = crate::output::Staged::begin(&out.join(SUITE), crate::output::Kind::Run)?;
    let start = Instant::now();
    let jobs: Vec<(KnownAnswerCase, Replay)> = KnownAnswerCase::ALL
        .iter()
        .flat_map(|c| READINGS.iter().map(move |r| (*c, *r)))
        .collect();
    pb.set_length(jobs.len() as u64);
    pb.set_message("known answers");
    let reports: Vec<CaseReport> = jobs
        .par_iter()
        .map(|(c, r)| {
            let rep = c
                .run(&c.settings(*r))
                .map(|report| CaseReport { case: *c, report })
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
    for CaseReport { case, report: rep } in &reports {
        let entry = cases
            .entry(case.name().to_string())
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
        .filter(|r| r.report.replay == Replay::Reevaluated)
        .all(|r| r.report.rel_error <= 1e-6);
    // The settings of each case (in the re-evaluated reading; the frozen one differs only in
    // `replay`).
    let config: serde_json::Map<String, Value> = KnownAnswerCase::ALL
        .iter()
        .map(|c| {
            serde_json::to_value(c.settings(Replay::Reevaluated)).map(|v| (c.name().into(), v))
        })
        .collect::<serde_json::Result<_>>()?;
    let dt = KnownAnswerSettings::default().dt;
    let metrics = json!({
        "suite": SUITE,
        "config": Value::Object(config),
        "deviations": [
            "not a paper experiment: the linear known-answer problems of SPEC §8 (F-16 of Vrabie et al. 2009; linear tracking through the auxiliary transform)",
            "excitation by state resets of the error coordinates every 2 s through a polarisation set (norm 0.8): a decaying regulation trajectory alone leaves the buffer ill-conditioned (cond(S) 1e5..1e7 for the F-16); each reset starts a new segment of the simulator's loop with the same controller",
            "buffer size P = 2N per case; TrackingFull uses the rank-aware recorder SvMaxRank{rank: 9} because x_r1^2 + x_r2^2 is constant on the reference ([R6])",
        ],
        "dt": dt,
        "integrator": sim::Integrator::Rk4,
        "replay": "both",
        "recorder": Value::Null,
        "steps": reports.iter().map(|r| r.report.steps).sum::<u64>(),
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
    for CaseReport { case, report: rep } in &reports {
        for (t, w) in &rep.samples {
            for (i, (wi, ws)) in w.iter().zip(&rep.w_star).enumerate() {
                let _ = writeln!(
                    csv,
                    "{},{},{t},{},{wi},{ws}",
                    case.name(),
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
    for CaseReport { case, report: rep } in &reports {
        let o = |x: Option<f64>| x.map(sig).unwrap_or_else(|| "–".into());
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            case.name(),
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
        name: SUITE.into(),
        record: crate::runs::SuiteRecord::Known(metrics),
        trace: Vec::new(),
        extra_markdown: Some(md),
    })
}
