//! How a run ended.

use std::fmt;

use serde::{Deserialize, Serialize};

/// The `status` of `metrics.json` (and of its `final_policy_check`): how a run ended, without
/// the event's data ([`Outcome::status`]). Serialised as the strings of [`Status::as_str`]; an
/// unknown string is refused on reading (serde's error names it and lists these).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// `completed`: the horizon was reached.
    Completed,
    /// `diverged`: [`Outcome::Diverged`].
    Diverged,
    /// `barrier_crossed`: [`Outcome::BarrierCrossed`].
    BarrierCrossed,
    /// `step_too_large`: [`Outcome::StepTooLarge`].
    StepTooLarge,
    /// `control_undefined`: [`Outcome::ControlUndefined`].
    ControlUndefined,
    /// `infeasible`: [`Outcome::Infeasible`].
    Infeasible,
}

impl Status {
    /// Every status, in the order of the enum.
    pub const ALL: [Status; 6] = [
        Status::Completed,
        Status::Diverged,
        Status::BarrierCrossed,
        Status::StepTooLarge,
        Status::ControlUndefined,
        Status::Infeasible,
    ];

    /// The string written to `metrics.json` (its serde form).
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Completed => "completed",
            Status::Diverged => "diverged",
            Status::BarrierCrossed => "barrier_crossed",
            Status::StepTooLarge => "step_too_large",
            Status::ControlUndefined => "control_undefined",
            Status::Infeasible => "infeasible",
        }
    }

    /// `true` for [`Status::Completed`].
    #[must_use]
    pub fn is_completed(self) -> bool {
        self == Status::Completed
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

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
    /// Also the end of any loop at its first sample outside the metrics funnel with
    /// [`crate::SimSettings::stop_at_first_violation`] (`e_i` → `i`).
    BarrierCrossed {
        /// Stage time (s), or the sample's.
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
    /// The time of the event (`None` for `Completed`).
    #[must_use]
    pub fn time(&self) -> Option<f64> {
        match self {
            Outcome::Completed => None,
            Outcome::Diverged { time, .. }
            | Outcome::BarrierCrossed { time, .. }
            | Outcome::StepTooLarge { time, .. }
            | Outcome::ControlUndefined { time, .. }
            | Outcome::Infeasible { time, .. } => Some(*time),
        }
    }

    /// The same outcome with its time replaced by `t` when it is not finite (an error raised
    /// where the time is not known), so that no `NaN` time reaches a file or a message.
    #[must_use]
    pub fn at_finite_time(mut self, t: f64) -> Self {
        match &mut self {
            Outcome::Completed => {}
            Outcome::Diverged { time, .. }
            | Outcome::BarrierCrossed { time, .. }
            | Outcome::StepTooLarge { time, .. }
            | Outcome::ControlUndefined { time, .. }
            | Outcome::Infeasible { time, .. } => {
                if !time.is_finite() {
                    *time = t;
                }
            }
        }
        self
    }

    /// The `status` of `metrics.json`.
    #[must_use]
    pub fn status(&self) -> Status {
        match self {
            Outcome::Completed => Status::Completed,
            Outcome::Diverged { .. } => Status::Diverged,
            Outcome::BarrierCrossed { .. } => Status::BarrierCrossed,
            Outcome::StepTooLarge { .. } => Status::StepTooLarge,
            Outcome::ControlUndefined { .. } => Status::ControlUndefined,
            Outcome::Infeasible { .. } => Status::Infeasible,
        }
    }

    /// `true` for [`Outcome::Completed`].
    #[must_use]
    pub fn is_completed(&self) -> bool {
        matches!(self, Outcome::Completed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 14 item 12: an event raised where the time is unknown ("at t = NaN s").
    #[test]
    fn an_event_without_a_time_is_placed_at_the_step() {
        let o = Outcome::Diverged {
            time: f64::NAN,
            what: "state".into(),
            index: 3,
            value: f64::INFINITY,
        };
        assert_eq!(o.at_finite_time(0.25).time(), Some(0.25));
        let known = Outcome::Infeasible {
            time: 0.0,
            index: 1,
            value: 5.0,
            bound: 0.2,
        };
        assert_eq!(known.at_finite_time(0.25).time(), Some(0.0));
        assert_eq!(Outcome::Completed.at_finite_time(1.0).time(), None);
    }
}
