//! The scenario file of a plant of any kind (SPEC §16): `[plant]` and `[model]` with a `kind`,
//! the reference, basis and run sized to the plant, `[monte_carlo]` by parameter name.
//! Checked once into a [`PlantScenario`].

use std::collections::BTreeMap;

use control::ControllerSettings;
use serde::{Deserialize, Serialize};

use super::spec::{read_table, PlantSpec};
use crate::scenario::{spans, OutputSpec, ScenarioError};

/// `[reference]` of a plant scenario, sized to the plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum AnyReferenceSpec {
    /// The paper's `x_r(t) = [0.5 cos 2t, cos t, −sin 2t, −sin t]` (4 states only).
    Paper {},
    /// `x_r = [q_r; q̇_r]` with `q_rj(t) = Σ_k amplitude_jk sin(omega_jk t + phase_jk)`
    /// (`dynamics::SumOfSines`; N even): one list of terms per coordinate `q_j`. A single term
    /// per joint may be written as numbers instead of one-element lists.
    Sines {
        /// Amplitudes, one list per joint (units of `q`).
        amplitude: Vec<OneOrMany>,
        /// Angular frequencies (rad/s), as `amplitude`.
        omega: Vec<OneOrMany>,
        /// Phases (rad), as `amplitude`; default 0.
        #[serde(default)]
        phase: Vec<OneOrMany>,
    },
    /// `xdot_r = H x_r`, `x_r(0) = x0` (`dynamics::LinearReference`), `h` N rows of N.
    Linear {
        /// Generator, by rows (1/s).
        h: Vec<Vec<f64>>,
        /// `x_r(0)`.
        x0: Vec<f64>,
    },
    /// A constant set point `x_r = x` (`H = 0`); default the origin (regulation).
    Constant {
        /// The set point (N entries; default zeros).
        #[serde(default)]
        x: Vec<f64>,
    },
}

/// A number or a list of numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum OneOrMany {
    /// One value.
    One(f64),
    /// Several values.
    Many(Vec<f64>),
}

impl OneOrMany {
    /// The values.
    #[must_use]
    pub fn values(&self) -> Vec<f64> {
        match self {
            OneOrMany::One(v) => vec![*v],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

/// `[basis]` of a plant scenario over `eta = [e; x_r]` (2N variables).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum AnyBasisSpec {
    /// All `e_i e_j` (N(N+1)/2 terms): represents the LQR value `eᵀPe` exactly (the default).
    QuadraticE {},
    /// All quadratic monomials of `eta` (N(2N+1) terms).
    Quadratic {},
    /// The paper's 23 terms (4 states only).
    Paper {},
    /// `Phi_k = scale_k prod_v eta_v^exponents[k][v]`, each list 2N exponents.
    Polynomial {
        /// One list of 2N exponents per feature.
        exponents: Vec<Vec<u32>>,
        /// One scale per feature; default 1.
        #[serde(default)]
        scales: Option<Vec<f64>>,
    },
}

impl Default for AnyBasisSpec {
    fn default() -> Self {
        AnyBasisSpec::QuadraticE {}
    }
}

/// `[policy]` of a plant scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum AnyPolicySpec {
    /// The adaptive critic of `[controller]`.
    #[default]
    Learned,
    /// The critic at its initial weights, never updated.
    Fixed,
}

/// `[run]` of a plant scenario (`x0` has one entry per state; no default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnyRunSpec {
    /// `x(0)`, N entries.
    pub x0: Vec<f64>,
    /// RK4 step (s). Default 1e-3.
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Horizon (s). Default 20.
    #[serde(default = "default_horizon")]
    pub horizon: f64,
    /// Trace row period (s). Default 0.01.
    #[serde(default = "default_trace_period")]
    pub trace_period: f64,
    /// `max |W_i|` beyond which the run is diverged. Default 1e8.
    #[serde(default = "default_divergence")]
    pub divergence_limit: f64,
    /// Standard deviations of measurement noise, N entries (empty: none).
    #[serde(default)]
    pub measurement_noise: Vec<f64>,
    /// Seed of the measurement noise. Default 1.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

fn default_dt() -> f64 {
    sim::DEFAULT_DT
}
fn default_horizon() -> f64 {
    20.0
}
fn default_trace_period() -> f64 {
    0.01
}
fn default_divergence() -> f64 {
    1e8
}
fn default_seed() -> u64 {
    1
}

/// A scenario file whose `[plant]` has a `kind` (SPEC §16). See `docs/SCENARIOS.md`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantScenarioFile {
    /// Name of the run (its output folder).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The true plant: `kind`, that kind's keys, and `input_limit` (one actuator limit per
    /// input, optional: the plant receives the commanded input clipped to `[−limit_i,
    /// limit_i]`).
    pub plant: toml::Table,
    /// The plant the controller is designed on; default: `[plant]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<toml::Table>,
    /// The reference.
    pub reference: AnyReferenceSpec,
    /// The critic's basis.
    #[serde(default)]
    pub basis: AnyBasisSpec,
    /// The controller (cost and funnel sized to the plant, `R` one per input, law, buffer,
    /// initial weights). The cost must be prescribed: its funnel is what the run is measured
    /// by.
    pub controller: ControllerSettings,
    /// Learned (default) or fixed.
    #[serde(default)]
    pub policy: AnyPolicySpec,
    /// Start and integration.
    pub run: AnyRunSpec,
    /// Files written.
    #[serde(default)]
    pub output: OutputSpec,
    /// Spreads of `sweep --monte-carlo`: parameter name (as the kind names it, with or without
    /// `plant.`) = relative spread; `scale`, `x0` (relative) and `x0_abs` as for the arm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub monte_carlo: Option<toml::Table>,
    /// The funnel guard (only for a `[q; q̇]` plant).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guard: Option<control::GuardSettings>,
    /// Online identification of the model (SPEC §11; learned policy only): the model's
    /// kind must be linear in its parameters (every built-in kind is; `linear` when its input
    /// acts on its last M states only, through an invertible `B₂`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identification: Option<control::IdentificationSettings>,
    /// Why a setting is what it is: dotted key -> reason, listed in `metrics.json`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub deviations: BTreeMap<String, String>,
}

/// The Monte Carlo spreads of a plant scenario, by parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarlo {
    /// Relative spread per parameter, in the kind's order (0 for a parameter not named).
    pub spreads: Vec<f64>,
    /// Relative spreads of `x0` (N entries or none).
    pub x0: Vec<f64>,
    /// Absolute spreads of `x0` (N entries or none).
    pub x0_abs: Vec<f64>,
    /// The factor on every spread.
    pub scale: f64,
}

/// A checked plant scenario.
#[derive(Debug, Clone)]
pub struct PlantScenario {
    /// The file as read.
    pub file: PlantScenarioFile,
    /// Where it came from.
    pub source: String,
    /// The true plant's kind.
    pub plant: Box<dyn PlantSpec>,
    /// The controller's model's kind.
    pub model: Box<dyn PlantSpec>,
    /// The Monte Carlo spreads, when `[monte_carlo]` is given.
    pub monte_carlo: Option<MonteCarlo>,
}

/// `true` when the text's `[plant]` or `[model]` names a `kind`: the file is a
/// [`PlantScenarioFile`] (the arm's files without a `kind` keep their own schema,
/// [`crate::scenario::ScenarioFile`]).
#[must_use]
pub fn has_plant_kind(text: &str) -> bool {
    let Ok(t) = text.parse::<toml::Table>() else {
        return false;
    };
    ["plant", "model"].iter().any(|s| {
        t.get(*s)
            .and_then(toml::Value::as_table)
            .is_some_and(|p| p.contains_key("kind"))
    })
}

/// Flattens a `[monte_carlo]` table into dotted names (`plant.links.2.mass = 0.2` written as
/// nested tables comes back as one name).
fn flatten(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let name = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(inner) => flatten(&name, inner, out),
            other => out.push((name, other.clone())),
        }
    }
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        #[allow(clippy::cast_precision_loss)]
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn numbers(v: &toml::Value) -> Option<Vec<f64>> {
    v.as_array()?.iter().map(number).collect()
}

impl PlantScenario {
    /// Parses and checks a plant scenario: the kinds, their sizes, the Monte Carlo names,
    /// then the controller, reference, basis and run built once at the plant's size.
    ///
    /// # Errors
    /// A [`ScenarioError`] naming the key (and its line where the text has it).
    pub fn load_str(text: &str, source: &str) -> Result<Self, ScenarioError> {
        let with_buffer = with_default_buffer(text);
        let text = with_buffer.as_deref().unwrap_or(text);
        let file: PlantScenarioFile = toml::from_str(text).map_err(|e| {
            let (line, column) = spans::line_col(text, e.span().map_or(0, |s| s.start));
            let message = e.message().trim().to_string();
            if let Some(rest) = message.strip_prefix("unknown field `") {
                let key = rest.split('`').next().unwrap_or(rest).to_string();
                return ScenarioError::UnknownKey {
                    file: source.into(),
                    key,
                    line: Some(line),
                };
            }
            ScenarioError::Syntax {
                file: source.into(),
                line,
                column,
                message,
            }
        })?;
        let line = |key: &str| key_line(text, key);
        Self::check(file, source, &line)
    }

    /// Checks a plant scenario built in code (errors carry no line).
    ///
    /// # Errors
    /// As [`PlantScenario::load_str`].
    pub fn new(file: PlantScenarioFile, source: &str) -> Result<Self, ScenarioError> {
        Self::check(file, source, &|_| None)
    }

    fn check(
        file: PlantScenarioFile,
        source: &str,
        line: &dyn Fn(&str) -> Option<usize>,
    ) -> Result<Self, ScenarioError> {
        let invalid = |key: &str, message: String| ScenarioError::InvalidValue {
            file: source.into(),
            key: key.into(),
            line: line(key),
            message,
        };
        crate::scenario::validate_name(&file.name).map_err(|m| invalid("name", m))?;
        let read = |section: &str, t: &toml::Table| {
            read_table(t.clone()).map_err(|(k, m)| {
                let key = if k.is_empty() {
                    section.to_string()
                } else {
                    format!("{section}.{k}")
                };
                invalid(&key, m)
            })
        };
        input_limit_of(&file.plant).map_err(|m| invalid("plant.input_limit", m))?;
        let plant = read("plant", &without_input_limit(&file.plant))?;
        let model = match &file.model {
            Some(m) if m.contains_key("input_limit") => {
                return Err(invalid(
                    "model.input_limit",
                    "the actuator limits are the true plant's: write them in [plant] (the controller does not know them)".into(),
                ))
            }
            Some(m) => read("model", m)?,
            None => plant.clone(),
        };
        let built_plant = plant.build().map_err(|m| invalid("plant", m))?;
        let built_model = model.build().map_err(|m| invalid("model", m))?;
        if built_plant.size() != built_model.size() {
            return Err(invalid(
                "model",
                format!(
                    "the model has {:?} (states, inputs), the plant {:?}: they must agree",
                    built_model.size(),
                    built_plant.size()
                ),
            ));
        }
        let (n, _) = built_plant.size();
        if file.identification.is_some() {
            if file.policy == AnyPolicySpec::Fixed {
                return Err(invalid(
                    "identification",
                    "the fixed policy is the critic's alone: identification does not apply (use the learned policy)".into(),
                ));
            }
            if built_model.regressor_len().is_none() {
                return Err(invalid(
                    "identification",
                    format!(
                        "online identification needs the model's regressor (dynamics::LinearInParameters); this `{}` model has none{}",
                        model.kind(),
                        if model.kind() == "linear" {
                            " (a linear model is identified when its input acts on its last M states only, B = [0; B₂] with B₂ invertible)"
                        } else {
                            ""
                        }
                    ),
                ));
            }
        }
        if file.guard.is_some() && !(plant.second_order() && model.second_order()) {
            return Err(invalid(
                "guard",
                format!(
                    "the funnel guard pushes q̈ through the inputs and needs a plant whose state is [q; q̇] with one input per q (N = 2M); this `{}` plant is not",
                    plant.kind()
                ),
            ));
        }
        let monte_carlo = match &file.monte_carlo {
            None => None,
            Some(t) => Some(monte_carlo(t, plant.as_ref(), n, &invalid)?),
        };
        let scenario = Self {
            file,
            source: source.into(),
            plant,
            model,
            monte_carlo,
        };
        super::run::check_at_size(&scenario, built_plant, built_model)
            .map_err(|(key, m)| invalid(&key, m))?;
        Ok(scenario)
    }

    /// The run's name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.file.name
    }

    /// The scenario as TOML text (enough to rerun it).
    ///
    /// # Errors
    /// Serialisation errors of `toml`.
    pub fn to_toml(&self) -> anyhow::Result<String> {
        Ok(toml::to_string(&self.file)?)
    }
}

/// `text` with `[controller.buffer]` appended when its `[controller]` table has no `buffer`
/// (the buffer's settings then all take their defaults, as in the arm's files); `None` when
/// nothing is to be added or it cannot be (an inline `controller = { … }`, which must then
/// name its buffer). Appended at the end, the lines of the text are unchanged.
fn with_default_buffer(text: &str) -> Option<String> {
    let table: toml::Table = text.parse().ok()?;
    let controller = table.get("controller")?.as_table()?;
    if controller.contains_key("buffer") {
        return None;
    }
    let appended = format!("{text}\n[controller.buffer]\n");
    appended.parse::<toml::Table>().ok().map(|_| appended)
}

/// The `input_limit` of a `[plant]` table (one actuator limit per input; `None` without it).
///
/// # Errors
/// A value that is not a list of numbers.
pub(crate) fn input_limit_of(table: &toml::Table) -> Result<Option<Vec<f64>>, String> {
    match table.get("input_limit") {
        None => Ok(None),
        Some(v) => numbers(v)
            .map(Some)
            .ok_or_else(|| format!("expected a list of numbers (one limit per input), got {v}")),
    }
}

/// `table` without its `input_limit` (the kind's own keys).
pub(crate) fn without_input_limit(table: &toml::Table) -> toml::Table {
    let mut t = table.clone();
    t.remove("input_limit");
    t
}

/// The 1-based line of the first line of `text` that sets the last segment of `key` in its
/// table (good enough for the flat keys of these checks).
fn key_line(text: &str, key: &str) -> Option<usize> {
    let mut segs: Vec<&str> = key.split('.').collect();
    while segs.last().is_some_and(|s| s.parse::<usize>().is_ok()) {
        segs.pop();
    }
    let (leaf, table) = match segs.as_slice() {
        [] => return None,
        [leaf] => (*leaf, None),
        [table @ .., leaf] => (*leaf, Some(table.join("."))),
    };
    let mut current = String::new();
    for (i, l) in text.lines().enumerate() {
        let t = l.trim();
        if let Some(h) = t.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
            current = h.trim_matches(['[', ']']).trim().to_string();
            if table.as_deref() == Some(current.as_str()) && leaf == current {
                return Some(i + 1);
            }
            if table.is_none() && current == leaf {
                return Some(i + 1);
            }
            continue;
        }
        let sets = t
            .split_once('=')
            .is_some_and(|(k, _)| k.trim().trim_matches('"') == leaf);
        let here = match &table {
            None => current.is_empty(),
            Some(tb) => *tb == current,
        };
        if sets && here {
            return Some(i + 1);
        }
    }
    None
}

fn monte_carlo(
    t: &toml::Table,
    plant: &dyn PlantSpec,
    n: usize,
    invalid: &dyn Fn(&str, String) -> ScenarioError,
) -> Result<MonteCarlo, ScenarioError> {
    let names = plant.parameter_names();
    let mut mc = MonteCarlo {
        spreads: vec![0.0; names.len()],
        x0: Vec::new(),
        x0_abs: Vec::new(),
        scale: 1.0,
    };
    let mut flat = Vec::new();
    flatten("", t, &mut flat);
    for (name, v) in &flat {
        let key = format!("monte_carlo.{name}");
        match name.as_str() {
            "scale" => {
                mc.scale = number(v)
                    .filter(|s| s.is_finite() && *s >= 0.0)
                    .ok_or_else(|| {
                        invalid(&key, format!("must be a finite number >= 0, got {v}"))
                    })?;
            }
            "x0" | "x0_abs" => {
                let list =
                    numbers(v).ok_or_else(|| invalid(&key, "expected a list of numbers".into()))?;
                if !(list.is_empty() || list.len() == n) {
                    return Err(invalid(
                        &key,
                        format!(
                            "expected {n} entries (one per state) or none, got {}",
                            list.len()
                        ),
                    ));
                }
                if let Some(i) = list.iter().position(|s| !(s.is_finite() && *s >= 0.0)) {
                    return Err(invalid(
                        &format!("{key}.{}", i + 1),
                        format!("a spread must be finite and >= 0, got {:?}", list[i]),
                    ));
                }
                if name == "x0" {
                    mc.x0 = list;
                } else {
                    mc.x0_abs = list;
                }
            }
            other => {
                let bare = other.strip_prefix("plant.").unwrap_or(other);
                let Some(k) = names.iter().position(|p| p == bare) else {
                    return Err(invalid(
                        &key,
                        format!(
                            "`{bare}` is not a parameter of the `{}` plant; its parameters: {}",
                            plant.kind(),
                            names.join(", ")
                        ),
                    ));
                };
                mc.spreads[k] = number(v)
                    .ok_or_else(|| invalid(&key, format!("expected a number, got {v}")))?;
            }
        }
    }
    for (name, s) in names.iter().zip(&mc.spreads) {
        let s = s * mc.scale;
        if !(s.is_finite() && (0.0..1.0).contains(&s)) {
            return Err(invalid(
                &format!("monte_carlo.{name}"),
                format!("a relative spread (times scale) must be finite and in [0, 1), got {s:?}"),
            ));
        }
    }
    Ok(mc)
}
