//! Scenario files: one TOML file describes a whole run (plant, model, reference, funnel, cost,
//! basis, critic, recorder, initial weights, step, horizon, output), so that a user can try a
//! gain, a funnel or a model error without recompiling. `cargo xtask run FILE.toml` runs one;
//! `cargo xtask sweep` (see [`crate::sweep`]) varies one; the reproduction suites are scenario
//! files too (`scenarios/*.toml`, embedded with `include_str!`, see [`builtin`]).
//!
//! The schema is the crates' settings types: `[controller]` is a [`control::ControllerSettings`]
//! (cost with its funnel [`ppf::PpfSpec`]s, `R`, `law` = [`critic::LawSettings`], `buffer` =
//! [`critic::BufferSettings`], `initial_weights`), `[plant]` and `[model]` are
//! [`dynamics::ManipulatorParams`]; the rest ([`ScenarioFile`]) is this module's. The full
//! reference is `docs/SCENARIOS.md`.
//!
//! Reading a file ([`load_str`]) checks everything before anything is run or written:
//! - TOML syntax, unknown keys (also inside tables whose type accepts defaults, found with
//!   `serde_ignored`), missing keys and wrong types are [`ScenarioError`]s naming the dotted
//!   key and its line (the `toml` crate's spans turned into line numbers);
//! - every value is then passed through the crates' own constructors (plant validation,
//!   reference, basis, `Controller::new` with its CARE and settings checks, `SimSettings`), and
//!   their typed errors are reported as [`ScenarioError::Rejected`].

pub mod error;
#[doc(hidden)]
pub mod reasons;
pub mod reference;
pub mod spans;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use control::{ControllerSettings, CostSettings};
use critic::PolynomialBasis;
use dynamics::{Manipulator, ManipulatorParams};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sim::SimSettings;
use toml::de::DeTable;
use toml::Spanned;

pub use error::{CrateError, ScenarioError};
pub use reference::{ReferenceSpec, ScenarioReference};
use spans::{dotted, line_of, Segment};

use crate::progress::ProgressBar;

/// The scenario files of the reproduction suites, embedded so that a fresh clone works from
/// any directory: `(name, file text)`.
pub const BUILTIN: [(&str, &str); 14] = [
    (
        "otcp-paper",
        include_str!("../../../scenarios/otcp-paper.toml"),
    ),
    ("pp-paper", include_str!("../../../scenarios/pp-paper.toml")),
    ("otcp", include_str!("../../../scenarios/otcp.toml")),
    ("pp", include_str!("../../../scenarios/pp.toml")),
    (
        "robustness-pp",
        include_str!("../../../scenarios/robustness-pp.toml"),
    ),
    (
        "pp-robust",
        include_str!("../../../scenarios/pp-robust.toml"),
    ),
    (
        "baseline-ppc",
        include_str!("../../../scenarios/baseline-ppc.toml"),
    ),
    (
        "pp-converged",
        include_str!("../../../scenarios/pp-converged.toml"),
    ),
    (
        "baseline-lqr-pp",
        include_str!("../../../scenarios/baseline-lqr-pp.toml"),
    ),
    (
        "pp-learned",
        include_str!("../../../scenarios/pp-learned.toml"),
    ),
    (
        "pp-learned-robust",
        include_str!("../../../scenarios/pp-learned-robust.toml"),
    ),
    (
        "baseline-nmpc",
        include_str!("../../../scenarios/baseline-nmpc.toml"),
    ),
    (
        "nmpc-identified",
        include_str!("../../../scenarios/nmpc-identified.toml"),
    ),
    (
        "baseline-cbf",
        include_str!("../../../scenarios/baseline-cbf.toml"),
    ),
];

/// The embedded scenario file of suite `name`, or of the shipped plant scenario `name`
/// ([`crate::plant::BUILTIN_PLANT_SCENARIOS`]).
#[must_use]
pub fn builtin(name: &str) -> Option<&'static str> {
    BUILTIN
        .iter()
        .chain(crate::plant::BUILTIN_PLANT_SCENARIOS.iter())
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
}

/// A scenario file as written (the schema; see `docs/SCENARIOS.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name of the run: its output folder `DIR/<name>/` and the `suite` key of `metrics.json`
    /// (letters, digits, `-`, `_`, `.`).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The paper's literal configuration the `deviations` are listed against; default: the
    /// PP-OTCP experiment for a prescribed cost, OTCP for a quadratic one.
    #[serde(default)]
    pub compare_with: Option<PaperPreset>,
    /// The true plant, the one that is simulated (all seven parameters); default: the paper's.
    #[serde(default)]
    pub plant: ManipulatorParams,
    /// The plant the controller is designed on (feedforward, LQR start, learning); default:
    /// the same as `plant`.
    #[serde(default)]
    pub model: Option<ManipulatorParams>,
    /// The reference.
    #[serde(default)]
    pub reference: ReferenceSpec,
    /// The critic's basis.
    #[serde(default)]
    pub basis: BasisSpec,
    /// The controller: cost (and funnel), `R`, law, buffer (recorder, replay), initial weights.
    /// Whatever the policy, its cost and `R` are the running cost the loop is judged by.
    pub controller: ControllerSettings,
    /// Which control law runs: the learned controller of `controller` (default) or a
    /// model-free baseline.
    #[serde(default, skip_serializing_if = "PolicySpec::is_learned")]
    pub policy: PolicySpec,
    /// Start, integration step, horizon.
    #[serde(default)]
    pub run: RunSpec,
    /// Files written.
    #[serde(default)]
    pub output: OutputSpec,
    /// Spreads of `cargo xtask sweep --monte-carlo` (ignored by `cargo xtask run`).
    #[serde(default)]
    pub monte_carlo: Option<MonteCarloSpec>,
    /// Online identification of the plant (SPEC §11): when present, the controller's model
    /// (`[model]`) is only the prior; integral concurrent learning replaces it while the run
    /// goes on (every field has a default: `[identification]` alone switches it on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identification: Option<control::IdentificationSettings>,
    /// The funnel guard (`control::guard`): feedback that is zero inside `threshold` of every
    /// bound and grows without limit at the bound. Absent: off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guard: Option<control::GuardSettings>,
    /// Why a setting departs from the paper's literal configuration: dotted scenario key (as
    /// for `--set`) -> reason, listed with the departure in `deviations` (`metrics.json`,
    /// `REPORT.md`). A key must name a compared setting (`controller.*`, `policy.*`, `plant.*`, `model.*`,
    /// `reference.*`, `basis.*`, `run.x0`, `run.dt`, `run.horizon`, `run.trace_period`,
    /// `run.divergence_limit`); a reason for a setting equal to the paper's is not listed.
    #[serde(
        default,
        deserialize_with = "reasons::deserialize",
        skip_serializing_if = "BTreeMap::is_empty"
    )]
    pub deviations: BTreeMap<String, String>,
}

impl ScenarioFile {
    /// Sets the setting at a dotted key (as `--set` and `--vary` name it: `controller.law.k_c`,
    /// array elements 1-based: `run.x0.3`) on the typed file. The value is converted into the
    /// type of the field it lands in (the file as a `toml` value tree, the key set, read back
    /// into this type): a key that names no setting and a value of the wrong type are refused,
    /// and the file is unchanged then. Nothing else is checked here ([`Scenario::new`] checks
    /// the whole).
    ///
    /// # Errors
    /// A message naming the key: not a dotted key, not a setting, a value of the wrong type.
    pub fn set(&mut self, key: &str, value: toml::Value) -> std::result::Result<(), String> {
        let toml::Value::Table(mut table) =
            toml::Value::try_from(&*self).map_err(|e| format!("`{key}`: {e}"))?
        else {
            return Err(format!("`{key}`: a scenario file is not a table"));
        };
        model_from_plant(&mut table, key);
        set_path(&mut table, key, value)?;
        let mut ignored: Vec<String> = Vec::new();
        let file: ScenarioFile =
            serde_ignored::deserialize(toml::Value::Table(table), |p| ignored.push(p.to_string()))
                .map_err(|e| format!("`{key}`: {}", e.message()))?;
        if let Some(p) = ignored.first() {
            return Err(format!("`{p}`: unknown key"));
        }
        *self = file;
        Ok(())
    }

    /// Records why a setting departs from the paper (an entry of `[deviations]`); a key that
    /// is not a compared setting is not recorded (as [`note_reason`] on a file's table).
    pub fn note_reason(&mut self, key: &str, reason: String) {
        if crate::deviations::config_path(key).is_some() {
            self.deviations.insert(key.to_string(), reason);
        }
    }
}

/// The paper's literal experiments (SPEC §6), as reference points for `deviations`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PaperPreset {
    /// [`ControllerSettings::paper_otcp`].
    PaperOtcp,
    /// [`ControllerSettings::paper_pp`].
    PaperPp,
}

impl PaperPreset {
    fn settings(self) -> ControllerSettings {
        match self {
            PaperPreset::PaperOtcp => ControllerSettings::paper_otcp(),
            PaperPreset::PaperPp => ControllerSettings::paper_pp(),
        }
    }
}

/// `[policy]`: the control law of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PolicySpec {
    /// The adaptive-critic controller of `[controller]` (the default). A struct variant, so
    /// that extra keys are rejected.
    Learned {},
    /// The model-free PPC law of SPEC §11 ([`control::LowComplexityPpc`]; every field of
    /// [`control::PpcSettings`] has a default). `[controller]` gives only the cost and `R` it
    /// is judged by; its critic settings are unused.
    Ppc(control::PpcSettings),
    /// The critic of `[controller]` with its initial weights, never updated (no recording, no
    /// learning): e.g. an LQR start as a baseline, or a learned run's final weights given as
    /// `initial_weights = { given = [...] }`.
    Fixed {},
    /// Receding-horizon NMPC of `[controller]`'s cost on `[model]` ([`control::Nmpc`]; every
    /// field of [`control::NmpcSettings`] has a default). With `[identification]`, the
    /// identified model feeds its prediction (`nmpc-identified`). The critic settings of
    /// `[controller]` are unused.
    Nmpc(control::NmpcSettings),
    /// The critic of `[controller]` at its initial weights (as [`PolicySpec::Fixed`]) behind
    /// the CBF-QP safety filter of the cost's funnel on `[model]` ([`control::CbfFiltered`];
    /// every field of [`control::CbfSettings`] has a default).
    Cbf(control::CbfSettings),
}

impl Default for PolicySpec {
    fn default() -> Self {
        PolicySpec::Learned {}
    }
}

impl PolicySpec {
    /// `true` for [`PolicySpec::Learned`].
    #[must_use]
    pub fn is_learned(&self) -> bool {
        matches!(self, PolicySpec::Learned {})
    }
}

/// `[basis]`: the paper's 23 terms, the named representable bases, or monomials by exponent
/// lists over `eta = [e; x_r]` (SPEC §12).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BasisSpec {
    /// SPEC §4 (N = 23). A struct variant, so that extra keys are rejected.
    Paper {},
    /// All `e_i e_j` (N = 10, [`PolynomialBasis::quadratic_e`]).
    QuadraticE {},
    /// The paper's terms and the 12 missing ones (N = 35, [`PolynomialBasis::extended`]).
    Extended {},
    /// `Phi_k = scale_k prod_v eta_v^exponents[k][v]`; each exponent list has 8 entries.
    Polynomial {
        /// One list of 8 exponents per feature.
        exponents: Vec<Vec<u32>>,
        /// One scale per feature; default 1.
        #[serde(default)]
        scales: Option<Vec<f64>>,
    },
}

impl Default for BasisSpec {
    fn default() -> Self {
        BasisSpec::Paper {}
    }
}

/// `[run]`: start and integration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunSpec {
    /// `x(0) = [q1, q2, q̇1, q̇2]` (rad, rad, rad/s, rad/s). Paper: `[0.4, 1.1, 0, 0]`.
    pub x0: Vec<f64>,
    /// RK4 step (s). Default 1e-3.
    pub dt: f64,
    /// Simulated horizon (s). Default 100.
    pub horizon: f64,
    /// Trace row period (s), a multiple of `dt`. Default 0.01.
    pub trace_period: f64,
    /// `max |W_i|` beyond which the run is diverged. Default 1e8.
    pub divergence_limit: f64,
    /// Standard deviations of Gaussian measurement noise on `[q1, q2, q̇1, q̇2]` (rad, rad,
    /// rad/s, rad/s; SPEC §11): what the controller, the identifier and the learning see; the
    /// metrics and the funnel use the true state. Default 0 (none).
    pub measurement_noise: Vec<f64>,
    /// Seed of the measurement noise (a Monte Carlo run derives its own). Default 1.
    pub seed: u64,
}

impl Default for RunSpec {
    fn default() -> Self {
        Self {
            x0: vec![0.4, 1.1, 0.0, 0.0],
            dt: sim::DEFAULT_DT,
            horizon: 100.0,
            trace_period: 0.01,
            divergence_limit: 1e8,
            measurement_noise: vec![0.0; 4],
            seed: 1,
        }
    }
}

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSpec {
    /// Output root when `--out` is not given (the run writes `<dir>/<name>/`). Default
    /// `target/scenarios`.
    pub dir: Option<String>,
    /// Whether to draw the figures (`weights`, `states`, `errors`, `buffer`). Default true.
    pub figures: bool,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            dir: None,
            figures: true,
        }
    }
}

/// `[monte_carlo]`: relative spreads `s` of the TRUE plant's parameters and of `x0`; each run
/// draws `v = v_nominal (1 + s u)`, `u` uniform in `[−1, 1]`; `x0_abs` adds `s u` (for the
/// zero components of `x0`). The model keeps its nominal values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MonteCarloSpec {
    /// Relative spread of `p1`.
    pub p1: f64,
    /// Relative spread of `p2`.
    pub p2: f64,
    /// Relative spread of `p3`.
    pub p3: f64,
    /// Relative spread of `fd1`.
    pub fd1: f64,
    /// Relative spread of `fd2`.
    pub fd2: f64,
    /// Relative spread of `fs1`.
    pub fs1: f64,
    /// Relative spread of `fs2`.
    pub fs2: f64,
    /// Relative spreads of `x0` (4 entries; empty = none).
    pub x0: Vec<f64>,
    /// Absolute spreads of `x0` (4 entries, units of `x`; empty = none).
    pub x0_abs: Vec<f64>,
    /// A factor on every spread above (default 1), so that one key varies the error level:
    /// `--vary monte_carlo.scale=0:1:5 --monte-carlo 20`.
    pub scale: f64,
}

impl Default for MonteCarloSpec {
    fn default() -> Self {
        Self {
            p1: 0.0,
            p2: 0.0,
            p3: 0.0,
            fd1: 0.0,
            fd2: 0.0,
            fs1: 0.0,
            fs2: 0.0,
            x0: Vec::new(),
            x0_abs: Vec::new(),
            scale: 1.0,
        }
    }
}

/// The controller of a scenario: the tracking controller on the model, integrated on the true
/// plant.
pub type ScenarioController =
    control::Controller<Manipulator, ScenarioReference, PolynomialBasis<8>, 4, 2, 8>;

/// The learned controller with the funnel guard of `[guard]` (gain 0, i.e. off, without it).
pub type ScenarioGuarded = control::FunnelGuarded<ScenarioController, Manipulator>;

/// The guarded controller with online identification of its model (`[identification]`); the
/// identifier sees the applied input, guard included.
pub type ScenarioIdentified = control::Identified<ScenarioGuarded, Manipulator, 4, 2, 7>;

/// The fixed-critic policy of a scenario (`[policy] kind = "fixed"`, the final-policy check).
pub type ScenarioFixed = control::Fixed<ScenarioController>;

/// The PPC baseline of a scenario (the model only for the bookkeeping `mu = u − nu`).
pub type ScenarioPpc = control::LowComplexityPpc<Manipulator, ScenarioReference>;

/// The NMPC of a scenario (`[policy] kind = "nmpc"`) on its model.
pub type ScenarioNmpc = control::Nmpc<Manipulator, ScenarioReference, 4, 2, 8>;

/// The NMPC whose model is identified online (`kind = "nmpc"` with `[identification]`).
pub type ScenarioNmpcIdentified = control::Identified<ScenarioNmpc, Manipulator, 4, 2, 7>;

/// The fixed critic behind the CBF-QP filter (`[policy] kind = "cbf"`).
pub type ScenarioCbf = control::CbfFiltered<ScenarioFixed, Manipulator, ScenarioReference, 4, 2, 8>;

/// The controller a scenario simulates on its true plant (built once per run and moved into
/// the simulator: the size difference of the variants is not worth a box).
#[allow(clippy::large_enum_variant)]
pub enum ScenarioLoop {
    /// The learned controller on the fixed model `[model]`.
    Learned(ScenarioGuarded),
    /// The learned controller whose model is identified online.
    Identified(ScenarioIdentified),
    /// `[policy] kind = "ppc"`: the model-free PPC law.
    Ppc(ScenarioPpc),
    /// `[policy] kind = "fixed"`: the critic's policy at its initial weights.
    Fixed(ScenarioFixed),
    /// `[policy] kind = "nmpc"`: receding-horizon NMPC on the fixed model.
    Nmpc(ScenarioNmpc),
    /// `[policy] kind = "nmpc"` with `[identification]`.
    NmpcIdentified(ScenarioNmpcIdentified),
    /// `[policy] kind = "cbf"`: the fixed critic behind the CBF-QP filter.
    Cbf(ScenarioCbf),
}

/// `$body` with `$cl` bound mutably to the concrete loop of a [`ScenarioLoop`], whichever it is
/// (the simulator is generic: one monomorphised run per kind of loop).
macro_rules! with_loop {
    ($loop:expr, $cl:ident => $body:expr) => {
        match $loop {
            ScenarioLoop::Learned(mut $cl) => $body,
            ScenarioLoop::Identified(mut $cl) => $body,
            ScenarioLoop::Ppc(mut $cl) => $body,
            ScenarioLoop::Fixed(mut $cl) => $body,
            ScenarioLoop::Nmpc(mut $cl) => $body,
            ScenarioLoop::NmpcIdentified(mut $cl) => $body,
            ScenarioLoop::Cbf(mut $cl) => $body,
        }
    };
}

/// A checked scenario: every value has passed the crates' constructors, and the closed loop
/// that the check built is kept for the run ([`Scenario::closed_loop`] hands it out once, then
/// builds afresh).
#[derive(Debug, Clone)]
pub struct Scenario {
    file: ScenarioFile,
    source: String,
    plant: Manipulator,
    model: Manipulator,
    reference: ScenarioReference,
    basis: PolynomialBasis<8>,
    sim: SimSettings<4>,
    x0: SVector<f64, 4>,
    built: Built,
}

/// The closed loop a check built, kept until a run takes it. A clone of the scenario starts
/// without one (it may be changed before it runs, as [`Scenario::with_model`] does), and
/// builds its own when asked.
#[derive(Default)]
struct Built(std::sync::Mutex<Option<ScenarioLoop>>);

impl Clone for Built {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl std::fmt::Debug for Built {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kept = self.0.lock().is_ok_and(|b| b.is_some());
        f.debug_struct("Built").field("kept", &kept).finish()
    }
}

impl Built {
    fn keep(&self, cl: ScenarioLoop) {
        if let Ok(mut b) = self.0.lock() {
            *b = Some(cl);
        }
    }

    fn take(&self) -> Option<ScenarioLoop> {
        self.0.lock().ok().and_then(|mut b| b.take())
    }
}

thread_local! {
    /// Controllers built by [`Scenario::controller`] on this thread (the tests count the builds
    /// of a run; one increment per build).
    #[doc(hidden)]
    pub static CONTROLLER_BUILDS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Path segments of a `serde_ignored` path (`Some`/newtype wrappers dropped).
fn ignored_path(p: &serde_ignored::Path<'_>, out: &mut Vec<Segment>) {
    match p {
        serde_ignored::Path::Root => {}
        serde_ignored::Path::Seq { parent, index } => {
            ignored_path(parent, out);
            out.push(Segment::Index(*index));
        }
        serde_ignored::Path::Map { parent, key } => {
            ignored_path(parent, out);
            out.push(Segment::Key(key.clone()));
        }
        serde_ignored::Path::Some { parent }
        | serde_ignored::Path::NewtypeStruct { parent }
        | serde_ignored::Path::NewtypeVariant { parent } => ignored_path(parent, out),
    }
}

/// The name inside the first pair of backticks of `message` after `prefix`.
fn backticked<'a>(message: &'a str, prefix: &str) -> Option<&'a str> {
    let rest = message.strip_prefix(prefix)?;
    let rest = rest.strip_prefix('`')?;
    rest.split('`').next()
}

/// The key path of the table whose value span is exactly `span`.
fn table_with_span(root: &Spanned<DeTable<'_>>, span: &std::ops::Range<usize>) -> Vec<Segment> {
    fn walk(
        v: &toml::de::DeValue<'_>,
        span: &std::ops::Range<usize>,
        path: &mut Vec<Segment>,
    ) -> bool {
        match v {
            toml::de::DeValue::Table(t) => {
                for (k, v) in t {
                    path.push(Segment::Key(k.get_ref().to_string()));
                    if v.span() == *span || walk(v.get_ref(), span, path) {
                        return true;
                    }
                    path.pop();
                }
                false
            }
            toml::de::DeValue::Array(a) => {
                for (i, v) in a.iter().enumerate() {
                    path.push(Segment::Index(i));
                    if v.span() == *span || walk(v.get_ref(), span, path) {
                        return true;
                    }
                    path.pop();
                }
                false
            }
            _ => false,
        }
    }
    let mut path = Vec::new();
    if root.span() == *span {
        return path;
    }
    let doc = toml::de::DeValue::Table(root.get_ref().clone());
    if walk(&doc, span, &mut path) {
        path
    } else {
        spans::path_at(root, span.start)
    }
}

/// An unknown key at `path`; a quoted key with a dot in its name (`"run.horizon"`) is told
/// apart, since it reads as a path and is not one.
fn unknown_key(file: &str, path: &[Segment], line: Option<usize>) -> ScenarioError {
    match path.last() {
        Some(Segment::Key(k)) if k.contains('.') => ScenarioError::QuotedKey {
            file: file.into(),
            key: k.clone(),
            line,
        },
        _ => ScenarioError::UnknownKey {
            file: file.into(),
            key: dotted(path),
            line,
        },
    }
}

fn join(path: &[Segment], key: &str) -> String {
    let p = dotted(path);
    if p.is_empty() {
        key.to_string()
    } else {
        format!("{p}.{key}")
    }
}

/// serde writes a float in full (`1e308` as 309 digits); a backticked number of more than 24
/// characters is written back in the shortest form that round-trips.
fn compact_numbers(message: &str) -> String {
    message
        .split('`')
        .enumerate()
        .map(|(k, part)| match part.parse::<f64>() {
            Ok(v) if k % 2 == 1 && part.len() > 24 => format!("{v:?}"),
            _ => part.to_string(),
        })
        .collect::<Vec<_>>()
        .join("`")
}

/// Turns a deserialisation error of `toml` into a [`ScenarioError`] with the key and line.
fn classify(
    file: &str,
    text: &str,
    root: &Spanned<DeTable<'_>>,
    e: &toml::de::Error,
) -> ScenarioError {
    let message = compact_numbers(e.message().trim());
    let span = e.span().unwrap_or(0..0);
    let line = Some(spans::line_col(text, span.start).0);
    if let Some(field) = backticked(&message, "missing field ") {
        let table = table_with_span(root, &span);
        // Inside an internally tagged table the span is the whole table's: find the element.
        if let Some(path) = spans::refine_missing(root, &table, field) {
            let element = &path[..path.len() - 1];
            return ScenarioError::MissingKey {
                file: file.into(),
                key: dotted(&path),
                line: line_of(text, root, element).or(line),
            };
        }
        return ScenarioError::MissingKey {
            file: file.into(),
            key: join(&table, field),
            line,
        };
    }
    let at = spans::path_at(root, span.start);
    // serde sees a TOML date-time as a map: say what it is.
    if let Some(expected) = message
        .strip_prefix("invalid type: map, ")
        .map(str::to_string)
    {
        let mut dates: Vec<(Vec<Segment>, String)> = spans::subtree(root, &at)
            .into_iter()
            .filter_map(|(p, v)| match v {
                toml::de::DeValue::Datetime(d) => Some((p, d.to_string())),
                _ => None,
            })
            .collect();
        if let toml::de::DeValue::Datetime(d) = spans::value_at_path(root, &at) {
            dates = vec![(at.clone(), d.to_string())];
        }
        if let [(path, date)] = dates.as_slice() {
            let numeric = [
                "f64", "f32", "i64", "u64", "u32", "usize", "integer", "float",
            ]
            .iter()
            .any(|t| expected.contains(t));
            let expected = if numeric {
                "expected a number".to_string()
            } else {
                expected
            };
            return ScenarioError::InvalidValue {
                file: file.into(),
                key: dotted(path),
                line: line_of(text, root, path).or(line),
                message: format!("{expected}, found a date `{date}`"),
            };
        }
    }
    if let Some(path) = spans::refine_invalid_type(root, &at, &message) {
        return ScenarioError::InvalidValue {
            file: file.into(),
            key: dotted(&path),
            line: line_of(text, root, &path).or(line),
            message,
        };
    }
    if let Some(field) = backticked(&message, "unknown field ") {
        let path = match at.last() {
            Some(Segment::Key(k)) if k == field => at,
            // Below the error's position, else anywhere (serde's span of an unknown key
            // can lie in a later table).
            _ => spans::find_key(root, &at, field)
                .or_else(|| spans::find_key(root, &[], field))
                .unwrap_or_else(|| {
                    let mut p = at.clone();
                    p.push(Segment::Key(field.to_string()));
                    p
                }),
        };
        return unknown_key(file, &path, line_of(text, root, &path).or(line));
    }
    if let Some(rest) = message.strip_prefix("unexpected keys in table: ") {
        // toml's own check of enum struct variants; the span is the first unexpected key.
        let field = rest.split(',').next().unwrap_or(rest).trim();
        let key = match at.last() {
            Some(Segment::Key(k)) if k == field => dotted(&at),
            _ => join(&at, field),
        };
        return ScenarioError::UnknownKey {
            file: file.into(),
            key,
            line,
        };
    }
    let one_key = message.contains("wanted exactly 1 element")
        || message.contains("expected map with a single key");
    let at = match spans::refine_empty_table(root, &at) {
        Some(p) if one_key => p,
        _ => at,
    };
    let message = if one_key {
        "this table names one variant, so it takes exactly one key (e.g. `{ sv_max = { eps_new = 0.1 } }`)".to_string()
    } else {
        message
    };
    ScenarioError::InvalidValue {
        file: file.into(),
        key: dotted(&at),
        line,
        message,
    }
}

/// A TOML syntax error of `text` with its line and column.
fn syntax_error(text: &str, file: &str, e: &toml::de::Error) -> ScenarioError {
    let (line, column) = spans::line_col(text, e.span().map_or(0, |s| s.start));
    ScenarioError::Syntax {
        file: file.into(),
        line,
        column,
        message: e.message().trim().to_string(),
    }
}

/// Parses a scenario file's text into its schema, without the crates' checks.
///
/// # Errors
/// [`ScenarioError::Syntax`], [`ScenarioError::UnknownKey`], [`ScenarioError::MissingKey`],
/// [`ScenarioError::InvalidValue`], each with the key and line.
pub fn parse_str(text: &str, file: &str) -> std::result::Result<ScenarioFile, ScenarioError> {
    let root = DeTable::parse(text).map_err(|e| syntax_error(text, file, &e))?;
    let de = toml::Deserializer::from(root.clone());
    let mut ignored: Vec<Vec<Segment>> = Vec::new();
    let parsed: std::result::Result<ScenarioFile, toml::de::Error> =
        serde_ignored::deserialize(de, |p| {
            let mut path = Vec::new();
            ignored_path(&p, &mut path);
            ignored.push(path);
        });
    let parsed = parsed.map_err(|e| classify(file, text, &root, &e))?;
    if let Some(path) = ignored
        .iter()
        .min_by_key(|p| spans::span_of(&root, p).map_or(usize::MAX, |s| s.start))
    {
        return Err(unknown_key(file, path, line_of(text, &root, path)));
    }
    Ok(parsed)
}

/// Reads and checks a scenario from its text ([`parse_str`], then [`Scenario::new`]).
///
/// # Errors
/// Every [`ScenarioError`].
pub fn load_str(text: &str, file: &str) -> std::result::Result<Scenario, ScenarioError> {
    let parsed = parse_str(text, file)?;
    Scenario::with_lines(parsed, file, Some(text))
}

/// The PP cost of the `pp` suite (loose reference barrier), by which every run is ranked
/// (`comparison_cost_integral`, SPEC §7).
#[doc(hidden)]
pub fn ranking_cost() -> std::result::Result<sim::ComparisonCost<4>, control::Error> {
    let pp = ControllerSettings::pp();
    let penalty = match &pp.cost {
        CostSettings::Prescribed(p) => p.penalty::<4>()?,
        CostSettings::Quadratic { .. } => {
            return Err(control::Error::InvalidSetting {
                name: "pp.cost".into(),
                field: None,
                value: f64::NAN,
                reason: "the pp suite must have a prescribed-performance cost".into(),
            })
        }
    };
    Ok(sim::ComparisonCost { penalty, r: pp.r })
}

/// `R`'s diagonal stays where `R`, `R⁻¹` and their products are finite (issue 14 item 11:
/// `r = 1e308` failed in the eigenvalue check as "smallest eigenvalue -inf").
fn check_r(r: &[f64]) -> std::result::Result<(), (String, String)> {
    use crate::limits::MAX_MAGNITUDE;
    match r.iter().position(|v| {
        v.is_finite() && *v > 0.0 && !(1.0 / MAX_MAGNITUDE..=MAX_MAGNITUDE).contains(v)
    }) {
        Some(i0) => Err((
            format!("controller.r.{}", i0 + 1),
            format!(
                "{:e} is outside [1e-150, 1e150], where R, R^-1 and the cost stay finite",
                r[i0]
            ),
        )),
        None => Ok(()),
    }
}

/// Every plant parameter is at most [`crate::limits::MAX_PLANT_PARAMETER`] in magnitude: the
/// manipulator's own check accepts any finite positive inertia and friction, but 1e308 overflows
/// the inertia determinant and the linearisation, and the CARE then failed naming only
/// `controller` (found by the generated bad inputs).
fn check_parameter_magnitudes(
    section: &str,
    p: &ManipulatorParams,
) -> std::result::Result<(), (String, String)> {
    let limit = crate::limits::MAX_PLANT_PARAMETER;
    for (name, v) in dynamics::MANIPULATOR_PARAMETER_NAMES
        .iter()
        .zip(p.to_vector().iter())
    {
        if v.is_finite() && v.abs() > limit {
            return Err((
                format!("{section}.{name}"),
                format!("{v:?} is beyond the limit {limit:e} (SI units; a larger value overflows the inertia determinant and the linearisation)"),
            ));
        }
    }
    Ok(())
}

/// Every funnel bound `alpha_i rho_i(t)` and `beta_i rho_ri(t)` stays below `MAX_MAGNITUDE`,
/// at the start and at the horizon (the PPFs are monotone), so that the barrier and its
/// squares are finite (issue 14 item 11: a reference PPF of 1e308 times `beta = 10` failed in
/// the simulation, naming no key).
fn check_funnel_bounds(
    cost: &control::RunningCost<4, 2>,
    reference_ppf: &control::ReferencePpf,
    horizon: f64,
) -> std::result::Result<(), (String, String)> {
    use crate::limits::MAX_MAGNITUDE;
    for (funnel, weight, ppf) in [
        (cost.error_funnel(), "alpha", "rho"),
        (cost.reference_funnel(), "beta", "the reference PPF"),
    ] {
        let Some(f) = funnel else { continue };
        for i0 in 0..4 {
            for t in [0.0, horizon] {
                let b = f.bound(i0, t);
                if !(b.is_finite() && b.abs() <= MAX_MAGNITUDE) {
                    // The larger factor is the one to blame.
                    let key = if ppf::Ppf::value(f.ppf(i0), t).abs() > f.alpha()[i0].abs() {
                        match (weight, reference_ppf) {
                            ("beta", control::ReferencePpf::Own(_)) => {
                                format!("controller.cost.reference_ppf.own.{}", i0 + 1)
                            }
                            _ => format!("controller.cost.rho.{}", i0 + 1),
                        }
                    } else {
                        format!("controller.cost.{weight}.{}", i0 + 1)
                    };
                    let value = if b.is_finite() {
                        format!("{b:e}")
                    } else {
                        "beyond the range of f64".to_string()
                    };
                    return Err((
                        key,
                        format!(
                            "{weight}_{i} x {ppf}_{i}(t) = {value} at t = {t:?} s; a funnel bound must stay below 1e150",
                            i = i0 + 1
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// The integration step and the trace period fit the horizon (issue 14 item 10): `dt = 1`
/// with a horizon of 0.3 s integrated one step to t = 1 s (a crossing "at t = 0.5 s" was
/// reported past the horizon), and a trace period longer than the horizon gave one row.
fn check_step_against_horizon(
    run: &RunSpec,
    steps: u64,
) -> std::result::Result<(), (&'static str, String)> {
    if run.horizon <= 0.0 {
        return Ok(());
    }
    if run.dt > run.horizon {
        return Err((
            "run.dt",
            format!(
                "dt = {:?} s is longer than the horizon {:?} s",
                run.dt, run.horizon
            ),
        ));
    }
    #[allow(clippy::cast_precision_loss)]
    let end = steps as f64 * run.dt;
    if (end - run.horizon).abs() > 1e-9 * run.horizon {
        return Err((
            "run.horizon",
            format!(
                "the horizon {:?} s is not a whole number of steps of dt = {:?} s ({:.4} steps): the run would end at {end:?} s",
                run.horizon,
                run.dt,
                run.horizon / run.dt
            ),
        ));
    }
    if run.trace_period > run.horizon {
        return Err((
            "run.trace_period",
            format!(
                "the trace period {:?} s is longer than the horizon {:?} s: the trace would hold only the start",
                run.trace_period, run.horizon
            ),
        ));
    }
    Ok(())
}

/// Checks a scenario's `name`, which names its output folder (and that folder's lock and
/// temporaries, `.NAME.lock`, `.NAME.staging-PID`): letters, digits, `-`, `_`, `.`, not `.` or
/// `..`, and at most [`MAX_NAME_LEN`](crate::limits::MAX_NAME_LEN) characters, so that every
/// file name made from it fits the file system's limit of 255 bytes.
///
/// # Errors
/// A message saying what is wrong with it.
pub fn validate_name(name: &str) -> std::result::Result<(), String> {
    use crate::limits::MAX_NAME_LEN;
    let n = name.chars().count();
    if n > MAX_NAME_LEN {
        let shown: String = name.chars().take(40).collect();
        return Err(format!(
            "`{shown}…` is {n} characters long; the limit is {MAX_NAME_LEN} (it names the output folder, its lock and temporaries)"
        ));
    }
    if name.starts_with('.') {
        return Err(format!(
            "`{name}` starts with `.`: names that start with `.` are kept for xtask's own temporaries (`.NAME.lock`, `.NAME.staging-PID`)"
        ));
    }
    let ok = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "`{name}` is not a folder name (letters, digits, `-`, `_`, `.`)"
        ))
    }
}

impl Scenario {
    /// Checks a scenario built in code (errors carry no line numbers).
    #[allow(dead_code)] // the reproduction suites' overrides (--dt, --recorder) come through here
    ///
    /// # Errors
    /// As [`load_str`] after parsing.
    pub fn new(file: ScenarioFile, source: &str) -> std::result::Result<Self, ScenarioError> {
        Self::with_lines(file, source, None)
    }

    #[allow(clippy::too_many_lines)]
    fn with_lines(
        file: ScenarioFile,
        source: &str,
        text: Option<&str>,
    ) -> std::result::Result<Self, ScenarioError> {
        let root = text.and_then(|t| DeTable::parse(t).ok());
        let line = |key: &str| -> Option<usize> {
            let (t, r) = (text?, root.as_ref()?);
            line_of(t, r, &key_path(key))
        };
        // A scenario built in code has no text: its keys are those of its own serialisation.
        let own_text = match text {
            Some(_) => None,
            None => toml::to_string(&file).ok(),
        };
        let own_root = own_text.as_deref().and_then(|t| DeTable::parse(t).ok());
        let keys = root.as_ref().or(own_root.as_ref());
        let invalid = |key: &str, message: String| ScenarioError::InvalidValue {
            file: source.into(),
            key: key.into(),
            line: line(key),
            message,
        };
        let rejected = |section: &str, e: CrateError| {
            // The key of the setting the crate's error names, when the file has it; else the
            // section's.
            let key = keys
                .and_then(|r| rejected_key(r, section, &e))
                .map_or_else(|| section.to_string(), |p| dotted(&p));
            ScenarioError::Rejected {
                file: source.into(),
                line: line(&key).or_else(|| line(section)),
                key,
                error: Box::new(e),
            }
        };

        validate_name(&file.name).map_err(|m| invalid("name", m))?;
        for (section, params) in [("plant", Some(&file.plant)), ("model", file.model.as_ref())] {
            let Some(params) = params else { continue };
            check_parameter_magnitudes(section, params).map_err(|(key, m)| invalid(&key, m))?;
        }
        let plant = file
            .plant
            .validate()
            .map_err(|e| rejected("plant", e.into()))?;
        let model = match &file.model {
            Some(m) => m.validate().map_err(|e| rejected("model", e.into()))?,
            None => plant,
        };
        let reference = file.reference.build().map_err(|e| match e {
            Ok((key, message)) => invalid(&format!("reference.{key}"), message),
            Err(d) => rejected("reference", d.into()),
        })?;
        let basis = match &file.basis {
            BasisSpec::Paper {} => PolynomialBasis::<8>::paper(),
            BasisSpec::QuadraticE {} => PolynomialBasis::<8>::quadratic_e(),
            BasisSpec::Extended {} => PolynomialBasis::<8>::extended(),
            BasisSpec::Polynomial { exponents, scales } => {
                use crate::limits::{MAX_EXPONENT, MAX_FEATURES};
                if exponents.len() > MAX_FEATURES {
                    return Err(invalid(
                        "basis.exponents",
                        format!("{} features; the limit is {MAX_FEATURES}", exponents.len()),
                    ));
                }
                for (k, e) in exponents.iter().enumerate() {
                    if let Some(v) = e.iter().position(|x| *x > MAX_EXPONENT) {
                        return Err(invalid(
                            &format!("basis.exponents.{}.{}", k + 1, v + 1),
                            format!("exponent {} is above the limit {MAX_EXPONENT}", e[v]),
                        ));
                    }
                }
                let mut rows = Vec::with_capacity(exponents.len());
                for (k, e) in exponents.iter().enumerate() {
                    let row: [u32; 8] = e.as_slice().try_into().map_err(|_| {
                        invalid(
                            &format!("basis.exponents.{}", k + 1),
                            format!(
                                "expected 8 exponents (eta = [e1..e4, xr1..xr4]), got {}",
                                e.len()
                            ),
                        )
                    })?;
                    rows.push(row);
                }
                let scales = scales.clone().unwrap_or_else(|| vec![1.0; rows.len()]);
                PolynomialBasis::<8>::new(rows, scales).map_err(|e| rejected("basis", e.into()))?
            }
        };
        let run = &file.run;
        if run.x0.len() != 4 {
            return Err(invalid(
                "run.x0",
                format!(
                    "expected 4 entries [q1, q2, dq1, dq2], got {}",
                    run.x0.len()
                ),
            ));
        }
        if let Some(i0) = run.x0.iter().position(|v| !v.is_finite()) {
            return Err(invalid(
                &format!("run.x0.{}", i0 + 1),
                format!("must be finite, got {:?}", run.x0[i0]),
            ));
        }
        let x0 = SVector::<f64, 4>::from_column_slice(&run.x0);
        if run.measurement_noise.len() != 4 {
            return Err(invalid(
                "run.measurement_noise",
                format!(
                    "expected 4 standard deviations [q1, q2, dq1, dq2], got {}",
                    run.measurement_noise.len()
                ),
            ));
        }
        if let Some(i0) = run
            .measurement_noise
            .iter()
            .position(|v| !(v.is_finite() && *v >= 0.0))
        {
            return Err(invalid(
                &format!("run.measurement_noise.{}", i0 + 1),
                format!(
                    "a standard deviation must be finite and >= 0, got {:?}",
                    run.measurement_noise[i0]
                ),
            ));
        }
        if let Some(id) = &file.identification {
            id.validate()
                .map_err(|e| rejected("identification", e.into()))?;
        }
        if let Some(g) = &file.guard {
            g.validate().map_err(|e| rejected("guard", e.into()))?;
        }

        // The metrics funnel: the cost's own error funnel when it has one, else the PP-OTCP
        // funnel of SPEC §6 (so max_funnel_ratio means the same for every suite).
        check_r(&file.controller.r).map_err(|(key, m)| invalid(&key, m))?;
        // Each PPF alone first: its error names a parameter (`rho_0`) but not which PPF.
        if let CostSettings::Prescribed(p) = &file.controller.cost {
            let own = match &p.reference_ppf {
                control::ReferencePpf::Own(v) => Some(v),
                _ => None,
            };
            for (list, key) in [
                (Some(p.rho.as_slice()), "controller.cost.rho"),
                (own.map(Vec::as_slice), "controller.cost.reference_ppf.own"),
            ] {
                for (i0, spec) in list.into_iter().flatten().enumerate() {
                    spec.build().map_err(|e| {
                        rejected(&format!("{key}.{}", i0 + 1), control::Error::from(e).into())
                    })?;
                }
            }
        }
        let valid = file
            .controller
            .validate::<4, 2>()
            .map_err(|e| rejected("controller", e.into()))?;
        if let PolicySpec::Ppc(ppc) = &file.policy {
            for (list, key) in [(&ppc.rho_q, "policy.rho_q"), (&ppc.rho_v, "policy.rho_v")] {
                for (i0, spec) in list.iter().enumerate() {
                    spec.build().map_err(|e| {
                        rejected(&format!("{key}.{}", i0 + 1), control::Error::from(e).into())
                    })?;
                }
            }
        }
        // The horizon first: the funnel check below evaluates the bounds at it.
        if !(run.horizon.is_finite() && run.horizon > 0.0) {
            return Err(invalid(
                "run.horizon",
                format!(
                    "must be a finite number of seconds > 0, got {:?}",
                    run.horizon
                ),
            ));
        }
        if let CostSettings::Prescribed(p) = &file.controller.cost {
            check_funnel_bounds(valid.cost(), &p.reference_ppf, run.horizon)
                .map_err(|(key, m)| invalid(&key, m))?;
        }
        let mut sim = crate::paper::sim_settings();
        if let Some(f) = valid.cost().error_funnel() {
            sim.metrics_funnel = Some(f.clone());
        }
        sim.dt = run.dt;
        sim.horizon = run.horizon;
        sim.trace_period = run.trace_period;
        sim.divergence_limit = run.divergence_limit;
        sim.comparison_cost = Some(ranking_cost().map_err(|e| rejected("controller", e.into()))?);
        sim.measurement_noise = sim::MeasurementNoise::new(&run.measurement_noise, run.seed)
            .map_err(|e| rejected("run", e.into()))?;
        let (steps, every) = sim.validate().map_err(|e| rejected("run", e.into()))?;
        check_step_against_horizon(run, steps).map_err(|(key, m)| invalid(key, m))?;
        let capacity = file.controller.buffer.capacity;
        if capacity > crate::limits::MAX_BUFFER_CAPACITY {
            return Err(invalid(
                "controller.buffer.capacity",
                format!(
                    "{capacity} points; the limit is {}",
                    crate::limits::MAX_BUFFER_CAPACITY
                ),
            ));
        }
        #[allow(clippy::cast_precision_loss)]
        let (steps, rows) = (steps as f64, (steps / every.max(1)) as f64 + 1.0);
        let bytes = crate::limits::run_bytes(steps, rows, critic::Basis::len(&basis));
        if bytes > crate::limits::MAX_RUN_BYTES {
            return Err(invalid(
                "run.horizon",
                format!(
                    "horizon {:?} s at dt = {:?} s is {steps:.3e} steps ({rows:.3e} trace rows), about {:.1} GiB of recorded data; the limit is {:.0} GiB (shorten the horizon or raise dt / trace_period)",
                    run.horizon,
                    run.dt,
                    bytes / f64::from(1u32 << 30),
                    crate::limits::MAX_RUN_BYTES / f64::from(1u32 << 30)
                ),
            ));
        }
        if let Some(mc) = &file.monte_carlo {
            let spreads = [
                ("p1", mc.p1),
                ("p2", mc.p2),
                ("p3", mc.p3),
                ("fd1", mc.fd1),
                ("fd2", mc.fd2),
                ("fs1", mc.fs1),
                ("fs2", mc.fs2),
            ];
            if !(mc.scale.is_finite() && mc.scale >= 0.0) {
                return Err(invalid(
                    "monte_carlo.scale",
                    format!("must be finite and >= 0, got {:?}", mc.scale),
                ));
            }
            for (k, s) in spreads {
                let s = s * mc.scale;
                if !(s.is_finite() && (0.0..1.0).contains(&s)) {
                    return Err(invalid(
                        &format!("monte_carlo.{k}"),
                        format!(
                            "a relative spread (times scale) must be finite and in [0, 1), got {s:?}"
                        ),
                    ));
                }
            }
            for (k, v) in [("x0", &mc.x0), ("x0_abs", &mc.x0_abs)] {
                if !(v.is_empty() || v.len() == 4) {
                    return Err(invalid(
                        &format!("monte_carlo.{k}"),
                        format!("expected 4 entries or none, got {}", v.len()),
                    ));
                }
                if let Some(i0) = v.iter().position(|s| !(s.is_finite() && *s >= 0.0)) {
                    return Err(invalid(
                        &format!("monte_carlo.{k}.{}", i0 + 1),
                        format!("a spread must be finite and >= 0, got {:?}", v[i0]),
                    ));
                }
            }
        }
        let scenario = Self {
            file,
            source: source.into(),
            plant,
            model,
            reference,
            basis,
            sim,
            x0,
            built: Built::default(),
        };
        // Build the loop once: Controller::new checks the law, the buffer, the sizes (initial
        // weights against the basis) and solves the CARE of an LQR start; the PPC law checks
        // its gains and funnels.
        // A fixed policy is the critic of `[controller]` too; only PPC's law is `[policy]`.
        let key = if matches!(scenario.file.policy, PolicySpec::Ppc(_)) {
            "policy"
        } else {
            "controller"
        };
        // The CARE of an LQR start fails on its Q (0, 1e-308, 1e308): name that key.
        let lqr = matches!(
            scenario.file.controller.initial_weights,
            control::InitialWeights::Lqr { .. }
        );
        let built = scenario.closed_loop().map_err(|e| {
            let care = matches!(
                e,
                control::Error::Critic(
                    critic::Error::NoStabilisingSolution { .. }
                        | critic::Error::NoConvergence { .. }
                        | critic::Error::Decomposition { .. }
                )
            );
            if lqr && care && key == "controller" {
                rejected("controller.initial_weights.lqr.q", e.into())
            } else if let control::Error::InvalidSetting {
                field: Some(field),
                value,
                reason,
                ..
            } = &e
            {
                // The NMPC's and the CBF filter's settings are `[policy]`'s keys (`nmpc.step`
                // is `policy.step`, `cbf.gamma1` is `policy.gamma1`).
                match field
                    .key
                    .strip_prefix("nmpc.")
                    .or_else(|| field.key.strip_prefix("cbf."))
                {
                    Some(key) => {
                        let field = control::Field { key, ..*field };
                        rejected(
                            "policy",
                            control::Error::InvalidSetting {
                                name: field.to_string(),
                                field: Some(field),
                                value: *value,
                                reason: reason.clone(),
                            }
                            .into(),
                        )
                    }
                    None => rejected(key, e.into()),
                }
            } else {
                rejected(key, e.into())
            }
        })?;
        // The checked scenario keeps what it built: its run takes this loop.
        scenario.built.keep(built);
        scenario.check_reasons(text)?;
        Ok(scenario)
    }

    /// The `config` object of a run's `metrics.json`: [`Scenario::config`] with the scenario's
    /// own text (the same for `cargo xtask run` and the in-memory runs).
    ///
    /// # Errors
    /// Serialising the scenario back to TOML.
    pub fn run_config(&self) -> Result<Value> {
        let mut config = self.config();
        if let Some(obj) = config.as_object_mut() {
            obj.insert("scenario".into(), json!(self.to_toml()?));
        }
        Ok(config)
    }

    /// The schema as read.
    #[must_use]
    #[allow(dead_code)] // used by the sweep and the tests
    pub fn file(&self) -> &ScenarioFile {
        &self.file
    }

    /// Where it came from (file name).
    #[must_use]
    #[allow(dead_code)] // used by the sweep and the tests
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The run's name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.file.name
    }

    /// The controller settings.
    #[must_use]
    #[allow(dead_code)] // used by the sweep and the tests
    pub fn settings(&self) -> &ControllerSettings {
        &self.file.controller
    }

    /// The integration settings (with the metrics funnel and ranking cost).
    #[must_use]
    #[allow(dead_code)] // used by the sweep and the tests
    pub fn sim_settings(&self) -> &SimSettings<4> {
        &self.sim
    }

    /// `x(0)`.
    #[must_use]
    #[allow(dead_code)] // used by the sweep and the tests
    pub fn x0(&self) -> SVector<f64, 4> {
        self.x0
    }

    /// A fresh controller on the model plant. An LQR `W0` is projected on the basis by the
    /// paper's rule ([`control::LqrProjection::PaperRule`], SPEC §10) when the basis is the
    /// paper's (`basis.kind = "paper"`), by least squares otherwise.
    ///
    /// # Errors
    /// As [`control::Controller::with_lqr_projection`].
    pub fn controller(&self) -> control::Result<ScenarioController> {
        CONTROLLER_BUILDS.with(|b| b.set(b.get() + 1));
        control::Controller::with_lqr_projection(
            self.model,
            self.reference.clone(),
            self.basis.clone(),
            &self.file.controller,
            self.lqr_projection(),
        )
    }

    /// The projection rule of an LQR `W0`: the paper's for the paper's basis (the rule it
    /// names, SPEC §10), least squares for every other basis.
    #[must_use]
    pub fn lqr_projection(&self) -> control::LqrProjection {
        match self.file.basis {
            BasisSpec::Paper {} => control::LqrProjection::PaperRule,
            _ => control::LqrProjection::LeastSquares,
        }
    }

    /// This scenario with the controller's model replaced by `model` (`[model]` = `model`'s
    /// parameters; everything else, identification and guard included, unchanged): the
    /// known-model twin of a robustness draw (SPEC §15), whose model is the drawn true plant.
    #[must_use]
    pub fn with_model(&self, model: &Manipulator) -> Self {
        let mut twin = self.clone();
        twin.model = *model;
        twin.file.model = Some(*model.params());
        twin
    }

    /// This scenario with the policy-iteration rule's rounds never due (`start = stop =
    /// f64::MAX`; every other setting, identification and guard included, unchanged): the
    /// loop keeps its start policy `W0` for the whole run under the same identifier — the
    /// fixed start a learned run is compared with. `None` when the law has no
    /// policy-iteration rule (the paper's gradient law learns through `k_c`, `k_e`).
    #[must_use]
    pub fn without_learning(&self) -> Option<Self> {
        let mut start = self.clone();
        match &mut start.file.controller.law.rule {
            critic::LawRule::PolicyIteration(pi) => {
                pi.start = f64::MAX;
                pi.stop = Some(f64::MAX);
            }
            _ => return None,
        }
        Some(start)
    }

    /// The plant the controller knows (`[model]`, or `[plant]` when absent).
    #[must_use]
    pub fn model(&self) -> &Manipulator {
        &self.model
    }

    /// The true plant the scenario is simulated on (`[plant]`).
    #[must_use]
    pub fn plant(&self) -> &Manipulator {
        &self.plant
    }

    /// The controller of this scenario's policy (simulated on [`Scenario::plant`], with the
    /// measurement noise of [`Scenario::sim_settings`]): the loop the check built the first
    /// time, a fresh one after.
    ///
    /// # Errors
    /// As [`control::Controller::new`] or [`control::LowComplexityPpc::new`].
    pub fn closed_loop(&self) -> control::Result<ScenarioLoop> {
        self.closed_loop_on(&self.plant)
    }

    /// `f` of the learned controller the check built (kept until the run takes it), else of
    /// a fresh one.
    fn with_controller<T>(&self, f: impl FnOnce(&ScenarioController) -> T) -> control::Result<T> {
        if let Ok(kept) = self.built.0.lock() {
            match kept.as_ref() {
                Some(ScenarioLoop::Learned(g)) => return Ok(f(g.inner())),
                Some(ScenarioLoop::Identified(i)) => return Ok(f(i.inner().inner())),
                Some(ScenarioLoop::Fixed(c)) => return Ok(f(&c.0)),
                _ => {}
            }
        }
        Ok(f(&self.controller()?))
    }

    /// `Err` naming `[identification]` or `[guard]` when either is set, for a policy that
    /// takes neither (`reason` says why).
    fn without_wrappers(&self, reason: &str) -> control::Result<()> {
        let name = if self.file.identification.is_some() {
            "identification"
        } else if self.file.guard.is_some() {
            "guard"
        } else {
            return Ok(());
        };
        Err(control::Error::InvalidSetting {
            name: name.into(),
            field: Some(control::Field::key(name)),
            value: f64::NAN,
            reason: reason.into(),
        })
    }

    /// A fresh controller of this scenario's policy for a run on `truth` (a Monte Carlo
    /// draw: an identifier reports its error against `truth`'s parameters, which it never
    /// sees otherwise).
    ///
    /// # Errors
    /// As [`control::Controller::new`], [`control::Identified::new`] and
    /// [`control::LowComplexityPpc::new`]; [`control::Error::InvalidSetting`] for
    /// `[identification]` with a model-free policy.
    pub fn closed_loop_on(&self, truth: &Manipulator) -> control::Result<ScenarioLoop> {
        // The loop the check built is for the scenario's own plant.
        if truth == &self.plant {
            if let Some(cl) = self.built.take() {
                return Ok(cl);
            }
        }
        if matches!(self.file.policy, PolicySpec::Fixed {}) {
            self.without_wrappers(
                "the fixed policy is the critic's alone: neither identification nor a guard applies",
            )?;
            return Ok(ScenarioLoop::Fixed(control::Fixed(self.controller()?)));
        }
        if let PolicySpec::Nmpc(settings) = &self.file.policy {
            if self.file.guard.is_some() {
                return Err(control::Error::InvalidSetting {
                    name: "guard".into(),
                    field: Some(control::Field::key("guard")),
                    value: f64::NAN,
                    reason: "the nmpc policy keeps the funnel through its own barrier cost: the guard does not apply".into(),
                });
            }
            // The controller's settings are checked as for every policy first (their errors
            // name their keys; the NMPC's own end-cost CARE would only name `Q`), and its
            // fixed LQR-PP policy is what a failed solve falls back to.
            self.controller()?;
            let cost = self.file.controller.validate::<4, 2>()?.cost().clone();
            let problem = control::TrackingProblem::new(self.model, self.reference.clone(), cost)?;
            let nmpc = control::Nmpc::new(problem, *settings)?;
            return Ok(match &self.file.identification {
                None => ScenarioLoop::Nmpc(nmpc),
                Some(id) => {
                    use dynamics::LinearInParameters;
                    ScenarioLoop::NmpcIdentified(control::Identified::new(
                        nmpc,
                        id,
                        Some(truth.parameters()),
                        self.sim.trace_period,
                        self.sim.horizon,
                    )?)
                }
            });
        }
        if let PolicySpec::Cbf(settings) = &self.file.policy {
            self.without_wrappers(
                "the cbf policy is the fixed critic behind its own filter: neither identification nor a guard applies",
            )?;
            let cost = self.file.controller.validate::<4, 2>()?.cost().clone();
            let problem = control::TrackingProblem::new(self.model, self.reference.clone(), cost)?;
            let nominal = control::Fixed(self.controller()?);
            return Ok(ScenarioLoop::Cbf(control::CbfFiltered::new(
                nominal, problem, *settings,
            )?));
        }
        if let PolicySpec::Ppc(p) = &self.file.policy {
            self.without_wrappers("the ppc policy reads no model and has its own funnel law: neither identification nor a guard applies")?;
            let cost = self.file.controller.validate::<4, 2>()?.cost().clone();
            let ppc = control::LowComplexityPpc::new(self.model, self.reference.clone(), cost, p)?;
            return Ok(ScenarioLoop::Ppc(ppc));
        }
        let guard = self.file.guard.unwrap_or(control::GuardSettings {
            gain: 0.0,
            ..control::GuardSettings::default()
        });
        let ctrl = control::FunnelGuarded::new(self.controller()?, &guard)?;
        Ok(match &self.file.identification {
            None => ScenarioLoop::Learned(ctrl),
            Some(id) => {
                use dynamics::LinearInParameters;
                let inner = control::Identified::new(
                    ctrl,
                    id,
                    Some(truth.parameters()),
                    self.sim.trace_period,
                    self.sim.horizon,
                )?;
                ScenarioLoop::Identified(inner)
            }
        })
    }

    /// Simulates the scenario; returns the run and its wall time (s).
    ///
    /// # Errors
    /// Hard errors of the simulator (numerical events are outcomes in the run).
    pub fn simulate(&self, mut progress: impl sim::Observer) -> Result<(sim::Run, f64)> {
        let start = Instant::now();
        let cl = self
            .closed_loop()
            .with_context(|| format!("{}: building the controller", self.source))?;
        // One observer type for every caller: each loop is compiled once, here.
        let observer: &mut dyn FnMut(f64) = &mut |t| progress.progress(t);
        let run = with_loop!(cl, cl => sim::simulate(&self.plant, &mut cl, &self.x0, &self.sim, &mut *observer))
            .with_context(|| format!("{}: simulation", self.source))?;
        Ok((run, start.elapsed().as_secs_f64()))
    }

    /// The critic's basis (the tests read its size).
    #[doc(hidden)]
    #[must_use]
    pub fn basis(&self) -> &PolynomialBasis<8> {
        &self.basis
    }

    /// The basis pre-flight of SPEC §12 for a learning scenario (`None` for a fixed policy):
    /// samples of the reference over the horizon with `e` seeded (`[run] seed`) uniform in
    /// the metrics funnel at `t = 0`, on the controller's model; with the crossing pre-flight
    /// ([`control::crossing_preflight`]) from the run's `x0` at its step, whose warnings join
    /// the basis pre-flight's.
    ///
    /// # Errors
    /// As [`control::basis_preflight`] and [`Scenario::controller`].
    pub fn basis_preflight(&self) -> control::Result<Option<control::BasisPreflight>> {
        if !self.file.policy.is_learned() {
            return Ok(None);
        }
        let settings = control::BasisPreflightSettings {
            horizon: self.sim.horizon,
            seed: self.file.run.seed,
            ..control::BasisPreflightSettings::default()
        };
        let error_box = self
            .sim
            .metrics_funnel
            .as_ref()
            .map_or_else(SVector::zeros, |f| f.bounds(0.0));
        let (p, crossing) = self.with_controller(|controller| {
            (
                control::basis_preflight(controller, &error_box, &settings),
                control::crossing_preflight(
                    controller,
                    &self.x0,
                    &control::CrossingPreflightSettings {
                        dt: self.sim.dt,
                        horizon: self.sim.horizon,
                        seed: self.file.run.seed,
                        ..control::CrossingPreflightSettings::default()
                    },
                ),
            )
        })?;
        let mut p = p?;
        // The crossing pre-flight does not hide the basis pre-flight when it cannot be
        // computed: its error becomes a warning and the key stays null.
        match crossing {
            Ok(crossing) => {
                p.warnings.extend(crossing.warnings.iter().cloned());
                p.crossing = Some(crossing);
            }
            Err(e) => p
                .warnings
                .push(format!("crossing pre-flight not computed: {e}")),
        }
        Ok(Some(p))
    }

    /// This scenario with its policy replaced by the critic fixed at `weights` (no learning,
    /// no guard, no identification: the controller's own `[model]`).
    ///
    /// # Errors
    /// [`control::Error`] when the weights do not fit the basis or are not finite.
    pub fn with_fixed_policy(&self, weights: &[f64]) -> control::Result<Self> {
        let mut fixed = self.clone();
        fixed.file.policy = PolicySpec::Fixed {};
        fixed.file.guard = None;
        fixed.file.identification = None;
        fixed.file.controller.initial_weights = control::InitialWeights::Given(weights.to_vec());
        // Checked by building it, and kept for its run.
        let controller = fixed.controller()?;
        fixed
            .built
            .keep(ScenarioLoop::Fixed(control::Fixed(controller)));
        Ok(fixed)
    }

    /// The final-policy check of SPEC §12: `weights` (a learning run's final weights) as a
    /// fixed policy ([`Scenario::with_fixed_policy`]) from the same `x0` over the same horizon,
    /// on the same true plant and measurement noise.
    ///
    /// # Errors
    /// As [`Scenario::with_fixed_policy`]; hard errors of the simulator.
    pub fn final_policy_check(&self, weights: &[f64]) -> Result<sim::FinalPolicyCheck> {
        let (run, _) = self.with_fixed_policy(weights)?.simulate(&mut |_| {})?;
        Ok(sim::FinalPolicyCheck::of(&run.metrics))
    }

    /// The paper's literal preset the deviations are listed against.
    #[must_use]
    pub fn paper_preset(&self) -> PaperPreset {
        self.file
            .compare_with
            .unwrap_or(match self.file.controller.cost {
                CostSettings::Prescribed(_) => PaperPreset::PaperPp,
                CostSettings::Quadratic { .. } => PaperPreset::PaperOtcp,
            })
    }

    /// The `config` object of `metrics.json` (without the scenario text).
    #[must_use]
    pub fn config(&self) -> Value {
        config_json(&self.file, &self.sim)
    }

    /// The `config` object of the paper's literal configuration this scenario is compared
    /// with ([`Scenario::paper_preset`]).
    fn paper_config(&self) -> Value {
        let mut controller = self.paper_preset().settings();
        if !self.file.policy.is_learned() {
            // A baseline uses only the cost and R of `controller` (a fixed critic also its
            // initial weights): its other critic settings are not departures of anything that
            // runs.
            controller.law = self.file.controller.law.clone();
            controller.buffer = self.file.controller.buffer;
            if !matches!(self.file.policy, PolicySpec::Fixed {} | PolicySpec::Cbf(_)) {
                controller.initial_weights = self.file.controller.initial_weights.clone();
            }
        }
        let paper = ScenarioFile {
            name: String::new(),
            description: String::new(),
            compare_with: None,
            plant: ManipulatorParams::default(),
            model: None,
            reference: ReferenceSpec::Paper {},
            basis: BasisSpec::Paper {},
            controller,
            policy: PolicySpec::Learned {},
            run: RunSpec::default(),
            output: OutputSpec::default(),
            monte_carlo: None,
            identification: None,
            guard: None,
            deviations: BTreeMap::new(),
        };
        let mut sim = self.sim.clone();
        let r = RunSpec::default();
        sim.dt = r.dt;
        sim.horizon = r.horizon;
        sim.trace_period = r.trace_period;
        sim.divergence_limit = r.divergence_limit;
        config_json(&paper, &sim)
    }

    /// Every departure from the paper's literal setting, with the reason the file's
    /// `[deviations]` table gives for it.
    #[must_use]
    pub fn deviations(&self) -> Vec<String> {
        crate::deviations::deviations(&self.paper_config(), &self.config(), &self.file.deviations)
    }

    /// Checks the `[deviations]` table: every key names a compared setting of this scenario or
    /// of the paper's configuration, every reason is text.
    fn check_reasons(&self, text: Option<&str>) -> std::result::Result<(), ScenarioError> {
        let (config, paper) = (self.config(), self.paper_config());
        for (key, why) in &self.file.deviations {
            let problem = match crate::deviations::config_path(key) {
                None => Some(format!(
                    "`{key}` is not a setting compared with the paper (controller.*, policy.*, plant.*, model.*, reference.*, basis.*, run.x0, run.dt, run.horizon, run.trace_period, run.divergence_limit)"
                )),
                Some(p) if !(crate::deviations::has_path(&config, &p)
                    || crate::deviations::has_path(&paper, &p)) =>
                {
                    Some(format!("`{key}` names no setting of this scenario"))
                }
                Some(_) if why.trim().is_empty() => Some("an empty reason".into()),
                Some(_) => None,
            };
            if let Some(message) = problem {
                let line = text.and_then(|t| {
                    let root = DeTable::parse(t).ok()?;
                    let flat = [Segment::Key("deviations".into()), Segment::Key(key.clone())];
                    let nested: Vec<Segment> = std::iter::once("deviations")
                        .chain(key.split('.'))
                        .map(|k| Segment::Key(k.into()))
                        .collect();
                    // span_of falls back to the deepest existing ancestor: the form that is
                    // written is the one found furthest into the file.
                    [&flat[..], &nested[..]]
                        .iter()
                        .filter_map(|p| spans::span_of(&root, p))
                        .map(|s| s.start)
                        .max()
                        .map(|start| spans::line_col(t, start).0)
                });
                return Err(ScenarioError::InvalidValue {
                    file: self.source.clone(),
                    key: format!("deviations.{key}"),
                    line,
                    message,
                });
            }
        }
        Ok(())
    }

    /// The scenario as TOML text (the resolved file: enough to rerun it).
    ///
    /// # Errors
    /// Serialisation errors of `toml`.
    pub fn to_toml(&self) -> Result<String> {
        Ok(toml::to_string(&self.file)?)
    }
}

/// The `config` object of `metrics.json`: controller, plants, reference, basis, start and
/// integration settings.
fn config_json(file: &ScenarioFile, sim: &SimSettings<4>) -> Value {
    let reference = match &file.reference {
        ReferenceSpec::Paper {} => json!("paper: x_r(t) = [0.5 cos 2t, cos t, -sin 2t, -sin t]"),
        other => json!(other),
    };
    let basis = match &file.basis {
        // An object like every other kind, so that `basis.kind` names a setting of every
        // scenario (`--set basis.kind=paper` records its reason under that key).
        BasisSpec::Paper {} => json!({"kind": "paper", "terms": "SPEC §4: the paper's 23 terms"}),
        BasisSpec::QuadraticE {} => {
            json!({"kind": "quadratic_e", "terms": "SPEC §12: all e_i e_j (10)"})
        }
        BasisSpec::Extended {} => {
            json!({"kind": "extended", "terms": "SPEC §12: the paper's 23, e3^2, e4^2, e1e2, e3e4, and e1e2, e3e4 times x_rj^2 (35)"})
        }
        other => json!(other),
    };
    // The policy's keys as in the file (so that `policy.k1.1` names a compared setting), and
    // what it is.
    let mut policy = json!(file.policy);
    if let Some(obj) = policy.as_object_mut() {
        let what = match &file.policy {
            PolicySpec::Learned {} => "the adaptive critic of `controller`",
            PolicySpec::Fixed {} => "the critic of `controller` with its initial weights, never updated (no recording, no learning)",
            PolicySpec::Ppc(_) => "model-free PPC (SPEC §11): v = qd_r - k1 r_q eps_q / (alpha_q rho_q), tau = -k2 r_v eps_v / rho_v; judged by controller.cost and controller.r, mu = u - nu",
            PolicySpec::Nmpc(_) => "receding-horizon NMPC of controller.cost (barrier + mu'R mu, the LQR value of its quadratic approximation as end cost) on the model by iLQR, warm-started from the shifted plan; fallback: the shifted plan, else the LQR law",
            PolicySpec::Cbf(_) => "the critic of `controller` at its initial weights behind a CBF-QP safety filter of the error funnel (high-order CBF on the position errors, first order on the velocity errors; QP on Clarabel)",
        };
        obj.insert("law".into(), json!(what));
    }
    json!({
        "controller": file.controller,
        "policy": policy,
        "plant": file.plant,
        "model_plant": file.model.unwrap_or(file.plant),
        "reference": reference,
        "basis": basis,
        "x0": file.run.x0,
        "dt": sim.dt,
        "horizon_s": sim.horizon,
        "trace_period_s": sim.trace_period,
        "divergence_limit": sim.divergence_limit,
        "identification": file.identification,
        "guard": file.guard,
        "measurement_noise": file.run.measurement_noise,
        "noise_seed": if file.run.measurement_noise.iter().any(|v| *v > 0.0) { json!(file.run.seed) } else { Value::Null },
        "ranking_cost": "the pp suite's PP cost (comparison_cost_integral)",
    })
}

/// The basis pre-flight of a learning run (SPEC §12), its warnings on stderr. A pre-flight that
/// cannot be computed (e.g. regressors beyond the SVD's range for a funnel of 1e149) does not
/// stop the run: it is reported and the key is null.
pub fn basis_preflight_reported(s: &Scenario, pb: &ProgressBar) -> Option<control::BasisPreflight> {
    let preflight = s.basis_preflight().unwrap_or_else(|e| {
        pb.note(&format!("{}: basis pre-flight not computed: {e}", s.name()));
        None
    });
    if let Some(p) = &preflight {
        for w in &p.warnings {
            pb.note(&format!("{}: basis pre-flight: {w}", s.name()));
        }
    }
    preflight
}

/// Sets `basis_preflight`, and after a learning run the final-policy and initial-policy checks
/// (SPEC §12), in a run's record: the same for `cargo xtask run` and the in-memory runs.
///
/// # Errors
/// Hard errors of the checks' runs.
pub fn add_learning_checks(
    s: &Scenario,
    record: &mut crate::record::RunRecord,
    preflight: Option<&control::BasisPreflight>,
    pb: &ProgressBar,
) -> Result<()> {
    let (check, initial) = if s.file.policy.is_learned() {
        let c = s
            .final_policy_check(&record.metrics.final_weights)
            .with_context(|| format!("{}: final-policy check", s.source))?;
        // The same check of W0: what learning is measured against.
        let i = s
            .final_policy_check(&record.metrics.initial_weights)
            .with_context(|| format!("{}: initial-policy check", s.source))?;
        if !c.keeps_funnel() {
            pb.note(&format!(
                    "{}: final-policy check: the final weights as a fixed policy do not keep the funnel (status {}, first violation at {} s)",
                    s.name(),
                    c.status,
                    c.first_violation_time_s
                        .map_or_else(|| "-".into(), crate::sig)
                ));
        }
        (Some(c), Some(i))
    } else {
        (None, None)
    };
    record.basis_preflight = preflight.cloned();
    record.final_policy_check = check;
    record.initial_policy_check = initial;
    Ok(())
}

/// The text of a scenario given by path, by embedded name or as `-` (standard input), with the
/// name used in messages. A path must be a regular file of at most
/// [`MAX_SCENARIO_BYTES`](crate::limits::MAX_SCENARIO_BYTES) (a FIFO, a device or a folder is
/// refused without blocking; `/dev/stdin` is read when it is a regular file, `-` in any case).
///
/// # Errors
/// [`ScenarioError::Io`] when it is neither a readable file nor an embedded name.
pub fn scenario_text(arg: &str) -> std::result::Result<(String, String), ScenarioError> {
    use crate::limits::MAX_SCENARIO_BYTES;
    let path = Path::new(arg);
    // A bare embedded name (no `/`, no `.toml`) is the embedded scenario, whatever the working
    // directory holds (issue 14 item 14: `xtask run pp --out .` wrote a folder `pp` that the
    // next `xtask run pp` tried to read as the file); `./pp` names a file.
    let bare = !arg.contains(['/', '\\']) && !arg.ends_with(".toml");
    if bare {
        if let Some(t) = builtin(arg) {
            if path.is_file() {
                eprintln!(
                    "note: `{arg}` is the embedded scenario; write ./{arg} for the file of that name here"
                );
            }
            return Ok((t.to_string(), format!("scenarios/{arg}.toml (embedded)")));
        }
    }
    let io = |message: String| ScenarioError::Io {
        file: arg.into(),
        message,
    };
    if arg == "-" {
        // Standard input, bounded like a file.
        return crate::limits::read_limited(std::io::stdin().lock(), MAX_SCENARIO_BYTES)
            .map(|t| (t, "<stdin>".to_string()))
            .map_err(|e| match e {
                crate::limits::Limited::TooBig(_) => io(format!(
                    "standard input holds more than the limit of {MAX_SCENARIO_BYTES} bytes"
                )),
                crate::limits::Limited::Io(m) => io(m),
            });
    }
    match std::fs::symlink_metadata(path) {
        Ok(_) => {
            let text = crate::limits::read_text(path, MAX_SCENARIO_BYTES).map_err(|m| {
                io(if path.is_dir() {
                    "is a folder, not a scenario file".into()
                } else if m.contains("FIFO") {
                    format!("{m} (give `-` to read a scenario from standard input)")
                } else {
                    m
                })
            })?;
            return Ok((text, arg.into()));
        }
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(io(crate::limits::io_message(&e)));
        }
        Err(_) => {}
    }
    if let Some(t) = builtin(arg) {
        return Ok((t.to_string(), format!("scenarios/{arg}.toml (embedded)")));
    }
    Err(ScenarioError::Io {
        file: arg.into(),
        message: format!(
            "no such file, and not an embedded scenario ({})",
            BUILTIN
                .iter()
                .chain(crate::plant::BUILTIN_PLANT_SCENARIOS.iter())
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    })
}

/// A `toml` value from the text of a command-line value: a number, a boolean, an array or
/// inline table in TOML syntax, else a string.
#[must_use]
pub fn cli_value(text: &str) -> toml::Value {
    let doc = format!("v = {text}");
    match doc.parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .map_or_else(|| toml::Value::String(text.into()), integral),
        Err(_) => toml::Value::String(text.into()),
    }
}

/// An integral float as an integer (so that counts such as `buffer.capacity` can be set from
/// `30.0`; a float setting accepts an integer).
#[must_use]
pub fn integral(v: toml::Value) -> toml::Value {
    match v {
        toml::Value::Float(f) if f.fract() == 0.0 && f.abs() < 9e15 =>
        {
            #[allow(clippy::cast_possible_truncation)]
            toml::Value::Integer(f as i64)
        }
        other => other,
    }
}

/// Sets the value at a dotted key (array elements 1-based), creating missing tables; an
/// integral float is written as an integer ([`integral`]).
///
/// # Errors
/// A message when the path goes through a value that is neither a table nor an array, or an
/// array index is out of range.
pub fn set_path(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> std::result::Result<(), String> {
    fn set_in(
        t: &mut toml::Table,
        segs: &[&str],
        key: &str,
        value: toml::Value,
    ) -> std::result::Result<(), String> {
        let Some((first, rest)) = segs.split_first() else {
            return Err(format!("`{key}` is not a dotted key"));
        };
        if rest.is_empty() {
            t.insert((*first).to_string(), integral(value));
            return Ok(());
        }
        let child = t
            .entry((*first).to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        set_value(child, rest, key, value)
    }
    fn set_value(
        v: &mut toml::Value,
        segs: &[&str],
        key: &str,
        value: toml::Value,
    ) -> std::result::Result<(), String> {
        match v {
            toml::Value::Table(t) => set_in(t, segs, key, value),
            toml::Value::Array(a) => {
                let Some((first, rest)) = segs.split_first() else {
                    return Err(format!("`{key}` is not a dotted key"));
                };
                let n = a.len();
                let i = match first.parse::<usize>() {
                    Ok(i) if (1..=n).contains(&i) => i - 1,
                    _ => {
                        return Err(format!(
                            "`{first}` in `{key}`: expected an element number 1..={n} of an array"
                        ))
                    }
                };
                if rest.is_empty() {
                    a[i] = value;
                    Ok(())
                } else {
                    set_value(&mut a[i], rest, key, value)
                }
            }
            _ => Err(format!("`{key}`: goes through a value that is not a table")),
        }
    }
    crate::limits::check_key(key).map_err(|e| {
        let shown: String = key.chars().take(60).collect();
        format!("`{shown}…`: {e}")
    })?;
    let segs: Vec<&str> = key.split('.').map(str::trim).collect();
    if segs.iter().any(|s| s.is_empty()) {
        return Err(format!("`{key}` is not a dotted key"));
    }
    set_in(table, &segs, key, value)
}

/// Before one parameter of `[model]` is set in a file without `[model]`: the model is the
/// plant there, so `[model]` starts as a copy of `[plant]` (of its defaults when the file has
/// none), and the one parameter departs from it.
pub(crate) fn model_from_plant(table: &mut toml::Table, key: &str) {
    if !key.trim().starts_with("model.") || table.contains_key("model") {
        return;
    }
    let plant = match table.get("plant") {
        // A plant of a `kind`: its actuator limits stay the plant's (a model has none).
        Some(toml::Value::Table(p)) if p.contains_key("kind") => {
            let mut p = p.clone();
            p.remove("input_limit");
            Some(toml::Value::Table(p))
        }
        Some(p @ toml::Value::Table(_)) => Some(p.clone()),
        Some(_) => None,
        None => toml::Value::try_from(ManipulatorParams::default()).ok(),
    };
    if let Some(p) = plant {
        table.insert("model".into(), p);
    }
}

/// Records in `table`'s `[deviations]` that the setting at `key` departs for `reason` (a
/// command-line override, a sweep's draw): it replaces the file's own reason for that key,
/// which explained another value. Keys that are not compared with the paper are skipped, and
/// so is a `deviations` entry that is not a table (the check of the file reports it).
pub fn note_reason(table: &mut toml::Table, key: &str, reason: String) {
    if crate::deviations::config_path(key).is_none() {
        return;
    }
    let entry = table
        .entry("deviations")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(t) = entry {
        t.insert(key.to_string(), toml::Value::String(reason));
    }
}

/// The setting a crate's typed error rejects, from the variant's typed field: the segments
/// of its key as the crate's settings spell it (`k_c`; `buffer`, `record_period`; `alpha`,
/// `2` for `alpha[2]`) and, where the variant has one, the rejected value. `None` when the
/// error names no setting (a description such as `q[1,2]`, a failure that is no setting's).
#[doc(hidden)]
pub fn rejected_setting(e: &CrateError) -> Option<(Vec<String>, Option<f64>)> {
    /// A typed field's segments: the dotted static key's, then the 1-based index.
    fn segments(key: &str, index: Option<usize>) -> Vec<String> {
        key.split('.')
            .map(str::to_string)
            .chain(index.map(|i| i.to_string()))
            .collect()
    }
    fn ppf_(e: &ppf::Error) -> Option<(Vec<String>, Option<f64>)> {
        match e {
            ppf::Error::InvalidParameter { field, value, .. } => {
                Some((segments(field.key, field.index), Some(*value)))
            }
            _ => None,
        }
    }
    fn critic_(e: &critic::Error) -> Option<(Vec<String>, Option<f64>)> {
        match e {
            critic::Error::InvalidSetting {
                field: Some(f),
                value,
                ..
            } => Some((segments(f.key, f.index), Some(*value))),
            _ => None,
        }
    }
    // A plant's parameter is named by its key (`p1`, `links.2.mass`): the plant kinds'
    // parameters are runtime names, so dynamics carries the key itself.
    fn dynamics_(e: &dynamics::Error) -> Option<(Vec<String>, Option<f64>)> {
        match e {
            dynamics::Error::InvalidParameter { name, value, .. } => {
                Some((segments(name, None), Some(*value)))
            }
            _ => None,
        }
    }
    fn control_(e: &control::Error) -> Option<(Vec<String>, Option<f64>)> {
        match e {
            control::Error::InvalidSetting {
                field: Some(f),
                value,
                ..
            } => Some((segments(f.key, f.index), Some(*value))),
            control::Error::DimensionMismatch { field: Some(f), .. } => {
                Some((segments(f.key, f.index), None))
            }
            control::Error::Ppf(p) => ppf_(p),
            control::Error::Critic(c) => critic_(c),
            control::Error::Dynamics(d) => dynamics_(d),
            _ => None,
        }
    }
    match e {
        CrateError::Control(c) => control_(c),
        CrateError::Critic(c) => critic_(c),
        CrateError::Dynamics(d) => dynamics_(d),
        CrateError::Sim(sim::Error::InvalidSetting {
            field: Some(f),
            value,
            ..
        }) => Some((segments(f.key, f.index), Some(*value))),
        CrateError::Sim(_) => None,
    }
}

/// The key of the file (below `section`) that a crate's error rejects: the key whose dotted
/// path ends with the setting's name (`controller.law.k_c` for `k_c`,
/// `controller.cost.alpha.2` for `alpha[2]`; a leading segment the file does not have, as
/// `prescribed` of `prescribed.alpha`, is dropped), and among several (`rho_0` of four PPFs)
/// the first in the file that holds the rejected value. `None` when the error names no
/// setting or the file has no such key.
fn rejected_key(
    root: &Spanned<DeTable<'_>>,
    section: &str,
    error: &CrateError,
) -> Option<Vec<Segment>> {
    let (segments, value) = rejected_setting(error)?;
    let base = key_path(section);
    let all = spans::subtree(root, &base);
    // The same number (NaN for NaN), as the file writes it.
    let same = |y: f64, x: f64| y.total_cmp(&x).is_eq() || (y.is_nan() && x.is_nan());
    let holds = |v: &toml::de::DeValue<'_>, x: f64| match v {
        toml::de::DeValue::Float(f) => f
            .as_str()
            .replace('_', "")
            .parse::<f64>()
            .is_ok_and(|y| same(y, x)),
        toml::de::DeValue::Integer(i) => {
            i.as_str().replace('_', "").parse::<i64>().is_ok_and(|y| {
                #[allow(clippy::cast_precision_loss)]
                let y = y as f64;
                same(y, x)
            })
        }
        _ => false,
    };
    for skip in 0..segments.len() {
        let tail = &segments[skip..];
        let ends = |p: &[Segment]| {
            let d: Vec<String> = dotted(p).split('.').map(str::to_string).collect();
            d.len() >= tail.len() && d[d.len() - tail.len()..] == *tail
        };
        let mut hits: Vec<&(Vec<Segment>, &toml::de::DeValue<'_>)> =
            all.iter().filter(|(p, _)| ends(p)).collect();
        if hits.is_empty() {
            continue;
        }
        // The nearest to the section first (`rho` of the cost before the `rho` of a PPF
        // below it), then in the order of the file.
        hits.sort_by_key(|(p, _)| {
            (
                p.len(),
                spans::span_of(root, p).map_or(usize::MAX, |s| s.start),
            )
        });
        let pick = value
            .and_then(|x| hits.iter().find(|(_, v)| holds(v, x)))
            .unwrap_or(&hits[0]);
        // A length error of a one-key table (`reference_ppf = { own = [...] }`) is about its
        // array.
        if let (None, toml::de::DeValue::Table(t)) = (value, pick.1) {
            if let (1, Some((k, toml::de::DeValue::Array(_)))) = (
                t.len(),
                t.iter().next().map(|(k, v)| (k.get_ref(), v.get_ref())),
            ) {
                let mut p = pick.0.clone();
                p.push(Segment::Key(k.to_string()));
                return Some(p);
            }
        }
        return Some(pick.0.clone());
    }
    None
}

/// Whether dotted key `inner` is `outer` or below it.
fn is_within(outer: &str, inner: &str) -> bool {
    inner == outer
        || inner
            .strip_prefix(outer)
            .is_some_and(|r| r.starts_with('.'))
}

/// The dotted key (array elements 1-based) as a path.
fn key_path(key: &str) -> Vec<Segment> {
    key.split('.')
        .map(|s| match s.parse::<usize>() {
            Ok(i) if i >= 1 => Segment::Index(i - 1),
            _ => Segment::Key(s.to_string()),
        })
        .collect()
}

/// Places an error found in the text after `--set` overrides where its cause is (issue 14 item
/// 7: lines came from the re-serialised document and were reported under the file's name): a
/// key given by an override `(key, label)` (or a section error that names an override's
/// setting) is reported as coming from that override (`--set KEY=VALUE`), any other key at
/// its line in the original text.
#[must_use]
pub fn relocate(
    e: ScenarioError,
    original: &str,
    file: &str,
    overrides: &[(String, String)],
) -> ScenarioError {
    let Some(key) = e.key().map(str::to_string) else {
        return e;
    };
    let leaf = |k: &str| {
        k.rsplit('.')
            .find(|s| s.parse::<usize>().is_err())
            .unwrap_or(k)
            .to_string()
    };
    // A crate's error about a setting may come from another setting of its table (`rho_0`
    // must exceed the `rho_inf` that was set, `trace_period` must be a multiple of the `dt`
    // that was set): its scope is that table.
    let rejected = match &e {
        ScenarioError::Rejected { error, .. } => Some(error),
        _ => None,
    };
    let scope = match rejected {
        Some(_) if key.contains('.') => key
            .rsplit_once('.')
            .map_or(key.clone(), |(p, _)| p.to_string()),
        _ => key.clone(),
    };
    // The setting the crate's error names, from its typed field (`rho_0` of `rho_0`,
    // `record_period` of `buffer.record_period`).
    let named = rejected
        .and_then(|error| rejected_setting(error))
        .and_then(|(segments, _)| {
            segments
                .into_iter()
                .rev()
                .find(|s| s.parse::<usize>().is_err())
        });
    let in_scope: Vec<&(String, String)> = overrides
        .iter()
        .filter(|(k, _)| is_within(&scope, k))
        .collect();
    // An override at or below the key caused it; for a crate's error, an override of its
    // table that sets the setting it names; else one of its table, when the file alone does
    // not give this error (the override changed what the crate checked against).
    let cause = overrides
        .iter()
        .find(|(k, _)| is_within(k, &key))
        .or_else(|| match rejected {
            None => in_scope.first().copied(),
            Some(_) => in_scope
                .iter()
                .find(|(k, _)| named.as_deref() == Some(leaf(k).as_str()))
                .or_else(|| {
                    let file_alone = load_str(original, file)
                        .err()
                        .and_then(|o| o.key().map(str::to_string));
                    (!in_scope.is_empty() && file_alone.as_deref() != Some(key.as_str()))
                        .then(|| &in_scope[0])
                })
                .copied(),
        });
    if let Some((_, label)) = cause {
        return e.relocated(label, None);
    }
    let line = DeTable::parse(original)
        .ok()
        .and_then(|root| line_of(original, &root, &key_path(&key)));
    e.relocated(file, line)
}

/// One command-line override: `KEY=VALUE`, and the option that gave it as messages name it
/// (`--set KEY=VALUE`, `--horizon 2`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Override {
    /// `KEY=VALUE`.
    pub assignment: String,
    /// The option as the user typed it.
    pub label: String,
}

impl Override {
    /// A `--set KEY=VALUE` option.
    #[must_use]
    pub fn set(assignment: &str) -> Self {
        let label = match assignment.split_once('=') {
            Some((k, v)) => format!("--set {}={}", k.trim(), v.trim()),
            None => format!("--set {assignment}"),
        };
        Self {
            assignment: assignment.to_string(),
            label,
        }
    }

    /// The `(key, label)` of a well-formed override (a malformed one is reported by
    /// [`apply_overrides`]).
    fn keyed(&self) -> Option<(String, String)> {
        let (k, _) = self.assignment.split_once('=')?;
        Some((k.trim().to_string(), self.label.clone()))
    }
}

/// Applies `--set` overrides to `text` and checks the result, with every error placed in the
/// original file or on the `--set` that caused it ([`relocate`]); returns the new text and
/// the scenario.
///
/// # Errors
/// As [`apply_sets`] and [`load_str`].
pub fn load_with_sets(text: &str, file: &str, sets: &[String]) -> Result<(String, Scenario)> {
    let overrides: Vec<Override> = sets.iter().map(|s| Override::set(s)).collect();
    load_with_overrides(text, file, &overrides)
}

/// [`load_with_sets`] for overrides that other options stand for (`--horizon H` is
/// `run.horizon=H`), each error naming the option that gave the value.
///
/// # Errors
/// As [`apply_overrides`] and [`load_str`].
pub fn load_with_overrides(
    text: &str,
    file: &str,
    overrides: &[Override],
) -> Result<(String, Scenario)> {
    let edited = apply_overrides(text, file, overrides)?;
    let keyed: Vec<(String, String)> = overrides.iter().filter_map(Override::keyed).collect();
    let scenario = load_str(&edited, file).map_err(|e| relocate(e, text, file, &keyed))?;
    Ok((edited, scenario))
}

/// Applies `KEY=VALUE` overrides to a scenario's text; returns the new text.
///
/// # Errors
/// A syntax error of the base text, a malformed assignment, or a path that cannot be set.
pub fn apply_sets(text: &str, file: &str, sets: &[String]) -> Result<String> {
    let overrides: Vec<Override> = sets.iter().map(|s| Override::set(s)).collect();
    apply_overrides(text, file, &overrides)
}

/// [`apply_sets`] for labelled overrides: a malformed one is named by its label, and the
/// `[deviations]` reason of each names the option that gave it.
///
/// # Errors
/// As [`apply_sets`].
pub fn apply_overrides(text: &str, file: &str, overrides: &[Override]) -> Result<String> {
    if overrides.is_empty() {
        return Ok(text.to_string());
    }
    // A syntax error of the file is reported with its line and column, as without --set.
    DeTable::parse(text).map_err(|e| syntax_error(text, file, &e))?;
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| anyhow::anyhow!("{file}: {}", e.message()))?;
    for o in overrides {
        let (k, v) = o
            .assignment
            .split_once('=')
            .ok_or_else(|| crate::usage(format!("{}: expected KEY=VALUE", o.label)))?;
        let (k, v) = (k.trim(), v.trim());
        model_from_plant(&mut table, k);
        set_path(&mut table, k, cli_value(v))
            .map_err(|e| crate::usage(format!("{}: {e}", o.label)))?;
        note_reason(
            &mut table,
            k,
            format!("set on the command line (`{}`)", o.label),
        );
    }
    Ok(toml::to_string(&table)?)
}

/// The run's cost as the summaries print it: a run that stopped before its horizon has the
/// integral up to the stop, marked as not comparable with a run that went on.
fn cost_text(m: &crate::record::RunRecord) -> String {
    match m.metrics.cost_integral {
        None => "n/a (undefined past a barrier)".into(),
        Some(c) if m.completed() => crate::sig(c),
        Some(c) => format!(
            "{} up to the stop (not comparable: the run ended before its horizon)",
            crate::sig(c)
        ),
    }
}

/// The one-line summary of a run on stdout: plain numbers, `none` / `n/a` where a metric does
/// not apply (never Rust debug output).
#[must_use]
pub fn run_summary(name: &str, m: &crate::record::RunRecord) -> String {
    let num = |v: Option<f64>, unit: &str, absent: &str| {
        v.map_or_else(
            || absent.to_string(),
            |v| format!("{}{unit}", crate::sig(v)),
        )
    };
    let ratios = m
        .metrics
        .max_funnel_ratio
        .iter()
        .map(|v| {
            if v.is_finite() {
                crate::sig(*v)
            } else {
                "n/a".into()
            }
        })
        .collect::<Vec<_>>()
        .join(", ");
    format!(
        "{name}: status {}, t_end {}, max funnel ratio [{ratios}], first violation {}, cost {}, wall {}",
        m.metrics.status,
        num(Some(m.metrics.t_end_s).filter(|t| t.is_finite()), " s", "n/a"),
        num(m.metrics.first_violation_time_s, " s", "none"),
        cost_text(m),
        num(Some(m.wall_time_s).filter(|t| t.is_finite()), " s", "n/a"),
    )
}
