//! The settings of the paper's manipulator runs, built here for sim's own tests and example:
//! the paper's settings belong to `experiment::paper`, which sim cannot depend on. SPEC §5's
//! defaults, the PP-OTCP error funnel of SPEC §6 as the metrics funnel (what a quadratic-cost
//! loop is measured by) and the loose reference barrier of SPEC §10 for the pre-flight.
#![allow(dead_code)]

use ppf::{ConstantPpf, ExponentialPpf, Funnel};
use sim::SimSettings;

/// [`SimSettings::new`] with the paper's funnels, over `horizon` seconds.
pub fn manipulator(horizon: f64) -> SimSettings<4> {
    let funnel = Funnel::uniform([0.20, 0.25, 0.25, 0.25], ExponentialPpf::paper().into());
    let rho_0 = ConstantPpf::new(control::PAPER_RHO_0).expect("valid");
    let reference = Funnel::uniform([10.0; 4], rho_0.into());
    SimSettings::new()
        .with_horizon(horizon)
        .with_metrics_funnel(Some(funnel.expect("valid")))
        .with_preflight_reference_funnel(Some(reference.expect("valid")))
}
