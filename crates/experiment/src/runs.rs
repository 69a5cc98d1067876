//! The rows of a sweep: one varied key with its values ([`Vary`]) and one finished run
//! ([`RunResult`], a row of `sweep.csv`), below both the sweep that makes them and the figures
//! that draw them.

use serde::Serialize;
use serde_json::Value;
use sim::{Status, TraceRow};

use crate::record::RunRecord;

/// One `--vary`: a key and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Vary {
    /// Dotted key.
    pub key: String,
    /// Values, in order.
    pub values: Vec<toml::Value>,
}

/// The result of one run.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    /// 1-based run number.
    pub run: usize,
    /// The run's seed.
    pub seed: u64,
    /// Varied values.
    pub varied: Vec<(String, String)>,
    /// Drawn values.
    pub drawn: Vec<(String, f64)>,
    /// `status` of metrics.json.
    pub status: Status,
    /// `t_end_s`.
    pub t_end_s: f64,
    /// `first_violation_time_s`.
    pub first_violation_time_s: Option<f64>,
    /// Largest component of `max_funnel_ratio` (`None`: no sample, a run that ended at step 0).
    pub max_funnel_ratio: Option<f64>,
    /// Its component (1-based).
    pub max_funnel_index: Option<usize>,
    /// `settling_time_s["1e-2"]`.
    pub settling_1e_2_s: Option<f64>,
    /// `settling_time_s["1e-3"]`.
    pub settling_1e_3_s: Option<f64>,
    /// `cost_integral` (the run's own cost).
    pub cost_integral: Option<f64>,
    /// `comparison_cost_integral` (the pp suite's PP cost).
    pub comparison_cost_integral: Option<f64>,
    /// Wall time of the run (s).
    pub wall_time_s: f64,
}

impl RunResult {
    /// Completed without a funnel violation.
    #[must_use]
    pub fn keeps_funnel(&self) -> bool {
        self.status.is_completed() && self.first_violation_time_s.is_none()
    }

    /// When the funnel was lost: the first violation, else the end of a run that ended early
    /// (a learner's run ends at the barrier crossing), else infinity.
    #[must_use]
    pub fn failure_time(&self) -> f64 {
        match (self.first_violation_time_s, self.status) {
            (Some(t), _) => t,
            (None, Status::Completed) => f64::INFINITY,
            (None, _) => self.t_end_s,
        }
    }
}

/// What a finished suite hands to the report.
pub struct SuiteOutput {
    /// Suite name.
    pub name: String,
    /// What its `metrics.json` holds, typed.
    pub record: SuiteRecord,
    /// The trace (for comparison figures).
    pub trace: Vec<TraceRow>,
    /// Markdown section for the report (known answers).
    pub extra_markdown: Option<String>,
}

impl SuiteOutput {
    /// The run's record, for a suite of one run.
    #[must_use]
    pub fn run(&self) -> Option<&RunRecord> {
        match &self.record {
            SuiteRecord::Run(r) => Some(r),
            _ => None,
        }
    }

    /// The suite's metrics as the JSON object of its `metrics.json` (for a suite of one run;
    /// `{suite, runs: {NAME: metrics.json}}` for the `plants` suite, `{suite}` for a study).
    ///
    /// # Errors
    /// Serialisation errors.
    pub fn metrics_json(&self) -> crate::Result<Value> {
        Ok(match &self.record {
            SuiteRecord::Run(r) => r.to_json()?,
            SuiteRecord::Known(v) => v.clone(),
            SuiteRecord::Plants(runs) => {
                let mut map = serde_json::Map::new();
                for (name, r) in runs {
                    map.insert(name.clone(), r.to_json()?);
                }
                serde_json::json!({"suite": self.name, "runs": map})
            }
            SuiteRecord::Study => serde_json::json!({"suite": self.name}),
        })
    }
}

/// What a finished suite's `metrics.json` holds.
#[derive(Debug, Clone, PartialEq)]
pub enum SuiteRecord {
    /// A suite of one run.
    Run(Box<RunRecord>),
    /// The known-answer suite's own keys (`cases`, `w_star` and `rel_error` per reading).
    Known(Value),
    /// The `plants` suite: one run per shipped plant scenario, by name.
    Plants(Vec<(String, RunRecord)>),
    /// A study with its own files and no `metrics.json` (`robustness`).
    Study,
}
