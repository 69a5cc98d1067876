//! The paper's simulation settings (SPEC §5, §6), which the paper's suites start from: they
//! are this workspace's reproduction of one paper, not a default of `sim` (whose
//! [`SimSettings::new`] holds for any plant).

use ppf::{ConstantPpf, ExponentialPpf, Funnel};
use sim::SimSettings;

/// SPEC §5's defaults ([`SimSettings::new`]: `dt = 1e-3` s, horizon 100 s, trace every
/// 0.01 s) with the PP-OTCP error funnel of SPEC §6 as the metrics funnel (`alpha = [0.2,
/// 0.25, 0.25, 0.25]`, `rho = (60π/180 − 3π/180) e^{−0.1t} + 3π/180`: the funnel the
/// quadratic-cost suites are measured by) and the loose reference barrier of SPEC §10
/// (`beta = 10`, `rho_r = rho_0` constant) as the pre-flight's reference funnel.
///
/// # Panics
/// Never: the constants are valid.
#[must_use]
pub fn sim_settings() -> SimSettings<4> {
    funnels().unwrap_or_else(|_| unreachable!("the paper's funnels are valid"))
}

fn funnels() -> ppf::Result<SimSettings<4>> {
    let metrics_funnel = Funnel::uniform([0.20, 0.25, 0.25, 0.25], ExponentialPpf::paper().into())?;
    let reference = Funnel::uniform([10.0; 4], ConstantPpf::new(control::PAPER_RHO_0)?.into())?;
    Ok(SimSettings::new()
        .with_metrics_funnel(Some(metrics_funnel))
        .with_preflight_reference_funnel(Some(reference)))
}
