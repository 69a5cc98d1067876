//! `#[pymodule] _native`: every computation runs with the GIL released (`Python::detach`), so
//! that Python threads run scenarios on every core; errors become `prescribed.ScenarioError`
//! (with `key` and `line`) or `prescribed.Error`, never a panic across the boundary.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

use experiment::progress::{Notes, Progress, ProgressBar};
use experiment::scenario::ScenarioError;
use nalgebra::DMatrix;
use numpy::ndarray::Array2;
use numpy::{Complex64, IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// An exception of `prescribed._errors` (defined in Python, so that it pickles with its
/// attributes).
pub(crate) fn raise<'py>(
    py: Python<'py>,
    class: &str,
    args: impl pyo3::call::PyCallArgs<'py>,
) -> PyErr {
    let made = py
        .import("prescribed._errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call1(args));
    match made {
        Ok(v) => PyErr::from_value(v),
        Err(e) => e,
    }
}

/// `prescribed.ScenarioError` when a [`ScenarioError`] is in the chain, else `prescribed.Error`;
/// the message is the whole chain, as the command line prints it.
pub(crate) fn to_py(py: Python<'_>, e: &anyhow::Error) -> PyErr {
    let message = format!("{e:#}");
    match e.chain().find_map(|c| c.downcast_ref::<ScenarioError>()) {
        Some(se) => raise(
            py,
            "ScenarioError",
            (message, se.key().map(str::to_string), se.line()),
        ),
        None => raise(py, "Error", (message,)),
    }
}

/// A `prescribed.ScenarioError` about `key`, without a line (a value given from Python).
fn bad_value(py: Python<'_>, key: &str, what: &str) -> PyErr {
    raise(
        py,
        "ScenarioError",
        (
            format!("set: invalid value for `{key}`: {what}"),
            Some(key.to_string()),
            None::<usize>,
        ),
    )
}

/// The text of a Python value as `--set KEY=VALUE` would take it: numbers, booleans, strings,
/// lists and dicts (TOML arrays and inline tables). A string is written bare when the command
/// line reads it back as that string (`frozen`), quoted otherwise (`"5"`), so that
/// `set={"controller.buffer.replay": "frozen"}` is `--set controller.buffer.replay=frozen`.
pub(crate) fn toml_text(
    py: Python<'_>,
    key: &str,
    v: &Bound<'_, PyAny>,
    top: bool,
) -> PyResult<String> {
    if v.is_instance_of::<PyBool>() {
        return Ok(v.extract::<bool>()?.to_string());
    }
    if v.is_instance_of::<PyInt>() {
        let i: i64 = v
            .extract()
            .map_err(|_| bad_value(py, key, "an integer beyond 64 bits"))?;
        return Ok(i.to_string());
    }
    if v.is_instance_of::<PyFloat>() {
        let f: f64 = v.extract()?;
        if !f.is_finite() {
            return Err(bad_value(py, key, &format!("{f} is not a finite number")));
        }
        return Ok(format!("{f:?}"));
    }
    if v.is_instance_of::<PyString>() {
        let s: String = v.extract()?;
        let s = s.as_str();
        let plain = toml::Value::String(s.to_string());
        return Ok(if top && experiment::scenario::cli_value(s) == plain {
            s.to_string()
        } else {
            plain.to_string()
        });
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut items = Vec::new();
        for (k, x) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| bad_value(py, key, "a table key that is not a string"))?;
            let inner = format!("{key}.{k}");
            let name = toml::Value::String(k.clone()).to_string();
            items.push(format!("{name} = {}", toml_text(py, &inner, &x, false)?));
        }
        return Ok(format!("{{ {} }}", items.join(", ")));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut items = Vec::new();
        for (i, x) in v.try_iter()?.enumerate() {
            items.push(toml_text(py, &format!("{key}.{}", i + 1), &x?, false)?);
        }
        return Ok(format!("[{}]", items.join(", ")));
    }
    // NumPy scalars and anything else that is a real number.
    if let Ok(f) = v.extract::<f64>() {
        if !f.is_finite() {
            return Err(bad_value(py, key, &format!("{f} is not a finite number")));
        }
        return Ok(format!("{f:?}"));
    }
    Err(PyTypeError::new_err(format!(
        "set: `{key}`: a value must be a number, a bool, a string, a list or a dict, not {}",
        v.get_type().name()?
    )))
}

/// `KEY=VALUE` strings from a dict of dotted keys (the `--set` options of the command line).
pub(crate) fn sets(py: Python<'_>, set: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<String>> {
    let Some(set) = set.filter(|s| !s.is_none()) else {
        return Ok(Vec::new());
    };
    let d = set.cast::<PyDict>().map_err(|_| {
        PyTypeError::new_err(format!(
            "set must be a dict of dotted keys to values, e.g. {{\"controller.law.k_c\": 5}}, not {}",
            set.get_type().name().map_or_else(|_| "?".into(), |n| n.to_string())
        ))
    })?;
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let k: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err("set: every key must be a string"))?;
        if k.trim().is_empty() || k.contains('=') {
            return Err(bad_value(
                py,
                &k,
                "a key must be a non-empty dotted path without `=`",
            ));
        }
        out.push(format!("{k}={}", toml_text(py, &k, &v, true)?));
    }
    Ok(out)
}

/// The columns of `trace.csv` for `(states, inputs, parameters)`, in its header's order, from
/// the run's rows (`theta` NaN where the file has an empty field).
pub(crate) fn columns(
    sizes: (usize, usize, usize),
    rows: &[sim::TraceRow],
) -> (Vec<String>, Vec<Vec<f64>>) {
    let (n, m, p) = sizes;
    let header: Vec<String> = sim::trace_header(n, m, p)
        .split(',')
        .map(str::to_string)
        .collect();
    let mut cols = vec![Vec::with_capacity(rows.len()); header.len()];
    for r in rows {
        #[allow(clippy::cast_precision_loss)]
        let values = std::iter::once(r.t)
            .chain(r.x.iter().copied())
            .chain(r.xr.iter().copied())
            .chain(r.e.iter().copied())
            .chain(r.rho.iter().copied())
            .chain(r.u.iter().copied())
            .chain(std::iter::once(r.theta.unwrap_or(f64::NAN)))
            .chain(r.w.iter().copied())
            .chain([r.buffer_stored as f64, r.buffer_rank as f64, r.sigma_min]);
        for (c, v) in cols.iter_mut().zip(values) {
            c.push(v);
        }
    }
    (header, cols)
}

/// What `_native.run` returns: `(metrics JSON, column names, columns, notes, alpha)`.
pub(crate) type RunOut<'py> = (
    String,
    Vec<String>,
    Vec<Bound<'py, PyArray1<f64>>>,
    Vec<String>,
    Vec<f64>,
);

/// `(states, inputs, parameters)` of the `trace.csv` a run wrote into `dir`, its header
/// checked.
pub(crate) fn written_sizes(dir: &std::path::Path) -> anyhow::Result<(usize, usize, usize)> {
    let file = dir.join("trace.csv");
    let text = std::fs::read_to_string(&file)?;
    let header = text.lines().next().unwrap_or_default().to_string();
    let sizes = sizes_of(&header);
    if sim::trace_header(sizes.0, sizes.1, sizes.2) != header {
        anyhow::bail!("{}: unexpected header `{header}`", file.display());
    }
    Ok(sizes)
}

/// `(states, inputs, parameters)` of a `trace.csv` header.
pub(crate) fn sizes_of(header: &str) -> (usize, usize, usize) {
    let count = |prefix: &str| {
        header
            .split(',')
            .filter(|c| {
                c.strip_prefix(prefix)
                    .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
            })
            .count()
    };
    (count("x"), count("u"), count("w"))
}

/// What a supervised computation reports: its progress (a position out of a length, in the
/// units of [`Progress::set_position`]) and its notes, read by the calling thread.
#[derive(Default)]
struct Watch {
    notes: Notes,
    position: AtomicU64,
    length: AtomicU64,
}

/// A [`Progress`] that records into a shared [`Watch`].
struct Watched(Arc<Watch>);

impl Progress for Watched {
    fn set_length(&self, len: u64) {
        self.0.length.store(len, Ordering::Relaxed);
    }
    fn set_position(&self, pos: u64) {
        self.0.position.store(pos, Ordering::Relaxed);
    }
    fn inc(&self, delta: u64) {
        self.0.position.fetch_add(delta, Ordering::Relaxed);
    }
    fn note(&self, message: &str) {
        Progress::note(&self.0.notes, message);
    }
}

/// How often the calling thread looks at Python's signals and reports progress.
const POLL: Duration = Duration::from_millis(20);

/// Runs `work` on a thread of its own while the calling thread, every [`POLL`], checks
/// Python's signals (Ctrl-C) and calls `progress(fraction, position / scale)` when the
/// position moved. When a signal handler or the callback raises, every simulation of the
/// process is told to stop ([`sim::interrupt::Interrupt`]), `work` is waited for (it ends at
/// its next check, so nothing it would have written is written), and that exception is
/// raised. Returns `work`'s value and the notes it reported.
pub(crate) fn supervise<'py, T: Send>(
    py: Python<'py>,
    progress: Option<&Bound<'py, PyAny>>,
    scale: f64,
    work: impl FnOnce(&ProgressBar) -> anyhow::Result<T> + Send,
) -> PyResult<(T, Vec<String>)> {
    let watch = Arc::new(Watch::default());
    let pb = ProgressBar::new(Watched(watch.clone()));
    let progress = progress.filter(|p| !p.is_none());
    let (result, raised) = std::thread::scope(|scope| {
        let (tx, mut rx) = mpsc::channel::<()>();
        let worker = scope.spawn(move || {
            let r = work(&pb);
            drop(tx);
            r
        });
        let mut raised: Option<PyErr> = None;
        let mut hold: Option<sim::interrupt::Interrupt> = None;
        let mut reported = u64::MAX;
        loop {
            // The sender is dropped when the work ends (also when it panics).
            let (waited, back) = py.detach(move || (rx.recv_timeout(POLL), rx));
            rx = back;
            if !matches!(waited, Err(mpsc::RecvTimeoutError::Timeout)) {
                break;
            }
            if raised.is_some() {
                continue;
            }
            let step = py.check_signals().and_then(|()| match progress {
                Some(cb) => {
                    let pos = watch.position.load(Ordering::Relaxed);
                    if pos == reported {
                        return Ok(());
                    }
                    reported = pos;
                    report(cb, &watch, scale)
                }
                None => Ok(()),
            });
            if let Err(e) = step {
                raised = Some(e);
                hold = Some(sim::interrupt::Interrupt::hold());
            }
        }
        let result = worker.join();
        drop(hold);
        (result, raised)
    });
    if let Some(e) = raised {
        return Err(e);
    }
    // A signal that came as the work ended is raised, not lost.
    py.check_signals()?;
    let value = match result {
        Ok(r) => r.map_err(|e| to_py(py, &e))?,
        Err(_) => return Err(raise(py, "Error", ("the computation panicked",))),
    };
    if let Some(cb) = progress {
        let len = watch.length.load(Ordering::Relaxed);
        watch.position.store(len, Ordering::Relaxed);
        report(cb, &watch, scale)?;
    }
    Ok((value, watch.notes.take()))
}

/// `cb(fraction, position / scale)`, the fraction in `[0, 1]` (0 while the length is unknown).
#[allow(clippy::cast_precision_loss)]
fn report(cb: &Bound<'_, PyAny>, watch: &Watch, scale: f64) -> PyResult<()> {
    let pos = watch.position.load(Ordering::Relaxed);
    let len = watch.length.load(Ordering::Relaxed);
    let fraction = if len == 0 {
        0.0
    } else {
        (pos as f64 / len as f64).clamp(0.0, 1.0)
    };
    cb.call1((fraction, pos as f64 / scale)).map(|_| ())
}

/// The metrics, the trace rows, the bound's `alpha` and the trace's `(states, inputs,
/// parameters)` of a run (`None`: those of its first row).
type Finished = (
    serde_json::Value,
    Vec<sim::TraceRow>,
    Vec<f64>,
    Option<(usize, usize, usize)>,
);

/// The `alpha` of a scenario's metrics funnel (the bound is `alpha_i rho_i(t)`).
fn funnel_alpha(s: &experiment::scenario::Scenario) -> Vec<f64> {
    s.sim_settings()
        .metrics_funnel
        .as_ref()
        .map(|f| f.alpha().to_vec())
        .unwrap_or_default()
}

/// A scenario run: in memory ([`experiment::memory::run_with`]) without `out`; with `out`,
/// by `cargo xtask run --out OUT`'s own function, which writes `OUT/<name>/`.
fn run_scenario(
    s: &experiment::scenario::Scenario,
    out: Option<&str>,
    pb: &ProgressBar,
) -> anyhow::Result<Finished> {
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    pb.set_length((s.sim_settings().horizon * 10.0).round() as u64);
    let alpha = funnel_alpha(s);
    Ok(match out {
        None => {
            let r = experiment::memory::run_with(s, pb)?;
            (r.record.to_json()?, r.run.trace, alpha, Some(r.run.sizes))
        }
        Some(out) => {
            let out = std::path::Path::new(out);
            let o = experiment::reproduce::run_scenario(s, out, pb)?;
            // The columns of the written `trace.csv`.
            let sizes = written_sizes(&out.join(&o.name))?;
            (o.metrics_json()?, o.trace, alpha, Some(sizes))
        }
    })
}

/// A reproduction suite that is not a scenario file (`baseline-lqr`, `known-lqr`, …), run by
/// `cargo xtask reproduce --suite NAME`'s own function with its defaults, into `out`, or into
/// a private temporary folder removed afterwards when `out` is not given.
fn run_suite(name: &'static str, out: Option<&str>, pb: &ProgressBar) -> anyhow::Result<Finished> {
    let temporary = out.is_none();
    let folder = match out {
        Some(o) => std::path::PathBuf::from(o),
        None => std::env::temp_dir().join(format!(
            "prescribed-suite-{}-{name}-{:?}",
            std::process::id(),
            std::thread::current().id()
        )),
    };
    let args = experiment::reproduce::Args {
        out: folder.clone(),
        suites: vec![name.to_string()],
        dt: None,
        recorder: None,
        swap_search: None,
        robustness_draws: 100,
        robustness_controllers: Vec::new(),
        robustness_seed: 1,
        robustness_levels: Vec::new(),
        check: false,
    };
    pb.set_length(1000);
    let result = name
        .parse::<experiment::Suite>()
        .map_err(anyhow::Error::from)
        .and_then(|suite| experiment::reproduce::run_one(suite, &args, pb))
        .and_then(|o| {
            let mut metrics = o.metrics_json()?;
            // A study's result is its summary.
            let summary = folder.join(name).join("summary.json");
            if let (Some(obj), Ok(text)) =
                (metrics.as_object_mut(), std::fs::read_to_string(summary))
            {
                obj.insert("summary".into(), serde_json::from_str(&text)?);
            }
            Ok((metrics, o.trace))
        });
    if temporary {
        let _ = std::fs::remove_dir_all(&folder);
    }
    let (metrics, trace) = result?;
    let alpha = if trace.is_empty() {
        Vec::new()
    } else {
        experiment::reproduce::pp_alpha()
    };
    Ok((metrics, trace, alpha, None))
}

/// The reproduction suite `scenario` names when it is one that no scenario file holds.
fn code_suite(scenario: &str) -> Option<&'static str> {
    if experiment::scenario::builtin(scenario).is_some() {
        return None;
    }
    experiment::reproduce::SUITES
        .iter()
        .copied()
        .find(|n| *n == scenario)
}

/// Runs a scenario (embedded name, path or TOML text) or a reproduction suite by name, with
/// `KEY=VALUE` overrides; returns `(metrics JSON, column names, columns, notes, alpha)`;
/// writes files only when `out` is given. Ctrl-C raises `KeyboardInterrupt` (nothing is
/// written); `progress(fraction, t)` is called as the simulated time `t` (s) advances.
#[pyfunction]
#[pyo3(signature = (scenario, set=None, out=None, progress=None))]
fn run<'py>(
    py: Python<'py>,
    scenario: &str,
    set: Option<&Bound<'py, PyAny>>,
    out: Option<&str>,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<RunOut<'py>> {
    let sets = sets(py, set)?;
    let suite = code_suite(scenario);
    if suite.is_some() && !sets.is_empty() {
        return Err(raise(
            py,
            "Error",
            (format!(
                "`{scenario}` is a reproduction suite, not a scenario file: it takes no `set` (run it as it is, or start from a scenario: {})",
                scenarios().join(", ")
            ),),
        ));
    }
    let ((metrics, rows, alpha, sizes), notes) = supervise(py, progress, 10.0, |pb| match suite {
        Some(name) => run_suite(name, out, pb),
        None => {
            let (text, file) = experiment::plant_memory::text_of(scenario)?;
            if let Some(s) = experiment::plant_memory::load(&text, &file, &sets)? {
                let r = crate::plants::run_plant_scenario(&s, out, pb)?;
                for n in crate::plants::preflight_notes(&r.metrics) {
                    pb.note(&n);
                }
                return Ok((r.metrics, r.trace, r.alpha, Some(r.sizes)));
            }
            let s = experiment::memory::load(scenario, &sets)?;
            run_scenario(&s, out, pb)
        }
    })?;
    let sizes = sizes
        .or_else(|| rows.first().map(|r| (r.x.len(), r.u.len(), r.w.len())))
        .unwrap_or((0, 0, 0));
    let (header, cols) = columns(sizes, &rows);
    let metrics = serde_json::to_string(&metrics).map_err(|e| to_py(py, &e.into()))?;
    let arrays = cols.into_iter().map(|c| c.into_pyarray(py)).collect();
    Ok((metrics, header, arrays, notes, alpha))
}

/// A scenario checked with its overrides: `(name, text with the overrides applied, the
/// scenario as JSON)`.
#[pyfunction]
#[pyo3(signature = (scenario, set=None))]
fn load(
    py: Python<'_>,
    scenario: &str,
    set: Option<&Bound<'_, PyAny>>,
) -> PyResult<(String, String, String)> {
    let sets = sets(py, set)?;
    let compute = || -> anyhow::Result<(String, String, String)> {
        let (text, file) = experiment::plant_memory::text_of(scenario)?;
        if let Some(s) = experiment::plant_memory::load(&text, &file, &sets)? {
            let edited = experiment::scenario::apply_sets(&text, &file, &sets)?;
            return Ok((
                s.name().to_string(),
                edited,
                serde_json::to_string(&s.file)?,
            ));
        }
        let (edited, s) = experiment::scenario::load_with_sets(&text, &file, &sets)?;
        Ok((
            s.name().to_string(),
            edited,
            serde_json::to_string(s.file())?,
        ))
    };
    compute().map_err(|e| to_py(py, &e))
}

/// The names of the reproduction suites (`cargo xtask reproduce --suite NAME`), in report
/// order.
#[pyfunction]
fn suites() -> Vec<&'static str> {
    experiment::reproduce::SUITES.to_vec()
}

fn sweep_args(
    scenario: &str,
    vary: Vec<String>,
    monte_carlo: Option<usize>,
    seed: u64,
    set: Vec<String>,
) -> experiment::sweep::Args {
    experiment::sweep::Args {
        scenario: scenario.to_string(),
        vary,
        monte_carlo,
        seed,
        horizon: None,
        set,
        out: None,
        emit: None,
    }
}

/// The `sweep.csv` text of a sweep (`vary` as `KEY=SPEC` strings), run in memory on rayon's
/// pool, and its notes. Ctrl-C raises `KeyboardInterrupt`; `progress(fraction, runs done)`
/// is called as runs finish.
#[pyfunction]
#[pyo3(signature = (scenario, vary, monte_carlo=None, seed=1, set=None, progress=None))]
fn sweep<'py>(
    py: Python<'py>,
    scenario: &str,
    vary: Vec<String>,
    monte_carlo: Option<usize>,
    seed: u64,
    set: Option<&Bound<'py, PyAny>>,
    progress: Option<&Bound<'py, PyAny>>,
) -> PyResult<(String, Vec<String>)> {
    let args = sweep_args(scenario, vary, monte_carlo, seed, sets(py, set)?);
    supervise(py, progress, 1.0, |pb| {
        let (text, file) = experiment::plant_memory::text_of(scenario)?;
        if experiment::plant::has_plant_kind(&text) {
            let runs = experiment::plant_memory::plan(&args, &text, &file)?;
            let results = experiment::plant_memory::run_all(&runs, pb)?;
            return Ok(experiment::sweep::csv(&results));
        }
        let (checking, notes) = ProgressBar::collecting();
        let prepared = experiment::sweep::prepare(&args, &checking)?;
        for n in notes.take() {
            pb.note(&n);
        }
        pb.set_length(prepared.runs.len() as u64);
        let results = experiment::sweep::run_all(&prepared.runs, pb)?;
        Ok(experiment::sweep::csv(&results))
    })
}

type Planned = (
    usize,
    u64,
    String,
    Vec<(String, String)>,
    Vec<(String, f64)>,
    String,
);

/// The runs of a sweep without running them: `(run, seed, name, varied, drawn, scenario
/// text)`, the files `--emit` writes.
#[pyfunction]
#[pyo3(signature = (scenario, vary, monte_carlo=None, seed=1, set=None))]
fn plan(
    py: Python<'_>,
    scenario: &str,
    vary: Vec<String>,
    monte_carlo: Option<usize>,
    seed: u64,
    set: Option<&Bound<'_, PyAny>>,
) -> PyResult<Vec<Planned>> {
    let args = sweep_args(scenario, vary, monte_carlo, seed, sets(py, set)?);
    let compute = || -> anyhow::Result<Vec<Planned>> {
        let (text, file) = experiment::plant_memory::text_of(scenario)?;
        if experiment::plant::has_plant_kind(&text) {
            return experiment::plant_memory::plan(&args, &text, &file)?
                .into_iter()
                .map(|r| {
                    Ok((
                        r.index + 1,
                        r.seed,
                        r.scenario.name().to_string(),
                        r.varied,
                        r.drawn,
                        r.scenario.to_toml()?,
                    ))
                })
                .collect();
        }
        let prepared =
            experiment::sweep::prepare(&args, &experiment::progress::ProgressBar::hidden())?;
        Ok(prepared
            .runs
            .into_iter()
            .map(|r| {
                (
                    r.index + 1,
                    r.seed,
                    r.scenario.name().to_string(),
                    r.varied,
                    r.drawn,
                    r.text,
                )
            })
            .collect())
    };
    py.detach(compute).map_err(|e| to_py(py, &e))
}

/// The `sweep.csv` text (header and one row) of a finished run, from its metrics JSON.
#[pyfunction]
fn row(
    py: Python<'_>,
    run: usize,
    seed: u64,
    varied: Vec<(String, String)>,
    drawn: Vec<(String, f64)>,
    metrics: &str,
) -> PyResult<String> {
    let compute = || -> anyhow::Result<String> {
        let m: serde_json::Value = serde_json::from_str(metrics)?;
        let r = experiment::gather::result_from_metrics(run, seed, varied, drawn, &m)?;
        Ok(experiment::sweep::csv(&[r]))
    };
    compute().map_err(|e| to_py(py, &e))
}

/// `cargo xtask gather DIR [--results R] [--out O]`; returns the folder written.
#[pyfunction]
#[pyo3(signature = (dir, results=None, out=None))]
fn gather(py: Python<'_>, dir: &str, results: Option<&str>, out: Option<&str>) -> PyResult<String> {
    let args = experiment::gather::Args {
        dir: dir.into(),
        results: results.map(Into::into),
        out: out.map(Into::into),
    };
    py.detach(|| experiment::gather::gather(&args))
        .map(|g| g.out.display().to_string())
        .map_err(|e| to_py(py, &e))
}

/// The names of the embedded scenarios.
#[pyfunction]
fn scenarios() -> Vec<&'static str> {
    experiment::scenario::BUILTIN
        .iter()
        .chain(experiment::plant::BUILTIN_PLANT_SCENARIOS.iter())
        .map(|(n, _)| *n)
        .collect()
}

fn matrix(name: &str, a: &PyReadonlyArray2<'_, f64>) -> anyhow::Result<DMatrix<f64>> {
    let v = a.as_array();
    let (r, c) = v.dim();
    if r == 0 || c == 0 {
        anyhow::bail!("{name} is empty ({r}x{c})");
    }
    Ok(DMatrix::from_fn(r, c, |i, j| v[[i, j]]))
}

fn array2<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// What [`solve`] hands back: `P`, `K`, the eigenvalues of `A − BK` and the solver's report.
struct CareOut {
    p: DMatrix<f64>,
    k: DMatrix<f64>,
    e: Vec<Complex64>,
    residual: f64,
    closed_loop_abscissa: f64,
    method: &'static str,
    sign_iterations: usize,
    newton_steps: usize,
}

fn solve(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> anyhow::Result<CareOut> {
    let s = critic::care::solve_care(a, b, q, r)?;
    let closed = a - b * &s.k;
    let e = closed
        .complex_eigenvalues()
        .iter()
        .map(|z| Complex64::new(z.re, z.im))
        .collect();
    Ok(CareOut {
        e,
        residual: s.residual,
        closed_loop_abscissa: s.closed_loop_abscissa,
        method: s.method.name(),
        sign_iterations: s.sign_iterations,
        newton_steps: s.newton_steps,
        p: s.p,
        k: s.k,
    })
}

/// `(P, K, E, residual, closed_loop_abscissa, method, sign_iterations, newton_steps)`: the
/// stabilising CARE solution, the gain `K = R⁻¹BᵀP`, the eigenvalues of `A − BK`, the relative
/// residual, `max Re E`, the method's name and its iteration counts.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn care<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    q: PyReadonlyArray2<'py, f64>,
    r: PyReadonlyArray2<'py, f64>,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<Complex64>>,
    f64,
    f64,
    &'static str,
    usize,
    usize,
)> {
    let m = |name: &str, x: &PyReadonlyArray2<'py, f64>| matrix(name, x).map_err(|e| to_py(py, &e));
    let (a, b, q, r) = (m("A", &a)?, m("B", &b)?, m("Q", &q)?, m("R", &r)?);
    let out = py
        .detach(|| solve(&a, &b, &q, &r))
        .map_err(|e| to_py(py, &e))?;
    Ok((
        array2(py, &out.p),
        array2(py, &out.k),
        out.e.into_pyarray(py),
        out.residual,
        out.closed_loop_abscissa,
        out.method,
        out.sign_iterations,
        out.newton_steps,
    ))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // NumPy's C API is fetched now, at import: fetched lazily, at the first array a run
    // returns, it ran Python code that a pending Ctrl-C interrupted, and rust-numpy panicked.
    let _ = PyArray1::<f64>::zeros(m.py(), 0, false);
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(suites, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(row, m)?)?;
    m.add_function(wrap_pyfunction!(gather, m)?)?;
    m.add_function(wrap_pyfunction!(scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(care, m)?)?;
    m.add_function(wrap_pyfunction!(crate::plants::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(crate::plants::plant_info, m)?)?;
    m.add_function(wrap_pyfunction!(crate::plants::identifiable_counts, m)?)?;
    Ok(())
}
