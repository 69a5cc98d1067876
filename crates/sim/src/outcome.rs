//! How a run ended.

use serde::{Deserialize, Serialize};

/// The end of a run. Times in seconds; indices 1-based.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Outcome {
    /// The horizon was reached.
    Completed,
    /// A state, weight or input became non-finite, or `max |W_i|` exceeded the divergence
    /// limit. `what` is `state`, `weights` or `control`; `value` is the offending value
    /// (non-finite values are written as `null` in JSON).
    Diverged {
        /// Time (s) of the step end point (or stage) where it was found.
        time: f64,
        /// Which quantity.
        what: String,
        /// 1-based component (0 when unknown).
        index: usize,
        /// Offending value.
        value: f64,
    },
    /// The running cost became undefined at an RK4 stage of a learning loop: a barrier was
    /// crossed. `index` follows the cost's numbering: `e_i` → `i`, reference `x_ri` → `N + i`.
    BarrierCrossed {
        /// Stage time (s).
        time: f64,
        /// 1-based component (`N + i` for the reference barrier).
        index: usize,
        /// Signed value of the component.
        value: f64,
        /// The bound it reached.
        bound: f64,
    },
    /// The critic law is too stiff for the step: `dt · stiffness` beyond the RK4 bound.
    StepTooLarge {
        /// Time (s) of the step that was refused.
        time: f64,
        /// Step (s).
        dt: f64,
        /// `dt · max(k_c |Y|², k_e λ_max(S))` (dimensionless).
        stiffness: f64,
        /// The bound (≈ 2.785).
        bound: f64,
    },
    /// The control law is undefined at an RK4 stage: a funnel-based law (the PPC baseline) has
    /// an error on or outside its own funnel, where it has no torque to give (it neither clips
    /// nor saturates).
    ControlUndefined {
        /// Stage time (s).
        time: f64,
        /// Which funnel of the law (`position error e_q`, `velocity error e_v`).
        what: String,
        /// 1-based joint.
        index: usize,
        /// Signed value of the error.
        value: f64,
        /// The bound it reached.
        bound: f64,
    },
    /// The running cost of a learning loop is undefined at the initial point (`e(0)` or
    /// `x_r(0)` outside its funnel): the method cannot start.
    Infeasible {
        /// Time (s), 0.
        time: f64,
        /// 1-based component (`N + i` for the reference barrier).
        index: usize,
        /// Signed value of the component.
        value: f64,
        /// The bound it reached.
        bound: f64,
    },
}

impl Outcome {
    /// The `status` string of `metrics.json`.
    #[must_use]
    pub fn status(&self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Diverged { .. } => "diverged",
            Outcome::BarrierCrossed { .. } => "barrier_crossed",
            Outcome::StepTooLarge { .. } => "step_too_large",
            Outcome::ControlUndefined { .. } => "control_undefined",
            Outcome::Infeasible { .. } => "infeasible",
        }
    }

    /// `true` for [`Outcome::Completed`].
    #[must_use]
    pub fn is_completed(&self) -> bool {
        matches!(self, Outcome::Completed)
    }
}
