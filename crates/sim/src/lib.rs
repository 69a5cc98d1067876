//! Closed-loop simulation (SPEC §5, §7): fixed-step classical RK4 on `[x; W]`, the recorder's
//! offers between steps, barrier and divergence outcomes, the trace, the metrics, and atomic
//! result files.
//!
//! ```text
//! for each step i (t = t0 + i dt, t0 = 0 by default):
//!   before_step(t, x, W)          // recorder offer when t is a recording instant
//!   check_step(dt)                // StepTooLarge before the step, for a learner
//!   k1..k4 at (t, x, W), (t + dt/2, …), (t + dt/2, …), (t + dt, …)
//!                                 // every stage: finite & |W_i| <= limit, cost defined
//!   [x; W] += dt/6 (k1 + 2 k2 + 2 k3 + k4)
//!   sample the end point (metrics every step, trace every trace_period)
//! ```
//!
//! Buffer diagnostics in the trace (`buffer_rank`, `sigma_min`) are cached by the loop: an SVD
//! only when the buffer changed, and in the `Reevaluated` reading (rows depend on `W`) at most
//! every 0.1 s ([`control::DIAGNOSTICS_PERIOD`]).
//!
//! Determinism: no threads, no hashing, fixed evaluation order; the same settings give the
//! same bytes on the same machine. `sim` (with `xtask`) is the only crate that writes files.

#![deny(clippy::float_cmp)]

mod error;
pub mod interrupt;
mod io;
pub mod known_answer;
pub mod metrics;
pub mod observe;
mod outcome;
#[doc(hidden)]
pub mod reference;
mod run;
mod settings;
pub mod simulation;
pub mod study;
mod trace;

pub use error::{Error, Field, Result};
pub use io::{write_bytes_atomic, write_json_atomic};
pub use known_answer::{run_known_answer, KnownAnswerReport, KnownAnswerSettings, LinearQuadratic};
pub use metrics::{
    BufferMetrics, Failure, FailureKind, FinalPolicyCheck, Integrator, Metrics, MetricsRecorder,
    MetricsSettings, Recorder, SettlingTimes,
};
pub use outcome::{Outcome, Status};
pub use run::{failure_of, metrics_funnel_for, preflight_for, simulate, Observer, Run};
pub use settings::{ComparisonCost, MeasurementNoise, SimSettings, DEFAULT_DT, FINE_DT};
pub use simulation::{Sample, Simulation, StepObserver};
pub use study::{learning_study, CostSource, LearningStudy};
pub use trace::{trace_csv, trace_csv_sized, trace_header, write_trace_csv, TraceRow};
