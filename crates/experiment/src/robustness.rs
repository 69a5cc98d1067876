//! The robustness study (SPEC §11, suite `robustness`): every controller on the same seeded
//! draws of the true plant at error levels `L`, and one row with measurement noise.
//!
//! Draw `k` of level `L`: each of the seven parameters uniform in `[(1 − L) θ_i, (1 + L) θ_i]`
//! from the SplitMix64 stream of `run_seed(seed, k)` (the same `u` for every level, so levels
//! are nested and every controller sees the same plants); a draw whose `M` is not positive
//! definite is redrawn from the same stream (counted). The model stays nominal.

use std::path::Path;

use anyhow::{Context, Result};
use control::{ComputedTorquePd, Fixed};
use dynamics::{LinearInParameters, Manipulator, ManipulatorParams, PaperReference};
use nalgebra::SVector;
use rayon::prelude::*;
use serde::Serialize;
use serde_json::{json, Value};

use crate::progress::ProgressBar;
use crate::scenario::{self, Scenario, ScenarioLoop};
use crate::sweep::{run_seed, SplitMix64};

/// Error levels of the study (SPEC §11).
pub const LEVELS: [f64; 6] = [0.0, 0.05, 0.1, 0.2, 0.3, 0.5];
/// Controllers the study runs when none is chosen ([`OPTIONAL_CONTROLLERS`] only on request).
#[must_use]
pub fn default_controller(name: &str) -> bool {
    !OPTIONAL_CONTROLLERS.contains(&name)
}
/// Controllers of the study run only when named (`--robustness-controller`): the
/// policy-iteration rule's rollouts make a run about four times slower than `pp-robust`'s.
/// The NMPC solves a horizon problem every 25 ms (about 4 s of CPU per simulated 100 s, 40
/// times a fixed policy's; `docs/BASELINES.md`), so `baseline-nmpc` and `nmpc-identified`
/// are optional too, run at fewer draws (`--robustness-draws 20`).
pub const OPTIONAL_CONTROLLERS: [&str; 3] =
    ["pp-learned-robust", "baseline-nmpc", "nmpc-identified"];
/// Controllers of the study, in the order of the table.
pub const CONTROLLERS: [&str; 9] = [
    "pp",
    "pp-robust",
    "pp-learned-robust",
    "baseline-lqr",
    "baseline-ctpd",
    "baseline-ppc",
    "baseline-nmpc",
    "nmpc-identified",
    "baseline-cbf",
];
/// Level and noise (rad, rad/s on every state) of the extra row.
pub const NOISE_ROW: (f64, f64) = (0.2, 1e-3);

/// The rows of the study a run computes: a subset of [`LEVELS`] and whether the noise row
/// ([`NOISE_ROW`]) runs. [`Rows::all`] is the study of SPEC §11; a subset is for a check that
/// needs only some rows (CI's pins read levels 0, ±5 % and ±20 %). `summary.json` keeps one
/// entry per level of [`LEVELS`] either way, `null` for a row not run, and names the rows run
/// (`levels_run`, `noise_row_run`), so that a pointer means the same level in any summary.
#[derive(Debug, Clone, PartialEq)]
pub struct Rows {
    levels: Vec<f64>,
    noise: bool,
}

impl Default for Rows {
    fn default() -> Self {
        Self::all()
    }
}

impl Rows {
    /// Every level and the noise row.
    #[must_use]
    pub fn all() -> Self {
        Self {
            levels: LEVELS.to_vec(),
            noise: true,
        }
    }

    /// The rows named by `names` (`--robustness-level`): each a level of [`LEVELS`] as a
    /// fraction (`0.2`) or a percentage (`20%`), or `noise` for the noise row; none names
    /// every row.
    ///
    /// # Errors
    /// A [`crate::UsageError`] naming a name that is neither, with the valid ones.
    pub fn parse(names: &[String]) -> Result<Self> {
        if names.is_empty() {
            return Ok(Self::all());
        }
        let mut rows = Self {
            levels: Vec::new(),
            noise: false,
        };
        for name in names {
            let n = name.trim();
            if n == "noise" {
                rows.noise = true;
                continue;
            }
            let value = match n.strip_suffix('%') {
                Some(p) => p.trim().parse::<f64>().map(|v| v / 100.0),
                None => n.parse::<f64>(),
            };
            match value
                .ok()
                .and_then(|v| LEVELS.iter().copied().find(|l| (l - v).abs() < 1e-9))
            {
                Some(l) if !rows.levels.contains(&l) => rows.levels.push(l),
                Some(_) => {}
                None => {
                    return Err(crate::usage(format!(
                        "unknown robustness level `{name}`; the levels are {} (or as percentages, `20%`) and `noise` (the ±{:.0} % row with noise {:.0e})",
                        LEVELS.map(|l| l.to_string()).join(", "),
                        NOISE_ROW.0 * 100.0,
                        NOISE_ROW.1
                    )))
                }
            }
        }
        rows.levels
            .sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
        Ok(rows)
    }

    /// Whether level `level` (of [`LEVELS`]) runs.
    #[must_use]
    pub fn runs_level(&self, level: f64) -> bool {
        self.levels.iter().any(|l| l.to_bits() == level.to_bits())
    }

    /// Whether the noise row runs.
    #[must_use]
    pub fn runs_noise(&self) -> bool {
        self.noise
    }

    /// The levels that run, in increasing order.
    #[must_use]
    pub fn levels(&self) -> &[f64] {
        &self.levels
    }

    /// Whether every row runs: each level of [`LEVELS`] and the noise row.
    #[must_use]
    pub fn is_all(&self) -> bool {
        self.noise && self.levels.len() == LEVELS.len()
    }
}

/// One closed-loop run of the study.
#[derive(Debug, Clone, Serialize)]
pub struct StudyRun {
    /// Controller.
    pub controller: String,
    /// Error level.
    pub level: f64,
    /// Measurement noise (0: none).
    pub noise: f64,
    /// Draw index.
    pub draw: usize,
    /// Status of the run.
    pub status: sim::Status,
    /// Whether the funnel was kept over the whole horizon.
    pub kept: bool,
    /// First time the funnel was left (every run of the study ends there).
    pub first_violation_s: Option<f64>,
    /// Largest funnel ratio over the components (up to the first violation, where the run
    /// ends).
    pub max_funnel_ratio: f64,
    /// PP cost (`comparison_cost_integral`; `None` when the funnel was left).
    pub cost: Option<f64>,
    /// For an identified loop: first time after which `θ̂` stays within 1 % of the truth.
    pub time_to_1pct_s: Option<f64>,
    /// For an identified loop: `max_i |θ̂_i − θ_i| / |θ_i|` at the end.
    pub rel_error_final: Option<f64>,
    /// For a learned controller whose run kept the funnel: the PP cost of its known-model twin
    /// (the same settings with the controller's model = this draw's true plant, SPEC §15), when
    /// the twin kept the funnel too; `None` for a fixed policy, a run that left the funnel (its
    /// twin is not run) or a twin that left it.
    pub twin_cost: Option<f64>,
    /// `cost / twin_cost`: what not knowing the plant cost this draw (1 at level 0).
    pub regret: Option<f64>,
    /// The PP cost of the true problem (`μ = u − ν` with the drawn true plant's feedforward,
    /// [`crate::true_cost`]), when the funnel was kept. `cost` charges `u − ν̂` with the
    /// controller's own model's feedforward instead; for a controller whose model is the
    /// truth the two agree.
    pub true_cost: Option<f64>,
    /// The twin's `true_cost` (equal to its `twin_cost` up to the estimate's drift).
    pub twin_true_cost: Option<f64>,
    /// `true_cost / twin_true_cost`: the regret on the true problem's cost.
    pub true_regret: Option<f64>,
    /// For a controller in [`WITH_START`]: the PP cost of its fixed start on this draw — the
    /// same loop (identification and guard included) with learning off
    /// ([`Scenario::without_learning`]), when it kept the funnel.
    pub start_cost: Option<f64>,
    /// The fixed start's `true_cost`.
    pub start_true_cost: Option<f64>,
    /// Wall time (s) of the closed loop that gave this row (its twin included).
    pub wall_s: f64,
    /// The draw whose closed loop this row repeats, when its true plant and noise are the
    /// same to the bit (every draw at level 0): that loop ran once, its result is this row's
    /// too, and `wall_s` is its time. `None` for a row that ran itself.
    pub reused_from_draw: Option<usize>,
}

/// What decides the result of one closed loop of the study: the controller, the true plant's
/// parameters to the bit, and the noise (its level, and its seed when there is noise). Every
/// other input is the same for all draws, so two cases with one key are one closed loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[doc(hidden)]
pub struct LoopKey {
    controller: usize,
    plant: [u64; 7],
    noise: u64,
    noise_seed: Option<u64>,
}

impl LoopKey {
    #[doc(hidden)]
    pub fn of(controller: usize, truth: &Manipulator, noise: f64, noise_seed: u64) -> Self {
        let theta = truth.parameters();
        Self {
            controller,
            plant: std::array::from_fn(|i| theta[i].to_bits()),
            // 0.0 and -0.0 are both "no noise".
            noise: if noise == 0.0 { 0 } else { noise.to_bits() },
            noise_seed: (noise != 0.0).then_some(noise_seed),
        }
    }
}

/// Indices of the cases that must run (the first of each key), and for every case the
/// position of its key among them.
#[doc(hidden)]
pub fn distinct_loops(keys: &[LoopKey]) -> (Vec<usize>, Vec<usize>) {
    let mut first = Vec::new();
    let mut seen = std::collections::HashMap::new();
    let of = keys
        .iter()
        .enumerate()
        .map(|(i, key)| {
            *seen.entry(*key).or_insert_with(|| {
                first.push(i);
                first.len() - 1
            })
        })
        .collect();
    (first, of)
}

/// The true plant of draw `k` at level `level`, and how many draws were refused.
#[must_use]
pub fn draw_plant(seed: u64, k: usize, level: f64) -> (Manipulator, usize) {
    let nominal = Manipulator::paper().parameters();
    let mut g = SplitMix64::new(run_seed(seed, k));
    for redraws in 0..1000 {
        let theta = SVector::<f64, 7>::from_fn(|i, _| nominal[i] * (1.0 + level * g.symmetric()));
        if let Ok(m) = ManipulatorParams::from_vector(&theta).validate() {
            return (m, redraws);
        }
    }
    (Manipulator::paper(), 1000)
}

/// The study's scenario files (embedded): the learned controllers and the PPC baseline.
struct Files {
    pp: Scenario,
    robust: Scenario,
    learned: Scenario,
    ppc: Scenario,
    nmpc: Scenario,
    nmpc_identified: Scenario,
    cbf: Scenario,
}

#[doc(hidden)]
pub fn loaded(name: &str) -> Result<Scenario> {
    let text = scenario::builtin(name).with_context(|| format!("embedded scenario {name}"))?;
    Ok(scenario::load_str(text, &format!("{name}.toml"))?)
}

/// The controllers of the study that learn, and so get a known-model twin per draw.
pub const LEARNED: [&str; 3] = ["pp", "pp-robust", "pp-learned-robust"];

/// The controllers of the study whose learning can be switched off while everything else
/// stays (a policy-iteration rule): each draw also runs their fixed start under the same
/// identifier, `start_cost` (a start on the nominal model without identification loses the
/// funnel on drawn plants, so it is no yardstick).
pub const WITH_START: [&str; 1] = ["pp-learned-robust"];

/// What one case of the study gives: the run, its identification summary and true-problem
/// cost, for a learned controller its known-model twin's metrics and true-problem cost, and
/// for one of [`WITH_START`] its fixed start's.
struct CaseResult {
    ran: Ran,
    twin: Option<(sim::Metrics, Option<f64>)>,
    start: Option<(sim::Metrics, Option<f64>)>,
}

/// Which loop of a case [`run_one`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Variant {
    /// The controller as its scenario says (model nominal).
    Run,
    /// The known-model twin: the model is the drawn true plant.
    Twin,
    /// The fixed start: learning off, model nominal, identification as in `Run`.
    Start,
}

/// A run's PP cost when it kept the funnel over the whole horizon (`None` otherwise: a
/// stopped run's cost is not comparable).
fn kept_cost(m: &sim::Metrics) -> Option<f64> {
    (m.status.is_completed() && m.first_violation_time_s.is_none())
        .then_some(m.comparison_cost_integral)
        .flatten()
}

/// Runs `controller` on `truth`, and for a learned controller its known-model twin: the same
/// scenario with `[model]` = `truth`. When the model already is `truth` to the bit (every
/// level-0 draw), the run is its own twin.
///
/// The twin runs only for a run that kept the funnel: the regret is defined on kept draws
/// alone (SPEC §15), and a run that left the funnel has no cost to divide (SPEC §17: its
/// outcome is decided at the violation). Its row's `twin_cost` and `twin_true_cost` are then
/// empty. Most `pp` runs under plant error leave the funnel within seconds: without their
/// full-length twins `pp`'s share of the 100-draw study fell from 651 to 65 CPU-s.
fn run_case(
    controller: &str,
    files: &Files,
    truth: &Manipulator,
    sigma: f64,
    noise_seed: u64,
) -> Result<CaseResult> {
    let ran = run_one(controller, files, truth, sigma, noise_seed, Variant::Run)?;
    let twin = if LEARNED.contains(&controller) && kept_cost(&ran.run.metrics).is_some() {
        let same =
            files.pp.model().parameters().map(f64::to_bits) == truth.parameters().map(f64::to_bits);
        Some(if same {
            (ran.run.metrics.clone(), ran.true_cost)
        } else {
            let t = run_one(controller, files, truth, sigma, noise_seed, Variant::Twin)?;
            (t.run.metrics, t.true_cost)
        })
    } else {
        None
    };
    let start = if WITH_START.contains(&controller) {
        let t = run_one(controller, files, truth, sigma, noise_seed, Variant::Start)?;
        Some((t.run.metrics, t.true_cost))
    } else {
        None
    };
    Ok(CaseResult { ran, twin, start })
}

/// One closed loop of the study: the run, its identification summary, and the PP cost of
/// the true problem ([`crate::true_cost`]; `None` when the funnel was left).
struct Ran {
    run: sim::Run,
    id: Option<control::IdentificationSummary>,
    true_cost: Option<f64>,
}

/// `cl` on `truth`, with the true problem's PP cost integrated alongside.
#[doc(hidden)]
pub fn simulate_true<C: control::ControlLaw<4, 2>>(
    truth: &Manipulator,
    cl: C,
    x0: &SVector<f64, 4>,
    settings: &sim::SimSettings<4>,
) -> Result<(sim::Run, Option<f64>, C)> {
    let cost = settings
        .comparison_cost
        .as_ref()
        .context("the study's settings have the ranking cost")?;
    let mut wrapped = crate::true_cost::TrueCost::new(cl, truth, PaperReference, cost);
    let run = sim::simulate(truth, &mut wrapped, x0, settings, ())?;
    let kept = run.metrics.status.is_completed() && run.metrics.first_violation_time_s.is_none();
    let true_cost = wrapped.integral().filter(|_| kept);
    Ok((run, true_cost, wrapped.into_inner()))
}

/// A loop without identification.
fn plain<C>((run, true_cost, _): (sim::Run, Option<f64>, C)) -> Ran {
    Ran {
        run,
        id: None,
        true_cost,
    }
}

/// Runs `controller` on `truth` with noise `sigma` on every state; as its twin on a model that
/// is `truth` itself, as its start with learning off.
fn run_one(
    controller: &str,
    files: &Files,
    truth: &Manipulator,
    sigma: f64,
    noise_seed: u64,
    variant: Variant,
) -> Result<Ran> {
    let pp = &files.pp;
    let x0 = pp.x0();
    // Every controller on the pp suite's settings, with this level's noise. No trace: the
    // study reads the metrics alone, which are bit-identical without it (sim's tests), and
    // the trace rows' buffer diagnostics were a tenth of a learning run. Every run ends at its
    // first sample outside the funnel (SPEC §17): its outcome is decided there (not kept, no
    // cost), and a fixed policy would otherwise go on for the rest of the 100 s.
    let settings = &pp
        .sim_settings()
        .clone()
        .with_measurement_noise(&[sigma; 4], noise_seed)?
        .without_trace()
        .stopping_at_first_violation();
    let cost = || -> Result<control::RunningCost<4, 2>> {
        Ok(pp.settings().validate::<4, 2>()?.cost().clone())
    };
    Ok(match controller {
        "pp" | "pp-robust" | "pp-learned-robust" | "baseline-ppc" | "baseline-nmpc"
        | "nmpc-identified" | "baseline-cbf" => {
            let s = match controller {
                "pp" => pp,
                "pp-robust" => &files.robust,
                "pp-learned-robust" => &files.learned,
                "baseline-nmpc" => &files.nmpc,
                "nmpc-identified" => &files.nmpc_identified,
                "baseline-cbf" => &files.cbf,
                _ => &files.ppc,
            };
            let varied;
            let s = match variant {
                Variant::Run => s,
                Variant::Twin => {
                    varied = s.with_model(truth);
                    &varied
                }
                Variant::Start => {
                    varied = s.without_learning().with_context(|| {
                        format!("{controller}: no policy-iteration rule to switch off")
                    })?;
                    &varied
                }
            };
            match s.closed_loop_on(truth)? {
                ScenarioLoop::Learned(cl) => plain(simulate_true(truth, cl, &x0, settings)?),
                ScenarioLoop::Identified(cl) => {
                    let (run, true_cost, cl) = simulate_true(truth, cl, &x0, settings)?;
                    Ran {
                        run,
                        id: Some(cl.summary()),
                        true_cost,
                    }
                }
                ScenarioLoop::Ppc(cl) => plain(simulate_true(truth, cl, &x0, settings)?),
                ScenarioLoop::Fixed(cl) => plain(simulate_true(truth, cl, &x0, settings)?),
                ScenarioLoop::Nmpc(cl) => plain(simulate_true(truth, cl, &x0, settings)?),
                ScenarioLoop::NmpcIdentified(cl) => {
                    let (run, true_cost, cl) = simulate_true(truth, cl, &x0, settings)?;
                    Ran {
                        run,
                        id: Some(cl.summary()),
                        true_cost,
                    }
                }
                ScenarioLoop::Cbf(cl) => plain(simulate_true(truth, cl, &x0, settings)?),
            }
        }
        "baseline-lqr" => plain(simulate_true(
            truth,
            Fixed(pp.controller()?),
            &x0,
            settings,
        )?),
        "baseline-ctpd" => plain(simulate_true(
            truth,
            ComputedTorquePd::new(Manipulator::paper(), PaperReference, cost()?)?,
            &x0,
            settings,
        )?),
        other => anyhow::bail!("unknown controller {other}"),
    })
}

/// Whether any run of controller `c` identified its model.
fn r_has_id(runs: &[StudyRun], c: &str) -> bool {
    runs.iter()
        .any(|r| r.controller == c && r.rel_error_final.is_some())
}

#[doc(hidden)]
pub fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// The quartiles `[q1, median, q3]` of the finite values (linear interpolation between order
/// statistics, numpy's default), or `None` when there is none.
#[doc(hidden)]
pub fn quartiles(mut v: Vec<f64>) -> Option<[f64; 3]> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |p: f64| {
        let h = p * (v.len() - 1) as f64;
        let (lo, frac) = (h.floor() as usize, h - h.floor());
        let hi = (lo + 1).min(v.len() - 1);
        v[lo] + frac * (v[hi] - v[lo])
    };
    Some([at(0.25), at(0.5), at(0.75)])
}

/// The regret a learned controller may have and still count as without a second mode
/// (issue target: `regret <= 1.2` in >= 95 % of the kept draws).
pub const REGRET_BOUND: f64 = 1.2;

/// The share of the kept draws (those with a cost) whose regret is at most [`REGRET_BOUND`]
/// (`None` when none was kept): a kept draw without a twin's cost counts as above the bound.
fn within_bound(rows: &[&StudyRun], regrets: &[f64]) -> Option<f64> {
    let kept = rows.iter().filter(|x| x.cost.is_some()).count();
    (kept > 0).then(|| regrets.iter().filter(|&&g| g <= REGRET_BOUND).count() as f64 / kept as f64)
}

/// The columns of `runs.csv`, one per field of [`StudyRun`], in order.
pub const RUNS_CSV_COLUMNS: [&str; 20] = [
    "controller",
    "level",
    "noise",
    "draw",
    "status",
    "kept",
    "first_violation_s",
    "max_funnel_ratio",
    "cost",
    "time_to_1pct_s",
    "rel_error_final",
    "twin_cost",
    "regret",
    "true_cost",
    "twin_true_cost",
    "true_regret",
    "start_cost",
    "start_true_cost",
    "wall_s",
    "reused_from_draw",
];

/// `runs.csv`: a header of [`RUNS_CSV_COLUMNS`] and one row per run (empty fields where a
/// value is `None` or not finite).
#[must_use]
pub fn runs_csv(runs: &[StudyRun]) -> String {
    let opt = |v: Option<f64>| {
        v.filter(|x| x.is_finite())
            .map_or(String::new(), |x| format!("{x}"))
    };
    let mut csv = RUNS_CSV_COLUMNS.join(",");
    csv.push('\n');
    for r in runs {
        let fields: [String; RUNS_CSV_COLUMNS.len()] = [
            r.controller.clone(),
            r.level.to_string(),
            r.noise.to_string(),
            r.draw.to_string(),
            r.status.to_string(),
            r.kept.to_string(),
            opt(r.first_violation_s),
            opt(Some(r.max_funnel_ratio)),
            opt(r.cost),
            opt(r.time_to_1pct_s),
            opt(r.rel_error_final),
            opt(r.twin_cost),
            opt(r.regret),
            opt(r.true_cost),
            opt(r.twin_true_cost),
            opt(r.true_regret),
            opt(r.start_cost),
            opt(r.start_true_cost),
            opt(Some(r.wall_s)),
            r.reused_from_draw.map_or(String::new(), |d| d.to_string()),
        ];
        csv.push_str(&fields.join(","));
        csv.push('\n');
    }
    csv
}

/// Checks the names of `--robustness-controller` options against [`CONTROLLERS`].
///
/// # Errors
/// A [`crate::UsageError`] (exit 2) naming the unknown controller and the known ones.
pub fn check_controllers(only: &[String]) -> Result<()> {
    match only.iter().find(|c| !CONTROLLERS.contains(&c.as_str())) {
        Some(bad) => Err(crate::usage(format!(
            "--robustness-controller {bad}: not a controller of the study ({})",
            CONTROLLERS.join(", ")
        ))),
        None => Ok(()),
    }
}

/// Runs the study with `draws` per level (and the noise row), writes `dir/summary.json`,
/// `dir/runs.csv` and the figure `robustness`, and returns the REPORT.md section.
///
/// # Errors
/// Hard errors of a run (numerical events are outcomes); I/O errors.
pub fn run(
    dir: &Path,
    draws: usize,
    seed: u64,
    only: &[String],
    study_rows: &Rows,
    pb: &ProgressBar,
) -> Result<String> {
    let started = std::time::Instant::now();
    check_controllers(only)?;
    let chosen: Vec<&str> = CONTROLLERS
        .iter()
        .copied()
        .filter(|c| {
            if only.is_empty() {
                default_controller(c)
            } else {
                only.iter().any(|o| o == c)
            }
        })
        .collect();
    // Locked and staged before the runs, so that a folder in use is refused at once.
    let staged = crate::output::Staged::begin(dir, crate::output::Kind::Run)?;
    let files = Files {
        pp: loaded("pp")?,
        robust: loaded("pp-robust")?,
        learned: loaded("pp-learned-robust")?,
        ppc: loaded("baseline-ppc")?,
        nmpc: loaded("baseline-nmpc")?,
        nmpc_identified: loaded("nmpc-identified")?,
        cbf: loaded("baseline-cbf")?,
    };
    let mut cases: Vec<(usize, f64, f64, usize)> = Vec::new(); // (controller, level, noise, draw)
    for c in (0..CONTROLLERS.len()).filter(|c| chosen.contains(&CONTROLLERS[*c])) {
        for &l in study_rows.levels() {
            for k in 0..draws {
                cases.push((c, l, 0.0, k));
            }
        }
        if study_rows.runs_noise() {
            for k in 0..draws {
                cases.push((c, NOISE_ROW.0, NOISE_ROW.1, k));
            }
        }
    }
    let redraws: usize = study_rows
        .levels()
        .iter()
        .map(|&l| (0..draws).map(|k| draw_plant(seed, k, l).1).sum::<usize>())
        .sum();
    let noise_seed = |k: usize| run_seed(seed ^ 0x5EED, k);
    let keys: Vec<LoopKey> = cases
        .iter()
        .map(|&(c, level, noise, k)| {
            LoopKey::of(c, &draw_plant(seed, k, level).0, noise, noise_seed(k))
        })
        .collect();
    // A closed loop is run once per distinct key (at level 0 every draw is the nominal plant).
    let (distinct, key_of) = distinct_loops(&keys);
    pb.set_length(distinct.len() as u64);
    let ran: Vec<StudyRun> = distinct
        .par_iter()
        .map(|&i| -> Result<StudyRun> {
            let (c, level, noise, k) = cases[i];
            let t0 = std::time::Instant::now();
            let (truth, _) = draw_plant(seed, k, level);
            let name = CONTROLLERS[c];
            let CaseResult { ran, twin, start } =
                run_case(name, &files, &truth, noise, noise_seed(k))
                    .with_context(|| format!("robustness: {name} at level {level}, draw {k}"))?;
            let Ran { run, id, true_cost } = ran;
            pb.inc(1);
            let m = &run.metrics;
            let kept = m.status.is_completed() && m.first_violation_time_s.is_none();
            let cost = kept_cost(m);
            let twin_cost = twin.as_ref().and_then(|(m, _)| kept_cost(m));
            let twin_true_cost = twin.as_ref().and_then(|(_, c)| *c);
            Ok(StudyRun {
                controller: name.into(),
                level,
                noise,
                draw: k,
                status: m.status,
                kept,
                first_violation_s: m.first_violation_time_s.or(if kept {
                    None
                } else {
                    Some(m.t_end_s)
                }),
                max_funnel_ratio: m.max_funnel_ratio.iter().copied().fold(0.0, f64::max),
                cost,
                twin_cost,
                regret: cost.zip(twin_cost).map(|(c, t)| c / t),
                true_cost,
                twin_true_cost,
                true_regret: true_cost.zip(twin_true_cost).map(|(c, t)| c / t),
                start_cost: start.as_ref().and_then(|(m, _)| kept_cost(m)),
                start_true_cost: start.as_ref().and_then(|(_, c)| *c),
                time_to_1pct_s: id.as_ref().and_then(|i| i.time_to_1pct_s),
                rel_error_final: id.as_ref().and_then(|i| i.rel_error_final),
                wall_s: t0.elapsed().as_secs_f64(),
                reused_from_draw: None,
            })
        })
        .collect::<Result<_>>()?;
    let runs: Vec<StudyRun> = cases
        .iter()
        .zip(&key_of)
        .enumerate()
        .map(|(i, (&(_, level, noise, k), &u))| {
            let r = &ran[u];
            StudyRun {
                level,
                noise,
                draw: k,
                reused_from_draw: (distinct[u] != i).then_some(r.draw),
                ..r.clone()
            }
        })
        .collect();
    let wall = started.elapsed().as_secs_f64();
    let dir = staged.path();

    // Per controller: one entry per level, then the noise row.
    let rows_of = |c: &str, level: f64, noise: f64| -> Vec<&StudyRun> {
        runs.iter()
            .filter(|r| {
                r.controller == c
                    && r.level.to_bits() == level.to_bits()
                    && r.noise.to_bits() == noise.to_bits()
            })
            .collect()
    };
    let mut controllers = serde_json::Map::new();
    let mut sentences = String::new();
    let mut table = "| controller | ".to_string()
        + &LEVELS
            .iter()
            .map(|l| format!("±{:.0} %", l * 100.0))
            .collect::<Vec<_>>()
            .join(" | ")
        + &format!(
            " | ±{:.0} % + noise {:.0e} |\n",
            NOISE_ROW.0 * 100.0,
            NOISE_ROW.1
        );
    table.push_str(&format!("|---|{}---|\n", "---|".repeat(LEVELS.len())));
    for &c in &chosen {
        let mut kept = Vec::new();
        let mut fv = Vec::new();
        let mut ratio = Vec::new();
        let mut cost = Vec::new();
        let mut cells = Vec::new();
        let mut id_reached = Vec::new();
        let mut id_median = Vec::new();
        let mut id_max = Vec::new();
        let mut cost_q = Vec::new();
        let mut regret_q = Vec::new();
        let mut within = Vec::new();
        let mut true_cost_q = Vec::new();
        let mut true_regret_q = Vec::new();
        let mut true_within = Vec::new();
        let mut start_q = Vec::new();
        let mut start_true_q = Vec::new();
        let mut start_kept = Vec::new();
        let learned = LEARNED.contains(&c);
        let with_start = WITH_START.contains(&c);
        let levels: Vec<(f64, f64)> = LEVELS
            .iter()
            .map(|&l| (l, 0.0))
            .chain([NOISE_ROW])
            .collect();
        for (l, n) in levels {
            let run_row = if n == 0.0 {
                study_rows.runs_level(l)
            } else {
                study_rows.runs_noise()
            };
            if !run_row {
                for v in [&mut fv, &mut ratio, &mut cost, &mut id_median, &mut id_max] {
                    v.push(None);
                }
                for v in [
                    &mut cost_q,
                    &mut regret_q,
                    &mut true_cost_q,
                    &mut true_regret_q,
                    &mut start_q,
                    &mut start_true_q,
                ] {
                    v.push(None);
                }
                within.push(None);
                true_within.push(None);
                kept.push(None);
                start_kept.push(None);
                id_reached.push(None);
                cells.push("not run".to_string());
                continue;
            }
            let r = rows_of(c, l, n);
            let k = r.iter().filter(|x| x.kept).count();
            let med_fv = median(r.iter().filter_map(|x| x.first_violation_s).collect());
            let med_cost = median(r.iter().filter_map(|x| x.cost).collect());
            let regrets: Vec<f64> = r.iter().filter_map(|x| x.regret).collect();
            cost_q.push(quartiles(r.iter().filter_map(|x| x.cost).collect()));
            regret_q.push(learned.then(|| quartiles(regrets.clone())).flatten());
            within.push(
                learned
                    .then(|| {
                        let kept_with_regret = r.iter().filter(|x| x.cost.is_some()).count();
                        (kept_with_regret > 0).then(|| {
                            regrets.iter().filter(|&&g| g <= REGRET_BOUND).count() as f64
                                / kept_with_regret as f64
                        })
                    })
                    .flatten(),
            );
            true_cost_q.push(quartiles(r.iter().filter_map(|x| x.true_cost).collect()));
            let true_regrets: Vec<f64> = r.iter().filter_map(|x| x.true_regret).collect();
            true_regret_q.push(learned.then(|| quartiles(true_regrets.clone())).flatten());
            true_within.push(learned.then(|| within_bound(&r, &true_regrets)).flatten());
            start_q.push(quartiles(r.iter().filter_map(|x| x.start_cost).collect()));
            start_true_q.push(quartiles(
                r.iter().filter_map(|x| x.start_true_cost).collect(),
            ));
            start_kept.push(Some(r.iter().filter(|x| x.start_cost.is_some()).count()));
            let t1: Vec<f64> = r.iter().filter_map(|x| x.time_to_1pct_s).collect();
            id_reached.push(Some(t1.len()));
            id_max.push(
                t1.iter()
                    .copied()
                    .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v)))),
            );
            id_median.push(median(t1));
            kept.push(Some(k));
            fv.push(med_fv);
            ratio.push(median(r.iter().map(|x| x.max_funnel_ratio).collect()));
            cost.push(med_cost);
            let regret_text = regret_q
                .last()
                .copied()
                .flatten()
                .map_or(String::new(), |q| format!("; regret {:.3}", q[1]));
            cells.push(format!(
                "{k}/{} ({}; cost {}{regret_text})",
                r.len(),
                med_fv.map_or("never lost".to_string(), |t| format!("lost at {t:.1} s")),
                med_cost.map_or("n/a".to_string(), |v| format!("{v:.3}"))
            ));
        }
        table.push_str(&format!("| `{c}` | {} |\n", cells.join(" | ")));
        let at = |l: f64| LEVELS.iter().position(|v| (v - l).abs() < 1e-12);
        let (i20, i50) = (at(0.2).unwrap_or(0), at(0.5).unwrap_or(0));
        let cost_text =
            |v: Option<f64>| v.map_or("n/a (none kept it)".to_string(), |c| format!("{c:.3}"));
        let cost_at = |i: usize| {
            if kept[i].is_some() {
                cost_text(cost[i])
            } else {
                "— (row not run)".to_string()
            }
        };
        let count = |k: Option<usize>| k.map_or("— (row not run)".to_string(), |k| k.to_string());
        sentences.push_str(&format!(
            "- `{c}` keeps the funnel in {} of {draws} draws nominally, {} at ±20 %, {} at ±50 % and {} at ±20 % with noise {:.0e}; its median PP cost among the draws that kept it is {} nominally and {} at ±20 %.\n",
            count(kept[0]), count(kept[i20]), count(kept[i50]), count(kept[LEVELS.len()]), NOISE_ROW.1,
            cost_at(0), cost_at(i20),
        ));
        let q_text = |q: Option<[f64; 3]>| {
            q.map_or("n/a".to_string(), |q| {
                format!("{:.3} / {:.3} / {:.3}", q[0], q[1], q[2])
            })
        };
        sentences.push_str(&format!(
            "  Cost quartiles of the kept draws: {} nominally, {} at ±20 %, {} at ±50 %.\n",
            q_text(cost_q[0]),
            q_text(cost_q[i20]),
            q_text(cost_q[i50]),
        ));
        if learned {
            let share =
                |v: Option<f64>| v.map_or("n/a".to_string(), |s| format!("{:.0} %", 100.0 * s));
            sentences.push_str(&format!(
                "  Regret (cost / the known-model twin's) quartiles: {} at ±20 %, {} at ±50 %; regret <= {REGRET_BOUND} in {} of the kept draws at ±20 % and {} at ±50 %.\n",
                q_text(regret_q[i20]),
                q_text(regret_q[i50]),
                share(within[i20]),
                share(within[i50]),
            ));
            sentences.push_str(&format!(
                "  On the true problem's cost (`mu = u − nu` with the drawn plant's feedforward, `true_cost`; the twin's likewise): regret quartiles {} at ±20 %, {} at ±50 %; regret <= {REGRET_BOUND} in {} and {} of the kept draws.\n",
                q_text(true_regret_q[i20]),
                q_text(true_regret_q[i50]),
                share(true_within[i20]),
                share(true_within[i50]),
            ));
        }
        if with_start {
            let le = |a: Option<[f64; 3]>, b: Option<[f64; 3]>| match (a, b) {
                (Some(a), Some(b)) => (if a[1] <= b[1] { "<=" } else { ">" }).to_string(),
                _ => "n/a".to_string(),
            };
            sentences.push_str(&format!(
                "  Its fixed start (the same loop, identification and guard included, with learning off) keeps the funnel in {} and {} draws at ±20 % and ±50 %; its cost quartiles {} and {}, true-cost quartiles {} and {} (the learned median {} the start's at ±20 %, {} at ±50 %; on the true cost {} and {}).\n",
                count(start_kept[i20]), count(start_kept[i50]),
                q_text(start_q[i20]), q_text(start_q[i50]),
                q_text(start_true_q[i20]), q_text(start_true_q[i50]),
                le(cost_q[i20], start_q[i20]), le(cost_q[i50], start_q[i50]),
                le(true_cost_q[i20], start_true_q[i20]), le(true_cost_q[i50], start_true_q[i50]),
            ));
        }
        if r_has_id(&runs, c) {
            let t = |v: Option<f64>| v.map_or("n/a".to_string(), |t| format!("{t:.2} s"));
            sentences.push_str(&format!(
                "  Its identified parameters stay within 1 % of the true ones from a median {} (latest {}) at ±20 %, reached in {} of {draws} draws; at ±50 % from {} (latest {}), in {} of {draws}; with noise in {} of {draws}.\n",
                t(id_median[i20]), t(id_max[i20]), count(id_reached[i20]),
                t(id_median[i50]), t(id_max[i50]), count(id_reached[i50]), count(id_reached[LEVELS.len()]),
            ));
        }
        controllers.insert(
            c.into(),
            json!({
                "kept": kept[..LEVELS.len()],
                "median_first_violation_s": fv[..LEVELS.len()],
                "median_max_funnel_ratio": ratio[..LEVELS.len()],
                "median_cost": cost[..LEVELS.len()],
                "cost_quartiles": cost_q[..LEVELS.len()],
                "regret_quartiles": if learned { json!(regret_q[..LEVELS.len()]) } else { Value::Null },
                "regret_within_bound": if learned { json!(within[..LEVELS.len()]) } else { Value::Null },
                "true_cost_quartiles": true_cost_q[..LEVELS.len()],
                "true_regret_quartiles": if learned { json!(true_regret_q[..LEVELS.len()]) } else { Value::Null },
                "true_regret_within_bound": if learned { json!(true_within[..LEVELS.len()]) } else { Value::Null },
                "start_kept": if with_start { json!(start_kept[..LEVELS.len()]) } else { Value::Null },
                "start_cost_quartiles": if with_start { json!(start_q[..LEVELS.len()]) } else { Value::Null },
                "start_true_cost_quartiles": if with_start { json!(start_true_q[..LEVELS.len()]) } else { Value::Null },
                "identification": if r_has_id(&runs, c) { json!({
                    "reached_1pct": id_reached,
                    "median_time_to_1pct_s": id_median,
                    "max_time_to_1pct_s": id_max,
                    "rows": "the levels, then the noise row",
                }) } else { Value::Null },
                "noise_row": {
                    "level": NOISE_ROW.0, "measurement_noise": NOISE_ROW.1,
                    "kept": kept[LEVELS.len()], "median_first_violation_s": fv[LEVELS.len()],
                    "median_max_funnel_ratio": ratio[LEVELS.len()], "median_cost": cost[LEVELS.len()],
                    "cost_quartiles": cost_q[LEVELS.len()],
                    "regret_quartiles": regret_q[LEVELS.len()],
                    "regret_within_bound": within[LEVELS.len()],
                    "true_cost_quartiles": true_cost_q[LEVELS.len()],
                    "true_regret_quartiles": true_regret_q[LEVELS.len()],
                    "true_regret_within_bound": true_within[LEVELS.len()],
                    "start_kept": if with_start { json!(start_kept[LEVELS.len()]) } else { Value::Null },
                    "start_cost_quartiles": start_q[LEVELS.len()],
                    "start_true_cost_quartiles": start_true_q[LEVELS.len()],
                },
            }),
        );
    }
    let summary = json!({
        "levels": LEVELS,
        "levels_run": study_rows.levels(),
        "noise_row_run": study_rows.runs_noise(),
        "draws": draws,
        "seed": seed,
        "redrawn_non_spd": redraws,
        "wall_time_s": wall,
        "regret_bound": REGRET_BOUND,
        "controllers": Value::Object(controllers),
    });
    sim::write_json_atomic(dir.join("summary.json"), &summary)?;
    sim::write_bytes_atomic(dir.join("runs.csv"), runs_csv(&runs).as_bytes())?;
    crate::figures::renderer().robustness(dir, &summary, draws)?;
    staged.commit()?;
    pb.finish_with_message(format!(
        "{} runs ({} distinct closed loops) in {wall:.0} s",
        runs.len(),
        ran.len()
    ));
    let partial = if study_rows.is_all() {
        String::new()
    } else {
        format!(
            " Only some rows were run (`--robustness-level`): the levels {}{}; the others read \"not run\" and are `null` in `summary.json`.",
            study_rows
                .levels()
                .iter()
                .map(|l| format!("±{:.0} %", l * 100.0))
                .collect::<Vec<_>>()
                .join(", "),
            if study_rows.runs_noise() { " and the noise row" } else { "" }
        )
    };
    Ok(format!(
        "## Robustness to plant error (SPEC §11)\n\n\
         Each cell: runs that kept the full-state funnel over 100 s / draws (median time the funnel \
         was lost among those that lost it; median PP cost `comparison_cost_integral` of those that \
         kept it; for a learned controller the median regret, its cost over that of its known-model \
         twin: the same settings with the model = the drawn true plant). {draws} seeded draws per level (seed {seed}; the same plants for every \
         controller; {redraws} draws redrawn for a non-positive-definite M); the models stay \
         nominal. Wall time {wall:.0} s.{partial}\n\n{table}\n{sentences}\n\
         ![robustness](robustness/robustness.png)\n"
    ))
}
