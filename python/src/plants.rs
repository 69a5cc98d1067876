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

use experiment::plant::{BuiltPlant, PlantRun, PlantScenario, PlantScenarioFile};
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

fn failed(message: String) -> Failure {
    Failure {
        raised: None,
        message,
        since: 0.0,
    }
}

/// `f`, `g` at one state and parameter vector.
type Evaluated = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

/// What the slice functions of the plant share: the callbacks' last results (a step evaluates
/// the model at the reference and the plant at the state, each more than once), the `theta`
/// arrays handed to them, the first failure and the call count.
#[derive(Default)]
struct State {
    /// `(x, theta, f, g)`.
    cache: Vec<Evaluated>,
    /// `(x, Y_a, Y_b)`.
    regressors: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    /// The read-only numpy arrays of the last parameter vectors (the identified model's
    /// estimate changes at most once per model update).
    thetas: Vec<(Vec<f64>, Py<PyAny>)>,
    failure: Option<Failure>,
    calls: u64,
}

/// A plant of Python callables: `f(x[, theta]) -> (n,)` and `g(x[, theta]) -> (n, m)`, or one
/// `fg(x[, theta]) -> (f, g)` (`g` `None`); optionally `regressor(x) -> (Y_a, Y_b)` and
/// `linearisation([theta]) -> (A, B)`.
pub(crate) struct Callbacks {
    f: Py<PyAny>,
    g: Option<Py<PyAny>>,
    regressor: Option<Py<PyAny>>,
    linearisation: Option<Py<PyAny>>,
    /// The central-difference step (without `linearisation`).
    step: f64,
    /// `true`: the callables take `theta` (the plant has parameters).
    takes_theta: bool,
    /// The parameters' names and values, and the bounds of the identified estimate.
    names: Vec<String>,
    theta: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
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

/// The parameter arrays kept (the true plant's, the model's estimate, and the estimate being
/// linearised).
const THETAS: usize = 4;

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

    /// Keeps the first failure (with the run's time) and counts the call.
    fn record<T>(&self, result: Result<T, Failure>) -> Option<T> {
        let mut s = self.lock();
        s.calls += 1;
        match result {
            Ok(v) => Some(v),
            Err(mut failure) => {
                if s.failure.is_none() {
                    failure.since = f64::from_bits(self.clock.load(Ordering::Relaxed));
                    s.failure = Some(failure);
                }
                None
            }
        }
    }

    /// `(f(x), g(x))` at `theta` with `g` by rows, or `None` when a callback fails at `x`
    /// (the first failure is kept). A failure does not stick: the learning checks after a
    /// stopped run simulate their own trajectories, and end as outcomes where theirs fail.
    fn eval(&self, x: &[f64], theta: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        {
            let s = self.lock();
            if let Some((_, _, f, g)) = s
                .cache
                .iter()
                .find(|(cx, ct, _, _)| cx.as_slice() == x && ct.as_slice() == theta)
            {
                return Some((f.clone(), g.clone()));
            }
        }
        let result = Python::attach(|py| self.call(py, x, theta));
        let (f, g) = self.record(result)?;
        let mut s = self.lock();
        if s.cache.len() == CACHED {
            s.cache.remove(0);
        }
        s.cache
            .push((x.to_vec(), theta.to_vec(), f.clone(), g.clone()));
        Some((f, g))
    }

    /// The arguments of a call: `(x, theta)` or `(x,)`.
    fn args<'py>(
        &self,
        py: Python<'py>,
        x: Option<&[f64]>,
        theta: &[f64],
    ) -> Result<Bound<'py, PyTuple>, Failure> {
        let mut items: Vec<Bound<'py, PyAny>> = Vec::with_capacity(2);
        if let Some(x) = x {
            items.push(PyArray1::from_slice(py, x).into_any());
        }
        if self.takes_theta {
            items.push(self.theta_array(py, theta).map_err(raised)?);
        }
        PyTuple::new(py, items).map_err(raised)
    }

    /// The read-only float64 array of `theta` (made once per distinct vector).
    fn theta_array<'py>(&self, py: Python<'py>, theta: &[f64]) -> PyResult<Bound<'py, PyAny>> {
        if let Some((_, a)) = self
            .lock()
            .thetas
            .iter()
            .find(|(t, _)| t.as_slice() == theta)
        {
            return Ok(a.bind(py).clone());
        }
        let a = PyArray1::from_slice(py, theta).into_any();
        a.call_method1("setflags", (false,))?;
        let mut s = self.lock();
        if s.thetas.len() == THETAS {
            s.thetas.remove(0);
        }
        s.thetas.push((theta.to_vec(), a.clone().unbind()));
        Ok(a)
    }

    fn call(
        &self,
        py: Python<'_>,
        x: &[f64],
        theta: &[f64],
    ) -> Result<(Vec<f64>, Vec<f64>), Failure> {
        let args = self.args(py, Some(x), theta)?;
        let (fname, gname) = self.names();
        let at = format!("x = {x:?}");
        let call = |name: &str, c: &Py<PyAny>| {
            c.bind(py).call1(args.clone()).map_err(|e| Failure {
                raised: Some(e),
                message: format!("{name}{} raised at {at}", self.signature(true)),
                since: 0.0,
            })
        };
        let (fv, gv) = match &self.g {
            Some(g) => (call(fname, &self.f)?, call(gname, g)?),
            None => pair(
                &call(fname, &self.f)?,
                &format!("fg{}", self.signature(true)),
                "(f, g)",
                &at,
            )?,
        };
        let asarray = self.asarray.bind(py);
        let (n, m) = (self.n, self.m);
        let f = values(asarray, &fv, &[n], &part(fname, "f"), &at, &|k| {
            format!("entry {} (state x{})", k + 1, k + 1)
        })?;
        let g = values(asarray, &gv, &[n, m], &part(gname, "g"), &at, &|k| {
            let (i, j) = (k / m + 1, k % m + 1);
            format!("entry ({i}, {j}) (state x{i}, input u{j})")
        })?;
        Ok((f, g))
    }

    /// `(Y_a(x), Y_b(x))` by rows (M × K each), or `None` when the regressor fails at `x`.
    fn eval_regressor(&self, x: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        let r = self.regressor.as_ref()?;
        {
            let s = self.lock();
            if let Some((_, a, b)) = s.regressors.iter().find(|(cx, _, _)| cx.as_slice() == x) {
                return Some((a.clone(), b.clone()));
            }
        }
        let result = Python::attach(|py| {
            let at = format!("x = {x:?}");
            let both = r
                .bind(py)
                .call1((PyArray1::from_slice(py, x),))
                .map_err(|e| Failure {
                    raised: Some(e),
                    message: format!("regressor(x) raised at {at}"),
                    since: 0.0,
                })?;
            let (ya, yb) = pair(&both, "regressor(x)", "(Y_a, Y_b)", &at)?;
            let (m, k) = (self.m, self.names.len());
            let label = |k2: usize| {
                format!(
                    "entry ({}, {}) (input u{}, parameter `{}`)",
                    k2 / k + 1,
                    k2 % k + 1,
                    k2 / k + 1,
                    self.names[k2 % k]
                )
            };
            let asarray = self.asarray.bind(py);
            Ok((
                values(asarray, &ya, &[m, k], "regressor's Y_a", &at, &label)?,
                values(asarray, &yb, &[m, k], "regressor's Y_b", &at, &label)?,
            ))
        });
        let (a, b) = self.record(result)?;
        let mut s = self.lock();
        if s.regressors.len() == CACHED {
            s.regressors.remove(0);
        }
        s.regressors.push((x.to_vec(), a.clone(), b.clone()));
        Some((a, b))
    }

    /// The given `(A, B)` at the origin for `theta`, by rows.
    fn eval_linearisation(&self, theta: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        let l = self.linearisation.as_ref()?;
        let result = Python::attach(|py| {
            let at = format!("theta = {theta:?}");
            let sig = if self.takes_theta { "(theta)" } else { "()" };
            let args = self.args(py, None, theta)?;
            let both = l.bind(py).call1(args).map_err(|e| Failure {
                raised: Some(e),
                message: format!("linearisation{sig} raised at {at}"),
                since: 0.0,
            })?;
            let (a, b) = pair(&both, &format!("linearisation{sig}"), "(A, B)", &at)?;
            let (n, m) = (self.n, self.m);
            let asarray = self.asarray.bind(py);
            Ok((
                values(asarray, &a, &[n, n], "linearisation's A", &at, &|k| {
                    format!("entry ({}, {})", k / n + 1, k % n + 1)
                })?,
                values(asarray, &b, &[n, m], "linearisation's B", &at, &|k| {
                    format!("entry ({}, {})", k / m + 1, k % m + 1)
                })?,
            ))
        });
        self.record(result)
    }

    fn signature(&self, x: bool) -> &'static str {
        match (x, self.takes_theta) {
            (true, true) => "(x, theta)",
            (true, false) => "(x)",
            (false, true) => "(theta)",
            (false, false) => "()",
        }
    }
}

impl experiment::plant::SliceDynamics for Callbacks {
    fn f(&self, x: &[f64], theta: &[f64]) -> Option<Vec<f64>> {
        self.eval(x, theta).map(|(f, _)| f)
    }
    fn g(&self, x: &[f64], theta: &[f64]) -> Option<Vec<f64>> {
        self.eval(x, theta).map(|(_, g)| g)
    }
    fn regressor(&self, x: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        self.eval_regressor(x)
    }
    fn linearisation(&self, theta: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        self.eval_linearisation(theta)
    }
}

/// `name`'s `part` (`fg`'s `f`), or `name` when they are the same.
fn part(name: &str, part: &str) -> String {
    if name == part {
        name.to_string()
    } else {
        format!("{name}'s {part}")
    }
}

fn raised(e: PyErr) -> Failure {
    Failure {
        raised: Some(e),
        message: String::new(),
        since: 0.0,
    }
}

/// The two items of a callable's pair result (`what`, e.g. `(f, g)`), or a failure naming the
/// callable (`name`) and what it returned.
fn pair<'py>(
    both: &Bound<'py, PyAny>,
    name: &str,
    what: &str,
    at: &str,
) -> Result<(Bound<'py, PyAny>, Bound<'py, PyAny>), Failure> {
    let t = both
        .cast::<PyTuple>()
        .ok()
        .filter(|t| t.len() == 2)
        .ok_or_else(|| {
            failed(format!(
                "{name} must return a pair {what}, got {} at {at}",
                both.get_type()
                    .name()
                    .map_or_else(|_| "?".into(), |n| n.to_string())
            ))
        })?;
    Ok((
        t.get_item(0).map_err(raised)?,
        t.get_item(1).map_err(raised)?,
    ))
}

/// The entries of a callback's result, row-major, checked against `shape` and for finite
/// values; the error names the result (`what`), the entry (`label` of its row-major index)
/// and the point (`at`). A matrix with one column or one row may be given as a vector.
fn values(
    asarray: &Bound<'_, PyAny>,
    v: &Bound<'_, PyAny>,
    shape: &[usize],
    what: &str,
    at: &str,
    label: &dyn Fn(usize) -> String,
) -> Result<Vec<f64>, Failure> {
    let converted;
    let array = match v.cast::<numpy::PyArrayDyn<f64>>() {
        Ok(a) => a,
        Err(_) => {
            converted = asarray.call1((v, "float64")).map_err(|e| {
                failed(format!(
                    "{what} returned {}, not an array of numbers, at {at}: {e}",
                    v.get_type()
                        .name()
                        .map_or_else(|_| "?".into(), |n| n.to_string())
                ))
            })?;
            converted
                .cast::<numpy::PyArrayDyn<f64>>()
                .map_err(|e| failed(format!("{what}: {e}")))?
        }
    };
    let got = array.shape().to_vec();
    // A single-input g (n × 1) may be given as a vector of n entries, a single-input
    // regressor (1 × K) as a vector of K.
    let vector = shape.len() == 2
        && got.len() == 1
        && ((shape[1] == 1 && got[0] == shape[0]) || (shape[0] == 1 && got[0] == shape[1]));
    if got != shape && !vector {
        return Err(failed(format!(
            "{what} returned an array of shape {}, expected {} at {at}",
            shape_text(&got),
            shape_text(shape)
        )));
    }
    let ro = array.readonly();
    let view = ro.as_array();
    let out: Vec<f64> = view.iter().copied().collect();
    if let Some(k) = out.iter().position(|v| !v.is_finite()) {
        return Err(failed(format!(
            "{what} returned {:?} at {} for {at}",
            out[k],
            label(k)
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
                let o = t.get_item(5)?;
                let o = o
                    .cast::<pyo3::types::PyDict>()
                    .map_err(|_| PyTypeError::new_err(format!("{what}: options dict")))?;
                let item = |k: &str| -> PyResult<Option<Bound<'_, PyAny>>> {
                    Ok(o.get_item(k)?.filter(|v| !v.is_none()))
                };
                let list = |k: &str| -> PyResult<Vec<f64>> {
                    item(k)?.map_or_else(|| Ok(Vec::new()), |v| v.extract())
                };
                let names: Vec<String> =
                    item("names")?.map_or_else(|| Ok(Vec::new()), |v| v.extract())?;
                let asarray = py.import("numpy")?.getattr("asarray")?.unbind();
                Ok(PlantArg::Callbacks(Arc::new(Callbacks {
                    f,
                    g,
                    regressor: item("regressor")?.map(Bound::unbind),
                    linearisation: item("linearisation")?.map(Bound::unbind),
                    step: item("step")?
                        .map_or(Ok(control::initial::LINEARISE_STEP), |v| v.extract())?,
                    takes_theta: !names.is_empty(),
                    theta: list("theta")?,
                    lower: list("lower")?,
                    upper: list("upper")?,
                    names,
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

/// The plant of `cb` at its size (its linearisation at the origin computed now), with its
/// regressor when it has one.
fn callback_plant(cb: &Arc<Callbacks>) -> Result<BuiltPlant, String> {
    use experiment::plant::{FnIdentification, FnLinearisation, FnPlantSpec};
    experiment::plant::fn_plant_with(FnPlantSpec {
        n: cb.n,
        m: cb.m,
        dynamics: cb.clone(),
        theta: cb.theta.clone(),
        linearisation: if cb.linearisation.is_some() {
            FnLinearisation::Given
        } else {
            FnLinearisation::CentralDifference { step: cb.step }
        },
        identification: cb.regressor.is_some().then(|| FnIdentification {
            names: cb.names.clone(),
            lower: cb.lower.clone(),
            upper: cb.upper.clone(),
        }),
    })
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
    fn of(run: PlantRun, alpha: Vec<f64>) -> anyhow::Result<Self> {
        Ok(Self {
            sizes: run.run.sizes,
            trace: run.run.trace,
            metrics: run.record.to_json()?,
            alpha,
        })
    }
}

/// The funnel's `alpha` of a plant scenario's cost.
fn alpha_of(file: &PlantScenarioFile) -> Vec<f64> {
    match &file.controller.cost {
        control::CostSettings::Prescribed(p) => p.alpha.clone(),
        control::CostSettings::Quadratic { .. } => Vec::new(),
    }
}

/// `metrics.json` and `trace.csv` of `run` (and `identification.csv` with identification)
/// into `out/<name>/`, staged and committed whole.
fn write(out: &str, name: &str, run: &mut PlantRun) -> anyhow::Result<()> {
    let target = std::path::Path::new(out).join(name);
    let staged = experiment::output::Staged::begin(&target, experiment::output::Kind::Run)?;
    if let Some(id) = &run.identification {
        experiment::identification::write_outputs(
            staged.path(),
            &id.summary,
            &id.history,
            &mut run.record,
            false,
        )?;
    }
    run.record.write(&staged.path().join("metrics.json"))?;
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
        None => Finished::of(experiment::plant::simulate(s, observer(pb))?, alpha)?,
        Some(out) => {
            let out = std::path::Path::new(out);
            let o = experiment::plant::run_plant_scenario(s, out, pb)?;
            let sizes = crate::bindings::written_sizes(&out.join(&o.name))?;
            Finished {
                metrics: o.metrics_json()?,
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
            "parameters": cb.names.iter().cloned().zip(cb.theta.iter().map(|v| json!(v))).collect::<serde_json::Map<_, _>>(),
            "regressor": cb.regressor.is_some(),
            "linearisation": if cb.linearisation.is_some() {
                json!("given")
            } else {
                json!({ "central_difference_step": cb.step })
            },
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
    // The arm's own files (`pp`, …) name the paper's suite their report pairs them with; the
    // run's settings are the rest, which a plant scenario reads as they are.
    if !experiment::plant::has_plant_kind(text) {
        table.remove("compare_with");
    }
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
        if f.policy == experiment::plant::AnyPolicySpec::Fixed {
            anyhow::bail!(
                "{file}: `identification`: the fixed policy is the critic's alone: identification does not apply (use the learned policy)"
            );
        }
        if let PlantArg::Callbacks(cb) = model.unwrap_or(plant) {
            if cb.regressor.is_none() {
                anyhow::bail!(
                    "{file}: `identification`: online identification needs the model's regressor: this model is a Plant of callables without one (give Plant(f, g, n, m, parameters=…, regressor=…))"
                );
            }
        }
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
    run.record.config = Some(json!({
        "plant": describe(plant),
        "model_plant": describe(model.unwrap_or(plant)),
        "scenario": toml::to_string(&table)?,
    }));
    run.record.deviations = Some(Vec::new());
    if let Some(out) = out {
        write(out, &f.name, &mut run)?;
    }
    Finished::of(run, alpha_of(&f))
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

/// The parameter counts online identification is compiled for at `(n, m)` (empty: the size
/// has none, or is not supported).
#[pyfunction]
pub(crate) fn identifiable_counts(n: usize, m: usize) -> Vec<usize> {
    BuiltPlant::IDENTIFIABLE
        .iter()
        .find(|(pn, pm, _)| (*pn, *pm) == (n, m))
        .map(|(_, _, k)| k.to_vec())
        .unwrap_or_default()
}
