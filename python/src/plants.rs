//! Plants from Python (SPEC §16): a plant of numpy callables (`prescribed.Plant(f, g, n, m)`),
//! a built-in kind by its table (`Plant.builtin`, `LinearPlant`), and `simulate`, which runs a
//! plant scenario's settings on them through `experiment::plant` (the path of `cargo xtask
//! run` for a plant scenario), and the plant scenarios' own runs and sweeps.
//!
//! A callback is called with the GIL, which the worker thread takes once for the whole run (a
//! callback then re-enters it for free) and hands to the calling thread whenever Python's
//! switch interval asks, so Ctrl-C reaches the calling thread as for any run. A callback's
//! exception, a result of the wrong shape and a non-finite entry stop the run (the plant
//! answers NaN at that state, which the simulator ends the run on) and the first of them is
//! raised afterwards, naming the callback, the entry and the time the run stopped at.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use experiment::plant::{BuiltPlant, PlantRun, PlantScenario, PlantScenarioFile, SliceFn};
use experiment::progress::ProgressBar;
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use serde_json::{json, Value};

use crate::bindings::{columns, raise, supervise, to_py, toml_text, RunOut};

/// The first failure of a callback: the exception it raised (or `None` for a bad result) and
/// the message that says which callback, which entry, at which state.
struct Failure {
    raised: Option<PyErr>,
    message: String,
    /// The simulated time (s) of the run's last progress report before the failure (the
    /// simulator reports once per simulated second).
    since: f64,
}

/// What the two slice functions of [`experiment::plant::fn_plant`] share: the callbacks, the
/// last two states evaluated with their `(f, g)` (a step evaluates the model at the reference
/// and the plant at the state, each more than once), the first failure and the call count.
#[derive(Default)]
struct State {
    cache: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    failure: Option<Failure>,
    calls: u64,
}

/// A plant of Python callables: `f(x[, theta]) -> (n,)` and `g(x[, theta]) -> (n, m)`, or one
/// `fg(x[, theta]) -> (f, g)` (`g` `None`).
pub(crate) struct Callbacks {
    f: Py<PyAny>,
    g: Option<Py<PyAny>>,
    theta: Option<Py<PyAny>>,
    /// `numpy.asarray`, for a result that is not a float64 array already.
    asarray: Py<PyAny>,
    /// The bits of the main run's last reported time (s).
    clock: AtomicU64,
    n: usize,
    m: usize,
    state: Mutex<State>,
}

/// The states cached per plant. A step of the pendulum evaluates about 9 distinct points
/// (each RK4 stage's state, and the reference at the stage's time for the controller's
/// model), some of them twice; 8 keep the repeats of a step.
const CACHED: usize = 8;

impl Callbacks {
    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn names(&self) -> (&'static str, &'static str) {
        if self.g.is_some() {
            ("f", "g")
        } else {
            ("fg", "fg")
        }
    }

    /// `(f(x), g(x))` with `g` by rows, or `None` when a callback fails at `x` (the first
    /// failure is kept). A failure does not stick: the learning checks after a stopped run
    /// simulate their own trajectories, and end as outcomes where theirs fail.
    fn eval(&self, x: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        {
            let s = self.lock();
            if let Some((_, f, g)) = s.cache.iter().find(|(cx, _, _)| cx.as_slice() == x) {
                return Some((f.clone(), g.clone()));
            }
        }
        let result = Python::attach(|py| self.call(py, x));
        let mut s = self.lock();
        s.calls += 1;
        match result {
            Ok((f, g)) => {
                if s.cache.len() == CACHED {
                    s.cache.remove(0);
                }
                s.cache.push((x.to_vec(), f.clone(), g.clone()));
                Some((f, g))
            }
            Err(mut failure) => {
                if s.failure.is_none() {
                    failure.since = f64::from_bits(self.clock.load(Ordering::Relaxed));
                    s.failure = Some(failure);
                }
                None
            }
        }
    }

    fn call(&self, py: Python<'_>, x: &[f64]) -> Result<(Vec<f64>, Vec<f64>), Failure> {
        let xa = PyArray1::from_slice(py, x);
        let args = match &self.theta {
            Some(t) => PyTuple::new(py, [xa.into_any(), t.bind(py).clone()]),
            None => PyTuple::new(py, [xa.into_any()]),
        }
        .map_err(|e| Failure {
            raised: Some(e),
            message: String::new(),
            since: 0.0,
        })?;
        let (fname, gname) = self.names();
        let call = |name: &str, c: &Py<PyAny>| {
            c.bind(py).call1(args.clone()).map_err(|e| Failure {
                raised: Some(e),
                message: format!("{name}{} raised at x = {x:?}", self.signature()),
                since: 0.0,
            })
        };
        let (fv, gv) = match &self.g {
            Some(g) => (call(fname, &self.f)?, call(gname, g)?),
            None => {
                let both = call(fname, &self.f)?;
                let pair = both
                    .cast::<PyTuple>()
                    .ok()
                    .filter(|t| t.len() == 2)
                    .ok_or_else(|| Failure {
                        raised: None,
                        since: 0.0,
                        message: format!(
                            "fg{} must return a pair (f, g), got {} at x = {x:?}",
                            self.signature(),
                            both.get_type()
                                .name()
                                .map_or_else(|_| "?".into(), |n| n.to_string())
                        ),
                    })?;
                (
                    pair.get_item(0).map_err(raised)?,
                    pair.get_item(1).map_err(raised)?,
                )
            }
        };
        let asarray = self.asarray.bind(py);
        let f = values(asarray, &fv, &[self.n], fname, "f", x)?;
        let g = values(asarray, &gv, &[self.n, self.m], gname, "g", x)?;
        Ok((f, g))
    }

    fn signature(&self) -> &'static str {
        if self.theta.is_some() {
            "(x, theta)"
        } else {
            "(x)"
        }
    }
}

fn raised(e: PyErr) -> Failure {
    Failure {
        raised: Some(e),
        message: String::new(),
        since: 0.0,
    }
}

/// The entries of a callback's result, row-major, checked against `shape` and for finite
/// values; the error names the callback (`name`), the part (`part`: `f` or `g` of `fg`), the
/// entry and the state.
fn values(
    asarray: &Bound<'_, PyAny>,
    v: &Bound<'_, PyAny>,
    shape: &[usize],
    name: &str,
    part: &str,
    x: &[f64],
) -> Result<Vec<f64>, Failure> {
    let what = if name == part {
        name.to_string()
    } else {
        format!("{name}'s {part}")
    };
    let fail = |message: String| Failure {
        raised: None,
        message,
        since: 0.0,
    };
    let converted;
    let array = match v.cast::<numpy::PyArrayDyn<f64>>() {
        Ok(a) => a,
        Err(_) => {
            converted = asarray.call1((v, "float64")).map_err(|e| {
                fail(format!(
                    "{what} returned {}, not an array of numbers, at x = {x:?}: {e}",
                    v.get_type()
                        .name()
                        .map_or_else(|_| "?".into(), |n| n.to_string())
                ))
            })?;
            converted
                .cast::<numpy::PyArrayDyn<f64>>()
                .map_err(|e| fail(format!("{what}: {e}")))?
        }
    };
    let got = array.shape().to_vec();
    // A single-input g may be given as a vector of n entries.
    let column = shape.len() == 2 && shape[1] == 1 && got == shape[..1];
    if got != shape && !column {
        return Err(fail(format!(
            "{what} returned an array of shape {}, expected {} at x = {x:?}",
            shape_text(&got),
            shape_text(shape)
        )));
    }
    let ro = array.readonly();
    let view = ro.as_array();
    let out: Vec<f64> = view.iter().copied().collect();
    if let Some(k) = out.iter().position(|v| !v.is_finite()) {
        let entry = if shape.len() == 2 && !column {
            let cols = shape[1];
            format!(
                "entry ({}, {}) (state x{}, input u{})",
                k / cols + 1,
                k % cols + 1,
                k / cols + 1,
                k % cols + 1
            )
        } else {
            format!("entry {} (state x{})", k + 1, k + 1)
        };
        return Err(fail(format!(
            "{what} returned {:?} at {entry} for x = {x:?}",
            out[k]
        )));
    }
    Ok(out)
}

fn shape_text(s: &[usize]) -> String {
    match s {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            s.iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// A plant as the Python package passes it: `("kind", table)` for a built-in kind, or
/// `("callbacks", f, g, n, m, theta)`.
pub(crate) enum PlantArg {
    Table(toml::Table),
    Callbacks(Arc<Callbacks>),
}

impl PlantArg {
    pub(crate) fn from_py(py: Python<'_>, what: &str, v: &Bound<'_, PyAny>) -> PyResult<Self> {
        let t = v
            .cast::<PyTuple>()
            .map_err(|_| PyTypeError::new_err(format!("{what} must be a prescribed.Plant")))?;
        let tag: String = t.get_item(0)?.extract()?;
        match tag.as_str() {
            "kind" => {
                let d = t.get_item(1)?;
                let text = toml_text(py, what, &d, false)?;
                let parsed: toml::Table = format!("plant = {text}")
                    .parse()
                    .map_err(|e: toml::de::Error| PyValueError::new_err(format!("{what}: {e}")))?;
                match parsed.get("plant") {
                    Some(toml::Value::Table(table)) => Ok(PlantArg::Table(table.clone())),
                    _ => Err(PyTypeError::new_err(format!("{what}: a table"))),
                }
            }
            "callbacks" => {
                let f: Py<PyAny> = t.get_item(1)?.unbind();
                let g = t.get_item(2)?;
                let g = (!g.is_none()).then(|| g.unbind());
                let n: usize = t.get_item(3)?.extract()?;
                let m: usize = t.get_item(4)?.extract()?;
                let theta = t.get_item(5)?;
                let theta = (!theta.is_none()).then(|| theta.unbind());
                let asarray = py.import("numpy")?.getattr("asarray")?.unbind();
                Ok(PlantArg::Callbacks(Arc::new(Callbacks {
                    f,
                    g,
                    theta,
                    asarray,
                    clock: AtomicU64::new(0.0_f64.to_bits()),
                    n,
                    m,
                    state: Mutex::new(State::default()),
                })))
            }
            other => Err(PyTypeError::new_err(format!(
                "{what}: unknown plant form `{other}`"
            ))),
        }
    }
}

/// The plant of `cb` at its size (its linearisation at the origin computed now).
fn callback_plant(cb: &Arc<Callbacks>) -> Result<BuiltPlant, String> {
    let (a, b) = (cb.clone(), cb.clone());
    let f: SliceFn = Arc::new(move |x: &[f64]| a.eval(x).map(|(f, _)| f).unwrap_or_default());
    let g: SliceFn = Arc::new(move |x: &[f64]| b.eval(x).map(|(_, g)| g).unwrap_or_default());
    experiment::plant::fn_plant(cb.n, cb.m, f, g)
}

/// The first failure of the callbacks of `plants`, taken (so that it is raised once).
fn failure(plants: &[&PlantArg]) -> Option<Failure> {
    plants.iter().find_map(|p| match p {
        PlantArg::Callbacks(cb) => cb.lock().failure.take(),
        PlantArg::Table(_) => None,
    })
}

/// A finished run as the package returns it: the metrics object, the trace rows with their
/// `(states, inputs, parameters)`, and the funnel's `alpha`.
pub(crate) struct Finished {
    pub(crate) metrics: Value,
    pub(crate) trace: Vec<sim::TraceRow>,
    pub(crate) sizes: (usize, usize, usize),
    pub(crate) alpha: Vec<f64>,
}

impl Finished {
    fn of(run: PlantRun, alpha: Vec<f64>) -> Self {
        Self {
            sizes: run.run.sizes,
            trace: run.run.trace,
            metrics: run.metrics,
            alpha,
        }
    }
}

/// The funnel's `alpha` of a plant scenario's cost.
fn alpha_of(file: &PlantScenarioFile) -> Vec<f64> {
    match &file.controller.cost {
        control::CostSettings::Prescribed(p) => p.alpha.clone(),
        control::CostSettings::Quadratic { .. } => Vec::new(),
    }
}

/// `metrics.json` and `trace.csv` of `run` into `out/<name>/`, staged and committed whole.
fn write(out: &str, name: &str, run: &PlantRun) -> anyhow::Result<()> {
    let target = std::path::Path::new(out).join(name);
    let staged = experiment::output::Staged::begin(&target, experiment::output::Kind::Run)?;
    sim::write_json_atomic(staged.path().join("metrics.json"), &run.metrics)?;
    run.run.write_trace_csv(staged.path().join("trace.csv"))?;
    staged.commit()
}

fn observer(pb: &ProgressBar) -> impl FnMut(f64) + '_ {
    move |t: f64| {
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        pb.set_position((t * 10.0).round() as u64);
    }
}

/// Runs a checked plant scenario in memory, or into `out/<name>/` with `cargo xtask run`'s
/// function (figures included when the file asks for them).
pub(crate) fn run_plant_scenario(
    s: &PlantScenario,
    out: Option<&str>,
    pb: &ProgressBar,
) -> anyhow::Result<Finished> {
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    pb.set_length((s.file.run.horizon * 10.0).round() as u64);
    let alpha = alpha_of(&s.file);
    Ok(match out {
        None => Finished::of(experiment::plant::simulate(s, observer(pb))?, alpha),
        Some(out) => {
            let out = std::path::Path::new(out);
            let o = experiment::plant::run_plant_scenario(s, out, pb)?;
            let sizes = crate::bindings::written_sizes(&out.join(&o.name))?;
            Finished {
                metrics: o.metrics,
                trace: o.trace,
                sizes,
                alpha,
            }
        }
    })
}

/// A description of a plant for `metrics.json`'s `config`.
fn describe(p: &PlantArg) -> Value {
    match p {
        PlantArg::Table(t) => json!(t),
        PlantArg::Callbacks(cb) => json!({
            "kind": "python",
            "states": cb.n,
            "inputs": cb.m,
            "callbacks": if cb.g.is_some() { "f, g" } else { "fg" },
        }),
    }
}

/// `simulate(plant, scenario)`'s work: the scenario's settings (its `[plant]` and `[model]`
/// replaced) on `plant`, the controller designed on `model` (default: `plant`).
fn simulate_work(
    text: &str,
    file: &str,
    plant: &PlantArg,
    model: Option<&PlantArg>,
    out: Option<&str>,
    pb: &ProgressBar,
) -> anyhow::Result<Finished> {
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| anyhow::anyhow!("{file}: {}", e.message().trim()))?;
    table.remove("model");
    // The file's Monte Carlo spreads name its own plant's parameters; a simulation draws none.
    table.remove("monte_carlo");
    let tables = match (plant, model) {
        (PlantArg::Table(p), None) => Some((p.clone(), None)),
        (PlantArg::Table(p), Some(PlantArg::Table(m))) => Some((p.clone(), Some(m.clone()))),
        _ => None,
    };
    if let Some((p, m)) = tables {
        // Built-in kinds: the file with this [plant] (and [model]), checked and run as
        // `cargo xtask run` runs a plant scenario.
        table.insert("plant".into(), toml::Value::Table(p));
        if let Some(m) = m {
            table.insert("model".into(), toml::Value::Table(m));
        }
        let edited = toml::to_string(&table)?;
        let s = PlantScenario::load_str(&edited, file)?;
        return run_plant_scenario(&s, out, pb);
    }
    table.insert("plant".into(), toml::Value::Table(toml::Table::new()));
    let f: PlantScenarioFile = toml::Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| anyhow::anyhow!("{file}: {}", e.message().trim()))?;
    if f.identification.is_some() {
        anyhow::bail!(
            "{file}: `identification`: online identification is not available on a plant of callbacks (nor on any plant kind other than the arm's schema)"
        );
    }
    let size = match (plant, model) {
        (PlantArg::Callbacks(cb), _) | (_, Some(PlantArg::Callbacks(cb))) => (cb.n, cb.m),
        _ => (0, 0),
    };
    if f.guard.is_some() && size.0 != 2 * size.1 {
        anyhow::bail!(
            "{file}: `guard`: the funnel guard pushes q̈ through the inputs and needs a plant whose state is [q; q̇] with one input per q (n = 2m); this plant has n = {}, m = {}",
            size.0,
            size.1
        );
    }
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    pb.set_length((f.run.horizon * 10.0).round() as u64);
    let build = |p: &PlantArg, what: &str| -> anyhow::Result<BuiltPlant> {
        match p {
            PlantArg::Table(t) => experiment::plant::read_table(t.clone())
                .map_err(|(k, m)| {
                    anyhow::anyhow!("`{what}{}{k}`: {m}", if k.is_empty() { "" } else { "." })
                })?
                .build()
                .map_err(|m| anyhow::anyhow!("`{what}`: {m}")),
            PlantArg::Callbacks(cb) => {
                callback_plant(cb).map_err(|m| anyhow::anyhow!("`{what}`: {m}"))
            }
        }
    };
    let built = build(plant, "plant")?;
    let built_model = model.map(|m| build(m, "model")).transpose()?;
    let clocks: Vec<Arc<Callbacks>> = std::iter::once(plant)
        .chain(model)
        .filter_map(|p| match p {
            PlantArg::Callbacks(cb) => Some(cb.clone()),
            PlantArg::Table(_) => None,
        })
        .collect();
    let mut progress = observer(pb);
    let timed = move |t: f64| {
        for cb in &clocks {
            cb.clock.store(t.to_bits(), Ordering::Relaxed);
        }
        progress(t);
    };
    let mut run = experiment::plant::run_built(built, built_model, &f, timed)?;
    if let Some(obj) = run.metrics.as_object_mut() {
        obj.insert(
            "config".into(),
            json!({
                "plant": describe(plant),
                "model_plant": describe(model.unwrap_or(plant)),
                "scenario": toml::to_string(&table)?,
            }),
        );
        obj.insert("deviations".into(), json!([]));
    }
    if let Some(out) = out {
        write(out, &f.name, &run)?;
    }
    Ok(Finished::of(run, alpha_of(&f)))
}

/// `prescribed.simulate`: the closed loop of a plant scenario's settings on `plant` (the
/// controller designed on `model`, default `plant`), returning what `run` returns.
#[pyfunction]
#[pyo3(signature = (scenario, plant, model=None, set=None, out=None, progress=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    scenario: &str,
    plant: &Bound<'py, PyAny>,
    model: Option<&Bound<'py, PyAny>>,
    set: Option<&Bound<'py, PyAny>>,
    out: Option<&str>,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<RunOut<'py>> {
    let sets = crate::bindings::sets(py, set)?;
    let plant = PlantArg::from_py(py, "plant", plant)?;
    let model = model
        .filter(|m| !m.is_none())
        .map(|m| PlantArg::from_py(py, "model", m))
        .transpose()?;
    let callbacks =
        matches!(plant, PlantArg::Callbacks(_)) || matches!(model, Some(PlantArg::Callbacks(_)));
    let result = supervise(py, progress, 10.0, |pb| {
        let (text, file) = experiment::plant_memory::text_of(scenario)?;
        let text = experiment::scenario::apply_sets(&text, &file, &sets)?;
        let work = || simulate_work(&text, &file, &plant, model.as_ref(), out, pb);
        if callbacks {
            // The GIL for the whole run (the callbacks re-enter it), handed over to the
            // calling thread at Python's switch interval.
            Python::attach(|_| work())
        } else {
            work()
        }
    });
    let plants: Vec<&PlantArg> = std::iter::once(&plant).chain(model.as_ref()).collect();
    if let Some(f) = failure(&plants) {
        let stopped = match &result {
            Ok((s, _)) if s.metrics["status"] != "completed" => {
                format!("t = {} s", s.metrics["t_end_s"])
            }
            Ok(_) => "a learning check (a rerun at fixed weights)".to_string(),
            Err(e) => {
                let text = e
                    .value(py)
                    .str()
                    .map_or_else(|_| "?".into(), |t| t.to_string());
                format!(
                    "t = {} s to {} s, with the error: {text}",
                    f.since,
                    f.since + 1.0
                )
            }
        };
        return Err(match f.raised {
            Some(e) => {
                if !f.message.is_empty() {
                    let note = format!(
                        "prescribed.simulate: {} (the run stopped at {stopped})",
                        f.message
                    );
                    let _ = e.value(py).call_method1("add_note", (note,));
                }
                e
            }
            None => raise(
                py,
                "Error",
                (format!(
                    "prescribed.simulate: {}, the run stopped at {stopped}",
                    f.message
                ),),
            ),
        });
    }
    let (s, notes) = result?;
    finish(py, s, notes)
}

/// The native return of a run: `(metrics JSON, columns' names, columns, notes, alpha)`.
pub(crate) fn finish<'py>(
    py: Python<'py>,
    run: Finished,
    mut notes: Vec<String>,
) -> PyResult<RunOut<'py>> {
    notes.extend(preflight_notes(&run.metrics));
    use numpy::IntoPyArray;
    let (header, cols) = columns(run.sizes, &run.trace);
    let metrics = serde_json::to_string(&run.metrics).map_err(|e| to_py(py, &e.into()))?;
    let arrays = cols.into_iter().map(|c| c.into_pyarray(py)).collect();
    Ok((metrics, header, arrays, notes, run.alpha))
}

/// The basis pre-flight's findings in a plant run's metrics, as the notes the arm's runs
/// report (`<name>: basis pre-flight: <finding>`).
pub(crate) fn preflight_notes(metrics: &Value) -> Vec<String> {
    let name = metrics["suite"].as_str().unwrap_or("run");
    metrics["basis_preflight"]["warnings"]
        .as_array()
        .map(|w| {
            w.iter()
                .filter_map(Value::as_str)
                .map(|t| format!("{name}: basis pre-flight: {t}"))
                .collect()
        })
        .unwrap_or_default()
}

/// `(kind, states, inputs, parameter names, parameter values)` of a built-in kind's table,
/// checked by building it.
#[pyfunction]
#[allow(clippy::type_complexity)]
pub(crate) fn plant_info(
    py: Python<'_>,
    table: &Bound<'_, PyAny>,
) -> PyResult<(String, usize, usize, Vec<String>, Vec<f64>)> {
    let PlantArg::Table(t) = PlantArg::from_py(
        py,
        "plant",
        &PyTuple::new(py, ["kind".into_pyobject(py)?.into_any(), table.clone()])?.into_any(),
    )?
    else {
        return Err(PyTypeError::new_err("plant: a table"));
    };
    let spec = experiment::plant::read_table(t).map_err(|(k, m)| {
        let key = if k.is_empty() {
            "plant".to_string()
        } else {
            format!("plant.{k}")
        };
        raise(
            py,
            "ScenarioError",
            (format!("`{key}`: {m}"), Some(key.clone()), None::<usize>),
        )
    })?;
    let built = spec.build().map_err(|m| {
        raise(
            py,
            "ScenarioError",
            (
                format!("`plant`: {m}"),
                Some("plant".to_string()),
                None::<usize>,
            ),
        )
    })?;
    let (n, m) = built.size();
    Ok((
        spec.kind().to_string(),
        n,
        m,
        spec.parameter_names(),
        spec.parameters(),
    ))
}
