//! The typed record of one run, from the harness to the report: [`RunRecord`] is what
//! `metrics.json` holds (SPEC §7, §11, §12, §15, §16), built by the run paths of the arm
//! ([`crate::reproduce::simulate_loop`]) and of the plants ([`crate::plant::simulate`]) and
//! turned into JSON only where it is written ([`RunRecord::write`]) or handed to Python
//! ([`RunRecord::to_json`]). A key the report or a verdict reads is a field here, so a
//! missing key is a compile error, not a `false`.
//!
//! The file's keys are in alphabetical order at every level (the order of a JSON object in
//! `serde_json` without `preserve_order`), whatever the order of the fields.

use std::path::Path;

use crate::error::{Error, Result};
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::Value;

/// One run's `metrics.json`.
///
/// Reading requires every key the contract always writes (also those whose value may be
/// `null`); the keys that only some runs carry (`nmpc`, `cbf`, `optimal`, …) are `None` when
/// absent and are not written then.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The suite or scenario name.
    pub suite: String,
    /// The full resolved configuration, enough to rerun the run (free-form: each route
    /// describes its own settings). Absent from the in-memory runs of a user's plant, which
    /// have no file to rerun.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<Value>,
    /// Every departure from the paper's literal setting, with its reason (absent where
    /// `config` is).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deviations: Option<Vec<String>>,
    /// Wall time of the run (s).
    pub wall_time_s: f64,
    /// The reference-barrier pre-flight of SPEC \[R2\] (`null` without a reference barrier).
    #[serde(deserialize_with = "Option::deserialize")]
    pub preflight: Option<control::Preflight>,
    /// Whether `cost_integral` covers the whole horizon (a run that stopped early integrated
    /// its cost over a shorter time).
    pub cost_comparable: bool,
    /// The simulator's metrics (SPEC §7), at the top level of the file.
    #[serde(flatten)]
    pub metrics: sim::Metrics,
    /// The estimator's summary (SPEC §11), `null` for a run without identification.
    #[serde(deserialize_with = "Option::deserialize")]
    pub identification: Option<control::IdentificationSummary>,
    /// The basis pre-flight (SPEC §12), `null` for a run that does not learn.
    #[serde(deserialize_with = "Option::deserialize")]
    pub basis_preflight: Option<control::BasisPreflight>,
    /// The final weights as a fixed policy (SPEC §12), `null` for a run that does not learn.
    #[serde(deserialize_with = "Option::deserialize")]
    pub final_policy_check: Option<sim::FinalPolicyCheck>,
    /// `W(0)` as a fixed policy: what learning is measured against (`null` likewise).
    #[serde(deserialize_with = "Option::deserialize")]
    pub initial_policy_check: Option<sim::FinalPolicyCheck>,
    /// The policy-iteration rule's report: a key of the plant runs (`null` under the paper's
    /// law), absent from the arm's.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present"
    )]
    pub policy_iteration: Option<Option<control::IterationReport>>,
    /// The NMPC's solve statistics (NMPC runs only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nmpc: Option<control::NmpcSummary>,
    /// The CBF filter's statistics (CBF runs only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cbf: Option<control::CbfSummary>,
    /// The optimum of the cost (SPEC §15): the `baseline-optimal` suite's own solution, or
    /// the `J*` a plant run is judged against (`null` where it could not be computed).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present"
    )]
    pub optimal: Option<Option<Optimal>>,
    /// `J*` of a plant run (SPEC §15), `null` without one; a key of the `plants` suite's runs.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present"
    )]
    pub optimal_cost: Option<Option<f64>>,
    /// `cost / J* − 1` (SPEC §15): written once `J*` is known (`reproduce`, the `plants`
    /// suite), `null` where it does not apply.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present"
    )]
    pub optimality_gap: Option<Option<f64>>,
    /// `(J0 − J_learned) / (J0 − J*)` (SPEC §15), written with `optimality_gap`.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present"
    )]
    pub learning_gain: Option<Option<f64>>,
}

/// `optimal` of `metrics.json`: the reproduction's `baseline-optimal` solution, or the optimum
/// a plant run is judged against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Optimal {
    /// `baseline-optimal`'s refined solution and its replay.
    Suite(Box<crate::optimal::OptimalRecord>),
    /// A plant scenario's `J*` and its replay.
    Plant(Box<crate::plant::optimum::PlantOptimum>),
}

/// A key that may be `null` but is written whenever it is present: `Some(None)` for `null`.
fn present<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> std::result::Result<Option<Option<T>>, D::Error> {
    Option::<T>::deserialize(d).map(Some)
}

impl RunRecord {
    /// A run's record from its simulation: `suite`, the simulator's metrics and pre-flight, the
    /// wall time, and every key a later stage fills in left `null` or absent.
    #[must_use]
    pub fn new(suite: &str, run: &sim::Run, wall_time_s: f64) -> Self {
        Self {
            suite: suite.to_string(),
            config: None,
            deviations: None,
            wall_time_s,
            preflight: run.preflight.clone(),
            cost_comparable: run.metrics.status.is_completed(),
            metrics: run.metrics.clone(),
            identification: None,
            basis_preflight: None,
            final_policy_check: None,
            initial_policy_check: None,
            policy_iteration: None,
            nmpc: None,
            cbf: None,
            optimal: None,
            optimal_cost: None,
            optimality_gap: None,
            learning_gain: None,
        }
    }

    /// The record as the JSON object `metrics.json` holds (keys in alphabetical order).
    ///
    /// # Errors
    /// Serialisation errors.
    pub fn to_json(&self) -> Result<Value> {
        serde_json::to_value(self)
            .map_err(|e| Error::json("metrics.json: serialising the run's record", e))
    }

    /// A record from the JSON object of a `metrics.json`.
    ///
    /// # Errors
    /// A key of the contract missing or of the wrong type (named in the message).
    pub fn from_json(value: Value) -> Result<Self> {
        serde_json::from_value(value).map_err(|e| Error::json("not a run's metrics.json", e))
    }

    /// Reads `path` (a run's `metrics.json`).
    ///
    /// # Errors
    /// I/O errors; not a run's `metrics.json` (named with the path).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::File {
            path: path.to_path_buf(),
            message: format!("cannot be read: {}", crate::limits::io_message(&e)),
        })?;
        serde_json::from_str(&text)
            .map_err(|e| Error::json(format!("{}: not a run's metrics.json", path.display()), e))
    }

    /// Writes the record to `path` as pretty JSON, atomically (SPEC §7).
    ///
    /// # Errors
    /// Serialisation and I/O errors.
    pub fn write(&self, path: &Path) -> Result<()> {
        // Through a `Value`, so that the file's keys are sorted as the contract's files
        // always were.
        sim::write_json_atomic(path, &self.to_json()?)?;
        Ok(())
    }

    /// The text of the scenario file the run was built from (`config.scenario`), for a run
    /// of a scenario file; `None` for a suite built in code and for an in-memory run.
    #[must_use]
    pub fn scenario_text(&self) -> Option<&str> {
        self.config.as_ref()?.get("scenario")?.as_str()
    }

    /// Whether the run completed its horizon.
    #[must_use]
    pub fn completed(&self) -> bool {
        self.metrics.status.is_completed()
    }
}
