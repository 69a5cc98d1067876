//! Shared, seeded inputs for the criterion benchmarks in `benches/benches/` (see
//! `docs/PERFORMANCE.md` for the results and the flop analysis).
//!
//! Every input is drawn from [`SplitMix64`] with a fixed seed, so that a benchmark measures the
//! same arithmetic on every run and machine. Setup (buffer filling, controller warm-up) is done
//! here, outside the timed loops.

#![deny(clippy::float_cmp)]

use nalgebra::{DVector, SVector};

/// Seed of every benchmark input.
pub const SEED: u64 = 0x5EED_2024_0BEE_F00D;

/// The SplitMix64 generator (Steele, Lea, Flood 2014): tiny, seedable, good enough for inputs.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator with the given seed.
    #[must_use]
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        // 53 random mantissa bits.
        #[allow(clippy::cast_precision_loss)]
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }

    /// A vector with entries uniform in `[lo, hi)`.
    pub fn svector<const D: usize>(&mut self, lo: f64, hi: f64) -> SVector<f64, D> {
        SVector::from_fn(|_, _| self.uniform(lo, hi))
    }

    /// A vector of length `n` with entries uniform in `[lo, hi)`.
    pub fn dvector(&mut self, n: usize, lo: f64, hi: f64) -> DVector<f64> {
        DVector::from_fn(n, |_, _| self.uniform(lo, hi))
    }
}

/// A plausible auxiliary state `eta = [e; x_r]` of the paper's experiment: errors of a few
/// tenths, a reference point on the paper's oscillator at a random phase.
pub fn paper_eta(rng: &mut SplitMix64) -> SVector<f64, 8> {
    let t = rng.uniform(0.0, 100.0);
    let e: SVector<f64, 4> = rng.svector(-0.2, 0.2);
    let (s1, c1) = t.sin_cos();
    let (s2, c2) = (2.0 * t).sin_cos();
    SVector::<f64, 8>::from_column_slice(&[e[0], e[1], e[2], e[3], 0.5 * c2, c1, -s2, -s1])
}

/// `x0 = [0.4, 1.1, 0, 0]` of the paper's experiments (SPEC §6).
#[must_use]
pub fn paper_x0() -> SVector<f64, 4> {
    SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0)
}

/// The working `pp` configuration (SPEC §10) with the given replay reading and the
/// deterministic `Schedule { period: 0.1 }` recorder (full after 25 offers, at t = 2.4 s; no
/// decomposition on the per-step path), the setting of the per-evaluation benchmarks.
#[must_use]
pub fn pp_schedule(replay: critic::Replay) -> control::ControllerSettings {
    let mut s = control::ControllerSettings::pp();
    s.buffer.recorder = critic::RecorderKind::Schedule { period: 0.1 };
    s.buffer.replay = replay;
    s
}

/// The `otcp-paper` suite's settings with the `Schedule` recorder (the literal settings
/// otherwise, frozen reading), so that the 100 s run completes, and the step-size check set to
/// `Warn`: with the `Error` default the (sufficient, up to 2× conservative) check stops the run
/// at t = 10.66 s (`dt · stiffness = 3.04 > 2.785`), while the run itself stays finite to 100 s.
#[must_use]
pub fn otcp_paper_schedule() -> control::ControllerSettings {
    let mut s = control::ControllerSettings::paper_otcp();
    s.buffer.recorder = critic::RecorderKind::Schedule { period: 0.1 };
    s.law.step_check = critic::StepCheck::Warn;
    s
}

/// The working `otcp` suite's settings (SPEC §10: re-evaluated reading, LQR start) with the
/// `Schedule` recorder, the re-evaluated whole-run benchmark of issue 15.
#[must_use]
pub fn otcp_schedule() -> control::ControllerSettings {
    let mut s = control::ControllerSettings::otcp();
    s.buffer.recorder = critic::RecorderKind::Schedule { period: 0.1 };
    s
}

/// A controller with `settings` run by the simulator for `horizon` seconds from `x0`, and
/// the end point `(t, x, W)` of that run: the state of the per-evaluation benchmarks (with
/// `horizon >= 2.5` s and [`pp_schedule`], a full buffer of 25 points).
///
/// # Panics
/// If the settings are rejected or the run does not complete (a bug elsewhere).
#[must_use]
#[allow(clippy::expect_used)]
pub fn warmed_up(
    settings: &control::ControllerSettings,
    horizon: f64,
) -> (
    control::ManipulatorController,
    f64,
    SVector<f64, 4>,
    DVector<f64>,
) {
    let mut c = control::ManipulatorController::paper(settings).expect("valid settings");
    let mut sim_settings = experiment::paper::sim_settings();
    sim_settings.horizon = horizon;
    let run = sim::simulate(
        &dynamics::Manipulator::paper(),
        &mut c,
        &paper_x0(),
        &sim_settings,
        (),
    )
    .expect("simulate");
    assert!(run.outcome.is_completed(), "warm-up run: {:?}", run.outcome);
    let last = run.trace.last().expect("a trace row");
    let x = SVector::<f64, 4>::from_column_slice(&last.x);
    let w = DVector::from_column_slice(&run.metrics.final_weights);
    (c, last.t, x, w)
}

/// CPU time of this thread in seconds (`/proc/thread-self/schedstat`, ns on the CPU; Linux),
/// or `NaN` where unavailable. Steadier than wall time on a shared machine, for the whole-run
/// timings of the examples; it advances in scheduler ticks (about 4 ms here), so it is no
/// clock for anything shorter.
#[must_use]
pub fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}
