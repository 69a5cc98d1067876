//! Shared by the tests and the reference example: the `pp` scenario with the `Schedule`
//! recorder, its embedded settings, and the simulator's and the embedded controller's loops.
#![allow(
    dead_code,
    missing_docs,
    clippy::unwrap_used,
    clippy::needless_range_loop
)]

use embedded::host::{host_controller, settings_from, MAX_EXPORT_FEATURES};
use embedded::{Controller, Settings, Start, RK4_REAL_STABILITY_BOUND};
use experiment::scenario::{load_with_sets, Scenario};
use nalgebra::SVector;

/// The `--set` that gives the `pp` suite the deterministic recorder of the embedded controller.
pub const SCHEDULE: &str = "controller.buffer.recorder={schedule={period=0.1}}";

pub fn pp(sets: &[&str]) -> Scenario {
    let text = include_str!("../../../../../scenarios/pp.toml");
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
    load_with_sets(text, "pp.toml", &sets).unwrap().1
}

/// The embedded settings of `s` (as `cargo xtask run --export-embedded` builds them).
pub fn export(s: &Scenario, w_final: Option<&[f64]>) -> Settings<MAX_EXPORT_FEATURES> {
    try_export(s, w_final).unwrap()
}

/// [`export`], with the export's refusal as the result.
pub fn try_export(
    s: &Scenario,
    w_final: Option<&[f64]>,
) -> Result<Settings<MAX_EXPORT_FEATURES>, embedded::host::ExportError> {
    let ctrl = s.controller().unwrap();
    let p = ctrl.problem().plant().params();
    let plant = [p.p1, p.p2, p.p3, p.fd1, p.fd2, p.fs1, p.fs2];
    let basis = ctrl.critic().basis();
    let n = ctrl.initial_weights().len();
    let exps: Vec<[u32; 8]> = (0..n).map(|k| *basis.exponents(k).unwrap()).collect();
    let scales: Vec<f64> = (0..n).map(|k| basis.scale(k).unwrap()).collect();
    let w0 = ctrl.initial_weights().as_slice();
    settings_from(
        &plant,
        s.settings(),
        &exps,
        &scales,
        w0,
        w_final.unwrap_or(w0),
    )
}

/// The settings in the C ABI's capacity (40 features, 32 slots).
pub fn small(s: &Settings<MAX_EXPORT_FEATURES>) -> Settings<40> {
    let list = embedded::host::flat(s);
    Settings::<40>::from_flat(&list).unwrap()
}

pub type HostController = control::Controller<
    dynamics::Manipulator,
    dynamics::PaperReference,
    critic::PolynomialBasis<8>,
    4,
    2,
    8,
>;

pub fn sim_settings(horizon: f64) -> sim::SimSettings<4> {
    let mut s = pp(&[]).sim_settings().clone();
    s.horizon = horizon;
    s
}

/// `sim::simulate` of the host controller built from the exported numbers, learning or
/// frozen at `weights`.
pub fn simulate<const NF: usize>(
    settings: &Settings<NF>,
    weights: &[f64],
    learning: bool,
    horizon: f64,
) -> sim::Run {
    let ctrl = host_controller(settings, weights).unwrap();
    let plant = dynamics::Manipulator::paper();
    let x0 = SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0);
    let st = sim_settings(horizon);
    if learning {
        let mut c = ctrl;
        sim::simulate(&plant, &mut c, &x0, &st, ()).unwrap()
    } else {
        let mut c = control::Fixed(ctrl);
        sim::simulate(&plant, &mut c, &x0, &st, ()).unwrap()
    }
}

pub fn xdot(x: &[f64; 4], u: &[f64; 2]) -> [f64; 4] {
    use dynamics::ControlAffine;
    let v = dynamics::Manipulator::paper().xdot(
        &SVector::<f64, 4>::from_column_slice(x),
        &SVector::<f64, 2>::from_column_slice(u),
    );
    [v[0], v[1], v[2], v[3]]
}

fn add(a: &[f64; 4], k: &[f64; 4], h: f64) -> [f64; 4] {
    core::array::from_fn(|i| a[i] + k[i] * h)
}

/// The end of an embedded run.
pub struct EmbeddedRun {
    pub x: [f64; 4],
    pub w: Vec<f64>,
    /// `x` at every `sample_every` steps (from step `sample_every`).
    pub samples: Vec<[f64; 4]>,
    pub error: Option<embedded::Error>,
    pub t_end: f64,
}

/// The simulator's loop with the embedded controller: RK4 on `[x; W]` (`before_step`, then
/// `rates` at the four stages, the step check on the first), dt = 1e-3, from `x0 = [0.4,
/// 1.1, 0, 0]`.
pub fn embedded_rk4<const NF: usize, const P: usize>(
    c: &mut Controller<NF, P>,
    horizon: f64,
    sample_every: usize,
) -> EmbeddedRun {
    let dt = 1e-3;
    let steps = (horizon / dt).round() as usize;
    let mut x = [0.4, 1.1, 0.0, 0.0];
    let mut w = c.weights().to_vec();
    let n = w.len();
    let (mut k1, mut k2, mut k3, mut k4) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut ws = vec![0.0; n];
    let mut samples = Vec::new();
    let mut t_end = 0.0;
    let error = (|| -> Result<(), embedded::Error> {
        for i in 0..steps {
            let t = i as f64 * dt;
            let t1 = (i + 1) as f64 * dt;
            let h = dt;
            c.before_step(t, &x, &w)?;
            let r1 = c.rates(t, &x, &w, &mut k1)?;
            c.check_step(h, r1.y_norm2, RK4_REAL_STABILITY_BOUND)?;
            let k1x = xdot(&x, &r1.control.u);
            axpy(&mut ws, &w, 0.5 * h, &k1);
            let x2 = add(&x, &k1x, 0.5 * h);
            let k2x = xdot(&x2, &c.rates(t + 0.5 * h, &x2, &ws, &mut k2)?.control.u);
            axpy(&mut ws, &w, 0.5 * h, &k2);
            let x3 = add(&x, &k2x, 0.5 * h);
            let k3x = xdot(&x3, &c.rates(t + 0.5 * h, &x3, &ws, &mut k3)?.control.u);
            axpy(&mut ws, &w, h, &k3);
            let x4 = add(&x, &k3x, h);
            let k4x = xdot(&x4, &c.rates(t1, &x4, &ws, &mut k4)?.control.u);
            x = core::array::from_fn(|j| {
                x[j] + (k1x[j] + (k2x[j] + k3x[j]) * 2.0 + k4x[j]) * (h / 6.0)
            });
            for j in 0..n {
                let mut v = w[j];
                v += h / 6.0 * k1[j];
                v += h / 3.0 * k2[j];
                v += h / 3.0 * k3[j];
                v += h / 6.0 * k4[j];
                w[j] = v;
            }
            t_end = t1;
            if (i + 1) % sample_every == 0 {
                samples.push(x);
            }
        }
        Ok(())
    })()
    .err();
    EmbeddedRun {
        x,
        w,
        samples,
        error,
        t_end,
    }
}

/// A robot's loop: each period `u = step(t, x, dt)` (offer, input, Euler step of `W`), the
/// input held over the period while RK4 integrates the plant.
pub fn embedded_robot<const NF: usize, const P: usize>(
    c: &mut Controller<NF, P>,
    horizon: f64,
) -> EmbeddedRun {
    let dt = 1e-3;
    let steps = (horizon / dt).round() as usize;
    let mut x = [0.4, 1.1, 0.0, 0.0];
    let mut t_end = 0.0;
    let error = (|| -> Result<(), embedded::Error> {
        for i in 0..steps {
            let t = i as f64 * dt;
            let u = c.step(t, &x, dt)?;
            let k1 = xdot(&x, &u);
            let k2 = xdot(&add(&x, &k1, 0.5 * dt), &u);
            let k3 = xdot(&add(&x, &k2, 0.5 * dt), &u);
            let k4 = xdot(&add(&x, &k3, dt), &u);
            x = core::array::from_fn(|j| {
                x[j] + (k1[j] + (k2[j] + k3[j]) * 2.0 + k4[j]) * (dt / 6.0)
            });
            t_end = (i + 1) as f64 * dt;
        }
        Ok(())
    })()
    .err();
    EmbeddedRun {
        x,
        w: c.weights().to_vec(),
        samples: Vec::new(),
        error,
        t_end,
    }
}

fn axpy(out: &mut [f64], a: &[f64], h: f64, k: &[f64]) {
    for j in 0..out.len() {
        out[j] = a[j] + h * k[j];
    }
}

/// `|a - b| / |b|` (2-norms; `|a - b|` when `b = 0`).
pub fn rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let d: f64 = a
        .iter()
        .zip(b)
        .map(|(p, q)| (p - q) * (p - q))
        .sum::<f64>()
        .sqrt();
    let nb: f64 = b.iter().map(|q| q * q).sum::<f64>().sqrt();
    if nb > 0.0 {
        d / nb
    } else {
        d
    }
}

pub fn new_controller<const NF: usize, const P: usize>(
    s: &Settings<NF>,
    learning: bool,
    start: Start,
) -> Controller<NF, P> {
    Controller::new(s, learning, start).unwrap()
}
